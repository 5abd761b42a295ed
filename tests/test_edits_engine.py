# SPDX-License-Identifier: GPL-3.0-or-later
"""The edits on the engine alone (no Blender): properties that must hold for any motion (hypothesis), and the
paper's definitions checked on small cases worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from budget import counted, examples

from aesthetic_edits import Ramp, Script, Target, apply_edits, build_action
from aesthetic_edits import rotations as rot
from aesthetic_edits.edits import Amplitude, Extent, Succession, Tension
from aesthetic_edits.edits._common import MIN_SPACING
from aesthetic_edits.edits.extent import _arm_frames, arms_down
from aesthetic_edits.limbs import find_arm_chains
from aesthetic_edits.representation import UnderlyingRepresentation
from engine_fixtures import humanoid, make_track, posed_humanoid, quat_keys

FIELDS = ("times", "values", "handle_left", "handle_right", "interpolation", "easing", "handle_left_type",
          "handle_right_type", "tension")


def state(action):
    return [tuple(getattr(t, f).copy() for f in FIELDS) for t in action.tracks]


def same(a, b) -> bool:
    return all(x.shape == y.shape and x.tobytes() == y.tobytes() for ta, tb in zip(a, b) for x, y in zip(ta, tb))


motions = st.tuples(st.integers(3, 8), st.integers(0, 10_000), st.booleans())


def make_motion(args):
    """A posed humanoid: sparse poses at random spacing, or dense (a key on each of 60 frames)."""
    n, seed, dense = args
    if dense:
        t = np.arange(1, 61, dtype=float)
        rep, action = posed_humanoid(frames=tuple(t), seed=seed)
        return rep, action
    frames = tuple(1 + np.cumsum(np.random.default_rng(seed).integers(4, 16, n)))
    return posed_humanoid(frames=frames, seed=seed)


def run(action, edit, target=None):
    return edit.apply(Script([action]), target or Target())


# -- neutral and untargeted ------------------------------------------------------------------------------------
@settings(max_examples=examples(60), deadline=None)
@given(motion=motions, which=st.sampled_from(["succession", "amplitude", "amplitude_rest", "shoulder", "reach"]))
@counted
def test_neutral_edits_are_exact_no_ops(motion, which):
    rep, action = make_motion(motion)
    before = state(action)
    edit = {"succession": Succession(offset=0.0), "amplitude": Amplitude(factor=1.0),
            "amplitude_rest": Amplitude(factor=1.0, reference="REST"), "shoulder": Extent(factor=1.0),
            "reach": Extent(method="REACH", factor=1.0)}[which]
    assert edit.is_neutral()
    report = run(action, edit)
    assert report.tracks_changed == 0
    assert same(before, state(action))
    assert not any(t.keys_changed() for t in action.tracks)


@settings(max_examples=examples(60), deadline=None)
@given(motion=motions, factor=st.floats(0.2, 2.5), bones=st.sets(st.sampled_from(
    ["hips", "spine", "chest", "upper_arm.L", "forearm.L", "hand.R", "head"]), min_size=1, max_size=4),
    which=st.sampled_from(["succession", "amplitude", "shoulder", "reach", "tension"]))
@counted
def test_untargeted_dofs_are_bit_identical(motion, factor, bones, which):
    rep, action = make_motion(motion)
    edit = {"succession": Succession(offset=0.05 * factor), "amplitude": Amplitude(factor=factor),
            "shoulder": Extent(factor=factor), "reach": Extent(method="REACH", factor=factor),
            "tension": Tension(value=factor / 2.5)}[which]
    reach_bones = {"upper_arm.L", "forearm.L", "hand.L", "upper_arm.R", "forearm.R", "hand.R"}
    before = state(action)
    run(action, edit, Target(bones=frozenset(bones)))
    after = state(action)
    for track, b, a in zip(action.tracks, before, after):
        touched = track.dof.bone in bones or (which == "reach" and track.dof.bone in reach_bones and
                                              bones & reach_bones)
        if not touched:
            assert same([b], [a]), f"{track.dof.bone} was not targeted but changed"


@settings(max_examples=examples(40), deadline=None)
@given(motion=motions, pose=st.integers(0, 2))
@counted
def test_edits_of_one_pose_leave_other_poses_keys_alone(motion, pose):
    rep, action = make_motion(motion)
    target = Target(action="Act", cycle=0, pose=pose)
    ends_before = {}
    for i, t in enumerate(action.tracks):
        seg = t.segment_pose
        ends_before[i] = {int(k): t.values[k].copy() for s, k in zip(seg, t.pose_keys[1:])
                          if s >= 0 and s != pose}
    run(action, Amplitude(factor=1.8), target)
    for i, t in enumerate(action.tracks):
        for k, v in ends_before[i].items():
            np.testing.assert_array_equal(t.values[k], v)


# -- succession ------------------------------------------------------------------------------------------------
def onsets(action):
    """First key time of each bone's first transition."""
    out = {}
    for i, t in enumerate(action.tracks):
        first = np.flatnonzero(t.segment_pose >= 0)[0]
        out[t.dof.bone] = t.times[t.pose_keys[first]]
    return out


def expected_steps(action, reverse):
    """Per pose, each moving joint's steps, worked out here from the skeleton's parents alone: forward, the number
    of its ancestors that move in the pose; reverse, the longest chain of moving joints below it. On dense motion a
    joint that moves anywhere moves in every pose."""
    sk = action.representation.skeleton
    movers = [set() for _ in action.poses]
    for t in action.tracks:
        for pose in t.segment_pose[t.segment_pose >= 0]:
            movers[pose].add(t.dof.bone)
    dense = {t.dof.bone for t in action.tracks if t.dense and (t.segment_pose >= 0).any()}
    movers = [m | dense if m else m for m in movers]  # dense motion: moving anywhere counts in every pose
    out = []
    for bones in movers:
        up = {b: [a for a in sk.ancestors(b) if a in bones] for b in bones}
        if not reverse:
            out.append({b: len(up[b]) for b in bones})
            continue
        height = {b: 0 for b in bones}
        for b in sorted(bones, key=lambda n: -len(up[n])):
            if up[b]:
                height[up[b][0]] = max(height[up[b][0]], height[b] + 1)
        out.append(height)
    return out


@settings(max_examples=examples(50), deadline=None)
@given(motion=motions, offset=st.floats(0.01, 0.3), reverse=st.booleans())
@counted
def test_succession_delay_grows_with_depth_and_branches_match(motion, offset, reverse):
    rep, action = make_motion(motion)
    old_times = [t.times.copy() for t in action.tracks]
    steps = expected_steps(action, reverse)
    run(action, Succession(offset=offset, direction="REVERSE" if reverse else "FORWARD"))
    for i, (t, old) in enumerate(zip(action.tracks, old_times)):
        assert np.all(np.diff(t.times) > 0)
        shift = t.times - old[t.source]  # a key split off by the succession is a copy of its source key
        wanted = []
        for n, e in enumerate(action.elements(i)):
            delay = steps[e.pose.number][t.dof.bone] * offset * rep.fps
            wanted.append(delay)
            # Each transition keeps its duration and starts `depth x t` late (later only if a hold was too short).
            assert shift[e.end_key] == pytest.approx(shift[e.start_key], abs=1e-9), "the duration changed"
            assert shift[e.start_key] >= delay - 1e-9
            if n == 0:
                assert shift[e.start_key] == pytest.approx(delay, abs=1e-9)
        if np.ptp(wanted) == 0:  # one delay for every transition of the DOF: every key from its first start to
            first, last = action.elements(i)[0].start_key, action.elements(i)[-1].end_key  # its last end moves by
            np.testing.assert_allclose(shift[first:last + 1], wanted[0], atol=1e-9)  # it; holds before and after
            outer = np.r_[shift[:first], shift[last:]]  # absorb it
            assert np.all((outer >= -1e-9) & (outer <= wanted[0] + 1e-9))
    if len(steps[0]) == len(rep.animated_bones()):  # everything moves in pose 0: the whole tree, as in the paper
        full = steps[0]
        for left, right in rep.skeleton.symmetric_pairs():  # both branches in parallel
            if left in full:
                assert full[left] == full[right]
        if not reverse:
            assert full["hips"] == 0 and full["spine"] < full["chest"] < full["shoulder.L"] < full["upper_arm.L"] \
                < full["hand.L"]
        else:
            assert full["hand.L"] == 0 and full["head"] == 0 and full["forearm.L"] < full["upper_arm.L"] < \
                full["chest"]


def test_succession_depth_counts_only_the_joints_that_move():
    """Only the arm moves in pose 1: the upper arm, its first moving joint, starts on time at any target level."""
    sk = humanoid()
    frames = [1, 25, 37, 61]
    still = quat_keys([0, 20, 20, 20])  # moves in pose 0, holds in pose 1
    arm = quat_keys([0, 30, 30, -30])  # a hold after pose 0 absorbs that pose's delays
    tracks = [make_track(i, b, "rotation_quaternion", frames, still) for i, b in enumerate(["hips", "spine",
                                                                                             "chest"])]
    tracks += [make_track(3 + i, b, "rotation_quaternion", frames, arm) for i, b in enumerate(
        ["upper_arm.L", "forearm.L", "hand.L"])]
    for label in ("", "a", "a_0", "a_0_1"):
        fresh = [make_track(t.dof.index, t.dof.bone, t.dof.channel, frames, t.values) for t in tracks]
        action = build_action("a", UnderlyingRepresentation(sk, fresh, 24.0))
        Succession(offset=0.1).apply(Script([action]), Target.parse(label, ["a"]))
        upper, fore, hand = fresh[3:]
        second = lambda track: track.times[track.pose_keys[np.flatnonzero(track.segment_pose == 1)[0]]]  # noqa
        assert second(upper) == pytest.approx(37.0), f"target '{label}': the first moving joint is on time"
        assert second(fore) == pytest.approx(37.0 + 2.4) and second(hand) == pytest.approx(37.0 + 4.8)


def test_succession_hold_absorbs_then_later_keys_move():
    sk = humanoid()
    # hips: a transition 1->11, a hold to 21, a transition to 31. spine (depth 1) the same.
    q = quat_keys([0, 30, 30, -10])
    tracks = [make_track(i, b, "rotation_quaternion", [1, 11, 21, 31], q) for i, b in enumerate(["hips", "spine"])]
    rep = UnderlyingRepresentation(sk, tracks, fps=10.0)
    action = build_action("a", rep)
    # Only the first pose: spine's first transition starts 0.5 s = 5 frames late; the hold (10 frames) absorbs it.
    Succession(offset=0.5).apply(Script([action]), Target(pose=0))
    np.testing.assert_allclose(tracks[1].times, [6, 16, 21, 31])
    np.testing.assert_allclose(tracks[0].times, [1, 11, 21, 31])
    # Longer than the hold: 1.5 s = 15 frames; the second transition is pushed so the hold shrinks to MIN_SPACING.
    tracks = [make_track(i, b, "rotation_quaternion", [1, 11, 21, 31], q) for i, b in enumerate(["hips", "spine"])]
    action = build_action("a", UnderlyingRepresentation(sk, tracks, fps=10.0))
    Succession(offset=1.5).apply(Script([action]), Target(pose=0))
    np.testing.assert_allclose(tracks[1].times, [16, 26, 26 + MIN_SPACING, 36 + MIN_SPACING])


def test_succession_per_transition_offsets_split_a_shared_key():
    """The paper's bow: 0.2 s for the first transition, 0.3 s for the second, with no hold between them."""
    sk = humanoid()
    q = quat_keys([0, 40, -20])
    tracks = [make_track(i, b, "rotation_quaternion", [1, 25, 49], q) for i, b in enumerate(["hips", "spine",
                                                                                               "chest"])]
    action = build_action("bow", UnderlyingRepresentation(sk, tracks, fps=24.0))
    Succession(offset={0: 0.2, 1: 0.3}).apply(Script([action]), Target())
    chest = tracks[2]  # depth 2: first transition 9.6 frames late, second 14.4
    np.testing.assert_allclose(chest.times, [1 + 9.6, 25 + 9.6, 25 + 14.4, 49 + 14.4])
    np.testing.assert_array_equal(chest.values[1], chest.values[2])  # a hold key copy
    assert chest.interpolation[1, 0] == 0  # the split-off hold is constant
    np.testing.assert_allclose(tracks[0].times, [1, 25, 49])
    # The hierarchy still knows the poses: the next edit in the same script reaches the same elements.
    assert [e.pose.number for e in action.elements(2)] == [0, 1]
    assert [e.duration for e in action.elements(2)] == [24.0, 24.0]


def test_succession_from_a_chosen_root_spreads_both_ways():
    rep, action = posed_humanoid()
    before = onsets(action)
    run(action, Succession(offset=0.1, root="hand.L"))
    d = {b: onsets(action)[b] - before[b] for b in before}
    assert d["hand.L"] == 0 and d["forearm.L"] < d["upper_arm.L"] < d["chest"] < d["hand.R"]


# -- amplitude -------------------------------------------------------------------------------------------------
def angles_between(q):
    """Rotation angles between consecutive keys (via the log map: precise near zero, unlike arccos)."""
    return np.linalg.norm(rot.quat_log(rot.quat_mul(rot.quat_inverse(q[:-1]), q[1:])), axis=1)


@settings(max_examples=examples(60), deadline=None)
@given(a=st.floats(0.0, 3.0), swing=st.floats(5, 60), n=st.integers(2, 8), seed=st.integers(0, 1000))
@counted
def test_amplitude_scales_alternating_poses_exactly_on_the_sphere(a, swing, n, seed):
    axis = np.random.default_rng(seed).normal(size=3)
    base = rot.quat_exp(np.random.default_rng(seed + 1).normal(size=3) * 0.3)
    angles = np.array([swing if i % 2 else -swing for i in range(n + 1)]) / 2
    q = rot.quat_mul(base, quat_keys(angles, axis))
    track = make_track(0, "spine", "rotation_quaternion", np.arange(n + 1) * 10.0, q)
    action = build_action("wave", UnderlyingRepresentation(humanoid(), [track], 24.0))
    run(action, Amplitude(factor=a))
    np.testing.assert_allclose(np.linalg.norm(track.values, axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(track.values * q, axis=1) >= 0), "sign follows the original keys"
    np.testing.assert_allclose(np.degrees(angles_between(track.values)), a * swing, atol=1e-6)


@settings(max_examples=examples(60), deadline=None)
@given(motion=motions, a1=st.floats(1.0, 2.0), a2=st.floats(1.0, 2.0), c=st.floats(0.0, 1.0))
@counted
def test_amplitude_range_grows_with_the_factor(motion, a1, a2, c):
    """Dense motion is made smooth here, as captured motion is: random angles on every frame would be all
    frame-to-frame flicker, which amplitude above 1 leaves as it is (README, Dense motion)."""
    rep, _ = make_motion(motion)
    lo, hi = sorted((a1, a2))
    kernel = np.exp(-0.5 * (np.arange(-9, 10) / 3.0) ** 2)
    kernel /= kernel.sum()

    def ranges(a):
        fresh = [t.original() for t in rep.tracks]
        for t in fresh:
            t.writable()
            t.values = rot.euler_from_quat(t.values, "XYZ")  # as Euler channels: scaled component by component
            if motion[2]:
                padded = np.pad(t.values, ((9, 9), (0, 0)), mode="edge")
                t.values = np.stack([np.convolve(col, kernel, mode="valid") for col in padded.T], axis=1)
            t.handle_left[:, :3, 1] = t.values
            t.handle_right[:, :3, 1] = t.values
        tracks = [make_track(i, t.dof.bone, "rotation_euler", t.times, t.values) for i, t in enumerate(fresh)]
        action = build_action("x", UnderlyingRepresentation(rep.skeleton, tracks, 24.0))
        run(action, Amplitude(factor=a))
        return np.array([np.ptp(t.values, axis=0) for t in tracks])

    r1, rlo, rhi, rc = ranges(1.0), ranges(lo), ranges(hi), ranges(c)
    assert np.all(rhi >= rlo - 1e-9) and np.all(rlo >= r1 - 1e-9), "range grows with a above 1"
    assert np.all(rc <= r1 + 1e-9), "and never grows below 1"


def test_amplitude_two_suggestions_are_averaged():
    """Worked by hand: poses 0, 10, 0, 20 (one Euler channel), a = 2."""
    v = np.zeros((4, 3))
    v[:, 0] = [0, 10, 0, 20]
    track = make_track(0, "spine", "rotation_euler", [1, 11, 21, 31], v)
    action = build_action("x", UnderlyingRepresentation(humanoid(), [track], 24.0))
    run(action, Amplitude(factor=2.0))
    # Transition averages 5, 5, 10. First: 5 + 2(0-5) = -5. Second: ((5+2*5) + (5+2*5))/2 = 15.
    # Third: ((5 + 2(0-5)) + (10 + 2(0-10)))/2 = -7.5. Last: 10 + 2(20-10) = 30.
    np.testing.assert_allclose(track.values[:, 0], [-5, 15, -7.5, 30])


def test_amplitude_about_the_rest_pose_and_a_named_pose():
    v = np.zeros((3, 3))
    v[:, 1] = [10, 20, 40]
    for reference, expect in (("REST", [5, 10, 20]), ("middle", [15, 20, 30])):
        track = make_track(0, "spine", "rotation_euler", [1, 11, 21], v)
        action = build_action("x", UnderlyingRepresentation(humanoid(), [track], 24.0), {11.0: "middle"})
        run(action, Amplitude(factor=0.5, reference=reference))
        np.testing.assert_allclose(track.values[:, 1], expect)


def test_amplitude_respects_joint_limits():
    from aesthetic_edits.representation import JointLimit

    v = np.zeros((3, 3))
    v[:, 0] = np.radians([0, 50, 0])
    track = make_track(0, "forearm.L", "rotation_euler", [1, 11, 21], v)
    limit = JointLimit("XYZ", (np.radians(-10), -1, -1), (np.radians(60), 1, 1), (True, False, False))
    rep = UnderlyingRepresentation(humanoid(), [track], 24.0, {"forearm.L": limit})
    report = run(build_action("x", rep), Amplitude(factor=3.0))
    assert np.degrees(track.values[:, 0].max()) == pytest.approx(60)
    assert np.degrees(track.values[:, 0].min()) == pytest.approx(-10)
    assert "joint limits" in report.notes[0]


def test_amplitude_ramp_over_repetitions_builds_a_crescendo():
    frames = np.arange(0, 13) * 8 + 1.0  # 6 repetitions of two poses
    angles = np.array([0] + [20, -20] * 6) / 2
    track = make_track(0, "hips", "rotation_quaternion", frames, quat_keys(angles))
    markers = {float(f): "cycle" for f in frames[::2][:-1]}
    action = build_action("twist", UnderlyingRepresentation(humanoid(), [track], 24.0), markers)
    assert [c.repetition for c in action.cycles] == list(range(6)) and len({c.index for c in action.cycles}) == 1
    assert action.all_elements()[-1].label == "twist_0_1_0_5"
    run(action, Amplitude(factor=Ramp(0.5, 1.5)))
    swings = np.degrees(angles_between(track.values))[1:]
    assert np.all(np.diff(swings[::2]) > 0), f"swings should grow repetition by repetition: {swings}"


# -- extent ----------------------------------------------------------------------------------------------------
def test_arm_chains_found_on_common_names():
    sk = humanoid()
    chains = {c.side: c for c in find_arm_chains(sk)}
    assert chains["L"].upper == "upper_arm.L" and chains["L"].hand == "hand.L" and chains["L"].collar == "shoulder.L"
    from aesthetic_edits.skeleton import Skeleton

    for names in (["Hips", "Spine", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand"],
                  ["Hips", "Chest", "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L"],
                  ["root", "MCH-x", "shoulder.L", "upper_arm_fk.L", "forearm_fk.L", "MCH-hand_fk.L", "hand_fk.L"]):
        chain_sk = Skeleton(names, np.arange(-1, len(names) - 1), np.tile(np.eye(4), (len(names), 1, 1)),
                            np.ones(len(names)))
        (c,) = find_arm_chains(chain_sk)
        assert (c.upper, c.fore) == (names[3], names[4]) and c.hand == names[-1] and c.collar == names[2]


def bent_arms(seed=4, elbow=(80, 100, 100, 120, 90)):
    """A posed humanoid whose elbows bend well (80-110 degrees), so nearer and farther are both reachable."""
    rep, _ = posed_humanoid(seed=seed)
    for side in "LR":
        track = rep.rotation_track(f"forearm.{side}")
        track.values = quat_keys(elbow, axis=(1.0, 0.0, 0.2))
        track.writable()  # the keys as read are read-only until then
        for h in (track.handle_left, track.handle_right):
            h[:, :, 1] = track.values
    return rep, build_action("Act", rep)


def arm_distances(rep, chain):
    """(key times, hand-shoulder distance, hand's local rotation) at the upper arm's keys."""
    sk = rep.skeleton
    tracks = [rep.rotation_track(b) for b in (chain.upper, chain.fore, chain.hand)]
    times = tracks[0].times
    q = [rot.quat_normalize(t.value_at(times)) for t in tracks]
    *_, d = _arm_frames(q, sk.rest_relative(chain.fore), sk.rest_relative(chain.hand))
    return times, d, rot.quat_normalize(tracks[2].value_at(times))


@pytest.mark.parametrize("factor", [0.6, 0.85, 1.2])
def test_reach_scales_the_average_hand_shoulder_distance(factor):
    rep, action = bent_arms()
    chain = next(c for c in find_arm_chains(rep.skeleton) if c.side == "L")
    t0, d0, _ = arm_distances(rep, chain)
    full = rep.skeleton.lengths[rep.skeleton.index(chain.upper)] + rep.skeleton.lengths[rep.skeleton.index(chain.fore)]
    assert factor * d0.mean() + (d0 - d0.mean()).max() < 0.99 * full, "the test poses must stay reachable"
    hand_world_before = _hand_world(rep, chain)
    report = run(action, Extent(method="REACH", factor=factor))
    t1, d1, _ = arm_distances(rep, chain)
    assert not report.notes  # every key reachable: nothing held at full stretch or full bend
    assert d1.mean() == pytest.approx(factor * d0.mean(), rel=1e-6)
    np.testing.assert_allclose(d1 - d1.mean(), d0 - d0.mean(), atol=1e-6)  # offsets kept
    np.testing.assert_allclose(np.abs(np.sum(_hand_world(rep, chain) * hand_world_before, axis=1)), 1, atol=1e-9)


def test_reach_beyond_full_stretch_is_held_there_and_says_so():
    rep, action = posed_humanoid(seed=4)  # nearly straight arms: 1.2 times their distance is out of reach
    chain = next(c for c in find_arm_chains(rep.skeleton) if c.side == "L")
    sk = rep.skeleton
    full = sk.lengths[sk.index(chain.upper)] + sk.lengths[sk.index(chain.fore)]
    _, d0, _ = arm_distances(rep, chain)
    assert 1.2 * d0.min() > full
    report = run(action, Extent(method="REACH", factor=1.2))
    _, d1, _ = arm_distances(rep, chain)
    assert any("L arm" in n and "full stretch" in n for n in report.notes), report.notes
    assert d1.max() <= full * (1 + 1e-9)  # held at full stretch, never beyond
    np.testing.assert_allclose(d1, full, rtol=1e-3)


def _hand_world(rep, chain):
    """The hand's orientation in the upper arm's rest frame at each key (it must not change)."""
    sk = rep.skeleton
    tracks = [rep.rotation_track(b) for b in (chain.upper, chain.fore, chain.hand)]
    q = [rot.quat_normalize(t.values) for t in tracks]
    rf = rot.matrix_to_quat(sk.rest_relative(chain.fore)[:3, :3])
    rh = rot.matrix_to_quat(sk.rest_relative(chain.hand)[:3, :3])
    return rot.quat_mul(rot.quat_mul(rot.quat_mul(rot.quat_mul(q[0], rf), q[1]), rh), q[2])


def test_shoulder_extent_blends_towards_arms_down():
    rep, action = posed_humanoid(seed=2)
    chain = next(c for c in find_arm_chains(rep.skeleton) if c.side == "R")
    upper = rep.rotation_track(chain.upper)
    down = arms_down(rep, chain, upper.times)
    before = angles_to(upper.values, down)
    run(action, Extent(factor=0.5))
    after = angles_to(upper.values, down)
    np.testing.assert_allclose(after, 0.5 * before, atol=1e-9)
    # On a still body (the rest pose) arms-down hangs the arm along the torso, a little out to its side.
    still, _ = posed_humanoid(seed=2, bones=["hips"])
    (q,) = arms_down(still, chain, np.array([1.0]))
    sk = rep.skeleton
    rest = rot.matrix_to_quat(sk.rest[sk.index(chain.upper), :3, :3])
    direction = rot.quat_rotate(rot.quat_mul(rest, q), [0.0, 1.0, 0.0])
    assert -0.99 < direction[2] < -0.95 and direction[0] < 0, direction


def angles_to(q, ref):
    return np.linalg.norm(rot.quat_log(rot.quat_mul(rot.quat_inverse(np.broadcast_to(ref, q.shape)), q)), axis=1)


# -- tension, combination, labels ------------------------------------------------------------------------------
def test_tension_flows_down_and_is_set_per_element():
    rep, action = posed_humanoid()
    elements = action.all_elements()
    action.properties["tension"] = 0.3
    assert all(e.get("tension") == 0.3 for e in elements)
    run(action, Tension(value=0.9), Target.parse("Act_0_1"))
    for e in action.all_elements():
        assert e.get("tension") == (0.9 if e.pose.index == 1 else 0.3)
    action.poses[2].properties["curve"] = "ease"
    assert all(e.get("curve") == ("ease" if e.pose.number == 2 else None) for e in action.all_elements())


def test_edits_combine_in_documented_order_deterministically():
    """Together, edits run by stage (tension, amplitude, extent, succession) whatever order they are given in: the
    same keys as applying them one by one in that order, which differ from other orders."""
    def edits():
        return {"s": Succession(offset=0.1), "a": Amplitude(factor=1.4), "e": Extent(factor=0.7),
                "t": Tension(value=0.2)}

    def together(order):
        rep, action = posed_humanoid(seed=7)
        e = edits()
        reports = apply_edits(Script([action]), [(e[k], Target()) for k in order])
        assert [r.edit for r in reports] == ["tension", "amplitude", "extent", "succession"]
        return state(action)

    def one_by_one(order):
        rep, action = posed_humanoid(seed=7)
        e = edits()
        for k in order:
            e[k].apply(Script([action]), Target())
        return state(action)

    documented = one_by_one("taes")
    assert not same(documented, one_by_one("saet")) and not same(documented, one_by_one("tesa")), \
        "the order must matter here, or this test could not fail"
    for order in ("saet", "tesa", "aste", "taes"):
        assert same(together(order), documented), f"edits given as {order} did not run in the documented order"
    assert same(together("saet"), together("saet"))


def test_target_labels_parse():
    t = Target.parse("wave_hello_0_1_23_2", ["wave_hello"])
    assert (t.action, t.cycle, t.pose, t.dof, t.repetition) == ("wave_hello", 0, 1, 23, 2)
    assert Target.parse("wave_*_1").cycle is None and Target.parse("wave_*_1").pose == 1
    with pytest.raises(ValueError):
        Target.parse("wave_x")


def test_write_your_own_edit_as_the_readme_shows(tmp_path):
    """The README's example edit, word for word, registers and works like the built-in ones."""
    import importlib.util
    import re
    from pathlib import Path

    from aesthetic_edits import edit_types, properties, register_edit

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.search(r"```python\n# aesthetic_edits/edits/damping.py\n(.*?)```", readme, re.S).group(1)
    module_file = tmp_path / "damping.py"
    module_file.write_text(code.replace("from ..properties", "from aesthetic_edits.properties").replace(
        "from ._common", "from aesthetic_edits.edits._common"))
    spec = importlib.util.spec_from_file_location("readme_damping", module_file)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    damping = module.Damping
    try:
        register_edit(damping)
        assert edit_types()["damping"] is damping
        v = np.zeros((3, 3))
        v[:, 0] = [0.0, 1.0, 0.0]
        track = make_track(0, "spine", "rotation_euler", [1, 11, 21], v)
        action = build_action("x", UnderlyingRepresentation(humanoid(), [track], 24.0))
        apply_edits(Script([action]), [(damping(amount=0.5), Target(pose=0))])
        np.testing.assert_allclose(track.values[:, 0], [0.0, 0.5, 0.0])
        assert damping(amount=0.0).is_neutral()
    finally:
        properties._REGISTRY.pop("damping", None)


def test_reach_refuses_zero_length_arm_bones():
    rep, action = posed_humanoid(seed=1)
    rep.skeleton.lengths[rep.skeleton.index("forearm.L")] = 0.0
    before = state(action)
    with pytest.raises(ValueError, match="zero length"):
        run(action, Extent(method="REACH", factor=0.8))
    assert same(before, state(action))


def test_shoulder_extent_keeps_euler_arms_continuous():
    """Euler keys near the +-180 degree wrap stay continuous (no jump to the other branch)."""
    rep, _ = posed_humanoid(seed=3)
    chain = next(c for c in find_arm_chains(rep.skeleton) if c.side == "L")
    frames = np.arange(1, 41, dtype=float)
    euler = np.stack([np.radians(170 + 20 * np.sin(frames / 6)), 0.3 * np.cos(frames / 5),
                      np.radians(60) + 0 * frames], axis=1)
    euler = rot.euler_make_continuous(euler, "XYZ")
    track = make_track(0, chain.upper, "rotation_euler", frames, euler)
    action = build_action("x", UnderlyingRepresentation(rep.skeleton, [track], 24.0))
    run(action, Extent(factor=0.6))
    assert not np.array_equal(track.values, euler)
    assert np.abs(np.diff(track.values, axis=0)).max() < np.radians(30), "no wrap jumps"


def test_edits_apply_at_script_action_and_element_level():
    """One script, two actions: the whole script, one action by name, one transition element by label."""
    rep_a, wave = posed_humanoid(seed=1, bones=["spine", "chest", "neck"])
    rep_b, bow = posed_humanoid(seed=2, bones=["spine", "chest", "neck"])
    bow.name = "bow"
    wave.name = "wave"
    script = Script([wave, bow])
    before = {a.name: state(a) for a in script.actions}
    Amplitude(factor=1.5).apply(script, Target.parse("bow", ["wave", "bow"]))
    assert same(before["wave"], state(wave)) and not same(before["bow"], state(bow))
    Amplitude(factor=1.5).apply(script, Target())
    assert not same(before["wave"], state(wave))
    # A single element: DOF 1 (chest) in pose 1 of cycle 0 of "wave".
    snapshot = state(wave)
    target = Target.parse("wave_0_1_1", ["wave", "bow"])
    Amplitude(factor=2.0).apply(script, target)
    after = state(wave)
    assert same([snapshot[0]], [after[0]]) and same([snapshot[2]], [after[2]])
    assert not same([snapshot[1]], [after[1]])
    element = next(e for e in wave.elements(1) if e.label == "wave_0_1_1")
    assert element.pose.index == 1 and element.dof.bone == "chest"


@settings(max_examples=examples(40), deadline=None)
@given(motion=motions, factor=st.floats(0.2, 2.5), which=st.sampled_from(["amplitude", "shoulder", "reach"]))
@counted
def test_shape_edits_keep_key_count_order_and_unit_quaternions(motion, factor, which):
    rep, action = make_motion(motion)
    counts = [t.times.copy() for t in action.tracks]
    edit = {"amplitude": Amplitude(factor=factor), "shoulder": Extent(factor=factor),
            "reach": Extent(method="REACH", factor=factor)}[which]
    run(action, edit)
    for t, times in zip(action.tracks, counts):
        np.testing.assert_array_equal(t.times, times)  # shape edits never move or add keys
        np.testing.assert_allclose(np.linalg.norm(t.values, axis=1), 1.0, atol=1e-9)


def test_a_delay_that_exactly_fills_the_last_hold_keeps_its_timing_and_keeps_the_hold_key():
    """A 12-frame delay into a 12-frame final hold: the transition starts exactly 12 frames later (the paper's depth
    x t), and the hold's last key, which a key cannot share a frame with, stays a key spacing after it. The action
    is then 0.1 frame longer, and the note says so: no key is dropped and no delay is shortened."""
    frames = [1.0, 13.0, 25.0]  # a transition, then a 12-frame hold
    track = make_track(0, "hips", "rotation_quaternion", frames, quat_keys([0, 30, 30]))
    track2 = make_track(1, "spine", "rotation_quaternion", frames, quat_keys([0, 30, 30]))
    rep = UnderlyingRepresentation(humanoid(), [track, track2], 24.0)
    action = build_action("Act", rep, loop="OFF")
    report = Succession(offset=0.5).apply(Script([action]), Target())  # spine is one step deep: 12 frames
    assert len(track2.times) == 3 and track2.times[0] == 13.0 and track2.times[1] == 25.0
    assert track2.times[2] == pytest.approx(25.0 + MIN_SPACING)
    assert any("end moved 0.1 frame(s)" in n for n in report.notes)


def _retime_one_span_at_a_time(track, delay):
    """The reference for `retime`'s key times: each transition's keys moved by its shift (a shared key keeps the
    earlier one's), each hold's inner keys spread linearly between its moved ends, one by one."""
    from aesthetic_edits.edits._common import MIN_SPACING

    segp, p, t = track.segment_pose, track.pose_keys, track.times
    trans = np.flatnonzero(segp >= 0)
    start_key, end_key = p[trans], p[trans + 1]
    s, f = t[start_key], t[end_key]
    dur = f - s
    intervals = start_key[1:] - end_key[:-1]
    offset = np.concatenate([[0.0], np.cumsum(dur[:-1] + intervals * MIN_SPACING)])
    wanted = s + delay[trans]
    if start_key[0] > 0:
        wanted[0] = max(wanted[0], t[0] + start_key[0] * MIN_SPACING)
    x = np.maximum.accumulate(wanted - offset) + offset
    shift = x - s
    new_t = t.copy()
    for e in reversed(range(len(trans))):
        new_t[start_key[e]:end_key[e] + 1] = t[start_key[e]:end_key[e] + 1] + shift[e]
    n = len(t)
    holds = [(0, start_key[0], t[0], x[0], False)] if start_key[0] > 0 else []
    holds += [(end_key[e], start_key[e + 1], f[e] + shift[e], x[e + 1], False) for e in range(len(trans) - 1)
              if start_key[e + 1] > end_key[e]]
    if end_key[-1] < n - 1:
        last = end_key[-1]
        holds.append((last, n - 1, f[-1] + shift[-1], max(t[-1], f[-1] + shift[-1] + (n - 1 - last) * MIN_SPACING),
                      True))
    for a, b, ta, tb, tail in holds:
        span = t[b] - t[a]
        sigma = (tb - ta) / span if span > 0 else 1.0
        inner = np.arange(a + 1, b + 1 if tail else b)
        new_t[inner] = ta + (t[inner] - t[a]) * sigma
    return new_t


@pytest.mark.parametrize("seed", range(5))
def test_retime_moves_every_transition_and_hold_at_once_as_one_by_one(seed):
    """`retime` moves the keys of all transitions and holds in a few array operations: the key times are, to the
    bit, those of moving them one by one (shared keys, holds before the first transition and after the last)."""
    import copy

    from aesthetic_edits.edits._common import retime

    rng = np.random.default_rng(seed)
    frames = np.unique(np.concatenate([[1.0], np.cumsum(rng.integers(1, 9, 14)).astype(float) + 1.0]))
    _, action = posed_humanoid(frames=tuple(frames), seed=seed, key_poses="KEYS")
    checked = split = 0
    for track in action.tracks:
        delay = np.round(rng.uniform(-1.0, 5.0, len(track.segment_pose)), 1)
        expected = _retime_one_span_at_a_time(track, delay) if np.any(track.segment_pose >= 0) else None
        moved = copy.deepcopy(track)
        if not retime(moved, delay) or expected is None:
            continue
        # the keys a split added are copies (the same source key as the key before them): the others are checked
        own = np.concatenate([[True], moved.source[1:] != moved.source[:-1]])
        np.testing.assert_array_equal(moved.times[own], expected)
        checked += 1
        split += int(len(moved.times) > len(expected))
    assert checked >= 5 and split >= 1


def test_keys_inside_spans_are_found_for_all_spans_at_once_as_one_by_one():
    """Reach extent's `_inside`: which keys fall in any span and the factor of the last span each falls in, all
    spans at once, equal to going through the spans one by one (overlapping spans, keys on span ends)."""
    from aesthetic_edits.edits._ik_extent import _inside

    rng = np.random.default_rng(2)
    times = np.cumsum(rng.uniform(0.2, 2.0, 300))
    start = rng.uniform(0, times[-1], 40)
    end = start + rng.uniform(0, 20, 40)
    start[:5] = times[[3, 50, 51, 120, 299]]  # spans starting on keys
    fac = rng.uniform(0.5, 2.0, 40)
    inside, k = _inside(times, (start, end, fac))
    ref_inside, ref_k = np.zeros(len(times), dtype=bool), np.ones(len(times))
    for a, b, f in zip(start, end, fac):
        sel = (times >= a - 1e-6) & (times <= b + 1e-6)
        ref_inside |= sel
        ref_k = np.where(sel, f, ref_k)
    np.testing.assert_array_equal(inside, ref_inside)
    np.testing.assert_array_equal(k, ref_k)
    assert inside.any() and not inside.all()
    empty = _inside(times, (np.zeros(0), np.zeros(0), np.zeros(0)))
    assert not empty[0].any() and np.all(empty[1] == 1.0)


def test_an_unedited_view_is_the_original_without_a_copy_and_cannot_be_written():
    """`Track.unedited()` is what `original()` gives, field for field, but shares the read-only keys as read (the
    contacts pass reads the unedited motion of every track: at 2 M keys two copies of it were 200 MB)."""
    _, action = posed_humanoid()
    track = action.tracks[0]
    track.values = track.values * 1.5  # an edit
    view, copy_ = track.unedited(), track.original()
    for name in ("times", "values", "handle_left", "handle_right", "interpolation", "easing", "handle_left_type",
                 "handle_right_type", "pose_keys", "source"):
        np.testing.assert_array_equal(getattr(view, name), getattr(copy_, name))
    assert np.isnan(view.tension).all() and view.segment_pose is None and not view.seam
    assert view.dof is track.dof and view.dense == track.dense
    assert np.shares_memory(view.values, track._original[1]) and not view.values.flags.writeable
    assert not np.array_equal(view.values, track.values)
    with pytest.raises(ValueError):
        view.values[0, 0] = 2.0


def test_reach_solves_an_arm_keyed_together_once_for_all_its_tracks(monkeypatch):
    """An arm whose tracks are keyed on the same frames, with the same share of the edit, has one two-bone solve
    (it was solved again for each of its tracks, with the same inputs); the keys are those of solving per track."""
    from aesthetic_edits.edits import extent as extent_module

    solves = []
    real = extent_module._two_bone
    monkeypatch.setattr(extent_module, "_two_bone", lambda *a, **k: solves.append(1) or real(*a, **k))
    rep, action = bent_arms()
    run(action, Extent(method="REACH", factor=0.8))
    once = [t.values.copy() for t in action.tracks]
    arms = len([c for c in find_arm_chains(rep.skeleton) if rep.rotation_track(c.fore) is not None])
    assert len(solves) == arms

    solves.clear()
    rep, action = bent_arms()
    monkeypatch.setattr(extent_module, "_same_solve", lambda *a: False)  # one solve per track, the old way
    run(action, Extent(method="REACH", factor=0.8))
    assert len(solves) > arms
    for t, values in zip(action.tracks, once):
        assert t.values.tobytes() == values.tobytes()


def test_a_reference_marker_where_no_pose_ends_says_so():
    """A pose marker on the first key (the state before the first pose) names no pose: asking for it says where the
    marker is and where the poses end, not that no marker names it."""
    v = np.zeros((3, 3))
    v[:, 1] = [10, 20, 40]
    track = make_track(0, "spine", "rotation_euler", [1, 11, 21], v)
    action = build_action("x", UnderlyingRepresentation(humanoid(), [track], 24.0), {1.0: "neutral", 11.0: "middle"})
    with pytest.raises(ValueError, match=r"the pose marker 'neutral' is at frame 1, where no pose of 'x' ends: put it "
                                         r"on a pose's frame \(11, 21\)"):
        run(action, Amplitude(factor=0.5, reference="neutral"))
    with pytest.raises(ValueError, match="no pose named 'nothing'"):
        run(action, Amplitude(factor=0.5, reference="nothing"))
