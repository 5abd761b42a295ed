# SPDX-License-Identifier: GPL-3.0-or-later
"""The sidebar tab "Aesthetic" in the 3D View, the Graph Editor and the Dope Sheet, the same content in each: the
active armature's rig profile, the live sliders and one-shot edits, the edit stack (panels/stack_ui.py) with Apply,
Revert and presets, contacts, and the simulate pass (panels/simulate_ui.py). Buttons are greyed out by their operators' polls, which say why in their tooltips."""

from __future__ import annotations

import bpy

from ..operators import fcurve_adapter as fa
from ..operators import profile
from ..operators.run import nla_message
from . import simulate_ui, stack_ui

# (live slider, one-shot edit, icon), in the documented stage order
EDITS = (("aesthetic.tension_slide", "aesthetic.tension", 'FORCE_HARMONIC'),
         ("aesthetic.amplitude_slide", "aesthetic.amplitude", 'FULLSCREEN_ENTER'),
         ("aesthetic.extent_slide", "aesthetic.extent", 'ARROW_LEFTRIGHT'),
         ("aesthetic.succession_slide", "aesthetic.succession", 'FORWARD'))


def _armature(context):
    obj = context.active_object
    return obj if obj is not None and obj.type == 'ARMATURE' else None


def draw_sidebar(layout, context) -> None:
    obj = _armature(context)
    if obj is None:
        layout.label(text="Select an armature with an action", icon='INFO')
        return
    ad = obj.animation_data
    action = ad.action if ad is not None else None
    if action is None:
        layout.label(text=nla_message(obj) or f"'{obj.name}' has no action: give it one to edit", icon='INFO')
        return
    row = layout.row()
    row.label(text=action.name, icon='ACTION')
    if len(action.slots) > 1 and ad.action_slot is not None:
        row.label(text=ad.action_slot.name_display, icon='ACTION_SLOT')
    read_only = fa.read_only_message(obj, action)
    if read_only:
        layout.label(text=read_only, icon='LIBRARY_DATA_DIRECT')
    _draw_profile(layout, obj)
    _draw_edits(layout)
    stack_ui.draw_stack(layout, context, action)  # the entries, their sliders, Apply and Revert, presets
    row = layout.row(align=True)  # pin the active bone (a hand on a table) over the preview range
    row.operator("aesthetic.add_contact", icon='PINNED')
    row.operator("aesthetic.clear_contacts", text="", icon='UNPINNED')
    simulate_ui.draw_simulate(layout, context)  # the simulate pass's row, or why it cannot run


def _draw_profile(layout, obj) -> None:
    header, body = layout.panel("aesthetic_rig_profile", default_closed=True)
    try:
        found = profile.rig_profile(obj)
    except (fa.MappingError, ValueError) as error:
        header.label(text="Rig Profile", icon='ERROR')
        if body is not None:
            body.label(text=str(error))
        return
    header.label(text="Rig Profile", icon='ERROR' if found.warning else 'ARMATURE_DATA')
    if body is None:
        return
    roots = ", ".join(found.roots) or "-"
    body.label(text=f"Root: {roots}" + (" (set)" if found.root_overridden else ""), icon='BONE_DATA')
    for n, chain in enumerate(found.arms):
        # As the Arm Chains field takes it (upper, forearm[, hand]), so a shown chain can be typed there
        side = chain.side if chain.side in ("L", "R") else str(n + 1)
        text = ", ".join(b for b in (chain.upper, chain.fore, chain.hand) if b)
        body.label(text=f"Arm {side}: {text}" + (f" (collar {chain.collar})" if chain.collar else "")
                   + (" (set)" if found.arms_overridden else ""), icon='CON_KINEMATIC')
    if found.warning:
        body.label(text=found.warning, icon='ERROR')
    body.prop(obj, "aesthetic_root")
    body.prop(obj, "aesthetic_arm_chains")


def _draw_edits(layout) -> None:
    column = layout.column(align=True)
    for slide, one_shot, icon in EDITS:
        row = column.row(align=True)
        row.operator_context = 'INVOKE_DEFAULT'
        row.operator(slide, text=slide.split(".")[1].replace("_slide", "").title(), icon=icon)
        row.operator(one_shot, text="", icon='PREFERENCES')  # the one-shot edit; F9 adjusts it afterwards


class _Sidebar:
    bl_region_type = 'UI'
    bl_category = "Aesthetic"
    bl_label = "Aesthetic Edits"

    def draw(self, context):
        draw_sidebar(self.layout, context)


class VIEW3D_PT_aesthetic_edits(_Sidebar, bpy.types.Panel):
    bl_space_type = 'VIEW_3D'


class GRAPH_PT_aesthetic_edits(_Sidebar, bpy.types.Panel):
    bl_space_type = 'GRAPH_EDITOR'


class DOPESHEET_PT_aesthetic_edits(_Sidebar, bpy.types.Panel):
    bl_space_type = 'DOPESHEET_EDITOR'


PANELS = (VIEW3D_PT_aesthetic_edits, GRAPH_PT_aesthetic_edits, DOPESHEET_PT_aesthetic_edits)
classes = stack_ui.classes + PANELS


def register() -> None:
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
