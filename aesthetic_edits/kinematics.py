# SPDX-License-Identifier: GPL-3.0-or-later
"""Forward kinematics over the tracks: where bones are, in armature space, at any frames.

Blender's own rule for a pose bone without constraints: `pose = parent_pose @ parent_rest^-1 @ rest @ basis`, with
`basis = translation(location) @ rotation @ scale`. Scale is left out (edits do not need it). Used where an edit
must know the posed body, such as the arms-down pose relative to the torso as it is at each moment.
"""

from __future__ import annotations

import numpy as np

from . import memo
from . import rotations as rot
from .representation import UnderlyingRepresentation


def basis(rep: UnderlyingRepresentation, bone: str, times: np.ndarray) -> np.ndarray:
    """(n, 4, 4) the bone's animated local transform (location and rotation) at the frames. In a live edit's memo
    session it is kept by the content of the bone's tracks and the frames: one update's edits ask for the same
    bones at the same frames many times (the contacts' checks, goals and solves)."""
    track, loc = rep.rotation_track(bone), rep.track_for(bone, "location")
    if not memo.active() or all(t is None or t._keys_at(np.asarray(times, np.float64)) is not None
                                for t in (track, loc)):
        return _basis(track, loc, times)  # on the keys (or no session) the keys are read at once
    return memo.cached("basis", lambda: _basis(track, loc, times), _keys_of(track), _keys_of(loc),
                       np.asarray(times, dtype=np.float64))


def _keys_of(track) -> tuple | None:
    if track is None:
        return None
    return (track.dof.rotation_mode, track.dof.components, track.times, track.values, track.handle_left,
            track.handle_right, track.interpolation, track.easing)


def rotation(track, times: np.ndarray) -> np.ndarray:
    """(n, 4) the unit quaternions of a rotation track at the frames (what `basis` turns into its rotation). Kept
    like `basis` in a live edit's memo session (by the content of the track and the frames)."""
    times = np.asarray(times, dtype=np.float64)
    if not memo.active() or track._keys_at(times) is not None:
        return _rotation(track, times)
    return memo.cached("rotation", lambda: _rotation(track, times), _keys_of(track), times)


def _rotation(track, times: np.ndarray) -> np.ndarray:
    return rot.quat_normalize(rot.quat_from_rotation_mode(track.value_at(times), track.dof.rotation_mode))


def _basis(track, loc, times: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
    n = len(times)
    out = np.tile(np.eye(4), (n, 1, 1))
    if track is not None:
        out[:, :3, :3] = rot.quat_to_matrix(rotation(track, times) if q is None else q)
    if loc is not None and loc.dof.components == (0, 1, 2):
        out[:, :3, 3] = loc.value_at(times)
    return out


_RELATIVE: dict[bytes, np.ndarray] = {}  # parent rest, rest (their bytes) -> parent_rest^-1 @ rest


def relative_rest(parent_rest: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """parent_rest^-1 @ rest, found once per pair of rest matrices (keyed by their content, so a changed rest is
    found again): forward kinematics asks for it per bone on every call, and a 4x4 inverse costs more than the
    rest of a bone's step."""
    key = parent_rest.tobytes() + rest.tobytes()
    found = _RELATIVE.get(key)
    if found is None:
        if len(_RELATIVE) > 20000:
            _RELATIVE.clear()
        found = _RELATIVE[key] = np.linalg.inv(parent_rest) @ rest
        found.flags.writeable = False
    return found


def pose_matrices(rep: UnderlyingRepresentation, bones: list[str], times: np.ndarray,
                  rotations: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """(n, 4, 4) armature-space pose matrices of the bones (and, on the way, of their ancestors). `rotations`:
    bones whose `rotation` at the times the caller already has (the same quaternions, so the same matrices)."""
    sk = rep.skeleton
    times = np.asarray(times, dtype=np.float64)
    out: dict[str, np.ndarray] = {}

    def local(bone: str) -> np.ndarray:
        if rotations is None or bone not in rotations:
            return basis(rep, bone, times)
        return _basis(rep.rotation_track(bone), rep.track_for(bone, "location"), times, rotations[bone])

    def solve(bone: str) -> np.ndarray:
        if bone not in out:
            parent = sk.parent(bone)
            rest = sk.rest[sk.index(bone)]
            if parent is None:
                out[bone] = rest @ local(bone)
            else:
                rel = relative_rest(sk.rest[sk.index(parent)], rest)
                out[bone] = solve(parent) @ rel @ local(bone)
        return out[bone]

    for bone in bones:
        solve(bone)
    return out
