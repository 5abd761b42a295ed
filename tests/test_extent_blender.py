# SPDX-License-Identifier: GPL-3.0-or-later
"""Extent in Blender on IK arms (a real Rigify rig keyed on `hand_ik`, a classic-BVH-named rig with an IK
constraint and a pole), on classic BVH names, and after a succession, measured from the pose Blender evaluates."""

from __future__ import annotations

import numpy as np
import pytest

from test_edits_blender import (RIGIFY_FRAMES, RIGIFY_POSES, call, head_distance, key_controls,  # noqa: F401
                                rigify, rigify_file)


def arm_keys(rig, bones):
    """Every key frame of the bones' channels."""
    import blendutil as bu

    frames = set()
    for fc in bu.channelbag(rig).fcurves:
        if any(f'"{b}"' in fc.data_path for b in bones):
            buf = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
            fc.keyframe_points.foreach_get("co", buf)
            frames |= set(buf[::2].tolist())
    return np.array(sorted(frames))


def curve_keys(rig, bone):
    import blendutil as bu

    out = {}
    for fc in bu.channelbag(rig).fcurves:
        if f'"{bone}"' in fc.data_path:
            buf = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
            fc.keyframe_points.foreach_get("co", buf)
            out[(fc.data_path, fc.array_index)] = buf.reshape(-1, 2)
    return out


# -- reach after a succession (two operator calls) -------------------------------------------------------------
def test_reach_after_a_succession_edits_every_key_of_the_arm(ext, rigify, blender):
    import blendutil as bu

    bu.new_action(rigify, "Gesture")
    key_controls(bu, rigify, RIGIFY_POSES, RIGIFY_FRAMES)
    call(blender, "succession", rigify, offset=0.15)
    arm = [f"{b}_fk.{s}" for s in "LR" for b in ("upper_arm", "forearm", "hand")]
    staggered = {b: curve_keys(rigify, b) for b in arm}
    frames = arm_keys(rigify, arm)
    names = [pb.name for pb in rigify.pose.bones]
    i = {n: k for k, n in enumerate(names)}
    before = bu.evaluated_matrices(rigify, frames, names)
    call(blender, "extent", rigify, method="REACH", factor=0.8)
    after = bu.evaluated_matrices(rigify, frames, names)
    for side in "LR":
        d0 = head_distance(before, i[f"upper_arm_fk.{side}"], i[f"hand_fk.{side}"])
        d1 = head_distance(after, i[f"upper_arm_fk.{side}"], i[f"hand_fk.{side}"])
        # Over every key of the staggered arm (not only the upper arm's), the average comes in by the factor.
        assert d1.mean() == pytest.approx(0.8 * d0.mean(), rel=0.03), side
        assert np.all(d1 < d0 - 0.05 * d0.mean()), f"{side}: every key of the arm comes nearer"
    for bone in (f"{b}_fk.{s}" for s in "LR" for b in ("upper_arm", "forearm")):
        for key, old in staggered[bone].items():
            new = curve_keys(rigify, bone)[key]
            np.testing.assert_array_equal(new[:, 0], old[:, 0])  # reach leaves the timing alone
            # Every key of the upper arm and forearm is edited, the last (delayed) ones included; a channel whose
            # value stays put at every key (a zero component) is the only exception.
            changed = new[:, 1] != old[:, 1]
            assert changed[-1] or np.ptp(old[:, 1]) == 0, (bone, key)


# -- Rigify IK arms --------------------------------------------------------------------------------------------
IK_OFFSETS = {  # hand_ik location (armature axes on Rigify) at frames 1, 20, 32, 52, 64: wrists drawn in, forward
    "L": [[-0.12, -0.10, 0.08], [-0.18, -0.15, 0.15], [-0.18, -0.15, 0.15], [-0.05, -0.20, 0.30], [-0.05, -0.20, 0.30]],
}
IK_OFFSETS["R"] = [[-x, y, z] for x, y, z in IK_OFFSETS["L"]]


def key_ik_arms(bu, rig):
    """Key the torso (as the FK tests) and each hand_ik control's location and rotation; the FK arm is unkeyed."""
    torso = {k: v for k, v in RIGIFY_POSES.items() if "_fk" not in k}
    key_controls(bu, rig, torso, RIGIFY_FRAMES)
    from aesthetic_edits import rotations as rot

    for side in "LR":
        frames = np.asarray(RIGIFY_FRAMES, float)
        bu.key_bone(rig, f"hand_ik.{side}", frames, np.asarray(IK_OFFSETS[side], float), channel="location")
        q = rot.quat_exp(np.radians([[0, 0, 0], [20, 0, 10], [20, 0, 10], [-10, 10, 0], [-10, 10, 0]]))
        bu.key_bone(rig, f"hand_ik.{side}", frames, q)


def evaluated_arm(bu, rig, frames):
    names = [pb.name for pb in rig.pose.bones]
    return names, bu.evaluated_matrices(rig, frames, names)


def ik_arms_edited(blender, rigify, method: str, factor: float):
    """The Rigify rig's arms keyed on their IK controls, edited by extent: (bone index by name, evaluated matrices
    before, after) at RIGIFY_FRAMES."""
    import blendutil as bu

    bu.new_action(rigify, "IK")
    key_ik_arms(bu, rigify)
    names, before = evaluated_arm(bu, rigify, RIGIFY_FRAMES)
    call(blender, "extent", rigify, method=method, factor=factor)
    _, after = evaluated_arm(bu, rigify, RIGIFY_FRAMES)
    return {n: k for k, n in enumerate(names)}, before, after


@pytest.mark.parametrize("factor", [0.8, 1.15])
def test_reach_on_a_rigify_ik_arm_moves_the_target_so_the_evaluated_arm_reaches(ext, rigify, blender, factor):
    i, before, after = ik_arms_edited(blender, rigify, "REACH", factor)
    for side in "LR":  # the deforming arm (ORG bones follow the IK chain with the IK/FK switch on IK)
        s, h = i[f"ORG-upper_arm.{side}"], i[f"ORG-hand.{side}"]
        d0, d1 = head_distance(before, s, h), head_distance(after, s, h)
        assert d1.mean() == pytest.approx(factor * d0.mean(), rel=0.01), side
        np.testing.assert_allclose(d1 - d1.mean(), d0 - d0.mean(), atol=0.01 * d0.mean())
        # The shoulder-to-wrist direction and the hand's orientation stay.
        u0 = before[:, h, :3, 3] - before[:, s, :3, 3]
        u1 = after[:, h, :3, 3] - after[:, s, :3, 3]
        cos = np.einsum("ij,ij->i", u0, u1) / np.linalg.norm(u0, axis=1) / np.linalg.norm(u1, axis=1)
        assert np.all(cos > np.cos(np.radians(0.5))), side
        r0, r1 = before[:, h, :3, :3], after[:, h, :3, :3]
        np.testing.assert_allclose(r1 / np.linalg.norm(r1, axis=1, keepdims=True),
                                   r0 / np.linalg.norm(r0, axis=1, keepdims=True), atol=2e-3)
    torso = [i[n] for n in ("torso", "chest", "neck", "head", "ORG-spine.003")]
    np.testing.assert_allclose(after[:, torso], before[:, torso], atol=1e-6)


def away_from_torso(m, i, upper, chest):
    """Angle between the evaluated upper arm and the torso's downward axis (the chest's -Y)."""
    arm = m[:, i[upper], :3, 1]
    down = -m[:, i[chest], :3, 1]
    cos = np.einsum("ij,ij->i", arm, down) / np.linalg.norm(arm, axis=1) / np.linalg.norm(down, axis=1)
    return np.arccos(np.clip(cos, -1, 1))


@pytest.mark.parametrize("factor", [0.5, 1.4])
def test_shoulder_extent_on_a_rigify_ik_arm_swings_the_evaluated_arm(ext, rigify, blender, factor):
    i, before, after = ik_arms_edited(blender, rigify, "SHOULDER", factor)
    for side in "LR":
        a0 = away_from_torso(before, i, f"ORG-upper_arm.{side}", "ORG-spine.003")
        a1 = away_from_torso(after, i, f"ORG-upper_arm.{side}", "ORG-spine.003")
        if factor < 1:
            assert np.all(a1 < a0 - np.radians(5)), (side, np.degrees(a0), np.degrees(a1))
        else:
            assert np.all(a1 > a0 + np.radians(5)), (side, np.degrees(a0), np.degrees(a1))
        # The arm swings rigidly: the elbow's bend stays.
        s, e, h = (i[f"ORG-{b}.{side}"] for b in ("upper_arm", "forearm", "hand"))
        np.testing.assert_allclose(head_distance(after, s, h), head_distance(before, s, h), atol=5e-3)


def test_extent_on_unkeyed_arms_cancels_and_says_why(ext, rigify, blender):
    import blendutil as bu

    bu.new_action(rigify, "Torso")
    key_controls(bu, rigify, {k: v for k, v in RIGIFY_POSES.items() if "_fk" not in k}, RIGIFY_FRAMES)
    before = bu.snapshot(rigify.animation_data.action)
    blender.context.view_layer.objects.active = rigify
    with blender.context.temp_override(object=rigify, active_object=rigify,
                                       selected_pose_bones=list(rigify.pose.bones)):
        with pytest.raises(RuntimeError, match="upper arm 'upper_arm_fk.L' has no rotation keys.*IK target"):
            blender.ops.aesthetic.extent(only_selected=False, method="SHOULDER", factor=0.5)
    assert not bu.differences(before, bu.snapshot(rigify.animation_data.action))


# -- a rig with classic BVH names: FK on the left arm, IK with a pole on the right -----------------------------
CLASSIC_RIG = [  # name, parent, head, tail, rotation mode
    ("Hips", None, (0, 0, 1.0), (0, 0, 1.1), "QUATERNION"),
    ("Chest", "Hips", (0, 0, 1.1), (0, 0, 1.45), "QUATERNION"),
    ("Neck", "Chest", (0, 0, 1.5), (0, 0, 1.6), "QUATERNION"),
]
for _side, _sign in (("Left", 1), ("Right", -1)):
    CLASSIC_RIG += [
        (f"{_side}Collar", "Chest", (0.05 * _sign, 0, 1.45), (0.18 * _sign, 0, 1.45), "QUATERNION"),
        # The elbow sits a little back, so the IK solver knows which way the arm bends.
        (f"{_side}Shoulder", f"{_side}Collar", (0.18 * _sign, 0, 1.45), (0.46 * _sign, 0.03, 1.45), "QUATERNION"),
        (f"{_side}Elbow", f"{_side}Shoulder", (0.46 * _sign, 0.03, 1.45), (0.72 * _sign, 0, 1.45), "QUATERNION"),
        (f"{_side}Wrist", f"{_side}Elbow", (0.72 * _sign, 0, 1.45), (0.8 * _sign, 0, 1.45), "QUATERNION"),
    ]
CLASSIC_RIG += [("RightHandIK", None, (-0.72, 0, 1.45), (-0.8, 0, 1.45), "QUATERNION"),
                ("RightElbowPole", None, (-0.46, 0.4, 1.45), (-0.46, 0.5, 1.45), "QUATERNION")]
FRAMES = [1, 20, 32, 52, 64]


@pytest.fixture
def classic(scene):
    """The rig, keyed: the chest turns, the left arm by FK rotations, the right arm by its IK target and pole."""
    import blendutil as bu
    from aesthetic_edits import rotations as rot

    rig = bu.make_rig("Classic", CLASSIC_RIG)
    ik = rig.pose.bones["RightElbow"].constraints.new('IK')
    ik.target, ik.subtarget, ik.chain_count = rig, "RightHandIK", 2
    ik.pole_target, ik.pole_subtarget, ik.pole_angle = rig, "RightElbowPole", 0.0
    bu.new_action(rig, "Wave")
    frames = np.asarray(FRAMES, float)

    def key(bone, rotvecs_deg):
        bu.key_bone(rig, bone, frames, rot.quat_exp(np.radians(np.asarray(rotvecs_deg, float))))

    key("Chest", [[0, 0, 0], [10, 0, 5], [10, 0, 5], [-5, 0, -5], [-5, 0, -5]])
    key("LeftShoulder", [[0, 0, 20], [30, 0, 40], [30, 0, 40], [-20, 0, -10], [-20, 0, -10]])
    key("LeftElbow", [[0, 0, 70], [0, 0, 100], [0, 0, 100], [20, 0, 60], [20, 0, 60]])
    key("LeftWrist", [[0, 0, 0], [10, 0, 10], [10, 0, 10], [0, 10, 0], [0, 10, 0]])
    # The IK target's own axes: +Y runs out along the right arm, so -Y draws the wrist in.
    bu.key_bone(rig, "RightHandIK", frames, [[0, -0.10, 0.05], [0.10, -0.15, 0.10], [0.10, -0.15, 0.10],
                                             [-0.05, -0.20, 0.15], [-0.05, -0.20, 0.15]], channel="location")
    bu.key_bone(rig, "RightHandIK", frames, rot.quat_exp(np.radians([[0, 0, 0], [20, 0, 0], [20, 0, 0],
                                                                       [0, 20, 0], [0, 20, 0]])))
    bu.key_bone(rig, "RightElbowPole", frames, [[0, 0, 0], [0, 0, 0.05], [0, 0, 0.05], [0.05, 0, 0], [0.05, 0, 0]],
                channel="location")
    return rig


def test_classic_bvh_arms_fk_and_ik_with_a_pole_reach(ext, classic, blender):
    import blendutil as bu

    names = [pb.name for pb in classic.pose.bones]
    i = {n: k for k, n in enumerate(names)}
    before = bu.evaluated_matrices(classic, FRAMES, names)
    call(blender, "extent", classic, method="REACH", factor=0.8)
    after = bu.evaluated_matrices(classic, FRAMES, names)
    for side in ("Left", "Right"):  # RightShoulder is the upper arm here, under RightCollar
        s, h = i[f"{side}Shoulder"], i[f"{side}Wrist"]
        d0, d1 = head_distance(before, s, h), head_distance(after, s, h)
        assert d1.mean() == pytest.approx(0.8 * d0.mean(), rel=0.01), side
        np.testing.assert_allclose(d1 - d1.mean(), d0 - d0.mean(), atol=0.01 * d0.mean())
    still = [i[n] for n in ("Hips", "Chest", "Neck", "LeftCollar", "RightCollar", "RightElbowPole")]
    np.testing.assert_allclose(after[:, still], before[:, still], atol=1e-6)


@pytest.mark.parametrize("factor", [0.5, 1.3])
def test_classic_bvh_arms_fk_and_ik_with_a_pole_shoulder_extent(ext, classic, blender, factor):
    import blendutil as bu

    names = [pb.name for pb in classic.pose.bones]
    i = {n: k for k, n in enumerate(names)}
    before = bu.evaluated_matrices(classic, FRAMES, names)
    call(blender, "extent", classic, method="SHOULDER", factor=factor)
    after = bu.evaluated_matrices(classic, FRAMES, names)
    for side in ("Left", "Right"):
        a0 = away_from_torso(before, i, f"{side}Shoulder", "Chest")
        a1 = away_from_torso(after, i, f"{side}Shoulder", "Chest")
        if factor < 1:
            assert np.all(a1 < a0 - np.radians(5)), (side, np.degrees(a0), np.degrees(a1))
        else:
            assert np.all(a1 > a0 + np.radians(5)), (side, np.degrees(a0), np.degrees(a1))
        s, e, h = (i[f"{side}{b}"] for b in ("Shoulder", "Elbow", "Wrist"))
        # A rigid swing about the shoulder: the elbow's bend (shoulder-wrist distance) stays.
        np.testing.assert_allclose(head_distance(after, s, h), head_distance(before, s, h), atol=2e-3)


@pytest.mark.parametrize("chains,message", [
    ("RightWrist, RightElbow, RightShoulder", "does not run from parent to child: 'RightWrist' is not above"),
    ("RightShoulder, RightShoulder, RightWrist", "names RightShoulder more than once"),
    ("LeftShoulder, RightElbow", "'LeftShoulder' is not above 'RightElbow'"),
    ("RightShoulder, RightElbo", "no bone.* named RightElbo"),
])
def test_arm_chains_property_is_checked_against_the_hierarchy(ext, classic, blender, chains, message):
    import blendutil as bu

    before = bu.snapshot(classic.animation_data.action)
    blender.context.view_layer.objects.active = classic
    with blender.context.temp_override(object=classic, active_object=classic,
                                       selected_pose_bones=list(classic.pose.bones)):
        with pytest.raises(RuntimeError, match=message):
            blender.ops.aesthetic.extent(only_selected=False, method="REACH", factor=0.8, arm_chains=chains)
        assert not bu.differences(before, bu.snapshot(classic.animation_data.action)), "nothing changed"
        # A chain in order is accepted.
        assert blender.ops.aesthetic.extent(only_selected=False, method="REACH", factor=0.8,
                                            arm_chains="LeftShoulder, LeftElbow, LeftWrist") == {"FINISHED"}


def test_far_shoulder_extent_on_mocap_stays_on_each_arms_side_within_the_bound(ext, scene, blender):
    import blendutil as bu
    from test_edits_blender import take_setup

    from aesthetic_edits.edits.extent import FAR_MAX_RAISE

    obj, bones, frames = take_setup(scene, "bandai_respond_normal_001.bvh")  # raises an arm to 141 degrees
    i = {n: k for k, n in enumerate(bones)}
    before = bu.evaluated_matrices(obj, frames, bones)
    call(blender, "extent", obj, method="SHOULDER", factor=1.5)
    after = bu.evaluated_matrices(obj, frames, bones)

    def measure(m, side):
        """Angle from the torso's down axis, sideways component, and per-frame turn of the upper arm."""
        arm = m[:, i[f"UpperArm_{side}"], :3, 1]
        arm = arm / np.linalg.norm(arm, axis=1, keepdims=True)
        up = m[:, i["Chest"], :3, 3] - m[:, i["Hips"], :3, 3]
        up /= np.linalg.norm(up, axis=1, keepdims=True)
        out = m[:, i[f"UpperArm_{side}"], :3, 3] - m[:, i["Chest"], :3, 3]
        out -= up * np.einsum("ij,ij->i", out, up)[:, None]
        out /= np.linalg.norm(out, axis=1, keepdims=True)
        turn = np.arccos(np.clip(np.einsum("ij,ij->i", arm[1:], arm[:-1]), -1, 1))
        return np.arccos(np.clip(-np.einsum("ij,ij->i", arm, up), -1, 1)), np.einsum("ij,ij->i", arm, out), turn

    for side in "LR":
        e0, s0, t0 = measure(before, side)
        e1, s1, t1 = measure(after, side)
        assert np.all(e1 >= e0 - np.radians(1)), f"{side}: far extent never brings an arm in"
        assert e1.max() <= FAR_MAX_RAISE + np.radians(1), side
        outside = s0 > 0.2
        assert np.all(s1[outside] > 0), f"{side}: an arm out on its side stays on that side"
        assert t1.max() < 2.5 * t0.max() + np.radians(0.5), f"{side}: no jumps"


def test_extent_on_a_selected_ik_control_edits_that_arm_only(ext, rigify, blender):
    import blendutil as bu

    bu.new_action(rigify, "IK")
    key_ik_arms(bu, rigify)
    before = {s: curve_keys(rigify, f"hand_ik.{s}") for s in "LR"}
    blender.context.view_layer.objects.active = rigify
    with blender.context.temp_override(object=rigify, active_object=rigify,
                                       selected_pose_bones=[rigify.pose.bones["hand_ik.L"]]):
        assert blender.ops.aesthetic.extent(method="REACH", factor=0.8) == {"FINISHED"}
    after = {s: curve_keys(rigify, f"hand_ik.{s}") for s in "LR"}
    assert any(not np.array_equal(after["L"][k], v) for k, v in before["L"].items())
    assert all(np.array_equal(after["R"][k], v) for k, v in before["R"].items())


def test_reach_on_an_ik_arm_in_an_nla_strip_gives_the_keys_it_gives_played_directly(ext, rigify, blender):
    """Found by a fresh user: in tweak mode on a strip starting at frame 101 with scale 2, extent measured the IK arm
    at the action's frames as if they were scene frames, so it saw another pose and wrote other keys. Blender's pose
    is now measured where the strip plays each action frame."""
    import blendutil as bu
    from test_operator_options import to_strip, tweak

    bu.new_action(rigify, "IK")
    key_ik_arms(bu, rigify)
    ad = rigify.animation_data
    untouched = ad.action.copy()
    call(blender, "extent", rigify, method="REACH", factor=0.7)
    direct = bu.snapshot(ad.action)
    ad.action = untouched
    ad.action_slot = untouched.slots[0]
    strip = to_strip(bu, rigify, start=101.0)
    strip.scale = 2.0
    tweak(rigify, strip)
    call(blender, "extent", rigify, method="REACH", factor=0.7)
    in_strip = bu.snapshot(ad.action)
    for key in (k for k in direct if isinstance(k, tuple) and "hand_ik" in k[1]):
        np.testing.assert_allclose(in_strip[key]["co"], direct[key]["co"], atol=1e-4, err_msg=str(key))
