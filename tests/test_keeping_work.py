# SPDX-License-Identifier: GPL-3.0-or-later
"""Never losing an animator's work through the adapter (issue 6, items 1, 2, 14, 16, 19, 22): tension that travels
with its keys, originals per action and slot, hand edits kept at restore, any bone name, keys Blender cannot store,
curves outside the edit set, locked and muted curves, library overrides."""

from __future__ import annotations

import numpy as np
import pytest

from test_operators import call, keyed


@pytest.fixture
def bu(scene):
    import blendutil

    return blendutil


def slot_keys(snap: dict, slot) -> dict:
    return {k: v for k, v in snap.items() if isinstance(k, tuple) and k[0] == slot.handle}


def changed_paths(bu, before: dict, after: dict) -> set[str]:
    return {k[1] for k in before if isinstance(k, tuple) and bu.differences({k: before[k]}, {k: after.get(k, {})})}


def hand_edit(bu, obj, path='pose.bones["spine"].rotation_euler', index=0, key=1, by=0.25):
    """What an animator does in the Graph Editor: move one key, let Blender recompute the handles."""
    fc = next(f for f in bu.channelbag(obj).fcurves if f.data_path == path and f.array_index == index)
    fc.keyframe_points[key].co.y += by
    fc.update()


# -- item 1: tension travels with its transition elements ----------------------------------------------------------
def no_holds(bu):
    """Transitions that share their keys (no holds): a succession splits those keys."""
    obj = bu.make_rig()
    bu.new_action(obj, "Wave")
    frames = np.array([1, 12, 24, 36], float)
    q = np.array([[1, 0, 0, 0], [0.92388, 0.38268, 0, 0], [0.96593, 0, 0.25882, 0], [1, 0, 0, 0]])
    for bone in ("hips", "upper_arm.L", "upper_arm.R", "forearm.R"):
        bu.key_bone(obj, bone, frames, q)
    bu.key_bone(obj, "spine", frames, np.radians([[0, 0, 0], [20, 5, 0], [-10, 0, 5], [0, 0, 0]]))
    bu.key_bone(obj, "forearm.L", frames, np.radians([[0, 0, 0], [40, 0, 0], [10, 0, 0], [0, 0, 0]]))
    return obj


@pytest.mark.parametrize("rig", ["holds", "shared keys", "loop"])
def test_tension_survives_a_later_succession_on_every_transition(ext, bu, blender, rig):
    """Also on a declared loop, where the succession wraps keys round from the end to the start."""
    obj = keyed(bu) if rig == "holds" else no_holds(bu)
    loop = dict(loop='ON') if rig == "loop" else {}
    fa, ae = ext.operators.fcurve_adapter, ext.aesthetic_edits
    assert call(blender, "tension", obj, only_selected=False, value=0.9) == {"FINISHED"}
    times_before = {t.dof.data_path: t.times.copy() for t in fa.read(obj).representation.tracks}
    offsets = dict(offsets="0.05, 0.15, 0.1") if rig == "shared keys" else dict(offset=0.1)  # unequal: keys split
    assert call(blender, "succession", obj, only_selected=False, **offsets, **loop) == {"FINISHED"}
    mapping = fa.read(obj)
    action = ae.build_action(mapping.action.name, mapping.representation, mapping.markers,
                             tolerance=np.radians(4.0), structure=fa.read_structure(mapping.action))
    moved = [t for t in mapping.representation.tracks if not np.array_equal(t.times, times_before[t.dof.data_path])]
    assert len(moved) >= 5, "the succession must retime most tracks for this test to mean anything"
    if rig == "shared keys":
        assert any(len(t.times) > len(times_before[t.dof.data_path]) for t in moved), "no key was split"
    checked = 0
    for i in range(len(action.tracks)):
        for element in action.elements(i):
            assert element.tension == pytest.approx(0.9), f"{element.label} lost its tension"
            checked += 1
    assert checked >= 2 * len(action.tracks)


def test_tension_is_kept_per_slot(ext, bu, blender):
    obj, other = two_slot_rigs(bu, blender)
    fa = ext.operators.fcurve_adapter
    assert call(blender, "tension", obj, only_selected=False, value=0.8) == {"FINISHED"}
    assert all(np.isnan(t.tension).all() for t in fa.read(other).representation.tracks)
    assert any(np.isclose(t.tension, 0.8).any() for t in fa.read(obj).representation.tracks)


# -- item 2: originals per action and slot; hand edits are never dropped without a word ----------------------------
def test_a_copied_action_restores_its_own_copy_of_the_original_with_hand_edits(ext, bu, blender):
    """Issue 10: a copy gets its own copy of the edit stack and of the original (before this, a copy took its own
    original at its first edit). Hand edits on the copy are kept, and said, at its next edit and at restore."""
    obj = keyed(bu)
    originals = ext.operators.originals
    a = obj.animation_data.action
    a_before = bu.snapshot(a)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.5) == {"FINISHED"}
    a_edited = bu.snapshot(a)
    b = a.copy()
    obj.animation_data.action = b
    obj.animation_data.action_slot = b.slots[0]
    assert not originals.has_original(obj), "a copy does not share its source's original"
    hand_edit(bu, obj)
    b_by_hand = bu.snapshot(b)
    assert call(blender, "succession", obj, only_selected=False, offset=0.2) == {"FINISHED"}
    assert originals.has_original(obj) and originals.original_of(obj) != originals.original_of_action(a, a.slots[0])
    assert bu.differences(a_before, bu.snapshot(originals.original_of(obj)), ignore_props=True) == []
    assert bu.differences(b_by_hand, bu.snapshot(blender.data.actions[f"{b.name} [hand edits]"]),
                          ignore_props=True) == []
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    assert bu.differences(a_before, bu.snapshot(b), ignore_props=True) == [], "B is back as its original"
    assert any("[before restore]" in x.name for x in blender.data.actions), "B's hand edits stay restorable"
    assert bu.differences(a_edited, bu.snapshot(a)) == [], "A is untouched by B's edit and restore"
    obj.animation_data.action = a
    obj.animation_data.action_slot = a.slots[0]
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    assert bu.differences(a_before, bu.snapshot(a), ignore_props=True) == []


def two_slot_rigs(bu, blender):
    obj = keyed(bu, "Rig")
    act = obj.animation_data.action
    other = bu.make_rig("Rig2")
    slot = act.slots.new(id_type='OBJECT', name="Rig2")
    act.layers[0].strips[0].channelbag(slot, ensure=True)
    other.animation_data_create()
    other.animation_data.action = act
    other.animation_data.action_slot = slot
    frames = np.array([1, 12, 32], float)  # frames shared with the first rig's keys
    q = np.array([[1, 0, 0, 0], [0.86603, 0, 0.5, 0], [0.96593, 0.25882, 0, 0]])
    for bone in ("hips", "upper_arm.L", "forearm.R"):
        bu.key_bone(other, bone, frames, q)
    bu.key_bone(other, "spine", frames, np.radians([[0, 0, 0], [30, 0, 0], [-10, 5, 0]]))
    return obj, other


def test_two_slots_of_one_action_keep_their_own_originals(ext, bu, blender):
    obj, other = two_slot_rigs(bu, blender)
    act = obj.animation_data.action
    s1, s2 = obj.animation_data.action_slot, other.animation_data.action_slot
    first = bu.snapshot(act)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.6) == {"FINISHED"}
    assert not ext.operators.originals.has_original(other)
    hand_edit(bu, other)
    second_before = bu.snapshot(act)
    assert call(blender, "amplitude", other, only_selected=False, factor=0.5) == {"FINISHED"}
    one_edited = slot_keys(bu.snapshot(act), s1)
    assert bu.differences(slot_keys(second_before, s2), slot_keys(bu.snapshot(act), s2))
    assert call(blender, "restore_original", other) == {"FINISHED"}
    after = bu.snapshot(act)
    assert bu.differences(slot_keys(second_before, s2), slot_keys(after, s2)) == [], "slot 2 as before its edit"
    assert bu.differences(one_edited, slot_keys(after, s1)) == [], "restoring slot 2 left slot 1 alone"
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    after = bu.snapshot(act)
    assert bu.differences(slot_keys(first, s1), slot_keys(after, s1)) == []
    assert bu.differences(slot_keys(second_before, s2), slot_keys(after, s2)) == []


@pytest.mark.parametrize("when", ["after the last edit", "between two edits", "curves deleted and added"])
def test_hand_edits_after_an_edit_are_kept_and_reported_at_restore(ext, bu, blender, when):
    obj = keyed(bu)
    act = obj.animation_data.action
    original = bu.snapshot(act)
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.4) == {"FINISHED"}
    if when == "curves deleted and added":
        cb = bu.channelbag(obj)
        cb.fcurves.remove(next(f for f in cb.fcurves if f.data_path == 'pose.bones["spine"].rotation_euler'))
        bu.key_bone(obj, "spine", [1, 10], [[0, 0, 0], [0.5, 0, 0]], channel="location")
    else:
        hand_edit(bu, obj, 'pose.bones["forearm.L"].rotation_euler', 0, 2, 0.3)
    if when == "between two edits":
        assert call(blender, "amplitude", obj, bones=["hips"], factor=1.2) == {"FINISHED"}
    by_hand = bu.snapshot(act)
    if when == "between two edits":  # through the operator: a warning, not an error
        assert call(blender, "restore_original", obj) == {"FINISHED"}
    else:
        action, notes = ext.operators.originals.restore(obj)
        assert len(notes) == 1 and "by hand" in notes[0] and "[before restore]" in notes[0]
    assert bu.differences(original, bu.snapshot(act), ignore_props=True) == []
    kept = blender.data.actions[f"{act.name} [before restore]"]
    assert kept.use_fake_user
    assert bu.differences(by_hand, bu.snapshot(kept), ignore_props=True) == [], "the hand edits stay restorable"
    # The slot is its original again: the original is released, and a second restore has nothing to do.
    n = len(blender.data.actions)
    assert not ext.operators.originals.has_original(obj) and f"{act.name} [original]" not in blender.data.actions
    with pytest.raises(ext.operators.fcurve_adapter.MappingError, match="has not been edited: nothing to restore"):
        ext.operators.originals.restore(obj)
    assert len(blender.data.actions) == n


def test_restore_from_the_older_single_pointer_format(ext, bu, blender):
    """Files saved before originals were per slot hold one `aesthetic_original` pointer on the action."""
    obj = keyed(bu)
    act = obj.animation_data.action
    before = bu.snapshot(act)
    old = act.copy()
    old.name, old.use_fake_user = "Wave [original]", True
    act["aesthetic_original"] = old
    hand_edit(bu, obj)  # stands for the edits made with the older version
    copy = act.copy()  # its copy holds the same pointer, but it is not the copy's original
    originals = ext.operators.originals
    assert originals.has_original(obj)
    action, notes = originals.restore(obj)
    assert bu.differences(before, bu.snapshot(act), ignore_props=True) == []
    assert len(notes) == 1 and "older version" in notes[0]
    assert "aesthetic_original" not in act and not originals.has_original(obj), "restored: the original released"
    assert "Wave [original]" not in blender.data.actions, "no one else uses it (the copy's pointer is not its own)"
    obj.animation_data.action = copy
    obj.animation_data.action_slot = copy.slots[0]
    assert not originals.has_original(obj)


# -- item 14: every bone name Blender allows --------------------------------------------------------------------
ODD = ['neck\\x', 'arm "q".L', 'ü b[1].x', 'back\\\\slash"', "dots.and spaces"]


def test_odd_bone_names_are_read_and_edited(ext, bu, blender):
    rig = [("hips", None, (0, 0, 1.0), (0, 0, 1.2), "QUATERNION")]
    rig += [(name, "hips", (0, 0, 1.2 + 0.2 * i), (0, 0, 1.4 + 0.2 * i), "QUATERNION") for i, name in enumerate(ODD)]
    obj = bu.make_rig("Odd", rig)
    bu.new_action(obj, "Odd")
    frames = np.array([1, 10, 20], float)
    for name, *_ in rig:
        bu.key_bone(obj, name, frames, [[1, 0, 0, 0], [0.92388, 0.38268, 0, 0], [0.96593, 0, 0.25882, 0]],
                    channel=None)
    fa = ext.operators.fcurve_adapter
    paths = {fc.data_path for fc in bu.channelbag(obj).fcurves}
    for name in ODD:  # Blender escapes the names in paths as the adapter does
        assert obj.pose.bones[name].path_from_id("rotation_quaternion") in paths
        assert fa.bone_path(name, "rotation_quaternion") in paths
    bones = {t.dof.bone for t in fa.read(obj).representation.tracks}
    assert bones == {r[0] for r in rig}
    before = bu.snapshot(obj.animation_data.action)
    assert call(blender, "amplitude", obj, bones=ODD[:3], factor=1.5) == {"FINISHED"}
    assert {fa.bone_of_path(p)[0] for p in changed_paths(bu, before, bu.snapshot(obj.animation_data.action))} \
        == set(ODD[:3])


# -- item 16: keys Blender cannot store -------------------------------------------------------------------------
def test_values_or_handles_beyond_float32_are_refused_with_nothing_written(ext, bu, blender):
    obj = keyed(bu)
    fa, run = ext.operators.fcurve_adapter, ext.operators.run
    bu.key_bone(obj, "hips", [1, 12, 20, 32], [[0, 0, 0], [0, 3.0e38, 0], [0, 3.0e38, 0], [0, 0, 0]],
                channel="location", interpolation=1)
    snaps = {a.name: bu.snapshot(a) for a in blender.data.actions}
    n = len(blender.data.actions)
    amplitude = ext.aesthetic_edits.edits.Amplitude(factor=2.0, channels="ROTATION_LOCATION")
    with pytest.raises(ValueError, match="too large"):
        run.apply_to_object(obj, [amplitude], run.EditOptions())
    with pytest.raises(RuntimeError, match="too large"):
        call(blender, "amplitude", obj, only_selected=False, factor=2.0, channels="ROTATION_LOCATION")
    mapping = fa.read(obj)
    track = mapping.representation.tracks[0]
    track.writable().values[0, 0] += 0.01  # a real change, with a handle Blender cannot hold
    track.handle_right[1, 0, 1] = 3.4e39
    with pytest.raises(ValueError, match="right handles on"):
        fa.write(mapping)
    track.handle_right[1, 0, 1] = np.inf
    with pytest.raises(ValueError, match="right handles on"):
        fa.write(mapping)
    assert len(blender.data.actions) == n
    for a in blender.data.actions:
        assert bu.differences(snaps[a.name], bu.snapshot(a)) == [], f"{a.name} changed"


def test_reading_refuses_non_finite_handles(ext, bu, blender):
    obj = keyed(bu)
    fc = bu.channelbag(obj).fcurves[0]
    handles = np.empty(2 * len(fc.keyframe_points), np.float32)
    fc.keyframe_points.foreach_get("handle_left", handles)
    handles[3] = np.inf
    fc.keyframe_points.foreach_set("handle_left", handles)
    with pytest.raises(ext.operators.fcurve_adapter.MappingError, match="NaN or infinite"):
        ext.operators.fcurve_adapter.read(obj)


# -- item 19: only the bones being edited may block an edit ------------------------------------------------------
def test_only_selected_ignores_unusable_curves_of_other_bones(ext, bu, blender):
    obj = keyed(bu)
    bu.write_curve(obj, 'pose.bones["hips"].rotation_euler', 0, [1, 10], [0, 0.5], "hips")  # stale: QUATERNION bone
    bu.write_curve(obj, 'pose.bones["gone"].location', 1, [1, 10], [0, 0.5], "gone")  # a deleted bone
    nan = bu.write_curve(obj, 'pose.bones["neck"].location', 0, [1, 10], [0, 0.5], "neck")
    nan.keyframe_points[1].co.y = float("nan")
    act = obj.animation_data.action
    before = bu.snapshot(act)
    assert call(blender, "amplitude", obj, bones=["spine", "forearm.L"], factor=1.5) == {"FINISHED"}
    changed = changed_paths(bu, before, bu.snapshot(act))
    assert changed == {'pose.bones["spine"].rotation_euler', 'pose.bones["forearm.L"].rotation_euler'}
    with pytest.raises(RuntimeError, match="rotates in QUATERNION mode"):  # the edited bone's own stale keys do block
        call(blender, "amplitude", obj, bones=["hips", "spine"], factor=1.5)
    with pytest.raises(RuntimeError, match="NaN or infinite"):
        call(blender, "amplitude", obj, bones=["neck"], factor=1.5)


# -- item 22: locked and muted curves, library overrides ---------------------------------------------------------
def test_locked_and_muted_curves_are_left_alone_with_a_note(ext, bu, blender):
    obj = keyed(bu)
    cb = bu.channelbag(obj)
    for fc in cb.fcurves:
        if fc.data_path == 'pose.bones["spine"].rotation_euler' and fc.array_index == 1:
            fc.lock = True
        if fc.data_path == 'pose.bones["forearm.L"].rotation_euler' and fc.array_index == 0:
            fc.mute = True
    act = obj.animation_data.action
    before = bu.snapshot(act)
    run = ext.operators.run
    result = run.apply_to_object(obj, [ext.aesthetic_edits.edits.Amplitude(factor=1.5)], run.EditOptions())
    changed = changed_paths(bu, before, bu.snapshot(act))
    assert changed and not changed & {'pose.bones["spine"].rotation_euler', 'pose.bones["forearm.L"].rotation_euler'}
    notes = " ".join(result.notes)
    assert "locked F-curves left alone: spine.rotation_euler" in notes
    assert "muted F-curves left alone: forearm.L.rotation_euler" in notes
    with pytest.raises(ext.operators.fcurve_adapter.MappingError, match="locked F-curves left alone"):
        run.apply_to_object(obj, [ext.aesthetic_edits.edits.Amplitude(factor=1.5)],
                            run.EditOptions(bones=frozenset({"spine"})))


def linked_override(bu, blender, tmp_path):
    obj = keyed(bu)
    collection = blender.data.collections.new("Char")
    blender.context.scene.collection.children.link(collection)
    collection.objects.link(obj)
    blender.context.scene.collection.objects.unlink(obj)
    path = tmp_path / "character.blend"
    blender.ops.wm.save_as_mainfile(filepath=str(path))
    blender.ops.wm.read_homefile(use_empty=True)
    with blender.data.libraries.load(str(path), link=True) as (src, dst):
        dst.collections = ["Char"]
    dst.collections[0].override_hierarchy_create(blender.context.scene, blender.context.view_layer)
    rig = next(o for o in blender.data.objects if o.type == 'ARMATURE' and o.override_library is not None)
    assert rig.animation_data.action.library is not None
    return rig


def test_library_override_with_a_linked_action_says_how_to_make_it_editable(ext, bu, blender, tmp_path):
    rig = linked_override(bu, blender, tmp_path)
    with pytest.raises(ext.operators.fcurve_adapter.MappingError, match="library override.*Make Local"):
        ext.operators.run.apply_to_object(rig, [ext.aesthetic_edits.edits.Amplitude(factor=1.5)],
                                          ext.operators.run.EditOptions())
    with pytest.raises(RuntimeError, match="library override"):
        call(blender, "amplitude", rig, only_selected=False, factor=1.5)


def test_library_override_with_a_local_action_is_edited(ext, bu, blender, tmp_path):
    rig = linked_override(bu, blender, tmp_path)
    linked = rig.animation_data.action
    linked_before = bu.snapshot(linked)
    local = linked.copy()
    assert local.library is None
    rig.animation_data.action = local
    rig.animation_data.action_slot = local.slots[0]
    before = bu.snapshot(local)
    assert call(blender, "amplitude", rig, only_selected=False, factor=1.5) == {"FINISHED"}
    assert bu.differences(before, bu.snapshot(local), ignore_props=True)
    assert bu.differences(linked_before, bu.snapshot(linked)) == []
    assert call(blender, "restore_original", rig) == {"FINISHED"}
    assert bu.differences(before, bu.snapshot(local), ignore_props=True) == []


def test_tension_comes_back_with_restore_and_travels_with_a_copy(ext, bu, blender):
    obj = keyed(bu)
    fa, ae = ext.operators.fcurve_adapter, ext.aesthetic_edits

    def tensions():
        mapping = fa.read(obj)
        action = ae.build_action(mapping.action.name, mapping.representation, mapping.markers,
                                 tolerance=np.radians(4.0), structure=fa.read_structure(mapping.action))
        return [e.tension for i in range(len(action.tracks)) for e in action.elements(i)]

    assert call(blender, "tension", obj, only_selected=False, value=0.9) == {"FINISHED"}
    b = obj.animation_data.action.copy()
    obj.animation_data.action = b
    obj.animation_data.action_slot = b.slots[0]
    assert tensions() == pytest.approx([0.9] * len(tensions())), "a copy keeps its source's tension"
    assert call(blender, "succession", obj, only_selected=False, offset=0.15) == {"FINISHED"}
    assert call(blender, "restore_original", obj) == {"FINISHED"}  # the copy's own copy of the original (issue 10)
    assert all(t is None or t != t for t in tensions()), "restore puts back the original's tension (none)"
    a = blender.data.actions["Wave"]
    obj.animation_data.action = a
    obj.animation_data.action_slot = a.slots[0]
    assert tensions() == pytest.approx([0.9] * len(tensions())), "the source keeps its tension"


def test_an_overridden_action_is_refused_because_its_key_edits_would_be_lost(ext, bu, blender, tmp_path):
    """Checked: keys edited in an action override are back to the library's after save and reload."""
    rig = linked_override(bu, blender, tmp_path)
    rig.animation_data.action = rig.animation_data.action.override_create()
    assert rig.animation_data.action.override_library is not None and rig.animation_data.action.is_editable
    snaps = {a.name: bu.snapshot(a) for a in blender.data.actions}
    with pytest.raises(RuntimeError, match="library override.*lost on reload"):
        call(blender, "amplitude", rig, only_selected=False, factor=1.5)
    assert {a.name: bu.differences(snaps[a.name], bu.snapshot(a)) for a in blender.data.actions} == \
        {name: [] for name in snaps}


# -- the recorded pose structure: per slot, and read afresh when pose markers change ---------------------------------
def test_each_slot_keeps_its_own_pose_structure(ext, bu, blender):
    """Two characters sharing an action through two slots: an edit of one records its poses without replacing the
    other's record, and restoring one leaves the other's record as it was."""
    obj, other = two_slot_rigs(bu, blender)
    fa = ext.operators.fcurve_adapter
    act = obj.animation_data.action
    s1, s2 = obj.animation_data.action_slot, other.animation_data.action_slot
    assert call(blender, "succession", obj, only_selected=False, offset=0.1) == {"FINISHED"}
    assert call(blender, "succession", other, only_selected=False, offset=0.1) == {"FINISHED"}
    one, two = fa.read_structure(act, s1), fa.read_structure(act, s2)
    assert one is not None and two is not None and one != two
    assert set(one["tracks"]) != set(two["tracks"])  # each holds its own rig's DOFs
    assert call(blender, "restore_original", obj) == {"FINISHED"}
    assert fa.read_structure(act, s2) == two


def test_a_cycle_marker_added_after_an_edit_is_honoured(ext, bu, blender):
    """The recorded structure remembers the pose markers it was found with: a `cycle` marker added afterwards makes
    the next edit read the poses afresh, so its cycles (and a ramp over them) are there."""
    obj = keyed(bu)
    act = obj.animation_data.action
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.2) == {"FINISHED"}
    with pytest.raises(RuntimeError, match="at least two cycles"):
        call(blender, "amplitude", obj, only_selected=False, factor=1.0, ramp='REPETITION', factor_to=1.4)
    act.pose_markers.new("cycle").frame = 20
    assert call(blender, "amplitude", obj, only_selected=False, factor=1.0, ramp='REPETITION',
                factor_to=1.4) == {"FINISHED"}
    assert len(ext.operators.fcurve_adapter.read_structure(act, obj.animation_data.action_slot)["cycles"]) == 2
