"""Contacts (issue 8, section 2): planted feet and user-set contacts keep their original world pose through edits.

Measured from the pose Blender evaluates (scene.frame_set + pose bone matrices): the slide of each foot during the
original's contacts (its horizontal travel, after / before), frame-to-frame turns at the contacts' ends, and the
exact keys when contacts are off or have nothing to do.
"""

from __future__ import annotations

import numpy as np
import pytest

import rigs
from test_edits_blender import rigify_file  # noqa: F401  (the module's generated Rigify rig, saved)

FPS = 24
WALKS = ["bandai_walk_normal_002.bvh", "cmu_12_01_walk.bvh"]
# Loop Off: the Bandai walk is a closed loop, and amplitude's wrap-round averages on it barely move its feet (slide
# 1.09x at 1.5), which would leave contacts nothing to prove; the figures were measured without loops.
EDITS = {
    "amplitude 1.5": ("amplitude", {"factor": 1.5, "loop": "OFF"}),
    "amplitude 0.6": ("amplitude", {"factor": 0.6, "loop": "OFF"}),
    "succession 0.08 s": ("succession", {"offset": 0.08, "loop": "OFF"}),
}
SLIDE_TARGET = 1.2  # the target: at most 1.2x the original's own slide during its contacts


# -- helpers ---------------------------------------------------------------------------------------------------
def call(bpy, obj, op, contacts=True, bones=None, **props):
    bpy.context.view_layer.objects.active = obj
    selected = [obj.pose.bones[b] for b in bones] if bones else list(obj.pose.bones)
    with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=selected):
        result = getattr(bpy.ops.aesthetic, op)(only_selected=bones is not None, contacts=contacts, **props)
    assert result == {"FINISHED"}


def take(scene, name):
    rigs.require_mocap()
    scene.render.fps = FPS
    obj = rigs.import_bvh(name)
    start, end = obj.animation_data.action.frame_range
    return obj, np.arange(start, end + 1)


def positions(obj, frames, bones):
    import blendutil as bu

    m = bu.evaluated_matrices(obj, frames, list(bones))
    return {b: m[:, i, :3, 3] for i, b in enumerate(bones)}, m


def found_contacts(ext, obj):
    """The feet, their contacts and the up axis, found on the unedited action."""
    C = ext.aesthetic_edits.contacts
    rep = ext.operators.fcurve_adapter.read(obj).representation
    legs = C.find_leg_chains(rep.skeleton)
    return legs, C.detect_foot_contacts(rep, legs), C.foot_signals(rep, legs).up


def world_turns(m):
    """(frames-1, bones) degrees each bone's world orientation turns from one frame to the next."""
    R = m[..., :3, :3] / np.linalg.norm(m[..., :3, :3], axis=-2, keepdims=True)
    rel = np.einsum("fbji,fbjk->fbik", R[:-1], R[1:])
    return np.degrees(np.arccos(np.clip((np.trace(rel, axis1=2, axis2=3) - 1) / 2, -1, 1)))


def joint_turns(obj, m, bones):
    """(frames-1, bones) degrees each bone turns from one frame to the next relative to its parent: a knee's own
    bend, what a pop looks like in the Graph Editor (a world turn can hide it: the thigh turns the shin too)."""
    assert m.shape[1] == len(bones)
    R = m[..., :3, :3] / np.linalg.norm(m[..., :3, :3], axis=-2, keepdims=True)
    out = []
    for i, b in enumerate(bones):
        bone = obj.data.bones[b]
        parent = bone.parent.name if bone.parent else None
        if parent in bones:
            P = R[:, bones.index(parent)]
            rest = np.linalg.inv(np.array(bone.parent.matrix_local)[:3, :3]) @ np.array(bone.matrix_local)[:3, :3]
            local = rest.T @ P.transpose(0, 2, 1) @ R[:, i]  # the basis: world = parent @ rest offset @ basis
        else:
            local = R[:, i]
        rel = np.einsum("fji,fjk->fik", local[:-1], local[1:])
        out.append(np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1))))
    return np.stack(out, axis=1)


def edited_both_ways(ext, blender, scene, name, op, props, bones=None):
    """The take before, edited with contacts off and with contacts on: (frames, legs, contacts, up, before,
    off, on), each a (positions, matrices) pair over the leg bones."""
    from aesthetic_edits.contacts import slide  # noqa: F401  (imported to fail early if missing)

    results = {}
    for contacts in (False, True):
        blender.ops.wm.read_homefile(use_empty=True)
        obj, frames = take(blender.context.scene, name)
        legs, cs, up = found_contacts(ext, obj)
        leg_bones = [b for leg in legs for b in (leg.upper, leg.lower, leg.end)]
        results["before"] = positions(obj, frames, leg_bones)
        call(blender, obj, op, contacts=contacts, bones=bones, **props)
        results[contacts] = positions(obj, frames, leg_bones)
    return frames, legs, cs, up, results["before"], results[False], results[True]


# -- the shared walks ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("edit", list(EDITS))
@pytest.mark.parametrize("name", WALKS)
def test_feet_stay_planted_on_mocap_walks(ext, blender, scene, name, edit):
    from aesthetic_edits.contacts import slide

    op, props = EDITS[edit]
    frames, legs, cs, up, before, off, on = edited_both_ways(ext, blender, scene, name, op, props)
    assert len(cs) >= 3 and {c.bone for c in cs} == {leg.end for leg in legs}
    s0 = slide(before[0], frames, cs, up)
    ratio_off, ratio_on = slide(off[0], frames, cs, up) / s0, slide(on[0], frames, cs, up) / s0
    print(f"{name} {edit}: slide after/before {ratio_off:.2f} without contacts, {ratio_on:.2f} with")
    assert ratio_off > SLIDE_TARGET, "the edit should disturb the feet (else this test proves nothing)"
    assert ratio_on <= SLIDE_TARGET


PAIRS = [(n, e) for n in WALKS for e in EDITS]


@pytest.mark.parametrize("name,edit", PAIRS)
def test_contacts_ease_in_and_out_without_pops(ext, blender, scene, name, edit):
    """No leg bone turns from one frame to the next more than 5 degrees beyond what the original or the edit
    without contacts turns there."""
    op, props = EDITS[edit]
    frames, legs, cs, up, before, off, on = edited_both_ways(ext, blender, scene, name, op, props)
    extra = world_turns(on[1]) - np.maximum(world_turns(before[1]), world_turns(off[1]))
    print(f"{name} {edit}: worst extra turn {extra.max():.2f} degrees")
    assert extra.max() <= 5.0


@pytest.mark.parametrize("name,edit", PAIRS)
def test_contacts_ease_in_and_out_without_joint_pops(ext, blender, scene, name, edit):
    """The same, turn by turn relative to the parent (what an animator sees of a knee in the Graph Editor, and what
    a fresh user measured from the pose bones' basis): a world turn can hide a knee's pop, since the thigh's own
    turn goes the other way."""
    op, props = EDITS[edit]
    frames, legs, cs, up, before, off, on = edited_both_ways(ext, blender, scene, name, op, props)
    obj = blender.context.active_object
    bones = [b for leg in legs for b in (leg.upper, leg.lower, leg.end)]
    turns = [joint_turns(obj, m[1], bones) for m in (before, off, on)]
    joint = turns[2] - np.maximum(turns[0], turns[1])
    f, b = np.unravel_index(int(np.argmax(joint)), joint.shape)
    print(f"{name} {edit}: worst extra joint turn {joint.max():.2f} degrees ({bones[b]}, frame {frames[f]:.0f} to "
          f"{frames[f] + 1:.0f})")
    assert joint.max() <= 5.0


def test_contacts_leave_the_rest_of_the_edit_alone(ext, blender, scene):
    """Contacts change the legs (and the root only where a leg cannot reach); arms, spine and head keep the edit's
    keys bit for bit, so the edit still shows as much as without contacts."""
    import blendutil as bu

    snaps = {}
    for contacts in (False, True):
        blender.ops.wm.read_homefile(use_empty=True)
        obj, frames = take(blender.context.scene, "cmu_12_01_walk.bvh")
        call(blender, obj, "amplitude", contacts=contacts, factor=1.5)
        snaps[contacts] = bu.snapshot(obj.animation_data.action)
    legs = ("UpLeg", "Leg", "Foot", "Toe")
    changed = [k for k in snaps[True] if isinstance(k, tuple) and bu.differences(
        {k: snaps[False][k]}, {k: snaps[True][k]})]
    assert changed
    for _, path, _ in changed:
        assert any(tag in path for tag in legs) or path == 'pose.bones["Hips"].location', path


def test_switch_off_is_exactly_the_edit_without_contacts(ext, blender, scene, monkeypatch):
    import blendutil as bu

    snaps = []
    for way in ("switch off", "no contacts code"):
        blender.ops.wm.read_homefile(use_empty=True)
        obj, _ = take(blender.context.scene, "cmu_12_01_walk.bvh")
        if way == "no contacts code":
            monkeypatch.setattr(ext.operators.run, "with_contacts",
                                lambda edits, action, enabled, notes=None: list(edits))
            call(blender, obj, "amplitude", contacts=True, factor=1.5)
            monkeypatch.undo()
        else:
            call(blender, obj, "amplitude", contacts=False, factor=1.5)
        snaps.append(bu.snapshot(obj.animation_data.action))
    # Every key bit for bit, and the recorded pose structure (the originals' ID property holds a pointer, whose
    # text differs between two files, so it is compared through the keys it restores elsewhere).
    assert bu.differences(snaps[0], snaps[1], ignore_props=True) == []
    assert snaps[0]["__props__"]["aesthetic_structure"] == snaps[1]["__props__"]["aesthetic_structure"]


@pytest.mark.parametrize("op,props", [("amplitude", {"factor": 1.0}), ("succession", {"offset": 0.0}),
                                      ("extent", {"factor": 1.0})])
def test_neutral_edit_with_contacts_changes_nothing(ext, blender, scene, op, props):
    import blendutil as bu

    obj, _ = take(scene, "bandai_walk_normal_002.bvh")
    before = bu.snapshot(obj.animation_data.action)
    call(blender, obj, op, contacts=True, **props)
    assert bu.differences(before, bu.snapshot(obj.animation_data.action)) == []


def test_contacts_move_only_disturbed_limbs_and_say_which_bones_outside_the_selection(ext, blender, scene):
    import blendutil as bu

    run = ext.operators.run
    E = ext.aesthetic_edits.edits
    obj, _ = take(scene, "cmu_12_01_walk.bvh")
    before = bu.snapshot(obj.animation_data.action)
    arms = frozenset({"LeftArm", "LeftForeArm", "RightArm", "RightForeArm"})
    result = run.apply_to_object(obj, [E.Amplitude(factor=1.5)], run.EditOptions(bones=arms))
    after = bu.snapshot(obj.animation_data.action)
    moved = {k[1] for k in after if isinstance(k, tuple) and bu.differences({k: before[k]}, {k: after[k]})}
    assert moved and all(any(a in p for a in ("Arm",)) for p in moved), moved  # the feet were not disturbed
    assert not any("outside the selection" in n for n in result.notes)
    # An edit of the pelvis alone swings both legs: the contacts move them back, and the report names them.
    blender.ops.wm.read_homefile(use_empty=True)
    obj, frames = take(blender.context.scene, "cmu_12_01_walk.bvh")
    legs, cs, up = found_contacts(ext, obj)
    feet = [leg.end for leg in legs]
    p0, _ = positions(obj, frames, feet)
    result = run.apply_to_object(obj, [E.Amplitude(factor=1.5)], run.EditOptions(bones=frozenset({"Hips"})))
    p1, _ = positions(obj, frames, feet)
    from aesthetic_edits.contacts import slide

    assert slide(p1, frames, cs, up) <= SLIDE_TARGET * slide(p0, frames, cs, up)
    note = next(n for n in result.notes if "outside the selection" in n)
    for bone in ("LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot"):
        assert bone in note


# Hand-labelled contacts of bandai_walk_normal_002 (30 fps take, one key per frame): labelled by looking at a plot
# of each foot's height above the floor (the lower of ankle and toe, in leg lengths) and its speed (log scale) from
# the unedited take. A contact runs from the first frame the foot is down (height under about 0.02 leg lengths and
# the speed falling into its low plateau) to the last frame before the speed climbs out of it as the foot pushes
# off. Foot_L is down at the start until it pushes off after frame 7 and lands again at 26; Foot_R lands at 11
# and pushes off after 21.
HAND_LABELS = {"Foot_L": [(1, 7), (26, 31)], "Foot_R": [(11, 21)]}


def test_contact_detection_agrees_with_hand_labels(ext, scene):
    obj, _ = take(scene, "bandai_walk_normal_002.bvh")
    _, cs, _ = found_contacts(ext, obj)
    found = {b: sorted((c.start, c.end) for c in cs if c.bone == b) for b in HAND_LABELS}
    for bone, labels in HAND_LABELS.items():
        assert len(found[bone]) == len(labels), (bone, found[bone])
        for (a, b), (fa, fb) in zip(labels, found[bone]):
            assert abs(fa - a) <= 2 and abs(fb - b) <= 2, (bone, (a, b), (fa, fb))


def test_contact_detection_is_the_same_whatever_the_scale_and_up_axis(ext, scene):
    """The same take scaled 100x and lying on its side (up along -Y) has the same contacts."""
    C = ext.aesthetic_edits.contacts
    obj, _ = take(scene, "bandai_walk_normal_002.bvh")
    rep = ext.operators.fcurve_adapter.read(obj).representation
    base = C.detect_foot_contacts(rep)
    turn = np.eye(4)
    turn[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # Z up becomes -Y up
    sk = rep.skeleton
    sk.rest = turn @ sk.rest
    sk.rest[:, :3, 3] *= 100.0
    sk.lengths = sk.lengths * 100.0
    for track in rep.tracks:
        if track.dof.channel == "location":
            track.values = track.values * 100.0  # locations are in the (turned) rest frames: scaled only
    moved = C.detect_foot_contacts(rep)
    assert [(c.bone, c.start, c.end) for c in moved] == [(c.bone, c.start, c.end) for c in base]


# -- user-set contacts -----------------------------------------------------------------------------------------
def test_user_contact_keeps_a_hand_where_it_was(ext, blender, scene):
    obj, frames = take(scene, "cmu_12_01_walk.bvh")
    scene.use_preview_range = True
    scene.frame_preview_end, scene.frame_preview_start = 260, 200  # end first: a start past the end is clamped
    hand = obj.pose.bones["LeftHand"]
    with blender.context.temp_override(object=obj, active_object=obj, active_pose_bone=hand):
        assert blender.ops.aesthetic.add_contact() == {"FINISHED"}
    assert ext.operators.contacts.read_contacts(obj.animation_data.action) == {"LeftHand": [[200.0, 260.0]]}
    inside = frames[(frames >= 200) & (frames <= 260)]
    p0, m0 = positions(obj, inside, ["LeftHand"])
    call(blender, obj, "amplitude", factor=1.5)
    p1, m1 = positions(obj, inside, ["LeftHand"])
    size = obj.data.bones["LeftForeArm"].length
    # Within 0.2% of the forearm: a hanging arm is nearly straight, and the solve stops at 99.9% of full stretch
    # (a locked elbow cannot turn), which leaves the hand a hair short on a few frames.
    assert np.abs(p1["LeftHand"] - p0["LeftHand"]).max() < 2e-3 * size
    r0, r1 = m0[:, 0, :3, :3], m1[:, 0, :3, :3]
    np.testing.assert_allclose(r1 / np.linalg.norm(r1, axis=1, keepdims=True),
                               r0 / np.linalg.norm(r0, axis=1, keepdims=True), atol=1e-3)
    # Without the contact the same edit moves the hand (so the contact is what kept it).
    ext.operators.originals.restore(obj)
    with blender.context.temp_override(object=obj, active_object=obj, active_pose_bone=hand):
        assert blender.ops.aesthetic.clear_contacts() == {"FINISHED"}
    assert ext.operators.contacts.read_contacts(obj.animation_data.action) == {}
    call(blender, obj, "amplitude", factor=1.5)
    p2, _ = positions(obj, inside, ["LeftHand"])
    assert np.abs(p2["LeftHand"] - p0["LeftHand"]).max() > 0.03 * size


def test_user_contacts_are_checked_and_merged(ext, scene):
    import blendutil as bu

    obj = bu.make_rig()
    act = bu.new_action(obj)
    store = ext.operators.contacts
    store.add_contact(act, "forearm.L", 10, 20)
    store.add_contact(act, "forearm.L", 21, 30)
    store.add_contact(act, "forearm.L", 50, 40)
    assert store.read_contacts(act) == {"forearm.L": [[10.0, 30.0], [40.0, 50.0]]}
    act[store.CONTACTS_PROP] = '{"hand.L": [[5, 2]]}'
    with pytest.raises(ValueError, match="unreadable contacts"):
        store.read_contacts(act)


# -- keyed walks -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("edit", list(EDITS))
def test_keyed_walk_on_demo_character_keeps_its_feet(ext, blender, scene, edit):
    """Keys every 2 frames: the contacts hold at the keys inside them; between keys Blender's interpolation of the
    solved keys follows them closely (measured on every frame here)."""
    from aesthetic_edits.contacts import slide
    from demo import character, walk

    op, props = EDITS[edit]
    frames = np.arange(1, 74)
    out = {}
    for contacts in (False, True):
        blender.ops.wm.read_homefile(use_empty=True)
        obj = character.build_default_character()
        walk.make_walk(obj)
        legs, cs, up = found_contacts(ext, obj)
        assert {leg.end for leg in legs} == {"foot.L", "foot.R"}
        out["before"] = positions(obj, frames, ["foot.L", "foot.R"])[0]
        call(blender, obj, op, contacts=contacts, **props)
        out[contacts] = positions(obj, frames, ["foot.L", "foot.R"])[0]
    s0 = slide(out["before"], frames, cs, up)
    r_off, r_on = slide(out[False], frames, cs, up) / s0, slide(out[True], frames, cs, up) / s0
    print(f"demo walk {edit}: slide after/before {r_off:.2f} without contacts, {r_on:.2f} with")
    if edit != "amplitude 0.6":  # smaller leg swings shrink the keyed original's own between-key drift too
        assert r_off > SLIDE_TARGET
    assert r_on <= SLIDE_TARGET


# -- Rigify: a keyed walk on the IK feet -----------------------------------------------------------------------
def key_rigify_walk(bu, rig):
    """The demo walk's plan keyed on Rigify's controls: `torso` location carries the body, `foot_ik.L/.R` location
    and rotation place the feet (toes up in the swing); keys every 2 frames. The FK leg controls are not keyed."""
    from aesthetic_edits import rotations as rot
    from demo import walk

    at, _, end = walk.schedule()
    frames = np.arange(1, end + 1, 2, dtype=float)
    bu.new_action(rig, "Walk")

    def rest(bone):
        return np.array(rig.data.bones[bone].matrix_local)[:3, :3]

    torso, feet, turns = [], {"L": [], "R": []}, {"L": [], "R": []}
    for f in frames:
        hips, ankles = at(f)
        torso.append(np.array([0.0, hips[0], hips[1] - (walk.HIPS_REST[1] - 0.11)]) @ rest("torso"))
        for side in "LR":
            bone = f"foot_ik.{side}"
            feet[side].append(np.array([0.0, ankles[side][0], ankles[side][1] - walk.ANKLE_HEIGHT]) @ rest(bone))
            lift = (ankles[side][1] - walk.ANKLE_HEIGHT) / 0.10
            world = rot.quat_to_matrix(rot.quat_exp(np.array([np.radians(-25) * lift, 0, 0])))
            turns[side].append(rot.matrix_to_quat(rest(bone).T @ world @ rest(bone)))
    bu.key_bone(rig, "torso", frames, np.array(torso), channel="location")
    for side in "LR":
        pb = rig.pose.bones[f"foot_ik.{side}"]
        bu.key_bone(rig, pb.name, frames, np.array(feet[side]), channel="location")
        bu.key_bone(rig, pb.name, frames, rot.quat_to_rotation_mode(np.array(turns[side]), pb.rotation_mode))


@pytest.mark.slow
def test_rigify_walk_on_ik_feet_moves_the_ik_controls(ext, blender, scene, rigify_file):
    """A succession from the torso delays the feet (their landings fall inside the original's contacts, and they
    slide); with contacts the IK controls are keyed back onto the original's feet, and the FK legs stay unkeyed."""
    import blendutil as bu
    from aesthetic_edits.contacts import slide

    feet = ["foot_ik.L", "foot_ik.R", "DEF-foot.L", "DEF-foot.R"]
    frames = np.arange(1, 74, dtype=float)
    out = {}
    for contacts in (False, True):
        blender.ops.wm.open_mainfile(filepath=str(rigify_file))
        blender.context.scene.render.fps = FPS
        rig = blender.data.objects["rig"]
        key_rigify_walk(bu, rig)
        rep = ext.operators.fcurve_adapter.read(rig).representation
        found = ext.aesthetic_edits.edits.contacts.chains_and_contacts(rep, rep, True, None)
        assert sorted(limb.bone for limb, _ in found) == ["foot_ik.L", "foot_ik.R"]
        cs = [c for _, own in found for c in own]
        assert len(cs) >= 5
        out["before"] = positions(rig, frames, feet)[0]
        run = ext.operators.run
        result = run.apply_to_object(rig, [ext.aesthetic_edits.edits.Succession(offset=0.25, root="torso")],
                                     run.EditOptions(contacts=contacts))
        out[contacts] = positions(rig, frames, feet)[0]
        paths = {fc.data_path for fc in bu.channelbag(rig).fcurves}
        assert not any("_fk" in p or "thigh" in p or "shin" in p for p in paths), paths
        if contacts:
            assert {p for p in result.written} >= {'pose.bones["foot_ik.L"].location',
                                                   'pose.bones["foot_ik.R"].location'}
    for bone in feet:  # the controls, and the deforming feet that Blender's IK puts there
        side = bone[-1]
        own = [type(c)(bone, c.start, c.end) for c in cs if c.bone.endswith(side)]
        s0, s_off, s_on = (slide(out[k], frames, own, np.array([0.0, 0.0, 1.0])) for k in ("before", False, True))
        print(f"rigify walk {bone}: slide {s0:.4f} m before, {s_off:.4f} m without contacts, {s_on:.4f} m with")
        assert s_off > 0.2  # the edit slides the feet by tens of centimetres
        assert s_on <= SLIDE_TARGET * s0 + 1e-3  # the original's own slide (about zero) plus a millimetre
        # Every frame the original foot stands still (from the evaluated pose, not from the detector: a contact
        # found late would hide its first frames), landing frames included, the foot is where it was.
        still = np.linalg.norm(np.diff(out["before"][f"foot_ik.{side}"], axis=0), axis=1) < 1e-6
        stance = np.r_[still, False] | np.r_[False, still]
        off = np.linalg.norm(out[True][bone] - out["before"][bone], axis=1)[stance]
        print(f"rigify walk {bone}: {int(stance.sum())} stance frames, worst {off.max():.5f} m off its plant")
        assert stance.sum() >= 40 and off.max() <= 1e-4


def test_short_lifts_between_contacts_are_held_through_without_pops(ext, blender, scene):
    """The gesture take lifts its left foot for 3 frames between two contacts: easing out and back in there
    snapped the leg by 12 degrees more than the edit's own turn (found by `make bench`); now it is held through."""
    frames, legs, cs, up, before, off, on = edited_both_ways(ext, blender, scene, "mixamo_like_gesture.bvh",
                                                             "succession", {"offset": 0.1})
    left = sorted((c.start, c.end) for c in cs if c.bone == "LeftFoot")
    assert any(0 < b[0] - a[1] <= 4 for a, b in zip(left, left[1:])), left  # the short lift is there
    extra = world_turns(on[1]) - np.maximum(world_turns(before[1]), world_turns(off[1]))
    assert extra.max() <= 5.0


def test_hips_come_down_where_a_leg_cannot_reach_and_the_report_says_so(ext, scene):
    """A 0.08 s succession on the short Bandai walk pulls the delayed feet out of reach: the hips come down a
    little; with hip lowering off, the report says which contacts could not be kept."""
    run = ext.operators.run
    E = ext.aesthetic_edits.edits
    notes = {}
    for lower in (True, False):
        import bpy

        bpy.ops.wm.read_homefile(use_empty=True)
        obj, _ = take(bpy.context.scene, "bandai_walk_normal_002.bvh")
        edits = [E.Succession(offset=0.08), E.Contacts(lower_hips=lower)]
        result = run.apply_to_object(obj, edits, run.EditOptions())  # given explicitly: not added a second time
        notes[lower] = result.notes
        written = set(result.written)
        assert ('pose.bones["joint_Root"].location' in written) == lower
    assert any("hips lowered" in n for n in notes[True])
    assert not any("cannot reach" in n for n in notes[True])
    assert any("contact not kept" in n and "cannot reach" in n for n in notes[False])


def test_feet_stay_planted_on_euler_mocap(ext, blender, scene):
    """The same walk imported with its native Euler rotations (ZYX): the solve writes continuous Euler keys."""
    from aesthetic_edits.contacts import slide

    out = {}
    for contacts in (False, True):
        blender.ops.wm.read_homefile(use_empty=True)
        rigs.require_mocap()
        blender.context.scene.render.fps = FPS
        obj = rigs.import_bvh("cmu_12_01_walk.bvh", rotate_mode="NATIVE")
        assert obj.pose.bones["LeftUpLeg"].rotation_mode == "ZYX"
        start, end = obj.animation_data.action.frame_range
        frames = np.arange(start, end + 1)
        legs, cs, up = found_contacts(ext, obj)
        feet = [leg.end for leg in legs]
        out["before"] = positions(obj, frames, feet)[0]
        call(blender, obj, "amplitude", contacts=contacts, factor=1.5)
        out[contacts] = positions(obj, frames, feet)[0]
    s0 = slide(out["before"], frames, cs, up)
    assert slide(out[False], frames, cs, up) / s0 > SLIDE_TARGET
    assert slide(out[True], frames, cs, up) / s0 <= SLIDE_TARGET


@pytest.mark.parametrize("factor", [1.5, 0.6])
@pytest.mark.parametrize("name", WALKS)
def test_walk_amplitude_keeps_the_feet_while_the_arm_swing_scales_with_the_factor(ext, blender, scene, name,
                                                                                  factor):
    """Issue 8's combined target, as an animator meets it (the operator's defaults: Loop Auto, Keep Contacts on):
    the feet slide at most 1.2x the original's own slide during its contacts, while the arm swing still scales with
    the factor within 15% (the median range ratio of the arm bones that swing more than 10 degrees)."""
    from aesthetic_edits.contacts import slide
    from aesthetic_edits.limbs import find_arm_chains
    from test_amplitude_dense import range_ratios
    from test_edits_blender import local_rotations

    obj, frames = take(scene, name)
    legs, cs, up = found_contacts(ext, obj)
    leg_bones = [b for leg in legs for b in (leg.upper, leg.lower, leg.end)]
    arms = [b for chain in find_arm_chains(ext.operators.fcurve_adapter.read(obj).representation.skeleton)
            for b in (chain.upper, chain.fore)]
    before_feet, before_arms = positions(obj, frames, leg_bones)[0], local_rotations(obj, frames, arms)
    bpy = blender
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        assert bpy.ops.aesthetic.amplitude(only_selected=False, factor=factor) == {"FINISHED"}
    after_feet, after_arms = positions(obj, frames, leg_bones)[0], local_rotations(obj, frames, arms)
    ratio = slide(after_feet, frames, cs, up) / slide(before_feet, frames, cs, up)
    swing = range_ratios(before_arms, after_arms)
    assert len(swing) >= 2, f"the arms barely swing in {name}: {swing}"
    median = float(np.median(list(swing.values())))
    print(f"\n{name} amplitude {factor}: feet slide {ratio:.2f}x, arm swing median {median:.2f} ({swing})")
    assert ratio <= SLIDE_TARGET
    assert median == pytest.approx(factor, rel=0.15)


def test_user_contacts_past_the_action_are_kept_to_it(ext, blender, scene):
    """Found by a fresh user: a hand pinned over frames 25-60 of the 1-31 walk keyed the arm out to frame 60, and
    `add_contact(-100, -50)` was accepted. A pin is kept to the action's frames, with a note; one wholly outside it
    is refused."""
    obj, frames = take(scene, "bandai_walk_normal_002.bvh")
    act = obj.animation_data.action
    store = ext.operators.contacts
    with pytest.raises(ValueError, match="outside action"):
        store.add_contact(act, "Hand_L", -100, -50)
    start, end = act.frame_range
    store.add_contact(act, "Hand_L", 25, 60)
    run, E = ext.operators.run, ext.aesthetic_edits.edits
    result = run.apply_to_object(obj, [E.Amplitude(factor=1.5)], run.EditOptions())
    assert tuple(act.frame_range) == (start, end), "the pin lengthened the action"
    assert any("'Hand_L' over frames 25-60 runs past the action" in n for n in result.notes), result.notes


# -- stacked edits: a second call on a result with contacts ----------------------------------------------------
STACKS = {
    "succession then amplitude 0.6": [("succession", {"offset": 0.08}), ("amplitude", {"factor": 0.6})],
    "succession then amplitude 1.5": [("succession", {"offset": 0.08}), ("amplitude", {"factor": 1.5})],
    "succession then succession": [("succession", {"offset": 0.08}), ("succession", {"offset": 0.08})],
}
STACK_CASES = [(n, s) for n in WALKS for s in STACKS]


@pytest.mark.parametrize("name,stack", STACK_CASES)
def test_stacked_edits_keep_the_feet_planted(ext, blender, scene, name, stack):
    """Two calls, each with contacts (the operator's defaults) and each applied (the edit stack would otherwise run
    amplitude before succession, its stage order): after each, the feet slide at most 1.2x during the
    unedited take's contacts, and during the contacts of the result the call started from (found on it as the
    call finds them). A succession's delayed joints hold the action's end for several frames, which used to make
    the second call find almost no contacts on the first result (6x to 11x slides on the Bandai walk)."""
    from aesthetic_edits.contacts import slide

    obj, frames = take(scene, name)
    legs, cs, up = found_contacts(ext, obj)
    feet = [leg.end for leg in legs]
    frames = np.arange(frames[0], frames[-1] + 40)  # the edits move the action's end later
    first = before = positions(obj, frames, feet)[0]
    before_cs = cs
    for op, props in STACKS[stack]:
        call(blender, obj, op, **props)
        with blender.context.temp_override(object=obj, active_object=obj):  # each call on the previous result:
            assert blender.ops.aesthetic.stack_apply() == {"FINISHED"}  # baked, as the edit stack would reorder
        after = positions(obj, frames, feet)[0]
        vs_unedited = slide(after, frames, cs, up) / slide(first, frames, cs, up)
        vs_previous = slide(after, frames, before_cs, up) / slide(before, frames, before_cs, up)
        print(f"{name} {stack}, {op}: slide {vs_unedited:.2f}x on the unedited take's contacts, "
              f"{vs_previous:.2f}x on the previous result's")
        assert vs_unedited <= SLIDE_TARGET and vs_previous <= SLIDE_TARGET
        before, before_cs = after, found_contacts(ext, obj)[1]
        assert {c.bone for c in before_cs} == set(feet) and len(before_cs) >= len(cs)


@pytest.mark.parametrize("prefix", ["Char_", "Char ", "Hero."])
def test_legs_are_found_under_a_character_prefix(ext, blender, scene, prefix):
    """Found by a fresh user: renaming the walk's bones `Char_UpperLeg_L` (or `Hero.UpperLeg_L`) silently turned
    contacts off, and the feet slid 4.85x."""
    from aesthetic_edits.contacts import slide

    obj, frames = take(scene, "bandai_walk_normal_002.bvh")
    legs, cs, up = found_contacts(ext, obj)
    feet = [leg.end for leg in legs]
    before = positions(obj, frames, feet)[0]
    for bone in obj.data.bones:
        bone.name = prefix + bone.name
    renamed = found_contacts(ext, obj)[0]
    assert [leg.end for leg in renamed] == [prefix + f for f in feet]
    call(blender, obj, "amplitude", factor=1.5, loop="OFF")
    after = positions(obj, frames, [prefix + f for f in feet])[0]
    after = {f: after[prefix + f] for f in feet}
    assert slide(after, frames, cs, up) / slide(before, frames, cs, up) <= SLIDE_TARGET


def test_a_leg_that_cannot_be_found_is_said(ext, blender, scene):
    obj, frames = take(scene, "bandai_walk_normal_002.bvh")
    for bone in obj.data.bones:  # one leg in German: Oberschenkel > Unterschenkel > Fuss
        bone.name = {"UpperLeg_R": "Oberschenkel_R", "LowerLeg_R": "Unterschenkel_R", "Foot_R": "Fuss_R"}.get(
            bone.name, bone.name)
    run, E = ext.operators.run, ext.aesthetic_edits.edits
    result = run.apply_to_object(obj, [E.Amplitude(factor=1.5)], run.EditOptions())
    assert any("no keyed R leg found to keep its foot planted" in n for n in result.notes), result.notes


def test_clear_contacts_clears_the_selected_bones_and_names_them(ext, blender, scene):
    """Found by a fresh user: with bones selected, Clear Contacts named only the active bone. It now clears the
    selected bones' contacts (the active bone's when none is selected) and names those it cleared."""
    obj, _ = take(scene, "bandai_walk_normal_002.bvh")
    act = obj.animation_data.action
    store = ext.operators.contacts
    for bone in ("Hand_L", "Hand_R", "Head"):
        store.add_contact(act, bone, 5, 10)
    chosen = [obj.pose.bones["Hand_L"], obj.pose.bones["Hand_R"]]
    with blender.context.temp_override(object=obj, active_object=obj, active_pose_bone=chosen[0],
                                       selected_pose_bones=chosen):
        assert blender.ops.aesthetic.clear_contacts() == {"FINISHED"}
    assert store.read_contacts(act) == {"Head": [[5.0, 10.0]]}
