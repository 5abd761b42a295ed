# SPDX-License-Identifier: GPL-3.0-or-later
"""Succession (paper 3.1, 4.3.1): how movement spreads through the body.

A normal (forward) succession starts at the root of what it is applied to and moves out to the limbs; a reverse one
starts at the extremities and moves in. The edit shifts the start of every targeted transition element by the
joint's depth in the hierarchy times the offset `t`: the first spine joint not at all, the next by t, then 2t,
tracing all branches in parallel (both collars, then both shoulders, then both elbows). Reverse counts steps up from
the extremities instead. Each transition keeps its shape and duration; holds absorb the delay (see `retime`).
"""

from __future__ import annotations

import numpy as np

from ..hierarchy import Target
from ..properties import EditReport, MovementProperty, Parameter, per_pose
from ..representation import Script
from ._common import retime, targeted
from ._loop import retime_loop


class Succession(MovementProperty):
    name = "succession"
    copy_on_write = True  # its in-place writes go through Track.writable
    stage = 30
    description = "Spread each transition's start through the joint hierarchy"
    parameters = (
        Parameter("direction", "FORWARD", choices=("FORWARD", "REVERSE"),
                  description="FORWARD: from the root out to the limbs; REVERSE: from the extremities in"),
        Parameter("offset", 0.1, neutral=0.0, minimum=-2.0, maximum=2.0,
                  description="Seconds between one joint and the next; a number, {pose number: seconds} or a Ramp"),
        Parameter("root", "", description="Joint the succession starts from (empty: the top of the target)"),
    )

    def joint_steps(self, skeleton, bones: list[str]) -> dict[str, int]:
        """Steps from where the succession starts, for each joint it moves."""
        present = [b for b in bones if b in skeleton]
        if self["direction"] == "REVERSE":
            return skeleton.heights(present)
        root = self["root"] or None
        if root is not None and root in skeleton and root not in present:
            present.append(root)  # the succession spreads from the root joint even where it holds
        return skeleton.depths(present, root=root)

    def pose_steps(self, action, reached) -> list[dict[str, int]]:
        """Per pose, the steps of the joints that move in it (have a targeted transition ending at it): a joint's
        depth counts only moving joints, so the first joint that moves in a pose starts on time. On dense motion a
        joint counts as moving in every pose if it moves in any."""
        movers: list[set[str]] = [set() for _ in action.poses]
        always: set[str] = set()
        for i, mask in reached:
            track = action.tracks[i]
            if not track.dof.bone:
                continue
            if track.dense:
                # Dense motion (mocap, bakes) never quite stops: a joint that holds within the tolerance in one key
                # pose still moves around it, and counting it there and not in the next pose would stall its
                # children between the two (a frozen frame in the middle of captured motion).
                always.add(track.dof.bone)
            for pose in np.unique(track.segment_pose[mask]):
                movers[pose].add(track.dof.bone)
        if always:
            movers = [m | always if m else m for m in movers]
        root = self["root"] or None
        if root is not None and self["direction"] == "FORWARD" and root not in action.representation.skeleton:
            raise KeyError(f"the rig has no joint named '{root}' to start the succession from")
        cache: dict[frozenset, dict[str, int]] = {}
        out = []
        for bones in movers:
            key = frozenset(bones)
            if key not in cache:
                cache[key] = self.joint_steps(action.representation.skeleton, sorted(bones)) if bones else {}
            out.append(cache[key])
        return out

    def apply(self, script: Script, target: Target) -> EditReport:
        report = EditReport(self.name)
        if self.is_neutral():
            return report
        for action in script.actions:
            reached = targeted(action, target)
            if not reached:
                continue
            rep = action.representation
            steps = self.pose_steps(action, reached)
            pose_on = target.pose_mask(action)
            offset = np.nan_to_num(per_pose(self["offset"], action, pose_on), nan=0.0)
            # Per pose and joint, the delay in frames. With a negative offset the deepest joints lead: each pose's
            # delays are shifted so the smallest is zero, and no key moves earlier than it was.
            lowest = np.zeros(len(action.poses))
            for pose, joint_steps in enumerate(steps):
                if joint_steps:
                    delays = np.array(list(joint_steps.values()), float) * offset[pose] * rep.fps
                    lowest[pose] = min(0.0, float(delays.min()))
            end_before = max(float(t.times[-1]) for t in action.tracks)
            loop = getattr(action, "loop", None)
            undeclared = loop is not None and not loop.declared
            if undeclared:
                # First and last poses alike are not enough to wrap timing round: a one-off gesture that returns to
                # its rest pose has them too, and wrapping its settle into its first frames would surprise.
                loop = None
            limited: list[float] = []
            wraps = 0
            for i, mask in reached:
                track = action.tracks[i]
                seg = np.clip(track.segment_pose, 0, None)
                depth = np.array([steps[p].get(track.dof.bone, 0) if track.dof.bone else 0 for p in seg], float)
                delay = _whole_frames(np.where(mask, depth * offset[seg] * rep.fps - lowest[seg], 0.0))
                outcome: dict = {}
                wrapped = retime_loop(track, delay, float(track.times[0]), float(track.times[-1])) \
                    if loop is not None and track.seam else None
                if wrapped is not None:
                    report.tracks_changed += int(wrapped)
                    wraps += int(wrapped)
                elif retime(track, delay, end_limit=loop.end if loop is not None else None, outcome=outcome):
                    report.tracks_changed += 1
                if outcome.get("limited", 0.0) > 1e-6:
                    limited.append(outcome["limited"])
            end_after = max(float(t.times[-1]) for t in action.tracks)
            if wraps:
                report.notes.append(f"the action loops (frames {loop.start:g}-{loop.end:g}, {loop.reason}): delays "
                                    "past its end wrap round to its start, so it keeps its length")
            if limited:
                report.notes.append(
                    f"the action loops (frames {loop.start:g}-{loop.end:g}, {loop.reason}): to keep its length, "
                    f"{len(limited)} DOF(s) were delayed less than asked, by up to {max(limited):.1f} frame(s)")
            if end_after > end_before + 1e-6:
                report.notes.append(f"the action's end moved {end_after - end_before:.1f} frame(s) later, to frame "
                                    f"{end_after:.1f}")
                if undeclared:
                    report.notes.append("its first and last poses are equal: if it loops, set Loop to On (or give "
                                        "it a Cycles modifier) and a succession keeps its length")
        return report


def _whole_frames(delay: np.ndarray) -> np.ndarray:
    """Delays a hair from a whole number of frames made whole: an offset given in frames reaches the edit as float32
    seconds (1/30 s is 0.033333335), and `depth x offset x fps` would put keys a float32 step off the frame."""
    whole = np.round(delay)
    return np.where(np.abs(delay - whole) < 1e-5, whole, delay)
