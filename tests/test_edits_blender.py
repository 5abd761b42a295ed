# SPDX-License-Identifier: GPL-3.0-or-later
"""The edits in Blender on real rigs and real motion, measured from the pose Blender evaluates (not from the
engine's own numbers): onsets shift by depth x t, ranges scale by a, the hand-shoulder distance by the factor,
other bones stay put, and dense motion gains no jitter."""

from __future__ import annotations

import numpy as np
import pytest

import rigs

FPS = 24


@pytest.fixture(scope="module")
def rigify_file(tmp_path_factory, ext):
    """One generated Rigify rig for the module (about 7 s), saved so each test opens a fresh copy."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    rig = rigs.make_rigify_rig()
    rig.name = "rig"
    path = tmp_path_factory.mktemp("rigify") / "rig.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@pytest.fixture
def rigify(rigify_file, scene):
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(rigify_file))
    bpy.context.scene.render.fps = FPS
    return bpy.data.objects["rig"]


def local_rotations(obj, frames, bones):
    """Each bone's rotation relative to its parent's evaluated pose, from Blender's evaluated matrices."""
    import blendutil
    from aesthetic_edits import rotations as rot

    all_names = [pb.name for pb in obj.pose.bones]
    mats = blendutil.evaluated_matrices(obj, frames, all_names)
    index = {n: i for i, n in enumerate(all_names)}
    out = {}
    for b in bones:
        bone = obj.data.bones[b]
        rest = np.array(bone.matrix_local)
        if bone.parent is None:
            base = np.broadcast_to(rest, mats[:, 0].shape)
        else:
            rel = np.linalg.inv(np.array(bone.parent.matrix_local)) @ rest
            base = mats[:, index[bone.parent.name]] @ rel
        local = np.linalg.inv(base) @ mats[:, index[b]]
        r = local[:, :3, :3] / np.linalg.norm(local[:, :3, :3], axis=1, keepdims=True)
        out[b] = rot.quat_make_continuous(rot.matrix_to_quat(r))
    return out


def head_distance(matrices: np.ndarray, a: int, b: int) -> np.ndarray:
    """Per frame, the distance between two bones' heads in evaluated (frames, bones, 4, 4) pose matrices."""
    return np.linalg.norm(matrices[:, b, :3, 3] - matrices[:, a, :3, 3], axis=1)


def call(bpy, op, obj, **props):
    """Run an edit operator on every bone. These tests measure each edit's own definition, so contacts are off
    unless a test asks for them (tests/test_contacts.py measures them)."""
    props.setdefault("contacts", False)
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        result = getattr(bpy.ops.aesthetic, op)(only_selected=False, **props)
    assert result == {"FINISHED"}


def key_controls(bu, rig, poses, frames):
    """Key each control's rotation (quaternion or Euler, as the control rotates) at the given frames."""
    from aesthetic_edits import rotations as rot

    for name, rotvecs in poses.items():
        pb = rig.pose.bones[name]
        q = rot.quat_exp(np.radians(np.asarray(rotvecs, float)))
        values = rot.quat_to_rotation_mode(q, pb.rotation_mode, compat=None)
        bu.key_bone(rig, name, np.asarray(frames, float), values)


RIGIFY_POSES = {  # rotation vectors in degrees at frames 1, 20, 32, 52, 64: rest, pose, hold, pose, hold
    "torso": [[0, 0, 0], [0, 0, 10], [0, 0, 10], [0, 0, -5], [0, 0, -5]],
    "chest": [[0, 0, 0], [15, 0, 0], [15, 0, 0], [-5, 0, 5], [-5, 0, 5]],
    "neck": [[0, 0, 0], [10, 5, 0], [10, 5, 0], [0, -5, 0], [0, -5, 0]],
    "head": [[0, 0, 0], [5, 0, 0], [5, 0, 0], [-5, 5, 0], [-5, 5, 0]],
    "shoulder.L": [[0, 0, 0], [0, 0, 10], [0, 0, 10], [0, 0, -5], [0, 0, -5]],
    "shoulder.R": [[0, 0, 0], [0, 0, -10], [0, 0, -10], [0, 0, 5], [0, 0, 5]],
    "upper_arm_fk.L": [[0, 0, 0], [40, 0, 20], [40, 0, 20], [10, 0, -30], [10, 0, -30]],
    "upper_arm_fk.R": [[0, 0, 0], [40, 0, -20], [40, 0, -20], [10, 0, 30], [10, 0, 30]],
    "forearm_fk.L": [[0, 0, 0], [60, 0, 0], [60, 0, 0], [30, 0, 0], [30, 0, 0]],
    "forearm_fk.R": [[0, 0, 0], [60, 0, 0], [60, 0, 0], [30, 0, 0], [30, 0, 0]],
    "hand_fk.L": [[0, 0, 0], [20, 0, 10], [20, 0, 10], [-10, 0, 0], [-10, 0, 0]],
    "hand_fk.R": [[0, 0, 0], [20, 0, -10], [20, 0, -10], [-10, 0, 0], [-10, 0, 0]],
}
RIGIFY_FRAMES = [1, 20, 32, 52, 64]


@pytest.mark.slow
def test_succession_on_rigify_shifts_each_onset_by_depth_times_t(ext, rigify, blender):
    import blendutil as bu
    from aesthetic_edits import measure

    bu.new_action(rigify, "Gesture")
    key_controls(bu, rigify, RIGIFY_POSES, RIGIFY_FRAMES)
    bones = list(RIGIFY_POSES)
    frames = np.arange(1, 60, 0.25)
    before = local_rotations(rigify, frames, bones)
    t = 0.1
    call(blender, "succession", rigify, offset=t)
    after = local_rotations(rigify, frames, bones)
    fa = ext.operators.fcurve_adapter
    rep = fa.read(rigify).representation
    depth = rep.skeleton.depths(bones)
    assert depth["shoulder.L"] == depth["shoulder.R"] and depth["hand_fk.L"] == depth["hand_fk.R"]
    assert depth["chest"] < depth["shoulder.L"] < depth["upper_arm_fk.L"] < depth["forearm_fk.L"] < depth["hand_fk.L"]
    for bone in bones:
        a0 = measure.onset(frames, measure.angle_from(before[bone]), np.radians(0.5))
        a1 = measure.onset(frames, measure.angle_from(after[bone]), np.radians(0.5))
        assert a1 - a0 == pytest.approx(depth[bone] * t * FPS, abs=0.3), bone
    # The hold after the first pose absorbed the delay: every bone still reaches its second pose by frame 64.
    end = local_rotations(rigify, [64.0], bones)
    start = {b: before[b][-1] for b in bones}
    for bone in bones:
        assert measure.angle_from(end[bone], start[bone])[0] < np.radians(0.5)


@pytest.mark.slow
def test_amplitude_on_rigify_scales_joint_ranges(ext, rigify, blender):
    import blendutil as bu
    from aesthetic_edits import measure

    bu.new_action(rigify, "Swing")
    swing = {b: [v[1], v[3], v[1], v[3], v[1]] for b, v in RIGIFY_POSES.items()}  # two poses, alternating
    frames = [1, 20, 40, 60, 80]
    key_controls(bu, rigify, swing, frames)
    bones = list(swing)
    before = local_rotations(rigify, frames, bones)
    a = 1.5
    call(blender, "amplitude", rigify, factor=a)
    after = local_rotations(rigify, frames, bones)
    checked = 0
    for bone in bones:
        r0 = measure.angle_from(before[bone][1:], before[bone][0])
        r1 = measure.angle_from(after[bone][1:], after[bone][0])
        if r0.max() > np.radians(3):
            np.testing.assert_allclose(r1 / r0.max(), a * r0 / r0.max(), atol=0.02, err_msg=bone)
            checked += 1
    assert checked >= 8


@pytest.mark.slow
@pytest.mark.parametrize("factor", [0.8, 0.9, 1.1])
def test_reach_on_rigify_changes_hand_shoulder_distance_only(ext, rigify, blender, factor):
    import blendutil as bu

    bu.new_action(rigify, "Reach")
    key_controls(bu, rigify, RIGIFY_POSES, RIGIFY_FRAMES)
    frames = RIGIFY_FRAMES
    names = [pb.name for pb in rigify.pose.bones]
    before = bu.evaluated_matrices(rigify, frames, names)
    run = ext.operators.run
    result = run.apply_to_object(rigify, [ext.aesthetic_edits.edits.Extent(method="REACH", factor=factor)],
                                 run.EditOptions())
    after = bu.evaluated_matrices(rigify, frames, names)
    i = {n: k for k, n in enumerate(names)}
    for side in "LR":
        s, h = i[f"upper_arm_fk.{side}"], i[f"hand_fk.{side}"]
        d0, d1 = head_distance(before, s, h), head_distance(after, s, h)
        full = rigify.data.bones[f"upper_arm_fk.{side}"].length + rigify.data.bones[f"forearm_fk.{side}"].length
        if factor < 1:
            assert d1.mean() == pytest.approx(factor * d0.mean(), rel=0.01)
            np.testing.assert_allclose(d1 - d1.mean(), d0 - d0.mean(), atol=0.01 * d0.mean())
        else:  # the rest pose is nearly straight: farther is capped at full stretch, and says so
            assert d0.mean() < d1.mean() < factor * d0.mean() and d1.max() <= full * (1 + 1e-3)
            assert any("full stretch" in n for n in result.notes)
        # The hand keeps its orientation in space.
        r0, r1 = before[:, h, :3, :3], after[:, h, :3, :3]
        np.testing.assert_allclose(r1 / np.linalg.norm(r1, axis=1, keepdims=True),
                                   r0 / np.linalg.norm(r0, axis=1, keepdims=True), atol=1e-3)
    arm = ("upper_arm", "forearm", "hand", "elbow", "wrist", "palm", "thumb", "f_", "finger", "MCH-", "ORG-", "DEF-",
           "VIS", "_ik", "_tweak", "_parent")
    others = [k for n, k in i.items() if not any(tag in n for tag in arm)]
    assert len(others) > 50
    np.testing.assert_allclose(after[:, others], before[:, others], atol=1e-6)


# -- real motion capture ---------------------------------------------------------------------------------------
def take_setup(scene, name):
    rigs.require_mocap()
    scene.render.fps = FPS
    obj = rigs.import_bvh(name)
    bones = [pb.name for pb in obj.pose.bones]
    start, end = obj.animation_data.action.frame_range
    frames = np.arange(start, end + 1)
    return obj, bones, frames


def moving(rotations, bones, degrees=8.0):
    from aesthetic_edits import measure

    return [b for b in bones if np.ptp(measure.angle_from(rotations[b])) > np.radians(degrees)]


# The mixamo-like take has 100-degree single-frame flips in its forearms: sub-frame shifts of such curves cannot be
# measured from integer frames, so there the offset is one frame per joint.
@pytest.mark.parametrize("take,t", [("bandai_bye_normal_001.bvh", 0.05), ("mixamo_like_gesture.bvh", 1 / FPS),
                                    ("bandai_bow_normal_001.bvh", 0.1)])
def test_succession_on_mocap_delays_joints_by_depth_without_jitter(ext, scene, blender, take, t):
    from aesthetic_edits import measure

    obj, bones, frames = take_setup(scene, take)
    before = local_rotations(obj, frames, bones)
    call(blender, "succession", obj, offset=t)
    after = local_rotations(obj, frames, bones)
    # Depth counts the joints that move in the take (a static root joint is not one), read from the original.
    obj.animation_data.action = ext.operators.originals.original_of(obj)
    mapping = ext.operators.fcurve_adapter.read(obj)
    action = ext.aesthetic_edits.build_action("take", mapping.representation, mapping.markers)
    movers = sorted({t.dof.bone for t in action.tracks if (t.segment_pose >= 0).any()})
    depth = mapping.representation.skeleton.depths(movers)
    checked = 0
    for bone in moving(before, bones):
        a0, a1 = measure.angle_from(before[bone]), measure.angle_from(after[bone], before[bone][0])
        expected = depth[bone] * t * FPS
        # Between the joint's first and last transition: the holds before and after stretch and squeeze to absorb
        # the delay, as they should, so they are not a pure shift.
        track = next(t for t in action.tracks if t.dof.bone == bone and t.dof.is_rotation)
        moves = np.flatnonzero(track.segment_pose >= 0)
        first, last = track.times[track.pose_keys[moves[0]]], track.times[track.pose_keys[moves[-1] + 1]]
        window = (int(first - frames[0] + expected) + 1, int(last - frames[0]))
        if window[1] - window[0] < 12:
            continue
        lag = measure.lag(a0, a1, max_lag=int(expected) + 4, window=window)
        assert lag == pytest.approx(expected, abs=0.35), bone
        # Jitter: the same stretch of motion before and after (the edited one found `lag` frames later).
        shift = int(round(lag))
        w0, w1 = window
        assert measure.jitter_ratio(a0[w0:w1 - shift], a1[w0 + shift:w1]) < 1.15, f"{bone} gained jitter"
        checked += 1
    assert checked >= 3


def swing(q, ref, window=None):
    """Rotation of each sample away from `ref` (log map), with the slow part removed when `window` is given: what
    is left is the back-and-forth between poses, which inter-pose averages scale."""
    from aesthetic_edits import rotations as rot

    v = rot.quat_log(rot.quat_mul(rot.quat_inverse(np.broadcast_to(ref, q.shape)), q))
    if window:
        kernel = np.ones(window) / window
        slow = np.stack([np.convolve(np.pad(c, window // 2, mode="edge"), kernel, mode="valid")[:len(c)]
                         for c in v.T], axis=1)
        v = v - slow
    return v


@pytest.mark.parametrize("factor,reference", [(0.4, "REST"), (1.5, "REST"), (0.4, "AVERAGE"), (1.5, "AVERAGE")])
def test_amplitude_on_mocap_scales_ranges_without_jitter(ext, scene, blender, factor, reference):
    from aesthetic_edits import measure
    from aesthetic_edits import rotations as rot

    obj, bones, frames = take_setup(scene, "bandai_bye_normal_001.bvh")
    before = local_rotations(obj, frames, bones)
    # About the inter-pose averages the factor applies between the take's extremes (its 18 moments of least motion,
    # which 10 degrees finds). At the default 4 degrees the blend needs breakdown poses on the arm's raise and fall
    # as well, and the paper's averages then keep those transitions nearly as they are.
    tolerance = 10.0 if reference == "AVERAGE" else 4.0
    call(blender, "amplitude", obj, factor=factor, reference=reference, tolerance=tolerance)
    after = local_rotations(obj, frames, bones)
    ratios, jitter = [], []
    identity = np.array([1.0, 0, 0, 0])
    for bone in moving(before, bones, 15.0):
        if reference == "REST":  # about the rest pose: every rotation's log scales by the factor
            s0, s1 = swing(before[bone], identity), swing(after[bone], identity)
        else:  # about the inter-pose averages: the back-and-forth scales, the slow drift between poses less so
            mean = rot.quat_normalize(before[bone].mean(axis=0))
            s0, s1 = swing(before[bone], mean, window=9), swing(after[bone], mean, window=9)
        ratios.append(np.sqrt(np.mean(s1 ** 2) / np.mean(s0 ** 2)))
        # Jitter on the rotation's log-map components (an angle's magnitude has a cusp where it passes rest).
        mean = rot.quat_normalize(before[bone].mean(axis=0))
        hf0 = sum(measure.high_frequency_energy(c) for c in swing(before[bone], mean).T)
        hf1 = sum(measure.high_frequency_energy(c) for c in swing(after[bone], mean).T)
        # What the factor explains, plus a floor of 0.05 degrees RMS (far below anything visible): a joint whose
        # take has almost no high-frequency content otherwise makes the ratio meaningless.
        jitter.append(hf1 / (hf0 * factor ** 2 + np.radians(0.05) ** 2))
    assert len(ratios) >= 2
    assert np.median(ratios) == pytest.approx(factor, rel=0.15), ratios
    assert max(jitter) < 1.5, f"high-frequency energy beyond what the factor explains: {jitter}"


@pytest.mark.parametrize("factor", [0.75, 1.1])
def test_reach_on_mocap_scales_the_average_distance(ext, scene, blender, factor):
    import blendutil as bu

    obj, bones, frames = take_setup(scene, "bandai_guide_normal_001.bvh")
    before = bu.evaluated_matrices(obj, frames, bones)
    call(blender, "extent", obj, method="REACH", factor=factor)
    after = bu.evaluated_matrices(obj, frames, bones)
    i = {n: k for k, n in enumerate(bones)}
    for side in "LR":
        s, h = i[f"UpperArm_{side}"], i[f"Hand_{side}"]
        d0, d1 = head_distance(before, s, h), head_distance(after, s, h)
        if factor < 1:
            assert d1.mean() == pytest.approx(factor * d0.mean(), rel=0.03)
        else:  # pointing arms are nearly straight: farther is capped at full stretch
            full = obj.data.bones[f"UpperArm_{side}"].length + obj.data.bones[f"LowerArm_{side}"].length
            assert d0.mean() < d1.mean() < factor * d0.mean() and d1.max() <= full * 1.001
    arms = [i[b] for b in bones if any(k in b for k in ("Arm", "Hand"))]
    rest = [k for k in range(len(bones)) if k not in arms]
    np.testing.assert_allclose(after[:, rest], before[:, rest], atol=1e-4)


def test_shoulder_extent_on_mocap_brings_arms_in(ext, scene, blender):
    import blendutil as bu

    obj, bones, frames = take_setup(scene, "bandai_bye_normal_001.bvh")
    i = {n: k for k, n in enumerate(bones)}
    before = bu.evaluated_matrices(obj, frames, bones)
    call(blender, "extent", obj, method="SHOULDER", factor=0.5)
    after = bu.evaluated_matrices(obj, frames, bones)

    def away_from_torso(m, side):
        """Angle between the upper arm and the torso's downward axis (minus the chest's long axis)."""
        arm = m[:, i[f"UpperArm_{side}"], :3, 1]
        down = -m[:, i["Chest"], :3, 1]
        cos = np.einsum("ij,ij->i", arm, down) / np.linalg.norm(arm, axis=1) / np.linalg.norm(down, axis=1)
        return np.arccos(np.clip(cos, -1, 1))

    from aesthetic_edits.edits.extent import ARMS_DOWN_SPLAY

    out = 0
    for side in "LR":
        a0, a1 = away_from_torso(before, side), away_from_torso(after, side)
        assert np.all(a1 <= a0 + np.radians(2)), side  # nowhere farther out
        if a0.mean() > 2 * ARMS_DOWN_SPLAY:  # an arm out from the body (the waving one) comes half way in
            assert np.mean(a1 - ARMS_DOWN_SPLAY) < 0.65 * np.mean(a0 - ARMS_DOWN_SPLAY), side
            out += 1
    assert out >= 1
    others = [i[b] for b in bones if "Arm" not in b and "Hand" not in b]
    np.testing.assert_allclose(after[:, others], before[:, others], atol=1e-4)
