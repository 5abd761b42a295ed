# SPDX-License-Identifier: GPL-3.0-or-later
"""The edit operators as users and batch jobs meet them: headless, bad input refused with nothing changed, neutral
edits exact, unselected bones untouched, originals restorable, undo."""

from __future__ import annotations

import numpy as np
import pytest

OPS = ("succession", "amplitude", "extent", "tension")


@pytest.fixture
def bu(scene):
    import blendutil

    return blendutil


def keyed(bu, name="Rig"):
    obj = bu.make_rig(name)
    bu.new_action(obj, "Wave")
    frames = np.array([1, 12, 20, 32], float)
    q = np.array([[1, 0, 0, 0], [0.92388, 0.38268, 0, 0], [0.92388, 0.38268, 0, 0], [0.96593, 0, 0.25882, 0]])
    for bone in ("hips", "upper_arm.L", "forearm.R", "upper_arm.R"):  # all QUATERNION in CHAIN_RIG
        bu.key_bone(obj, bone, frames, q)
    bu.key_bone(obj, "spine", frames, np.radians([[0, 0, 0], [20, 5, 0], [20, 5, 0], [-10, 0, 5]]))
    bu.key_bone(obj, "forearm.L", frames, np.radians([[0, 0, 0], [40, 0, 0], [40, 0, 0], [10, 0, 0]]))
    bu.key_bone(obj, "neck", frames, [[0, 0, 1, 0], [0.3, 1, 0, 0], [0.3, 1, 0, 0], [0.2, 0, 1, 0]])
    return obj


def call(bpy, op, obj, bones=None, **props):
    bpy.context.view_layer.objects.active = obj
    pbs = [obj.pose.bones[b] for b in bones] if bones is not None else list(obj.pose.bones)
    with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=pbs, active_pose_bone=pbs[0]
                                   if pbs else None):
        return getattr(bpy.ops.aesthetic, op)(**props)


def strong(op):
    return {"succession": dict(offset=0.2), "amplitude": dict(factor=1.5), "extent": dict(factor=0.5),
            "tension": dict(value=0.9)}[op]


def test_operators_registered_with_stable_names(ext, blender):
    for op in OPS + ("restore_original",):
        cls = getattr(blender.types, f"AESTHETIC_OT_{op}")
        assert cls.is_registered
        assert cls.bl_idname == f"aesthetic.{op}"
        assert {"REGISTER", "UNDO"} <= set(cls.bl_options)
    def props(op):
        return getattr(blender.ops.aesthetic, op).get_rna_type().properties

    assert props("succession")["direction"].enum_items.keys() == ["FORWARD", "REVERSE"]
    assert {"offset", "only_selected", "target"} <= set(props("succession").keys())
    assert {"factor", "reference"} <= set(props("amplitude").keys())
    assert props("extent")["method"].enum_items.keys() == ["SHOULDER", "REACH"] and "factor" in props("extent")
    assert "value" in props("tension")


@pytest.mark.parametrize("op", OPS)
def test_each_operator_runs_headless_and_changes_only_selected(ext, bu, blender, op):
    obj = keyed(bu)
    action = obj.animation_data.action
    before = bu.snapshot(action)
    bones = ["hips", "spine", "upper_arm.L", "forearm.L"]
    assert call(blender, op, obj, bones=bones, only_selected=True, **strong(op)) == {"FINISHED"}
    after = bu.snapshot(action)
    changed = [k for k in before if isinstance(k, tuple) and bu.differences({k: before[k]}, {k: after[k]})]
    untouched = [k for k in before if isinstance(k, tuple) and not any(f'"{b}"' in k[1] for b in bones)]
    for key in untouched:
        assert bu.differences({key: before[key]}, {key: after[key]}) == [], f"unselected {key} changed"
    if op == "tension":
        assert "aesthetic_tension" in action and not changed
    else:
        assert changed, f"{op} changed nothing"
    assert isinstance(ext.operators.originals.original_of(obj), blender.types.Action)


@pytest.mark.parametrize("op,neutral", [("succession", dict(offset=0.0)), ("amplitude", dict(factor=1.0)),
                                        ("extent", dict(factor=1.0)), ("extent", dict(factor=1.0, method="REACH"))])
def test_neutral_edits_change_nothing(ext, bu, blender, op, neutral):
    obj = keyed(bu)
    before = bu.snapshot(obj.animation_data.action)
    n_actions = len(blender.data.actions)
    assert call(blender, op, obj, only_selected=False, **neutral) == {"FINISHED"}
    assert bu.differences(before, bu.snapshot(obj.animation_data.action)) == []
    assert len(blender.data.actions) == n_actions, "a neutral edit must not even make a backup"


def test_restore_original_is_bit_exact_after_several_edits(ext, bu, blender, tmp_path):
    obj = keyed(bu)
    action = obj.animation_data.action
    before = bu.snapshot(action)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.7) == {"FINISHED"}
    assert call(blender, "succession", obj, only_selected=False, offsets="0.2, 0.3") == {"FINISHED"}
    assert call(blender, "tension", obj, only_selected=False, value=0.2) == {"FINISHED"}
    assert bu.differences(before, bu.snapshot(action), ignore_props=True)
    path = tmp_path / "edited.blend"
    blender.ops.wm.save_as_mainfile(filepath=str(path))  # the original survives a save (fake user)
    blender.ops.wm.open_mainfile(filepath=str(path))
    obj = blender.data.objects["Rig"]
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    assert bu.differences(before, bu.snapshot(obj.animation_data.action), ignore_props=True) == []
    assert "aesthetic_tension" not in obj.animation_data.action


def test_undo_restores_keys(ext, bu, blender):
    obj = keyed(bu)
    before = bu.snapshot(obj.animation_data.action)
    blender.ops.ed.undo_push(message="before")
    blender.context.view_layer.objects.active = obj
    with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        assert blender.ops.aesthetic.amplitude('EXEC_DEFAULT', True, factor=2.0, only_selected=False) == {"FINISHED"}
    obj = blender.data.objects["Rig"]
    assert bu.differences(before, bu.snapshot(obj.animation_data.action), ignore_props=True)
    blender.ops.ed.undo()
    obj = blender.data.objects["Rig"]
    assert bu.differences(before, bu.snapshot(obj.animation_data.action)) == []


# -- bad input -------------------------------------------------------------------------------------------------
def refused(ext, bpy, obj, expect: str, op="amplitude", **props):
    """The operator cancels, the adapter names the problem, and nothing in the file changed."""
    fa = ext.operators.fcurve_adapter
    import blendutil

    snaps = {a.name: blendutil.snapshot(a) for a in bpy.data.actions}
    n = len(bpy.data.actions)
    if obj is not None and obj.type == "ARMATURE":
        try:
            result = call(bpy, op, obj, only_selected=False, **(props or strong(op)))
        except RuntimeError as error:  # bpy.ops raises on an operator's ERROR report
            assert "Error" in str(error) or "poll()" in str(error)
            result = "raised"
    else:
        bpy.context.view_layer.objects.active = obj
        with bpy.context.temp_override(object=obj, active_object=obj):
            result = getattr(bpy.ops.aesthetic, op).poll() and getattr(bpy.ops.aesthetic, op)(**strong(op))
    assert result in ({"CANCELLED"}, False, "raised")
    with pytest.raises((fa.MappingError, ValueError), match=expect):
        ext.operators.run.apply_to_object(obj, [ext.aesthetic_edits.edits.Amplitude(factor=1.5)],
                                          ext.operators.run.EditOptions())
    assert len(bpy.data.actions) == n
    for a in bpy.data.actions:
        assert blendutil.differences(snaps[a.name], blendutil.snapshot(a)) == [], f"{a.name} changed"


def test_refuses_non_armature(ext, bu, blender):
    mesh = blender.data.objects.new("Box", blender.data.meshes.new("Box"))
    blender.context.scene.collection.objects.link(mesh)
    refused(ext, blender, mesh, "not an armature")


def test_refuses_missing_animation_action_slot_or_keys(ext, bu, blender):
    obj = bu.make_rig()
    refused(ext, blender, obj, "no animation data")
    obj.animation_data_create()
    refused(ext, blender, obj, "no action")
    act = blender.data.actions.new("Empty")
    obj.animation_data.action = act
    refused(ext, blender, obj, "no slot|no F-curves")
    slot = act.slots.new(id_type='OBJECT', name="Other")
    obj.animation_data.action_slot = slot
    refused(ext, blender, obj, "no F-curves")


def test_refuses_nan_keys(ext, bu, blender):
    obj = keyed(bu)
    fc = bu.channelbag(obj).fcurves[0]
    fc.keyframe_points[1].co.y = float("nan")
    refused(ext, blender, obj, "NaN or infinite")


def test_refuses_curves_of_missing_bones_unless_skipped(ext, bu, blender):
    obj = keyed(bu)
    bu.write_curve(obj, 'pose.bones["gone"].rotation_quaternion', 0, [1, 10], [1, 0.5], "gone")
    refused(ext, blender, obj, "no bone 'gone'")
    before = bu.snapshot(obj.animation_data.action)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5, skip_unusable=True) == {"FINISHED"}
    after = bu.snapshot(obj.animation_data.action)
    key = next(k for k in before if isinstance(k, tuple) and "gone" in k[1])
    assert bu.differences({key: before[key]}, {key: after[key]}) == []


def test_refuses_keys_in_an_inactive_rotation_mode(ext, bu, blender):
    obj = keyed(bu)
    bu.write_curve(obj, 'pose.bones["hips"].rotation_euler', 0, [1, 10], [0, 0.5], "hips")  # hips is QUATERNION
    refused(ext, blender, obj, "rotates in QUATERNION mode")


def linked_rig(bu, blender, tmp_path, prepare=None):
    """A local rig playing the action 'LibWave' linked from a library file (read-only here); `prepare(obj)` runs on
    the library's rig before it is saved (an edit, a contact). Returns (rig, linked action)."""
    obj = keyed(bu, "Lib")
    if prepare is not None:
        prepare(obj)
    lib_action = obj.animation_data.action
    lib_action.use_fake_user = True
    lib_action.name = "LibWave"
    path = tmp_path / "library.blend"
    blender.ops.wm.save_as_mainfile(filepath=str(path))
    blender.ops.wm.read_homefile(use_empty=True)
    with blender.data.libraries.load(str(path), link=True) as (src, dst):
        dst.actions = ["LibWave"]
    linked = blender.data.actions["LibWave"]
    assert linked.library is not None
    rig = bu.make_rig()
    rig.animation_data_create()
    rig.animation_data.action = linked
    if rig.animation_data.action_slot is None and len(linked.slots):
        rig.animation_data.action_slot = linked.slots[0]
    blender.context.view_layer.objects.active = rig
    return rig, linked


def test_refuses_linked_read_only_action(ext, bu, blender, tmp_path):
    rig, _ = linked_rig(bu, blender, tmp_path)
    refused(ext, blender, rig, "linked from")


def test_contacts_are_not_set_on_a_linked_action(ext, bu, blender, tmp_path):
    """Add and Clear Contacts store on the action: on a linked one the change would be lost when the file is saved
    (it was, silently), so both poll False with the reason and refuse from scripts, changing nothing."""
    rig, linked = linked_rig(bu, blender, tmp_path,
                             lambda obj: ext.operators.contacts.add_contact(obj.animation_data.action, "spine", 10, 20))
    ops = blender.ops.aesthetic
    with blender.context.temp_override(object=rig, active_object=rig, active_pose_bone=rig.pose.bones["spine"]):
        assert not ops.add_contact.poll() and not ops.clear_contacts.poll()
        for call_op in (lambda: ops.add_contact(first=30, last=40), lambda: ops.clear_contacts(all_bones=True)):
            with pytest.raises(RuntimeError, match="linked from .* read-only"):
                call_op()
    assert ext.operators.contacts.read_contacts(linked) == {"spine": [[10.0, 20.0]]}


def test_refuses_unknown_target_label(ext, bu, blender):
    obj = keyed(bu)
    before = bu.snapshot(obj.animation_data.action)
    with pytest.raises(RuntimeError, match="matches no pose"):  # bpy.ops raises on an operator's ERROR report
        call(blender, "amplitude", obj, only_selected=False, factor=1.5, target="Wave_3_9")
    assert bu.differences(before, bu.snapshot(obj.animation_data.action)) == []
    with pytest.raises(ValueError, match="matches no pose"):
        ext.operators.run.apply_to_object(obj, [ext.aesthetic_edits.edits.Amplitude(factor=1.5)],
                                          ext.operators.run.EditOptions(label="Wave_3_9"))


@pytest.mark.parametrize("name", ["Walk[v2]", "Walk [v2]", "Shot [hand edits]", "Walk*", "Walk?", "W[!a]lk"])
def test_target_labels_on_action_names_with_brackets_and_stars(ext, bu, blender, name):
    """An action's name in a label is its own characters, not a pattern: `Walk [v2]_0_1` targets pose 1 of
    `Walk [v2]` (the `[hand edits]` copies the README says to assign have such names), and `Walk*_0_1` does not
    target another action."""
    obj = keyed(bu)
    action = obj.animation_data.action
    action.name = name
    before = bu.snapshot(action)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5, target=f"{name}_0_1") == {"FINISHED"}
    assert bu.differences(before, bu.snapshot(action)) != []
    other = keyed(bu, "Other")
    other.animation_data.action.name = "Walk01"
    with pytest.raises(RuntimeError, match="names action"):
        call(blender, "amplitude", other, only_selected=False, factor=1.5, target=f"{name}_0_1")


def test_no_selection_is_refused(ext, bu, blender):
    obj = keyed(bu)
    before = bu.snapshot(obj.animation_data.action)
    with pytest.raises(RuntimeError, match="No pose bones selected"):
        call(blender, "amplitude", obj, bones=[], only_selected=True, factor=1.5)
    assert bu.differences(before, bu.snapshot(obj.animation_data.action)) == []


def test_pose_structure_survives_a_succession(ext, bu, blender):
    """A succession staggers the key columns poses were read from; the recorded structure keeps their labels."""
    obj = keyed(bu)
    assert call(blender, "succession", obj, only_selected=False, offsets="0.2, 0.3") == {"FINISHED"}
    action = obj.animation_data.action
    assert "aesthetic_structure" in action
    fa, ae = ext.operators.fcurve_adapter, ext.aesthetic_edits
    mapping = fa.read(obj)
    again = ae.build_action(action.name, mapping.representation, mapping.markers,
                            tolerance=np.radians(4.0), structure=fa.read_structure(action))
    fresh = ae.build_action(action.name, fa.read(obj).representation, mapping.markers)
    assert len(again.poses) == 2 and len(fresh.poses) > 2, "without the record the staggered keys look like poses"
    # Per-pose offsets and pose labels still mean the animator's poses.
    assert call(blender, "succession", obj, only_selected=False, offsets="0.1, 0.1") == {"FINISHED"}
    before = bu.snapshot(action)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5, target="Wave_0_1") == {"FINISHED"}
    after = bu.snapshot(action)
    changed = {k[1] for k in before if isinstance(k, tuple) and bu.differences({k: before[k]}, {k: after[k]})}
    assert len(changed) >= 6, changed


def test_hand_edited_keys_drop_the_recorded_structure(ext, bu, blender):
    obj = keyed(bu)
    assert call(blender, "succession", obj, only_selected=False, offset=0.1) == {"FINISHED"}
    for fc in bu.channelbag(obj).fcurves:  # the animator deletes the spine's second key by hand
        if fc.data_path == 'pose.bones["spine"].rotation_euler':
            fc.keyframe_points.remove(fc.keyframe_points[1])
    fa, ae = ext.operators.fcurve_adapter, ext.aesthetic_edits
    mapping = fa.read(obj)
    action = obj.animation_data.action
    assert ae.build_action(action.name, mapping.representation, mapping.markers, tolerance=np.radians(4.0),
                           structure=fa.read_structure(action)).structure() == \
        ae.build_action(action.name, fa.read(obj).representation, mapping.markers).structure()


def test_amplitude_respects_limit_rotation_constraints(ext, bu, blender):
    obj = keyed(bu)
    pb = obj.pose.bones["forearm.L"]  # Euler ZXY, keyed 0 -> 40 deg about X
    con = pb.constraints.new('LIMIT_ROTATION')
    con.owner_space = 'LOCAL'
    con.use_limit_x, con.min_x, con.max_x = True, np.radians(-5), np.radians(45)
    assert call(blender, "amplitude", obj, only_selected=False, factor=3.0) == {"FINISHED"}
    fx = next(f for f in bu.channelbag(obj).fcurves if f.data_path == 'pose.bones["forearm.L"].rotation_euler'
              and f.array_index == 0)
    xs = np.array([k.co.y for k in fx.keyframe_points])
    assert np.degrees(xs.max()) == pytest.approx(45, abs=1e-3) and np.degrees(xs.min()) >= -5 - 1e-3


def test_extent_arm_chains_can_be_named(ext, bu, blender):
    rig = [("hips", None, (0, 0, 1.0), (0, 0, 1.2), "QUATERNION"),
           ("chest", "hips", (0, 0, 1.2), (0, 0, 1.5), "QUATERNION"),
           ("bone_a.L", "chest", (0.2, 0, 1.45), (0.5, 0, 1.45), "QUATERNION"),
           ("bone_b.L", "bone_a.L", (0.5, 0, 1.45), (0.75, 0, 1.45), "QUATERNION")]
    obj = bu.make_rig("Odd", rig)
    bu.new_action(obj, "Reach")
    frames = np.array([1, 10, 20], float)
    bent = [[1, 0, 0, 0], [0.92388, 0.38268, 0, 0], [0.86603, 0.5, 0, 0]]
    bu.key_bone(obj, "bone_a.L", frames, [[1, 0, 0, 0], [0.96593, 0, 0, 0.25882], [1, 0, 0, 0]])
    bu.key_bone(obj, "bone_b.L", frames, bent)
    with pytest.raises(RuntimeError, match="no arm chains found"):
        call(blender, "extent", obj, only_selected=False, method="REACH", factor=0.8)
    with pytest.raises(RuntimeError, match="no bone"):
        call(blender, "extent", obj, only_selected=False, method="REACH", factor=0.8, arm_chains="nope.L, bone_b.L")
    import blendutil

    before = blendutil.evaluated_matrices(obj, frames, ["bone_a.L", "bone_b.L"])
    assert call(blender, "extent", obj, only_selected=False, method="REACH", factor=0.8,
                arm_chains="bone_a.L, bone_b.L") == {"FINISHED"}
    after = blendutil.evaluated_matrices(obj, frames, ["bone_a.L", "bone_b.L"])

    def reach(m):  # shoulder to the forearm's tail (no hand bone)
        tail = m[:, 1] @ np.array([0, obj.data.bones["bone_b.L"].length, 0, 1])
        return np.linalg.norm(tail[:, :3] - m[:, 0, :3, 3], axis=1)

    assert reach(after).mean() == pytest.approx(0.8 * reach(before).mean(), rel=0.01)
