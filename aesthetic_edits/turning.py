# SPDX-License-Identifier: GPL-3.0-or-later
"""Many joints' own turning points found together: `keyposes.turning_points` for every path of an edit at once.

Each round cuts every span still to be cut, of every joint, in one batch: the spans laid out as rows of a padded
array (spans of like length together), their distances, running peaks and turn-backs found with a few numpy calls.
A span's cut depends on its joint and its ends alone, so the turning points are exactly those one joint and one span
at a time would find (the distances are computed the same way, row for row).
"""

from __future__ import annotations

import numpy as np

from .keyposes import SWING_TURN, TURN_CAP, TURN_FRACTION, _turn_back, joint_distances, span_groups

_ALONE = 256  # spans longer than this are cut one by one (batching them gains nothing)


def turning_points_many(paths: list[tuple[np.ndarray, bool, float]], fraction: float = TURN_FRACTION,
                        cap: float = TURN_CAP, max_turn: float = SWING_TURN) -> list[np.ndarray]:
    """`keyposes.turning_points(path, sphere, floor, fraction, cap, max_turn)` for each (path, sphere, floor)."""
    out: list = [None] * len(paths)
    groups: dict[tuple, list[int]] = {}
    for k, (path, sphere, _) in enumerate(paths):
        if len(path) <= 2:
            out[k] = np.arange(len(path))
        else:
            groups.setdefault((bool(sphere), path.shape[1]), []).append(k)
    for (sphere, _), members in groups.items():
        for k, found in zip(members, _group([paths[k] for k in members], sphere, fraction, cap, max_turn)):
            out[k] = found
    return out


def _threshold(path: np.ndarray, sphere: bool, floor: float, fraction: float, cap: float) -> float:
    n = len(path)
    far = joint_distances(path, np.arange(n), 0, sphere)
    spread = max(float(far.max()), float(joint_distances(path, np.arange(n), int(np.argmax(far)), sphere).max()))
    return max(min(fraction * spread, cap), floor)


def _group(paths: list, sphere: bool, fraction: float, cap: float, max_turn: float) -> list[np.ndarray]:
    """The turning points of paths of one kind (all on the sphere or all not, of one width)."""
    sizes = np.array([len(p) for p, _, _ in paths])
    off = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    path = np.concatenate([p for p, _, _ in paths])
    threshold = np.array([_threshold(p, sphere, floor, fraction, cap) for p, _, floor in paths])
    keep = np.zeros(len(path), dtype=bool)
    keep[off] = keep[off + sizes - 1] = True
    joint = np.arange(len(paths))
    a, b = off.copy(), off + sizes - 1  # spans in the concatenated path, and the joint of each
    while len(a):
        wide = b - a >= 2
        a, b, joint = a[wide], b[wide], joint[wide]
        if not len(a):
            break
        k = np.empty(len(a), dtype=np.int64)
        length = b - a - 1
        for i in np.flatnonzero(length > _ALONE):  # long spans: one at a time costs no more
            k[i] = _cut_one(path, int(a[i]), int(b[i]), threshold[joint[i]], sphere, max_turn)
        short = np.flatnonzero(length <= _ALONE)
        for g in span_groups(length[short], path.shape[1] * 4):
            g = short[g]
            k[g] = _cuts(path, a[g], b[g], threshold[joint[g]], sphere, max_turn)
        cut = k >= 0
        a, b, joint, k = a[cut], b[cut], joint[cut], k[cut]
        keep[k] = True
        a, b, joint = np.concatenate([a, k]), np.concatenate([k, b]), np.concatenate([joint, joint])
    return [np.flatnonzero(keep[o:o + n]) for o, n in zip(off, sizes)]


def _cut_one(path: np.ndarray, a: int, b: int, threshold: float, sphere: bool, max_turn: float) -> int:
    """`turning_points`' cut of one span, as it makes it."""
    back, k = _turn_back(path, a, b, sphere)
    if back <= threshold:
        if not sphere or joint_distances(path, np.array([b]), a, sphere)[0] <= max_turn:
            return -1
        rows = np.arange(a + 1, b)  # a spin: split where it is half way
        d = joint_distances(path, rows, a, sphere)
        k = int(rows[int(np.argmin(np.abs(d - 0.5 * d.max())))])
    return k


def _distances(path: np.ndarray, rows: np.ndarray, to: np.ndarray, sphere: bool) -> np.ndarray:
    """`joint_distances` of each span's rows (spans, m) from its sample `to` (spans,), row for row the same."""
    if sphere:
        dot = np.abs(np.matmul(path[rows], path[to][:, :, None])[:, :, 0])
        return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))
    return np.linalg.norm(path[rows] - path[to][:, None], axis=2)


def _cuts(path: np.ndarray, a: np.ndarray, b: np.ndarray, threshold: np.ndarray, sphere: bool,
          max_turn: float) -> np.ndarray:
    """The sample each span a..b is cut at (`turning_points`' rule), or -1 where it needs no cut."""
    length = b - a - 1
    t = np.arange(int(length.max()))
    inside = t[None, :] < length[:, None]
    spans = np.arange(len(a))
    best = np.zeros(len(a))
    at = np.full(len(a), -1, dtype=np.int64)
    forward = None
    for end, order in ((a, np.minimum(a[:, None] + 1 + t, b[:, None] - 1)),
                       (b, np.maximum(b[:, None] - 1 - t, a[:, None] + 1))):
        d = _distances(path, order, end, sphere)
        if forward is None:
            forward = d
        d = np.where(inside, d, -np.inf)
        back = np.where(inside, np.maximum.accumulate(d, axis=1) - d, -np.inf)
        k = np.argmax(back, axis=1)
        gain = back[spans, k]
        peak = np.argmax(np.where(t[None, :] <= k[:, None], d, -np.inf), axis=1)
        better = gain > best
        best = np.where(better, gain, best)
        at = np.where(better, order[spans, peak], at)
    out = at.copy()
    calm = best <= threshold
    if not sphere:
        return np.where(calm, -1, out)
    whole = _distances(path, b[:, None], a, sphere)[:, 0]
    spin = calm & (whole > max_turn)  # a spin: split where it is half way
    if spin.any():
        d = np.where(inside, forward, np.nan)
        half = 0.5 * np.nanmax(d, axis=1)
        pick = np.nanargmin(np.abs(d - half[:, None]), axis=1)
        out = np.where(spin, a + 1 + pick, out)
    return np.where(calm & ~spin, -1, out)
