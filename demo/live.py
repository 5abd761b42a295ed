# SPDX-License-Identifier: GPL-3.0-or-later
"""Demo section: a live slider dragged as an animator drags it (issue 10), and a picture of its header bar.

The bpy module has no window, so the slider is driven the way its modal operator drives it: mouse moves and keys
go to `SlideTool.handle`. The picture draws the bar from the same geometry the header draws (`slider.bar`)."""

from __future__ import annotations

import importlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np


def _event(kind: str, x: float = 0, value: str = "PRESS", shift: bool = False, ctrl: bool = False):
    return SimpleNamespace(type=kind, value=value, mouse_x=x, shift=shift, ctrl=ctrl, unicode="")


def keys_of(action, slot) -> list[np.ndarray]:
    """Every key's co of the slot's curves, in a fixed order: to compare two states of an action bit for bit."""
    cb = action.layers[0].strips[0].channelbag(slot)
    out = []
    for fc in sorted(cb.fcurves, key=lambda f: (f.data_path, f.array_index)):
        buf = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
        fc.keyframe_points.foreach_get("co", buf)
        out.append(buf)
    return out


def same(a, b) -> bool:
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def _keys(obj) -> list[np.ndarray]:
    return keys_of(obj.animation_data.action, obj.animation_data.action_slot)


def drag_slider(ext, obj, step, problems: list[str]) -> list:
    """Drag amplitude live on `obj`'s action: a drag, precision, typed value, Esc (bit-exact), then a drag kept with
    Enter. Returns the slider states to picture: (title, Slider copy)."""
    modal = importlib.import_module(ext.__name__ + ".operators.modal_ops")
    slider = importlib.import_module(ext.__name__ + ".operators.slider")
    before = _keys(obj)
    states = []

    def snap(title, tool):
        states.append((title, slider.Slider(tool.slider.parameters, dict(tool.slider.values),
                                            overshoot=tool.slider.overshoot)))

    tool = modal.SlideTool(obj, "amplitude", {"only_selected": False}, 400)
    snap("start: factor 1 (no change)", tool)
    for x in (430, 460, 500):  # 100 px of 300 over the soft range 0..3
        tool.handle(_event("MOUSEMOVE", x, "NOTHING"))
    step(f"dragged 100 px right: {tool.header_text()}")
    snap("dragged 100 px: factor 2", tool)
    tool.handle(_event("MOUSEMOVE", 580, "NOTHING", shift=True))
    step(f"80 px more with Shift (precision): {tool.header_text()}")
    for key in ("ONE", "PERIOD", "FIVE"):
        tool.handle(_event(key))
    step(f"typed 1.5: {tool.header_text()}")
    tool.handle(_event("ESC"))
    exact = same(before, _keys(obj))
    step(f"Esc: keys back as they were, bit for bit: {exact}")
    if not exact:
        problems.append("live slider: Esc did not put the keys back exactly")
    tool = modal.SlideTool(obj, "amplitude", {"only_selected": False}, 400)
    tool.handle(_event("E"))
    tool.handle(_event("MOUSEMOVE", 800, "NOTHING"))
    snap("E (overshoot) and 400 px: factor 5", tool)
    step(f"E then 400 px: {tool.header_text()} (past the soft range 0..3)")
    tool.handle(_event("MOUSEMOVE", 480, "NOTHING", ctrl=True))
    snap("back with Ctrl (snap): factor 1.8", tool)
    step(f"back to +80 px with Ctrl (snapped to 0.1): {tool.header_text()}")
    tool.handle(_event("RET"))
    step(f"Enter: kept; {'; '.join(tool.live.notes) or 'the original is kept for Restore Original'}")
    if same(before, _keys(obj)):
        problems.append("live slider: Enter after a drag left the keys unchanged")
    return states


def slider_picture(states, path: Path) -> Path:
    """The header bar at each state, drawn from `slider.bar` as Blender's header draws it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from importlib import import_module

    slider = import_module(type(states[0][1]).__module__)
    width, height = 720, 26
    colours = {"backdrop": (0.16, 0.16, 0.16, 0.63), "line": (0.9, 0.9, 0.9, 1), "tick": (0.9, 0.9, 0.9, 1),
               "line_dim": (0.72, 0.72, 0.72, 1), "tick_dim": (0.72, 0.72, 0.72, 1), "handle": (1, 1, 1, 1)}
    fig, axes = plt.subplots(len(states), 1, figsize=(9, 0.75 * len(states) + 0.4))
    for ax, (title, s) in zip(np.atleast_1d(axes), states):
        ax.add_patch(Rectangle((0, 0), width, height, color=(0.27, 0.27, 0.27)))
        *rects, (_, tx, ty) = slider.bar(s, width, height)
        for role, x0, y0, x1, y1 in rects:
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=colours[role]))
        ax.text(tx, ty, f"Amplitude {s.parameter.label}: {s.text()}", color="white", va="center", fontsize=8)
        ax.set_xlim(0, width)
        ax.set_ylim(0, height)
        ax.set_title(title, fontsize=8, loc="left")
        ax.axis("off")
    fig.suptitle("The live slider's header bar (as drawn in the editor's header)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
