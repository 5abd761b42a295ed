# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests for aesthetic_edits.curves: the numpy evaluator against Blender's own ``FCurve.evaluate``.

The Blender tests build real F-curves (random keys of every interpolation, easing and handle type), let
``fcurve.update()`` settle handles as Blender does, read the keys back with foreach_get and compare on dense
grids that include frames before the first key, after the last, on keys and just off them.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aesthetic_edits import curves

INTERPOLATIONS = list(curves.INTERPOLATION)
EASINGS = list(curves.EASING)
HANDLE_TYPES = ["FREE", "ALIGNED", "VECTOR", "AUTO", "AUTO_CLAMPED"]
HANDLE_ENUM = {"FREE": 0, "AUTO": 1, "VECTOR": 2, "ALIGNED": 3, "AUTO_CLAMPED": 4}
EXTRAPOLATIONS = ["CONSTANT", "LINEAR"]
# Blender evaluates in float32; the evaluator mirrors its arithmetic, so only libm's sinf/cosf/powf
# rounding (an ulp or so) separates the two. An ulp of cos in ``-change * cos(..) + change + begin`` is an
# ulp of the key values, so errors are measured relative to the curve's scale, not just the result.
REL_TOL = 1e-6


# -- pure numpy behaviour --------------------------------------------------------------------------------------

def _two_keys(ipo: str, easing: str = "AUTO") -> dict[str, Any]:
    co = np.array([[0.0, 1.0], [10.0, 3.0]])
    return dict(
        co=co,
        handle_left=co - [3.0, 0.0],
        handle_right=co + [3.0, 0.0],
        interpolation=[curves.INTERPOLATION[ipo]] * 2,
        easing=[curves.EASING[easing]] * 2,
    )


def test_shape_strings_and_empty() -> None:
    keys = _two_keys("LINEAR")
    frames = np.linspace(-2, 12, 24).reshape(2, 3, 4)
    out = curves.evaluate(frames=frames, **keys)
    assert out.shape == frames.shape and out.dtype == np.float64
    by_name = dict(keys, interpolation=["LINEAR", "LINEAR"], easing=["AUTO", "AUTO"])
    assert np.array_equal(curves.evaluate(frames=frames, **by_name), out)
    assert np.array_equal(curves.evaluate(np.zeros((0, 2)), [], [], [], [], frames), np.zeros(frames.shape))
    with pytest.raises(ValueError):
        curves.evaluate(frames=frames, extrapolation="CYCLIC", **keys)


def test_linear_constant_and_extrapolation() -> None:
    keys = _two_keys("LINEAR")
    f = np.array([-5.0, 0.0, 2.5, 5.0, 10.0, 15.0])
    assert np.allclose(curves.evaluate(frames=f, **keys), [1.0, 1.0, 1.5, 2.0, 3.0, 3.0])
    assert np.allclose(curves.evaluate(frames=f, extrapolation="LINEAR", **keys), [0.0, 1.0, 1.5, 2.0, 3.0, 4.0])
    const = _two_keys("CONSTANT")
    assert np.allclose(curves.evaluate(frames=f, extrapolation="LINEAR", **const), [1, 1, 1, 1, 3, 3])


def test_bezier_with_third_handles_is_linear() -> None:
    co = np.array([[0.0, 0.0], [9.0, 6.0]])
    d = (co[1] - co[0]) / 3.0
    f = np.linspace(0.0, 9.0, 50)
    out = curves.evaluate(co, co - d, co + d, [2, 2], [0, 0], f)
    assert np.allclose(out, f * 6.0 / 9.0, atol=1e-5)


@pytest.mark.parametrize("ipo", INTERPOLATIONS[3:])
def test_auto_easing_rule(ipo: str) -> None:
    """AUTO is EASE_OUT for BACK, BOUNCE and ELASTIC, and EASE_IN for every other easing type."""
    f = np.linspace(0.0, 10.0, 101)
    auto = curves.evaluate(frames=f, **_two_keys(ipo, "AUTO"))
    expected = "EASE_OUT" if ipo in ("BACK", "BOUNCE", "ELASTIC") else "EASE_IN"
    other = "EASE_IN" if expected == "EASE_OUT" else "EASE_OUT"
    assert np.array_equal(auto, curves.evaluate(frames=f, **_two_keys(ipo, expected)))
    assert not np.array_equal(auto, curves.evaluate(frames=f, **_two_keys(ipo, other)))


@pytest.mark.parametrize("ipo", INTERPOLATIONS)
@pytest.mark.parametrize("easing", EASINGS)
def test_segments_pass_through_their_keys(ipo: str, easing: str) -> None:
    keys = _two_keys(ipo, easing)
    out = curves.evaluate(frames=[0.0, 1e-5, 10.0 - 1e-5, 10.0], **keys)
    # Within 1e-4 frames of a key Blender snaps to the key, even for constant segments.
    assert np.allclose(out, [1.0, 1.0, 3.0, 3.0])


@pytest.mark.parametrize("seed", range(4))
def test_many_curves_in_one_batch_evaluate_as_each_alone(seed: int) -> None:
    """`evaluate_many` lays many curves' keys end to end and evaluates them together: each column is, to the bit,
    what `evaluate` gives for its curve, for every interpolation and easing, one-key and two-key curves, frames
    before, on, between and after the keys."""
    rng = np.random.default_rng(seed)
    batch = []
    for n in [1, 2, 3, 7, 12, 30, 2, 5]:
        co = random_keys(rng, n)
        hl, hr = random_handles(rng, co)
        ipo = rng.integers(0, len(INTERPOLATIONS), n).astype(np.int32)
        ease = rng.integers(0, len(EASINGS), n).astype(np.int32)
        batch.append((co, hl, hr, ipo, ease))
    lo = min(float(c[0][0, 0]) for c in batch) - 3.0
    hi = max(float(c[0][-1, 0]) for c in batch) + 3.0
    frames = np.concatenate([np.linspace(lo, hi, 997), batch[3][0][:, 0], batch[3][0][:, 0] + 5e-5])
    together = curves.evaluate_many(batch, frames)
    assert together.shape == (len(frames), len(batch)) and together.flags.c_contiguous  # (layout changes bits later)
    for k, (co, hl, hr, ipo, ease) in enumerate(batch):
        np.testing.assert_array_equal(together[:, k], curves.evaluate(co, hl, hr, ipo, ease, frames))
    assert len(np.unique(together[:, 5])) > 100  # it does move between keys


# -- Blender -----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def bpy(blender) -> ModuleType:
    """Blender as a module (conftest's session fixture, with its isolated user resources)."""
    return blender


@pytest.fixture(scope="module")
def channelbag(bpy: ModuleType) -> Iterator[Any]:
    """A slotted action's channelbag to hold the test curves (Blender 4.4+ layout)."""
    act = bpy.data.actions.new("CurvesTest")
    slot = act.slots.new(id_type="OBJECT", name="CurvesTest")
    bag = act.layers.new("Layer").strips.new(type="KEYFRAME").channelbag(slot, ensure=True)
    yield bag
    bpy.data.actions.remove(act)


@contextmanager
def fcurve(
    bag: Any,
    co: np.ndarray,
    interpolation: np.ndarray,
    easing: np.ndarray,
    handle_type: np.ndarray,
    extrapolation: str,
    handles: tuple[np.ndarray, np.ndarray] | None = None,
    extras: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> Iterator[Any]:
    """A real F-curve with these keys, settled by fcurve.update(); removed afterwards."""
    fc = bag.fcurves.new("location", index=0)
    try:
        kp = fc.keyframe_points
        n = len(co)
        kp.add(n)
        kp.foreach_set("co", np.asarray(co, np.float32).ravel())
        kp.foreach_set("interpolation", np.asarray(interpolation, np.int32))
        kp.foreach_set("easing", np.asarray(easing, np.int32))
        kp.foreach_set("handle_left_type", np.asarray(handle_type, np.int32))
        kp.foreach_set("handle_right_type", np.asarray(handle_type, np.int32))
        if handles is not None:
            kp.foreach_set("handle_left", np.asarray(handles[0], np.float32).ravel())
            kp.foreach_set("handle_right", np.asarray(handles[1], np.float32).ravel())
        if extras is not None:
            for name, values in zip(("back", "amplitude", "period"), extras):
                kp.foreach_set(name, np.asarray(values, np.float32))
        fc.extrapolation = extrapolation
        fc.update()
        yield fc
    finally:
        bag.fcurves.remove(fc)


def read_keys(fc: Any) -> dict[str, Any]:
    """The evaluator's inputs, read the way the add-on reads them (foreach_get)."""
    kp = fc.keyframe_points
    n = len(kp)

    def get(name: str, dtype: type, width: int = 1) -> np.ndarray:
        buf = np.zeros(n * width, dtype=dtype)
        kp.foreach_get(name, buf)
        return buf.reshape(n, width) if width > 1 else buf

    return dict(
        co=get("co", np.float64, 2),
        handle_left=get("handle_left", np.float64, 2),
        handle_right=get("handle_right", np.float64, 2),
        interpolation=get("interpolation", np.int32),
        easing=get("easing", np.int32),
        extrapolation=fc.extrapolation,
        back=get("back", np.float64),
        amplitude=get("amplitude", np.float64),
        period=get("period", np.float64),
    )


def probe_frames(x: np.ndarray, step: float = 0.0371) -> np.ndarray:
    """A dense grid from before the first key to after the last, plus frames on, just inside and just
    outside each key's 1e-4 snap distance."""
    grid = np.arange(x[0] - 6.0, x[-1] + 6.0, step)
    near = (x[:, None] + np.array([0.0, -5e-5, 5e-5, -2e-4, 2e-4, -1e-3, 1e-3])).ravel()
    return np.concatenate([grid, near])


def assert_matches_blender(fc: Any, frames: np.ndarray | None = None, label: str = "") -> float:
    keys = read_keys(fc)
    if frames is None:
        frames = probe_frames(keys["co"][:, 0])
    ref = np.array([fc.evaluate(float(f)) for f in frames])
    got = curves.evaluate(frames=frames, **keys)
    scale = max(1.0, float(np.abs(keys["co"][:, 1]).max()))
    err = np.abs(got - ref) / np.maximum(scale, np.abs(ref))
    worst = int(np.argmax(err))
    assert err[worst] <= REL_TOL, (
        f"{label}: frame {frames[worst]!r}: numpy {got[worst]!r} vs Blender {ref[worst]!r}; keys {keys}"
    )
    return float(err.max())


def random_keys(rng: np.random.Generator, n: int) -> np.ndarray:
    gaps = rng.uniform(0.3, 12.0, n - 1) if n > 1 else np.zeros(0)
    x = rng.uniform(-20.0, 20.0) + np.concatenate([[0.0], np.cumsum(gaps)])
    y = rng.normal(0.0, 4.0, n)
    return np.stack([x, y], axis=1)


def random_handles(rng: np.random.Generator, co: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Free handles of random length, often longer than their segment (Blender must shorten those)."""
    n = len(co)
    hl = co - np.stack([rng.uniform(0.0, 15.0, n), rng.normal(0.0, 8.0, n)], axis=1)
    hr = co + np.stack([rng.uniform(0.0, 15.0, n), rng.normal(0.0, 8.0, n)], axis=1)
    return hl, hr


def random_extras(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """back / amplitude / period, including the zeros keyframe_points.add leaves and amplitudes below the change."""
    zero = rng.random((3, n)) < 0.2
    back = np.where(zero[0], 0.0, rng.uniform(0.0, 4.0, n))
    amplitude = np.where(zero[1], 0.0, rng.uniform(0.0, 10.0, n))
    period = np.where(zero[2], 0.0, rng.uniform(0.2, 12.0, n))
    return back, amplitude, period


def test_enum_numbers_match_blender(bpy: ModuleType, channelbag: Any) -> None:
    """The int values foreach_get returns (the menu order SINE, QUAD, ... is not the numeric order)."""
    n = len(INTERPOLATIONS)
    with fcurve(channelbag, random_keys(np.random.default_rng(0), n), np.zeros(n), np.zeros(n),
                np.zeros(n), "CONSTANT") as fc:
        kp = fc.keyframe_points
        for k, name in zip(kp, INTERPOLATIONS):
            k.interpolation = name
        for k, name in zip(kp, EASINGS):
            k.easing = name
        got = read_keys(fc)
        assert got["interpolation"].tolist() == [curves.INTERPOLATION[i] for i in INTERPOLATIONS]
        assert got["easing"][: len(EASINGS)].tolist() == [curves.EASING[e] for e in EASINGS]


@pytest.mark.parametrize("ipo", INTERPOLATIONS)
def test_matches_blender_for_each_interpolation(bpy: ModuleType, channelbag: Any, ipo: str) -> None:
    rng = np.random.default_rng(100 + INTERPOLATIONS.index(ipo))
    code = curves.INTERPOLATION[ipo]
    for easing in EASINGS:
        for handle_type in HANDLE_TYPES:
            for extrapolation in EXTRAPOLATIONS:
                n = int(rng.integers(2, 7))
                co = random_keys(rng, n)
                handles = random_handles(rng, co) if handle_type in ("FREE", "ALIGNED") else None
                with fcurve(channelbag, co, np.full(n, code), np.full(n, curves.EASING[easing]),
                            np.full(n, HANDLE_ENUM[handle_type]), extrapolation, handles,
                            random_extras(rng, n)) as fc:
                    assert_matches_blender(fc, label=f"{ipo}/{easing}/{handle_type}/{extrapolation}")


@pytest.mark.parametrize("seed", range(6))
def test_matches_blender_with_mixed_keys(bpy: ModuleType, channelbag: Any, seed: int) -> None:
    """Every key with its own interpolation, easing and handle type, as real animation has."""
    rng = np.random.default_rng(seed)
    n = 12
    co = random_keys(rng, n)
    ipo = rng.integers(0, len(INTERPOLATIONS), n)
    easing = rng.integers(0, len(EASINGS), n)
    handle_type = rng.integers(0, len(HANDLE_TYPES), n)
    for extrapolation in EXTRAPOLATIONS:
        with fcurve(channelbag, co, ipo, easing, handle_type, extrapolation, random_handles(rng, co),
                    random_extras(rng, n)) as fc:
            assert_matches_blender(fc, label=f"mixed seed {seed}/{extrapolation}")


@pytest.mark.parametrize("ipo", INTERPOLATIONS)
@pytest.mark.parametrize("extrapolation", EXTRAPOLATIONS)
def test_matches_blender_with_a_single_key(bpy: ModuleType, channelbag: Any, ipo: str, extrapolation: str) -> None:
    co = np.array([[3.5, -2.0]])
    handles = (co - [2.0, 1.5], co + [1.0, 0.5])
    with fcurve(channelbag, co, [curves.INTERPOLATION[ipo]], [0], [0], extrapolation, handles) as fc:
        assert_matches_blender(fc, np.linspace(-5.0, 12.0, 91), label=f"single {ipo}/{extrapolation}")


def test_defaults_are_those_of_inserted_keys(bpy: ModuleType, channelbag: Any) -> None:
    """back/amplitude/period left as None mean Blender's defaults for keys inserted with keyframe_points.insert."""
    fc = channelbag.fcurves.new("location", index=1)
    try:
        for frame, value, ipo in ((1.0, 0.0, "ELASTIC"), (11.0, 5.0, "BACK"), (20.0, -1.0, "BEZIER")):
            fc.keyframe_points.insert(frame, value).interpolation = ipo
        fc.update()
        keys = read_keys(fc)
        frames = np.linspace(0.0, 21.0, 400)
        ref = np.array([fc.evaluate(float(f)) for f in frames])
        for name in ("back", "amplitude", "period"):
            del keys[name]
        assert np.allclose(curves.evaluate(frames=frames, **keys), ref, rtol=REL_TOL, atol=5 * REL_TOL)
    finally:
        channelbag.fcurves.remove(fc)


@st.composite
def bezier_curves(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keys with free handles of any length, down to zero and well past the neighbouring key."""
    n = draw(st.integers(2, 6))
    gaps = draw(st.lists(st.floats(0.05, 30.0), min_size=n - 1, max_size=n - 1))
    x0 = draw(st.floats(-100.0, 100.0))
    x = x0 + np.concatenate([[0.0], np.cumsum(gaps)])
    y = np.array(draw(st.lists(st.floats(-50.0, 50.0), min_size=n, max_size=n)))
    span = np.concatenate([[gaps[0]], gaps]) if n > 1 else np.ones(1)
    reach = st.floats(0.0, 3.0)
    rise = st.floats(-200.0, 200.0)
    ldx = np.array(draw(st.lists(reach, min_size=n, max_size=n))) * span
    rdx = np.array(draw(st.lists(reach, min_size=n, max_size=n))) * np.concatenate([gaps, [gaps[-1]]])
    ldy = np.array(draw(st.lists(rise, min_size=n, max_size=n)))
    rdy = np.array(draw(st.lists(rise, min_size=n, max_size=n)))
    co = np.stack([x, y], axis=1)
    return co, co - np.stack([ldx, ldy], axis=1), co + np.stack([rdx, rdy], axis=1)


@settings(max_examples=100, deadline=None)
@given(curve=bezier_curves(), extrapolation=st.sampled_from(EXTRAPOLATIONS))
def test_matches_blender_for_random_bezier_handles(
    bpy: ModuleType, channelbag: Any, curve: tuple[np.ndarray, np.ndarray, np.ndarray], extrapolation: str
) -> None:
    co, hl, hr = curve
    n = len(co)
    with fcurve(channelbag, co, np.full(n, curves.INTERPOLATION["BEZIER"]), np.zeros(n),
                np.full(n, HANDLE_ENUM["FREE"]), extrapolation, (hl, hr)) as fc:
        x = read_keys(fc)["co"][:, 0]
        assert_matches_blender(fc, probe_frames(x, step=(x[-1] - x[0] + 12.0) / 300.0), label="hypothesis bezier")


def test_track_value_at_keys_is_blenders_evaluation_there():
    """Track.value_at takes the keys' own values when every time falls on a key (dense motion sampled on its
    frames): the same float32-rounded values as the full evaluation, for every interpolation, at times within
    Blender's key snap too; a time between keys evaluates the curves."""
    from aesthetic_edits.tracks import Dof, Track

    rng = np.random.default_rng(5)
    n = 12
    times = np.cumsum(rng.uniform(0.5, 2.0, n))
    values = rng.normal(size=(n, 3)) * 1.3
    hl = np.stack([np.broadcast_to(times[:, None] - 0.3, (n, 3)), values + rng.normal(size=(n, 3))], axis=2)
    hr = np.stack([np.broadcast_to(times[:, None] + 0.3, (n, 3)), values + rng.normal(size=(n, 3))], axis=2)
    ipo = rng.integers(0, 3, size=(n, 3)).astype(np.int32)  # constant, linear, Bezier mixed
    track = Track(Dof(0, "location", (0, 1, 2)), times, values, hl.copy(), hr.copy(), ipo,
                  np.zeros((n, 3), np.int32), np.zeros((n, 3), np.int32), np.zeros((n, 3), np.int32))

    def full(t):
        return np.stack([curves.evaluate(np.stack([times, values[:, c]], axis=1), hl[:, c], hr[:, c], ipo[:, c],
                                         np.zeros(n, np.int32), t) for c in range(3)], axis=1)

    at_keys = np.concatenate([times, times[[0, 3, -1]] + 4e-5, times[[2, 5]] - 4e-5])
    assert track._keys_at(at_keys) is not None
    assert np.array_equal(track.value_at(at_keys), full(at_keys))
    between = np.concatenate([times[:3], [0.5 * (times[4] + times[5])]])
    assert track._keys_at(between) is None
    assert np.array_equal(track.value_at(between), full(between))
    assert not np.array_equal(track.value_at(between)[-1], values[4])
