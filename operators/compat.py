# SPDX-License-Identifier: GPL-3.0-or-later
"""Every difference between the Blender releases the extension supports (4.4, 4.5 LTS, 5.0): one function each.

Nothing else (extension, tests, demo, benchmarks) checks `bpy.app.version` or probes the API: it calls these. Each
difference is detected once, here, from Blender's own RNA description (what the running Blender has), not from its
version number, and each function says in which release the API changed.

Only `bpy` is imported, no other module of the extension: tests, the demo and the benchmarks use this module from
the installed extension (`bl_ext.user_default.aesthetic_edits.operators.compat`).
"""

from __future__ import annotations

import bpy
from bpy_extras import anim_utils


def _has_property(struct: type, name: str) -> bool:
    return name in struct.bl_rna.properties


def _has_parameter(struct: type, function: str, name: str) -> bool:
    return name in struct.bl_rna.functions[function].parameters


# 5.0 moved the selection flag from Bone to PoseBone (`Bone.select` is gone there).
_POSE_BONE_HAS_SELECT = _has_property(bpy.types.PoseBone, "select")
# 5.0 added `group_name` to ActionChannelbagFCurves.new (4.4 and 4.5: new(data_path, index) only).
_FCURVES_NEW_TAKES_GROUP = _has_parameter(bpy.types.ActionChannelbagFCurves, "new", "group_name")
# 5.0 added anim_utils.animdata_get_channelbag_for_assigned_slot (4.4 and 4.5 have action_get_channelbag_for_slot).
_ASSIGNED_CHANNELBAG = getattr(anim_utils, "animdata_get_channelbag_for_assigned_slot", None)

# 5.0 keeps the properties registered with bpy.props apart from an ID's custom properties (`bl_system_properties_get`);
# 4.4 and 4.5 store them as custom properties, made the first time a registered group is read.
_REGISTERED_PROPS_APART = "bl_system_properties_get" in bpy.types.ID.bl_rna.functions

VERSION = bpy.app.version
VERSION_STRING = bpy.app.version_string


def pose_bone_selected(pose_bone) -> bool:
    """Whether the pose bone is selected: `PoseBone.select` from 5.0, its `Bone.select` before."""
    return pose_bone.select if _POSE_BONE_HAS_SELECT else pose_bone.bone.select


def select_pose_bone(pose_bone, state: bool = True) -> None:
    """Select (or deselect) the pose bone: `PoseBone.select` from 5.0, its `Bone.select` before."""
    if _POSE_BONE_HAS_SELECT:
        pose_bone.select = state
    else:
        pose_bone.bone.select = state


def assigned_channelbag(anim_data):
    """The channelbag of the action slot assigned in `anim_data`, or None (no action, no slot, or no keys yet)."""
    if _ASSIGNED_CHANNELBAG is not None:
        return _ASSIGNED_CHANNELBAG(anim_data)
    if anim_data is None or anim_data.action is None or anim_data.action_slot is None:
        return None
    return anim_utils.action_get_channelbag_for_slot(anim_data.action, anim_data.action_slot)


def new_fcurve(channelbag, data_path: str, index: int = 0, group_name: str = ""):
    """A new F-curve in the channelbag, in the named group (made if missing; no group for an empty name).

    Raises RuntimeError, as Blender does, if the curve exists. 5.0 does the grouping in `fcurves.new`; before, the
    curve is made and then put in the group, which gives the same curves, groups and group membership.
    """
    if _FCURVES_NEW_TAKES_GROUP:
        return channelbag.fcurves.new(data_path, index=index, group_name=group_name)
    fcurve = channelbag.fcurves.new(data_path, index=index)
    if group_name:
        group = channelbag.groups.get(group_name) or channelbag.groups.new(group_name)
        fcurve.group = group
    return fcurve


def registered_group(id_data, name: str):
    """The registered property group `name` of an ID (`Action.aesthetic_stack`), or None where reading it would
    make it: on 4.4 and 4.5 reading a registered group stores it as a custom property, which would change an action
    that nothing edited; 5.0 keeps it apart, so there it is read directly."""
    if not _REGISTERED_PROPS_APART and name not in id_data.keys():
        return None
    return getattr(id_data, name, None)


def forget_registered_group(id_data, name: str) -> None:
    """Take away an emptied registered group where it is stored as a custom property (4.4 and 4.5), so an ID that
    had none before is as it was; 5.0 keeps such groups apart, and there it is left."""
    if not _REGISTERED_PROPS_APART and name in id_data.keys():
        del id_data[name]
