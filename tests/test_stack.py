# SPDX-License-Identifier: GPL-3.0-or-later
"""The non-destructive edit stack (issue 10, sections 2 and 4) in real Blender: every edit is recorded (operators,
live edits), re-editing an entry equals the edit applied on the original, toggling every entry off gives the
original bit for bit, Revert is exact, the stack survives save/reload, undo/redo and action copies, hand edits are
never lost, presets round-trip to disk and apply to a second rig, and the stack's operators poll sensibly."""

from __future__ import annotations

import importlib

import pytest

from test_keeping_work import hand_edit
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


def op(bpy, name, obj, *args, **props):
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        return getattr(bpy.ops.aesthetic, name)(*args, **props)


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
