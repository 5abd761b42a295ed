# SPDX-License-Identifier: GPL-3.0-or-later
"""Loops stay closed, a pose target edits only its own pose, poses found within a window, succession depth and
negative offsets (issue 6, items 3, 7, 8, 9 and 11), on the engine alone."""

from __future__ import annotations

import numpy as np
import pytest

from aesthetic_edits import Ramp, Script, Target, build_action
from aesthetic_edits import rotations as rot
from aesthetic_edits.edits import Amplitude, Extent, Succession
from aesthetic_edits.representation import UnderlyingRepresentation, recorded_structure
from engine_fixtures import humanoid, make_track, posed_humanoid, quat_keys

WALK = [("hips", (0, 0, 1), [0, 6, 0, -6, 0]), ("thigh.L", (1, 0, 0), [25, 0, -25, 0, 25]),
        ("shin.L", (1, 0, 0), [5, 40, 10, 20, 5]), ("thigh.R", (1, 0, 0), [-25, 0, 25, 0, -25]),
        ("shin.R", (1, 0, 0), [10, 20, 5, 40, 10])]


def walk(loop="AUTO", euler=False, **build):
    """A keyed walk-like loop: frames 1, 7, 13, 19, 25, the last pose equal to the first."""
    frames = [1, 7, 13, 19, 25]
    tracks = []
    for bone, axis, angles in WALK:
        q = quat_keys(angles, axis)
        if euler:
            tracks.append(make_track(len(tracks), bone, "rotation_euler", frames, rot.euler_from_quat(q, "XYZ")))
        else:
            tracks.append(make_track(len(tracks), bone, "rotation_quaternion", frames, q))
    rep = UnderlyingRepresentation(humanoid(), tracks, 24.0)
    return rep, build_action("Walk", rep, loop=loop, **build)


def seam_degrees(track) -> float:
    q = rot.quat_from_rotation_mode(track.values[[0, -1]], track.dof.rotation_mode)
    return float(np.degrees(np.linalg.norm(rot.quat_log(rot.quat_mul(rot.quat_inverse(q[:1]), q[1:])))))


def swing(track) -> np.ndarray:
    """The angle between consecutive keys (degrees)."""
    q = rot.quat_from_rotation_mode(track.values, track.dof.rotation_mode)
    return np.degrees(np.linalg.norm(rot.quat_log(rot.quat_mul(rot.quat_inverse(q[:-1]), q[1:])), axis=1))


# -- item 3: loops ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("factor", [0.5, 1.5])
@pytest.mark.parametrize("euler", [False, True])
def test_amplitude_keeps_a_looping_cycle_closed(factor, euler):
    rep, action = walk(euler=euler)
    assert action.loop is not None and all(t.seam for t in action.tracks)
    before = [swing(t) for t in action.tracks]
    Amplitude(factor=factor).apply(Script([action]), Target())
    for track, b in zip(action.tracks, before):
        assert seam_degrees(track) < 1e-9, f"{track.dof.bone}: the loop was torn open"
        np.testing.assert_array_equal(track.values[0], track.values[-1])
        assert not np.allclose(swing(track), b), "and the motion was scaled"
    # The seam pose got the wrap-around average: on a symmetric swing (25, 0, -25, 0, 25) the seam pose scales
    # exactly like the pose opposite it.
    thigh = rot.quat_from_rotation_mode(action.tracks[1].values, action.tracks[1].dof.rotation_mode)
    angle = np.degrees(2 * np.arctan2(np.linalg.norm(thigh[:, 1:], axis=1), thigh[:, 0]) * np.sign(thigh[:, 1]))
    assert angle[0] == pytest.approx(-angle[2], abs=1e-9)


def test_loop_setting_off_and_detection():
    _, action = walk(loop="OFF")
    assert action.loop is None and not any(t.seam for t in action.tracks)
    rep, action = posed_humanoid()  # first and last poses differ: no loop
    assert action.loop is None
    _, action = walk(loop="ON", loop_range=(1.0, 25.0), loop_reason="a Cycles modifier")
    assert action.loop is not None and action.loop.reason == "a Cycles modifier" and action.loop.length == 24.0
    with pytest.raises(ValueError, match="loop"):
        walk(loop="SOMETIMES")


def test_a_loop_that_is_off_tears_and_auto_does_not():
    """The seam the issue measured: with Loop Off the averages do not wrap and the seam opens."""
    _, action = walk(loop="OFF")
    Amplitude(factor=1.5).apply(Script([action]), Target())
    assert max(seam_degrees(t) for t in action.tracks) > 5.0


def test_shoulder_extent_keeps_a_loop_closed():
    frames = [1, 9, 17, 25]
    tracks = []
    for bone, angles in (("upper_arm.L", [30, 70, 10, 30]), ("forearm.L", [10, 50, 20, 10]),
                         ("upper_arm.R", [-20, 40, 60, -20])):
        tracks.append(make_track(len(tracks), bone, "rotation_quaternion", frames, quat_keys(angles, (0, 1, 1))))
    rep = UnderlyingRepresentation(humanoid(), tracks, 24.0)
    action = build_action("Idle", rep)
    assert action.loop is not None
    for factor in (0.5, 1.6, Ramp(0.5, 1.5, "pose")):  # a ramp gives the loop's two ends different factors
        Extent(factor=factor).apply(Script([action]), Target())
        for t in tracks:
            np.testing.assert_array_equal(t.values[0], t.values[-1])


# -- item 7: a pose target edits only that pose -----------------------------------------------------------------
@pytest.mark.parametrize("edit", [Amplitude(factor=1.8), Amplitude(factor=0.4, reference="REST"),
                                  Extent(factor=0.5), Extent(factor=1.5), Extent(method="REACH", factor=0.8),
                                  Extent(method="REACH", factor=1.1)],
                         ids=["avg", "rest", "near", "far", "reach-near", "reach-far"])
def test_a_pose_target_leaves_the_poses_around_it_alone(edit):
    rep, action = posed_humanoid(frames=(1, 25, 37, 61, 80, 95), seed=5, loop="OFF")
    pose1 = action.poses[1].time
    before = {i: t.values.copy() for i, t in enumerate(action.tracks)}
    edit.apply(Script([action]), Target.parse("Act_0_1", ["Act"]))
    changed = 0
    for i, t in enumerate(action.tracks):
        at = {float(x): k for k, x in enumerate(t.times)}
        for k, frame in enumerate(t.times):
            if frame != pose1:
                np.testing.assert_array_equal(t.values[k], before[i][k], err_msg=f"{t.dof.bone} key {frame}")
        changed += not np.array_equal(t.values[at[pose1]], before[i][at[pose1]])
    assert changed, "pose 1 itself was edited"


def test_a_repetition_target_leaves_the_repetition_before_it_alone():
    frames = np.arange(0, 13) * 8 + 1.0  # 6 repetitions of two poses
    angles = np.array([0] + [20, -20] * 6) / 2
    track = make_track(0, "hips", "rotation_quaternion", frames, quat_keys(angles))
    markers = {float(f): "cycle" for f in frames[::2][:-1]}
    action = build_action("twist", UnderlyingRepresentation(humanoid(), [track], 24.0), markers, loop="OFF")
    before = track.values.copy()
    Amplitude(factor=Ramp(0.5, 1.5)).apply(Script([action]), Target.parse("twist_0_*_*_2", ["twist"]))
    changed = np.flatnonzero(np.any(track.values != before, axis=1))
    assert list(frames[changed]) == [41.0, 49.0], "only the keys of repetition 2's poses"


def test_a_whole_action_target_still_scales_the_first_key():
    """The action's first key (no pose ends there) moves with a whole-action amplitude, as the paper's averages
    do; it stays put for a pose target."""
    v = np.zeros((4, 3))
    v[:, 0] = [0, 10, 0, 20]
    for target, first in ((Target(), -5.0), (Target(pose=0), 0.0)):
        track = make_track(0, "spine", "rotation_euler", [1, 11, 21, 31], v)
        action = build_action("x", UnderlyingRepresentation(humanoid(), [track], 24.0))
        Amplitude(factor=2.0).apply(Script([action]), target)
        assert track.values[0, 0] == pytest.approx(first)


# -- item 8 and 11: succession depth, negative offsets, loops keep their length ---------------------------------
def test_negative_offsets_let_the_deepest_joints_lead_and_move_no_key_earlier():
    rep, action = posed_humanoid(loop="OFF")
    old = [t.times.copy() for t in action.tracks]
    end = max(t.times[-1] for t in action.tracks)
    report = Succession(offset=-0.1).apply(Script([action]), Target())
    onset = {}
    for t, o in zip(action.tracks, old):
        assert np.all(t.times >= o[t.source] - 1e-9), f"{t.dof.bone}: a key moved earlier than it was"
        first = action.elements(action.tracks.index(t))[0]
        onset[t.dof.bone] = t.times[first.start_key] - o[t.source[first.start_key]]
    steps = Succession(offset=0.1).joint_steps(rep.skeleton, rep.animated_bones())
    deepest = max(steps.values())
    for bone, s in steps.items():
        assert onset[bone] == pytest.approx((deepest - s) * 0.1 * rep.fps), bone
    assert onset["hand.L"] == 0.0 and onset["hips"] == pytest.approx(deepest * 2.4)
    moved = max(t.times[-1] for t in action.tracks) - end
    assert moved > 0 and any(f"end moved {moved:.1f} frame(s)" in n for n in report.notes), report.notes


@pytest.mark.parametrize("offset", [0.1, -0.1, 0.3])
def test_succession_on_a_loop_keeps_its_length_and_wraps_the_delay(offset):
    rep, action = walk(loop="ON")
    original = [t.original() for t in action.tracks]
    report = Succession(offset=offset).apply(Script([action]), Target())
    assert report.tracks_changed > 0
    steps = Succession(offset=abs(offset)).joint_steps(rep.skeleton, rep.animated_bones())
    deepest = max(steps.values())
    frames = np.linspace(1, 25, 97)
    for t, o in zip(action.tracks, original):
        assert t.times[0] == 1.0 and t.times[-1] == 25.0, f"{t.dof.bone}: the loop changed length"
        np.testing.assert_array_equal(t.values[-1], t.values[0])
        depth = steps[t.dof.bone] if offset > 0 else deepest - steps[t.dof.bone]
        d = depth * abs(offset) * rep.fps
        # Every pose moves every joint here, so each joint's whole curve is its old one, d frames later, round the
        # loop: what runs past frame 25 comes back at frame 1.
        np.testing.assert_allclose(t.value_at(frames), o.value_at((frames - d - 1) % 24 + 1), atol=2e-5)
    assert any("wrap round" in n for n in report.notes) and not any("end moved" in n for n in report.notes)


def test_equal_first_and_last_poses_alone_do_not_wrap_a_succession():
    """Under Auto, poses alike at both ends keep averages closed, but timing wraps round only for a declared loop
    (Loop On, a Cycles modifier, Cyclic Animation): a one-off gesture back to its rest pose has equal ends too, and
    wrapping its settle into its first frames would surprise. The action grows instead, and the note says how to
    make it a loop."""
    rep, action = walk()
    assert action.loop is not None and not action.loop.declared
    report = Succession(offset=0.1).apply(Script([action]), Target())
    assert max(t.times[-1] for t in action.tracks) > 25.0
    assert min(t.times[0] for t in action.tracks) == 1.0
    assert any("end moved" in n for n in report.notes) and any("set Loop to On" in n for n in report.notes)
    assert not any("wrap round" in n for n in report.notes)


# -- item 9: poses within a window ----------------------------------------------------------------------------
def overlapping_bow(**build):
    """The bow keyed with an animator's overlap: each joint a frame after its parent."""
    sk = humanoid()
    q = quat_keys([0, 40, -20])
    tracks = [make_track(i, b, "rotation_quaternion", [1, 25 + i, 49 + i], q)
              for i, b in enumerate(["hips", "spine", "chest"])]
    return tracks, build_action("bow", UnderlyingRepresentation(sk, tracks, fps=24.0), loop="OFF", **build)


def test_key_columns_within_the_pose_window_are_one_pose():
    _, apart = overlapping_bow(pose_window=0.0)
    assert len(apart.poses) == 6
    tracks, action = overlapping_bow()
    assert len(action.poses) == 2 and [p.start for p in action.poses] == [25.0, 49.0]
    assert [p.time for p in action.poses] == [27.0, 51.0]
    assert all([e.pose.number for e in action.elements(i)] == [0, 1] for i in range(3))
    # The bow's per-pose offsets land on its two poses: the chest (depth 2) 0.2 s late, then 0.3 s.
    Succession(offset={0: 0.2, 1: 0.3}).apply(Script([action]), Target())
    np.testing.assert_allclose(tracks[2].times, [1 + 9.6, 27 + 9.6, 27 + 14.4, 51 + 14.4])


def test_recorded_structure_keeps_its_pose_window():
    tracks, action = overlapping_bow()
    Succession(offset=0.1).apply(Script([action]), Target())
    recorded = recorded_structure(action, "AUTO", np.radians(4.0), 2.0)
    assert recorded["pose_window"] == 2.0
    rep = action.representation
    again = build_action("bow", rep, structure=recorded, tolerance=np.radians(4.0), loop="OFF")
    assert again.structure() == action.structure()  # restored: the same poses, though the columns moved
    other = build_action("bow", rep, structure=recorded, tolerance=np.radians(4.0), pose_window=0.0, loop="OFF")
    assert len(other.poses) != 2  # found with another window: built afresh


def test_a_loop_that_cannot_be_closed_again_limits_the_delay_and_says_so():
    """Easing interpolations (here Sine) cannot be cut on the curve: the delays are cut short instead, so no key
    passes the loop's end, and a note says so."""
    rep, action = walk(loop="ON")
    for t in action.tracks:
        t.writable().interpolation[:] = 12  # SINE
    old = [t.times.copy() for t in action.tracks]
    report = Succession(offset=0.1).apply(Script([action]), Target())
    for t, o in zip(action.tracks, old):
        assert t.times[0] == 1.0 and t.times[-1] == 25.0 and np.all(t.times >= o[t.source] - 1e-9)
    assert any("delayed less than asked" in n for n in report.notes), report.notes
