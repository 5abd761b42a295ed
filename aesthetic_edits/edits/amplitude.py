# SPDX-License-Identifier: GPL-3.0-or-later
"""Amplitude (paper 3.2, 4.3.2): the joint ranges a motion covers, scaled like a scale operation in modelling.

By default relative to inter-pose averages: for each targeted transition, the average of its start and end values;
the deltas from that average to the end value and to the start value (the previous pose's end value) are scaled by
`a` and added back. A pose between two transitions gets two suggestions, which are averaged. Optionally relative to
a reference pose instead (the rest pose, or a pose named by a pose marker). Quaternion joints are scaled on the
sphere (slerp about the average rotation), Euler and location channels component by component, like Blender's own
Scale Average; the rig's joint limits are respected. In-between keys (dense motion) keep their detail, scaled by `a`.
On dense motion the averages are taken at each joint's own turning points rather than at the whole body's key poses
(`joint_turn_averages_many`), so what the animator sees, each joint's range, scales by `a`.
"""

from __future__ import annotations

import numpy as np

from types import SimpleNamespace

from .. import keyposes, memo
from .. import rotations as rot
from ..hierarchy import Target
from ..properties import EditReport, MovementProperty, Parameter, per_pose
from ..representation import Script
from ..tracks import Track
from ..turning import turning_points_many
from ._common import as_quaternions, clamp_to_limits, first_key_moves, runs, targeted
from ._scale import ScaleJob, plan_keys, run_endpoints, scale_many

REST_VALUES = {"rotation_quaternion": (1.0, 0.0, 0.0, 0.0), "rotation_axis_angle": (0.0, 0.0, 1.0, 0.0),
               "rotation_euler": (0.0, 0.0, 0.0), "location": (0.0, 0.0, 0.0), "scale": (1.0, 1.0, 1.0)}


class Amplitude(MovementProperty):
    name = "amplitude"
    copy_on_write = True  # its in-place writes go through Track.writable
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
                    at = getattr(action, "marker_frames", {}).get(reference)
                    if at is not None:  # (the first key, say, is the state before the first pose: no pose ends there)
                        ends = ", ".join(f"{p.time:g}" for p in action.poses[:8]) + (
                            " ..." if len(action.poses) > 8 else "")
                        raise ValueError(f"the pose marker '{reference}' is at frame {at:g}, where no pose of "
                                         f"'{action.name}' ends: put it on a pose's frame ({ends})")
                    raise ValueError(f"no pose named '{reference}' in action '{action.name}' (name poses with pose "
                                     "markers)")
            jobs, before = [], []
            initial = first_key_moves(action, target)
            chosen = [(action.tracks[i], mask) for i, mask in targeted(action, target) if self.wants(action.tracks[i])]
            sphere = [t.dof.is_whole_rotation and t.dof.channel != "rotation_euler" for t, _ in chosen]
            with memo.steady():  # nothing changes the tracks until scale_many: each array's digest found once
                refs, turns = [None] * len(chosen), [None] * len(chosen)
                if reference == "AVERAGE":  # the averages of all tracks at once (their slerps together)
                    refs = memo.cached_many("inter-pose averages", [(t, m, s) for (t, m), s in zip(chosen, sphere)],
                                            lambda it: (it[0].as_keyed("values"), it[0].pose_keys,
                                                        it[0].segment_pose, it[1], it[0].seam, it[2],
                                                        it[0].dof.rotation_mode),
                                            inter_pose_averages_many)
                    dense = [k for k, (t, _) in enumerate(chosen) if t.dense]  # each joint's own swing's averages
                    for k, found in zip(dense, memo.cached_many(
                            "turn averages", [(chosen[k][0], sphere[k]) for k in dense],
                            lambda it: (it[0].as_keyed("values"), it[0].as_keyed("times"), it[0].seam, it[1],
                                        it[0].dof.channel, it[0].dof.components, it[0].dof.rotation_mode),
                            joint_turn_averages_many)):
                        turns[k] = found
                for (track, mask), sph, ref, turn in zip(chosen, sphere, refs, turns):
                    a = np.nan_to_num(factor[np.clip(track.segment_pose, 0, None)], nan=1.0)
                    seg_factor = np.where(mask, a, 1.0)
                    if reference != "AVERAGE":
                        value = track.value_at(named[0].time)[0] if named is not None else \
                            np.array(REST_VALUES.get(track.dof.channel, (0.0,) * track.size))[:track.size]
                        if sph:
                            value = rot.quat_from_rotation_mode(value[None], track.dof.rotation_mode)[0]
                        ref = np.broadcast_to(value, (len(track.pose_keys), len(value))).copy()
                    run, _ = runs(track)
                    _, run_factor = run_endpoints(track, mask, seg_factor)
                    jobs.append(ScaleJob(track, ref, run_factor[run], mask, sph, initial=initial, turns=turn))
                    before.append(track.values.copy())
                keys = plan_keys(jobs)
            # All the action's tracks at once: their reference curves are drawn together (see `scale_many`).
            for job, was, changed in zip(jobs, before, scale_many(jobs, keys)):
                if changed:
                    clamped += clamp_to_limits(job.track, action.representation.limits.get(job.track.dof.bone), was)
                    report.tracks_changed += 1
        if clamped:
            report.notes.append(f"{clamped} key(s) held at the rig's joint limits")
        return report


def _halfway(pairs: list[tuple[np.ndarray, np.ndarray, bool]]) -> list[np.ndarray]:
    """The midpoints of many (a, b, sphere) pairs of value arrays: the sphere ones in one slerp for all."""
    out: list = [0.5 * (a + b) if not sphere else None for a, b, sphere in pairs]
    on = [k for k, (_, _, sphere) in enumerate(pairs) if sphere]
    if on:
        a = np.concatenate([pairs[k][0] for k in on])
        b = np.concatenate([pairs[k][1] for k in on])
        mids = np.split(rot.quat_slerp(a, b, 0.5), np.cumsum([len(pairs[k][0]) for k in on])[:-1])
        for k, mid in zip(on, mids):
            out[k] = mid
    return out


def inter_pose_averages_many(items: list[tuple[Track, np.ndarray, bool]]) -> list[np.ndarray]:
    """Per pose key of each (track, mask, sphere) item, the paper's reference: the average of the start and end
    values of each targeted transition it starts or ends; a pose between two such transitions gets the mean of both
    averages (so its two suggestions are averaged). Quaternion averages are slerps, done for all items together."""
    steps = []
    for track, mask, sphere in items:
        p = track.pose_keys
        run, is_transition = runs(track)
        values = as_quaternions(track) if sphere else track.values
        head = np.zeros(run[-1] + 1, dtype=np.int64)
        head[run[::-1]] = np.arange(len(p))[::-1]
        u = values[p][head]  # one value per run
        steps.append((run, is_transition, u))
    mids = _halfway([(u[:-1], u[1:], sphere) for (_, _, u), (_, _, sphere) in zip(steps, items)])
    sides = []
    for (run, is_transition, u), (track, mask, _), mid in zip(steps, items, mids):
        # transition k goes from run k to run k+1
        on = mask[np.flatnonzero(is_transition)]
        left = np.concatenate([[False], on])  # run r ends transition r-1
        right = np.concatenate([on, [False]])  # run r starts transition r
        mid_l = np.concatenate([u[:1], mid])
        mid_r = np.concatenate([mid, u[-1:]])
        if track.seam and len(u) > 1:  # a loop: its first and last pose are one, between its last and first
            left[0], mid_l[0] = left[-1], mid_l[-1]
            right[-1], mid_r[-1] = right[0], mid_r[0]
        sides.append((left, right, left & right, mid_l, mid_r))
    both = _halfway([(ml[b], mr[b], sphere) for (_, _, b, ml, mr), (_, _, sphere) in zip(sides, items)])
    out = []
    for (run, _, u), (left, right, b, mid_l, mid_r), avg in zip(steps, sides, both):
        ref = u.copy()
        ref[b] = avg
        ref[left & ~b] = mid_l[left & ~b]
        ref[right & ~b] = mid_r[right & ~b]
        out.append(ref[run])
    return out


TURN_FLOOR = np.radians(1.0)  # radians: a rotation turns back only where it comes back by more than this


def joint_turn_averages_many(items: list[tuple[Track, bool]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per (track, sphere) item, (key indices, references): a dense track's own turning points
    (`keyposes.turning_points`, all joints together: `turning_points_many`) and the paper's inter-pose averages at
    them (all together), as if they were the joint's key poses.

    Found over the whole body, the key poses of dense motion fall mid-swing for limbs that move in antiphase (the
    arms and legs of a walk, a waving hand against the body's rhythm): averages there follow the swing itself and
    the range barely grows. At the joint's own turning points the averages are the centre of its swing."""
    paths = []
    for track, _ in items:
        rotation = track.dof.is_rotation and track.dof.is_whole_rotation
        if rotation:
            path = rot.quat_make_continuous(rot.quat_normalize(as_quaternions(track)))
        else:
            path = np.asarray(track.values, dtype=np.float64)
        paths.append((path, rotation, TURN_FLOOR if rotation else 0.0))
    views = []
    for (track, sphere), turns in zip(items, turning_points_many(paths)):  # every joint's together
        views.append((SimpleNamespace(pose_keys=turns, segment_pose=np.zeros(len(turns) - 1, dtype=np.int64),
                                      seam=track.seam, values=track.values, dof=track.dof, times=track.times),
                      np.ones(len(turns) - 1, dtype=bool), sphere))
    refs = inter_pose_averages_many(views)
    return [(view.pose_keys, ref) for (view, _, _), ref in zip(views, refs)]
