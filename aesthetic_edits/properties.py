# SPDX-License-Identifier: GPL-3.0-or-later
"""Movement properties: aesthetic edits as small objects added like shaders to a renderer (paper, 4.2).

An edit has a name, typed parameters (default, range, neutral value) and `apply(script, target)`, with full read and
write access to the underlying representation. Writing a new one takes a module and one `register_edit` line.

Several edits combine in a fixed, documented order: by `stage` (tension 0, amplitude 10, extent 20, succession 30:
shape before timing, so averages and arm poses are measured on the poses as posed, then the timing is spread),
and within a stage in the order given. The order never depends on anything else, so results are deterministic.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .hierarchy import Action, Target
from .representation import Script


@dataclass(frozen=True)
class Parameter:
    name: str
    default: Any
    neutral: Any = None  # the value that changes nothing (None: the edit has no neutral value)
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] | None = None
    description: str = ""

    def check(self, value: Any) -> Any:
        if isinstance(value, Ramp):
            value.check(self)
            return value
        if self.choices is not None:
            if value not in self.choices and not (self.name == "reference" and isinstance(value, str)):
                raise ValueError(f"{self.name} must be one of {', '.join(self.choices)}, not {value!r}")
            return value
        numeric = isinstance(self.default, (int, float)) and not isinstance(self.default, bool)
        if isinstance(value, dict) and numeric:  # a numeric parameter per pose; other dicts are the edit's own data
            bad = [k for k in value if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0]
            if bad:
                raise ValueError(f"{self.name} per pose takes {{pose number: value}}; {bad[0]!r} is not a pose number")
            return {int(k): self.check(v) for k, v in value.items()}
        if numeric:
            # A number, not text that reads as one ('2') nor a truth value: scripts get told, not guessed at.
            if isinstance(value, (str, bytes, bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
                raise ValueError(f"{self.name} must be a number, not {value!r}")
            value = float(value)
            if not np.isfinite(value):
                raise ValueError(f"{self.name} must be a finite number")
            if self.minimum is not None and value < self.minimum:
                raise ValueError(f"{self.name} must be at least {self.minimum}, not {value}")
            if self.maximum is not None and value > self.maximum:
                raise ValueError(f"{self.name} must be at most {self.maximum}, not {value}")
        return value


@dataclass(frozen=True)
class Ramp:
    """An intensity that varies over a sequence: from `start` to `end` over the targeted cycles' repetitions
    (`over='repetition'`), over the targeted poses in order (`'pose'`), or linearly in time (`'time'`)."""

    start: float
    end: float
    over: str = "repetition"

    def check(self, parameter: Parameter) -> None:
        if self.over not in ("repetition", "pose", "time"):
            raise ValueError("a ramp goes over 'repetition', 'pose' or 'time'")
        for v in (self.start, self.end):
            Parameter(parameter.name, parameter.default, minimum=parameter.minimum,
                      maximum=parameter.maximum).check(v)


def per_pose(value: Any, action: Action, targeted: np.ndarray) -> np.ndarray:
    """A parameter's value at each pose of the action: a number, {pose number: number}, or a Ramp."""
    n = len(action.poses)
    if isinstance(value, Ramp):
        sel = np.flatnonzero(targeted)
        out = np.full(n, float(value.start))
        if len(sel) == 0:
            return out
        if value.over == "pose":
            position = np.linspace(0.0, 1.0, len(sel)) if len(sel) > 1 else np.zeros(1)
        elif value.over == "time":
            times = action.pose_times[sel]
            span = times[-1] - times[0]
            position = (times - times[0]) / span if span > 0 else np.zeros(len(sel))
        else:
            rank = np.array([action.poses[p].cycle.number for p in sel], dtype=np.float64)
            _, rank = np.unique(rank, return_inverse=True)
            position = rank / rank.max() if rank.max() > 0 else np.zeros(len(sel))
        out[sel] = value.start + (value.end - value.start) * position
        return out
    if isinstance(value, dict):
        out = np.full(n, np.nan)
        for k, v in value.items():
            if int(k) >= n:
                raise ValueError(f"there is no pose {k}: '{action.name}' has {n} pose(s), numbered from 0")
            out[int(k)] = float(v)
        return out
    return np.full(n, float(value))


@dataclass
class EditReport:
    edit: str
    tracks_changed: int = 0
    notes: list[str] = field(default_factory=list)


class MovementProperty:
    """Base class of aesthetic edits. Subclasses set `name`, `stage`, `parameters` and implement `apply`."""

    name: ClassVar[str] = ""
    stage: ClassVar[int] = 50
    parameters: ClassVar[tuple[Parameter, ...]] = ()
    description: ClassVar[str] = ""
    # A track's key arrays are read-only while they are still the keys as read (`Track.writable`: copy on write,
    # so reading an action keeps no second copy of its keys). The class whose body defines the `apply` that runs
    # says `copy_on_write = True` when that `apply` calls `track.writable` before changing an array in place (or
    # only assigns new arrays); for any other edit (an `apply` from a mixin, set on the class later, or a subclass
    # of a built-in edit with its own `apply`) every track is made writable before its `apply` runs, so an edit
    # written as the README shows simply works (`writes_in_place`).
    copy_on_write: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        # An `apply` written in the class body is wrapped, so calling it directly works too; `apply_edits` (the
        # path of the operators, live edits, scripts and batch) also covers any other way an `apply` comes in.
        super().__init_subclass__(**kwargs)
        own = cls.__dict__.get("apply")
        if own is not None and not cls.__dict__.get("copy_on_write", False):
            @functools.wraps(own)
            def apply(self, script: Script, target: Target) -> EditReport:
                make_writable(script)
                return own(self, script, target)
            apply._writable_first = True
            cls.apply = apply

    def __init__(self, **values: Any) -> None:
        known = {p.name: p for p in self.parameters}
        unknown = set(values) - set(known)
        if unknown:
            raise ValueError(f"{self.name} has no parameter(s) {', '.join(sorted(unknown))}")
        self.values = {p.name: p.check(values[p.name]) if p.name in values else p.default for p in self.parameters}

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.values.items())
        return f"{type(self).__name__}({args})"

    def is_neutral(self) -> bool:
        """True when the parameters change nothing (then `apply` must leave every bit alone)."""
        for p in self.parameters:
            if p.neutral is None:
                continue
            v = self.values[p.name]
            if isinstance(v, Ramp):
                if v.start != p.neutral or v.end != p.neutral:
                    return False
            elif isinstance(v, dict):
                if any(x != p.neutral for x in v.values()):
                    return False
            elif v != p.neutral:
                return False
        return any(p.neutral is not None for p in self.parameters)

    def apply(self, script: Script, target: Target) -> EditReport:
        raise NotImplementedError


_REGISTRY: dict[str, type[MovementProperty]] = {}


def register_edit(cls: type[MovementProperty]) -> type[MovementProperty]:
    """Make an edit available by name to scripts, batch jobs and the operators."""
    if not cls.name:
        raise ValueError("an edit needs a name")
    _REGISTRY[cls.name] = cls
    return cls


def edit_types() -> dict[str, type[MovementProperty]]:
    return dict(_REGISTRY)


def writes_in_place(edit: MovementProperty) -> bool:
    """Does the edit's `apply` need writable tracks? Unless the class whose body defines the `apply` that runs
    says `copy_on_write = True` (its writes go through `Track.writable`), it does."""
    if "apply" in vars(edit):  # set on the instance
        return True
    found = type(edit).apply
    for klass in type(edit).__mro__:
        if vars(klass).get("apply") is found:
            return not vars(klass).get("copy_on_write", False) and not getattr(found, "_writable_first", False)
    return True


def make_writable(script: Script) -> None:
    """Give every track of the script its own writable key arrays (`Track.writable`). Neutral edits too: an edit's
    `is_neutral` only knows the parameters that declare a neutral value."""
    for action in script.actions:
        for track in action.tracks:
            track.writable()


def apply_edits(script: Script, edits: list[tuple[MovementProperty, Target]]) -> list[EditReport]:
    """Apply several edits in the documented order: by stage, then as given."""
    order = sorted(range(len(edits)), key=lambda i: (edits[i][0].stage, i))
    reports = []
    for i in order:
        edit, target = edits[i]
        if writes_in_place(edit):
            make_writable(script)
        reports.append(edit.apply(script, target))
    return reports
