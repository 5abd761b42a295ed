# SPDX-License-Identifier: GPL-3.0-or-later
"""Quaternion helpers on arrays, w-first like Blender and MuJoCo (numpy only)."""

from __future__ import annotations

import numpy as np


def normalised(q: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(n > 1e-12, q / np.where(n > 1e-12, n, 1.0), np.array([1.0, 0.0, 0.0, 0.0]))


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def log(q: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle, radians) of unit quaternions, taking the short way round."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return v * scale


def exp(v: np.ndarray) -> np.ndarray:
    """The unit quaternion of rotation vectors."""
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    k = np.where(angle > 1e-12, np.sin(half) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.concatenate([np.cos(half), v * k], axis=-1)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Radians between orientations (sign of either quaternion ignored)."""
    d = np.abs(np.sum(normalised(a) * normalised(b), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def continuous(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Signs flipped along `axis` so that neighbours are on the same hemisphere (no 360-degree flips in curves)."""
    q = np.moveaxis(np.array(q, dtype=np.float64), axis, 0)
    if len(q) > 1:
        dots = np.sum(q[1:] * q[:-1], axis=-1)
        flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
        q[1:] *= flips[..., None]
    return np.moveaxis(q, 0, axis)


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Unit quaternions of (..., 3, 3) rotation matrices (orthonormalised first), w >= 0."""
    u, _, vt = np.linalg.svd(m[..., :3, :3])
    r = u @ vt
    det = np.linalg.det(r)
    if np.any(det < 0):
        u = u.copy()
        u[det < 0, :, -1] *= -1
        r = u @ vt
    t = r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]
    cands = np.stack([
        np.stack([1 + t, r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1),
        np.stack([r[..., 2, 1] - r[..., 1, 2], 1 + r[..., 0, 0] - r[..., 1, 1] - r[..., 2, 2],
                  r[..., 0, 1] + r[..., 1, 0], r[..., 0, 2] + r[..., 2, 0]], -1),
        np.stack([r[..., 0, 2] - r[..., 2, 0], r[..., 0, 1] + r[..., 1, 0],
                  1 - r[..., 0, 0] + r[..., 1, 1] - r[..., 2, 2], r[..., 1, 2] + r[..., 2, 1]], -1),
        np.stack([r[..., 1, 0] - r[..., 0, 1], r[..., 0, 2] + r[..., 2, 0], r[..., 1, 2] + r[..., 2, 1],
                  1 - r[..., 0, 0] - r[..., 1, 1] + r[..., 2, 2]], -1)], axis=-2)
    best = np.argmax(np.stack([1 + t, 1 + r[..., 0, 0] - r[..., 1, 1] - r[..., 2, 2],
                               1 - r[..., 0, 0] + r[..., 1, 1] - r[..., 2, 2],
                               1 - r[..., 0, 0] - r[..., 1, 1] + r[..., 2, 2]], -1), axis=-1)
    q = np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    q = normalised(q)
    return np.where(q[..., :1] < 0, -q, q)


def to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(normalised(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], axis=-2)


def about_axis(axis: int, angle: np.ndarray) -> np.ndarray:
    angle = np.asarray(angle, dtype=np.float64)
    q = np.zeros(angle.shape + (4,))
    q[..., 0] = np.cos(0.5 * angle)
    q[..., 1 + axis] = np.sin(0.5 * angle)
    return q


def euler_xyz(q: np.ndarray) -> np.ndarray:
    """Blender Euler 'XYZ' angles (R = Rz Ry Rx) of unit quaternions."""
    r = to_matrix(q)
    y = np.arcsin(np.clip(-r[..., 2, 0], -1.0, 1.0))
    x = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    z = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return np.stack([x, y, z], axis=-1)


def from_euler_xyz(e: np.ndarray) -> np.ndarray:
    qx, qy, qz = (about_axis(i, e[..., i]) for i in range(3))
    return multiply(qz, multiply(qy, qx))


def slerp_samples(times: np.ndarray, q: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Samples `q` (n, ..., 4) at `times` (n,) read at `at` (m,): Catmull-Rom on sign-continuous components,
    normalised (smooth through the samples, exact at them). Outside the samples it holds the ends."""
    q = continuous(q)
    n = len(times)
    if n == 1:
        return np.broadcast_to(q[0], (len(at),) + q.shape[1:]).copy()
    at = np.clip(at, times[0], times[-1])
    i = np.clip(np.searchsorted(times, at, side="right") - 1, 0, n - 2)
    t0, t1 = times[i], times[i + 1]
    u = ((at - t0) / np.where(t1 > t0, t1 - t0, 1.0)).reshape((-1,) + (1,) * (q.ndim - 1))
    p0, p1 = q[np.maximum(i - 1, 0)], q[i]
    p2, p3 = q[i + 1], q[np.minimum(i + 2, n - 1)]
    u2, u3 = u * u, u * u * u
    out = 0.5 * ((2 * p1) + (-p0 + p2) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u2 + (-p0 + 3 * p1 - 3 * p2 + p3) * u3)
    return normalised(out)
