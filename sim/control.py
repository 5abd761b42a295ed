# SPDX-License-Identifier: GPL-3.0-or-later
"""The control signal generator (paper, section 4.4): the antagonistic actuator's gains and set points per control
step, from the reference motion, the transition elements' tension and gravity compensation (numpy only).

The paper's actuator per DOF, `tau = kL (thL - th) + kH (thH - th) - kd dth`, is algebraically a PD servo with
stiffness `k = kL + kH` (the tension) and set point `(kL thL + kH thH) / k`: changing the ratio of the two springs
moves the equilibrium. So it runs as MuJoCo's own servos (an orientation servo per ball joint, a position servo per
hinge) and only the gains and set points change between control steps. Tension is the stiffness, scaled by the
joint's inertia (`tension.py`). Gravity compensation follows the paper: at the start of each transition the end
state is read from the reference (the whole body's pose at the transition's end key), the gravity torques there
give the end set point (`reference + tau_g / k`: the ratio of the antagonistic pair that holds the end angle against
gravity), and the compensation moves from the start state's to the end state's over the transition, following the
transition's own curve (its progress along the reference). On a ball joint this is done per axis of the rotation
error, in the joint's own (child) frame, which is the frame MuJoCo's ball-joint torques and orientation servo use.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import quat as Q
from . import tension as T


@dataclass
class Reference:
    """The edited motion, sampled on frames. `local` (F, n, 4): each rig bone's rotation relative to its rest
    (what `rotation_quaternion` holds on a plain rig), `world` (F, n, 4, 4): each bone's world pose in metres
    (only the bones the simulation pins are read). `keys`: bone -> (key frames, tension per key; NaN inherits)."""

    fps: float
    frames: np.ndarray
    local: np.ndarray
    world: np.ndarray
    keys: dict = field(default_factory=dict)

    @property
    def seconds(self) -> np.ndarray:
        return (np.asarray(self.frames, float) - float(self.frames[0])) / self.fps


@dataclass
class Settings:
    rate: float = 1000.0  # physics steps per second
    substeps: int = 4  # physics steps per control step (the gains and set points change every control step)
    tension: float | None = None  # one tension for every transition (None: each element's own)
    tension_scale: float = 1.0  # multiplies each element's tension (clipped to 0..1)
    gravity_compensation: bool = True
    preroll: float = 0.5  # seconds of settling into the first pose before the first frame
    root: str = "PINNED"  # or "STANDING"
    total_mass: float = 70.0
    balance_gain: float = 1.0  # standing: scales the balance controller's lean (0: the controller is off)

    @property
    def control_dt(self) -> float:
        return self.substeps / self.rate


def damping_ratio(tension: np.ndarray) -> np.ndarray:
    """A relaxed joint is under-damped (it swings), a stiff one critically damped: 0.5 at tension 0, 1 at 1."""
    return 0.5 + 0.5 * np.clip(tension, 0.0, 1.0)


def progress(q: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """How far (0..1) the rotations `q` (k, 4) are along the transition from `q0` to `q1`: the projection of each
    one's rotation from `q0` onto the whole transition's, so it follows the transition's curve."""
    whole = Q.log(Q.multiply(Q.conjugate(q0), q1))
    size = float(np.dot(whole, whole))
    if size < 1e-10:
        return np.ones(len(q))
    part = Q.log(Q.multiply(Q.conjugate(q0)[None], q))
    return np.clip(part @ whole / size, 0.0, 1.0)


def carried(key_tension: np.ndarray, default: float = T.DEFAULT_TENSION) -> np.ndarray:
    """Each element's tension: its own, else the last one set before it on the track (a hold stays as relaxed as
    the move into it), else the default."""
    t = np.asarray(key_tension, float).copy()
    known = ~np.isnan(t)
    if known.any():
        idx = np.where(known, np.arange(len(t)), -1)
        idx = np.maximum.accumulate(idx)
        t = np.where(idx >= 0, t[np.maximum(idx, 0)], np.nan)
    return T.resolved(t, default)


def element_tensions(key_tension: np.ndarray, settings: Settings) -> np.ndarray:
    if settings.tension is not None:
        return np.full(len(key_tension), float(settings.tension))
    return np.clip(carried(key_tension) * settings.tension_scale, 0.0, 1.0)


def bone_schedule(times: np.ndarray, q: np.ndarray, key_times: np.ndarray, key_tension: np.ndarray,
                  settings: Settings) -> tuple[np.ndarray, np.ndarray, list]:
    """(tension per control step, progress per control step, the transitions as (start, end) key times) of one bone.
    `q` (k, 4) is the reference at `times`; tension changes from the element before's to this element's over the
    transition, following its progress."""
    tension = element_tensions(key_tension, settings)
    key_times = np.asarray(key_times, float)
    if len(key_times) == 0:
        key_times, tension = np.array([times[0], times[-1]]), np.full(2, element_tensions(np.array([np.nan]),
                                                                                          settings)[0])
    ten = np.empty(len(times))
    prog = np.zeros(len(times))
    start = np.full(len(times), -1, dtype=np.int64)
    before = times < key_times[0]
    ten[before] = tension[0]
    start[before] = -1
    after = times >= key_times[-1]
    ten[after] = tension[-1]
    start[after] = len(key_times) - 1
    transitions = []
    for j in range(1, len(key_times)):
        inside = (times >= key_times[j - 1]) & (times < key_times[j])
        transitions.append((key_times[j - 1], key_times[j]))
        if not inside.any():
            continue
        i0 = int(np.searchsorted(times, key_times[j - 1]))
        i1 = min(int(np.searchsorted(times, key_times[j])), len(times) - 1)
        s = progress(q[inside], q[i0], q[i1])
        prog[inside] = s
        ten[inside] = tension[j - 1] + (tension[j] - tension[j - 1]) * s
        start[inside] = j - 1
    return ten, prog, start


def gains(tension: np.ndarray, inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kv) from tension and the joint's effective inertia: `tension.py`'s calibration (2 Hz relaxed to 8 Hz
    stiff) with the tension-dependent damping ratio above."""
    omega = 2.0 * np.pi * T.natural_frequency(tension)
    return inertia * omega ** 2, 2.0 * damping_ratio(tension) * inertia * omega
