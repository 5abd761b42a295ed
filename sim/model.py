# SPDX-License-Identifier: GPL-3.0-or-later
"""The MuJoCo character, built with `mujoco.MjSpec` from plain arrays (no bpy).

One body per simulated bone, its frame the bone's rest frame, a capsule along the bone's +Y. The joint is a ball,
or hinges where a Limit Rotation constraint (Euler XYZ, local space) locks axes or limits them: the free axes
become hinges declared z, y, x (which matches Blender's XYZ Euler), with the constraint's ranges; three locked
axes weld the bone to its parent. Bones whose parent is not simulated hang from a mocap body that follows the
bone's keyed world pose (the pinned root). Everything is in metres: the caller converts the rig's units.
Tiny and zero-length bones get a minimum capsule (`MIN_LENGTH`), a minimum mass and joint armature, never a
crash. Masses come from `masses.py`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import masses as _masses
from . import quat as Q

MIN_LENGTH = 0.02  # m: shorter bones get a capsule this long
MIN_MASS = 0.01  # kg
ARMATURE = 1e-4  # joint armature (kg m^2): keeps tiny bones stable
HELP_TIMECONST = 0.2  # s: the soft weld that helps a standing character (its force is reported)
_RADIUS = {"head": 0.09, "trunk": 0.11, "upper_arm": 0.045, "forearm": 0.038, "hand": 0.03, "thigh": 0.07,
           "shank": 0.05, "foot": 0.035}


@dataclass
class Rig:
    """A rig as plain arrays. `rest` is (n, 4, 4) armature-space rest matrices with translations in metres,
    `lengths` (n,) metres, `parents` (n,) indices (-1: none). `limits` maps a bone name to (min, max, use) Euler
    XYZ radians / flags of its Limit Rotation constraint."""

    names: list[str]
    parents: np.ndarray
    rest: np.ndarray
    lengths: np.ndarray
    limits: dict = field(default_factory=dict)


@dataclass
class Joint:
    bone: int  # index into the simulated bones
    kind: str  # "ball", "hinge", "weld" (to the parent or the pin) or "free" (a standing root)
    axes: tuple = ()  # hinge axes (0 x, 1 y, 2 z) in declaration order
    qpos: int = -1  # first qpos address
    dof: int = -1  # first dof address
    actuators: tuple = ()  # actuator ids (one for a ball, one per hinge)


@dataclass
class Character:
    spec: object
    model: object
    names: list[str]  # simulated bones, in body order
    rig_index: np.ndarray  # their indices in the rig
    parents: np.ndarray  # parent among the simulated bones (-1: hangs from a mocap body)
    joints: list[Joint]
    body_ids: np.ndarray
    mocap: dict  # simulated bone index -> mocap id, for the bones that hang from one
    masses: np.ndarray
    recognised: bool
    notes: list[str]
    floor: bool = False

    def mjcf(self) -> str:
        """The model as MJCF XML, for inspection."""
        return self.spec.to_xml()


def _sides(rest: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    mid = rest[:, 0, 3] + 0.5 * lengths * rest[:, 0, 1]
    return np.where(mid > 1e-3, 1, np.where(mid < -1e-3, -1, 0))


def _joint_kind(limit) -> tuple[str, tuple, list]:
    """(kind, hinge axes in declaration order, ranges) for a Limit Rotation (min, max, use) or None."""
    if limit is None:
        return "ball", (), []
    lo, hi, use = (np.asarray(x, dtype=float) for x in limit)
    use = np.asarray(use, dtype=bool)
    if not use.any():
        return "ball", (), []
    locked = use & (np.abs(hi - lo) < 1e-6)
    free = [a for a in (2, 1, 0) if not locked[a]]
    if not free:
        return "weld", (), []
    return "hinge", tuple(free), [(lo[a], hi[a]) if use[a] else None for a in free]


SOLE_RADIUS = 0.02  # m


def _add_soles(spec, bodies, names, parents, segments, rest, length) -> None:
    """Standing: a flat sole under each foot (a capsule from behind the ankle to the toe tip, at the level of the
    foot chain's lowest point), the only part of a foot that touches the floor; the foot's own capsules slope and
    would stand it on its toes."""
    import mujoco

    tails = rest[:, :3, 3] + rest[:, :3, 1] * length[:, None]
    for i, seg in enumerate(segments):
        if seg != "foot" or (parents[i] >= 0 and segments[parents[i]] == "foot"):
            continue
        chain = [i]
        while True:
            kids = [k for k in range(len(names)) if parents[k] == chain[-1] and segments[k] == "foot"]
            if not kids:
                break
            chain.append(kids[0])
        low = min(min(rest[k, 2, 3], tails[k, 2]) for k in chain)
        ankle, tip = rest[i, :3, 3], tails[chain[-1]]
        forward = tip - ankle
        forward[2] = 0.0
        forward /= max(np.linalg.norm(forward), 1e-6)
        heel = np.array([*(ankle[:2] - 0.04 * forward[:2]), low + SOLE_RADIUS])
        toe = np.array([*tip[:2], low + SOLE_RADIUS])
        inv = np.linalg.inv(rest[i])
        a, b = (inv[:3, :3] @ p + inv[:3, 3] for p in (heel, toe))
        g = bodies[i].add_geom(name=f"sole:{names[i]}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                               fromto=[*a.tolist(), *b.tolist()], size=[SOLE_RADIUS, 0, 0], mass=1e-3)
        g.contype, g.conaffinity = 1, 0
        for k in chain:
            bodies[k].geoms[0].contype = 0


def build(rig: Rig, bones: list[str] | None = None, total_mass: float = 70.0, floor: bool = False,
          timestep: float = 0.001) -> Character:
    """The MuJoCo character of `bones` (default: all of the rig's bones). With `floor`, a ground plane at z = 0 and
    contacts between it and every capsule (standing mode); without, no contacts at all (pinned root)."""
    import mujoco

    names = list(rig.names)
    wanted = names if bones is None else [n for n in names if n in set(bones)]
    if not wanted:
        raise ValueError("no bones to simulate")  # simulate() says it in words first
    index = {n: i for i, n in enumerate(names)}
    sel = np.array([index[n] for n in wanted], dtype=np.int64)
    pos_of = {int(r): i for i, r in enumerate(sel)}
    parents = np.array([pos_of.get(int(rig.parents[r]), -1) if rig.parents[r] >= 0 else -1 for r in sel])
    # bodies must be added parent first: order the simulated bones by depth
    depth = np.zeros(len(sel), dtype=int)
    for i in range(len(sel)):
        p = parents[i]
        while p >= 0:
            depth[i] += 1
            p = parents[p]
    order = np.argsort(depth, kind="stable")
    sel, parents_old = sel[order], parents[order]
    remap = {int(o): k for k, o in enumerate(order)}
    parents = np.array([remap[int(p)] if p >= 0 else -1 for p in parents_old])
    wanted = [names[r] for r in sel]

    notes = []
    lengths = np.asarray(rig.lengths, float)[sel]
    short = lengths < MIN_LENGTH
    if short.any():
        notes.append(f"{int(short.sum())} bone(s) shorter than {MIN_LENGTH * 100:.0f} cm given a minimum capsule: "
                     + ", ".join(np.array(wanted)[short][:4]) + (" and more" if int(short.sum()) > 4 else ""))
    length = np.maximum(lengths, MIN_LENGTH)
    segments = [_masses.segment_of(n) for n in wanted]
    radius = np.array([min(_RADIUS.get(s, 0.12 * L), 0.45 * L) if s else 0.12 * L
                       for s, L in zip(segments, length)])
    radius = np.clip(radius, 0.005, 0.12)
    mass, recognised = _masses.masses(wanted, length, radius, _sides(rig.rest[sel], length), total_mass)
    mass = np.maximum(mass, MIN_MASS)

    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if floor:
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], condim=3,
                                friction=[1.0, 0.005, 0.0001])
    rest = np.asarray(rig.rest, float)[sel]
    bodies, joints, mocap_of = [], [], {}
    for i, name in enumerate(wanted):
        p = parents[i]
        if p < 0:
            pin = spec.worldbody.add_body(name=f"pin:{name}", mocap=True, pos=rest[i, :3, 3].tolist(),
                                          quat=Q.from_matrix(rest[i, :3, :3]).tolist())
            mocap_of[i] = pin
            # pinned: the root hangs from its pin; standing: it is free, and the pin only helps, softly (a weld)
            holder = spec.worldbody if floor else pin
            local = rest[i] if floor else np.eye(4)
        else:
            holder = bodies[p]
            local = np.linalg.inv(rest[p]) @ rest[i]
        body = holder.add_body(name=name, pos=local[:3, 3].tolist(), quat=Q.from_matrix(local[:3, :3]).tolist())
        geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, float(length[i]), 0],
                             size=[float(radius[i]), 0, 0], mass=float(mass[i]))
        if not floor:
            geom.contype = 0
            geom.conaffinity = 0
        else:
            geom.contype = 1  # every capsule touches the floor (so a fall is seen), none touch each other
            geom.conaffinity = 0
        kind, axes, ranges = (("free" if floor else "weld"), (), []) if p < 0 else _joint_kind(rig.limits.get(name))
        if kind == "free":
            body.add_freejoint(name=name)
            eq = spec.add_equality(name=f"help:{name}", type=mujoco.mjtEq.mjEQ_WELD, name1=f"pin:{name}",
                                   name2=name, objtype=mujoco.mjtObj.mjOBJ_BODY)
            eq.data = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1] + [0] * (len(eq.data) - 11)
            eq.solref = [HELP_TIMECONST, 1.0]
        elif kind == "ball":
            body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_BALL, armature=ARMATURE)
        elif kind == "hinge":
            for a, rng in zip(axes, ranges):
                axis = [0.0, 0.0, 0.0]
                axis[a] = 1.0
                kw = dict(range=[float(rng[0]), float(rng[1])], limited=mujoco.mjtLimited.mjLIMITED_TRUE) \
                    if rng is not None else {}
                body.add_joint(name=f"{name}:{'xyz'[a]}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis,
                               armature=ARMATURE, **kw)
        bodies.append(body)
        joints.append(Joint(i, kind, axes))
    if floor:
        _add_soles(spec, bodies, wanted, parents, segments, rest, length)
    for jt in joints:
        name = wanted[jt.bone]
        if jt.kind == "ball":
            act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_orientation(kp=1.0, kv=0.1, ctrlspec=mujoco.mjtCtrlChart.mjCHART_QUAT)
        elif jt.kind == "hinge":
            for a in jt.axes:
                act = spec.add_actuator(name=f"{name}:{'xyz'[a]}", target=f"{name}:{'xyz'[a]}",
                                        trntype=mujoco.mjtTrn.mjTRN_JOINT)
                act.set_to_position(kp=1.0, kv=0.1)
    model = spec.compile()
    body_ids = np.array([model.body(n).id for n in wanted])
    mocap = {i: int(model.body_mocapid[model.body(f"pin:{wanted[i]}").id]) for i in mocap_of}
    for jt in joints:
        name = wanted[jt.bone]
        if jt.kind == "free":
            jt.qpos, jt.dof = int(model.joint(name).qposadr[0]), int(model.joint(name).dofadr[0])
        if jt.kind == "ball":
            j = model.joint(name)
            jt.qpos, jt.dof = int(j.qposadr[0]), int(j.dofadr[0])
            jt.actuators = (model.actuator(name).id,)
        elif jt.kind == "hinge":
            j = model.joint(f"{name}:{'xyz'[jt.axes[0]]}")
            jt.qpos, jt.dof = int(j.qposadr[0]), int(j.dofadr[0])
            jt.actuators = tuple(model.actuator(f"{name}:{'xyz'[a]}").id for a in jt.axes)
    if not recognised:
        notes.append("bone names not recognised as a human rig: masses by volume")
    return Character(spec, model, wanted, sel, parents, joints, body_ids, mocap, mass, recognised, notes, floor)
