# SPDX-License-Identifier: GPL-3.0-or-later
"""The edit stack after a fresh user's attack (issue 10): Keep needs hand edits, a refused change in the panel is
undone, a recompute leaves locked curves and the keys' selection as the user left them, entries keep the rig
profile they ran with, duplicates keep their time scope, a preset that applies nothing changes nothing, preset
names, and an edit narrowed in time goes last."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from test_keeping_work import hand_edit
from test_operators import call, keyed
from test_stack import bu, op, st, stack  # noqa: F401  (bu, st: the fixtures)


def keys(bu, obj):
    return bu.snapshot(obj.animation_data.action)


def test_keep_my_edits_is_refused_without_hand_edits(ext, bu, blender, st):
    obj = keyed(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    edited, names = keys(bu, obj), sorted(a.name for a in blender.data.actions)
    original = stack(obj).original
    with pytest.raises(RuntimeError, match="no hand edits"):
        op(blender, "stack_resolve", obj, resolution='KEEP')
    assert bu.differences(edited, keys(bu, obj)) == []
    assert sorted(a.name for a in blender.data.actions) == names and stack(obj).original == original


def test_a_refused_change_in_the_panel_is_undone(ext, bu, blender, st):
    obj = keyed(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    hand_edit(bu, obj)
    by_hand = keys(bu, obj)
    entry = stack(obj).entries[0]
    entry.amplitude.factor = 0.7  # the panel's slider: refused, the keys were changed by hand
    assert "changed by hand" in stack(obj).message and "the change was undone" in stack(obj).message
    assert entry.amplitude.factor == pytest.approx(1.5) and "1.5" in entry.name
    assert bu.differences(by_hand, keys(bu, obj)) == []
    entry.amplitude.target = "Nope_9"  # bad input: refused and undone too (after the hand edits are resolved)
    assert entry.amplitude.target == ""


def test_a_recompute_leaves_locked_curves_and_the_key_selection_as_they_were(ext, bu, blender, st):
    obj = keyed(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    cb = bu.channelbag(obj)
    locked = [fc for fc in cb.fcurves if 'forearm.L' in fc.data_path]
    for fc in locked:
        fc.lock = True
    for fc in cb.fcurves:
        fc.keyframe_points.foreach_set("select_control_point", np.zeros(len(fc.keyframe_points), bool))
    before = {(fc.data_path, fc.array_index): np.array([k.co[1] for k in fc.keyframe_points]) for fc in locked}
    stack(obj).entries[0].amplitude.factor = 0.8  # a recompute from the original
    assert not stack(obj).message
    for fc in locked:
        assert np.array_equal(before[(fc.data_path, fc.array_index)], [k.co[1] for k in fc.keyframe_points]), \
            "a locked curve was rewritten"
    assert not any(k.select_control_point for fc in cb.fcurves for k in fc.keyframe_points), \
        "the recompute selected keys the user had deselected"


def test_entries_keep_the_rig_profile_they_ran_with(ext, bu, blender, st):
    from test_live import arm_rig

    obj = arm_rig(bu)
    obj.aesthetic_root = "spine"
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    ran = keys(bu, obj)
    entry = stack(obj).entries[0]
    assert entry.succession.root == "spine"  # kept in the entry
    obj.aesthetic_root = ""
    entry.succession.offset = 0.1
    entry.succession.offset = 0.2  # and back: the same keys, the root it ran with
    assert bu.differences(ran, keys(bu, obj), ignore_props=True) == []


def test_a_duplicate_keeps_the_time_scope_it_was_made_with(ext, bu, blender, st):
    from test_live import arm_rig

    obj = arm_rig(bu)
    scene = blender.context.scene
    scene.use_preview_range = True
    scene.frame_preview_start, scene.frame_preview_end = 18, 32
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5, time_scope='PREVIEW') == {"FINISHED"}
    scene.frame_preview_start, scene.frame_preview_end = 40, 64
    assert op(blender, "stack_duplicate", obj) == {"FINISHED"}
    s = stack(obj)
    assert len(s.entries) == 2 and s.entries[1].scope == s.entries[0].scope != ""


def test_a_preset_that_applies_nothing_changes_nothing(ext, bu, blender, st, tmp_path):
    obj = keyed(bu)
    ops = importlib.import_module(ext.__name__ + ".operators.stack_ops")
    path = ops.preset_path("arms only")
    script = importlib.import_module(ext.__name__ + ".aesthetic_edits.script")
    path.write_text(script.dumps([script.ScriptEntry("amplitude", "", ["NoSuchBone"], True, {"factor": 1.5})]))
    before, names = keys(bu, obj), sorted(a.name for a in blender.data.actions)
    try:
        with pytest.raises(RuntimeError, match="none of its 1 edit"):
            op(blender, "stack_preset_apply", obj, name="arms only")
        assert bu.differences(before, keys(bu, obj)) == []
        assert sorted(a.name for a in blender.data.actions) == names, "an [original] copy was kept for nothing"
    finally:
        path.unlink()


@pytest.mark.parametrize("name,ok", [("My Style", True), ("walk-1 (tired)", True), ("CON", False), ("nul.x", False),
                                     ("../x", False), (" x", False), ("My Style!", False)])
def test_preset_names(ext, st, name, ok):
    ops = importlib.import_module(ext.__name__ + ".operators.stack_ops")
    if ok:
        assert ops.preset_path(name).name == f"{name}.json"
    else:
        with pytest.raises(ValueError):
            ops.preset_path(name)


def test_only_valid_preset_files_are_listed(ext, st):
    ops = importlib.import_module(ext.__name__ + ".operators.stack_ops")
    odd = ops.preset_folder() / "My Style!.json"
    odd.write_text("{}")
    try:
        assert "My Style!" not in ops.preset_names()
    finally:
        odd.unlink()


def test_an_edit_narrowed_in_time_goes_last_where_its_frames_mean_what_they_meant(ext, bu, blender, st):
    from test_live import arm_rig

    obj = arm_rig(bu)
    assert call(blender, "succession", obj, only_selected=False, offset=0.15) == {"FINISHED"}
    scene = blender.context.scene
    scene.use_preview_range = True
    scene.frame_preview_start, scene.frame_preview_end = 25, 40
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5, time_scope='PREVIEW') == {"FINISHED"}
    assert [e.edit for e in stack(obj).entries] == ["succession", "amplitude"]


def test_the_stack_follows_a_bone_renamed_after_its_entries(ext, bu, blender, st):
    obj = keyed(bu)
    assert call(blender, "amplitude", obj, ["forearm.L", "spine"], factor=1.5) == {"FINISHED"}
    original = bu.snapshot(stack(obj).original)
    obj.data.bones["forearm.L"].name = "lower_arm.L"  # Blender renames the curves with it
    assert not st.hand_edited(obj, stack(obj)), "a rename is no hand edit"
    entry = stack(obj).entries[0]
    entry.amplitude.factor = 0.8
    assert stack(obj).message == "" and st.bones_of(entry) == {"lower_arm.L", "spine"}
    paths = {fc.data_path for fc in bu.channelbag(obj).fcurves}
    assert 'pose.bones["lower_arm.L"].rotation_euler' in paths or any("lower_arm.L" in p for p in paths)
    assert op(blender, "restore_original", obj) == {"FINISHED"}
    back = bu.snapshot(obj.animation_data.action)
    renamed = {(k[0], k[1].replace('"forearm.L"', '"lower_arm.L"'), k[2]) if isinstance(k, tuple) else k: v
               for k, v in original.items()}
    for key, keys_ in renamed.items():
        if isinstance(key, tuple) and "lower_arm.L" in key[1]:
            keys_["group"] = "lower_arm.L"  # Blender renames the bone's group too
    assert bu.differences(renamed, back, ignore_props=True) == [], "Revert gives the original, bones renamed"
    assert not any("[hand edits]" in a.name for a in blender.data.actions)


def two_strips(bu, later_at: float):
    """The small arm rig (keys 1-64) with its action in two strips on one track, 'Main' at 1 and 'Later' at
    `later_at`, tweaking Main. Returns (rig, its animation data, the track, Main, Later)."""
    from test_live import arm_rig

    obj = arm_rig(bu)
    ad = obj.animation_data
    action = ad.action
    track = ad.nla_tracks.new()
    strip = track.strips.new("Main", 1, action)
    later = track.strips.new("Later", later_at, action)
    ad.action = None
    ad.nla_tracks.active = track
    strip.select, later.select = True, False
    ad.use_tweak_mode = True
    return obj, ad, track, strip, later  # (Blender 4.4 names a new strip after its action, whatever name is given)


def test_turning_a_succession_down_shortens_the_tweaked_strip_again(ext, bu, blender, st):
    obj, ad, track, _, _ = two_strips(bu, 70)
    spans = lambda: [(s.name, s.frame_start, s.frame_end, s.action_frame_end) for s in track.strips]  # noqa: E731
    before = spans()
    assert call(blender, "succession", obj, only_selected=False, offset=0.3) == {"FINISHED"}
    assert spans() != before, "the succession did not lengthen the strip"
    stack(obj).entries[0].succession.offset = 0.0  # a full run from the original: the strips as they were
    assert stack(obj).message == "" and spans() == before
    stack(obj).entries[0].succession.offset = 0.3
    assert spans() != before


def test_a_full_run_after_leaving_tweak_mode_puts_back_the_other_strip_of_the_action(ext, bu, blender, st):
    """Blender synced 'Later' (the same action) to the lengthened action when tweak mode was left: a full run starts
    from the original strips, that one included."""
    obj, ad, track, strip, later = two_strips(bu, 80)
    spans = lambda: [(s.name, s.frame_start, s.frame_end, s.action_frame_start, s.action_frame_end)  # noqa: E731
                     for s in track.strips]
    before = spans()
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    ad.use_tweak_mode = False
    assert later.action_frame_end == strip.action_frame_end > 64, "Blender synced Later's length"
    ad.use_tweak_mode = True
    stack(obj).entries[0].succession.offset = 0.0  # a full run from the original: the strips as they were
    assert stack(obj).message == "" and spans() == before
