# SPDX-License-Identifier: GPL-3.0-or-later
"""The session memo (aesthetic_edits/memo.py, issue 9): inside a session an edit's factor-free work is kept and
reused, keyed by the content of its inputs, and the result is bit for bit what it is without the memo."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from aesthetic_edits import Script, Target, UnderlyingRepresentation, apply_edits, build_action, edit_types, memo
from aesthetic_edits import rotations as rot
from engine_fixtures import humanoid, make_track


def dense_rep(seed: int = 3, frames: int = 120) -> UnderlyingRepresentation:
    """Every bone of the humanoid turning smoothly on every frame (dense motion)."""
    sk = humanoid()
    rng = np.random.default_rng(seed)
    t = np.arange(1.0, frames + 1)
    tracks = []
    for bone in sk.names:
        w = rng.uniform(0.5, 2.0, 3)
        rv = np.stack([0.4 * np.sin(2 * np.pi * w[k] * t / 24 + k) for k in range(3)], axis=1)
        tracks.append(make_track(len(tracks), bone, "rotation_quaternion", t, rot.quat_exp(rv)))
    return UnderlyingRepresentation(sk, tracks, 24.0)


def amplitude(rep: UnderlyingRepresentation, factor: float) -> list[np.ndarray]:
    rep = copy.deepcopy(rep)
    action = build_action("a", rep)
    edit = edit_types()["amplitude"](factor=factor)
    apply_edits(Script([action]), [(edit, Target())])
    return [np.concatenate([t.values.ravel(), t.handle_left.ravel(), t.handle_right.ravel()]) for t in rep.tracks]


def test_a_session_gives_the_same_bits_and_reuses_the_factor_free_work(monkeypatch):
    from aesthetic_edits.edits import _scale

    rep = dense_rep()
    plans = []
    real = _scale._plan
    monkeypatch.setattr(_scale, "_plan", lambda *a: plans.append(1) or real(*a))
    without = {f: amplitude(rep, f) for f in (1.4, 0.7)}
    planned_without = len(plans)
    assert planned_without == 2 * len(rep.tracks)  # outside a session every call plans every track
    plans.clear()
    with memo.session():
        within = {f: amplitude(rep, f) for f in (1.4, 0.7, 1.4)}
    assert len(plans) == len(rep.tracks)  # planned once: the factor does not change the plan
    for f, keys in without.items():
        assert any(not np.array_equal(a, b) for a, b in zip(keys, [t.values.ravel() for t in rep.tracks]))
        for a, b in zip(keys, within[f]):
            assert np.array_equal(a, b)


def test_kept_results_are_keyed_by_content_and_read_only():
    calls = []

    def compute():
        calls.append(1)
        return np.arange(4.0), np.ones(2)

    a = np.array([1.0, 2.0, 3.0])
    with memo.session():
        first = memo.cached("x", compute, a)
        again = memo.cached("x", compute, a.copy())  # another array with the same content
        other = memo.cached("x", compute, a + 1e-12)  # different content, a new result
        typed = memo.cached("x", compute, a.astype(np.float32))  # same numbers, other dtype: different
    assert len(calls) == 3 and first is again and other is not first and typed is not first
    with pytest.raises(ValueError):
        first[0][0] = 5.0
    assert memo.cached("x", compute, a) is not first and len(calls) == 4  # no session: nothing is kept


def test_a_live_store_is_bounded_in_results_and_bytes(monkeypatch):
    def results(store):
        return [v for k, v in store.items() if k != memo._SIZES]

    monkeypatch.setattr(memo, "LIMIT", 3)
    store: dict = {}
    with memo.session(store):
        for i in range(10):
            memo.cached("n", lambda: np.zeros(1), i)
    assert len(results(store)) == 3
    monkeypatch.setattr(memo, "LIMIT", 100)
    monkeypatch.setattr(memo, "LIMIT_BYTES", 10_000)
    store = {}
    with memo.session(store):
        for i in range(10):
            newest = memo.cached("big", lambda: np.zeros(500), i)  # 4,000 bytes each
        assert memo.cached("big", lambda: None, 9) is newest  # the newest is kept
        huge = memo.cached("huge", lambda: np.zeros(5000), 0)  # alone over the bound: kept, all others go
        assert memo.cached("huge", lambda: None, 0) is huge
    kept = results(store)
    assert len(kept) == 1 and kept[0] is huge
    with pytest.raises(TypeError):
        with memo.session():
            memo.cached("bad", lambda: 1, object())


def test_sphere_curves_of_many_joints_are_each_joints_own_curve():
    """Drawn together, each joint's reference curve is what it is drawn alone (the flat arrays never mix joints),
    passes through its controls, and is constant outside them; one control gives a constant curve."""
    from aesthetic_edits.edits._scale import sphere_curves

    rng = np.random.default_rng(11)
    curves = []
    for m in (1, 2, 3, 7, 12, 5):
        x = np.sort(rng.choice(np.arange(-20, 220), m, replace=False)).astype(float)
        q = rot.quat_normalize(rng.normal(size=(m, 4)))
        t = np.concatenate([x, np.arange(-30.0, 240.0, 0.7)])
        curves.append((x, q, t))
    for sigma in (0.0, 3.0):
        together = sphere_curves(curves, sigma)
        for (x, q, t), curve in zip(curves, together):
            alone = sphere_curves([(x, q, t)], sigma)[0]
            assert np.array_equal(curve, alone)
            if sigma == 0.0:  # through its controls (as rotations: q and -q are one)
                at = curve[:len(x)]
                assert np.allclose(np.abs(np.sum(at * q, axis=1)), 1.0, atol=1e-9)
            first, last = curve[len(x):][t[len(x):] <= x[0]], curve[len(x):][t[len(x):] >= x[-1]]
            assert np.allclose(first, first[:1]) and np.allclose(last, last[:1])
    assert np.allclose(sphere_curves([curves[0]])[0], sphere_curves([curves[0]])[0][0])


def test_steady_blocks_digest_each_array_once_and_give_the_same_keys():
    """Inside `memo.steady()` an array's digest is found once however many keys it is in; the keys are the ones
    found outside such a block for the same content, and an array changed after the block gets a new key."""
    a = np.arange(12.0).reshape(4, 3)
    b = a.copy()
    outside = memo.key("x", a, (b, 3), "y")
    calls = []
    original = memo._array_digest

    def counted(x):
        calls.append(x)
        return original(x)

    memo._array_digest = counted
    try:
        with memo.steady():
            first = memo.key("x", a, (b, 3), "y")
            again = memo.key("x", a, (b, 3), "y")
            assert memo.key("x", b, (a, 3), "y") == first  # the same content, either array
        assert len(calls) == 2  # a and b, once each
    finally:
        memo._array_digest = original
    assert first == again
    assert first == outside
    frozen = a.copy()
    frozen.flags.writeable = False
    assert memo.key("x", frozen, (b, 3), "y") == outside  # a read-only array of that content: the same key
    a[0, 0] = 99.0
    assert memo.key("x", a, (b, 3), "y") != first


def test_a_session_finds_the_loop_once_for_the_keys_as_read_and_again_for_changed_keys(monkeypatch):
    from aesthetic_edits import representation
    from test_loops_and_poses import walk

    rep, alone = walk()
    assert alone.loop is not None and any(t.seam for t in rep.tracks)
    seams = [t.seam for t in rep.tracks]
    calls = []
    real = representation.find_loop
    monkeypatch.setattr(representation, "find_loop", lambda *a, **k: calls.append(1) or real(*a, **k))
    with memo.session():
        first = build_action("Walk", rep)
        for t in rep.tracks:
            t.seam = False
        again = build_action("Walk", rep)
        assert len(calls) == 1 and again.loop is first.loop
        assert [t.seam for t in rep.tracks] == seams  # the seams are laid again from what was found
        rep.tracks[0].writable("values")  # keys an edit changed: not known by identity, found afresh
        build_action("Walk", rep)
        assert len(calls) == 2
    assert (first.loop.start, first.loop.end, first.loop.reason) == (alone.loop.start, alone.loop.end,
                                                                     alone.loop.reason)
