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

    step("building and installing the extension, starting Blender")
    from demo import session

    bpy, ext = session.start()
    import numpy as np

    from demo import character, pictures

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

    def run(obj, op_name: str, **props) -> bool:
        """Run bpy.ops.aesthetic.<op_name> on every bone of obj, as a batch script does; report the outcome."""
        bpy.context.view_layer.objects.active = obj
        shown = ", ".join(f"{k}={v!r}" for k, v in props.items())
        step(f"aesthetic.{op_name}({shown}) on '{obj.animation_data.action.name}'")
        op = getattr(bpy.ops.aesthetic, op_name)
        try:
            with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
                result = op(only_selected=False, **props)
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

    def quat_curves(obj, act, bone):
        cb = act.layers[0].strips[0].channelbag(act.slots[0])
        path = f'pose.bones["{bone}"].rotation_quaternion'
        fcs = {fc.array_index: fc for fc in cb.fcurves if fc.data_path == path}
        return [fcs.get(i) for i in range(4)]

    def quats(obj, act, bone, frames):
        fcs = quat_curves(obj, act, bone)
        q = np.array([[fc.evaluate(f) if fc is not None else float(i == 0) for i, fc in enumerate(fcs)]
                      for f in frames])
        return q / np.linalg.norm(q, axis=1, keepdims=True)

    def angle_between(q, q0):
        return np.degrees(2.0 * np.arccos(np.clip(np.abs(q @ q0), 0.0, 1.0)))

    def onset(obj, act, bone, start, end, threshold=0.5):
        """First frame (0.25 frame steps) in [start, end] where the bone has turned `threshold` degrees away
        from where it was at `start`; None if it never does."""
        frames = np.arange(start, end + 1e-9, 0.25)
        q = quats(obj, act, bone, frames)
        moved = np.flatnonzero(angle_between(q, q[0]) > threshold)
        return float(frames[moved[0]]) if len(moved) else None

    def action_end(act):
        return max(fc.range()[1] for fc in act.layers[0].strips[0].channelbag(act.slots[0]).fcurves)

    def world_positions(obj, act, frames):
        old = obj.animation_data.action
        assign(obj, act)
        try:
            return pictures.pose_positions(obj, frames)
        finally:
            assign(obj, old)

    def yaw_deg(pos, left, right):
        """Heading (deg) of the line from right to left head of two bones, per frame, in the ground plane."""
        d = pos[left][:, 0] - pos[right][:, 0]
        return np.degrees(np.arctan2(d[:, 1], d[:, 0]))

    def roll_deg(pos, left, right):
        """Tilt (deg) of the line between the heads of two bones, seen from the front."""
        d = pos[left][:, 0] - pos[right][:, 0]
        return np.degrees(np.arctan2(d[:, 2], d[:, 0]))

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
    run(obj, "succession", direction='FORWARD', offsets="0.2, 0.3")
    end_edit = action_end(bow_edit)
    step(f"Bow lasts frames 1-{action_end(bow):g}, the edited copy 1-{end_edit:g}")
    bow_sheets = []
    for n, (a, b) in enumerate(((1, 37), (37, 80)), start=1):
        # Figure 3: frames evenly spaced within the transition (through the edited copy's later arrivals)
        b_edit = max(b, min(end_edit, b + 0.3 * 6 * 24 if n == 2 else b))
        frames = np.round(np.linspace(a, b_edit, 9)).astype(int)
        path = out / f"bow_transition{n}_contact_sheet.png"
        pictures.contact_sheet(obj, [bow, bow_edit], frames, str(path), titles=["original", "succession"],
                               view="three_quarter")
        picture(path)
        bow_sheets.append(path)
    path = out / "bow_curves.png"
    pictures.curve_plot(obj, [bow, bow_edit],
                        [(b, "angle") for b in ("hips", "chest", "head", "upper_arm.R", "forearm.R", "hand.R")],
                        str(path), labels=["original", "succession 0.2 s / 0.3 s"],
                        title="Bow: joint angles (deg from rest); the edit staggers the onsets from the hips out")
    picture(path)
    delays = []
    for bone in ("hips", "spine", "chest", "neck", "head", "shoulder.R", "upper_arm.R", "forearm.R", "hand.R"):
        row = []
        for a, b in ((1, 37), (37, 80)):
            t0 = onset(obj, bow, bone, a, b)
            t1 = onset(obj, bow_edit, bone, a, end_edit)
            row.append(None if t0 is None or t1 is None else (t1 - t0) / character.FPS)
        delays.append((bone, row))
    print("measured onset delay of each joint (s), transition 1 / transition 2:")
    for bone, row in delays:
        print(f"  {bone:<12} " + " / ".join("  -  " if d is None else f"{d:+.2f}" for d in row))
    summary.append("Bow: onsets delayed " + ", ".join(
        f"{bone} {'/'.join('-' if d is None else f'{d:.2f}' for d in row)}s" for bone, row in delays
        if bone in ("hips", "chest", "head", "upper_arm.R", "hand.R")) + " (transition 1/2)")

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
    per_pose = (cycles[1] - cycles[0]) // 2
    # one frame per repetition at the same phase: the twist_right key in the middle of each repetition
    frames = [c + per_pose for c in cycles]
    path = out / "twist_contact_sheet.png"
    pictures.contact_sheet(obj, [twist, crescendo, shy], frames, str(path),
                           titles=["original", "crescendo", "shy bob"], view="three_quarter")
    picture(path)
    path = out / "twist_curves.png"
    pictures.curve_plot(obj, [twist, crescendo, shy],
                        [('pose.bones["hips"].rotation_quaternion', 2), ('pose.bones["chest"].rotation_quaternion', 2),
                         ("upper_arm.L", "angle"), ("forearm.L", "angle")],
                        str(path), labels=["original", "crescendo (amplitude 0.5->1.6, extent 0.6->1.4)",
                                           "shy bob (amplitude 1->0.3, extent 1->0.4, reverse succession)"],
                        title="Twist: the ramps grow or shrink the swing repetition by repetition")
    picture(path)
    all_frames = np.arange(1, action_end(twist) + 1)
    rep_len = cycles[1] - cycles[0]

    def twist_ranges(act):
        pos = world_positions(obj, act, all_frames)
        yaw = yaw_deg(pos, "upper_arm.L", "upper_arm.R")
        spans = []
        for c in cycles:
            sel = (all_frames >= c) & (all_frames <= c + rep_len)
            spans.append(float(np.ptp(yaw[sel])))
        return spans

    for act, label in ((twist, "original"), (crescendo, "crescendo"), (shy, "shy bob")):
        spans = twist_ranges(act)
        print(f"  {label:<10} shoulder-line swing per repetition (deg): " + " ".join(f"{s:5.1f}" for s in spans))
        if act is not twist:
            summary.append(f"Twist {label}: shoulder-line swing {spans[0]:.0f} deg in the first repetition, "
                           f"{spans[-1]:.0f} deg in the last (original {twist_ranges(twist)[0]:.0f} deg each)")

    # -- 3: Twitch -----------------------------------------------------------------------------------------------
    header("3. Twitch: a broad tilting dance reduced by amplitude, extent and succession")
    twitch = character.make_twitch(obj)
    twitch.use_fake_user = True
    subtle = edited_copy(obj, twitch, "Twitch subtle")
    run(obj, "amplitude", factor=0.25)
    run(obj, "extent", method='SHOULDER', factor=0.5)
    run(obj, "succession", direction='FORWARD', offset=0.08)
    frames = [1, 8, 14, 21, 28, 35, 42, 49, 56, 64, 73]
    path = out / "twitch_contact_sheet.png"
    pictures.contact_sheet(obj, [twitch, subtle], frames, str(path), titles=["original", "twitch"], view="front")
    picture(path)
    path = out / "twitch_curves.png"
    pictures.curve_plot(obj, [twitch, subtle],
                        [('pose.bones["chest"].rotation_quaternion', 3), ('pose.bones["spine"].rotation_quaternion', 3),
                         ("upper_arm.L", "angle"), ('pose.bones["hips"].location', 0)],
                        str(path), labels=["original", "twitch (amplitude 0.25, extent 0.5, succession 0.08 s)"],
                        title="Twitch: the same rhythm, a fraction of the range")
    picture(path)
    frames = np.arange(1, max(action_end(twitch), action_end(subtle)) + 1)
    tilt = {}
    for act in (twitch, subtle):
        pos = world_positions(obj, act, frames)
        tilt[act.name] = (float(np.ptp(roll_deg(pos, "upper_arm.L", "upper_arm.R"))),
                          float(np.ptp(pos["hand.L"][:, 1, 2])))
    summary.append(f"Twitch: shoulder-line tilt range {tilt[twitch.name][0]:.0f} -> {tilt[subtle.name][0]:.0f} deg, "
                   f"left hand height range {100 * tilt[twitch.name][1]:.0f} -> {100 * tilt[subtle.name][1]:.0f} cm")

    # -- 4: save -------------------------------------------------------------------------------------------------
    header("4. Saving")
    assign(obj, bow_edit)
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, int(math.ceil(end_edit))
    path = out / "aesthetic_edits_demo.blend"
    pictures.side_by_side_blend(str(path))
    picture(path)
    print("actions in the .blend: " + ", ".join(sorted(a.name for a in bpy.data.actions)))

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
