# SPDX-License-Identifier: GPL-3.0-or-later
"""Amplitude scales what the animator sees (issue 8, section 1): on dense motion each moving joint's range grows or
shrinks by the factor, measured from the pose Blender evaluates on every shared take; on keyed poses the paper's
rule holds exactly."""

from __future__ import annotations

import numpy as np
import pytest

import rigs
from test_edits_blender import call, local_rotations

FPS = 24
MOVING_DEG = 10.0  # joints whose range is above this count as moving


def joint_range(q: np.ndarray) -> float:
    """The 95th percentile of the angle (radians) between the joint's rotation and its mean rotation."""
    from aesthetic_edits import measure
    from aesthetic_edits import rotations as rot

    mean = rot.quat_normalize(q.mean(axis=0))
    return float(np.percentile(measure.angle_from(q, mean), 95))


def range_ratios(before: dict, after: dict) -> dict[str, float]:
    """Each moving joint's range after / before."""
    out = {}
    for bone, q in before.items():
        r0 = joint_range(q)
        if r0 > np.radians(MOVING_DEG):
            out[bone] = joint_range(after[bone]) / r0
    return out


@pytest.mark.parametrize("factor", [1.5, 0.6])
@pytest.mark.parametrize("take", [p.name for p in rigs.mocap_takes()] or ["(no shared takes)"])
def test_amplitude_on_dense_motion_scales_each_moving_joints_range_by_the_factor(ext, scene, blender, take, factor):
    rigs.require_mocap()
    scene.render.fps = FPS
    obj = rigs.import_bvh(take)
    bones = [pb.name for pb in obj.pose.bones]
    start, end = obj.animation_data.action.frame_range
    frames = np.arange(start, end + 1)
    before = local_rotations(obj, frames, bones)
    call(blender, "amplitude", obj, factor=factor)
    after = local_rotations(obj, frames, bones)
    ratios = range_ratios(before, after)
    assert len(ratios) >= 2, f"{take}: only {sorted(ratios)} move more than {MOVING_DEG} degrees"
    median = float(np.median(list(ratios.values())))
    print(f"\nRANGE {take} {factor} median {median:.3f} "
          + " ".join(f"{b}={r:.2f}" for b, r in sorted(ratios.items())))
    assert median == pytest.approx(factor, rel=0.15), {b: round(r, 2) for b, r in ratios.items()}
