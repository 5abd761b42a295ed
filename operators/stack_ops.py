# SPDX-License-Identifier: GPL-3.0-or-later
"""The edit stack's operators: add, remove, move, duplicate an entry; Apply; the two answers to hand edits; presets.

Toggling an entry is its `enabled` property and changing one is its parameters (operators/stack.py recomputes on
each); Revert is `aesthetic.restore_original`. Each operator acts on the active armature's assigned action slot,
polls with a reason (no armature, no action, a linked action, no stack, ...), and changes nothing when it fails.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty

from ..aesthetic_edits import script
from . import compat, preferences
from . import fcurve_adapter as fa
from . import scripts
from . import stack as edit_stack
from .edit_ops import message_of
from .live import EDITS, defaults_of

_PRESET_NAME = re.compile(r"^[\w][\w .()\-]{0,63}$")
_ROOT_PACKAGE = __package__.rsplit(".", 1)[0]


def why_not(context, need_stack: bool = True, need_entry: bool = False, reads_only: bool = False) -> str | None:
    """Why the stack operators cannot run on the context (for their polls), or None. `reads_only`: an operator that
    only reads the stack (Save Preset, Export Script) runs on a linked action's too."""
    obj = context.active_object
    if obj is None or obj.type != 'ARMATURE':
        return "Select an armature"
    ad = obj.animation_data
    if ad is None or ad.action is None or ad.action_slot is None:
        return "The armature has no action (or no slot assigned)"
    action = ad.action
    if not reads_only and (action.library is not None or not action.is_editable or
                           action.override_library is not None):
        return f"Action '{action.name}' is linked from a library: make it local to edit its stack"
    if not need_stack:
        return None
    stack = edit_stack.stack_of(action, ad.action_slot)
    if stack is None:
        return f"Action '{action.name}' has no edit stack yet: run an edit first"
    if need_entry and edit_stack.broken(stack):
        return f"The edit stack's original of '{action.name}' was deleted: Apply clears the stack, keeping the keys"
    if need_entry and not 0 <= stack.active < len(stack.entries):
        return "Pick an entry in the stack first"
    return None


def _stack(context):
    obj = context.active_object
    ad = obj.animation_data
    return obj, ad.action, edit_stack.own_stack(ad.action, ad.action_slot)


def _stack_as_stored(context):
    """The stack to read (a preset, a script): as stored, made nobody's own (a linked action's cannot be)."""
    obj = context.active_object
    ad = obj.animation_data
    return obj, ad.action, edit_stack.stack_of(ad.action, ad.action_slot)


class _StackOperator:
    bl_options = {'REGISTER', 'UNDO'}
    need_stack = True
    need_entry = False
    reads_only = False

    @classmethod
    def poll(cls, context):
        reason = why_not(context, cls.need_stack, cls.need_entry, cls.reads_only)
        if reason:
            cls.poll_message_set(reason)
            return False
        return True

    def run(self, context, change, rollback=None, done: str = ""):
        """Change the stack, recompute; on failure undo the change and report why."""
        obj, action, stack = _stack(context)
        if stack is None:
            self.report({'ERROR'}, f"The edit stack of '{action.name}' lost its original (it was deleted)")
            return {'CANCELLED'}
        if edit_stack.hand_edited(obj, stack):
            self.report({'ERROR'}, f"The keys of '{action.name}' were changed by hand since the edit stack last ran: "
                                   "keep your edits as the new original, or apply the stack, first")
            return {'CANCELLED'}
        change(stack)
        try:
            notes = edit_stack.recompute(obj)
        except (fa.MappingError, ValueError, KeyError) as error:
            if rollback is not None:
                rollback(stack)
            self.report({'ERROR'}, message_of(error))
            return {'CANCELLED'}
        action.aesthetic_stack.outcome = done
        self.report({'INFO'}, done + (f" ({'; '.join(notes)})" if notes else ""))
        return {'FINISHED'}


class AESTHETIC_OT_stack_add(_StackOperator, bpy.types.Operator):
    """Add an edit to the stack with the operator's defaults, on the selected bones (every bone if none is
    selected); change its parameters below"""

    bl_idname = "aesthetic.stack_add"
    bl_label = "Add Edit"
    need_stack = False

    edit: EnumProperty(name="Edit", items=[(e, e.title(), f"Add a {e} edit") for e in EDITS])

    def invoke(self, context, event):  # the panel's button and F3: the preferences' defaults, as the edits take
        return self.add_entry(context, preferences.get(context))

    def execute(self, context):  # scripts: the operator's own defaults, whatever the preferences say
        return self.add_entry(context, None)

    def add_entry(self, context, prefs):
        obj = context.active_object
        chosen = sorted(pb.name for pb in obj.pose.bones if compat.pose_bone_selected(pb))
        values = {k: v for k, v in defaults_of(self.edit).items() if k in edit_stack.parameter_names(self.edit)}
        if prefs is not None and "tolerance" in values:
            values["tolerance"] = prefs.tolerance
        target = values.pop("target")
        entry = script.ScriptEntry(self.edit, target, chosen or None, True, values)
        return _add(self, obj, [entry], f"Added {self.edit} to the edit stack")


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def _add(op, obj, entries, done: str, **where) -> set[str]:
    """Add entries to the rig's stack (`edit_stack.add_entries`) and report what happened, as an operator returns."""
    try:
        notes = edit_stack.add_entries(obj, entries, **where)
    except (fa.MappingError, ValueError, KeyError) as error:
        op.report({'ERROR'}, message_of(error))
        return {'CANCELLED'}
    op.report({'INFO'}, done + (f" ({'; '.join(notes)})" if notes else ""))
    return {'FINISHED'}


class AESTHETIC_OT_stack_remove(_StackOperator, bpy.types.Operator):
    """Remove the active entry from the stack: the action is recomputed from the original without it"""

    bl_idname = "aesthetic.stack_remove"
    bl_label = "Remove Edit"
    need_entry = True

    def execute(self, context):
        _, _, stack = _stack(context)
        index = stack.active
        kept = edit_stack.values_of(stack.entries[index]), edit_stack.bones_of(stack.entries[index])
        edit, enabled, name = stack.entries[index].edit, stack.entries[index].enabled, stack.entries[index].name

        def change(s):
            s.entries.remove(index)
            s.active = min(index, max(len(s.entries) - 1, 0))

        def rollback(s):
            at = edit_stack.insert(s, edit, kept[0], kept[1], at=index)
            with edit_stack.quiet():
                s.entries[at].enabled = enabled

        return self.run(context, change, rollback, f"Removed '{name}' from the edit stack")


class AESTHETIC_OT_stack_move(_StackOperator, bpy.types.Operator):
    """Move the active entry up or down: the stack runs top to bottom, each entry on the result of those above"""

    bl_idname = "aesthetic.stack_move"
    bl_label = "Move Edit"
    need_entry = True

    direction: EnumProperty(name="Direction", items=(('UP', "Up", ""), ('DOWN', "Down", "")))

    def execute(self, context):
        _, _, stack = _stack(context)
        index = stack.active
        to = index - 1 if self.direction == 'UP' else index + 1
        if not 0 <= to < len(stack.entries):
            self.report({'INFO'}, "The entry is already at that end of the stack")
            return {'CANCELLED'}
        was_ordered = stack.user_ordered

        def change(s):
            s.entries.move(index, to)
            s.active, s.user_ordered = to, True

        def rollback(s):
            s.entries.move(to, index)
            s.active, s.user_ordered = index, was_ordered

        return self.run(context, change, rollback, f"Moved '{stack.entries[index].name}' {self.direction.lower()}")


class AESTHETIC_OT_stack_duplicate(_StackOperator, bpy.types.Operator):
    """Duplicate the active entry just below it"""

    bl_idname = "aesthetic.stack_duplicate"
    bl_label = "Duplicate Edit"
    need_entry = True

    def execute(self, context):
        obj, action, stack = _stack(context)
        entry = stack.entries[stack.active]
        copy = edit_stack.as_script_entry(entry, action.name, with_bones=True)
        name, scope = entry.name, json.loads(entry.scope) if entry.scope else None  # read before the list grows
        return _add(self, obj, [copy], f"Duplicated '{name}'", at=stack.active + 1, scopes=[scope])


class AESTHETIC_OT_stack_apply(_StackOperator, bpy.types.Operator):
    """Bake the edit stack into plain keys and clear it (Revert still goes back to the original)"""

    bl_idname = "aesthetic.stack_apply"
    bl_label = "Apply Stack"

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        try:
            self.report({'INFO'}, edit_stack.apply(context.active_object))
        except fa.MappingError as error:
            self.report({'ERROR'}, message_of(error))
            return {'CANCELLED'}
        return {'FINISHED'}


class AESTHETIC_OT_stack_resolve(_StackOperator, bpy.types.Operator):
    """Keys were changed by hand while the action has an edit stack: keep them as the new original (the stack runs
    again on top), or apply the stack with them and keep editing"""

    bl_idname = "aesthetic.stack_resolve"
    bl_label = "Resolve Hand Edits"

    resolution: EnumProperty(name="Resolution", items=(
        ('KEEP', "Keep My Edits as the New Original", "The keys as they are become the original; the stack runs "
                                                      "again on top of them (the previous original is kept)"),
        ('APPLY', "Apply the Stack and Keep Editing", "Bake the stack with your edits into plain keys")))

    def execute(self, context):
        obj = context.active_object
        try:
            text = (edit_stack.keep_hand_edits(obj) if self.resolution == 'KEEP' else edit_stack.apply(obj))
        except (fa.MappingError, ValueError, KeyError) as error:
            self.report({'ERROR'}, message_of(error))
            return {'CANCELLED'}
        self.report({'INFO'}, text)
        return {'FINISHED'}


# -- presets -----------------------------------------------------------------------------------------------------
def preset_folder() -> Path:
    return Path(bpy.utils.extension_path_user(_ROOT_PACKAGE, path="presets", create=True))


def preset_names() -> list[str]:
    """The presets that can be applied and deleted: files in the folder whose names the rule below allows."""
    try:
        return sorted(p.stem for p in preset_folder().glob("*.json") if _valid_name(p.stem))
    except (OSError, ValueError):
        return []


# Names Windows reserves for devices (with any extension): a preset folder synced to Windows could not hold them.
_RESERVED = re.compile(r"^(con|prn|aux|nul|com[0-9]|lpt[0-9])(\..*)?$", re.IGNORECASE)


def _valid_name(name) -> bool:
    return isinstance(name, str) and bool(_PRESET_NAME.fullmatch(name)) and name.strip() == name and \
        not _RESERVED.match(name)


def preset_path(name: str) -> Path:
    if not _valid_name(name):
        raise ValueError(f"A preset name starts with a letter, digit or _, then letters, digits, spaces and "
                         f"- _ . ( ), at most 64 in all, with no path separators and not a name Windows reserves "
                         f"(CON, NUL, COM1, ...): not {name!r}")
    return preset_folder() / f"{name}.json"


class AESTHETIC_OT_stack_preset_save(_StackOperator, bpy.types.Operator):
    """Save the edit stack as a named preset (a character's movement style), to apply to other actions and rigs"""

    bl_idname = "aesthetic.stack_preset_save"
    bl_label = "Save Stack Preset"
    bl_options = {'REGISTER'}

    name: StringProperty(name="Name", default="My Style")
    with_bones: BoolProperty(name="Keep Bones", default=True,
                             description="Keep each entry's bones (mapped by name when applied); off: every bone")
    overwrite: BoolProperty(name="Overwrite", default=False, options={'SKIP_SAVE'},
                            description="Replace a preset of this name (asked again each time)")
    reads_only = True

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        _, action, stack = _stack_as_stored(context)
        try:
            path = preset_path(self.name)
        except ValueError as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        if path.exists() and not self.overwrite:
            self.report({'ERROR'}, f"A preset '{self.name}' exists already: turn on Overwrite or pick another name")
            return {'CANCELLED'}
        entries = [edit_stack.as_script_entry(e, action.name, self.with_bones) for e in stack.entries]
        path.write_text(script.dumps(entries), encoding="utf-8")
        self.report({'INFO'}, f"Saved the edit stack ({_count(len(entries), 'edit')}) as preset '{self.name}'")
        return {'FINISHED'}


class AESTHETIC_OT_stack_preset_apply(_StackOperator, bpy.types.Operator):
    """Add a saved preset's edits to the end of this action's edit stack (bones mapped by name)"""

    bl_idname = "aesthetic.stack_preset_apply"
    bl_label = "Apply Stack Preset"
    need_stack = False

    name: StringProperty(name="Name")

    def execute(self, context):
        try:
            path = preset_path(self.name)
            if not path.exists():
                raise ValueError(f"No preset named '{self.name}' (presets: {', '.join(preset_names()) or 'none'})")
            entries = scripts.read(path).entries  # (a preset is an edit script: the same checks and messages)
            notes = scripts.add_to_stack(context.active_object, entries)
        except (OSError, fa.MappingError, ValueError, KeyError) as error:
            self.report({'ERROR'}, f"Preset '{self.name}': {message_of(error)}")
            return {'CANCELLED'}
        self.report({'WARNING'} if notes else {'INFO'}, f"Applied preset '{self.name}' ({_count(len(entries), 'edit')})"
                    + (f": {'; '.join(notes)}" if notes else ""))
        return {'FINISHED'}


class AESTHETIC_OT_stack_preset_delete(bpy.types.Operator):
    """Delete a saved stack preset"""

    bl_idname = "aesthetic.stack_preset_delete"
    bl_label = "Delete Stack Preset"
    bl_options = {'REGISTER'}

    name: StringProperty(name="Name")

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        try:
            path = preset_path(self.name)
            path.unlink()
        except (OSError, ValueError) as error:
            self.report({'ERROR'}, f"Preset '{self.name}' not deleted: {error}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Deleted preset '{self.name}'")
        return {'FINISHED'}


classes = (
    AESTHETIC_OT_stack_add,
    AESTHETIC_OT_stack_remove,
    AESTHETIC_OT_stack_move,
    AESTHETIC_OT_stack_duplicate,
    AESTHETIC_OT_stack_apply,
    AESTHETIC_OT_stack_resolve,
    AESTHETIC_OT_stack_preset_save,
    AESTHETIC_OT_stack_preset_apply,
    AESTHETIC_OT_stack_preset_delete,
)
