# SPDX-License-Identifier: GPL-3.0-or-later
"""The live-edit session (operators/live.py) in real Blender: updates recompute from the original keys and are exact
(the first values again give the same bits, and the same keys as the operator), cancel puts everything back to the
bit, confirm is one undo step with the original kept, bad values change nothing; every edit type, on a rig built in
code, a real Rigify rig and a shared mocap take."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

import rigs
from test_edits_blender import RIGIFY_FRAMES, RIGIFY_POSES, key_controls
from test_edits_blender import rigify_file  # noqa: F401  (the module's generated Rigify rig, saved)

FPS = 24
# (edit, first properties, second properties) for every edit type
EDITS = [
    ("amplitude", dict(factor=1.3), dict(factor=0.6)),
    ("succession", dict(offset=0.1), dict(offset=0.25, direction='REVERSE')),
    ("extent", dict(method='SHOULDER', factor=0.7), dict(factor=1.4)),
    ("extent", dict(method='REACH', factor=0.8), dict(factor=1.2)),
    ("tension", dict(value=0.8), dict(value=0.2)),
]
IDS = ["amplitude", "succession", "extent-shoulder", "extent-reach", "tension"]


@pytest.fixture
def live(ext):
    return importlib.import_module(ext.__name__ + ".operators.live")


def arm_rig(bu):
    """A small rig with a spine and two arms the engine finds by name, keyed with smooth motion on every 2nd frame."""
    bones = [("hips", None, (0, 0, 1.0), (0, 0, 1.2), "QUATERNION"),
             ("spine", "hips", (0, 0, 1.2), (0, 0, 1.45), "QUATERNION"),
             ("shoulder.L", "spine", (0.05, 0, 1.45), (0.18, 0, 1.45), "QUATERNION"),
             ("upper_arm.L", "shoulder.L", (0.18, 0, 1.45), (0.45, 0, 1.45), "QUATERNION"),
             ("forearm.L", "upper_arm.L", (0.45, 0, 1.45), (0.7, 0, 1.45), "XYZ"),
             ("hand.L", "forearm.L", (0.7, 0, 1.45), (0.78, 0, 1.45), "QUATERNION"),
             ("shoulder.R", "spine", (-0.05, 0, 1.45), (-0.18, 0, 1.45), "QUATERNION"),
             ("upper_arm.R", "shoulder.R", (-0.18, 0, 1.45), (-0.45, 0, 1.45), "QUATERNION"),
             ("forearm.R", "upper_arm.R", (-0.45, 0, 1.45), (-0.7, 0, 1.45), "QUATERNION"),
             ("hand.R", "forearm.R", (-0.7, 0, 1.45), (-0.78, 0, 1.45), "QUATERNION")]
    from aesthetic_edits import rotations as rot

    obj = bu.make_rig("Arms", bones)
    bu.new_action(obj, "Gesture")
    frames = np.array([1, 12, 20, 30, 44, 52, 64], float)
    for b, (name, *_, mode) in enumerate(bones):
        t = frames / 24.0
        rotvec = np.stack([0.5 * np.sin(2 * np.pi * 0.4 * t + b + k) + 0.1 * np.sin(2 * np.pi * 1.1 * t + k)
                           for k in range(3)], axis=1) * (1.0 if "arm" in name else 0.3)
        values = rot.quat_to_rotation_mode(rot.quat_exp(rotvec), mode, compat=None)
        bu.key_bone(obj, name, frames, values)
    bu.key_bone(obj, "hips", frames, np.stack([0.02 * np.sin(frames / 5), frames * 0, frames * 0], 1),
                channel="location")
    return obj


def keys(bu, obj):
    snap = bu.snapshot(obj.animation_data.action)
    del snap["__props__"]
    return snap


def props(action):
    return {k: (v.to_dict() if hasattr(v, "to_dict") else v) for k, v in action.items()}


def same(bu, a, b) -> list[str]:
    return bu.differences(a, b)


def call_op(bpy, obj, edit, **properties):
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        result = getattr(bpy.ops.aesthetic, edit)(only_selected=False, **properties)
    assert result == {"FINISHED"}


def check_session(bpy, bu, live, obj, edit, first, second):
    """update/cancel exactness and agreement with the operator, for one edit on one rig."""
    action = obj.animation_data.action
    before, before_props = keys(bu, obj), props(action)
    actions_before = sorted(a.name for a in bpy.data.actions)
    session = live.LiveEdit(obj, edit, only_selected=False, **first)
    after_first, first_props, initial = keys(bu, obj), props(action), dict(session.properties)
    assert same(bu, before, after_first) or first_props != before_props, "the first values changed nothing"
    session.update(**second)
    after_second, second_props = keys(bu, obj), props(action)
    assert same(bu, after_first, after_second) or second_props != first_props, "the second values changed nothing"
    session.update(**{name: initial[name] for name in second})
    assert session.properties == initial
    assert same(bu, after_first, keys(bu, obj)) == [], "the first values again must give the same bits"
    assert props(action) == first_props
    session.cancel()
    assert same(bu, before, keys(bu, obj)) == [], "cancel must put back every key exactly"
    assert props(action) == before_props, "cancel must put back tension, structure and the kept-original record"
    assert sorted(a.name for a in bpy.data.actions) == actions_before, "cancel must leave no [original] copy"
    # The session's results are the operator's: the first values, then (after restoring) the second
    call_op(bpy, obj, edit, **first)
    assert same(bu, after_first, keys(bu, obj)) == []
    assert bpy.ops.aesthetic.restore_original() == {"FINISHED"}
    call_op(bpy, obj, edit, **{**first, **second})
    assert same(bu, after_second, keys(bu, obj)) == []
    return session


@pytest.mark.parametrize("edit,first,second", EDITS, ids=IDS)
def test_update_again_is_bit_exact_cancel_restores_and_results_are_the_operators(ext, scene, blender, live, edit,
                                                                                   first, second):
    import blendutil as bu

    scene.render.fps = FPS
    obj = arm_rig(bu)
    check_session(blender, bu, live, obj, edit, first, second)


def test_properties_and_defaults_are_the_operators(ext, scene, blender, live):
    for edit in live.EDITS:
        rna = getattr(blender.ops.aesthetic, edit).get_rna_type()
        names = {p.identifier for p in rna.properties if p.identifier != "rna_type"}
        assert set(live.defaults_of(edit)) == names
        for p in rna.properties:
            if p.identifier != "rna_type":
                assert live.defaults_of(edit)[p.identifier] == p.default
    assert live.defaults_of("amplitude")["factor"] == 1.0 and live.defaults_of("extent")["method"] == "SHOULDER"
    import blendutil as bu

    obj = arm_rig(bu)
    session = live.LiveEdit(obj, "amplitude", only_selected=False)
    assert session.properties == {**live.defaults_of("amplitude"), "only_selected": False}
    session.cancel()


@pytest.mark.parametrize("bad,message", [
    (dict(factor=-1.0), "between 0 and 10"), (dict(factor="big"), "must be a number"),
    (dict(factor=float("nan")), "finite"), (dict(reference_pose="REST"), "has no property 'reference_pose'"),
    (dict(only_selected=1), "True or False"), (dict(loop="SOMETIMES"), "one of AUTO, ON, OFF"),
    (dict(reference="NoSuchPose"), "NoSuchPose"),
])
def test_bad_values_raise_and_leave_the_last_good_keys(ext, scene, blender, live, bad, message):
    import blendutil as bu

    obj = arm_rig(bu)
    session = live.LiveEdit(obj, "amplitude", only_selected=False, factor=1.2)
    session.update(factor=1.5)
    good, good_props = keys(bu, obj), props(obj.animation_data.action)
    with pytest.raises(ValueError, match=message):
        session.update(**bad)
    assert same(bu, good, keys(bu, obj)) == []
    assert props(obj.animation_data.action) == good_props
    assert session.properties["factor"] == 1.5
    session.update(factor=1.2)  # still usable
    session.cancel()


def test_bad_edit_name_and_bad_first_values_change_nothing(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    before, before_props = keys(bu, obj), props(obj.animation_data.action)
    with pytest.raises(ValueError, match="unknown edit 'wobble'"):
        live.LiveEdit(obj, "wobble")
    with pytest.raises(ValueError, match="between 0 and 5"):
        live.LiveEdit(obj, "extent", factor=7.0, only_selected=False)
    with pytest.raises(ValueError, match="No pose bones selected"):
        live.LiveEdit(obj, "amplitude", factor=1.2)
    assert same(bu, before, keys(bu, obj)) == [] and props(obj.animation_data.action) == before_props
    assert [a.name for a in blender.data.actions] == ["Gesture"]


def test_confirm_keeps_the_original_and_is_one_undo_step(ext, scene, blender, live):
    import blendutil as bu

    bpy = blender
    obj = arm_rig(bu)
    bpy.ops.ed.undo_push(message="before the session")
    before = keys(bu, obj)
    session = live.LiveEdit(obj, "amplitude", only_selected=False, factor=1.4)
    for factor in (1.1, 0.7, 1.6):
        session.update(factor=factor)
    edited = keys(bu, obj)
    session.confirm()
    with pytest.raises(RuntimeError, match="over"):
        session.update(factor=1.0)
    action = obj.animation_data.action
    assert same(bu, edited, keys(bu, obj)) == []
    original = bpy.data.actions.get("Gesture [original]")
    assert original is not None and original.use_fake_user
    assert same(bu, before, {k: v for k, v in bu.snapshot(original).items() if k != "__props__"}) == []
    entry = action["aesthetic_originals"][str(obj.animation_data.action_slot.handle)]
    fa = ext.operators.fcurve_adapter
    assert entry["fingerprint"] == fa.fingerprint(bu.channelbag(obj)) and entry["hand_edited"] == 0
    assert fa.read_structure(action, obj.animation_data.action_slot) is not None
    bpy.ops.ed.undo()  # one step back: the keys exactly as before the session, no original kept
    obj = bpy.data.objects["Arms"]
    assert same(bu, before, keys(bu, obj)) == []
    assert "Gesture [original]" not in bpy.data.actions
    bpy.ops.ed.redo()
    assert same(bu, edited, keys(bu, bpy.data.objects["Arms"])) == []


def test_confirm_of_a_neutral_result_keeps_no_original(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    before, before_props = keys(bu, obj), props(obj.animation_data.action)
    session = live.LiveEdit(obj, "amplitude", only_selected=False, factor=1.5)
    session.update(factor=1.0)
    session.confirm(undo_push=False)
    assert same(bu, before, keys(bu, obj)) == [] and props(obj.animation_data.action) == before_props
    assert [a.name for a in blender.data.actions] == ["Gesture"]


def test_a_second_session_keeps_the_first_original_and_cancel_leaves_it(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    first = keys(bu, obj)
    call_op(blender, obj, "amplitude", factor=1.3)
    edited, edited_props = keys(bu, obj), props(obj.animation_data.action)
    session = live.LiveEdit(obj, "succession", only_selected=False, offset=0.2)
    session.cancel()
    assert same(bu, edited, keys(bu, obj)) == [] and props(obj.animation_data.action) == edited_props
    session = live.LiveEdit(obj, "succession", only_selected=False, offset=0.2)
    session.confirm(undo_push=False)
    assert blender.ops.aesthetic.restore_original() == {"FINISHED"}
    assert same(bu, first, keys(bu, obj)) == []  # the original is still the one from before the first edit


def test_selected_bones_only_and_unselected_bones_stay_bit_identical(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    before = keys(bu, obj)
    for pb in obj.pose.bones:
        rigs.compat().select_pose_bone(pb, pb.name.endswith(".L"))
    session = live.LiveEdit(obj, "amplitude", factor=1.5)
    session.update(factor=0.5)
    after = keys(bu, obj)
    diffs = bu.differences(before, after)
    assert diffs and all('.L"]' in d for d in diffs), diffs
    session.update(only_selected=False)  # reads again: now every bone
    assert any('.R"]' in d for d in bu.differences(before, keys(bu, obj)))
    session.cancel()
    assert same(bu, before, keys(bu, obj)) == []


@pytest.mark.slow
@pytest.mark.parametrize("edit,first,second", [EDITS[0], EDITS[1], EDITS[3]], ids=[IDS[0], IDS[1], IDS[3]])
def test_live_edit_on_rigify(ext, rigify_file, scene, blender, live, edit, first, second):
    import blendutil as bu

    blender.ops.wm.open_mainfile(filepath=str(rigify_file))
    blender.context.scene.render.fps = FPS
    rig = blender.data.objects["rig"]
    bu.new_action(rig, "Gesture")
    key_controls(bu, rig, RIGIFY_POSES, RIGIFY_FRAMES)
    check_session(blender, bu, live, rig, edit, first, second)


@pytest.mark.slow
@pytest.mark.parametrize("edit,first,second", [EDITS[2], EDITS[3]], ids=[IDS[2], IDS[3]])
def test_live_extent_on_rigify_ik_arms_measures_the_original_pose(ext, rigify_file, scene, blender, live, edit,
                                                                   first, second):
    """Extent on IK arms measures Blender's evaluated pose: each update measures the original keys (not the last
    update's), so its keys are the operator's."""
    import blendutil as bu
    from test_extent_blender import key_ik_arms

    blender.ops.wm.open_mainfile(filepath=str(rigify_file))
    blender.context.scene.render.fps = FPS
    rig = blender.data.objects["rig"]
    bu.new_action(rig, "IK")
    key_ik_arms(bu, rig)
    session = check_session(blender, bu, live, rig, edit, first, second)
    assert session._arms.get("") and all(arm.target.startswith("hand_ik") for arm in session._arms[""])


@pytest.mark.parametrize("edit,first,second", [EDITS[0], EDITS[1], EDITS[3], EDITS[4]],
                         ids=[IDS[0], IDS[1], IDS[3], IDS[4]])
def test_live_edit_on_a_shared_mocap_take(ext, scene, blender, live, edit, first, second):
    import blendutil as bu

    rigs.require_mocap()
    scene.render.fps = FPS
    obj = rigs.import_bvh("bandai_bow_normal_001.bvh")
    check_session(blender, bu, live, obj, edit, first, second)


def test_a_later_edit_reads_only_the_curves_it_wrote_to_record_their_fingerprint(ext, scene, blender, monkeypatch):
    """Keeping the original is cheap after the first edit: the fingerprint taken before the write is reused for the
    curves the edit did not write, and the recorded fingerprint is still that of every key."""
    import blendutil as bu

    fa = ext.operators.fcurve_adapter
    obj = arm_rig(bu)
    for pb in obj.pose.bones:
        rigs.compat().select_pose_bone(pb, True)
    call_op(blender, obj, "amplitude", factor=1.3)  # the first edit keeps the original
    for pb in obj.pose.bones:
        rigs.compat().select_pose_bone(pb, pb.name == "upper_arm.L")
    reads = []
    real = fa._all_keys
    monkeypatch.setattr(ext.operators.fcurve_keys, "_all_keys",
                        lambda fc: reads.append((fc.data_path, fc.array_index)) or real(fc))
    blender.context.view_layer.objects.active = obj
    with blender.context.temp_override(object=obj, active_object=obj,
                                       selected_pose_bones=[obj.pose.bones["upper_arm.L"]]):
        assert blender.ops.aesthetic.amplitude(factor=1.5) == {"FINISHED"}
    n_curves = len(bu.channelbag(obj).fcurves)
    arm = [r for r in reads if '"upper_arm.L"' in r[0]]
    assert len(reads) == n_curves + 4 and len(arm) == 8, reads  # every curve once before the write, 4 again after
    monkeypatch.setattr(ext.operators.fcurve_keys, "_all_keys", real)
    action = obj.animation_data.action
    entry = action["aesthetic_originals"][str(obj.animation_data.action_slot.handle)]
    assert entry["fingerprint"] == fa.fingerprint(bu.channelbag(obj)) and entry["hand_edited"] == 0


def test_the_fingerprint_keeps_a_bounded_copy_of_the_keys(ext, scene, blender, monkeypatch):
    import blendutil as bu

    fa = ext.operators.fcurve_adapter
    obj = arm_rig(bu)
    cb = bu.channelbag(obj)
    kept: dict = {}
    digest = fa.fingerprint(cb, keep=kept)
    assert len(kept) == len(cb.fcurves)
    monkeypatch.setattr(ext.operators.fcurve_keys, "_KEEP_BYTES", 1)  # one curve's arrays, then no more
    bounded: dict = {}
    assert fa.fingerprint(cb, keep=bounded) == digest and len(bounded) == 1
    assert fa.fingerprint(cb, known=bounded, stale=set()) == digest


@pytest.mark.parametrize("contacts", [False, True])
def test_keep_contacts_reaches_the_live_edit_as_it_reaches_the_operator(ext, scene, blender, live, contacts):
    """Found by a fresh user: a live session built its run options itself and dropped Keep Contacts, so
    `contacts=False` still held the feet. Both now gather them in one place."""
    import blendutil as bu

    rigs.require_mocap()
    scene.render.fps = FPS
    obj = rigs.import_bvh("bandai_walk_normal_002.bvh")
    before = keys(bu, obj)
    session = live.LiveEdit(obj, "amplitude", factor=1.5, only_selected=False, contacts=contacts)
    session.update(factor=1.5)
    ours = keys(bu, obj)
    session.cancel()
    assert bu.differences(before, keys(bu, obj)) == []
    call_op(blender, obj, "amplitude", factor=1.5, contacts=contacts)
    assert bu.differences(ours, keys(bu, obj)) == []
    other = obj.animation_data.action.copy()  # the other switch setting gives other keys: the switch is live
    ext.operators.originals.restore(obj)
    call_op(blender, obj, "amplitude", factor=1.5, contacts=not contacts)
    assert bu.differences(bu.snapshot(other), bu.snapshot(obj.animation_data.action), ignore_props=True)


# -- what a fresh user did to a session (each failed before its fix) ---------------------------------------------
def _set_key(obj, path, index, key, value):
    fc = next(f for f in obj.animation_data.action.layers[0].strips[0].channelbag(
        obj.animation_data.action_slot).fcurves if f.data_path == path and f.array_index == index)
    fc.keyframe_points[key].co.y = value
    return fc


def test_undo_while_a_session_is_open_ends_it_cleanly(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    blender.ops.ed.undo_push(message="rig")
    session = live.LiveEdit(obj, "amplitude", only_selected=False, factor=1.3)
    blender.ops.ed.undo_push(message="during")
    blender.ops.ed.undo()  # the data the session holds is replaced
    with pytest.raises(RuntimeError, match="undo, file reload"):
        session.update(factor=1.5)
    with pytest.raises(RuntimeError):
        session.cancel()  # over: it never touches the replaced data (this crashed Blender before)
    assert blender.data.objects["Arms"].animation_data.action.name == "Gesture"


def test_cancel_after_the_rig_changed_action_works_on_the_sessions_own_action(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    gesture = obj.animation_data.action
    other = gesture.copy()
    other.name = "Other"
    obj.animation_data.action = other
    call_op(blender, obj, "amplitude", factor=1.3)  # Other now has its own kept original
    other_props = props(other)
    obj.animation_data.action = gesture
    obj.animation_data.action_slot = gesture.slots[0]
    before, before_props = keys(bu, obj), props(gesture)
    session = live.LiveEdit(obj, "amplitude", only_selected=False, factor=1.5)
    obj.animation_data.action = other
    with pytest.raises(RuntimeError, match="no longer has action 'Gesture'"):
        session.update(factor=1.2)
    session.cancel()
    assert props(other) == other_props and "Other [original]" in blender.data.actions
    assert "Gesture [original]" not in blender.data.actions
    obj.animation_data.action = gesture
    obj.animation_data.action_slot = gesture.slots[0]
    assert same(bu, before, keys(bu, obj)) == [] and props(gesture) == before_props


def test_cancel_after_leaving_tweak_mode_puts_the_strip_action_back(ext, scene, blender, live):
    import blendutil as bu
    from test_operator_options import to_strip, tweak

    obj = arm_rig(bu)
    action = obj.animation_data.action
    strip = to_strip(bu, obj)
    tweak(obj, strip)
    before = bu.snapshot(action)
    session = live.LiveEdit(obj, "amplitude", only_selected=False, factor=1.5)
    obj.animation_data.use_tweak_mode = False
    session.cancel()
    assert session.finished
    assert bu.differences(before, bu.snapshot(action)) == []
    assert [a.name for a in blender.data.actions] == ["Gesture"]


def test_keys_changed_by_hand_during_a_session_are_never_lost_without_a_word(ext, scene, blender, live):
    import blendutil as bu

    path = 'pose.bones["forearm.L"].rotation_euler'
    for end in ("cancel", "confirm"):
        blender.ops.wm.read_homefile(use_empty=True)
        obj = arm_rig(bu)
        session = live.LiveEdit(obj, "amplitude", only_selected=False, factor=1.3)
        fc = _set_key(obj, path, 0, 3, 1.0392)
        by_hand = keys(bu, obj)
        with pytest.raises(RuntimeError, match="changed outside the live edit"):
            session.update(factor=1.5)
        assert same(bu, by_hand, keys(bu, obj)) == []  # refused: nothing changed
        if end == "cancel":
            session.cancel()
            kept = blender.data.actions.get("Gesture [hand edits]")
            assert kept is not None and kept.use_fake_user and any("hand edits" in n for n in session.notes)
            assert same(bu, by_hand, {k: v for k, v in bu.snapshot(kept).items() if k != "__props__"}) == []
        else:
            session.confirm(undo_push=False)
            assert fc.keyframe_points[3].co.y == pytest.approx(1.0392)
            assert any("changed by hand" in n for n in session.notes)


def test_hand_edits_a_confirm_keeps_stay_hand_edits_for_the_stack_and_restore(ext, scene, blender, live):
    """A key changed by hand during a session and kept by confirm is not taken for the edit's own: the edit stack
    refuses to run over it (keep it as the new original, or apply the stack), and Restore Original keeps a copy."""
    import blendutil as bu

    stack = ext.operators.stack
    obj = arm_rig(bu)
    path = 'pose.bones["forearm.L"].rotation_euler'
    session = live.LiveEdit(obj, "amplitude", only_selected=False, factor=1.3)
    fc = _set_key(obj, path, 0, 3, 1.0392)
    session.confirm(undo_push=False)
    assert any("as hand edits" in n for n in session.notes)
    action, slot = obj.animation_data.action, obj.animation_data.action_slot
    own = stack.stack_of(action, slot)
    assert stack.hand_edited(obj, own)
    blender.context.view_layer.objects.active = obj
    own.entries[0].enabled = False  # a stack change: refused, the keys stay as they are
    assert "changed by hand" in own.message
    assert own.entries[0].enabled and fc.keyframe_points[3].co.y == pytest.approx(1.0392)
    by_hand = keys(bu, obj)
    with blender.context.temp_override(object=obj, active_object=obj):
        assert blender.ops.aesthetic.restore_original() == {'FINISHED'}
    kept = next(a for a in blender.data.actions if a.name.endswith("[before restore]"))
    assert same(bu, by_hand, {k: v for k, v in bu.snapshot(kept).items() if k != "__props__"}) == []


def test_cancel_leaves_no_hand_edits_copy_of_keys_it_puts_back(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    call_op(blender, obj, "amplitude", factor=1.3)
    _set_key(obj, 'pose.bones["hips"].location', 0, 2, 0.05)  # a hand edit after the edit, before any session
    names = sorted(a.name for a in blender.data.actions)
    for _ in range(3):
        session = live.LiveEdit(obj, "succession", only_selected=False, offset=0.2)
        session.cancel()
        assert sorted(a.name for a in blender.data.actions) == names
    session = live.LiveEdit(obj, "succession", only_selected=False, offset=0.2)
    session.confirm(undo_push=False)  # the operator's note about the hand edits reaches the session's notes
    assert "Gesture [hand edits]" in blender.data.actions
    assert any("changed by hand since the last aesthetic edit" in n for n in session.notes)


def test_a_failed_read_again_leaves_the_last_good_keys(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    cb = bu.channelbag(obj)
    ghost = cb.fcurves.new('pose.bones["NoSuchBone"].location', index=0)
    ghost.keyframe_points.insert(1, 0.0)
    session = live.LiveEdit(obj, "amplitude", skip_unusable=True, only_selected=False, factor=1.3)
    good = keys(bu, obj)
    with pytest.raises(ValueError, match="NoSuchBone"):
        session.update(skip_unusable=False)
    assert same(bu, good, keys(bu, obj)) == [] and session.properties["skip_unusable"] is True
    session.confirm(undo_push=False)
    assert "Gesture [original]" in blender.data.actions


def test_the_selection_is_taken_when_the_session_begins(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    compat = rigs.compat()
    for pb in obj.pose.bones:
        compat.select_pose_bone(pb, pb.name.endswith(".L"))
    session = live.LiveEdit(obj, "amplitude", factor=1.3)
    first = keys(bu, obj)
    for pb in obj.pose.bones:
        compat.select_pose_bone(pb, pb.name == "hips")
    session.update(factor=1.6)
    session.update(factor=1.3)
    assert same(bu, first, keys(bu, obj)) == []  # still the left arm's bones
    session.cancel()


def test_huge_numbers_and_unknown_names_are_value_errors(ext, scene, blender, live):
    import blendutil as bu

    obj = arm_rig(bu)
    session = live.LiveEdit(obj, "succession", only_selected=False, offset=0.1)
    good = keys(bu, obj)
    with pytest.raises(ValueError, match="between"):
        session.update(offset=10 ** 400)
    with pytest.raises(ValueError, match="NoSuchBone"):
        session.update(root="NoSuchBone")
    assert same(bu, good, keys(bu, obj)) == []
    session.cancel()
    assert not session._memo  # what the engine kept is let go with the session


def test_a_rig_with_its_motion_in_strips_only_hears_how_to_edit_it(ext, scene, blender, live):
    import blendutil as bu
    from test_operator_options import to_strip

    obj = arm_rig(bu)
    to_strip(bu, obj)
    with pytest.raises(ext.operators.fcurve_adapter.MappingError, match="Tab"):
        live.LiveEdit(obj, "amplitude", only_selected=False, factor=1.3)
    empty = blender.data.objects.new("Empty", None)
    blender.context.scene.collection.objects.link(empty)
    with pytest.raises(ext.operators.fcurve_adapter.MappingError, match="'Empty' is an empty, not an armature"):
        live.LiveEdit(empty, "amplitude", only_selected=False)


def test_handles_types_and_interpolation_changed_by_hand_during_a_session_are_hand_edits(ext, scene, blender, live):
    """A key whose handles the user makes FREE and moves, or whose handle type changed by hand between two updates
    (the co unchanged) is a hand edit like a moved key: the next update refuses, naming the curve, and changes
    nothing; an interpolation, easing or key type is refused where the update rewrites the curve whole and left as
    set elsewhere; cancel keeps the hand-edited keys as a copy before putting the keys back."""
    import blendutil as bu
    from aesthetic_edits import rotations as rot

    obj = bu.make_rig("Free")
    bu.new_action(obj, "FreeAct")
    frames = np.array([1, 6, 12, 20, 26, 32, 40, 46, 52, 60], float)
    rng = np.random.default_rng(100)
    bu.key_bone(obj, "hips", frames, rot.quat_exp(rng.normal(0, 0.5, (len(frames), 3))), interpolation=2,
                handle_type=4)
    before = bu.snapshot(obj.animation_data.action)
    curves = {f.array_index: f for f in bu.channelbag(obj).fcurves}

    def free(key):
        key.handle_left_type = key.handle_right_type = 'FREE'
        key.handle_left = (key.co[0] - 2.0, key.co[1] + 0.3)

    def vector(key):
        key.handle_right_type = 'VECTOR'

    def constant(key):
        key.interpolation = 'CONSTANT'

    def easing(key):
        key.easing = 'EASE_IN'

    def breakdown(key):
        key.type = 'BREAKDOWN'

    # handle types (what the write's handles depend on) everywhere; interpolation and easing where keys are added
    # or removed (a succession's retimed curves are rewritten whole); elsewhere the update leaves them as they are
    cases = [(1, free, True), (2, vector, True), (3, constant, False), (0, easing, False), (2, breakdown, False)]
    for index, change, refused in cases:
        session = live.LiveEdit(obj, "amplitude", factor=1.3, only_selected=False)
        values = dict(factor=1.6)
        fc = curves[index]
        change(fc.keyframe_points[4])
        edited = bu.snapshot(obj.animation_data.action)
        key = fc.keyframe_points[4]
        kept = (key.interpolation, key.easing, key.type)
        if refused:
            with pytest.raises(RuntimeError, match=r"hips.*changed outside the live edit"):
                session.update(**values)
            assert bu.differences(edited, bu.snapshot(obj.animation_data.action)) == [], "the refusal writes nothing"
        else:
            session.update(**values)
            key = fc.keyframe_points[4]
            assert (key.interpolation, key.easing, key.type) == kept, "the update leaves the hand edit as it is"
        session.cancel()
        copy = blender.data.actions.get("FreeAct [hand edits]")
        assert copy is not None, f"{change.__name__}: the hand edit is kept as a copy"
        assert any("kept" in note and "hand edits" in note for note in session.notes)
        blender.data.actions.remove(copy)
        assert bu.differences(before, bu.snapshot(obj.animation_data.action), ignore_props=True) == []
    # a succession that splits shared keys rewrites its curves whole: interpolation and easing are refused there
    from test_keeping_work import no_holds

    wave = no_holds(bu)
    path = 'pose.bones["forearm.R"].rotation_quaternion'
    for change in (constant, easing, breakdown):
        session = live.LiveEdit(wave, "succession", offsets="0.05, 0.15, 0.1", only_selected=False)
        track = next(t for t in session._mapping.representation.tracks if t.dof.data_path == path)
        assert len(track.times) != len(track._original[0]), "the succession split the curve's keys"
        fc = next(f for f in bu.channelbag(wave).fcurves if f.data_path == path and f.array_index == 1)
        key = next(k for k in fc.keyframe_points if k.interpolation == 'BEZIER' and k.easing == 'AUTO' and
                   k.type == 'KEYFRAME')
        change(key)
        with pytest.raises(RuntimeError, match=r"forearm\.R.*changed outside the live edit"):
            session.update(offsets="0.1, 0.2, 0.05")
        session.cancel()
        blender.data.actions.remove(blender.data.actions["Wave [hand edits]"])
    # a moved handle of a free (or aligned) key whose type stays: its handles are compared too
    fc = curves[1]
    key = fc.keyframe_points[2]
    key.handle_left_type = key.handle_right_type = 'ALIGNED'
    session = live.LiveEdit(obj, "amplitude", factor=1.3, only_selected=False)
    key = fc.keyframe_points[2]
    key.handle_right = (key.handle_right[0] + 0.5, key.handle_right[1] + 0.2)
    with pytest.raises(RuntimeError, match="changed outside the live edit"):
        session.update(factor=1.6)
    session.cancel()
