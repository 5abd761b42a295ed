# SPDX-License-Identifier: GPL-3.0-or-later
"""IK arms for extent: found on the rig, evaluated by Blender, handed to the engine as plain arrays.

An arm is posed by IK when an active IK constraint (not muted, influence above 0) solves a two-bone chain lying on
one of the arms extent found (the same rest heads: Rigify's `upper_arm_ik`/`MCH-forearm_ik` over `upper_arm_fk`/
`forearm_fk`, or the arm's own bones), and the control its target follows is keyed in location (Rigify's
`hand_ik`). Where FK controls are keyed too, Rigify's IK/FK switch (`IK_FK` on `upper_arm_parent`) decides; an IK
constraint on the arm's own forearm always wins (it overrides the bones' rotations).

The engine gets, for each such arm, an `IKArm` with a callable that returns armature-space pose matrices as Blender
evaluates them (`scene.frame_set` + `pose.bones.foreach_get('matrix')`, cached per frame), so it stays numpy only.
"""

from __future__ import annotations

import copy

import bpy
import numpy as np

from ..aesthetic_edits.edits.extent import IKArm
from ..aesthetic_edits.limbs import chains_of, find_arm_chains
from . import fcurve_adapter as fa

_SAME_HEAD = 1e-4  # metres (armature units) between rest heads of an IK chain and the arm it drives


class Evaluator:
    """`evaluator(bones, frames) -> {bone: (n, 4, 4)}`: Blender's evaluated pose matrices (armature space)."""

    def __init__(self, obj) -> None:
        self.obj = obj
        self.index = {pb.name: i for i, pb in enumerate(obj.pose.bones)}
        self.cache: dict[float, np.ndarray] = {}

    def __call__(self, bones: list[str], frames: np.ndarray) -> dict[str, np.ndarray]:
        frames = np.asarray(frames, dtype=np.float64)
        missing = [f for f in np.unique(frames) if float(f) not in self.cache]
        if missing:
            scene = self.obj.users_scene[0] if self.obj.users_scene else bpy.context.scene
            keep = (scene.frame_current, scene.frame_subframe)
            pbs = self.obj.pose.bones
            buf = np.empty(len(pbs) * 16, dtype=np.float32)
            try:
                # Action frames, played at the scene frames an NLA strip in tweak mode maps them to.
                for f, at in zip(missing, fa.scene_frames(self.obj, np.array(missing, dtype=np.float64))):
                    whole = int(np.floor(at))
                    scene.frame_set(whole, subframe=float(at - whole))
                    pbs.foreach_get("matrix", buf)
                    self.cache[float(f)] = buf.reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)
            finally:
                scene.frame_set(keep[0], subframe=keep[1])
        stacked = np.stack([self.cache[float(f)] for f in frames]) if len(frames) else np.zeros((0, 0, 4, 4))
        return {b: stacked[:, self.index[b]] if len(frames) else np.zeros((0, 4, 4)) for b in bones}


def _keyed_source(rep, bone: str | None, steps: int = 4) -> str | None:
    """The bone itself or the nearest of its parents whose location is keyed (what the IK target follows)."""
    sk = rep.skeleton
    while bone is not None and steps >= 0:
        track = rep.track_for(bone, "location")
        if track is not None and track.dof.components == (0, 1, 2):
            return bone
        bone, steps = sk.parent(bone), steps - 1
    return None


def _ik_drives(obj, rep, chain, owner: str) -> bool:
    """Does the IK chain (rather than the FK bones) pose the arm?"""
    if owner == chain.fore:
        return True
    base = chain.upper.split(".")[0]
    stem, suffix = base.removesuffix("_fk"), chain.upper[len(base):]
    for pb in obj.pose.bones:  # Rigify's IK/FK switch: 0 is IK, 1 is FK
        if "IK_FK" in pb.keys() and pb.name.startswith(stem) and pb.name.endswith(suffix):
            return float(pb["IK_FK"]) < 0.5
    return rep.rotation_track(chain.upper) is None and rep.rotation_track(chain.fore) is None


def find_ik_arms(obj, rep, chains) -> list[IKArm]:
    """The arms among `chains` that an IK constraint poses from a keyed target, one per side."""
    sk = rep.skeleton
    chains = [c for c in chains if all(b in sk for b in c.bones)]  # the engine says which names are wrong
    evaluate = Evaluator(obj)
    found: dict[str, IKArm] = {}
    for pb in obj.pose.bones:
        for con in pb.constraints:
            if con.type != 'IK' or con.mute or con.influence <= 0 or con.target != obj or not con.subtarget:
                continue
            if pb.parent is None or con.chain_count == 1:
                continue
            upper, fore = pb.parent.name, pb.name
            chain = next((c for c in chains if c.side not in found
                          and np.linalg.norm(sk.head(c.fore) - sk.head(fore)) < _SAME_HEAD
                          and np.linalg.norm(sk.head(c.upper) - sk.head(upper)) < _SAME_HEAD), None)
            if chain is None:
                continue
            target = _keyed_source(rep, con.subtarget if con.subtarget in sk else None)
            if target is None or not _ik_drives(obj, rep, chain, fore):
                continue
            uses_pole = con.pole_target == obj and bool(con.pole_subtarget)
            pole = _keyed_source(rep, con.pole_subtarget) if uses_pole and con.pole_subtarget in sk else None
            parent_space = frozenset(b for b in (target, pole) if b and not obj.data.bones[b].use_local_location)
            found[chain.side] = IKArm(chain.side, upper, fore, target, pole, chain.collar, evaluate, uses_pole,
                                      parent_space)
    return list(found.values())


def with_ik_arms(edit, obj, rep):
    """An extent edit that also knows the rig's IK arms (a copy; any other edit is returned as it is)."""
    if getattr(edit, "name", None) != "extent" or edit["ik_arms"] is not None:
        return edit
    arms = find_ik_arms(obj, rep, chains_of(edit["arm_chains"]) or find_arm_chains(rep.skeleton))
    if not arms:
        return edit
    out = copy.copy(edit)
    out.values = dict(edit.values, ik_arms=arms)
    return out
