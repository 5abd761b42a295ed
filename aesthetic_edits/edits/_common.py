# SPDX-License-Identifier: GPL-3.0-or-later
"""What the edits share: finding what a target reaches, rotation-mode conversions, joint limits, and moving
transitions in time (`retime`, for succession) while never touching keys an edit does not reach, so untargeted keys
stay bit-identical. Scaling in value lives in `_scale`."""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ..hierarchy import Action, Target
from ..tracks import CONSTANT, EULER_ORDERS, Track

MIN_SPACING = 0.1  # frames: the closest a hold is squeezed; Blender merges keys that share a frame


def targeted(action: Action, target: Target) -> list[tuple[int, np.ndarray]]:
    """(track index, segment mask) for every track the target reaches at least one transition of."""
    if not target.matches_action(action.name):
        return []
    return [(i, m) for i, m in enumerate(target.segment_masks(action)) if m.any()]


def first_key_moves(action: Action, target: Target) -> bool:
    """May an edit move a DOF's first key, its state before any transition ends (which is no pose)?

    Targets above pose level (the whole action, a cycle, a repetition) that reach the action's first pose do: that
    state is where the first pose's transitions start, and amplitude scales it with them as the paper does. A pose
    or element target never does: it edits its own transitions' end values and holds only."""
    if target.pose is not None or not action.poses:
        return False
    return bool(target.pose_mask(action)[0])


def segment_of_keys(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """For every key, the segment (between pose keys) its left and right side lie in."""
    p = track.pose_keys
    keys = np.arange(len(track.times))
    last = max(len(p) - 2, 0)
    left = np.clip(np.searchsorted(p, keys, side="left") - 1, 0, last)
    right = np.clip(np.searchsorted(p, keys, side="right") - 1, 0, last)
    return left, right


def runs(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Pose keys joined by holds form runs (a pose and its holds); returns the run of each pose key and whether each
    segment is a transition (transition k joins run k to run k+1, counting only transitions)."""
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


def rotations_into(track: Track, rows: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Track values for `rows` (sorted key indices) rotated to `q`, in the track's rotation mode.

    An Euler curve must stay continuous key to key: each run of edited keys starts closest to the unedited key
    before it (or to its own old value at the start of the track) and then follows itself, so a large edit never
    jumps to the other Euler solution half way. Quaternion signs follow the keys' old signs.
    """
    rows = np.asarray(rows)
    out = from_quaternions(track, q, track.values[rows])
    if track.dof.rotation_mode not in EULER_ORDERS or len(rows) == 0:
        return out
    breaks = np.flatnonzero(np.diff(rows) > 1) + 1
    for run in np.split(np.arange(len(rows)), breaks):
        first = rows[run[0]]
        anchor = track.values[first - 1] if first > 0 else out[run[0]]
        seq = rot.euler_make_continuous(np.vstack([anchor, out[run]]), track.dof.rotation_mode)
        out[run] = seq[1:]
    return out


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
        track.writable("values")
        track.values[bad] = rotations_into(track, np.flatnonzero(bad), q)
    return int(bad.sum())


def retime(track: Track, delay: np.ndarray, end_limit: float | None = None, outcome: dict | None = None) -> bool:
    """Shift each transition's start by `delay` frames (per segment; holds are ignored), keeping its shape and
    duration. A following hold absorbs the delay; when it cannot, later keys of the DOF move later. Keys are never
    reordered, dropped or put on one frame; a key shared by two transitions that now start apart is split into two
    (the first ends its transition, the copy starts the next, with a constant hold between). Returns True if
    anything moved.

    With `end_limit` (a loop's end) no key moves past that frame: delays are cut short where they would, and
    `outcome["limited"]` says by how many frames at most."""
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
    if end_limit is not None:
        tail = (len(t) - 1 - end_key[-1]) * MIN_SPACING
        latest = np.maximum(end_limit - tail - dur[-1] - offset[-1] + offset, s)
        capped = np.minimum(x, latest)
        if outcome is not None:
            outcome["limited"] = float(np.max(x - capped))
        x = capped
    shift = x - s

    new_t = t.copy()
    scale = np.ones(len(t))
    # Each transition's keys move with it; a key shared with the transition before keeps that one's shift.
    lengths = end_key - start_key + 1
    owner = np.repeat(np.arange(len(trans)), lengths)
    keys = np.repeat(start_key - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths) + np.arange(len(owner))
    first = np.ones(len(keys), dtype=bool)
    first[1:] = keys[1:] != keys[:-1]  # (a shared key appears twice in a row: its first owner is the earlier one)
    keys, owner = keys[first], owner[first]
    new_t[keys] = t[keys] + shift[owner]
    # Holds are squeezed or stretched linearly between the moved ends: (first key, last key, new times of both,
    # whether the last key moves with the hold or is the start of a transition that already moved).
    n = len(t)
    between = np.flatnonzero(start_key[1:] > end_key[:-1])
    lead = int(start_key[0] > 0)
    a = [np.zeros(lead, dtype=np.int64), end_key[between]]
    b = [start_key[:lead], start_key[between + 1]]
    ta = [t[:lead], f[between] + shift[between]]
    tb = [x[:lead], x[between + 1]]
    tail = [np.zeros(lead + len(between), dtype=bool)]
    last = end_key[-1]
    if last < n - 1:
        a.append(np.array([last]))
        b.append(np.array([n - 1]))
        ta.append(np.array([f[-1] + shift[-1]]))
        tb.append(np.array([max(t[-1], f[-1] + shift[-1] + (n - 1 - last) * MIN_SPACING)]))
        tail.append(np.ones(1, dtype=bool))
    a, b, ta, tb, tail = (np.concatenate(v) for v in (a, b, ta, tb, tail))
    if len(a):
        span = t[b] - t[a]
        sigma = np.where(span > 0, (tb - ta) / np.where(span > 0, span, 1.0), 1.0)
        count = np.maximum(b - a - 1 + tail, 0)  # the keys strictly inside (and a tail hold's last key)
        hold = np.repeat(np.arange(len(a)), count)
        inner = np.repeat(a + 1 - np.concatenate([[0], np.cumsum(count)[:-1]]), count) + np.arange(len(hold))
        new_t[inner] = ta[hold] + (t[inner] - t[a][hold]) * sigma[hold]
        scale[inner] = sigma[hold]
    moved = new_t - t
    track.writable("handle_left", "handle_right")
    for h in (track.handle_left, track.handle_right):
        h[:, :, 0] = new_t[:, None] + scale[:, None] * (h[:, :, 0] - t[:, None])
    track.times = new_t
    # Shared keys whose two transitions now start apart become two keys with a constant hold between them.
    shared = np.flatnonzero((intervals == 0) & (shift[1:] > shift[:-1] + 1e-9))
    if len(shared):
        keys = end_key[:-1][shared]
        copies = track.insert_keys(keys, s[1:][shared] + shift[1:][shared])
        originals = copies - 1
        track.writable("interpolation")
        track.interpolation[originals] = CONSTANT
    if track.dof.channel == "rotation_quaternion":
        make_sign_continuous(track)
    track._check()
    return bool(np.any(moved != 0) or len(shared))


def make_sign_continuous(track: Track) -> None:
    """Flip quaternion keys (and their handles) so neighbours share a hemisphere.

    Blender interpolates quaternion F-curves component by component: between a key and a sign-flipped neighbour
    (the same rotation, common in motion capture) it passes near zero and the bone whips around. Sampled on the
    original frames that never shows; once a succession moves keys between frames it would.
    """
    q = track.values
    flips = np.concatenate([[False], np.sum(q[1:] * q[:-1], axis=1) < 0])
    sign = np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)
    if np.all(sign > 0):
        return
    track.values = q * sign[:, None]
    track.writable("handle_left", "handle_right")
    for h in (track.handle_left, track.handle_right):
        h[:, :, 1] *= sign[:, None]
