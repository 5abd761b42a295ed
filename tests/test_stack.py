# SPDX-License-Identifier: GPL-3.0-or-later
"""The non-destructive edit stack (issue 10, sections 2 and 4) in real Blender: every edit is recorded (operators,
live edits), re-editing an entry equals the edit applied on the original, toggling every entry off gives the
original bit for bit, Revert is exact, the stack survives save/reload, undo/redo and action copies, hand edits are
never lost, presets round-trip to disk and apply to a second rig, and the stack's operators poll sensibly."""

from __future__ import annotations

import importlib

import pytest

from test_edits_blender import rigify, rigify_file  # noqa: F401  (the module's generated Rigify rig)
from test_keeping_work import hand_edit, two_slot_rigs
from test_operators import call, keyed


@pytest.fixture
def bu(scene):
    import blendutil

    return blendutil


@pytest.fixture
def st(ext):
    return importlib.import_module(ext.__name__ + ".operators.stack")


def stack(obj):
    ad = obj.animation_data
    return next(s for s in ad.action.aesthetic_stack.stacks if s.slot_handle == ad.action_slot_handle)


def op(bpy, idname, obj, *args, **props):
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        return getattr(bpy.ops.aesthetic, idname)(*args, **props)


def fresh(bu, name="Rig"):
    """A keyed rig, and a snapshot of its keys before any edit."""
    obj = keyed(bu, name)
    return obj, bu.snapshot(obj.animation_data.action)


def same(bu, a, b) -> list[str]:
    return bu.differences(a, b, ignore_props=True)


# -- recording ---------------------------------------------------------------------------------------------------
def test_every_edit_is_recorded_as_an_entry_in_stage_order(ext, bu, blender, st):
    obj, _ = fresh(bu)
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    assert call(blender, "amplitude", obj, ["spine", "forearm.L"], factor=1.5) == {"FINISHED"}
    s = stack(obj)
    assert [e.edit for e in s.entries] == ["amplitude", "succession"], "amplitude's stage comes before succession"
    assert s.entries[0].amplitude.factor == pytest.approx(1.5) and s.entries[1].succession.offset == \
        pytest.approx(0.2)
    assert st.bones_of(s.entries[0]) == {"spine", "forearm.L"} and st.bones_of(s.entries[1]) is None
    assert s.base == s.original == blender.data.actions["Wave [original]"] and s.base.use_fake_user


def test_an_edit_at_the_end_of_the_stack_gives_the_operators_keys(ext, bu, blender, st):
    a, _ = fresh(bu, "A")
    b, _ = fresh(bu, "B")
    for obj in (a, b):
        assert call(blender, "amplitude", obj, only_selected=False, factor=1.4) == {"FINISHED"}
    a.animation_data.action.aesthetic_stack.stacks.clear()  # b records, a runs the same operators with no stack
    for obj in (a, b):
        assert call(blender, "succession", obj, only_selected=False, offset=0.15) == {"FINISHED"}
        obj.animation_data.action.aesthetic_stack.stacks.clear() if obj is a else None
    assert same(bu, bu.snapshot(a.animation_data.action), bu.snapshot(b.animation_data.action)) == []


def test_a_stage_out_of_order_recomputes_as_the_operators_in_stage_order(ext, bu, blender, st):
    a, _ = fresh(bu, "A")
    b, _ = fresh(bu, "B")
    assert call(blender, "succession", a, only_selected=False, offset=0.2) == {"FINISHED"}
    assert call(blender, "amplitude", a, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "amplitude", b, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "succession", b, only_selected=False, offset=0.2) == {"FINISHED"}
    assert same(bu, bu.snapshot(a.animation_data.action), bu.snapshot(b.animation_data.action)) == []


def test_each_slot_of_one_action_has_its_own_stack(ext, bu, blender, st):
    obj, other = two_slot_rigs(bu, blender)
    act = obj.animation_data.action
    before = bu.snapshot(act)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "succession", other, only_selected=False, offset=0.2) == {"FINISHED"}
    assert len(act.aesthetic_stack.stacks) == 2
    assert [e.edit for e in stack(obj).entries] == ["amplitude"] and [e.edit for e in stack(other).entries] == [
        "succession"]
    other_edited = {k: v for k, v in bu.snapshot(act).items() if isinstance(k, tuple) and k[0] ==
                    other.animation_data.action_slot_handle}
    blender.context.view_layer.objects.active = obj
    stack(obj).entries[0].enabled = False
    now = bu.snapshot(act)
    mine = obj.animation_data.action_slot_handle
    assert bu.differences({k: v for k, v in before.items() if isinstance(k, tuple) and k[0] == mine},
                          {k: v for k, v in now.items() if isinstance(k, tuple) and k[0] == mine}) == []
    assert bu.differences(other_edited, {k: v for k, v in now.items() if isinstance(k, tuple) and k[0] !=
                                         mine}) == [], "the other slot's keys are left alone"


def test_a_multi_rig_edit_records_an_entry_on_each_rig(ext, bu, blender, st):
    from test_operator_options import call_rigs

    a, b = keyed(bu, "M1"), keyed(bu, "M2")
    assert call_rigs(blender, "amplitude", a, [(a, ["spine"]), (b, ["upper_arm.L", "forearm.L"])],
                     factor=1.5) == {"FINISHED"}
    assert st.bones_of(stack(a).entries[0]) == {"spine"}
    assert st.bones_of(stack(b).entries[0]) == {"upper_arm.L", "forearm.L"}


def test_a_live_edit_confirm_is_recorded_like_the_operator(ext, bu, blender, st):
    live = importlib.import_module(ext.__name__ + ".operators.live")
    obj, _ = fresh(bu)
    session = live.LiveEdit(obj, "amplitude", factor=1.2, only_selected=False)
    session.update(factor=1.7)
    session.confirm(undo_push=False)
    s = stack(obj)
    assert [e.edit for e in s.entries] == ["amplitude"] and s.entries[0].amplitude.factor == pytest.approx(1.7)
    assert not st.hand_edited(obj, s), "the stack's fingerprint is that of the keys the live edit left"
    cancelled = live.LiveEdit(obj, "succession", offset=0.3, only_selected=False)
    cancelled.cancel()
    assert len(stack(obj).entries) == 1, "a cancelled live edit records nothing"


def test_a_neutral_edit_on_an_unedited_action_keeps_nothing(ext, bu, blender, st):
    obj, before = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.0) == {"FINISHED"}
    assert len(obj.animation_data.action.aesthetic_stack.stacks) == 0
    assert list(blender.data.actions.keys()) == ["Wave"]


# -- re-edit, toggle, reorder, remove, duplicate ----------------------------------------------------------------
def test_reediting_an_entry_gives_the_edit_applied_on_the_original(ext, bu, blender, st):
    a, _ = fresh(bu, "A")
    b, _ = fresh(bu, "B")
    assert call(blender, "amplitude", a, only_selected=False, factor=1.3) == {"FINISHED"}
    assert call(blender, "succession", a, only_selected=False, offset=0.1) == {"FINISHED"}
    blender.context.view_layer.objects.active = a
    stack(a).entries[0].amplitude.factor = 0.6  # the panel's slider: recomputed from the original
    stack(a).entries[1].succession.offset = 0.25
    assert not stack(a).message
    assert call(blender, "amplitude", b, only_selected=False, factor=0.6) == {"FINISHED"}
    assert call(blender, "succession", b, only_selected=False, offset=0.25) == {"FINISHED"}
    assert same(bu, bu.snapshot(a.animation_data.action), bu.snapshot(b.animation_data.action)) == []


def test_toggling_every_entry_off_gives_the_original_bit_for_bit(ext, bu, blender, st):
    obj, before = fresh(bu)
    assert call(blender, "tension", obj, only_selected=False, value=0.9) == {"FINISHED"}
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    act = obj.animation_data.action
    assert same(bu, before, bu.snapshot(act)) != []
    for entry in stack(obj).entries:
        entry.enabled = False
    assert same(bu, before, bu.snapshot(act)) == []
    assert "aesthetic_tension" not in act, "the original's tension (none) is back too"
    stack(obj).entries[1].enabled = True
    b, _ = fresh(bu, "B")
    assert call(blender, "amplitude", b, only_selected=False, factor=1.5) == {"FINISHED"}
    assert same(bu, bu.snapshot(act), bu.snapshot(b.animation_data.action)) == []


def test_move_remove_duplicate_recompute_from_the_original(ext, bu, blender, st):
    a, before = fresh(bu, "A")
    b, _ = fresh(bu, "B")
    assert call(blender, "amplitude", a, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "succession", a, only_selected=False, offset=0.2) == {"FINISHED"}
    s = stack(a)
    s.active = 1
    assert op(blender, "stack_move", a, direction='UP') == {"FINISHED"}
    assert [e.edit for e in stack(a).entries] == ["succession", "amplitude"] and stack(a).user_ordered
    assert call(blender, "succession", b, only_selected=False, offset=0.2) == {"FINISHED"}
    assert call(blender, "amplitude", b, only_selected=False, factor=1.5) == {"FINISHED"}
    assert [e.edit for e in stack(b).entries] == ["amplitude", "succession"]  # stage order puts it first
    stack(b).active = 1
    assert op(blender, "stack_move", b, direction='UP') == {"FINISHED"}
    assert same(bu, bu.snapshot(a.animation_data.action), bu.snapshot(b.animation_data.action)) == []
    assert call(blender, "tension", a, only_selected=False, value=0.3) == {"FINISHED"}
    assert stack(a).entries[-1].edit == "tension", "after the user ordered the stack, new edits go last"
    stack(a).active = 0
    assert op(blender, "stack_duplicate", a) == {"FINISHED"}
    assert [e.edit for e in stack(a).entries] == ["succession", "succession", "amplitude", "tension"]
    for _ in range(4):
        stack(a).active = 0
        assert op(blender, "stack_remove", a) == {"FINISHED"}
    assert len(stack(a).entries) == 0
    assert same(bu, before, bu.snapshot(a.animation_data.action)) == []


def test_add_entry_starts_neutral_and_its_slider_edits(ext, bu, blender, st):
    a, before = fresh(bu, "A")
    b, _ = fresh(bu, "B")
    for bone in a.pose.bones:
        bu.compat.select_pose_bone(bone, False)
    assert op(blender, "stack_add", a, edit='AMPLITUDE'.lower()) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(a.animation_data.action)) == [], "an added entry starts at its defaults"
    stack(a).entries[0].amplitude.factor = 1.4
    assert call(blender, "amplitude", b, only_selected=False, factor=1.4) == {"FINISHED"}
    assert same(bu, bu.snapshot(a.animation_data.action), bu.snapshot(b.animation_data.action)) == []


# -- apply and revert ----------------------------------------------------------------------------------------------
def test_revert_is_bit_identical_and_clears_the_stack(ext, bu, blender, st):
    obj, before = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    assert op(blender, "restore_original", obj) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(obj.animation_data.action)) == []
    assert len(obj.animation_data.action.aesthetic_stack.stacks) == 0
    assert "Wave [original]" not in blender.data.actions


def test_apply_bakes_the_keys_and_clears_the_stack(ext, bu, blender, st):
    obj, before = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    edited = bu.snapshot(obj.animation_data.action)
    assert op(blender, "stack_apply", obj) == {"FINISHED"}
    act = obj.animation_data.action
    assert len(act.aesthetic_stack.stacks) == 0 and "Applied" in act.aesthetic_stack.outcome
    assert same(bu, edited, bu.snapshot(act)) == []
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    s = stack(obj)
    assert s.base != s.original and len(s.entries) == 1, "the applied keys are the new stack's base"
    s.entries[0].enabled = False
    assert same(bu, edited, bu.snapshot(act)) == []
    assert op(blender, "restore_original", obj) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(act)) == [], "Revert still goes back to the original"


# -- save and reload, undo and redo, copies ---------------------------------------------------------------------
def test_the_stack_survives_save_and_reload(ext, bu, blender, st, tmp_path):
    obj, before = fresh(bu)
    assert call(blender, "amplitude", obj, ["spine"], factor=1.5) == {"FINISHED"}
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    edited = bu.snapshot(obj.animation_data.action)
    path = tmp_path / "stack.blend"
    blender.ops.wm.save_as_mainfile(filepath=str(path))
    blender.ops.wm.open_mainfile(filepath=str(path))
    obj = blender.data.objects["Rig"]
    s = stack(obj)
    assert [e.edit for e in s.entries] == ["amplitude", "succession"] and st.bones_of(s.entries[0]) == {"spine"}
    assert s.base == blender.data.actions["Wave [original]"] and not st.hand_edited(obj, s)
    assert same(bu, edited, bu.snapshot(obj.animation_data.action)) == []
    blender.context.view_layer.objects.active = obj
    s.entries[1].enabled = False
    b, _ = fresh(bu, "B")
    assert call(blender, "amplitude", b, ["spine"], factor=1.5) == {"FINISHED"}
    assert same(bu, bu.snapshot(obj.animation_data.action), bu.snapshot(b.animation_data.action)) == []
    assert op(blender, "restore_original", obj) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(obj.animation_data.action)) == []


def test_undo_and_redo_keep_the_stack_and_the_keys_together(ext, bu, blender, st):
    obj, _ = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    one = bu.snapshot(obj.animation_data.action)
    blender.ops.ed.undo_push(message="one edit")
    with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        assert blender.ops.aesthetic.succession('EXEC_DEFAULT', True, only_selected=False, offset=0.2) == \
            {"FINISHED"}
    two = bu.snapshot(obj.animation_data.action)
    blender.ops.ed.undo()
    obj = blender.data.objects["Rig"]
    assert [e.edit for e in stack(obj).entries] == ["amplitude"]
    assert same(bu, one, bu.snapshot(obj.animation_data.action)) == [] and not st.hand_edited(obj, stack(obj))
    blender.ops.ed.redo()
    obj = blender.data.objects["Rig"]
    assert [e.edit for e in stack(obj).entries] == ["amplitude", "succession"]
    assert same(bu, two, bu.snapshot(obj.animation_data.action)) == [] and not st.hand_edited(obj, stack(obj))
    blender.ops.ed.undo_push(message="two edits")
    blender.context.view_layer.objects.active = obj
    stack(obj).entries[0].amplitude.factor = 0.5  # a slider in the panel (its change is one undo step)
    blender.ops.ed.undo_push(message="slider")
    assert same(bu, two, bu.snapshot(obj.animation_data.action)) != []
    blender.ops.ed.undo()
    obj = blender.data.objects["Rig"]
    assert stack(obj).entries[0].amplitude.factor == pytest.approx(1.5)
    assert same(bu, two, bu.snapshot(obj.animation_data.action)) == [] and not st.hand_edited(obj, stack(obj))


def test_a_copied_action_gets_its_own_stack_and_original(ext, bu, blender, st):
    a, before = fresh(bu, "A")
    assert call(blender, "amplitude", a, only_selected=False, factor=1.5) == {"FINISHED"}
    source = a.animation_data.action
    edited = bu.snapshot(source)
    b = bu.make_rig("B")
    b.animation_data_create()
    b.animation_data.action = copy = source.copy()
    b.animation_data.action_slot = copy.slots[0]
    assert len(copy.aesthetic_stack.stacks) == 1 and not st.is_own(copy, copy.aesthetic_stack.stacks[0])
    blender.context.view_layer.objects.active = b
    stack(b).entries[0].amplitude.factor = 0.5
    mine = stack(b)
    assert st.is_own(copy, mine) and mine.original != stack(a).original
    assert mine.original.name == f"{copy.name} [original]" and mine.original.use_fake_user
    assert same(bu, edited, bu.snapshot(source)) == [], "the source's keys are untouched"
    assert stack(a).entries[0].amplitude.factor == pytest.approx(1.5)
    assert same(bu, before, bu.snapshot(mine.original)) == []
    assert op(blender, "restore_original", b) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(copy)) == [] and same(bu, edited, bu.snapshot(source)) == []
    assert st.is_own(source, stack(a)) and stack(a).original.name == "Wave [original]"


# -- hand edits ----------------------------------------------------------------------------------------------------
def test_hand_edits_refuse_a_recompute_and_keep_the_keys(ext, bu, blender, st):
    obj, _ = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    hand_edit(bu, obj)
    by_hand = bu.snapshot(obj.animation_data.action)
    blender.context.view_layer.objects.active = obj
    assert st.hand_edited(obj, stack(obj))
    stack(obj).entries[0].amplitude.factor = 0.7
    assert "changed by hand" in stack(obj).message
    assert same(bu, by_hand, bu.snapshot(obj.animation_data.action)) == []
    with pytest.raises(RuntimeError, match="changed by hand"):
        op(blender, "stack_remove", obj)
    assert same(bu, by_hand, bu.snapshot(obj.animation_data.action)) == []


def test_keep_my_edits_as_the_new_original_runs_the_stack_on_top(ext, bu, blender, st):
    obj, before = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    hand_edit(bu, obj)
    by_hand = bu.snapshot(obj.animation_data.action)
    assert op(blender, "stack_resolve", obj, resolution='KEEP') == {"FINISHED"}
    act = obj.animation_data.action
    assert "new original" in act.aesthetic_stack.outcome
    previous = blender.data.actions["Wave [previous original]"]
    assert previous.use_fake_user and same(bu, before, bu.snapshot(previous)) == [], "the old original is kept"
    s = stack(obj)
    assert same(bu, by_hand, bu.snapshot(s.original)) == [] and s.base == s.original
    b = bu.make_rig("B")
    b.animation_data_create()
    b.animation_data.action = ext.operators.originals.plain_copy(s.original, "Hand")
    b.animation_data.action_slot = b.animation_data.action.slots[0]
    assert call(blender, "amplitude", b, only_selected=False, factor=1.5) == {"FINISHED"}
    assert same(bu, bu.snapshot(act), bu.snapshot(b.animation_data.action)) == [], "the stack ran on the hand edits"
    blender.context.view_layer.objects.active = obj
    s.entries[0].enabled = False
    assert same(bu, by_hand, bu.snapshot(act)) == [], "the stack runs on the hand-edited keys"
    s.entries[0].enabled = True
    assert not st.hand_edited(obj, s)
    assert op(blender, "restore_original", obj) == {"FINISHED"}
    assert same(bu, by_hand, bu.snapshot(act)) == [], "Revert goes to the new original"


def test_apply_the_stack_and_keep_editing_keeps_the_hand_edits(ext, bu, blender, st):
    obj, before = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    hand_edit(bu, obj)
    by_hand = bu.snapshot(obj.animation_data.action)
    assert op(blender, "stack_resolve", obj, resolution='APPLY') == {"FINISHED"}
    act = obj.animation_data.action
    assert len(act.aesthetic_stack.stacks) == 0 and "hand edits included" in act.aesthetic_stack.outcome
    assert same(bu, by_hand, bu.snapshot(act)) == []
    assert op(blender, "restore_original", obj) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(act)) == []


def test_an_edit_after_hand_edits_bakes_the_stack_with_them_and_says_so(ext, bu, blender, st, capfd):
    obj, before = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    hand_edit(bu, obj)
    by_hand = bu.snapshot(obj.animation_data.action)
    capfd.readouterr()
    assert call(blender, "tension", obj, only_selected=False, value=0.8) == {"FINISHED"}
    assert "the edit stack was applied with your hand edits" in capfd.readouterr().out
    s = stack(obj)
    assert [e.edit for e in s.entries] == ["tension"], "the stage order would have put it first: not after a bake"
    assert same(bu, by_hand, bu.snapshot(s.base)) == [] and s.base != s.original
    s.entries[0].enabled = False
    assert same(bu, by_hand, bu.snapshot(obj.animation_data.action)) == []
    assert op(blender, "restore_original", obj) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(obj.animation_data.action)) == []


# -- files of the release before the stack -------------------------------------------------------------------------
def test_a_file_from_before_the_stack_keeps_its_edits_and_its_original(ext, bu, blender, st, tmp_path):
    obj, before = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    act = obj.animation_data.action
    act.aesthetic_stack.stacks.clear()  # what the release before the stack stored: ID properties only
    assert "aesthetic_originals" in act and "aesthetic_structure" in act
    old = bu.snapshot(act)
    path = tmp_path / "old.blend"
    blender.ops.wm.save_as_mainfile(filepath=str(path))
    blender.ops.wm.open_mainfile(filepath=str(path))
    obj = blender.data.objects["Rig"]
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    s = stack(obj)
    assert s.original == blender.data.actions["Wave [original]"]
    assert s.base.name == "Wave [before the stack]" and same(bu, old, bu.snapshot(s.base)) == []
    s.entries[0].enabled = False
    assert same(bu, old, bu.snapshot(obj.animation_data.action)) == [], "the old edits stay, baked, under the stack"
    assert op(blender, "restore_original", obj) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(obj.animation_data.action)) == []


# -- presets -------------------------------------------------------------------------------------------------------
@pytest.fixture
def presets(ext):
    ops = importlib.import_module(ext.__name__ + ".operators.stack_ops")
    yield ops
    for path in ops.preset_folder().glob("*.json"):
        path.unlink()


def test_presets_round_trip_to_disk(ext, bu, blender, st, presets):
    obj, _ = fresh(bu)
    assert call(blender, "amplitude", obj, ["spine", "forearm.L"], factor=1.5, target="Wave_0") == {"FINISHED"}
    assert call(blender, "succession", obj, only_selected=False, offset=0.2, direction='REVERSE') == {"FINISHED"}
    stack(obj).entries[1].enabled = False
    assert op(blender, "stack_preset_save", obj, name="Shy Bob", with_bones=True) == {"FINISHED"}
    path = presets.preset_folder() / "Shy Bob.json"
    assert path.is_file() and presets.preset_names() == ["Shy Bob"]
    assert str(path).startswith(blender.utils.extension_path_user(ext.__name__)), "in the extension's user folder"
    entries = ext.aesthetic_edits.script.loads(path.read_text(), ext.operators.scripts.vocabulary())
    assert [(e.edit, e.target, e.bones, e.enabled) for e in entries] == [
        ("amplitude", "0", ["forearm.L", "spine"], True), ("succession", "", None, False)]
    assert entries[0].properties["factor"] == pytest.approx(1.5) and entries[1].properties["direction"] == 'REVERSE'
    with pytest.raises(RuntimeError, match="exists already"):
        op(blender, "stack_preset_save", obj, name="Shy Bob")
    for bad in ("../up", "a/b", "", " lead", "c:\\x"):
        with pytest.raises(RuntimeError, match="no path separators"):
            op(blender, "stack_preset_save", obj, name=bad)
    assert op(blender, "stack_preset_save", obj, name="No Bones", with_bones=False) == {"FINISHED"}
    assert "bones" not in json_edits(presets, "No Bones")[0], "every bone: no bones key"
    assert op(blender, "stack_preset_delete", obj, name="Shy Bob") == {"FINISHED"}
    assert presets.preset_names() == ["No Bones"]


def json_edits(presets, name):
    import json

    data = json.loads((presets.preset_folder() / f"{name}.json").read_text())
    assert data["version"] == 1, "a preset is an edit script"
    return data["edit"]


def test_a_preset_maps_bones_by_name_and_says_what_is_missing(ext, bu, blender, st, presets, capfd):
    path = presets.preset_folder() / "Arms.json"
    script = ext.aesthetic_edits.script
    path.write_text(script.dumps([script.ScriptEntry("amplitude", "", ["spine", "Tail"], True, {"factor": 1.5}),
                                  script.ScriptEntry("succession", "", ["Tail"], True, {"offset": 0.2}),
                                  script.ScriptEntry("tension", "", [f"T{i}" for i in range(6)], True,
                                                     {"value": 0.9})]))
    a, _ = fresh(bu, "A")
    b, _ = fresh(bu, "B")
    capfd.readouterr()
    assert op(blender, "stack_preset_apply", a, name="Arms") == {"FINISHED"}
    out = capfd.readouterr().out
    assert "no bones Tail on 'A', edited the other 1" in out and "succession skipped: none of its bones" in out
    assert "tension skipped: none of its bones is on 'A' (T0, T1, T2, T3 and 2 more)" in out, out
    assert [e.edit for e in stack(a).entries] == ["amplitude"] and st.bones_of(stack(a).entries[0]) == {"spine"}
    assert call(blender, "amplitude", b, ["spine"], factor=1.5) == {"FINISHED"}
    assert same(bu, bu.snapshot(a.animation_data.action), bu.snapshot(b.animation_data.action)) == []
    path.write_text('{"format": "aesthetic-edits-script", "version": 9, "edits": []}')
    with pytest.raises(RuntimeError, match="version 9 is not supported"):
        op(blender, "stack_preset_apply", a, name="Arms")
    with pytest.raises(RuntimeError, match="No preset named 'Nope'"):
        op(blender, "stack_preset_apply", a, name="Nope")


def _preset_from(blender, obj, name, with_bones=False):
    assert op(blender, "stack_preset_save", obj, name=name, with_bones=with_bones) == {"FINISHED"}


def test_a_preset_applies_to_a_rigify_rig(ext, bu, blender, st, presets, rigify):
    from test_edits_blender import RIGIFY_FRAMES, RIGIFY_POSES, key_controls

    source, _ = fresh(bu, "Source")
    assert call(blender, "amplitude", source, only_selected=False, factor=1.4) == {"FINISHED"}
    assert call(blender, "succession", source, only_selected=False, offset=0.1) == {"FINISHED"}
    _preset_from(blender, source, "Style")
    rig = rigify
    blender.context.view_layer.objects.active = rig
    bu.new_action(rig, "Gesture")
    key_controls(bu, rig, RIGIFY_POSES, RIGIFY_FRAMES)
    before = bu.snapshot(rig.animation_data.action)
    assert op(blender, "stack_preset_apply", rig, name="Style") == {"FINISHED"}
    styled = bu.snapshot(rig.animation_data.action)
    assert [e.edit for e in stack(rig).entries] == ["amplitude", "succession"] and same(bu, before, styled) != []
    assert op(blender, "restore_original", rig) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(rig.animation_data.action)) == []
    assert call(blender, "amplitude", rig, only_selected=False, factor=1.4) == {"FINISHED"}
    assert call(blender, "succession", rig, only_selected=False, offset=0.1) == {"FINISHED"}
    assert same(bu, styled, bu.snapshot(rig.animation_data.action)) == []


def test_a_preset_from_one_bvh_take_applies_to_another(ext, bu, blender, st, presets):
    import rigs

    first = rigs.import_bvh("bandai_bye_normal_001.bvh")
    arm = [b.name for b in first.pose.bones if "Arm" in b.name or "Shoulder" in b.name][:4]
    assert arm, [b.name for b in first.pose.bones]
    assert call(blender, "amplitude", first, arm, factor=1.3) == {"FINISHED"}
    assert call(blender, "succession", first, only_selected=False, offset=0.05) == {"FINISHED"}
    _preset_from(blender, first, "Bye Style", with_bones=True)
    second = rigs.import_bvh("bandai_bow_normal_001.bvh")
    before = bu.snapshot(second.animation_data.action)
    assert op(blender, "stack_preset_apply", second, name="Bye Style") == {"FINISHED"}
    assert st.bones_of(stack(second).entries[0]) == set(arm)
    styled = bu.snapshot(second.animation_data.action)
    assert op(blender, "restore_original", second) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(second.animation_data.action)) == []
    assert call(blender, "amplitude", second, arm, factor=1.3) == {"FINISHED"}
    assert call(blender, "succession", second, only_selected=False, offset=0.05) == {"FINISHED"}
    assert same(bu, styled, bu.snapshot(second.animation_data.action)) == []


# -- polls -------------------------------------------------------------------------------------------------------
STACK_OPS = ("stack_add", "stack_remove", "stack_move", "stack_duplicate", "stack_apply", "stack_resolve",
             "stack_preset_save", "stack_preset_apply", "restore_original")


def polls(blender, obj):
    with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=[]):
        return {name: getattr(blender.ops.aesthetic, name).poll() for name in STACK_OPS}


def test_every_stack_button_polls_sensibly(ext, bu, blender, st, tmp_path):
    assert not any(polls(blender, None).values()), "no armature"
    bare = bu.make_rig("Bare")
    assert not any(polls(blender, bare).values()), "no action"
    obj, _ = fresh(bu)
    unedited = polls(blender, obj)
    assert {n for n, ok in unedited.items() if ok} == {"stack_add", "stack_preset_apply"}, unedited
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    assert all(polls(blender, obj).values())
    collection = blender.data.collections.new("Char")
    blender.context.scene.collection.children.link(collection)
    collection.objects.link(obj)
    path = tmp_path / "library.blend"
    blender.ops.wm.save_as_mainfile(filepath=str(path))
    blender.ops.wm.read_homefile(use_empty=True)
    with blender.data.libraries.load(str(path), link=True) as (src, dst):
        dst.actions = ["Wave"]
    rig = bu.make_rig("Local")
    rig.animation_data_create()
    rig.animation_data.action = dst.actions[0]
    rig.animation_data.action_slot = dst.actions[0].slots[0]
    assert dst.actions[0].library is not None and len(dst.actions[0].aesthetic_stack.stacks) == 1
    linked = polls(blender, rig)
    # a linked action's stack can be read (a preset saved from it), not changed
    assert {n for n, ok in linked.items() if ok} == {"stack_preset_save"}, linked


# -- the panel -----------------------------------------------------------------------------------------------------
class Layout:
    """A stand-in for a UILayout that records what is drawn."""

    def __init__(self, log):
        self.__dict__["log"] = log

    def __getattr__(self, name):
        def draw(*args, **kw):
            self.log.append((name, args, kw))
            return Layout(self.log)
        return draw

    def __setattr__(self, name, value):
        self.log.append(("set", name, value))


def test_the_panel_draws_the_stack_its_sliders_and_the_hand_edit_warning(ext, bu, blender, st):
    ui = importlib.import_module(ext.__name__ + ".panels.stack_ui")
    obj, _ = fresh(bu)
    blender.context.view_layer.objects.active = obj
    log = []
    ui.draw_stack(Layout(log), blender.context, obj.animation_data.action)
    assert any(kw.get("text", "").startswith("No edits recorded") for _, _, kw in log if isinstance(kw, dict))
    assert call(blender, "extent", obj, only_selected=False, method='REACH', factor=0.8) == {"FINISHED"}
    log.clear()
    with blender.context.temp_override(object=obj, active_object=obj):
        ui.draw_stack(Layout(log), blender.context, obj.animation_data.action)
    props = [args[1] for name, args, _ in log if name == "prop"]
    assert props == st.parameter_names("extent") and "method" in props and "factor" in props
    assert ("template_list", ("AESTHETIC_UL_stack", "", stack(obj), "entries", stack(obj), "active")) in \
        [(n, a) for n, a, _ in log]
    assert not any(a and a[0] == "aesthetic.stack_resolve" for n, a, _ in log if n == "operator")
    hand_edit(bu, obj)
    blender.context.view_layer.update()  # the depsgraph update tells the panel to look at the keys again
    log.clear()
    with blender.context.temp_override(object=obj, active_object=obj):
        ui.draw_stack(Layout(log), blender.context, obj.animation_data.action)
    assert [kw["text"] for n, a, kw in log if n == "operator" and a[0] == "aesthetic.stack_resolve"] == [
        "Keep My Edits as the New Original", "Apply the Stack and Keep Editing"]
    fa = ext.operators.fcurve_adapter
    looks = []
    real = fa.fingerprint
    fa.fingerprint = lambda *a, **k: looks.append(1) or real(*a, **k)
    try:
        with blender.context.temp_override(object=obj, active_object=obj):  # a redraw (a frame during playback)
            ui.draw_stack(Layout([]), blender.context, obj.animation_data.action)
    finally:
        fa.fingerprint = real
    assert looks == [], "a redraw with no action changed does not read the keys again"


def test_dragging_the_active_entry_reuses_the_keys_above_it_to_the_bit(ext, bu, blender, st, monkeypatch):
    obj, _ = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "extent", obj, only_selected=False, method='REACH', factor=0.8) == {"FINISHED"}
    assert call(blender, "succession", obj, only_selected=False, offset=0.1) == {"FINISHED"}
    blender.context.view_layer.objects.active = obj
    s = stack(obj)
    s.active = 2
    act = obj.animation_data.action
    fa = ext.operators.fcurve_adapter
    runs = []
    real = fa.copy_channelbag
    monkeypatch.setattr(fa, "copy_channelbag", lambda *a, **k: runs.append(1) or real(*a, **k))
    for offset in (0.3, 0.05, 0.2):  # the first change keeps the keys above the active entry, the others reuse them
        s.entries[2].succession.offset = offset
    assert st._reedit["at"] == 2 and len(runs) == 1, "only the first drag ran the stack from its base"
    monkeypatch.undo()
    dragged = bu.snapshot(act)
    st.forget_reedit()
    s.entries[2].enabled = False
    s.entries[2].enabled = True  # a full run from the original
    assert same(bu, dragged, bu.snapshot(act)) == []
    s.entries[0].amplitude.factor = 0.7  # above the kept keys: everything runs again
    b, _ = fresh(bu, "B")
    for edit, props in (("amplitude", dict(factor=0.7)), ("extent", dict(method='REACH', factor=0.8)),
                        ("succession", dict(offset=0.2))):
        assert call(blender, edit, b, only_selected=False, **props) == {"FINISHED"}
    assert same(bu, bu.snapshot(act), bu.snapshot(b.animation_data.action)) == []


def test_targets_follow_a_renamed_action(ext, bu, blender, st):
    a, _ = fresh(bu, "A")
    b, _ = fresh(bu, "B")
    assert call(blender, "amplitude", a, only_selected=False, factor=1.5, target="Wave_0_1") == {"FINISHED"}
    a.animation_data.action.name = "Wave take 2"
    blender.context.view_layer.objects.active = a
    stack(a).entries[0].amplitude.factor = 1.8
    assert not stack(a).message and stack(a).entries[0].amplitude.target == "Wave take 2_0_1"
    b.animation_data.action.name = "Wave"
    assert call(blender, "amplitude", b, only_selected=False, factor=1.8, target="Wave_0_1") == {"FINISHED"}
    assert same(bu, bu.snapshot(a.animation_data.action), bu.snapshot(b.animation_data.action)) == []


def test_add_edit_on_a_stack_whose_original_was_deleted_starts_a_new_one_and_says_so(ext, bu, blender, st, capfd):
    """As an edit button does: the broken stack's entries cannot run, so a new stack starts on the keys as they are
    (its original), with a note, never without a word (it was silent); Revert gives those keys."""
    obj, _ = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    edited = bu.snapshot(obj.animation_data.action)
    blender.data.actions.remove(blender.data.actions["Wave [original]"])
    capfd.readouterr()
    assert op(blender, "stack_add", obj, edit='tension') == {"FINISHED"}
    assert "the edit stack whose original was deleted is replaced" in capfd.readouterr().out
    assert [e.edit for e in stack(obj).entries] == ["tension"] and not st.broken(stack(obj))
    assert op(blender, "restore_original", obj) == {"FINISHED"}
    assert same(bu, edited, bu.snapshot(obj.animation_data.action)) == [], "its original is the keys as they were"


def test_a_deleted_original_leaves_the_keys_and_apply_clears_the_stack(ext, bu, blender, st):
    obj, _ = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    edited = bu.snapshot(obj.animation_data.action)
    blender.data.actions.remove(blender.data.actions["Wave [original]"])
    assert stack(obj).base is None
    blender.context.view_layer.objects.active = obj
    stack(obj).entries[0].amplitude.factor = 0.5
    assert "original of 'Wave' was deleted" in stack(obj).message
    assert same(bu, edited, bu.snapshot(obj.animation_data.action)) == []
    with pytest.raises(RuntimeError, match="original of 'Wave' was deleted"):
        op(blender, "stack_remove", obj)
    assert op(blender, "stack_apply", obj) == {"FINISHED"}
    assert len(obj.animation_data.action.aesthetic_stack.stacks) == 0
    assert same(bu, edited, bu.snapshot(obj.animation_data.action)) == []
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    assert len(obj.animation_data.action.aesthetic_stack.stacks) == 1 and not st.broken(stack(obj))


def test_a_neutral_edit_after_hand_edits_does_not_absorb_them(ext, bu, blender, st):
    obj, _ = fresh(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    hand_edit(bu, obj)
    by_hand = bu.snapshot(obj.animation_data.action)
    assert call(blender, "succession", obj, only_selected=False, offset=0.0) == {"FINISHED"}
    s = stack(obj)
    assert [e.edit for e in s.entries] == ["succession"] and same(bu, by_hand, bu.snapshot(s.base)) == []
    blender.context.view_layer.objects.active = obj
    s.entries[0].succession.offset = 0.2
    s.entries[0].succession.offset = 0.0
    assert same(bu, by_hand, bu.snapshot(obj.animation_data.action)) == [], "the hand edits are still there"


def test_a_copy_can_still_revert_after_its_source_reverted(ext, bu, blender, st):
    a, before = fresh(bu, "A")
    assert call(blender, "amplitude", a, only_selected=False, factor=1.5) == {"FINISHED"}
    b = bu.make_rig("B")
    b.animation_data_create()
    b.animation_data.action = copy = a.animation_data.action.copy()
    b.animation_data.action_slot = copy.slots[0]
    assert op(blender, "restore_original", a) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(a.animation_data.action)) == []
    assert not st.broken(stack(b)), "the copy's stack still has the original it inherited"
    assert op(blender, "restore_original", b) == {"FINISHED"}
    assert same(bu, before, bu.snapshot(copy)) == []


def test_copies_that_know_the_keys_write_only_the_arrays_that_differ_and_are_exact(ext, bu, blender):
    """The stack's recompute puts keys back knowing the keys the action has (read by its hand-edit check): only the
    key arrays that differ are written, and the result is the source to the bit, whichever arrays differ."""
    fa = ext.operators.fcurve_adapter
    a, _ = fresh(bu, "A")
    b, _ = fresh(bu, "B")
    src, dst = bu.channelbag(a), bu.channelbag(b)
    fcs = list(dst.fcurves)
    fcs[0].keyframe_points[1].interpolation = 'LINEAR'  # one array differs, not the co
    fcs[1].keyframe_points[0].handle_left_type = 'FREE'
    fcs[1].keyframe_points[0].handle_left.y += 0.5
    fcs[2].keyframe_points[2].easing = 'EASE_IN'
    fcs[3].keyframe_points[1].co.y += 0.25  # and one co
    assert fa.fingerprint(dst) != fa.fingerprint(src)
    known: dict = {}
    fa.fingerprint(dst, keep=known)
    fa.copy_channelbag(src, dst, known=known)
    assert fa.fingerprint(dst) == fa.fingerprint(src), "every array is the source's again"
    # set_curve_keys with the curve's keys as they are: the same result as writing everything
    fc, other = fcs[0], next(f for f in src.fcurves if (f.data_path, f.array_index) ==
                             (fcs[0].data_path, fcs[0].array_index))
    state = fa.curve_keys(other)
    fc.keyframe_points[0].easing = 'EASE_OUT'
    fc.keyframe_points[2].select_control_point = not fc.keyframe_points[2].select_control_point
    fa.set_curve_keys(fc, state, fa.curve_keys(fc))
    now = fa.curve_keys(fc)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(now[0] + now[1], state[0] + state[1]))


def test_the_ends_notes_of_a_stack_run_measure_from_the_keys_before_it(ext, bu, blender, st, capfd):
    """Duplicating a succession lengthens the action once more and Removing the copy shortens it again: each report
    says so once, against the keys as they were before the operation (not each entry's own view from the base)."""
    obj, _ = fresh(bu)
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    end = lambda: max(fc.range()[1] for fc in bu.channelbag(obj).fcurves)  # noqa: E731
    one = end()
    capfd.readouterr()
    assert op(blender, "stack_duplicate", obj) == {"FINISHED"}
    two, out = end(), capfd.readouterr().out
    assert two > one + 1
    assert out.count("end moved") == 1 and f"moved {two - one:.1f} frame(s) later, to frame {two:.1f}" in out, out
    stack(obj).active = 1
    assert op(blender, "stack_remove", obj) == {"FINISHED"}
    out = capfd.readouterr().out
    assert abs(end() - one) < 1e-6
    assert out.count("end moved") == 1 and f"moved {two - one:.1f} frame(s) earlier, to frame {one:.1f}" in out, out


def test_add_edit_from_the_panel_takes_the_preferred_tolerance_scripts_the_default(ext, bu, blender, st):
    """The panel's Add Edit (invoke) gives the entry the preferences' key pose tolerance, as the edit buttons and
    sliders do; a script's call (execute) keeps the operator's default. Background mode runs execute for
    INVOKE_DEFAULT, so invoke is driven through the registered class with a stand-in for the operator."""
    from types import SimpleNamespace

    prefs_mod = importlib.import_module(ext.__name__ + ".operators.preferences")
    prefs = prefs_mod.get(blender.context)
    prefs.tolerance = 12.0
    try:
        obj, _ = fresh(bu)
        blender.context.view_layer.objects.active = obj
        cls = blender.types.AESTHETIC_OT_stack_add
        reports = []
        stand_in = SimpleNamespace(edit='amplitude', report=lambda kind, text: reports.append(text))
        stand_in.add_entry = lambda context, p: cls.add_entry(stand_in, context, p)
        with blender.context.temp_override(object=obj, active_object=obj):
            assert cls.invoke(stand_in, blender.context, None) == {'FINISHED'}, reports
            assert op(blender, "stack_add", obj, edit='amplitude') == {'FINISHED'}
        entries = stack(obj).entries
        assert [round(e.amplitude.tolerance, 3) for e in entries] == [12.0, 4.0]
    finally:
        prefs.tolerance = 4.0


def test_a_change_while_no_rig_plays_the_slot_is_undone_and_said(ext, bu, blender, st):
    """Outside tweak mode no rig plays the strip's action: a change to an entry cannot run, so it is undone (the
    entries stay what the keys show, for Apply and presets) and the panel says why."""
    obj, _ = fresh(bu)
    ad = obj.animation_data
    action = ad.action
    track = ad.nla_tracks.new()
    strip = track.strips.new("Main", 1, action)
    ad.action = None
    ad.nla_tracks.active = track
    strip.select = True
    ad.use_tweak_mode = True
    assert call(blender, "succession", obj, only_selected=False, offset=0.3) == {"FINISHED"}
    shown = bu.snapshot(action)
    ad.use_tweak_mode = False
    s = next(x for x in action.aesthetic_stack.stacks)
    s.entries[0].succession.offset = 0.1
    assert s.entries[0].succession.offset == pytest.approx(0.3) and "0.3" in s.entries[0].name
    assert "cannot run: the change was undone" in s.message
    ad.use_tweak_mode = True
    assert same(bu, shown, bu.snapshot(action)) == []
    assert op(blender, "stack_apply", obj) == {"FINISHED"}
    assert same(bu, shown, bu.snapshot(action)) == []


def test_preset_overwrite_is_asked_each_time_and_counts_read_right(ext, bu, blender, st):
    """Blender remembers a dialog's options between calls unless they skip saving: Overwrite, once ticked, would
    overwrite the next preset of that name without asking. One bone is "1 bone"."""
    rna = blender.ops.aesthetic.stack_preset_save.get_rna_type()
    assert rna.properties["overwrite"].is_skip_save
    obj, _ = fresh(bu)
    assert call(blender, "amplitude", obj, ["spine"], factor=1.5) == {"FINISHED"}
    assert stack(obj).entries[0].name.endswith("(1 bone)"), stack(obj).entries[0].name


@pytest.mark.parametrize("content, message", [(b"[1, 2]", "JSON"), ("Étape".encode("latin-1"), "not UTF-8 text"),
                                              (b"{", "the JSON cannot be read")])
def test_a_corrupt_preset_file_says_what_is_wrong_with_it(ext, bu, blender, st, presets, content, message, capfd):
    """A preset is a JSON edit script: read as one (not guessed as TOML), with the scripts' own messages."""
    (presets.preset_folder() / "Broken.json").write_bytes(content)
    obj, before = fresh(bu)
    with pytest.raises(RuntimeError, match=message):
        op(blender, "stack_preset_apply", obj, name="Broken")
    assert same(bu, before, bu.snapshot(obj.animation_data.action)) == []
    assert "TOML" not in str(capfd.readouterr())
