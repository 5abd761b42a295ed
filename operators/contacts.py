# SPDX-License-Identifier: GPL-3.0-or-later
"""Contacts the user sets, stored with the action, and the operators that set and clear them.

`aesthetic.add_contact` pins the active pose bone (a foot, or a hand on a table or a hip) over the scene's preview
range, or over the current frame when no preview range is set; `aesthetic.clear_contacts` removes the active bone's
contacts (or every bone's). They are kept as JSON text in the action's `aesthetic_contacts` ID property,
`{bone: [[first, last], ...]}` (frames inclusive), so they travel with the action (copies, save and reload, undo).
Edits then keep them through the Contacts movement property (`aesthetic_edits/edits/contacts.py`).
"""

from __future__ import annotations

import json

import bpy
import numpy as np
from bpy.props import BoolProperty, IntProperty

from ..aesthetic_edits.contacts import parse_user_contacts
from ..aesthetic_edits.edits import Contacts
from .fcurve_adapter import read_only_message

CONTACTS_PROP = "aesthetic_contacts"


def read_contacts(action) -> dict:
    """The action's user-set contacts, `{bone: [[first, last], ...]}` ({} when none)."""
    text = action.get(CONTACTS_PROP) if action is not None else None
    if not text:
        return {}
    try:
        data = json.loads(str(text))
        parse_user_contacts(data)  # checks the ranges
    except (ValueError, TypeError, KeyError, IndexError) as error:
        raise ValueError(f"Action '{action.name}' has unreadable contacts ({error}); clear them and set them again")
    return data


def write_contacts(action, data: dict) -> None:
    data = {bone: ranges for bone, ranges in data.items() if ranges}
    if data:
        action[CONTACTS_PROP] = json.dumps(data, sort_keys=True)
    elif CONTACTS_PROP in action.keys():
        del action[CONTACTS_PROP]


def _has_keys(action) -> bool:
    return any(len(fc.keyframe_points) for layer in action.layers for strip in layer.strips
               for cb in strip.channelbags for fc in cb.fcurves)


def add_contact(action, bone: str, first: float, last: float) -> dict:
    """Add a contact of `bone` over [first, last], merged with the ranges it overlaps or touches."""
    if last < first:
        first, last = last, first
    start, end = (float(f) for f in action.frame_range)
    if _has_keys(action) and (last < start or first > end):
        raise ValueError(f"frames {first:g}-{last:g} are outside action '{action.name}' (frames {start:g}-{end:g}): "
                         "nothing there to keep in contact")
    data = read_contacts(action)
    ranges = sorted(data.get(bone, []) + [[float(first), float(last)]])
    merged: list[list[float]] = []
    for a, b in ranges:
        if merged and a <= merged[-1][1] + 1:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    data[bone] = merged
    write_contacts(action, data)
    return data


def with_contacts(edits: list, action, enabled: bool, notes: list[str] | None = None) -> list:
    """The edits, followed by the Contacts property (found feet and the action's user-set contacts) if enabled and
    not already among them. User contacts are kept to the action's frame range: a pin reaching past it would make
    the edit key the limb out there and lengthen the action; what is cut is said in `notes`."""
    if not enabled or any(isinstance(e, Contacts) for e in edits):
        return list(edits)
    user = read_contacts(action) or {}
    start, end = (float(f) for f in action.frame_range) if _has_keys(action) else (-np.inf, np.inf)
    kept: dict = {}
    for bone, ranges in user.items():
        for first, last in ranges:
            a, b = max(float(first), start), min(float(last), end)
            if (a, b) != (float(first), float(last)) and notes is not None:
                where = f"frames {a:g}-{b:g}" if a <= b else "nothing"
                notes.append(f"the contact of '{bone}' over frames {first:g}-{last:g} runs past the action "
                             f"(frames {start:g}-{end:g}): only {where} of it is kept")
            if a <= b:
                kept.setdefault(bone, []).append([a, b])
    return list(edits) + [Contacts(user=kept or None)]


def _active_bone(context):
    obj = context.active_object
    if obj is None or obj.type != 'ARMATURE' or obj.animation_data is None or obj.animation_data.action is None:
        return obj, None
    pb = getattr(context, "active_pose_bone", None)
    return obj, pb


def _writable(cls, obj) -> bool:
    """Contacts are stored on the action: a linked (or overridden) one cannot keep them (the change would be lost
    when the file is saved), so the operators say why, as the edits do."""
    message = read_only_message(obj, obj.animation_data.action)
    if message:
        cls.poll_message_set(message)
        return False
    return True


def _refused(op, obj) -> bool:
    message = read_only_message(obj, obj.animation_data.action) if obj is not None and obj.animation_data else None
    if message:
        op.report({'ERROR'}, message)
    return bool(message)


class AESTHETIC_OT_add_contact(bpy.types.Operator):
    """Keep the active bone where it is over the preview range (or this frame) through aesthetic edits"""

    bl_idname = "aesthetic.add_contact"
    bl_label = "Add Contact"
    bl_options = {'REGISTER', 'UNDO'}

    first: IntProperty(name="First Frame", default=0, description="0 with Last 0: the preview range or this frame")
    last: IntProperty(name="Last Frame", default=0)

    @classmethod
    def poll(cls, context):
        obj, pb = _active_bone(context)
        if pb is None:
            cls.poll_message_set("Select an animated armature and make a pose bone active")
            return False
        return _writable(cls, obj)

    def execute(self, context):
        obj, pb = _active_bone(context)
        if _refused(self, obj):
            return {'CANCELLED'}
        scene = context.scene
        if self.first or self.last:
            first, last = self.first, self.last
        elif scene.use_preview_range:
            first, last = scene.frame_preview_start, scene.frame_preview_end
        else:
            first = last = scene.frame_current
        try:
            data = add_contact(obj.animation_data.action, pb.name, first, last)
        except ValueError as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        ranges = ", ".join(f"{a:g}-{b:g}" for a, b in data[pb.name])
        self.report({'INFO'}, f"'{pb.name}' keeps its contact over frames {ranges}")
        return {'FINISHED'}


class AESTHETIC_OT_clear_contacts(bpy.types.Operator):
    """Remove the contacts set on the active bone (or on every bone) of the action"""

    bl_idname = "aesthetic.clear_contacts"
    bl_label = "Clear Contacts"
    bl_options = {'REGISTER', 'UNDO'}

    all_bones: BoolProperty(name="All Bones", default=False, description="Clear every bone's contacts")

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if not (obj is not None and obj.type == 'ARMATURE' and obj.animation_data is not None and
                obj.animation_data.action is not None):
            cls.poll_message_set("Select an armature with an action")
            return False
        return _writable(cls, obj)

    def execute(self, context):
        obj, pb = _active_bone(context)
        if _refused(self, obj):
            return {'CANCELLED'}
        action = obj.animation_data.action
        if self.all_bones:
            write_contacts(action, {})
            self.report({'INFO'}, f"Cleared every contact set on '{action.name}'")
            return {'FINISHED'}
        # The selected pose bones of this rig, as Blender's own tools act on the selection; else the active one.
        chosen = [b.name for b in (getattr(context, "selected_pose_bones", None) or []) if b.id_data == obj]
        if not chosen and pb is not None:
            chosen = [pb.name]
        if not chosen:
            self.report({'ERROR'}, "No pose bone selected or active: select bones or use All Bones")
            return {'CANCELLED'}
        try:
            data = read_contacts(action)
        except ValueError:
            data = {}
        cleared = [name for name in chosen if data.pop(name, None) is not None]
        write_contacts(action, data)
        if cleared:
            self.report({'INFO'}, "Cleared the contacts of " + ", ".join(f"'{n}'" for n in cleared))
        else:
            self.report({'INFO'}, "No contacts were set on " + ", ".join(f"'{n}'" for n in chosen))
        return {'FINISHED'}


classes = (AESTHETIC_OT_add_contact, AESTHETIC_OT_clear_contacts)
