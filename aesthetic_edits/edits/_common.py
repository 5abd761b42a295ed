# SPDX-License-Identifier: GPL-3.0-or-later
"""What the edits share: moving key poses in value (`reshape`) and in time (`retime`), carrying the keys between
key poses (the in-between detail of dense motion, Bezier handles) along, and never touching keys an edit does not
reach, so untargeted keys stay bit-identical."""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ..hierarchy import Action, Target
from ..tracks import CONSTANT, Track

MIN_SPACING = 0.1  # frames: the closest a hold is squeezed; Blender merges keys that share a frame


def targeted(action: Action, target: Target) -> list[tuple[int, np.ndarray]]:
    """(track index, segment mask) for every track the target reaches at least one transition of."""
    if not target.matches_action(action.name):
        return []
    return [(i, m) for i, m in enumerate(target.segment_masks(action)) if m.any()]


def segment_of_keys(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """For every key, the segment (between pose keys) its left and right side lie in."""
    p = track.pose_keys
    keys = np.arange(len(track.times))
    last = max(len(p) - 2, 0)
    left = np.clip(np.searchsorted(p, keys, side="left") - 1, 0, last)
    right = np.clip(np.searchsorted(p, keys, side="right") - 1, 0, last)
    return left, right


def runs(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Pose keys joined by holds form runs; returns the run of each pose key and whether each segment is a
    transition (so transition k joins run k-1 to run k, counting only transitions)."""
    is_transition = track.segment_pose >= 0
    run = np.concatenate([[0], np.cumsum(is_transition)])
    return run, is_transition


def as_quaternions(track: Track, values: np.ndarray | None = None) -> np.ndarray:
    values = track.values if values is None else values
    return rot.quat_from_rotation_mode(values, track.dof.rotation_mode)


def from_quaternions(track: Track, q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Back to the track's rotation mode, continuous with (closest to) the reference values."""
    if track.dof.rotation_mode == "QUATERNION":
        return rot.quat_match_sign(rot.quat_normalize(q), reference)
    return rot.quat_to_rotation_mode(q, track.dof.rotation_mode, compat=reference)


def reshape(track: Track, new_pose_values: np.ndarray, factor: np.ndarray, sphere: bool) -> bool:
    """Move the pose keys to `new_pose_values` and carry every other key along.

    Keys between two pose keys follow the straight blend between the new poses, plus their own detail (their offset
    from the old blend) scaled by the segment's `factor`; handles keep their offsets scaled the same way. On the
    sphere the blend is a slerp and the detail a rotation. Segments whose ends did not move and whose factor is 1
    keep their keys bit for bit. Returns True if anything changed.
    """
    p = track.pose_keys
    old = track.values
    pose_old = old[p]
    if sphere and track.dof.channel != "rotation_quaternion":
        ref_q = as_quaternions(track)
        new_q = reshape_quaternions(ref_q, p, track.times, as_quaternions(track, new_pose_values), factor)
        new = from_quaternions(track, new_q, old)
    elif sphere:
        new = reshape_quaternions(old, p, track.times, new_pose_values, factor)
        new = rot.quat_match_sign(new, old)
    else:
        new = _reshape_linear(old, p, track.times, new_pose_values, factor)
    moved_pose = np.any(new_pose_values != pose_old, axis=1)
    steady = ~(moved_pose[:-1] | moved_pose[1:]) & (factor == 1.0)
    left, right = segment_of_keys(track)
    keep = steady[left] & steady[right]
    keep[p] = ~moved_pose
    new[keep] = old[keep]
    new[p[~moved_pose]] = old[p[~moved_pose]]
    if np.array_equal(new, old):
        return False
    delta_left = factor[left][:, None]
    delta_right = factor[right][:, None]
    hl = track.handle_left[:, :, 1] - old
    hr = track.handle_right[:, :, 1] - old
    track.handle_left[:, :, 1] = np.where(keep[:, None], track.handle_left[:, :, 1], new + delta_left * hl)
    track.handle_right[:, :, 1] = np.where(keep[:, None], track.handle_right[:, :, 1], new + delta_right * hr)
    track.values = new
    return True


def _blend_weights(p: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = len(times)
    seg = np.clip(np.searchsorted(p, np.arange(n), side="right") - 1, 0, max(len(p) - 2, 0))
    if len(p) < 2:
        return seg, np.zeros(n)
    t0, t1 = times[p[seg]], times[p[seg + 1]]
    w = np.where(t1 > t0, (times - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0)
    return seg, np.clip(w, 0.0, 1.0)


def _reshape_linear(values: np.ndarray, p: np.ndarray, times: np.ndarray, new_pose: np.ndarray,
                    factor: np.ndarray) -> np.ndarray:
    if len(p) < 2:
        return new_pose[:1].repeat(len(values), axis=0) if len(p) else values.copy()
    seg, w = _blend_weights(p, times)
    w = w[:, None]
    old_line = values[p[seg]] * (1 - w) + values[p[seg + 1]] * w
    new_line = new_pose[seg] * (1 - w) + new_pose[seg + 1] * w
    out = new_line + factor[seg][:, None] * (values - old_line)
    out[p] = new_pose
    return out


def reshape_quaternions(q: np.ndarray, p: np.ndarray, times: np.ndarray, new_pose: np.ndarray,
                        factor: np.ndarray) -> np.ndarray:
    """`reshape` for unit quaternions: blends are slerps, detail is the rotation away from the old blend."""
    q = rot.quat_normalize(q)
    new_pose = rot.quat_normalize(new_pose)
    if len(p) < 2:
        return np.broadcast_to(new_pose[:1], q.shape).copy() if len(p) else q.copy()
    seg, w = _blend_weights(p, times)
    old_line = rot.quat_slerp(q[p[seg]], q[p[seg + 1]], w)
    new_line = rot.quat_slerp(new_pose[seg], new_pose[seg + 1], w)
    detail = rot.quat_log(rot.quat_mul(rot.quat_inverse(old_line), q))
    out = rot.quat_mul(new_line, rot.quat_exp(factor[seg][:, None] * detail))
    out[p] = new_pose
    return rot.quat_normalize(out)


def clamp_to_limits(track: Track, limit, before: np.ndarray) -> int:
    """Keep edited rotations inside the rig's joint limits (never pulling a key that was already outside further
    in than where it was). Returns how many keys were clamped."""
    if limit is None or not track.dof.is_rotation:
        return 0
    lo = np.where(limit.use, limit.minimum, -np.inf)
    hi = np.where(limit.use, limit.maximum, np.inf)
    as_euler = track.dof.rotation_mode == limit.order
    if as_euler:
        e_new, e_old = track.values, before
    else:
        e_old = rot.euler_from_quat(as_quaternions(track, before), limit.order)
        e_new = rot.euler_from_quat(as_quaternions(track), limit.order, compat=e_old)
    lo_k = np.minimum(lo, e_old)
    hi_k = np.maximum(hi, e_old)
    clamped = np.clip(e_new, lo_k, hi_k)
    bad = np.any(clamped != e_new, axis=1)
    if not bad.any():
        return 0
    if as_euler:
        track.values = np.where(bad[:, None], clamped, track.values)
    else:
        q = rot.quat_from_euler(clamped[bad], limit.order)
        track.values[bad] = from_quaternions(track, q, track.values[bad])
    return int(bad.sum())


def retime(track: Track, delay: np.ndarray) -> bool:
    """Shift each transition's start by `delay` frames (per segment; holds are ignored), keeping its shape and
    duration. A following hold absorbs the delay; when it cannot, later keys of the DOF move later. Keys are never
    reordered, dropped or put on one frame; a key shared by two transitions that now start apart is split into two
    (the first ends its transition, the copy starts the next, with a constant hold between). Returns True if
    anything moved."""
    segp = track.segment_pose
    trans = np.flatnonzero(segp >= 0)
    if len(trans) == 0 or not np.any(delay[trans] != 0):
        return False
    p = track.pose_keys
    t = track.times
    start_key, end_key = p[trans], p[trans + 1]
    s, f = t[start_key], t[end_key]
    dur = f - s
    intervals = start_key[1:] - end_key[:-1]  # key intervals inside each hold between transitions (0: shared key)
    step = dur[:-1] + intervals * MIN_SPACING
    offset = np.concatenate([[0.0], np.cumsum(step)])
    wanted = s + delay[trans]
    if start_key[0] > 0:
        wanted[0] = max(wanted[0], t[0] + start_key[0] * MIN_SPACING)
    x = np.maximum.accumulate(wanted - offset) + offset  # each start as wanted, but never before the last end
    shift = x - s

    new_t = t.copy()
    scale = np.ones(len(t))
    for e in reversed(range(len(trans))):  # a key shared with the transition before keeps that one's shift
        new_t[start_key[e]:end_key[e] + 1] = t[start_key[e]:end_key[e] + 1] + shift[e]
    # Holds are squeezed or stretched linearly between the moved ends: (first key, last key, new times of both,
    # whether the last key moves with the hold or is the start of a transition that already moved).
    n = len(t)
    holds = []
    if start_key[0] > 0:
        holds.append((0, start_key[0], t[0], x[0], False))
    for e in range(len(trans) - 1):
        if start_key[e + 1] > end_key[e]:
            holds.append((end_key[e], start_key[e + 1], f[e] + shift[e], x[e + 1], False))
    last = end_key[-1]
    if last < n - 1:
        holds.append((last, n - 1, f[-1] + shift[-1], max(t[-1], f[-1] + shift[-1] + (n - 1 - last) * MIN_SPACING),
                      True))
    for a, b, ta, tb, tail in holds:
        span = t[b] - t[a]
        sigma = (tb - ta) / span if span > 0 else 1.0
        inner = np.arange(a + 1, b + 1 if tail else b)
        new_t[inner] = ta + (t[inner] - t[a]) * sigma
        scale[inner] = sigma
    moved = new_t - t
    for h in (track.handle_left, track.handle_right):
        h[:, :, 0] = new_t[:, None] + scale[:, None] * (h[:, :, 0] - t[:, None])
    track.times = new_t
    # Shared keys whose two transitions now start apart become two keys with a constant hold between them.
    shared = np.flatnonzero((intervals == 0) & (shift[1:] > shift[:-1] + 1e-9))
    if len(shared):
        keys = end_key[:-1][shared]
        copies = track.insert_keys(keys, s[1:][shared] + shift[1:][shared])
        originals = copies - 1
        track.interpolation[originals] = CONSTANT
    track._check()
    return bool(np.any(moved != 0) or len(shared))
