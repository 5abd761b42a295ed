# SPDX-License-Identifier: GPL-3.0-or-later
"""Finding key poses in dense motion (motion capture, baked actions: a key on every frame).

A key pose is where the body comes (nearly) to rest or turns: a local minimum of the whole body's speed. Among
those candidates, poses are added where the motion strays farthest from a straight blend between the poses found so
far, until every DOF follows that blend within the tolerance or no candidate is left (a Ramer-Douglas-Peucker
simplification of the pose curve, cut only at moments of least motion). The tolerance is in radians for rotations,
so "key poses within 4 degrees" means what it says. The in-between keys are kept: edits move the key poses and carry
the detail along.
"""

from __future__ import annotations

import numpy as np

DEFAULT_TOLERANCE = np.radians(4.0)
MAX_TURN = np.radians(90.0)  # no joint turns farther than this between two key poses


def speed_minima(times: np.ndarray, values: np.ndarray, smooth: int = 3) -> np.ndarray:
    """Samples where the whole body's (smoothed) speed has a local minimum: the moments a pose is struck."""
    n = len(times)
    if n <= 2:
        return np.zeros(n, dtype=bool)
    step = np.linalg.norm(np.diff(values, axis=0), axis=1) / np.maximum(np.diff(times), 1e-9)
    speed = np.concatenate([[step[0]], 0.5 * (step[1:] + step[:-1]), [step[-1]]])
    if smooth > 1:
        kernel = np.ones(smooth) / smooth
        speed = np.convolve(np.pad(speed, smooth // 2, mode="edge"), kernel, mode="valid")[:n]
    inner = (speed[1:-1] <= speed[:-2]) & (speed[1:-1] < speed[2:])
    out = np.zeros(n, dtype=bool)
    out[1:-1] = inner
    return out


def simplify(times: np.ndarray, values: np.ndarray, tolerance: float, allowed: np.ndarray | None = None
             ) -> np.ndarray:
    """Indices of the key poses of a (n,) x (n, d) curve; the first and last samples are always poses.

    Only samples marked `allowed` (default: all) may become poses.
    """
    n = len(times)
    if n <= 2:
        return np.arange(n)
    values = values.reshape(n, -1)
    allowed = np.ones(n, dtype=bool) if allowed is None else allowed
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        t = times[a + 1:b]
        w = ((t - times[a]) / (times[b] - times[a]))[:, None]
        line = values[a] * (1.0 - w) + values[b] * w
        dev = np.abs(values[a + 1:b] - line).max(axis=1)
        if dev.max() <= tolerance:
            continue
        dev = np.where(allowed[a + 1:b], dev, -1.0)
        worst = int(np.argmax(dev))
        if dev[worst] >= 0:
            k = a + 1 + worst
            keep[k] = True
            stack.append((a, k))
            stack.append((k, b))
    return np.flatnonzero(keep)


def is_dense(times: np.ndarray, min_keys: int = 12) -> bool:
    """Dense means a key on (nearly) every frame: mocap or a bake, not an animator's poses."""
    if len(times) < min_keys:
        return False
    return float(np.median(np.diff(times))) <= 1.0 + 1e-6


def pose_signal(tracks: list, grid: np.ndarray, location_weight: float = 1.0) -> np.ndarray:
    """All DOFs sampled on a shared frame grid, rotations in radian-like units, for the simplification."""
    columns = []
    for track in tracks:
        scale = 1.0
        if track.dof.channel == "rotation_quaternion":
            scale = 2.0  # a quaternion component moves about half the rotation angle
        elif track.dof.channel in ("location", "scale"):
            scale = location_weight
        for c in range(track.size):
            columns.append(scale * np.interp(grid, track.times, track.values[:, c]))
    if not columns:
        return np.zeros((len(grid), 0))
    return np.stack(columns, axis=1)


def find_pose_times(tracks: list, tolerance: float = DEFAULT_TOLERANCE, location_weight: float = 1.0) -> np.ndarray:
    """Frames of the whole body's key poses over the given dense tracks."""
    if not tracks:
        return np.zeros(0)
    grid = np.unique(np.concatenate([t.times for t in tracks]))
    signal = pose_signal(tracks, grid, location_weight).astype(np.float32)  # precise enough, twice as fast
    poses = simplify(grid, signal, tolerance, allowed=speed_minima(grid, signal))
    return grid[split_large_turns(grid, tracks, poses)]


def split_large_turns(grid: np.ndarray, tracks: list, poses: np.ndarray, limit: float = MAX_TURN) -> np.ndarray:
    """Add poses until no joint turns more than `limit` radians between consecutive poses.

    A dancer spinning half a turn between two poses is not one transition: averages and blends between its end
    rotations would take the short way round, the wrong way.
    """
    from . import rotations as rot

    quats = [rot.quat_normalize(np.stack([np.interp(grid, t.times, t.values[:, c]) for c in range(4)], axis=1))
             for t in tracks if t.dof.channel == "rotation_quaternion" and t.size == 4]
    if not quats:
        return poses
    q = np.stack(quats, axis=1)  # (frames, joints, 4)
    poses = np.asarray(poses)
    for _ in range(64):
        a, b = q[poses[:-1]], q[poses[1:]]
        turn = np.linalg.norm(rot.quat_log(rot.quat_mul(rot.quat_inverse(a), b)), axis=-1).max(axis=1)
        too_far = np.flatnonzero((turn > limit) & (np.diff(poses) > 1))
        if len(too_far) == 0:
            break
        poses = np.unique(np.concatenate([poses, (poses[too_far] + poses[too_far + 1]) // 2]))
    return poses


def match_keys(times: np.ndarray, pose_times: np.ndarray, reach: float = 0.5) -> np.ndarray:
    """Indices of the keys nearest each pose time (within `reach` frames), plus the first and last key."""
    if len(times) == 0:
        return np.zeros(0, dtype=np.int64)
    idx = np.clip(np.searchsorted(times, pose_times), 1, len(times) - 1) if len(times) > 1 else np.zeros(
        len(pose_times), dtype=np.int64)
    if len(times) > 1:
        left = idx - 1
        nearer_left = np.abs(times[left] - pose_times) <= np.abs(times[idx] - pose_times)
        idx = np.where(nearer_left, left, idx)
    close = np.abs(times[idx] - pose_times) <= reach
    return np.unique(np.concatenate([[0, len(times) - 1], idx[close]]))
