# SPDX-License-Identifier: GPL-3.0-or-later
"""`make bench`: how fast the mapping and the edits are, side by side with bulk F-curve access and Blender's own
Graph Editor operators, on a 100-bone action with 2 M keys and on the shared dance take; and whether the edits add
frame-to-frame jitter to the shared mocap takes (section 3, bench/jitter.py); and whether the feet stay planted
on the shared walks with contacts (section 4, bench/slide.py).

Blender is started with the extension installed as a user installs it (demo.session). Every case is repeated and
the repetitions are interleaved (a, b, c, a, b, c, ...), so a busy machine slows all cases alike; medians are
reported. The table goes to stdout and bench_output/bench.txt, a bar chart of the ratios to bench_output/bench.png,
one of the jitter ratios (section 3, the shared mocap takes) to bench_output/jitter.png.

First, issue 9's targets (bench/targets.py): one table of ours beside Blender's `graph.scale_average` (and a raw
`foreach_get`, and peak memory in a fresh process), with the same figures for the code of an older commit (`--before
REV`, exported with `git archive` and measured in a child process; `--before none` skips it).

Options: --reps-mapping N (3), --reps-edits N (3), --keys N (2000 keys per F-curve), --profile (cProfile the
adapter's read and write and print where the time goes), --no-chart, --no-jitter, --no-contacts, --jitter-dance EDIT,
--targets-only (only issue 9's table), --no-targets, --before REV (b9948ac, the commit issue 9's work started
from), --reps-live N (5), --reps-operator N (3). This commit's targets and the older commit's are each measured in a
child process of their own, the peak memory in two more.
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import gc
import io
import json
import os
import platform
import pstats
import re
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from demo import session

from . import targets
from .jitter import JITTER_EDITS

if TYPE_CHECKING:  # bpy may only be imported once session.start() has set up the user resources
    from bpy.types import Action, FCurve, Object

OUTPUT_DIR = session.REPO_ROOT / "bench_output"
MAPPING_GOAL = 2.0  # the mapping issue: ours / raw <= 2x
_T0 = time.perf_counter()
T = TypeVar("T")


def progress(message: str) -> None:
    print(f"[{time.perf_counter() - _T0:6.1f} s] {message}", flush=True)


@dataclass
class Case:
    """One timed case: its samples (seconds) and, once checked, what it did to the keys."""

    label: str
    samples: list[float] = field(default_factory=list)
    effect: str = ""

    @property
    def median(self) -> float:
        return statistics.median(self.samples) if self.samples else float("nan")

    @property
    def low(self) -> float:
        return min(self.samples) if self.samples else float("nan")


def timed_result(fn: Callable[[], T]) -> tuple[float, T]:
    """(seconds, result) of one call, after a garbage collection so earlier garbage is not charged to it."""
    gc.collect()
    start = time.perf_counter()
    result = fn()
    return time.perf_counter() - start, result


def timed(fn: Callable[[], object]) -> float:
    return timed_result(fn)[0]


# -- the machine --------------------------------------------------------------------------------------------------
def machine_line(bpy: ModuleType) -> str:
    model = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    return (f"machine: {model}, {cores} cores (load average at start {load}); Python {platform.python_version()}, "
            f"bpy {bpy.app.version_string}, numpy {np.__version__}")


# -- 1. mapping round trip ----------------------------------------------------------------------------------------
raw_round_trip = targets.raw_round_trip  # the floor: every key's co read and written in bulk, update() per curve


def _get_set(kp, names: tuple[str, ...], dtype: type, width: int) -> None:
    """Bulk-read and bulk-write the named key arrays unchanged."""
    for name in names:
        buf = np.empty(width * len(kp), dtype=dtype)
        kp.foreach_get(name, buf)
        kp.foreach_set(name, buf)


def raw_all_arrays(fcurves: list[FCurve]) -> None:
    """Every array the adapter reads and writes (co, both handles, 4 int enums), bulk, without update()."""
    for fc in fcurves:
        _get_set(fc.keyframe_points, ("co", "handle_left", "handle_right"), np.float32, 2)
        _get_set(fc.keyframe_points, ("interpolation", "easing", "handle_left_type", "handle_right_type"),
                 np.int32, 1)


def raw_shape_round_trip(fcurves: list[FCurve]) -> None:
    """What a shape-preserving raw write needs: bulk get/set of co and both handles, one update() per curve."""
    for fc in fcurves:
        _get_set(fc.keyframe_points, ("co", "handle_left", "handle_right"), np.float32, 2)
        fc.update()


def nudge(representation: object) -> None:
    """Change every track slightly: values *= 1.0001, handles moved by the same delta."""
    for track in representation.tracks:
        delta = track.values * 1e-4
        track.writable("values", "handle_left", "handle_right")  # the keys as read are read-only (copy on write)
        track.values += delta
        track.handle_left[..., 1] += delta
        track.handle_right[..., 1] += delta


def bench_mapping(ext: ModuleType, obj: Object, reps: int) -> dict[str, Case]:
    fa = ext.operators.fcurve_adapter
    fcurves = _fcurves(obj)
    cases = {key: Case(label) for key, label in (
        ("raw", "(a) raw: foreach_get/set 'co' + update() per curve"),
        ("raw_all", "(a') raw, all 7 key arrays get/set, no update()"),
        ("raw_shape", "(a'') raw, co + both handles get/set + update()"),
        ("plain", "(b0) ours unedited round trip: write(read(obj))"),
        ("ours", "(b) ours unedited, forced: write(read(obj), force=True)"),
        ("ours_read", "    of which read(obj)"),
        ("ours_write", "    of which write(force=True)"),
        ("edited", "(c) ours edited: read, values*=1.0001, write"),
        ("edited_read", "    of which read(obj)"),
        ("edited_write", "    of which write() (update() per curve)"),
    )}
    for rep in range(reps):
        progress(f"mapping, repetition {rep + 1}/{reps}")
        cases["raw"].samples.append(timed(lambda: raw_round_trip(fcurves)))
        cases["raw_all"].samples.append(timed(lambda: raw_all_arrays(fcurves)))
        cases["raw_shape"].samples.append(timed(lambda: raw_shape_round_trip(fcurves)))
        cases["plain"].samples.append(timed(lambda: fa.write(fa.read(obj))))  # untouched curves are not rewritten
        read_s, mapping = timed_result(lambda: fa.read(obj))
        write_s = timed(lambda: fa.write(mapping, force=True))
        cases["ours_read"].samples.append(read_s)
        cases["ours_write"].samples.append(write_s)
        cases["ours"].samples.append(read_s + write_s)
        read_s, mapping = timed_result(lambda: fa.read(obj))
        nudge(mapping.representation)
        write_s, written = timed_result(lambda: fa.write(mapping))
        if len(written) != len(mapping.representation.tracks):
            raise RuntimeError(f"the edited write wrote {len(written)} tracks, expected all")
        cases["edited_read"].samples.append(read_s)
        cases["edited_write"].samples.append(write_s)
        cases["edited"].samples.append(read_s + write_s)
    return cases


def profile_call(what: str, fn: Callable[[], object], sort: str = "tottime", limit: int = 12) -> str:
    """cProfile of one call: the `limit` functions first by `sort`, with shortened paths."""
    profiler = cProfile.Profile()
    profiler.runcall(fn)
    stream = io.StringIO()
    pstats.Stats(profiler, stream=stream).sort_stats(sort).print_stats(limit)
    body = [line for line in stream.getvalue().splitlines() if line.strip() and "List reduced" not in line]
    text = "\n".join(body[2:])
    text = re.sub(r"\S*/extensions/user_default/aesthetic_edits/", "", text)
    text = re.sub(r"\S*/site-packages/", "", text)
    return f"--- profile: {what} (sorted by {sort})\n{text}"


def profile_mapping(ext: ModuleType, obj: Object) -> str:
    """Where the adapter's read, force-write and edited write spend their time."""
    fa = ext.operators.fcurve_adapter
    return "\n".join([
        profile_call("read(obj)", lambda: fa.read(obj)),
        profile_call("write(read(obj), force=True)", lambda: fa.write(fa.read(obj), force=True)),
        profile_call("edited: read, nudge, write", lambda: _edited_once(fa, obj)),
    ])


def profile_edit(ext: ModuleType, obj: Object, source: Action) -> str:
    """Where an amplitude edit through run.apply_to_object spends its time (on a fresh copy of the input)."""
    from . import rig

    run = ext.operators.run
    edit = ext.aesthetic_edits.edits.Amplitude(factor=1.3)
    rig.fresh_copy(obj, source)
    text = profile_call("run.apply_to_object(obj, [Amplitude(1.3)]) on the 100-bone action",
                        lambda: run.apply_to_object(obj, [edit], run.EditOptions()), sort="cumtime", limit=25)
    rig.fresh_copy(obj, source)
    return text


def array_costs(obj: Object, reps: int = 3) -> str:
    """Seconds to foreach_get / foreach_set each key array the adapter moves, over every F-curve (median)."""
    fcurves = _fcurves(obj)
    arrays = (("co", 2, np.float32), ("handle_left", 2, np.float32), ("handle_right", 2, np.float32),
              ("interpolation", 1, np.int32), ("easing", 1, np.int32), ("handle_left_type", 1, np.int32),
              ("handle_right_type", 1, np.int32), ("co", 2, np.float64), ("back", 1, np.float32))
    lines = ["--- per key array, all F-curves, median of 3 (s)", f"  {'array':<26} {'foreach_get':>11} "
             f"{'foreach_set':>11}"]
    for name, width, dtype in arrays:
        bufs = [np.empty(width * len(fc.keyframe_points), dtype) for fc in fcurves]
        gets, sets = [], []
        for _ in range(reps):
            gets.append(timed(lambda: [fc.keyframe_points.foreach_get(name, b) for fc, b in zip(fcurves, bufs)]))
            sets.append(timed(lambda: [fc.keyframe_points.foreach_set(name, b) for fc, b in zip(fcurves, bufs)]))
        label = f"{name} ({np.dtype(dtype).name})"
        lines.append(f"  {label:<26} {statistics.median(gets):11.3f} {statistics.median(sets):11.3f}")
    updates = [timed(lambda: [fc.update() for fc in fcurves]) for _ in range(reps)]
    lines.append(f"  {'update() per curve':<26} {statistics.median(updates):11.3f}")
    return "\n".join(lines)


def _edited_once(fa: ModuleType, obj: Object) -> None:
    mapping = fa.read(obj)
    nudge(mapping.representation)
    fa.write(mapping)


def _fcurves(obj: Object) -> list[FCurve]:
    from . import rig

    return rig.fcurves_of(obj)


# -- 2. edits ---------------------------------------------------------------------------------------------------
def edit_cases(bpy: ModuleType, ext: ModuleType) -> list[tuple[str, str, Callable[[Object], object] | None]]:
    """(key, label, fn(obj)) for each edit through run.apply_to_object, the amplitude operator, and Blender's."""
    run = ext.operators.run
    edits = ext.aesthetic_edits.edits
    options = run.EditOptions(label="", bones=None)

    def apply(edit: object) -> Callable[[Object], object]:
        return lambda obj: run.apply_to_object(obj, [edit], options)

    def operator(obj: Object) -> None:
        bpy.context.view_layer.objects.active = obj
        with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
            result = bpy.ops.aesthetic.amplitude(factor=1.3, only_selected=False)
        if result != {'FINISHED'}:
            raise RuntimeError(f"aesthetic.amplitude returned {result}")

    return [
        ("succession", "ours succession FORWARD 0.1 s", apply(edits.Succession(direction='FORWARD', offset=0.1))),
        ("amplitude", "ours amplitude 1.3", apply(edits.Amplitude(factor=1.3))),
        ("amplitude_op", "ours amplitude 1.3, bpy.ops.aesthetic", operator),
        ("extent_shoulder", "ours extent SHOULDER 0.7", apply(edits.Extent(method='SHOULDER', factor=0.7))),
        ("extent_reach", "ours extent REACH 0.8", apply(edits.Extent(method='REACH', factor=0.8))),
        ("tension", "ours tension 0.8", apply(edits.Tension(value=0.8))),
        ("scale_average", "Blender graph.scale_average 1.3", None),
        ("push_pull", "Blender graph.push_pull 1.3", None),
    ]


def bench_edits(bpy: ModuleType, ext: ModuleType, obj: Object, source: Action, reps: int, name: str
                ) -> dict[str, Case]:
    """Every case on a fresh copy of `source` each time (so all edit the same input), interleaved, `reps` times."""
    from . import graph, rig

    editor = graph.GraphEditor()
    editor.show(obj)
    specs = edit_cases(bpy, ext)
    cases = {key: Case(label) for key, label, _ in specs}
    for rep in range(reps):
        for key, label, fn in specs:
            progress(f"edits on {name}, repetition {rep + 1}/{reps}: {label}")
            rig.fresh_copy(obj, source)
            if fn is None:
                editor.show(obj)
                editor.select_all_keys()
                if not editor.can_run(key):
                    cases[key].effect = "NO-OP: the Graph Editor shows no F-curves (baseline meaningless)"
                    continue
                call = functools.partial(editor.run, key, factor=1.3)
            else:
                call = functools.partial(fn, obj)
            before = graph.snapshot(obj) if rep == 0 else None
            cases[key].samples.append(timed(call))
            if before is not None:
                change = graph.compare(before, graph.snapshot(obj))
                cases[key].effect = change.describe()
                if change.is_noop and key in ("scale_average", "push_pull"):
                    cases[key].effect = "NO-OP: " + cases[key].effect + " (baseline meaningless)"
    rig.fresh_copy(obj, source)
    return cases


# -- the table ----------------------------------------------------------------------------------------------------
def _row(case: Case, ratio: str, width: int = 50) -> str:
    return f"  {case.label:<{width}} {case.median:8.3f} {case.low:8.3f}  {ratio:>8}  {case.effect}".rstrip()


def mapping_table(cases: dict[str, Case], summary: str, reps: int) -> list[str]:
    base, shape = cases["raw"].median, cases["raw_shape"].median
    lines = [f"1. Mapping round trip: {summary}; median of {reps}",
             f"  {'case':<50} {'median s':>8} {'min s':>8}  {'x (a)':>8}  {'x (a)' + chr(39) * 2:>8}"]
    for case in cases.values():
        lines.append(_row(case, f"{case.median / base:.2f}x  {case.median / shape:7.2f}x"))
    edited = cases["edited"].median
    lines.append(f"  our edited round trip (c): {edited / base:.2f}x (a) raw co-only, "
                 f"{edited / shape:.2f}x (a'') raw co + handles (the shape-preserving floor)")
    return lines


def edits_table(cases: dict[str, Case], title: str, reps: int) -> list[str]:
    scale = cases["scale_average"]
    lines = [f"  {title}; median of {reps}",
             f"  {'case':<50} {'median s':>8} {'min s':>8}  {'x s.avg':>8}  keys changed (first repetition)"]
    for case in cases.values():
        ok = scale.samples and case.samples and "NO-OP" not in scale.effect
        lines.append(_row(case, f"{case.median / scale.median:.2f}x" if ok else "-"))
    return lines


def ratio_lines(mapping: dict[str, Case], edits: dict[str, dict[str, Case]]
                ) -> tuple[list[str], dict[str, float]]:
    raw = mapping["raw"].median
    ratios = {"mapping (b0) unedited round trip / raw": mapping["plain"].median / raw,
              "mapping (b) unedited, forced rewrite / raw": mapping["ours"].median / raw,
              "mapping (c) edited / raw": mapping["edited"].median / raw,
              "mapping (c) edited / raw (a'') co+handles": mapping["edited"].median / mapping["raw_shape"].median}
    for name, cases in edits.items():
        for blender in ("scale_average", "push_pull"):
            other = cases[blender]
            if other.samples and "NO-OP" not in other.effect:
                ratios[f"{name}: amplitude / {blender}"] = cases["amplitude"].median / other.median
    lines = ["Ratios (medians; mapping goal <= 2x raw)"]
    lines += [f"  {key:<50} {value:8.2f}x" for key, value in ratios.items()]
    return lines, ratios


def chart(ratios: dict[str, float], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(ratios)
    values = [ratios[k] for k in labels]
    fig, ax = plt.subplots(figsize=(8, 0.5 * len(labels) + 1.4))
    colors = ["tab:blue" if k.startswith("mapping") else "tab:orange" for k in labels]
    ax.barh(range(len(labels)), values, color=colors)
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.axvline(1.0, color="black", linewidth=0.8)
    ax.axvline(MAPPING_GOAL, color="tab:red", linestyle="--", linewidth=0.8, label="mapping goal (2x raw)")
    for i, v in enumerate(values):
        ax.text(v, i, f" {v:.2f}x", va="center", fontsize=8)
    ax.set_xlabel("time ratio (ours / baseline), median")
    ax.set_title("Aesthetic Edits: ours vs raw F-curve I/O and Blender's Graph Editor operators", fontsize=9)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_xlim(0, max(values + [MAPPING_GOAL]) * 1.2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- 3. jitter on dense motion ----------------------------------------------------------------------------------
def bench_jitter(ext: ModuleType, dance: Object | None, dance_source: Action | None, args: argparse.Namespace,
                 chart_too: bool) -> list[str]:
    """Section 3: each edit on each mocap take but the long dance (plus one edit on the dance), jitter ratios."""
    from . import jitter, rig

    title = "3. Dense motion: jitter (high-frequency energy, periods < 4 frames) added by each edit on the mocap takes"
    if not rig.MOCAP_DIR.is_dir():
        progress(f"NOTE: {rig.MOCAP_DIR} not found: the jitter section is skipped")
        return [title, f"  skipped: {rig.MOCAP_DIR} not found"]
    takes = rig.mocap_takes()
    results = {spec.key: jitter.EditJitter(spec.label) for spec in JITTER_EDITS}
    total_frames = 0
    for path in takes:
        progress(f"jitter: importing {path.name}")
        obj = rig.import_take(path)
        source = obj.animation_data.action
        source.use_fake_user = True
        start, end = source.frame_range
        total_frames += int(end - start) + 1
        for spec in JITTER_EDITS:
            progress(f"jitter: {path.stem}: {spec.label}")
            jitter.measure_edit(ext, obj, source, path.stem, spec, results[spec.key])
        rig.fresh_copy(obj, source)
    dance_result = None
    if args.jitter_dance != "none" and dance is not None and dance_source is not None:
        spec = next(e for e in JITTER_EDITS if e.key == args.jitter_dance)
        progress(f"jitter: {rig.DANCE_TAKE.stem}: {spec.label}")
        dance_result = jitter.EditJitter(f"{spec.label}, dance take only")
        jitter.measure_edit(ext, dance, dance_source, rig.DANCE_TAKE.stem, spec, dance_result)
        rig.fresh_copy(dance, dance_source)
    fps = rig.bpy.context.scene.render.fps / rig.bpy.context.scene.render.fps_base
    lines = [title, f"  {len(takes)} takes ({total_frames:,} frames; every take in {rig.MOCAP_DIR.name}/ but "
                    f"{rig.DANCE_TAKE.name}, which gets one edit only), each edit on a fresh copy of the take's "
                    "action;",
             f"  the scene runs at {fps:g} fps (the importer keeps one key per BVH frame), so 0.1 s is {0.1 * fps:g} "
             "frames; samples at every integer frame with fcurve.evaluate"]
    lines += jitter.table(results, len(takes), dance_result)
    if chart_too:
        OUTPUT_DIR.mkdir(exist_ok=True)
        jitter.chart(results, dance_result, OUTPUT_DIR / "jitter.png")
    return lines


# -- main ---------------------------------------------------------------------------------------------------------
def bench_batch_shots(bpy, ext: ModuleType, n: int) -> list[str]:
    """Section 6 (issue 12): n real shots (the default character's bow, saved) through the batch command's own
    shot processes, 1 worker vs the pool, and the cost of starting the shot command (`check` on a tiny script)."""
    import tempfile

    from demo import character

    from .batch import bench_batch, pool  # this checkout's pool (no bpy), as bench_batch runs it

    folder = Path(tempfile.mkdtemp(prefix="aesthetic-edits-bench-shots-"))
    bpy.ops.wm.read_homefile(use_empty=True)
    character.make_bow(character.build_default_character())
    shot = folder / "bow.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot), copy=True)
    style = folder / "style.toml"
    style.write_text('version = 1\n[[edit]]\ntype = "amplitude"\nfactor = 1.3\n[[edit]]\ntype = "succession"\n'
                     'offset = 0.1\n', encoding="utf-8")
    command = ext.batch.cli.worker_command()

    def jobs(count: int, reports: Path) -> list:
        return [pool.ShotJob(str(shot), command + ["shot", "--script", str(style), "--output",
                                                   str(reports / f"out{i}.blend"), "--report",
                                                   str(reports / f"shot{i}.json"), str(shot)],
                             str(reports / f"shot{i}.json"), 600.0) for i in range(count)]

    progress(f"batch: {n} real shots (bow, amplitude and succession), 1 worker vs the pool")
    noops = {"python -c 'import bpy'": lambda: [sys.executable, "-c", "import bpy"]}
    return bench_batch(jobs, n, noop_argv=lambda: command + ["check", "--script", str(style)], extra_noops=noops,
                       progress=progress)


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    parser.add_argument("--reps-mapping", type=int, default=3)
    parser.add_argument("--reps-edits", type=int, default=3)
    parser.add_argument("--keys", type=int, default=2000, help="keys per F-curve of the 100-bone action")
    parser.add_argument("--profile", action="store_true", help="cProfile the adapter's read and write")
    parser.add_argument("--no-chart", action="store_true")
    parser.add_argument("--no-jitter", action="store_true", help="skip section 3 (jitter on the mocap takes)")
    parser.add_argument("--no-contacts", action="store_true", help="skip section 4 (foot slide on the walks)")
    parser.add_argument("--targets-only", action="store_true", help="only issue 9's targets table")
    parser.add_argument("--no-targets", action="store_true", help="skip issue 9's targets table")
    parser.add_argument("--before", default="93de4a4", help="the commit whose code the targets are also measured "
                        "on ('none' to skip)")
    parser.add_argument("--reps-live", type=int, default=5)
    parser.add_argument("--batch-shots", type=int, default=8, help="shots in the batch throughput section (0: skip)")
    parser.add_argument("--reps-operator", type=int, default=3)
    parser.add_argument("--extension-source", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--memory-child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--targets-child", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--jitter-dance", default="amplitude_1.5",
                        choices=[e.key for e in JITTER_EDITS] + ["none"],
                        help="the one edit also measured on the long dance take (default amplitude_1.5)")
    return parser.parse_args(argv)


def target_actions(rig, obj, pristine, dance, args) -> dict:
    """The inputs of issue 9's targets: name -> (object, source action, live updates too, operator repetitions)."""
    live_obj = rig.build_armature("Live60", 60)
    live_action = rig.build_smooth_action(live_obj)
    live_action.use_fake_user = True
    out = {"48k": (live_obj, live_action, True, args.reps_operator + 2),
           "2M": (obj, pristine, False, args.reps_operator)}
    if dance is not None:
        dance.animation_data.action.use_fake_user = True
        out["dance"] = (dance, dance.animation_data.action, True, args.reps_operator)
    return out


def targets_child(args: argparse.Namespace) -> int:
    """Issue 9's targets measured with the extension built from --extension-source; the figures go to a JSON file."""
    bpy, ext = session.start(args.extension_source)
    from . import rig

    obj = rig.build_armature()
    pristine = rig.build_dense_action(obj, n_keys=args.keys)
    pristine.use_fake_user = True
    found = targets.measure(bpy, ext, target_actions(rig, obj, pristine, rig.import_dance(), args), args.reps_live,
                            lambda m: progress("(before) " + m))
    args.targets_child.write_text(json.dumps(found))
    return 0


def child_figures(args: argparse.Namespace, source: Path, name: str) -> dict:
    """Issue 9's targets measured in a child process with the extension built from `source` (so this commit's code
    and an older one's are measured alike, each in a process of its own)."""
    import subprocess
    import tempfile

    out = Path(tempfile.mkdtemp(prefix="aesthetic-edits-targets-")) / "targets.json"
    progress(f"measuring the targets on {name} (a child process)")
    command = [sys.executable, "-m", "bench", "--targets-child", str(out), "--extension-source", str(source),
               "--keys", str(args.keys), "--reps-live", str(args.reps_live), "--reps-operator",
               str(args.reps_operator)]
    proc = subprocess.run(command, cwd=session.REPO_ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"measuring {name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return json.loads(out.read_text())


def before_figures(args: argparse.Namespace) -> tuple[dict | None, dict | None, str]:
    """The targets and peak memory measured on the code of commit --before (child processes), or Nones."""
    if args.before == "none":
        return None, None, ""
    import subprocess
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="aesthetic-edits-before-"))
    rev = subprocess.run(["git", "rev-parse", "--short", args.before], capture_output=True, text=True,
                         cwd=session.REPO_ROOT, check=True).stdout.strip()
    archive = subprocess.run(["git", "archive", args.before], capture_output=True, cwd=session.REPO_ROOT, check=True)
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)
    wheels = session.REPO_ROOT / "wheels"
    if wheels.is_dir() and not (folder / "wheels").exists():  # (git-ignored: a manifest listing wheels needs them)
        (folder / "wheels").symlink_to(wheels, target_is_directory=True)
    found = child_figures(args, folder, f"commit {rev}'s code")
    progress(f"peak memory on commit {rev}'s code (a fresh process)")
    return found, targets.memory(args.keys, folder), rev


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if args.memory_child:
        print("MEMORY " + json.dumps(targets.memory_child(args.keys, args.extension_source)), flush=True)
        return 0
    if args.targets_child is not None:
        return targets_child(args)
    progress("starting Blender with the extension installed (demo.session)")
    bpy, ext = session.start()
    from . import rig

    lines = [machine_line(bpy), "Aesthetic Edits benchmark, " + time.strftime("%Y-%m-%d %H:%M"), ""]
    progress(lines[0])
    if not args.no_targets:
        now = child_figures(args, session.REPO_ROOT, "this checkout's code")
        progress("peak memory of a 2 M-key edit (a fresh process)")
        memory_now = targets.memory(args.keys)
        before, memory_before, rev = before_figures(args)
        lines += [f"0. Issue 9's targets: ours vs Blender's on the same keys, medians (LiveEdit {args.reps_live} "
                  f"reps x 2 updates, operators {args.reps_operator}+ reps)"
                  + (f"; 'before' is commit {rev}'s code in the same run" if rev else "")]
        lines += targets.table(now, before, memory_now, memory_before)
        lines.append("")
        if args.targets_only:
            text = "\n".join(lines) + "\n"
            OUTPUT_DIR.mkdir(exist_ok=True)
            (OUTPUT_DIR / "targets.txt").write_text(text)
            print()
            print(text)
            return 0

    progress(f"building the 100-bone armature and its action ({args.keys} keys per F-curve, in bulk)")
    obj = rig.build_armature()
    action = rig.build_dense_action(obj, n_keys=args.keys)
    pristine = action.copy()  # the input of the edit benchmarks (the mapping benchmark writes to `action`)
    n_curves, n_keys = rig.key_count(obj)
    summary = f"{len(obj.pose.bones)} bones, {n_curves:,} F-curves, {n_keys:,} keys"
    progress(f"built: {summary}")

    mapping = bench_mapping(ext, obj, args.reps_mapping)
    lines += mapping_table(mapping, summary, args.reps_mapping) + [""]
    profile = ""
    if args.profile:
        progress("profiling the adapter (cProfile) and timing each key array")
        profile = profile_mapping(ext, obj) + "\n" + array_costs(obj)

    edits: dict[str, dict[str, Case]] = {}
    lines.append("2. Edits through run.apply_to_object (read, edit, write, keep the original), each on a fresh copy "
                 "of the action, vs Blender's Graph Editor operators on all keys")
    rig.fresh_copy(obj, pristine)
    if args.profile:
        progress("profiling an amplitude edit (cProfile)")
        profile += "\n" + profile_edit(ext, obj, pristine)
    edits["100 bones"] = bench_edits(bpy, ext, obj, pristine, args.reps_edits, "100 bones")
    lines += edits_table(edits["100 bones"], f"(i) the 100-bone action: {summary}", args.reps_edits)
    lines.append("")

    progress(f"importing the dance take {rig.DANCE_TAKE.name} with Blender's BVH importer")
    dance = rig.import_dance()
    if dance is None:
        progress(f"NOTE: {rig.DANCE_TAKE} not found: the dance take is skipped")
        lines.append(f"  (ii) dance take skipped: {rig.DANCE_TAKE} not found")
    else:
        d_curves, d_keys = rig.key_count(dance)
        d_summary = f"{len(dance.pose.bones)} bones, {d_curves:,} F-curves, {d_keys:,} keys"
        progress(f"imported: {d_summary}")
        d_source = dance.animation_data.action
        d_source.use_fake_user = True
        edits["dance"] = bench_edits(bpy, ext, dance, d_source, args.reps_edits, "dance")
        lines += edits_table(edits["dance"], f"(ii) dance take {rig.DANCE_TAKE.name}: {d_summary}",
                             args.reps_edits)
    lines.append("")
    if not args.no_jitter:
        lines += bench_jitter(ext, dance, d_source if dance is not None else None, args, chart_too=not args.no_chart)
        lines.append("")
    if not args.no_contacts:
        from .slide import bench_slide

        progress("contacts: foot slide on the shared walks, contacts off and on")
        lines += bench_slide(bpy, ext)
        lines.append("")
    from .simulate import bench_simulate  # section 5: the simulate pass (issue 11)
    lines += bench_simulate(bpy, ext, progress) + [""]
    if args.batch_shots:
        lines += bench_batch_shots(bpy, ext, args.batch_shots) + [""]
    ratio_text, ratios = ratio_lines(mapping, edits)
    lines += ratio_text
    lines += ["", "Notes: ours amplitude scales rotation channels only (its default); Blender's operators scale every "
              "selected key", "(location and scale too). Tension is kept as an ID property: keys stay unchanged."]

    OUTPUT_DIR.mkdir(exist_ok=True)
    text = "\n".join(lines) + "\n" + (("\n" + profile + "\n") if profile else "")
    (OUTPUT_DIR / "bench.txt").write_text(text)
    if not args.no_chart:
        chart(ratios, OUTPUT_DIR / "bench.png")
    progress(f"{len(bpy.data.actions)} actions left in the file (copies are removed as the benchmark goes)")
    progress(f"done; wrote {OUTPUT_DIR / 'bench.txt'}" + ("" if args.no_chart else " and the charts"))
    print()
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
