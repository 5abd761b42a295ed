# SPDX-License-Identifier: GPL-3.0-or-later
"""Standing mode: the reactive balance controller (paper, section 4.2: a reactive movement property that reads the
character's state every control step and updates the underlying representation), the support polygon, and the
ground's share of gravity compensation for the legs (numpy and mujoco).

The controller is an ankle strategy: every control step it measures the centre of mass (COM) against the centre
of the support polygon (the convex hull of the feet's floor contacts), and tilts the legs over the feet to bring it
back: the feet's targets turn by `-(KP e + KD de/dt)` about the horizontal axis across the error (in the foot's
own frame), capped at `MAX_TILT`. What it cannot hold, the soft weld pin on the root does (`model.HELP_TIMECONST`);
its force is the non-physical help, reported per frame.
"""

from __future__ import annotations

import numpy as np

from . import masses as _masses
from . import quat as Q

KP = 1.0  # rad of lean per metre of COM error
KD_RATIO = 0.3  # s: the COM's outward speed counts as this much more error
MARGIN = 0.03  # m: the COM is kept this far inside the support polygon
MAX_TILT = 0.35  # rad
PRELOAD = 0.0005  # m: the floor this far above the soles of the first pose, so the feet carry the weight


def hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise) of 2D points (monotone chain)."""
    pts = np.unique(np.round(points, 9), axis=0)
    if len(pts) < 3:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def outside(point: np.ndarray, polygon: np.ndarray) -> float:
    """Distance (m) from a 2D point to a convex polygon; 0 inside. An empty polygon: infinity."""
    if len(polygon) == 0:
        return float("inf")
    if len(polygon) == 1:
        return float(np.linalg.norm(point - polygon[0]))
    edges = np.roll(polygon, -1, axis=0) - polygon
    if len(polygon) >= 3:
        rel = point - polygon
        if np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0):
            return 0.0
    t = np.clip(np.sum((point - polygon) * edges, axis=1) / np.maximum(np.sum(edges * edges, axis=1), 1e-12), 0, 1)
    nearest = polygon + t[:, None] * edges
    return float(np.min(np.linalg.norm(point - nearest, axis=1)))


def inside_depth(point: np.ndarray, polygon: np.ndarray) -> tuple[float, np.ndarray | None]:
    """(signed distance of a 2D point inside a convex polygon, positive inside; the nearest boundary point)."""
    if len(polygon) < 3:
        return -float("inf"), None
    edges = np.roll(polygon, -1, axis=0) - polygon
    t = np.clip(np.sum((point - polygon) * edges, axis=1) / np.maximum(np.sum(edges * edges, axis=1), 1e-12), 0, 1)
    nearest = polygon + t[:, None] * edges
    dist = np.linalg.norm(point - nearest, axis=1)
    k = int(np.argmin(dist))
    rel = point - polygon
    inside = np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= 0)
    return (float(dist[k]) if inside else -float(dist[k])), nearest[k]


def feet(ch) -> list[int]:
    """The simulated bones that are feet (a foot segment whose parent is not one): the ankles."""
    seg = [_masses.segment_of(n) for n in ch.names]
    return [i for i, s in enumerate(seg) if s == "foot" and (ch.parents[i] < 0 or seg[ch.parents[i]] != "foot")]


def ground_share(ch, model, data) -> np.ndarray:
    """Generalised forces (nv,) of the floor carrying the body's weight on the feet, statically: the centre of
    pressure under the COM, split between two feet by the lever rule along the line between the ankles (each
    foot's share acts at its ankle shifted by the COM's offset from that line): `sum J_foot^T F_foot`."""
    import mujoco

    out = np.zeros(model.nv)
    ankles = feet(ch)
    if not ankles:
        return out
    root = int(ch.body_ids[0])
    com = data.subtree_com[root][:2]
    weight = float(np.sum(model.body_mass)) * -model.opt.gravity[2]
    pos = np.array([data.xpos[ch.body_ids[i]][:2] for i in ankles])
    if len(ankles) >= 2:
        p1, p2 = pos[0], pos[1]
        d = p2 - p1
        t = float(np.clip(np.dot(com - p1, d) / max(np.dot(d, d), 1e-12), 0.0, 1.0))
        offset = com - (p1 + t * d)
        shares = [(ankles[0], 1.0 - t, p1 + offset), (ankles[1], t, p2 + offset)]
    else:
        shares = [(ankles[0], 1.0, com)]
    floor = 0.0
    jacp = np.zeros((3, model.nv))
    for i, share, xy in shares:
        body = int(ch.body_ids[i])
        mujoco.mj_jac(model, data, jacp, None, np.array([xy[0], xy[1], floor]), body)
        out += jacp.T @ np.array([0.0, 0.0, weight * share])
    return out


class Controller:
    """Reads the simulated state every control step and turns the feet's targets to keep the COM over the support
    polygon; measures the COM's excursion and the pin's help."""

    def __init__(self, ch, data, plan, ref, settings):
        import mujoco

        self.ch, self.model, self.dt = ch, ch.model, settings.control_dt
        self.gain = float(settings.balance_gain)
        self.ankles = [i for i in feet(ch) if any(jt.bone == i and jt.kind == "ball" for jt in plan.jointed)]
        if not feet(ch):
            from .simulate import SimulationError

            raise SimulationError("Standing needs feet to stand on, and no simulated bone is a foot (by name: foot, "
                                  "ankle, Foot...): simulate with the Pinned root, or include the feet in Bones")
        self.joints = {jt.bone: jt for jt in plan.jointed}
        self.floor = int(self.model.geom("floor").id)
        self.root = int(ch.body_ids[0])
        self.previous = None
        self.excursion, self.margin, self.help = [], [], []
        self.fell = False
        self.touched = set()
        self.start_height = None
        self.eq_type = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        self.soles = [g for g in range(self.model.ngeom) if (self.model.geom(g).name or "").startswith("sole:")]
        self.foot_bodies = {int(ch.body_ids[i]) for i in range(len(ch.names))
                            if _masses.segment_of(ch.names[i]) == "foot"}

    def reset(self) -> None:
        """Forget the measures (after the preroll): the report covers the frames only."""
        self.excursion, self.help, self.fell = [], [], False
        self.touched = set()

    def support(self, data) -> np.ndarray:
        """The support polygon: the convex hull of the feet's floor contacts (xy). Any other body on the floor
        counts as a fall."""
        m = self.model
        if data.ncon == 0:
            return np.empty((0, 2))
        contact = data.contact
        g1, g2 = np.asarray(contact.geom1), np.asarray(contact.geom2)
        other = np.where(g1 == self.floor, g2, np.where(g2 == self.floor, g1, -1))
        touching = other >= 0
        bodies = np.asarray(m.geom_bodyid)[other[touching]]
        pos = np.asarray(contact.pos)[touching][:, :2]
        on_feet = np.array([int(b) in self.foot_bodies for b in bodies], dtype=bool)
        for b in bodies[~on_feet]:
            self.fell = True
            self.touched.add(m.body(int(b)).name)
        return hull(pos[on_feet]) if on_feet.any() else np.empty((0, 2))

    def soles_polygon(self, data) -> np.ndarray:
        """The support polygon from the soles' geometry (xy hull of each sole capsule's outline), steady where the
        contacts flicker."""
        pts = []
        for g in self.soles:
            c = data.geom_xpos[g][:2]
            axis = data.geom_xmat[g].reshape(3, 3)[:2, 2]
            r, half = self.model.geom_size[g, 0], self.model.geom_size[g, 1]
            side = np.array([-axis[1], axis[0]])
            side /= max(np.linalg.norm(side), 1e-9)
            for end in (-half, half):
                for lat in (-r, r):
                    pts.append(c + end * axis + lat * side)
        return hull(np.array(pts)) if pts else np.empty((0, 2))

    def update(self, k: int, data) -> float:
        """Adjust this control step's targets (already in `data.ctrl` and the pin's pose): the feet turn the body
        about the ankles to bring the COM back inside the support polygon (less a margin); the pin's target turns
        with it, so it does not fight the controller. Returns the help force (N) of the pin."""
        com = data.subtree_com[self.root][:2].copy()
        self.support(data)  # contacts: a fall is any other body on the floor
        feet_down = data.ncon > 0
        poly = self.soles_polygon(data)
        if self.start_height is None:
            self.start_height = float(data.xpos[self.root][2])
        if float(data.xpos[self.root][2]) < 0.6 * self.start_height or not feet_down:
            self.fell = True
        depth, nearest = inside_depth(com, poly)
        self.excursion.append(max(-depth, 0.0))
        error = np.zeros(2)
        if depth < MARGIN and nearest is not None:
            outward = (nearest - com) if depth > 0 else (com - nearest)
            n = outward / max(np.linalg.norm(outward), 1e-9)
            error = n * (MARGIN - depth)
            error += n * KD_RATIO * max(float(np.dot(data.subtree_linvel[self.root][:2], n)), 0.0)
        tilt = KP * self.gain * error
        size = np.linalg.norm(tilt)
        if size > MAX_TILT:
            tilt *= MAX_TILT / size
        omega = -np.array([-tilt[1], tilt[0], 0.0])  # -(z x e): lean the body back over the feet
        if np.any(omega):
            for i in self.ankles:
                jt = self.joints[i]
                adr = int(self.model.actuator_ctrladr[jt.actuators[0]])
                r = data.xmat[self.ch.body_ids[i]].reshape(3, 3)
                data.ctrl[adr:adr + 4] = Q.multiply(data.ctrl[adr:adr + 4], Q.exp(-(r.T @ omega)))
            pivot = np.mean([data.xpos[self.ch.body_ids[i]] for i in self.ankles], axis=0) if self.ankles else \
                np.array([*com, 0.0])
            turn = Q.exp(omega)
            rot = Q.to_matrix(turn)
            for mid in self.ch.mocap.values():
                data.mocap_pos[mid] = pivot + rot @ (data.mocap_pos[mid] - pivot)
                data.mocap_quat[mid] = Q.multiply(turn, data.mocap_quat[mid])
        rows = np.flatnonzero(np.asarray(data.efc_type[:data.nefc]) == self.eq_type)
        force = float(np.linalg.norm(data.efc_force[rows[:3]])) if len(rows) else 0.0
        self.help.append(force)
        return force

    def report(self, times) -> dict:
        exc = np.array(self.excursion) if self.excursion else np.zeros(1)
        finite = exc[np.isfinite(exc)]
        weight = float(np.sum(self.model.body_mass)) * -self.model.opt.gravity[2]
        help_ = np.array(self.help) if self.help else np.zeros(1)
        return {"touched": sorted(self.touched), "com_excursion": float(finite.max()) if len(finite) else float("inf"),
                "stayed_standing": not self.fell and bool(np.all(np.isfinite(exc))),
                "help_peak": float(help_.max()), "help_mean": float(help_.mean()), "weight": weight,
                "standing": (f"largest COM excursion from the support polygon {finite.max() * 100:.1f} cm, "
                             + ("stayed standing" if not self.fell else "fell")
                             + f", pin help peak {help_.max():.0f} N / mean {help_.mean():.0f} N "
                             f"({100 * help_.mean() / weight:.0f}% of body weight)")}
