# SPDX-License-Identifier: GPL-3.0-or-later
"""The modal tools' slider logic (operators/slider.py, issue 10), without Blender: mouse travel to value, Shift,
Ctrl, E, typed numbers, Tab, limits. The module has no bpy; it is loaded from its file so the operators package (which
registers Blender classes) is not imported."""

from __future__ import annotations

import importlib.util
import math
import sys
from types import SimpleNamespace

import pytest

import rigs

_spec = importlib.util.spec_from_file_location("slider_under_test", rigs.REPO_ROOT / "operators" / "slider.py")
slider = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = slider  # dataclasses look their module up there
_spec.loader.exec_module(slider)


def ev(kind, value="PRESS", x=0, shift=False, ctrl=False, unicode=""):
    return SimpleNamespace(type=kind, value=value, mouse_x=x, shift=shift, ctrl=ctrl, unicode=unicode)


def move(s, x, **mods):
    return s.handle(ev("MOUSEMOVE", "NOTHING", x, **mods))


def factor_slider(start=1.0, ui_scale=1.0):
    p = slider.Parameter("factor", "Factor", soft_min=0.0, soft_max=3.0, hard_min=0.0, hard_max=10.0, step=0.1)
    s = slider.Slider([p], {"factor": start}, ui_scale=ui_scale)
    s.start(500)
    return s


def test_300_pixels_times_the_ui_scale_cover_the_soft_range():
    s = factor_slider(0.0)
    assert move(s, 600) == slider.CHANGED
    assert s.value == pytest.approx(1.0)  # 100 px of 300 is a third of 0..3
    assert move(s, 800) == slider.CHANGED
    assert s.value == pytest.approx(3.0)
    big = factor_slider(0.0, ui_scale=2.0)
    move(big, 800)
    assert big.value == pytest.approx(1.5)  # 300 px at UI scale 2 is half the range


def test_the_soft_range_clamps_until_e_allows_overshoot_to_the_hard_limits():
    s = factor_slider(2.5)
    move(s, 700)  # +2 wanted: clamped at the soft maximum
    assert s.value == pytest.approx(3.0)
    assert s.fraction == pytest.approx(1.0)
    assert s.handle(ev("E")) == slider.CHANGED  # the travel already made counts once overshoot is on
    assert s.overshoot and s.value == pytest.approx(4.5)
    move(s, 2000)
    assert s.value == pytest.approx(10.0)  # the hard limit holds even when overshooting
    move(s, -10000)
    assert s.value == 0.0
    s.handle(ev("E"))
    assert not s.overshoot


def test_e_does_nothing_where_the_edit_has_no_room_past_the_soft_range():
    p = slider.Parameter("value", "Tension", soft_min=0.0, soft_max=1.0, hard_min=0.0, hard_max=1.0)
    s = slider.Slider([p], {"value": 0.5})
    s.start(0)
    assert s.handle(ev("E")) == slider.HANDLED and not s.overshoot
    assert not any(key == "E" for key, _ in s.status())


def test_shift_moves_an_eighth_as_far():
    s = factor_slider(1.0)
    move(s, 580, shift=True)  # 80 px = 0.8 of the range's units, an eighth of it
    assert s.value == pytest.approx(1.1)
    move(s, 680)
    assert s.value == pytest.approx(2.1)


def test_ctrl_snaps_to_the_parameter_step_and_letting_go_restores_the_travel():
    s = factor_slider(1.0)
    move(s, 537, ctrl=True)  # raw 1.37
    assert s.value == pytest.approx(1.4)
    assert s.handle(ev("LEFT_CTRL", "RELEASE")) == slider.CHANGED
    assert s.value == pytest.approx(1.37)


def test_typed_numbers_set_the_value_exactly_in_the_parameters_unit():
    s = factor_slider(1.0)
    for key in ("ONE", "PERIOD", "TWO", "FIVE"):
        s.handle(ev(key))
    assert s.value == pytest.approx(1.25)
    assert move(s, 900) == slider.HANDLED and s.value == pytest.approx(1.25)  # typing wins over travel
    s.handle(ev("BACK_SPACE"))
    assert s.value == pytest.approx(1.2)
    s.handle(ev("MINUS"))  # minus flips the sign: clamped to the hard minimum 0 for a factor
    assert s.value == 0.0 and s.text() == "-1.2  (typed): limited to 0.00"
    s.handle(ev("MINUS"))
    assert s.value == pytest.approx(1.2)
    for _ in range(4):
        s.handle(ev("BACK_SPACE"))  # emptied: back to the mouse, which travelled +400 px meanwhile
    assert s.typed is None and s.value == pytest.approx(3.0)
    for key in ("NUMPAD_7", "NUMPAD_PERIOD", "NUMPAD_5"):  # past the soft range: typed values may go to the hard one
        s.handle(ev(key))
    assert s.value == pytest.approx(7.5)
    s.handle(ev("PERIOD"))  # a second point is refused
    assert s.typed == "7.5"


def test_typed_seconds_shown_in_frames_are_stored_in_seconds():
    fps = 24.0
    p = slider.Parameter("offset", "Offset", soft_min=0.0, soft_max=0.5 * fps, hard_min=-2 * fps, hard_max=2 * fps,
                         step=1.0, unit="frames", scale=fps, digits=1)
    s = slider.Slider([p], {"offset": 0.1})
    s.start(0)
    assert s.text() == "2.4 frames"
    s.handle(ev("SIX"))
    assert s.value == pytest.approx(0.25)
    s.handle(ev("BACK_SPACE"))
    move(s, 60, ctrl=True)  # +60 px of 300 over 12 frames = 2.4 frames, snapped to whole frames
    assert s.value * fps == pytest.approx(5.0)


def test_tab_cycles_through_the_parameters_and_an_enum_is_picked_by_travel():
    offset = slider.Parameter("offset", "Offset", soft_min=0.0, soft_max=0.5, hard_min=-2, hard_max=2, step=0.05)
    direction = slider.Parameter("direction", "Direction", items=(("FORWARD", "Forward"), ("REVERSE", "Reverse")))
    s = slider.Slider([offset, direction], {"offset": 0.1, "direction": "FORWARD"})
    s.start(0)
    assert s.handle(ev("TAB")) == slider.HANDLED and s.parameter.name == "direction"
    assert move(s, 100) == slider.HANDLED  # a third of the way: still nearer the first item
    assert move(s, 200) == slider.CHANGED and s.value == "REVERSE"
    assert s.text() == "Reverse"
    assert s.handle(ev("ONE")) == slider.HANDLED and s.value == "REVERSE"  # no typed numbers for an enum
    s.handle(ev("TAB"))
    assert s.parameter.name == "offset" and s.values == {"offset": pytest.approx(0.1), "direction": "REVERSE"}
    move(s, 260)
    assert s.value == pytest.approx(0.1 + 60 / 300 * 0.5)


@pytest.mark.parametrize("kind,expected", [("RET", "CONFIRM"), ("NUMPAD_ENTER", "CONFIRM"), ("LEFTMOUSE", "CONFIRM"),
                                           ("ESC", "CANCEL"), ("RIGHTMOUSE", "CANCEL")])
def test_enter_and_left_click_confirm_esc_and_right_click_cancel(kind, expected):
    s = factor_slider()
    assert s.handle(ev(kind)) == getattr(slider, expected)


@pytest.mark.parametrize("kind", ["MIDDLEMOUSE", "WHEELUPMOUSE", "WHEELDOWNMOUSE", "LEFT_ALT", "SPACE", "NDOF_MOTION",
                                  "TRACKPADPAN", "LEFT_ARROW", "UP_ARROW", "TIMER", "WINDOW_DEACTIVATE"])
def test_navigation_and_frame_events_pass_through_so_the_view_and_the_timeline_still_work(kind):
    s = factor_slider(1.0)
    assert s.handle(ev(kind)) == slider.PASS
    assert s.handle(ev(kind, "RELEASE")) == slider.PASS
    assert s.value == 1.0


@pytest.mark.parametrize("kind", ["I", "G", "X", "A", "DEL", "Z", "F3"])
def test_keys_of_other_tools_are_swallowed_so_nothing_edits_the_keys_under_the_slider(kind):
    s = factor_slider(1.0)
    assert s.handle(ev(kind)) == slider.HANDLED
    assert s.value == 1.0 and s.typed is None


def test_tab_keeps_a_typed_value_and_the_mouse_goes_on_from_it():
    offset = slider.Parameter("factor", "Factor", soft_min=0.0, soft_max=2.0, hard_min=0, hard_max=5, step=0.1)
    method = slider.Parameter("method", "Method", items=(("SHOULDER", "Shoulder"), ("REACH", "Reach")))
    s = slider.Slider([offset, method], {"factor": 1.0, "method": "SHOULDER"})
    s.start(0)
    for key in ("ONE", "PERIOD", "FIVE"):
        s.handle(ev(key))
    assert s.handle(ev("TAB")) == slider.HANDLED  # nothing to recompute: the typed value was applied already
    assert s.values["factor"] == pytest.approx(1.5) and s.typed is None
    s.handle(ev("TAB"))
    assert s.text() == "1.50"
    move(s, 30)
    assert s.value == pytest.approx(1.7)


def test_typing_past_the_limits_says_so_and_a_lone_minus_changes_nothing():
    s = factor_slider(1.0)
    assert s.handle(ev("MINUS")) == slider.HANDLED and s.value == 1.0  # a sign alone waits for a digit
    s.handle(ev("MINUS"))
    for key in ("FIVE", "ZERO"):
        s.handle(ev(key))
    assert s.value == 10.0 and s.text() == "50  (typed): limited to 10.00"
    s.handle(ev("MINUS"))
    assert s.value == 0.0 and s.text() == "-50  (typed): limited to 0.00"
    for _ in range(2):
        s.handle(ev("BACK_SPACE"))
    assert s.typed is None and s.value == 1.0


def test_snapping_stays_on_whole_steps_inside_the_limits():
    fps = 23.976
    p = slider.Parameter("offset", "Offset", soft_min=0.0, soft_max=0.5 * fps, hard_min=-2 * fps, hard_max=2 * fps,
                         step=1.0, unit="frames", scale=fps, digits=1)
    s = slider.Slider([p], {"offset": 0.1})
    s.start(0)
    move(s, 5000, ctrl=True)  # past the soft maximum of 11.988 frames: the last whole frame in it
    assert s.value * fps == pytest.approx(11.0)
    s.handle(ev("E"))
    move(s, 100000, ctrl=True)
    assert s.value * fps == pytest.approx(47.0)  # the hard maximum is 47.952 frames


def test_release_of_the_confirm_click_is_not_a_second_confirm():
    s = factor_slider()
    assert s.handle(ev("LEFTMOUSE", "RELEASE")) == slider.HANDLED


def test_limits_are_checked_when_a_parameter_is_made():
    with pytest.raises(ValueError, match="limits"):
        slider.Parameter("x", "X", soft_min=1.0, soft_max=0.0)
    with pytest.raises(ValueError, match="no start value"):
        slider.Slider([slider.Parameter("x", "X")], {})
    with pytest.raises(ValueError, match="at least one"):
        slider.Slider([], {})
    p = slider.Parameter("x", "X", soft_min=0, soft_max=1, hard_min=0, hard_max=math.inf)
    assert p.overshoots


def test_the_status_bar_lists_the_keys_and_what_they_do_now():
    s = factor_slider()
    keys = dict(s.status())
    assert keys["Shift"] == "Hold for precision" and keys["E"] == "Enable overshoot"
    move(s, 510, shift=True)
    s.handle(ev("E"))
    keys = dict(s.status())
    assert keys["Shift"] == "Precision active" and keys["E"] == "Disable overshoot"


def test_the_bar_has_ticks_every_ten_percent_taller_at_half_and_whole_and_the_handle_at_the_value():
    s = factor_slider(1.5)  # half of 0..3
    shapes = slider.bar(s, width=1000, height=26)
    ticks = [r for r in shapes if r[0] == "tick"]
    assert len(ticks) == 11
    heights = [round(r[4] - r[2], 3) for r in ticks]
    assert heights[0] == heights[10] == 12.0 and heights[5] == pytest.approx(9.6) and heights[1] == 6.0
    line = next(r for r in shapes if r[0] == "line")
    assert line[3] - line[1] == pytest.approx(300)
    handle = next(r for r in shapes if r[0] == "handle")
    assert (handle[1] + handle[3]) / 2 == pytest.approx(500)  # the middle of the line
    assert shapes[0][0] == "backdrop" and shapes[-1][0] == "text"
    s.handle(ev("E"))
    move(s, 1500)  # overshooting: the handle stays centred, the line runs past 100% dimmed
    over = slider.bar(s, width=1000, height=26)
    handle = next(r for r in over if r[0] == "handle")
    assert (handle[1] + handle[3]) / 2 == pytest.approx(500)
    assert any(r[0] == "tick_dim" for r in over) and any(r[0] == "line_dim" for r in over)
    assert not any(r[0] == "tick_dim" for r in shapes)
