# SPDX-License-Identifier: GPL-3.0-or-later
"""The one place that touches F-curves: Blender action (slot + channelbag) <-> underlying representation.

Reading groups each bone's channel F-curves into one DOF track (a quaternion's four curves are one rotational joint)
with bulk `foreach_get`; writing puts back only the tracks an edit changed, with bulk `foreach_set`, so curves nobody
touched are never rewritten and an unedited round trip is exact to the bit. Tension, which F-curves cannot hold, is
kept on the action as an ID property. Before the first edit the action's original is kept as a fake-user copy so it
can always be restored.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field

import bpy
import numpy as np
from bpy_extras import anim_utils

from ..aesthetic_edits import curves
from ..aesthetic_edits.representation import JointLimit, UnderlyingRepresentation
from ..aesthetic_edits.skeleton import Skeleton
from ..aesthetic_edits.tracks import EULER_ORDERS, ROTATION_CHANNELS, TRANSFORM_CHANNELS, Dof, Track

_BONE_PATH = re.compile(r'^pose\.bones\["((?:[^"\\]|\\.)*)"\]\.(\w+)$')
_KEY_FLOATS = ("co", "handle_left", "handle_right")
_KEY_INTS = ("interpolation", "easing", "handle_left_type", "handle_right_type")
_KEY_EXTRA = (("type", np.int32), ("back", np.float32), ("amplitude", np.float32), ("period", np.float32))
TENSION_PROP = "aesthetic_tension"
STRUCTURE_PROP = "aesthetic_structure"
ORIGINAL_PROP = "aesthetic_original"


class MappingError(Exception):
    """Bad input, said in words for the user; nothing has been changed when it is raised."""


@dataclass
class Mapping:
    """An armature's action read into the representation, with what is needed to write it back."""

    obj: bpy.types.Object
    action: bpy.types.Action
    channelbag: object
    representation: UnderlyingRepresentation
    curves: dict[tuple[str, int], object]  # (data_path, index) -> FCurve
    markers: dict[float, str]
    warnings: list[str] = field(default_factory=list)
    _tension_read: dict = field(default_factory=dict)


# -- checks ----------------------------------------------------------------------------------------------------
def channelbag_of(obj) -> tuple[bpy.types.Action, object]:
    """The assigned action and the channelbag of its assigned slot, or a MappingError saying what is missing."""
    if obj is None:
        raise MappingError("No active object: select an armature")
    if obj.type != 'ARMATURE':
        raise MappingError(f"'{obj.name}' is a {obj.type.lower()}, not an armature")
    ad = obj.animation_data
    if ad is None:
        raise MappingError(f"'{obj.name}' has no animation data: key a pose first")
    action = ad.action
    if action is None:
        raise MappingError(f"'{obj.name}' has no action assigned")
    if ad.action_slot is None:
        raise MappingError(f"Action '{action.name}' has no slot assigned to '{obj.name}' (Action Editor > Slot)")
    if action.library is not None or not action.is_editable:
        lib = action.library.filepath if action.library is not None else "a library"
        raise MappingError(f"Action '{action.name}' is linked from {lib} and read-only; make it local first")
    cb = anim_utils.action_get_channelbag_for_slot(action, ad.action_slot)
    if cb is None or len(cb.fcurves) == 0:
        raise MappingError(f"Action '{action.name}' has no F-curves for '{obj.name}'")
    return action, cb


def read_skeleton(obj) -> Skeleton:
    bones = obj.data.bones
    n = len(bones)
    names = [b.name for b in bones]
    index = {name: i for i, name in enumerate(names)}
    parents = np.array([index[b.parent.name] if b.parent else -1 for b in bones], dtype=np.int64)
    flat = np.empty(n * 16, dtype=np.float32)
    bones.foreach_get("matrix_local", flat)
    rest = flat.reshape(n, 4, 4).transpose(0, 2, 1).astype(np.float64)  # foreach_get gives column-major
    lengths = np.empty(n, dtype=np.float32)
    bones.foreach_get("length", lengths)
    bad = [names[i] for i in np.flatnonzero(~np.isfinite(rest).all(axis=(1, 2)))]
    if bad:
        raise MappingError(f"Bones with broken rest matrices (NaN): {', '.join(bad[:5])}")
    return Skeleton(names, parents, rest, lengths.astype(np.float64))


def read_limits(obj) -> dict[str, JointLimit]:
    """Joint limits from Limit Rotation constraints (local space) and IK limits."""
    out: dict[str, JointLimit] = {}
    for pb in obj.pose.bones:
        for con in pb.constraints:
            if con.type == 'LIMIT_ROTATION' and not con.mute and con.owner_space == 'LOCAL' and con.influence > 0:
                order = pb.rotation_mode if con.euler_order == 'AUTO' else con.euler_order
                order = order if order in EULER_ORDERS else "XYZ"
                out[pb.name] = JointLimit(order, (con.min_x, con.min_y, con.min_z),
                                          (con.max_x, con.max_y, con.max_z),
                                          (con.use_limit_x, con.use_limit_y, con.use_limit_z))
                break
        else:
            if pb.use_ik_limit_x or pb.use_ik_limit_y or pb.use_ik_limit_z:
                out[pb.name] = JointLimit("XYZ", (pb.ik_min_x, pb.ik_min_y, pb.ik_min_z),
                                          (pb.ik_max_x, pb.ik_max_y, pb.ik_max_z),
                                          (pb.use_ik_limit_x, pb.use_ik_limit_y, pb.use_ik_limit_z))
    return out


# -- reading ---------------------------------------------------------------------------------------------------
def _read_keys(fc, lazy: bool = False) -> dict[str, np.ndarray]:
    """A curve's key arrays. With `lazy`, easing is read only where an easing interpolation uses it and the handle
    types not at all (the edits never need them; they are read back only if a curve must be rebuilt)."""
    kp = fc.keyframe_points
    n = len(kp)
    out = {}
    for name in _KEY_FLOATS:
        buf = np.empty(2 * n, dtype=np.float32)
        kp.foreach_get(name, buf)
        out[name] = buf.reshape(n, 2)
    for name in _KEY_INTS:
        if lazy and (name != "interpolation" and (name != "easing" or not np.any(out["interpolation"] > 2))):
            continue
        buf = np.empty(n, dtype=np.int32)
        kp.foreach_get(name, buf)
        out[name] = buf
    return out


def _rotation_mode_channel(mode: str) -> str:
    return {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(mode, "rotation_euler")


def read(obj, *, skip_unusable: bool = False) -> Mapping:
    """Read the armature's assigned action. Raises MappingError (nothing changed) on bad input."""
    action, cb = channelbag_of(obj)
    skeleton = read_skeleton(obj)
    pose_bones = obj.pose.bones
    grouped: dict[str, list] = {}
    curves: dict[tuple[str, int], object] = {}
    unusable: list[str] = []
    for fc in cb.fcurves:
        curves[(fc.data_path, fc.array_index)] = fc
        grouped.setdefault(fc.data_path, []).append(fc)
    warnings = []
    tracks: list[Track] = []
    for data_path, fcs in grouped.items():
        match = _BONE_PATH.match(data_path)
        bone = channel = mode = None
        if match:
            bone = match.group(1).replace('\\"', '"')
            channel = match.group(2)
            pb = pose_bones.get(bone)
            if pb is None:
                unusable.append(f"{data_path} (no bone '{bone}')")
                continue
            if channel in ROTATION_CHANNELS:
                mode = pb.rotation_mode
                if _rotation_mode_channel(mode) != channel:
                    unusable.append(f"{data_path} (bone '{bone}' rotates in {mode} mode, so these keys do nothing)")
                    continue
            elif channel not in TRANSFORM_CHANNELS:
                channel = None
        fcs = sorted(fcs, key=lambda f: f.array_index)
        keys = [_read_keys(fc, lazy=True) for fc in fcs]
        for fc, k in zip(fcs, keys):
            if not (np.isfinite(k["co"]).all() and np.isfinite(k["handle_left"]).all()
                    and np.isfinite(k["handle_right"]).all()):
                raise MappingError(f"F-curve {fc.data_path}[{fc.array_index}] has NaN or infinite keys; fix or "
                                   "delete those keys first")
        if any(len(k["co"]) == 0 for k in keys):
            warnings.append(f"{data_path}: an F-curve without keys was left alone")
            continue
        dof = Dof(len(tracks), data_path, tuple(f.array_index for f in fcs), bone, channel, mode)
        tracks.append(_track_from_keys(dof, fcs, keys))
    if unusable and not skip_unusable:
        shown = "; ".join(unusable[:4]) + (f"; and {len(unusable) - 4} more" if len(unusable) > 4 else "")
        raise MappingError(f"Action '{action.name}' has F-curves that cannot be edited: {shown}. Delete them, fix "
                           "the rotation mode, or enable 'Skip Unusable Channels'")
    warnings += [f"skipped {u}" for u in unusable]
    if not tracks:
        raise MappingError(f"Action '{action.name}' has no keys to edit")
    fps = obj.users_scene[0].render.fps / obj.users_scene[0].render.fps_base if obj.users_scene else 24.0
    rep = UnderlyingRepresentation(skeleton, tracks, fps, read_limits(obj))
    markers = {float(m.frame): m.name for m in action.pose_markers}
    mapping = Mapping(obj, action, cb, rep, curves, markers, warnings)
    _read_tension(mapping)
    return mapping


def _track_from_keys(dof: Dof, fcs: list, keys: list[dict]) -> Track:
    times = [k["co"][:, 0] for k in keys]
    aligned = all(len(t) == len(times[0]) and np.array_equal(t, times[0]) for t in times)
    if aligned:
        n = len(times[0])
        unread = frozenset(name for name in _KEY_INTS if any(name not in k for k in keys))
        ints = {name: np.zeros((n, len(keys)), np.int32) if name in unread else
                np.stack([k[name] for k in keys], axis=1) for name in _KEY_INTS}
        co = np.stack([k["co"] for k in keys], axis=1).astype(np.float64)  # (n, c, 2)
        return Track(dof, co[:, 0, 0].copy(), co[:, :, 1].copy(),
                     np.stack([k["handle_left"] for k in keys], axis=1).astype(np.float64),
                     np.stack([k["handle_right"] for k in keys], axis=1).astype(np.float64),
                     ints["interpolation"], ints["easing"], ints["handle_left_type"], ints["handle_right_type"],
                     unread=unread)
    # Components keyed on different frames: bring them onto the union of their frames (the joint is one DOF).
    union = np.unique(np.concatenate(times)).astype(np.float64)
    n, c = len(union), len(keys)
    values = np.stack([_evaluate_keys(fc, union) for fc in fcs], axis=1)
    third = np.gradient(union)[:, None] / 3.0 if n > 1 else np.ones((1, 1))
    hl = np.stack([np.broadcast_to(union[:, None] - third, (n, c)), values], axis=2)
    hr = np.stack([np.broadcast_to(union[:, None] + third, (n, c)), values], axis=2)
    interp = np.stack([k["interpolation"][np.clip(np.searchsorted(t, union, "right") - 1, 0, None)]
                       for k, t in zip(keys, times)], axis=1)
    auto = np.full((n, c), 4, np.int32)
    return Track(dof, union, values, hl, hr, interp, np.zeros((n, c), np.int32), auto, auto.copy(),
                 resampled=True, source=np.full(n, -1))


def _evaluate_keys(fc, frames: np.ndarray) -> np.ndarray:
    """The curve's keys evaluated at frames in bulk (numpy, Blender's rules). F-curve modifiers are left out on
    purpose: they still apply on top of the keys afterwards, so baking them in would apply them twice."""
    keys = _read_keys(fc)
    extra = {}
    for name, dtype in _KEY_EXTRA[1:]:  # back, amplitude, period shape the easing interpolations
        buf = np.empty(len(fc.keyframe_points), dtype=dtype)
        fc.keyframe_points.foreach_get(name, buf)
        extra[name] = buf
    return curves.evaluate(keys["co"], keys["handle_left"], keys["handle_right"], keys["interpolation"],
                           keys["easing"], frames, extrapolation=fc.extrapolation, **extra).astype(np.float64)


def _read_tension(mapping: Mapping) -> None:
    stored = mapping.action.get(TENSION_PROP)
    if stored is None:
        return
    for track in mapping.representation.tracks:
        entry = stored.get(track.dof.data_path)
        if entry is None:
            continue
        frames = np.asarray(entry.get("frames", []), dtype=np.float64)
        values = np.asarray(entry.get("values", []), dtype=np.float64)
        idx = np.clip(np.searchsorted(track.times, frames - 1e-3), 0, len(track.times) - 1)
        hit = np.abs(track.times[idx] - frames) <= 1e-3
        track.tension[idx[hit]] = values[hit]
    mapping._tension_read = {t.dof.data_path: t.tension.copy() for t in mapping.representation.tracks}


# -- writing ---------------------------------------------------------------------------------------------------
def ensure_original(action: bpy.types.Action) -> bpy.types.Action:
    """Keep an untouched copy of the action before its first edit, so the animator can always go back."""
    original = action.get(ORIGINAL_PROP)
    if isinstance(original, bpy.types.Action):
        return original
    copy = action.copy()
    copy.name = f"{action.name} [original]"
    copy.use_fake_user = True
    if ORIGINAL_PROP in copy:
        del copy[ORIGINAL_PROP]
    action[ORIGINAL_PROP] = copy
    return copy


def write(mapping: Mapping, *, force: bool = False) -> list[str]:
    """Write back the tracks whose keys changed (all tracks with force). Returns the data paths written."""
    written = []
    for track in mapping.representation.tracks:
        changed = track.changed_fields()
        # A resampled track's keys are not its curves' keys: it is written only when an edit changed it.
        if changed or (force and not track.resampled):
            for c, index in enumerate(track.dof.components):
                _write_curve(mapping.curves[(track.dof.data_path, index)], track, c, changed)
            written.append(track.dof.data_path)
    _write_tension(mapping)
    return written


_FIELD_OF = {"co": ("times", "values"), "handle_left": ("handle_left",), "handle_right": ("handle_right",),
             "interpolation": ("interpolation",), "easing": ("easing",), "handle_left_type": ("handle_left_type",),
             "handle_right_type": ("handle_right_type",)}


def _write_curve(fc, track: Track, c: int, changed: set[str]) -> None:
    """Write one component's keys: only the arrays that changed (all of them, verbatim, when nothing did and the
    write is forced), then `update()` if keys moved, then put back handles `update()` needlessly recomputed."""
    kp = fc.keyframe_points
    n_old, n = len(kp), len(track.times)
    resized = n != n_old or track.resampled
    verbatim = not changed
    if resized:
        extra = {}
        for name, dtype in _KEY_EXTRA + tuple((f, np.int32) for f in track.unread):
            buf = np.empty(n_old, dtype=dtype)
            kp.foreach_get(name, buf)
            src = np.clip(track.source, 0, max(n_old - 1, 0))
            extra[name] = np.where(track.source >= 0, buf[src], buf[0] if n_old else 0).astype(dtype)
        if n > n_old:
            kp.add(n - n_old)
        elif n < n_old:  # every array is rewritten below, so start from n blank keys
            kp.clear()
            kp.add(n)
        for name, values in extra.items():
            kp.foreach_set(name, values)
    new = {}
    for name, fields in _FIELD_OF.items():
        if name in track.unread or not (verbatim or resized or changed & set(fields)):
            continue
        if name == "co":
            new[name] = np.stack([track.times, track.values[:, c]], axis=1).astype(np.float32)
        elif name in ("handle_left", "handle_right"):
            new[name] = getattr(track, name)[:, c].astype(np.float32)
        else:
            new[name] = np.ascontiguousarray(getattr(track, name)[:, c], dtype=np.int32)
        kp.foreach_set(name, new[name].ravel())
    if verbatim:
        return
    fc.update()
    if not resized and "co" in new:
        _restore_untouched_handles(kp, track, c, new)


def _restore_untouched_handles(kp, track: Track, c: int, new: dict) -> None:
    """`update()` recomputes every auto handle (with float noise); put back the bits of handles the edit did not
    change on keys whose neighbourhood did not move, so an edit changes only what it edits."""
    o_times, o_values, o_hl, o_hr = track._original[:4]
    old_co = np.stack([o_times, o_values[:, c]], axis=1).astype(np.float32)
    same = np.all(new["co"] == old_co, axis=1)
    steady = same.copy()
    steady[1:] &= same[:-1]
    steady[:-1] &= same[1:]
    if not steady.any():
        return
    for name, original in (("handle_left", o_hl), ("handle_right", o_hr)):
        old = original[:, c].astype(np.float32)
        wrote = new.get(name, old)
        keep = steady & np.all(wrote == old, axis=1)
        if not keep.any():
            continue
        now = np.empty(2 * len(keep), dtype=np.float32)
        kp.foreach_get(name, now)
        now = now.reshape(-1, 2)
        now[keep] = old[keep]
        kp.foreach_set(name, now.ravel())


def _write_tension(mapping: Mapping) -> None:
    tracks = mapping.representation.tracks
    now = {t.dof.data_path: t.tension for t in tracks}
    before = mapping._tension_read
    if all(np.array_equal(v, before.get(k, np.full(len(v), np.nan)), equal_nan=True) for k, v in now.items()):
        return
    stored = {}
    for track in tracks:
        keep = ~np.isnan(track.tension)
        if keep.any():
            stored[track.dof.data_path] = {"frames": track.times[keep].tolist(),
                                           "values": track.tension[keep].tolist()}
    mapping.action[TENSION_PROP] = stored
    mapping._tension_read = {k: v.copy() for k, v in now.items()}


def read_structure(action) -> dict | None:
    """The pose structure recorded with the action by an earlier edit (None if there is none or it is unreadable)."""
    text = action.get(STRUCTURE_PROP)
    if not isinstance(text, str):
        return None
    try:
        return json.loads(text)
    except ValueError:
        return None


def write_structure(action, structure: dict) -> None:
    action[STRUCTURE_PROP] = json.dumps(structure, separators=(",", ":"))


def restore_original(obj) -> bpy.types.Action:
    """Put the keys of the kept original back into the assigned action, exactly."""
    action, cb = channelbag_of(obj)
    original = action.get(ORIGINAL_PROP)
    if not isinstance(original, bpy.types.Action):
        raise MappingError(f"Action '{action.name}' has no kept original: it has not been edited")
    src_cb = anim_utils.action_get_channelbag_for_slot(original, original.slots[0]) if original.slots else None
    for slot in original.slots:
        if slot.identifier == obj.animation_data.action_slot.identifier:
            src_cb = anim_utils.action_get_channelbag_for_slot(original, slot)
    if src_cb is None:
        raise MappingError(f"The kept original of '{action.name}' has no keys for this slot")
    dst = {(f.data_path, f.array_index): f for f in cb.fcurves}
    for fc in src_cb.fcurves:
        target = dst.get((fc.data_path, fc.array_index))
        if target is not None:
            _copy_keys(fc, target)
    for prop in (TENSION_PROP, STRUCTURE_PROP):
        if prop in action:
            del action[prop]
        if prop in original:
            action[prop] = original[prop]
    return action


def _copy_keys(src, dst) -> None:
    s, d = src.keyframe_points, dst.keyframe_points
    n = len(s)
    d.clear()
    d.add(n)
    for name in _KEY_FLOATS:
        buf = np.empty(2 * n, dtype=np.float32)
        s.foreach_get(name, buf)
        d.foreach_set(name, buf)
    for name in _KEY_INTS:
        buf = np.empty(n, dtype=np.int32)
        s.foreach_get(name, buf)
        d.foreach_set(name, buf)
    for name, dtype in _KEY_EXTRA:
        buf = np.empty(n, dtype=dtype)
        s.foreach_get(name, buf)
        d.foreach_set(name, buf)


def loop_hint(mapping: Mapping) -> tuple[tuple[float, float] | None, str] | None:
    """Does Blender say the action loops? (its frame range if it says so, and why), or None. A Cyclic Animation
    action loops over its manual frame range; F-curves with a Cycles modifier loop over their keys."""
    action = mapping.action
    if action.use_cyclic:
        span = (float(action.frame_start), float(action.frame_end)) if action.use_frame_range else None
        return span, "the action is set to Cyclic Animation"
    for fc in mapping.curves.values():
        if any(m.type == 'CYCLES' and not m.mute for m in fc.modifiers):
            return None, f"F-curve {fc.data_path}[{fc.array_index}] has a Cycles modifier"
    return None
