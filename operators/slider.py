# SPDX-License-Identifier: GPL-3.0-or-later
"""The slider of the live modal tools: the value from mouse travel, precision, snapping, overshoot, typed input.

No bpy here: the modal operators (`modal_ops.py`) forward Blender's events to a `Slider` and read its values, and the
tests drive it with small event stand-ins. It behaves as Blender's own slider (`ED_slider_*` in
`editors/util/ed_draw.cc`): 300 px of horizontal travel times the UI scale covers the parameter's soft range, Shift
moves it an eighth as far, Ctrl snaps, E lets the value past the soft range (up to the hard limits) where the edit
allows it. Unlike Blender's factor sliders it shows and takes values in the parameter's own unit (a factor,
seconds or frames), not percent. Tab goes to the edit's next parameter; an enumerated one (succession's direction)
is picked by travel across its items.

An event is any object with `type`, `value` and, for mouse moves, `mouse_x`; `shift`, `ctrl` and `unicode` are read
when present (`bpy.types.Event` has them all).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

PIXELS = 300.0  # mouse travel over the soft range, before the UI scale
PRECISION = 8.0  # Shift divides the travel's effect by this

# What `Slider.handle` returns: what the modal operator does next.
CONFIRM, CANCEL, CHANGED, HANDLED, PASS = "CONFIRM", "CANCEL", "CHANGED", "HANDLED", "PASS"

_CONFIRM_KEYS = {"RET", "NUMPAD_ENTER", "LEFTMOUSE"}
_CANCEL_KEYS = {"ESC", "RIGHTMOUSE"}
_DIGITS = {**{name: str(i) for i, name in enumerate(
    ("ZERO", "ONE", "TWO", "THREE", "FOUR", "FIVE", "SIX", "SEVEN", "EIGHT", "NINE"))},
    **{f"NUMPAD_{i}": str(i) for i in range(10)}, "PERIOD": ".", "NUMPAD_PERIOD": "."}
_MINUS = {"MINUS", "NUMPAD_MINUS"}
# Events Blender keeps while a slider runs: view navigation, the frame (arrows, playback) and the system's own.
# Anything else is swallowed, so no other tool changes the keys under a live edit.
_NAVIGATION = {"MIDDLEMOUSE", "WHEELUPMOUSE", "WHEELDOWNMOUSE", "WHEELINMOUSE", "WHEELOUTMOUSE", "TRACKPADPAN",
               "TRACKPADZOOM", "MOUSEROTATE", "MOUSESMARTZOOM", "LEFT_ARROW", "RIGHT_ARROW", "UP_ARROW",
               "DOWN_ARROW", "SPACE", "HOME", "LEFT_ALT", "RIGHT_ALT", "OSKEY", "INBETWEEN_MOUSEMOVE"}
_NAVIGATION_PREFIXES = ("NDOF_", "TIMER", "WINDOW_", "XR_", "ACTIONZONE_")


def passes(kind: str) -> bool:
    """Whether Blender should have this event (view navigation, changing the frame) rather than the slider."""
    return kind in _NAVIGATION or kind.startswith(_NAVIGATION_PREFIXES)
_TYPED = re.compile(r"[0-9]*\.?[0-9]*")


@dataclass
class Parameter:
    """One parameter a slider drags: a number with soft and hard limits, or one of a few named items.

    `scale` converts the stored value to the shown one (frames per second for an offset shown in frames); limits,
    `step` and typed numbers are in the shown unit."""

    name: str
    label: str
    soft_min: float = 0.0
    soft_max: float = 1.0
    hard_min: float = -math.inf
    hard_max: float = math.inf
    step: float = 0.1  # Ctrl snaps to multiples of this
    unit: str = ""
    scale: float = 1.0
    items: tuple = ()  # (identifier, name) pairs: an enumerated parameter
    digits: int = 2

    def __post_init__(self) -> None:
        if self.items:
            self.soft_min, self.soft_max, self.hard_min, self.hard_max = 0.0, float(len(self.items) - 1), 0.0, \
                float(len(self.items) - 1)
            self.step, self.scale = 1.0, 1.0
        if not self.hard_min <= self.soft_min < self.soft_max <= self.hard_max:
            raise ValueError(f"{self.name}: limits must satisfy hard_min <= soft_min < soft_max <= hard_max")

    @property
    def overshoots(self) -> bool:
        """Whether the edit allows values past the soft range (E toggles it)."""
        return not self.items and (self.hard_min < self.soft_min or self.hard_max > self.soft_max)

    def shown(self, value) -> float:
        """The value as the slider shows it (an item's index for an enumerated parameter)."""
        if self.items:
            return float([i for i, _ in self.items].index(value))
        return float(value) * self.scale

    def stored(self, shown: float):
        if self.items:
            return self.items[int(round(min(max(shown, 0), len(self.items) - 1)))][0]
        return shown / self.scale

    def text(self, value) -> str:
        if self.items:
            return dict(self.items)[value]
        number = f"{self.shown(value):.{self.digits}f}"
        return f"{number} {self.unit}".rstrip()


@dataclass
class Slider:
    """The state of one drag: which parameter, its value, and the keys held or typed.

    `Slider(parameters, values, ui_scale)`; `start(mouse_x)` when the tool begins; then `handle(event)` for every
    event, which returns CONFIRM, CANCEL, CHANGED (a value changed: recompute), HANDLED (nothing to recompute) or
    PASS (not the slider's: let Blender have it, so view navigation and scrubbing still work)."""

    parameters: list[Parameter]
    values: dict
    ui_scale: float = 1.0
    active: int = 0
    overshoot: bool = False
    precision: bool = False
    snapping: bool = False
    typed: str | None = None  # the digits typed so far, or None when the mouse sets the value
    negative: bool = False
    _raw: dict = field(default_factory=dict)  # per parameter, the shown value before clamping and snapping
    _last_x: float | None = None

    def __post_init__(self) -> None:
        if not self.parameters:
            raise ValueError("a slider needs at least one parameter")
        self.values = dict(self.values)
        for p in self.parameters:
            if p.name not in self.values:
                raise ValueError(f"no start value for '{p.name}'")
            self._raw[p.name] = p.shown(self.values[p.name])

    # -- what is shown ------------------------------------------------------------------------------------------
    @property
    def parameter(self) -> Parameter:
        return self.parameters[self.active]

    @property
    def value(self):
        return self.values[self.parameter.name]

    @property
    def fraction(self) -> float:
        """Where the value lies in the soft range, 0 to 1 (beyond when overshooting): the handle's place."""
        p = self.parameter
        return (p.shown(self.value) - p.soft_min) / (p.soft_max - p.soft_min)

    def text(self) -> str:
        """The value as the header shows it: typed digits while typing."""
        p = self.parameter
        if self.typed is not None:
            typed = f"{'-' if self.negative else ''}{self.typed}"
            text = f"{typed or '0'}{' ' + p.unit if p.unit else ''}  (typed)"
            if self.typed.strip(".") and float(typed) != round(p.shown(self.value), 9):
                text += f": limited to {p.text(self.value)}"  # past the hard limits
            return text
        return p.text(self.value)

    def status(self) -> list[tuple[str, str]]:
        """(key, what it does) pairs for the status bar, as Blender's slider tools list them."""
        p = self.parameter
        out = [("Enter", "Confirm"), ("Esc", "Cancel")]
        if len(self.parameters) > 1:
            out.append(("Tab", f"Next parameter (now {p.label})"))
        if p.overshoots and self.typed is None:
            out.append(("E", "Disable overshoot" if self.overshoot else "Enable overshoot"))
        out.append(("Shift", "Precision active" if self.precision else "Hold for precision"))
        out.append(("Ctrl", "Snapping active" if self.snapping else f"Hold to snap to {p.text(p.stored(p.step)) if not p.items else 'items'}"))
        if not p.items:
            out.append(("0-9", "Type a value" if self.typed is None else "Backspace to edit, minus for sign"))
        return out

    # -- events -------------------------------------------------------------------------------------------------
    def start(self, mouse_x: float) -> None:
        self._last_x = float(mouse_x)

    def handle(self, event) -> str:
        kind, value = event.type, getattr(event, "value", "PRESS")
        if kind in ("LEFT_SHIFT", "RIGHT_SHIFT"):
            self.precision = value != "RELEASE"
            return HANDLED
        if kind in ("LEFT_CTRL", "RIGHT_CTRL"):
            self.snapping = value != "RELEASE"
            return self._refresh()
        if kind == "MOUSEMOVE":
            return self._move(event)
        if passes(kind):
            return PASS
        if value != "PRESS":
            return HANDLED
        if kind in _CONFIRM_KEYS:
            return CONFIRM
        if kind in _CANCEL_KEYS:
            return CANCEL
        if kind == "TAB":
            if self.typed is not None:  # the typed value stands: the mouse goes on from it
                self._raw[self.parameter.name] = self.parameter.shown(self.value)
                self.typed, self.negative = None, False
            self.active = (self.active + 1) % len(self.parameters)
            self._raw[self.parameter.name] = self.parameter.shown(self.value)
            return HANDLED
        if kind == "E" and self.typed is None:
            if not self.parameter.overshoots:
                return HANDLED
            self.overshoot = not self.overshoot
            return self._refresh()
        return self._type(event, kind)

    # -- inside -------------------------------------------------------------------------------------------------
    def _move(self, event) -> str:
        x = float(event.mouse_x)
        if self._last_x is None:
            self._last_x = x
        p = self.parameter
        self.precision = bool(getattr(event, "shift", self.precision))
        self.snapping = bool(getattr(event, "ctrl", self.snapping))
        delta = (x - self._last_x) / (PIXELS * self.ui_scale) * (p.soft_max - p.soft_min)
        self._last_x = x
        self._raw[p.name] += delta / PRECISION if self.precision else delta
        if self.typed is not None:  # typed values stand until Backspace clears them
            return HANDLED
        return self._refresh()

    def _refresh(self) -> str:
        if self.typed is not None:
            return HANDLED
        p = self.parameter
        shown = self._raw[p.name]
        low, high = (p.hard_min, p.hard_max) if self.overshoot else (p.soft_min, p.soft_max)
        shown = min(max(shown, low), high)
        if self.snapping or p.items:  # to a whole step, the nearest one within the limits
            shown = min(max(round(shown / p.step), math.ceil(low / p.step - 1e-9)),
                        math.floor(high / p.step + 1e-9)) * p.step
        return self._set(p.stored(shown))

    def _set(self, value) -> str:
        name = self.parameter.name
        if self.values[name] == value:
            return HANDLED
        self.values[name] = value
        return CHANGED

    def _type(self, event, kind: str) -> str:
        p = self.parameter
        if p.items:
            return HANDLED
        if kind in _MINUS:
            if self.typed is None:
                self.typed = ""
            self.negative = not self.negative
            return self._typed_value()
        if kind == "BACK_SPACE":
            if self.typed is None:
                return HANDLED
            if getattr(event, "ctrl", False) or not self.typed:
                return self._end_typing()
            self.typed = self.typed[:-1]
            if not self.typed:  # nothing typed left: the mouse sets the value again
                return self._end_typing()
            return self._typed_value()
        char = _DIGITS.get(kind) or (getattr(event, "unicode", "") if kind == "TEXTINPUT" else "")
        if not char or not _TYPED.fullmatch((self.typed or "") + char):
            return HANDLED
        self.typed = (self.typed or "") + char
        return self._typed_value()

    def _typed_value(self) -> str:
        p = self.parameter
        if not self.typed.strip("."):  # only a sign or a point so far: the value waits for a digit
            return HANDLED
        try:
            shown = float(self.typed)
        except ValueError:
            return HANDLED
        shown = -shown if self.negative else shown
        return self._set(p.stored(min(max(shown, p.hard_min), p.hard_max)))

    def _end_typing(self) -> str:
        """Back to the mouse: the value the travel so far gives."""
        if self.typed is None:
            return HANDLED
        self.typed, self.negative = None, False
        return self._refresh()


OVERSHOOT_MARGIN = 0.2  # of the range drawn either side of the handle when overshooting, as Blender draws it


def bar(slider: Slider, width: float, height: float, ui_scale: float = 1.0) -> list[tuple]:
    """The slider bar in a header `width` x `height` pixels, as Blender draws its own: a list of rectangles
    (role, x0, y0, x1, y1), the role one of "backdrop", "line", "line_dim" (past the soft range), "tick",
    "tick_dim", "handle", with ("text", x, y) last for the value and name. Pure geometry, so it is tested and
    pictured without a GPU; `slider_draw` fills it in with the theme's colours."""
    span = PIXELS * ui_scale
    mid = height / 2
    x0 = width / 2 - span / 2
    line, tick_h = 1.5 * ui_scale, 12.0 * ui_scale
    start = 0.0  # the fraction at the line's left end
    if slider.overshoot:
        start = slider.fraction - 0.5 - OVERSHOOT_MARGIN
        x0 -= span * OVERSHOOT_MARGIN
        length = span * (1 + 2 * OVERSHOOT_MARGIN)
        handle = width / 2
    else:
        length = span
        handle = x0 + span * min(max(slider.fraction, 0.0), 1.0)
    pad = (height - tick_h) / 2
    label = 150.0 * ui_scale  # room for the value and the name, left of the line
    out = [("backdrop", x0 - label - pad, 2 * ui_scale, x0 + length + pad, height - 2 * ui_scale)]
    if slider.overshoot:  # the soft range bright, the rest dimmed
        zero = x0 - start * span
        left, right = max(x0, min(zero, x0 + length)), max(x0, min(zero + span, x0 + length))
        out += [("line_dim", x0, mid - line / 2, left, mid + line / 2),
                ("line", left, mid - line / 2, right, mid + line / 2),
                ("line_dim", right, mid - line / 2, x0 + length, mid + line / 2)]
    else:
        out.append(("line", x0, mid - line / 2, x0 + length, mid + line / 2))
    end = start + length / span
    tick = int(math.ceil(round(start * 100, 6) / 10) * 10)  # the first multiple of 10% on the line
    while tick <= round(end * 100, 6):
        h = tick_h if tick % 100 == 0 else tick_h * (0.8 if tick % 50 == 0 else 0.5)
        x = x0 + (tick / 100 - start) * span
        out.append(("tick_dim" if tick < 0 or tick > 100 else "tick", x - line / 2, mid - h / 2, x + line / 2,
                    mid + h / 2))
        tick += 10
    out.append(("handle", handle - line, mid - tick_h / 2, handle + line, mid + tick_h / 2))
    out.append(("text", x0 - label, mid))
    return out
