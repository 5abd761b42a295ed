# SPDX-License-Identifier: GPL-3.0-or-later
"""Measuring what a viewer sees: joint angles over time, onsets, lags, ranges and high-frequency energy.

Used by the tests (on poses Blender evaluated, not the engine's own numbers), the demo's reports and the
benchmarks' jitter figures. Inputs are sampled curves, so these work on any source of motion.
"""

from __future__ import annotations

import numpy as np

from . import rotations as rot


def angle_from(q: np.ndarray, ref: np.ndarray | None = None) -> np.ndarray:
    """(n,) rotation angle (radians) of each quaternion away from `ref` (default: the first sample)."""
    q = rot.quat_normalize(q)
    ref = q[0] if ref is None else rot.quat_normalize(ref)
    return np.linalg.norm(rot.quat_log(rot.quat_mul(rot.quat_inverse(np.broadcast_to(ref, q.shape)), q)), axis=-1)


def onset(times: np.ndarray, signal: np.ndarray, threshold: float) -> float:
    """The first time the signal leaves its starting value by more than threshold (linear between samples)."""
    dev = np.abs(signal - signal[0])
    above = np.flatnonzero(dev > threshold)
    if len(above) == 0:
        return float("nan")
    i = above[0]
    if i == 0:
        return float(times[0])
    w = (threshold - dev[i - 1]) / (dev[i] - dev[i - 1])
    return float(times[i - 1] + w * (times[i] - times[i - 1]))


def lag(reference: np.ndarray, delayed: np.ndarray, max_lag: float, step: float = 0.05,
        window: tuple[int, int] | None = None) -> float:
    """Samples by which `delayed` trails `reference`: the shift that best maps one onto the other (least squares
    over the samples both cover, or those in `window`, the reference interpolated between samples)."""
    n = len(reference)
    x = np.arange(n, dtype=np.float64)
    inside = np.ones(n, dtype=bool) if window is None else (x >= window[0]) & (x < window[1])
    best, best_err = 0.0, np.inf
    for shift in np.arange(-max_lag, max_lag + step / 2, step):
        valid = (x - shift >= 0) & (x - shift <= n - 1) & inside
        if valid.sum() < max(3, n // 4):
            continue
        err = float(np.mean((delayed[valid] - np.interp(x[valid] - shift, x, reference)) ** 2))
        if err < best_err:
            best, best_err = float(shift), err
    return best


def high_frequency_energy(values: np.ndarray, shortest_period: float = 4.0) -> float:
    """Energy of a sampled curve in periods shorter than `shortest_period` samples: frame-to-frame jitter, not the
    motion's own accelerations (a pose reached in five frames is a period of ten). Detrended, Hann-windowed."""
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    if n < 8:
        return 0.0
    line = np.linspace(values[0], values[-1], n)
    spectrum = np.fft.rfft((values - line) * np.hanning(n))
    freq = np.fft.rfftfreq(n)
    return float(np.sum(np.abs(spectrum[freq > 1.0 / shortest_period]) ** 2) / n)


def jitter_ratio(before: np.ndarray, after: np.ndarray, scale: float = 1.0) -> float:
    """High-frequency energy after the edit over what the edit's own scaling explains (1: no jitter added)."""
    base = high_frequency_energy(before) * scale * scale
    return high_frequency_energy(after) / base if base > 0 else float("inf") if high_frequency_energy(after) else 1.0
