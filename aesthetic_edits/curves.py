# SPDX-License-Identifier: GPL-3.0-or-later
"""A numpy evaluator for Blender F-curves that reproduces ``FCurve.evaluate``.

Edits measure and plot curves away from Blender (tests, benchmarks, the engine itself), so this follows
Blender's evaluator (``fcurve_eval_keyframes`` in ``blenkernel/intern/fcurve.cc`` and ``BLI_easing``) case by
case: the interpolation of the key on the left of a segment applies, times within 1e-4 frames of a key snap to
it, Bezier handles are shortened so time stays monotonic and the cubic is solved the way Blender solves it, and
the Penner easings keep Blender's tweaks (normalised exponential, blended elastic).

Blender stores keys and computes in float32. Steep segments (long vertical handles, short elastic periods)
amplify float32 rounding to 1e-5 and more, so the segment maths here is done in float32 in Blender's order of
operations too; that keeps the agreement near float32 resolution (about 1e-7 relative) rather than 1e-5.

Inputs are the arrays ``keyframe_points.foreach_get`` returns, for keys sorted by frame as ``fcurve.update()``
leaves them. F-curve modifiers, drivers and the discrete/integer value flags are not modelled.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["DEFAULT_AMPLITUDE", "DEFAULT_BACK", "DEFAULT_PERIOD", "EASING", "INTERPOLATION", "evaluate"]

FloatArray = NDArray[np.float64]
F32Array = NDArray[np.float32]
IntArray = NDArray[np.int64]

# Blender's int enums as foreach_get returns them (checked on bpy 5.0.1). These follow DNA's
# eBezTriple_Interpolation, where the easing types come alphabetically after the three classic modes; the
# order of the UI menu (SINE, QUAD, CUBIC, ...) is not the numeric order.
INTERPOLATION: dict[str, int] = {
    "CONSTANT": 0,
    "LINEAR": 1,
    "BEZIER": 2,
    "BACK": 3,
    "BOUNCE": 4,
    "CIRC": 5,
    "CUBIC": 6,
    "ELASTIC": 7,
    "EXPO": 8,
    "QUAD": 9,
    "QUART": 10,
    "QUINT": 11,
    "SINE": 12,
}
EASING: dict[str, int] = {"AUTO": 0, "EASE_IN": 1, "EASE_OUT": 2, "EASE_IN_OUT": 3}

_CONSTANT, _LINEAR, _BEZIER = 0, 1, 2
_BACK, _BOUNCE, _CIRC, _CUBIC, _ELASTIC, _EXPO, _QUAD, _QUART, _QUINT, _SINE = range(3, 13)
_EASE_IN, _EASE_OUT, _EASE_IN_OUT = 1, 2, 3
# AUTO easing resolves per type in Blender: "out" for the overshooting types, "in" for all others.
_AUTO_IS_OUT = frozenset({_BACK, _BOUNCE, _ELASTIC})

# Values Blender gives keys made by keyframe_points.insert or the UI (keyframe_points.add leaves zeros).
DEFAULT_BACK = 1.70158
DEFAULT_AMPLITUDE = 0.8
DEFAULT_PERIOD = 4.1

_F = np.float32
_KEY_SNAP = _F(0.0001)  # the threshold of Blender's key search
KEY_SNAP = _KEY_SNAP  # (public: tracks snap times to keys the same way)
_FLT_EPSILON = _F(np.finfo(np.float32).eps)
_PI = _F(np.pi)
_HALF_PI = _F(np.pi / 2.0)
_TWO_PI = _F(2.0) * _PI
_POW_MIN = _F(0.0009765625)  # 2^-10: Blender rescales exponential easing to pass through both keys
_POW_SCALE = _F(1.0) / (_F(1.0) - _POW_MIN)
_ROOT_MIN = _F(-1.0e-10)  # solve_cubic's accepted parameter range [SMALL, 1.000001]
_ROOT_MAX = _F(1.000001)


def _enum_array(values: ArrayLike, table: dict[str, int], n: int, name: str) -> IntArray:
    """Accept either foreach_get ints or RNA identifiers, so callers can pass whichever they hold."""
    arr = np.asarray(values)
    if arr.dtype.kind in "US" or arr.dtype == object:
        try:
            arr = np.array([table[str(v)] for v in arr.ravel()], dtype=np.int64).reshape(arr.shape)
        except KeyError as exc:
            raise ValueError(f"unknown {name} {exc.args[0]!r}") from None
    return np.broadcast_to(arr.astype(np.int64), (n,))


def _per_key(values: ArrayLike | None, default: float, n: int) -> F32Array:
    if values is None:
        return np.full(n, default, dtype=np.float32)
    return np.broadcast_to(np.asarray(values, dtype=np.float32), (n,))


def _sin(x: F32Array) -> F32Array:
    # Evaluated in double and rounded: glibc's sinf/cosf/powf are (nearly) correctly rounded, numpy's float32
    # SIMD versions can be an ulp off.
    return np.sin(x.astype(np.float64)).astype(np.float32)


def _cos(x: F32Array) -> F32Array:
    return np.cos(x.astype(np.float64)).astype(np.float32)


def _pow2(x: F32Array) -> F32Array:
    return np.power(2.0, x.astype(np.float64)).astype(np.float32)


def _asin(x: F32Array) -> F32Array:
    return np.arcsin(x.astype(np.float64)).astype(np.float32)


# -- Penner easings, as Blender's BLI_easing computes them (float32, same operation order) ------------------
# Arguments: time since the segment's first key, its value, the change to the next key, the segment's
# duration, then the left key's back, amplitude and period.

EasingFn = Callable[[F32Array, F32Array, F32Array, F32Array, F32Array, F32Array, F32Array], F32Array]


def _linear(t: F32Array, b: F32Array, c: F32Array, d: F32Array) -> F32Array:
    return c * t / d + b


def _back_in(t: F32Array, b: F32Array, c: F32Array, d: F32Array, o: F32Array, *_: F32Array) -> F32Array:
    t = t / d
    return c * t * t * ((o + 1) * t - o) + b


def _back_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, o: F32Array, *_: F32Array) -> F32Array:
    t = t / d - 1
    return c * (t * t * ((o + 1) * t + o) + 1) + b


def _back_in_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, o: F32Array, *_: F32Array) -> F32Array:
    o = o * _F(1.525)
    t = t / (d / 2)
    lo = c / 2 * (t * t * ((o + 1) * t - o)) + b
    t2 = t - 2
    hi = c / 2 * (t2 * t2 * ((o + 1) * t2 + o) + 2) + b
    return np.where(t < 1, lo, hi)


def _bounce_out_core(t: F32Array, b: F32Array | float, c: F32Array, d: F32Array) -> F32Array:
    t = t / d
    t2 = t - _F(1.5) / _F(2.75)
    t3 = t - _F(2.25) / _F(2.75)
    t4 = t - _F(2.625) / _F(2.75)
    k = _F(7.5625)
    return np.select(
        [t < 1 / _F(2.75), t < 2 / _F(2.75), t < _F(2.5) / _F(2.75)],
        [
            c * (k * t * t) + b,
            c * ((k * t2) * t2 + _F(0.75)) + b,
            c * ((k * t3) * t3 + _F(0.9375)) + b,
        ],
        c * ((k * t4) * t4 + _F(0.984375)) + b,
    )


def _bounce_in_core(t: F32Array, b: F32Array | float, c: F32Array, d: F32Array) -> F32Array:
    return c - _bounce_out_core(d - t, _F(0), c, d) + b


def _bounce_in(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    return _bounce_in_core(t, b, c, d)


def _bounce_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    return _bounce_out_core(t, b, c, d)


def _bounce_in_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    lo = _bounce_in_core(t * 2, _F(0), c, d) * _F(0.5) + b
    hi = _bounce_out_core(t * 2 - d, _F(0), c, d) * _F(0.5) + c * _F(0.5) + b
    return np.where(t < d / 2, lo, hi)


def _sqrt(x: F32Array) -> F32Array:
    # Where Blender's sqrtf would see a rounding-negative argument it returns NaN; those cases sit exactly on
    # a key, where the key snap has already answered, so clamping only silences numpy.
    return np.sqrt(np.maximum(x, _F(0)))


def _circ_in(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    t = t / d
    return -c * (_sqrt(1 - t * t) - 1) + b


def _circ_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    t = t / d - 1
    return c * _sqrt(1 - t * t) + b


def _circ_in_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    t = t / (d / 2)
    lo = -c / 2 * (_sqrt(1 - t * t) - 1) + b
    t2 = t - 2
    hi = c / 2 * (_sqrt(1 - t2 * t2) + 1) + b
    return np.where(t < 1, lo, hi)


def _prod(t: F32Array, p: int) -> F32Array:
    """t multiplied p times left to right, as the C code writes it (numpy's ** may round differently)."""
    out = t
    for _ in range(p - 1):
        out = out * t
    return out


def _scaled(c: F32Array, t: F32Array, p: int) -> F32Array:
    """``c * t * t ...`` (p factors of t) evaluated left to right like C, for matching float32 rounding."""
    out = c
    for _ in range(p):
        out = out * t
    return out


def _power_in(p: int) -> EasingFn:
    def fn(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
        return _scaled(c, t / d, p) + b
    return fn


def _power_out(p: int) -> EasingFn:
    def fn(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
        if p == 2:
            t = t / d
            return -c * t * (t - 2) + b
        t = t / d - 1
        if p == 4:
            return -c * (_prod(t, 4) - 1) + b
        return c * (_prod(t, p) + 1) + b
    return fn


def _power_in_out(p: int) -> EasingFn:
    def fn(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
        t = t / (d / 2)
        lo = _scaled(c / 2, t, p) + b
        if p == 2:
            t1 = t - 1
            hi = -c / 2 * (t1 * (t1 - 2) - 1) + b
        elif p == 4:
            t2 = t - 2
            hi = -c / 2 * (_prod(t2, 4) - 2) + b
        else:
            t2 = t - 2
            hi = c / 2 * (_prod(t2, p) + 2) + b
        return np.where(t < 1, lo, hi)
    return fn


def _expo_in_core(t: F32Array, b: F32Array, c: F32Array, d: F32Array) -> F32Array:
    val = c * (_pow2(10 * (t / d - 1)) - _POW_MIN) * _POW_SCALE + b
    return np.where(t == 0, b, val)


def _expo_out_core(t: F32Array, b: F32Array, c: F32Array, d: F32Array) -> F32Array:
    val = c * (1 - (_pow2(-10 * t / d) - _POW_MIN) * _POW_SCALE) + b
    return np.where(t == 0, b, val)


def _expo_in(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    return _expo_in_core(t, b, c, d)


def _expo_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    return _expo_out_core(t, b, c, d)


def _expo_in_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    hd = d / _F(2)
    hc = c / _F(2)
    return np.where(t <= hd, _expo_in_core(t, b, hc, hd), _expo_out_core(t - hd, b + hc, hc, hd))


def _sine_in(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    return -c * _cos(t / d * _HALF_PI) + c + b


def _sine_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    return c * _sin(t / d * _HALF_PI) + b


def _sine_in_out(t: F32Array, b: F32Array, c: F32Array, d: F32Array, *_: F32Array) -> F32Array:
    return -c / 2 * (_cos(_PI * t / d) - 1) + b


def _elastic_setup(
    u: F32Array, c: F32Array, d: F32Array, amp: F32Array, per: F32Array, default_period: np.float32
) -> tuple[F32Array, F32Array, F32Array, F32Array]:
    """Blender's shared elastic set-up: the period default, the phase s, the blend factor f, the amplitude.

    With an amplitude below the change Blender shrinks the wobble to that amplitude (elastic_blend), fading
    back to full size close to the key so the curve still lands on it.
    """
    per = np.where(per == 0, d * default_period, per)
    weak = (amp == 0) | (amp < np.abs(c))
    safe_amp = np.where(weak, _F(1), amp)
    s = np.where(weak, per / 4, per / (2 * _PI) * _asin(np.clip(c / safe_amp, -1, 1)))
    has_change = c != 0
    f = np.where(amp != 0, _F(1) * (amp / np.where(has_change, np.abs(c), _F(1))), _F(0))
    reach = np.abs(s)
    x = np.abs(u * d)
    near = x < reach
    lfac = x / np.where(near, reach, _F(1))
    f = np.where(near, (f * lfac) + (1 - lfac), f)
    f = np.where(weak & has_change, f, _F(1))
    return per, s, f, np.where(weak, c, amp)


def _elastic_in(
    t: F32Array, b: F32Array, c: F32Array, d: F32Array, _o: F32Array, amp: F32Array, per: F32Array
) -> F32Array:
    u = t / d
    end = u == 1
    u = u - 1
    per, s, f, a = _elastic_setup(u, c, d, amp, per, _F(0.3))
    val = (-f * (a * _pow2(10 * u) * _sin((u * d - s) * (2 * _PI) / per))) + b
    return np.where(t == 0, b, np.where(end, b + c, val))


def _elastic_out(
    t: F32Array, b: F32Array, c: F32Array, d: F32Array, _o: F32Array, amp: F32Array, per: F32Array
) -> F32Array:
    u = t / d
    end = u == 1
    u = -u
    per, s, f, a = _elastic_setup(u, c, d, amp, per, _F(0.3))
    val = (f * (a * _pow2(10 * u) * _sin((u * d - s) * (2 * _PI) / per))) + c + b
    return np.where(t == 0, b, np.where(end, b + c, val))


def _elastic_in_out(
    t: F32Array, b: F32Array, c: F32Array, d: F32Array, _o: F32Array, amp: F32Array, per: F32Array
) -> F32Array:
    u = t / (d / 2)
    end = u == 2
    u = u - 1
    per, s, f, a = _elastic_setup(u, c, d, amp, per, _F(0.3) * _F(1.5))
    lo = ((f * _F(-0.5)) * (a * _pow2(10 * u) * _sin((u * d - s) * (2 * _PI) / per))) + b
    v = -u
    hi = ((f * _F(0.5)) * (a * _pow2(10 * v) * _sin((v * d - s) * (2 * _PI) / per))) + c + b
    return np.where(t == 0, b, np.where(end, b + c, np.where(u < 0, lo, hi)))


_EASINGS: dict[int, tuple[EasingFn, EasingFn, EasingFn]] = {
    _BACK: (_back_in, _back_out, _back_in_out),
    _BOUNCE: (_bounce_in, _bounce_out, _bounce_in_out),
    _CIRC: (_circ_in, _circ_out, _circ_in_out),
    _CUBIC: (_power_in(3), _power_out(3), _power_in_out(3)),
    _ELASTIC: (_elastic_in, _elastic_out, _elastic_in_out),
    _EXPO: (_expo_in, _expo_out, _expo_in_out),
    _QUAD: (_power_in(2), _power_out(2), _power_in_out(2)),
    _QUART: (_power_in(4), _power_out(4), _power_in_out(4)),
    _QUINT: (_power_in(5), _power_out(5), _power_in_out(5)),
    _SINE: (_sine_in, _sine_out, _sine_in_out),
}


# -- Bezier segments -------------------------------------------------------------------------------------------

def _first_root(c0: FloatArray, c1: FloatArray, c2: FloatArray, c3: FloatArray) -> tuple[F32Array, NDArray]:
    """Blender's solve_cubic: the first root it reports inside [SMALL, 1.000001], and whether there was one.

    Blender's candidate order matters when two roots fall in range (near a segment's ends), so each
    closed-form branch is reproduced with its candidates in the same order.
    """
    m = c0.shape[0]
    cands = np.full((m, 3), np.nan, dtype=np.float32)
    with np.errstate(all="ignore"):
        cubic = c3 != 0.0
        sc3 = np.where(cubic, c3, 1.0)
        a = c2 / sc3 / 3.0
        b = c1 / sc3
        c = c0 / sc3
        p = b / 3.0 - a * a
        q = (2.0 * a * a * a - a * b + c) / 2.0
        disc = q * q + p * p * p
        one = cubic & (disc > 0.0)
        st = np.sqrt(np.where(one, disc, 0.0))
        cands[:, 0] = np.where(one, (np.cbrt(-q + st) + np.cbrt(-q - st) - a).astype(np.float32), cands[:, 0])
        two = cubic & (disc == 0.0)
        t2 = np.cbrt(-q)
        cands[:, 0] = np.where(two, (2.0 * t2 - a).astype(np.float32), cands[:, 0])
        cands[:, 1] = np.where(two, (-t2 - a).astype(np.float32), cands[:, 1])
        three = cubic & (disc < 0.0)
        phi = np.arccos(-q / np.sqrt(-(p * p * p)))
        t3 = np.sqrt(-p)
        pc = np.cos(phi / 3.0)
        qs = np.sqrt(3.0 - 3.0 * pc * pc)
        cands[:, 0] = np.where(three, (2.0 * t3 * pc - a).astype(np.float32), cands[:, 0])
        cands[:, 1] = np.where(three, (-t3 * (pc + qs) - a).astype(np.float32), cands[:, 1])
        cands[:, 2] = np.where(three, (-t3 * (pc - qs) - a).astype(np.float32), cands[:, 2])
        # Degree drops: quadratic, linear, or the constant case (a root at 0 when c0 == 0).
        quad = ~cubic & (c2 != 0.0)
        sa = np.where(quad, c2, 1.0)
        dq = c1 * c1 - 4.0 * c2 * c0
        two_q = quad & (dq > 0.0)
        sq = np.sqrt(np.where(two_q, dq, 0.0))
        cands[:, 0] = np.where(two_q, ((-c1 - sq) / (2.0 * sa)).astype(np.float32), cands[:, 0])
        cands[:, 1] = np.where(two_q, ((-c1 + sq) / (2.0 * sa)).astype(np.float32), cands[:, 1])
        one_q = quad & (dq == 0.0)
        cands[:, 0] = np.where(one_q, (-c1 / (2.0 * sa)).astype(np.float32), cands[:, 0])
        lin = ~cubic & (c2 == 0.0) & (c1 != 0.0)
        cands[:, 0] = np.where(lin, (-c0 / np.where(lin, c1, 1.0)).astype(np.float32), cands[:, 0])
        const = ~cubic & (c2 == 0.0) & (c1 == 0.0) & (c0 == 0.0)
        cands[:, 0] = np.where(const, np.float32(0.0), cands[:, 0])
        valid = (cands >= _ROOT_MIN) & (cands <= _ROOT_MAX)
    found = valid.any(axis=1)
    first = np.argmax(valid, axis=1)
    return cands[np.arange(m), first], found


def _bezier(f: F32Array, v1: F32Array, v2: F32Array, v3: F32Array, v4: F32Array) -> F32Array:
    """Blender's Bezier segment value: handle correction, findzero on x, then berekeny on y (float32)."""
    v2 = v2.copy()
    v3 = v3.copy()
    # fcurve.update() keeps each handle on its key's side in time; mirror that for arrays that skipped it.
    v2[:, 0] = np.maximum(v2[:, 0], v1[:, 0])
    v3[:, 0] = np.minimum(v3[:, 0], v4[:, 0])
    flat = (
        (np.abs(v1[:, 1] - v4[:, 1]) < _FLT_EPSILON)
        & (np.abs(v2[:, 1] - v3[:, 1]) < _FLT_EPSILON)
        & (np.abs(v3[:, 1] - v4[:, 1]) < _FLT_EPSILON)
    )
    # BKE_fcurve_correct_bezpart: a handle longer (in time) than the segment is shortened along itself.
    span = v4[:, 0] - v1[:, 0]
    h1 = v1 - v2
    h2 = v4 - v3
    len1 = np.abs(h1[:, 0])
    len2 = np.abs(h2[:, 0])
    fix1 = (len1 > span)[:, None]
    fix2 = (len2 > span)[:, None]
    fac1 = (span / np.where(fix1[:, 0], len1, _F(1)))[:, None]
    fac2 = (span / np.where(fix2[:, 0], len2, _F(1)))[:, None]
    v2 = np.where(fix1, v1 - fac1 * h1, v2)
    v3 = np.where(fix2, v4 - fac2 * h2, v3)

    # findzero: coefficients rounded in float32, the cubic solved in double, the root stored as float32.
    q0, q1, q2, q3 = v1[:, 0], v2[:, 0], v3[:, 0], v4[:, 0]
    c0 = (q0 - f).astype(np.float64)
    c1 = (_F(3) * (q1 - q0)).astype(np.float64)
    c2 = (_F(3) * ((q0 - _F(2) * q1) + q2)).astype(np.float64)
    c3 = ((q3 - q0) + _F(3) * (q1 - q2)).astype(np.float64)
    t, found = _first_root(c0, c1, c2, c3)

    # berekeny: the power-basis cubic in y, in float32.
    f1, f2, f3, f4 = v1[:, 1], v2[:, 1], v3[:, 1], v4[:, 1]
    k0 = f1
    k1 = _F(3) * (f2 - f1)
    k2 = _F(3) * ((f1 - _F(2) * f2) + f3)
    k3 = (f4 - f1) + _F(3) * (f2 - f3)
    tt = t * t
    y = ((k0 + t * k1) + tt * k2) + (tt * t) * k3
    # Blender returns 0 when its solver finds no root in range (not expected after the handle correction).
    y = np.where(found, y, _F(0))
    return np.where(flat, v1[:, 1], y)


# -- the evaluator ---------------------------------------------------------------------------------------------

def _extrapolate(
    f: F32Array,
    end: int,
    neighbour: int,
    handle: F32Array,
    co: F32Array,
    interpolation: IntArray,
    linear: bool,
) -> F32Array:
    """Beyond an end key: its value, or a line along its handle (or towards its neighbour for linear keys)."""
    x_end, y_end = co[end]
    if not linear or interpolation[end] == _CONSTANT:
        return np.full(f.shape, y_end)
    if interpolation[end] == _LINEAR:
        if len(co) == 1:
            return np.full(f.shape, y_end)
        fac = co[neighbour, 0] - x_end
        if fac == 0:
            return np.full(f.shape, y_end)
        fac = (co[neighbour, 1] - y_end) / fac
    else:
        fac = x_end - handle[0]
        if fac == 0:
            return np.full(f.shape, y_end)
        fac = (y_end - handle[1]) / fac
    return y_end - fac * (x_end - f)


def evaluate(
    co: ArrayLike,
    handle_left: ArrayLike,
    handle_right: ArrayLike,
    interpolation: ArrayLike,
    easing: ArrayLike,
    frames: ArrayLike,
    extrapolation: str = "CONSTANT",
    back: ArrayLike | None = None,
    amplitude: ArrayLike | None = None,
    period: ArrayLike | None = None,
) -> FloatArray:
    """F-curve values at frames, as ``fcurve.evaluate(frame)`` gives for each frame (modifiers aside).

    co, handle_left, handle_right are (n, 2) (frame, value) arrays sorted by frame; interpolation and easing
    are (n,) Blender enum ints (see INTERPOLATION, EASING) or their identifiers; back, amplitude, period are the
    per-key easing settings (None means the defaults of keys inserted in Blender). extrapolation is the
    F-curve's 'CONSTANT' or 'LINEAR'. Frames, like Blender's, are used as float32. Returns float64 values in the
    shape of frames.
    """
    if extrapolation not in ("CONSTANT", "LINEAR"):
        raise ValueError(f"extrapolation must be 'CONSTANT' or 'LINEAR', not {extrapolation!r}")
    co32 = np.asarray(co, dtype=np.float32).reshape(-1, 2)
    n = len(co32)
    frames_arr = np.asarray(frames, dtype=np.float64)
    f = frames_arr.ravel().astype(np.float32)
    if n == 0:
        return np.zeros(frames_arr.shape)
    hl = np.asarray(handle_left, dtype=np.float32).reshape(n, 2)
    hr = np.asarray(handle_right, dtype=np.float32).reshape(n, 2)
    ipo = _enum_array(interpolation, INTERPOLATION, n, "interpolation")
    ease = _enum_array(easing, EASING, n, "easing")
    back_k = _per_key(back, DEFAULT_BACK, n)
    amp_k = _per_key(amplitude, DEFAULT_AMPLITUDE, n)
    per_k = _per_key(period, DEFAULT_PERIOD, n)
    x = co32[:, 0]
    linear = extrapolation == "LINEAR"

    out = np.empty(f.shape, dtype=np.float32)
    before = f <= x[0]
    after = (f >= x[-1]) & ~before
    inside = ~(before | after)
    if np.any(before):
        out[before] = _extrapolate(f[before], 0, 1, hl[0], co32, ipo, linear)
    if np.any(after):
        out[after] = _extrapolate(f[after], n - 1, n - 2, hr[-1], co32, ipo, linear)
    if np.any(inside):
        out[inside] = _interpolate(f[inside], co32, hl, hr, ipo, ease, back_k, amp_k, per_k)
    return out.astype(np.float64).reshape(frames_arr.shape)


def evaluate_many(curves: list[tuple], frames: ArrayLike) -> FloatArray:
    """`evaluate` (constant extrapolation, default easing settings) of many curves at the same frames, in one
    batch: `curves` is [(co, handle_left, handle_right, interpolation, easing), ...] with foreach ints. Returns
    (len(frames), len(curves)) float64, each column to the bit what `evaluate` gives for that curve."""
    f = np.asarray(frames, dtype=np.float64).ravel().astype(np.float32)
    out = np.empty((len(curves), len(f)), dtype=np.float32)
    arrays = [[], [], [], [], []]
    segs, rows, frames_at = [], [], []
    start = 0
    for k, curve in enumerate(curves):
        co = np.asarray(curve[0], dtype=np.float32).reshape(-1, 2)
        n = len(co)
        if n == 0:
            out[k] = 0.0
            continue
        x = co[:, 0]
        before = f <= x[0]
        after = (f >= x[-1]) & ~before
        out[k, before] = co[0, 1]
        out[k, after] = co[-1, 1]
        inside = np.flatnonzero(~(before | after))
        if len(inside):
            arrays[0].append(co)
            for i in (1, 2):
                arrays[i].append(np.asarray(curve[i], dtype=np.float32).reshape(n, 2))
            arrays[3].append(np.broadcast_to(np.asarray(curve[3]).astype(np.int64), (n,)))
            arrays[4].append(np.broadcast_to(np.asarray(curve[4]).astype(np.int64), (n,)))
            segs.append(np.clip(np.searchsorted(x, f[inside], side="right") - 1, 0, n - 2) + start)
            rows.append(np.full(len(inside), k))
            frames_at.append(inside)
            start += n
    if segs:
        co, hl, hr = (np.concatenate(a) for a in arrays[:3])
        ipo, ease = np.concatenate(arrays[3]), np.concatenate(arrays[4])
        m = len(co)
        at = np.concatenate(frames_at)
        out[np.concatenate(rows), at] = _interpolate_at(
            f[at], np.concatenate(segs), co, hl, hr, ipo, ease, np.full(m, DEFAULT_BACK, dtype=np.float32),
            np.full(m, DEFAULT_AMPLITUDE, dtype=np.float32), np.full(m, DEFAULT_PERIOD, dtype=np.float32))
    return np.ascontiguousarray(out.T, dtype=np.float64)  # (C order, as callers' arithmetic expects it)


def _interpolate(
    f: F32Array,
    co: F32Array,
    hl: F32Array,
    hr: F32Array,
    ipo: IntArray,
    ease: IntArray,
    back: F32Array,
    amp: F32Array,
    per: F32Array,
) -> F32Array:
    """Values strictly between the first and last key, segment by segment type, vectorised over frames."""
    seg = np.clip(np.searchsorted(co[:, 0], f, side="right") - 1, 0, len(co) - 2)
    return _interpolate_at(f, seg, co, hl, hr, ipo, ease, back, amp, per)


def _interpolate_at(f: F32Array, seg: NDArray, co: F32Array, hl: F32Array, hr: F32Array, ipo: IntArray,
                    ease: IntArray, back: F32Array, amp: F32Array, per: F32Array) -> F32Array:
    """`_interpolate` with each frame's segment given (the key it follows): keys of many curves may be laid end
    to end, each frame's segment one of its own curve's."""
    x = co[:, 0]
    y = co[:, 1]
    val = np.empty(f.shape, dtype=np.float32)

    # Blender's key search treats a time within 1e-4 frames of a key as that key and returns its value.
    near_left = np.abs(f - x[seg]) <= _KEY_SNAP
    near_right = ~near_left & (np.abs(x[seg + 1] - f) <= _KEY_SNAP)
    val[near_left] = y[seg[near_left]]
    val[near_right] = y[seg[near_right] + 1]

    todo = ~(near_left | near_right)
    s = seg[todo]
    ft = f[todo]
    begin = y[s]
    change = y[s + 1] - y[s]
    duration = x[s + 1] - x[s]
    time = ft - x[s]
    kind = np.where(duration == 0, _CONSTANT, ipo[s])
    res = begin.copy()  # CONSTANT, zero-length and unknown types hold the left key's value

    lin = kind == _LINEAR
    if np.any(lin):
        res[lin] = _linear(time[lin], begin[lin], change[lin], duration[lin])
    bez = kind == _BEZIER
    if np.any(bez):
        sb = s[bez]
        res[bez] = _bezier(ft[bez], co[sb], hr[sb], hl[sb + 1], co[sb + 1])
    mode = ease[s]
    explicit = np.isin(mode, (_EASE_IN, _EASE_OUT, _EASE_IN_OUT))
    for ipo_type, fns in _EASINGS.items():
        of_type = kind == ipo_type
        if not np.any(of_type):
            continue
        resolved = np.where(explicit, mode, _EASE_OUT if ipo_type in _AUTO_IS_OUT else _EASE_IN)
        for which, fn in zip((_EASE_IN, _EASE_OUT, _EASE_IN_OUT), fns):
            m = of_type & (resolved == which)
            if np.any(m):
                sm = s[m]
                with np.errstate(all="ignore"):
                    res[m] = fn(time[m], begin[m], change[m], duration[m], back[sm], amp[sm], per[sm])
    val[todo] = res
    return val
