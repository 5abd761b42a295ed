# SPDX-License-Identifier: GPL-3.0-or-later
"""Bench section: the simulate pass's real-time factor (simulated seconds per wall second) for simulate + bake.

Cases (issue 11): the 20-bone default character, 10 s of motion (frames 1-241 of the Bow played three times, 24 fps)
at 1 kHz with 4 substeps, pinned root; the same standing (floor contacts, balance controller); a 60-bone rig (the
default character with three-segment fingers on both hands and two five-bone braids from the head, 59 joints), pinned.
Each case is run `reps` times; the median is reported, split into sampling the pose from Blender, the simulation,
and the bake."""

from __future__ import annotations

import statistics
import time

OPTIONS = dict(rate=1000, substeps=4, tension_scale=1.0, root_mode='PINNED', frame_start=0, frame_end=0, bones="",
               character_mass=70.0, gravity_compensation=True, preroll=0.5, reduce_keys=False, tolerance=0.5,
               assign=False)
FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def _add_bones(bpy, obj) -> list[str]:
    """Fingers (5 x 3 per hand) and two braids (5 each) on the default character: 40 more bones."""
    added = []
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    eb = obj.data.edit_bones
    for side, sx in ((".L", 1.0), (".R", -1.0)):
        hand = eb["hand" + side]
        for f, name in enumerate(FINGERS):
            parent, y = hand, (f - 2) * 0.018
            x0 = 0.90
            for seg in range(3):
                bone = eb.new(f"{name}.{seg + 1:02d}{side}")
                bone.head = (sx * (x0 + 0.03 * seg), y, 1.43)
                bone.tail = (sx * (x0 + 0.03 * (seg + 1)), y, 1.43)
                bone.parent, bone.use_connect = parent, seg > 0
                parent = bone
                added.append(bone.name)
        braid = eb["head"]
        for seg in range(5):
            bone = eb.new(f"braid.{seg + 1:02d}{side}")
            bone.head = (sx * 0.06, 0.08, 1.70 - 0.05 * seg)
            bone.tail = (sx * 0.06, 0.08, 1.65 - 0.05 * seg)
            bone.parent, bone.use_connect = braid, seg > 0
            braid = bone
            added.append(bone.name)
    bpy.ops.object.mode_set(mode='OBJECT')
    for name in added:
        obj.pose.bones[name].rotation_mode = 'QUATERNION'
    return added


def _bow_loop(character, obj):
    """The Bow three times over (a rest key 24 frames after each gesture's hold starts the next): 10 s and more."""
    import numpy as np

    bow = character.make_bow(obj)
    cb = bow.layers[0].strips[0].channelbag(bow.slots[0])
    for fc in cb.fcurves:
        kp = fc.keyframe_points
        n = len(kp)
        co = np.empty(2 * n, dtype=np.float32)
        kp.foreach_get("co", co)
        co = co.reshape(n, 2)
        period = co[-1, 0] + 24.0 - co[0, 0]
        rows = np.concatenate([co + np.array([k * period, 0.0], dtype=np.float32) for k in range(3)])
        kp.clear()
        kp.add(len(rows))
        kp.foreach_set("co", rows.ravel())
        kp.foreach_set("handle_left", rows.ravel())
        kp.foreach_set("handle_right", rows.ravel())
        fc.update()
    return bow


def _case(bpy, ext, obj, options, reps):
    sim_ops = ext.operators.sim_ops
    parts = []
    for _ in range(reps):
        with bpy.context.temp_override(object=obj, active_object=obj):
            t0 = time.perf_counter()
            job = sim_ops.Job(bpy.context, dict(OPTIONS, **options))
            t1 = time.perf_counter()
            job.step()
            t2 = time.perf_counter()
            job.finish()
            t3 = time.perf_counter()
        parts.append((t1 - t0, t2 - t1, t3 - t2, len(job.result.bones)))
    seconds = float((job.frames[-1] - job.frames[0]) / job.fps)
    med = [statistics.median(p[i] for p in parts) for i in range(3)]
    return seconds, med, parts[0][3], job.result


def real_time_factors(bpy, ext, reps: int = 3) -> dict:
    """{case: (real-time factor of sample + simulate + bake, of the simulation alone, seconds, joints, timings)}."""
    from demo import character

    obj = character.build_default_character("SimBench")
    _bow_loop(character, obj)
    out = {}
    for name, options in (("20 bones, pinned", {}), ("20 bones, standing", {"root_mode": 'STANDING'})):
        options = dict(options, frame_start=1, frame_end=241)
        seconds, med, joints, result = _case(bpy, ext, obj, options, reps)
        out[name] = (seconds / sum(med), seconds / med[1], seconds, joints, med, result)
    big = character.build_default_character("SimBench60")
    added = _add_bones(bpy, big)
    _bow_loop(character, big)
    bones = ", ".join(b.name for b in big.data.bones if b.name != "root")
    seconds, med, joints, result = _case(bpy, ext, big, {"bones": bones, "frame_start": 1, "frame_end": 241}, reps)
    out["60 bones, pinned"] = (seconds / sum(med), seconds / med[1], seconds, joints, med, result)
    assert len(added) == 40
    return out


def bench_simulate(bpy, ext, progress=print) -> list[str]:
    progress("simulate pass: real-time factors (10 s at 1 kHz, 4 substeps)")
    figures = real_time_factors(bpy, ext)
    lines = ["5. The simulate pass (issue 11): real-time factor of sample + simulate + bake, 10 s of the Bow "
             "looped at 1 kHz, 4 substeps (target: >= 20x for 20 bones, pinned)",
             f"  {'case':<22}{'joints':>7}{'total':>9}{'sim only':>10}   sample / simulate / bake (s)"]
    for name, (total, sim_only, seconds, joints, med, _) in figures.items():
        lines.append(f"  {name:<22}{joints:>7}{total:>8.1f}x{sim_only:>9.1f}x   "
                     f"{med[0]:.3f} / {med[1]:.3f} / {med[2]:.3f}")
    standing = figures["20 bones, standing"][5].extra
    lines.append(f"  standing: {standing.get('standing', '')}")
    return lines
