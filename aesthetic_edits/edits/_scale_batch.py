# SPDX-License-Identifier: GPL-3.0-or-later
"""The factors of many scale plans applied at once: `_scale._scaled` for every quaternion track of an edit, on their
keys concatenated (each track a run of rows), so the rotations are a handful of numpy calls per edit, not per joint.

Each step is the one `_scaled` takes, row for row, so every key comes out as it would one track at a time: the
regions scaled about their references, the keys next to a moved pose eased after it, the dense tracks' hemispheres
kept (runs found within each track), a closed loop's last key its first, and the handles moved with their keys.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from .. import rotations as rot


def key_factors(track, plan, pose_factor: np.ndarray) -> np.ndarray:
    """(len(plan.idx),) the factor at each key of the plan's region, from the per-pose-key factors."""
    pose_factor = np.asarray(pose_factor, dtype=np.float64).copy()
    if plan.seam_ends is not None:
        ends_at, first_on, last_on = plan.seam_ends
        ends = ([pose_factor[0]] if first_on else []) + ([pose_factor[-1]] if last_on else [])
        pose_factor[ends_at] = float(np.mean(ends)) if ends else 1.0
    pose_factor[plan.fixed] = 1.0
    cf = pose_factor[plan.pose_in]
    if plan.wrap_k:
        k = plan.wrap_k
        cf = np.concatenate([cf[-1 - k:-1], cf, cf[1:k + 1]])
    return np.interp(track.times[plan.idx], plan.fx, cf)


def _cat(parts: list, width: tuple = ()) -> np.ndarray:
    parts = [p for p in parts if len(p)]
    return np.concatenate(parts) if parts else np.zeros((0,) + width)


def layout(items: list) -> SimpleNamespace:
    """What `scaled_quaternion_tracks` needs of (track, plan) pairs besides the factors, the tracks' keys
    concatenated: it depends only on the plans and the keys they were made from (the session memo keeps it)."""
    sizes = np.array([len(track.times) for track, _ in items])
    off = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    parts: dict[str, list] = {name: [] for name in ("idx", "detail", "ref", "pose", "fixed", "outside", "seg0",
                                                    "seg1", "dense")}
    flicker, closed = [], []
    for (track, plan), o in zip(items, off):
        p = track.pose_keys
        parts["idx"].append(plan.idx + o)
        parts["detail"].append(plan.detail)
        parts["ref"].append(plan.r)
        parts["pose"].append(p + o)
        parts["fixed"].append(p[plan.fixed] + o)
        parts["outside"].append(plan.outside + o)
        parts["seg0"].append(p[plan.outside_seg] + o)
        parts["seg1"].append(p[plan.outside_seg + 1] + o)
        parts["dense"].append(np.full(len(track.times), bool(track.dense)))
        flicker.append(plan.flicker if plan.flicker is not None else np.zeros((len(plan.idx), 3)))
        if plan.closed:
            closed.append((int(p[0] + o), int(p[-1] + o)))
    out = SimpleNamespace(
        sizes=sizes, off=off, closed=tuple(closed),
        starts=np.concatenate([[0], np.cumsum([len(plan.idx) for _, plan in items])]).astype(np.int64),
        has_flicker=np.array([plan.flicker is not None for _, plan in items]), flicker=_cat(flicker, (3,)),
        values=np.concatenate([plan.values for _, plan in items]),  # the tracks' rotations as quaternions
        old=np.concatenate([track.values for track, _ in items]),
        times=np.concatenate([track.times for track, _ in items]))
    for name, chunks in parts.items():
        width = (3,) if name == "detail" else (4,) if name == "ref" else ()
        array = _cat(chunks, width)
        setattr(out, name, array if width or name == "dense" else array.astype(np.int64))
    out.any_dense = bool(out.dense.any())
    return out


def scaled_quaternion_tracks(items: list, plan_layout: SimpleNamespace | None = None) -> list[bool]:
    """`_scaled` for each (track, plan, pose_factor) of quaternion tracks (`rotation_quaternion`, sphere plans, no
    `rotate`), all at once, with their `layout` (made here if not given). Returns, per item, whether its track
    changed."""
    L = plan_layout if plan_layout is not None else layout([(track, plan) for track, plan, _ in items])
    n, off, sizes, idx, values, old, times = len(L.old), L.off, L.sizes, L.idx, L.values, L.old, L.times
    a = _cat([key_factors(track, plan, pose_factor) for track, plan, pose_factor in items])
    scaled = a[:, None] * L.detail
    # Above 1 the flicker is not amplified (`_flicker`): on the tracks with one, wherever any factor exceeds 1.
    counts = np.diff(L.starts)
    over = np.bincount(np.repeat(np.arange(len(counts)), counts), weights=a > 1.0, minlength=len(counts)) > 0
    flicked = np.flatnonzero(over & L.has_flicker)
    for k in flicked:
        rows = slice(L.starts[k], L.starts[k + 1])
        scaled[rows] += (np.minimum(a[rows], 1.0) - a[rows])[:, None] * L.flicker[rows]
    new = values.copy()
    new[idx] = rot.quat_match_sign(rot.quat_mul(L.ref, rot.quat_exp(scaled)), values[idx])
    new[L.fixed] = values[L.fixed]
    # Untargeted segments between a moved pose key and an unmoved one follow with an eased displacement.
    pose = L.pose
    pose_moved = np.zeros(n, dtype=bool)
    pose_moved[pose] = np.any(new[pose] != values[pose], axis=1)
    follow = pose_moved[L.seg0] | pose_moved[L.seg1]
    outside, seg0, seg1 = L.outside[follow], L.seg0[follow], L.seg1[follow]
    if len(outside):
        t0, t1 = times[seg0], times[seg1]
        u = np.clip((times[outside] - t0) / np.maximum(t1 - t0, 1e-12), 0, 1)
        w = u * u * (3 - 2 * u)
        d0 = rot.quat_mul(new[seg0], rot.quat_inverse(values[seg0]))
        d1 = rot.quat_mul(new[seg1], rot.quat_inverse(values[seg1]))
        moved = rot.quat_mul(rot.quat_slerp(d0, d1, w), values[outside])
        new[outside] = rot.quat_match_sign(moved, values[outside])
    touched = np.any(new != values, axis=1)
    changed = np.logical_or.reduceat(touched, off) if n else np.zeros(0, dtype=bool)
    every = bool(touched.all())  # (the usual case: whole arrays instead of selections, the same arithmetic)
    if every:
        out = rot.quat_normalize(new)
    else:
        out = old.copy()
        out[touched] = rot.quat_normalize(new[touched])
    sign = np.ones(n)
    if L.any_dense:
        edited = touched.copy()
        edited[idx] = True  # keys the scaling left as they were (a pose at its own reference) still follow the run
        sign = _hemisphere_signs(out, edited & L.dense, off)
        out *= sign[:, None]
        touched |= sign < 0
    for first, last in L.closed:  # one pose: the loop's last key is its first, bit for bit
        out[last] = out[first]
        sign[last] = sign[first]
    # Handles keep their offsets, scaled inside the region; untouched keys keep every bit.
    factor = np.ones(n)
    factor[idx] = a
    every = every or bool(touched.all())
    scale = (factor * sign)[:, None] if every else (factor * sign)[touched, None]
    for name in ("handle_left", "handle_right"):
        h = np.concatenate([getattr(track, name) for track, _, _ in items])
        if every:
            h[:, :, 1] = out + scale * (h[:, :, 1] - old)
        else:
            h[touched, :, 1] = out[touched] + scale * (h[touched, :, 1] - old[touched])
        for (track, _, _), o, size, moved in zip(items, off, sizes, changed):
            if moved:
                setattr(track, name, h[o:o + size])
    for (track, _, _), o, size, moved in zip(items, off, sizes, changed):
        if moved:
            track.values = out[o:o + size]
    return [bool(c) for c in changed]


def _hemisphere_signs(q: np.ndarray, touched: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """`_scale.hemisphere_signs` of each track (rows from each of `starts` to the next), all at once."""
    first = np.zeros(len(q), dtype=bool)
    first[starts] = True
    flip = np.zeros(len(q), dtype=bool)
    flip[1:] = np.sum(q[1:] * q[:-1], axis=1) < 0
    flip &= touched & ~first
    before = np.concatenate([[False], touched[:-1]]) & ~first
    run_start = touched & ~before
    parity = np.cumsum(flip)
    run_base = np.maximum.accumulate(np.where(run_start, parity - flip, 0))  # flips before each run's first key
    return np.where(touched & ((parity - run_base) % 2 == 1), -1.0, 1.0)
