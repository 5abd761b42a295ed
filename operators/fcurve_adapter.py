# SPDX-License-Identifier: GPL-3.0-or-later
"""The one place that touches F-curves: Blender action (slot + channelbag) <-> underlying representation.

Reading groups each bone's channel F-curves into one DOF track (a quaternion's four curves are one rotational joint)
with bulk `foreach_get`; writing puts back only the tracks an edit changed, with bulk `foreach_set`, so curves nobody
touched are never rewritten and an unedited round trip is exact to the bit. Locked and muted F-curves are never
written, and only the bones being edited may stop an edit (curves of other bones are left alone, bit-identical).

What the action keeps as ID properties (issue 10's edit stack will convert these):
- `aesthetic_tension`: tension, which F-curves cannot hold, per slot: `{"slot:<slot.handle>": {data_path: {"frames":
  [...], "values": [...]}}}`, one value per key that ends a transition element, keyed by that key's frame (as float32,
  the frame Blender stores), so it travels with the keys when an edit retimes them. Entries keyed by a data path at
  the top level are the older, slot-less format: they are read for any slot that has none of its own.
- `aesthetic_structure`: per slot, the pose structure recorded by the last edit (JSON text), see `read_structure`.
- The kept originals, per action and slot: see `operators/originals.py`.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field

import bpy
import numpy as np
from bpy_extras import anim_utils

from ..aesthetic_edits import curves
from ..aesthetic_edits.representation import JointLimit, UnderlyingRepresentation
from ..aesthetic_edits.skeleton import Skeleton
from ..aesthetic_edits.tracks import EULER_ORDERS, ROTATION_CHANNELS, TRANSFORM_CHANNELS, Dof, Track
from . import compat

_BONE_PATH = re.compile(r'^pose\.bones\["((?:[^"\\]|\\.)*)"\]\.(\w+)$')  # names escaped as Blender escapes them
_FLOAT32_MAX = float(np.finfo(np.float32).max)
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
    zeros = np.zeros((n, c), np.int32)  # one read-only placeholder for every array not read (copy on write)
    zeros.flags.writeable = False
    return Track(dof, co[0, :, 0].astype(np.float64), np.ascontiguousarray(co[:, :, 1].T, dtype=np.float64),
                 np.ascontiguousarray(hl.transpose(1, 0, 2), dtype=np.float64),
                 np.ascontiguousarray(hr.transpose(1, 0, 2), dtype=np.float64),
                 np.ascontiguousarray(interpolation.T),
                 zeros if "easing" in unread else np.ascontiguousarray(easing.T), zeros, zeros,
                 unread=frozenset(unread))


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


def _slot_key(slot) -> str:
    return f"slot:{slot.handle}"


def tension_entries(action, slot) -> dict:
    """The stored tension of one slot of the action: {data_path: {"frames": [...], "values": [...]}}."""
    stored = action.get(TENSION_PROP)
    if stored is None:
        return {}
    stored = stored.to_dict() if hasattr(stored, "to_dict") else dict(stored)
    own = stored.get(_slot_key(slot))
    if own is not None:
        return own
    return {k: v for k, v in stored.items() if not k.startswith("slot:")}  # the older, slot-less format


def set_tension_entries(action, slot, entries: dict) -> None:
    """Replace one slot's stored tension (other slots' are kept; the old slot-less entries go once this slot has
    its own and no other slot could still be reading them)."""
    stored = action.get(TENSION_PROP)
    data = (stored.to_dict() if hasattr(stored, "to_dict") else dict(stored)) if stored is not None else {}
    if len(action.slots) <= 1:
        data = {k: v for k, v in data.items() if k.startswith("slot:")}
    if entries:
        data[_slot_key(slot)] = entries
    else:
        data.pop(_slot_key(slot), None)
    if data:
        action[TENSION_PROP] = data
    elif TENSION_PROP in action:
        del action[TENSION_PROP]


def _tension_of_tracks(tracks) -> dict:
    """What is stored for the tracks' tension: each set value keyed by the frame (float32, as Blender keeps it) of
    the key that ends its transition element."""
    out = {}
    for track in tracks:
        keep = ~np.isnan(track.tension)
        if keep.any():
            frames = track.times[keep].astype(np.float32).astype(np.float64)
            out[track.dof.data_path] = {"frames": frames.tolist(), "values": track.tension[keep].tolist()}
    return out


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


# -- writing ---------------------------------------------------------------------------------------------------
def check_writable(tracks) -> None:
    """Refuse (ValueError, nothing written) keys Blender cannot store: NaN, infinite, or beyond float32 (3.4e38) in
    a time, value or handle of any of the tracks."""
    for track in tracks:
        for name in ("times", "values", "handle_left", "handle_right"):
            array = getattr(track, name)
            if not (np.isfinite(array).all() and (np.abs(array) <= _FLOAT32_MAX).all()):
                what = {"times": "key times", "values": "key values", "handle_left": "left handles",
                        "handle_right": "right handles"}[name]
                raise ValueError(f"the edit produced invalid {what} on {track.dof.name} (NaN, infinite or too large "
                                 "for Blender to store); nothing was changed")


def write(mapping: Mapping, *, force: bool = False) -> list[str]:
    """Write back the tracks whose keys changed (all tracks with force). Returns the data paths written.

    Raises ValueError, before writing anything, if a changed track holds keys Blender cannot store."""
    tracks = mapping.representation.tracks
    changes = [track.changed_fields() for track in tracks]
    check_writable([t for t, changed in zip(tracks, changes) if changed])
    written = []
    for track, changed in zip(tracks, changes):
        # A resampled track's keys are not its curves' keys: it is written only when an edit changed it.
        if changed or (force and not track.resampled):
            _write_components(mapping, track, changed)
            written.append(track.dof.data_path)
    _write_tension(mapping)
    return written


def _write_components(mapping: Mapping, track: Track, changed: set[str]) -> None:
    """Write a track's curves (`_write_curve` for each), the key arrays of all its components made at once."""
    path = track.dof.data_path
    keys = [(path, index) for index in track.dof.components]
    fcs = [mapping.curves[key] for key in keys]
    mapping._written.update(keys)
    n = len(track.times)
    if not changed or track.resampled or any(len(fc.keyframe_points) != n for fc in fcs):
        for c, (key, fc) in enumerate(zip(keys, fcs)):
            _write_curve(fc, track, c, changed, bool(changed) and _handles_recomputed(mapping, key, fc, track, c))
        return
    auto = [_handles_recomputed(mapping, key, fc, track, c) for c, (key, fc) in enumerate(zip(keys, fcs))]
    new: dict[str, np.ndarray] = {}  # name -> (components, n, ...) arrays, each component's rows contiguous
    for name, fields in _FIELD_OF.items():
        if name in track.unread or not changed.intersection(fields):
            continue
        if name == "co":
            co = np.empty((len(fcs), n, 2), dtype=np.float32)
            co[:, :, 0] = track.times
            co[:, :, 1] = track.values.T
            new[name] = co
        elif name in ("handle_left", "handle_right"):
            if all(auto):
                continue  # update() below computes them from the keys alone, whatever was written
            new[name] = np.ascontiguousarray(getattr(track, name).transpose(1, 0, 2), dtype=np.float32)
        else:
            new[name] = np.ascontiguousarray(getattr(track, name).T, dtype=np.int32)
    for c, fc in enumerate(fcs):
        kp = fc.keyframe_points
        for name, arrays in new.items():
            if not (auto[c] and name in ("handle_left", "handle_right")):
                kp.foreach_set(name, arrays[c].ravel())
        fc.update()
    if "co" in new:
        _restore_untouched_handles_of(fcs, track, new, _as_read(mapping, track))


def _as_read(mapping: Mapping, track: Track) -> dict[str, np.ndarray]:
    """The track's co and handles as read (its `_original`), as Blender stores them: (components, n, 2) float32,
    made once per mapping (a live edit writes the same tracks again and again)."""
    kept = mapping._as_read.get(track.dof.data_path)
    if kept is not None and kept[0] is track._original:
        return kept[1]
    o_times, o_values, o_hl, o_hr = track._original[:4]
    co = np.empty((o_values.shape[1], len(o_times), 2), dtype=np.float32)
    co[:, :, 0] = o_times
    co[:, :, 1] = o_values.T
    arrays = {"co": co, "handle_left": np.ascontiguousarray(o_hl.transpose(1, 0, 2), dtype=np.float32),
              "handle_right": np.ascontiguousarray(o_hr.transpose(1, 0, 2), dtype=np.float32)}
    mapping._as_read[track.dof.data_path] = (track._original, arrays)
    return arrays


def _restore_untouched_handles_of(fcs: list, track: Track, new: dict, as_read: dict) -> None:
    """`_restore_untouched_handles` for all of a track's components at once."""
    same = np.all(new["co"] == as_read["co"], axis=2)
    steady = same.copy()
    steady[:, 1:] &= same[:, :-1]
    steady[:, :-1] &= same[:, 1:]
    if not steady.any():
        return
    for name in ("handle_left", "handle_right"):
        old = as_read[name]
        wrote = new[name] if name in new else np.ascontiguousarray(getattr(track, name).transpose(1, 0, 2),
                                                                   dtype=np.float32)
        keep = steady & np.all(wrote == old, axis=2)
        for c in np.flatnonzero(keep.any(axis=1)):
            kp = fcs[c].keyframe_points
            now = np.empty(2 * len(keep[c]), dtype=np.float32)
            kp.foreach_get(name, now)
            now = now.reshape(-1, 2)
            now[keep[c]] = old[c][keep[c]]
            kp.foreach_set(name, now.ravel())


_FIELD_OF = {"co": ("times", "values"), "handle_left": ("handle_left",), "handle_right": ("handle_right",),
             "interpolation": ("interpolation",), "easing": ("easing",), "handle_left_type": ("handle_left_type",),
             "handle_right_type": ("handle_right_type",)}


def _write_curve(fc, track: Track, c: int, changed: set[str], auto_handles: bool = False) -> None:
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
    skip_handles = not verbatim and auto_handles
    for name, fields in _FIELD_OF.items():
        if name in track.unread or not (verbatim or resized or changed & set(fields)):
            continue
        if skip_handles and name in ("handle_left", "handle_right"):
            continue  # update() below computes them from the keys alone, whatever was written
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


_RECOMPUTED_HANDLES = np.zeros(8, dtype=bool)
_RECOMPUTED_HANDLES[[1, 2, 4]] = True  # AUTO, VECTOR, AUTO_CLAMPED (their foreach values)


def _handles_recomputed(mapping: Mapping, key: tuple[str, int], fc, track: Track, c: int) -> bool:
    """Are all of this curve's handles ones `update()` computes from the keys' co alone (auto, auto clamped or
    vector on both sides)? Then writing them before `update()` changes no bit of the result. The handle types are
    read once per mapping when the read left them out (writes keep them: new keys take their source key's types)."""
    if "handle_left_type" not in track.unread and "handle_right_type" not in track.unread:
        return bool(_RECOMPUTED_HANDLES[np.clip(track.handle_left_type[:, c], 0, 7)].all()
                    and _RECOMPUTED_HANDLES[np.clip(track.handle_right_type[:, c], 0, 7)].all())
    known = mapping._auto_handles.get(key)
    if known is None:
        kp = fc.keyframe_points
        buf = np.empty(len(kp), dtype=np.int32)
        known = True
        for name in ("handle_left_type", "handle_right_type"):
            kp.foreach_get(name, buf)
            known = known and bool(_RECOMPUTED_HANDLES[np.clip(buf, 0, 7)].all())
        mapping._auto_handles[key] = known
    return known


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
        wrote = new[name] if name in new else getattr(track, name)[:, c].astype(np.float32)
        keep = steady & np.all(wrote == old, axis=1)
        if not keep.any():
            continue
        now = np.empty(2 * len(keep), dtype=np.float32)
        kp.foreach_get(name, now)
        now = now.reshape(-1, 2)
        now[keep] = old[keep]
        kp.foreach_set(name, now.ravel())


def write_track(mapping: Mapping, track: Track, fields: set[str]) -> None:
    """Write one track's curves: the named key arrays (`Track._FIELDS` names) from the track, as `write` does for
    the arrays an edit changed. A live edit names also the arrays its previous update wrote, so they go back to
    what the track holds now (see operators/live.py)."""
    _write_components(mapping, track, set(fields))


_SELECT = ("select_control_point", "select_left_handle", "select_right_handle")


def curve_keys(fc, arrays: list[np.ndarray] | None = None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Every key array of a curve (as `fingerprint` reads them) and the keys' selection, to put back with
    `set_curve_keys` exactly. `arrays`: the key arrays if just read (by `fingerprint`), only the selection is read."""
    kp = fc.keyframe_points
    selection = []
    for name in _SELECT:
        buf = np.empty(len(kp), dtype=bool)
        kp.foreach_get(name, buf)
        selection.append(buf)
    return (arrays if arrays is not None and len(arrays[0]) == 2 * len(kp) else _all_keys(fc)), selection


def set_selection(fc, selection: list[np.ndarray]) -> bool:
    """Put back the keys' selection read with `curve_keys` (its second part), if the curve has as many keys."""
    kp = fc.keyframe_points
    if any(len(buf) != len(kp) for buf in selection):
        return False
    for name, buf in zip(_SELECT, selection):
        kp.foreach_set(name, buf)
    return True


def set_curve_keys(fc, state: tuple[list[np.ndarray], list[np.ndarray]]) -> None:
    """Put back keys read with `curve_keys`, to the bit (no `update()`: the arrays are what Blender had)."""
    arrays, selection = state
    n = len(arrays[0]) // 2
    kp = fc.keyframe_points
    if len(kp) != n:
        kp.clear()
        kp.add(n)
    names = list(_KEY_FLOATS) + list(_KEY_INTS) + [k for k, _ in _KEY_EXTRA]
    for name, buf in zip(names, arrays):
        kp.foreach_set(name, buf)
    for name, buf in zip(_SELECT, selection):
        kp.foreach_set(name, buf)


def write_tension(mapping: Mapping) -> None:
    """Store the tracks' tension if it changed since it was read or last stored (see `write`)."""
    _write_tension(mapping)


def _write_tension(mapping: Mapping) -> None:
    """Store the tension again when its values or the frames of its keys changed (a succession moves them)."""
    now = _tension_of_tracks(mapping.representation.tracks)
    if now == mapping._tension_read:
        return
    read = {t.dof.data_path for t in mapping.representation.tracks}
    kept = {path: entry for path, entry in tension_entries(mapping.action, mapping.slot).items()
            if path not in read}  # curves left out of this read (locked, muted, other bones) keep what they had
    set_tension_entries(mapping.action, mapping.slot, {**kept, **now})
    mapping._tension_read = now


def _structures(action) -> dict:
    """Every slot's recorded structure, {"slot:<handle>": structure}; the older single record is under "*"."""
    text = action.get(STRUCTURE_PROP)
    if not isinstance(text, str):
        return {}
    try:
        data = json.loads(text)
    except ValueError:
        return {}
    if not isinstance(data, dict):
        return {}
    if "slots" in data and isinstance(data["slots"], dict):
        return dict(data["slots"])
    return {"*": data} if "version" in data else {}


def read_structure(action, slot=None) -> dict | None:
    """The pose structure an earlier edit recorded for this slot of the action (None if there is none or it is
    unreadable). Without a slot: the record of the action's only recorded slot. A record from before structures
    were kept per slot is read for any slot (it is checked against the keys before it is used)."""
    records = _structures(action)
    if slot is not None:
        return records.get(_slot_key(slot), records.get("*"))
    return next(iter(records.values())) if len(records) == 1 else None


def write_structure(action, structure: dict | None, slot=None) -> None:
    """Record (or with None, forget) the pose structure of one slot, leaving the other slots' records alone."""
    records = {k: v for k, v in _structures(action).items() if k != "*"}
    key = _slot_key(slot) if slot is not None else "*"
    if structure is None:
        records.pop(key, None)
    else:
        records[key] = structure
    if records:
        action[STRUCTURE_PROP] = json.dumps({"slots": records}, separators=(",", ":"))
    elif STRUCTURE_PROP in action:
        del action[STRUCTURE_PROP]


# -- whole channelbags: fingerprints and exact copies (for the kept originals) ------------------------------------
def channelbag_for_slot(action, slot):
    """The channelbag of `action` for the slot with `slot`'s handle (a copied action keeps its slots' handles),
    else with its identifier, else None."""
    for candidate in action.slots:
        if candidate.handle == slot.handle:
            return anim_utils.action_get_channelbag_for_slot(action, candidate)
    for candidate in action.slots:
        if candidate.identifier == slot.identifier:
            return anim_utils.action_get_channelbag_for_slot(action, candidate)
    return None


def _all_keys(fc) -> list[np.ndarray]:
    kp = fc.keyframe_points
    n = len(kp)
    out = []
    for name, dtype, width in ([(k, np.float32, 2) for k in _KEY_FLOATS] + [(k, np.int32, 1) for k in _KEY_INTS]
                               + [(k, d, 1) for k, d in _KEY_EXTRA]):
        buf = np.empty(width * n, dtype=dtype)
        kp.foreach_get(name, buf)
        out.append(buf)
    return out


_KEEP_BYTES = 64 * 2 ** 20  # at most this many bytes of key arrays kept between an edit's two fingerprints


def fingerprint(cb, keep: dict | None = None, known: dict | None = None, stale=frozenset(), path_of=None) -> str:
    """A digest of every key of every F-curve of a channelbag (paths, indices, every key array, extrapolation),
    read in bulk: equal fingerprints mean the keys are the same to the bit.

    `keep`, if given, is filled with each curve's key arrays, {(data_path, index): arrays}; `known` gives arrays
    read by an earlier call for curves that have not been written since (all but those in `stale`), so they are not
    read again (an edit fingerprints before and after its write: the second pass reads only the written curves).
    At most `_KEEP_BYTES` are kept (about 1.5 M keys), so a huge action does not hold a second copy of its keys.
    `path_of`, if given, maps each curve's data path to the one digested (the keys as they were before bones were
    renamed)."""
    digest = hashlib.blake2b(digest_size=16)
    if cb is None:
        return ""
    kept = 0
    for fc in cb.fcurves:
        n = len(fc.keyframe_points)
        key = (fc.data_path, fc.array_index)
        arrays = known.get(key) if known is not None and key not in stale else None
        if arrays is None or len(arrays[0]) != 2 * n:
            arrays = _all_keys(fc)
        if keep is not None and kept < _KEEP_BYTES:  # bounded: huge actions read again rather than double up
            keep[key] = arrays
            kept += sum(a.nbytes for a in arrays)
        path = fc.data_path if path_of is None else path_of(fc.data_path)
        digest.update(f"{path}\0{fc.array_index}\0{fc.extrapolation}\0{n}\0".encode())
        for buf in arrays:
            digest.update(buf)  # (contiguous: its bytes as they are, no copy)
    return digest.hexdigest()


def copy_channelbag(src, dst) -> None:
    """Make `dst`'s F-curves exactly `src`'s: the same curves (missing ones made, extra ones removed), keys to the
    bit, extrapolation. Curves that are already equal are not rewritten."""
    wanted = {(f.data_path, f.array_index): f for f in src.fcurves}
    for fc in [f for f in dst.fcurves if (f.data_path, f.array_index) not in wanted]:
        dst.fcurves.remove(fc)
    have = {(f.data_path, f.array_index): f for f in dst.fcurves}
    for key, fc in wanted.items():
        target = have.get(key)
        if target is None:
            target = compat.new_fcurve(dst, fc.data_path, fc.array_index, fc.group.name if fc.group else "")
        target.extrapolation = fc.extrapolation
        source = _all_keys(fc)
        if len(target.keyframe_points) == len(fc.keyframe_points) and _holds(target, source):
            continue
        _copy_keys(fc, target, source)


def _holds(fc, arrays: list[np.ndarray]) -> bool:
    """Does the curve hold exactly these key arrays (`_all_keys`' order)? Read one array at a time, the co first:
    a curve that differs is usually told by its first."""
    kp = fc.keyframe_points
    fields = [k for k in _KEY_FLOATS] + [k for k in _KEY_INTS] + [k for k, _ in _KEY_EXTRA]
    for name, want in zip(fields, arrays):
        buf = np.empty_like(want)
        kp.foreach_get(name, buf)
        if not np.array_equal(buf.view(np.uint8), want.view(np.uint8)):
            return False
    return True


def _copy_keys(src, dst, arrays: list[np.ndarray]) -> None:
    n = len(src.keyframe_points)
    d = dst.keyframe_points
    d.clear()
    d.add(n)
    names = list(_KEY_FLOATS) + list(_KEY_INTS) + [k for k, _ in _KEY_EXTRA]
    for name, buf in zip(names, arrays):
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


# -- baked samples (the simulate pass) -------------------------------------------------------------------------
_LINEAR = 1  # KeyframePoint.interpolation enum value of 'LINEAR'


def write_samples(channelbag, data_path: str, frames: list[np.ndarray], values: list[np.ndarray],
                  group_name: str = "") -> None:
    """Make the curves of `data_path` these samples over their frames: curve `c` gets keys at `frames[c]` with
    `values[c]`, linear, handles on the keys; its keys before and after those frames are kept exactly (a bake of
    part of the action leaves the rest), and its F-curve modifiers are removed (the samples are the motion as
    played: a Noise modifier would add its noise a second time). Curves of the path are made if missing, in the
    named group. Bulk foreach_set."""
    names = list(_KEY_FLOATS) + list(_KEY_INTS) + [k for k, _ in _KEY_EXTRA]
    widths = [2] * len(_KEY_FLOATS) + [1] * (len(_KEY_INTS) + len(_KEY_EXTRA))
    have = {f.array_index: f for f in channelbag.fcurves if f.data_path == data_path}
    for c, (f, v) in enumerate(zip(frames, values)):
        fc = have.get(c)
        if fc is None:
            fc = compat.new_fcurve(channelbag, data_path, c, group_name)
        for modifier in list(fc.modifiers):
            fc.modifiers.remove(modifier)
        f = np.asarray(f, dtype=np.float64)
        n = len(f)
        old = _all_keys(fc)
        times = old[0][0::2]
        outside = (times < f[0] - 1e-4) | (times > f[-1] + 1e-4) if n else np.ones(len(times), dtype=bool)
        co = np.empty(2 * n, dtype=np.float32)
        co[0::2] = f
        co[1::2] = v
        fresh = [co, co, co, np.full(n, _LINEAR, np.int32), np.zeros(n, np.int32), np.zeros(n, np.int32),
                 np.zeros(n, np.int32), np.zeros(n, np.int32), np.zeros(n, np.float32), np.zeros(n, np.float32),
                 np.zeros(n, np.float32)]
        before, after = outside & (times < (f[0] if n else np.inf)), outside & (times > (f[-1] if n else -np.inf))
        kp = fc.keyframe_points
        kp.clear()
        kp.add(int(before.sum()) + n + int(after.sum()))
        for name, width, was, new in zip(names, widths, old, fresh):
            if width == 2:
                was = was.reshape(-1, 2)
                joined = np.concatenate([was[before], new.reshape(-1, 2), was[after]]).ravel()
            else:
                joined = np.concatenate([was[before], new, was[after]])
            kp.foreach_set(name, np.ascontiguousarray(joined, dtype=was.dtype))
        fc.update()

def key_table(cb) -> dict[tuple[str, int], np.ndarray]:
    """Every F-curve of a channelbag by (data path, index): each key's every field as `fingerprint` reads them
    (frame, value, handles, interpolation, easing, handle types, ...) as one (keys, fields) float64 array, read in
    bulk; what a batch report compares to count the keys an edit changed."""
    out = {}
    for fc in cb.fcurves:
        n = len(fc.keyframe_points)
        columns = [a.astype(np.float64).reshape(n, -1) for a in _all_keys(fc)]
        out[(fc.data_path, fc.array_index)] = np.hstack(columns) if n else np.empty((0, 0))
    return out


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
