# SPDX-License-Identifier: GPL-3.0-or-later
"""Extent (paper 3.3, 4.3.3): how far from the body the arms move; near, mid or far.

SHOULDER: blend the arm poses with an arms-down pose close to the torso (derived from the rig), which varies the
shoulder angle: pulled in (factor < 1) or pushed out into space, away from that pose (factor > 1). Far extent is
bounded: the arm rises in its own vertical plane, on its own side, at most FAR_MAX_RAISE from straight down and
within the rig's joint limits (`far_swing`).

REACH: the distance from the hand to the shoulder. Over the edited poses the average distance is computed, and
each pose's offset from it; the average is scaled and the offsets kept, so a whole wave comes nearer or goes
farther without editing each pose. It is realised through the shoulder and elbow rotations (two-bone IK in the
arm's own swivel plane), and the hand keeps its orientation. Every key of the arm's bones inside the targeted
spans of any of them moves, so keys a succession staggered are edited too.

Arms posed by IK are edited through their target and pole instead (`_ik_extent`), measured on the pose the rig
evaluates, which the Blender layer supplies as a callable.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from .. import memo
from .. import rotations as rot
from ..hierarchy import Action, Target
from ..kinematics import pose_matrices, relative_rest
from ..limbs import LOOKED_FOR, ArmChain, chains_of, check_chains, find_arm_chains
from ..properties import EditReport, MovementProperty, Parameter, per_pose
from ..representation import Script, UnderlyingRepresentation
from ..tracks import Track
from ._common import as_quaternions, clamp_to_limits, first_key_moves, rotations_into, runs, targeted
from ._ik_extent import IKArm, _inside, ik_reach, ik_shoulder  # noqa: F401  (IKArm: for the Blender layer)
from ._scale import moving_runs, region_of, run_endpoints, scale_about

ARMS_DOWN_SPLAY = np.radians(10.0)  # the arms-down pose hangs a little away from the torso
FAR_MAX_RAISE = np.radians(175.0)  # far extent raises an arm at most this far from straight down: 5 degrees short
# of straight overhead, so it stays on its own side (the rig's joint limits bound it too)


class Extent(MovementProperty):
    name = "extent"
    copy_on_write = True  # its in-place writes go through Track.writable
    stage = 20
    description = "Bring the arms' movement nearer the body or farther out into space"
    parameters = (
        Parameter("method", "SHOULDER", choices=("SHOULDER", "REACH"),
                  description="SHOULDER: blend with arms down; REACH: scale the hand-to-shoulder distance"),
        Parameter("factor", 1.0, neutral=1.0, minimum=0.0, maximum=5.0,
                  description="1 no change, < 1 nearer, > 1 farther; a number, {pose number: factor} or a Ramp"),
        Parameter("arm_chains", None, description="Arm chains to use: an ArmChain list, or text 'upper, forearm[, hand]' "
                  "per arm separated by ';' (the Arm Chains field); None or '' finds them by name"),
        Parameter("ik_arms", None, description="Arms posed by IK (IKArm list, from the Blender layer): edited "
                                               "through their IK target and pole"),
    )

    def apply(self, script: Script, target: Target) -> EditReport:
        report = EditReport(self.name)
        if self.is_neutral():
            return report
        why: list[str] = []  # arms that could not be edited, and why
        for action in script.actions:
            reached = dict(targeted(action, target))
            if not reached:
                continue
            rep = action.representation
            given = chains_of(self["arm_chains"])
            chains = given or find_arm_chains(rep.skeleton)
            if given:
                check_chains(rep.skeleton, given, set(rep.animated_bones()))
            if not chains and not self["ik_arms"]:
                raise ValueError(f"no arm chains found on this rig; looked for {LOOKED_FOR}. Name them in Arm "
                                 "Chains (upper arm, forearm, hand)")
            factor = per_pose(self["factor"], action, target.pose_mask(action))
            ik_arms = {arm.side: arm for arm in self["ik_arms"] or ()}
            chains = [c for c in chains if c.side not in ik_arms]
            for arm in ik_arms.values():
                if target.bones is not None and not (set(arm.bones) & target.bones):
                    continue
                edit = ik_shoulder if self["method"] == "SHOULDER" else ik_reach
                extra = (_swing_rule,) if self["method"] == "SHOULDER" else ()
                report.tracks_changed += edit(action, rep, arm, reached, factor, report, why, *extra)
            for chain in chains:
                if target.bones is not None and not (set(chain.bones) & target.bones):
                    continue
                if self["method"] == "SHOULDER":
                    changed = _shoulder(action, rep, chain, reached, factor, why, report,
                                        first_key_moves(action, target))
                else:
                    changed = _reach(action, rep, chain, reached, factor, report, why,
                                     first_key_moves(action, target), target.bones)
                report.tracks_changed += changed
        if not report.tracks_changed and why:
            raise ValueError("extent found nothing it can edit: " + "; ".join(why))
        return report


def _track_index(action: Action, track: Track | None) -> int | None:
    for i, t in enumerate(action.tracks):
        if t is track:
            return i
    return None


def torso_frames(rep: UnderlyingRepresentation, chain: ArmChain, times: np.ndarray, evaluate=None):
    """At each frame: the torso's up axis and the arm's lateral (outward) axis, both unit and square to each other,
    and the upper arm's frame with no rotation of its own (n, 3, 3), all in armature space.

    The torso's axis runs from the hips (or the chain's root) up to the bone the collar hangs from, all along the
    arm's own parent chain, so the frame is consistent however the rig drives its spine. `evaluate(bones, times)`
    gives armature-space pose matrices (default: forward kinematics over the tracks; the Blender layer passes
    Blender's own evaluation where constraints drive the bones).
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
        frames = (evaluate or (lambda bones, t: pose_matrices(rep, bones, t)))([parent, top, bottom], times)
        up = frames[top][:, :3, 3] - frames[bottom][:, :3, 3]
        rel = relative_rest(sk.rest[sk.index(parent)], sk.rest[sk.index(chain.upper)])
        upper = frames[parent] @ rel  # the upper arm's frame with no rotation of its own
        shoulder, centre, upper_rot = upper[:, :3, 3], frames[bottom][:, :3, 3], upper[:, :3, :3]
    up = up / np.maximum(np.linalg.norm(up, axis=1, keepdims=True), 1e-12)
    lateral = shoulder - centre
    lateral -= up * np.einsum("ij,ij->i", lateral, up)[:, None]
    lateral /= np.maximum(np.linalg.norm(lateral, axis=1, keepdims=True), 1e-12)
    return up, lateral, upper_rot


def arms_down(rep: UnderlyingRepresentation, chain: ArmChain, times: np.ndarray, evaluate=None) -> np.ndarray:
    """(n, 4) the upper arm's local rotation that hangs the arm down beside the torso, as the torso is posed at each
    frame (so it works on rigs whose rest pose is not a standing one, such as many BVH skeletons)."""
    up, lateral, upper_rot = torso_frames(rep, chain, times, evaluate)
    down = -up * np.cos(ARMS_DOWN_SPLAY) + lateral * np.sin(ARMS_DOWN_SPLAY)
    local = np.einsum("nji,nj->ni", upper_rot, down)  # into the upper arm's own frame
    return rot.quat_between(np.broadcast_to([0.0, 1.0, 0.0], local.shape), local)


def far_swing(q: np.ndarray, reference: np.ndarray, up: np.ndarray, lateral: np.ndarray, factor: np.ndarray):
    """Far shoulder extent (factor > 1), bounded: (new rotations, which keys were capped).

    The paper's blend with arms-down, pushed past 1, would swing the arm along the great circle through arms-down,
    over the head and down across the body. Instead the arm rises in its own vertical plane (through the torso's
    up axis, so it stays on its side of the body): its angle from straight down grows by (factor - 1) times its
    angle from arms-down, which is monotonic in the factor, up to FAR_MAX_RAISE. Rotations, reference and axes are
    in one frame (any); the twist about the bone is carried along unchanged.
    """
    y = np.broadcast_to([0.0, 1.0, 0.0], q[:, 1:].shape)
    d = rot.quat_rotate(q, y)
    theta = np.arccos(np.clip(np.einsum("ij,ij->i", d, rot.quat_rotate(reference, y)), -1, 1))
    elevation = np.arccos(np.clip(-np.einsum("ij,ij->i", d, up), -1, 1))  # from straight down
    horizontal = d - up * np.einsum("ij,ij->i", d, up)[:, None]
    # Close to straight down the arm's own vertical plane is undefined: lean it towards the arm's side.
    lean = np.maximum(0.0, np.sin(ARMS_DOWN_SPLAY) - np.linalg.norm(horizontal, axis=1))
    h = horizontal + lean[:, None] * lateral
    h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-12)
    wanted = (factor - 1.0) * theta
    room = np.maximum(FAR_MAX_RAISE - elevation, 0.0)  # an arm already past the bound stays where it is
    capped = wanted > room + 1e-12
    raise_by = np.minimum(wanted, room)
    axis = np.cross(h, up)
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    return rot.quat_mul(rot.quat_exp(axis * raise_by[:, None]), q), capped


def _swing_rule(q, reference, up, lateral, factor):
    """The upper arm's new rotations at factors `factor`: the blend with arms-down up to 1, `far_swing` past it."""
    out = rot.quat_mul(reference, rot.quat_exp(factor[:, None] * rot.quat_log(
        rot.quat_mul(rot.quat_inverse(reference), q))))
    capped = np.zeros(len(q), dtype=bool)
    far = factor > 1.0
    if far.any():
        out[far], capped[far] = far_swing(q[far], reference[far], up[far], lateral[far], factor[far])
    return out, capped


def _shoulder(action: Action, rep, chain: ArmChain, reached: dict, factor: np.ndarray, why: list[str],
              report: EditReport, initial: bool = True) -> int:
    """Blend the upper arm's targeted poses with arms-down: scaling about that pose, on the sphere. Past a factor
    of 1 the arm rises in its own vertical plane, bounded (`far_swing`), and stays inside the rig's joint limits."""
    track = rep.rotation_track(chain.upper)
    if track is None:
        why.append(f"{chain.side} arm: the upper arm '{chain.upper}' has no rotation keys, and no IK target "
                   "keyed in location poses it")
        return 0
    i = _track_index(action, track)
    if i not in reached:
        return 0
    mask = reached[i]
    f = np.where(mask, np.nan_to_num(factor[np.clip(track.segment_pose, 0, None)], nan=1.0), 1.0)
    run, _ = runs(track)
    _, run_factor = run_endpoints(track, mask, f)
    reference = arms_down(rep, chain, track.times[track.pose_keys])
    capped = [0]

    def bounded(keys, r, q, a, scaled):
        far = a > 1.0
        if not far.any():
            return scaled
        up, lateral, upper_rot = torso_frames(rep, chain, track.times[keys[far]])
        local = lambda v: np.einsum("nji,nj->ni", upper_rot, v)  # noqa: E731  into the upper arm's frame
        out = scaled.copy()
        out[far], cap = far_swing(rot.quat_normalize(q[far]), r[far], local(up), local(lateral), a[far])
        capped[0] += int(cap.sum())
        return out

    before = track.values.copy()
    changed = scale_about(track, reference, run_factor[run], mask, sphere=True, rotate=bounded,
                          initial=initial)
    limited = clamp_to_limits(track, rep.limits.get(chain.upper), before) if changed else 0
    if capped[0]:
        report.notes.append(f"{chain.side} arm: {capped[0]} key(s) raised only to {np.degrees(FAR_MAX_RAISE):.0f} "
                            "degrees from straight down (far extent's bound)")
    if limited:
        report.notes.append(f"{chain.side} arm: {limited} key(s) held at the rig's joint limits")
    return int(changed)


def _moving_weights(track: Track, mask: np.ndarray, initial: bool) -> np.ndarray:
    """(keys,) how much of the edit each key takes: 1 on the poses that move (the ends of targeted transitions and
    their holds), 0 on the poses that stay (the start of a transition targeted on its own pose), eased in between
    along the targeted transitions. So a pose target leaves the poses around it where they are, as amplitude does."""
    p = track.pose_keys
    run, is_transition = runs(track)
    moves, _ = moving_runs(track, mask, initial)
    pose_w = moves[run].astype(float)
    region = region_of(track, mask)
    w = np.zeros(len(track.times))
    seg = np.clip(np.searchsorted(p, np.arange(len(track.times)), side="right") - 1, 0, max(len(p) - 2, 0))
    if len(p) < 2:
        return w
    t0, t1 = track.times[p[seg]], track.times[p[seg + 1]]
    u = np.clip((track.times - t0) / np.maximum(t1 - t0, 1e-12), 0.0, 1.0)
    u = u * u * (3 - 2 * u)
    w = np.where(region[seg], pose_w[seg] * (1 - u) + pose_w[seg + 1] * u, 0.0)
    w[p] = np.where(np.concatenate([region, [False]]) | np.concatenate([[False], region]), pose_w, 0.0)
    return w


def _reach(action: Action, rep, chain: ArmChain, reached: dict, factor: np.ndarray, report: EditReport,
           why: list[str], initial: bool = True, bones: frozenset[str] | None = None) -> int:
    """Reach on one FK arm. Only the chain's bones in `bones` (None: all) are written: without the upper arm the
    elbow alone bends, without the hand it turns with the forearm; without the forearm nothing can change."""
    tracks = [rep.rotation_track(b) if b else None for b in (chain.upper, chain.fore, chain.hand)]
    if tracks[1] is None:
        why.append(f"{chain.side} arm: the forearm '{chain.fore}' has no rotation keys, and no IK target keyed in "
                   "location poses it (reach works through the elbow)")
        return 0
    idx = [_track_index(action, t) for t in tracks]
    if not any(i in reached for i in idx[:2] if i is not None):
        return 0
    editable = [t is not None and (bones is None or t.dof.bone in bones) for t in tracks]
    if not editable[1]:
        report.notes.append(f"{chain.side} arm: reach works through the elbow, and the forearm '{chain.fore}' is not "
                            "being edited (select it too)")
        return 0
    sk = rep.skeleton
    for b in (chain.upper, chain.fore):
        if sk.lengths[sk.index(b)] <= 1e-6:
            raise ValueError(f"bone '{b}' has zero length; reach extent needs real arm bones")
    # Rest frames relative along the chain (rigs may have unposed helper bones between, like Rigify's MCH-hand_fk).
    rel_f = relative_rest(sk.rest[sk.index(chain.upper)], sk.rest[sk.index(chain.fore)])
    if chain.hand is not None:
        rel_h = relative_rest(sk.rest[sk.index(chain.fore)], sk.rest[sk.index(chain.hand)])
    else:  # the wrist is the forearm's tail
        rel_h = np.eye(4)
        rel_h[1, 3] = sk.lengths[sk.index(chain.fore)]
    # Poses edited: the targeted transitions of every arm track, each on its own key times (a succession staggers
    # the arm's keys, so spans found on one track do not cover the others'); the holds of those poses move too.
    pose_times, span_start, span_end, span_factor = [], [], [], []
    weights = {}  # per arm track: how much of the edit each of its keys takes (see `_moving_weights`)
    for which, (track, i) in enumerate(zip(tracks, idx)):
        if track is None or i not in reached:
            continue
        mask = reached[i]
        f_seg = np.nan_to_num(factor[np.clip(track.segment_pose, 0, None)], nan=1.0)
        if which < 2:  # the distance is the upper arm's and forearm's business; the hand only keeps its angle
            pose_times += [track.times[track.pose_keys[:-1][mask]], track.times[track.pose_keys[1:][mask]]]
        run, _ = runs(track)
        _, run_factor = run_endpoints(track, mask, np.where(mask, f_seg, 1.0))
        region = region_of(track, mask)
        seg_factor = np.where(mask, f_seg, run_factor[run[:-1]])
        span_start.append(track.times[track.pose_keys[:-1][region]])
        span_end.append(track.times[track.pose_keys[1:][region]])
        span_factor.append(seg_factor[region])
        weights[which] = _moving_weights(track, mask, initial)
    pose_times = np.unique(np.concatenate(pose_times))
    span_start, span_end, span_factor = (np.concatenate(x) for x in (span_start, span_end, span_factor))
    fixed_upper = not editable[0]
    if fixed_upper:
        why_fixed = "has no rotation keys" if tracks[0] is None else "is not being edited"
        report.notes.append(f"{chain.side} arm: the upper arm '{chain.upper}' {why_fixed}, so reach bends the elbow "
                            "only (the hand's direction from the shoulder changes)")
    if tracks[2] is not None and not editable[2]:
        report.notes.append(f"{chain.side} arm: the hand '{chain.hand}' is not being edited, so it turns with the "
                            "forearm")

    def frames_at(times: np.ndarray):
        q = [rot.quat_normalize(as_quaternions(t, t.value_at(times))) if t is not None else
             np.tile([1.0, 0, 0, 0], (len(times), 1)) for t in tracks]
        return _arm_frames(q, rel_f, rel_h)

    def solve(times: np.ndarray, with_frame: bool = False):
        """The arm as the tracks hold it at `times` (in a live edit: the same each update, so kept), and with
        `with_frame` its two-bone frame (what the solve needs besides the goals)."""
        if not memo.active():
            arm = frames_at(times)
            return (arm, _two_bone_frame(*arm[:6], rel_f, rel_h)) if with_frame else arm
        with memo.steady():
            parts = (times, rel_f, rel_h, *[
                tuple(t.as_keyed(name) for name in ("times", "values", "handle_left", "handle_right",
                                                    "interpolation", "easing")) + (t.dof.rotation_mode,)
                if t is not None else None for t in tracks])
            arm = memo.cached("arm frames", lambda: frames_at(times), *parts)
            if not with_frame:
                return arm
            return arm, memo.cached("two-bone frame", lambda: _two_bone_frame(*arm[:6], rel_f, rel_h), *parts)

    *_, dist_pose = solve(pose_times)
    mean = float(dist_pose.mean())
    # Every key inside a targeted span moves; its distance keeps its offset from the average.
    # Solve every track's keys against the unedited arm first, then write, so no solve sees a half-edited arm.
    updates = []
    clipped_keys = 0
    solved = None  # (times, goals, result) of the last two-bone solve
    for which, track in enumerate(tracks):
        if not editable[which]:
            continue
        t = track.times
        inside, k_factor = _inside(t, (span_start, span_end, span_factor))
        # A key of a track the target reaches takes that track's own share of the edit; the keys of the other arm
        # tracks (a succession staggers them) take the share of the targeted track nearest in time.
        own = weights.get(which)
        if own is None:
            ref = next(iter(weights))
            ref_track = tracks[ref]
            own = np.interp(t, ref_track.times, weights[ref])
        inside &= own > 0
        if not inside.any():
            continue
        times = t[inside]
        (q_u, q_f, q_h, S, E, H, dist), frame = solve(times, with_frame=True)
        goal = dist + own[inside] * (k_factor[inside] - 1.0) * mean
        if _same_solve(solved, times, goal):
            new_u, new_f, new_h, clipped = solved[2]  # the arm's tracks keyed together: one solve for all of them
        else:
            new_u, new_f, new_h, clipped = _two_bone(q_u, q_f, q_h, S, E, H, goal, rel_f, rel_h,
                                                     swing=not fixed_upper, frame=frame)
            solved = (times, goal, (new_u, new_f, new_h, clipped))
        clipped_keys = max(clipped_keys, clipped)
        updates.append((track, inside, (new_u, new_f, new_h)[which]))
    if clipped_keys:
        report.notes.append(f"{chain.side} arm: {clipped_keys} key(s) held at full stretch or full bend")
    changed = 0
    for track, inside, new_q in updates:
        before = track.values[inside]
        new_vals = rotations_into(track, np.flatnonzero(inside), new_q)
        if not np.array_equal(new_vals, before):
            delta = new_vals - before
            track.writable("values", "handle_left", "handle_right")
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


def _same_solve(solved, times: np.ndarray, goal: np.ndarray) -> bool:
    """Did the last two-bone solve of this arm have these key times and goals (so the same result)?"""
    return solved is not None and np.array_equal(solved[0], times) and np.array_equal(solved[1], goal)


def _two_bone_frame(q_u, q_f, q_h, S, E, H, rel_f, rel_h) -> SimpleNamespace:
    """What `_two_bone` needs of the arm besides the goals: the bones' lengths and reach, the elbow's bend axis and
    angle, the forearm's and hand's world rotations."""
    a = np.linalg.norm(E - S, axis=1)
    b = np.linalg.norm(H - E, axis=1)
    to_s, to_h = S - E, H - E
    normal = _bend_axes(q_u, np.cross(to_s, to_h), a * b, to_h)
    cos_now = np.clip(np.einsum("ij,ij->i", to_s, to_h) / np.maximum(a * b, 1e-12), -1, 1)
    rel_f_q = rot.matrix_to_quat(rel_f[:3, :3])
    Q_f_old = rot.quat_mul(rot.quat_mul(q_u, np.broadcast_to(rel_f_q, q_f.shape)), q_f)
    rel_h_q = rot.matrix_to_quat(rel_h[:3, :3])
    Q_h = rot.quat_mul(rot.quat_mul(Q_f_old, np.broadcast_to(rel_h_q, q_h.shape)), q_h)
    return SimpleNamespace(a=a, b=b, lo=np.abs(a - b) + 1e-4 * (a + b), hi=(a + b) * (1 - 1e-4), normal=normal,
                           now=np.arccos(cos_now), rel_f_q=rel_f_q, Q_f_old=Q_f_old, rel_h_q=rel_h_q, Q_h=Q_h)


def _two_bone(q_u, q_f, q_h, S, E, H, goal, rel_f, rel_h, swing: bool = True,
              frame: SimpleNamespace | None = None):
    """New local rotations giving |H - S| = goal, keeping the shoulder-to-hand direction (unless `swing` is off:
    then only the elbow bends), the swivel plane and the hand's orientation. Works in the upper arm's rest-oriented
    parent frame. `frame`: the arm's `_two_bone_frame`, if found already."""
    f = frame if frame is not None else _two_bone_frame(q_u, q_f, q_h, S, E, H, rel_f, rel_h)
    a, b = f.a, f.b
    clipped = int(np.sum((goal < f.lo) | (goal > f.hi)))
    goal = np.clip(goal, f.lo, f.hi)
    cos_new = np.clip((a * a + b * b - goal * goal) / np.maximum(2 * a * b, 1e-12), -1, 1)
    # Opening the elbow angle: rotate the forearm about the plane normal, away from the upper arm.
    bend = rot.quat_exp(f.normal * (np.arccos(cos_new) - f.now)[:, None])
    H_bent = E + rot.quat_rotate(bend, H - E)
    align = rot.quat_between(H_bent - S, H - S) if swing else np.tile([1.0, 0, 0, 0], (len(goal), 1))
    new_u = rot.quat_mul(align, q_u)
    # Forearm world rotation: align * bend * old; local = (Q_u' * rel_f)^-1 * world.
    Q_f_new = rot.quat_mul(rot.quat_mul(align, bend), f.Q_f_old)
    parent_f = rot.quat_mul(new_u, np.broadcast_to(f.rel_f_q, q_f.shape))
    new_f = rot.quat_mul(rot.quat_inverse(parent_f), Q_f_new)
    # The hand keeps its orientation: same world rotation, new parent.
    parent_h = rot.quat_mul(Q_f_new, np.broadcast_to(f.rel_h_q, q_h.shape))
    new_h = rot.quat_mul(rot.quat_inverse(parent_h), f.Q_h)
    return (rot.quat_match_sign(rot.quat_normalize(new_u), q_u), rot.quat_match_sign(rot.quat_normalize(new_f), q_f),
            rot.quat_match_sign(rot.quat_normalize(new_h), q_h), clipped)
