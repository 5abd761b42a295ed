# SPDX-License-Identifier: GPL-3.0-or-later
"""Amplitude (paper 3.2, 4.3.2): the joint ranges a motion covers, scaled like a scale operation in modelling.

By default relative to inter-pose averages: for each targeted transition, the average of its start and end values;
the deltas from that average to the end value and to the start value (the previous pose's end value) are scaled by
`a` and added back. A pose between two transitions gets two suggestions, which are averaged. Optionally relative to
a reference pose instead (the rest pose, or a pose named by a pose marker). Quaternion joints are scaled on the
sphere (slerp about the average rotation), Euler and location channels component by component, like Blender's own
Scale Average; the rig's joint limits are respected. In-between keys (dense motion) keep their detail, scaled by `a`.
"""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ..hierarchy import Target
from ..properties import EditReport, MovementProperty, Parameter, per_pose
from ..representation import Script
from ..tracks import Track
from ._common import as_quaternions, clamp_to_limits, reshape, runs, targeted

REST_VALUES = {"rotation_quaternion": (1.0, 0.0, 0.0, 0.0), "rotation_axis_angle": (0.0, 0.0, 1.0, 0.0),
               "rotation_euler": (0.0, 0.0, 0.0), "location": (0.0, 0.0, 0.0), "scale": (1.0, 1.0, 1.0)}


class Amplitude(MovementProperty):
    name = "amplitude"
    stage = 10
    description = "Scale the joint ranges of the motion"
    parameters = (
        Parameter("factor", 1.0, neutral=1.0, minimum=0.0, maximum=10.0,
                  description="1 no change, < 1 smaller, > 1 larger; a number, {pose number: factor} or a Ramp"),
        Parameter("reference", "AVERAGE", choices=("AVERAGE", "REST"),
                  description="Scale about the inter-pose averages, the rest pose, or a named pose"),
        Parameter("channels", "ROTATION", choices=("ROTATION", "ROTATION_LOCATION", "ALL"),
                  description="Which channels to scale: rotations, rotations and locations, or every channel"),
    )

    def wants(self, track: Track) -> bool:
        channel = track.dof.channel
        if self["channels"] == "ALL":
            return True
        if self["channels"] == "ROTATION_LOCATION" and channel == "location":
            return True
        return track.dof.is_whole_rotation or channel == "rotation_euler"

    def apply(self, script: Script, target: Target) -> EditReport:
        report = EditReport(self.name)
        if self.is_neutral():
            return report
        clamped = 0
        for action in script.actions:
            pose_on = target.pose_mask(action)
            factor = per_pose(self["factor"], action, pose_on)
            reference = self["reference"]
            named = None
            if reference not in ("AVERAGE", "REST"):
                named = [p for p in action.poses if p.name == reference]
                if not named:
                    raise ValueError(f"no pose named '{reference}' in action '{action.name}' (name poses with pose "
                                     "markers)")
            for i, mask in targeted(action, target):
                track = action.tracks[i]
                if not self.wants(track):
                    continue
                a = np.nan_to_num(factor[np.clip(track.segment_pose, 0, None)], nan=1.0)
                seg_factor = np.where(mask, a, 1.0)
                sphere = track.dof.is_whole_rotation and track.dof.channel != "rotation_euler"
                if reference == "AVERAGE":
                    new_pose = _about_averages(track, mask, seg_factor, sphere)
                else:
                    if named is not None:
                        ref = track.value_at(named[0].time)[0]
                    else:
                        ref = np.array(REST_VALUES.get(track.dof.channel, (0.0,) * track.size))[:track.size]
                    new_pose = _about_reference(track, mask, seg_factor, sphere, ref)
                before = track.values.copy()
                if reshape(track, new_pose, seg_factor, sphere):
                    clamped += clamp_to_limits(track, action.representation.limits.get(track.dof.bone), before)
                    report.tracks_changed += 1
        if clamped:
            report.notes.append(f"{clamped} key(s) held at the rig's joint limits")
        return report


def _suggestions(track: Track, mask: np.ndarray, seg_factor: np.ndarray):
    """Per pose key: the transitions on either side that are targeted, with their factors."""
    p = track.pose_keys
    m = len(p)
    run, is_transition = runs(track)
    # Transition segments in order; transition k joins runs k-1 and k.
    seg_ids = np.flatnonzero(is_transition)
    first_key_of_run = np.zeros(run[-1] + 1, dtype=np.int64)
    first_key_of_run[run[::-1]] = np.arange(m)[::-1]
    return run, seg_ids, first_key_of_run


def _about_averages(track: Track, mask: np.ndarray, seg_factor: np.ndarray, sphere: bool) -> np.ndarray:
    p = track.pose_keys
    run, seg_ids, head = _suggestions(track, mask, seg_factor)
    values = as_quaternions(track) if sphere else track.values
    u = values[p][head]  # one value per run
    on = mask[seg_ids]
    a = seg_factor[seg_ids]
    start, end = u[:-1], u[1:]  # transition k (index into seg_ids) goes from run k to run k+1
    if sphere:
        mid = rot.quat_slerp(start, end, 0.5)
        as_end = rot.quat_blend(mid, end, a)
        as_start = rot.quat_blend(mid, start, a)
    else:
        mid = 0.5 * (start + end)
        as_end = mid + a[:, None] * (end - mid)
        as_start = mid + a[:, None] * (start - mid)
    new_u = u.copy()
    from_left = np.concatenate([[False], on])  # run r is the end of transition r-1
    from_right = np.concatenate([on, [False]])  # run r is the start of transition r
    left = np.concatenate([u[:1], as_end])
    right = np.concatenate([as_start, u[-1:]])
    both = from_left & from_right
    if sphere:
        new_u[both] = rot.quat_slerp(left[both], right[both], 0.5)
    else:
        new_u[both] = 0.5 * (left[both] + right[both])
    new_u[from_left & ~both] = left[from_left & ~both]
    new_u[from_right & ~both] = right[from_right & ~both]
    return _spread_runs(track, values, run, head, u, new_u, sphere)


def _about_reference(track: Track, mask: np.ndarray, seg_factor: np.ndarray, sphere: bool,
                     ref: np.ndarray) -> np.ndarray:
    p = track.pose_keys
    run, seg_ids, head = _suggestions(track, mask, seg_factor)
    values = as_quaternions(track) if sphere else track.values
    u = values[p][head]
    on = mask[seg_ids]
    a = seg_factor[seg_ids]
    touched_l = np.concatenate([[False], on])
    touched_r = np.concatenate([on, [False]])
    a_l = np.concatenate([[1.0], a])
    a_r = np.concatenate([a, [1.0]])
    factor = np.where(touched_l & touched_r, 0.5 * (a_l + a_r), np.where(touched_l, a_l, a_r))
    touched = touched_l | touched_r
    new_u = u.copy()
    if sphere:
        ref_q = rot.quat_normalize(rot.quat_from_rotation_mode(ref[None], track.dof.rotation_mode))[0]
        new_u[touched] = rot.quat_blend(np.broadcast_to(ref_q, u[touched].shape), u[touched],
                                        factor[touched])
    else:
        new_u[touched] = ref + factor[touched][:, None] * (u[touched] - ref)
    return _spread_runs(track, values, run, head, u, new_u, sphere)


def _spread_runs(track: Track, values: np.ndarray, run: np.ndarray, head: np.ndarray, u: np.ndarray,
                 new_u: np.ndarray, sphere: bool) -> np.ndarray:
    """Every pose key of a run (a pose and its holds) moves as its first key moved; back in the track's units."""
    p = track.pose_keys
    pose_vals = values[p]
    if sphere:
        change = rot.quat_mul(new_u, rot.quat_inverse(u))[run]
        moved = rot.quat_mul(change, pose_vals)
        out_q = rot.quat_match_sign(rot.quat_normalize(moved), pose_vals)
        unchanged = np.all(new_u == u, axis=1)[run]
        if track.dof.channel == "rotation_quaternion":
            out = np.where(unchanged[:, None], track.values[p], out_q)
        else:
            out = rot.quat_to_rotation_mode(out_q, track.dof.rotation_mode, compat=track.values[p])
            out = np.where(unchanged[:, None], track.values[p], out)
        return out
    return pose_vals + (new_u - u)[run]
