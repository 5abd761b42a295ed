"""The contacts' shortcuts (issue 9) give what the long way gives: the polar factor without an SVD, the unedited
motion and its derived results kept for a live session, the edited pose's forward kinematics shared until the first
key is written, and the joint-rate limit reading the original only where it can matter."""

from __future__ import annotations

import numpy as np
import pytest

from aesthetic_edits import memo
from aesthetic_edits import rotations as rot
from aesthetic_edits.edits import Contacts
from aesthetic_edits.edits import _joint_rate, contacts as EC
from aesthetic_edits.hierarchy import Target
from aesthetic_edits.kinematics import pose_matrices, rotation
from aesthetic_edits.representation import Script, UnderlyingRepresentation
from engine_fixtures import make_track, quat_keys
from test_joint_rate import FRAMES, standing_leg


def _svd_polar(m):
    u, _, vt = np.linalg.svd(m)
    return u @ vt


def test_polar_factor_matches_the_svd_on_products_of_rotations_and_falls_back_elsewhere():
    rng = np.random.default_rng(3)
    turns = rot.quat_to_matrix(rot.quat_normalize(rng.normal(size=(500, 4))))
    rest = rot.quat_to_matrix(rot.quat_normalize(rng.normal(size=(500, 4)))).astype(np.float32).astype(np.float64)
    for m in (turns, rest @ turns @ rest, rest[0], turns + 1e-5 * rng.normal(size=turns.shape)):
        assert np.abs(EC._orthonormal(m) - _svd_polar(m)).max() <= 1e-12
    for m in (3.0 * turns, rng.normal(size=(50, 3, 3))):  # not near a rotation: the SVD itself
        np.testing.assert_array_equal(EC._orthonormal(m), _svd_polar(m))
    kept = turns.copy()
    EC._orthonormal(turns)[:] = 0.0  # the result is its own array, never the input
    np.testing.assert_array_equal(turns, kept)


def _jolted(by):  # the hips twist 15 degrees for frames 10 and 11, and rise 4 mm (the leg cannot reach)
    by["hips", "rotation_quaternion"].writable().values[:] = quat_keys(np.where((FRAMES >= 10) & (FRAMES <= 11), 15.0, 0.0),
                                                            (0, 1, 0))
    by["hips", "location"].writable().values[(FRAMES >= 8) & (FRAMES <= 14), 1] = 0.02


def _held(session: dict | None, monkeypatch=None):
    action, rep, by = standing_leg(_jolted)
    edit = Contacts(feet=False, user={"foot.L": [[0, 30]]}, lower_hips=True)
    if session is None:
        edit.apply(Script([action]), Target())
    else:
        with memo.session(session):
            edit.apply(Script([action]), Target())
    return {k: (t.times.copy(), t.values.copy()) for k, t in by.items()}


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k][0], b[k][0])
        np.testing.assert_array_equal(a[k][1], b[k][1])


def test_contacts_in_a_live_session_give_the_keys_they_give_without_one():
    alone = _held(None)
    store: dict = {}
    _same(_held(store), alone)  # the session's first update
    _same(_held(store), alone)  # and the next ones, from what it kept


def test_the_edited_pose_is_not_reused_after_the_hips_are_lowered(monkeypatch):
    action, rep, by = standing_leg(_jolted)
    before = by["hips", "location"].values.copy()
    alone = _held(None)
    assert not np.array_equal(alone["hips", "location"][1], before)  # the hips came down: keys were written
    # With every forward kinematics computed afresh, the keys are the same bit for bit.
    monkeypatch.setattr(EC, "_edited_fk", lambda rep, bones, times, known: pose_matrices(rep, list(bones), times))
    _same(_held(None), alone)


def test_the_unedited_motion_is_built_once_per_session_and_cannot_change():
    _, rep, by = standing_leg(_jolted)
    assert EC._unedited(rep) is not EC._unedited(rep)  # no session: nothing kept
    with memo.session():
        first = EC._unedited(rep)
        copies = UnderlyingRepresentation(rep.skeleton, [t.original() for t in rep.tracks], rep.fps, rep.limits)
        for t, c in zip(rep.tracks, copies.tracks):
            c._original = t._original  # the next update's copies share the keys as read
        assert EC._unedited(copies) is first
        assert all(not t.values.flags.writeable and not t.times.flags.writeable for t in first.tracks)
        np.testing.assert_array_equal(first.tracks[0].values, by["hips", "rotation_quaternion"].original().values)
        _, other, _ = standing_leg(lambda by: None)
        other.tracks[1].writable().values[3, 0] += 1e-3  # other keys as read: another unedited motion
        other.tracks[1]._original = other.tracks[1]._snapshot()
        assert EC._unedited(other) is not first
        assert EC._unedited(other).tracks[1].values[3, 0] == other.tracks[1].values[3, 0]


def test_kept_rotations_follow_the_keys():
    track = make_track(0, "thigh.L", "rotation_quaternion", FRAMES, quat_keys(np.linspace(0, 40, len(FRAMES))))
    between = FRAMES[:-1] + 0.37  # off the keys: interpolated
    with memo.session():
        a = rotation(track, between)
        np.testing.assert_array_equal(rotation(track, between), a)
        track.writable().values[5:9] = quat_keys(np.full(4, -30.0))
        track.handle_left[..., 1], track.handle_right[..., 1] = track.values, track.values
        b = rotation(track, between)
    assert not np.allclose(a, b)
    np.testing.assert_array_equal(b, rotation(track, between))  # as computed outside the session


@pytest.mark.parametrize("seed", range(6))
def test_the_joint_rate_reads_the_original_only_where_it_can_raise_the_budget(seed):
    rng = np.random.default_rng(seed)
    n = 40
    angles = np.cumsum(rng.normal(0, 2.0 if seed % 2 else 0.5, n))
    track = make_track(0, "shin.L", "rotation_quaternion", np.arange(n * 1.0), quat_keys(angles))
    was = make_track(0, "shin.L", "rotation_quaternion", np.arange(n * 1.0), quat_keys(np.cumsum(rng.normal(0, 3, n))))
    now = rot.quat_normalize(track.values)
    rows = np.arange(5, 30)
    q = rot.quat_normalize(quat_keys(angles[rows] + rng.normal(0, 4.0 * (seed % 3), len(rows))))
    held = rng.random(len(rows)) < 0.2
    out = _joint_rate.limit_track(track, was, now, rows, q, held)
    # The long way: the budget always holds the original's turns.
    target = now.copy()
    target[rows] = q
    fixed = np.ones(n, dtype=bool)
    fixed[rows] = held
    original = rot.quat_normalize(rot.quat_from_rotation_mode(was.value_at(track.times), "QUATERNION"))
    budget = np.maximum(_joint_rate.turns(now), _joint_rate.turns(original)) + _joint_rate.JOINT_RATE * np.diff(
        track.times)
    np.testing.assert_array_equal(out, _joint_rate.rate_limited(target, fixed, budget)[rows])
