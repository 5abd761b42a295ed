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

from . import keyposes
from .hierarchy import POSE_TIME_TOLERANCE, Action
from .skeleton import Skeleton
from .tracks import Track

HOLD_FRACTION = 0.125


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


def _cluster(times: np.ndarray) -> np.ndarray:
    times = np.sort(times)
    if len(times) == 0:
        return times
    keep = np.concatenate([[True], np.diff(times) > POSE_TIME_TOLERANCE])
    return times[keep]


def build_action(name: str, representation: UnderlyingRepresentation, markers: dict[float, str] | None = None, *,
                 key_poses: str = "AUTO", tolerance: float = keyposes.DEFAULT_TOLERANCE,
                 script_properties: dict | None = None, structure: dict | None = None) -> Action:
    """Lay actions > cycles > poses > transition elements over the tracks.

    key_poses: 'KEYS' (every key column is a pose), 'DETECT' (find key poses within `tolerance`), or 'AUTO'
    (detect on dense tracks only). Markers named `cycle...` start cycles; any other marker names the pose at its frame.
    A `structure` recorded by `recorded_structure` after earlier edits is used instead when it still fits the keys
    and was found with the same options, so poses keep their numbers and labels across edits.
    """
    markers = markers or {}
    tracks = representation.tracks
    restored = _restore(name, representation, structure, key_poses, tolerance, script_properties)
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
        heads = representation.skeleton.rest[:, :3, 3]
        size = float(np.ptp(heads, axis=0).max()) if len(heads) > 1 else 1.0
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
    pose_times = _cluster(np.concatenate(ends)) if ends else np.zeros(0)
    action = Action(name, tracks, pose_times, pose_names=pose_names, cycle_starts=cycle_starts,
                    hold_tolerance=hold_tolerance, repeat_tolerance=max(1e-4, tolerance if dense else 1e-4),
                    script_properties=script_properties)
    action.representation = representation
    return action


def recorded_structure(action: Action, key_poses: str, tolerance: float) -> dict:
    """The action's hierarchy as plain data, with the options it was found with (see `build_action`)."""
    return dict(version=1, key_poses=key_poses, tolerance=float(tolerance), **action.structure())


def _restore(name: str, representation: UnderlyingRepresentation, structure: dict | None, key_poses: str,
             tolerance: float, script_properties: dict | None) -> Action | None:
    """The recorded hierarchy, if every track still has the recorded pose keys; otherwise None (build afresh)."""
    if not structure or structure.get("version") != 1 or structure.get("key_poses") != key_poses or \
            abs(structure.get("tolerance", -1) - tolerance) > 1e-9:
        return None
    recorded = structure.get("tracks", {})
    tracks = representation.tracks
    if set(recorded) != {t.dof.data_path for t in tracks}:
        return None
    found = []
    for track in tracks:
        entry = recorded[track.dof.data_path]
        frames = np.asarray(entry["keys"], dtype=np.float64)
        idx = np.clip(np.searchsorted(track.times, frames - POSE_TIME_TOLERANCE), 0, len(track.times) - 1)
        if len(frames) < 1 or np.any(np.abs(track.times[idx] - frames) > POSE_TIME_TOLERANCE) or \
                len(entry["segments"]) != len(frames) - 1 or idx[0] != 0 or idx[-1] != len(track.times) - 1:
            return None
        found.append((idx, np.asarray(entry["segments"], dtype=np.int64), bool(entry.get("dense", False))))
    n_poses = len(structure["poses"])
    if any(len(seg) and seg.max() >= n_poses for _, seg, _ in found):
        return None
    for track, (idx, seg, dense) in zip(tracks, found):
        track.pose_keys, track.segment_pose, track.dense = idx, seg, dense
    action = Action(name, tracks, np.array([p["time"] for p in structure["poses"]]), hold_tolerance=tolerance *
                    HOLD_FRACTION, script_properties=script_properties, structure=structure)
    action.representation = representation
    return action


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
