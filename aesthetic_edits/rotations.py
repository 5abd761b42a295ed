# SPDX-License-Identifier: GPL-3.0-or-later
"""Vectorised rotation maths matching Blender's conventions, in numpy only.

Edits scale and blend joint rotations over whole actions at once, so every function works on arrays with any
number of leading dimensions. Quaternions are (..., 4) arrays with w first (Blender's order), in float64.
Matrices are row-major and act on column vectors (``R @ v``); Blender's Euler 'XYZ' applies X first, then Y,
then Z, so ``R = Rz @ Ry @ Rx``. Axis-angle values use Blender's layout ``[angle, x, y, z]``.

The Euler and axis-angle conversions follow Blender's own (``mathutils`` and the pose-bone rotation-mode switch)
so values written back to F-curves land on the same branch Blender would pick.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "EULER_ORDERS",
    "ROTATION_MODES",
    "axis_angle_from_quat",
    "euler_from_quat",
    "euler_make_continuous",
    "matrix_to_quat",
    "quat_between",
    "quat_blend",
    "quat_conjugate",
    "quat_exp",
    "quat_from_axis_angle",
    "quat_from_euler",
    "quat_from_rotation_mode",
    "quat_inverse",
    "quat_log",
    "quat_make_continuous",
    "quat_match_sign",
    "quat_mul",
    "quat_normalize",
    "quat_rotate",
    "quat_slerp",
    "quat_to_matrix",
    "quat_to_rotation_mode",
]

FloatArray = NDArray[np.float64]

EULER_ORDERS: tuple[str, ...] = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
ROTATION_MODES: tuple[str, ...] = ("QUATERNION", "AXIS_ANGLE") + EULER_ORDERS

# Blender's (i, j, k, parity) per order, from Shoemake's Graphics Gems IV code that Blender adapted.
_ORDER_INFO: dict[str, tuple[int, int, int, bool]] = {
    "XYZ": (0, 1, 2, False),
    "XZY": (0, 2, 1, True),
    "YXZ": (1, 0, 2, True),
    "YZX": (1, 2, 0, False),
    "ZXY": (2, 0, 1, False),
    "ZYX": (2, 1, 0, True),
}

# Below this |cos(middle angle)| Blender treats the Euler as gimbal-locked and zeroes the last angle.
_EULER_HYPOT_EPSILON = 0.0000375
_TWO_PI = 2.0 * np.pi
# Series cut-over for sin(x)/x style factors: below it the Taylor terms are exact to double precision.
_SMALL_ANGLE = 1e-6


def _as_float(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def _check_order(order: str) -> tuple[int, int, int, bool]:
    try:
        return _ORDER_INFO[order]
    except KeyError:
        raise ValueError(f"unknown Euler order {order!r}; expected one of {EULER_ORDERS}") from None


def _norm(x: FloatArray) -> FloatArray:
    """Euclidean norm over the last axis, scaled first so tiny (subnormal) components keep full precision."""
    big = np.max(np.abs(x), axis=-1)
    safe = np.where(big > 0.0, big, 1.0)
    return big * np.sqrt(np.sum((x / safe[..., None]) ** 2, axis=-1))


def _dot4(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.sum(a * b, axis=-1)


def _unwrap_offset(x: FloatArray) -> FloatArray:
    """Whole turns to take off an angle difference beyond +-pi, as Blender's compatible_eul does."""
    return np.where(
        x > np.pi,
        np.floor(x / _TWO_PI + 0.5) * _TWO_PI,
        np.where(x < -np.pi, -np.floor(-x / _TWO_PI + 0.5) * _TWO_PI, 0.0),
    )


def _wrap_angle(x: FloatArray) -> FloatArray:
    """An angle difference brought within +-pi (values exactly at +-pi are left alone, like Blender)."""
    return x - _unwrap_offset(x)


# -- basic quaternion algebra ----------------------------------------------------------------------------------

def quat_normalize(q: ArrayLike) -> FloatArray:
    """Unit quaternions; a zero (or vanishingly small) quaternion becomes the identity rather than NaN."""
    q = _as_float(q)
    norm = np.sqrt(np.einsum("...i,...i->...", q, q))[..., None]
    ok = norm > 1e-150
    if ok.all():  # (the usual case: the same bits, without the two selections)
        return q / norm
    return np.where(ok, q / np.where(ok, norm, 1.0), np.array([1.0, 0.0, 0.0, 0.0]))


def quat_mul(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product a * b (apply b first, then a), broadcasting over leading dimensions."""
    a = _as_float(a)
    b = _as_float(b)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by + ay * bw + az * bx - ax * bz,
            aw * bz + az * bw + ax * by - ay * bx,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate: the inverse rotation for unit quaternions."""
    q = _as_float(q)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_inverse(q: ArrayLike) -> FloatArray:
    """True inverse (conjugate over squared norm), so non-unit inputs still satisfy q * q^-1 = 1."""
    q = _as_float(q)
    n2 = _dot4(q, q)[..., None]
    conj = quat_conjugate(q)
    out = np.zeros(conj.shape)
    np.divide(conj, n2, out=out, where=n2 > 0.0)
    return out


def quat_match_sign(q: ArrayLike, ref: ArrayLike) -> FloatArray:
    """Flip q where it lies in the opposite hemisphere to ref, so q and ref interpolate the short way."""
    q = _as_float(q)
    ref = _as_float(ref)
    sign = np.where(_dot4(q, ref) < 0.0, -1.0, 1.0)[..., None]
    return np.broadcast_to(q, np.broadcast_shapes(q.shape, ref.shape)) * sign


def quat_make_continuous(q: ArrayLike, axis: int = 0) -> FloatArray:
    """Flip signs along the time axis so consecutive quaternions have dot >= 0 (the first is kept).

    F-curves interpolate quaternion components independently, so a sign flip between keys makes Blender swing
    the long way round; this removes such flips without a Python loop.
    """
    q = _as_float(q)
    if q.ndim < 2:
        return q.copy()
    time_axis = axis % (q.ndim - 1) if axis < 0 else axis
    if time_axis >= q.ndim - 1:
        raise ValueError("axis must index a leading (non-component) dimension")
    qt = np.moveaxis(q, time_axis, 0)
    if qt.shape[0] < 2:
        return q.copy()
    steps = np.where(_dot4(qt[1:], qt[:-1]) < 0.0, -1.0, 1.0)
    signs = np.concatenate([np.ones((1,) + steps.shape[1:]), np.cumprod(steps, axis=0)], axis=0)
    return np.moveaxis(qt * signs[..., None], 0, time_axis)


# -- exponential map -------------------------------------------------------------------------------------------

def quat_log(q: ArrayLike) -> FloatArray:
    """Rotation vector (axis * full angle in radians) of q, taking the short path so |result| <= pi.

    q and -q are the same rotation, so ``quat_exp(quat_log(q))`` returns q up to sign. Inputs are normalised
    first; the identity maps to zero without dividing by a vanishing sine.
    """
    q = quat_normalize(q)
    q = np.where((q[..., :1] < 0.0), -q, q)
    w = q[..., 0]
    v = q[..., 1:]
    s = _norm(v)
    small = s < _SMALL_ANGLE
    # 2*atan2(s, w)/s, with its Taylor expansion near the identity (w ~ 1 there, so no division issue).
    safe_s = np.where(small, 1.0, s)
    safe_w = np.where(small, w, 1.0)  # w > 0.99 wherever the series is used
    factor = np.where(small, 2.0 / safe_w * (1.0 - (s * s) / (3.0 * safe_w * safe_w)), 2.0 * np.arctan2(s, w) / safe_s)
    return v * factor[..., None]


def log_make_continuous(v: ArrayLike) -> FloatArray:
    """A time series of rotation vectors (quat_log) made continuous along axis 0.

    quat_log always takes the short path, so a rotation passing through a half turn flips its vector from +pi to -pi
    about the axis, and scaling the series would then jump. Between such flips the equivalent long-way vector
    `v - 2 pi v/|v|` is used instead.
    """
    return log_make_continuous_runs(v, [0])


def log_make_continuous_runs(v: ArrayLike, starts: ArrayLike) -> FloatArray:
    """`log_make_continuous` of each run of rows (from each of `starts` to the next), all at once: row for row
    what each run alone gives."""
    v = np.array(_as_float(v), copy=True)
    if len(v) < 2:
        return v
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    other = np.where(norm > 0, v * (1.0 - 2.0 * np.pi / np.maximum(norm, 1e-300)), v)
    # Neighbours are on opposite sheets when the long way round of one is nearer the other than its short way.
    jump = np.linalg.norm(other[1:] - v[:-1], axis=-1) < np.linalg.norm(v[1:] - v[:-1], axis=-1)
    count = np.concatenate([[0], np.cumsum(jump)])
    starts = np.asarray(starts, dtype=np.int64)
    run = np.searchsorted(starts, np.arange(len(v)), side="right") - 1
    flipped = (count - count[starts][run]) % 2 == 1  # the jumps since the run's own first row
    return np.where(flipped[:, None], other, v)


def quat_exp(v: ArrayLike) -> FloatArray:
    """Unit quaternion of a rotation vector (inverse of quat_log); stable near zero."""
    v = _as_float(v)
    theta = _norm(v)
    small = theta < _SMALL_ANGLE
    half = 0.5 * theta
    safe_theta = np.where(small, 1.0, theta)
    k = np.where(small, 0.5 - theta * theta / 48.0, np.sin(half) / safe_theta)
    return np.concatenate([np.cos(half)[..., None], v * k[..., None]], axis=-1)


def quat_blend(base: ArrayLike, q: ArrayLike, factor: ArrayLike) -> FloatArray:
    """Scale the rotation from base to q by factor: ``base * exp(factor * log(base^-1 * q))``.

    This is how an edit exaggerates (factor > 1) or damps (factor < 1) a pose relative to a reference pose;
    factor 0 gives base and 1 gives q (up to sign). The short path is always taken.
    """
    base = quat_normalize(base)
    q = quat_normalize(q)
    factor = _as_float(factor)
    delta = quat_mul(quat_conjugate(base), q)
    return quat_normalize(quat_mul(base, quat_exp(quat_log(delta) * factor[..., None])))


def quat_slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike) -> FloatArray:
    """Spherical linear interpolation along the short arc; t broadcasts and may leave [0, 1] to extrapolate."""
    return quat_blend(q0, q1, t)


# -- vectors and matrices --------------------------------------------------------------------------------------

def quat_rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate 3-vectors v by unit quaternions q (q * v * q^-1), broadcasting."""
    q = _as_float(q)
    v = _as_float(v)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _orthogonal(u: FloatArray) -> FloatArray:
    """A unit vector orthogonal to u, built from the basis axis u is least aligned with."""
    idx = np.argmin(np.abs(u), axis=-1)
    basis = np.eye(3)[idx]
    c = np.cross(u, basis)
    return c / np.linalg.norm(c, axis=-1, keepdims=True)


def quat_between(u: ArrayLike, v: ArrayLike) -> FloatArray:
    """Minimal rotation taking direction u onto direction v, accurate up to and including opposite directions.

    The axis u x v is computed as u x (v - u) or u x (v + u), whichever difference is small: that keeps it
    exactly perpendicular to u, so even a near half-turn lands u on v. The half-angle quaternion
    (1 + cos, u x v) uses 1 + cos = |u x v|^2 / (1 - cos) on the far side, avoiding cancellation. Zero-length
    inputs give the identity; for exactly opposite directions any perpendicular axis is minimal, one is built
    from u.
    """
    u = _as_float(u)
    v = _as_float(v)
    u, v = np.broadcast_arrays(u, v)
    nu = _norm(u)
    nv = _norm(v)
    degenerate = (nu == 0.0) | (nv == 0.0)
    uu = u / np.where(degenerate, 1.0, nu)[..., None]
    vv = v / np.where(degenerate, 1.0, nv)[..., None]
    d = np.sum(uu * vv, axis=-1)
    far = d < 0.0
    c = np.cross(uu, np.where(far[..., None], vv + uu, vv - uu))
    w = np.where(far, np.sum(c * c, axis=-1) / np.where(far, 1.0 - d, 1.0), 1.0 + d)
    q = np.concatenate([w[..., None], c], axis=-1)
    opposite = far & (np.max(np.abs(c), axis=-1) == 0.0) & ~degenerate
    if np.any(opposite):
        ortho = _orthogonal(np.where(opposite[..., None], uu, (1.0, 0.0, 0.0)))
        q = np.where(opposite[..., None], np.concatenate([np.zeros(w.shape + (1,)), ortho], axis=-1), q)
    # Near-opposite directions can leave (w, axis) so small that its squared norm underflows: scale it up first.
    big = np.max(np.abs(q), axis=-1, keepdims=True)
    q = quat_normalize(q / np.where(big > 0.0, big, 1.0))
    return np.where(degenerate[..., None], np.array([1.0, 0.0, 0.0, 0.0]), q)


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """(..., 3, 3) rotation matrices (row-major, ``R @ v``) of unit quaternions; inputs are normalised."""
    q = quat_normalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack(
        [
            1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
        ],
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m: ArrayLike) -> FloatArray:
    """Unit quaternions (w >= 0) of rotation matrices by Shepperd's method.

    Shepperd picks whichever of w, x, y, z is largest to divide by, so no branch loses precision, including
    rotations by pi where the trace method breaks down. The result is normalised to absorb slight non-orthogonality.
    """
    m = _as_float(m)
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    choice = np.argmax(np.stack([trace, m00, m11, m22], axis=-1), axis=-1)

    def branch(big: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
        s = 2.0 * np.sqrt(np.maximum(big, 1e-300))
        return np.stack([0.25 * s, a / s, b / s, c / s], axis=-1)

    # Each branch gives (largest component, then the other three) in a fixed component layout.
    qw = branch(1.0 + trace, m21 - m12, m02 - m20, m10 - m01)  # [w, x, y, z]
    qx = branch(1.0 + m00 - m11 - m22, m21 - m12, m01 + m10, m02 + m20)  # [x, w, y, z]
    qy = branch(1.0 - m00 + m11 - m22, m02 - m20, m01 + m10, m12 + m21)  # [y, w, x, z]
    qz = branch(1.0 - m00 - m11 + m22, m10 - m01, m02 + m20, m12 + m21)  # [z, w, x, y]
    qx = qx[..., [1, 0, 2, 3]]
    qy = qy[..., [1, 2, 0, 3]]
    qz = qz[..., [1, 2, 3, 0]]
    c = choice[..., None]
    q = np.where(c == 0, qw, np.where(c == 1, qx, np.where(c == 2, qy, qz)))
    q = np.where(q[..., :1] < 0.0, -q, q)
    return quat_normalize(q)


# -- Euler angles ----------------------------------------------------------------------------------------------

def quat_from_euler(e: ArrayLike, order: str = "XYZ") -> FloatArray:
    """Quaternions from Blender Eulers; for order 'ABC' axis A is applied first: q = qC * qB * qA."""
    _check_order(order)
    e = _as_float(e)
    if e.shape[-1] != 3:
        raise ValueError("Euler arrays must have 3 components in the last dimension")
    q = np.zeros(e.shape[:-1] + (4,))
    q[..., 0] = 1.0
    for letter in order:
        axis = "XYZ".index(letter)
        half = 0.5 * e[..., axis]
        qa = np.zeros(e.shape[:-1] + (4,))
        qa[..., 0] = np.cos(half)
        qa[..., axis + 1] = np.sin(half)
        q = quat_mul(qa, q)
    return q


def _blender_matrix(q: FloatArray) -> FloatArray:
    """Blender's column-major ``mat[col][row]`` layout of q's rotation, for index-for-index Euler extraction."""
    return np.swapaxes(quat_to_matrix(q), -1, -2)


def _euler_candidates(q: ArrayLike, order: str) -> tuple[FloatArray, FloatArray]:
    """Both Euler solutions Blender derives from a rotation (mat3_normalized_to_eulO2); equal in gimbal lock."""
    i, j, k, parity = _check_order(order)
    m = _blender_matrix(quat_normalize(q))
    cy = np.hypot(m[..., i, i], m[..., i, j])
    locked = cy <= _EULER_HYPOT_EPSILON
    e1 = np.empty(m.shape[:-2] + (3,))
    e2 = np.empty_like(e1)
    e1[..., i] = np.where(locked, np.arctan2(-m[..., k, j], m[..., j, j]), np.arctan2(m[..., j, k], m[..., k, k]))
    e1[..., j] = np.arctan2(-m[..., i, k], cy)
    e1[..., k] = np.where(locked, 0.0, np.arctan2(m[..., i, j], m[..., i, i]))
    e2[..., i] = np.where(locked, e1[..., i], np.arctan2(-m[..., j, k], -m[..., k, k]))
    e2[..., j] = np.where(locked, e1[..., j], np.arctan2(-m[..., i, k], -cy))
    e2[..., k] = np.where(locked, 0.0, np.arctan2(-m[..., i, j], -m[..., i, i]))
    if parity:
        e1 = -e1
        e2 = -e2
    return e1, e2


def _compatible_euler(e: FloatArray, ref: FloatArray) -> FloatArray:
    """Blender's compatible_eul: unwrap each angle by whole turns towards the reference angle."""
    e = np.array(np.broadcast_to(e, np.broadcast_shapes(e.shape, ref.shape)), dtype=np.float64)
    e = e - _unwrap_offset(e - ref)
    d = e - ref
    # Blender's second pass: one axis still over half a turn away while the others are close.
    out = e.copy()
    half_pi = 0.5 * np.pi
    for a, b, c in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        cond = (np.abs(d[..., a]) > np.pi) & (np.abs(d[..., b]) < half_pi) & (np.abs(d[..., c]) < half_pi)
        out[..., a] = np.where(cond, e[..., a] - np.sign(d[..., a]) * _TWO_PI, e[..., a])
    return out


def euler_from_quat(q: ArrayLike, order: str = "XYZ", compat: ArrayLike | None = None) -> FloatArray:
    """Blender Eulers of quaternions, choosing the same solution as ``Quaternion.to_euler(order, compat)``.

    Without compat the solution with the smallest sum of absolute angles wins; with compat (reference Eulers)
    both solutions are unwrapped by whole turns towards the reference and the nearer one (L1) wins, which keeps
    keyed Euler curves free of flips.
    """
    e1, e2 = _euler_candidates(q, order)
    if compat is None:
        d1 = np.sum(np.abs(e1), axis=-1)
        d2 = np.sum(np.abs(e2), axis=-1)
    else:
        ref = _as_float(compat)
        e1 = _compatible_euler(e1, ref)
        e2 = _compatible_euler(e2, ref)
        d1 = np.sum(np.abs(e1 - ref), axis=-1)
        d2 = np.sum(np.abs(e2 - ref), axis=-1)
    return np.where((d1 > d2)[..., None], e2, e1)


def euler_make_continuous(e: ArrayLike, order: str = "XYZ", axis: int = 0) -> FloatArray:
    """Re-express a time series of Eulers so each row is compatible with the previous one (the first is kept).

    Equivalent to calling ``euler_from_quat(quat, order, compat=previous_result)`` frame after frame, but
    without a Python loop: each frame's choice between Blender's two solutions depends only on the previous
    frame's choice, a two-state map that composes with a log-depth scan; the whole-turn unwrapping then
    becomes a cumulative sum of wrapped differences. A step of exactly half a turn is a tie (+pi and -pi are
    equally near); there the result may sit a whole turn away from the frame-by-frame one, equally continuous.
    """
    _check_order(order)
    e = _as_float(e)
    if e.ndim < 2:
        return e.copy()
    time_axis = axis % (e.ndim - 1) if axis < 0 else axis
    if time_axis >= e.ndim - 1:
        raise ValueError("axis must index a leading (non-component) dimension")
    et = np.moveaxis(e, time_axis, 0)
    n = et.shape[0]
    if n < 2:
        return e.copy()
    c1, c2 = _euler_candidates(quat_from_euler(et[1:], order), order)
    cand = np.stack([c1, c2], axis=0)  # (2, n-1, ..., 3): solution family, frame, ..., angle

    def choose(diff0: FloatArray, diff1: FloatArray) -> NDArray[np.intp]:
        # Blender keeps solution 1 on ties (it only switches when d1 > d2).
        d0 = np.sum(np.abs(diff0), axis=-1)
        d1 = np.sum(np.abs(diff1), axis=-1)
        return (d0 > d1).astype(np.intp)

    first = choose(_wrap_angle(cand[0, 0] - et[0]), _wrap_angle(cand[1, 0] - et[0]))
    states = np.empty(cand.shape[1:-1], dtype=np.intp)
    states[0] = first
    if n > 2:
        prev = cand[:, :-1]  # families at frames 0..n-3 (relative to et[1:])
        nxt = cand[:, 1:]
        # trans[t, ..., s] = family chosen at frame t+1 given family s at frame t.
        trans = np.stack(
            [choose(_wrap_angle(nxt[0] - prev[s]), _wrap_angle(nxt[1] - prev[s])) for s in (0, 1)], axis=-1
        )
        # Inclusive scan of map composition: scan[t] = trans[t] o trans[t-1] o ... o trans[0].
        scan = trans.copy()
        offset = 1
        while offset < scan.shape[0]:
            composed = np.take_along_axis(scan[offset:], scan[:-offset], axis=-1)
            scan[offset:] = composed
            offset *= 2
        states[1:] = np.take_along_axis(scan, np.broadcast_to(first, scan.shape[:-1])[..., None], axis=-1)[..., 0]
    chosen = np.where((states == 0)[..., None], cand[0], cand[1])
    steps = np.empty_like(chosen)
    steps[0] = _wrap_angle(chosen[0] - et[0])
    steps[1:] = _wrap_angle(chosen[1:] - chosen[:-1])
    out = np.concatenate([et[:1], et[:1] + np.cumsum(steps, axis=0)], axis=0)
    return np.moveaxis(out, 0, time_axis)


# -- axis-angle ------------------------------------------------------------------------------------------------

def quat_from_axis_angle(aa: ArrayLike) -> FloatArray:
    """Quaternions from Blender axis-angle ``[angle, x, y, z]``; a zero axis gives the identity like Blender."""
    aa = _as_float(aa)
    if aa.shape[-1] != 4:
        raise ValueError("axis-angle arrays must be [angle, x, y, z] in the last dimension")
    angle = aa[..., 0]
    axis = aa[..., 1:]
    n = _norm(axis)
    zero = n == 0.0
    unit = axis / np.where(zero, 1.0, n)[..., None]
    half = 0.5 * angle
    q = np.concatenate([np.cos(half)[..., None], unit * np.sin(half)[..., None]], axis=-1)
    return np.where(zero[..., None], np.array([1.0, 0.0, 0.0, 0.0]), q)


def axis_angle_from_quat(q: ArrayLike, compat: ArrayLike | None = None) -> FloatArray:
    """Blender axis-angle ``[angle, x, y, z]`` of quaternions, unit axis.

    Without compat this matches Blender: angle = 2*acos(w) in [0, 2*pi] and the identity has axis (0, 1, 0).
    With compat (reference axis-angles) the equivalent form closest to the reference is chosen, either
    (angle + 2*pi*k, axis) or (-angle + 2*pi*k, -axis), so a keyed time series has no axis flips or angle jumps.
    """
    q = quat_normalize(q)
    w = np.clip(q[..., 0], -1.0, 1.0)
    v = q[..., 1:]
    s = _norm(v)
    angle = 2.0 * np.arctan2(s, w)
    zero = s == 0.0
    # Scaled up before dividing: a subnormal vector part's norm is rounded too coarsely to make a unit axis.
    big = np.max(np.abs(v), axis=-1, keepdims=True)
    scaled = v / np.where(big > 0.0, big, 1.0)
    axis = scaled / np.where(zero, 1.0, np.sqrt(np.sum(scaled * scaled, axis=-1)))[..., None]
    axis = np.where(zero[..., None], np.array([0.0, 1.0, 0.0]), axis)
    if compat is None:
        return np.concatenate([angle[..., None], axis], axis=-1)
    ref = _as_float(compat)
    ref_angle = ref[..., 0]
    ref_axis = ref[..., 1:]
    options = []
    for sign in (1.0, -1.0):
        a = sign * angle
        a = a + _TWO_PI * np.round((ref_angle - a) / _TWO_PI)
        ax = sign * axis
        dist = (a - ref_angle) ** 2 + np.sum((ax - ref_axis) ** 2, axis=-1)
        options.append((a, ax, dist))
    (a1, ax1, d1), (a2, ax2, d2) = options
    first = np.concatenate([a1[..., None], ax1], axis=-1)
    second = np.concatenate([a2[..., None], ax2], axis=-1)
    return np.where((d2 < d1)[..., None], second, first)


# -- rotation-mode dispatch ------------------------------------------------------------------------------------

def quat_from_rotation_mode(values: ArrayLike, mode: str) -> FloatArray:
    """Unit quaternions from a bone's rotation values in any Blender ``rotation_mode``."""
    values = _as_float(values)
    if mode == "QUATERNION":
        if values.shape[-1] != 4:
            raise ValueError("QUATERNION values must have 4 components")
        return quat_normalize(values)
    if mode == "AXIS_ANGLE":
        return quat_from_axis_angle(values)
    if mode in _ORDER_INFO:
        return quat_from_euler(values, mode)
    raise ValueError(f"unknown rotation mode {mode!r}; expected one of {ROTATION_MODES}")


def quat_to_rotation_mode(q: ArrayLike, mode: str, compat: ArrayLike | None = None) -> FloatArray:
    """Rotation values for a Blender ``rotation_mode``; compat (same layout) picks the form nearest to it."""
    if mode == "QUATERNION":
        q = quat_normalize(q)
        return q if compat is None else quat_match_sign(q, compat)
    if mode == "AXIS_ANGLE":
        return axis_angle_from_quat(q, compat)
    if mode in _ORDER_INFO:
        return euler_from_quat(q, mode, compat)
    raise ValueError(f"unknown rotation mode {mode!r}; expected one of {ROTATION_MODES}")
