# SPDX-License-Identifier: GPL-3.0-or-later
"""Section 3 of `make bench`: does an edit add frame-to-frame jitter to dense (mocap) motion?

Importable before bpy (no bpy import at module level), so the benchmark's options can list the edits.

Each edit runs through run.apply_to_object on a fresh copy of a take's action. Every rotation F-curve whose keys
the edit changed is sampled with Blender's own `fcurve.evaluate` at every integer frame of the take's original
range, before and after, and its high-frequency energy (measure.high_frequency_energy: periods shorter than 4
frames) compared. The jitter ratio of a curve is

    HF_after / (s^2 * HF_before + floor)

with s the edit's own scale (the factor for amplitude and shoulder extent, 1 for succession and reach) and floor =
(radians(0.05) / 2)^2 for quaternion components (which move half the angle): 1.0 means no jitter beyond what the
scaling explains, and the floor keeps curves with no high-frequency content at all from dividing by ~0.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from bpy.types import Action, FCurve, Object

SHORTEST_PERIOD = 4.0  # frames
FLOOR_QUATERNION = (math.radians(0.05) / 2.0) ** 2
FLOOR_ANGLE = math.radians(0.05) ** 2  # Euler / axis-angle components move the whole angle
ROTATION_PATHS = ("rotation_quaternion", "rotation_euler", "rotation_axis_angle")


@dataclass(frozen=True)
class JitterEdit:
    key: str
    label: str
    make: Callable[[ModuleType], object]  # edits module -> edit
    scale: float


JITTER_EDITS = (
    JitterEdit("succession", "succession FORWARD 0.1 s", lambda E: E.Succession(direction='FORWARD', offset=0.1), 1.0),
    JitterEdit("amplitude_0.5", "amplitude 0.5", lambda E: E.Amplitude(factor=0.5), 0.5),
    JitterEdit("amplitude_1.5", "amplitude 1.5", lambda E: E.Amplitude(factor=1.5), 1.5),
    JitterEdit("shoulder_0.6", "extent SHOULDER 0.6", lambda E: E.Extent(method='SHOULDER', factor=0.6), 0.6),
    JitterEdit("reach_0.85", "extent REACH 0.85", lambda E: E.Extent(method='REACH', factor=0.85), 1.0),
)


@dataclass
class CurveJitter:
    take: str
    curve: str
    hf_before: float
    hf_after: float
    ratio: float
    frame: float  # where the added high-frequency content is largest


def high_passed(values: np.ndarray) -> np.ndarray:
    """The detrended samples' content in periods shorter than SHORTEST_PERIOD (unwindowed: to locate, not measure)."""
    n = len(values)
    spectrum = np.fft.rfft(values - np.linspace(values[0], values[-1], n))
    spectrum[np.fft.rfftfreq(n) <= 1.0 / SHORTEST_PERIOD] = 0.0
    return np.fft.irfft(spectrum, n)


@dataclass
class EditJitter:
    label: str
    takes_run: int = 0
    takes_changed: int = 0
    curves: list[CurveJitter] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ratios(self) -> np.ndarray:
        return np.array([c.ratio for c in self.curves])

    def above(self, threshold: float) -> int:
        return int((self.ratios > threshold).sum())

    def stats(self) -> tuple[float, float, float]:
        r = self.ratios
        if not len(r):
            return float("nan"), float("nan"), float("nan")
        return float(np.median(r)), float(np.percentile(r, 90)), float(r.max())

    @property
    def worst(self) -> CurveJitter | None:
        return max(self.curves, key=lambda c: c.ratio) if self.curves else None


def curve_name(fc: FCurve) -> str:
    """'LeftArm rotation_quaternion[1]' for 'pose.bones["LeftArm"].rotation_quaternion', index 1."""
    path = fc.data_path
    if path.startswith('pose.bones["'):
        bone, _, prop = path[len('pose.bones["'):].partition('"].')
        path = f"{bone} {prop}"
    return f"{path}[{fc.array_index}]"


def _keys(fcurves: list[FCurve]) -> dict[tuple[str, int], np.ndarray]:
    out = {}
    for fc in fcurves:
        kp = fc.keyframe_points
        buf = np.empty(2 * len(kp), dtype=np.float32)
        kp.foreach_get("co", buf)
        out[(fc.data_path, fc.array_index)] = buf
    return out


def _samples(fc: FCurve, frames: list[float]) -> np.ndarray:
    evaluate = fc.evaluate
    return np.fromiter((evaluate(f) for f in frames), dtype=np.float64, count=len(frames))


def measure_edit(ext: ModuleType, obj: Object, source: Action, take: str, spec: JitterEdit,
                 result: EditJitter) -> None:
    """Apply one edit to a fresh copy of `source` and add each changed rotation curve's jitter ratio to result."""
    import time

    from . import rig  # imports bpy: only once demo.session has started it

    run = ext.operators.run
    measure = importlib.import_module(ext.__name__ + ".aesthetic_edits.measure")
    edits = ext.aesthetic_edits.edits
    rig.fresh_copy(obj, source)
    start, end = source.frame_range
    frames = [float(f) for f in range(math.ceil(start), math.floor(end) + 1)]
    curves = [fc for fc in rig.fcurves_of(obj) if fc.data_path.rsplit(".", 1)[-1] in ROTATION_PATHS]
    keys_before = _keys(curves)
    before = {(fc.data_path, fc.array_index): _samples(fc, frames) for fc in curves}
    t0 = time.perf_counter()
    try:
        report = run.apply_to_object(obj, [spec.make(edits)], run.EditOptions())
    except (ValueError, ext.operators.fcurve_adapter.MappingError) as error:
        result.notes.append(f"{take}: {type(error).__name__}: {error}")
        return
    finally:
        result.seconds += time.perf_counter() - t0
    result.takes_run += 1
    changed = 0
    after_curves = {(fc.data_path, fc.array_index): fc for fc in rig.fcurves_of(obj)}
    for key, old in keys_before.items():
        fc = after_curves.get(key)
        if fc is None:
            result.notes.append(f"{take}: {key[0]}[{key[1]}] disappeared")
            continue
        new = _keys([fc])[key]
        if old.shape == new.shape and np.array_equal(old, new):
            continue
        changed += 1
        floor = FLOOR_QUATERNION if key[0].endswith("rotation_quaternion") else FLOOR_ANGLE
        hf_before = measure.high_frequency_energy(before[key], SHORTEST_PERIOD)
        after = _samples(fc, frames)
        hf_after = measure.high_frequency_energy(after, SHORTEST_PERIOD)
        ratio = hf_after / (spec.scale ** 2 * hf_before + floor)
        added = np.abs(high_passed(after)) - spec.scale * np.abs(high_passed(before[key]))
        result.curves.append(CurveJitter(take, curve_name(fc), hf_before, hf_after, ratio,
                                         frames[int(np.argmax(added))]))
    if changed:
        result.takes_changed += 1
    elif report.notes:
        result.notes.append(f"{take}: nothing changed ({'; '.join(report.notes)})")


def table(results: dict[str, EditJitter], n_takes: int, dance: EditJitter | None, floor_note: bool = True
          ) -> list[str]:
    width = 36
    lines = [f"  {'edit':<{width}} {'takes':>7} {'curves':>6} {'median':>7} {'p90':>7} {'max':>8} {'>2':>4}  "
             "worst curve (take; its HF before -> after; frame where most was added)"]

    def row(label: str, r: EditJitter, takes: int) -> str:
        med, p90, top = r.stats()
        worst = r.worst
        where = (f"{worst.curve} ({worst.take}; {worst.hf_before:.1e} -> {worst.hf_after:.1e}; "
                 f"frame {worst.frame:g})" if worst is not None else "-")
        return (f"  {label:<{width}} {r.takes_changed:>3}/{takes:<3} {len(r.curves):>6} {med:7.2f} {p90:7.2f} "
                f"{top:8.2f} {r.above(2.0):>4}  {where}")

    for r in results.values():
        lines.append(row(r.label, r, n_takes))
    if dance is not None:
        lines.append(row(dance.label, dance, 1))
    notes = [n for r in list(results.values()) + ([dance] if dance else []) for n in r.notes]
    lines += [f"  note: {n}" for n in notes]
    if floor_note:
        lines.append("  takes: changed/run; curves: rotation F-curves whose keys the edit changed; ratio = HF_after / "
                     f"(s^2 HF_before + floor), floor {FLOOR_QUATERNION:.2e};")
        lines.append("  1.0 = no jitter added, below 1 = smoothed (or HF_before below the floor); >2: curves above 2")
    return lines


def chart(results: dict[str, EditJitter], dance: EditJitter | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in results.values() if r.curves] + ([dance] if dance is not None and dance.curves else [])
    labels = [r.label for r in rows]
    med = [r.stats()[0] for r in rows]
    p90 = [r.stats()[1] for r in rows]
    y = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(7.5, 0.55 * len(rows) + 1.5))
    ax.barh(y - 0.2, med, height=0.4, color="tab:blue", label="median")
    ax.barh(y + 0.2, p90, height=0.4, color="tab:orange", label="90th percentile")
    for i in range(len(rows)):
        ax.text(med[i], y[i] - 0.2, f" {med[i]:.2f}", va="center", fontsize=7)
        ax.text(p90[i], y[i] + 0.2, f" {p90[i]:.2f}", va="center", fontsize=7)
    ax.set_yticks(y, labels, fontsize=8)
    ax.invert_yaxis()
    ax.axvline(1.0, color="black", linewidth=0.8, linestyle="--", label="1.0: no jitter added")
    ax.set_xlabel("jitter ratio  HF_after / (s² HF_before + floor), per changed rotation curve")
    ax.set_title("Aesthetic Edits on mocap: high-frequency energy (periods < 4 frames)", fontsize=9)
    ax.set_xlim(0, max(p90 + med + [1.0]) * 1.25)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
