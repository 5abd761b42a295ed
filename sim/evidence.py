# SPDX-License-Identifier: GPL-3.0-or-later
"""Figures that show what tension does to a simulated transition (numpy only): overshoot past the end pose, how
often the joint swings back and forth across it while the pose is held, and the lag behind the reference."""

from __future__ import annotations

import numpy as np

from . import quat as Q


def along_transition(q: np.ndarray, q_start: np.ndarray, q_end: np.ndarray) -> np.ndarray:
    """Signed degrees of each rotation `q` (F, 4) past the end pose, measured along the transition's direction
    (negative: short of it, positive: beyond it)."""
    whole = Q.log(Q.multiply(Q.conjugate(q_start), q_end))
    direction = whole / max(np.linalg.norm(whole), 1e-12)
    return np.degrees(Q.log(Q.multiply(Q.conjugate(q_end)[None], q)) @ direction)


def transition_figures(sim: np.ndarray, ref: np.ndarray, start: int, end: int, hold_end: int,
                       hysteresis: float = 0.25) -> dict:
    """For a transition from frame index `start` to `end` held until `hold_end`: overshoot (degrees past the end
    pose, 0 if never past), swings (crossings of the end pose during the hold, counted with a dead band of
    `hysteresis` degrees), lag (frames after the reference by which the simulation first covers 90 % of the way)."""
    e = along_transition(sim, ref[start], ref[end])
    er = along_transition(ref, ref[start], ref[end])
    whole = -er[start]
    hold = e[end:hold_end + 1]
    overshoot = max(float(np.max(e[start:hold_end + 1])), 0.0)
    state, crossings = 0, 0
    for value in hold:
        s = 1 if value > hysteresis else (-1 if value < -hysteresis else 0)
        if s and state and s != state:
            crossings += 1
        state = s or state
    reach = -0.1 * whole

    def first(x):
        hit = np.flatnonzero(x[start:] >= reach)
        return int(hit[0]) if len(hit) else len(x) - start
    return {"overshoot": overshoot, "swings": crossings, "lag": first(e) - first(er)}
