# SPDX-License-Identifier: GPL-3.0-or-later
"""The slider bar drawn in an editor's header while a live slider runs, like Blender's own (`ED_slider_*`):
a backdrop, the line over the soft range (dimmed past it when overshooting), ticks every 10% (taller at 50% and
100%), the handle, the value in the parameter's unit and the edit's name. Only imported when a window draws."""

from __future__ import annotations

import blf
import bpy
import gpu
from gpu_extras.batch import batch_for_shader

from .slider import PIXELS, Slider

_OVERSHOOT_MARGIN = 0.2  # of the range drawn either side when overshooting, as Blender draws it


def _rect(shader, x0: float, y0: float, x1: float, y1: float, color) -> None:
    batch = batch_for_shader(shader, 'TRIS', {"pos": ((x0, y0), (x1, y0), (x1, y1), (x0, y1))},
                             indices=((0, 1, 2), (2, 3, 0)))
    shader.uniform_float("color", color)
    batch.draw(shader)


def _theme():
    ui = bpy.context.preferences.themes[0].user_interface
    text = tuple(ui.wcol_regular.text) + (1.0,)
    handle = tuple(ui.wcol_regular.text_sel) + (1.0,)
    back = tuple(ui.wcol_regular.inner[:3]) + (0.63,)
    return text, handle, back


def draw(slider: Slider, label: str, region) -> None:
    scale = bpy.context.preferences.system.ui_scale
    span = PIXELS * scale
    text, handle, back = _theme()
    dim = tuple(c * 0.8 for c in text[:3]) + (1.0,)
    mid_y = region.height / 2
    x0 = region.width / 2 - span / 2
    line_w, tick_h = 1.5 * scale, 12.0 * scale
    start = 0.0  # the fraction at the line's left end
    if slider.overshoot:
        start = slider.fraction - 0.5 - _OVERSHOOT_MARGIN
        x0 -= span * _OVERSHOOT_MARGIN
        width = span * (1 + 2 * _OVERSHOOT_MARGIN)
        handle_x = region.width / 2
    else:
        width = span
        handle_x = x0 + span * min(max(slider.fraction, 0.0), 1.0)
    shader = gpu.shader.from_builtin('UNIFORM_COLOR')
    gpu.state.blend_set('ALPHA')
    font = 0
    blf.size(font, 11 * scale)
    label_w, label_h = blf.dimensions(font, label)
    pad = (region.height - tick_h) / 2
    _rect(shader, x0 - label_w - 3 * pad, 2 * scale, x0 + width + pad, region.height - 2 * scale, back)
    _rect(shader, x0, mid_y - line_w / 2, x0 + width, mid_y + line_w / 2, text)
    if slider.overshoot:  # the soft range bright, beyond it dimmed
        zero = x0 - start * span
        left, right = max(x0, min(zero, x0 + width)), max(x0, min(zero + span, x0 + width))
        _rect(shader, x0, mid_y - line_w / 2, left, mid_y + line_w / 2, dim)
        _rect(shader, right, mid_y - line_w / 2, x0 + width, mid_y + line_w / 2, dim)
    end = start + width / span
    tick = int(-(-start * 100 // 10) * 10)  # the first multiple of 10% at or after the line's start
    while tick <= end * 100 + 1e-6:
        h = tick_h if tick % 100 == 0 else tick_h * (0.8 if tick % 50 == 0 else 0.5)
        x = x0 + (tick / 100 - start) * span
        _rect(shader, x - line_w / 2, mid_y - h / 2, x + line_w / 2, mid_y + h / 2,
              dim if tick < 0 or tick > 100 else text)
        tick += 10
    _rect(shader, handle_x - line_w, mid_y - tick_h / 2, handle_x + line_w, mid_y + tick_h / 2, handle)
    gpu.state.blend_set('NONE')
    blf.color(font, *text)
    blf.position(font, x0 - label_w - 1.5 * pad, mid_y - label_h / 2, 0)
    blf.draw(font, label)
