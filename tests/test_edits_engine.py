# SPDX-License-Identifier: GPL-3.0-or-later
"""The edits on the engine alone (no Blender): properties that must hold for any motion (hypothesis), and the
paper's definitions checked on small cases worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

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
@settings(max_examples=60, deadline=None)
@given(motion=motions, which=st.sampled_from(["succession", "amplitude", "amplitude_rest", "shoulder", "reach"]))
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


@settings(max_examples=60, deadline=None)
@given(motion=motions, factor=st.floats(0.2, 2.5), bones=st.sets(st.sampled_from(
    ["hips", "spine", "chest", "upper_arm.L", "forearm.L", "hand.R", "head"]), min_size=1, max_size=4),
    which=st.sampled_from(["succession", "amplitude", "shoulder", "reach", "tension"]))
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


@settings(max_examples=40, deadline=None)
@given(motion=motions, pose=st.integers(0, 2))
def test_edits_of_one_pose_leave_other_poses_keys_alone(motion, pose):
    rep, action = make_motion(motion)
    target = Target(action="Act", cycle=0, pose=pose)
    ends_before = {}
    for i, t in enumerate(action.tracks):
        seg = t.segment_pose
        # The targeted transition starts from the DOF's previous transition's pose (and its hold): usually pose - 1,
        # an earlier pose when the DOF holds through pose - 1 (dense motion found within the tolerance).
        moving = [s for s in seg if s >= 0]
        start = {moving[j - 1] for j in range(1, len(moving)) if moving[j] == pose}
        ends_before[i] = {int(k): t.values[k].copy() for s, k in zip(seg, t.pose_keys[1:])
                          if s >= 0 and abs(s - pose) > 1 and s not in start}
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


@settings(max_examples=50, deadline=None)
@given(motion=motions, offset=st.floats(0.01, 0.3), reverse=st.booleans())
def test_succession_delay_grows_with_depth_and_branches_match(motion, offset, reverse):
    rep, action = make_motion(motion)
    before = onsets(action)
    counts = [len(t.times) for t in action.tracks]
    order = [t.times.copy() for t in action.tracks]
    edit = Succession(offset=offset, direction="REVERSE" if reverse else "FORWARD")
    run(action, edit)
    after = onsets(action)
    steps = edit.joint_steps(rep.skeleton, rep.animated_bones())
    for bone in before:
        assert after[bone] - before[bone] == pytest.approx(steps[bone] * offset * rep.fps, abs=1e-9)
    for left, right in rep.skeleton.symmetric_pairs():
        if left not in after:
            continue
        assert after[left] - before[left] == pytest.approx(after[right] - before[right])
    # One offset for every transition: every key of a joint moves together; none is added, dropped or reordered.
    for t, n, o in zip(action.tracks, counts, order):
        assert len(t.times) == n
        assert np.all(np.diff(t.times) > 0)
        shift = t.times - o
        assert np.allclose(shift[:-1], shift[0]) or np.all(np.diff(t.times) >= MIN_SPACING - 1e-9)
    if not reverse:
        d = {b: after[b] - before[b] for b in before}
        assert d["hips"] == 0 and d["spine"] < d["chest"] < d["shoulder.L"] < d["upper_arm.L"] < d["hand.L"]
    else:
        d = {b: after[b] - before[b] for b in before}
        assert d["hand.L"] == 0 and d["head"] == 0 and d["forearm.L"] < d["upper_arm.L"] < d["chest"]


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


@settings(max_examples=60, deadline=None)
@given(a=st.floats(0.0, 3.0), swing=st.floats(5, 60), n=st.integers(2, 8), seed=st.integers(0, 1000))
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


@settings(max_examples=60, deadline=None)
@given(motion=motions, a1=st.floats(1.0, 2.0), a2=st.floats(1.0, 2.0), c=st.floats(0.0, 1.0))
def test_amplitude_range_grows_with_the_factor(motion, a1, a2, c):
    rep, _ = make_motion(motion)
    lo, hi = sorted((a1, a2))

    def ranges(a):
        fresh = [t.original() for t in rep.tracks]
        for t in fresh:
            t.values = rot.euler_from_quat(t.values, "XYZ")  # as Euler channels: scaled component by component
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


@pytest.mark.parametrize("factor", [0.6, 0.85, 1.2])
def test_reach_scales_the_average_hand_shoulder_distance(factor):
    rep, action = posed_humanoid(seed=4)
    chain = next(c for c in find_arm_chains(rep.skeleton) if c.side == "L")
    sk = rep.skeleton

    def distances():
        tracks = [rep.rotation_track(b) for b in (chain.upper, chain.fore, chain.hand)]
        times = tracks[0].times
        q = [rot.quat_normalize(t.value_at(times)) for t in tracks]
        *_, d = _arm_frames(q, sk.rest_relative(chain.fore), sk.rest_relative(chain.hand))
        return times, d, rot.quat_normalize(tracks[2].value_at(times))

    t0, d0, _ = distances()
    hand_world_before = _hand_world(rep, chain)
    report = run(action, Extent(method="REACH", factor=factor))
    t1, d1, _ = distances()
    if not report.notes:  # nothing had to be held at full stretch
        assert d1.mean() == pytest.approx(factor * d0.mean(), rel=1e-6)
        np.testing.assert_allclose(d1 - d1.mean(), d0 - d0.mean(), atol=1e-6)  # offsets kept
    np.testing.assert_allclose(np.abs(np.sum(_hand_world(rep, chain) * hand_world_before, axis=1)), 1, atol=1e-9)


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
    def result(order):
        rep, action = posed_humanoid(seed=7)
        edits = {"s": Succession(offset=0.1), "a": Amplitude(factor=1.4), "e": Extent(factor=0.7),
                 "t": Tension(value=0.2)}
        apply_edits(Script([action]), [(edits[k], Target()) for k in order])
        return state(action)

    first = result("saet")
    assert same(first, result("tesa")) and same(first, result("aste"))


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


@settings(max_examples=40, deadline=None)
@given(motion=motions, factor=st.floats(0.2, 2.5), which=st.sampled_from(["amplitude", "shoulder", "reach"]))
def test_shape_edits_keep_key_count_order_and_unit_quaternions(motion, factor, which):
    rep, action = make_motion(motion)
    counts = [t.times.copy() for t in action.tracks]
    edit = {"amplitude": Amplitude(factor=factor), "shoulder": Extent(factor=factor),
            "reach": Extent(method="REACH", factor=factor)}[which]
    run(action, edit)
    for t, times in zip(action.tracks, counts):
        np.testing.assert_array_equal(t.times, times)  # shape edits never move or add keys
        np.testing.assert_allclose(np.linalg.norm(t.values, axis=1), 1.0, atol=1e-9)
