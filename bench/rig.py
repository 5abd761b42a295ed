# SPDX-License-Identifier: GPL-3.0-or-later
"""The benchmark's inputs, built in code: a 100-bone armature with a dense action, and the shared dance take.

The armature has a humanoid core with names the engine recognises as arms (hips > spine > chest > shoulder.L >
upper_arm.L > forearm.L > hand.L and the .R mirror), legs, fingers, and a tail chain that brings it to 100 bones.
Every bone is keyed on every frame on its 10 channels (quaternion 4, location 3, scale 3): 1,000 F-curves, all
written in bulk with `foreach_set` and one `update()` per curve, as the adapter does.
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from demo.session import compat

REPO_ROOT = Path(__file__).resolve().parent.parent
MOCAP_DIR = REPO_ROOT.parent / "shared" / "data" / "mocap"
DANCE_TAKE = MOCAP_DIR / "bandai_dance-short_normal_001.bvh"
CHANNELS = (("rotation_quaternion", 4), ("location", 3), ("scale", 3))


def _bone_layout(n_bones: int) -> list[tuple[str, str | None, tuple[float, float, float], tuple[float, ...]]]:
    """(name, parent, head, tail) for every bone: the humanoid core, legs, fingers, then tail bones up to n_bones."""
    bones: list[tuple[str, str | None, tuple[float, float, float], tuple[float, ...]]] = [
        ("hips", None, (0, 0, 1.0), (0, 0, 1.1)),
        ("spine", "hips", (0, 0, 1.1), (0, 0, 1.3)),
        ("chest", "spine", (0, 0, 1.3), (0, 0, 1.5)),
        ("neck", "chest", (0, 0, 1.5), (0, 0, 1.6)),
        ("head", "neck", (0, 0, 1.6), (0, 0, 1.8)),
    ]
    for side, sx in (("L", 1.0), ("R", -1.0)):
        bones += [
            (f"shoulder.{side}", "chest", (0.02 * sx, 0, 1.45), (0.15 * sx, 0, 1.45)),
            (f"upper_arm.{side}", f"shoulder.{side}", (0.15 * sx, 0, 1.45), (0.45 * sx, 0, 1.45)),
            (f"forearm.{side}", f"upper_arm.{side}", (0.45 * sx, 0, 1.45), (0.72 * sx, 0, 1.45)),
            (f"hand.{side}", f"forearm.{side}", (0.72 * sx, 0, 1.45), (0.8 * sx, 0, 1.45)),
            (f"thigh.{side}", "hips", (0.1 * sx, 0, 1.0), (0.1 * sx, 0, 0.55)),
            (f"shin.{side}", f"thigh.{side}", (0.1 * sx, 0, 0.55), (0.1 * sx, 0, 0.1)),
            (f"foot.{side}", f"shin.{side}", (0.1 * sx, 0, 0.1), (0.1 * sx, -0.12, 0.02)),
            (f"toe.{side}", f"foot.{side}", (0.1 * sx, -0.12, 0.02), (0.1 * sx, -0.18, 0.02)),
        ]
        for f, digit in enumerate(("thumb", "f_index", "f_middle", "f_ring", "f_pinky")):
            parent = f"hand.{side}"
            y = -0.03 + 0.015 * f
            for seg in range(1, 4):
                x0 = (0.8 + 0.025 * (seg - 1)) * sx
                bones.append((f"{digit}.{seg:02d}.{side}", parent, (x0, y, 1.45), (x0 + 0.025 * sx, y, 1.45)))
                parent = bones[-1][0]
    parent = "hips"
    for i in range(1, n_bones - len(bones) + 1):
        z = 1.0 - 0.02 * i
        bones.append((f"tail.{i:03d}", parent, (0, 0.05 + 0.02 * (i - 1), z), (0, 0.05 + 0.02 * i, z - 0.02)))
        parent = bones[-1][0]
    if len(bones) != n_bones:
        raise ValueError(f"the layout has {len(bones)} bones, not {n_bones}")
    return bones


def build_armature(name: str = "Bench100", n_bones: int = 100) -> bpy.types.Object:
    """A new armature object (active, selected, in object mode) with n_bones quaternion pose bones."""
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    view_layer = bpy.context.view_layer
    for other in view_layer.objects:
        other.select_set(False)
    view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.mode_set(mode='EDIT')
    for bone_name, parent, head, tail in _bone_layout(n_bones):
        eb = data.edit_bones.new(bone_name)
        eb.head, eb.tail = head, tail
        if parent is not None:
            eb.parent = data.edit_bones[parent]
    bpy.ops.object.mode_set(mode='OBJECT')
    for pb in obj.pose.bones:
        pb.rotation_mode = 'QUATERNION'
    return obj


def _channel_values(bone: int, channel: str, size: int, frames: np.ndarray) -> np.ndarray:
    """(n, size) smooth, bone-specific values: unit quaternions, small locations, scales near 1."""
    phase = 0.37 * bone
    t = frames / 24.0
    if channel == "rotation_quaternion":
        angle = 0.4 * np.sin(2.0 * np.pi * 0.5 * t + phase) + 0.15 * np.sin(2.0 * np.pi * 1.7 * t)
        axis = np.array([np.cos(phase), np.sin(phase), 0.5])
        axis /= np.linalg.norm(axis)
        half = angle / 2.0
        return np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis[None, :]], axis=1)
    base = np.stack([np.sin(2.0 * np.pi * (0.3 + 0.1 * k) * t + phase + k) for k in range(size)], axis=1)
    return 0.05 * base if channel == "location" else 1.0 + 0.02 * base


def build_dense_action(obj: bpy.types.Object, n_keys: int = 2000, name: str = "Bench100Action") -> bpy.types.Action:
    """Key every bone's 10 channels on frames 1..n_keys (Bezier, auto-clamped), in bulk; assign the action."""
    action = bpy.data.actions.new(name)
    slot = action.slots.new(id_type='OBJECT', name=obj.name)
    cb = action.layers.new("Layer").strips.new(type='KEYFRAME').channelbag(slot, ensure=True)
    frames = np.arange(1, n_keys + 1, dtype=np.float64)
    for b, pb in enumerate(obj.pose.bones):
        for channel, size in CHANNELS:
            values = _channel_values(b, channel, size, frames)
            path = f'pose.bones["{pb.name}"].{channel}'
            for index in range(size):
                _bezier_curve(cb, path, index, pb.name, frames, values[:, index])
    return _assign(obj, action, slot)


def import_dance(path: Path = DANCE_TAKE) -> bpy.types.Object | None:
    """The shared dance take imported with Blender's BVH importer (quaternions), or None if the file is absent."""
    if not path.is_file():
        return None
    return import_take(path)


def mocap_takes(exclude: tuple[Path, ...] = (DANCE_TAKE,)) -> list[Path]:
    """The shared mocap takes (*.bvh in MOCAP_DIR, sorted), without `exclude`; empty if the folder is absent."""
    if not MOCAP_DIR.is_dir():
        return []
    skip = {p.resolve() for p in exclude}
    return [p for p in sorted(MOCAP_DIR.glob("*.bvh")) if p.resolve() not in skip]


def import_take(path: Path) -> bpy.types.Object:
    """A BVH take imported with Blender's BVH importer (quaternion rotations), as a user imports it."""
    import addon_utils  # importable only once bpy is

    addon_utils.enable("io_anim_bvh", default_set=True)
    before = set(bpy.data.objects.keys())
    result = bpy.ops.import_anim.bvh(filepath=str(path), rotate_mode='QUATERNION')
    if result != {'FINISHED'}:
        raise RuntimeError(f"BVH import of {path} returned {result}")
    new = [ob for ob in bpy.data.objects if ob.name not in before and ob.type == 'ARMATURE']
    if len(new) != 1:
        raise RuntimeError(f"BVH import of {path} made {len(new)} armatures")
    return new[0]


def fcurves_of(obj: bpy.types.Object) -> list[bpy.types.FCurve]:
    """The F-curves of the object's assigned action slot."""
    cb = compat().assigned_channelbag(obj.animation_data)
    return list(cb.fcurves)


def key_count(obj: bpy.types.Object) -> tuple[int, int]:
    """(F-curves, keys) of the object's assigned action slot."""
    curves = fcurves_of(obj)
    return len(curves), sum(len(fc.keyframe_points) for fc in curves)


def fresh_copy(obj: bpy.types.Object, source: bpy.types.Action) -> bpy.types.Action:
    """Assign a copy of `source` (same slot), so each repetition edits the same input; drop the previous copy and
    the original the adapter kept of it."""
    ad = obj.animation_data
    old = ad.action
    copy = source.copy()
    slot_id = ad.action_slot.identifier if ad.action_slot is not None else None
    ad.action = copy
    slot = next((s for s in copy.slots if s.identifier == slot_id), copy.slots[0])
    ad.action_slot = slot
    if old is not None and old != source:
        drop_action(old)
    return copy


def drop_action(action: bpy.types.Action) -> None:
    """Remove an action and the original the adapter kept of it (a fake-user copy)."""
    store = action.get("aesthetic_originals")  # {slot handle: {"action": original, ...}} (operators/originals.py)
    kept = [entry.get("action") for entry in store.values()] if store is not None else []
    bpy.data.actions.remove(action)
    for original in kept:
        if isinstance(original, bpy.types.Action):
            bpy.data.actions.remove(original)


def build_smooth_action(obj: bpy.types.Object, n_keys: int = 200, name: str = "Smooth48kAction"
                        ) -> bpy.types.Action:
    """The issue's live-edit action: every bone's quaternion keyed on every frame 1..n_keys (60 bones: 48,000
    keys), smooth motion (each bone turns by a rotation vector whose components are each a sum of three sines),
    Bezier with auto-clamped handles, written in bulk; assigned to obj."""
    action = bpy.data.actions.new(name)
    slot = action.slots.new(id_type='OBJECT', name=obj.name)
    cb = action.layers.new("Layer").strips.new(type='KEYFRAME').channelbag(slot, ensure=True)
    frames = np.arange(1, n_keys + 1, dtype=np.float64)
    t = frames / 24.0
    for b, pb in enumerate(obj.pose.bones):
        pb.rotation_mode = 'QUATERNION'
        phase = 0.37 * b
        rotvec = np.stack([sum(a * np.sin(2.0 * np.pi * f * t + phase * (k + 1) + j)
                               for j, (a, f) in enumerate(((0.35, 0.45), (0.12, 1.3), (0.05, 2.9))))
                           for k in range(3)], axis=1)
        angle = np.linalg.norm(rotvec, axis=1)
        axis = rotvec / np.maximum(angle, 1e-12)[:, None]
        quat = np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * axis], axis=1)
        path = f'pose.bones["{pb.name}"].rotation_quaternion'
        for index in range(4):
            _bezier_curve(cb, path, index, pb.name, frames, quat[:, index])
    return _assign(obj, action, slot)


def _bezier_curve(cb, path: str, index: int, group: str, frames: np.ndarray, values: np.ndarray) -> None:
    """One F-curve keyed in bulk: Bezier keys with auto-clamped handles, as keying tools make them."""
    n = len(frames)
    fc = compat().new_fcurve(cb, path, index, group)
    kp = fc.keyframe_points
    kp.add(n)
    kp.foreach_set("co", np.stack([frames, values], axis=1).astype(np.float32).ravel())
    kp.foreach_set("interpolation", np.full(n, 2, dtype=np.int32))
    kp.foreach_set("handle_left_type", np.full(n, 4, dtype=np.int32))
    kp.foreach_set("handle_right_type", np.full(n, 4, dtype=np.int32))
    fc.update()


def _assign(obj, action, slot):
    if obj.animation_data is None:
        obj.animation_data_create()
    obj.animation_data.action = action
    obj.animation_data.action_slot = slot
    return action
