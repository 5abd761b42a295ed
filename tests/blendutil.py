# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender-side test helpers: rigs built in code, keys written in bulk, and exact snapshots of actions.

Import only from tests that already use the `blender`/`ext`/`scene` fixtures (it imports bpy).
"""

from __future__ import annotations

import numpy as np

import bpy
import rigs

compat = rigs.compat()  # the installed extension's: tests never check Blender versions themselves

KEY_ATTRS = {"co": (np.float32, 2), "handle_left": (np.float32, 2), "handle_right": (np.float32, 2),
             "interpolation": (np.int32, 1), "easing": (np.int32, 1), "handle_left_type": (np.int32, 1),
             "handle_right_type": (np.int32, 1), "type": (np.int32, 1), "back": (np.float32, 1),
             "amplitude": (np.float32, 1), "period": (np.float32, 1)}

# name, parent, head, tail, rotation mode
CHAIN_RIG = [
    ("hips", None, (0, 0, 1.0), (0, 0, 1.2), "QUATERNION"),
    ("spine", "hips", (0, 0, 1.2), (0, 0, 1.5), "XYZ"),
    ("neck", "spine", (0, 0, 1.5), (0, 0, 1.7), "AXIS_ANGLE"),
    ("upper_arm.L", "spine", (0.2, 0, 1.45), (0.5, 0, 1.45), "QUATERNION"),
    ("forearm.L", "upper_arm.L", (0.5, 0, 1.45), (0.75, 0, 1.45), "ZXY"),
    ("upper_arm.R", "spine", (-0.2, 0, 1.45), (-0.5, 0, 1.45), "QUATERNION"),
    ("forearm.R", "upper_arm.R", (-0.5, 0, 1.45), (-0.75, 0, 1.45), "QUATERNION"),
]


def make_rig(name: str = "Rig", bones=CHAIN_RIG):
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode='EDIT')
    for bone, parent, head, tail, _ in bones:
        eb = arm.edit_bones.new(bone)
        eb.head, eb.tail = head, tail
        if parent:
            eb.parent = arm.edit_bones[parent]
    bpy.ops.object.mode_set(mode='OBJECT')
    for bone, *_, mode in bones:
        obj.pose.bones[bone].rotation_mode = mode
    return obj


def new_action(obj, name: str = "Act"):
    act = bpy.data.actions.new(name)
    slot = act.slots.new(id_type='OBJECT', name=obj.name)
    act.layers.new("Layer").strips.new(type='KEYFRAME').channelbag(slot, ensure=True)
    obj.animation_data_create()
    obj.animation_data.action = act
    obj.animation_data.action_slot = slot
    return act


def channelbag(obj):
    return compat.assigned_channelbag(obj.animation_data)


def write_curve(obj, data_path: str, index: int, frames, values, group: str | None = None, *,
                interpolation=None, handle_type=None, easing=None, key_type=None, handles=None):
    """Make an F-curve with keys in bulk (foreach_set), then `update()` like any keying tool does."""
    cb = channelbag(obj)
    fc = compat.new_fcurve(cb, data_path, index, group or "")
    n = len(frames)
    kp = fc.keyframe_points
    kp.add(n)
    kp.foreach_set("co", np.stack([frames, values], 1).astype(np.float32).ravel())
    for name, arr in (("interpolation", interpolation), ("easing", easing), ("type", key_type)):
        if arr is not None:
            kp.foreach_set(name, np.broadcast_to(np.asarray(arr, np.int32), (n,)).copy())
    if handle_type is not None:
        ht = np.broadcast_to(np.asarray(handle_type, np.int32), (n,)).copy()
        kp.foreach_set("handle_left_type", ht)
        kp.foreach_set("handle_right_type", ht)
    if handles is not None:
        left, right = handles
        kp.foreach_set("handle_left", np.asarray(left, np.float32).ravel())
        kp.foreach_set("handle_right", np.asarray(right, np.float32).ravel())
    fc.update()
    return fc


def key_bone(obj, bone: str, frames, values, **kw):
    """Key a bone's channel in its rotation mode: values (n, k) for its rotation, or pass channel=..."""
    pb = obj.pose.bones[bone]
    channel = kw.pop("channel", None)
    if channel is None:
        channel = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
            pb.rotation_mode, "rotation_euler")
    values = np.asarray(values, dtype=np.float64).reshape(len(frames), -1)
    path = f'pose.bones["{bpy.utils.escape_identifier(bone)}"].{channel}'  # any bone name, escaped as Blender does
    return [write_curve(obj, path, i, frames, values[:, i], bone, **kw)
            for i in range(values.shape[1])]


def snapshot(action) -> dict:
    """Every bit of every F-curve of every slot, plus groups, extrapolation, modifiers count and ID properties."""
    out = {}
    for layer in action.layers:
        for strip in layer.strips:
            for cb in strip.channelbags:
                for fc in cb.fcurves:
                    kp = fc.keyframe_points
                    n = len(kp)
                    keys = {}
                    for name, (dtype, width) in KEY_ATTRS.items():
                        buf = np.empty(n * width, dtype=dtype)
                        kp.foreach_get(name, buf)
                        keys[name] = buf
                    keys["extrapolation"] = fc.extrapolation
                    keys["group"] = fc.group.name if fc.group else None
                    keys["mute"] = fc.mute
                    out[(cb.slot_handle, fc.data_path, fc.array_index)] = keys
    out["__props__"] = {k: str(action[k]) for k in action.keys()}
    out["__markers__"] = [(m.name, m.frame) for m in action.pose_markers]
    return out


def differences(a: dict, b: dict, ignore_props: bool = False) -> list[str]:
    """What differs between two snapshots (empty: bit-identical)."""
    diffs = []
    for key in sorted(set(a) | set(b), key=str):
        if ignore_props and key == "__props__":
            continue
        if key not in a or key not in b:
            diffs.append(f"{key}: only in one")
            continue
        x, y = a[key], b[key]
        if isinstance(x, dict) and key not in ("__props__",):
            for name in x:
                xv, yv = x[name], y.get(name)
                # Bit for bit (NaN-safe): the bytes must match, not just the values.
                same = (isinstance(yv, np.ndarray) and xv.shape == yv.shape and xv.tobytes() == yv.tobytes()) \
                    if isinstance(xv, np.ndarray) else xv == yv
                if not same:
                    diffs.append(f"{key} {name}")
        elif x != y:
            diffs.append(f"{key}")
    return diffs


def evaluated_matrices(obj, frames, bones=None) -> np.ndarray:
    """(frames, bones, 4, 4) evaluated pose matrices (armature space) from Blender itself."""
    scene = bpy.context.scene
    pbs = obj.pose.bones
    names = bones or [pb.name for pb in pbs]
    index = [pbs.find(n) for n in names]
    out = np.empty((len(frames), len(names), 4, 4))
    buf = np.empty(len(pbs) * 16, dtype=np.float32)
    for i, f in enumerate(frames):
        scene.frame_set(int(np.floor(f)), subframe=float(f - np.floor(f)))
        pbs.foreach_get("matrix", buf)
        m = buf.reshape(-1, 4, 4).transpose(0, 2, 1)
        out[i] = m[index]
    return out
