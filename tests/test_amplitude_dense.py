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
@pytest.mark.parametrize("take,mode", [(p.name, "QUATERNION") for p in rigs.mocap_takes()] + [
    ("cmu_12_01_walk.bvh", "NATIVE"), ("bandai_bye_normal_001.bvh", "NATIVE")])  # NATIVE: Euler, the file's order
def test_amplitude_on_dense_motion_scales_each_moving_joints_range_by_the_factor_without_jitter(ext, scene, blender,
                                                                                                take, mode, factor):
    rigs.require_mocap()
    scene.render.fps = FPS
    obj = rigs.import_bvh(take, rotate_mode=mode)
    bones = [pb.name for pb in obj.pose.bones]
    start, end = obj.animation_data.action.frame_range
    frames = np.arange(start, end + 1)
    before = local_rotations(obj, frames, bones)
    call(blender, "amplitude", obj, factor=factor)
    after = local_rotations(obj, frames, bones)
    ratios = range_ratios(before, after)
    assert len(ratios) >= 2, f"{take}: only {sorted(ratios)} move more than {MOVING_DEG} degrees"
    median = float(np.median(list(ratios.values())))
    print(f"\nRANGE {take} {mode} {factor} median {median:.3f} "
          + " ".join(f"{b}={r:.2f}" for b, r in sorted(ratios.items())))
    assert median == pytest.approx(factor, rel=0.15), {b: round(r, 2) for b, r in ratios.items()}
    # Jitter in angle about the mean rotation means something for joints that stay within a half turn of it (not for a
    # dancer's hips spinning round and round).
    from aesthetic_edits import measure
    from aesthetic_edits import rotations as rot

    near = [b for b in ratios if measure.angle_from(before[b], rot.quat_normalize(before[b].mean(axis=0))).max()
            < np.radians(150)]
    jitter = angular_jitter(before, after, factor, near)
    assert max(jitter.values()) < 1.5, f"{take}: high-frequency turning beyond what the factor explains: {jitter}"


def angular_jitter(before: dict, after: dict, factor: float, bones: list[str]) -> dict[str, float]:
    """Per bone, the high-frequency energy (periods under 4 frames) of its rotation's log map about its mean rotation,
    after over before times factor squared, plus a floor of 0.05 degrees RMS (as test_edits_blender measures it):
    the jitter an eye sees, in angle, whichever quaternion component carries it."""
    from aesthetic_edits import measure
    from aesthetic_edits import rotations as rot

    out = {}
    for bone in bones:
        mean = rot.quat_normalize(before[bone].mean(axis=0))
        energy = []
        for q in (before[bone], after[bone]):
            # Continuous through a half turn from the mean (a dancer's arm overhead), where the log map wraps.
            v = rot.log_make_continuous(rot.quat_log(rot.quat_mul(rot.quat_inverse(np.broadcast_to(mean, q.shape)),
                                                                  q)))
            energy.append(sum(measure.high_frequency_energy(c) for c in v.T))
        out[bone] = energy[1] / (energy[0] * factor ** 2 + np.radians(0.05) ** 2)
    return out


def swing_angles(obj, frames, bone) -> np.ndarray:
    """Degrees, signed: the bone's evaluated rotation about its X axis at each frame."""
    q = local_rotations(obj, np.asarray(frames, float), [bone])[bone]
    q = q * np.sign(q[:, :1])
    return np.degrees(2.0 * np.arctan2(q[:, 1], q[:, 0]))


@pytest.mark.parametrize("bone", ["upper_arm.L", "spine"])  # a quaternion bone and an Euler one
def test_amplitude_on_keyed_poses_keeps_the_papers_exact_rule(ext, scene, blender, bone):
    """Keyed poses at 0, 30, 0, -30, 0 degrees: each pose moves about the mean of its two transitions' averages,
    (v[k-1] + 2 v[k] + v[k+1]) / 4. At a = 1.5 the swing reaches +-37.5 degrees, the paper's rule, not the +-45 of
    scaling about the swing's centre. (Its first and last poses are equal, so it is a loop: they are one pose,
    between the last transition and the first, whose averages -15 and 15 meet at 0.)"""
    import blendutil as bu
    from aesthetic_edits import rotations as rot

    obj = bu.make_rig("Keyed")
    bu.new_action(obj, "Swing")
    frames = np.array([1.0, 11.0, 21.0, 31.0, 41.0])
    degrees = np.array([0.0, 30.0, 0.0, -30.0, 0.0])
    q = rot.quat_exp(np.radians(degrees)[:, None] * np.array([1.0, 0.0, 0.0]))
    bu.key_bone(obj, bone, frames, rot.quat_to_rotation_mode(q, obj.pose.bones[bone].rotation_mode, compat=None))
    np.testing.assert_allclose(swing_angles(obj, frames, bone), degrees, atol=1e-4)
    call(blender, "amplitude", obj, factor=1.5)
    np.testing.assert_allclose(swing_angles(obj, frames, bone), [0.0, 37.5, 0.0, -37.5, 0.0], atol=1e-3)


def test_amplitude_on_the_same_swing_captured_densely_scales_its_range_by_the_factor(ext, scene, blender):
    """The same kind of swing with a key on every frame (mocap, a bake): the joint's own turning points are its
    key poses, so the far ends of its swing (away from the take's ends) go from +-30 to +-45 degrees at a = 1.5."""
    import blendutil as bu
    from aesthetic_edits import rotations as rot

    obj = bu.make_rig("Dense")
    bu.new_action(obj, "Swing")
    frames = np.arange(1.0, 122.0)
    degrees = 30.0 * np.sin(2 * np.pi * (frames - 1) / 40.0)
    for bone in ("upper_arm.L", "upper_arm.R"):  # in antiphase, as a walk's arms
        sign = 1.0 if bone.endswith("L") else -1.0
        q = rot.quat_exp(np.radians(sign * degrees)[:, None] * np.array([1.0, 0.0, 0.0]))
        bu.key_bone(obj, bone, frames, q)
    call(blender, "amplitude", obj, factor=1.5)
    inner = [21.0, 31.0, 41.0, 51.0, 61.0, 71.0, 81.0, 91.0]  # the far ends of the swing, and where it passes 0
    for bone in ("upper_arm.L", "upper_arm.R"):
        sign = 1.0 if bone.endswith("L") else -1.0
        expected = 1.5 * sign * 30.0 * np.sin(2 * np.pi * (np.array(inner) - 1) / 40.0)
        np.testing.assert_allclose(swing_angles(obj, inner, bone), expected, atol=1.0, err_msg=bone)


def test_amplitude_on_dense_motion_keeps_scaled_quaternions_in_one_hemisphere(ext, scene, blender):
    """A capture that flips a joint from q to -q between two frames (the same rotation) comes out of amplitude with
    no flip, and posed exactly as the same take without it: Blender interpolates quaternion curves component by
    component, so a flip left in the curves whips the bone round between those frames."""
    import blendutil as bu
    from aesthetic_edits import rotations as rot

    frames = np.arange(1.0, 82.0)
    degrees = 40.0 * np.sin(2 * np.pi * (frames - 1) / 40.0)
    q = rot.quat_exp(np.radians(degrees)[:, None] * np.array([0.0, 0.6, 0.8]))
    flipped = q * np.where(frames >= 37, -1.0, 1.0)[:, None]
    posed = {}
    for name, keys in (("Clean", q), ("Flipped", flipped)):
        obj = bu.make_rig(name)
        bu.new_action(obj, name)
        bu.key_bone(obj, "upper_arm.L", frames, keys)
        call(blender, "amplitude", obj, factor=0.5)
        fc = [c for c in bu.channelbag(obj).fcurves if c.data_path.endswith("rotation_quaternion")]
        ordered = sorted(fc, key=lambda c: c.array_index)
        values = np.stack([np.array([k.co[1] for k in c.keyframe_points]) for c in ordered], axis=1)
        dots = np.sum(values[1:] * values[:-1], axis=1)
        assert np.all(dots > 0), f"{name}: a hemisphere flip is left in the keys at {np.flatnonzero(dots <= 0)}"
        posed[name] = local_rotations(obj, np.arange(1.0, 81.0, 0.25), ["upper_arm.L"])["upper_arm.L"]
    from aesthetic_edits import measure

    assert measure.angle_from(posed["Flipped"], None).max() > 0  # it moves
    turn = [measure.angle_from(posed["Flipped"][i:i + 1], posed["Clean"][i]) for i in range(len(posed["Clean"]))]
    assert np.degrees(np.max(turn)) < 1e-3


@pytest.mark.parametrize("factor", [1.5, 0.6])
def test_amplitude_on_dense_motion_does_not_amplify_capture_noise(ext, scene, blender, factor):
    """A captured swing with frame-to-frame noise: the swing scales by the factor, the noise (periods of a few
    frames) only shrinks. Amplified, it would grow by the factor squared in energy."""
    import blendutil as bu
    from aesthetic_edits import measure
    from aesthetic_edits import rotations as rot

    obj = bu.make_rig("Noisy")
    bu.new_action(obj, "Swing")
    frames = np.arange(1.0, 122.0)
    noise = np.random.default_rng(8).normal(0.0, 0.3, len(frames))
    degrees = 30.0 * np.sin(2 * np.pi * (frames - 1) / 40.0) + noise
    bu.key_bone(obj, "upper_arm.L", frames, rot.quat_exp(np.radians(degrees)[:, None] * np.array([1.0, 0.0, 0.0])))
    before = swing_angles(obj, frames, "upper_arm.L")
    call(blender, "amplitude", obj, factor=factor)
    after = swing_angles(obj, frames, "upper_arm.L")
    inner = slice(20, 100)  # away from the take's ends
    assert np.ptp(after[inner]) == pytest.approx(factor * np.ptp(before[inner]), rel=0.05)
    energy = measure.high_frequency_energy(after) / measure.high_frequency_energy(before)
    assert energy < min(factor, 1.0) ** 2 * 1.2, f"high-frequency energy x{energy:.2f}"


@pytest.mark.parametrize("take", ["bandai_walk_normal_002.bvh", "bandai_bye_normal_001.bvh"])
def test_amplitude_scales_all_quaternion_tracks_together_exactly_as_one_by_one(ext, scene, blender, monkeypatch,
                                                                               take):
    """Amplitude applies its factors to every quaternion track in one batch (`_scale_batch`): the keys come out bit
    for bit as the one-track-at-a-time `_scaled` gives them, on a real take (a loop, dense keys, contacts on) with a
    joint flipped from q to -q half way (the hemisphere runs) and on keyed poses."""
    import blendutil as bu

    scale = ext.aesthetic_edits.edits._scale
    batched = scale.scaled_quaternion_tracks
    calls = []

    def counted(items, plan_layout=None):
        calls.append(len(items))
        return batched(items, plan_layout)

    def one_by_one(items, plan_layout=None):
        calls.append(-len(items))
        return [scale._scaled(track, plan, factors, None) for track, plan, factors in items]

    obj = rigs.import_bvh(take)
    action = obj.animation_data.action
    for fc in bu.channelbag(obj).fcurves:  # a capture's sign flip on one joint, half way through
        if fc.data_path.endswith('"LowerArm_L"].rotation_quaternion') or fc.data_path.endswith(
                '"LeftForeArm"].rotation_quaternion'):
            co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
            fc.keyframe_points.foreach_get("co", co)
            co[1::2][len(co) // 4:] *= -1
            fc.keyframe_points.foreach_set("co", co)
            fc.update()
    keyed = bu.make_rig("Keyed")
    bu.new_action(keyed, "Keyed")
    frames = np.array([1.0, 12.0, 30.0, 41.0, 60.0])
    rng = np.random.default_rng(5)
    for bone in ("upper_arm.L", "forearm.L", "spine", "neck"):
        bu.key_bone(keyed, bone, frames, rot_keys(rng, len(frames)))
    for obj_, props in ((obj, dict(factor=1.4, contacts=True)), (obj, dict(factor=0.6)), (keyed, dict(factor=1.7))):
        source = obj_.animation_data.action
        results = []
        for fn in (counted, one_by_one):
            monkeypatch.setattr(scale, "scaled_quaternion_tracks", fn)
            copy = source.copy()
            obj_.animation_data.action = copy
            obj_.animation_data.action_slot = copy.slots[0]
            call(blender, "amplitude", obj_, **props)
            results.append(bu.snapshot(copy))
            obj_.animation_data.action = source
            obj_.animation_data.action_slot = source.slots[0]
        assert bu.differences(results[0], results[1], ignore_props=True) == []
        assert bu.differences(results[0], bu.snapshot(source), ignore_props=True) != []  # the edit did something
    assert action is obj.animation_data.action
    assert any(n > 1 for n in calls) and any(n < -1 for n in calls)


def rot_keys(rng, n: int) -> np.ndarray:
    from aesthetic_edits import rotations as rot

    return rot.quat_exp(rng.normal(scale=0.5, size=(n, 3)))
