# SPDX-License-Identifier: GPL-3.0-or-later
"""The slider bar drawn in an editor's header while a live slider runs, like Blender's own (`ED_slider_*`): the
rectangles of `slider.bar` (backdrop, line, ticks every 10%, handle) in the theme's colours, and the value and the
edit's name. Only imported where a window draws (gpu drawing does not exist in background mode)."""

from __future__ import annotations

import blf
import bpy
import gpu
from gpu_extras.batch import batch_for_shader

from .slider import Slider, bar


def _colours() -> dict:
    ui = bpy.context.preferences.themes[0].user_interface
    text = tuple(ui.wcol_regular.text) + (1.0,)
    dim = tuple(c * 0.8 for c in ui.wcol_regular.text) + (1.0,)
    return {"backdrop": tuple(ui.wcol_regular.inner[:3]) + (0.63,), "line": text, "tick": text, "line_dim": dim,
            "tick_dim": dim, "handle": tuple(ui.wcol_regular.text_sel) + (1.0,), "text": text}


def draw(slider: Slider, label: str, region) -> None:
    scale = bpy.context.preferences.system.ui_scale
    colours = _colours()
    shader = gpu.shader.from_builtin('UNIFORM_COLOR')
    gpu.state.blend_set('ALPHA')
    *rects, (_, text_x, text_y) = bar(slider, region.width, region.height, scale)
    for role, x0, y0, x1, y1 in rects:
        batch = batch_for_shader(shader, 'TRIS', {"pos": ((x0, y0), (x1, y0), (x1, y1), (x0, y1))},
                                 indices=((0, 1, 2), (2, 3, 0)))
        shader.uniform_float("color", colours[role])
        batch.draw(shader)
    gpu.state.blend_set('NONE')
    font = 0
    blf.size(font, 11 * scale)
    blf.color(font, *colours["text"])
    _, height = blf.dimensions(font, label)
    blf.position(font, text_x, text_y - height / 2, 0)
    blf.draw(font, label)
