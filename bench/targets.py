# SPDX-License-Identifier: GPL-3.0-or-later
"""Issue 9's targets, measured side by side in one run: ours beside Blender's own C tools on the same keys.

- one `LiveEdit.update` (amplitude, succession, reach extent) vs `graph.scale_average`, on the 48,000-key action
  (60 bones x 4 quaternion channels x 200 keys, smooth motion) and the dance take: at most 2x; and (issue 10) one
  modal slider step, a mouse move through `SlideTool.handle` with its recompute and write: at most 2x;
- a whole operator call per edit (read, edit, write, original kept) vs `graph.scale_average`, on the 48,000-key
  action, the 2 M-key action and the dance take: at most 3x;
- tension (no key changes) vs a raw `foreach_get` of every key's `co`: at most 1.5x;
- issue 10's edit stack: a three-entry stack (amplitude, reach extent, succession) on the 48,000-key action, the
  recompute after its first entry's factor changes (every entry runs again, from the original), and after its last
  (active) entry's offset changes (the keys before it are kept), vs `graph.scale_average`: at most 3x;
- (no target) the floor of Blender's Python API on the same keys: every curve's co read and set again with
  `foreach_get`/`foreach_set` and one `update()` each, as any edit that moves every key pays before computing anything
  (Keyframe `co` and handles have RNA accessor functions, so `foreach_*` goes key by key, not as one memory copy);
  beside `scale_average` it shows how much of the 2x and 3x budgets the API alone takes; and every key array of
  every curve read once (co, handles, types, interpolation, easing, key type, easing parameters), what telling any
  hand edit costs, as the edit stack does before and after it runs;
- peak memory of a 2 M-key amplitude edit in a fresh process: the growth of VmHWM over the resident size just before
  the edit, vs the growth building the action caused: at most 2.5x. "Just before the edit" is after Blender has
  evaluated the scene once with the new action, as every session showing it has: that evaluation keeps Blender's
  own evaluated copy of the action (about the action's size again), reported on a line of its own and counted in
  neither figure.

Cases are interleaved per repetition (ours, then Blender's, on a fresh copy of the same input) and medians reported.
`measure()` returns plain data (so an older commit's code can be measured in a child process, see __main__).
"""

from __future__ import annotations

import gc
import importlib
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

LIVE_EDITS = (("amplitude", dict(factor=1.3), dict(factor=1.6)),
              ("succession", dict(offset=0.1), dict(offset=0.15)),
              ("extent", dict(method='REACH', factor=0.8), dict(factor=1.2)))
OPERATOR_EDITS = (("succession", dict(offset=0.1)), ("amplitude", dict(factor=1.3)),
                  ("extent", dict(method='SHOULDER', factor=0.7)), ("extent", dict(method='REACH', factor=0.8)),
                  ("tension", dict(value=0.8)))

STACK_EDITS = (("amplitude", dict(factor=1.3)), ("extent", dict(method='REACH', factor=0.8)),
               ("succession", dict(offset=0.1)))


def _label(edit: str, props: dict) -> str:
    return f"{edit} {props['method'].lower()}" if "method" in props else edit


def _timed(fn) -> float:
    gc.collect()
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _median(samples: list[float]) -> float:
    return statistics.median(samples) if samples else float("nan")


def _operator(bpy, obj, edit: str, props: dict) -> None:
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        result = getattr(bpy.ops.aesthetic, edit)(only_selected=False, **props)
    if result != {'FINISHED'}:
        raise RuntimeError(f"aesthetic.{edit} returned {result}")


class _Move:
    """A mouse move (or a key) as the modal operator receives it."""

    def __init__(self, x: float, type: str = "MOUSEMOVE", value: str = "NOTHING") -> None:
        self.type, self.value, self.mouse_x, self.shift, self.ctrl, self.unicode = type, value, x, False, False, ""


def _stack_reedit(bpy, obj, rig, source) -> tuple[list[float], list[float]]:
    """Build the three-entry stack with the operators, then time three changes of its first entry's factor (each
    runs every entry again from the original) and three of its last entry's offset with that entry active (the
    panel's slider: the keys before it are kept), as the panel's sliders set them."""
    rig.fresh_copy(obj, source)
    for edit, props in STACK_EDITS:
        _operator(bpy, obj, edit, props)
    ad = obj.animation_data
    stack = next(s for s in ad.action.aesthetic_stack.stacks if s.slot_handle == ad.action_slot_handle)
    if len(stack.entries) != 3:
        raise RuntimeError(f"the stack has {len(stack.entries)} entries, not 3")
    bpy.context.view_layer.objects.active = obj
    stack.active = 0
    group = stack.entries[0].amplitude
    first = [_timed(lambda: setattr(group, "factor", v)) for v in (1.6, 1.3, 1.6)]
    stack.active = 2
    group = stack.entries[2].succession
    last = [_timed(lambda: setattr(group, "offset", v)) for v in (0.15, 0.1, 0.15)]
    if stack.message:
        raise RuntimeError(f"the stack did not recompute: {stack.message}")
    return first, last


def _raw_get_co(fcurves) -> None:
    for fc in fcurves:
        kp = fc.keyframe_points
        buf = np.empty(2 * len(kp), dtype=np.float32)
        kp.foreach_get("co", buf)


def raw_round_trip(fcurves) -> None:
    """The least a write of every key through Blender's Python API costs: each curve's co read and set in one
    foreach_get/foreach_set (the keys it has, so nothing moves) and one update(), as any edit that moves every key
    must do (also the mapping section's floor, bench/__main__)."""
    for fc in fcurves:
        kp = fc.keyframe_points
        buf = np.empty(2 * len(kp), dtype=np.float32)
        kp.foreach_get("co", buf)
        kp.foreach_set("co", buf)
        fc.update()


_ALL_ARRAYS = (("co", 2, np.float32), ("handle_left", 2, np.float32), ("handle_right", 2, np.float32),
               ("interpolation", 1, np.int32), ("easing", 1, np.int32), ("handle_left_type", 1, np.int32),
               ("handle_right_type", 1, np.int32), ("type", 1, np.int32), ("back", 1, np.float32),
               ("amplitude", 1, np.float32), ("period", 1, np.float32))


def _raw_read_all(fcurves) -> None:
    """Every key array of every curve read once: what telling any hand edit of the keys costs (the edit stack's
    check before it runs; its fingerprint after)."""
    for fc in fcurves:
        kp = fc.keyframe_points
        for name, width, dtype in _ALL_ARRAYS:
            buf = np.empty(width * len(kp), dtype=dtype)
            kp.foreach_get(name, buf)


def _scale_average(editor, rig, obj, source) -> float:
    rig.fresh_copy(obj, source)
    editor.show(obj)
    editor.select_all_keys()
    return _timed(lambda: editor.run("scale_average", factor=1.3))


def measure(bpy, ext, actions: dict, reps: int, progress) -> dict:
    """{action name: {case: median seconds}} for every case on each (obj, source action) in `actions`."""
    from . import graph, rig

    try:
        live = importlib.import_module(ext.__name__ + ".operators.live")
    except ImportError:  # an older commit, before the live edit
        live = None
    try:
        modal = importlib.import_module(ext.__name__ + ".operators.modal_ops")
    except ImportError:  # an older commit, before the live sliders
        modal = None
    editor = graph.GraphEditor()
    out = {}
    for name, (obj, source, live_too, op_reps) in actions.items():
        samples: dict[str, list[float]] = {}

        def add(case, seconds):
            samples.setdefault(case, []).append(seconds)

        for rep in range(op_reps if not live_too else max(reps, op_reps)):
            progress(f"targets: {name}, repetition {rep + 1}")
            if live_too and live is not None and rep < reps:
                for edit, first, second in LIVE_EDITS:
                    rig.fresh_copy(obj, source)
                    session = live.LiveEdit(obj, edit, only_selected=False, **first)
                    add(f"live {_label(edit, first)}", _timed(lambda: session.update(**second)))
                    add(f"live {_label(edit, first)}", _timed(lambda: session.update(**first)))
                    session.cancel()
                    add("scale_average", _scale_average(editor, rig, obj, source))
                rig.fresh_copy(obj, source)
                fcurves = rig.fcurves_of(obj)
                add("raw get, set and update", _timed(lambda: raw_round_trip(fcurves)))
                add("raw read of every array", _timed(lambda: _raw_read_all(fcurves)))
                if modal is not None:  # one modal step: a mouse move, the recompute and the write
                    rig.fresh_copy(obj, source)
                    tool = modal.SlideTool(obj, "amplitude", dict(only_selected=False), 0)
                    tool.handle(_Move(100))  # the first step reads nothing more; the next ones are the drag
                    for x in (130, 100):
                        add("modal amplitude drag", _timed(lambda: tool.handle(_Move(x))))
                    tool.handle(_Move(0, "ESC", "PRESS"))
                if name == "48k" and hasattr(source, "aesthetic_stack"):  # (an older commit has no edit stack)
                    first, last = _stack_reedit(bpy, obj, rig, source)
                    for seconds in first:
                        add("stack re-edit first", seconds)
                    for seconds in last:
                        add("stack re-edit last", seconds)
                    add("scale_average", _scale_average(editor, rig, obj, source))
            if rep < op_reps:
                for edit, props in OPERATOR_EDITS:
                    rig.fresh_copy(obj, source)
                    add(f"operator {_label(edit, props)}", _timed(lambda: _operator(bpy, obj, edit, props)))
                    if edit == "tension":
                        fcurves = rig.fcurves_of(obj)
                        add("raw foreach_get co", _timed(lambda: _raw_get_co(fcurves)))
                add("scale_average", _scale_average(editor, rig, obj, source))
        rig.fresh_copy(obj, source)
        out[name] = {case: _median(s) for case, s in samples.items()}
        out[name]["keys"] = rig.key_count(obj)[1]
    return out


def _status(path: str) -> dict[str, int]:
    out = {}
    for line in Path(path).read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            out[key] = int(value.split()[0]) * 1024
    return out


def memory_child(n_keys: int, source: Path | None = None) -> dict:
    """In this (fresh) process: the resident growth of building the 2 M-key action, and the peak growth of one
    amplitude operator call on it over the resident size just before it."""
    from demo import session

    bpy, ext = session.start(source or session.REPO_ROOT)
    from . import rig

    obj = rig.build_armature()
    gc.collect()
    before_build = _status("/proc/self/status")["VmRSS"]
    rig.build_dense_action(obj, n_keys=n_keys)
    gc.collect()
    built = _status("/proc/self/status")["VmRSS"]
    bpy.context.view_layer.update()  # Blender's own evaluated copy of the action, as a session showing it has
    gc.collect()
    before_edit = _status("/proc/self/status")["VmRSS"]
    Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current resident size (Linux 4.0+)
    _operator(bpy, obj, "amplitude", dict(factor=1.3))
    peak = _status("/proc/self/status")["VmHWM"]
    return dict(build=built - before_build, evaluated=before_edit - built, edit=peak - before_edit,
                keys=rig.key_count(obj)[1])


def memory(n_keys: int, source: Path | None = None) -> dict:
    """`memory_child` in a fresh process (optionally with the extension built from `source`)."""
    args = [sys.executable, "-m", "bench", "--memory-child", "--keys", str(n_keys)]
    if source is not None:
        args += ["--extension-source", str(source)]
    proc = subprocess.run(args, capture_output=True, text=True, cwd=Path(__file__).resolve().parent.parent)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("MEMORY ")), None)
    if proc.returncode != 0 or line is None:
        raise RuntimeError(f"the memory child failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    return json.loads(line[len("MEMORY "):])


def table(now: dict, before: dict | None, memory_now: dict, memory_before: dict | None) -> list[str]:
    """One table: ours, Blender's, the ratio, the target and whether it is met (with the older commit's ours and
    ratio beside, when measured)."""
    head = f"  {'case':<70} {'ours ms':>9} {'Blender ms':>10} {'ratio':>7} {'target':>7} {'met?':>5}"
    if before is not None:
        head += f"  {'before ms':>9} {'ratio':>7}"
    lines = [head]

    def row(label, ours, theirs, target, old=None, unit_scale=1e3):
        ratio = ours / theirs if theirs else float("nan")
        met = "-" if target is None else "yes" if ratio <= target else "NO"
        if not np.isfinite(ours) or target is None:
            met, ratio = "-", ratio if target is None else float("nan")
        goal = "-" if target is None else f"{target:.1f}x"
        text = (f"  {label:<70} {ours * unit_scale:9.1f} {theirs * unit_scale:10.1f} {ratio:6.2f}x "
                f"{goal:>6} {met:>5}")
        if before is not None:
            if old is None or not np.isfinite(old):
                text += f"  {'n/a':>9} {'':>7}"
            else:
                text += f"  {old * unit_scale:9.1f} {old / theirs:6.2f}x"
        lines.append(text)

    for name, cases in now.items():
        old_cases = (before or {}).get(name, {})
        keys = f"{cases['keys']:,} keys"
        for edit, first, _ in LIVE_EDITS:
            case = f"live {_label(edit, first)}"
            if case in cases:
                row(f"{name} ({keys}): LiveEdit.update {_label(edit, first)} vs scale_average", cases[case],
                    cases["scale_average"], 2.0, old_cases.get(case))
        if "raw get, set and update" in cases:  # what any edit of every key pays to Blender's API (no target)
            row(f"{name}: floor (no target): get, set co and update() vs scale_average",
                cases["raw get, set and update"], cases["scale_average"], None, old_cases.get("raw get, set and update"))
        if "raw read of every array" in cases:
            row(f"{name}: floor (no target): read all 11 key arrays vs scale_average",
                cases["raw read of every array"], cases["scale_average"], None, old_cases.get("raw read of every array"))
        if "modal amplitude drag" in cases:
            row(f"{name}: modal drag step (amplitude) vs scale_average", cases["modal amplitude drag"],
                cases["scale_average"], 2.0, old_cases.get("modal amplitude drag"))
        for which in ("first", "last"):
            case = f"stack re-edit {which}"
            if case in cases:
                row(f"{name}: stack of 3, its {which} entry re-edited vs scale_average", cases[case],
                    cases["scale_average"], 3.0, old_cases.get(case))
        for edit, props in OPERATOR_EDITS:
            case = f"operator {_label(edit, props)}"
            row(f"{name}: operator {_label(edit, props)} vs scale_average", cases[case], cases["scale_average"],
                3.0, old_cases.get(case))
        row(f"{name}: operator tension vs raw foreach_get co", cases["operator tension"],
            cases["raw foreach_get co"], 1.5, old_cases.get("operator tension"))
    mb = 1.0 / 2 ** 20
    old_edit = memory_before["edit"] if memory_before else None
    row(f"peak memory, amplitude on {memory_now['keys']:,} keys (MB): VmHWM growth vs build growth",
        memory_now["edit"], memory_now["build"], 2.5, old_edit, unit_scale=mb)
    lines.append("  (memory row: 'ours' is the peak growth over the resident size before the edit, 'Blender' the "
                 "resident growth building the action caused, in MB; its 'before' ratio is over this run's build)")
    if "evaluated" in memory_now:
        lines.append(f"  (before the edit, Blender's first evaluation of the new action grew the resident size by "
                     f"{memory_now['evaluated'] * mb:.0f} MB, its evaluated copy; counted in neither figure)")
    return lines
