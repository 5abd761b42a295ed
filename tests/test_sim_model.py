# SPDX-License-Identifier: GPL-3.0-or-later
"""The simulate pass's MuJoCo model and control, from plain arrays (numpy + mujoco, no Blender)."""

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from sim import control as C  # noqa: E402
from sim import keys as K  # noqa: E402
from sim import masses  # noqa: E402
from sim import model as M  # noqa: E402
from sim import quat as Q  # noqa: E402
from sim import simulate as S  # noqa: E402

UP = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)  # bone +Y along world +Z
OUT = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], float)  # bone +Y along world +X


def _m(pos, r):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, pos
    return m


def arm_rig(names=("chest", "upper_arm.L", "forearm.L", "hand.L"), lengths=(0.2, 0.29, 0.25, 0.19), limits=None):
    rest = np.stack([_m([0, 0, 1.25], UP), _m([0.17, 0, 1.43], OUT), _m([0.46, 0, 1.43], OUT),
                     _m([0.71, 0, 1.43], OUT)])
    return M.Rig(list(names), np.array([-1, 0, 1, 2]), rest, np.array(lengths, float), limits or {})


def reference(rig, local, fps=24.0):
    frames = np.arange(1, len(local) + 1, dtype=float)
    world = np.tile(rig.rest, (len(local), 1, 1, 1))
    keys = {n: (np.array([frames[0], frames[-1]]), np.full(2, np.nan)) for n in rig.names}
    return C.Reference(fps, frames, local, world, keys)


def test_bodies_frames_and_masses_from_arrays():
    ch = M.build(arm_rig())
    m = ch.model
    assert ch.names == ["chest", "upper_arm.L", "forearm.L", "hand.L"]
    assert [jt.kind for jt in ch.joints] == ["weld", "ball", "ball", "ball"]  # the root hangs from its pin
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    # body frames are the rest frames (world = armature here)
    for name, rest in zip(ch.names, arm_rig().rest):
        b = m.body(name).id
        assert np.allclose(data.xpos[b], rest[:3, 3], atol=1e-9)
        assert np.allclose(data.xmat[b].reshape(3, 3), rest[:3, :3], atol=1e-9)
    assert ch.recognised and np.all(ch.masses > 0)
    assert ch.masses[1] == pytest.approx(0.0271 * 70) and ch.masses[3] == pytest.approx(0.0061 * 70)


def test_tiny_and_zero_length_bones_get_a_minimum_capsule_and_simulate():
    rig = arm_rig(lengths=(0.2, 0.29, 0.0, 1e-5))
    ch = M.build(rig)
    assert any("minimum capsule" in note for note in ch.notes)
    local = np.tile([1.0, 0, 0, 0], (24, 4, 1))
    local[:, 1] = Q.about_axis(0, np.linspace(0, 1, 24))
    result = S.simulate(rig, reference(rig, local))
    assert np.isfinite(result.local).all()


def test_locked_limit_rotation_axes_become_hinges_with_ranges_and_all_locked_welds():
    limits = {"forearm.L": (np.array([-0.1, 0, 0]), np.array([2.5, 0, 0]), np.array([True, True, True])),
              "hand.L": (np.zeros(3), np.zeros(3), np.ones(3, bool))}
    ch = M.build(arm_rig(limits=limits))
    fore = ch.joints[ch.names.index("forearm.L")]
    assert fore.kind == "hinge" and fore.axes == (0,)
    j = ch.model.joint("forearm.L:x")
    assert ch.model.jnt_limited[j.id] and np.allclose(ch.model.jnt_range[j.id], [-0.1, 2.5])
    assert ch.joints[ch.names.index("hand.L")].kind == "weld"


def test_unrecognised_names_are_weighed_by_volume_to_the_total_mass():
    ch = M.build(arm_rig(names=("a", "b", "c", "d")), total_mass=50.0)
    assert not ch.recognised and ch.masses.sum() == pytest.approx(50.0)
    assert any("by volume" in n for n in ch.notes)


@pytest.mark.parametrize("name,segment", [("DEF-upper_arm.L.001", "upper_arm"), ("mixamorig:LeftUpLeg", "thigh"),
                                          ("mixamorig:LeftForeArm", "forearm"), ("lfemur", "thigh"),
                                          ("LowerLeg_L", "shank"), ("DEF-f_index.01.R", "hand"),
                                          ("DEF-spine.003", "trunk"), ("neck", "head"), ("Bone.001", None)])
def test_segment_names_of_rigify_bvh_mixamo_bandai(name, segment):
    assert masses.segment_of(name) == segment


def test_mjcf_export_compiles_back_to_the_same_model():
    ch = M.build(arm_rig())
    xml = ch.mjcf()
    assert 'name="upper_arm.L"' in xml
    again = mujoco.MjModel.from_xml_string(xml)
    assert again.nbody == ch.model.nbody and again.nu == ch.model.nu
    assert np.allclose(again.body_mass, ch.model.body_mass)


def test_gains_schedule_follows_the_transition_and_its_tension():
    ticks = np.linspace(0, 1, 101)
    q = Q.about_axis(0, np.clip(ticks, 0, 0.5) * 2)  # moves for 0.5 s, then holds
    ten, prog, start = C.bone_schedule(ticks, q, np.array([0.0, 0.5, 1.0]), np.array([np.nan, 1.0, 0.0]),
                                       C.Settings())
    assert ten[0] == pytest.approx(0.5) and ten[49] == pytest.approx(1.0, abs=0.03)  # from 0.5 to the element's 1
    assert np.all(np.diff(prog[:50]) >= -1e-12) and prog[25] == pytest.approx(0.5, abs=0.02)


def test_stiff_tracks_closely_relaxed_lags_and_swings():
    rig = arm_rig()
    local = np.tile([1.0, 0, 0, 0], (73, 4, 1))
    angle = np.radians(70) * np.clip(np.arange(73) / 12.0, 0, 1)
    local[:, 1] = Q.about_axis(0, angle)
    ref = reference(rig, local)
    stiff = S.simulate(rig, ref, C.Settings(tension=1.0))
    relaxed = S.simulate(rig, ref, C.Settings(tension=0.0))
    assert stiff.error("upper_arm.L")[1] < relaxed.error("upper_arm.L")[1] / 2


def test_two_runs_are_bit_identical():
    rig = arm_rig()
    local = np.tile([1.0, 0, 0, 0], (48, 4, 1))
    local[:, 1] = Q.about_axis(2, np.sin(np.arange(48) / 5.0))
    a = S.simulate(rig, reference(rig, local), C.Settings(tension=0.3))
    b = S.simulate(rig, reference(rig, local), C.Settings(tension=0.3))
    assert a.local.tobytes() == b.local.tobytes()


def test_a_nan_in_the_reference_is_refused_with_its_frame_and_bone():
    rig = arm_rig()
    local = np.tile([1.0, 0, 0, 0], (48, 4, 1))
    local[30, 2] = np.nan
    with pytest.raises(S.SimulationError, match=r"'forearm.L' at frame 31 is not a number"):
        S.simulate(rig, reference(rig, local))


def test_a_blow_up_is_reported_with_its_frame_and_bone(tmp_path, monkeypatch):
    """A NaN control makes MuJoCo drop every actuator force (BADCTRL) without an error: the check catches it and
    names the frame and the actuator's bone."""
    monkeypatch.chdir(tmp_path)  # MuJoCo's own log of the warning lands here, not in the checkout
    ch = M.build(arm_rig())
    data = mujoco.MjData(ch.model)
    S.check(ch.model, data, 0.0, 24.0, 1.0)  # a healthy state passes
    fore = ch.joints[ch.names.index("forearm.L")].actuators[0]
    data.ctrl[ch.model.actuator_ctrladr[fore]:ch.model.actuator_ctrladr[fore] + 4] = np.nan
    mujoco.mj_step(ch.model, data)
    with pytest.raises(S.SimulationError, match=r"blew up at frame 25 \(bone 'forearm.L', MuJoCo BADCTRL"):
        S.check(ch.model, data, 1.0, 24.0, 1.0)


def test_key_reduction_keeps_few_keys_within_tolerance():
    frames = np.arange(100, dtype=float)
    q = Q.about_axis(1, np.sin(frames / 15.0))
    kept, worst = K.reduce(frames, q, 0.5, Q.normalised)
    assert len(kept) < 40 and worst <= 0.5
    assert K.deviation(frames, q, kept, Q.normalised).max() == pytest.approx(worst)
    assert len(K.reduce(frames, q, 0.0, Q.normalised)[0]) == 100


def test_support_polygon_hull_and_depth():
    from sim import balance as B

    square = B.hull(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.2, 0.8]], float))
    assert len(square) == 4
    depth, nearest = B.inside_depth(np.array([0.5, 0.2]), square)
    assert depth == pytest.approx(0.2) and np.allclose(nearest, [0.5, 0.0])
    depth, nearest = B.inside_depth(np.array([1.5, 0.5]), square)
    assert depth == pytest.approx(-0.5) and np.allclose(nearest, [1.0, 0.5])
    assert B.outside(np.array([1.5, 0.5]), square) == pytest.approx(0.5)
    assert B.outside(np.array([0.5, 0.5]), square) == 0.0


def test_an_element_without_tension_keeps_the_one_before_it():
    assert np.allclose(C.carried(np.array([np.nan, 0.1, np.nan, 0.9, np.nan])), [0.5, 0.1, 0.1, 0.9, 0.9])
    assert np.allclose(C.carried(np.full(3, np.nan)), 0.5)


def test_a_simulation_leaves_no_mujoco_log_behind(tmp_path, monkeypatch):
    """MuJoCo writes its warnings to MUJOCO_LOG.TXT in the working folder; the simulation reports them itself."""
    import mujoco

    monkeypatch.chdir(tmp_path)
    rig = arm_rig()
    local = np.tile([1.0, 0, 0, 0], (24, 4, 1))
    run = S.steps(rig, reference(rig, local), C.Settings())
    next(run)
    ch = M.build(rig)
    data = mujoco.MjData(ch.model)
    data.ctrl[:] = np.nan
    mujoco.mj_step(ch.model, data)  # warns while a simulation runs
    run.close()
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert mujoco.get_mju_user_warning() is None  # put back afterwards
