# SPDX-License-Identifier: GPL-3.0-or-later
"""The simulate pass in real Blender on the embedded default character: the operator, the bake, the evidence."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

bpy = None
character = None


@pytest.fixture(autouse=True)
def _modules(blender, ext):
    global bpy, character
    from demo import character as _character

    bpy, character = blender, _character


def _bow(scene):
    obj = character.build_default_character()
    action = character.make_bow(obj)
    return obj, action


def _simulate(obj, **options):
    with bpy.context.temp_override(object=obj, active_object=obj):
        return bpy.ops.aesthetic.simulate(**options)


def test_bow_bakes_into_a_new_action_and_leaves_the_original(scene, ext):
    import blendutil as bu

    obj, action = _bow(scene)
    before = bu.snapshot(action)
    assert _simulate(obj) == {'FINISHED'}
    baked = bpy.data.actions.get("Bow [simulated]")
    assert baked is not None and obj.animation_data.action == baked
    assert not bu.differences(before, bu.snapshot(action))
