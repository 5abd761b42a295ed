# SPDX-License-Identifier: GPL-3.0-or-later
"""The rig as the simulate pass needs it, in plain arrays (metres): rest frames, lengths, Limit Rotation ranges,
the reference motion sampled from Blender's evaluated pose, and each bone's keys with their tension.

Only reads; never writes. `sim/` gets numpy arrays and never sees bpy.
"""

from __future__ import annotations

import numpy as np

from . import fcurve_adapter as fa

ROTATION_PATHS = ("rotation_quaternion", "rotation_euler", "rotation_axis_angle")


TALLEST = 10.0  # metres: a character taller than this was made in centimetres (a BVH import at scale 1)


def metres_per_unit(obj, scene) -> float:
    """How many metres one armature-space unit is: the object's (uniform) scale times the scene's unit scale, and
    0.01 more when that makes the character taller than `TALLEST` (motion capture in centimetres imported at scale
    1, as Blender's BVH importer does by default: a 150 m character would be simulated otherwise)."""
    scale = np.abs(np.asarray(obj.matrix_world.to_scale(), float))
    metres = float(scale.mean()) * float(scene.unit_settings.scale_length or 1.0)
    return metres * 0.01 if _height(obj) * metres > TALLEST else metres


def _height(obj) -> float:
    """The armature's extent in its own units: the tallest span of its bones' rest heads and tails."""
    bones = obj.data.bones
    if not len(bones):
        return 0.0
    points = np.array([p for b in bones for p in (b.head_local, b.tail_local)], dtype=np.float64)
    return float(np.max(np.ptp(points, axis=0)))


def scale_note(obj, scene) -> str | None:
    """What the report says when the rig was taken to be in centimetres."""
    scale = np.abs(np.asarray(obj.matrix_world.to_scale(), float))
    metres = float(scale.mean()) * float(scene.unit_settings.scale_length or 1.0)
    if _height(obj) * metres > TALLEST:
        return (f"'{obj.name}' is {_height(obj) * metres:.0f} m tall in scene units: taken as centimetres (a "
                f"{_height(obj) * metres / 100:.2f} m character); set the scene's unit scale to make it explicit")
    return None


def _world_rigid(obj, scene, metres: float | None = None) -> np.ndarray:
    """The object's world matrix as a rotation and a translation in metres (scale taken out)."""
    m = np.array(obj.matrix_world, dtype=np.float64)
    r = m[:3, :3]
    u, _, vt = np.linalg.svd(r)
    out = np.eye(4)
    out[:3, :3] = u @ vt
    scale = float(np.abs(np.asarray(obj.matrix_world.to_scale(), float)).mean()) or 1.0
    metres = metres_per_unit(obj, scene) if metres is None else metres
    out[:3, 3] = m[:3, 3] * metres / scale  # scene units in metres (centimetres if taken so)
    return out


def rig_arrays(obj, scene):
    """(names, parents, rest (n,4,4) in metres, lengths in metres, limits {name: (min, max, use)} in radians)."""
    skeleton = fa.read_skeleton(obj)
    s = metres_per_unit(obj, scene)
    rest = skeleton.rest.copy()
    rest[:, :3, 3] *= s
    limits = {}
    for name, lim in fa.read_limits(obj).items():
        if getattr(lim, "order", "XYZ") == "XYZ":
            limits[name] = (np.asarray(lim.minimum, float), np.asarray(lim.maximum, float),
                            np.asarray(lim.use, bool))
    return list(skeleton.names), np.asarray(skeleton.parents), rest, skeleton.lengths * s, limits


def sample_pose(obj, scene, frames: np.ndarray, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """Blender's evaluated pose on `frames`: (F, n, 4, 4) armature-space pose matrices in metres and the object's
    world matrices (F, 4, 4), rotation and metres only. The scene's frame is put back afterwards."""
    pbs = obj.pose.bones
    n = len(pbs)
    s = metres_per_unit(obj, scene)
    out = np.empty((len(frames), n, 4, 4))
    world = np.empty((len(frames), 4, 4))
    buf = np.empty(n * 16, dtype=np.float32)
    keep = (scene.frame_current, scene.frame_subframe)
    try:
        for i, f in enumerate(frames):
            whole = int(np.floor(f))
            scene.frame_set(whole, subframe=float(f - whole))
            pbs.foreach_get("matrix", buf)
            out[i] = buf.reshape(n, 4, 4).transpose(0, 2, 1)
            world[i] = _world_rigid(obj, scene, s)  # the rig's size is read once, not on every frame
            if progress is not None and i % 16 == 0:
                progress(i / max(len(frames), 1))
    finally:
        scene.frame_set(keep[0], subframe=keep[1])
    out[..., :3, 3] *= s
    return out, world


def local_rotations(parents: np.ndarray, rest: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(F, n, 4) each bone's rotation relative to its rest, from armature-space pose matrices: what
    `rotation_quaternion` holds on a rig without constraints (the evaluated pose on any rig)."""
    from ..sim import quat as Q

    rel_rest = rest.copy()
    rel_pose = pose.copy()
    has = parents >= 0
    p = np.where(has, parents, 0)
    rel_rest[has] = np.linalg.inv(rest[p[has]]) @ rest[has]
    rel_pose[:, has] = np.linalg.inv(pose[:, p[has]]) @ pose[:, has]
    local = np.linalg.inv(rel_rest)[None, :, :3, :3] @ rel_pose[..., :3, :3]
    return Q.continuous(Q.from_matrix(local))


def key_tensions(obj, bones) -> tuple[dict, object]:
    """{bone: (key frames in scene frames, tension per key with NaN for unset)} from the engine's tracks, read
    through the adapter, and the mapping itself."""
    mapping = fa.read(obj, skip_unusable=True)
    out = {}
    for track in mapping.representation.tracks:
        bone, channel = track.dof.bone, track.dof.channel
        if bone is None or bone not in bones or channel not in ROTATION_PATHS:
            continue
        frames = fa.scene_frames(obj, track.times)
        out[bone] = (np.asarray(frames, float), np.asarray(track.tension, float))
    return out, mapping


def default_bones(obj, mapping) -> list[str]:
    """The deforming bones the action rotates."""
    keyed = {t.dof.bone for t in mapping.representation.tracks if t.dof.bone is not None}
    return [b.name for b in obj.data.bones if b.use_deform and b.name in keyed]



def constrained(obj, bones) -> list[str]:
    """The bones among `bones` whose pose constraints (other than Limit Rotation) move them, IK chains included:
    keys on them could not hold a simulated pose."""
    hit = set()
    for pb in obj.pose.bones:
        for con in pb.constraints:
            if con.mute or con.influence == 0 or con.type == 'LIMIT_ROTATION' or not getattr(con, "enabled", True):
                continue
            hit.add(pb.name)
            if con.type in ('IK', 'SPLINE_IK'):
                bone, count = pb, con.chain_count or 255
                for _ in range(count - 1):
                    bone = bone.parent
                    if bone is None:
                        break
                    hit.add(bone.name)
    return [b for b in bones if b in hit]
