# SPDX-License-Identifier: GPL-3.0-or-later
"""The edit stack in the sidebar: `draw_stack(layout, context, action)` draws the list of entries, the active entry's
sliders, the buttons that add, remove, move and duplicate entries, Apply and Revert, the hand-edit warning with its
two answers, and the presets row. The panels call it (panels/__init__.py)."""

import bpy

from ..operators import compat
from ..operators import fcurve_adapter as fa
from ..operators import stack as edit_stack
from ..operators import stack_ops


class AESTHETIC_UL_stack(bpy.types.UIList):
    """The stack's entries, top to bottom in the order they run, each with its on/off toggle."""

    bl_idname = "AESTHETIC_UL_stack"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.prop(item, "enabled", text="")
        row.label(text=edit_stack.describe(item))


class AESTHETIC_MT_stack_presets(bpy.types.Menu):
    """The saved stack presets: pick one to add its edits to this action's stack."""

    bl_idname = "AESTHETIC_MT_stack_presets"
    bl_label = "Stack Presets"

    def draw(self, context):
        names = stack_ops.preset_names()
        if not names:
            self.layout.label(text="No presets saved yet")
        for name in names:
            self.layout.operator("aesthetic.stack_preset_apply", text=name).name = name


class AESTHETIC_MT_stack_presets_delete(bpy.types.Menu):
    bl_idname = "AESTHETIC_MT_stack_presets_delete"
    bl_label = "Delete Stack Preset"

    def draw(self, context):
        for name in stack_ops.preset_names():
            self.layout.operator("aesthetic.stack_preset_delete", text=name, icon='TRASH').name = name


def _presets_row(layout) -> None:
    row = layout.row(align=True)
    row.menu("AESTHETIC_MT_stack_presets", text="Presets", icon='PRESET')
    row.operator("aesthetic.stack_preset_save", text="", icon='ADD')
    row.menu("AESTHETIC_MT_stack_presets_delete", text="", icon='REMOVE')
    row = layout.row(align=True)
    row.operator("aesthetic.script_load", text="Load Script", icon='IMPORT')
    row.operator("aesthetic.script_export", text="Export Script", icon='EXPORT')


def draw_stack(layout, context, action) -> None:
    """Draw the edit stack of the active object's assigned slot of `action`."""
    box = layout.box()
    box.label(text="Edit Stack", icon='MODIFIER')
    obj = context.active_object
    ad = getattr(obj, "animation_data", None)
    slot = ad.action_slot if ad is not None and ad.action == action else None
    stack = edit_stack.stack_of(action, slot) if action is not None else None
    group = compat.registered_group(action, "aesthetic_stack") if action is not None else None
    outcome = group.outcome if group is not None else ""
    if stack is None:
        box.label(text="No edits recorded yet: each edit you run is added here")
        if outcome:
            box.label(text=outcome, icon='INFO')
        box.operator_menu_enum("aesthetic.stack_add", "edit", text="Add Edit", icon='ADD')
        box.operator("aesthetic.restore_original", text="Revert", icon='LOOP_BACK')  # an original from before
        _presets_row(box)
        return
    if edit_stack.broken(stack):
        box.label(text="The stack's original was deleted: Apply keeps the keys as they are", icon='ERROR')
    elif not edit_stack.is_own(action, stack):
        box.label(text="A copied action: its stack takes its own original at its first change", icon='DUPLICATE')
    if stack.base is not None and stack.base != stack.original:
        box.label(text="Baked edits (before the stack)", icon='LOCKED')
    row = box.row()
    row.template_list("AESTHETIC_UL_stack", "", stack, "entries", stack, "active", rows=4)
    col = row.column(align=True)
    col.operator_menu_enum("aesthetic.stack_add", "edit", text="", icon='ADD')
    col.operator("aesthetic.stack_remove", text="", icon='REMOVE')
    col.operator("aesthetic.stack_duplicate", text="", icon='DUPLICATE')
    col.separator()
    col.operator("aesthetic.stack_move", text="", icon='TRIA_UP').direction = 'UP'
    col.operator("aesthetic.stack_move", text="", icon='TRIA_DOWN').direction = 'DOWN'
    try:
        hand = edit_stack.hand_edited_for_panel(obj, stack)
    except fa.MappingError:
        hand = False
    if hand:
        warn = box.box()
        warn.alert = True
        warn.label(text="Keys were changed by hand since the stack ran", icon='ERROR')
        warn.operator("aesthetic.stack_resolve", text="Keep My Edits as the New Original").resolution = 'KEEP'
        warn.operator("aesthetic.stack_resolve", text="Apply the Stack and Keep Editing").resolution = 'APPLY'
    if stack.message:
        note = box.row()
        note.alert = True
        note.label(text=stack.message, icon='ERROR')
    if 0 <= stack.active < len(stack.entries):
        entry = stack.entries[stack.active]
        group = getattr(entry, entry.edit)
        col = box.column()
        col.enabled = not hand
        for name in edit_stack.parameter_names(entry.edit):
            col.prop(group, name)
    if outcome:
        box.label(text=outcome, icon='INFO')
    row = box.row(align=True)
    row.operator("aesthetic.stack_apply", text="Apply", icon='CHECKMARK')
    row.operator("aesthetic.restore_original", text="Revert", icon='LOOP_BACK')
    _presets_row(box)


classes = (AESTHETIC_UL_stack, AESTHETIC_MT_stack_presets, AESTHETIC_MT_stack_presets_delete)
