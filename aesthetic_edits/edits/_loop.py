# SPDX-License-Identifier: GPL-3.0-or-later
"""Retiming a looping DOF so the loop keeps its length: a delay that runs past the loop's end wraps round to its
start, as the joint is still finishing its move when the cycle begins again.

The loop is unrolled over a few periods, retimed as one long track (`retime`), and one period is cut out of the
middle, where the delays carried over from the period before are the same as those carried into the next: the cut
keys are inserted on the curve (a Bezier segment is split where it is, so its shape stays), so the first and last
keys are one pose again and sit on the loop's ends.
"""

from __future__ import annotations

import numpy as np

from ..tracks import BEZIER, CONSTANT, LINEAR, Track
from ._common import retime

PERIODS = 4  # unrolled periods; the cut is from the third
_ARRAYS = ("times", "values", "handle_left", "handle_right", "interpolation", "easing", "handle_left_type",
           "handle_right_type", "tension", "source")


def retime_loop(track: Track, delay: np.ndarray, start: float, end: float) -> bool | None:
    """`retime` on a DOF joined at a loop's seam (first and last keys at `start` and `end`, one pose), keeping the
    loop's length by wrapping delays round. Returns whether anything moved, or None (nothing changed) when the
    delayed loop cannot be closed again; the caller then limits the delays instead."""
    period = end - start
    n = len(track.times)
    p, seg = track.pose_keys, track.segment_pose
    if n < 2 or period <= 0 or p[0] != 0 or p[-1] != n - 1:
        return None
    rows = np.concatenate([np.arange(n)] + [np.arange(1, n)] * (PERIODS - 1))
    lap = np.concatenate([np.zeros(n)] + [np.full(n - 1, k) for k in range(1, PERIODS)])
    arrays = {name: getattr(track, name)[rows].copy() for name in _ARRAYS}
    arrays["times"] += lap * period
    for h in ("handle_left", "handle_right"):
        arrays[h][:, :, 0] += (lap * period)[:, None]
    unrolled = Track(track.dof, arrays["times"], arrays["values"], arrays["handle_left"], arrays["handle_right"],
                     arrays["interpolation"], arrays["easing"], arrays["handle_left_type"], arrays["handle_right_type"],
                     tension=arrays["tension"], source=arrays["source"], dense=track.dense, unread=track.unread,
                     resampled=track.resampled,
                     pose_keys=np.concatenate([p] + [p[1:] + k * (n - 1) for k in range(1, PERIODS)]),
                     segment_pose=np.tile(seg, PERIODS))
    if not retime(unrolled, np.tile(delay, PERIODS)):
        return False
    a = _cut(unrolled, start + 2 * period)
    b = _cut(unrolled, start + 3 * period)
    if a is None or b is None or not np.allclose(unrolled.values[a], unrolled.values[b], rtol=0, atol=1e-9):
        return None
    pk = unrolled.pose_keys
    lo, hi = np.searchsorted(pk, a), np.searchsorted(pk, b)
    for name in _ARRAYS:
        setattr(track, name, getattr(unrolled, name)[a:b + 1].copy())
    shift = track.times[0] - start  # the cut keys land exactly on the loop's ends
    track.times = track.times - shift
    track.times[0], track.times[-1] = start, end
    for h in (track.handle_left, track.handle_right):
        h[:, :, 0] -= shift
    track.values[-1] = track.values[0]
    track.pose_keys = pk[lo:hi + 1] - a
    track.segment_pose = unrolled.segment_pose[lo:hi].copy()
    track._check()
    return True


def _cut(track: Track, at: float) -> int | None:
    """The key at frame `at`, inserted on the curve if there is none, and made a pose key. None if the segment's
    interpolation cannot be split exactly (the easing types)."""
    t = track.times
    i = int(np.searchsorted(t, at))
    if i < len(t) and abs(t[i] - at) <= 1e-9:
        k = i
    elif i == 0 or i == len(t):
        return None
    else:
        k = _split(track, i - 1, at)
        if k is None:
            return None
    p = track.pose_keys
    if k not in p:
        s = int(np.searchsorted(p, k)) - 1  # the pose segment the key falls in: both halves keep its pose
        track.pose_keys = np.insert(p, s + 1, k)
        track.segment_pose = np.insert(track.segment_pose, s + 1, track.segment_pose[s])
    return k


def _split(track: Track, i: int, at: float) -> int | None:
    """Insert a key at `at` between keys i and i+1 that leaves the curve as it was (de Casteljau on Bezier
    segments, with Blender's handle correction; exact on linear and constant ones)."""
    kinds = track.interpolation[i]
    if not np.all(np.isin(kinds, (BEZIER, LINEAR, CONSTANT))):
        return None
    x0, x1 = track.times[i], track.times[i + 1]
    v0, v1 = track.values[i], track.values[i + 1]
    c = track.size
    value = np.empty(c)
    hl = np.empty((c, 2))
    hr = np.empty((c, 2))
    right_of_i = track.handle_right[i].copy()
    left_of_next = track.handle_left[i + 1].copy()
    third = (x1 - x0) / 3.0
    for j in range(c):
        if kinds[j] == CONSTANT:
            value[j] = v0[j]
            hl[j], hr[j] = (at - third, v0[j]), (at + third, v0[j])
        elif kinds[j] == LINEAR:
            u = (at - x0) / (x1 - x0)
            value[j] = v0[j] + u * (v1[j] - v0[j])
            hl[j], hr[j] = (at - third, value[j]), (at + third, value[j])
        else:
            P0, P3 = np.array([x0, v0[j]]), np.array([x1, v1[j]])
            P1, P2 = track.handle_right[i, j].copy(), track.handle_left[i + 1, j].copy()
            span = x1 - x0
            for P, Q in ((P1, P0), (P2, P3)):  # BKE_fcurve_correct_bezpart
                length = abs(P[0] - Q[0])
                if length > span:
                    P[:] = Q + (P - Q) * (span / length)
            lo, hi = 0.0, 1.0
            for _ in range(60):  # x(u) is monotonic once corrected
                u = 0.5 * (lo + hi)
                x = (1 - u) ** 3 * P0[0] + 3 * (1 - u) ** 2 * u * P1[0] + 3 * (1 - u) * u * u * P2[0] + u ** 3 * P3[0]
                lo, hi = (u, hi) if x < at else (lo, u)
            u = 0.5 * (lo + hi)
            Q0, Q1, Q2 = P0 + u * (P1 - P0), P1 + u * (P2 - P1), P2 + u * (P3 - P2)
            R0, R1 = Q0 + u * (Q1 - Q0), Q1 + u * (Q2 - Q1)
            S = R0 + u * (R1 - R0)
            value[j] = S[1]
            hl[j], hr[j] = R0, R1
            right_of_i[j], left_of_next[j] = Q0, Q2
    track.writable("handle_left", "handle_right")
    track.handle_right[i] = right_of_i
    track.handle_left[i + 1] = left_of_next
    k = i + 1
    for name in _ARRAYS:
        arr = getattr(track, name)
        setattr(track, name, np.insert(arr, k, arr[i], axis=0))
    track.times[k] = at
    track.values[k] = value
    track.handle_left[k] = hl
    track.handle_right[k] = hr
    track.tension[k] = track.tension[k + 1]  # both halves of a cut transition element keep its tension
    track.source[k] = -1
    track.pose_keys = np.where(track.pose_keys >= k, track.pose_keys + 1, track.pose_keys)
    return k
