# SPDX-License-Identifier: GPL-3.0-or-later
"""Loops, pose windows and pose targets through the operators in Blender (issue 6, items 3, 7, 9 and 11),
measured on the F-curves Blender holds and the poses it evaluates."""

from __future__ import annotations

import numpy as np
import pytest

from test_operators import call

FRAMES = np.array([1, 7, 13, 19, 25], float)


@pytest.fixture
def bu(scene):
    import blendutil

    scene.render.fps = 24
    return blendutil


def quats(angles_deg, axis):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    half = np.radians(np.asarray(angles_deg, float)) / 2
    return np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis], axis=1)


def walk_rig(bu, name="Walker", odd_end=False):
    """A keyed walk-like loop on the chain rig: every F-curve's last key equals its first (unless `odd_end`, where
    the neck ends 30 degrees away from where it starts, so only Blender's own loop settings say it loops)."""
    obj = bu.make_rig(name)
    bu.new_action(obj, "Walk")
    bu.key_bone(obj, "hips", FRAMES, quats([0, 6, 0, -6, 0], (0, 0, 1)))
    bu.key_bone(obj, "spine", FRAMES, np.radians([[0, 0, 4], [3, 0, 0], [0, 0, -4], [3, 0, 0], [0, 0, 4]]))
    bu.key_bone(obj, "upper_arm.L", FRAMES, quats([25, 0, -25, 0, 25], (1, 0, 0)))
    bu.key_bone(obj, "forearm.L", FRAMES, np.radians([[5, 0, 0], [40, 0, 0], [10, 0, 0], [20, 0, 0], [5, 0, 0]]))
    bu.key_bone(obj, "upper_arm.R", FRAMES, quats([-25, 0, 25, 0, -25], (1, 0, 0)))
    neck = [[0, 0, 1, 0], [0.1, 1, 0, 0], [0, 0, 1, 0], [0.1, 1, 0, 0], [0.5 if odd_end else 0, 0, 1, 0]]
    bu.key_bone(obj, "neck", FRAMES, neck)
    return obj


def curves(bu, obj):
    out = {}
    for fc in bu.channelbag(obj).fcurves:
        co = np.empty(2 * len(fc.keyframe_points), np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out[(fc.data_path, fc.array_index)] = co.reshape(-1, 2)
    return out


def seam_degrees(bu, obj, bone, ends=(FRAMES[0], FRAMES[-1])):
    """The evaluated rotation between the loop's first and last frame (0: closed)."""
    m = bu.evaluated_matrices(obj, list(ends), [bone])[:, 0, :3, :3]
    r = m[0].T @ m[1]  # its skew part measures small angles precisely (arccos of the trace does not)
    return float(np.degrees(np.arcsin(min(1.0, np.linalg.norm(r - r.T) / (2 * np.sqrt(2))))))


@pytest.mark.parametrize("factor", [0.5, 1.5])
def test_amplitude_keeps_a_keyed_loop_closed(ext, bu, blender, factor):
    obj = walk_rig(bu)
    assert call(blender, "amplitude", obj, only_selected=False, factor=factor) == {"FINISHED"}
    for key, co in curves(bu, obj).items():
        assert co[0, 1] == co[-1, 1], f"{key}: the first and last keys differ now"
    for bone in ("upper_arm.L", "forearm.L", "spine", "hips"):
        assert seam_degrees(bu, obj, bone) < 1e-3
    torn = walk_rig(bu, "Torn")
    assert call(blender, "amplitude", torn, only_selected=False, factor=factor, loop='OFF') == {"FINISHED"}
    assert max(seam_degrees(bu, torn, b) for b in ("upper_arm.L", "forearm.L")) > 1.0, "Loop Off tears it"


@pytest.mark.parametrize("how", ["cycles", "cyclic", "on"])
def test_blender_loop_settings_make_a_succession_keep_the_length(ext, bu, blender, how):
    obj = walk_rig(bu, odd_end=True)
    action = obj.animation_data.action
    props = {}
    if how == "cycles":
        for fc in bu.channelbag(obj).fcurves:
            fc.modifiers.new('CYCLES')
    elif how == "cyclic":
        action.use_frame_range, action.frame_start, action.frame_end, action.use_cyclic = True, 1, 25, True
    else:
        props["loop"] = 'ON'
    plain = walk_rig(bu, "Plain", odd_end=True)  # the neck's ends differ: Auto alone does not see a loop
    assert call(blender, "succession", plain, only_selected=False, offset=0.2) == {"FINISHED"}
    assert max(co[-1, 0] for co in curves(bu, plain).values()) > 25.5
    assert call(blender, "succession", obj, only_selected=False, offset=0.2, **props) == {"FINISHED"}
    for key, co in curves(bu, obj).items():
        assert co[0, 0] >= 1.0 and co[-1, 0] <= 25.0, f"{key}: keys outside the loop"
        if "neck" not in key[0]:
            assert co[0, 0] == 1.0 and co[-1, 0] == 25.0 and co[0, 1] == co[-1, 1], key
    assert seam_degrees(bu, obj, "forearm.L") < 1e-3


def test_negative_offsets_move_no_key_before_the_start(ext, bu, blender):
    obj = walk_rig(bu, "Free")
    before = curves(bu, obj)
    assert call(blender, "succession", obj, only_selected=False, offset=-0.3, loop='OFF') == {"FINISHED"}
    after = curves(bu, obj)
    for key in before:
        assert after[key][0, 0] >= before[key][0, 0], f"{key}: a key moved before the action's start"
    assert min(co[0, 0] for co in after.values()) == 1.0


def test_an_overlap_of_two_frames_is_one_pose_and_a_pose_target_edits_only_it(ext, bu, blender):
    """The bow keyed with an animator's overlap (each joint a frame after its parent): two poses, and the
    per-pose offsets and pose labels land on them."""
    obj = bu.make_rig("Bow")
    bu.new_action(obj, "Bow")
    for i, bone in enumerate(("hips", "upper_arm.L", "forearm.R")):
        bu.key_bone(obj, bone, np.array([1, 25 + i, 49 + i], float), quats([0, 40, -20], (1, 0, 0)))
    action = obj.animation_data.action
    before = curves(bu, obj)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5, target="Bow_0_1") == {"FINISHED"}
    after = curves(bu, obj)
    for key in before:  # pose 1 (frames 49-51) moved; the first key and pose 0 (frames 25-27) did not
        np.testing.assert_array_equal(after[key][:2], before[key][:2])
    for path in {k[0] for k in before}:
        assert any(not np.array_equal(after[k][2], before[k][2]) for k in before if k[0] == path), path
    fa, ae = ext.operators.fcurve_adapter, ext.aesthetic_edits
    assert fa.read_structure(action)["pose_window"] == 2.0
    mapping = fa.read(obj)
    assert len(ae.build_action("Bow", mapping.representation, mapping.markers).poses) == 2
    assert len(ae.build_action("Bow", mapping.representation, mapping.markers, pose_window=0.0).poses) == 6
    with pytest.raises(RuntimeError, match="matches no pose"):  # two poses: there is no pose 3
        call(blender, "amplitude", obj, only_selected=False, factor=1.5, target="Bow_0_3")
    # With no window every key column is a pose again, and the record found with another window is not used.
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5, target="Bow_0_3",
                pose_window=0.0) == {"FINISHED"}
    assert fa.read_structure(action)["pose_window"] == 0.0 and len(fa.read_structure(action)["poses"]) == 6


@pytest.mark.parametrize("factor", [0.5, 1.5])
def test_a_mocap_walk_loop_stays_closed(ext, bu, blender, factor):
    """The shared walk take is a loop (frames 1-31, its first pose equals its last): amplitude keeps it closed,
    and a succession on it as a loop keeps its length. With Loop Off it stays closed too, though its seam is then no
    pose: each leg's first and last keys are turning points of the leg's own swing, both next to the same far end,
    so they get the same average (this walk is one stride)."""
    import rigs

    obj = rigs.import_bvh("bandai_walk_normal_002.bvh")
    legs = [b.name for b in obj.data.bones if "Leg" in b.name or "Foot" in b.name]
    closed = {k for k, co in curves(bu, obj).items() if co[0, 1] == co[-1, 1]}
    assert len(closed) > 60
    assert call(blender, "amplitude", obj, only_selected=False, factor=factor) == {"FINISHED"}
    for key, co in curves(bu, obj).items():
        assert key not in closed or co[0, 1] == co[-1, 1], f"{key}: the first and last keys differ now"
    assert max(seam_degrees(bu, obj, b, (1, 31)) for b in legs) < 1e-3
    # A succession wraps round only on a declared loop (equal ends alone do not make a one-off gesture a loop).
    assert call(blender, "succession", obj, only_selected=False, offset=0.05, loop='ON') == {"FINISHED"}
    for key, co in curves(bu, obj).items():
        assert co[0, 0] == 1.0 and co[-1, 0] == 31.0, f"{key}: the loop changed length"
    torn = rigs.import_bvh("bandai_walk_normal_002.bvh")
    # Amplitude alone (Keep Contacts off): with Loop Off the contacts at the take's two ends are not one contact,
    # so they may hold the feet a little differently there.
    assert call(blender, "amplitude", torn, only_selected=False, factor=factor, loop='OFF',
                contacts=False) == {"FINISHED"}
    assert max(seam_degrees(bu, torn, b, (1, 31)) for b in legs) < 1e-3
