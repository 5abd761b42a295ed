# SPDX-License-Identifier: GPL-3.0-or-later
"""Key Pose Tolerance means what the README says: poses are added until a blend between them follows every joint
within the tolerance. Measured here independently of the engine, with Blender's own quaternions (mathutils): the
rotation angle between each joint's rotation at each key and the blend between the key poses around it."""

from __future__ import annotations

import numpy as np
import pytest

import rigs

TOLERANCES = (10.0, 4.0, 2.0, 0.5)
TAKES = ("bandai_bye_normal_001.bvh", "bandai_bow_normal_001.bvh", "cmu_12_01_walk.bvh",
         "mixamo_like_gesture.bvh")


def turn(q1, q2) -> float:
    """Radians between two rotations (mathutils' angle of q1^-1 q2 runs to 2 pi for q and -q)."""
    angle = q1.rotation_difference(q2).angle
    return min(angle, 2.0 * np.pi - angle)


def blend_deviation(action) -> float:
    """Degrees: the largest angle between a joint's rotation and the blend at that key, over every rotation track.

    The blend moves each joint from its rotation at one key pose to its rotation at the next along the shortest arc,
    with the joint's own timing (it may speed up and slow down, never turn back): at each key it is the point of the
    arc the joint has come nearest to, or the farthest point reached before if the joint has since turned back."""
    from mathutils import Quaternion

    from aesthetic_edits import rotations as rot

    worst = 0.0
    for track in action.tracks:
        if not (track.dof.is_rotation and track.dof.is_whole_rotation):
            continue
        q = rot.quat_normalize(rot.quat_from_rotation_mode(track.values, track.dof.rotation_mode))
        p = track.pose_keys
        for a, b in zip(p[:-1], p[1:]):
            if b - a < 2:
                continue
            qa, qb = Quaternion(q[a]), Quaternion(q[b])
            if qa.dot(qb) < 0:
                qb.negate()
            arc = turn(qa, qb)
            reached = 0.0
            for k in range(a + 1, b):
                qk = Quaternion(q[k])
                if arc < 1e-9:
                    blend = qa
                else:  # where the joint is along the arc: the arc point nearest to it (sampled finely)
                    ts = np.linspace(0.0, 1.0, 401)
                    angles = [turn(qk, qa.slerp(qb, t)) for t in ts]
                    reached = max(reached, float(ts[int(np.argmin(angles))]))
                    blend = qa.slerp(qb, reached)
                worst = max(worst, np.degrees(turn(qk, blend)))
    return worst


@pytest.mark.parametrize("take", TAKES)
def test_found_key_poses_follow_every_joint_within_the_tolerance(ext, scene, blender, take):
    obj = rigs.import_bvh(take)
    fa, ae = ext.operators.fcurve_adapter, ext.aesthetic_edits
    mapping = fa.read(obj)
    counts = []
    for tolerance in TOLERANCES:
        action = ae.build_action("take", mapping.representation, mapping.markers, key_poses="DETECT",
                                 tolerance=np.radians(tolerance))
        deviation = blend_deviation(action)
        # The fine sampling of the arc in the measure is good to about 0.2 degrees on the longest arcs.
        assert deviation <= tolerance + 0.2, f"{take} at {tolerance} deg: the blend strays {deviation:.2f} deg"
        counts.append(len(action.poses))
    assert counts == sorted(counts), f"{take}: poses at {TOLERANCES} deg: {counts}"
    assert counts[-1] > counts[0], f"{take}: a smaller tolerance finds no more poses: {counts}"


def test_find_key_poses_on_sparse_keys_honours_the_tolerance(ext, scene, blender):
    import blendutil as bu

    obj = bu.make_rig("Sparse")
    bu.new_action(obj, "Sway")
    frames = np.arange(1.0, 42.0, 4.0)  # 11 keys, an animator's spacing
    swing = 35.0 * np.sin(np.linspace(0, 2.2 * np.pi, len(frames))) + 6.0 * np.cos(np.arange(len(frames)))
    bu.key_bone(obj, "spine", frames, np.radians(np.stack([swing, 0.3 * swing, 0 * swing], axis=1)))
    bu.key_bone(obj, "forearm.L", frames, np.radians(np.stack([0.5 * swing + 20, 0 * swing, 0 * swing], axis=1)))
    fa, ae = ext.operators.fcurve_adapter, ext.aesthetic_edits
    mapping = fa.read(obj)
    counts = []
    for tolerance in (45.0, 10.0, 4.0, 0.1):
        action = ae.build_action("Sway", mapping.representation, mapping.markers, key_poses="DETECT",
                                 tolerance=np.radians(tolerance))
        assert blend_deviation(action) <= tolerance + 0.2
        counts.append(len(action.poses))
    assert counts == sorted(counts) and counts[0] < counts[-1], counts
    assert counts[-1] == len(frames) - 1, "at 0.1 degrees every key of this sway is a pose"


def test_spans_cut_together_keep_the_samples_one_at_a_time_would():
    """`simplify` cuts every span of a round in one batch, and `prune` finds which poses could go all at once; a span's
    cut depends on its ends alone, so the poses are exactly those of cutting one span at a time and pruning one pose
    at a time (the references below), deviations included, on random paths."""
    from aesthetic_edits import keyposes
    from aesthetic_edits import rotations as rot

    rng = np.random.default_rng(3)
    for trial in range(6):
        n, joints = int(rng.integers(20, 160)), int(rng.integers(1, 9))
        steps = rng.normal(scale=0.05 + 0.1 * trial, size=(n, joints, 3)).cumsum(axis=0)
        curve = keyposes.PoseCurve([], np.cumsum(rng.uniform(0.5, 2.0, n)))
        curve.quats = rot.quat_make_continuous(rot.quat_exp(steps))
        curve.columns = rng.normal(size=(n, 2)).cumsum(axis=0) * 0.01 * trial
        preferred = rng.random(n) < 0.3
        tolerance = np.radians([1.0, 4.0, 10.0][trial % 3])

        def cut(a, b):  # the one-span rule, as simplify states it
            dev = curve.deviation(a, b)
            worst = int(np.argmax(dev))
            if dev[worst] <= tolerance:
                return None
            liked = np.where(preferred[a + 1:b], dev, -1.0)
            best = int(np.argmax(liked))
            return a + 1 + (best if liked[best] > tolerance else worst)

        def prune(poses):  # the one-pose-at-a-time rule, as prune states it
            poses = list(poses)
            for keep_preferred in (False, True):
                i = 1
                while i < len(poses) - 1:
                    a, k, b = poses[i - 1], poses[i], poses[i + 1]
                    if bool(preferred[k]) == keep_preferred and curve.deviation(a, b).max() <= tolerance:
                        del poses[i]
                    else:
                        i += 1
            return np.asarray(poses)

        one_by_one = prune(keyposes.divide(n, cut))
        batched = keyposes.simplify(curve, tolerance, preferred)
        assert len(batched) > 2 or trial == 0
        np.testing.assert_array_equal(batched, one_by_one)
        dev, _ = curve.spans_deviation(np.array([0, 3]), np.array([n - 1, 9]))
        np.testing.assert_array_equal(dev[0], curve.deviation(0, n - 1))
        np.testing.assert_array_equal(dev[1, :5], curve.deviation(3, 9))
        assert np.all(np.isneginf(dev[1, 5:]))


def test_turning_points_of_many_joints_together_are_each_joints_own():
    """`turning_points_many` cuts the spans of every joint together; each joint's turning points are exactly the ones
    `turning_points` finds for it alone: swings, spins (split half way), still joints, locations, short and long
    paths, other thresholds."""
    from aesthetic_edits import keyposes, turning
    from aesthetic_edits import rotations as rot

    rng = np.random.default_rng(11)
    paths = []
    for k in range(14):
        n = [3, 40, 200, 250, 700, 1300][k % 6]
        t = np.arange(n) / 24.0
        if k % 4 == 3:  # a location (not on the sphere)
            paths.append((np.cumsum(rng.normal(scale=0.02, size=(n, 3)), axis=0), False, 0.0))
            continue
        swing = 1.2 * np.sin(2 * np.pi * (0.4 + 0.3 * k) * t)[:, None] * np.array([0.0, 0.6, 0.8])
        spin = (np.pi * 1.5 * t / t[-1])[:, None] * np.array([1.0, 0.0, 0.0]) if k % 5 == 1 else 0.0
        noise = np.cumsum(rng.normal(scale=0.003, size=(n, 3)), axis=0) * (k % 3)
        q = rot.quat_make_continuous(rot.quat_normalize(rot.quat_exp(0.5 * (swing + spin + noise))))
        paths.append((q, True, np.radians(1.0)))
    paths.append((np.zeros((50, 4)) + np.array([1.0, 0.0, 0.0, 0.0]), True, np.radians(1.0)))  # a still joint
    for fraction, cap in ((keyposes.TURN_FRACTION, keyposes.TURN_CAP), (0.3, np.radians(15.0))):
        together = turning.turning_points_many(paths, fraction=fraction, cap=cap)
        for (path, sphere, floor), found in zip(paths, together):
            alone = keyposes.turning_points(path, sphere, floor=floor, fraction=fraction, cap=cap)
            np.testing.assert_array_equal(found, alone)
        assert sum(len(f) > 2 for f in together) >= 5  # the paths do turn
