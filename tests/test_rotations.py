# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests for aesthetic_edits.rotations: algebraic properties, and agreement with Blender's own conversions.

The property tests are pure numpy. The Blender tests import bpy inside the test (skipped without it) and compare
with mathutils and with the pose-bone rotation-mode switch. mathutils stores float32, so those comparisons are
to float32 resolution (about 1e-6 rad), not double precision.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from aesthetic_edits import rotations as rot

ORDERS = rot.EULER_ORDERS
SETTINGS = settings(max_examples=120, deadline=None)

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
angles = st.floats(-3.0 * np.pi, 3.0 * np.pi, allow_nan=False, allow_infinity=False)


@st.composite
def unit_quats(draw: st.DrawFn) -> np.ndarray:
    q = np.array(draw(st.tuples(finite, finite, finite, finite)))
    assume(np.linalg.norm(q) > 1e-3)
    return q / np.linalg.norm(q)


@st.composite
def quat_batches(draw: st.DrawFn, min_size: int = 1, max_size: int = 8) -> np.ndarray:
    return np.stack(draw(st.lists(unit_quats(), min_size=min_size, max_size=max_size)))


@st.composite
def vectors(draw: st.DrawFn, scale: float = 1.0) -> np.ndarray:
    v = np.array(draw(st.tuples(finite, finite, finite))) * scale
    return v


def same_rotation(a: np.ndarray, b: np.ndarray, atol: float = 1e-9) -> bool:
    """Quaternions equal up to sign."""
    return bool(np.all(np.abs(np.abs(np.sum(a * b, axis=-1)) - 1.0) <= atol))


def rotation_angle(q: np.ndarray) -> np.ndarray:
    return np.linalg.norm(rot.quat_log(q), axis=-1)


# -- quaternion algebra ----------------------------------------------------------------------------------------

@SETTINGS
@given(st.tuples(finite, finite, finite, finite))
def test_normalize_gives_unit_length(raw: tuple[float, float, float, float]) -> None:
    q = rot.quat_normalize(np.array(raw) * 7.0)
    assert np.isclose(np.linalg.norm(q), 1.0)


def test_normalize_zero_is_identity() -> None:
    assert np.array_equal(rot.quat_normalize(np.zeros((2, 4))), [[1, 0, 0, 0], [1, 0, 0, 0]])


@SETTINGS
@given(unit_quats(), unit_quats(), unit_quats())
def test_mul_associative_and_inverse(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> None:
    left = rot.quat_mul(rot.quat_mul(a, b), c)
    right = rot.quat_mul(a, rot.quat_mul(b, c))
    assert np.allclose(left, right, atol=1e-12)
    assert np.allclose(rot.quat_mul(a * 3.0, rot.quat_inverse(a * 3.0)), [1, 0, 0, 0], atol=1e-12)
    assert np.allclose(rot.quat_conjugate(a), rot.quat_inverse(a), atol=1e-12)


@SETTINGS
@given(unit_quats(), unit_quats(), vectors())
def test_rotate_composes_like_mul_and_matches_matrix(a: np.ndarray, b: np.ndarray, v: np.ndarray) -> None:
    ab = rot.quat_mul(a, b)
    assert np.allclose(rot.quat_rotate(ab, v), rot.quat_rotate(a, rot.quat_rotate(b, v)), atol=1e-12)
    assert np.allclose(rot.quat_to_matrix(ab) @ v, rot.quat_rotate(ab, v), atol=1e-12)


def test_broadcasting_over_leading_dimensions() -> None:
    rng = np.random.default_rng(0)
    a = rot.quat_normalize(rng.normal(size=(5, 1, 4)))
    b = rot.quat_normalize(rng.normal(size=(1, 3, 4)))
    assert rot.quat_mul(a, b).shape == (5, 3, 4)
    assert rot.quat_slerp(a, b, np.linspace(0, 1, 3)).shape == (5, 3, 4)
    assert rot.quat_to_matrix(a).shape == (5, 1, 3, 3)
    assert rot.euler_from_quat(b, "ZXY").shape == (1, 3, 3)


# -- exponential map, slerp, blend -----------------------------------------------------------------------------

@SETTINGS
@given(unit_quats())
def test_log_exp_round_trip_short_path(q: np.ndarray) -> None:
    v = rot.quat_log(q)
    assert np.linalg.norm(v) <= np.pi + 1e-12
    assert same_rotation(rot.quat_exp(v), q, atol=1e-12)


@SETTINGS
@given(vectors(scale=3.0))
def test_exp_log_round_trip(v: np.ndarray) -> None:
    assume(np.linalg.norm(v) < np.pi - 1e-6)
    assert np.allclose(rot.quat_log(rot.quat_exp(v)), v, atol=1e-10)


@pytest.mark.parametrize("scale", [0.0, 1e-300, 1e-12, 1e-8, 1e-7, 1e-6, 1e-5])
def test_log_exp_near_identity(scale: float) -> None:
    v = np.array([0.3, -0.5, 0.8]) * scale
    q = rot.quat_exp(v)
    assert np.all(np.isfinite(q))
    assert np.isclose(np.linalg.norm(q), 1.0)
    assert np.allclose(rot.quat_log(q), v, rtol=1e-9, atol=1e-300)


@SETTINGS
@given(unit_quats(), unit_quats(), st.floats(-2.0, 3.0))
def test_blend_identities(base: np.ndarray, q: np.ndarray, factor: float) -> None:
    assert same_rotation(rot.quat_blend(base, q, 0.0), base, atol=1e-12)
    assert same_rotation(rot.quat_blend(base, q, 1.0), q, atol=1e-10)
    # Scaling about base multiplies the (short) angle from base, keeping the axis.
    delta = rot.quat_log(rot.quat_mul(rot.quat_conjugate(base), q))
    out = rot.quat_blend(base, q, factor)
    moved = rot.quat_mul(rot.quat_conjugate(base), out)
    assert same_rotation(moved, rot.quat_exp(factor * delta), atol=1e-10)
    # Blending twice by f then g from the same base is blending by f*g.
    twice = rot.quat_blend(base, rot.quat_blend(base, q, 0.5), factor)
    assume(abs(0.5 * factor) * np.linalg.norm(delta) < np.pi - 1e-6)
    assert same_rotation(twice, rot.quat_blend(base, q, 0.5 * factor), atol=1e-9)


@SETTINGS
@given(unit_quats(), unit_quats(), st.floats(0.0, 1.0))
def test_slerp_short_path_and_constant_speed(q0: np.ndarray, q1: np.ndarray, t: float) -> None:
    assert same_rotation(rot.quat_slerp(q0, q1, 0.0), q0, atol=1e-12)
    assert same_rotation(rot.quat_slerp(q0, -q1, 1.0), q1, atol=1e-10)
    mid = rot.quat_slerp(q0, q1, t)
    total = rotation_angle(rot.quat_mul(rot.quat_conjugate(q0), q1))
    assert total <= np.pi + 1e-12
    part = rotation_angle(rot.quat_mul(rot.quat_conjugate(q0), mid))
    assert np.isclose(part, t * total, atol=1e-9)
    assert np.allclose(rot.quat_slerp(q0, q1, t), rot.quat_slerp(q0, -q1, t), atol=1e-10)


# -- signs and continuity --------------------------------------------------------------------------------------

@SETTINGS
@given(quat_batches(), quat_batches())
def test_match_sign(q: np.ndarray, ref: np.ndarray) -> None:
    m = min(len(q), len(ref))
    out = rot.quat_match_sign(q[:m], ref[:m])
    assert np.all(np.sum(out * ref[:m], axis=-1) >= 0.0)
    assert same_rotation(out, q[:m])


@SETTINGS
@given(quat_batches(min_size=1, max_size=30), st.lists(st.booleans(), min_size=30, max_size=30))
def test_make_continuous(q: np.ndarray, flips: list[bool]) -> None:
    noisy = q * np.where(np.array(flips[: len(q)]), -1.0, 1.0)[:, None]
    out = rot.quat_make_continuous(noisy)
    assert np.array_equal(out[0], noisy[0])
    assert np.all(np.sum(out[1:] * out[:-1], axis=-1) >= 0.0)
    assert same_rotation(out, noisy)
    # The time axis can be any leading axis.
    side = rot.quat_make_continuous(np.stack([noisy, noisy], axis=0), axis=1)
    assert np.array_equal(side[0], out) and np.array_equal(side[1], out)


# -- vectors and matrices --------------------------------------------------------------------------------------

@SETTINGS
@given(vectors(), vectors())
def test_quat_between(u: np.ndarray, v: np.ndarray) -> None:
    assume(np.linalg.norm(u) > 1e-3 and np.linalg.norm(v) > 1e-3)
    q = rot.quat_between(u, v)
    uu, vv = u / np.linalg.norm(u), v / np.linalg.norm(v)
    assert np.isclose(np.linalg.norm(q), 1.0)
    assert np.allclose(rot.quat_rotate(q, uu), vv, atol=1e-9)
    # Minimal: the angle is the angle between the vectors.
    assert np.isclose(rotation_angle(q), np.arccos(np.clip(uu @ vv, -1, 1)), atol=1e-7)


@pytest.mark.parametrize(
    "u", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.3, -0.4, 0.866], [1e-8, 1, 0], [-2, 5, 1]]
)
def test_quat_between_opposite_and_equal(u: list[float]) -> None:
    u = np.array(u, dtype=float)
    q = rot.quat_between(u, -3.0 * u)
    assert np.all(np.isfinite(q)) and np.isclose(np.linalg.norm(q), 1.0)
    assert np.allclose(rot.quat_rotate(q, u), -u, atol=1e-12)
    assert np.allclose(rot.quat_between(u, 2.0 * u), [1, 0, 0, 0])
    assert np.array_equal(rot.quat_between(np.zeros(3), u), [1, 0, 0, 0])


@SETTINGS
@given(unit_quats())
def test_matrix_round_trip(q: np.ndarray) -> None:
    m = rot.quat_to_matrix(q)
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(m), 1.0)
    back = rot.matrix_to_quat(m)
    assert back[0] >= 0.0
    assert same_rotation(back, q, atol=1e-12)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]])
def test_matrix_to_quat_half_turns(axis: list[float]) -> None:
    a = np.array(axis, dtype=float) / np.linalg.norm(axis)
    for angle in (np.pi, np.pi - 1e-9, np.pi + 1e-9):
        q = rot.quat_from_axis_angle(np.concatenate([[angle], a]))
        assert same_rotation(rot.matrix_to_quat(rot.quat_to_matrix(q)), q, atol=1e-12)


# -- Euler angles ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", ORDERS)
def test_euler_order_semantics(order: str) -> None:
    """Blender's 'ABC' applies A first: R = R_C @ R_B @ R_A."""
    e = np.array([0.3, -0.7, 1.1])
    mats = {}
    for i, letter in enumerate("XYZ"):
        v = np.zeros(3)
        v[i] = e[i]
        mats[letter] = rot.quat_to_matrix(rot.quat_exp(v))
    expected = mats[order[2]] @ mats[order[1]] @ mats[order[0]]
    assert np.allclose(rot.quat_to_matrix(rot.quat_from_euler(e, order)), expected, atol=1e-12)


@SETTINGS
@given(quat_batches(), st.sampled_from(ORDERS))
def test_euler_round_trip(q: np.ndarray, order: str) -> None:
    e = rot.euler_from_quat(q, order)
    assert np.all(np.abs(e) <= np.pi + 1e-12)
    assert same_rotation(rot.quat_from_euler(e, order), q, atol=1e-9)


@SETTINGS
@given(unit_quats(), st.tuples(angles, angles, angles), st.sampled_from(ORDERS))
def test_euler_compat_is_closest(q: np.ndarray, ref: tuple[float, float, float], order: str) -> None:
    ref = np.array(ref)
    e = rot.euler_from_quat(q, order, compat=ref)
    assert same_rotation(rot.quat_from_euler(e, order), q, atol=1e-9)
    assert np.all(np.abs(e - ref) <= np.pi + 1e-9)
    # Nearer (L1) than either of Blender's two solutions, each unwrapped by whole turns towards ref.
    d = np.sum(np.abs(e - ref))
    for cand in rot._euler_candidates(q, order):
        unwrapped = ref + (cand - ref) - 2 * np.pi * np.round((cand - ref) / (2 * np.pi))
        assert d <= np.sum(np.abs(unwrapped - ref)) + 1e-9


def _sequential_continuous(e: np.ndarray, order: str) -> np.ndarray:
    out = [e[0]]
    for row in e[1:]:
        out.append(rot.euler_from_quat(rot.quat_from_euler(row, order), order, compat=out[-1]))
    return np.array(out)


@SETTINGS
@given(
    st.lists(st.tuples(angles, angles, angles), min_size=1, max_size=25),
    st.sampled_from(ORDERS),
    st.floats(0.0, 1.0),
)
def test_euler_make_continuous_matches_frame_by_frame(
    rows: list[tuple[float, float, float]], order: str, smooth: float
) -> None:
    raw = np.array(rows)
    # Mix jumpy rows with a smooth path so both the branch choice and the unwrapping get exercised.
    path = np.cumsum(raw * (0.05 + smooth * 0.3), axis=0)
    for e in (raw, path):
        out = rot.euler_make_continuous(e, order)
        seq = _sequential_continuous(e, order)
        assert same_rotation(rot.quat_from_euler(out, order), rot.quat_from_euler(e, order), atol=1e-9)
        steps = np.abs(np.diff(seq, axis=0))
        if not np.any(np.isclose(steps, np.pi, atol=1e-9)):
            assert np.allclose(out, seq, atol=1e-9)
        else:
            # A step of exactly half a turn is a tie: +pi and -pi are equally near, and the scan and the
            # frame-by-frame unwrapping may settle it differently. Both must be equally continuous.
            assert np.allclose(np.abs(np.diff(out, axis=0)).sum(-1), steps.sum(-1), atol=1e-9)
            turns = (out - seq) / (2 * np.pi)
            assert np.allclose(turns, np.round(turns), atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_make_continuous_unwraps_a_spin(order: str) -> None:
    """A joint spinning three turns about its first axis keys as one steadily growing angle."""
    t = np.linspace(0.0, 6.0 * np.pi, 200)
    e = np.zeros((200, 3))
    e[:, "XYZ".index(order[0])] = t
    e[:, "XYZ".index(order[1])] = 0.3 * np.sin(t)
    wrapped = rot.euler_from_quat(rot.quat_from_euler(e, order), order)
    wrapped[0] = e[0]
    out = rot.euler_make_continuous(wrapped, order)
    assert np.allclose(out, e, atol=1e-9)
    stacked = rot.euler_make_continuous(np.stack([wrapped, wrapped], axis=1), order, axis=0)
    assert np.allclose(stacked[:, 1], e, atol=1e-9)


# -- axis-angle and rotation modes -----------------------------------------------------------------------------

def test_axis_angle_identity_like_blender() -> None:
    assert np.array_equal(rot.axis_angle_from_quat([1.0, 0.0, 0.0, 0.0]), [0.0, 0.0, 1.0, 0.0])
    assert np.array_equal(rot.quat_from_axis_angle([2.0, 0.0, 0.0, 0.0]), [1.0, 0.0, 0.0, 0.0])


@SETTINGS
@given(unit_quats())
def test_axis_angle_round_trip(q: np.ndarray) -> None:
    aa = rot.axis_angle_from_quat(q)
    assert 0.0 <= aa[0] <= 2.0 * np.pi
    assert np.isclose(np.linalg.norm(aa[1:]), 1.0)
    assert same_rotation(rot.quat_from_axis_angle(aa), q, atol=1e-12)
    # Blender's angle is 2*acos(w): the sign of q is kept, not canonicalised.
    assert np.allclose(rot.quat_from_axis_angle(aa), q, atol=1e-9)


@SETTINGS
@given(unit_quats(), st.tuples(st.floats(-10.0, 10.0), finite, finite, finite))
def test_axis_angle_compat_is_closest(q: np.ndarray, ref: tuple[float, float, float, float]) -> None:
    ref = np.array(ref)
    aa = rot.axis_angle_from_quat(q, compat=ref)
    assert same_rotation(rot.quat_from_axis_angle(aa), q, atol=1e-9)
    plain = rot.axis_angle_from_quat(q)
    best = np.inf
    for sign in (1.0, -1.0):
        for k in range(-3, 4):
            cand = np.concatenate([[sign * plain[0] + 2 * np.pi * k], sign * plain[1:]])
            best = min(best, np.sum((cand - ref) ** 2))
    assert np.sum((aa - ref) ** 2) <= best + 1e-9


def test_axis_angle_series_stays_continuous() -> None:
    """A swing through the identity and past a half turn keys without axis flips or angle jumps."""
    angle = np.linspace(-1.0, 4.0, 300)
    axis = np.array([0.2, -0.5, 0.84])
    axis /= np.linalg.norm(axis)
    q = rot.quat_exp(angle[:, None] * axis)
    out = [rot.axis_angle_from_quat(q[0], compat=np.concatenate([[angle[0]], axis]))]
    for qi in q[1:]:
        out.append(rot.axis_angle_from_quat(qi, compat=out[-1]))
    out = np.array(out)
    assert np.allclose(out[:, 0], angle, atol=1e-9)
    assert np.allclose(out[:, 1:], axis, atol=1e-9)


@SETTINGS
@given(unit_quats(), st.sampled_from(rot.ROTATION_MODES))
def test_rotation_mode_dispatch_round_trip(q: np.ndarray, mode: str) -> None:
    values = rot.quat_to_rotation_mode(q, mode)
    assert values.shape == ((3,) if mode in ORDERS else (4,))
    assert same_rotation(rot.quat_from_rotation_mode(values, mode), q, atol=1e-9)
    ref = rot.quat_to_rotation_mode(-q, mode)
    compat = rot.quat_to_rotation_mode(q, mode, compat=ref)
    assert same_rotation(rot.quat_from_rotation_mode(compat, mode), q, atol=1e-9)


def test_rotation_mode_rejects_unknown() -> None:
    with pytest.raises(ValueError):
        rot.quat_from_rotation_mode([0.0, 0.0, 0.0], "XXY")
    with pytest.raises(ValueError):
        rot.euler_from_quat([1.0, 0.0, 0.0, 0.0], "xyz")


# -- agreement with Blender ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def bpy(blender) -> ModuleType:
    """Blender as a module (conftest's session fixture, with its isolated user resources)."""
    return blender


def _float32_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random unit quaternions exactly representable in float32, so both sides start from the same numbers."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.astype(np.float32).astype(np.float64)


# mathutils computes in float32: a few float32 ulps of pi, more when close to gimbal lock.
ANGLE_TOL = 2e-5
QUAT_TOL = 1e-6


@pytest.mark.parametrize("order", ORDERS)
def test_matches_mathutils_euler(bpy: ModuleType, order: str) -> None:
    import mathutils

    rng = np.random.default_rng(ORDERS.index(order))
    n = 300
    q = _float32_quats(rng, n)
    # Keep clear of gimbal lock and of ties between Blender's two solutions, where float32 rounding in
    # mathutils may legitimately pick the other (equivalent) branch.
    e1, e2 = rot._euler_candidates(q, order)
    i, j, k, _ = rot._ORDER_INFO[order]
    clear = (np.abs(np.cos(e1[:, j])) > 1e-2) & (np.abs(np.abs(e1).sum(1) - np.abs(e2).sum(1)) > 1e-4)
    assert clear.sum() > 0.9 * n

    ours = rot.euler_from_quat(q, order)
    theirs = np.array([tuple(mathutils.Quaternion(x).to_euler(order)) for x in q])
    assert np.abs(ours - theirs)[clear].max() < ANGLE_TOL

    ref = rng.uniform(-12.0, 12.0, size=(n, 3)).astype(np.float32).astype(np.float64)
    ours_c = rot.euler_from_quat(q, order, compat=ref)
    theirs_c = np.array(
        [tuple(mathutils.Quaternion(x).to_euler(order, mathutils.Euler(r, order))) for x, r in zip(q, ref)]
    )
    d1 = np.abs(rot._compatible_euler(e1, ref) - ref).sum(1)
    d2 = np.abs(rot._compatible_euler(e2, ref) - ref).sum(1)
    clear_c = (np.abs(np.cos(e1[:, j])) > 1e-2) & (np.abs(d1 - d2) > 1e-4)
    assert np.abs(ours_c - theirs_c)[clear_c].max() < ANGLE_TOL

    eul = rng.uniform(-7.0, 7.0, size=(n, 3)).astype(np.float32).astype(np.float64)
    ours_q = rot.quat_from_euler(eul, order)
    theirs_q = np.array([tuple(mathutils.Euler(x, order).to_quaternion()) for x in eul])
    assert np.abs(ours_q - theirs_q).max() < QUAT_TOL


def test_matches_mathutils_axis_angle(bpy: ModuleType) -> None:
    import mathutils

    rng = np.random.default_rng(7)
    q = _float32_quats(rng, 300)
    ours = rot.axis_angle_from_quat(q)
    theirs = []
    for x in q:
        axis, angle = mathutils.Quaternion(x).to_axis_angle()
        theirs.append((angle, *axis))
    assert np.abs(ours - np.array(theirs)).max() < ANGLE_TOL

    aa = rng.normal(size=(300, 4)).astype(np.float32).astype(np.float64)
    aa[:, 0] *= 3.0
    ours_q = rot.quat_from_axis_angle(aa)
    # mathutils wraps the angle into [-pi, pi] first, which can flip the sign of the quaternion.
    theirs_q = np.array([tuple(mathutils.Quaternion(x[1:], x[0])) for x in aa])
    assert np.abs(np.abs(np.sum(ours_q * theirs_q, axis=1)) - 1.0).max() < QUAT_TOL
    assert np.abs(rot.quat_match_sign(ours_q, theirs_q) - theirs_q).max() < QUAT_TOL


def test_matches_pose_bone_rotation_mode_switch(bpy: ModuleType) -> None:
    """Switching a pose bone's rotation_mode runs Blender's C conversions (BKE_rotMode_change_values)."""
    arm = bpy.data.armatures.new("RotTestArm")
    obj = bpy.data.objects.new("RotTestArm", arm)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    bone = arm.edit_bones.new("bone")
    bone.head, bone.tail = (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    bpy.ops.object.mode_set(mode="POSE")
    try:
        pb = obj.pose.bones["bone"]
        rng = np.random.default_rng(11)
        q = _float32_quats(rng, 60)
        q[0] = (1.0, 0.0, 0.0, 0.0)
        for mode in ("AXIS_ANGLE",) + ORDERS:
            for x in q:
                pb.rotation_mode = "QUATERNION"
                pb.rotation_quaternion = x
                pb.rotation_mode = mode
                got = np.array(pb.rotation_axis_angle if mode == "AXIS_ANGLE" else pb.rotation_euler)
                ours = rot.quat_to_rotation_mode(x, mode)
                if mode in ORDERS:
                    e1, e2 = rot._euler_candidates(x, mode)
                    if abs(np.abs(e1).sum() - np.abs(e2).sum()) < 1e-4:
                        continue
                assert np.abs(ours - got).max() < ANGLE_TOL, (mode, x, ours, got)
                # And back: Blender's values -> quaternion.
                pb.rotation_mode = "QUATERNION"
                back = np.array(pb.rotation_quaternion)
                assert np.abs(rot.quat_from_rotation_mode(got, mode) - back).max() < QUAT_TOL
        pb.rotation_mode = "QUATERNION"
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        pb.rotation_mode = "AXIS_ANGLE"
        assert np.array_equal(np.array(pb.rotation_axis_angle), rot.axis_angle_from_quat([1.0, 0.0, 0.0, 0.0]))
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
        bpy.data.objects.remove(obj)
        bpy.data.armatures.remove(arm)


@pytest.mark.parametrize("v", [[-1, 5e-324, 0], [-1, 1e-160, 0], [-0.5, 1e-200, 3e-170], [-2, 0, 1e-155]])
def test_quat_between_nearly_opposite_with_underflowing_axis(v: list[float]) -> None:
    """A half turn whose axis is too small to square (found by hypothesis) is still a half turn, not the identity."""
    u = np.array([1.0, 0.0, 0.0])
    q = rot.quat_between(u, np.array(v, dtype=float))
    assert np.isclose(np.linalg.norm(q), 1.0)
    assert np.allclose(rot.quat_rotate(q, u), [-1.0, 0.0, 0.0], atol=1e-12)
    assert np.isclose(rotation_angle(q), np.pi)


def test_axis_angle_of_a_subnormal_turn_has_a_unit_axis() -> None:
    """Found by hypothesis: a vector part of subnormals (5e-324) once gave the axis (0, 1, 1)."""
    aa = rot.axis_angle_from_quat(np.array([1.0, 0.0, 5e-324, 5e-324]))
    assert np.isclose(np.linalg.norm(aa[1:]), 1.0)
    assert np.allclose(aa[1:], [0.0, np.sqrt(0.5), np.sqrt(0.5)])


def test_runs_made_continuous_together_are_each_run_alone():
    """`log_make_continuous_runs` makes each run of rotation vectors continuous in one batch: row for row what
    `log_make_continuous` gives each run alone (runs of one row, flips across a run's boundary ignored)."""
    rng = np.random.default_rng(4)
    runs = []
    for n in (1, 5, 40, 2, 90, 1, 30):
        angle = np.cumsum(rng.uniform(0.05, 0.4, n)) + rng.uniform(2.5, 3.5)  # passes the half turn
        axis = rng.normal(size=3)
        v = rot.quat_log(rot.quat_exp(angle[:, None] * (axis / np.linalg.norm(axis)) / 2.0))
        runs.append(v)
    starts = np.concatenate([[0], np.cumsum([len(r) for r in runs])[:-1]])
    together = rot.log_make_continuous_runs(np.concatenate(runs), starts)
    alone = np.concatenate([rot.log_make_continuous(r) for r in runs])
    np.testing.assert_array_equal(together, alone)
    assert not np.array_equal(alone, np.concatenate(runs))  # some run does flip
