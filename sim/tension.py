# SPDX-License-Identifier: GPL-3.0-or-later
"""From a transition element's tension to the gains of the joint's servo.

Tension is expressed as the natural frequency of the joint's tracking (with a damping ratio), scaled by the joint's
inertia, so one tension value means the same on a finger and a thigh: `kp = I (2 pi f)^2`, `kv = 2 zeta I 2 pi f`.
The range follows tracking measured on a 20-bone humanoid in MuJoCo: about 2 Hz is relaxed (visible lag, overshoot
and swing), about 8 Hz is stiff (within a degree or two of the target). Tension 0.5, the default of an element that
has none, is 4 Hz.
"""

from __future__ import annotations

import numpy as np

RELAXED_HZ = 2.0
STIFF_HZ = 8.0
DEFAULT_TENSION = 0.5


def natural_frequency(tension: np.ndarray | float) -> np.ndarray:
    """Hz for tension in [0, 1], geometric between relaxed and stiff (each step of tension a like ratio)."""
    t = np.clip(np.asarray(tension, dtype=np.float64), 0.0, 1.0)
    return RELAXED_HZ * (STIFF_HZ / RELAXED_HZ) ** t


def servo_gains(tension: np.ndarray | float, inertia: np.ndarray | float, damping_ratio: float = 1.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """(kp, kv) of an orientation servo for the tension, given the joint's effective inertia (kg m^2)."""
    omega = 2.0 * np.pi * natural_frequency(tension)
    inertia = np.asarray(inertia, dtype=np.float64)
    return inertia * omega ** 2, 2.0 * damping_ratio * inertia * omega


def resolved(tension: np.ndarray, default: float = DEFAULT_TENSION) -> np.ndarray:
    """Per-key tensions of a track with unset elements (NaN) given the default that flows down to them."""
    return np.where(np.isnan(tension), default, tension)
