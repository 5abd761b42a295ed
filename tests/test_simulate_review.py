# SPDX-License-Identifier: GPL-3.0-or-later
"""The simulate pass after a fresh user's attack (issue 11): bad numbers are refused before anything runs, standing
needs feet, a re-bake keeps hand edits to the earlier bake, the bake carries no edit stack, a partial frame range
keeps the rest of the curves, modifiers are not applied twice, a centimetre take is simulated at human size."""

import numpy as np
import pytest

from test_live import arm_rig
from test_simulate import _bow, _modules, _run  # noqa: F401  (_modules: the autouse fixture that sets them up)

pytest.importorskip("mujoco")


@pytest.mark.parametrize("bad", [dict(preroll=float("nan")), dict(tolerance=float("nan"), reduce_keys=True),
                                 dict(tension_scale=float("inf")), dict(rate=0), dict(character_mass=-1.0),
                                 dict(frame_start=1.5)])
def test_bad_numbers_are_refused_before_anything_runs(scene, ext, blender, bad):
    obj, _ = _bow()
    names = sorted(a.name for a in blender.data.actions)
    with pytest.raises(ext.operators.sim_ops.SimulateError, match="nothing was written|whole frame"):
        _run(ext, obj, **bad)
    assert sorted(a.name for a in blender.data.actions) == names


def test_standing_needs_feet(scene, ext, blender):
    import blendutil as bu

    obj = arm_rig(bu)
    with pytest.raises(ext.operators.sim_ops.SimulateError, match="Standing needs feet"):
        _run(ext, obj, root_mode='STANDING')


def test_a_rebake_keeps_hand_edits_to_the_earlier_bake_and_carries_no_edit_stack(scene, ext, blender):
    obj, bow = _bow()
    with blender.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        assert blender.ops.aesthetic.succession(only_selected=False, offset=0.1) == {'FINISHED'}
    assert len(bow.aesthetic_stack.stacks) == 1
    _run(ext, obj)
    baked = blender.data.actions["Bow [simulated]"]
    assert len(baked.aesthetic_stack.stacks) == 0, "the bake is no edit of the original's"
    cb = baked.layers[0].strips[0].channelbags[0]
    cb.fcurves[5].keyframe_points[10].co.y += 0.3
    text, _ = _run(ext, obj)
    assert "changed by hand since it was baked" in text
    kept = blender.data.actions["Bow [simulated] [hand edits]"]
    assert kept.layers[0].strips[0].channelbags[0].fcurves[5].keyframe_points[10].co.y == \
        pytest.approx(cb.fcurves[5].keyframe_points[10].co.y + 0.3, abs=1e-5)


def test_a_partial_range_keeps_the_rest_and_modifiers_are_not_applied_twice(scene, ext, blender):
    obj, bow = _bow()
    cb = bow.layers[0].strips[0].channelbags[0]
    fc = next(f for f in cb.fcurves if 'forearm.L' in f.data_path)
    fc.modifiers.new('NOISE')
    before = [tuple(k.co) for k in fc.keyframe_points]
    _run(ext, obj, frame_start=1, frame_end=10)
    baked = blender.data.actions["Bow [simulated]"].layers[0].strips[0].channelbags[0]
    out = next(f for f in baked.fcurves if f.data_path == fc.data_path and f.array_index == fc.array_index)
    assert not out.modifiers
    later = [tuple(k.co) for k in out.keyframe_points if k.co[0] > 10]
    assert later == [c for c in before if c[0] > 10], "the keys after the simulated range were lost"
    assert all(f == 1.0 + i for i, f in enumerate(k.co[0] for k in out.keyframe_points if k.co[0] <= 10))
    with pytest.raises(ext.operators.sim_ops.SimulateError, match="misses the action"):
        _run(ext, obj, frame_start=1000, frame_end=1010)


def test_a_centimetre_take_is_simulated_at_human_size(scene, ext, blender):
    import rigs

    obj = rigs.import_bvh("bandai_walk_normal_002.bvh")  # skips clearly without the shared data
    text, result = _run(ext, obj, frame_end=30, frame_start=1)
    assert "taken as centimetres" in text
    assert float(np.sqrt(np.mean(result.error_rms ** 2))) < 10.0
