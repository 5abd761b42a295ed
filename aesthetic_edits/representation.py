# SPDX-License-Identifier: GPL-3.0-or-later
"""The underlying representation (paper, section 4.1 and Figure 2) and the movement script over it.

`UnderlyingRepresentation` is what the Blender mapping produces from one armature and action: the skeleton, one track
per DOF, the frame rate, and the rig's joint limits. `build_action` lays the paper's hierarchy over it: poses from key
columns (or, for dense motion, from key poses found within a tolerance), cycles from pose markers named `cycle...`,
pose names from the other pose markers. A `Script` holds one or more such actions; edits are applied to a script.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import keyposes, memo
from . import rotations as rot
from .hierarchy import POSE_TIME_TOLERANCE, Action, Loop
from .skeleton import Skeleton
from .tracks import Track

HOLD_FRACTION = 0.125
DEFAULT_POSE_WINDOW = 2.0  # frames: on keyed motion, key columns this close are one pose
LOOP_MODES = ("AUTO", "ON", "OFF")


@dataclass(frozen=True)
class JointLimit:
    """A rotation range from the rig (Limit Rotation constraint or IK limits), Euler angles in radians."""

    order: str
    minimum: tuple[float, float, float]
    maximum: tuple[float, float, float]
    use: tuple[bool, bool, bool]


@dataclass
class UnderlyingRepresentation:
    skeleton: Skeleton
    tracks: list[Track]
    fps: float = 24.0
    limits: dict[str, JointLimit] = field(default_factory=dict)

    def track_for(self, bone: str, channel: str) -> Track | None:
        for track in self.tracks:
            if track.dof.bone == bone and track.dof.channel == channel:
                return track
        return None

    def rotation_track(self, bone: str) -> Track | None:
        """The bone's rotation track in its own rotation mode, if all of its components are animated."""
        for track in self.tracks:
            if track.dof.bone == bone and track.dof.is_whole_rotation:
                expected = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
                    track.dof.rotation_mode, "rotation_euler")
                if track.dof.channel == expected:
                    return track
        return None

    def animated_bones(self) -> list[str]:
        seen: list[str] = []
        for track in self.tracks:
            if track.dof.bone is not None and track.dof.bone not in seen:
                seen.append(track.dof.bone)
        return seen


def _cluster(times: np.ndarray, window: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Key columns grouped into poses: (pose times, pose starts). Columns within `window` frames of a pose's first
    column are that pose (its time is its last column, when all of its transitions have ended)."""
    times = np.sort(times)
    if len(times) == 0:
        return times, times
    if window <= POSE_TIME_TOLERANCE:
        keep = np.concatenate([[True], np.diff(times) > POSE_TIME_TOLERANCE])
        return times[keep], times[keep]
    starts, lasts = [float(times[0])], [float(times[0])]
    for t in times[1:]:
        if t - starts[-1] <= window + POSE_TIME_TOLERANCE:
            lasts[-1] = float(t)
        else:
            starts.append(float(t))
            lasts.append(float(t))
    return np.array(lasts), np.array(starts)


def _size(representation: UnderlyingRepresentation) -> float:
    """The character's size (its rest pose's largest extent): locations count relative to it."""
    heads = representation.skeleton.rest[:, :3, 3]
    return float(np.ptp(heads, axis=0).max()) if len(heads) > 1 else 1.0


def build_action(name: str, representation: UnderlyingRepresentation, markers: dict[float, str] | None = None, *,
                 key_poses: str = "AUTO", tolerance: float = keyposes.DEFAULT_TOLERANCE,
                 script_properties: dict | None = None, structure: dict | None = None,
                 pose_window: float = DEFAULT_POSE_WINDOW, loop: str = "AUTO",
                 loop_range: tuple[float, float] | None = None, loop_reason: str | None = None) -> Action:
    """Lay actions > cycles > poses > transition elements over the tracks.

    key_poses: 'KEYS' (every key column is a pose), 'DETECT' (find key poses within `tolerance`), or 'AUTO'
    (detect on dense tracks only). On keyed (sparse) motion, key columns within `pose_window` frames are one pose.
    Markers named `cycle...` start cycles; any other marker names the pose at its frames.
    A `structure` recorded by `recorded_structure` after earlier edits is used instead when it still fits the keys
    and was found with the same options, so poses keep their numbers and labels across edits.
    loop: 'ON' (the action loops over `loop_range`, or its keys' range), 'OFF', or 'AUTO' (it loops when its first
    and last poses are equal within `tolerance`); see `find_loop`.
    """
    if loop not in LOOP_MODES:
        raise ValueError(f"loop must be one of {', '.join(LOOP_MODES)}, not {loop!r}")
    if not np.isfinite(pose_window) or pose_window < 0:
        raise ValueError(f"the pose window must be a finite number of frames, at least 0, not {pose_window}")
    action = _build(name, representation, markers, key_poses, tolerance, script_properties, structure, pose_window)
    action.loop = _found_loop(action, loop, tolerance, loop_range, loop_reason)
    return action


def _found_loop(action: Action, mode: str, tolerance: float, loop_range, reason) -> Loop | None:
    """`find_loop`, kept for the session while every track holds its keys as read (read-only, known by identity):
    a live edit lays the same keys out on each update, so the loop and its seams are found once."""
    tracks = action.tracks
    rep = getattr(action, "representation", None)
    if not memo.active() or rep is None or any(t.times.flags.writeable or t.values.flags.writeable
                                                  for t in tracks):
        return find_loop(action, mode, tolerance, loop_range, reason)
    shelf = memo.shelf("loop found")
    held = (rep.skeleton, len(action.poses), [(t.dof, t.times, t.values) for t in tracks])
    key = (mode, float(tolerance), None if loop_range is None else tuple(map(float, loop_range)), reason,
           id(rep.skeleton), len(action.poses), tuple((id(t.dof), id(t.times), id(t.values)) for t in tracks))
    kept = shelf.get(key)
    if kept is not None and kept[0][0] is held[0] and all(
            a is x and b is y and c is z for (a, b, c), (x, y, z) in zip(kept[0][2], held[2])):
        for track, seam in zip(tracks, kept[2]):
            track.seam = seam
        return kept[1]
    loop = find_loop(action, mode, tolerance, loop_range, reason)
    shelf[key] = (held, loop, [t.seam for t in tracks])  # (held: the ids stay theirs)
    return loop


def _build(name, representation, markers, key_poses, tolerance, script_properties, structure, pose_window):
    markers = markers or {}
    tracks = representation.tracks
    restored = _restore(name, representation, structure, key_poses, tolerance, script_properties, pose_window,
                        markers)
    if restored is not None:
        return restored
    # On dense curves a DOF holds where it stays within a fraction of the key-pose tolerance: slow drifts still
    # count as movement (and are delayed by a succession), only real stillness absorbs delays.
    hold_tolerance = tolerance * HOLD_FRACTION
    for track in tracks:
        track.dense = key_poses == "DETECT" or (key_poses == "AUTO" and keyposes.is_dense(track.times))
    dense = [t for t in tracks if t.dense]
    if dense:
        # Locations count relative to the character's size: moving one body height weighs like one radian.
        size = _size(representation)
        # Poses are told by rotations and by where the whole body goes (root locations), not by scale or by the
        # constant offsets mocap puts on every joint.
        animated = {t.dof.bone for t in tracks}
        signal = [t for t in dense if t.dof.is_rotation or (t.dof.channel == "location" and (
            t.dof.bone is None or representation.skeleton.parent(t.dof.bone) not in animated))]
        signal = [t for t in signal if np.ptp(t.values, axis=0).max() > 0] or dense
        pose_times = keyposes.find_pose_times(signal, tolerance, location_weight=1.0 / max(size, 1e-6))
        for track in dense:
            track.pose_keys = keyposes.match_keys(track.times, pose_times)
    for track in tracks:
        if not track.dense:
            track.pose_keys = np.arange(len(track.times))
    cycle_starts = [f for f, n in markers.items() if n.lower().startswith("cycle")]
    pose_names = {int(round(f * 1000)): n for f, n in markers.items() if not n.lower().startswith("cycle")}
    # Poses are where transitions end; a column where every DOF only holds is not a pose.
    ends = []
    for track in tracks:
        p = track.pose_keys
        if len(p) > 1:
            flat = track.segment_is_flat(hold_tolerance if track.dense else 0.0)
            ends.append(track.times[p[1:]][~flat])
    # On keyed motion an animator's overlaps (a joint arriving a frame or two after the others) are one pose;
    # dense motion has found its key poses already.
    window = 0.0 if dense else pose_window
    pose_times, pose_starts = _cluster(np.concatenate(ends), window) if ends else (np.zeros(0), np.zeros(0))
    action = Action(name, tracks, pose_times, pose_names=pose_names, cycle_starts=cycle_starts,
                    hold_tolerance=hold_tolerance, repeat_tolerance=max(1e-4, tolerance if dense else 1e-4),
                    script_properties=script_properties, pose_starts=pose_starts)
    action.representation = representation
    return action


def _marker_list(markers: dict[float, str] | None) -> list:
    return sorted([float(f), str(n)] for f, n in (markers or {}).items())


def recorded_structure(action: Action, key_poses: str, tolerance: float,
                       pose_window: float = DEFAULT_POSE_WINDOW, markers: dict[float, str] | None = None) -> dict:
    """The action's hierarchy as plain data, with the options and pose markers it was found with (see
    `build_action`): a record found with other options, or before markers were added, moved or renamed, is not
    reused."""
    return dict(version=1, key_poses=key_poses, tolerance=float(tolerance), pose_window=float(pose_window),
                markers=_marker_list(markers), **action.structure())


def _restore(name: str, representation: UnderlyingRepresentation, structure: dict | None, key_poses: str,
             tolerance: float, script_properties: dict | None, pose_window: float,
             markers: dict[float, str] | None = None) -> Action | None:
    """The recorded hierarchy, if every track still has the recorded pose keys; otherwise None (build afresh)."""
    if not structure or structure.get("version") != 1 or structure.get("key_poses") != key_poses or \
            abs(structure.get("tolerance", -1) - tolerance) > 1e-9 or \
            abs(structure.get("pose_window", -1) - pose_window) > 1e-9 or \
            structure.get("markers", []) != _marker_list(markers):
        return None
    recorded = structure.get("tracks", {})
    tracks = representation.tracks
    if set(recorded) != {t.dof.data_path for t in tracks}:
        return None
    arrays = _recorded_arrays(structure, recorded)
    shelf = memo.shelf("recorded structure fits") if memo.active() else {}
    found = []
    for track in tracks:
        frames, segments, dense = arrays[track.dof.data_path]
        times = track.as_keyed("times")  # (the keys as read, while the track holds them: known by identity)
        fit = shelf.get((id(frames), id(times)))
        if fit is None or fit[0] is not frames or fit[1] is not times:
            idx = np.clip(np.searchsorted(times, frames - POSE_TIME_TOLERANCE), 0, len(times) - 1)
            ok = not (len(frames) < 1 or np.any(np.abs(times[idx] - frames) > POSE_TIME_TOLERANCE) or
                      len(segments) != len(frames) - 1 or idx[0] != 0 or idx[-1] != len(times) - 1)
            fit = (frames, times, idx if ok else None)
            if memo.active() and not times.flags.writeable:  # only the keys as read stay as they are
                shelf[(id(frames), id(times))] = fit
        if fit[2] is None:
            return None
        found.append((fit[2].copy(), segments.copy(), dense))
    n_poses = len(structure["poses"])
    if any(len(seg) and seg.max() >= n_poses for _, seg, _ in found):
        return None
    for track, (idx, seg, dense) in zip(tracks, found):
        track.pose_keys, track.segment_pose, track.dense = idx, seg, dense
    poses = structure["poses"]
    action = Action(name, tracks, np.array([p["time"] for p in poses]), hold_tolerance=tolerance * HOLD_FRACTION,
                    script_properties=script_properties, structure=structure,
                    pose_starts=np.array([p.get("start", p["time"]) for p in poses]))
    action.representation = representation
    return action


def _recorded_arrays(structure: dict, recorded: dict) -> dict:
    """Each recorded track's pose-key frames and segment poses as arrays (kept with the structure object while a
    live session lays the same structure over each update's tracks)."""
    shelf = memo.shelf("recorded structure arrays") if memo.active() else {}
    kept = shelf.get(id(structure))
    if kept is not None and kept[0] is structure:
        return kept[1]
    arrays = {path: (np.asarray(entry["keys"], dtype=np.float64), np.asarray(entry["segments"], dtype=np.int64),
                     bool(entry.get("dense", False))) for path, entry in recorded.items()}
    if memo.active():
        shelf[id(structure)] = (structure, arrays)  # (held: its id stays its own)
    return arrays


def find_loop(action: Action, mode: str, tolerance: float, loop_range: tuple[float, float] | None = None,
              reason: str | None = None) -> Loop | None:
    """Does the action loop, and which DOFs are joined at its seam (`Track.seam`)?

    'OFF': never. 'ON': it loops over `loop_range` (the Blender layer passes a cyclic action's manual frame range)
    or else over its keys' range. 'AUTO': it loops when, on every DOF whose keys span that range (except the travel
    of the root's location, which a cycle repeats with an offset), the first and last poses are equal within the
    key-pose tolerance. A DOF is joined at the seam when its first and last keys sit on the loop's ends and are equal
    within the tolerance: its first and last pose are then one pose, between its last transition and its first.
    """
    tracks = action.tracks
    for track in tracks:
        track.seam = False
    if mode == "OFF" or not tracks:
        return None
    if loop_range is not None:
        start, end = float(loop_range[0]), float(loop_range[1])
    else:
        start, end = min(float(t.times[0]) for t in tracks), max(float(t.times[-1]) for t in tracks)
    if not end - start > POSE_TIME_TOLERANCE:
        return None
    rep = getattr(action, "representation", None)
    size = _size(rep) if rep is not None else 1.0
    animated = {t.dof.bone for t in tracks}
    ends = [t for t in tracks if len(t.times) >= 2 and abs(t.times[0] - start) <= POSE_TIME_TOLERANCE
            and abs(t.times[-1] - end) <= POSE_TIME_TOLERANCE]
    joined = _first_equals_last(ends, tolerance, size)
    spanning, closed = [], []
    for track, same in zip(ends, joined):
        travel = track.dof.channel == "location" and (
            track.dof.bone is None or rep is None or rep.skeleton.parent(track.dof.bone) not in animated)
        if not travel:
            spanning.append(same)
        if same:
            closed.append(track)
    declared = mode == "ON"
    if mode == "AUTO":
        moves = any(np.ptp(t.values, axis=0).max() > 0 for t in closed)
        if not spanning or not all(spanning) or not moves or len(action.poses) < 2:
            return None
        reason = reason or "its first and last poses are equal"
    for track in closed:
        track.seam = True
    return Loop(start, end, reason or "Loop is On", declared)


def _first_equals_last(tracks: list[Track], tolerance: float, size: float) -> list[bool]:
    """Per track: are its first and last keys equal within the tolerance? Whole rotations compare by the angle
    between them, all tracks of one rotation mode in one batch."""
    out = [False] * len(tracks)
    whole: dict[str, list[int]] = {}
    for k, track in enumerate(tracks):
        channel = track.dof.channel
        if track.dof.is_whole_rotation and channel != "rotation_euler":
            whole.setdefault(track.dof.rotation_mode, []).append(k)
            continue
        a, b = track.values[0], track.values[-1]
        limit = tolerance * size if channel == "location" else tolerance if channel in (
            "rotation_euler", "scale", "rotation_quaternion") else 1e-6 * max(1.0, float(np.abs(a).max()))
        out[k] = float(np.abs(a - b).max()) <= limit
    for mode, ks in whole.items():
        qa = rot.quat_from_rotation_mode(np.stack([tracks[k].values[0] for k in ks]), mode)
        qb = rot.quat_from_rotation_mode(np.stack([tracks[k].values[-1] for k in ks]), mode)
        angle = np.linalg.norm(rot.quat_log(rot.quat_mul(rot.quat_inverse(qa), qb)), axis=-1)
        for k, same in zip(ks, angle <= tolerance):
            out[k] = bool(same)
    return out


@dataclass
class Script:
    """The movement script: the actions edits are applied to, and script-level properties."""

    actions: list[Action]
    properties: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for action in self.actions:
            action.script_properties = self.properties

    def action(self, name: str) -> Action:
        for action in self.actions:
            if action.name == name:
                return action
        raise KeyError(f"no action named '{name}' in the script")
