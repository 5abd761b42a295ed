# SPDX-License-Identifier: GPL-3.0-or-later
"""Section 4 of `make bench`: do the feet stay planted? Foot slide on the shared walks, with and without contacts.

Each edit runs through run.apply_to_object on a fresh copy of a walk's action, once with contacts off and once on.
The feet's contacts are found on the unedited take (aesthetic_edits.contacts); the slide is the feet's horizontal
travel during those contacts, read from the pose Blender evaluates (scene.frame_set + pose bone matrices), after /
before. Pops: the largest amount by which a leg bone's frame-to-frame world turn with contacts exceeds both the
original's and the edit's without contacts (the tests ask for at most 5 degrees). Importable before bpy.
"""

from __future__ import annotations

import time
from types import ModuleType

import numpy as np

WALKS = ("bandai_walk_normal_002.bvh", "cmu_12_01_walk.bvh")
EDITS = (("amplitude 1.5", "Amplitude", {"factor": 1.5}), ("amplitude 0.6", "Amplitude", {"factor": 0.6}),
         ("succession 0.08 s", "Succession", {"offset": 0.08}))
TARGET = 1.2


def _evaluated(bpy, obj, frames, bones) -> np.ndarray:
    scene = bpy.context.scene
    pbs = obj.pose.bones
    index = [pbs.find(b) for b in bones]
    buf = np.empty(len(pbs) * 16, dtype=np.float32)
    out = np.empty((len(frames), len(bones), 4, 4))
    for i, f in enumerate(frames):
        scene.frame_set(int(f))
        pbs.foreach_get("matrix", buf)
        out[i] = buf.reshape(-1, 4, 4).transpose(0, 2, 1)[index]
    return out


def _turns(m: np.ndarray) -> np.ndarray:
    R = m[..., :3, :3] / np.linalg.norm(m[..., :3, :3], axis=-2, keepdims=True)
    rel = np.einsum("fbji,fbjk->fbik", R[:-1], R[1:])
    return np.degrees(np.arccos(np.clip((np.trace(rel, axis1=2, axis2=3) - 1) / 2, -1, 1)))


def bench_slide(bpy, ext: ModuleType) -> list[str]:
    from . import rig

    title = "4. Contacts: feet slide during the original's contacts (after / before), contacts off and on"
    paths = [rig.MOCAP_DIR / w for w in WALKS]
    if not all(p.is_file() for p in paths):
        return [title, f"  skipped: the shared walks are not in {rig.MOCAP_DIR}"]
    run = ext.operators.run
    C = ext.aesthetic_edits.contacts
    edits = ext.aesthetic_edits.edits
    lines = [title, f"  {'take':26} {'edit':18} {'off':>7} {'on':>7}  {'worst extra turn':>16}  {'contacts cost':>13}"]
    for path in paths:
        obj = rig.import_take(path)
        source = obj.animation_data.action
        source.use_fake_user = True
        rep = ext.operators.fcurve_adapter.read(obj).representation
        legs = C.find_leg_chains(rep.skeleton)
        found = C.detect_foot_contacts(rep, legs)
        up = C.foot_signals(rep, legs).up
        start, end = source.frame_range
        frames = np.arange(start, end + 1)
        bones = [b for leg in legs for b in (leg.upper, leg.lower, leg.end)]
        before = _evaluated(bpy, obj, frames, bones)
        feet = {leg.end: bones.index(leg.end) for leg in legs}

        def slide(m):
            return C.slide({b: m[:, i, :3, 3] for b, i in feet.items()}, frames, found, up)

        s0 = slide(before)
        for label, cls, params in EDITS:
            out, seconds = {}, {}
            for on in (False, True):
                rig.fresh_copy(obj, source)
                t0 = time.perf_counter()
                run.apply_to_object(obj, [getattr(edits, cls)(**params)], run.EditOptions(contacts=on))
                seconds[on] = time.perf_counter() - t0
                out[on] = _evaluated(bpy, obj, frames, bones)
            extra = float((_turns(out[True]) - np.maximum(_turns(before), _turns(out[False]))).max())
            r_off, r_on = slide(out[False]) / s0, slide(out[True]) / s0
            flag = "" if r_on <= TARGET else "  (above the 1.2x target)"
            lines.append(f"  {path.stem:26} {label:18} {r_off:6.2f}x {r_on:6.2f}x  {extra:13.1f} deg  "
                         f"{seconds[True] - seconds[False]:+10.2f} s{flag}")
        rig.fresh_copy(obj, source)
    lines.append(f"  target: at most {TARGET}x with contacts; worst extra turn: how much more a leg bone turns in one "
                 "frame with contacts than both the original and the edit without them")
    return lines
