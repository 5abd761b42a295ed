# SPDX-License-Identifier: GPL-3.0-or-later
"""Batch edits end to end: the console entry point `aesthetic-edits` (the venv's, as `make venv` installs it) run
as a subprocess on .blend files saved here, and the handler `blender -c aesthetic_edits` registers, called directly
with its arguments (there is no Blender binary here). Shots in folders with spaces and non-ASCII names; a shot that
fails in the middle of a batch; a Python driver and a registered text block that would write a file if they ran."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_edits_blender import RIGIFY_FRAMES, RIGIFY_POSES, key_controls, rigify, rigify_file  # noqa: F401

CONSOLE = Path(sys.executable).with_name("aesthetic-edits")
# A bpy child's last line: Blender's own teardown at exit can hang (seen on 4.5), as conftest.pytest_unconfigure notes
EXIT = "import os, sys\nsys.stdout.flush()\nos._exit(0)\n"
STYLE = 'version = 1\n[[edit]]\ntype = "amplitude"\nfactor = 1.4\n[[edit]]\ntype = "succession"\noffset = 0.1\n'


def run_cli(*args, env=None, timeout=600) -> subprocess.CompletedProcess:
    assert CONSOLE.is_file(), f"{CONSOLE} is missing: make venv installs the console entry point"
    return subprocess.run([str(CONSOLE), *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          env=env if env is not None else dict(os.environ))


def build_bow(path: Path, name="Aesthete"):
    import bpy
    from demo import character

    bpy.ops.wm.read_homefile(use_empty=True)
    obj = character.build_default_character(name)
    character.make_bow(obj)
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    return obj


def add_traps(obj, marker_dir: Path) -> None:
    """A Python driver and a registered text block, each writing a marker file if it ever runs."""
    import bpy

    d = obj.pose.bones["head"].driver_add("location", 0)
    d.driver.type = 'SCRIPTED'
    d.driver.expression = f"__import__('pathlib').Path({str(marker_dir / 'DRIVER_RAN')!r}).write_text('x') and 0"
    simple = obj.pose.bones["neck"].driver_add("location", 1)
    simple.driver.type = 'SCRIPTED'
    simple.driver.expression = "frame / 100"  # a simple expression: Blender evaluates it without Python
    material = bpy.data.materials.new("Skin")  # a driver in a node tree embedded in a material, kept by a fake user
    material.use_fake_user = True
    if not material.node_tree:
        material.use_nodes = True
    socket = material.node_tree.nodes["Principled BSDF"].inputs["Roughness"]
    hidden = socket.driver_add("default_value")
    hidden.driver.type = 'SCRIPTED'
    hidden.driver.expression = "__import__('os').getpid() * 0"
    text = bpy.data.texts.new("trap.py")
    text.write(f"import pathlib\npathlib.Path({str(marker_dir / 'TEXT_RAN')!r}).write_text('x')\n")
    text.use_module = True


@pytest.fixture(autouse=True)
def installed(ext):
    """The extension installed as a user does (in the session's user resources, which the subprocesses inherit):
    the console entry point runs the installed extension's command."""
    return ext


@pytest.fixture(scope="module")
def shots(tmp_path_factory, ext):
    """Shots saved here: the default character's bow in a folder with a space and an accent, another of the same
    file name elsewhere, a walk, a file with traps, a broken file and one with no armature."""
    import bpy
    from demo import character, walk

    root = tmp_path_factory.mktemp("batch") / "shots dir"
    out = {"bow": root / "é" / "bow shot.blend", "bow2": root / "b" / "bow shot.blend",
           "walk": root / "b" / "wälk.blend", "trap": root / "trap.blend", "broken": root / "broken.blend",
           "empty": root / "empty.blend"}
    build_bow(out["bow"])
    build_bow(out["bow2"], "Other")
    bpy.ops.wm.read_homefile(use_empty=True)
    obj = character.build_default_character()
    walk.make_walk(obj)
    bpy.ops.wm.save_as_mainfile(filepath=str(out["walk"]), copy=True)
    obj = build_bow(out["trap"])
    add_traps(obj, root)
    bpy.ops.wm.save_as_mainfile(filepath=str(out["trap"]), copy=True)
    out["broken"].write_bytes(b"BLENDER-v500 this is not a blend file" * 10)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(out["empty"]), copy=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    return out


def edit_shot(tmp_path: Path, text: str, shot: Path) -> tuple[int, dict]:
    """Run `text` as the script s.toml on `shot` with `shot` (output o.blend): its exit code and report."""
    script, report = tmp_path / "s.toml", tmp_path / "r.json"
    script.write_text(text, encoding="utf-8")
    done = run_cli("shot", "--script", script, "--output", tmp_path / "o.blend", "--report", report, shot)
    return done.returncode, json.loads(report.read_text(encoding="utf-8"))


def slow_shot(shots, tmp_path: Path, name: str) -> tuple[Path, Path]:
    """A shot whose simulate pass would run for minutes (the bow's action stretched to 20,000 frames, at 10 kHz),
    and that script."""
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(shots["bow"]), load_ui=False)
    bpy.data.objects["Aesthete"].keyframe_insert('location', frame=20000)
    slow = tmp_path / name
    bpy.ops.wm.save_as_mainfile(filepath=str(slow), copy=True)
    script = tmp_path / "sim.toml"
    script.write_text("version = 1\n[simulate]\nrate = 10000\nsubsteps = 50\n", encoding="utf-8")
    return slow, script


@pytest.fixture
def style(tmp_path) -> Path:
    path = tmp_path / "my style ü.toml"
    path.write_text(STYLE, encoding="utf-8")
    return path


def keys_of(path: Path) -> dict:
    """Each armature's assigned action's keys in a saved file (opened here, in this process), by object name."""
    import blendutil
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
    return {o.name: blendutil.snapshot(o.animation_data.action) for o in bpy.data.objects
            if o.type == 'ARMATURE' and o.animation_data is not None and o.animation_data.action is not None}


def same(a: dict, b: dict) -> list[str]:
    import blendutil

    return blendutil.differences(a, b, ignore_props=True)


# -- check ----------------------------------------------------------------------------------------------------------
def test_check_describes_a_valid_script_and_names_the_key_of_a_bad_one(style, tmp_path):
    done = run_cli("check", "--script", style)
    assert done.returncode == 0, done.stderr
    assert "a valid edit script with 2 edit(s)" in done.stdout and "amplitude: factor=1.4" in done.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text(STYLE + "wobble = 2\n", encoding="utf-8")
    done = run_cli("check", "--script", bad)
    assert done.returncode == 2
    assert "bad.toml: edit[2].wobble: unknown key (expected one of" in done.stderr


def test_a_bad_script_stops_apply_before_any_shot_is_opened(shots, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"version": 1, "edit": [{"type": "amplitude", "factor": 99}]}', encoding="utf-8")
    done = run_cli("apply", "--script", bad, "--output", tmp_path / "out", shots["bow"])
    assert done.returncode == 2
    assert "bad.json: edit[1].factor: expected a number between 0 and 10, got 99" in done.stderr
    assert not (tmp_path / "out").exists(), "nothing is written for a bad script"


@pytest.mark.parametrize("table, message", [
    ('type = "succession"\noffsets = "0.2, abc"', "edit[1].offsets: Per-Pose Offsets: 'abc' is not a number"),
    ('type = "succession"\noffsets = "nan"', "edit[1].offsets: Per-Pose Offsets:"),
    ('type = "succession"\noffsets = "100"', "edit[1].offsets: Per-Pose Offsets:"),
    ('type = "extent"\narm_chains = "a, b, c, d, e"', "edit[1].arm_chains: arm chain 'a, b, c, d, e' needs"),
])
def test_check_reads_the_text_fields_an_edit_reads(ext, table, message, tmp_path):
    """Per-Pose Offsets and arm chains are read when the script is checked, as numbers are: a bad one stops the run
    before any shot is opened (check passed them, and apply then failed on every shot)."""
    path = tmp_path / "bad.toml"
    path.write_text(f"version = 1\n[[edit]]\n{table}\n", encoding="utf-8")
    with pytest.raises(ext.aesthetic_edits.script.ScriptError, match=re.escape(message)):
        ext.operators.scripts.read(path)


def test_usage_errors_exit_2():
    assert run_cli("apply", "--script", "x.toml").returncode == 2  # no shots
    assert run_cli("frobnicate").returncode == 2


# -- one shot -------------------------------------------------------------------------------------------------------
def test_the_registered_handler_edits_a_shot_as_the_panel_would(ext, shots, style, tmp_path):
    """`blender -c aesthetic_edits shot ...` (the handler the extension registers, called with its arguments):
    the output's keys are what Load Edit Script gives in the panel, the shot is untouched, and the output keeps
    the edits as an edit stack, with the script and the extension's version recorded."""
    import bpy

    assert ext.batch._handle is not None, "the extension registered its command line command"
    source = shots["bow"].read_bytes()
    output, report = tmp_path / "ōut" / "bow.blend", tmp_path / "bow.report.json"
    assert ext.batch._command(["shot", "--script", str(style), "--output", str(output), "--report", str(report),
                               str(shots["bow"])]) == 0
    assert shots["bow"].read_bytes() == source, "the shot itself is never written"
    data = json.loads(report.read_text(encoding="utf-8"))
    assert data["ok"] and data["output"] == str(output) and data["keys_changed"] > 0 and data["bones_changed"] > 0
    assert [e["type"] for e in data["edits"]] == ["amplitude", "succession"] and data["errors"] == []
    batch_keys = keys_of(output)
    record = json.loads(bpy.context.scene[ext.batch.shot.RECORD])
    assert record["script_text"] == STYLE and record["version"] == "0.1.0" and record["shot"] == "bow shot.blend"
    stack = bpy.data.objects["Aesthete"].animation_data.action.aesthetic_stack.stacks[0]
    assert [e.edit for e in stack.entries] == ["amplitude", "succession"]
    assert stack.entries[0].amplitude.factor == pytest.approx(1.4)

    bpy.ops.wm.open_mainfile(filepath=str(shots["bow"]), load_ui=False)
    obj = bpy.data.objects["Aesthete"]
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(active_object=obj, object=obj):
        assert bpy.ops.aesthetic.script_load(filepath=str(style)) == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "panel.blend"), copy=True)
    assert same(keys_of(tmp_path / "panel.blend")["Aesthete"], batch_keys["Aesthete"]) == [], "one path"
    assert same(keys_of(shots["bow"])["Aesthete"], batch_keys["Aesthete"]) != [], "and it edited something"


def test_a_dry_run_reports_what_would_change_and_writes_nothing(shots, style, tmp_path):
    report = tmp_path / "r.json"
    done = run_cli("shot", "--script", style, "--output", tmp_path / "o.blend", "--report", report, "--dry-run",
                   shots["bow"])
    assert done.returncode == 0, done.stdout + done.stderr
    data = json.loads(report.read_text(encoding="utf-8"))
    assert data["ok"] and data["dry_run"] and data["keys_changed"] > 0 and data["output"] is None
    assert not (tmp_path / "o.blend").exists()


def test_nothing_in_a_shot_runs_whatever_the_preferences_say(ext, shots, style, tmp_path):
    """The trap file's driver and text block write marker files when the file is trusted (checked first, so the
    proof below can fail); opened by a shot, with the user's preferences set to trust every file, nothing runs."""
    markers = shots["trap"].parent
    trusted = subprocess.run([sys.executable, "-c", (
        "import bpy\n"
        "bpy.context.preferences.filepaths.use_scripts_auto_execute = True\n"
        f"bpy.ops.wm.open_mainfile(filepath={str(shots['trap'])!r}, use_scripts=True)\n"
        "bpy.context.scene.frame_set(2)\n" + EXIT)], capture_output=True, text=True, timeout=300)
    assert trusted.returncode == 0, trusted.stderr
    assert (markers / "DRIVER_RAN").exists() and (markers / "TEXT_RAN").exists(), "the traps work when trusted"
    (markers / "DRIVER_RAN").unlink()
    (markers / "TEXT_RAN").unlink()

    env = dict(os.environ)
    prefs = subprocess.run([sys.executable, "-c", (
        "import bpy\n"
        "bpy.context.preferences.filepaths.use_scripts_auto_execute = True\n"
        "bpy.ops.wm.save_userpref()\n" + EXIT)], capture_output=True, text=True, timeout=300, env=env)
    assert prefs.returncode == 0, prefs.stderr
    try:
        report = tmp_path / "trap.json"
        done = run_cli("shot", "--script", style, "--output", tmp_path / "trap.blend", "--report", report,
                       shots["trap"], env=env)
        assert done.returncode == 0, done.stdout + done.stderr
        assert not (markers / "DRIVER_RAN").exists() and not (markers / "TEXT_RAN").exists(), "nothing ran"
        warnings = json.loads(report.read_text(encoding="utf-8"))["warnings"]
        assert any("Python driver on 'Aesthete'" in w and "left switched off" in w for w in warnings), warnings
        assert any("Registered text block 'trap.py' was not run" in w for w in warnings), warnings
        assert any("the node tree of 'Skin'" in w and "getpid" in w for w in warnings), "a driver in an embedded node tree"
        assert not any("neck" in w for w in warnings), "a simple expression is no Python driver"
        import bpy

        bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "trap.blend"), load_ui=False, use_scripts=False)
        bpy.context.scene.frame_set(50)
        assert bpy.data.objects["Aesthete"].pose.bones["neck"].location[1] == pytest.approx(0.5), \
            "simple expressions still drive with auto-execution off"
        assert not (markers / "DRIVER_RAN").exists()
    finally:
        subprocess.run([sys.executable, "-c", (
            "import bpy\nbpy.context.preferences.filepaths.use_scripts_auto_execute = False\n"
            "bpy.ops.wm.save_userpref()\n" + EXIT)], capture_output=True, timeout=300, env=env)


def test_the_output_is_written_atomically(ext, shots, tmp_path, monkeypatch):
    """A save that fails on the way leaves the earlier output as it was and no temporary file behind."""
    import bpy

    target = tmp_path / "out.blend"
    target.write_bytes(b"the earlier output")
    bpy.ops.wm.open_mainfile(filepath=str(shots["bow"]), load_ui=False)

    def crash(*_args):
        raise OSError("disk full")

    monkeypatch.setattr(ext.batch.shot.os, "replace", crash)
    with pytest.raises(OSError, match="disk full"):
        ext.batch.shot.save_atomically(target)
    assert target.read_bytes() == b"the earlier output" and sorted(p.name for p in tmp_path.iterdir()) == ["out.blend"]


def test_the_shot_is_overwritten_only_in_place(shots, style, tmp_path):
    import shutil

    copy = tmp_path / "copy.blend"
    shutil.copy(shots["bow"], copy)
    done = run_cli("shot", "--script", style, "--output", copy, "--report", tmp_path / "r.json", copy)
    assert done.returncode == 1 and "give --in-place" in done.stdout
    assert copy.read_bytes() == shots["bow"].read_bytes()
    done = run_cli("shot", "--script", style, "--in-place", "--report", tmp_path / "r.json", copy)
    assert done.returncode == 0, done.stdout + done.stderr
    assert copy.read_bytes() != shots["bow"].read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.blend", style.name, "r.json"], \
        "no temporary or backup file"


@pytest.mark.parametrize("extra, expected", [
    ('armatures = ["Hero"]\n', "nothing to edit: no armature with an editable action matches"),
    ('actions = ["Run"]\n', "nothing to edit"),
])
def test_names_a_shot_lacks_are_reported_for_that_shot(shots, tmp_path, extra, expected):
    code, data = edit_shot(tmp_path, "version = 1\n" + extra + '[[edit]]\ntype = "amplitude"\nfactor = 1.2\n',
                           shots["bow"])
    assert code == 1 and not data["ok"] and any(expected in e for e in data["errors"]), data
    assert any("Hero" in w or "Run" in w for w in data["warnings"]), data["warnings"]
    assert not (tmp_path / "o.blend").exists()


def test_unknown_bones_and_labels_are_reported_per_shot(shots, tmp_path):
    arms = 'version = 1\n[[edit]]\ntype = "amplitude"\nfactor = 1.2\nbones = ["spine", "Tail"]\n'
    code, data = edit_shot(tmp_path, arms + '[[edit]]\ntype = "succession"\ntarget = "7_7"\n', shots["bow"])
    assert code == 1 and not data["ok"] and any("Bow_7_7" in e for e in data["errors"]), data["errors"]
    code, data = edit_shot(tmp_path, arms, shots["bow"])
    assert code == 0 and data["ok"] and data["bones_changed"] == 1, data
    assert any("no bones Tail on 'Aesthete'" in w for w in data["warnings"]), data["warnings"]


def test_bone_collections_and_frames_limit_an_edit(ext, shots, tmp_path):
    """An edit named by bone collection edits those bones only; a frame range leaves the keys outside it."""
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(shots["bow"]), load_ui=False)
    obj = bpy.data.objects["Aesthete"]
    arms = obj.data.collections.new("Arms ✋")
    for name in ("upper_arm.L", "forearm.L"):
        arms.assign(obj.data.bones[name])
    shot = tmp_path / "arms.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot), copy=True)
    before = keys_of(shot)["Aesthete"]
    code, data = edit_shot(tmp_path, 'version = 1\nframes = [1, 30]\n[[edit]]\ntype = "amplitude"\nfactor = 1.5\n'
                           'bone_collections = ["Arms ✋", "Legs"]\n', shot)
    assert code == 0 and data["ok"], data
    assert data["rigs"][0]["bones_changed"] == ["forearm.L", "upper_arm.L"], data["rigs"]
    assert any("no bone collection 'Legs'" in w for w in data["warnings"]), data["warnings"]
    after = keys_of(tmp_path / "o.blend")["Aesthete"]
    changed = same(before, after)
    assert changed and all("upper_arm.L" in c or "forearm.L" in c for c in changed), changed[:5]
    late = 0
    for key, curve in before.items():
        if not isinstance(key, tuple):
            continue
        frames, values = curve["co"][0::2], curve["co"][1::2]
        assert np.array_equal(after[key]["co"][0::2], frames), key
        outside = frames > 40  # the bow's pose at 25 holds to 37 (its hold key is that pose's): 61 on is outside
        late += int(outside.sum())
        assert np.array_equal(after[key]["co"][1::2][outside], values[outside]), f"{key}: a pose past the frames"
    assert late > 0, "the bow has poses past the frames to check"


def test_the_python_api_runs_a_script_on_the_open_file(ext, shots, style):
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(shots["bow"]), load_ui=False)
    edit_script = ext.batch.read_script(style)
    body = ext.batch.apply_script(edit_script)
    assert body["errors"] == [] and body["keys_changed"] > 0 and [r["object"] for r in body["rigs"]] == ["Aesthete"]
    stack = bpy.data.objects["Aesthete"].animation_data.action.aesthetic_stack.stacks[0]
    assert [e.edit for e in stack.entries] == ["amplitude", "succession"]
    with pytest.raises(ext.aesthetic_edits.script.ScriptError, match="nope.toml: cannot be read"):
        ext.batch.read_script(style.with_name("nope.toml"))


# -- many shots -----------------------------------------------------------------------------------------------------
def test_apply_edits_every_shot_and_goes_on_past_one_that_fails(shots, style, tmp_path):
    """Shots in folders with spaces and accents, two of one file name, a broken file in the middle: the others are
    written (keeping their folders), the broken one is reported, the exit code says a shot failed."""
    out = tmp_path / "oüt dir"
    order = [shots["bow"], shots["broken"], shots["bow2"], shots["walk"]]
    done = run_cli("apply", "--script", style, "--output", out, "--jobs", "2", *order)
    assert done.returncode == 1, done.stdout + done.stderr
    summary = json.loads((out / "reports" / "summary.json").read_text(encoding="utf-8"))
    assert (summary["shots"], summary["succeeded"], summary["failed"], summary["ok"]) == (4, 3, 1, False)
    assert [Path(r["shot"]).name for r in summary["reports"]] == [p.name for p in order], "in the shots' order"
    broken = summary["reports"][1]
    assert not broken["ok"] and broken["output"] is None and broken["errors"], broken
    for shot in (shots["bow"], shots["bow2"], shots["walk"]):
        rel = shot.relative_to(shots["bow"].parents[1])
        assert (out / rel).is_file(), f"{rel} written, in its own folder"
        report = json.loads((out / "reports" / rel.with_suffix(".report.json")).read_text("utf-8"))
        assert report["ok"] and report["keys_changed"] > 0 and report["output"] == str(out / rel)
    assert not (out / "broken.blend").exists()
    assert "3 of 4 shot(s) done, 1 failed" in done.stdout
    assert "shots 4/4 done, 1 failed" in done.stderr, "the progress lines"


def test_a_dry_run_of_many_shots_writes_no_blend(shots, style, tmp_path):
    reports = tmp_path / "reports"
    done = run_cli("apply", "--script", style, "--dry-run", "--report-dir", reports, shots["bow"], shots["walk"])
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((reports / "summary.json").read_text(encoding="utf-8"))
    assert summary["dry_run"] and summary["ok"] is True and summary["succeeded"] == 2 and summary["keys_changed"] > 0
    assert all(r["output"] is None for r in summary["reports"])
    assert sorted(p.suffix for p in reports.rglob("*") if p.is_file() and not p.name.endswith((".json", ".log"))) == []


def test_a_shot_that_hangs_is_ended_by_the_timeout_and_the_batch_goes_on(shots, tmp_path):
    """A shot whose simulate pass would run for minutes (a 20,000-frame action at 10 kHz) is stopped at the
    timeout; the other shot is done."""
    slow, script = slow_shot(shots, tmp_path, "slow shot.blend")
    out = tmp_path / "out"
    done = run_cli("apply", "--script", script, "--output", out, "--timeout", "20", "--jobs", "2", slow,
                   shots["bow"], timeout=300)
    assert done.returncode == 1, done.stdout + done.stderr
    first, second = json.loads((out / "reports" / "summary.json").read_text("utf-8"))["reports"]
    assert not first["ok"] and any("timed out after 20" in e for e in first["errors"]), first
    assert second["ok"], second
    assert not (out / "slow shot.blend").exists()


# -- real rigs and takes --------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_rigify_shot_end_to_end(rigify, tmp_path, style):
    import blendutil as bu
    import bpy

    bpy.context.view_layer.objects.active = rigify
    bu.new_action(rigify, "Gesture")
    key_controls(bu, rigify, RIGIFY_POSES, RIGIFY_FRAMES)
    shot = tmp_path / "rigify shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot), copy=True)
    before = keys_of(shot)["rig"]
    out = tmp_path / "out"
    done = run_cli("apply", "--script", style, "--output", out, shot)
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads((out / "reports" / "rigify shot.report.json").read_text("utf-8"))
    assert report["ok"] and report["bones_changed"] > 0
    assert set(report["rigs"][0]["bones_changed"]) <= set(RIGIFY_POSES), "only the keyed controls"
    assert same(before, keys_of(out / "rigify shot.blend")["rig"]) != []


def test_a_mocap_take_end_to_end(ext, tmp_path):
    """A real take imported with Blender's BVH importer, saved, scaled by a batch script that names its armature."""
    import bpy
    import rigs

    bpy.ops.wm.read_homefile(use_empty=True)
    take = rigs.import_bvh("bandai_walk_normal_002.bvh")
    shot = tmp_path / "walk take.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot), copy=True)
    script = tmp_path / "take.toml"
    script.write_text(f'version = 1\narmatures = ["{take.name}"]\n[[edit]]\ntype = "amplitude"\nfactor = 1.3\n',
                      encoding="utf-8")
    out = tmp_path / "out"
    done = run_cli("apply", "--script", script, "--output", out, shot)
    assert done.returncode == 0, done.stdout + done.stderr
    report = json.loads((out / "reports" / "walk take.report.json").read_text("utf-8"))
    assert report["ok"] and report["keys_changed"] > 1000 and report["bones_changed"] > 10, report


def test_a_script_can_ask_for_the_simulate_pass(shots, tmp_path):
    import bpy

    script = tmp_path / "sim.toml"
    script.write_text('version = 1\n[[edit]]\ntype = "tension"\nvalue = 0.8\n[simulate]\nrate = 500\n',
                      encoding="utf-8")
    out = tmp_path / "out.blend"
    report = tmp_path / "r.json"
    done = run_cli("shot", "--script", script, "--output", out, "--report", report, shots["bow"])
    data = json.loads(report.read_text(encoding="utf-8"))
    assert done.returncode == 0 and data["ok"], data
    assert "Simulated" in data["rigs"][0]["simulated"] and data["rigs"][0]["baked_action"] == "Bow [simulated]"
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False)
    obj = bpy.data.objects["Aesthete"]
    assert obj.animation_data.action.name == "Bow [simulated]" and "Bow" in bpy.data.actions


def _readme_blocks(kind: str) -> list[str]:
    import re

    import rigs

    text = (rigs.REPO_ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("## Batch edits")
    return re.findall(rf"```{kind}\n(.*?)```", text[start:text.index("\n## ", start + 3)], flags=re.S)


def test_the_readme_worked_example_and_python_api_run_as_written(ext, shots, tmp_path, monkeypatch):
    """The README's style.toml is a valid script, and its Python block runs as it is in a folder holding that
    script and a shot named sh010.blend (whose arms are a bone collection, as the example names)."""
    import contextlib
    import io

    import bpy

    (toml,) = _readme_blocks("toml")
    (python,) = _readme_blocks("python")
    (tmp_path / "style.toml").write_text(toml, encoding="utf-8")
    loaded = ext.batch.read_script(tmp_path / "style.toml")
    assert [e.edit for e in loaded.entries] == ["amplitude", "succession", "tension"]
    bpy.ops.wm.open_mainfile(filepath=str(shots["bow"]), load_ui=False)
    obj = bpy.data.objects["Aesthete"]
    arms = obj.data.collections.new("Arms")
    for bone in obj.data.bones:
        if "arm" in bone.name:
            arms.assign(bone)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "sh010.blend"), copy=True)
    monkeypatch.chdir(tmp_path)
    with contextlib.redirect_stdout(io.StringIO()):
        exec(compile(python, "README.md", "exec"), {})  # noqa: S102 - the README's own example
    report = json.loads((tmp_path / "edited" / "reports" / "sh010.report.json").read_text("utf-8"))
    assert report["ok"] and (tmp_path / "edited" / "sh010.blend").is_file()


def test_a_shot_ends_itself_at_its_own_timeout(shots, tmp_path):
    """`shot --timeout` (what the Flamenco tasks pass, having no time limit of their own): a shot that would run
    for minutes ends itself, with exit code 1 and where it was on stderr, and writes no output."""
    slow, script = slow_shot(shots, tmp_path, "slow.blend")
    import time

    start = time.monotonic()
    done = run_cli("shot", "--script", script, "--timeout", "5", "--output", tmp_path / "o.blend", "--report",
                   tmp_path / "r.json", slow, timeout=120)
    assert done.returncode == 1 and "Timeout (0:00:05)!" in done.stderr, done.stderr[-2000:]
    assert time.monotonic() - start < 60
    assert not (tmp_path / "o.blend").exists() and not (tmp_path / "r.json").exists()
    assert run_cli("shot", "--script", script, "--timeout", "-1", "--report", tmp_path / "r.json",
                   slow).returncode == 2


# -- one format with the stack's presets ----------------------------------------------------------------------------
def _stacked(bpy, obj, idname, **props):
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(object=obj, active_object=obj, selected_pose_bones=list(obj.pose.bones)):
        return getattr(bpy.ops.aesthetic, idname)(**props)


def test_a_preset_saved_in_the_panel_is_a_batch_script_and_an_exported_stack_too(ext, shots, tmp_path):
    """Edits made in the panel, saved as a preset and exported as a TOML script: the batch command runs either on
    a fresh copy of the shot and gives the keys the panel made."""
    import bpy

    bpy.ops.wm.open_mainfile(filepath=str(shots["bow"]), load_ui=False)
    obj = bpy.data.objects["Aesthete"]
    assert _stacked(bpy, obj, "amplitude", only_selected=False, factor=0.6, target="Bow_0") == {"FINISHED"}
    assert _stacked(bpy, obj, "succession", only_selected=False, offset=0.15, direction='REVERSE') == {"FINISHED"}
    assert _stacked(bpy, obj, "stack_preset_save", name="Batch Test", with_bones=False, overwrite=True) == \
        {"FINISHED"}
    exported = tmp_path / "exported ü.toml"
    assert _stacked(bpy, obj, "script_export", filepath=str(exported), with_bones=False) == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "panel.blend"), copy=True)
    panel = keys_of(tmp_path / "panel.blend")["Aesthete"]
    preset = ext.operators.stack_ops.preset_path("Batch Test")
    try:
        assert exported.read_text(encoding="utf-8").startswith("version = 1\n")
        for script in (preset, exported):
            out = tmp_path / f"out-{script.suffix[1:]}.blend"
            done = run_cli("shot", "--script", script, "--output", out, "--report", tmp_path / "r.json",
                           shots["bow"])
            assert done.returncode == 0, done.stdout + done.stderr
            assert same(keys_of(out)["Aesthete"], panel) == [], f"{script.name} runs as the panel's stack did"
    finally:
        preset.unlink()


# -- Dask -----------------------------------------------------------------------------------------------------------
def test_apply_on_a_dask_cluster_end_to_end(shots, style, tmp_path):
    """A real LocalCluster on loopback (two worker processes, one thread each), started here: one task per shot,
    each the same shot process; the reports come back to the caller, a broken shot fails alone."""
    import distributed  # pinned in requirements.txt

    cluster = distributed.LocalCluster(host="127.0.0.1", dashboard_address=None, processes=True, n_workers=2,
                                       threads_per_worker=1)
    try:
        out = tmp_path / "dask out"
        done = run_cli("apply", "--script", style, "--output", out, "--dask", cluster.scheduler_address,
                       shots["bow"], shots["broken"], shots["walk"], timeout=600)
        assert done.returncode == 1, done.stdout + done.stderr
        summary = json.loads((out / "reports" / "summary.json").read_text(encoding="utf-8"))
        assert [r["ok"] for r in summary["reports"]] == [True, False, True], summary
        assert (out / "é" / "bow shot.blend").is_file() and (out / "b" / "wälk.blend").is_file()
        assert summary["reports"][0]["keys_changed"] > 0
    finally:
        cluster.close()


# -- found by a TD's first try (each failed before its fix) ---------------------------------------------------------
def test_an_output_never_lands_on_another_listed_shot(shots, style, tmp_path):
    import shutil

    col = tmp_path / "col"
    (col / "sub").mkdir(parents=True)
    shutil.copy(shots["bow"], col / "a.blend")
    shutil.copy(shots["walk"], col / "sub" / "a.blend")
    before = (col / "sub" / "a.blend").read_bytes()
    done = run_cli("apply", "--script", style, "--output", col / "sub", col / "a.blend", col / "sub" / "a.blend")
    assert done.returncode == 2 and "would overwrite the shot" in done.stderr, done.stderr
    assert (col / "sub" / "a.blend").read_bytes() == before and not (col / "sub" / "sub").exists()
    (tmp_path / "file").write_text("x")
    done = run_cli("apply", "--script", style, "--output", tmp_path / "file", shots["bow"])
    assert done.returncode == 2 and "--output" in done.stderr and "is a file" in done.stderr


def test_linked_shots_keep_their_own_names_and_folders(shots, style, tmp_path):
    store = tmp_path / "store"
    store.mkdir()
    for take, name in ((shots["bow"], "sh010_anim_v003.blend"), (shots["walk"], "sh020_anim_v007.blend")):
        (store / name).write_bytes(take.read_bytes())
    for shot, name in (("sh010", "sh010_anim_v003.blend"), ("sh020", "sh020_anim_v007.blend")):
        (tmp_path / "seq" / shot).mkdir(parents=True)
        (tmp_path / "seq" / shot / "anim.blend").symlink_to(store / name)
    out = tmp_path / "out"
    done = run_cli("apply", "--script", style, "--output", out, tmp_path / "seq" / "sh010" / "anim.blend",
                   tmp_path / "seq" / "sh020" / "anim.blend")
    assert done.returncode == 0, done.stdout + done.stderr
    assert (out / "sh010" / "anim.blend").is_file() and (out / "sh020" / "anim.blend").is_file()
    assert (store / "sh010_anim_v003.blend").read_bytes() == shots["bow"].read_bytes(), "the linked file untouched"


def test_an_action_two_rigs_play_gets_the_edits_once(ext, tmp_path, style):
    import bpy
    from demo import character

    path = tmp_path / "shared.blend"
    build_bow(path, "A")
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    b = character.build_default_character("B")
    b.animation_data_create()
    b.animation_data.action = bpy.data.objects["A"].animation_data.action
    b.animation_data.action_slot = b.animation_data.action.slots[0]
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    report = tmp_path / "r.json"
    done = run_cli("shot", "--script", style, "--output", tmp_path / "o.blend", "--report", report, path)
    data = json.loads(report.read_text(encoding="utf-8"))
    assert done.returncode == 0 and data["ok"], data
    assert [r["object"] for r in data["rigs"]] == ["A"]
    assert any("'B' plays the action 'Bow' (and slot) that 'A' plays" in w for w in data["warnings"]), data
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "o.blend"), load_ui=False)
    stack = bpy.data.actions["Bow"].aesthetic_stack.stacks[0]
    assert [e.edit for e in stack.entries] == ["amplitude", "succession"], "once"


def test_running_a_script_again_on_its_own_output_is_refused_unless_asked(shots, style, tmp_path):
    import shutil

    import bpy

    shot = tmp_path / "shot.blend"
    shutil.copy(shots["bow"], shot)
    report = tmp_path / "r.json"
    assert run_cli("shot", "--script", style, "--in-place", "--report", report, shot).returncode == 0
    once = shot.read_bytes()
    done = run_cli("shot", "--script", style, "--in-place", "--report", report, shot)
    data = json.loads(report.read_text(encoding="utf-8"))
    assert done.returncode == 1 and any("already has the edits of" in e and "--again" in e for e in data["errors"])
    assert shot.read_bytes() == once and data["keys_changed"] == 0
    other = tmp_path / "other.toml"
    other.write_text(STYLE.replace("1.4", "1.2"), encoding="utf-8")
    assert run_cli("shot", "--script", other, "--in-place", "--report", report, shot).returncode == 0, \
        "another script is another style"
    assert run_cli("shot", "--script", style, "--in-place", "--again", "--report", report, shot).returncode == 0
    bpy.ops.wm.open_mainfile(filepath=str(shot), load_ui=False)
    stack = bpy.data.actions["Bow"].aesthetic_stack.stacks[0]
    assert len(stack.entries) == 6


def test_sigterm_ends_the_running_shots_and_writes_the_reports(shots, tmp_path):
    import signal
    import time

    slow, script = slow_shot(shots, tmp_path, "slow.blend")
    out = tmp_path / "out"
    proc = subprocess.Popen([str(CONSOLE), "apply", "--script", str(script), "--output", str(out), str(slow)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = out / "reports" / "slow.report.json.log"
    deadline = time.monotonic() + 60
    while not log.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(2)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout + stderr
    summary = json.loads((out / "reports" / "summary.json").read_text(encoding="utf-8"))
    assert summary["failed"] == 1 and "cancelled" in summary["reports"][0]["errors"][0]
    assert json.loads((out / "reports" / "slow.report.json").read_text("utf-8"))["ok"] is False
    time.sleep(1)
    leftover = subprocess.run(["pgrep", "-f", str(slow)], capture_output=True, text=True).stdout.split()
    assert leftover == [], "no shot process left running"


def test_a_linked_rig_is_left_alone_and_the_local_one_edited(ext, tmp_path, style):
    import bpy
    from demo import character

    library = tmp_path / "library.blend"
    build_bow(library, "LibRig")
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(str(library), link=True) as (src, dst):
        dst.objects = ["LibRig"]
    bpy.context.scene.collection.objects.link(dst.objects[0])
    local = character.build_default_character("Local")
    character.make_twist(local)
    shot = tmp_path / "linked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot), copy=True)
    report = tmp_path / "r.json"
    done = run_cli("shot", "--script", style, "--output", tmp_path / "o.blend", "--report", report, shot)
    data = json.loads(report.read_text(encoding="utf-8"))
    assert done.returncode == 0 and data["ok"], data
    assert [r["object"] for r in data["rigs"]] == ["Local"]


def test_a_missing_shot_fails_alone_and_timeout_0_means_no_limit(shots, style, tmp_path):
    out = tmp_path / "out"
    done = run_cli("apply", "--script", style, "--output", out, "--timeout", "0", tmp_path / "nope.blend",
                   shots["bow"])
    assert done.returncode == 1, done.stdout + done.stderr
    first, second = json.loads((out / "reports" / "summary.json").read_text("utf-8"))["reports"]
    assert not first["ok"] and "no such file" in first["errors"][0] and second["ok"]


def test_an_exported_stack_keeps_its_frames_and_the_digits_it_holds(ext, shots, tmp_path):
    import bpy

    script = tmp_path / "fr.toml"
    script.write_text('version = 1\n[[edit]]\ntype = "tension"\nvalue = 0.4\nframes = [10, 30]\n', encoding="utf-8")
    bpy.ops.wm.open_mainfile(filepath=str(shots["bow"]), load_ui=False)
    obj = bpy.data.objects["Aesthete"]
    assert _stacked(bpy, obj, "script_load", filepath=str(script)) == {"FINISHED"}
    exported = tmp_path / "back.toml"
    assert _stacked(bpy, obj, "script_export", filepath=str(exported)) == {"FINISHED"}
    text = exported.read_text(encoding="utf-8")
    assert "value = 0.4\n" in text and "frames = [10.0, 30.0]" in text, text


# -- found by a second TD's try (each failed before its fix) --------------------------------------------------------
def test_two_slots_of_one_action_are_each_edited(ext, tmp_path, style):
    import bpy
    from demo import character

    path = tmp_path / "slots.blend"
    build_bow(path, "A")
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    action = bpy.data.objects["A"].animation_data.action
    b = character.build_default_character("B")
    b.animation_data_create()
    slot = action.slots.new(id_type='OBJECT', name="B")
    b.animation_data.action = action
    b.animation_data.action_slot = slot
    bpy.context.view_layer.objects.active = b
    for pb in b.pose.bones:
        pb.rotation_quaternion = (0.9, 0.1, 0.0, 0.0)
        pb.keyframe_insert("rotation_quaternion", frame=1)
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        pb.keyframe_insert("rotation_quaternion", frame=20)
        pb.rotation_quaternion = (0.9, 0.0, 0.1, 0.0)
        pb.keyframe_insert("rotation_quaternion", frame=40)
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    report = tmp_path / "r.json"
    done = run_cli("shot", "--script", style, "--output", tmp_path / "o.blend", "--report", report, path)
    data = json.loads(report.read_text(encoding="utf-8"))
    assert done.returncode == 0 and data["ok"], data
    assert [r["object"] for r in data["rigs"]] == ["A", "B"] and all(r["keys_changed"] for r in data["rigs"])
    done = run_cli("shot", "--script", style, "--in-place", "--report", report, tmp_path / "o.blend")
    errors = json.loads(report.read_text(encoding="utf-8"))["errors"]
    assert done.returncode == 1 and len(errors) == 2 and all("already has the edits" in e for e in errors), errors


def test_in_place_on_a_linked_shot_edits_the_file_it_links_to_and_keeps_its_permissions(shots, style, tmp_path):
    import stat

    real = tmp_path / "real" / "bow.blend"
    real.parent.mkdir()
    real.write_bytes(shots["bow"].read_bytes())
    real.chmod(0o664)
    link = tmp_path / "bow.blend"
    link.symlink_to(real)
    done = run_cli("shot", "--script", style, "--in-place", "--report", tmp_path / "r.json", link)
    assert done.returncode == 0, done.stdout + done.stderr
    assert link.is_symlink() and real.read_bytes() != shots["bow"].read_bytes(), "the linked-to file is edited"
    assert stat.S_IMODE(real.stat().st_mode) == 0o664


def test_a_shot_never_leaves_an_earlier_runs_report(shots, style, tmp_path):
    report = tmp_path / "r.json"
    assert run_cli("shot", "--script", style, "--dry-run", "--report", report, shots["bow"]).returncode == 0
    slow, script = slow_shot(shots, tmp_path, "slow.blend")
    done = run_cli("shot", "--script", script, "--timeout", "3", "--output", tmp_path / "o.blend", "--report",
                   report, slow, timeout=120)
    assert done.returncode == 1 and not report.exists(), "no stale ok report after a timeout"


def test_the_same_script_written_otherwise_is_still_the_same_script(shots, style, tmp_path):
    import shutil

    shot = tmp_path / "shot.blend"
    shutil.copy(shots["bow"], shot)
    report = tmp_path / "r.json"
    assert run_cli("shot", "--script", style, "--in-place", "--report", report, shot).returncode == 0
    respelt = tmp_path / "respelt.toml"
    respelt.write_text("# the same style, with a comment\n" + STYLE.replace("1.4", "1.40") + "\n", encoding="utf-8")
    done = run_cli("shot", "--script", respelt, "--in-place", "--report", report, shot)
    assert done.returncode == 1 and "already has the edits" in report.read_text(encoding="utf-8")


def test_a_shot_process_without_the_extension_says_so(ext, tmp_path, style):
    """A farm worker whose bpy has no extension installed: the shot says what is missing, exit code 2."""
    cli = ext.batch.cli
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "empty user"))
    done = subprocess.run(cli.worker_command() + ["check", "--script", str(style)], capture_output=True, text=True,
                          timeout=300, env=env)
    assert done.returncode == 2 and "extension (bl_ext.user_default.aesthetic_edits) is not installed" in done.stderr


def test_scripts_with_a_byte_order_mark_read_and_other_suffixes_are_refused(tmp_path):
    bom = tmp_path / "notepad.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + STYLE.encode("utf-8"))
    assert run_cli("check", "--script", bom).returncode == 0
    other = tmp_path / "style.yaml"
    other.write_text(STYLE, encoding="utf-8")
    done = run_cli("check", "--script", other)
    assert done.returncode == 2 and "style.yaml: an edit script is a .toml or .json file" in done.stderr


def test_an_edit_that_changes_nothing_says_so(shots, tmp_path):
    _, data = edit_shot(tmp_path, 'version = 1\n[[edit]]\ntype = "amplitude"\nfactor = 1.3\ntarget = "0_*_3"\n'
                        '[[edit]]\ntype = "amplitude"\nbone_collections = []\n', shots["walk"])
    warnings = data["warnings"]
    assert any("the script changed no key" in w for w in warnings), warnings
    assert any("amplitude skipped: it names no bone" in w for w in warnings), warnings


def test_a_full_label_edits_the_rig_playing_that_action_and_skips_the_others(ext, tmp_path):
    import bpy
    from demo import character

    path = tmp_path / "two.blend"
    build_bow(path, "A")
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    character.make_twist(character.build_default_character("B"))
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
    aim = 'version = 1\n[[edit]]\ntype = "amplitude"\nfactor = 1.3\ntarget = "{}"\n'
    code, data = edit_shot(tmp_path, aim.format("Bow_0"), path)
    assert code == 0 and data["ok"] and data["keys_changed"] > 0, data
    assert [r["object"] for r in data["rigs"] if "skipped" not in r] == ["A"]
    assert any("'B' left as it is" in w and "a label of another action than 'Twist'" in w
               for w in data["warnings"]), data["warnings"]
    (tmp_path / "o.blend").unlink()
    code, data = edit_shot(tmp_path, aim.format("Walk_0"), path)
    assert code == 1 and any("none of the script's edits is for a rig" in e for e in data["errors"])
    assert not (tmp_path / "o.blend").exists()
