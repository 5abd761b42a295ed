# SPDX-License-Identifier: GPL-3.0-or-later
"""The stepping loop: the character tracks the reference through its tension actuators, at a fixed time step with
substeps, after a settling preroll into the first pose; the result is sampled back on the reference's frames
(numpy and mujoco only).

Same input, same keys: the model is built afresh, the state set from the reference, and nothing depends on the
scene's frame rate except where the frames are sampled, so a bake repeats bit for bit on the same machine.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import control as C
from . import model as M
from . import quat as Q


class SimulationError(Exception):
    """The simulation failed (a blow-up, nothing to simulate); said in words for the user."""


class Cancelled(Exception):
    """The user cancelled."""


@dataclass
class Result:
    character: M.Character
    frames: np.ndarray  # (F,) the reference's frames
    local: np.ndarray  # (F, n, 4) simulated rotation of each jointed simulated bone relative to its rest
    bones: list[str]  # the jointed simulated bones (the rows of `local`); pinned bones follow their keys
    reference: np.ndarray  # (F, n, 4) the reference for the same bones
    error_rms: np.ndarray  # (n,) degrees
    error_max: np.ndarray  # (n,) degrees
    seconds: float  # simulated time, preroll included
    help_force: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (F,) N of non-physical help (standing)
    notes: list[str] = field(default_factory=list)
    extra: dict = field(default_factory=dict)
    root_world: dict = field(default_factory=dict)  # standing: bone -> (F, 4, 4) simulated world pose, metres

    def error(self, bone: str) -> tuple[float, float]:
        i = self.bones.index(bone)
        return float(self.error_rms[i]), float(self.error_max[i])


def _sample_positions(times, pos, at):
    at = np.clip(at, times[0], times[-1])
    out = np.empty((len(at),) + pos.shape[1:])
    flat = pos.reshape(len(times), -1)
    res = out.reshape(len(at), -1)
    for c in range(flat.shape[1]):
        res[:, c] = np.interp(at, times, flat[:, c])
    return out


class _Plan:
    """Where each joint's state and controls live in MuJoCo's arrays."""

    def __init__(self, ch: M.Character):
        m = ch.model
        self.jointed = [jt for jt in ch.joints if jt.kind in ("ball", "hinge")]
        self.ctrladr = np.asarray(m.actuator_ctrladr) if hasattr(m, "actuator_ctrladr") else None

    def set_qpos(self, qpos: np.ndarray, q: np.ndarray) -> None:
        """Write local rotations `q` (n_jointed, 4) into qpos."""
        for k, jt in enumerate(self.jointed):
            if jt.kind == "ball":
                qpos[jt.qpos:jt.qpos + 4] = q[k]
            else:
                e = Q.euler_xyz(q[k])
                for n, a in enumerate(jt.axes):
                    qpos[jt.qpos + n] = e[a]

    def read_qpos(self, qpos: np.ndarray) -> np.ndarray:
        """(..., n_jointed, 4) local rotations from qpos (..., nq)."""
        out = np.empty(qpos.shape[:-1] + (len(self.jointed), 4))
        for k, jt in enumerate(self.jointed):
            if jt.kind == "ball":
                out[..., k, :] = Q.normalised(qpos[..., jt.qpos:jt.qpos + 4])
            else:
                e = np.zeros(qpos.shape[:-1] + (3,))
                for n, a in enumerate(jt.axes):
                    e[..., a] = qpos[..., jt.qpos + n]
                out[..., k, :] = Q.from_euler_xyz(e)
        return out


def _lowest(ch, model, data, bones) -> float:
    """The lowest point (z) of the capsules of `bones` (all bones if none)."""
    ids = [int(ch.body_ids[i]) for i in bones] or [int(b) for b in ch.body_ids]
    soles = [g for g in range(model.ngeom) if (model.geom(g).name or "").startswith("sole:")]
    low = np.inf
    for g in range(model.ngeom):
        if (g in soles) if soles else int(model.geom_bodyid[g]) in ids:
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
            r, half = model.geom_size[g, 0], model.geom_size[g, 1]
            c = data.geom_xpos[g]
            low = min(low, c[2] - abs(axis[2]) * half - r)
    return float(low)


def _set_mocap(ch, data, roots, pos, quat, k):
    for n, (i, mid) in enumerate(roots):
        data.mocap_pos[mid] = pos[k, n]
        data.mocap_quat[mid] = quat[k, n]


_WARNINGS = ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS", "mjWARN_BADCTRL")


def check(model, data, t: float, fps: float, frame0: float) -> None:
    """Raise SimulationError if MuJoCo warned of a bad state or control (after which it resets to the rest pose or
    drops every actuator force, silently), or the velocities ran away."""
    import mujoco
    for kind in _WARNINGS:
        if data.warning[int(getattr(mujoco.mjtWarning, kind))].number:
            raise _blowup(data, model, t, fps, frame0, kind)
    if not np.isfinite(data.qvel).all() or np.abs(data.qvel).max(initial=0.0) > 1e4:
        raise _blowup(data, model, t, fps, frame0, "mjWARN_BADQVEL")


def _blowup(data, model, t, fps, frame0, kind):
    import mujoco
    w = data.warning[int(getattr(mujoco.mjtWarning, kind))]
    dof = int(w.lastinfo)
    bone = "?"
    if kind == "mjWARN_BADCTRL":  # lastinfo is the control's index: the joint of the actuator that owns it
        adr = np.asarray(model.actuator_ctrladr)
        a = int(np.searchsorted(adr, dof, side="right") - 1)
        if 0 <= a < len(adr):
            bone = model.joint(int(model.actuator_trnid[a, 0])).name.split(":")[0]
    elif 0 <= dof < model.nv:
        jid = int(model.dof_jntid[dof])
        bone = model.joint(jid).name.split(":")[0]
    else:
        bad = np.flatnonzero(~np.isfinite(data.qvel) | (np.abs(data.qvel) > 1e3))
        if len(bad):
            bone = model.joint(int(model.dof_jntid[bad[0]])).name.split(":")[0]
    frame = frame0 + max(t, 0.0) * fps
    return SimulationError(f"The simulation blew up at frame {frame:.0f} (bone '{bone}', MuJoCo {kind[7:]}): "
                           "lower the tension or raise the simulation rate; nothing was written")


def simulate(rig: M.Rig, ref: C.Reference, settings: C.Settings | None = None, bones: list[str] | None = None,
             progress=None, balance=None) -> Result:
    """Simulate `bones` of `rig` (default all) tracking `ref`. `progress(fraction)` is called now and then and may
    return False to cancel (raises `Cancelled`). `balance` (standing mode) is a `balance.Controller` factory."""
    run = steps(rig, ref, settings, bones, balance)
    while True:
        try:
            fraction = next(run)
        except StopIteration as done:
            return done.value
        if progress is not None and progress(fraction) is False:
            run.close()
            raise Cancelled()


def steps(rig: M.Rig, ref: C.Reference, settings: C.Settings | None = None, bones: list[str] | None = None,
          balance=None):
    """`simulate` as a generator: yields the fraction done every 2 % of the run and returns the Result, so an
    interface can step it between events (and cancel by dropping it)."""
    import mujoco

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_quiet)
    try:
        return (yield from _steps(rig, ref, settings, bones, balance))
    finally:
        mujoco.set_mju_user_warning(previous)


def _quiet(message: str) -> None:
    """MuJoCo's warnings are read from its counters and reported with the frame and bone; without this, MuJoCo
    would also write them to a MUJOCO_LOG.TXT in Blender's working folder."""


def _steps(rig, ref, settings, bones, balance):
    import mujoco

    settings = settings or C.Settings()
    standing = settings.root == "STANDING"
    ch = M.build(rig, bones, settings.total_mass, floor=standing, timestep=1.0 / settings.rate)
    model = ch.model
    data = mujoco.MjData(model)
    plan = _Plan(ch)
    if not plan.jointed:
        raise SimulationError("No simulatable bones: every chosen bone is pinned or locked (the topmost chosen bone "
                              "is the pinned root, which follows its keys: choose its parent too, or more bones)")
    sel = ch.rig_index
    jrig = np.array([sel[jt.bone] for jt in plan.jointed])
    names = [ch.names[jt.bone] for jt in plan.jointed]
    roots = [(i, mid) for i, mid in ch.mocap.items()]

    bad = ~np.isfinite(ref.local[:, jrig]).all(axis=-1)
    if bad.any():
        f, b = np.argwhere(bad)[0]
        raise SimulationError(f"The pose of '{names[b]}' at frame {ref.frames[f]:.0f} is not a number (NaN): fix the "
                              "rig or its keys; nothing was written")
    times = ref.seconds
    dt = settings.control_dt
    nticks = int(np.ceil(times[-1] / dt - 1e-9)) + 1
    ticks = np.arange(nticks) * dt
    q_ref = C.Q.slerp_samples(times, ref.local[:, jrig], ticks) if len(times) > 1 else \
        np.repeat(ref.local[:1, jrig], nticks, axis=0)
    root_rig = np.array([sel[i] for i, _ in roots], dtype=np.int64)
    root_m = ref.world[:, root_rig]
    root_pos = _sample_positions(times, root_m[..., :3, 3], ticks)
    root_quat = Q.slerp_samples(times, Q.from_matrix(root_m[..., :3, :3]), ticks)

    # the first pose, and each joint's effective inertia there
    shift = 0.0
    free = [(n, jt) for n, (i, _) in enumerate(roots) for jt in ch.joints if jt.bone == i and jt.kind == "free"]

    def pose_at(k, d):
        plan.set_qpos(d.qpos, q_ref[k])
        _set_mocap(ch, d, roots, root_pos, root_quat, k)
        for n, jt in free:
            d.qpos[jt.qpos:jt.qpos + 3] = root_pos[k, n]
            d.qpos[jt.qpos + 3:jt.qpos + 7] = root_quat[k, n]
        d.qvel[:] = 0.0

    pose_at(0, data)
    mujoco.mj_forward(model, data)
    if standing:  # the floor under the lowest foot of the first pose
        from . import balance as B
        # MuJoCo keeps the world's geoms where they were compiled, so the character is moved instead: its
        # soles a little into the floor at z = 0 (the baked root gets the shift back)
        shift = _lowest(ch, model, data, B.feet(ch)) + B.PRELOAD
        root_pos[..., 2] -= shift
        pose_at(0, data)
        mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    diag = np.diag(full).copy()
    if standing:  # a standing leg carries the body: its joints move the body's mass, not only the leg's
        from . import masses as _masses
        com = data.subtree_com[int(ch.body_ids[0])]
        total = float(np.sum(model.body_mass))
        for jt in plan.jointed:
            if _masses.segment_of(ch.names[jt.bone]) in ("thigh", "shank", "foot"):
                lever = np.linalg.norm(com - data.xpos[int(ch.body_ids[jt.bone])])
                n = 3 if jt.kind == "ball" else len(jt.axes)
                diag[jt.dof:jt.dof + n] += 0.5 * total * lever ** 2

    # gravity torques at every key time (the transitions' start and end states)
    scratch = mujoco.MjData(model)
    frame0 = float(ref.frames[0])
    key_seconds = {}
    for name in names:
        kf, kt = ref.keys.get(name, (np.empty(0), np.empty(0)))
        key_seconds[name] = ((np.asarray(kf, float) - frame0) / ref.fps, np.asarray(kt, float))
    unique = np.unique(np.concatenate([s for s, _ in key_seconds.values()] + [np.array([0.0])]))
    gravity = {}
    if settings.gravity_compensation:
        for s in unique:
            k = int(np.clip(round(s / dt), 0, nticks - 1))
            pose_at(k, scratch)
            mujoco.mj_forward(model, scratch)
            gravity[float(s)] = scratch.qfrc_bias.copy()
            if standing:  # the floor carries the weight through the feet
                gravity[float(s)] -= B.ground_share(ch, model, scratch)

    nact = model.nu  # control inputs (4 per orientation servo)
    nactuators = sum(len(jt.actuators) for jt in plan.jointed)
    kp = np.zeros((nticks, nactuators))
    kv = np.zeros((nticks, nactuators))
    ctrl = np.zeros((nticks, nact))
    for k, (jt, name) in enumerate(zip(plan.jointed, names)):
        ks, kt = key_seconds[name]
        ten, prog, start = C.bone_schedule(ticks, q_ref[:, k], ks, kt, settings)
        ndof = 3 if jt.kind == "ball" else len(jt.axes)
        dofs = slice(jt.dof, jt.dof + ndof)
        inertia = diag[dofs].mean() if jt.kind == "ball" else diag[dofs]
        if jt.kind == "ball":
            p, v = C.gains(ten, inertia)
            p, v = p[:, None], v[:, None]
        else:
            p, v = C.gains(ten[:, None], inertia[None, :])
        tau = np.zeros((nticks, ndof))
        if settings.gravity_compensation and len(ks):
            g_keys = np.array([gravity[float(s)][dofs] for s in ks])
            j0 = np.clip(start, 0, len(ks) - 1)
            j1 = np.clip(start + 1, 0, len(ks) - 1)
            s = np.where(start < 0, 0.0, prog)[:, None]
            tau = g_keys[j0] + (g_keys[j1] - g_keys[j0]) * s
        elif settings.gravity_compensation:
            tau = np.broadcast_to(gravity[0.0][dofs], (nticks, ndof))
        delta = tau / p
        adr = [int(plan.ctrladr[a]) if plan.ctrladr is not None else a for a in jt.actuators]
        if jt.kind == "ball":
            a = jt.actuators[0]
            kp[:, a], kv[:, a] = p[:, 0], v[:, 0]
            ctrl[:, adr[0]:adr[0] + 4] = Q.continuous(Q.multiply(q_ref[:, k], Q.exp(delta)))
        else:
            e = Q.euler_xyz(q_ref[:, k])
            for n, (a, ax) in enumerate(zip(jt.actuators, jt.axes)):
                kp[:, a], kv[:, a] = p[:, n], v[:, n]
                ctrl[:, adr[n]] = np.unwrap(e[:, ax]) + delta[:, n]

    # settle into the first pose, then run
    mujoco.mj_resetData(model, data)
    pose_at(0, data)
    mujoco.mj_forward(model, data)
    # the loop's Python work per control step is a few array copies into MuJoCo's own arrays (views kept)
    gain, bias = model.actuator_gainprm[:, 0], model.actuator_biasprm[:, 1:3]
    bias_k = np.stack([-kp, -kv], axis=-1)
    d_ctrl, d_qpos, m_pos, m_quat = data.ctrl, data.qpos, data.mocap_pos, data.mocap_quat
    mids = np.array([mid for _, mid in roots], dtype=np.int64)

    def apply(k):
        gain[:] = kp[k]
        bias[:] = bias_k[k]
        d_ctrl[:] = ctrl[k]
        if len(mids):
            m_pos[mids] = root_pos[k]
            m_quat[mids] = root_quat[k]

    controller = balance(ch, data, plan, ref, settings) if (balance is not None and standing) else None

    def check_at(t):
        check(model, data, t, ref.fps, frame0)

    pre = int(round(settings.preroll / dt))
    apply(0)
    for _ in range(pre):
        if controller is not None:
            apply(0)
            controller.update(0, data)
        mujoco.mj_step(model, data, settings.substeps)
    if controller is not None:
        controller.reset()
    check_at(0.0)
    data.time = 0.0
    states = np.empty((nticks, model.nq))
    help_force = np.zeros(nticks)
    states[0] = data.qpos
    every = max(1, nticks // 50)
    for k in range(1, nticks):
        apply(k)
        if controller is not None:
            help_force[k] = controller.update(k, data)
        mujoco.mj_step(model, data, settings.substeps)
        states[k] = d_qpos
        if k % every == 0:
            check_at(ticks[k])
            yield k / nticks
    check_at(ticks[-1])

    # back onto the frames
    idx = np.clip(np.searchsorted(ticks, times, side="right") - 1, 0, nticks - 1)
    nxt = np.minimum(idx + 1, nticks - 1)
    u = np.clip((times - ticks[idx]) / dt, 0.0, 1.0)
    q0, q1 = plan.read_qpos(states[idx]), plan.read_qpos(states[nxt])
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    local = Q.continuous(Q.normalised(q0 + (q1 - q0) * u[:, None, None]))
    reference = ref.local[:, jrig]
    err = np.degrees(Q.angle_between(local, reference))
    res = Result(ch, np.asarray(ref.frames), local, names, reference, np.sqrt((err ** 2).mean(axis=0)),
                 err.max(axis=0), settings.preroll + ticks[-1], notes=list(ch.notes))
    for n, jt in free:  # a standing root moves on its own: its world pose is baked too
        p = states[idx, jt.qpos:jt.qpos + 3] * (1 - u[:, None]) + states[nxt, jt.qpos:jt.qpos + 3] * u[:, None]
        a, b = states[idx, jt.qpos + 3:jt.qpos + 7], states[nxt, jt.qpos + 3:jt.qpos + 7]
        b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0, -b, b)
        world = np.tile(np.eye(4), (len(times), 1, 1))
        world[:, :3, :3] = Q.to_matrix(Q.normalised(a + (b - a) * u[:, None]))
        world[:, :3, 3] = p + np.array([0.0, 0.0, shift])
        res.root_world[ch.names[jt.bone]] = world
    if controller is not None:
        res.help_force = np.interp(times, ticks, help_force)
        res.extra.update(controller.report(times))
    return res
