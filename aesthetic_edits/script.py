# SPDX-License-Identifier: GPL-3.0-or-later
"""The edit script format: which rigs and actions, an ordered list of aesthetic edits, optionally the simulate pass
(stdlib only). One format for the edit stack's presets (a character's movement style carried from shot to shot) and
for batch scripts, as TOML or JSON. The smallest script:

    version = 1
    [[edit]]
    type = "amplitude"
    factor = 1.4

Each `[[edit]]` table names its edit by `type` (the operator's name: succession, amplitude, extent, tension) and sets
that operator's properties by their own names (`factor`, `offset`, `target`, `only_selected`, ...); what is left out
takes the operator's default, except `only_selected`, false in scripts. `target` is a label with or without the
action's name ("0_1" is pose 1 of cycle 0 of whatever action is edited). Besides the properties an edit may have
`bones` (names), `bone_collections` (names), `frames` ([first, last] scene frames) and `enabled`. At the top:
`armatures` and `actions` (names; default every armature with an action), `frames`, `description`, and a
`[simulate]` table of the simulate pass's properties. Parsing only: nothing in a script is run; every error names
the script, the key path and what was expected, before any file is opened.

The caller gives the vocabulary ({edit: {property: Property}}, from the operators), so this module needs no Blender.
Presets saved by release 0.1.0 (`{"format": "aesthetic-edits-script", "edits": [...]}`) are still read.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from typing import Callable

FORMAT = "aesthetic-edits-script"  # the marker of the 0.1.0 preset layout, still read
VERSION = 1
EDIT_KEYS = ("type", "bones", "bone_collections", "frames", "enabled")  # an edit's keys that are not properties
TOP_KEYS = ("version", "description", "armatures", "actions", "frames", "edit", "simulate")
NOT_IN_SCRIPTS = {"mjcf_path": "a script writes no files of its own: run the simulate operator to export a model"}


class ScriptError(ValueError):
    """A script that cannot be used: the message names the script, the key path and what was expected."""


@dataclass(frozen=True)
class Property:
    """What a property accepts: kind is 'BOOLEAN', 'FLOAT', 'INT', 'ENUM' or 'STRING'."""

    kind: str
    low: float = -math.inf
    high: float = math.inf
    items: tuple[str, ...] = ()
    parse: Callable[[str], object] | None = None  # a text property's own reading (raises ValueError), checked early


@dataclass
class ScriptEntry:
    edit: str
    target: str = ""
    bones: list[str] | None = None
    enabled: bool = True
    properties: dict = field(default_factory=dict)
    bone_collections: list[str] | None = None
    frames: tuple[float, float] | None = None

    def as_dict(self) -> dict:
        """The entry as an `[[edit]]` table: type, then the properties by name, then what is set of the rest."""
        out = {"type": self.edit}
        if self.target:
            out["target"] = self.target
        out.update(self.properties)
        if self.bones is not None:
            out["bones"] = list(self.bones)
        if self.bone_collections is not None:
            out["bone_collections"] = list(self.bone_collections)
        if self.frames is not None:
            out["frames"] = list(self.frames)
        if not self.enabled:
            out["enabled"] = False
        return out


@dataclass
class EditScript:
    entries: list[ScriptEntry]
    armatures: list[str] | None = None
    actions: list[str] | None = None
    frames: tuple[float, float] | None = None
    simulate: dict | None = None
    description: str = ""
    name: str = "script"
    text: str = ""  # the text it was read from ("" for a script made in code)

    @property
    def digest(self) -> str:
        """What tells this script's edits from others: the sha256 of its content (not its text, so comments and
        spelling, 0.70 for 0.7, do not count); a file records it."""
        content = {k: v for k, v in self.as_dict().items() if k != "description"}
        return hashlib.sha256(json.dumps(content, sort_keys=True).encode("utf-8")).hexdigest()

    def as_dict(self) -> dict:
        out: dict = {"version": VERSION}
        if self.description:
            out["description"] = self.description
        for key in ("armatures", "actions"):
            if getattr(self, key) is not None:
                out[key] = list(getattr(self, key))
        if self.frames is not None:
            out["frames"] = list(self.frames)
        out["edit"] = [e.as_dict() for e in self.entries]
        if self.simulate is not None:
            out["simulate"] = dict(self.simulate)
        return out


# -- writing ------------------------------------------------------------------------------------------------------
def dumps(entries: list[ScriptEntry] | EditScript) -> str:
    """The script as JSON text (indented, so it reads and diffs well): a preset is written this way."""
    data = entries if isinstance(entries, EditScript) else EditScript(list(entries))
    return json.dumps(data.as_dict(), indent=2, ensure_ascii=False)


def dumps_toml(entries: list[ScriptEntry] | EditScript) -> str:
    """The script as TOML text, the form a TD edits by hand."""
    data = (entries if isinstance(entries, EditScript) else EditScript(list(entries))).as_dict()
    lines = [f"{key} = {_toml_value(value)}" for key, value in data.items() if key not in ("edit", "simulate")]
    for table in data["edit"]:
        lines += ["", "[[edit]]"] + [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in table.items()]
    if "simulate" in data:
        lines += ["", "[simulate]"] + [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in data["simulate"].items()]
    return "\n".join(lines) + "\n"


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() and key.isascii() else json.dumps(key)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a TOML basic string is JSON's escapes
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} in an edit script")


# -- reading ------------------------------------------------------------------------------------------------------
def parse(text: str, vocabulary: dict[str, dict[str, Property]], name: str = "script",
          simulate: dict[str, Property] | None = None, toml: bool | None = None) -> EditScript:
    """Parse and check a script (TOML, or JSON when `toml` is False or, left None, the text starts with '{').
    Raises ScriptError naming `name`, the key path and what was expected; nothing is half read."""
    if toml is None:
        toml = not text.lstrip().startswith("{")
    try:
        data = tomllib.loads(text) if toml else json.loads(text, object_pairs_hook=_no_duplicates)
    except (TypeError, ValueError) as error:
        kind = "TOML" if toml else "JSON"
        raise ScriptError(f"{name}: not an edit script: the {kind} cannot be read ({error})") from None
    if not isinstance(data, dict):
        raise ScriptError(f"{name}: not an edit script: expected a table with version = {VERSION} and [[edit]] "
                          "tables" if toml else f"{name}: not an edit script: expected a JSON object with "
                          f"\"version\": {VERSION} and an \"edit\" list, got {type(data).__name__}")
    if data.get("format") == FORMAT:
        data = _from_first_layout(name, data)
    return _script(name, data, vocabulary, simulate, text)


def _no_duplicates(pairs: list) -> dict:
    """A JSON object whose keys are all different (JSON itself lets a later one win silently; TOML refuses)."""
    out = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"the key {key!r} is given twice in one object")
        out[key] = value
    return out


def loads(text: str, vocabulary: dict[str, dict[str, Property]], name: str = "preset") -> list[ScriptEntry]:
    """A preset's edits (a preset is an edit script; its rig, action and simulate settings are not used)."""
    return parse(text, vocabulary, name).entries


def _fail(name: str, path: str, what: str):
    raise ScriptError(f"{name}: {path}: {what}" if path else f"{name}: {what}")


def _version(name: str, data: dict) -> None:
    version = data.get("version")
    if version is None:
        _fail(name, "", f"not an edit script: it needs version = {VERSION} at the top")
    if isinstance(version, bool) or not isinstance(version, int):
        _fail(name, "version", f"expected a whole number, got {version!r}")
    if not 1 <= version <= VERSION:
        _fail(name, "version", f"edit script version {version} is not supported (this release reads version "
                               f"{VERSION}); update the extension")


def _from_first_layout(name: str, data: dict) -> dict:
    """A 0.1.0 preset ({"format", "version", "edits": [{"edit", "target", "bones", "enabled", "properties"}]}) in
    today's layout; `include_location` became amplitude's `channels`."""
    _version(name, data)
    unknown = sorted(set(data) - {"format", "version", "edits"})
    if unknown:
        _fail(name, unknown[0], "unknown key")
    edits = data.get("edits")
    if not isinstance(edits, list):
        _fail(name, "edits", "expected a list of edits")
    out = []
    for i, raw in enumerate(edits, 1):
        if not isinstance(raw, dict) or not isinstance(raw.get("properties", {}), dict):
            _fail(name, f"edits[{i}]", "expected an object with \"edit\" and \"properties\"")
        unknown = sorted(set(raw) - {"edit", "target", "bones", "enabled", "properties"})
        if unknown:
            _fail(name, f"edits[{i}].{unknown[0]}", "unknown key")
        table = {"type": raw.get("edit")}
        props = dict(raw.get("properties", {}))
        if isinstance(props.get("include_location"), bool):
            props["channels"] = "ROTATION_LOCATION" if props.pop("include_location") else "ROTATION"
        table.update(props)
        if raw.get("target"):
            table["target"] = raw["target"]
        for key in ("bones", "enabled"):
            if raw.get(key) is not None:
                table[key] = raw[key]
        out.append(table)
    return {"version": data["version"], "edit": out}


def _names(name: str, path: str, value) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        _fail(name, path, f"expected a list of names (text), got {value!r}")
    return list(value)


def _frames(name: str, path: str, value) -> tuple[float, float]:
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value))
    if not ok:
        _fail(name, path, f"expected [first, last] frame numbers, got {value!r}")
    if value[0] > value[1]:
        _fail(name, path, f"the first frame ({value[0]:g}) comes after the last ({value[1]:g})")
    return float(value[0]), float(value[1])


def _script(name: str, data: dict, vocabulary, simulate_vocabulary, text: str = "") -> EditScript:
    _version(name, data)
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        _fail(name, unknown[0], f"unknown key (a script has {', '.join(TOP_KEYS)})")
    description = data.get("description", "")
    if not isinstance(description, str):
        _fail(name, "description", f"expected text, got {description!r}")
    armatures = _names(name, "armatures", data["armatures"]) if "armatures" in data else None
    actions = _names(name, "actions", data["actions"]) if "actions" in data else None
    frames = _frames(name, "frames", data["frames"]) if "frames" in data else None
    edits = data.get("edit", [])
    if not isinstance(edits, list):
        _fail(name, "edit", "expected an array of [[edit]] tables")
    entries = [_entry(name, i, raw, vocabulary) for i, raw in enumerate(edits, 1)]
    simulate = None
    if "simulate" in data:
        if simulate_vocabulary is None:
            _fail(name, "simulate", "the simulate pass is not available here")
        simulate = _properties(name, "simulate", data["simulate"], simulate_vocabulary, ())
    if not entries and simulate is None:
        _fail(name, "edit", "the script has no [[edit]] tables and no [simulate] table: nothing to do")
    return EditScript(entries, armatures, actions, frames, simulate, description, name, text)


def _entry(name: str, i: int, raw, vocabulary) -> ScriptEntry:
    path = f"edit[{i}]"
    if not isinstance(raw, dict):
        _fail(name, path, f"expected a table with a type, got {raw!r}")
    edit = raw.get("type")
    if edit is None:
        _fail(name, f"{path}.type", f"missing: which edit ({', '.join(vocabulary)})")
    if edit not in vocabulary:
        _fail(name, f"{path}.type", f"unknown edit {edit!r} (expected one of {', '.join(vocabulary)})")
    bones = _names(name, f"{path}.bones", raw["bones"]) if "bones" in raw else None
    collections = _names(name, f"{path}.bone_collections", raw["bone_collections"]) \
        if "bone_collections" in raw else None
    frames = _frames(name, f"{path}.frames", raw["frames"]) if "frames" in raw else None
    enabled = raw.get("enabled", True)
    if not isinstance(enabled, bool):
        _fail(name, f"{path}.enabled", f"expected true or false, got {enabled!r}")
    props = _properties(name, path, {k: v for k, v in raw.items() if k not in EDIT_KEYS}, vocabulary[edit], EDIT_KEYS)
    target = props.pop("target", "")
    return ScriptEntry(edit, target, bones, enabled, props, collections, frames)


def _properties(name: str, path: str, raw, known: dict[str, Property], also: tuple) -> dict:
    if not isinstance(raw, dict):
        _fail(name, path, f"expected a table of property names and values, got {raw!r}")
    out = {}
    for key, value in raw.items():
        if key in NOT_IN_SCRIPTS:
            _fail(name, f"{path}.{key}", f"not allowed in a script: {NOT_IN_SCRIPTS[key]}")
        if key not in known:
            allowed = sorted(set(known) - set(NOT_IN_SCRIPTS)) + list(also)
            _fail(name, f"{path}.{key}", f"unknown key (expected one of {', '.join(allowed)})")
        out[key] = check(f"{name}: {path}.{key}", known[key], value)
    return out


def check(where: str, prop: Property, value):
    """The value if the property accepts it, else a ScriptError saying why."""
    if prop.kind == "BOOLEAN":
        if not isinstance(value, bool):
            raise ScriptError(f"{where}: expected true or false, got {value!r}")
        return value
    if prop.kind in ("FLOAT", "INT"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScriptError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ScriptError(f"{where}: expected a finite number, got {value!r}")
        if prop.kind == "INT" and value != int(value):
            raise ScriptError(f"{where}: expected a whole number, got {value!r}")
        if not prop.low <= value <= prop.high:
            raise ScriptError(f"{where}: expected a number between {prop.low:g} and {prop.high:g}, got {value:g}")
        return float(value) if prop.kind == "FLOAT" else int(value)
    if prop.kind == "ENUM":
        if value not in prop.items:
            raise ScriptError(f"{where}: expected one of {', '.join(prop.items)}, got {value!r}")
        return value
    if not isinstance(value, str):
        raise ScriptError(f"{where}: expected text, got {value!r}")
    if prop.parse is not None:  # (Per-Pose Offsets, arm chains: refused before any shot is opened, as a number is)
        try:
            prop.parse(value)
        except ValueError as error:
            raise ScriptError(f"{where}: {error}") from None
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
