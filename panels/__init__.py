# SPDX-License-Identifier: GPL-3.0-or-later
"""The sidebar panel (3D View > Sidebar > Aesthetic): the four edits, contacts and the way back to the original."""

import bpy


class VIEW3D_PT_aesthetic_edits(bpy.types.Panel):
    bl_label = "Aesthetic Edits"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Aesthetic"

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == 'ARMATURE'

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        action = obj.animation_data.action if obj.animation_data else None
        if action is None:
            layout.label(text="No action on this armature", icon='INFO')
            return
        layout.label(text=action.name, icon='ACTION')
        column = layout.column(align=True)
        column.operator("aesthetic.succession", icon='FORWARD')
        column.operator("aesthetic.amplitude", icon='FULLSCREEN_ENTER')
        column.operator("aesthetic.extent", icon='ARROW_LEFTRIGHT')
        column.operator("aesthetic.tension", icon='FORCE_HARMONIC')
        row = layout.row(align=True)  # pin the active bone (a hand on a table) over the preview range
        row.operator("aesthetic.add_contact", icon='PINNED')
        row.operator("aesthetic.clear_contacts", text="", icon='UNPINNED')
        row = layout.row()  # greyed out by the operator's poll, which says why (nothing to restore, original deleted)
        row.operator("aesthetic.restore_original", icon='LOOP_BACK')


classes = (VIEW3D_PT_aesthetic_edits, *__import__(f"{__package__}.stack_ui", fromlist=['classes']).classes)


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
