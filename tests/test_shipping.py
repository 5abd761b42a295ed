# SPDX-License-Identifier: GPL-3.0-or-later
"""Shipping (issue 12, section 5): the split-platform zips hold their own platform's MuJoCo wheel and nothing else,
and the Linux x64 zip, installed from scratch into the bpy module the way a user does it, brings its own MuJoCo and
runs the simulate pass on the default character.

The installs run in a fresh interpreter (`run_as_user`) that cannot see the venv's mujoco: the python of a new venv
whose site-packages links the test venv's packages minus the mujoco packages and their viewer-only dependencies
(glfw, PyOpenGL, websockets), run with `-I` (no PYTHONPATH, no user site). So whatever `import mujoco` finds after
the install is what the zip brought; a subprocess the child starts with sys.executable is just as blind to the venv.
`run_as_user(zip, tmp_path, STEP)` first installs the zip and checks where mujoco comes from, then runs
`STEPS[STEP]` in the same Blender. A new end-to-end check (the batch command from an installed zip, for one) is a
function added to STEPS and one `run_as_user` call.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

PKG_ID = "aesthetic_edits"
EXT_MODULE = f"bl_ext.user_default.{PKG_ID}"
REPO_ROOT = Path(__file__).resolve().parent.parent
# The mujoco family and the viewer-only packages it pulls in through pip, hidden from the fresh interpreter.
HIDDEN = ("mujoco", "glfw", "opengl", "pyopengl", "websockets")
NOT_SHIPPED_WHEELS = ("numpy", "mujoco-", "mujoco_studio", "glfw", "pyopengl", "websockets")
NOT_SHIPPED_PATHS = ("tests/", "bench/", "demo/", "wheels.lock", "Makefile", "requirements", "pyproject.toml")
WHEEL_PLATFORM = {"linux_x64": "manylinux", "windows_x64": "win_amd64", "macos_arm64": "macosx_11_0_arm64"}
RESULT = "SHIPPING RESULT "


def _manifest() -> dict:
    return tomllib.loads((REPO_ROOT / "blender_manifest.toml").read_text(encoding="utf-8"))


def _locked() -> dict[str, str]:
    """wheels.lock as {file name: sha256}."""
    lines = (REPO_ROOT / "wheels.lock").read_text(encoding="utf-8").splitlines()
    return {name: digest for digest, name in (line.split() for line in lines if line.strip() and line[0] != "#")}


# -- the lock, the manifest and the zips -------------------------------------------------------------------------
def test_the_lock_pins_exactly_the_manifests_wheels_and_the_downloaded_files_match_it():
    manifest = _manifest()
    listed = {Path(w).name for w in manifest["wheels"]}
    assert all(w.startswith("./wheels/") for w in manifest["wheels"]), manifest["wheels"]
    assert set(_locked()) == listed, (sorted(_locked()), sorted(listed))
    assert manifest["platforms"] == ["linux-x64", "windows-x64", "macos-arm64"]
    for name, digest in _locked().items():
        path = REPO_ROOT / "wheels" / name
        assert path.is_file(), f"{path} missing: run `make wheels`"
        assert hashlib.sha256(path.read_bytes()).hexdigest() == digest, f"{name} differs from wheels.lock"


def _make_wheels(folder: Path, change) -> subprocess.CompletedProcess:
    """`make wheels` in `folder` holding wheels.lock and links to the downloaded wheels, after `change(wheels)`; the
    download stamp stays newer than the lock, so make only checks (no network)."""
    import shutil

    (folder / "wheels").mkdir(parents=True)
    shutil.copy2(REPO_ROOT / "wheels.lock", folder / "wheels.lock")
    for name in _locked():
        (folder / "wheels" / name).symlink_to(REPO_ROOT / "wheels" / name)
    (folder / "wheels" / ".downloaded").touch()
    change(folder / "wheels")
    return subprocess.run(["make", "-s", "-f", REPO_ROOT / "Makefile", "wheels"], cwd=folder, capture_output=True,
                          text=True, timeout=60)


def test_make_wheels_fails_loudly_on_a_changed_missing_or_extra_wheel(tmp_path):
    linux = next(name for name in _locked() if "linux" in name)

    def changed(wheels):
        (wheels / linux).unlink()
        (wheels / linux).write_bytes((REPO_ROOT / "wheels" / linux).read_bytes()[:-1] + b"x")

    changes = {"unchanged": lambda wheels: None, "changed": changed,
               "missing": lambda wheels: (wheels / linux).unlink(),
               "extra": lambda wheels: (wheels / "numpy-1.26.4-cp311-cp311-win_amd64.whl").write_bytes(b"PK")}
    results = {what: _make_wheels(tmp_path / what, change) for what, change in changes.items()}
    assert results["unchanged"].returncode == 0, results["unchanged"].stdout + results["unchanged"].stderr
    for what in ("changed", "missing", "extra"):
        proc = results[what]
        assert proc.returncode != 0, (what, proc.stdout, proc.stderr)
        assert "does not hold exactly the wheels in wheels.lock" in proc.stderr, (what, proc.stderr)


def _wheels_in(zip_path: Path) -> list[str]:
    return [n for n in zipfile.ZipFile(zip_path).namelist() if n.endswith(".whl")]


def test_each_platform_zip_holds_its_own_mujoco_core_wheel_and_no_other(extension_zips):
    assert set(extension_zips) == set(WHEEL_PLATFORM), sorted(extension_zips)
    for platform, zip_path in extension_zips.items():
        wheels = _wheels_in(zip_path)
        assert len(wheels) == 1, (platform, wheels)
        name = Path(wheels[0]).name
        assert wheels[0] == f"wheels/{name}" and name.startswith("mujoco_core-4.0.1-cp311-cp311-"), (platform, name)
        assert WHEEL_PLATFORM[platform] in name, (platform, name)
        shipped = tomllib.loads(zipfile.ZipFile(zip_path).read("blender_manifest.toml").decode())
        assert shipped["build"]["generated"] == {"platforms": [platform.replace("_", "-")],
                                                 "wheels": [f"./wheels/{name}"]}, (platform, shipped["build"])


def test_the_zips_hold_no_numpy_no_viewer_packages_no_tests_bench_demo_or_dot_files(extension_zips):
    for platform, zip_path in extension_zips.items():
        names = zipfile.ZipFile(zip_path).namelist()
        wheels = [Path(n).name.lower() for n in names if n.endswith(".whl")]
        assert not [w for w in wheels if w.startswith(NOT_SHIPPED_WHEELS)], (platform, wheels)
        bad = [n for n in names if n.startswith(NOT_SHIPPED_PATHS) or any(p.startswith(".") for p in n.split("/"))]
        assert not bad, (platform, bad)


# -- installed from scratch ----------------------------------------------------------------------------------------
def python_without_mujoco(folder: Path) -> Path:
    """A fresh venv (no pip) in `folder` whose site-packages links every entry of this venv's except HIDDEN (bpy,
    numpy, ... stay), plus the repo's demo/; its python. Subprocesses it starts through sys.executable see the same."""
    import venv

    venv.EnvBuilder(with_pip=False, symlinks=True).create(folder)
    site = Path(subprocess.run([folder / "bin" / "python", "-c", "import sysconfig; print(sysconfig.get_paths()"
                                "['purelib'])"], capture_output=True, text=True, check=True).stdout.strip())
    for entry in Path(sysconfig.get_paths()["purelib"]).iterdir():
        if not entry.name.lower().startswith(HIDDEN) and not entry.name.endswith(".pth"):
            (site / entry.name).symlink_to(entry, target_is_directory=entry.is_dir())
    (site / "demo").symlink_to(REPO_ROOT / "demo", target_is_directory=True)  # the default character's builder
    return folder / "bin" / "python"


def run_as_user(zip_path: Path, tmp_path: Path, step: str, *args: str, timeout: float = 600) -> dict:
    """Install `zip_path` from scratch in a fresh interpreter (`python_without_mujoco`, `-I`: no PYTHONPATH, no user
    site) with its own BLENDER_USER_RESOURCES (tmp_path / "blender user"), then run `STEPS[step](facts, *args)`
    there, in the same Blender; return the facts (JSON) it printed, with its whole output as facts["output"]."""
    python = python_without_mujoco(tmp_path / "python without mujoco")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "BLENDER"))}
    env["BLENDER_USER_RESOURCES"] = str(tmp_path / "blender user")
    argv = [python, "-I", __file__, str(zip_path), step, *args]
    proc = subprocess.run(argv, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=timeout)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output
    lines = [line for line in proc.stdout.splitlines() if line.startswith(RESULT)]
    assert len(lines) == 1, output
    facts = json.loads(lines[0][len(RESULT):])
    facts["output"] = output
    return facts


def test_the_linux_zip_installed_from_scratch_imports_its_bundled_mujoco_and_bakes_the_simulate_pass(
        extension_zip, tmp_path):
    assert importlib.util.find_spec("mujoco") is not None  # this venv has one: the child must not see it
    facts = run_as_user(extension_zip, tmp_path, "simulate")
    out = facts["output"]
    user = (tmp_path / "blender user").resolve()
    assert facts["mujoco_before_install"] is None and facts["mujoco_after_bpy"] is None, out
    assert facts["mujoco_in_a_subprocess"] == "None", out  # a python the child starts (without bpy) finds none
    wheels_site = user / "extensions" / ".local" / "lib" / "python3.11" / "site-packages"
    assert Path(facts["wheels_site"]).resolve() == wheels_site, out
    assert Path(facts["mujoco_file"]).resolve() == wheels_site / "mujoco" / "__init__.py", out
    assert facts["mujoco_version"] == "4.0.1", out
    assert facts["viewer_packages"] == {"glfw": None, "OpenGL": None, "websockets": None, "mujoco.studio": None}, out
    assert facts["foreign_mujoco_modules"] == [], out  # every mujoco module the bake used came from the zip
    assert facts["extension_file"].startswith(str(user)), out
    # the bake: a new action, assigned, keyed on every frame, close to the keys but simulated (not a copy)
    assert facts["report"] == "FINISHED", out
    assert facts["baked"] == "Bow [simulated]" and facts["assigned"], out
    assert facts["original_keys_unchanged"], out
    assert facts["keys_per_channel"] == {"forearm.L": [80] * 4, "upper_arm.R": [80] * 4}, out
    assert "Info: Simulated 20 bones over 80 frames" in out, out
    assert facts["standing_report"] == "FINISHED" and "stayed standing" in out, out
    assert facts["mjcf_head"] is not None and "<mujoco" in facts["mjcf_head"], out
    # the fast gesture arm lags most (about 3 deg on average, 13 at worst here); the forearm about 0.2 and 0.7
    for bone, (mean, worst) in facts["deviation_degrees"].items():
        assert 0.01 < mean < 6.0 and worst < 25.0, (bone, mean, worst, out)


def test_the_linux_zip_installed_from_scratch_runs_a_batch_script_with_the_simulate_pass(extension_zip, tmp_path):
    facts = run_as_user(extension_zip, tmp_path, "batch")
    out = facts["output"]
    assert facts["exit_code"] == 0, out + facts["log"]
    report = facts["report"]
    assert report["ok"] and facts["written"] and report["keys_changed"] > 0, report
    (rig,) = report["rigs"]
    assert rig["baked_action"] == "Bow [simulated]" and rig["simulated"].startswith("Simulated 20 bones"), rig


# -- the child (run by run_as_user) ----------------------------------------------------------------------------------
def _install(facts: dict, zip_path: str) -> None:
    """Install the zip as a user does and record where mujoco is found before and after."""
    facts["mujoco_before_install"] = _origin("mujoco")
    import bpy

    facts["mujoco_after_bpy"] = _origin("mujoco")
    result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    assert result == {"FINISHED"}, result
    ext = importlib.import_module(EXT_MODULE)
    facts["extension_file"] = ext.__file__
    local = Path(bpy.utils.user_resource('EXTENSIONS')) / ".local" / "lib" / "python3.11" / "site-packages"
    facts["wheels_site"] = str(local)
    import mujoco

    facts["mujoco_file"], facts["mujoco_version"] = mujoco.__file__, mujoco.__version__
    facts["viewer_packages"] = {name: _origin(name) for name in ("glfw", "OpenGL", "websockets", "mujoco.studio")}
    probe = "import importlib.util; print(importlib.util.find_spec('mujoco'))"
    facts["mujoco_in_a_subprocess"] = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                                                     check=True).stdout.strip()


def _origin(name: str) -> str | None:
    try:
        spec = importlib.util.find_spec(name)
    except ModuleNotFoundError:
        return None
    return None if spec is None else str(spec.origin)


def _curves(action):
    return action.layers[0].strips[0].channelbags[0].fcurves  # the demo's actions and the bake: one slot each


def _quaternions(action, bone: str, frames=None):
    """The key counts of `bone`'s quaternion curves, or (frames given) the unit quaternions they play there."""
    import numpy as np

    curves = [_curves(action).find(f'pose.bones["{bone}"].rotation_quaternion', index=i) for i in range(4)]
    if frames is None:
        return [len(fc.keyframe_points) for fc in curves]
    q = np.array([[fc.evaluate(f) for fc in curves] for f in frames])
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _simulate_step(facts: dict) -> None:
    """The default character's bow through `aesthetic.simulate`, standing and with the defaults; what it baked."""
    import bpy
    import numpy as np
    from demo import character

    bpy.ops.wm.read_homefile(use_empty=True)
    obj = character.build_default_character()
    bow = character.make_bow(obj)
    def key_counts():
        return {(fc.data_path, fc.array_index): len(fc.keyframe_points) for fc in _curves(bow)}

    keys_before = key_counts()
    mjcf = Path("bow standing.xml").resolve()
    with bpy.context.temp_override(object=obj, active_object=obj):
        # standing first (the balance controller's MuJoCo calls, the model written out), not assigned; then the
        # defaults (pinned root, assigned), which re-bake the same action and are what is measured below
        facts["standing_report"] = next(iter(bpy.ops.aesthetic.simulate(root_mode='STANDING', assign=False,
                                                                           mjcf_path=str(mjcf))))
        facts["mjcf_head"] = mjcf.read_text(encoding="utf-8")[:200] if mjcf.is_file() else None
        facts["report"] = next(iter(bpy.ops.aesthetic.simulate()))
    baked = obj.animation_data.action
    facts["baked"], facts["assigned"] = baked.name, baked != bow
    facts["original_keys_unchanged"] = key_counts() == keys_before
    frames = np.arange(1, 81)
    facts["keys_per_channel"], facts["deviation_degrees"] = {}, {}
    for bone in ("forearm.L", "upper_arm.R"):
        facts["keys_per_channel"][bone] = _quaternions(baked, bone)
        simulated = _quaternions(baked, bone, frames)
        keyed = _quaternions(bow, bone, frames)
        angle = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(simulated * keyed, axis=1)), 0, 1)))
        facts["deviation_degrees"][bone] = [float(angle.mean()), float(angle.max())]
    local = facts["wheels_site"]
    facts["foreign_mujoco_modules"] = sorted(
        name for name, module in sys.modules.items() if name.split(".")[0] == "mujoco"
        and getattr(module, "__file__", None) and not module.__file__.startswith(local))


def _batch_step(facts: dict) -> None:
    """A batch script (an edit, then the simulate pass) on a saved shot, through the installed extension's
    command: each shot is a process of its own, which imports the zip's MuJoCo as this one does."""
    import bpy
    from demo import character

    bpy.ops.wm.read_homefile(use_empty=True)
    character.make_bow(character.build_default_character())
    shot = Path("shots é/bow shot.blend").resolve()
    shot.parent.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(shot), copy=True)
    script = Path("style.toml").resolve()
    script.write_text('version = 1\n[[edit]]\ntype = "amplitude"\nfactor = 1.3\n[simulate]\nrate = 500\n',
                      encoding="utf-8")
    batch = importlib.import_module(EXT_MODULE + ".batch")
    out = Path("edited").resolve()
    facts["exit_code"] = batch.main(["apply", "--script", str(script), "--output", str(out), str(shot)])
    facts["report"] = json.loads((out / "reports" / "bow shot.report.json").read_text(encoding="utf-8"))
    facts["log"] = (out / "reports" / "bow shot.report.json.log").read_text(encoding="utf-8")
    facts["written"] = (out / "bow shot.blend").is_file()


STEPS = {"simulate": _simulate_step, "batch": _batch_step}


def _child(zip_path: str, step: str, *args: str) -> None:
    import traceback

    facts: dict = {"python": sys.executable, "sys_path": sys.path}
    try:
        _install(facts, zip_path)
        STEPS[step](facts, *args)
    except BaseException:
        traceback.print_exc()
        status = 1
    else:
        print(RESULT + json.dumps(facts), flush=True)
        status = 0
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)  # skip Blender's exit-time teardown, which can hang (see conftest.pytest_unconfigure)


if __name__ == "__main__":
    _child(*sys.argv[1:])
