# SPDX-License-Identifier: GPL-3.0-or-later
"""Tension (paper, section 1 and 4.4): how stiff or relaxed each transition is performed.

Tension lives on the transition elements; the kinematic pass ignores it and the simulate pass turns it into actuator
gains (0 relaxed, 1 stiff). Setting it is an edit like the others, with the same targeting.
"""

from __future__ import annotations

import numpy as np

from ..hierarchy import Target
from ..properties import EditReport, MovementProperty, Parameter, per_pose
from ..representation import Script
from ._common import targeted


class Tension(MovementProperty):
    name = "tension"
    copy_on_write = True  # its in-place writes go through Track.writable
    stage = 0
    description = "Set the tension of transition elements (used by the simulate pass)"
    parameters = (
        Parameter("value", 0.5, minimum=0.0, maximum=1.0,
                  description="0 relaxed, 1 stiff; a number, {pose number: value} or a Ramp"),
    )

    def apply(self, script: Script, target: Target) -> EditReport:
        report = EditReport(self.name)
        for action in script.actions:
            pose_on = target.pose_mask(action)
            value = per_pose(self["value"], action, pose_on)
            for i, mask in targeted(action, target):
                track = action.tracks[i]
                ends = track.pose_keys[1:][mask]
                new = value[track.segment_pose[mask]]
                keep = np.isnan(new)
                new = np.where(keep, track.tension[ends], new)
                if not np.array_equal(track.tension[ends], new, equal_nan=True):
                    track.tension[ends] = new
                    report.tracks_changed += 1
        return report
