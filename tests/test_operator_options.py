# SPDX-License-Identifier: GPL-3.0-or-later
"""The operators' option handling: per-pose offsets checked like the Offset field, ramps that cannot ramp, error
messages kept as written, multi-object pose mode, NLA tweak mode, and what the reports say."""

from __future__ import annotations

import numpy as np
import pytest

from test_operators import call, keyed


@pytest.fixture
def bu(scene):
    import blendutil

    return blendutil


def snapshots(bpy, bu):
    return {a.name: bu.snapshot(a) for a in bpy.data.actions}


def unchanged(bpy, bu, before):
    assert len(bpy.data.actions) == len(before), "an action (or a backup) was added"
    for a in bpy.data.actions:
        assert bu.differences(before[a.name], bu.snapshot(a)) == [], f"{a.name} changed"


# -- item 10: per-pose offsets -----------------------------------------------------------------------------------
@pytest.mark.parametrize("text,expect", [
    ("100", "Per-Pose Offsets: offset must be at most 2.0, not 100.0"),
    ("0.1, 1e308", "Per-Pose Offsets: offset must be at most 2.0"),
    ("-5", "Per-Pose Offsets: offset must be at least -2.0"),
    ("nan", "Per-Pose Offsets: offset must be a finite number"),
    ("inf", "Per-Pose Offsets: offset must be a finite number"),
    ("0.2; -inf", "Per-Pose Offsets: offset must be a finite number"),
    ("abc", "Per-Pose Offsets: 'abc' is not a number of seconds"),
    ("1_0", "Per-Pose Offsets: '1_0' is not a number of seconds"),  # float() reads it as 10
    ("\u0663", "is not a number of seconds"),  # an Arabic-Indic 3: float() reads it as 3
])
def test_per_pose_offsets_are_checked_like_the_offset_field(ext, bu, blender, text, expect):
    obj = keyed(bu)
    before = snapshots(blender, bu)
    with pytest.raises(RuntimeError) as raised:
        call(blender, "succession", obj, only_selected=False, offsets=text)
    message = str(raised.value)
    assert expect in message, message
    assert "Traceback" not in message and "AssertionError" not in message
    unchanged(blender, bu, before)


def test_per_pose_offsets_within_limits_still_work(ext, bu, blender):
    obj = keyed(bu)
    before = bu.snapshot(obj.animation_data.action)
    assert call(blender, "succession", obj, only_selected=False, offsets="0.2; 0.3") == {"FINISHED"}
    assert bu.differences(before, bu.snapshot(obj.animation_data.action))


def test_scripts_get_the_same_checks_on_per_pose_offsets(ext):
    Succession = ext.aesthetic_edits.edits.Succession
    for bad, expect in (({0: float("inf")}, "finite"), ({0: 100.0}, "at most 2.0"), ({"a": 0.1}, "pose number"),
                        ({-1: 0.1}, "pose number")):
        with pytest.raises(ValueError, match=expect):
            Succession(offset=bad)


def test_per_pose_offsets_for_a_missing_pose_are_refused_in_words(ext, bu, blender):
    obj = keyed(bu)
    E, run = ext.aesthetic_edits.edits, ext.operators.run
    before = snapshots(blender, bu)
    with pytest.raises(ValueError, match="there is no pose 9"):
        run.apply_to_object(obj, [E.Succession(offset={9: 0.2})], run.EditOptions())
    unchanged(blender, bu, before)


# -- item 13: a repetition ramp with nothing to ramp over ----------------------------------------------------------
def test_repetition_ramp_without_repetitions_is_refused(ext, bu, blender):
    obj = keyed(bu)  # no cycle markers: one cycle
    before = snapshots(blender, bu)
    with pytest.raises(RuntimeError, match="Ramp Over Repetitions needs at least two cycles"):
        call(blender, "amplitude", obj, only_selected=False, factor=0.5, ramp='REPETITION', factor_to=1.5)
    unchanged(blender, bu, before)
    E, run, Ramp = ext.aesthetic_edits.edits, ext.operators.run, ext.aesthetic_edits.properties.Ramp
    with pytest.raises(ValueError, match="Over Poses or Over Time"):
        run.apply_to_object(obj, [E.Amplitude(factor=Ramp(0.5, 1.5, "repetition"))], run.EditOptions())
    unchanged(blender, bu, before)
    # The same ramp over poses works, and so does a repetition ramp once the action has two cycles.
    assert call(blender, "amplitude", obj, only_selected=False, factor=0.5, ramp='POSE', factor_to=1.5) == \
        {"FINISHED"}
    cycled = keyed(bu, "Cycled")
    for frame in (1, 20):
        cycled.animation_data.action.pose_markers.new("cycle").frame = frame
    assert call(blender, "amplitude", cycled, only_selected=False, factor=0.5, ramp='REPETITION',
                factor_to=1.5) == {"FINISHED"}


# -- item 15: messages keep their quotes ---------------------------------------------------------------------------
def test_error_messages_keep_their_quotes(ext, bu, blender):
    obj = keyed(bu)
    with pytest.raises(RuntimeError) as raised:
        call(blender, "amplitude", obj, only_selected=False, factor=1.5, target="Wave_3_9")
    assert "'Wave_3_9' matches no pose of 'Wave'" in str(raised.value)
    message_of = ext.operators.edit_ops.message_of
    assert message_of(KeyError("no action named 'Walk' in the script")) == "no action named 'Walk' in the script"
    assert message_of(ValueError("'x' is odd")) == "'x' is odd"


# -- item 20: multi-object pose mode -------------------------------------------------------------------------------
def call_rigs(bpy, op, active, bones_by_rig, **props):
    bpy.context.view_layer.objects.active = active
    pbs = [rig.pose.bones[b] for rig, bones in bones_by_rig for b in bones]
    with bpy.context.temp_override(object=active, active_object=active, selected_pose_bones=pbs,
                                   active_pose_bone=pbs[0] if pbs else None):
        return getattr(bpy.ops.aesthetic, op)(**props)


def changed_paths(bu, before, after):
    return {k[1] for k in before if isinstance(k, tuple) and bu.differences({k: before[k]}, {k: after[k]})}


def test_multi_object_pose_mode_edits_every_rig_with_selected_bones(ext, bu, blender):
    a, b = keyed(bu, "A"), keyed(bu, "B")
    assert a.animation_data.action != b.animation_data.action
    snap_a, snap_b = bu.snapshot(a.animation_data.action), bu.snapshot(b.animation_data.action)
    assert call_rigs(blender, "amplitude", a, [(a, ["spine"]), (b, ["upper_arm.L", "forearm.L"])],
                     factor=1.6) == {"FINISHED"}
    assert changed_paths(bu, snap_a, bu.snapshot(a.animation_data.action)) == {'pose.bones["spine"].rotation_euler'}
    assert changed_paths(bu, snap_b, bu.snapshot(b.animation_data.action)) == {
        'pose.bones["upper_arm.L"].rotation_quaternion', 'pose.bones["forearm.L"].rotation_euler'}


def test_multi_object_error_on_one_rig_changes_no_rig(ext, bu, blender):
    a, b = keyed(bu, "A"), keyed(bu, "B")
    bu.channelbag(b).fcurves[0].keyframe_points[1].co.y = float("nan")
    before = snapshots(blender, bu)
    with pytest.raises(RuntimeError, match="B: .*NaN or infinite"):
        call_rigs(blender, "amplitude", a, [(a, ["spine", "hips"]), (b, ["hips"])], factor=1.6)
    unchanged(blender, bu, before)
    # One action shared by two rigs would be edited twice: refused.
    b.animation_data.action = a.animation_data.action
    b.animation_data.action_slot = a.animation_data.action_slot
    with pytest.raises(RuntimeError, match="play the same action"):
        call_rigs(blender, "amplitude", a, [(a, ["spine"]), (b, ["hips"])], factor=1.6)
    unchanged(blender, bu, before)


def test_multi_rig_summary_names_each_rig(ext):
    run = ext.operators.run
    results = [run.EditResult(2, ["x", "y"], [], 3, rig="A"), run.EditResult(1, ["z"], [], 3, rig="B")]
    text = run.summarise("Amplitude", results)
    assert text.startswith("Amplitude on 2 rigs: ") and "A: 2 channel(s)" in text and "B: 1 channel(s)" in text


# -- item 21: what the reports say ---------------------------------------------------------------------------------
def test_tension_reports_the_transitions_it_set(ext, bu, blender):
    obj = keyed(bu)
    E, run = ext.aesthetic_edits.edits, ext.operators.run
    result = run.apply_to_object(obj, [E.Tension(value=0.9)], run.EditOptions())
    ad = obj.animation_data
    stored = ext.operators.fcurve_adapter.tension_entries(ad.action, ad.action_slot)
    n = sum(len(entry["values"]) for entry in stored.values())
    assert n == 14  # 7 bones, two moving transitions each (the middle segment is a hold)
    assert result.tension_set == n
    text = result.summary("Tension")
    assert "0 channel(s)" not in text and f"tension set on {n} transition(s)" in text, text
    again = run.apply_to_object(obj, [E.Tension(value=0.9)], run.EditOptions())
    assert again.summary("Tension") == "Tension: nothing to change"


def test_past_the_scene_end_note_only_when_this_edit_moved_the_end(ext, bu, blender):
    obj = keyed(bu)
    blender.context.scene.frame_end = 36
    E, run = ext.aesthetic_edits.edits, ext.operators.run
    first = run.apply_to_object(obj, [E.Succession(offset=0.2)], run.EditOptions())
    assert any("past the scene's end (36)" in n for n in first.notes), first.notes
    later = run.apply_to_object(obj, [E.Amplitude(factor=1.3)], run.EditOptions())
    assert later.changed and not any("past the scene's end" in n for n in later.notes), later.notes


# -- item 17: NLA ----------------------------------------------------------------------------------------------------
def to_strip(bu, obj, start=10.0):
    """Push the rig's action down into an NLA strip starting at `start` (no active action left)."""
    ad = obj.animation_data
    action = ad.action
    strip = ad.nla_tracks.new().strips.new(action.name, int(start), action)
    ad.action = None
    return strip


def tweak(obj, strip):
    ad = obj.animation_data
    track = next(t for t in ad.nla_tracks if strip.name in t.strips)
    ad.nla_tracks.active = track
    strip.select = True
    ad.use_tweak_mode = True
    assert ad.use_tweak_mode and ad.action == strip.action


def test_motion_only_in_nla_strips_says_how_to_edit_it(ext, bu, blender):
    obj = keyed(bu)
    to_strip(bu, obj)
    before = snapshots(blender, bu)
    with pytest.raises(RuntimeError, match="NLA strips only: select a strip in the NLA Editor and press Tab"):
        call(blender, "amplitude", obj, only_selected=False, factor=1.5)
    run = ext.operators.run
    with pytest.raises(ext.operators.fcurve_adapter.MappingError, match="tweak mode"):
        run.apply_to_object(obj, [ext.aesthetic_edits.edits.Amplitude(factor=1.5)], run.EditOptions())
    unchanged(blender, bu, before)


@pytest.mark.parametrize("scale,repeat", [(1.0, 1.0), (2.0, 1.0), (1.0, 2.0)])
def test_tweak_mode_edit_extends_the_strip_and_reports_scene_time(ext, bu, blender, scale, repeat):
    obj = keyed(bu)
    strip = to_strip(bu, obj, start=10.0)
    strip.use_sync_length = False  # the strip's range is only what it is set to
    strip.scale, strip.repeat = scale, repeat
    tweak(obj, strip)
    blender.context.scene.frame_end = 40
    action = obj.animation_data.action
    E, run = ext.aesthetic_edits.edits, ext.operators.run
    result = run.apply_to_object(obj, [E.Succession(offset=0.2)], run.EditOptions())
    end = max(fc.keyframe_points[-1].co.x for fc in bu.channelbag(obj).fcurves)
    assert end > 32.5, "the succession should have delayed the last keys"
    assert strip.action_frame_start == 1.0 and strip.action_frame_end == pytest.approx(end, abs=1e-4)
    expected = 10.0 + (end - 1.0) * scale * repeat
    assert strip.frame_end == pytest.approx(expected, abs=1e-3)
    assert any(f"to scene frame {expected:.1f}" in n for n in result.notes), result.notes
    assert any(f"runs to frame {expected:.1f}, past the scene's end (40)" in n for n in result.notes), result.notes
    # Out of tweak mode the strip plays the delayed end instead of clipping it.
    obj.animation_data.use_tweak_mode = False
    scene = blender.context.scene
    scene.frame_set(int(np.floor(10.0 + (end - 1.0) * scale)))  # the first repeat's last frame
    late = obj.pose.bones["forearm.R"].rotation_quaternion[0]
    assert late == pytest.approx(0.96593, abs=2e-3), "the strip must play the action to its new last key"


def test_extending_a_strip_says_when_later_strips_make_room(ext, bu, blender):
    obj = keyed(bu)
    action = obj.animation_data.action
    strip = to_strip(bu, obj, start=10.0)
    track = next(t for t in obj.animation_data.nla_tracks if strip.name in t.strips)
    after = track.strips.new("After", 50, action.copy())
    tweak(obj, strip)
    E, run = ext.aesthetic_edits.edits, ext.operators.run
    result = run.apply_to_object(obj, [E.Succession(offset=0.2)], run.EditOptions())
    assert strip.frame_end > 50.0, "the delayed end runs past where the next strip started"
    assert after.frame_start >= strip.frame_end  # Blender never overlaps strips on a track
    # Blender 4.4 names a new strip after its action whatever name it is given: use the name it got.
    assert any(f"moved later to make room: {after.name}" in n for n in result.notes), result.notes


def test_a_strip_playing_part_of_its_action_is_left_as_set(ext, bu, blender):
    obj = keyed(bu)
    strip = to_strip(bu, obj, start=10.0)
    strip.action_frame_end = 20.0  # the animator plays frames 1-20 of the action only
    frame_end = strip.frame_end
    tweak(obj, strip)
    E, run = ext.aesthetic_edits.edits, ext.operators.run
    result = run.apply_to_object(obj, [E.Succession(offset=0.2)], run.EditOptions())
    assert strip.action_frame_end == 20.0 and strip.frame_end == frame_end
    assert any("plays action frames 1-20 only" in n for n in result.notes), result.notes
    assert not any("past the scene's end" in n for n in result.notes)


# -- found by a fresh user: scripts' options and labels checked in words ------------------------------------------
@pytest.mark.parametrize("options,expect", [
    (dict(tolerance_deg=float("nan")), "tolerance_deg must be a number from 0.1 to 45"),
    (dict(tolerance_deg=-5), "tolerance_deg must be a number from 0.1 to 45"),
    (dict(key_poses="BOGUS"), "key_poses must be one of AUTO, KEYS, DETECT"),
    (dict(loop="SOMETIMES"), "loop must be one of AUTO, ON, OFF"),
    (dict(pose_window=float("inf")), "pose_window must be a number from 0 to 24"),
    (dict(label=3), "the target label must be text"),
    (dict(bones="spine"), "bones must be a set of bone names"),
    (dict(contacts="yes"), "contacts must be True or False"),
])
def test_script_options_are_checked_in_words(ext, options, expect):
    with pytest.raises(ValueError, match=expect):
        ext.operators.run.EditOptions(**options)


def test_a_label_of_none_is_the_whole_action(ext, bu, blender):
    obj = keyed(bu)
    run, E = ext.operators.run, ext.aesthetic_edits.edits
    result = run.apply_to_object(obj, [E.Amplitude(factor=1.3)], run.EditOptions(label=None))
    assert result.changed


@pytest.mark.parametrize("label,expect", [
    ("Wave_0_1_999", "names DOF 999, but 'Wave' has DOFs 0 to"),
    ("Wave_\u0660_\u0661", "is not a number"),  # Arabic-Indic digits are not label numbers
])
def test_labels_naming_what_is_not_there_are_refused(ext, bu, blender, label, expect):
    obj = keyed(bu)
    before = snapshots(blender, bu)
    with pytest.raises(RuntimeError, match=expect):
        call(blender, "amplitude", obj, only_selected=False, factor=1.5, target=label)
    unchanged(blender, bu, before)


@pytest.mark.parametrize("value", ["2", True, None, [1.5]])
def test_edit_parameters_take_numbers_not_things_that_read_as_numbers(ext, value):
    """Found by a fresh user: Amplitude(factor='2') was read as 2."""
    with pytest.raises(ValueError, match="factor must be a number"):
        ext.aesthetic_edits.edits.Amplitude(factor=value)
