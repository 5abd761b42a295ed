# SPDX-License-Identifier: GPL-3.0-or-later
"""Extent (paper 3.3, 4.3.3): how far from the body the arms move; near, mid or far.

SHOULDER: blend the arm poses with an arms-down pose close to the torso (derived from the rig), which varies the
shoulder angle: pulled in (factor < 1) or pushed out into space, away from that pose (factor > 1).

REACH: the distance from the hand to the shoulder. Over the edited poses the average distance is computed, and
each pose's offset from it; the average is scaled and the offsets kept, so a whole wave comes nearer or goes
farther without editing each pose. It is realised through the shoulder and elbow rotations (two-bone IK in the
arm's own swivel plane), and the hand keeps its orientation.
"""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ..hierarchy import Action, Target
from ..kinematics import pose_matrices
from ..limbs import ArmChain, find_arm_chains
from ..properties import EditReport, MovementProperty, Parameter, per_pose
from ..representation import Script, UnderlyingRepresentation
from ..tracks import Track
from ._common import as_quaternions, first_key_moves, rotations_into, runs, targeted
from ._scale import region_of, run_endpoints, scale_about

ARMS_DOWN_SPLAY = np.radians(10.0)  # the arms-down pose hangs a little away from the torso


class Extent(MovementProperty):
    name = "extent"
    stage = 20
    description = "Bring the arms' movement nearer the body or farther out into space"
    parameters = (
        Parameter("method", "SHOULDER", choices=("SHOULDER", "REACH"),
                  description="SHOULDER: blend with arms down; REACH: scale the hand-to-shoulder distance"),
        Parameter("factor", 1.0, neutral=1.0, minimum=0.0, maximum=5.0,
                  description="1 no change, < 1 nearer, > 1 farther; a number, {pose number: factor} or a Ramp"),
        Parameter("chains", None, description="Arm chains to use (ArmChain list); None finds them by name"),
    )

    def apply(self, script: Script, target: Target) -> EditReport:
        report = EditReport(self.name)
        if self.is_neutral():
            return report
        for action in script.actions:
            reached = dict(targeted(action, target))
            if not reached:
                continue
            rep = action.representation
            chains = self["chains"] or find_arm_chains(rep.skeleton)
            missing = [b for c in chains for b in c.bones if b not in rep.skeleton]
            if missing:
                raise ValueError(f"no bone(s) named {', '.join(missing)} for the arm chains")
            if not chains:
                raise ValueError("no arm chains found on this rig; name them (upper arm, forearm, hand)")
            factor = per_pose(self["factor"], action, target.pose_mask(action))
            for chain in chains:
                if target.bones is not None and not (set(chain.bones) & target.bones):
                    continue
                if self["method"] == "SHOULDER":
                    changed = _shoulder(action, rep, chain, reached, factor, first_key_moves(action, target))
                else:
                    changed = _reach(action, rep, chain, reached, factor, report)
                report.tracks_changed += changed
        return report


def _track_index(action: Action, track: Track | None) -> int | None:
    for i, t in enumerate(action.tracks):
        if t is track:
            return i
    return None


def arms_down(rep: UnderlyingRepresentation, chain: ArmChain, times: np.ndarray) -> np.ndarray:
    """(n, 4) the upper arm's local rotation that hangs the arm down beside the torso, as the torso is posed at each
    frame (so it works on rigs whose rest pose is not a standing one, such as many BVH skeletons).

    The torso's axis runs from the hips (or the chain's root) up to the bone the collar hangs from, all along the
    arm's own parent chain, so the frame is consistent however the rig drives its spine.
    """
    sk = rep.skeleton
    times = np.asarray(times, dtype=np.float64)
    n = len(times)
    chain_up = sk.ancestors(chain.upper)
    parent = chain_up[0] if chain_up else None
    top = sk.parent(chain.collar) if chain.collar and sk.parent(chain.collar) else (
        chain_up[1] if len(chain_up) > 1 else None)
    below = sk.ancestors(top) if top else []
    hips = [b for b in below if any(k in b.lower() for k in ("hip", "pelvis"))]
    bottom = hips[0] if hips else (below[-1] if below else None)
    if parent is None or top is None or bottom is None:  # no torso to hang from: use the rest frame, Z up
        up = np.tile([0.0, 0.0, 1.0], (n, 1))
        shoulder = np.tile(sk.head(chain.upper), (n, 1))
        centre = np.tile(sk.rest[:, :3, 3].mean(axis=0), (n, 1))
        upper_rot = np.tile(sk.rest[sk.index(chain.upper), :3, :3], (n, 1, 1))
    else:
        frames = pose_matrices(rep, [parent, top, bottom], times)
        up = frames[top][:, :3, 3] - frames[bottom][:, :3, 3]
        rel = np.linalg.inv(sk.rest[sk.index(parent)]) @ sk.rest[sk.index(chain.upper)]
        upper = frames[parent] @ rel  # the upper arm's frame with no rotation of its own
        shoulder, centre, upper_rot = upper[:, :3, 3], frames[bottom][:, :3, 3], upper[:, :3, :3]
    up = up / np.maximum(np.linalg.norm(up, axis=1, keepdims=True), 1e-12)
    lateral = shoulder - centre
    lateral -= up * np.einsum("ij,ij->i", lateral, up)[:, None]
    lateral /= np.maximum(np.linalg.norm(lateral, axis=1, keepdims=True), 1e-12)
    down = -up * np.cos(ARMS_DOWN_SPLAY) + lateral * np.sin(ARMS_DOWN_SPLAY)
    local = np.einsum("nji,nj->ni", upper_rot, down)  # into the upper arm's own frame
    return rot.quat_between(np.broadcast_to([0.0, 1.0, 0.0], local.shape), local)


def _shoulder(action: Action, rep, chain: ArmChain, reached: dict, factor: np.ndarray, initial: bool = True) -> int:
    """Blend the upper arm's targeted poses with arms-down: scaling about that pose, on the sphere."""
    track = rep.rotation_track(chain.upper)
    i = _track_index(action, track)
    if track is None or i not in reached:
        return 0
    mask = reached[i]
    f = np.where(mask, np.nan_to_num(factor[np.clip(track.segment_pose, 0, None)], nan=1.0), 1.0)
    run, _ = runs(track)
    _, run_factor = run_endpoints(track, mask, f)
    reference = arms_down(rep, chain, track.times[track.pose_keys])
    return int(scale_about(track, reference, run_factor[run], mask, sphere=True, initial=initial))


def _reach(action: Action, rep, chain: ArmChain, reached: dict, factor: np.ndarray, report: EditReport) -> int:
    tracks = [rep.rotation_track(b) if b else None for b in (chain.upper, chain.fore, chain.hand)]
    if tracks[0] is None or tracks[1] is None:
        return 0
    idx = [_track_index(action, t) for t in tracks]
    if idx[0] not in reached and idx[1] not in reached:
        return 0
    sk = rep.skeleton
    for b in (chain.upper, chain.fore):
        if sk.lengths[sk.index(b)] <= 1e-6:
            raise ValueError(f"bone '{b}' has zero length; reach extent needs real arm bones")
    # Rest frames relative along the chain (rigs may have unposed helper bones between, like Rigify's MCH-hand_fk).
    rel_f = np.linalg.inv(sk.rest[sk.index(chain.upper)]) @ sk.rest[sk.index(chain.fore)]
    if chain.hand is not None:
        rel_h = np.linalg.inv(sk.rest[sk.index(chain.fore)]) @ sk.rest[sk.index(chain.hand)]
    else:  # the wrist is the forearm's tail
        rel_h = np.eye(4)
        rel_h[1, 3] = sk.lengths[sk.index(chain.fore)]
    # Poses edited: ends of targeted transitions on the upper arm or forearm track; the holds of those poses (before
    # and after) move with them.
    ref = tracks[0] if idx[0] in reached else tracks[1]
    mask = reached[_track_index(action, ref)]
    f_seg = np.nan_to_num(factor[np.clip(ref.segment_pose, 0, None)], nan=1.0)
    pose_times = np.unique(np.concatenate([ref.times[ref.pose_keys[:-1][mask]], ref.times[ref.pose_keys[1:][mask]]]))
    run, _ = runs(ref)
    _, run_factor = run_endpoints(ref, mask, np.where(mask, f_seg, 1.0))
    region = region_of(ref, mask)
    seg_factor = np.where(mask, f_seg, run_factor[run[:-1]])
    span_start = ref.times[ref.pose_keys[:-1][region]]
    span_end = ref.times[ref.pose_keys[1:][region]]
    span_factor = seg_factor[region]

    def solve(times: np.ndarray):
        q = [rot.quat_normalize(as_quaternions(t, t.value_at(times))) if t is not None else
             np.tile([1.0, 0, 0, 0], (len(times), 1)) for t in tracks]
        return _arm_frames(q, rel_f, rel_h)

    *_, dist_pose = solve(pose_times)
    mean = float(dist_pose.mean())
    # Every key inside a targeted span moves; its distance keeps its offset from the average.
    # Solve every track's keys against the unedited arm first, then write, so no solve sees a half-edited arm.
    updates = []
    for which, track in enumerate(tracks):
        if track is None:
            continue
        t = track.times
        inside = np.zeros(len(t), dtype=bool)
        k_factor = np.ones(len(t))
        for a, b, fac in zip(span_start, span_end, span_factor):
            sel = (t >= a - 1e-6) & (t <= b + 1e-6)
            inside |= sel
            k_factor = np.where(sel, fac, k_factor)
        if not inside.any():
            continue
        q_u, q_f, q_h, S, E, H, dist = solve(t[inside])
        goal = dist + (k_factor[inside] - 1.0) * mean
        new_u, new_f, new_h, clipped = _two_bone(q_u, q_f, q_h, S, E, H, goal, rel_f, rel_h)
        if clipped and which == 0:
            report.notes.append(f"{chain.side} arm: {clipped} key(s) held at full stretch or full bend")
        updates.append((track, inside, (new_u, new_f, new_h)[which]))
    changed = 0
    for track, inside, new_q in updates:
        before = track.values[inside]
        new_vals = rotations_into(track, np.flatnonzero(inside), new_q)
        if not np.array_equal(new_vals, before):
            delta = new_vals - before
            track.values[inside] = new_vals
            track.handle_left[inside, :, 1] += delta
            track.handle_right[inside, :, 1] += delta
            changed += 1
    return changed


def _arm_frames(q: list[np.ndarray], rel_f: np.ndarray, rel_h: np.ndarray):
    """Shoulder, elbow and wrist positions in the upper arm's parent frame (upper arm head at the origin)."""
    q_u, q_f, q_h = q
    rel_f_q = rot.matrix_to_quat(rel_f[:3, :3])
    Q_u = q_u  # the upper arm's rest orientation is a constant factor; distances do not depend on it
    E = rot.quat_rotate(Q_u, np.broadcast_to(rel_f[:3, 3], q_u[:, 1:].shape))
    Q_f = rot.quat_mul(rot.quat_mul(Q_u, np.broadcast_to(rel_f_q, q_f.shape)), q_f)
    H = E + rot.quat_rotate(Q_f, np.broadcast_to(rel_h[:3, 3], q_u[:, 1:].shape))
    S = np.zeros_like(E)
    return q_u, q_f, q_h, S, E, H, np.linalg.norm(H - S, axis=1)


def _bend_axes(q_u: np.ndarray, cross: np.ndarray, scale: np.ndarray, forearm: np.ndarray) -> np.ndarray:
    """The elbow's bend axis at each key: the normal of the arm's plane, where the arm is bent.

    Where the arm is nearly straight that plane is undefined (its normal is noise and may point either way, which
    would bend the elbow backwards). There the arm's usual axis is used, from the keys where the elbow is clearly
    bent, in the upper arm's own frame (or the bone's X axis if it never bends), made square to the forearm.
    """
    strength = np.linalg.norm(cross, axis=1) / np.maximum(scale, 1e-12)  # sine of the elbow angle
    normal = cross / np.maximum(np.linalg.norm(cross, axis=1), 1e-12)[:, None]
    bent = strength > 0.05
    local = rot.quat_rotate(rot.quat_inverse(q_u), normal)
    usual = local[bent].mean(axis=0) if bent.any() else np.array([1.0, 0.0, 0.0])
    if np.linalg.norm(usual) < 1e-6:
        usual = np.array([1.0, 0.0, 0.0])
    world = rot.quat_rotate(q_u, np.broadcast_to(usual / np.linalg.norm(usual), normal.shape))
    along = forearm / np.maximum(np.linalg.norm(forearm, axis=1), 1e-12)[:, None]
    world = world - along * np.einsum("ij,ij->i", world, along)[:, None]
    world /= np.maximum(np.linalg.norm(world, axis=1), 1e-12)[:, None]
    return np.where(bent[:, None], normal, world)


def _two_bone(q_u, q_f, q_h, S, E, H, goal, rel_f, rel_h):
    """New local rotations giving |H - S| = goal, keeping the shoulder-to-hand direction, the swivel plane and the
    hand's orientation. Works in the upper arm's rest-oriented parent frame."""
    a = np.linalg.norm(E - S, axis=1)
    b = np.linalg.norm(H - E, axis=1)
    lo, hi = np.abs(a - b) + 1e-4 * (a + b), (a + b) * (1 - 1e-4)
    clipped = int(np.sum((goal < lo) | (goal > hi)))
    goal = np.clip(goal, lo, hi)
    to_s, to_h = S - E, H - E
    normal = _bend_axes(q_u, np.cross(to_s, to_h), a * b, to_h)
    cos_now = np.clip(np.einsum("ij,ij->i", to_s, to_h) / np.maximum(a * b, 1e-12), -1, 1)
    cos_new = np.clip((a * a + b * b - goal * goal) / np.maximum(2 * a * b, 1e-12), -1, 1)
    # Opening the elbow angle: rotate the forearm about the plane normal, away from the upper arm.
    bend = rot.quat_exp(normal * (np.arccos(cos_new) - np.arccos(cos_now))[:, None])
    H_bent = E + rot.quat_rotate(bend, H - E)
    align = rot.quat_between(H_bent - S, H - S)
    new_u = rot.quat_mul(align, q_u)
    # Forearm world rotation: align * bend * old; local = (Q_u' * rel_f)^-1 * world.
    rel_f_q = rot.matrix_to_quat(rel_f[:3, :3])
    Q_f_old = rot.quat_mul(rot.quat_mul(q_u, np.broadcast_to(rel_f_q, q_f.shape)), q_f)
    Q_f_new = rot.quat_mul(rot.quat_mul(align, bend), Q_f_old)
    parent_f = rot.quat_mul(new_u, np.broadcast_to(rel_f_q, q_f.shape))
    new_f = rot.quat_mul(rot.quat_inverse(parent_f), Q_f_new)
    # The hand keeps its orientation: same world rotation, new parent.
    rel_h_q = rot.matrix_to_quat(rel_h[:3, :3])
    Q_h = rot.quat_mul(rot.quat_mul(Q_f_old, np.broadcast_to(rel_h_q, q_h.shape)), q_h)
    parent_h = rot.quat_mul(Q_f_new, np.broadcast_to(rel_h_q, q_h.shape))
    new_h = rot.quat_mul(rot.quat_inverse(parent_h), Q_h)
    return (rot.quat_match_sign(rot.quat_normalize(new_u), q_u), rot.quat_match_sign(rot.quat_normalize(new_f), q_f),
            rot.quat_match_sign(rot.quat_normalize(new_h), q_h), clipped)
