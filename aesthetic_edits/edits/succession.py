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


class Succession(MovementProperty):
    name = "succession"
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
        return skeleton.depths(present, root=self["root"] or None)

    def apply(self, script: Script, target: Target) -> EditReport:
        report = EditReport(self.name)
        if self.is_neutral():
            return report
        for action in script.actions:
            reached = targeted(action, target)
            if not reached:
                continue
            rep = action.representation
            bones = sorted({action.tracks[i].dof.bone for i, _ in reached if action.tracks[i].dof.bone})
            steps = self.joint_steps(rep.skeleton, bones)
            pose_on = target.pose_mask(action)
            offset = per_pose(self["offset"], action, pose_on)
            for i, mask in reached:
                track = action.tracks[i]
                depth = steps.get(track.dof.bone, 0)
                seconds = np.nan_to_num(offset[np.clip(track.segment_pose, 0, None)], nan=0.0)
                delay = np.where(mask, depth * seconds * rep.fps, 0.0)
                if retime(track, delay):
                    report.tracks_changed += 1
        return report
