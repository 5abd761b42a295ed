# SPDX-License-Identifier: GPL-3.0-or-later
"""The contacts' joint rate: the solve never turns a joint from one key to the next more than the original or the
edit itself turns it there, plus JOINT_RATE per frame, so holding a foot never makes a joint pop.

Two places need it. Two-bone IK is most sensitive to reach where a leg is nearly straight: in the ease before a
landing, or while the hips catch up after a succession's delayed start, a small change of reach straightened the
knee 8 degrees in one frame. So the solved knee bend is rate limited (`limit_bend`, soft IK's trade: the thigh
still aims the ankle at its goal, and where the limit bites the ankle stops a hair short on that line: at most
0.4% of the leg's length on the shared walks). And a held foot keeps its world orientation by counter-turning
against whatever the hips do, even a one-frame capture glitch a succession delays into the hips' first frames; so
every solved local rotation is rate limited too (`limit_track`), with the thigh's and shin's contact keys fixed
(the foot stands exactly where it stood) and the foot's orientation free, which gives way for the few frames of a
jolt and turns back at the joint rate.

The limit runs over the keys in order, forward then backward: a key past its budget turns only as far as the budget
lets it from its neighbour (along the shortest arc); fixed keys never change. Forward keeps a joint from leaving a
fixed key too fast, backward from arriving at one too fast. Where nothing is past its budget the input comes back
bit for bit. The Python loop runs only over the keys it limits, never over a whole track, and the original's
turns are read only where the solve is past the edit's own budget (they can only raise it).
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import rotation
from ..tracks import Track

JOINT_RATE = np.radians(3.0)  # per frame: the most the solve adds to a joint's turn beyond the edit's or original's
_SLACK = 1e-9  # radians: turns within the budget by this little are not limited


def limit_track(track: Track, was: Track | None, now: np.ndarray, rows: np.ndarray, q: np.ndarray,
                held: np.ndarray) -> np.ndarray:
    """The solved rotations `q` (unit quaternions) for keys `rows` of `track`, whose rotations before the solve
    are `now` (every key); `was` is the original's track. Keys not in `rows`, and rows that are `held`, stay fixed."""
    if len(rows) == 0:
        return q
    target = now.copy()
    target[rows] = q
    fixed = np.ones(len(now), dtype=bool)
    fixed[rows] = held
    budget, rate = turns(now), JOINT_RATE * np.diff(track.times)
    if was is not None:
        if len(target) < 2 or not np.any(turns(target) > budget + rate + _SLACK):
            return target[rows]  # the original's turns only add to a budget nothing is past
        budget = np.maximum(budget, turns(rotation(was, track.times)))
    return rate_limited(target, fixed, budget + rate)[rows]


def limit_bend(bend: np.ndarray, now: np.ndarray, upper: np.ndarray, lower: np.ndarray, times: np.ndarray):
    """The solved bend (radians, 180 degrees straight) at `times`, changing from key to key no more than the edit's
    bend `now` or the original's (between its `upper` and `lower` bone vectors from the joint) plus JOINT_RATE."""
    was = np.arctan2(np.linalg.norm(np.cross(upper, lower), axis=1), np.einsum("ij,ij->i", upper, lower))
    budget = np.maximum(np.abs(np.diff(was)), np.abs(np.diff(now))) + JOINT_RATE * np.diff(times)
    return rate_limited_angles(bend, budget)


def turns(q: np.ndarray) -> np.ndarray:
    """(n-1,) radians each unit quaternion turns from one key to the next."""
    if len(q) < 2:
        return np.zeros(0)
    return 2 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=1)), 0.0, 1.0))


def rate_limited(q: np.ndarray, fixed: np.ndarray, budget: np.ndarray) -> np.ndarray:
    """Unit quaternions (n, 4) with each key-to-key turn at most `budget` ((n-1,) radians), changing no `fixed`
    key. A step between two fixed keys, or too short to reach a fixed key from another, can stay past its budget."""
    q = np.asarray(q, dtype=np.float64)
    if len(q) < 2 or not np.any(turns(q) > budget + _SLACK):
        return q
    fixed = np.asarray(fixed, dtype=bool)
    budget = np.asarray(budget, dtype=np.float64)
    out = _forward(q, fixed, budget)
    return _forward(out[::-1], fixed[::-1], budget[::-1])[::-1].copy()


def _forward(q: np.ndarray, fixed: np.ndarray, budget: np.ndarray) -> np.ndarray:
    q = q.copy()
    n, i = len(q), 0
    while i < n - 1:
        over = np.flatnonzero((turns(q[i:]) > budget[i:] + _SLACK) & ~fixed[i + 1:])
        if len(over) == 0:
            break
        k = i + int(over[0]) + 1  # the first key past its budget, then on while the limit bites
        prev = q[k - 1].tolist()
        while k < n and not fixed[k]:  # plain floats: a key at a time, numpy's per-call cost would dominate
            here = q[k].tolist()
            dot = sum(a * b for a, b in zip(prev, here))
            if dot < 0.0:  # the same hemisphere as its neighbour: the short arc
                here, dot = [-c for c in here], -dot
            angle = 2.0 * math.acos(min(dot, 1.0))
            step = float(budget[k - 1])
            if angle <= step + _SLACK:
                break
            prev = _turned(prev, here, angle, step)
            q[k] = prev
            k += 1
        i = k
    return q


def _turned(prev: list, here: list, angle: float, step: float) -> list:
    """The unit quaternion `step` radians from `prev` towards `here` (`angle` apart, same hemisphere), on the
    great arc between them: the slerp at step / angle."""
    half = 0.5 * angle
    s = math.sin(half)
    t = step / angle
    a, b = math.sin((1.0 - t) * half) / s, math.sin(t * half) / s
    out = [a * p + b * h for p, h in zip(prev, here)]
    norm = math.sqrt(sum(c * c for c in out))
    return [c / norm for c in out]


def rate_limited_angles(x: np.ndarray, budget: np.ndarray) -> np.ndarray:
    """Angles (n,) with each key-to-key change at most `budget` ((n-1,)), forward then backward, no key fixed."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) < 2 or not np.any(np.abs(np.diff(x)) > budget + _SLACK):
        return x
    out = _forward_angles(x, budget)
    return _forward_angles(out[::-1], budget[::-1])[::-1].copy()


def _forward_angles(x: np.ndarray, budget: np.ndarray) -> np.ndarray:
    x = x.copy()
    n, i = len(x), 0
    while i < n - 1:
        over = np.flatnonzero(np.abs(np.diff(x[i:])) > budget[i:] + _SLACK)
        if len(over) == 0:
            break
        k = i + int(over[0]) + 1
        while k < n and abs(x[k] - x[k - 1]) > budget[k - 1] + _SLACK:
            x[k] = x[k - 1] + np.clip(x[k] - x[k - 1], -budget[k - 1], budget[k - 1])
            k += 1
        i = k
    return x
