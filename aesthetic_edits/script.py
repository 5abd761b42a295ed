# SPDX-License-Identifier: GPL-3.0-or-later
"""The edit script format: a list of aesthetic edits with their parameters, as JSON text (numpy/stdlib only).

One format for the edit stack's presets (a character's movement style carried from shot to shot, the paper's
follow-up work calls these character sketches) and, later, batch scripts:

    {"format": "aesthetic-edits-script", "version": 1,
     "edits": [{"edit": "amplitude", "target": "", "bones": ["upper_arm.L"] or null, "enabled": true,
                "properties": {"factor": 1.3, ...}}]}

`edit` is an operator's name (succession, amplitude, extent, tension); `properties` are that operator's property
names (`aesthetic.amplitude`'s `factor`, ...): the caller gives the vocabulary (names, kinds, limits, enum items),
so this module needs no Blender. `target` is the label *without the action's name* ("" the whole action, "0" cycle
0, "0_1" pose 1 of cycle 0), so a script applies to any action; `bones` null means every bone.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

FORMAT = "aesthetic-edits-script"
VERSION = 1


@dataclass(frozen=True)
class Property:
    """What a property accepts: kind is 'BOOLEAN', 'FLOAT', 'INT', 'ENUM' or 'STRING'."""

    kind: str
    low: float = -math.inf
    high: float = math.inf
    items: tuple[str, ...] = ()


@dataclass
class ScriptEntry:
    edit: str
    target: str = ""
    bones: list[str] | None = None
    enabled: bool = True
    properties: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"edit": self.edit, "target": self.target, "bones": None if self.bones is None else list(self.bones),
                "enabled": self.enabled, "properties": dict(self.properties)}


def dumps(entries: list[ScriptEntry]) -> str:
    """The script as JSON text (indented, so it reads and diffs well)."""
    return json.dumps({"format": FORMAT, "version": VERSION, "edits": [e.as_dict() for e in entries]}, indent=2)


def loads(text: str, vocabulary: dict[str, dict[str, Property]]) -> list[ScriptEntry]:
    """Parse and check a script; raises ValueError saying what is wrong and where (nothing is half read).

    `vocabulary` is {edit name: {property name: Property}}."""
    try:
        data = json.loads(text)
    except (TypeError, ValueError) as error:
        raise ValueError(f"not an edit script: the JSON cannot be read ({error})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"not an edit script: it needs \"format\": \"{FORMAT}\"")
    version = data.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise ValueError(f"the edit script's version must be a whole number, not {version!r}")
    if version > VERSION or version < 1:
        raise ValueError(f"edit script version {version} is not supported (this release reads version {VERSION}); "
                         "update the extension")
    edits = data.get("edits")
    if not isinstance(edits, list):
        raise ValueError("the edit script needs \"edits\": a list of edits")
    return [_entry(i, raw, vocabulary) for i, raw in enumerate(edits)]


def _entry(i: int, raw, vocabulary) -> ScriptEntry:
    where = f"edit {i + 1}"
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: must be an object with \"edit\" and \"properties\", not {raw!r}")
    unknown = sorted(set(raw) - {"edit", "target", "bones", "enabled", "properties"})
    if unknown:
        raise ValueError(f"{where}: unknown field {unknown[0]!r}")
    edit = raw.get("edit")
    if edit not in vocabulary:
        raise ValueError(f"{where}: unknown edit {edit!r} (choose one of {', '.join(vocabulary)})")
    where = f"edit {i + 1} ({edit})"
    target = raw.get("target", "")
    if not isinstance(target, str):
        raise ValueError(f"{where}: target must be text (a label without the action's name), not {target!r}")
    bones = raw.get("bones")
    if bones is not None and (not isinstance(bones, list) or not all(isinstance(b, str) for b in bones)):
        raise ValueError(f"{where}: bones must be a list of bone names or null (every bone), not {bones!r}")
    enabled = raw.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ValueError(f"{where}: enabled must be true or false, not {enabled!r}")
    props = raw.get("properties", {})
    if not isinstance(props, dict):
        raise ValueError(f"{where}: properties must be an object of property names and values")
    known = vocabulary[edit]
    checked = {}
    for name, value in props.items():
        if name not in known:
            raise ValueError(f"{where}: unknown property {name!r} (it has {', '.join(sorted(known))})")
        checked[name] = check(f"{where}: {name!r}", known[name], value)
    return ScriptEntry(edit, target, bones, enabled, checked)


def check(where: str, prop: Property, value):
    """The value if the property accepts it, else a ValueError saying why."""
    if prop.kind == "BOOLEAN":
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false, not {value!r}")
        return value
    if prop.kind in ("FLOAT", "INT"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where} must be a number, not {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{where} must be a finite number, not {value!r}")
        if prop.kind == "INT" and value != int(value):
            raise ValueError(f"{where} must be a whole number, not {value!r}")
        if not prop.low <= value <= prop.high:
            raise ValueError(f"{where} must be between {prop.low:g} and {prop.high:g}, not {value:g}")
        return float(value) if prop.kind == "FLOAT" else int(value)
    if prop.kind == "ENUM":
        if value not in prop.items:
            raise ValueError(f"{where} must be one of {', '.join(prop.items)}, not {value!r}")
        return value
    if not isinstance(value, str):
        raise ValueError(f"{where} must be text, not {value!r}")
    return value


def relative_target(label: str, action_name: str) -> str:
    """A label without the action's name ("Wave_0_1" of action "Wave" -> "0_1"); labels of another action, or
    wildcard ones, are kept as they are."""
    if label == action_name:
        return ""
    if label.startswith(action_name + "_"):
        return label[len(action_name) + 1:]
    return label


def absolute_target(target: str, action_name: str) -> str:
    """The label of a script's target on an action ("0_1" on "Wave" -> "Wave_0_1"; "" stays "")."""
    if not target:
        return ""
    if target[0].isdigit() or target[0] == "*":
        return f"{action_name}_{target}"
    return target
