# SPDX-License-Identifier: GPL-3.0-or-later
"""One shot of a batch: open a .blend with Python auto-execution off, run an edit script on its rigs through the
edit stack (the panel's own path), optionally the simulate pass, and save the result atomically, with a JSON report.

`apply_script` works on the file that is open (for `blender --background shot.blend --python my_script.py`);
`run_shot` opens, applies, saves and reports one shot file, as each batch subprocess does.
"""

from __future__ import annotations

import datetime
import json
import os
import stat
import time
import tomllib
from pathlib import Path

import bpy

from ..aesthetic_edits import script
from ..operators import edit_ops, scripts
from ..operators import fcurve_adapter as fa

RECORD = "aesthetic_edits_batch"  # the scene's (and each edited action's) custom property: what made this file


def extension_version() -> str:
    manifest = Path(__file__).resolve().parent.parent / "blender_manifest.toml"
    try:
        return tomllib.loads(manifest.read_text(encoding="utf-8"))["version"]
    except (OSError, KeyError, ValueError):
        return "unknown"


def _animated_ids():
    """(datablock, how to name it) for every datablock of the open file, with the node trees embedded in
    materials, worlds, scenes, lights and textures (they are in no `bpy.data` collection of their own)."""
    for name in dir(bpy.data):
        collection = getattr(bpy.data, name, None)
        if not isinstance(collection, bpy.types.bpy_prop_collection):
            continue
        for idb in collection:
            if not isinstance(idb, bpy.types.ID):
                break
            yield idb, f"'{idb.name}'"
            tree = getattr(idb, "node_tree", None)
            if tree is not None and not isinstance(idb, bpy.types.NodeTree):
                yield tree, f"the node tree of '{idb.name}'"


def safety_warnings() -> list[str]:
    """What auto-execution off left switched off in the open file: Python drivers (on any datablock) and
    registered text blocks."""
    out = []
    for idb, owner in _animated_ids():
        ad = getattr(idb, "animation_data", None)
        for d in (ad.drivers if ad is not None else ()):
            if d.driver.type == 'SCRIPTED' and not d.driver.is_simple_expression:
                out.append(f"Python driver on {owner} {d.data_path}[{d.array_index}] "
                           f"('{d.driver.expression}') left switched off: Python auto-execution is off")
    for text in bpy.data.texts:
        if text.use_module:
            out.append(f"Registered text block '{text.name}' was not run: Python auto-execution is off")
    if bpy.app.autoexec_fail and not out:
        out.append(f"Blender blocked Python auto-execution: {bpy.app.autoexec_fail_message}")
    return out


def rigs_for(edit_script: script.EditScript) -> tuple[list, list[str]]:
    """The armatures a script edits in the open file (named ones, or every armature with an action; only those
    playing a named action, if it names actions), and warnings: names the file does not have, and rigs left
    alone (linked from a library, a read-only action, an action slot another rig already gets the edits of)."""
    warnings = []
    armatures = [o for o in bpy.data.objects if o.type == 'ARMATURE']
    linked = [o for o in armatures if o.library is not None]
    armatures = [o for o in armatures if o.library is None]  # a linked object: its override, if any, is edited
    if edit_script.armatures is not None:
        names = {o.name for o in armatures}
        warnings += [f"no armature named '{n}' in this shot" + (" that is not linked from a library"
                                                                 if any(o.name == n for o in linked) else "")
                     for n in edit_script.armatures if n not in names]
        armatures = [o for o in armatures if o.name in edit_script.armatures]
    rigs = [o for o in armatures if o.animation_data is not None and o.animation_data.action is not None]
    if edit_script.actions is not None:
        playing = {o.animation_data.action.name for o in rigs}
        warnings += [f"no armature plays an action named '{n}' in this shot" for n in edit_script.actions
                     if n not in playing]
        rigs = [o for o in rigs if o.animation_data.action.name in edit_script.actions]
    out, taken = [], {}
    for o in rigs:
        ad = o.animation_data
        message = fa.read_only_message(o, ad.action)
        if message:
            warnings.append(f"'{o.name}' left as it is: {message}")
            continue
        key = (ad.action.name, ad.action_slot_handle)
        if key in taken:
            warnings.append(f"'{o.name}' plays the action '{ad.action.name}' (and slot) that '{taken[key]}' plays: "
                            "its keys get the edits once, through that rig")
            continue
        taken[key] = o.name
        out.append(o)
    return out, warnings


def _record(edit_script: script.EditScript) -> dict:
    return {"script": edit_script.name, "digest": edit_script.digest, "version": extension_version(),
            "when": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}


def _earlier(action) -> dict:
    try:
        earlier = json.loads(action.get(RECORD, "") or "null")
    except (TypeError, ValueError):
        return {}
    return earlier if isinstance(earlier, dict) else {}


def _already(action, slot_handle: int, edit_script: script.EditScript) -> str | None:
    """When this action slot already carries this script's edits (a re-run on an output, an --in-place run twice).
    The same script is the same edits and settings, however it is written (comments, 0.70 for 0.7)."""
    earlier = _earlier(action)
    if earlier.get("digest") == edit_script.digest and slot_handle in earlier.get("slots", ()):
        return (f"its action '{action.name}' already has the edits of {earlier.get('script')} (this same script, "
                f"{earlier.get('when', 'an earlier run')}): running it again would apply them twice; give --again "
                "to do that")
    return None


def _record_on(action, slot_handle: int, edit_script: script.EditScript) -> None:
    """Record on the action which of its slots this script edited (each slot is a character of its own)."""
    earlier = _earlier(action)
    slots = earlier.get("slots", []) if earlier.get("digest") == edit_script.digest else []
    action[RECORD] = json.dumps(dict(_record(edit_script), slots=sorted(set(slots) | {slot_handle})))


def _simulate_options(values: dict) -> dict:
    from ..operators.sim_ops import AESTHETIC_OT_simulate

    defaults = {name: d.keywords.get("default") for name, d in
                edit_ops.property_definitions(AESTHETIC_OT_simulate).items()}
    return dict(defaults, **values, mjcf_path="")


def _simulate(obj, values: dict) -> str:
    from ..operators import sim_ops

    view_layer = bpy.context.view_layer
    view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj):
        text, _ = sim_ops.run(bpy.context, _simulate_options(values))
    return text


def apply_script(edit_script: script.EditScript, dry_run: bool = False, again: bool = False) -> dict:
    """Run the script on the open file's rigs: its edits are added to each rig's edit stack (so an animator can
    still change or revert them), then the simulate pass if the script asks, and the file records what made it.
    Returns the report's body ({"rigs", "edits", "bones_changed", "keys_changed", "warnings", "errors"}). A rig
    that fails is put back as it was and named in "errors". A rig whose action already has this script's edits is
    refused unless `again`. `dry_run` counts what would change the same way (the caller saves nothing)."""
    rigs, warnings = rigs_for(edit_script)
    report = {"rigs": [], "edits": [e.as_dict() for e in edit_script.entries], "bones_changed": 0,
              "keys_changed": 0, "warnings": warnings, "errors": []}
    if not rigs:
        report["errors"].append("nothing to edit: no armature with an editable action" +
                                (" matches the script's armatures/actions" if edit_script.armatures or
                                 edit_script.actions else " in this shot"))
        return report
    for obj in rigs:
        rig = {"object": obj.name, "action": obj.animation_data.action.name, "notes": []}
        try:
            action, cb = fa.channelbag_of(obj)
            handle = obj.animation_data.action_slot_handle
            repeated = None if again else _already(action, handle, edit_script)
            if repeated:
                raise ValueError(repeated)
            before = fa.key_table(cb)
            if edit_script.entries:
                rig["notes"] += scripts.add_to_stack(obj, edit_script.entries, edit_script.frames)
            _, cb = fa.channelbag_of(obj)
            count, bones = fa.changed_keys(before, fa.key_table(cb))
            rig.update(keys_changed=count, bones_changed=sorted(bones))
            if not count and edit_script.entries:
                rig["notes"].append("the script changed no key: its targets, bones or frames match nothing here, "
                                    "or its edits are neutral")
            report["keys_changed"] += count
            report["bones_changed"] += len(bones)
            if edit_script.simulate is not None:
                rig["simulated"] = _simulate(obj, edit_script.simulate)
                rig["baked_action"] = obj.animation_data.action.name
            if not dry_run:
                _record_on(action, handle, edit_script)
        except scripts.NothingHere as error:  # another rig's edits (a full label): this one is left as it is
            rig["skipped"] = str(error)
            report["warnings"].append(f"'{obj.name}' left as it is: {error}")
        except (fa.MappingError, ValueError, KeyError, RuntimeError) as error:
            report["errors"].append(f"'{obj.name}': {edit_ops.message_of(error)}")
            rig["error"] = edit_ops.message_of(error)
        except Exception as error:  # noqa: BLE001 (sim_ops.SimulateError and the like: said, not raised)
            report["errors"].append(f"'{obj.name}': {error}")
            rig["error"] = str(error)
        report["warnings"] += [f"'{obj.name}': {n}" for n in rig["notes"]]
        report["rigs"].append(rig)
    if all("skipped" in r for r in report["rigs"]):
        report["errors"].append("nothing to edit: none of the script's edits is for a rig of this shot")
    if report["errors"]:
        report["keys_changed"] = report["bones_changed"] = 0  # a failed shot is written nowhere
    elif not dry_run:
        bpy.context.scene[RECORD] = json.dumps(dict(_record(edit_script), script_text=edit_script.text,
                                                    shot=Path(bpy.data.filepath).name))
    return report


def _open(path: Path) -> None:
    """Open a .blend with Python auto-execution off, whatever the preferences say (drivers' Python and
    registered text blocks do not run)."""
    bpy.context.preferences.filepaths.use_scripts_auto_execute = False
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)


def save_atomically(target: Path) -> None:
    """Save the open file to `target` through a temporary file in the same folder and a rename, so a crash
    leaves the old file or the new one, never half of one."""
    target = target.resolve() if target.is_symlink() else target  # a linked shot: the file it links to
    temporary = target.with_name(f".{target.stem}.{os.getpid()}.tmp.blend")
    try:
        bpy.ops.wm.save_as_mainfile(filepath=str(temporary), copy=True, check_existing=False)
        if target.exists():  # keep the file's permissions (group write on shared storage)
            os.chmod(temporary, stat.S_IMODE(os.stat(target).st_mode))
        os.replace(temporary, target)
    finally:
        if temporary.exists():
            temporary.unlink()


def run_shot(shot: str | Path, edit_script: script.EditScript, output: str | Path | None = None,
             in_place: bool = False, dry_run: bool = False, again: bool = False) -> dict:
    """Open one shot, apply the script, save to `output` (or over the shot with `in_place`), and return its
    report. Nothing is written when the shot fails or on `dry_run`; the input is never written without
    `in_place`. The edited shot stays open afterwards, and `bpy.data.filepath` is still the shot's own: save it
    only through `output`."""
    clock = time.perf_counter()
    shot = Path(os.path.abspath(shot))
    out = shot if in_place else (Path(os.path.abspath(output)) if output is not None else None)
    report = {"shot": str(shot), "output": None, "ok": False, "dry_run": dry_run, "seconds": 0.0,
              "script": edit_script.name, "extension_version": extension_version(), "edits": [],
              "bones_changed": 0, "keys_changed": 0, "warnings": [], "errors": []}
    try:
        if out is None and not dry_run:
            raise ValueError("no output: give --output or --in-place")
        if out is not None and out.resolve() == shot.resolve() and not in_place:
            raise ValueError(f"the output would overwrite the shot {shot.name}: give --in-place to do that")
        if not shot.is_file():
            raise ValueError(f"no such file: {shot}")
        _open(shot)
        report["warnings"] += safety_warnings()
        body = apply_script(edit_script, dry_run, again)
        report.update({k: v for k, v in body.items() if k != "warnings"})
        report["warnings"] += body["warnings"]
        if not report["errors"] and not dry_run:
            out.parent.mkdir(parents=True, exist_ok=True)
            save_atomically(out)
            report["output"] = str(out)
    except (ValueError, RuntimeError, OSError) as error:
        report["errors"].append(str(error).strip())
    report["ok"] = not report["errors"]
    report["seconds"] = round(time.perf_counter() - clock, 3)
    return report
