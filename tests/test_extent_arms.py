# SPDX-License-Identifier: GPL-3.0-or-later
"""Extent on the engine alone: arm chains told apart by the hierarchy and checked, far shoulder extent bounded
on the arm's own side, reach with an unkeyed upper arm."""

from __future__ import annotations

import numpy as np
import pytest

from aesthetic_edits import Script, Target, build_action
from aesthetic_edits import rotations as rot
from aesthetic_edits.edits import Extent
from aesthetic_edits.edits.extent import ARMS_DOWN_SPLAY, FAR_MAX_RAISE, _arm_frames
from aesthetic_edits.limbs import ArmChain, find_arm_chains
from aesthetic_edits.representation import JointLimit, UnderlyingRepresentation
from aesthetic_edits.skeleton import Skeleton
from engine_fixtures import humanoid, make_track, posed_humanoid, quat_keys

FIELDS = ("times", "values", "handle_left", "handle_right")


def run(action, edit):
    return edit.apply(Script([action]), Target())


def snapshot(action):
    return [tuple(getattr(t, f).tobytes() for f in FIELDS) for t in action.tracks]


def line_skeleton(names):
    return Skeleton(names, np.arange(-1, len(names) - 1), np.tile(np.eye(4), (len(names), 1, 1)), np.ones(len(names)))


# -- finding and checking arm chains ---------------------------------------------------------------------------
def test_classic_bvh_and_mixamo_shoulders_are_told_apart_by_the_hierarchy():
    names = ["Hips", "Chest", "RightCollar", "RightShoulder", "RightElbow", "RightWrist",
             "LeftCollar", "LeftShoulder", "LeftElbow", "LeftWrist"]
    parents = [-1, 0, 1, 2, 3, 4, 1, 6, 7, 8]
    sk = Skeleton(names, np.array(parents), np.tile(np.eye(4), (10, 1, 1)), np.ones(10))
    chains = {c.side: c for c in find_arm_chains(sk)}
    for side, word in (("R", "Right"), ("L", "Left")):
        c = chains[side]
        assert (c.collar, c.upper, c.fore, c.hand) == (f"{word}Collar", f"{word}Shoulder", f"{word}Elbow",
                                                       f"{word}Wrist")
    # Mixamo: the shoulder is the collar, the arm is the upper arm.
    (m,) = find_arm_chains(line_skeleton(["Hips", "Spine", "RightShoulder", "RightArm", "RightForeArm",
                                          "RightHand"]))
    assert (m.collar, m.upper, m.fore, m.hand) == ("RightShoulder", "RightArm", "RightForeArm", "RightHand")


def test_no_arm_found_says_what_was_looked_for():
    sk = line_skeleton(["root", "body", "wing.L", "tip.L"])
    track = make_track(0, "wing.L", "rotation_quaternion", [1, 10], quat_keys([0, 30]))
    action = build_action("x", UnderlyingRepresentation(sk, [track], 24.0))
    with pytest.raises(ValueError, match=r"looked for upper arm: .*Shoulder directly above an Elbow.*Wrist"):
        run(action, Extent(factor=0.5))


@pytest.mark.parametrize("chain,message", [
    (ArmChain("L", "forearm.L", "upper_arm.L", "hand.L"),
     "does not run from parent to child: 'forearm.L' is not above"),
    (ArmChain("L", "hand.L", "forearm.L", "upper_arm.L"), "does not run from parent to child"),
    (ArmChain("L", "upper_arm.L", "upper_arm.L", "hand.L"), "names upper_arm.L more than once"),
    (ArmChain("L", "upper_arm.L", "forearm.L", "forearm.L"), "names forearm.L more than once"),
    (ArmChain("L", "upper_arm.L", "forearm.R", "hand.R"), "'upper_arm.L' is not above 'forearm.R'"),
    (ArmChain("L", "upper_arm.L", "forearm.L", "nope"), "no bone.* named nope"),
])
@pytest.mark.parametrize("method", ["SHOULDER", "REACH"])
def test_user_arm_chains_must_run_parent_to_child(chain, message, method):
    rep, action = posed_humanoid(seed=3)
    before = snapshot(action)
    with pytest.raises(ValueError, match=message):
        run(action, Extent(method=method, factor=0.7, arm_chains=[chain]))
    assert snapshot(action) == before
    # The same chain in the right order is accepted.
    run(action, Extent(method=method, factor=0.7, arm_chains=[ArmChain("L", "upper_arm.L", "forearm.L", "hand.L")]))
    assert snapshot(action) != before


# -- far shoulder extent ---------------------------------------------------------------------------------------
RAISES = (0.0, 150.0, 150.0, 120.0, 60.0)  # degrees from arms-down, at frames 1, 20, 32, 52, 64


def raised_arms(raises=RAISES, forward=(0, 0, 0, 0, 100.0), limits=None):
    """Upper arms raised sideways in the frontal plane by `raises` degrees from arms-down (or forward, in the
    sagittal plane from straight down, where `forward` is set), on a still torso."""
    sk = humanoid()
    up, tracks = np.array([0.0, 0, 1]), []
    for side, sign in (("L", 1.0), ("R", -1.0)):
        lateral = np.array([sign, 0.0, 0.0])
        down = -up * np.cos(ARMS_DOWN_SPLAY) + lateral * np.sin(ARMS_DOWN_SPLAY)
        outward = up * np.sin(ARMS_DOWN_SPLAY) + lateral * np.cos(ARMS_DOWN_SPLAY)
        rest = sk.rest[sk.index(f"upper_arm.{side}"), :3, :3]
        q = []
        for r, f in zip(raises, forward):
            a, b = np.radians(r), np.radians(f)
            ahead = np.array([0.0, -1.0, 0.0])  # Blender characters face -Y
            d = np.cos(a) * down + np.sin(a) * outward if not f else -np.cos(b) * up + np.sin(b) * ahead
            q.append(rot.quat_between(np.array([[0.0, 1, 0]]), (rest.T @ d)[None])[0])
        tracks.append(make_track(len(tracks), f"upper_arm.{side}", "rotation_quaternion", [1, 20, 32, 52, 64],
                                 np.array(q)))
    rep = UnderlyingRepresentation(sk, tracks, 24.0, limits or {})
    return rep, build_action("Act", rep)


def arm_directions(rep, side):
    sk = rep.skeleton
    track = rep.rotation_track(f"upper_arm.{side}")
    rest = sk.rest[sk.index(f"upper_arm.{side}"), :3, :3]
    return np.einsum("ij,nj->ni", rest, rot.quat_rotate(rot.quat_normalize(track.values),
                                                        np.array([[0.0, 1, 0]] * len(track.values))))


def angles(rep, side):
    """(angle from arms-down, angle from straight down, lateral component) of each key's arm direction."""
    d = arm_directions(rep, side)
    sign = 1.0 if side == "L" else -1.0
    down = np.array([sign * np.sin(ARMS_DOWN_SPLAY), 0, -np.cos(ARMS_DOWN_SPLAY)])
    return np.arccos(np.clip(d @ down, -1, 1)), np.arccos(np.clip(-d[:, 2], -1, 1)), sign * d[:, 0]


def test_far_shoulder_extent_grows_monotonically_within_the_bound_on_the_arms_side():
    factors = [1.0, 1.1, 1.3, 1.5, 2.0, 2.5, 3.5, 5.0]
    results = {}
    for factor in factors:
        rep, action = raised_arms()
        report = run(action, Extent(factor=factor))
        results[factor] = {side: angles(rep, side) for side in "LR"}
        if factor == 1.5:  # 150 degrees out (160 from straight down) would pass overhead: capped, and said so
            assert any("far extent's bound" in n for n in report.notes), report.notes
    for side in "LR":
        from_down = np.array([results[f][side][0] for f in factors])
        elevation = np.array([results[f][side][1] for f in factors])
        lateral = np.array([results[f][side][2] for f in factors])
        assert np.all(np.diff(from_down, axis=0) >= -1e-9), "the angle from arms-down never shrinks"
        assert np.all(np.diff(from_down[:5, 4]) > 0) and np.all(np.diff(from_down[:3, 3]) > 0), \
            "and grows where there is room"
        assert elevation.max() <= FAR_MAX_RAISE + 1e-9
        assert np.all(lateral[:, :4] > 0), "sideways raised arms stay on their own side"
        assert np.all(lateral[:, 4] > -1e-9), "a forward raise never crosses to the other side"
        assert np.all(elevation[-1, 1:] == pytest.approx(FAR_MAX_RAISE)), "a large factor raises to the bound"
        # A factor of 1.3 on 120 degrees sideways gives exactly 156 (it has room), as the blend with arms-down would.
        assert np.degrees(results[1.3][side][0][3]) == pytest.approx(156.0, abs=1e-6)


def test_far_shoulder_extent_stays_inside_the_joint_limits():
    limit = JointLimit("XYZ", (-np.radians(45),) * 3, (np.radians(45),) * 3, (True, True, True))
    rep, action = raised_arms(raises=(0.0, 60.0, 60.0, 80.0, 40.0), forward=(0,) * 5,
                              limits={"upper_arm.L": limit})
    report = run(action, Extent(factor=2.5))
    track = rep.rotation_track("upper_arm.L")
    euler = rot.euler_from_quat(rot.quat_normalize(track.values), "XYZ")
    moved = np.any(track.values != rep.rotation_track("upper_arm.L").original().values, axis=1)
    assert moved.any() and np.all(np.abs(euler[moved]) <= np.radians(45) + 1e-6)
    assert any("L arm" in n and "joint limits" in n for n in report.notes), report.notes


# -- reach -----------------------------------------------------------------------------------------------------
def test_reach_with_an_unkeyed_upper_arm_bends_the_elbow_only_and_says_so():
    rep, _ = posed_humanoid(seed=5, bones=["chest", "forearm.L", "hand.L"])
    fore = rep.rotation_track("forearm.L")
    fore.values = quat_keys([80, 100, 100, 120, 90], axis=(1.0, 0.0, 0.2))
    fore.writable()
    for h in (fore.handle_left, fore.handle_right):
        h[:, :, 1] = fore.values
    action = build_action("Act", rep)
    sk = rep.skeleton

    def distance():
        q = [np.tile([1.0, 0, 0, 0], (len(fore.times), 1)), rot.quat_normalize(fore.values),
             rot.quat_normalize(rep.rotation_track("hand.L").value_at(fore.times))]
        return _arm_frames(q, sk.rest_relative("forearm.L"), sk.rest_relative("hand.L"))[-1]

    d0 = distance()
    report = run(action, Extent(method="REACH", factor=0.8))
    d1 = distance()
    assert d1.mean() == pytest.approx(0.8 * d0.mean(), rel=1e-6)
    assert any("'upper_arm.L' has no rotation keys" in n and "elbow only" in n for n in report.notes)


def test_reach_on_an_unkeyed_forearm_says_why_not():
    rep, action = posed_humanoid(seed=5, bones=["chest", "upper_arm.L", "upper_arm.R"])
    before = snapshot(action)
    with pytest.raises(ValueError, match="forearm 'forearm.L' has no rotation keys"):
        run(action, Extent(method="REACH", factor=0.8))
    assert snapshot(action) == before



@pytest.mark.parametrize("selected", [{"forearm.L"}, {"upper_arm.L", "forearm.L"}, {"forearm.L", "hand.L"}])
def test_reach_edits_only_the_selected_bones_of_an_arm(selected):
    """Only Selected holds for reach too: the elbow alone bends when the upper arm is not edited, and a hand that is
    not edited turns with its forearm. Found by a fresh user: reach used to rewrite the whole chain."""
    rep, action = posed_humanoid(seed=3)
    before = snapshot(action)
    report = Extent(method="REACH", factor=0.8).apply(Script([action]), Target(bones=frozenset(selected)))
    after = snapshot(action)
    changed = {t.dof.bone for t, b, a in zip(action.tracks, before, after) if a != b}
    assert changed == selected
    assert report.tracks_changed == len(selected)


def test_reach_without_the_forearm_says_it_works_through_the_elbow():
    rep, action = posed_humanoid(seed=3)
    before = snapshot(action)
    report = Extent(method="REACH", factor=0.8).apply(Script([action]), Target(bones=frozenset({"upper_arm.L"})))
    assert snapshot(action) == before and any("through the elbow" in n for n in report.notes)


@pytest.mark.parametrize("chains, message", [
    ([("upper_arm.L", "forearm.L", "hand.L"), ("upper_arm.L", "forearm.L", "hand.L")], "in two arm chains"),
    ([("upper_arm.L", "forearm.L"), ("upper_arm.L", "forearm.L", "hand.L")], "in two arm chains"),
    ([("upper_arm.L", "hand.L")], "skips the animated bone 'forearm.L'"),
])
def test_arm_chains_given_twice_or_skipping_a_joint_are_refused(chains, message):
    """Found by a fresh user: an arm given twice was edited twice (reach 0.8 gave 0.64), and a chain skipping the
    keyed forearm was accepted and changed nothing."""
    rep, action = posed_humanoid(seed=3)
    before = snapshot(action)
    given = [ArmChain("L", *c) for c in chains]
    with pytest.raises(ValueError, match=message):
        Extent(method="REACH", factor=0.8, arm_chains=given).apply(Script([action]), Target())
    assert snapshot(action) == before
