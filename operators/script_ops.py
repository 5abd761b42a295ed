# SPDX-License-Identifier: GPL-3.0-or-later
"""Edit scripts in the panel: load a script file (TOML or JSON, a batch script or a preset) as edits of the active
rig's stack, and export the stack as a TOML edit script for batch runs. Both are the stack's own paths."""


from pathlib import Path

import bpy
from bpy.props import BoolProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..aesthetic_edits import script
from . import fcurve_adapter as fa
from . import scripts
from . import stack as edit_stack
from .edit_ops import message_of
from .stack_ops import _stack_as_stored, _StackOperator


class AESTHETIC_OT_script_load(_StackOperator, ImportHelper, bpy.types.Operator):
    """Add an edit script's edits (TOML or JSON) to the end of this action's edit stack: its bones, bone
    collections and frame ranges are taken on this rig; its rigs, actions and simulate settings are for batch runs"""

    bl_idname = "aesthetic.script_load"
    bl_label = "Load Edit Script"
    need_stack = False

    filter_glob: StringProperty(default="*.toml;*.json", options={'HIDDEN'})

    def execute(self, context):
        path = Path(self.filepath)
        try:
            loaded = scripts.read(path)
            if not loaded.entries:
                raise script.ScriptError(f"{path.name}: it has no [[edit]] tables to add (only a simulate pass)")
            notes = scripts.add_to_stack(context.active_object, loaded.entries, loaded.frames)
        except (fa.MappingError, ValueError, KeyError) as error:
            self.report({'ERROR'}, message_of(error))
            return {'CANCELLED'}
        unused = [k for k in ("armatures", "actions", "simulate") if getattr(loaded, k) is not None]
        if unused:
            notes.append(f"{', '.join(unused)} in the script are used by batch runs, not here")
        self.report({'WARNING'} if notes else {'INFO'}, f"Added {len(loaded.entries)} edit(s) from {path.name}"
                    + (f": {'; '.join(notes)}" if notes else ""))
        return {'FINISHED'}


class AESTHETIC_OT_script_export(_StackOperator, ExportHelper, bpy.types.Operator):
    """Write this action's edit stack as a TOML edit script, to run on other shots with the batch command"""

    bl_idname = "aesthetic.script_export"
    bl_label = "Export Edit Script"
    bl_options = {'REGISTER'}

    filename_ext = ".toml"
    filter_glob: StringProperty(default="*.toml", options={'HIDDEN'})
    with_bones: BoolProperty(name="Keep Bones", default=True,
                             description="Keep each entry's bones (mapped by name when run); off: every bone")
    reads_only = True  # (a linked action's stack too)

    def execute(self, context):
        _, action, stack = _stack_as_stored(context)
        entries = [edit_stack.as_script_entry(e, action.name, self.with_bones) for e in stack.entries]
        text = script.dumps_toml(script.EditScript(entries, description=f"edit stack of '{action.name}'"))
        try:
            Path(self.filepath).write_text(text, encoding="utf-8")
        except OSError as error:
            self.report({'ERROR'}, f"Not written: {error}")
            return {'CANCELLED'}
        chosen = [e.edit for e in entries if e.properties.get("time_scope") == 'SELECTED_KEYS']
        if chosen:
            self.report({'WARNING'}, f"Wrote {len(entries)} edit(s) to {Path(self.filepath).name}; "
                        f"{', '.join(chosen)} edit Selected Keys: a script keeps no key selection, so each shot "
                        "uses the keys selected in it")
            return {'FINISHED'}
        self.report({'INFO'}, f"Wrote {len(entries)} edit(s) to {Path(self.filepath).name}")
        return {'FINISHED'}


classes = (AESTHETIC_OT_script_load, AESTHETIC_OT_script_export)
