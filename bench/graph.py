# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender's own Graph Editor operators as a side-by-side baseline, run headless.

The background screen's first area is turned into a Graph Editor. Its channel list shows only selected objects and,
for armatures, only the F-curves of selected pose bones (the default "Only Show Selected" filter), so the armature
under test is made the only selected object with every pose bone selected and every F-curve visible. Whether the
operators really edited the keys is checked by reading the keys before and after: if the editor shows nothing they
are no-ops and their timings mean nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import bpy
import numpy as np

from demo.session import compat

from . import rig


@dataclass
class KeyChange:
    """How much an operation changed an object's keys: curves and keys whose value moved, and the largest move."""

    curves: int
    curves_changed: int
    keys: int
    keys_changed: int
    max_delta: float
    max_shift: float

    @property
    def is_noop(self) -> bool:
        return self.keys_changed == 0

    def describe(self) -> str:
        return (f"{self.keys_changed:,}/{self.keys:,} keys on {self.curves_changed}/{self.curves} curves changed "
                f"(max |dv| {self.max_delta:.3g}, max |dframe| {self.max_shift:.3g})")


def snapshot(obj: bpy.types.Object) -> list[np.ndarray]:
    """Every key's (frame, value) of the object's assigned slot, one (n, 2) array per F-curve."""
    out = []
    for fc in rig.fcurves_of(obj):
        kp = fc.keyframe_points
        buf = np.empty(2 * len(kp), dtype=np.float32)
        kp.foreach_get("co", buf)
        out.append(buf.reshape(-1, 2))
    return out


def compare(before: list[np.ndarray], after: list[np.ndarray]) -> KeyChange:
    """Keys whose frame or value differs between two snapshots (a curve whose key count changed counts whole)."""
    curves_changed = keys_changed = 0
    max_delta = max_shift = 0.0
    for a, b in zip(before, after):
        if a.shape != b.shape:
            curves_changed += 1
            keys_changed += max(len(a), len(b))
            continue
        moved = np.any(a != b, axis=1)
        if moved.any():
            curves_changed += 1
            keys_changed += int(moved.sum())
            max_delta = max(max_delta, float(np.abs(a[:, 1] - b[:, 1]).max()))
            max_shift = max(max_shift, float(np.abs(a[:, 0] - b[:, 0]).max()))
    return KeyChange(len(before), curves_changed, sum(len(a) for a in before), keys_changed, max_delta, max_shift)


class GraphEditor:
    """A headless Graph Editor showing one armature's F-curves, with all of its keys selected."""

    def __init__(self) -> None:
        screen = bpy.context.screen
        self.area = screen.areas[0]
        self.area.type = 'GRAPH_EDITOR'
        self.region = next(r for r in self.area.regions if r.type == 'WINDOW')
        self.space = self.area.spaces.active
        self.space.mode = 'FCURVES'
        dopesheet = self.space.dopesheet
        dopesheet.show_only_selected = True  # as in a user's file: only the armature under test is shown
        dopesheet.show_hidden = False
        dopesheet.show_only_errors = False
        dopesheet.filter_text = ""

    def show(self, obj: bpy.types.Object) -> None:
        """Make obj the only selected (and active) object, select all its pose bones, unhide its F-curves."""
        view_layer = bpy.context.view_layer
        for other in view_layer.objects:
            other.select_set(False)
        obj.hide_set(False)
        obj.select_set(True)
        view_layer.objects.active = obj
        for pb in obj.pose.bones:
            compat().select_pose_bone(pb)
        for fc in rig.fcurves_of(obj):
            fc.hide = False
            fc.select = True
        self.space.use_only_selected_keyframe_handles = False

    def _override(self):
        return bpy.context.temp_override(area=self.area, region=self.region, space_data=self.space)

    def select_all_keys(self) -> None:
        with self._override():
            result = bpy.ops.graph.select_all(action='SELECT')
        if result != {'FINISHED'}:
            raise RuntimeError(f"graph.select_all returned {result}")

    def can_run(self, operator: str) -> bool:
        with self._override():
            return bool(getattr(bpy.ops.graph, operator).poll())

    def run(self, operator: str, **properties: float) -> None:
        """Run a Graph Editor operator (e.g. 'scale_average', factor=1.3) on the selected keys."""
        with self._override():
            result = getattr(bpy.ops.graph, operator)(**properties)
        if result != {'FINISHED'}:
            raise RuntimeError(f"graph.{operator} returned {result}")
