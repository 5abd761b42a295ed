# SPDX-License-Identifier: GPL-3.0-or-later
"""The sidebar (panels/, issue 10): one tab "Aesthetic" in the 3D View, Graph Editor and Dope Sheet with the same
content; the rig profile and its overrides; every button's operator polls sensibly with no armature, no action, an
NLA-only rig and a linked action.

Panels cannot be drawn in the bpy module (no window), so the sidebar's draw function is run on a recording stand-in
for `UILayout` that keeps what was drawn; every operator and property it names is then checked against the real,
registered ones."""

from __future__ import annotations

import importlib

import pytest

from test_edits_blender import rigify, rigify_file  # noqa: F401  (the module's generated Rigify rig)

from test_keeping_work import linked_override
from test_live import arm_rig


class Layout:
    """Records a draw: labels, operators, props and nested rows/columns/panels, in order."""

    def __init__(self, log=None):
        self.log = [] if log is None else log
        self.enabled = True
        self.alert = False
        self.operator_context = 'EXEC_DEFAULT'
        self.use_property_split = False

    def label(self, text="", icon='NONE'):
        self.log.append(("label", text, icon))

    def operator(self, idname, text="", icon='NONE', **_):
        self.log.append(("operator", idname, self.operator_context, self.enabled))
        return type("Props", (), {})()

    def prop(self, data, name, **_):
        assert hasattr(data, name), f"{data!r} has no property {name}"
        self.log.append(("prop", name))

    def row(self, align=False):
        return Layout(self.log)

    column = row

    def separator(self):
        pass

    def panel(self, idname, default_closed=False):
        return Layout(self.log), Layout(self.log)

    box = row

    def menu(self, menu, text="", icon='NONE', **_):
        self.log.append(("menu", menu))

    def operator_menu_enum(self, idname, prop, text="", icon='NONE'):
        self.log.append(("operator", idname, self.operator_context, self.enabled))

    def template_list(self, list_type, list_id, data, prop, active_data, active_prop, **_):
        assert hasattr(data, prop) and hasattr(active_data, active_prop)
        self.log.append(("list", list_type))


@pytest.fixture
def panels(ext):
    return importlib.import_module(ext.__name__ + ".panels")


@pytest.fixture
def bu(scene):
    import blendutil

    return blendutil


def drawn(panels, blender, obj):
    layout = Layout()
    with blender.context.temp_override(active_object=obj, object=obj):
        panels.draw_sidebar(layout, blender.context)
    return layout.log


def test_one_aesthetic_tab_in_three_editors(ext, scene, blender, panels):
    spaces = {cls.bl_space_type for cls in panels.PANELS}
    assert spaces == {'VIEW_3D', 'GRAPH_EDITOR', 'DOPESHEET_EDITOR'}
    for cls in panels.PANELS:
        assert cls.is_registered and cls.bl_region_type == 'UI' and cls.bl_category == "Aesthetic"
        assert cls.draw is panels._Sidebar.draw  # the same content in each


def test_the_sidebar_shows_the_edits_the_profile_and_the_simulate_pass(ext, scene, blender, panels, bu):
    obj = arm_rig(bu)
    log = drawn(panels, blender, obj)
    ops = [entry[1] for entry in log if entry[0] == "operator"]
    for edit in ("tension", "amplitude", "extent", "succession"):
        assert f"aesthetic.{edit}_slide" in ops and f"aesthetic.{edit}" in ops
    assert all(e[2] == 'INVOKE_DEFAULT' for e in log if e[0] == "operator" and e[1].endswith("_slide"))
    assert {"aesthetic.restore_original", "aesthetic.add_contact"} <= set(ops)
    for idname in ops:  # every button names a registered operator
        group, name = idname.split(".")
        getattr(getattr(blender.ops, group), name).get_rna_type()
    labels = [entry[1] for entry in log if entry[0] == "label"]
    assert "Gesture" in labels
    assert "Root: hips" in labels
    shown = next(t for t in labels if t.startswith("Arm L: "))
    assert shown == "Arm L: upper_arm.L, forearm.L, hand.L (collar shoulder.L)", shown
    # as the Arm Chains field takes it: the shown chain typed there is the same arm
    typed = ext.aesthetic_edits.limbs.parse_arm_chains(shown[len("Arm L: "):].split(" (")[0])
    assert [(c.upper, c.fore, c.hand) for c in typed] == [("upper_arm.L", "forearm.L", "hand.L")]
    assert "aesthetic.simulate" in ops and ("operator", "aesthetic.simulate", 'INVOKE_DEFAULT', True) in log
    assert ("prop", "aesthetic_arm_chains") in log
    assert ("menu", "AESTHETIC_MT_stack_presets") in log  # the edit stack is drawn (panels/stack_ui.py)
    assert "aesthetic.stack_add" in ops


def test_without_arms_the_profile_warns_and_an_override_is_used_by_extent(ext, scene, blender, panels, bu):
    obj = arm_rig(bu)
    for old, new in (("shoulder", "Yoke"), ("upper_arm", "Bicep"), ("forearm", "Lower"), ("hand", "Paw")):
        for side in "LR":
            obj.data.bones[f"{old}.{side}"].name = f"{new}.{side}"
    labels = [e[1] for e in drawn(panels, blender, obj) if e[0] == "label"]
    assert any(t.startswith("No arm chains found by name") for t in labels), labels
    with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        with pytest.raises(RuntimeError, match="no arm chains found"):
            blender.ops.aesthetic.extent(only_selected=False, factor=1.5)
    obj.aesthetic_arm_chains = "Bicep.L, Lower.L, Paw.L; Bicep.R, Lower.R, Paw.R"
    labels = [e[1] for e in drawn(panels, blender, obj) if e[0] == "label"]
    assert "Arm L: Bicep.L, Lower.L, Paw.L (set)" in labels
    assert not any(t.startswith("No arm chains") for t in labels)
    before = obj.animation_data.action.copy()
    with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        assert blender.ops.aesthetic.extent(only_selected=False, factor=1.5) == {'FINISHED'}
    assert bu.differences(bu.snapshot(before), bu.snapshot(obj.animation_data.action), ignore_props=True)
    obj.aesthetic_root = "nope"
    labels = [e[1] for e in drawn(panels, blender, obj) if e[0] == "label"]
    assert "The root joint 'nope' is not a bone of 'Arms'" in labels


@pytest.mark.parametrize("case", ["no armature", "no action", "nla only", "linked"])
def test_every_button_polls_with_a_reason(ext, scene, blender, panels, bu, tmp_path, case):
    bpy = blender
    if case == "no armature":
        obj = bpy.data.objects.new("Empty", None)
        scene.collection.objects.link(obj)
        expected = "Select an armature"
    else:
        obj = arm_rig(bu) if case != "linked" else linked_override(bu, bpy, tmp_path)
        if case == "no action":
            obj.animation_data.action = None
            expected = "no action"
        elif case == "nla only":
            track = obj.animation_data.nla_tracks.new()
            track.strips.new("Gesture", 1, obj.animation_data.action)
            obj.animation_data.action = None
            expected = "NLA strips only"
        else:
            expected = "library override and its action"
    log = drawn(panels, bpy, obj)
    ops = sorted({e[1] for e in log if e[0] == "operator"})
    if case != "linked":
        labels = " ".join(e[1] for e in log if e[0] == "label")
        assert ops == [] and ("Select an armature" in labels or "no action" in labels or "NLA" in labels), labels
        ops = [f"aesthetic.{n}" for n in ("tension", "amplitude", "extent", "succession")]
        ops += [o + "_slide" for o in ops]
    with bpy.context.temp_override(active_object=obj, object=obj, selected_pose_bones=[]):
        for idname in ops:
            group, name = idname.split(".")
            op = getattr(getattr(bpy.ops, group), name)
            assert not op.poll(), f"{idname} polls True with {case}"
        for name in ("amplitude", "amplitude_slide"):
            with pytest.raises(RuntimeError, match=expected):
                getattr(bpy.ops.aesthetic, name)()


def test_the_profile_follows_renames_and_checks_overrides_as_the_edits_do(ext, scene, blender, panels, bu):
    obj = arm_rig(bu)

    def labels():
        return [e[1] for e in drawn(panels, blender, obj) if e[0] == "label"]

    assert "Root: hips" in labels()
    obj.data.bones["hips"].name = "pelvis"  # the same bone count: the profile must still see the rename
    assert "Root: pelvis" in labels()
    obj.aesthetic_root = " pelvis "  # stripped, and used so by the edits
    assert "Root: pelvis (set)" in labels()
    with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        assert blender.ops.aesthetic.succession(only_selected=False, offset=0.1) == {'FINISHED'}
    for bad in ("forearm.L, upper_arm.L", "upper_arm.L, upper_arm.L", "upper_arm.L, hand.L"):
        obj.aesthetic_arm_chains = bad
        warnings = [t for t in labels() if t.startswith("Arm Chains:")]
        assert warnings, bad
        with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
            with pytest.raises(RuntimeError):
                blender.ops.aesthetic.extent(only_selected=False, factor=1.3)


def test_without_mujoco_the_simulate_row_says_why(ext, scene, blender, panels, bu, monkeypatch):
    obj = arm_rig(bu)
    sim_ops = importlib.import_module(ext.__name__ + ".operators.sim_ops")
    monkeypatch.setattr(sim_ops, "mujoco_missing", lambda: "MuJoCo is not installed (test)")
    log = drawn(panels, blender, obj)
    assert ("operator", "aesthetic.simulate", 'INVOKE_DEFAULT', True) in log  # greyed by its row, still listed
    assert ("label", "MuJoCo is not installed (test)", 'ERROR') in log


def test_every_operator_has_a_one_line_tooltip(ext, blender):
    """Blender shows an operator's description as written: a docstring over several lines would put its line breaks
    and source indentation in the tooltip."""
    ops = [name for name in dir(blender.ops.aesthetic) if not name.startswith("_")]
    assert len(ops) > 20
    for name in ops:
        text = getattr(blender.ops.aesthetic, name).get_rna_type().description
        assert text and "\n" not in text and "  " not in text, (name, text)


def test_the_profile_of_a_rigify_rig_shows_no_false_error(ext, rigify, blender, panels):
    """The chains found by name run as Extent runs them (a collar linked through Rigify's helper bones): the profile
    checks only chains the user set, as Extent does, so a Rigify rig's found arms are no error."""
    import blendutil as bu
    from test_extent_blender import key_ik_arms

    bu.new_action(rigify, "IK")
    key_ik_arms(bu, rigify)
    found = ext.operators.profile.rig_profile(rigify)
    assert found.warning is None, found.warning
    assert {c.side for c in found.arms} == {"L", "R"}


def test_a_linked_actions_stack_can_be_saved_as_a_preset_and_exported_not_changed(ext, blender, tmp_path):
    """Save Preset and Export Script only read the stack: they run on a linked action's; changing it does not."""
    import blendutil as bu
    from test_operators import call, linked_rig

    rig, _ = linked_rig(bu, blender, tmp_path, lambda obj: call(blender, "amplitude", obj, only_selected=False,
                                                                 factor=1.5))
    presets = importlib.import_module(ext.__name__ + ".operators.stack_ops")
    ops = blender.ops.aesthetic
    script = tmp_path / "linked.toml"
    with blender.context.temp_override(active_object=rig, object=rig):
        assert ops.stack_preset_save.poll() and ops.script_export.poll()
        assert not ops.stack_add.poll() and not ops.stack_apply.poll()
        assert ops.stack_preset_save(name="FromLinked", overwrite=True) == {"FINISHED"}
        assert ops.script_export(filepath=str(script)) == {"FINISHED"}
    assert "amplitude" in script.read_text() and presets.preset_path("FromLinked").is_file()
    presets.preset_path("FromLinked").unlink()
