# SPDX-License-Identifier: GPL-3.0-or-later
"""The promises to animators as properties of random keyed motion in real Blender, for every edit.

Each generated case keys a small rig in every rotation mode (with holds, mixed interpolations and a moving root),
runs one edit through the path the operators use (`operators.run.apply_to_object`) on a random bone set, and checks:
a neutral edit changes nothing; the bones outside the edit stay bit-identical; no key is lost, reordered or made
non-finite; quaternions stay unit; restoring the original gives back every bit. `make soak` runs many more cases.
"""

from __future__ import annotations

import numpy as np
from budget import counted, examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

BONES = ("hips", "spine", "neck", "upper_arm.L", "forearm.L", "upper_arm.R", "forearm.R")


@st.composite
def motions(draw):
    """Key frames, and per bone a rotation per frame (unit quaternions, Euler or axis-angle by its mode)."""
    n = draw(st.integers(3, 7))
    gaps = draw(st.lists(st.integers(2, 14), min_size=n - 1, max_size=n - 1))
    frames = np.concatenate([[1.0], 1.0 + np.cumsum(gaps)])
    seed = draw(st.integers(0, 2**31 - 1))
    bones = draw(st.sets(st.sampled_from(BONES), min_size=2, max_size=len(BONES)))
    holds = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    interpolation = draw(st.sampled_from([2, 2, 1, 0]))  # mostly Bezier
    return frames, seed, sorted(bones), holds, interpolation


EDITS = st.one_of(
    st.builds(lambda o, d: ("succession", dict(offset=o, direction=d)), st.floats(-0.3, 0.3),
              st.sampled_from(["FORWARD", "REVERSE"])),
    st.builds(lambda f, r: ("amplitude", dict(factor=f, reference=r)), st.floats(0.0, 3.0),
              st.sampled_from(["AVERAGE", "REST"])),
    st.builds(lambda f, m: ("extent", dict(factor=f, method=m)), st.floats(0.3, 2.0),
              st.sampled_from(["SHOULDER", "REACH"])),
    st.builds(lambda v: ("tension", dict(value=v)), st.floats(0.0, 1.0)),
    st.sampled_from([("succession", dict(offset=0.0)), ("amplitude", dict(factor=1.0)),
                     ("extent", dict(factor=1.0)), ("extent", dict(factor=1.0, method="REACH"))]),
)


def key_motion(bu, motion):
    import bpy

    frames, seed, bones, holds, interpolation = motion
    rng = np.random.default_rng(seed)
    obj = bu.make_rig("Rig")
    bu.new_action(obj, "Act")
    for bone in bones:
        mode = obj.pose.bones[bone].rotation_mode
        if mode == "QUATERNION":
            q = rng.normal(size=(len(frames), 4)) * [4, 1, 1, 1]
            values = q / np.linalg.norm(q, axis=1, keepdims=True)
        elif mode == "AXIS_ANGLE":
            axis = rng.normal(size=(len(frames), 3))
            values = np.hstack([rng.uniform(-1.2, 1.2, (len(frames), 1)),
                                axis / np.linalg.norm(axis, axis=1, keepdims=True)])
        else:
            values = rng.uniform(-1.0, 1.0, (len(frames), 3))
        for i in range(1, len(frames)):
            if holds[i]:
                values[i] = values[i - 1]
        bu.key_bone(obj, bone, frames, values, interpolation=interpolation)
    bu.key_bone(obj, "hips", frames, rng.uniform(-0.2, 0.2, (len(frames), 3)), channel="location")
    bpy.context.scene.frame_end = int(frames[-1])
    return obj


def touched_by(which: str, params: dict, bones: set[str] | None) -> set[str] | None:
    """The bones an edit may change (None: any): only the edited ones, for every edit (reach bends the elbow alone
    when the upper arm is not edited, and a hand that is not edited turns with its forearm)."""
    return bones


def quaternion_norms(obj, bone: str) -> np.ndarray:
    import blendutil

    cb = blendutil.channelbag(obj)
    curves = [cb.fcurves.find(f'pose.bones["{bone}"].rotation_quaternion', index=i) for i in range(4)]
    if any(c is None for c in curves):
        return np.ones(0)
    keys = []
    for fc in curves:
        buf = np.empty(2 * len(fc.keyframe_points), np.float32)
        fc.keyframe_points.foreach_get("co", buf)
        keys.append(buf[1::2])
    if len({len(k) for k in keys}) != 1:
        return np.ones(0)
    return np.linalg.norm(np.stack(keys, 1), axis=1)


def check_one_edit(obj, edit, bones, animated, before, after) -> None:
    """The promises of one edit call, from the action's snapshots before and after it."""
    import blendutil as bu

    which, params = edit
    may_change = touched_by(which, params, None if bones is None else set(bones) & animated)
    for key in (k for k in before if isinstance(k, tuple)):
        bone = key[1].split('"')[1]
        b, a = before[key], after[key]
        if may_change is not None and bone not in may_change:
            assert bu.differences({key: b}, {key: a}) == [], f"{key} is outside the edit but changed"
            continue
        times = a["co"][0::2]
        assert len(times) >= len(b["co"]) // 2, f"{key} lost keys"
        assert np.all(np.diff(times) > 0), f"{key} keys out of order"
        for name in ("co", "handle_left", "handle_right"):
            assert np.isfinite(a[name]).all(), f"{key} {name} not finite"
    for bone in animated:
        norms = quaternion_norms(obj, bone)
        assert np.allclose(norms, 1.0, atol=1e-4), f"{bone} quaternions no longer unit: {norms}"


SELECTIONS = st.one_of(st.none(), st.sets(st.sampled_from(BONES), min_size=1))


@settings(max_examples=examples(20, soak=3000), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(motion=motions(), calls=st.lists(st.tuples(EDITS, SELECTIONS), min_size=1, max_size=3))
@counted
def test_every_edit_keeps_the_animators_promises(ext, scene, motion, calls):
    """One to three edit calls in a row (each its own operator call), then Restore Original."""
    import bpy
    import blendutil as bu

    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    for a in list(bpy.data.actions):
        bpy.data.actions.remove(a)
    run, fa = ext.operators.run, ext.operators.fcurve_adapter
    E = ext.aesthetic_edits.edits
    obj = key_motion(bu, motion)
    action = obj.animation_data.action
    first = bu.snapshot(action)
    animated = set(motion[2]) | {"hips"}
    edited = False
    for edit, selection in calls:
        which, params = edit
        movement = {"succession": E.Succession, "amplitude": E.Amplitude, "extent": E.Extent,
                    "tension": E.Tension}[which](**params)
        bones = None if selection is None else frozenset(selection)
        before = bu.snapshot(action)
        try:
            run.apply_to_object(obj, [movement], run.EditOptions(bones=bones))
        except (fa.MappingError, ValueError) as error:  # refused: nothing may have changed
            assert bu.differences(before, bu.snapshot(action)) == [], f"refused ({error}) but changed keys"
            continue
        after = bu.snapshot(action)
        if movement.is_neutral():
            assert bu.differences(before, after) == [], "a neutral edit changed the action"
        check_one_edit(obj, edit, bones, animated, before, after)
        edited |= bool(bu.differences(before, after))
    if not edited:
        return  # e.g. selections with nothing the edits can move: then no original is kept either
    ext.operators.originals.restore(obj)
    assert bu.differences(first, bu.snapshot(obj.animation_data.action), ignore_props=True) == [], \
        "restore did not give back the original keys"


def test_the_property_generator_makes_edits_that_change_keys(ext, scene):
    """Guard against a generator that only ever makes no-op cases: a strong edit of a generated motion moves keys."""
    import blendutil as bu

    obj = key_motion(bu, (np.array([1.0, 9.0, 17.0, 30.0]), 7, list(BONES), [False] * 4, 2))
    before = bu.snapshot(obj.animation_data.action)
    E = ext.aesthetic_edits.edits
    ext.operators.run.apply_to_object(obj, [E.Amplitude(factor=1.6)], ext.operators.run.EditOptions())
    assert bu.differences(before, bu.snapshot(obj.animation_data.action), ignore_props=True)
