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
TEXTURED = 10.0  # curves with HF_before above 10x the floor also get the ratio without the floor
POP_MARGIN_DEG = 5.0  # a bone "pops" if its largest turn per frame grows by more than max(s, 1)x + this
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
    path: str
    hf_before: float
    hf_after: float
    ratio: float
    frame: float  # where the added high-frequency content is largest
    turn: "BoneTurn | None" = None  # the bone's largest frame-to-frame turn, for quaternion curves


@dataclass
class BoneTurn:
    """A quaternion bone's largest frame-to-frame rotation (degrees, sign-independent) before and after an edit."""

    take: str
    bone: str
    before: float
    after: float
    frame: float  # the frame the largest turn after the edit ends on
    frame_before: float  # the frame the largest turn before the edit ends on

    def is_pop(self, scale: float) -> bool:
        return self.after > max(scale, 1.0) * self.before + POP_MARGIN_DEG

    def describe(self) -> str:
        return (f"largest turn/frame {self.before:.1f} deg (frame {self.frame_before:g}) -> {self.after:.1f} deg "
                f"(frame {self.frame:g})")


def largest_turn(q: np.ndarray) -> tuple[float, int]:
    """(degrees, index of the later sample) of the largest rotation between consecutive (n, 4) quaternion samples;
    q and -q are the same rotation, so a hemisphere flip of the curves is no turn."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    dot = np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=1)), 0.0, 1.0)
    angles = np.degrees(2.0 * np.arccos(dot))
    i = int(np.argmax(angles))
    return float(angles[i]), i + 1


def hemisphere_flips(q: np.ndarray) -> int:
    """How many times consecutive quaternion samples jump to the other hemisphere (q -> about -q)."""
    return int((np.sum(q[1:] * q[:-1], axis=1) < 0.0).sum())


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
    turns: list[BoneTurn] = field(default_factory=list)
    flips: dict[str, int] = field(default_factory=dict)  # take -> hemisphere flips in its source quaternion curves
    scale: float = 1.0

    def pops(self) -> list[BoneTurn]:
        return [t for t in self.turns if t.is_pop(self.scale)]

    @property
    def ratios(self) -> np.ndarray:
        return np.array([c.ratio for c in self.curves])

    def textured(self) -> np.ndarray:
        """HF_after / (s^2 HF_before), no floor, of the curves with real high-frequency content to start with
        (HF_before above TEXTURED x floor): whether the edit keeps, adds to or smooths away the mocap's own jitter."""
        return np.array([c.hf_after / (self.scale ** 2 * c.hf_before) for c in self.curves
                         if c.hf_before > TEXTURED * FLOOR_QUATERNION])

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
        # Each edit's own jitter: contacts off (section 4, bench/slide.py, measures the edits with contacts).
        report = run.apply_to_object(obj, [spec.make(edits)], run.EditOptions(contacts=False))
    except (ValueError, ext.operators.fcurve_adapter.MappingError) as error:
        result.notes.append(f"{take}: {type(error).__name__}: {error}")
        return
    finally:
        result.seconds += time.perf_counter() - t0
    result.takes_run += 1
    result.scale = spec.scale
    changed = 0
    after_curves = {(fc.data_path, fc.array_index): fc for fc in rig.fcurves_of(obj)}
    after_samples = dict(before)
    added: list[CurveJitter] = []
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
        after = after_samples[key] = _samples(fc, frames)
        hf_after = measure.high_frequency_energy(after, SHORTEST_PERIOD)
        ratio = hf_after / (spec.scale ** 2 * hf_before + floor)
        more = np.abs(high_passed(after)) - spec.scale * np.abs(high_passed(before[key]))
        added.append(CurveJitter(take, curve_name(fc), key[0], hf_before, hf_after, ratio,
                                 frames[int(np.argmax(more))]))
    turns: dict[str, BoneTurn] = {}
    flips = 0
    for path in sorted({k[0] for k in before if k[0].endswith("rotation_quaternion")}):
        keys4 = [(path, i) for i in range(4)]
        if not all(k in before for k in keys4):
            continue
        q_before = np.stack([before[k] for k in keys4], axis=1)
        flips += hemisphere_flips(q_before)
        if not any(c.path == path for c in added):
            continue
        turn_before, j = largest_turn(q_before)
        turn_after, i = largest_turn(np.stack([after_samples[k] for k in keys4], axis=1))
        bone = curve_name(after_curves[keys4[0]]).rsplit(" ", 1)[0]
        turns[path] = BoneTurn(take, bone, turn_before, turn_after, frames[i], frames[j])
    result.flips[take] = flips
    for c in added:
        c.turn = turns.get(c.path)
    result.curves += added
    result.turns += turns.values()
    if changed:
        result.takes_changed += 1
    elif report.notes:
        result.notes.append(f"{take}: nothing changed ({'; '.join(report.notes)})")


def table(results: dict[str, EditJitter], n_takes: int, dance: EditJitter | None) -> list[str]:
    width = 36
    rows = [(r, n_takes) for r in results.values()] + ([(dance, 1)] if dance is not None else [])
    lines = [f"  {'edit':<{width}} {'takes':>7} {'curves':>6} {'median':>7} {'p90':>7} {'max':>8} {'>2':>4}   "
             f"| {'HF>10fl':>7} {'median':>7} {'p90':>7}",
             "      worst curve (take): HF before -> after, frame where most was added; its bone's largest turn"]
    for r, takes in rows:
        med, p90, top = r.stats()
        tex = r.textured()
        tex_stats = (f"{np.median(tex):7.2f} {np.percentile(tex, 90):7.2f}" if len(tex) else f"{'-':>7} {'-':>7}")
        lines.append(f"  {r.label:<{width}} {r.takes_changed:>3}/{takes:<3} {len(r.curves):>6} {med:7.2f} {p90:7.2f} "
                     f"{top:8.2f} {r.above(2.0):>4}   | {len(tex):>7} {tex_stats}")
        worst = r.worst
        if worst is not None:
            turn = f"; {worst.turn.describe()}" if worst.turn is not None else ""
            lines.append(f"      {worst.curve} ({worst.take}): {worst.hf_before:.1e} -> {worst.hf_after:.1e}, "
                         f"frame {worst.frame:g}{turn}")
    lines += ["  takes: changed/run; curves: rotation F-curves whose keys the edit changed; ratio = HF_after / "
              f"(s^2 HF_before + floor), floor {FLOOR_QUATERNION:.2e};",
              "  1.0 = no jitter added, below 1 = smoothed or HF_before under the floor; "
              ">2: curves with a ratio above 2;",
              f"  right of |: the curves with HF_before > {TEXTURED:g} x floor (real mocap jitter to start with), "
              "ratio HF_after / (s^2 HF_before) without the floor",
              "",
              "  Pops: largest frame-to-frame turn of each quaternion bone the edit changed (q and -q alike), "
              f"before and after; a pop: after > max(s, 1) x before + {POP_MARGIN_DEG:g} deg",
              f"  {'edit':<{width}} {'bones':>6} {'pops':>5}  worst two (take)"]
    for r, _ in rows:
        pops = sorted(r.pops(), key=lambda t: t.after - max(r.scale, 1.0) * t.before, reverse=True)
        shown = "; ".join(f"{t.bone} ({t.take}) {t.describe()}" for t in pops[:2])
        by_take: dict[str, int] = {}
        for t in pops:
            by_take[t.take] = by_take.get(t.take, 0) + 1
        where = f" (pops per take: {', '.join(f'{k} {v}' for k, v in sorted(by_take.items()))})" if pops else ""
        lines.append(f"  {r.label:<{width}} {len(r.turns):>6} {len(pops):>5}  {shown or '-'}{where}")
    flips = {}
    for r, _ in rows:
        flips.update(r.flips)
    flipped = {take: n for take, n in sorted(flips.items()) if n}
    if flipped:
        lines.append("  source quaternion curves jump to the other hemisphere (q -> -q between frames, as imported): "
                     + ", ".join(f"{take} {n}x" for take, n in flipped.items()))
    notes = [n for r, _ in rows for n in r.notes]
    lines += [f"  note: {n}" for n in notes]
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
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
