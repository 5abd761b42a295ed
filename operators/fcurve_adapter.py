# SPDX-License-Identifier: GPL-3.0-or-later
"""The one place that touches F-curves: Blender action (slot + channelbag) <-> underlying representation.

Reading groups each bone's channel F-curves into one DOF track (a quaternion's four curves are one rotational joint)
with bulk `foreach_get`; writing puts back only the tracks an edit changed, with bulk `foreach_set`, so curves nobody
touched are never rewritten and an unedited round trip is exact to the bit. Locked and muted F-curves are never
written, and only the bones being edited may stop an edit (curves of other bones are left alone, bit-identical).

The mapping is four modules: this one reads (and holds the `Mapping`, the time helpers and the read checks),
`fcurve_write` writes tracks back, `fcurve_keys` reads, fingerprints and copies whole curves' key arrays, and
`action_props` keeps what the action stores as ID properties (tension, the recorded pose structure). Callers use
this module's names for all of it (`fa.write`, `fa.fingerprint`, `fa.read_structure`, ...).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import bpy
import numpy as np
from bpy_extras import anim_utils

from ..aesthetic_edits import curves
from ..aesthetic_edits.representation import JointLimit, UnderlyingRepresentation
from ..aesthetic_edits.skeleton import Skeleton
from ..aesthetic_edits.tracks import EULER_ORDERS, ROTATION_CHANNELS, TRANSFORM_CHANNELS, Dof, Track, freeze
from .action_props import (ORIGINAL_PROP, STRUCTURE_PROP, TENSION_PROP, _slot_key, _tension_of_tracks,  # noqa: F401
                           read_structure, set_tension_entries, tension_entries, write_structure)
from .fcurve_keys import (_KEEP_BYTES, _all_keys, _copy_keys, _holds, channelbag_for_slot,  # noqa: F401
                          copy_channelbag, curve_keys, fingerprint, key_table, set_curve_keys, set_selection,
                          write_samples)
from .fcurve_keys import KEY_EXTRA as _KEY_EXTRA, KEY_FLOATS as _KEY_FLOATS, KEY_INTS as _KEY_INTS
from .fcurve_write import check_writable, write, write_tension, write_track  # noqa: F401

_BONE_PATH = re.compile(r'^pose\.bones\["((?:[^"\\]|\\.)*)"\]\.(\w+)$')  # names escaped as Blender escapes them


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
    notes: list[str] = field(default_factory=list)  # for the user: what was left alone and why
    _tension_read: dict = field(default_factory=dict)
    _keys_read: dict = field(default_factory=dict)  # curve -> its key arrays, as `fingerprint` read them before a write
    _written: set = field(default_factory=set)  # curves written since (data_path, index)
    _auto_handles: dict = field(default_factory=dict)  # curve -> are all its handles recomputed by update()?
    _as_read: dict = field(default_factory=dict)  # data path -> a track's keys as read, in float32, per component
    kept_hand_edits: object = None  # the `[hand edits]` copy keeping the original made (operators/originals.py)

    @property
    def slot(self):
        return self.obj.animation_data.action_slot


# -- checks ----------------------------------------------------------------------------------------------------
def channelbag_of(obj) -> tuple[bpy.types.Action, object]:
    """The assigned action and the channelbag of its assigned slot, or a MappingError saying what is missing."""
    if obj is None:
        raise MappingError("No active object: select an armature")
    if obj.type != 'ARMATURE':
        kind = obj.type.lower().replace("_", " ")
        raise MappingError(f"'{obj.name}' is {'an' if kind[0] in 'aeiou' else 'a'} {kind}, not an armature")
    ad = obj.animation_data
    if ad is None:
        raise MappingError(f"'{obj.name}' has no animation data: key a pose first")
    action = ad.action
    if action is None:
        raise MappingError(f"'{obj.name}' has no action assigned")
    if ad.action_slot is None:
        raise MappingError(f"Action '{action.name}' has no slot assigned to '{obj.name}' (Action Editor > Slot)")
    message = read_only_message(obj, action)
    if message:
        raise MappingError(message)
    cb = anim_utils.action_get_channelbag_for_slot(action, ad.action_slot)
    if cb is None or len(cb.fcurves) == 0:
        raise MappingError(f"Action '{action.name}' has no F-curves for '{obj.name}'")
    return action, cb


def read_only_message(obj, action) -> str | None:
    """Why the action's keys cannot be edited here (linked from a library, a library override), or None."""
    if action.library is not None or not action.is_editable:
        lib = action.library.filepath if action.library is not None else "a library"
        if obj.override_library is not None:
            return (f"'{obj.name}' is a library override and its action '{action.name}' is linked from {lib}, so its "
                    "keys cannot be edited here. Give the override a local action: make the action local (Outliner > "
                    "right-click the action > Make Local) or duplicate it in the Action Editor (the copy is local and "
                    "assigned), then edit again")
        return f"Action '{action.name}' is linked from {lib} and read-only; make it local first"
    if action.override_library is not None:  # checked in bpy 5.0: key edits in an action override are lost on reload
        return (f"Action '{action.name}' is a library override, and Blender does not save edited keys of an override "
                "(they would be lost on reload); make the action local first (Outliner > right-click the action > "
                "Make Local)")
    return None


def tweaked_strip(obj):
    """The NLA strip being edited in tweak mode (its action is the assigned one), or None."""
    ad = obj.animation_data
    if ad is None or not ad.use_tweak_mode or ad.action is None:
        return None
    tracks = [ad.nla_tracks.active] if ad.nla_tracks.active is not None else []
    tracks += [t for t in ad.nla_tracks if t not in tracks]
    for track in tracks:
        found = [s for s in track.strips if s.action == ad.action]
        found.sort(key=lambda s: (not s.active, not s.select))
        if found:
            return found[0]
    return None


def scene_frames(obj, action_frames: np.ndarray) -> np.ndarray:
    """Scene frames at which the assigned action plays `action_frames`: the same frames, except in NLA tweak mode,
    where the tweaked strip maps them (its start, action range and scale; its first repetition)."""
    strip = tweaked_strip(obj)
    frames = np.asarray(action_frames, dtype=np.float64)
    if strip is None:
        return frames
    return strip.frame_start + (frames - strip.action_frame_start) * strip.scale


def action_frames(obj, frames) -> np.ndarray:
    """The inverse of `scene_frames`: the action frames the assigned action plays at these scene frames (a tweaked
    strip's first repetition, as `scene_frames` maps it)."""
    strip = tweaked_strip(obj)
    frames = np.asarray(frames, dtype=np.float64)
    if strip is None or strip.scale == 0:
        return frames
    return strip.action_frame_start + (frames - strip.frame_start) / strip.scale


def action_intervals(obj, first: float, last: float) -> list[tuple[float, float]]:
    """The action frames the assigned action plays during scene frames `first`..`last`: the same range, except in
    NLA tweak mode, where the tweaked strip maps it (its start, action range, scale, repeats and reversal), as one
    interval per repetition the range overlaps (none when it misses the strip)."""
    strip = tweaked_strip(obj)
    if strip is None:
        return [(float(first), float(last))]
    a0, a1, scale = strip.action_frame_start, strip.action_frame_end, strip.scale
    length = a1 - a0
    if length <= 0 or scale <= 0:
        return [(a0, a0)] if strip.frame_start <= last and first <= strip.frame_end else []
    span, out = length * scale, []
    for k in range(max(1, math.ceil(strip.repeat - 1e-9))):
        s0 = strip.frame_start + k * span
        lo, hi = max(first, s0), min(last, s0 + span, strip.frame_end)
        if lo > hi:
            continue
        u0, u1 = (lo - s0) / scale, (hi - s0) / scale
        out.append((a1 - u1, a1 - u0) if strip.use_reverse else (a0 + u0, a0 + u1))
    return out


def selected_key_frames(obj, bones=None) -> dict[str, np.ndarray]:
    """Per data path of the assigned slot's F-curves of these bones (every bone with None), the action frames of its
    selected keys (their control points), sorted and unique; paths with none are left out. Read in bulk, one
    `foreach_get` per curve."""
    _, cb = channelbag_of(obj)
    found: dict[str, list] = {}
    for fc in cb.fcurves:
        bone, _ = bone_of_path(fc.data_path)
        if bone is None or (bones is not None and bone not in bones):
            continue
        kp = fc.keyframe_points
        n = len(kp)
        if not n:
            continue
        chosen = np.empty(n, dtype=bool)
        kp.foreach_get("select_control_point", chosen)
        if chosen.any():
            co = np.empty(2 * n, dtype=np.float32)
            kp.foreach_get("co", co)
            found.setdefault(fc.data_path, []).append(co[0::2][chosen])
    return {path: np.unique(np.concatenate(parts)).astype(np.float64) for path, parts in found.items()}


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


def rotation_channel(mode: str) -> str:
    """The rotation property a pose bone's rotation mode reads (rotation_quaternion, _axis_angle or _euler)."""
    return _rotation_mode_channel(mode)


def bone_of_path(data_path: str) -> tuple[str | None, str | None]:
    """(bone name, property) of a `pose.bones["..."].prop` path, unescaped as Blender escapes names (any name a bone
    may have: quotes, backslashes, dots, brackets, spaces, unicode); (None, None) for other paths."""
    match = _BONE_PATH.match(data_path)
    if match is None:
        return None, None
    return bpy.utils.unescape_identifier(match.group(1)), match.group(2)


def bone_path(bone: str, prop: str) -> str:
    """The data path of a bone's property, escaped as Blender writes it."""
    return f'pose.bones["{bpy.utils.escape_identifier(bone)}"].{prop}'


def _listed(names: list[str], limit: int = 4) -> str:
    return ", ".join(names[:limit]) + (f" and {len(names) - limit} more" if len(names) > limit else "")


def read(obj, *, skip_unusable: bool = False, bones=None) -> Mapping:
    """Read the armature's assigned action. Raises MappingError (nothing changed) on bad input.

    `bones` is the edit set (None: every bone). Only curves of bones in it may stop the edit (missing bones,
    inactive rotation modes, NaN keys); other bones' unusable curves are left out of the representation, and so
    left alone. Locked or muted curves are always left out (a note says so when they are in the edit set)."""
    action, cb = channelbag_of(obj)
    skeleton = read_skeleton(obj)
    pose_bones = obj.pose.bones
    grouped: dict[str, list] = {}
    curves: dict[tuple[str, int], object] = {}
    unusable: list[str] = []
    locked: list[str] = []
    muted: list[str] = []
    for fc in cb.fcurves:
        curves[(fc.data_path, fc.array_index)] = fc
        grouped.setdefault(fc.data_path, []).append(fc)
    warnings = []
    tracks: list[Track] = []
    for data_path, fcs in grouped.items():
        bone, channel = bone_of_path(data_path)
        mode = None
        in_edit = bones is None or (bone is not None and bone in bones)
        if bone is not None:
            pb = pose_bones.get(bone)
            if pb is None:
                if in_edit:
                    unusable.append(f"{data_path} (no bone '{bone}')")
                continue
            if channel in ROTATION_CHANNELS:
                mode = pb.rotation_mode
                if _rotation_mode_channel(mode) != channel:
                    if in_edit:
                        unusable.append(f"{data_path} (bone '{bone}' rotates in {mode} mode, so these keys do "
                                        "nothing)")
                    continue
            elif channel not in TRANSFORM_CHANNELS:
                channel = None
        fcs = sorted(fcs, key=lambda f: f.array_index)
        if any(f.lock or f.mute for f in fcs):
            if in_edit:
                name = f"{bone}.{channel}" if bone is not None and channel is not None else data_path
                (locked if any(f.lock for f in fcs) else muted).append(name)
            continue
        dof = Dof(len(tracks), data_path, tuple(f.array_index for f in fcs), bone, channel, mode)
        track = _aligned_track(dof, fcs)  # the usual case, in bulk
        if track is not None:
            tracks.append(track)
            continue
        keys = [_read_keys(fc, lazy=True) for fc in fcs]
        if any("easing" in k for k in keys):  # read for all components, or the track holds none of it
            for fc, k in zip(fcs, keys):
                if "easing" not in k:
                    k["easing"] = np.empty(len(fc.keyframe_points), dtype=np.int32)
                    fc.keyframe_points.foreach_get("easing", k["easing"])
        bad = [fc for fc, k in zip(fcs, keys) if not (np.isfinite(k["co"]).all() and np.isfinite(
            k["handle_left"]).all() and np.isfinite(k["handle_right"]).all())]
        if bad:
            if not in_edit:
                continue
            raise MappingError(f"F-curve {bad[0].data_path}[{bad[0].array_index}] has NaN or infinite keys or "
                               "handles; fix or delete those keys first")
        if any(len(k["co"]) == 0 for k in keys):
            warnings.append(f"{data_path}: an F-curve without keys was left alone")
            continue
        tracks.append(_track_from_keys(dof, fcs, keys))
    if unusable and not skip_unusable:
        shown = "; ".join(unusable[:4]) + (f"; and {len(unusable) - 4} more" if len(unusable) > 4 else "")
        raise MappingError(f"Action '{action.name}' has F-curves that cannot be edited: {shown}. Delete them, fix "
                           "the rotation mode, or enable 'Skip Unusable Channels'")
    warnings += [f"skipped {u}" for u in unusable]
    notes = []
    if locked:
        notes.append(f"locked F-curves left alone: {_listed(locked)}")
    if muted:
        notes.append(f"muted F-curves left alone: {_listed(muted)}")
    if not tracks:
        raise MappingError(f"Action '{action.name}' has no keys to edit" + (f" ({'; '.join(notes)})" if notes else ""))
    fps = obj.users_scene[0].render.fps / obj.users_scene[0].render.fps_base if obj.users_scene else 24.0
    rep = UnderlyingRepresentation(skeleton, tracks, fps, read_limits(obj))
    markers = {float(m.frame): m.name for m in action.pose_markers}
    mapping = Mapping(obj, action, cb, rep, curves, markers, warnings, notes)
    _read_tension(mapping)
    return mapping


def _aligned_track(dof: Dof, fcs: list) -> Track | None:
    """The track of curves keyed on the same frames, read straight into its arrays (what `_read_keys` and
    `_track_from_keys` make of them, to the bit); None for anything else (keys on different frames, no keys, NaN),
    which the general path reads and reports."""
    n = len(fcs[0].keyframe_points)
    if n == 0 or any(len(fc.keyframe_points) != n for fc in fcs[1:]):
        return None
    c = len(fcs)
    floats = {name: np.empty((c, n, 2), dtype=np.float32) for name in _KEY_FLOATS}
    interpolation = np.empty((c, n), dtype=np.int32)
    for k, fc in enumerate(fcs):
        kp = fc.keyframe_points
        for name, buf in floats.items():
            kp.foreach_get(name, buf[k].ravel())
        kp.foreach_get("interpolation", interpolation[k])
    co, hl, hr = floats["co"], floats["handle_left"], floats["handle_right"]
    if not (np.isfinite(co).all() and np.isfinite(hl).all() and np.isfinite(hr).all()):
        return None
    if c > 1 and not (co[1:, :, 0] == co[0, :, 0]).all():
        return None
    easing = np.zeros((c, n), dtype=np.int32)
    unread = {"handle_left_type", "handle_right_type"}
    # Easing shapes only the easing interpolations: read for every curve of the track if any of them uses one
    # (a track's arrays are read for all its components or none).
    if (interpolation > 2).any():
        for k, fc in enumerate(fcs):
            fc.keyframe_points.foreach_get("easing", easing[k])
    else:
        unread.add("easing")
    zeros = np.zeros((n, c), np.int32)  # one placeholder for every array not read
    # Read-only, as nothing else holds them: the track shares them as the keys as read (copy on write)
    arrays = freeze(co[0, :, 0].astype(np.float64), np.ascontiguousarray(co[:, :, 1].T, dtype=np.float64),
                    np.ascontiguousarray(hl.transpose(1, 0, 2), dtype=np.float64),
                    np.ascontiguousarray(hr.transpose(1, 0, 2), dtype=np.float64),
                    np.ascontiguousarray(interpolation.T),
                    zeros if "easing" in unread else np.ascontiguousarray(easing.T), zeros, zeros)
    return Track(dof, *arrays, unread=frozenset(unread))


def _track_from_keys(dof: Dof, fcs: list, keys: list[dict]) -> Track:
    times = [k["co"][:, 0] for k in keys]
    aligned = all(len(t) == len(times[0]) and np.array_equal(t, times[0]) for t in times)
    if aligned:
        n = len(times[0])
        unread = frozenset(name for name in _KEY_INTS if any(name not in k for k in keys))
        ints = {name: np.zeros((n, len(keys)), np.int32) if name in unread else
                np.stack([k[name] for k in keys], axis=1) for name in _KEY_INTS}
        co = np.stack([k["co"] for k in keys], axis=1).astype(np.float64)  # (n, c, 2)
        return Track(dof, *freeze(co[:, 0, 0].copy(), co[:, :, 1].copy(),
                                  np.stack([k["handle_left"] for k in keys], axis=1).astype(np.float64),
                                  np.stack([k["handle_right"] for k in keys], axis=1).astype(np.float64),
                                  ints["interpolation"], ints["easing"], ints["handle_left_type"],
                                  ints["handle_right_type"]), unread=unread)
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
    stored = tension_entries(mapping.action, mapping.slot)
    for track in mapping.representation.tracks:
        entry = stored.get(track.dof.data_path)
        if entry is None:
            continue
        frames = np.asarray(entry.get("frames", []), dtype=np.float64)
        values = np.asarray(entry.get("values", []), dtype=np.float64)
        idx = np.clip(np.searchsorted(track.times, frames - 1e-3), 0, len(track.times) - 1)
        hit = np.abs(track.times[idx] - frames) <= 1e-3
        track.tension[idx[hit]] = values[hit]
    mapping._tension_read = _tension_of_tracks(mapping.representation.tracks)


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


def changed_keys(before: dict, after: dict) -> tuple[int, set[str]]:
    """How many keys differ between two `key_table`s (a curve with another key count counts its larger count;
    curves added or removed count all their keys), and the bones whose curves changed."""
    count, bones = 0, set()
    for key in set(before) | set(after):
        a, b = before.get(key), after.get(key)
        if a is not None and b is not None and a.shape == b.shape:
            n = int(np.count_nonzero(np.any(~((a == b) | (np.isnan(a) & np.isnan(b))), axis=1)))
        else:
            n = max(len(a) if a is not None else 0, len(b) if b is not None else 0)
        if n:
            count += n
            bones.add(bone_of_path(key[0])[0] or key[0])
    return count, bones
