# SPDX-License-Identifier: GPL-3.0-or-later
"""Key reduction for a bake: the fewest keys (greedy splitting, Douglas-Peucker style) such that the curves,
interpolated linearly between the kept keys as the bake writes them, stay within a tolerance of every sample
(numpy only). The deviation is the rotation angle, in degrees, between the interpolated and the sampled pose."""

from __future__ import annotations

import numpy as np

from . import quat as Q


def _interpolated(frames, values, kept):
    out = np.empty_like(values)
    for c in range(values.shape[1]):
        out[:, c] = np.interp(frames, frames[kept], values[kept, c])
    return out


def deviation(frames: np.ndarray, values: np.ndarray, kept: np.ndarray, to_quat) -> np.ndarray:
    """Degrees between each sample and the linear interpolation of the kept keys."""
    return np.degrees(Q.angle_between(to_quat(_interpolated(frames, values, kept)), to_quat(values)))


def reduce(frames: np.ndarray, values: np.ndarray, tolerance: float, to_quat) -> tuple[np.ndarray, float]:
    """(indices of the kept samples, the largest deviation in degrees). `values` (F, c) are the written channel
    values, `to_quat` turns rows of them into quaternions. A tolerance <= 0 keeps every sample."""
    n = len(frames)
    if tolerance <= 0 or n <= 2:
        return np.arange(n), 0.0
    kept = {0, n - 1}
    while True:
        idx = np.array(sorted(kept))
        dev = deviation(frames, values, idx, to_quat)
        worst = int(np.argmax(dev))
        if dev[worst] <= tolerance:
            return idx, float(dev.max())
        # split every segment whose worst sample is out of tolerance at that sample
        seg = np.searchsorted(idx, np.arange(n), side="right") - 1
        out = dev > tolerance
        for s in np.unique(seg[out]):
            inside = np.flatnonzero((seg == s) & out)
            kept.add(int(inside[np.argmax(dev[inside])]))
