"""Contacts in the engine (numpy only): leg chains by name on common rigs, detection's hysteresis and minimum
duration, the eases, and a Contacts property that changes nothing when nothing was edited."""

from __future__ import annotations

import numpy as np
import pytest

from aesthetic_edits import contacts as C
from aesthetic_edits.skeleton import Skeleton


def chain_skeleton(names_and_parents):
    names = [n for n, _ in names_and_parents]
    index = {n: i for i, n in enumerate(names)}
    parents = [index[p] if p else -1 for _, p in names_and_parents]
    rest = np.tile(np.eye(4), (len(names), 1, 1))
    for i in range(len(names)):
        rest[i, 2, 3] = -0.1 * i
    return Skeleton(names, parents, rest, np.full(len(names), 0.4))


def leg_rig(thigh, shin, foot, toe=None, hips="Hips", between=()):
    """A hips bone, and per side a thigh > shin > [helper bones] > foot > toe chain, names given for the left side
    with '{s}' where the side goes."""
    rows = [(hips, None)]
    for side in ("L", "R"):
        full = {"L": "Left", "R": "Right"}[side]

        def name(pattern):
            return pattern.format(s=side, side=full)

        parent = hips
        for pattern in (thigh, shin, *between, foot) + ((toe,) if toe else ()):
            rows.append((name(pattern), parent))
            parent = name(pattern)
    return chain_skeleton(rows)


@pytest.mark.parametrize("thigh,shin,foot,toe,between", [
    ("thigh.{s}", "shin.{s}", "foot.{s}", "toe.{s}", ()),  # metarig
    ("thigh_fk.{s}", "shin_fk.{s}", "foot_fk.{s}", "toe_fk.{s}", ("MCH-foot_fk.{s}",)),  # Rigify FK controls
    ("{side}UpLeg", "{side}Leg", "{side}Foot", "{side}ToeBase", ()),  # BVH/CMU
    ("{side}Hip", "{side}Knee", "{side}Ankle", None, ()),  # BVH
    ("mixamorig:{side}UpLeg", "mixamorig:{side}Leg", "mixamorig:{side}Foot", "mixamorig:{side}ToeBase", ()),
    ("UpperLeg_{s}", "LowerLeg_{s}", "Foot_{s}", "Toes_{s}", ()),  # Bandai-Namco
    ("Thigh_{s}", "Calf_{s}", "Foot_{s}", None, ()),  # generic
])
def test_leg_chains_are_found_on_common_rigs(thigh, shin, foot, toe, between):
    sk = leg_rig(thigh, shin, foot, toe, between=between)
    chains = C.find_leg_chains(sk)
    assert [c.side for c in chains] == ["L", "R"]
    for c in chains:
        full = {"L": "Left", "R": "Right"}[c.side]
        expected = tuple(p.format(s=c.side, side=full) if p else None for p in (thigh, shin, foot, toe))
        assert (c.upper, c.lower, c.end, c.toe) == expected


def test_cmu_hip_joint_is_not_taken_for_the_thigh():
    sk = chain_skeleton([("Hips", None), ("LHipJoint", "Hips"), ("LeftUpLeg", "LHipJoint"), ("LeftLeg", "LeftUpLeg"),
                         ("LeftFoot", "LeftLeg")])
    (chain,) = C.find_leg_chains(sk)
    assert (chain.upper, chain.lower, chain.end) == ("LeftUpLeg", "LeftLeg", "LeftFoot")


def test_rigify_ik_controls_are_found_only_when_animated():
    sk = chain_skeleton([("root", None), ("MCH-foot_ik.parent.L", "root"), ("foot_ik.L", "MCH-foot_ik.parent.L"),
                         ("foot_heel_ik.L", "foot_ik.L")])
    assert C.find_ik_controls(sk, set()) == []
    assert C.find_ik_controls(sk, {"foot_ik.L", "foot_heel_ik.L"}) == [C.IkControl("L", "foot_ik.L")]


def test_planted_needs_low_and_slow_with_hysteresis_and_a_minimum_length():
    n = 40
    height = np.zeros(n)
    speed = np.full(n, 0.01)
    speed[10:20] = 1.0  # a swing
    height[10:20] = 0.5
    speed[30] = 0.12  # a little faster than "slow", but within the hysteresis: stays planted
    speed[35] = 0.5  # a one-frame spike: bridged (shorter than the minimum gap)
    out = C.planted(height, speed, low=0.1, slow=0.1, min_frames=3)
    assert out[:10].all() and not out[10:20].any() and out[20:].all()
    speed2 = np.full(n, 1.0)
    speed2[5:7] = 0.0  # two slow frames: too short to be a contact
    assert not C.planted(np.zeros(n), speed2, 0.1, 0.1, 3).any()


def test_eases_are_smooth_and_stay_outside_the_contact():
    frames = np.arange(0.0, 30.0)
    w = C.weights(frames, [C.Contact("foot", 10, 15)], 4.0)
    assert (w[10:16] == 1).all() and (w[:6] == 0).all() and (w[20:] == 0).all()
    assert np.all(np.diff(w[6:11]) > 0) and np.all(np.diff(w[15:20]) < 0)
    w2 = C.weights(frames, [C.Contact("foot", 10, 15)], 0.0, [(2.0, 6.0)])
    assert (w2[:8] == 0).all() and w2[8] == 0 and w2[9] > 0 and w2[21] == 0 and w2[20] > 0


def test_user_contacts_are_checked():
    assert C.parse_user_contacts({"hand.L": [[10, 20]]}) == [C.Contact("hand.L", 10.0, 20.0, "set")]
    with pytest.raises(ValueError, match="bad frame range"):
        C.parse_user_contacts({"hand.L": [[20, 10]]})
    with pytest.raises(ValueError, match="bad frame range"):
        C.parse_user_contacts({"hand.L": [[float("nan"), 10]]})


def test_contacts_change_nothing_when_nothing_was_edited():
    from aesthetic_edits.edits import Contacts
    from aesthetic_edits.hierarchy import Target
    from aesthetic_edits.representation import Script
    from engine_fixtures import posed_humanoid

    _, action = posed_humanoid(bones=["hips", "spine", "thigh.L", "shin.L", "thigh.R", "shin.R"])
    before = [(t.values.copy(), t.times.copy()) for t in action.tracks]
    report = Contacts().apply(Script([action]), Target())
    assert report.tracks_changed == 0
    for t, (v, tm) in zip(action.tracks, before):
        assert t.values.tobytes() == v.tobytes() and t.times.tobytes() == tm.tobytes()


def test_filling_keys_past_a_tracks_last_key_keeps_it_ending_on_a_pose_key():
    """Found merging: a contact running past a foot's last key (another joint's succession made the action longer)
    added keys after the last pose key, and the next one crashed in `insert_keys` (IndexError in the operator)."""
    from aesthetic_edits.edits.contacts import _fill_gaps
    from aesthetic_edits.representation import UnderlyingRepresentation, build_action
    from engine_fixtures import humanoid, make_track, quat_keys

    track = make_track(0, "shin.L", "rotation_quaternion", [1.0, 9.0, 17.0], quat_keys([0, 20, 10]))
    build_action("Act", UnderlyingRepresentation(humanoid(), [track], 24.0), loop="OFF")
    _fill_gaps(track, np.arange(10.0, 26.0), 1e-3)
    assert track.times[-1] == 25.0 and track.pose_keys[-1] == len(track.times) - 1
    assert len(track.segment_pose) == len(track.pose_keys) - 1
    last = int(np.flatnonzero(track.times == 17.0)[0])
    np.testing.assert_array_equal(track.values[-1], track.values[last])  # held, as extrapolation held it


@pytest.mark.parametrize("user", ["x", {"Hand_L": "12"}, {"Hand_L": [[1, 2, 3]]}])
def test_malformed_user_contacts_are_refused_in_words(user):
    """Found by a fresh user: Contacts(user='x') raised a raw AttributeError."""
    with pytest.raises(ValueError, match="contact"):
        C.parse_user_contacts(user)



def test_an_edit_of_the_arms_only_skips_finding_contacts_and_leaves_the_legs_alone(monkeypatch):
    """When both legs are found and no bone at or above the feet changed, the contacts pass ends before finding any
    contact (what it would find disturbed is nothing); an edit of the hips, which carry the legs, still runs it."""
    from aesthetic_edits import rotations as rot
    from aesthetic_edits.edits import Contacts
    from aesthetic_edits.edits import contacts as edit_contacts
    from aesthetic_edits.hierarchy import Target
    from aesthetic_edits.representation import Script, UnderlyingRepresentation, build_action
    from engine_fixtures import make_track

    found = []
    real = edit_contacts._found
    monkeypatch.setattr(edit_contacts, "_found", lambda *a: found.append(1) or real(*a))
    rows = [("Hips", None), ("Spine", "Hips"), ("Arm.L", "Spine"), ("Forearm.L", "Arm.L")]
    for side in ("L", "R"):
        rows += [(f"thigh.{side}", "Hips"), (f"shin.{side}", f"thigh.{side}"), (f"foot.{side}", f"shin.{side}")]
    sk = chain_skeleton(rows)
    frames = np.arange(1.0, 41.0)
    tracks = []
    for k, (bone, _) in enumerate(rows):
        angle = 0.3 * np.sin(2 * np.pi * frames / 20.0 + k)[:, None] * np.array([1.0, 0.0, 0.0])
        tracks.append(make_track(k, bone, "rotation_quaternion", frames, rot.quat_exp(angle)))
    action = build_action("Walk", UnderlyingRepresentation(sk, tracks, 24.0))
    assert {c.side for c in C.find_leg_chains(sk)} == {"L", "R"}
    arm = next(t for t in action.tracks if t.dof.bone == "Forearm.L")
    arm.values = arm.values[:, [0, 2, 1, 3]].copy()  # an edit of the arm
    legs = {t.dof.bone: t.values.copy() for t in action.tracks if t.dof.bone[:4] in ("thig", "shin", "foot")}
    report = Contacts().apply(Script([action]), Target())
    assert found == [] and report.tracks_changed == 0
    for t in action.tracks:
        if t.dof.bone in legs:
            assert t.values.tobytes() == legs[t.dof.bone].tobytes()
    hips = next(t for t in action.tracks if t.dof.bone == "Hips")
    hips.values = hips.values[:, [0, 2, 1, 3]].copy()  # the hips carry the legs
    Contacts().apply(Script([action]), Target())
    assert found == [1]
