# SPDX-License-Identifier: GPL-3.0-or-later
"""Scaling motion about a reference: what amplitude and shoulder extent share.

Every pose key gets a reference value (the inter-pose average, the rest pose, the arms-down pose) and a factor.
Keys inside the targeted transitions (and the holds that follow them) are scaled about a smooth reference curve
through those references: `v' = r(t) + a(t) (v - r(t))`, on the sphere `q' = r exp(a log(r^-1 q))`. At a pose key
that is exactly the paper's rule; between pose keys (dense motion, handles) the detail scales with the factor and,
because r(t) is smooth, no jitter is added (above 1, the frame-to-frame flicker of dense motion is not amplified
either, see `_flicker`). On dense motion amplitude draws r(t) through each joint's own turning points instead
(`turns`). Keys of untargeted transitions next to a moved pose follow it with an eased displacement; keys farther
away are not touched at all (bit for bit).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from .. import memo
from .. import rotations as rot
from ..tracks import Track
from ._common import as_quaternions, rotations_into, runs, segment_of_keys
from ._scale_batch import key_factors, layout, scaled_quaternion_tracks


def hermite(x: np.ndarray, y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """A smooth (C1, Catmull-Rom) curve through (x, y), evaluated at t; y is (m, d). Constant outside [x0, x-1]."""
    m = len(x)
    if m == 1:
        return np.broadcast_to(y[0], (len(t), y.shape[1])).copy()
    slope = np.zeros_like(y)
    slope[1:-1] = (y[2:] - y[:-2]) / (x[2:] - x[:-2])[:, None]
    slope[0] = (y[1] - y[0]) / (x[1] - x[0])
    slope[-1] = (y[-1] - y[-2]) / (x[-1] - x[-2])
    i = np.clip(np.searchsorted(x, t, side="right") - 1, 0, m - 2)
    h = (x[i + 1] - x[i])[:, None]
    u = np.clip((t[:, None] - x[i][:, None]) / h, 0.0, 1.0)
    h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u
    h01, h11 = -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2
    return h00 * y[i] + h10 * h * slope[i] + h01 * y[i + 1] + h11 * h * slope[i + 1]


DENSE_SMOOTHING = 3.0  # frames (Gaussian sigma) of smoothing of the reference on dense motion
FLICKER = 1.0  # frames (Gaussian sigma): on dense motion, what is left after this much smoothing is capture noise


def _flicker(track: Track, idx: np.ndarray, detail: np.ndarray) -> np.ndarray | None:
    """The detail's frame-to-frame flicker on dense motion (the detail less its FLICKER-frame smoothing), or None."""
    if not (track.dense and len(idx) > 2):
        return None
    half = int(np.ceil(3 * FLICKER))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) / FLICKER) ** 2)
    kernel /= kernel.sum()
    # Padded by odd reflection, so a curve running steadily at the ends has no flicker there.
    padded = np.pad(detail, ((half, half), (0, 0)), mode="reflect", reflect_type="odd")
    smooth = np.stack([np.convolve(padded[:, c], kernel, mode="valid") for c in range(detail.shape[1])], axis=1)
    return detail - smooth


def _smoothed(times: np.ndarray, values: np.ndarray, sigma: float, periodic: bool = False) -> np.ndarray:
    """Values along the keys smoothed with a Gaussian of `sigma` frames (keys about a frame apart); 0: unchanged.
    `periodic`: the keys are a loop whose first and last keys are one (the smoothing runs on across the seam)."""
    if sigma <= 0 or len(times) < 3:
        return values
    step = max(float(np.median(np.diff(times))), 1e-9)
    half = int(np.ceil(3 * sigma / step))
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) * step / sigma) ** 2)
    kernel /= kernel.sum()
    if periodic and len(values) > half + 1:
        padded = np.concatenate([values[-1 - half:-1], values, values[1:half + 1]])
    else:
        padded = np.pad(values, ((half, half), (0, 0)), mode="edge")
    return np.stack([np.convolve(padded[:, c], kernel, mode="valid") for c in range(values.shape[1])], axis=1)


def sphere_curves(curves: list[tuple[np.ndarray, np.ndarray, np.ndarray]], sigma: float = 0.0) -> list[np.ndarray]:
    """Smooth rotation curves, many joints at once: `curves` is [(x, q, t), ...], unit quaternions q at times x to be
    evaluated at t (constant outside [x0, x-1]), each joint with its own controls and times.

    Each segment is a Catmull-Rom curve in the tangent space of its first rotation, so it never wraps however far
    the rotations travel in all (a dancer's hips spin many turns). With `sigma` the control rotations are first
    smoothed over that many frames (each towards the weighted mean of its 4 neighbours each side, as seen from
    itself), so poses found a few frames apart do not make the curve step. All joints' controls are concatenated into
    flat arrays with each joint's bounds, so every step is a few numpy calls for all joints; a joint's curve does not
    depend on which others it is drawn with."""
    if not curves:
        return []
    m = np.array([len(x) for x, _, _ in curves])
    n = np.array([len(t) for _, _, t in curves])
    joint = np.repeat(np.arange(len(curves)), m)
    first = np.concatenate([[0], np.cumsum(m)[:-1]])
    lo, hi = first[joint], (first + m - 1)[joint]  # each control's joint's first and last control
    x = np.concatenate([np.asarray(c[0], dtype=np.float64) for c in curves])
    q = np.concatenate([np.asarray(c[1], dtype=np.float64).reshape(-1, 4) for c in curves])
    t = np.concatenate([np.asarray(c[2], dtype=np.float64) for c in curves])
    at = np.repeat(np.arange(len(curves)), n)  # each time's joint
    if sigma > 0:
        smooth = m[joint] >= 3
        q = np.where(smooth[:, None], _smooth_flat(x, q, sigma, lo, hi), q)
    one = m[at] == 1
    # Continuous (each joint's first rotation kept), like quat_make_continuous per joint.
    step = np.ones(len(q))
    step[1:] = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0.0, -1.0, 1.0)
    step[first] = 1.0
    signs = np.cumprod(step)
    q = q * (signs * signs[first][joint])[:, None]
    # Per segment (each control but its joint's last): its four control rotations seen from its first one.
    nb = np.clip(np.arange(len(x))[:, None] + np.arange(-1, 3), lo[:, None], hi[:, None])
    logs = rot.quat_log(rot.quat_mul(rot.quat_inverse(q[:, None]), q[nb]))
    xs = x[nb]
    h = xs[:, 2] - xs[:, 1]
    m1 = (logs[:, 2] - logs[:, 0]) / np.maximum(xs[:, 2] - xs[:, 0], 1e-12)[:, None] * h[:, None]
    m2 = (logs[:, 3] - logs[:, 1]) / np.maximum(xs[:, 3] - xs[:, 1], 1e-12)[:, None] * h[:, None]
    # Each time's segment: how many of its joint's controls lie at or before it (searchsorted "right"), found for
    # all joints in one stable sort by joint, then time, controls before times.
    keys_joint = np.concatenate([joint, at])
    keys_time = np.concatenate([x, t])
    is_control = np.concatenate([np.ones(len(x), dtype=np.int64), np.zeros(len(t), dtype=np.int64)])
    order = np.lexsort((1 - is_control, keys_time, keys_joint))
    before = np.cumsum(is_control[order])
    count = np.empty(len(order), dtype=np.int64)
    count[order] = before
    count = count[len(x):] - first[at]
    i = first[at] + np.clip(count - 1, 0, np.maximum(m[at] - 2, 0))
    u = np.clip((t - x[i]) / np.where(one, 1.0, h[i]), 0.0, 1.0)[:, None]
    curve = ((-2 * u ** 3 + 3 * u ** 2) * logs[i, 2] + (u ** 3 - 2 * u ** 2 + u) * m1[i]
             + (u ** 3 - u ** 2) * m2[i])  # the first control rotation's own log is zero
    out = rot.quat_mul(q[i], rot.quat_exp(curve))
    out[one] = q[i[one]]
    return np.split(out, np.cumsum(n)[:-1])


def _smooth_flat(x, q, sigma: float, lo, hi, reach: int = 4) -> np.ndarray:
    """The control rotations smoothed with a Gaussian of `sigma` frames over `reach` neighbours each side (taken
    within each control's own joint), locally: each moves to the weighted mean of its neighbours as seen from it."""
    total = np.zeros((len(x), 3))
    norm = np.zeros((len(x), 1))
    own = np.arange(len(x))
    for k in range(-reach, reach + 1):  # the kernel's taps, not the joints
        j = np.clip(own + k, lo, hi)
        w = np.exp(-0.5 * ((x[j] - x) / sigma) ** 2)[:, None]
        total += w * rot.quat_log(rot.quat_mul(rot.quat_inverse(q), q[j]))
        norm += w
    return rot.quat_mul(q, rot.quat_exp(total / norm))


def run_endpoints(track: Track, targeted: np.ndarray, factor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per run (a pose with its holds): is it an end of a targeted transition, and the mean factor of those."""
    run, is_transition = runs(track)
    seg_ids = np.flatnonzero(is_transition)
    n_runs = run[-1] + 1
    on = targeted[seg_ids]
    k = np.flatnonzero(on)  # transition k joins runs k and k+1
    total, count = np.zeros(n_runs), np.zeros(n_runs)
    for ends in (k, k + 1):
        np.add.at(total, ends, factor[seg_ids[k]])
        np.add.at(count, ends, 1)
    return count > 0, np.where(count > 0, total / np.maximum(count, 1), 1.0)


def region_of(track: Track, targeted: np.ndarray) -> np.ndarray:
    """Targeted transitions plus the holds of the poses they start or end (a held pose moves with its pose)."""
    run, is_transition = runs(track)
    touched, _ = run_endpoints(track, targeted, np.ones(len(targeted)))
    return targeted | (~is_transition & touched[run[:-1]])


def moving_runs(track: Track, targeted: np.ndarray, initial: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Per run (a pose with its holds): does it move, and is it a fixed start (an anchor) of a targeted transition?

    A targeted transition moves its end pose and that pose's holds, never the pose it starts from: targeting pose 1
    leaves pose 0 where it is. The track's first run (its state before any transition ends, which is no pose) moves
    with its first transition when `initial` (targets above pose level that reach the action's start). On a loop
    joined at its seam the first and last runs are one pose, the end of the last transition, and move together.
    """
    run, is_transition = runs(track)
    n_runs = run[-1] + 1
    on = targeted[np.flatnonzero(is_transition)]
    moves = np.zeros(n_runs, dtype=bool)
    if not len(on):
        return moves, moves.copy()
    moves[1:] |= on
    if track.seam and n_runs > 1:
        moves[0] = moves[-1] = moves[0] | moves[-1]
    elif initial and on[0]:
        moves[0] = True
    anchors = np.zeros(n_runs, dtype=bool)
    anchors[:-1] |= on
    if track.seam and n_runs > 1:
        anchors[-1] |= on[0]
    return moves, anchors & ~moves


def _seam_period(track: Track) -> float | None:
    """The loop's length if the track is joined at its seam, else None."""
    if not track.seam or len(track.times) < 2:
        return None
    return float(track.times[-1] - track.times[0])


def scale_about(track: Track, reference: np.ndarray, pose_factor: np.ndarray, targeted: np.ndarray,
                sphere: bool, rotate=None, *, initial: bool = True, turns: tuple | None = None) -> bool:
    """Scale the track about per-pose-key `reference` values (in the track's units, or quaternions if `sphere`)
    by per-pose-key factors, within the targeted segments. Returns True if any key changed.

    Only the poses `moving_runs` says move change; the start of a targeted transition that does not move is kept
    bit for bit and its transition's in-between keys blend from it. On a loop joined at its seam the first and last
    pose keys get one reference and one factor, and the reference curve runs on across the seam, so the loop stays
    closed.

    `rotate(keys, reference, values, factors, scaled)`, on the sphere only, may replace the scaled rotations of the
    keys in the region (`scaled`) with its own, e.g. to bound them (far shoulder extent).

    `turns` = (key indices, references there) draws the reference curve through those keys instead of the pose keys
    (amplitude on dense motion: each joint's own turning points); the factors still follow the pose keys.

    On dense quaternion tracks the scaled keys are kept in one hemisphere, key to key: a sign flip of the source (q
    to -q between two frames, common in motion capture) would otherwise stay as a jump in the curves, which Blender
    interpolates component by component (a whip between the frames).

    The work is in two parts: `_plan` (the region, the reference curve and each key's detail about it: everything
    the factors do not change, kept by the session memo while a slider drags) and `_scaled` (the factors applied)."""
    return scale_many([ScaleJob(track, reference, pose_factor, targeted, sphere, rotate, initial, turns)])[0]


@dataclass
class ScaleJob:
    """One track's `scale_about`, for `scale_many`."""

    track: Track
    reference: np.ndarray
    pose_factor: np.ndarray
    targeted: np.ndarray
    sphere: bool
    rotate: object = None
    initial: bool = True
    turns: tuple | None = None

    def key(self) -> tuple:
        """What its plan depends on (the session memo's key): everything but the factors."""
        t, d = self.track, self.track.dof
        turns = None if self.turns is None else (self.turns[0], np.asarray(self.turns[1], np.float64))
        return (t.as_keyed("values"), t.as_keyed("times"), t.pose_keys, t.segment_pose, self.targeted,
                np.asarray(self.reference, dtype=np.float64), self.sphere, self.initial, t.seam, t.dense, d.channel,
                d.rotation_mode, turns)


def _live(jobs: list[ScaleJob]) -> list[ScaleJob]:
    return [j for j in jobs if len(j.track.pose_keys) >= 2 and j.targeted.any()]


def plan_keys(jobs: list[ScaleJob]) -> dict:
    """The session memo's keys of the jobs' plans (none outside a session), for `scale_many`."""
    return {id(j): memo.key("scale plan", *j.key()) for j in _live(jobs)} if memo.active() else {}


def scale_many(jobs: list[ScaleJob], keys: dict | None = None) -> list[bool]:
    """`scale_about` for many tracks: their plans are made together (the reference curves of all rotation tracks in
    one `sphere_curves` call), reused from the session memo where their inputs are unchanged; then each track's
    factors are applied. Returns, per job, whether its track changed. `keys`: the jobs' `plan_keys`, if found
    already."""
    live = _live(jobs)
    plans: dict[int, SimpleNamespace] = {}
    keys = plan_keys(jobs) if keys is None else keys
    todo = []
    for job in live:
        kept = memo.get(keys[id(job)]) if keys else None
        if kept is not None:
            plans[id(job)] = kept
        else:
            todo.append(job)
    for job, plan in zip(todo, _plans(todo)):
        plans[id(job)] = memo.put(keys[id(job)], plan) if keys else plan
    out = [False] * len(jobs)
    # Quaternion tracks all at once (see _scale_batch); the others one by one.
    batch = [k for k, j in enumerate(jobs) if id(j) in plans and j.sphere and j.rotate is None
             and j.track.dof.channel == "rotation_quaternion"]
    if len(batch) < 2:
        batch = []
    if batch:
        pairs = [(jobs[k].track, plans[id(jobs[k])]) for k in batch]
        if keys:  # the tracks' keys laid end to end, kept with the plans
            plan_layout = memo.cached("scale layout", lambda: layout(pairs), *[keys[id(jobs[k])] for k in batch])
        else:
            plan_layout = layout(pairs)
        items = [(track, plan, jobs[k].pose_factor) for k, (track, plan) in zip(batch, pairs)]
        for k, changed in zip(batch, scaled_quaternion_tracks(items, plan_layout)):
            out[k] = changed
    together = set(batch)
    for k, j in enumerate(jobs):
        if id(j) in plans and k not in together:
            out[k] = _scaled(j.track, plans[id(j)], j.pose_factor, j.rotate)
    return out


def _plans(jobs: list[ScaleJob]) -> list[SimpleNamespace]:
    """The plans of the jobs: their controls found one by one, their reference curves drawn together."""
    pre = [_controls(j.track, j.reference, j.targeted, j.sphere, j.initial, j.turns) for j in jobs]
    curves: list = [None] * len(jobs)
    for sigma in {c.sigma for c in pre}:
        on = [k for k, c in enumerate(pre) if c.sphere and c.sigma == sigma]
        drawn = sphere_curves([(pre[k].cx, rot.quat_normalize(pre[k].cy), jobs[k].track.times) for k in on], sigma)
        for k, r in zip(on, drawn):
            curves[k] = r
    details = _sphere_details([(pre[k], curves[k]) for k in range(len(jobs)) if pre[k].sphere])
    return [_plan(j.track, c, curves[k], details.pop(0) if c.sphere else None)
            for k, (j, c) in enumerate(zip(jobs, pre))]


def _sphere_details(items: list) -> list[tuple[np.ndarray, np.ndarray]]:
    """(reference, detail) of many rotation plans' regions: each key's rotation from its reference curve, as a
    rotation vector made continuous along the key's own track; all tracks' keys in one batch (row for row the
    same as one track at a time)."""
    if not items:
        return []
    r = [curve[c.idx] for c, curve in items]
    q = np.concatenate([c.values[c.idx] for c, _ in items])
    sizes = np.array([len(c.idx) for c, _ in items])
    logs = rot.quat_log(rot.quat_mul(rot.quat_inverse(np.concatenate(r)), q))
    detail = rot.log_make_continuous_runs(logs, np.concatenate([[0], np.cumsum(sizes)[:-1]]))
    return list(zip(r, np.split(detail, np.cumsum(sizes)[:-1])))


def _controls(track: Track, reference, targeted, sphere: bool, initial: bool, turns) -> SimpleNamespace:
    """Everything of a plan but the reference curve: the region, the factors' controls, the curve's controls."""
    p = track.pose_keys
    times, old = track.times, track.values
    run, is_transition = runs(track)
    moves, _ = moving_runs(track, targeted, initial)
    period = _seam_period(track)
    reference = np.asarray(reference, dtype=np.float64).copy()
    on = targeted[np.flatnonzero(is_transition)]
    seam_ends = None
    if period is not None and moves[0]:
        seam_ends = ((run == 0) | (run == run[-1]), bool(on[0]), bool(on[-1]))
        reference[-1] = reference[0]
    region = targeted | (~is_transition & moves[run[:-1]])
    left, right = segment_of_keys(track)
    in_region = region[left] | region[right]
    in_region[p] = False
    pose_in = np.zeros(len(p), dtype=bool)
    pose_in[:-1] |= region
    pose_in[1:] |= region
    pose_in |= moves[run]
    in_region[p[pose_in]] = True
    fixed = pose_in & ~moves[run]  # anchors: in the region's bounds, never moved
    # Regions are scaled about a smooth reference through the pose keys of the region. On dense motion the
    # reference is also smoothed over a few frames: poses found a few frames apart would otherwise make it step.
    idx = np.flatnonzero(in_region)
    cx, cy = times[p][pose_in], reference[pose_in]
    wrap = period is not None and pose_in[0] and pose_in[-1] and len(cx) > 2
    fx, k = cx, 0  # the factors' controls
    if wrap:  # the curves run on across the seam: the controls of the loop's other end, a period away
        k = min(5, len(cx) - 1)
        fx = cx = np.concatenate([cx[-1 - k:-1] - period, cx, cx[1:k + 1] + period])
        cy = np.concatenate([cy[-1 - k:-1], cy, cy[1:k + 1]])
    values = np.array(as_quaternions(track), dtype=np.float64) if sphere else old  # a copy: plans are kept
    sigma = DENSE_SMOOTHING if track.dense else 0.0
    if turns is not None:
        cx, cy = times[turns[0]], np.asarray(turns[1], dtype=np.float64)
        wrap = period is not None and len(cx) > 2
        if wrap:
            n = min(5, len(cx) - 1)
            cx = np.concatenate([cx[-1 - n:-1] - period, cx, cx[1:n + 1] + period])
            cy = np.concatenate([cy[-1 - n:-1], cy, cy[1:n + 1]])
    is_pose = np.zeros(len(times), dtype=bool)
    is_pose[p] = True
    outside = np.flatnonzero(~in_region & ~is_pose)  # pose keys outside the region do not move
    seg = np.clip(np.searchsorted(p, outside, side="right") - 1, 0, len(p) - 2)
    return SimpleNamespace(
        sphere=sphere, values=values, idx=idx, cx=cx, cy=cy, sigma=sigma, wrap=wrap,
        pose_in=pose_in, fixed=fixed, fx=fx, wrap_k=k, seam_ends=seam_ends, outside=outside, outside_seg=seg,
        closed=period is not None and bool(moves[0]) and bool(np.all(old[p[0]] == old[p[-1]])))


def _plan(track: Track, c: SimpleNamespace, curve: np.ndarray | None, found: tuple | None = None
          ) -> SimpleNamespace:
    """A plan from its controls and (rotation tracks) its reference curve drawn at every key: each key's detail
    about the reference, what the factors leave alone. `found`: the rotation plan's (reference, detail), if made
    already (`_sphere_details`)."""
    idx, values = c.idx, c.values
    if c.sphere and found is not None:
        r, detail = found
    elif c.sphere:
        r = curve[idx]
        # Continuous in time, so a pose more than a half turn from the reference scales smoothly.
        detail = rot.log_make_continuous(rot.quat_log(rot.quat_mul(rot.quat_inverse(r), values[idx])))
    else:
        r = _smoothed(track.times, hermite(c.cx, c.cy, track.times), c.sigma, periodic=c.wrap)[idx]
        detail = values[idx] - r
    return SimpleNamespace(
        sphere=c.sphere, values=values if c.sphere else None, r=r, detail=detail,
        flicker=_flicker(track, idx, detail), idx=idx, pose_in=c.pose_in, fixed=c.fixed, fx=c.fx, wrap_k=c.wrap_k,
        seam_ends=c.seam_ends, outside=c.outside, outside_seg=c.outside_seg, closed=c.closed)



def _scaled(track: Track, plan: SimpleNamespace, pose_factor: np.ndarray, rotate) -> bool:
    """Apply the factors to a plan: the keys of the region scaled about the reference, the keys that follow a
    moved pose eased after it, the hemisphere kept, the handles moved with their keys."""
    p, times, old = track.pose_keys, track.times, track.values
    idx, sphere = plan.idx, plan.sphere
    values = plan.values if sphere else old
    a = key_factors(track, plan, pose_factor)
    new = values.copy()
    scaled = a[:, None] * plan.detail
    if plan.flicker is not None and np.any(a > 1.0):
        scaled += (np.minimum(a, 1.0) - a)[:, None] * plan.flicker
    if sphere:
        new[idx] = rot.quat_match_sign(rot.quat_mul(plan.r, rot.quat_exp(scaled)), values[idx])
        if rotate is not None:
            new[idx] = rot.quat_match_sign(rotate(idx, plan.r, values[idx], a, new[idx]), values[idx])
    else:
        new[idx] = plan.r + scaled
    fixed_keys = p[plan.fixed]
    new[fixed_keys] = values[fixed_keys]
    # Untargeted segments between a moved pose key and an unmoved one follow with an eased displacement.
    pose_moved = np.any(new[p] != values[p], axis=1)
    seg = plan.outside_seg
    follow = pose_moved[seg] | pose_moved[seg + 1]
    outside, seg = plan.outside[follow], seg[follow]
    if len(outside):
        t0, t1 = times[p[seg]], times[p[seg + 1]]
        u = np.clip((times[outside] - t0) / np.maximum(t1 - t0, 1e-12), 0, 1)
        w = u * u * (3 - 2 * u)
        if sphere:
            d0 = rot.quat_mul(new[p[seg]], rot.quat_inverse(values[p[seg]]))
            d1 = rot.quat_mul(new[p[seg + 1]], rot.quat_inverse(values[p[seg + 1]]))
            moved = rot.quat_mul(rot.quat_slerp(d0, d1, w), values[outside])
            new[outside] = rot.quat_match_sign(moved, values[outside])
        else:
            d = new[p] - values[p]
            new[outside] = values[outside] + d[seg] * (1 - w[:, None]) + d[seg + 1] * w[:, None]
    touched = np.any(new != values, axis=1)
    if not touched.any():
        return False
    out = old.copy()
    if sphere and track.dof.channel != "rotation_quaternion":
        out[touched] = rotations_into(track, np.flatnonzero(touched), new[touched])
    elif sphere:
        out[touched] = rot.quat_normalize(new[touched])
    else:
        out[touched] = new[touched]
    sign = np.ones(len(times))
    if sphere and track.dense and track.dof.channel == "rotation_quaternion":
        edited = touched.copy()
        edited[idx] = True  # keys the scaling left as they were (a pose at its own reference) still follow the run
        sign = hemisphere_signs(out, edited)
        out *= sign[:, None]
        touched |= sign < 0
    if plan.closed:  # one pose: the loop's last key is its first, bit for bit
        out[p[-1]] = out[p[0]]
        sign[p[-1]] = sign[p[0]]
    # Handles keep their offsets, scaled inside the region; untouched keys keep every bit.
    factor = np.ones(len(times))
    factor[idx] = a
    track.writable("handle_left", "handle_right")
    for h in (track.handle_left, track.handle_right):
        h[touched, :, 1] = out[touched] + (factor * sign)[touched, None] * (h[touched, :, 1] - old[touched])
    track.values = out
    return True


def hemisphere_signs(q: np.ndarray, touched: np.ndarray) -> np.ndarray:
    """(n,) +1 or -1 per key: flipping the touched keys by these keeps each run of touched keys in the hemisphere of
    the key before it (the run's first key: of the untouched key before it, if any). Untouched keys keep their sign."""
    flip = np.zeros(len(q), dtype=bool)
    flip[1:] = np.sum(q[1:] * q[:-1], axis=1) < 0
    flip &= touched
    starts = touched & ~np.concatenate([[False], touched[:-1]])
    parity = np.cumsum(flip)
    run_base = np.maximum.accumulate(np.where(starts, parity - flip, 0))  # flips before each run's first key
    sign = np.where(touched & ((parity - run_base) % 2 == 1), -1.0, 1.0)
    return sign
