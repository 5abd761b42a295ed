# SPDX-License-Identifier: GPL-3.0-or-later
"""Restore Original as a fresh user meets it (issue 6, items 2, 17, 20): every rig an edit would edit, bones renamed
since the edit, hand edits after a restore or between edits kept on their own, greyed out when there is nothing to
restore, NLA strips put back, a deleted original said in words."""

from __future__ import annotations

import pytest

from test_keeping_work import hand_edit
from test_operator_options import call_rigs, snapshots, to_strip, tweak, unchanged
from test_operators import call, keyed


@pytest.fixture
def bu(scene):
    import blendutil

    return blendutil


def paths(bu, obj) -> set[str]:
    return {fc.data_path for fc in bu.channelbag(obj).fcurves}


# -- item 20: every rig with selected pose bones, plus the active one ------------------------------------------------
def test_multi_object_restore_restores_every_rig_and_names_each(ext, bu, blender, capfd):
    a, b, c = keyed(bu, "M1"), keyed(bu, "M2"), keyed(bu, "M3")
    before = {r.name: bu.snapshot(r.animation_data.action) for r in (a, b)}
    assert call_rigs(blender, "amplitude", a, [(a, ["spine"]), (b, ["upper_arm.L", "forearm.L"])],
                     factor=1.6) == {"FINISHED"}
    for r in (a, b):
        assert bu.differences(before[r.name], bu.snapshot(r.animation_data.action), ignore_props=True)
    capfd.readouterr()
    assert call_rigs(blender, "restore_original", a, [(a, ["spine"]), (b, ["upper_arm.L"]), (c, ["hips"])]) == \
        {"FINISHED"}
    for r in (a, b):
        assert bu.differences(before[r.name], bu.snapshot(r.animation_data.action), ignore_props=True) == [], r.name
    out = capfd.readouterr().out
    assert "Restore Original on 3 rigs" in out and "M1: restored" in out and "M2: restored" in out, out
    assert "M3: not restored, action 'Wave.002' has not been edited: nothing to restore" in out, out


def test_multi_object_restore_with_no_original_anywhere_is_refused(ext, bu, blender):
    a, b = keyed(bu, "M1"), keyed(bu, "M2")
    with pytest.raises(RuntimeError, match="M1: .*has not been edited.*M2: .*has not been edited"):
        call_rigs(blender, "restore_original", a, [(a, ["spine"]), (b, ["hips"])])


# -- item 2 of the restore: bones renamed after the edit --------------------------------------------------------------
@pytest.mark.parametrize("then", ["restore", "edit again, then restore"])
def test_restore_follows_a_bone_renamed_after_the_edit(ext, bu, blender, capfd, then):
    """The original follows the rename at restore, or already at the next edit (which keeps it)."""
    obj = keyed(bu)
    before = bu.snapshot(obj.animation_data.action)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    obj.data.bones["forearm.L"].name = "lower_arm.L"
    assert 'pose.bones["lower_arm.L"].rotation_euler' in paths(bu, obj)  # Blender renamed the action's paths
    capfd.readouterr()
    if then != "restore":  # the edit stack takes the new name at the next edit, and says so there
        assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
        assert "the edit stack follows bone 'forearm.L', renamed 'lower_arm.L'" in capfd.readouterr().out
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    if then == "restore":
        assert "bone 'forearm.L' was renamed 'lower_arm.L'" in capfd.readouterr().out
    assert 'pose.bones["forearm.L"].rotation_euler' not in paths(bu, obj)
    old, new = 'pose.bones["forearm.L"].rotation_euler', 'pose.bones["lower_arm.L"].rotation_euler'
    expected = {(k[0], new if k[1] == old else k[1], k[2]) if isinstance(k, tuple) else k: v
                for k, v in before.items()}
    for key, keys in expected.items():
        if isinstance(key, tuple) and key[1] == new:
            keys["group"] = "lower_arm.L"
    assert bu.differences(expected, bu.snapshot(obj.animation_data.action), ignore_props=True) == []
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.3) == {"FINISHED"}, "the rig still edits"


def test_an_unclear_rename_is_refused_and_changes_nothing(ext, bu, blender):
    obj = keyed(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    cb = bu.channelbag(obj)
    cb.fcurves.remove(cb.fcurves[0])  # a curve deleted by hand: the curves' places no longer tell the two apart
    obj.data.bones["upper_arm.L"].name = "arm_a"
    obj.data.bones["upper_arm.R"].name = "arm_b"
    before = snapshots(blender, bu)
    with pytest.raises(RuntimeError, match="'upper_arm.L'.*renamed to any of 'arm_a', 'arm_b'.*nothing was restored"):
        call(blender, "restore_original", obj)
    unchanged(blender, bu, before)


# -- item 3: hand edits after a restore, and between two edits --------------------------------------------------------
def test_hand_edits_after_a_restore_are_in_the_next_original(ext, bu, blender):
    obj = keyed(bu)
    act = obj.animation_data.action
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    assert not ext.operators.originals.has_original(obj) and "Wave [original]" not in blender.data.actions
    hand_edit(bu, obj, 'pose.bones["forearm.L"].rotation_euler', 0, 2, 0.3)  # new keys after the restore
    keyed_by_hand = bu.snapshot(act)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    assert bu.differences(keyed_by_hand, bu.snapshot(act), ignore_props=True) == [], "the new keys are back"
    assert "Wave [before restore]" not in blender.data.actions, "nothing was changed by hand since the edit"


def test_undo_brings_back_the_released_original(ext, bu, blender):
    obj = keyed(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    edited = bu.snapshot(obj.animation_data.action)
    blender.ops.ed.undo_push(message="before restore")
    with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        assert blender.ops.aesthetic.restore_original('EXEC_DEFAULT', True) == {"FINISHED"}
    assert "Wave [original]" not in blender.data.actions
    blender.ops.ed.undo()
    obj = blender.data.objects["Rig"]
    assert bu.differences(edited, bu.snapshot(obj.animation_data.action), ignore_props=True) == []
    assert ext.operators.originals.has_original(obj) and "Wave [original]" in blender.data.actions
    assert call(blender, "restore_original", obj) == {"FINISHED"}


def test_hand_edits_between_two_edits_are_kept_and_said(ext, bu, blender, capfd):
    obj = keyed(bu)
    act = obj.animation_data.action
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    hand_edit(bu, obj)
    by_hand = bu.snapshot(act)
    capfd.readouterr()
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    assert "changed by hand since the last aesthetic edit: they are kept as they were in 'Wave [hand edits]'" in \
        capfd.readouterr().out
    kept = blender.data.actions["Wave [hand edits]"]
    assert kept.use_fake_user and bu.differences(by_hand, bu.snapshot(kept), ignore_props=True) == []
    n = len(blender.data.actions)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.2) == {"FINISHED"}
    assert len(blender.data.actions) == n, "no hand edits since the last edit: nothing more kept"


# -- item 4: greyed out when there is nothing to restore --------------------------------------------------------------
def test_restore_is_greyed_out_with_nothing_to_restore(ext, bu, blender):
    obj = keyed(bu)

    def poll():
        with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=[]):
            return blender.ops.aesthetic.restore_original.poll()

    blender.context.view_layer.objects.active = obj
    assert not poll(), "a never-edited action"
    with pytest.raises(RuntimeError, match="Action 'Wave' has not been edited: nothing to restore"):
        call(blender, "restore_original", obj)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    assert poll()
    copy = obj.animation_data.action.copy()
    obj.animation_data.action = copy
    obj.animation_data.action_slot = copy.slots[0]
    assert poll(), "an unedited copy reverts to its own copy of the original (issue 10's edit stack)"
    copy.aesthetic_stack.stacks.clear()  # a copy as the release before the stack left it: no stack
    assert not poll(), "an unedited copy"
    with pytest.raises(RuntimeError, match="has not been edited since it was copied: nothing to restore"):
        call(blender, "restore_original", obj)


# -- item 6: the kept original deleted --------------------------------------------------------------------------------
def test_a_deleted_original_is_said_to_be_missing(ext, bu, blender):
    obj = keyed(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    blender.data.actions.remove(blender.data.actions["Wave [original]"])
    before = snapshots(blender, bu)
    with pytest.raises(RuntimeError, match=r"kept original of 'Wave' \('Wave \[original\]'\) is missing: it was "
                                           "deleted, so nothing can be restored"):
        call(blender, "restore_original", obj)
    unchanged(blender, bu, before)


# -- item 17: NLA strips an edit changed in tweak mode ----------------------------------------------------------------
def test_restore_in_tweak_mode_puts_the_strips_back(ext, bu, blender, capfd):
    obj = keyed(bu)  # keys on frames 1-32
    action = obj.animation_data.action
    s1 = to_strip(bu, obj, start=1.0)
    track = next(t for t in obj.animation_data.nla_tracks if s1.name in t.strips)
    s2 = track.strips.new("S2", 35, action.copy())  # a 3-frame gap after S1
    spans = [(s.frame_start, s.frame_end, s.action_frame_start, s.action_frame_end) for s in (s1, s2)]
    assert spans[0][:2] == (1.0, 32.0) and spans[1][:2] == (35.0, 66.0)
    keys = bu.snapshot(action)
    tweak(obj, s1)
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    assert s1.frame_end > 40 and s2.frame_start >= s1.frame_end, "the edit extended S1 and Blender pushed S2"
    capfd.readouterr()
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    out = capfd.readouterr().out
    assert bu.differences(keys, bu.snapshot(action), ignore_props=True) == []
    assert [(s.frame_start, s.frame_end, s.action_frame_start, s.action_frame_end) for s in (s1, s2)] == spans
    # Blender 4.4 names a new strip after its action whatever name it is given: use the name it got.
    assert "plays action frames 1-32 again" in out and f"back where they were: {s2.name} (35-66)" in out, out


def test_revert_in_tweak_mode_puts_back_the_other_strips_of_the_same_action(ext, bu, blender, capfd):
    """Found by a reviewer: one action in two strips on a track ('Main' at 1, 'Later' at 40) and a third on another
    track ('Other', followed by a strip of another action). Blender syncs the length of every strip playing the
    tweaked action when tweak mode is left, and pushes the strips after them along: Revert puts them all back."""
    obj = keyed(bu)  # keys on frames 1-32
    ad, action = obj.animation_data, obj.animation_data.action
    main = to_strip(bu, obj, start=1.0)
    track = next(t for t in ad.nla_tracks if main.name in t.strips)
    later = track.strips.new("Later", 40, action)  # the same clip played again later on the track
    other_track = ad.nla_tracks.new()
    other = other_track.strips.new("Other", 10, action)  # and once more on another track
    after = other_track.strips.new("After", 45, action.copy())  # another action, after it
    strips = (main, later, other, after)
    def spans():
        return [(s.frame_start, s.frame_end, s.action_frame_start, s.action_frame_end) for s in strips]

    before, keys = spans(), bu.snapshot(action)
    assert before == [(1, 32, 1, 32), (40, 71, 1, 32), (10, 41, 1, 32), (45, 76, 1, 32)]
    for s in strips:
        s.select = False
    tweak(obj, main)
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    end = main.action_frame_end
    assert end > 41 and later.frame_start >= main.frame_end, "the edit lengthened Main and Blender pushed Later"
    ad.use_tweak_mode = False  # an everyday move: Blender syncs Later's and Other's length, and pushes After
    assert later.action_frame_end == end and other.action_frame_end == end and after.frame_start >= other.frame_end
    tweak(obj, main)
    capfd.readouterr()
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    out = capfd.readouterr().out
    assert bu.differences(keys, bu.snapshot(action), ignore_props=True) == []
    assert spans() == before
    assert f"the NLA strip '{main.name}' plays action frames 1-32 again" in out, out
    assert f"the NLA strip '{later.name}' on track '{track.name}', which plays the same action, plays action " \
           "frames 1-32 again" in out, out
    assert f"the NLA strip '{other.name}' on track '{other_track.name}', which plays the same action" in out, out
    assert f"the strips after it on track '{track.name}' are back where they were: {later.name} (40-71)" in out, out
    assert f"the strips Blender pushed along track '{other_track.name}' are back where they were: " \
           f"{after.name} (45-76)" in out, out


def test_revert_leaves_a_strip_of_the_same_action_the_animator_changed_and_says_so(ext, bu, blender, capfd):
    obj = keyed(bu)
    ad, action = obj.animation_data, obj.animation_data.action
    main = to_strip(bu, obj, start=1.0)
    track = next(t for t in ad.nla_tracks if main.name in t.strips)
    later = track.strips.new("Later", 40, action)
    main.select = later.select = False
    tweak(obj, main)
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    ad.use_tweak_mode = False
    later.action_frame_start, later.action_frame_end = 5, 20  # the animator plays part of the clip there
    at = (later.frame_start, later.frame_end)
    tweak(obj, main)
    capfd.readouterr()
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    out = capfd.readouterr().out
    assert (main.frame_start, main.frame_end, main.action_frame_start, main.action_frame_end) == (1, 32, 1, 32)
    assert (later.frame_start, later.frame_end, later.action_frame_start, later.action_frame_end) == (*at, 5, 20)
    assert f"the NLA strip '{later.name}' on track '{track.name}' plays action frames 5-20, which no edit gave " \
           "(changed since the edit): left as it is; before the first edit it played 1-32" in out, out
    assert f"the NLA strip '{later.name}' on track '{track.name}' was moved or resized since the edit: left at " \
           f"{at[0]:g}-{at[1]:g} (it was at 40-71)" in out, out
