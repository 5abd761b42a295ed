# SPDX-License-Identifier: GPL-3.0-or-later
"""The Blender mapping: actions read into tracks and written back exactly (issue: foundation, section 3 and 5)."""

from __future__ import annotations

import numpy as np
import pytest
from budget import counted, examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import rigs


@pytest.fixture
def bu(scene):
    import blendutil

    return blendutil


def keyed_rig(bu, seed: int = 0):
    """Quaternion, Euler and axis-angle bones, location and scale, Bezier/linear/constant/eased keys."""
    rng = np.random.default_rng(seed)
    obj = bu.make_rig()
    bu.new_action(obj)
    frames = np.array([1, 9, 20, 21, 34, 50], dtype=float)
    n = len(frames)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    bu.key_bone(obj, "hips", frames, q, interpolation=[2, 1, 0, 2, 3, 2], handle_type=4)
    bu.key_bone(obj, "hips", frames, rng.normal(size=(n, 3)), channel="location", interpolation=1)
    bu.key_bone(obj, "spine", frames, rng.normal(size=(n, 3)), interpolation=[9, 11, 4, 2, 2, 0],
                easing=[0, 1, 2, 3, 0, 1])
    bu.key_bone(obj, "neck", frames, np.c_[rng.uniform(0, 1, n), rng.normal(size=(n, 3))], handle_type=1)
    bu.key_bone(obj, "forearm.L", frames, rng.normal(size=(n, 3)), handle_type=[0, 3, 2, 1, 4, 0],
                key_type=[0, 1, 2, 3, 4, 0])
    bu.key_bone(obj, "upper_arm.R", frames, q, channel="rotation_quaternion")
    bu.key_bone(obj, "upper_arm.R", frames, 1 + 0.1 * rng.normal(size=(n, 3)), channel="scale")
    cb = bu.channelbag(obj)
    cb.fcurves[3].extrapolation = 'LINEAR'
    return obj


def roundtrip_is_exact(ext, bu, obj) -> None:
    fa = ext.operators.fcurve_adapter
    action = obj.animation_data.action
    before = bu.snapshot(action)
    mapping = fa.read(obj)
    assert fa.write(mapping) == [], "an unedited read must write nothing"
    assert bu.differences(before, bu.snapshot(action)) == []
    forced = fa.write(fa.read(obj), force=True)
    assert len(forced) == sum(not t.resampled for t in mapping.representation.tracks)
    assert bu.differences(before, bu.snapshot(action)) == [], "a forced rewrite of unedited tracks must be exact"


def test_channels_group_into_joint_tracks(ext, bu):
    obj = keyed_rig(bu)
    rep = ext.operators.fcurve_adapter.read(obj).representation
    kinds = {(t.dof.bone, t.dof.channel): (t.size, t.dof.rotation_mode) for t in rep.tracks}
    assert kinds[("hips", "rotation_quaternion")] == (4, "QUATERNION")  # one DOF, never four numbers
    assert kinds[("spine", "rotation_euler")] == (3, "XYZ")
    assert kinds[("neck", "rotation_axis_angle")] == (4, "AXIS_ANGLE")
    assert kinds[("hips", "location")][0] == 3
    assert kinds[("forearm.L", "rotation_euler")][1] == "ZXY"
    assert sorted(t.dof.index for t in rep.tracks) == list(range(len(rep.tracks)))
    sk = rep.skeleton
    assert sk.parent("forearm.L") == "upper_arm.L" and sk.depth("forearm.L") == 3
    assert sk.symmetric_pairs() == [("upper_arm.L", "upper_arm.R"), ("forearm.L", "forearm.R")]
    np.testing.assert_allclose(sk.head("forearm.L"), [0.5, 0, 1.45], atol=1e-6)


def test_generated_rig_roundtrip_exact_and_through_blend_file(ext, bu, blender, tmp_path):
    obj = keyed_rig(bu)
    roundtrip_is_exact(ext, bu, obj)
    before = bu.snapshot(obj.animation_data.action)
    path = tmp_path / "roundtrip.blend"
    blender.ops.wm.save_as_mainfile(filepath=str(path))
    blender.ops.wm.open_mainfile(filepath=str(path))
    obj = blender.data.objects["Rig"]
    assert bu.differences(before, bu.snapshot(obj.animation_data.action)) == []
    roundtrip_is_exact(ext, bu, obj)


def test_elements_poses_and_holds_from_keys(ext, bu):
    obj = bu.make_rig()
    act = bu.new_action(obj, "wave")
    frames = [1, 10, 20, 30]
    bu.key_bone(obj, "hips", frames, [[1, 0, 0, 0], [0.9, 0.43589, 0, 0], [0.9, 0.43589, 0, 0], [1, 0, 0, 0]])
    bu.key_bone(obj, "spine", [1, 15, 30], [[0, 0, 0], [0.5, 0, 0], [0, 0, 0]])
    m = act.pose_markers.new("raise")
    m.frame = 10
    ae = ext.aesthetic_edits
    mapping = ext.operators.fcurve_adapter.read(obj)
    action = ae.build_action("wave", mapping.representation, mapping.markers)
    assert [p.time for p in action.poses] == [10.0, 15.0, 30.0]  # the hold column at 20 is not a pose
    assert action.poses[0].name == "raise"
    hips = action.elements(0)
    assert [(e.start, e.duration, e.hold) for e in hips] == [(1.0, 9.0, 10.0), (20.0, 10.0, 0.0)]
    assert hips[0].label == "wave_0_0_0" and hips[1].label == "wave_0_2_0"
    np.testing.assert_allclose(hips[1].initial_value, hips[0].end_value)
    spine = action.elements(1)
    assert [e.label for e in spine] == ["wave_0_1_1", "wave_0_2_1"]  # a pose sets any subset of DOFs
    assert action.element_at(0, 15.0).label == "wave_0_0_0"  # in its hold


def test_rigify_rig_with_keyed_controls_roundtrips(ext, bu, blender, tmp_path):
    rig = rigs.make_rigify_rig()
    assert len(rig.data.bones) > 500
    bu.new_action(rig, "RigifyAct")
    controls = ["torso", "chest", "hips", "upper_arm_fk.L", "forearm_fk.L", "hand_fk.L", "upper_arm_fk.R",
                "shoulder.L", "hand_ik.L", "head"]
    rng = np.random.default_rng(3)
    frames = np.array([1, 12, 24, 40], float)
    for name in controls:
        pb = rig.pose.bones[name]
        if pb.rotation_mode == "QUATERNION":
            q = rng.normal(size=(4, 4)) * 0.2 + [1, 0, 0, 0]
            q /= np.linalg.norm(q, axis=1, keepdims=True)
            bu.key_bone(rig, name, frames, q)
        else:
            bu.key_bone(rig, name, frames, 0.3 * rng.normal(size=(4, 3)))
    bu.key_bone(rig, "hand_ik.L", frames, 0.05 * rng.normal(size=(4, 3)), channel="location")
    roundtrip_is_exact(ext, bu, rig)
    rep = ext.operators.fcurve_adapter.read(rig).representation
    depth = rep.skeleton.depths(rep.animated_bones())
    # Through Rigify's ORG- bones the controls form the anatomical chain.
    assert depth["upper_arm_fk.L"] < depth["forearm_fk.L"] < depth["hand_fk.L"]
    assert depth["shoulder.L"] < depth["upper_arm_fk.L"]
    before = bu.snapshot(rig.animation_data.action)
    path = tmp_path / "rigify.blend"
    name = rig.name
    blender.ops.wm.save_as_mainfile(filepath=str(path))
    blender.ops.wm.open_mainfile(filepath=str(path))
    rig = blender.data.objects[name]
    assert bu.differences(before, bu.snapshot(rig.animation_data.action)) == []
    roundtrip_is_exact(ext, bu, rig)


@pytest.mark.parametrize("take", [p.name for p in rigs.mocap_takes()] or ["(no mocap)"])
def test_mocap_takes_roundtrip_and_find_key_poses(ext, bu, blender, tmp_path, take):
    rigs.require_mocap()
    obj = rigs.import_bvh(take)
    roundtrip_is_exact(ext, bu, obj)
    mapping = ext.operators.fcurve_adapter.read(obj)
    rep = mapping.representation
    keys = max(len(t.times) for t in rep.tracks)
    action = ext.aesthetic_edits.build_action("take", rep, mapping.markers)
    assert all(t.dense for t in rep.tracks if len(t.times) > 20)
    assert 2 <= len(action.poses) < keys / 2, "dense motion maps to key poses, not one pose per frame"
    before = bu.snapshot(obj.animation_data.action)
    name = obj.name
    blender.ops.wm.save_as_mainfile(filepath=str(tmp_path / "take.blend"))
    blender.ops.wm.open_mainfile(filepath=str(tmp_path / "take.blend"))
    obj = blender.data.objects[name]
    assert bu.differences(before, bu.snapshot(obj.animation_data.action)) == []
    roundtrip_is_exact(ext, bu, obj)


@st.composite
def key_sets(draw):
    n = draw(st.integers(1, 40))
    gaps = draw(st.lists(st.floats(0.05, 30.0), min_size=n, max_size=n))
    frames = np.cumsum(gaps) + draw(st.floats(-100, 100))
    values = draw(st.lists(st.floats(-1e4, 1e4, allow_nan=False, width=32), min_size=n, max_size=n))
    interp = draw(st.lists(st.integers(0, 12), min_size=n, max_size=n))
    handles = draw(st.lists(st.integers(0, 4), min_size=n, max_size=n))
    easing = draw(st.lists(st.integers(0, 3), min_size=n, max_size=n))
    kinds = draw(st.lists(st.integers(0, 4), min_size=n, max_size=n))
    return np.round(frames, 3), np.array(values), interp, handles, easing, kinds


@settings(max_examples=examples(40), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.lists(key_sets(), min_size=1, max_size=4))
@counted
def test_random_key_sets_roundtrip_exactly(ext, bu, data):
    import bpy

    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    for a in list(bpy.data.actions):
        bpy.data.actions.remove(a)
    obj = bu.make_rig()
    bu.new_action(obj)
    paths = [('pose.bones["spine"].rotation_euler', 0), ('pose.bones["spine"].rotation_euler', 2),
             ('pose.bones["hips"].location', 1), ('pose.bones["hips"].rotation_quaternion', 0)]
    for (path, index), (frames, values, interp, handles, easing, kinds) in zip(paths, data):
        frames = np.unique(frames)
        values = values[:len(frames)]
        k = len(frames)
        bu.write_curve(obj, path, index, frames, values, "spine",
                       interpolation=interp[:k], handle_type=handles[:k], easing=easing[:k], key_type=kinds[:k])
    roundtrip_is_exact(ext, bu, obj)


def test_components_keyed_on_different_frames_map_to_one_joint(ext, bu):
    """A quaternion with a key missing on one component is still one joint: its track holds every component at
    the union of their frames, with Blender's values there."""
    obj = bu.make_rig()
    bu.new_action(obj)
    frames = np.array([1, 8, 15, 30], float)
    q = np.array([[1, 0, 0, 0], [0.9, 0.3, 0.2, 0.1], [0.8, -0.2, 0.4, 0.3], [1, 0, 0, 0]])
    fcs = bu.key_bone(obj, "hips", frames, q, interpolation=[2, 1, 12, 2], easing=[0, 3, 2, 0])
    fcs[2].keyframe_points.remove(fcs[2].keyframe_points[1])  # component y loses its key at frame 8
    fcs[2].update()
    track = next(t for t in ext.operators.fcurve_adapter.read(obj).representation.tracks if t.dof.bone == "hips")
    assert track.resampled and track.size == 4
    np.testing.assert_array_equal(track.times, frames)
    expect = np.array([[fc.evaluate(f) for fc in fcs] for f in frames])
    np.testing.assert_allclose(track.values, expect, atol=1e-6)


@pytest.mark.parametrize("types", [(4, 4), (1, 2), (2, 4), (0, 4), (3, 1)], ids=["clamped", "auto+vector",
                                                                             "vector+clamped", "free", "aligned"])
def test_edited_write_is_what_writing_every_handle_gives(ext, bu, types):
    """A write skips handles that `update()` recomputes from the keys alone (auto, auto clamped, vector); the
    result is the same, to the bit, as writing co and both handles and then `update()`; free or aligned handles
    are written."""
    fa = ext.operators.fcurve_adapter
    rng = np.random.default_rng(7)
    obj = bu.make_rig()
    bu.new_action(obj)
    frames = np.arange(1.0, 31.0)
    n = len(frames)
    left = np.where(np.arange(n) % 2 == 0, types[0], types[1])
    right = np.where(np.arange(n) % 3 == 0, types[1], types[0])
    bu.key_bone(obj, "spine", frames, rng.normal(size=(n, 3)))
    for fc in bu.channelbag(obj).fcurves:
        fc.keyframe_points.foreach_set("handle_left_type", left.astype(np.int32))
        fc.keyframe_points.foreach_set("handle_right_type", right.astype(np.int32))
        fc.update()
    mapping = fa.read(obj)
    track = mapping.representation.tracks[0]
    track.values = track.values * 1.3
    track.writable()  # the keys as read are read-only until then
    track.handle_left[:, :, 1] = track.handle_left[:, :, 1] * 1.3 + 0.25  # as an edit moves them (FREE keeps them)
    track.handle_right[:, :, 1] = track.handle_right[:, :, 1] * 1.3 - 0.25
    fa.write(mapping)
    got = bu.snapshot(obj.animation_data.action)
    for c, fc in enumerate(bu.channelbag(obj).fcurves):  # the long way: every array, then update()
        kp = fc.keyframe_points
        kp.foreach_set("co", np.stack([track.times, track.values[:, c]], axis=1).astype(np.float32).ravel())
        kp.foreach_set("handle_left", track.handle_left[:, c].astype(np.float32).ravel())
        kp.foreach_set("handle_right", track.handle_right[:, c].astype(np.float32).ravel())
        fc.update()
    assert bu.differences(bu.snapshot(obj.animation_data.action), got) == []
    skipped = all(t in (1, 2, 4) for t in types)
    assert mapping._auto_handles and all(v == skipped for v in mapping._auto_handles.values())


def test_a_track_with_easing_on_one_component_only_reads_every_components_easing(ext, bu):
    """Easing is read for all of a track's curves when any uses an easing interpolation: the eased curve's values
    between keys are Blender's (they were evaluated with no easing when another component had none)."""
    fa = ext.operators.fcurve_adapter
    obj = bu.make_rig()
    bu.new_action(obj)
    frames = np.array([1.0, 9.0, 20.0, 31.0])
    path = 'pose.bones["spine"].rotation_euler'
    bu.write_curve(obj, path, 0, frames, np.array([0.0, 1.0, -0.5, 0.7]), "spine", interpolation=2)
    eased = bu.write_curve(obj, path, 1, frames, np.array([0.2, -1.0, 0.4, 0.0]), "spine", interpolation=6,
                           easing=2)  # cubic, ease out: not the automatic easing (in)
    bu.write_curve(obj, path, 2, frames, np.array([0.1, 0.3, -0.2, 0.5]), "spine", interpolation=2)
    track = fa.read(obj).representation.tracks[0]
    assert "easing" not in track.unread and np.all(track.easing[:, 1] == 2)
    probe = np.array([3.3, 7.1, 14.0, 25.5])
    got = track.value_at(probe)[:, 1]
    np.testing.assert_allclose(got, [eased.evaluate(f) for f in probe], rtol=0, atol=1e-6)
