# SPDX-License-Identifier: GPL-3.0-or-later
"""`make demo`: the paper's three results (Neff & Fiume 2003, section 5) rebuilt on the embedded default character.

    .venv/bin/python -m demo [--out DIR]

Starts Blender (the bpy module) with the extension installed as a user installs it, builds the character "Aesthete"
and its three source animations in code (no files needed), edits copies of them with the extension's operators,
exactly as a batch script would, and writes pictures and a .blend into ``demo_output/`` at the repo root:

0. the structure the edits work on: the skeleton tree with depths and the Bow's poses with their labels;
1. Bow: a forward succession with 0.2 s for the first transition and 0.3 s for the second (the paper's Figure 3);
2. Twist: two poses cycled, built up to a wild crescendo and reduced to a shy bob by ramped amplitude and extent;
3. Twitch: a broad tilting dance reduced by amplitude, extent and succession to a subtle twitch;
   then a keyed walk at amplitude 1.5 with and without contacts (feet seen from above, contact sheet);
4. one .blend with every original and edited action, and a measured one-line summary of each edit.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
_T0 = time.perf_counter()


def step(message: str) -> None:
    print(f"[{time.perf_counter() - _T0:5.1f}s] {message}", flush=True)


def header(title: str) -> None:
    print(f"\n=== {title} " + "=" * max(0, 74 - len(title)), flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(REPO_ROOT / "demo_output"), help="output folder (default: %(default)s)")
    args = parser.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)

    step("building the extension zip from this checkout, installing it into a fresh Blender and enabling it")
    from . import session

    bpy, ext = session.start()
    import numpy as np

    from . import character, pictures

    written: list[Path] = []
    summary: list[str] = []
    problems: list[str] = []

    def picture(path: Path) -> None:
        written.append(path)
        step(f"wrote {path.relative_to(out.parent) if out.parent in path.parents else path}")

    # -- helpers ---------------------------------------------------------------------------------------------
    def edited_copy(obj, source, name):
        act = source.copy()
        act.name = name
        act.use_fake_user = True
        assign(obj, act)
        return act

    def assign(obj, act):
        obj.animation_data.action = act
        obj.animation_data.action_slot = act.slots[0]

    def run(obj, op_name: str, bones: list[str] | None = None, **props) -> bool:
        """Run bpy.ops.aesthetic.<op_name> as a batch script does, on every bone of obj or on the selected `bones`;
        report the outcome."""
        bpy.context.view_layer.objects.active = obj
        shown = ", ".join(f"{k}={v!r}" for k, v in props.items())
        where = "every bone" if bones is None else f"{len(bones)} selected bones"
        step(f"aesthetic.{op_name}({shown}) on '{obj.animation_data.action.name}', {where}")
        op = getattr(bpy.ops.aesthetic, op_name)
        selected = list(obj.pose.bones) if bones is None else [obj.pose.bones[b] for b in bones]
        try:
            with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=selected):
                result = op(only_selected=bones is not None, **props)
        except RuntimeError as error:  # an operator that reports an error raises in background mode
            result, reason = {'CANCELLED'}, str(error).strip()
        else:
            reason = "" if result == {'FINISHED'} else "cancelled without a report"
        if result != {'FINISHED'}:
            msg = f"aesthetic.{op_name}({shown}) on '{obj.animation_data.action.name}': {result} {reason}"
            print(f"         !! {msg}", flush=True)
            problems.append(msg)
            return False
        return True

    def quat_curves(act, bone):
        """The bone's four rotation_quaternion F-curves in the action (None where missing)."""
        cb = act.layers[0].strips[0].channelbag(act.slots[0])
        path = f'pose.bones["{bone}"].rotation_quaternion'
        fcs = {fc.array_index: fc for fc in cb.fcurves if fc.data_path == path}
        return [fcs.get(i) for i in range(4)]

    def quats(act, bone, frames):
        """Unit quaternions of the bone at the frames, from its F-curves (fcurve.evaluate)."""
        fcs = quat_curves(act, bone)
        q = np.array([[fc.evaluate(f) if fc is not None else float(i == 0) for i, fc in enumerate(fcs)]
                      for f in frames])
        return q / np.linalg.norm(q, axis=1, keepdims=True)

    def angle_between(q, q0):
        return np.degrees(2.0 * np.arccos(np.clip(np.abs(q @ q0), 0.0, 1.0)))

    def onsets(source, edited, bone, starts):
        """Measured onset delay (s) of each transition of `bone` in `edited` against `source`: a transition's onset
        is the first frame (0.25 frame steps) at which the bone has turned 0.5 deg away from the pose it held when
        the transition began in the source (at frame `starts[k]`), after having arrived at that pose."""
        end = max(action_end(source), action_end(edited))
        frames = np.arange(1.0, end + 1e-9, 0.25)
        q_src, q_edit = quats(source, bone, frames), quats(edited, bone, frames)
        out = []
        for start in starts:
            ref = q_src[np.searchsorted(frames, start)]
            times = []
            for q in (q_src, q_edit):
                dev = angle_between(q, ref)
                at = np.flatnonzero(dev < 0.05)
                moved = np.flatnonzero(dev > 0.5)
                later = moved[moved > at[0]] if len(at) else moved[:0]
                times.append(frames[later[0]] if len(later) else None)
            out.append(None if None in times else float(times[1] - times[0]) / character.FPS)
        return out

    def action_end(act):
        return max(fc.range()[1] for fc in act.layers[0].strips[0].channelbag(act.slots[0]).fcurves)

    def world_positions(obj, act, frames):
        old = obj.animation_data.action
        assign(obj, act)
        try:
            return pictures.pose_positions(obj, frames)
        finally:
            assign(obj, old)

    # -- 0: the structure ------------------------------------------------------------------------------------
    header("0. The default character and the structure the edits work on")
    step("building the default character 'Aesthete' (embedded, no files) and its Bow")
    obj = character.build_default_character()
    bow = character.make_bow(obj)
    bow.use_fake_user = True
    mapping = ext.operators.fcurve_adapter.read(obj)
    rep = mapping.representation
    print("Skeleton of the animated joints (depth = steps from the top; a forward succession delays each depth by "
          "one more offset):")
    print("\n".join("  " + line for line in rep.skeleton.tree_lines(rep.animated_bones())))
    structure = ext.aesthetic_edits.build_action(mapping.action.name, rep, mapping.markers)
    print("\n".join(structure.describe()))
    elements = structure.all_elements()
    labels = sorted({e.label.rsplit("_", 1)[0] for e in elements})
    print(f"{len(elements)} transition elements, e.g. "
          + ", ".join(f"{e.label} (start {e.start:g}, duration {e.duration:g}, hold {e.hold:g})"
                      for e in elements[:2]))
    print(f"pose labels usable as `target=`: {', '.join(labels)}")

    # -- 1: Bow --------------------------------------------------------------------------------------------------
    header("1. Bow: forward succession, 0.2 s for the first transition and 0.3 s for the second")
    bow_edit = edited_copy(obj, bow, "Bow edited")
    # The upper body only: in the paper a balance controller drives the legs; here the legs keep their timing, so
    # the thighs still cancel the pelvis pitch at every frame and the feet stay planted.
    upper = [b for b in rep.animated_bones() if not b.startswith(("thigh", "shin", "foot", "toe"))]
    run(obj, "succession", bones=upper, direction='FORWARD', offsets="0.2, 0.3")
    end_edit = action_end(bow_edit)
    # where each joint ends its bow: the second key of its curves (every bone is keyed on the same 5 frames)
    w_curves = [quat_curves(bow_edit, bone)[0] for bone in rep.animated_bones()]
    t1_end = max(sorted(kp.co[0] for kp in fc.keyframe_points)[1] for fc in w_curves if fc is not None)
    step(f"the original Bow lasts frames 1-{action_end(bow):g}; in the edited copy the last joint ends the bow at "
         f"frame {t1_end:g} and the gesture at {end_edit:g} (the holds absorb what they can of the delays, the "
         "rest makes the action longer)")
    # Figure 3: the same frames of both, evenly spaced within each transition: the bow through its hold (where the
    # original has settled and the edited copy is still arriving), the gesture up to the edited copy's last arrival
    starts = [min(e.start for e in structure.all_elements() if e.pose.number == p.number) for p in structure.poses]
    for n, (a, b) in enumerate(((starts[0], starts[1]), (starts[1], end_edit)), start=1):
        frames = np.round(np.linspace(a, b, 9)).astype(int)
        path = out / f"bow_transition{n}_contact_sheet.png"
        pictures.contact_sheet(obj, [bow, bow_edit], frames, str(path),
                               titles=["original", f"succession\n{(0.2, 0.3)[n - 1]} s"], view="three_quarter")
        picture(path)
    path = out / "bow_curves.png"
    pictures.curve_plot(obj, [bow, bow_edit],
                        [(b, "angle") for b in ("hips", "chest", "head", "upper_arm.R", "forearm.R", "hand.R")],
                        str(path), labels=["original", "forward succession 0.2 s / 0.3 s"],
                        title="Bow: joint angles (deg from rest); the edit staggers the onsets from the hips out")
    picture(path)
    chain = ("hips", "spine", "chest", "neck", "head", "shoulder.R", "upper_arm.R", "forearm.R", "hand.R")
    delays = [(bone, onsets(bow, bow_edit, bone, starts)) for bone in chain]
    depth = rep.skeleton.depths(rep.animated_bones())
    print("measured onset delay of each joint (s) in the bow / the gesture; expected depth x 0.2 / depth x 0.3:")
    for bone, row in delays:
        got = " / ".join("  -  " if d is None else f"{d:4.2f}" for d in row)
        print(f"  {bone:<12} depth {depth[bone]}: {got}   "
              f"(expected {depth[bone] * 0.2:4.2f} / {depth[bone] * 0.3:4.2f})")
    summary.append("Bow: onset delays (bow/gesture) " + ", ".join(
        f"{bone} {'/'.join('-' if d is None else f'{d:.2f}' for d in row)} s" for bone, row in delays
        if bone in ("hips", "chest", "head", "upper_arm.R", "hand.R"))
        + f"; the action grows from {action_end(bow):g} to {end_edit:.0f} frames")

    # -- 2: Twist ------------------------------------------------------------------------------------------------
    header("2. Twist: two poses cycled 6 times, built up to a crescendo and reduced to a shy bob")
    twist = character.make_twist(obj, repetitions=6)
    twist.use_fake_user = True
    crescendo = edited_copy(obj, twist, "Twist crescendo")
    run(obj, "amplitude", factor=0.5, factor_to=1.6, ramp='REPETITION')
    run(obj, "extent", method='SHOULDER', factor=0.6, factor_to=1.4, ramp='REPETITION')
    shy = edited_copy(obj, twist, "Twist shy bob")
    run(obj, "amplitude", factor=1.0, factor_to=0.3, ramp='REPETITION')
    run(obj, "extent", method='SHOULDER', factor=1.0, factor_to=0.4, ramp='REPETITION')
    run(obj, "succession", direction='REVERSE', offset=0.03)
    cycles = sorted(m.frame for m in twist.pose_markers if m.name == "cycle")
    rep_len = cycles[1] - cycles[0]
    # one frame per repetition at the same phase: the twist_right key in the middle of each repetition
    frames = [c + rep_len // 2 for c in cycles]
    path = out / "twist_contact_sheet.png"
    pictures.contact_sheet(obj, [twist, crescendo, shy], frames, str(path),
                           titles=["original", "crescendo", "shy bob"], view="front")
    picture(path)
    path = out / "twist_curves.png"
    pictures.curve_plot(obj, [twist, crescendo, shy],
                        [('pose.bones["hips"].rotation_quaternion', 2), ('pose.bones["chest"].rotation_quaternion', 2),
                         ("upper_arm.R", "angle"), ("shin.R", "angle")],
                        str(path), labels=["original", "crescendo (amplitude 0.5->1.6, extent 0.6->1.4)",
                                           "shy bob (amplitude 1->0.3, extent 1->0.4, reverse succession 0.03 s)"],
                        title="Twist: the ramps grow or shrink the swing repetition by repetition "
                              "(quaternion y = turn about the spine)")
    picture(path)
    end = max(action_end(a) for a in (twist, crescendo, shy))
    all_frames = np.arange(1.0, end + 1e-9, 0.5)

    def twist_ranges(act, bone):
        """Peak-to-peak turn (deg) of `bone` about its own long axis in each repetition (phase shifts of the
        succession do not change it)."""
        y = np.degrees(2.0 * np.arcsin(np.clip(quats(act, bone, all_frames)[:, 2], -1.0, 1.0)))
        return [float(np.ptp(y[(all_frames >= c) & (all_frames <= c + rep_len)])) for c in cycles]

    original_range = twist_ranges(twist, "chest")
    for act, label in ((twist, "original"), (crescendo, "crescendo"), (shy, "shy bob")):
        spans = twist_ranges(act, "chest")
        print(f"  {label:<10} chest turn per repetition (deg): " + " ".join(f"{s:5.1f}" for s in spans))
        if act is not twist:
            summary.append(f"Twist {label}: chest turn {spans[0]:.0f} deg in the first repetition -> {spans[-1]:.0f} "
                           f"deg in the last (original {original_range[0]:.0f} deg throughout)")

    # -- 3: Twitch -----------------------------------------------------------------------------------------------
    header("3. Twitch: a broad tilting dance reduced by amplitude, extent and succession")
    twitch = character.make_twitch(obj)
    twitch.use_fake_user = True
    subtle = edited_copy(obj, twitch, "Twitch subtle")
    # Scaled towards its own "open" pose (a pose marker) so the twitch starts and ends where the dance does;
    # the weight shift (hips location) is scaled too.
    run(obj, "amplitude", factor=0.25, reference="open", channels="ROTATION_LOCATION")
    run(obj, "extent", method='SHOULDER', factor=0.5)
    run(obj, "succession", direction='FORWARD', offset=0.08)
    # every pose and the moments half-way between them, then the end of the settle
    keys = sorted({m.frame for m in twitch.pose_markers})
    frames = sorted(set(keys) | {round((a + b) / 2) for a, b in zip(keys, keys[1:])} | {keys[-1] + 7})
    path = out / "twitch_contact_sheet.png"
    pictures.contact_sheet(obj, [twitch, subtle], frames, str(path), titles=["original", "twitch"], view="front")
    picture(path)
    path = out / "twitch_curves.png"
    pictures.curve_plot(obj, [twitch, subtle],
                        [('pose.bones["chest"].rotation_quaternion', 3), ("upper_arm.L", "angle"),
                         ("upper_arm.R", "angle"), ('pose.bones["hips"].location', 0)],
                        str(path), labels=["original", "twitch (amplitude 0.25 about 'open', extent 0.5, "
                                                       "succession 0.08 s)"],
                        title="Twitch: the same rhythm, a fraction of the range "
                              "(chest quaternion z = sideways tilt; hips location x = weight shift)")
    picture(path)
    frames = np.arange(1.0, max(action_end(twitch), action_end(subtle)) + 1e-9, 0.5)
    measured = {}
    for act in (twitch, subtle):
        tilt = np.degrees(2.0 * np.arcsin(np.clip(quats(act, "chest", frames)[:, 3], -1.0, 1.0)))
        pos = world_positions(obj, act, frames)
        measured[act.name] = (float(np.ptp(tilt)), float(np.ptp(pos["hand.L"][:, 1, 2])),
                              float(np.ptp(pos["hips"][:, 0, 0])))
    (t0, h0, s0), (t1, h1, s1) = measured[twitch.name], measured[subtle.name]
    print(f"  chest tilt range {t0:.1f} -> {t1:.1f} deg, left hand height range {100 * h0:.0f} -> {100 * h1:.0f} cm, "
          f"hip sway {100 * s0:.1f} -> {100 * s1:.1f} cm")
    summary.append(f"Twitch: chest tilt range {t0:.0f} -> {t1:.0f} deg, left hand height range {100 * h0:.0f} -> "
                   f"{100 * h1:.0f} cm, hip sway {100 * s0:.0f} -> {100 * s1:.1f} cm")

    # -- 3a: the edit stack ---------------------------------------------------------------------------------------
    header("3a. The edit stack: the Twitch's three edits as a non-destructive stack")
    from . import stack as stack_demo

    snapshots, labels = stack_demo.stack_section(bpy, obj, twitch, run, step, problems)
    path = stack_demo.picture(pictures, obj, snapshots, labels, out / "stack_curves.png")
    stack_demo.forget(bpy, snapshots)
    picture(path)
    summary.append("Edit stack: run out of order, kept in stage order; every entry off is the original bit for "
                   "bit; a re-edit and back is exact; Apply keeps the stack's keys")

    # -- 3b: Walk and contacts ------------------------------------------------------------------------------------
    header("3b. Walk: amplitude 1.5 with and without contacts (feet stay planted)")
    from . import walk

    walk_src, planted = walk.make_walk(obj)
    walk_src.use_fake_user = True
    contacts_found = ext.aesthetic_edits.contacts
    rep = ext.operators.fcurve_adapter.read(obj).representation
    legs = contacts_found.find_leg_chains(rep.skeleton)
    found = contacts_found.detect_foot_contacts(rep, legs)
    up = contacts_found.foot_signals(rep, legs).up
    sliding = edited_copy(obj, walk_src, "Walk amplitude 1.5, no contacts")
    run(obj, "amplitude", factor=1.5, contacts=False)
    planted_walk = edited_copy(obj, walk_src, "Walk amplitude 1.5, contacts")
    run(obj, "amplitude", factor=1.5)
    frames = np.arange(1.0, action_end(walk_src) + 1e-9)
    path = out / "walk_feet_from_above.png"
    walk.feet_paths(obj, [walk_src, sliding, planted_walk], frames, str(path),
                    ["original", "amplitude 1.5, contacts off", "amplitude 1.5, contacts on"],
                    planted=planted)  # the frames the walk was built with its feet down
    picture(path)
    path = out / "walk_contact_sheet.png"
    pictures.contact_sheet(obj, [walk_src, sliding, planted_walk], list(range(25, 50, 3)), str(path),
                           titles=["original", "no contacts", "contacts"], view="side")
    picture(path)
    slides = {}
    for act in (walk_src, sliding, planted_walk):
        pos = world_positions(obj, act, frames)
        slides[act.name] = contacts_found.slide({b: pos[b][:, 0] for b in ("foot.L", "foot.R")}, frames, found, up)
    r_off = slides[sliding.name] / slides[walk_src.name]
    r_on = slides[planted_walk.name] / slides[walk_src.name]
    print(f"  feet slide during the original's contacts: {100 * slides[walk_src.name]:.1f} cm in the original, "
          f"{100 * slides[sliding.name]:.1f} cm without contacts ({r_off:.2f}x), "
          f"{100 * slides[planted_walk.name]:.1f} cm with ({r_on:.2f}x)")
    summary.append(f"Walk amplitude 1.5: feet slide {r_off:.1f}x the original's without contacts, {r_on:.2f}x with")
    if r_on > 1.2:
        problems.append(f"walk: feet slide {r_on:.2f}x the original's with contacts (target 1.2x)")

    # -- 3c: a live slider ----------------------------------------------------------------------------------------
    header("3c. A live slider: amplitude dragged on the walk, as the modal tool drives it")
    from . import live

    edited_copy(obj, walk_src, f"{walk_src.name} live slider")
    states = live.drag_slider(ext, obj, step, problems)
    path = live.slider_picture(states, out / "live_slider.png")
    picture(path)
    summary.append("Live slider: a drag, Shift, typing, Esc (keys back bit for bit), E, Ctrl and Enter")

    # -- 3d: the simulate pass -------------------------------------------------------------------------------------
    header("3d. The simulate pass: the edited bow in MuJoCo, with the paper's tension actuators")
    from . import simulate

    simulate.section(ext, bpy, obj, bow, bow_edit, out, step, picture, summary, problems)

    # -- 4: save -------------------------------------------------------------------------------------------------
    header("4. Saving")
    assign(obj, bow_edit)
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, int(math.ceil(end_edit))
    path = out / "aesthetic_edits_demo.blend"
    for old in (path, path.with_suffix(".blend1")):  # no .blend1 backups piling up
        old.unlink(missing_ok=True)
    pictures.side_by_side_blend(str(path))
    path.with_suffix(".blend1").unlink(missing_ok=True)
    picture(path)
    print("actions in the .blend (fake users; '[original]' are the copies the extension keeps for Restore "
          "Original): " + ", ".join(sorted(a.name for a in bpy.data.actions)))
    print(f"the armature plays '{bow_edit.name}'; switch actions in the Action Editor to compare")

    # -- 5: batch ------------------------------------------------------------------------------------------------
    header("5. Batch: the same style on two shots, headless, one process per shot")
    from . import batch

    batch.section(ext, bpy, out, step, summary, problems)

    header("Summary")
    for line in summary:
        print("  " + line)
    print("output files:")
    for p in written:
        print(f"  {p}")
    if problems:
        print("problems:")
        for p in problems:
            print("  " + p)
    step("done")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
