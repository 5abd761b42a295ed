# SPDX-License-Identifier: GPL-3.0-or-later
"""Scaling motion about a reference: what amplitude and shoulder extent share.

Every pose key gets a reference value (the inter-pose average, the rest pose, the arms-down pose) and a factor.
Keys inside the targeted transitions (and the holds that follow them) are scaled about a smooth reference curve
through those references: `v' = r(t) + a(t) (v - r(t))`, on the sphere `q' = r exp(a log(r^-1 q))`. At a pose key
that is exactly the paper's rule; between pose keys (dense motion, handles) the detail scales with the factor and,
because r(t) is smooth, no jitter is added. Keys of untargeted transitions next to a moved pose follow it with an
eased displacement; keys farther away are not touched at all (bit for bit).
"""

from __future__ import annotations

import numpy as np

from .. import rotations as rot
from ..tracks import Track
from ._common import as_quaternions, rotations_into, runs, segment_of_keys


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


def run_endpoints(track: Track, targeted: np.ndarray, factor: np.ndarray, merge_holds: bool = True
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Per run (a pose with its holds): is it an end of a targeted transition, and the mean factor of those."""
    run, is_transition = runs(track, merge_holds)
    seg_ids = np.flatnonzero(is_transition)
    n_runs = run[-1] + 1
    total, count = np.zeros(n_runs), np.zeros(n_runs)
    for k, s in enumerate(seg_ids):
        if targeted[s]:
            for r in (k, k + 1):
                total[r] += factor[s]
                count[r] += 1
    return count > 0, np.where(count > 0, total / np.maximum(count, 1), 1.0)


def region_of(track: Track, targeted: np.ndarray) -> np.ndarray:
    """Targeted transitions plus the holds of the poses they start or end (a held pose moves with its pose)."""
    run, is_transition = runs(track)
    touched, _ = run_endpoints(track, targeted, np.ones(len(targeted)))
    return targeted | (~is_transition & touched[run[:-1]])


def scale_about(track: Track, reference: np.ndarray, pose_factor: np.ndarray, targeted: np.ndarray,
                sphere: bool) -> bool:
    """Scale the track about per-pose-key `reference` values (in the track's units, or quaternions if `sphere`)
    by per-pose-key factors, within the targeted segments. Returns True if any key changed."""
    p = track.pose_keys
    if len(p) < 2 or not targeted.any():
        return False
    times, old = track.times, track.values
    region = region_of(track, targeted)
    left, right = segment_of_keys(track)
    in_region = region[left] | region[right]
    in_region[p] = False
    pose_in = np.zeros(len(p), dtype=bool)
    pose_in[:-1] |= region
    pose_in[1:] |= region
    in_region[p[pose_in]] = True
    # Regions are scaled about a smooth reference through the pose keys of the region.
    idx = np.flatnonzero(in_region)
    a = np.interp(times[idx], times[p][pose_in], pose_factor[pose_in])
    values = as_quaternions(track) if sphere else old
    new = values.copy()
    if sphere:
        ref_q = rot.quat_normalize(reference[pose_in])
        base = ref_q[0]
        logs = rot.quat_log(rot.quat_mul(rot.quat_inverse(np.broadcast_to(base, ref_q.shape)), ref_q))
        r = rot.quat_mul(np.broadcast_to(base, (len(idx), 4)), rot.quat_exp(hermite(times[p][pose_in], logs,
                                                                                    times[idx])))
        # Continuous in time, so a pose more than a half turn from the reference scales smoothly.
        detail = rot.log_make_continuous(rot.quat_log(rot.quat_mul(rot.quat_inverse(r), values[idx])))
        new[idx] = rot.quat_match_sign(rot.quat_mul(r, rot.quat_exp(a[:, None] * detail)), values[idx])
    else:
        r = hermite(times[p][pose_in], reference[pose_in], times[idx])
        new[idx] = r + a[:, None] * (values[idx] - r)
    # Untargeted segments between a moved pose key and an unmoved one follow with an eased displacement.
    pose_moved = np.any(new[p] != values[p], axis=1)
    is_pose = np.zeros(len(times), dtype=bool)
    is_pose[p] = True
    outside = np.flatnonzero(~in_region & ~is_pose)  # pose keys outside the region do not move
    seg = np.clip(np.searchsorted(p, outside, side="right") - 1, 0, len(p) - 2)
    follow = pose_moved[seg] | pose_moved[seg + 1]
    outside, seg = outside[follow], seg[follow]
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
    # Handles keep their offsets, scaled inside the region; untouched keys keep every bit.
    factor = np.ones(len(times))
    factor[idx] = a
    for h in (track.handle_left, track.handle_right):
        h[touched, :, 1] = out[touched] + factor[touched, None] * (h[touched, :, 1] - old[touched])
    track.values = out
    return True
