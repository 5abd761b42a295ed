# SPDX-License-Identifier: GPL-3.0-or-later
"""Edit scripts in Blender: the operators' vocabulary for the format (`aesthetic_edits/script.py`), reading a
script file, and what a script's edit means on one rig (its bones, bone collections and frames), the same for the
panel's Load Script, a preset and a batch shot.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..aesthetic_edits import limbs, script
from . import compat, edit_ops
from . import fcurve_adapter as fa
from . import stack as edit_stack


class NothingHere(ValueError):
    """None of a script's edits is for this rig (their labels are another action's, their frames miss its strip)."""


def script_property(deferred) -> script.Property:
    """A bpy.props definition as the script format checks it (kind, hard limits, enum items)."""
    kind = deferred.function.__name__.replace("Property", "").upper()
    kind = {"BOOL": "BOOLEAN"}.get(kind, kind)
    kw = deferred.keywords
    items = tuple(i[0] for i in kw.get("items", ())) if kind == "ENUM" else ()
    return script.Property(kind, kw.get("min", float("-inf")), kw.get("max", float("inf")), items)


def _offsets(text: str) -> list[float]:
    return [edit_ops._SuccessionByPose._check_offset(v) for v in edit_ops.parse_offsets(text)]


_TEXT_PARSERS = {("succession", "offsets"): _offsets, ("extent", "arm_chains"): limbs.parse_arm_chains}


def vocabulary() -> dict[str, dict[str, script.Property]]:
    """Each edit operator's properties by name, as scripts and presets set them (with `only_selected`); the text
    fields an edit reads itself (Per-Pose Offsets, arm chains) are read when the script is checked too."""
    out = {}
    for edit in edit_stack.EDITS:
        props = {name: script_property(d) for name, d in edit_stack.parameter_definitions(edit).items()}
        for (owner, name), parse in _TEXT_PARSERS.items():
            if owner == edit and name in props:
                props[name] = dataclasses.replace(props[name], parse=parse)
        out[edit] = dict(props, only_selected=script.Property("BOOLEAN"))
    return out


def simulate_vocabulary() -> dict[str, script.Property]:
    """The simulate operator's properties, for a script's [simulate] table (`assign` is the bake's own)."""
    from .sim_ops import AESTHETIC_OT_simulate

    return {name: script_property(d) for name, d in edit_ops.property_definitions(AESTHETIC_OT_simulate).items()}


def read(path: str | Path) -> script.EditScript:
    """A script file (.toml or .json), checked; raises script.ScriptError naming the file."""
    path = Path(path)
    name = path.name
    toml = {".toml": True, ".json": False}.get(path.suffix.lower())
    if toml is None:
        raise script.ScriptError(f"{name}: an edit script is a .toml or .json file")
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte order mark (Windows Notepad) is not part of the text
    except OSError as error:
        raise script.ScriptError(f"{name}: cannot be read ({error.strerror or error})") from None
    except UnicodeDecodeError:
        raise script.ScriptError(f"{name}: not an edit script: it is not UTF-8 text") from None
    return script.parse(text, vocabulary(), name, simulate_vocabulary(), toml=toml)


def _collection_bones(obj, names: list[str], notes: list[str], where: str) -> set[str] | None:
    collections = obj.data.collections_all
    missing = [n for n in names if n not in collections]
    if missing:
        notes.append(f"{where}: no bone collection {', '.join(repr(n) for n in missing)} on '{obj.name}'")
    bones = set()
    for n in names:
        if n in collections:
            bones |= {b.name for b in collections[n].bones}
    return bones


def resolve(obj, entries: list[script.ScriptEntry], frames: tuple | None = None, where: str = "edit"
            ) -> tuple[list[script.ScriptEntry], list[dict | None], list[str]]:
    """The script's edits as the stack takes them on this rig: bone collections and `only_selected` turned into
    bone names, and a frame range (the edit's, else the script's `frames`, in scene frames) into the time scope it
    records. Returns (entries, scopes, notes); an edit that selects no bone is kept (the stack says it is skipped)."""
    out, scopes, notes = [], [], []
    for i, e in enumerate(entries, 1):
        here = f"{where}[{i}] ({e.edit})"
        action_name = obj.animation_data.action.name if obj.animation_data and obj.animation_data.action else ""
        if e.target and e.target[0] != "*" and not e.target[0].isdigit() and not (
                e.target == action_name or e.target.startswith(action_name + "_")):
            notes.append(f"{here} skipped on '{obj.name}': its target '{e.target}' is a label of another action "
                         f"than '{action_name}'")
            continue
        props = dict(e.properties)
        bones = None if e.bones is None else set(e.bones)
        if e.bone_collections is not None:
            found = _collection_bones(obj, e.bone_collections, notes, here)
            bones = found if bones is None else bones | found
        if props.pop("only_selected", False):
            chosen = {pb.name for pb in obj.pose.bones if compat.pose_bone_selected(pb)}
            if not chosen:
                notes.append(f"{here}: only_selected, and no pose bone of '{obj.name}' is selected")
            bones = chosen if bones is None else bones & chosen
        span = e.frames if e.frames is not None else frames
        scope = None
        if span is None and props.get("time_scope") == 'PREVIEW':
            scene = obj.users_scene[0] if obj.users_scene else None
            if scene is None or not scene.use_preview_range:
                notes.append(f"{here}: time_scope PREVIEW, and the scene has no preview range on: the whole action")
            else:
                notes.append(f"{here}: the scene's preview range, frames {scene.frame_preview_start}-"
                             f"{scene.frame_preview_end}")
        if props.get("time_scope") == 'SELECTED_KEYS':
            notes.append(f"{here}: time_scope SELECTED_KEYS: the keys selected in this file")
        if span is not None:
            if props.get("time_scope") == 'SELECTED_KEYS':
                raise script.ScriptError(f"{here}: frames and time_scope = \"SELECTED_KEYS\" cannot be combined")
            ranges = fa.action_intervals(obj, span[0], span[1])
            if not ranges:
                notes.append(f"{here} skipped: frames {span[0]:g}-{span[1]:g} miss the NLA strip being edited")
                continue
            props["time_scope"] = 'PREVIEW'
            scope = {"time_scope": 'PREVIEW', "frames": [list(r) for r in ranges], "key_frames": None}
        out.append(script.ScriptEntry(e.edit, e.target, None if bones is None else sorted(bones), e.enabled, props))
        scopes.append(scope)
    return out, scopes, notes


def add_to_stack(obj, entries: list[script.ScriptEntry], frames: tuple | None = None, where: str = "edit"
                 ) -> list[str]:
    """Resolve a script's edits on the rig and add them to the end of its edit stack, in the script's order, and
    run it (`stack.add_entries`): the one path for presets, Load Script and batch shots. Returns notes; raises
    (ScriptError, stack.HandEdited, fa.MappingError, ValueError) with the stack and keys as they were."""
    resolved, scopes, notes = resolve(obj, entries, frames, where)
    if entries and not resolved:
        raise NothingHere("none of the script's edits applies here: " + "; ".join(notes))
    try:
        return notes + edit_stack.add_entries(obj, resolved, scopes=scopes)
    except ValueError as error:
        if not notes:
            raise
        raise ValueError(f"{error} ({'; '.join(notes)})") from None
