# SPDX-License-Identifier: GPL-3.0-or-later
"""The simulate pass in real Blender on the embedded default character (and a shared mocap take): the evidence of
issue 11 (tension, gravity compensation) on the real model, the operator and the bake."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

bpy = None
character = None
OPTIONS = dict(rate=1000, substeps=4, tension_scale=1.0, root_mode='PINNED', frame_start=0, frame_end=0, bones="",
               character_mass=70.0, gravity_compensation=True, preroll=0.5, reduce_keys=False, tolerance=0.5,
               assign=False)


@pytest.fixture(autouse=True)
def _modules(blender, ext):
    global bpy, character
    from demo import character as _character

    bpy, character = blender, _character


def _bow():
    obj = character.build_default_character()
    return obj, character.make_bow(obj)


def _simulate(obj, **options):
    with bpy.context.temp_override(object=obj, active_object=obj):
        return bpy.ops.aesthetic.simulate(**options)


def _run(ext, obj, tension=None, **options):
    with bpy.context.temp_override(object=obj, active_object=obj):
        return ext.operators.sim_ops.run(bpy.context, dict(OPTIONS, **options), tension=tension)


def _overall(result):
    return float(np.sqrt(np.mean(result.error_rms ** 2))), float(result.error_max.max())


# -- evidence ----------------------------------------------------------------------------------------------------
def test_stiff_tension_tracks_the_bow_closely_and_relaxed_does_not(scene, ext):
    obj, _ = _bow()
    _, stiff = _run(ext, obj, tension=1.0)
    _, relaxed = _run(ext, obj, tension=0.0)
    assert len(stiff.bones) == 20  # every animated bone but the pinned hips
    rms, worst = _overall(stiff)
    assert rms < 1.5 and worst < 10.0, (rms, worst)
    assert _overall(relaxed)[0] > 4 * rms


def test_relaxed_transition_overshoots_and_swings_where_stiff_does_not(scene, ext):
    from sim import evidence

    obj = character.build_default_character()
    rest = character.neutral_pose()
    up = dict(rest, **{"upper_arm.L": character.arm_rotation(10, 70)})
    character.key_pose_sequence(obj, character.new_action(obj, "Swing"), [(1, rest), (13, up), (73, up)])
    figures = {}
    for tension in (0.0, 1.0):
        _, result = _run(ext, obj, tension=tension)
        i = result.bones.index("upper_arm.L")
        figures[tension] = evidence.transition_figures(result.local[:, i], result.reference[:, i], 0, 12, 72)
    relaxed, stiff = figures[0.0], figures[1.0]
    assert relaxed["overshoot"] > 3.0 and relaxed["swings"] >= 2, relaxed
    assert stiff["overshoot"] < 1.0 and stiff["swings"] == 0, stiff
    assert relaxed["lag"] > stiff["lag"]


def test_gravity_compensation_holds_an_outstretched_arm_and_without_it_sags(scene, ext):
    obj = character.build_default_character()
    hold = dict(character.neutral_pose(), **{"upper_arm.L": (1, 0, 0, 0), "forearm.L": (1, 0, 0, 0),
                                             "hand.L": (1, 0, 0, 0)})  # the T-pose arm, straight out
    character.key_pose_sequence(obj, character.new_action(obj, "Hold"), [(1, hold), (97, hold)])
    _, on = _run(ext, obj, tension=0.0)
    _, off = _run(ext, obj, tension=0.0, gravity_compensation=False)
    for bone in ("upper_arm.L", "forearm.L", "hand.L"):
        assert on.error(bone)[1] < 1.0, (bone, on.error(bone))
    assert off.error("upper_arm.L")[1] > 8.0 and off.error("hand.L")[1] > 15.0


def test_a_shared_mocap_take_is_tracked_closely_when_stiff(scene, ext):
    import rigs

    obj = rigs.import_bvh("bandai_bow_normal_001.bvh")
    bpy.context.view_layer.objects.active = obj
    _, stiff = _run(ext, obj, tension=1.0, frame_end=int(obj.animation_data.action.frame_range[0]) + 120,
                    frame_start=int(obj.animation_data.action.frame_range[0]))
    _, relaxed = _run(ext, obj, tension=0.0, frame_end=int(obj.animation_data.action.frame_range[0]) + 120,
                      frame_start=int(obj.animation_data.action.frame_range[0]))
    assert stiff.character.recognised
    assert _overall(stiff)[0] < 2.0 and _overall(relaxed)[0] > 2 * _overall(stiff)[0]


# -- the operator and the bake -------------------------------------------------------------------------------------
def test_bow_bakes_into_a_new_action_and_leaves_the_original_bit_identical(scene, ext):
    import blendutil as bu

    obj, action = _bow()
    before = bu.snapshot(action)
    assert _simulate(obj) == {'FINISHED'}
    baked = bpy.data.actions.get("Bow [simulated]")
    assert baked is not None and obj.animation_data.action == baked
    assert not bu.differences(before, bu.snapshot(action))
    snap = bu.snapshot(baked)
    # the pinned hips (not simulated) keep the original's keys bit for bit; simulated bones are keyed per frame
    hips = [k for k in before if isinstance(k, tuple) and '"hips"' in k[1]]
    assert hips and all(before[k]["co"].tobytes() == snap[k]["co"].tobytes() for k in hips)
    fore = [snap[k]["co"][1::2] for k in sorted(k for k in snap if isinstance(k, tuple) and '"forearm.L"' in k[1])]
    assert len(fore) == 4 and all(len(v) == 80 for v in fore)
    q = np.stack(fore, axis=1)
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)  # quaternion signs continuous


def test_two_bakes_are_bit_identical(scene, ext):
    import blendutil as bu

    obj, action = _bow()
    assert _simulate(obj, assign=False) == {'FINISHED'}
    first = bu.snapshot(bpy.data.actions["Bow [simulated]"])
    assert _simulate(obj, assign=False) == {'FINISHED'}
    assert "Bow [simulated].001" not in bpy.data.actions  # the earlier bake is reused
    assert not bu.differences(first, bu.snapshot(bpy.data.actions["Bow [simulated]"]))


def test_key_reduction_keeps_fewer_keys_and_reports_the_deviation(scene, ext):
    obj, action = _bow()
    text, _ = _run(ext, obj, reduce_keys=True, tolerance=0.5)
    kept, total = (int(x) for x in text.split(" keys kept")[0].rsplit("(", 1)[1].split(" of "))
    assert kept < total / 3
    worst = float(text.split("largest deviation ")[1].split(" deg")[0])
    assert 0 < worst <= 0.5


def test_rig_scale_is_converted_to_metres(scene, ext):
    obj, _ = _bow()
    obj.scale = (2.0, 2.0, 2.0)
    _, result = _run(ext, obj, tension=1.0)
    model = result.character.model
    assert model.body("head").pos[1] == pytest.approx(0.20, abs=1e-6)  # neck length 0.1 m x 2, along bone Y
    assert result.character.recognised and result.character.masses.sum() == pytest.approx(70.0)  # whatever the scale


def test_without_mujoco_the_operator_says_why_and_writes_nothing(scene, ext, monkeypatch):
    obj, _ = _bow()
    monkeypatch.setattr(ext.operators.sim_ops, "mujoco_missing", lambda: "MuJoCo is not installed (test)")
    with bpy.context.temp_override(object=obj, active_object=obj):
        assert not bpy.ops.aesthetic.simulate.poll()
        with pytest.raises(RuntimeError, match="MuJoCo is not installed"):
            bpy.ops.aesthetic.simulate()
    assert "Bow [simulated]" not in bpy.data.actions


def test_a_rig_with_no_simulatable_bones_is_refused(scene, ext):
    obj, _ = _bow()
    for bone in obj.data.bones:
        bone.use_deform = False
    with bpy.context.temp_override(object=obj, active_object=obj), pytest.raises(RuntimeError,
                                                                                  match="no simulatable bones"):
        bpy.ops.aesthetic.simulate()
    assert "Bow [simulated]" not in bpy.data.actions
    with bpy.context.temp_override(object=obj, active_object=obj), pytest.raises(RuntimeError,
                                                                                  match="No bone named 'nope'"):
        bpy.ops.aesthetic.simulate(bones="nope")


def test_cancelling_writes_nothing(scene, ext):
    import blendutil as bu

    obj, action = _bow()
    before = bu.snapshot(action)
    with bpy.context.temp_override(object=obj, active_object=obj), pytest.raises(
            ext.operators.sim_ops.SimulateError, match="Cancelled; nothing was written"):
        ext.operators.sim_ops.run(bpy.context, OPTIONS, progress=lambda f: f < 0.5)
    assert "Bow [simulated]" not in bpy.data.actions and obj.animation_data.action == action
    assert not bu.differences(before, bu.snapshot(action))


# -- standing ------------------------------------------------------------------------------------------------------
def test_the_bow_standing_stays_up_with_its_com_over_the_feet_and_reports_the_help(scene, ext):
    obj, _ = _bow()
    text, result = _run(ext, obj, root_mode='STANDING')
    extra = result.extra
    assert extra["stayed_standing"] and extra["com_excursion"] < 0.01, extra
    assert extra["help_mean"] < 0.2 * extra["weight"]  # the soft pin's non-physical help, reported
    assert "largest COM excursion from the support polygon" in text and "pin help peak" in text
    assert len(result.help_force) == len(result.frames) and result.help_force.max() > 0
    assert _overall(result)[0] < 3.0


def test_the_balance_controller_keeps_a_deep_lean_s_com_nearer_the_feet(scene, ext):
    obj = character.build_default_character()
    rest = character.neutral_pose()
    lean = dict(rest, **character._sym({"hips": (45, 0, 0), "thigh.L": (-45, 0, 0), "spine": (22, 0, 0),
                                         "chest": (22, 0, 0), "upper_arm.L": character.arm_rotation(10, 80)}))
    character.key_pose_sequence(obj, character.new_action(obj, "Lean"), [(1, rest), (25, lean), (73, lean)])
    _, on = _run(ext, obj, root_mode='STANDING')
    _, off = _run(ext, obj, root_mode='STANDING', balance_gain=0.0)
    assert on.extra["stayed_standing"]
    assert off.extra["com_excursion"] > 0.03 and on.extra["com_excursion"] < 0.6 * off.extra["com_excursion"]


def test_bones_posed_by_constraints_are_refused_with_their_names(scene, ext):
    obj, _ = _bow()
    con = obj.pose.bones["hand.L"].constraints.new('COPY_ROTATION')
    con.target, con.subtarget = obj, "chest"
    with bpy.context.temp_override(object=obj, active_object=obj), pytest.raises(
            RuntimeError, match="'hand.L' are posed by constraints"):
        bpy.ops.aesthetic.simulate()
    assert "Bow [simulated]" not in bpy.data.actions
    obj.pose.bones["hand.L"].constraints.new('LIMIT_ROTATION')  # limits are the joint's range, not a pose
    obj.pose.bones["hand.L"].constraints.remove(con)
    assert _simulate(obj) == {'FINISHED'}


def _rigify_with_an_arm_swing():
    import rigs

    rig = rigs.make_rigify_rig()
    for side in ".L", ".R":
        rig.pose.bones["upper_arm_parent" + side]["IK_FK"] = 0.0  # the rig starts on IK; the bake switches to FK
    upper, fore, chest = (rig.pose.bones[n] for n in ("upper_arm_fk.L", "forearm_fk.L", "chest"))
    for frame, angle in ((1, 0.0), (20, 0.8), (40, 0.2), (60, 0.2)):
        for pb, share in ((upper, 1.0), (fore, 1.0), (chest, 0.5)):
            pb.rotation_quaternion = (np.cos(share * angle / 2), np.sin(share * angle / 2), 0, 0)
            pb.keyframe_insert("rotation_quaternion", frame=frame)
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 60
    return rig


@pytest.mark.slow
def test_a_rigify_rig_simulates_its_def_chain_and_bakes_onto_the_fk_controls(scene, ext):
    """The DEF- chain is simulated as one tree, driven by the controls' evaluated pose; the result is baked onto
    the FK controls with the limbs switched to FK, and the baked action plays the simulated pose (not the keys)."""
    import blendutil as bu

    rig = _rigify_with_an_arm_swing()
    action = rig.animation_data.action
    before = bu.snapshot(action)
    _, result = _run(ext, rig, tension=0.0, assign=True)
    assert {"DEF-upper_arm.L", "DEF-forearm.L", "DEF-hand.L", "DEF-thigh.R", "DEF-spine.003"} <= set(result.bones)
    assert result.character.parents[result.character.names.index("DEF-upper_arm.L")] == \
        result.character.names.index("DEF-shoulder.L")  # one tree through the ORG- bones' DEF twins
    assert not bu.differences(before, bu.snapshot(action))
    baked = rig.animation_data.action
    assert baked.name == f"{action.name} [simulated]"
    cb = ext.operators.fcurve_adapter.channelbag_for_slot(baked, rig.animation_data.action_slot)
    paths = {f.data_path for f in cb.fcurves}
    assert {'pose.bones["upper_arm_parent.L"]["IK_FK"]', 'pose.bones["hand_fk.L"].rotation_quaternion',
            'pose.bones["forearm_fk.L"].rotation_quaternion'} <= paths
    names = [b.name for b in rig.data.bones]
    sim_rigify = ext.operators.sim_rigify
    parents = sim_rigify.logical_parents(names, np.array([names.index(b.parent.name) if b.parent else -1
                                                          for b in rig.data.bones]))
    rest = np.array([np.array(b.matrix_local) for b in rig.data.bones])  # the rig is in metres
    frames = [1, 20, 30, 45, 60]
    baked_pose = bu.evaluated_matrices(rig, frames)
    _assign = ext.operators.sim_ops._assign
    _assign(rig, action)
    keyed = bu.evaluated_matrices(rig, list(range(1, 61)))  # the reference the simulation was driven by
    keyed_pose = keyed[[f - 1 for f in frames]]
    _assign(rig, baked)
    simulated = sim_rigify.simulated_poses(dict(names=names, parents=parents, rest=rest, pose=keyed), result)

    def degrees(a, b):  # between (F, 3, 3) rotations
        r = np.einsum("fji,fjk->fik", a[:, :3, :3], b[:, :3, :3])
        return np.degrees(np.arccos(np.clip((np.trace(r, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    idx = [f - 1 for f in frames]
    for bone in ("DEF-upper_arm.L", "DEF-forearm.L", "DEF-hand.L", "DEF-spine.003", "DEF-shoulder.R"):
        i = names.index(bone)
        assert degrees(baked_pose[:, i], simulated[bone][idx]).max() < 1.0, bone
    i = names.index("DEF-spine")  # the pinned root stays as keyed
    assert degrees(baked_pose[:, i], keyed_pose[:, i]).max() < 0.5
    _assign(rig, action)
    with pytest.raises(ext.operators.sim_ops.SimulateError, match="'upper_arm_fk.L' is not one"):
        _run(ext, rig, bones="DEF-upper_arm.L, upper_arm_fk.L")
    text, _ = _run(ext, rig, tension=0.0, reduce_keys=True, tolerance=0.5)
    assert f"{action.name} [simulated].001" not in bpy.data.actions  # the earlier bake is reused
    kept, total = (int(x) for x in text.split(" keys kept")[0].rsplit("(", 1)[1].split(" of "))
    assert kept < total / 2 and float(text.split("largest deviation ")[1].split(" deg")[0]) <= 0.5
    i = names.index("DEF-hand.L")
    assert degrees(baked_pose[:, i], keyed_pose[:, i]).max() > 3.0  # the bake plays the simulation, not the keys


def test_a_standing_bake_puts_the_root_where_the_simulation_had_it(scene, ext):
    import blendutil as bu

    obj, _ = _bow()
    _, result = _run(ext, obj, root_mode='STANDING', assign=True)
    assert obj.animation_data.action.name == "Bow [simulated]"
    frames = [1, 30, 60, 80]
    got = bu.evaluated_matrices(obj, frames, ["hips", "foot.L"])
    want = result.root_world["hips"][[f - 1 for f in frames]]
    world = np.array(obj.matrix_world)
    hips = world @ got[:, 0]
    assert np.allclose(hips[:, :3, 3], want[:, :3, 3], atol=1e-4)
    assert np.allclose(hips[:, :3, :3], want[:, :3, :3], atol=1e-4)
    assert result.root_world["hips"][:, 2, 3].min() > 0.85  # stood: the hips stayed near their 0.95 m


def test_the_baked_keys_play_the_simulated_pose_in_quaternion_and_euler_bones(scene, ext, tmp_path):
    """The bake is what was simulated: the evaluated pose of the baked action, bone by bone, is the simulation's
    (quaternion bones and an Euler XYZ forearm); and the model can be written as MJCF."""
    import blendutil as bu
    import mujoco
    from test_live import arm_rig

    obj = arm_rig(bu)
    path = tmp_path / "arms.xml"
    _, result = _run(ext, obj, assign=True, mjcf_path=str(path))
    assert obj.pose.bones["forearm.L"].rotation_mode == 'XYZ'
    baked = obj.animation_data.action
    cb = ext.operators.fcurve_adapter.channelbag_for_slot(baked, obj.animation_data.action_slot)
    assert {f.array_index for f in cb.fcurves if f.data_path == 'pose.bones["forearm.L"].rotation_euler'} == {0, 1, 2}
    frames = [1, 17, 40, 64]
    got = bu.evaluated_matrices(obj, frames)
    names = [b.name for b in obj.data.bones]
    local = ext.operators.sim_rig.local_rotations(np.array([names.index(b.parent.name) if b.parent else -1
                                                             for b in obj.data.bones]),
                                                   np.array([np.array(b.matrix_local) for b in obj.data.bones]),
                                                   got)
    for bone in result.bones:
        want = result.local[[f - 1 for f in frames], result.bones.index(bone)]
        have = local[:, names.index(bone)]
        assert np.all(np.abs(np.sum(want * have, axis=1)) > 1 - 1e-6), bone
    model = mujoco.MjModel.from_xml_string(path.read_text())
    assert model.nbody == result.character.model.nbody
