# SPDX-License-Identifier: GPL-3.0-or-later
"""Extent on arms posed by IK: the IK target (and pole) move so the pose the rig evaluates gets the new extent.

An IK arm's bones carry no keys of their own: the animator keys a target (Rigify's `hand_ik`) and maybe a pole.
So the edit is measured on the evaluated arm and realised on those controls:

- REACH moves the target along the shoulder-to-wrist line, to the distance reach wants (the same averaging as on
  FK arms). The swivel plane (shoulder, target, pole) and the hand's orientation stay.
- SHOULDER swings the whole arm rigidly about the shoulder, by the rotation the upper arm gets from the blend with
  arms-down (bounded past a factor of 1, as on FK arms): the target's location and rotation, the pole's location,
  and the IK chain's own upper bone rotation where it is keyed (it sets the swivel when there is no pole).

The engine never sees Blender: `IKArm.evaluate(bones, frames)` returns armature-space pose matrices as the rig
evaluates them (constraints included), at the frames asked for.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import rotations as rot
from ..limbs import ArmChain
from ..properties import EditReport
from ._common import rotations_into, runs
from ._scale import region_of, run_endpoints


@dataclass(frozen=True)
class IKArm:
    """An arm posed by an IK constraint, as the Blender layer finds it."""

    side: str
    upper: str  # the IK chain's upper bone (evaluated, never keyed by the animator)
    fore: str  # the bone that carries the IK constraint: the wrist is its tail
    target: str  # the keyed control the IK target follows
    pole: str | None  # the keyed control the pole follows, when the constraint uses a pole
    collar: str | None
    evaluate: Callable[[list[str], np.ndarray], dict[str, np.ndarray]]
    uses_pole: bool = False  # the constraint has an active pole (keyed or not)
    parent_space: frozenset = frozenset()  # controls whose location is in the parent's axes (no Local Location)

    @property
    def chain(self) -> ArmChain:
        return ArmChain(self.side, self.upper, self.fore, None, self.collar)

    @property
    def bones(self) -> tuple[str, ...]:
        return tuple(b for b in (self.collar, self.upper, self.fore, self.target, self.pole) if b)


def _spans(track, mask, factor):
    """Targeted pose times, and the spans (start, end, factor) whose keys move, of one track (as reach on FK)."""
    f_seg = np.nan_to_num(factor[np.clip(track.segment_pose, 0, None)], nan=1.0)
    run, _ = runs(track)
    _, run_factor = run_endpoints(track, mask, np.where(mask, f_seg, 1.0))
    region = region_of(track, mask)
    seg_factor = np.where(mask, f_seg, run_factor[run[:-1]])
    p = track.pose_keys
    pose_times = np.unique(np.concatenate([track.times[p[:-1][mask]], track.times[p[1:][mask]]]))
    return pose_times, track.times[p[:-1][region]], track.times[p[1:][region]], seg_factor[region]


def _inside(times, spans):
    """Which times fall in any of the spans (start, end, factor), and the factor of the last span each falls in
    (1 outside them all); all spans at once, a block of times at a time."""
    start, end, fac = (np.asarray(x) for x in spans)
    times = np.asarray(times)
    inside = np.zeros(len(times), dtype=bool)
    k = np.ones(len(times))
    if len(start) == 0:
        return inside, k
    block = max(1, 2 ** 22 // len(start))
    for i in range(0, len(times), block):
        t = times[i:i + block]
        sel = (t[None, :] >= (start - 1e-6)[:, None]) & (t[None, :] <= (end + 1e-6)[:, None])
        found = sel.any(axis=0)
        last = len(start) - 1 - np.argmax(sel[::-1], axis=0)
        inside[i:i + block] = found
        k[i:i + block] = np.where(found, fac[last], 1.0)
    return inside, k


def _unit_rotation(m: np.ndarray) -> np.ndarray:
    """(n, 4) the rotation of (n, 3, 3) matrices that may carry scale (IK stretch, a scaled parent)."""
    return rot.matrix_to_quat(m / np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-12))


def _base(rep, arm: IKArm, bone: str, times: np.ndarray) -> np.ndarray:
    """(n, 4, 4) the frame a bone's own transform applies in: its evaluated parent @ its rest offset from it."""
    sk = rep.skeleton
    parent = sk.parent(bone)
    if parent is None:
        return np.broadcast_to(sk.rest[sk.index(bone)], (len(times), 4, 4))
    return arm.evaluate([parent], times)[parent] @ sk.rest_relative(bone)


def _move_location(rep, arm, track, rows, moved_to: np.ndarray, now: np.ndarray) -> bool:
    """Shift a control's location keys so its head goes from `now` to `moved_to` (armature space). A location is
    in the bone's own rest axes (Blender's Local Location), or in its parent's axes where that option is off."""
    bone = track.dof.bone
    times = track.times[rows]
    if bone in arm.parent_space:
        parent = rep.skeleton.parent(bone)
        axes = arm.evaluate([parent], times)[parent][:, :3, :3] if parent else np.tile(np.eye(3), (len(rows), 1, 1))
    else:
        axes = _base(rep, arm, bone, times)[:, :3, :3]
    delta = np.einsum("nij,nj->ni", np.linalg.inv(axes), moved_to - now)
    if not np.any(delta != 0):
        return False
    track.writable("values", "handle_left", "handle_right")
    track.values[rows] += delta
    track.handle_left[rows, :, 1] += delta
    track.handle_right[rows, :, 1] += delta
    return True


def _location_track(rep, bone, why, what):
    track = rep.track_for(bone, "location") if bone else None
    if track is None or track.dof.components != (0, 1, 2):
        why.append(f"{what} '{bone}' has no location keys (X, Y and Z)")
        return None
    return track


def _reached_target(action, rep, arm: IKArm, reached: dict, why: list):
    """The IK target's location track and the transitions the target reaches on it, or (None, None)."""
    loc = _location_track(rep, arm.target, why, f"{arm.side} arm: the IK target")
    if loc is None:
        return None, None
    i = next(k for k, t in enumerate(action.tracks) if t is loc)
    return (loc, reached[i]) if i in reached else (None, None)


def ik_reach(action, rep, arm: IKArm, reached: dict, factor: np.ndarray, report: EditReport, why: list) -> int:
    loc, mask = _reached_target(action, rep, arm, reached, why)
    if loc is None:
        return 0
    pose_times, *spans = _spans(loc, mask, factor)
    rows = np.flatnonzero(_inside(loc.times, spans)[0])
    k = _inside(loc.times, spans)[1][rows]
    sk = rep.skeleton
    length = sk.lengths[sk.index(arm.fore)]

    def arm_at(times):
        m = arm.evaluate([arm.upper, arm.fore], times)
        wrist = (m[arm.fore] @ np.array([0.0, length, 0.0, 1.0]))[:, :3]
        return m[arm.upper][:, :3, 3], wrist

    s_pose, w_pose = arm_at(pose_times)
    mean = float(np.linalg.norm(w_pose - s_pose, axis=1).mean())
    shoulder, wrist = arm_at(loc.times[rows])
    dist = np.linalg.norm(wrist - shoulder, axis=1)
    a, b = sk.lengths[sk.index(arm.upper)], length
    goal = dist + (k - 1.0) * mean
    lo, hi = abs(a - b) + 1e-4 * (a + b), (a + b) * (1 - 1e-4)
    clipped = int(np.sum((goal < lo) | (goal > hi)))
    goal = np.clip(goal, lo, hi)
    new_wrist = shoulder + (wrist - shoulder) * (goal / np.maximum(dist, 1e-12))[:, None]
    if clipped:
        report.notes.append(f"{arm.side} arm: {clipped} key(s) held at full stretch or full bend")
    head = arm.evaluate([arm.target], loc.times[rows])[arm.target][:, :3, 3]
    return int(_move_location(rep, arm, loc, rows, head + new_wrist - wrist, head))


def ik_shoulder(action, rep, arm: IKArm, reached: dict, factor: np.ndarray, report: EditReport, why: list,
                swing_of: Callable) -> int:
    """`swing_of(q, reference, up, lateral, factor)` gives the upper arm's new rotations (the FK rule, in any
    frame) and how many keys were capped."""
    from .extent import ARMS_DOWN_SPLAY, torso_frames  # noqa: PLC0415  (extent imports this module)

    loc, mask = _reached_target(action, rep, arm, reached, why)
    if loc is None:
        return 0
    _, *spans = _spans(loc, mask, factor)

    def delta(times, k):
        """(S, Δ): the shoulder and the rotation about it that the arm gets at the frames."""
        up, lateral, upper_rot = torso_frames(rep, arm.chain, times, arm.evaluate)
        down = -up * np.cos(ARMS_DOWN_SPLAY) + lateral * np.sin(ARMS_DOWN_SPLAY)
        frame = _unit_rotation(upper_rot)
        local = rot.quat_rotate(rot.quat_inverse(frame), down)
        reference = rot.quat_mul(frame, rot.quat_between(np.broadcast_to([0.0, 1.0, 0.0], local.shape), local))
        m = arm.evaluate([arm.upper], times)[arm.upper]
        q = rot.quat_match_sign(_unit_rotation(m[:, :3, :3]), reference)
        new, capped = swing_of(q, reference, up, lateral, k)
        return m[:, :3, 3], rot.quat_normalize(rot.quat_mul(new, rot.quat_inverse(q))), capped

    changed = capped_keys = 0
    edits = [(loc, "location")]
    rot_track = rep.rotation_track(arm.target)
    if rot_track is not None:
        edits.append((rot_track, "rotation"))
    else:
        report.notes.append(f"{arm.side} arm: the IK target '{arm.target}' has no rotation keys, so the hand does "
                            "not turn with the arm")
    if arm.uses_pole:
        pole = rep.track_for(arm.pole, "location") if arm.pole else None
        if pole is not None and pole.dof.components == (0, 1, 2):
            edits.append((pole, "location"))
        else:
            report.notes.append(f"{arm.side} arm: the IK pole is not keyed, so the elbow may swivel")
    else:
        upper_rot_track = rep.rotation_track(arm.upper)
        if upper_rot_track is not None:  # without a pole, the chain's own rotation sets the swivel
            edits.append((upper_rot_track, "rotation"))
    planned = []
    for track, kind in edits:  # measure everything on the unedited pose first, then write
        inside, k = _inside(track.times, spans)
        rows = np.flatnonzero(inside)
        if not len(rows):
            continue
        times = track.times[rows]
        shoulder, d, capped = delta(times, k[rows])
        if track is loc:
            capped_keys = int(np.sum(capped))
        if kind == "location":
            head = arm.evaluate([track.dof.bone], times)[track.dof.bone][:, :3, 3]
            planned.append((track, kind, rows, shoulder + rot.quat_rotate(d, head - shoulder), head))
        else:
            frame = _unit_rotation(_base(rep, arm, track.dof.bone, times)[:, :3, :3])
            local = rot.quat_normalize(rot.quat_from_rotation_mode(track.values[rows], track.dof.rotation_mode))
            turned = rot.quat_mul(rot.quat_mul(rot.quat_mul(rot.quat_inverse(frame), d), frame), local)
            planned.append((track, kind, rows, turned, None))
    for track, kind, rows, new, head in planned:
        if kind == "location":
            changed += _move_location(rep, arm, track, rows, new, head)
        else:
            before = track.values[rows]
            values = rotations_into(track, rows, new)
            if not np.array_equal(values, before):
                track.writable("values", "handle_left", "handle_right")
                track.values[rows] = values
                track.handle_left[rows, :, 1] += values - before
                track.handle_right[rows, :, 1] += values - before
                changed += 1
    if capped_keys:
        report.notes.append(f"{arm.side} arm: {capped_keys} key(s) raised only to far extent's bound")
    return changed
