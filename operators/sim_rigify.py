# SPDX-License-Identifier: GPL-3.0-or-later
"""The simulate pass on a Rigify rig: the `DEF-` bones are simulated, driven by the evaluated pose of the controls,
and the result is baked onto the FK controls the animator keys, with the limbs switched to FK (as Blender's Bake
Action with visual keying would, one hierarchy level at a time, written with bulk arrays).

`DEF-` bones hang from `ORG-` bones in the armature; for the simulation each one's parent is the nearest `DEF-`
bone up its chain (DEF-thigh.L under DEF-spine, DEF-upper_arm.L under DEF-shoulder.L), so the body is one tree.
"""

from __future__ import annotations

import re

import numpy as np

from . import fcurve_adapter as fa

BODY = re.compile(r"^DEF-(spine(\.\d+)?|(shoulder|upper_arm|forearm|hand|thigh|shin|foot|toe)\.[LR](\.\d+)?)$")
SPECIAL = {"DEF-spine.004": "neck", "DEF-spine.006": "head"}  # Rigify's neck and head controls
LIMB_SWITCHES = ("upper_arm_parent.L", "upper_arm_parent.R", "thigh_parent.L", "thigh_parent.R")


def is_rigify(obj) -> bool:
    names = obj.data.bones.keys()
    return any(n.startswith("DEF-") for n in names) and any(n.startswith("ORG-") for n in names)


def default_bones(obj) -> list[str]:
    """The body's `DEF-` chain: spine, neck and head, shoulders, arms, legs (fingers, face and the rest left out)."""
    return [b.name for b in obj.data.bones if BODY.match(b.name)]


def logical_parents(names: list[str], parents: np.ndarray) -> np.ndarray:
    """Each bone's parent for the simulation: for a `DEF-` bone, the nearest `DEF-` bone up its chain, found
    directly or through the `ORG-` bone of the same name (never itself); others keep theirs."""
    index = {n: i for i, n in enumerate(names)}
    out = np.array(parents, copy=True)
    for i, name in enumerate(names):
        if not name.startswith("DEF-"):
            continue
        p, found = int(parents[i]), -1
        while p >= 0:
            pname = names[p]
            if pname.startswith("DEF-") and p != i:
                found = p
                break
            if pname.startswith("ORG-"):
                twin = index.get("DEF-" + pname[4:], -1)
                if twin >= 0 and twin != i:
                    found = twin
                    break
            p = int(parents[p])
        out[i] = found
    return out


def control_of(obj, bone: str) -> str | None:
    """The FK control that poses a `DEF-` bone (None for in-between segments like DEF-upper_arm.L.001)."""
    pbs = obj.pose.bones
    if bone in SPECIAL:
        return SPECIAL[bone] if SPECIAL[bone] in pbs else None
    m = re.match(r"^DEF-(.+?)(\.[LR])?$", bone)
    if m is None:
        return None
    stem, side = m.group(1), m.group(2) or ""
    if re.search(r"\.\d+$", stem) and not stem.startswith("spine"):
        return None  # a B-bone segment of a limb bone: it follows
    num = ""
    if stem.startswith("spine"):
        stem, num = "spine", bone[len("DEF-spine"):]
    for candidate in (f"{stem}_fk{num}{side}", f"{stem}{num}{side}"):
        if candidate in pbs:
            return candidate
    return None


def key_tensions(obj, mapping, bones) -> dict:
    """{DEF bone: (key frames, tension)} from its control's rotation track, else every control key's frame."""
    tracks = {t.dof.bone: t for t in mapping.representation.tracks
              if t.dof.bone is not None and t.dof.channel in ("rotation_quaternion", "rotation_euler",
                                                                "rotation_axis_angle")}
    every = np.unique(np.concatenate([t.times for t in tracks.values()])) if tracks else np.empty(0)
    out = {}
    for bone in bones:
        control = control_of(obj, bone)
        track = tracks.get(control)
        if track is not None:
            out[bone] = (np.asarray(fa.scene_frames(obj, track.times), float), np.asarray(track.tension, float))
        else:
            out[bone] = (np.asarray(fa.scene_frames(obj, every), float), np.full(len(every), np.nan))
    return out


def simulated_poses(arrays: dict, result) -> dict[str, np.ndarray]:
    """Armature-space rotations (F, 3, 3) of the simulated `DEF-` bones, by forward kinematics over the logical
    parents from the pinned bones' sampled poses."""
    from ..sim import quat as Q

    names, parents, rest, pose = arrays["names"], arrays["parents"], arrays["rest"], arrays["pose"]
    local = {b: Q.to_matrix(result.local[:, k]) for k, b in enumerate(result.bones)}
    out: dict[str, np.ndarray] = {}

    def world(i):
        name = names[i]
        if name in out:
            return out[name]
        if name not in local:
            return pose[:, i, :3, :3]
        p = int(parents[i])
        rel = (np.linalg.inv(rest[p]) @ rest[i])[:3, :3] if p >= 0 else rest[i][:3, :3]
        above = world(p) if p >= 0 else np.eye(3)
        out[name] = above @ rel @ local[name]
        return out[name]

    for b in result.bones:
        world(names.index(b))
    return out


def bake(obj, scene, cb, result, arrays, tolerance: float = 0.0) -> tuple[int, int, float]:
    """Bake the simulated `DEF-` pose onto the FK controls of the assigned (baked) action, limbs switched to FK;
    with a tolerance (degrees) the keys are reduced. Returns (keys kept, keys sampled, largest deviation)."""
    pbs = obj.pose.bones
    frames = np.asarray(result.frames, float)
    action_frames = fa.action_frames(obj, frames)
    for switch in LIMB_SWITCHES:  # FK: 1 on Rigify's IK/FK sliders
        if switch in pbs and "IK_FK" in pbs[switch].keys():
            fa.write_samples(cb, f'pose.bones["{switch}"]["IK_FK"]', [action_frames[[0, -1]]],
                             [np.ones(2)])
    targets = simulated_poses(arrays, result)
    names, rest = arrays["names"], arrays["rest"]
    for i in result.character.mocap:  # the pinned roots keep their keyed pose (the spine's FK moves them too)
        root = result.character.names[i]
        targets[root] = arrays["pose"][:, names.index(root), :3, :3]
    pairs = []
    for bone in list(targets):
        control = control_of(obj, bone)
        if control is None:
            continue
        c, d = names.index(control), names.index(bone)
        offset = (np.linalg.inv(rest[d]) @ rest[c])[:3, :3]  # the control's rest relative to the DEF bone's
        pairs.append((control, targets[bone] @ offset))
    depth = {}
    for control, _ in pairs:
        n, b = 0, obj.data.bones[control].parent
        while b is not None:
            n, b = n + 1, b.parent
        depth[control] = n
    levels = sorted({depth[c] for c, _ in pairs})
    channels = {c: fa.rotation_channel(pbs[c].rotation_mode) for c, _ in pairs}
    values = {c: np.empty((len(frames), 4 if channels[c] != "rotation_euler" else 3)) for c, _ in pairs}
    keep = (scene.frame_current, scene.frame_subframe)
    view_layer = bpy_context().view_layer
    try:
        for f, frame in enumerate(frames):
            scene.frame_set(int(frame))
            for level in levels:  # parents first, each level under its parents' new pose
                for control, target in pairs:
                    if depth[control] != level:
                        continue
                    pb = pbs[control]
                    m = np.array(pb.matrix, dtype=np.float64)
                    scale = np.linalg.norm(m[:3, :3], axis=0)
                    m[:3, :3] = target[f] * scale
                    pb.matrix = _matrix(m)
                view_layer.update()
            for control, _ in pairs:
                pb = pbs[control]
                values[control][f] = tuple(getattr(pb, channels[control]))
    finally:
        scene.frame_set(keep[0], subframe=keep[1])
    from ..sim import keys as sim_keys
    from ..sim import quat as Q
    from .sim_ops import channel_values

    kept, total, worst = 0, 0, 0.0
    for control, _ in pairs:
        v = values[control]
        _, _, to_q = channel_values(pbs[control].rotation_mode, np.tile([1.0, 0, 0, 0], (1, 1)))
        if channels[control] == "rotation_quaternion":
            v = Q.continuous(v)
        idx, dev = sim_keys.reduce(frames, v, tolerance, to_q) if tolerance > 0 else (np.arange(len(frames)), 0.0)
        kept, total, worst = kept + len(idx) * v.shape[1], total + v.size, max(worst, dev)
        fa.write_samples(cb, fa.bone_path(control, channels[control]), [action_frames[idx]] * v.shape[1],
                         list(v[idx].T), group_name=control)
    return kept, total, worst


def _matrix(m):
    from mathutils import Matrix
    return Matrix(m.tolist())


def bpy_context():
    import bpy
    return bpy.context
