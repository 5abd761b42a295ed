# SPDX-License-Identifier: GPL-3.0-or-later
"""The live modal sliders (operators/modal_ops.py, issue 10) in real Blender. The bpy module has no window events
(`INVOKE_DEFAULT` runs `execute`), so the object the operators' `invoke` and `modal` forward to, `SlideTool`, is
driven with small event stand-ins on real actions: a drag changes the keys as the edit with that value does, Esc
restores them bit for bit, Enter leaves one undo step and undo restores exactly, the redo panel's `execute` gives
the keys the drag gave; the time scope (preview range, selected keys); registration of operators, menus, hotkey and
preferences."""

from __future__ import annotations

import importlib
from types import SimpleNamespace

import numpy as np
import pytest

from test_live import arm_rig, call_op, keys, props

FPS = 24


@pytest.fixture
def modal(ext):
    return importlib.import_module(ext.__name__ + ".operators.modal_ops")


@pytest.fixture
def bu(scene):
    import blendutil

    scene.render.fps = FPS
    return blendutil


def ev(kind, value="PRESS", x=0, shift=False, ctrl=False):
    return SimpleNamespace(type=kind, value=value, mouse_x=x, shift=shift, ctrl=ctrl, unicode="")


def drag(tool, *xs):
    for x in xs:
        assert tool.handle(ev("MOUSEMOVE", "NOTHING", x)) == 'RUNNING_MODAL'


def tool_for(modal, obj, edit, x=0, **properties):
    return modal.SlideTool(obj, edit, {"only_selected": False, **properties}, x, fps=FPS)


def test_slide_operators_menus_hotkey_and_preferences_are_registered(ext, scene, blender, modal):
    bpy = blender
    for cls in modal.SLIDES:
        assert cls.is_registered
        assert {'REGISTER', 'UNDO', 'BLOCKING', 'GRAB_CURSOR_X'} <= cls.bl_options
        rna = getattr(bpy.ops.aesthetic, cls.bl_idname.split(".")[1]).get_rna_type()
        base = getattr(bpy.ops.aesthetic, cls.edit).get_rna_type()
        assert {p.identifier for p in rna.properties} == {p.identifier for p in base.properties}
    for name in modal.MENUS:
        assert modal._menu_entry in getattr(bpy.types, name).draw._draw_funcs
    assert modal.AESTHETIC_MT_slide.is_registered
    prefs_mod = importlib.import_module(ext.__name__ + ".operators.preferences")
    addon = bpy.context.preferences.addons.get(ext.__name__)
    assert addon is not None and addon.preferences.offset_unit == 'SECONDS'
    assert addon.preferences.tolerance == pytest.approx(4.0)
    kc = bpy.context.window_manager.keyconfigs.addon
    for name, _ in prefs_mod.KEYMAPS:
        items = [i for i in kc.keymaps[name].keymap_items if i.idname == "wm.call_menu"]
        assert any(i.properties.name == "AESTHETIC_MT_slide" and i.type == 'A' and i.shift and i.alt for i in items)


@pytest.mark.parametrize("edit,x,expected", [("amplitude", 100, {"factor": 2.0}), ("extent", 30, {"factor": 1.2}),
                                             ("succession", 60, {"offset": 0.1}), ("tension", 60, {"value": 0.7})])
def test_a_drag_gives_the_edits_keys_esc_restores_every_bit(ext, scene, blender, bu, modal, edit, x, expected):
    obj = arm_rig(bu)
    before = keys(bu, obj)
    names_before = sorted(a.name for a in blender.data.actions)
    tool = tool_for(modal, obj, edit)
    assert bu.differences(before, keys(bu, obj)) == [] or edit == "tension", "the neutral start changed keys"
    drag(tool, x // 2, x)
    for name, value in expected.items():
        assert tool.values[name] == pytest.approx(value, abs=1e-6)
    dragged = keys(bu, obj)
    if edit != "tension":
        assert bu.differences(before, dragged), "the drag changed no key"
    assert tool.handle(ev("ESC")) == 'CANCELLED'
    assert bu.differences(before, keys(bu, obj)) == [], "Esc must put back every key exactly"
    assert sorted(a.name for a in blender.data.actions) == names_before
    # the drag's keys are the edit's with that value (what the redo panel's execute runs)
    call_op(blender, obj, edit, **{**{k: v for k, v in tool.values.items() if k != "only_selected"}})
    assert bu.differences(dragged, keys(bu, obj)) == []


def test_enter_confirms_as_one_undo_step_and_undo_restores_exactly(ext, scene, blender, bu, modal):
    bpy = blender
    obj = arm_rig(bu)
    name = obj.name
    bpy.ops.ed.undo_push(message="before the slider")
    before = keys(bu, obj)
    tool = tool_for(modal, obj, "amplitude", x=500)
    drag(tool, 560, 620)
    tool.handle(ev("LEFT_SHIFT"))
    assert tool.handle(ev("MOUSEMOVE", "NOTHING", 700, shift=True)) == 'RUNNING_MODAL'  # +80 px with Shift: 0.1
    assert tool.values["factor"] == pytest.approx(1 + 120 / 300 * 3 + 80 / 300 * 3 / 8, abs=1e-6)
    confirmed = keys(bu, bpy.data.objects[name])
    assert tool.handle(ev("RET")) == 'FINISHED'
    assert bu.differences(confirmed, keys(bu, bpy.data.objects[name])) == []
    assert tool.live.finished
    bpy.ops.ed.undo_push(message="Amplitude (Slide)")  # what the operator's UNDO option does when modal finishes
    bpy.ops.ed.undo()  # one step back must be before the drag: confirm made no step of its own
    assert bu.differences(before, keys(bu, bpy.data.objects[name])) == []
    bpy.ops.ed.redo()
    assert bu.differences(confirmed, keys(bu, bpy.data.objects[name])) == []


def test_tab_switches_to_the_direction_and_typed_numbers_set_the_offset(ext, scene, blender, bu, modal):
    obj = arm_rig(bu)
    before = keys(bu, obj)
    tool = tool_for(modal, obj, "succession")
    for key in ("PERIOD", "TWO"):
        assert tool.handle(ev(key)) == 'RUNNING_MODAL'
    assert tool.live.properties["offset"] == pytest.approx(0.2)
    assert tool.header_text() == "Succession Offset: .2 s  (typed)"
    typed = keys(bu, obj)
    tool.handle(ev("TAB"))
    drag(tool, 1, 400)  # across both items: Reverse
    assert tool.live.properties["direction"] == 'REVERSE'
    assert bu.differences(typed, keys(bu, obj)), "reverse succession gave the forward keys"
    # unhandled events pass through (view navigation, scrubbing the timeline) and change nothing
    reverse = keys(bu, obj)
    for kind in ("MIDDLEMOUSE", "WHEELUPMOUSE", "LEFT_ARROW"):
        assert tool.handle(ev(kind)) == 'PASS_THROUGH'
    scene.frame_set(30)
    assert bu.differences(reverse, keys(bu, obj)) == []
    assert tool.handle(ev("RIGHTMOUSE")) == 'CANCELLED'
    assert bu.differences(before, keys(bu, obj)) == []


def test_offsets_in_frames_when_the_preferences_say_so(ext, scene, blender, bu, modal):
    obj = arm_rig(bu)
    tool = modal.SlideTool(obj, "succession", {"only_selected": False}, 0, fps=FPS, frames=True)
    assert tool.slider.parameter.unit == "frames" and tool.slider.parameter.soft_max == pytest.approx(12.0)
    tool.handle(ev("SIX"))
    assert tool.live.properties["offset"] == pytest.approx(0.25)
    assert "6 frames" in tool.header_text()
    tool.handle(ev("BACK_SPACE"))
    tool.handle(ev("MOUSEMOVE", "NOTHING", 52, ctrl=True))  # 52 px of 300 over 12 frames = 2.08: snapped to 2
    assert tool.live.properties["offset"] * FPS == pytest.approx(2.0, abs=1e-4)
    tool.handle(ev("ESC"))


def test_the_stack_entry_names_its_offset_in_the_preferred_unit(ext, scene, blender, bu, modal):
    """With offsets in frames the entry a succession slider leaves reads in frames too (it read 0.125, seconds
    without a unit); in seconds it says so."""
    prefs = importlib.import_module(ext.__name__ + ".operators.preferences").get(blender.context)
    prefs.offset_unit = 'FRAMES'
    try:
        obj = arm_rig(bu)
        tool = modal.SlideTool(obj, "succession", {"only_selected": False}, 0, fps=FPS, frames=True)
        tool.handle(ev("THREE"))
        assert tool.handle(ev("RET")) == 'FINISHED'
        ad = obj.animation_data
        stack = next(s for s in ad.action.aesthetic_stack.stacks if s.slot_handle == ad.action_slot_handle)
        assert stack.entries[0].name == "Succession 3 frames", stack.entries[0].name
    finally:
        prefs.offset_unit = 'SECONDS'
    other = arm_rig(bu)
    call_op(blender, other, "succession", offset=0.125)
    ad = other.animation_data
    stack = next(s for s in ad.action.aesthetic_stack.stacks if s.slot_handle == ad.action_slot_handle)
    assert stack.entries[0].name == "Succession 0.125 s", stack.entries[0].name


def test_preview_range_edits_only_the_transitions_ending_in_it(ext, scene, blender, bu, modal):
    obj = arm_rig(bu)  # keys at 1, 12, 20, 30, 44, 52, 64
    before = {k: v for k, v in keys(bu, obj).items()}
    scene.use_preview_range = True
    scene.frame_preview_start, scene.frame_preview_end = 18, 32
    tool = tool_for(modal, obj, "amplitude", time_scope='PREVIEW')
    drag(tool, 150)
    after = keys(bu, obj)
    moved = _moved_frames(before, after)
    assert moved and moved <= {12.0, 20.0, 30.0, 44.0}, moved  # the poses at 20 and 30 (their neighbours' handles)
    assert {20.0, 30.0} & moved
    assert not moved & {1.0, 52.0, 64.0}
    tool.handle(ev("ESC"))
    scene.use_preview_range = False
    tool = tool_for(modal, obj, "amplitude", time_scope='PREVIEW')  # off: the whole action
    drag(tool, 150)
    assert {1.0, 52.0, 64.0} & _moved_frames(before, keys(bu, obj))
    tool.handle(ev("ESC"))


def test_selected_keys_scope_and_its_message_when_none_are_selected(ext, scene, blender, bu, modal):
    obj = arm_rig(bu)
    cb = bu.channelbag(obj)
    for fc in cb.fcurves:
        for kp in fc.keyframe_points:
            kp.select_control_point = kp.co[0] == 44.0
    before = keys(bu, obj)
    tool = tool_for(modal, obj, "amplitude", time_scope='SELECTED_KEYS')
    drag(tool, 150)
    moved = _moved_frames(before, keys(bu, obj))
    assert 44.0 in moved and not moved & {1.0, 12.0, 20.0, 64.0}, moved
    tool.handle(ev("ESC"))
    assert bu.differences(before, keys(bu, obj)) == []
    for fc in cb.fcurves:
        fc.keyframe_points.foreach_set("select_control_point", np.zeros(len(fc.keyframe_points), bool))
    with pytest.raises(ValueError, match="No keys of 'Arms' are selected"):
        tool_for(modal, obj, "amplitude", time_scope='SELECTED_KEYS')
    assert bu.differences(before, keys(bu, obj)) == []
    obj_name = obj.name
    with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        with pytest.raises(RuntimeError, match="No keys of 'Arms' are selected"):  # the operator's error report
            blender.ops.aesthetic.amplitude(only_selected=False, factor=1.5, time_scope='SELECTED_KEYS')
    assert bu.differences(before, keys(bu, blender.data.objects[obj_name])) == []


def test_the_default_time_scope_follows_the_editor_the_slider_starts_in(ext, scene, blender, bu, modal):
    obj = arm_rig(bu)
    area = SimpleNamespace(type='GRAPH_EDITOR')
    context = SimpleNamespace(area=area, scene=scene)
    assert modal.default_time_scope(context, obj, None) == 'SELECTED_KEYS'  # new keys are selected
    for fc in bu.channelbag(obj).fcurves:
        fc.keyframe_points.foreach_set("select_control_point", np.zeros(len(fc.keyframe_points), bool))
    assert modal.default_time_scope(context, obj, None) == 'ACTION'
    scene.use_preview_range = True
    assert modal.default_time_scope(context, obj, None) == 'PREVIEW'
    assert modal.default_time_scope(SimpleNamespace(area=None, scene=scene), obj, None) == 'PREVIEW'


def test_selected_keys_where_the_channel_holds_say_so(ext, scene, blender, bu, modal):
    """A key selected where its channel holds (a pose of the other channels ends there, so the frame is a pose's) ends
    no transition of its channel: the refusal says that, not that no pose ends there."""
    obj = bu.make_rig("Hold")
    bu.new_action(obj, "HoldAct")
    frames = np.array([1, 12, 24, 36], float)
    bu.key_bone(obj, "hips", frames, np.radians([[0, 0, 0], [30, 0, 0], [30, 0, 0], [0, 0, 0]]))  # holds 12-24
    bu.key_bone(obj, "spine", frames, np.radians([[0, 0, 0], [10, 0, 0], [-20, 0, 0], [0, 0, 0]]))
    for fc in bu.channelbag(obj).fcurves:
        for kp in fc.keyframe_points:
            kp.select_control_point = '"hips"' in fc.data_path and kp.co[0] == 24.0
    before = keys(bu, obj)
    with pytest.raises(ValueError, match=r"no transition of 'HoldAct' ends at the selected keys.*hold there.*"
                                         r"poses end at frames 12, 24, 36"):
        tool_for(modal, obj, "amplitude", time_scope='SELECTED_KEYS')
    assert bu.differences(before, keys(bu, obj)) == []


def _moved_frames(before: dict, after: dict) -> set[float]:
    """Frames of keys whose value or handles differ between two snapshots (blendutil.snapshot's key arrays)."""
    moved = set()
    for name, b in before.items():
        if not isinstance(b, dict):  # the markers
            continue
        a = after[name]
        co_b, co_a = np.asarray(b["co"]).reshape(-1, 2), np.asarray(a["co"]).reshape(-1, 2)
        if co_b.shape != co_a.shape:
            moved |= set(co_b[:, 0].tolist())
            continue
        changed = np.zeros(len(co_b), bool)
        for field in ("co", "handle_left", "handle_right"):
            fb, fa_ = np.asarray(b[field]).reshape(-1, 2), np.asarray(a[field]).reshape(-1, 2)
            changed |= np.any(fb != fa_, axis=1)
        moved |= set(co_b[changed, 0].tolist())
    return moved


def test_the_status_bar_lists_each_key_with_its_icon(ext, scene, blender, bu, modal):
    obj = arm_rig(bu)
    tool = tool_for(modal, obj, "succession")
    drawing = object.__new__(modal._Drawing)  # its drawing parts need a window; the status callable does not
    drawing.tool = tool
    drawn = []
    # As Blender calls it: `status_text_set` puts the callable in place of the status bar header's draw, which
    # Blender calls with the header (a Header: its `layout` draws) and the context.
    header = SimpleNamespace(layout=SimpleNamespace(label=lambda text="", icon='NONE': drawn.append((text, icon))))
    from bl_ui.space_statusbar import STATUSBAR_HT_header

    workspace = blender.data.workspaces[0]
    workspace.status_text_set(drawing._status)
    try:
        STATUSBAR_HT_header.draw(header, blender.context)
    finally:
        workspace.status_text_set(None)
    assert STATUSBAR_HT_header.draw is STATUSBAR_HT_header._draw_orig, "None puts the status bar back"
    icons = dict((icon, text) for text, icon in drawn)
    assert icons['EVENT_RETURN'] == "Confirm" and icons['EVENT_ESC'] == "Cancel"
    assert icons['EVENT_TAB'].startswith("Next parameter") and icons['EVENT_E'] == "Enable overshoot"
    valid = blender.types.UILayout.bl_rna.functions['label'].parameters['icon'].enum_items.keys()
    assert all(icon in valid for _, icon in drawn)
    tool.handle(ev("ESC"))


def test_interface_edits_take_the_preferred_tolerance_scripts_keep_theirs(ext, scene, blender, modal):
    prefs_mod = importlib.import_module(ext.__name__ + ".operators.preferences")
    prefs = prefs_mod.get(blender.context)
    prefs.tolerance = 9.0
    try:
        class Op(SimpleNamespace):
            pass

        unset = Op(tolerance=4.0, properties=SimpleNamespace(is_property_set=lambda name: False))
        prefs_mod.apply_defaults(unset, prefs)
        assert unset.tolerance == 9.0
        given = Op(tolerance=2.0, properties=SimpleNamespace(is_property_set=lambda name: name == "tolerance"))
        prefs_mod.apply_defaults(given, prefs)
        assert given.tolerance == 2.0  # set by the caller: kept
        rna = blender.ops.aesthetic.amplitude.get_rna_type()
        assert rna.properties["tolerance"].default == pytest.approx(4.0)  # what scripts get, whatever the prefs
    finally:
        prefs.tolerance = 4.0


def test_selected_keys_are_per_curve_only_the_bones_whose_keys_are_selected_change(ext, scene, blender, bu, modal):
    obj = arm_rig(bu)
    for fc in bu.channelbag(obj).fcurves:
        chosen = np.array([fc.data_path == 'pose.bones["upper_arm.L"].rotation_quaternion' and kp.co[0] == 44.0
                           for kp in fc.keyframe_points])
        fc.keyframe_points.foreach_set("select_control_point", chosen)
    before = keys(bu, obj)
    tool = tool_for(modal, obj, "amplitude", time_scope='SELECTED_KEYS')
    drag(tool, 150)
    after = keys(bu, obj)
    changed = {key[1] for key, k in before.items() if isinstance(k, dict) and
               bu.differences({0: k}, {0: after[key]})}
    assert changed == {'pose.bones["upper_arm.L"].rotation_quaternion'}, changed
    tool.handle(ev("ESC"))


def nla_strip(obj, start=101, scale=1.0, repeat=1.0, reverse=False):
    """Put the rig's action in an NLA strip and tweak it."""
    ad = obj.animation_data
    action = ad.action
    track = ad.nla_tracks.new()
    strip = track.strips.new("Strip", start, action)
    strip.scale, strip.repeat, strip.use_reverse = scale, repeat, reverse
    ad.action = None
    ad.nla_tracks.active = track
    strip.select = True
    ad.use_tweak_mode = True
    assert ad.action == action
    return strip


@pytest.mark.parametrize("kw,preview", [(dict(scale=2.0), (135, 162)), (dict(repeat=2.0), (182, 195)),
                                        (dict(reverse=True), (134, 147))])
def test_the_preview_range_follows_a_tweaked_strips_scale_repeats_and_reversal(ext, scene, blender, bu, modal, kw,
                                                                               preview):
    obj = arm_rig(bu)  # keys at 1, 12, 20, 30, 44, 52, 64; each preview range covers action frames 18-31
    nla_strip(obj, **kw)
    scene.use_preview_range = True
    scene.frame_preview_start, scene.frame_preview_end = preview
    before = keys(bu, obj)
    tool = tool_for(modal, obj, "amplitude", time_scope='PREVIEW')
    drag(tool, 150)
    moved = _moved_frames(before, keys(bu, obj))
    assert {20.0, 30.0} & moved and not moved & {1.0, 52.0, 64.0}, moved
    tool.handle(ev("ESC"))
    scene.frame_preview_start, scene.frame_preview_end = 1, 50  # before the strip starts at 101
    with pytest.raises(ValueError, match="misses the NLA strip"):
        tool_for(modal, obj, "amplitude", time_scope='PREVIEW')


def test_a_slider_and_its_redo_edit_the_active_rig_only(ext, scene, blender, bu, modal):
    bpy = blender
    a, b = arm_rig(bu), arm_rig(bu)
    for rig in (a, b):
        for pb in rig.pose.bones:
            bu.compat.select_pose_bone(pb, True)
    bpy.context.view_layer.objects.active = a
    before_b = keys(bu, b)
    with bpy.context.temp_override(object=a, active_object=a, selected_pose_bones=list(a.pose.bones) +
                                   list(b.pose.bones)):
        assert bpy.ops.aesthetic.amplitude_slide('EXEC_DEFAULT', factor=1.6) == {'FINISHED'}  # what F9 runs
    assert bu.differences(before_b, keys(bu, b)) == []
    assert bu.channelbag(a) is not None and originals_of(bpy, a)


def originals_of(bpy, obj):
    return [x.name for x in bpy.data.actions if x.name.startswith(obj.animation_data.action.name + " [original")]


def test_keys_changed_under_a_running_slider_stop_it_and_are_kept(ext, scene, blender, bu, modal):
    obj = arm_rig(bu)
    before = keys(bu, obj)
    tool = tool_for(modal, obj, "amplitude")
    drag(tool, 100)
    fc = next(f for f in bu.channelbag(obj).fcurves if f.data_path.endswith('["spine"].rotation_quaternion'))
    fc.keyframe_points[2].co[1] += 0.3  # a script, a driver: something outside the slider
    assert tool.handle(ev("MOUSEMOVE", "NOTHING", 160)) == 'CANCELLED'
    assert tool.live.finished and "the slider stopped" in tool.message and "[hand edits]" in tool.message
    assert bu.differences(before, keys(bu, obj)) == [], "the keys go back as they were before the slider"
    kept = blender.data.actions["Gesture [hand edits]"]
    assert kept.use_fake_user


def test_a_succession_slider_drags_the_offset_even_when_per_pose_offsets_were_remembered(ext, scene, blender, bu,
                                                                                        modal):
    obj = arm_rig(bu)
    tool = tool_for(modal, obj, "succession", offsets="0.2, 0.3, 0.1, 0.2, 0.3, 0.1")
    assert tool.live.properties["offsets"] == ""
    before = keys(bu, obj)
    drag(tool, 120)
    assert bu.differences(before, keys(bu, obj)), "dragging the offset changed nothing"
    tool.handle(ev("ESC"))


@pytest.mark.parametrize("fps,base", [(30, 1.0), (24000, 1001.0)])
def test_whole_frame_offsets_give_keys_on_whole_frames(ext, scene, blender, bu, modal, fps, base):
    scene.render.fps, scene.render.fps_base = fps, base
    obj = arm_rig(bu)  # keys on whole frames
    tool = modal.SlideTool(obj, "succession", {"only_selected": False}, 0, fps=fps / base, frames=True)
    tool.handle(ev("TWO"))
    frames = np.concatenate([np.asarray(k["co"]).reshape(-1, 2)[:, 0] for k in keys(bu, obj).values()
                             if isinstance(k, dict)])
    assert np.all(frames == np.round(frames)), sorted(set(frames[frames != np.round(frames)].tolist()))
    tool.handle(ev("ESC"))


def test_a_stack_entry_recomputes_on_the_transitions_its_time_scope_reached(ext, scene, blender, bu, modal):
    """The edit stack re-runs an entry from the original: a preview-range or selected-keys entry must edit the same
    transitions then, whatever the preview range or the key selection has become."""
    obj = arm_rig(bu)
    before = keys(bu, obj)
    scene.use_preview_range = True
    scene.frame_preview_start, scene.frame_preview_end = 18, 32
    tool = tool_for(modal, obj, "amplitude", time_scope='PREVIEW')
    drag(tool, 150)
    tool.handle(ev("RET"))
    slid = keys(bu, obj)
    scene.frame_preview_start, scene.frame_preview_end = 1, 64  # the range moves on
    ad = obj.animation_data
    stack = next(s for s in ad.action.aesthetic_stack.stacks if s.slot_handle == ad.action_slot_handle)
    entry = stack.entries[0]
    entry.amplitude.factor = 1.0  # neutral, then back: two recomputes from the original
    assert bu.differences(before, keys(bu, obj), ignore_props=True) == []
    entry.amplitude.factor = slid_factor = tool.values["factor"]
    assert entry.amplitude.factor == pytest.approx(slid_factor)
    assert bu.differences(slid, keys(bu, obj), ignore_props=True) == []


def test_enter_keeps_the_keys_the_drag_showed_its_entry_last_even_before_its_stage(ext, scene, blender, bu, modal):
    """A slider's result is the keys the animator judged while dragging: on a stack whose extent comes after the
    amplitude's stage, the amplitude entry goes last (with a note saying how to run it at its stage), the keys do not
    change at Enter, and the stack recomputes to the same keys; the redo panel's execute records it last too."""
    bpy = blender
    obj = arm_rig(bu)
    call_op(bpy, obj, "extent", method='SHOULDER', factor=1.6)
    tool = tool_for(modal, obj, "amplitude", x=0)
    drag(tool, 100)
    seen = keys(bu, obj)
    assert tool.handle(ev("RET")) == 'FINISHED'
    assert bu.differences(seen, keys(bu, obj)) == [], "Enter changed no key"
    ad = obj.animation_data
    stack = next(s for s in ad.action.aesthetic_stack.stacks if s.slot_handle == ad.action_slot_handle)
    assert [e.edit for e in stack.entries] == ["extent", "amplitude"]
    assert any("kept last in the edit stack" in n and "Extent" in n for n in tool.live.notes), tool.live.notes
    st = importlib.import_module(ext.__name__ + ".operators.stack")
    st.recompute(obj)
    assert bu.differences(seen, keys(bu, obj)) == [], "the stack gives the kept keys again"
    # the slide operator's execute (what F9 runs again) also records last; the plain operator at its stage
    for idname, order in (("amplitude_slide", ["extent", "amplitude"]), ("amplitude", ["amplitude", "extent"])):
        other = arm_rig(bu)
        call_op(bpy, other, "extent", method='SHOULDER', factor=1.6)
        call_op(bpy, other, idname, factor=2.0)
        ad = other.animation_data
        stack = next(s for s in ad.action.aesthetic_stack.stacks if s.slot_handle == ad.action_slot_handle)
        assert [e.edit for e in stack.entries] == order, idname


def test_a_tension_slider_starts_from_the_tension_set_and_enter_unmoved_keeps_nothing(ext, scene, blender, bu, modal):
    """After Tension 0.9 the tension slider starts at 0.9 (it used to set 0.5 as it opened), the header names the
    parameter once, and Enter before any drag keeps nothing: the tension, keys and stack are as they were."""
    obj = arm_rig(bu)
    call_op(blender, obj, "tension", value=0.9)
    action = obj.animation_data.action
    stored = props(action).get("aesthetic_tension")
    before = keys(bu, obj)
    tool = tool_for(modal, obj, "tension", x=0)
    assert tool.values["value"] == pytest.approx(0.9)
    assert tool.header_text().startswith("Tension: 0.9")
    assert props(action).get("aesthetic_tension") == stored, "opening the slider changed no tension"
    assert tool.handle(ev("RET")) == 'CANCELLED'
    ad = obj.animation_data
    stack = next(s for s in action.aesthetic_stack.stacks if s.slot_handle == ad.action_slot_handle)
    assert [e.edit for e in stack.entries] == ["tension"]
    assert props(action).get("aesthetic_tension") == stored and bu.differences(before, keys(bu, obj)) == []
    # moved and moved back is no change either; moved and confirmed keeps the new value
    tool = tool_for(modal, obj, "amplitude", x=0)
    drag(tool, 90, 0)
    assert tool.handle(ev("RET")) == 'CANCELLED' and bu.differences(before, keys(bu, obj)) == []
    tool = tool_for(modal, obj, "tension", x=0)
    drag(tool, -60)
    assert tool.handle(ev("RET")) == 'FINISHED'
    assert [e.edit for e in stack.entries] == ["tension", "tension"]
    assert props(action)["aesthetic_tension"] != stored
