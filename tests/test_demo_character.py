# SPDX-License-Identifier: GPL-3.0-or-later
"""The demo's embedded character, its three source actions (Bow, Twist, Twitch) and the matplotlib pictures."""

import math
import os

import numpy as np
import pytest

# bpy and the demo modules (which import bpy) are imported lazily through the `blender` fixture of conftest.py,
# which has isolated BLENDER_USER_RESOURCES first; the fixture also marks these tests `blender`.
bpy = None
character = None
pictures = None


@pytest.fixture(autouse=True)
def _demo_modules(blender, ext):  # ext: the demo takes Blender's version differences from the installed extension
    global bpy, character, pictures
    from demo import character as _character
    from demo import pictures as _pictures

    bpy, character, pictures = blender, _character, _pictures


EXPECTED_PARENTS = {
    "root": None,
    "hips": "root",
    "spine": "hips",
    "chest": "spine",
    "neck": "chest",
    "head": "neck",
    "thigh.L": "hips", "shin.L": "thigh.L", "foot.L": "shin.L", "toe.L": "foot.L",
    "thigh.R": "hips", "shin.R": "thigh.R", "foot.R": "shin.R", "toe.R": "foot.R",
    "shoulder.L": "chest", "upper_arm.L": "shoulder.L", "forearm.L": "upper_arm.L", "hand.L": "forearm.L",
    "shoulder.R": "chest", "upper_arm.R": "shoulder.R", "forearm.R": "upper_arm.R", "hand.R": "forearm.R",
}

MAKERS = {
    "Bow": ("make_bow", {1: "rest", 25: "bow", 61: "gesture"}),
    "Twist": ("make_twist", None),
    "Twitch": ("make_twitch", None),
}


@pytest.fixture
def scene_state(_demo_modules):
    """An empty file per test (read_homefile keeps add-ons), as the conftest's `scene` fixture does, without
    building the extension."""
    bpy.ops.wm.read_homefile(use_empty=True)
    yield bpy.context.scene
    bpy.ops.wm.read_homefile(use_empty=True)


@pytest.fixture
def rig(scene_state):
    return character.build_default_character("AestheteTest")


def _curves(obj, action):
    slot = obj.animation_data.action_slot if obj.animation_data.action == action else action.slots[0]
    cb = action.layers[0].strips[0].channelbag(slot)
    assert cb is not None
    return list(cb.fcurves)


def _keys(fc):
    n = len(fc.keyframe_points)
    buf = np.empty(2 * n, dtype=np.float32)
    fc.keyframe_points.foreach_get("co", buf)
    return buf[0::2].astype(np.float64), buf[1::2].astype(np.float64)


def _png(path):
    import matplotlib.image as mpimg
    assert os.path.getsize(path) > 1000
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert float(img[..., :3].std()) > 0.02, "picture is (nearly) uniform"
    return img


# ------------------------------------------------------------------------------------------------ character
def test_bone_tree(rig):
    bones = rig.data.bones
    assert {b.name for b in bones} == set(EXPECTED_PARENTS)
    for name, parent in EXPECTED_PARENTS.items():
        assert (bones[name].parent.name if bones[name].parent else None) == parent, name
    for name in ("spine", "chest", "neck", "head", "upper_arm.L", "forearm.R", "hand.L", "shin.R", "foot.L",
                 "toe.R"):
        assert bones[name].use_connect, name
    assert all(pb.rotation_mode == 'QUATERNION' for pb in rig.pose.bones)
    assert rig.type == 'ARMATURE'
    assert bpy.context.view_layer.objects.active == rig and rig.select_get()
    assert rig.name in bpy.context.scene.objects


def test_proportions_and_t_pose(rig):
    bones = rig.data.bones
    assert bones["head"].tail_local.z == pytest.approx(1.75, abs=0.03)
    assert bones["root"].head_local.z == pytest.approx(0.0, abs=1e-6)
    assert min(b.tail_local.z for b in bones) >= -1e-6
    for side, sign in ((".L", 1.0), (".R", -1.0)):
        for part in ("upper_arm", "forearm", "hand"):
            b = bones[part + side]
            d = (b.tail_local - b.head_local).normalized()
            assert d.x == pytest.approx(sign, abs=1e-3), part + side  # T-pose, .L on +X
        assert bones["thigh" + side].head_local.x * sign > 0
        assert (bones["foot" + side].tail_local - bones["foot" + side].head_local).y < 0  # feet point at -Y


def _tail_shift(obj, bone, euler_deg):
    pb = obj.pose.bones[bone]
    bpy.context.view_layer.update()
    before = np.array(obj.matrix_world @ pb.tail)
    pb.rotation_quaternion = character._quat(euler_deg)
    bpy.context.view_layer.update()
    after = np.array(obj.matrix_world @ pb.tail)
    pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    return after - before


def test_joint_axes(rig):
    # positive local X bends elbows forward (hand towards -Y) on both sides
    for side in (".L", ".R"):
        assert _tail_shift(rig, "forearm" + side, (30, 0, 0))[1] < -0.1
        # knees: shin tail goes backwards (+Y)
        assert _tail_shift(rig, "shin" + side, (30, 0, 0))[1] > 0.15
    # spine bends forward with +X
    assert _tail_shift(rig, "chest", (30, 0, 0))[1] < -0.05
    # local Z raises the left arm and lowers the right one (mirror rule)
    assert _tail_shift(rig, "upper_arm.L", (0, 0, 30))[2] > 0.1
    assert _tail_shift(rig, "upper_arm.R", (0, 0, 30))[2] < -0.1
    # arm_rotation(90) hangs the arms
    for side in (".L", ".R"):
        pb = rig.pose.bones["upper_arm" + side]
        pb.rotation_quaternion = character.arm_rotation(90, 0, side)
        bpy.context.view_layer.update()
        d = np.array(pb.tail - pb.head)
        pb.rotation_quaternion = (1, 0, 0, 0)
        assert d[2] / np.linalg.norm(d) == pytest.approx(-1.0, abs=1e-3)


def test_mirror_pose_is_an_involution():
    pose = {"upper_arm.L": (20, 10, -30), "spine": (5, 7, 9)}
    once = character.mirror_pose(pose)
    assert set(once) == {"upper_arm.R", "spine"}
    twice = character.mirror_pose(once)
    for b, rot in pose.items():
        q = np.array(character._quat(rot))
        assert np.allclose(np.array(twice[b]), q, atol=1e-9)


# ------------------------------------------------------------------------------------------------ keying
def test_new_action_is_slotted_and_assigned(rig):
    act = character.new_action(rig, "ProbeAction")
    ad = rig.animation_data
    assert ad.action == act and ad.action_slot == act.slots[0]
    assert act.slots[0].target_id_type == 'OBJECT'
    assert len(act.layers) == 1 and len(act.layers[0].strips) == 1
    assert act.layers[0].strips[0].channelbag(act.slots[0]) is not None


def test_key_pose_sequence_holds_previous_values(rig):
    act = character.new_action(rig, "ProbeKeys")
    q90 = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)
    keys = [
        (1, {"spine": (1, 0, 0, 0)}),
        (10, {"spine": (90, 0, 0), "chest": (0, 0, 45)}),   # Euler degrees
        (20, {"head": (2, 0, 0, 0)}),                          # unnormalised quaternion
        (30, {"spine": (-1, 0, 0, 0)}),                        # sign flip to keep continuity
    ]
    curves = character.key_pose_sequence(rig, act, keys, interpolation='LINEAR',
                                         locations=[(1, {"hips": (0, 0, 0)}), (30, {"hips": (0, -0.1, 0)})])
    assert len(curves) == 3 * 4 + 3
    bag = {(fc.data_path, fc.array_index): fc for fc in _curves(rig, act)}
    for bone in ("spine", "chest", "head"):
        for i in range(4):
            fc = bag[(f'pose.bones["{bone}"].rotation_quaternion', i)]
            assert fc.group.name == bone
            frames, _ = _keys(fc)
            assert list(frames) == [1, 10, 20, 30]
            assert fc.keyframe_points[0].interpolation == 'LINEAR'
            assert fc.keyframe_points[0].handle_left_type == 'AUTO_CLAMPED'

    def q(bone, f):
        return np.array([bag[(f'pose.bones["{bone}"].rotation_quaternion', i)].evaluate(f) for i in range(4)])

    assert np.allclose(q("spine", 10), q90, atol=1e-6)
    assert np.allclose(q("spine", 20), q90, atol=1e-6)      # held
    assert np.dot(q("spine", 30), q90) > 0                   # continuity: +-identity chosen next to q90
    assert np.allclose(np.abs(q("spine", 30)), (1, 0, 0, 0), atol=1e-6)
    assert np.allclose(q("chest", 1), (1, 0, 0, 0), atol=1e-6)  # rest before its first mention
    assert np.allclose(q("head", 20), (1, 0, 0, 0), atol=1e-6)
    loc = bag[('pose.bones["hips"].location', 1)]
    assert loc.evaluate(30) == pytest.approx(-0.1, abs=1e-6)
    with pytest.raises(KeyError):
        character.key_pose_sequence(rig, act, [(1, {"no_such_bone": (1, 0, 0, 0)})])


def test_key_pose_sequence_replaces_existing_keys(rig):
    act = character.new_action(rig, "ProbeReplace")
    character.key_pose_sequence(rig, act, [(1, {"neck": (10, 0, 0)}), (5, {"neck": (20, 0, 0)})])
    character.key_pose_sequence(rig, act, [(3, {"neck": (30, 0, 0)})])
    fcs = [fc for fc in _curves(rig, act) if fc.data_path == 'pose.bones["neck"].rotation_quaternion']
    assert len(fcs) == 4
    assert all(list(_keys(fc)[0]) == [3] for fc in fcs)


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_demo_actions(rig, name):
    maker, expected_markers = MAKERS[name]
    act = getattr(character, maker)(rig)
    assert act.name.startswith(name)
    assert bpy.context.scene.render.fps == 24
    assert rig.animation_data.action == act and rig.animation_data.action_slot is not None
    curves = _curves(rig, act)
    rot = [fc for fc in curves if fc.data_path.endswith(".rotation_quaternion")]
    bones = {fc.group.name for fc in rot}
    assert bones == set(character.ANIMATED_BONES)
    assert len(rot) == 4 * len(bones)
    frames0 = None
    for fc in curves:
        frames, _ = _keys(fc)
        if frames0 is None:
            frames0 = frames
        assert np.array_equal(frames, frames0), fc.data_path  # key columns are poses
        assert all(k.interpolation == 'BEZIER' for k in fc.keyframe_points)
    assert len(frames0) >= 4
    for bone in bones:
        qs = np.stack([_keys(next(fc for fc in rot if fc.group.name == bone and fc.array_index == i))[1]
                       for i in range(4)], axis=1)
        assert np.allclose(np.linalg.norm(qs, axis=1), 1.0, atol=1e-5), bone
        assert np.all(np.sum(qs[1:] * qs[:-1], axis=1) >= 0.0), bone  # sign continuity
    markers = {int(m.frame): m.name for m in act.pose_markers}
    assert markers and set(markers) <= {int(f) for f in frames0}
    if expected_markers is not None:
        assert markers == expected_markers
    if name == "Twist":
        assert set(markers.values()) == {"cycle"} and len(markers) == 6
    # the motion is real: some bone turns a lot between poses
    assert max(np.ptp(_keys(fc)[1]) for fc in rot) > 0.2


def test_bow_poses_read_right(rig, scene_state):
    character.make_bow(rig)
    pos = pictures.pose_positions(rig, [1, 25, 61])
    head = pos["head"][:, 1]
    assert head[1, 1] < head[0, 1] - 0.4          # bowed: the head tip went forward (-Y)
    assert head[1, 2] < head[0, 2] - 0.3          # and down
    hand_r = pos["hand.R"][:, 1]
    assert hand_r[0, 2] < 1.0                      # arms down at rest
    assert hand_r[2, 2] > 1.6 and hand_r[2, 0] < -0.4  # gesture: up and off to the character's right
    toes = np.stack([pos["toe.L"][:, 1], pos["toe.R"][:, 1]])
    assert np.all(np.abs(toes[..., 2] - 0.02) < 0.03)  # feet stay on the floor


# ------------------------------------------------------------------------------------------------ pictures
def test_pose_positions_match_pose_bones(rig):
    act = character.make_twitch(rig)
    rig.location = (0.5, -0.25, 0.1)
    rig.rotation_euler = (0.0, 0.0, 0.3)
    scene = bpy.context.scene
    frames = [1, 14, 20.5]
    pos = pictures.pose_positions(rig, frames)
    assert set(pos) == set(EXPECTED_PARENTS)
    assert all(v.shape == (3, 2, 3) for v in pos.values())
    for k, f in enumerate(frames[:2]):
        scene.frame_set(int(f))
        mw = rig.matrix_world
        for pb in rig.pose.bones:
            assert np.allclose(pos[pb.name][k, 0], np.array(mw @ pb.head), atol=1e-5), (pb.name, f)
            assert np.allclose(pos[pb.name][k, 1], np.array(mw @ pb.tail), atol=1e-5), (pb.name, f)
    assert not np.allclose(pos["hand.L"][0], pos["hand.L"][1])
    assert act == rig.animation_data.action


def test_contact_sheet_and_curve_plot(rig, tmp_path):
    bow = character.make_bow(rig)
    twist = character.make_twist(rig)
    edited = bow.copy()
    edited.name = "Bow.edited"
    assert rig.animation_data.action == twist
    slot = rig.animation_data.action_slot
    for view in ("front", "side", "three_quarter"):
        path = str(tmp_path / f"sheet_{view}.png")
        pictures.contact_sheet(rig, [bow, edited], [1, 25, 61], path, ["original", "edited"], view=view)
        img = _png(path)
        assert img.shape[1] >= 1400
    # the original assignment is back
    assert rig.animation_data.action == twist and rig.animation_data.action_slot == slot
    path = str(tmp_path / "curves.png")
    pictures.curve_plot(rig, [bow, twist], [("chest", "angle"), ('pose.bones["forearm.L"].rotation_quaternion', 1)],
                        path, ["Bow", "Twist"])
    _png(path)


def test_contact_sheet_on_unanimated_rig(rig, tmp_path):
    act = character.make_twitch(rig)
    rig.animation_data_clear()
    path = str(tmp_path / "sheet.png")
    pictures.contact_sheet(rig, [act], [1, 14], path)
    _png(path)
    assert rig.animation_data is None


def test_side_by_side_blend_keeps_actions(rig, tmp_path):
    bow = character.make_bow(rig)
    twist = character.make_twist(rig)   # bow is now unassigned (0 users)
    path = str(tmp_path / "demo.blend")
    current = bpy.data.filepath
    pictures.side_by_side_blend(path, copy=True)
    assert bpy.data.filepath == current
    assert os.path.getsize(path) > 10000
    assert bow.use_fake_user and twist.use_fake_user
    with bpy.data.libraries.load(path) as (data_from, _data_to):
        names = set(data_from.actions)
    assert {bow.name, twist.name} <= names
