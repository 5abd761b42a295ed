"""Shared fixtures. Blender (bpy) is imported lazily, only by the fixtures that need it.

Fixtures:
- `blender` (session): the imported `bpy` module.
- `ext_tool` (session): run Blender's extension tool (blender_ext.py from the bpy wheel) with the valid-tags list.
- `extension_zips` (session): the extension validated and built from this repo into a temporary folder, one zip per
  platform as `make extension` does (--split-platforms; needs `make wheels`); `extension_zip`: the Linux x64 one.
- `ext` (session): that zip installed as a user does (user_default repo, enabled on install) into the isolated
  BLENDER_USER_RESOURCES; the imported package `bl_ext.user_default.aesthetic_edits`.
- `scene` (function): an empty file (`wm.read_homefile(use_empty=True)`) with the extension still enabled and its
  classes registered; returns bpy.context.scene.
Tests using blender/ext/scene/ext_tool/extension_zip (or a fixture named bpy) are marked `blender` automatically:
`pytest -m "not blender"` runs only the pure ones.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

# Before anything can import bpy: Blender would otherwise write prefs and extensions into ~/.config/blender.
if "bpy" in sys.modules:
    raise RuntimeError("bpy was imported before tests/conftest.py could isolate BLENDER_USER_RESOURCES")
USER_RESOURCES = Path(tempfile.mkdtemp(prefix="aesthetic-edits-blender-user-"))
os.environ["BLENDER_USER_RESOURCES"] = str(USER_RESOURCES)

import budget  # noqa: E402
import rigs  # noqa: E402  (tests/ is on sys.path; rigs imports no bpy)
from hypothesis import HealthCheck, settings  # noqa: E402

# `make soak`: many more generated cases, each failure printed with the blob that reproduces it.
settings.register_profile("soak", print_blob=True, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
if budget.SOAK:
    settings.load_profile("soak")

REPO_ROOT = rigs.REPO_ROOT
PKG_ID = "aesthetic_edits"
EXT_MODULE = f"bl_ext.user_default.{PKG_ID}"
# "bpy": test_rotations.py has its own; ext_tool/extension_zip run the bpy wheel's extension tool.
_EXIT_STATUS = pytest.StashKey[int]()
BLENDER_FIXTURES = {"blender", "bpy", "ext", "scene", "ext_tool", "extension_zip", "extension_zips"}


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if not budget.SOAK:
        return
    write = terminalreporter.write_line
    write(f"soak: generated cases per property test (budget x{budget.FACTOR}):")
    for name, n in sorted(budget.ran.items()):
        write(f"  {n:7d}  {name}")
    write(f"soak: {sum(budget.ran.values())} generated cases in all")


def pytest_sessionfinish(session, exitstatus):
    session.config.stash[_EXIT_STATUS] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    shutil.rmtree(USER_RESOURCES, ignore_errors=True)
    if "bpy" in sys.modules and _EXIT_STATUS in config.stash:
        # Everything is reported by now. End the process here: Blender's exit-time destructors can deadlock (bpy
        # 4.5.17 hangs for ever in its audio thread's teardown once Rigify has generated a rig), and a test run must
        # end with its own status, not wait on the wheel.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(config.stash[_EXIT_STATUS])


def pytest_collection_modifyitems(config, items):
    for item in items:
        # The repo root is a package whose __init__ imports bpy; pytest must not collect it (see pyproject.toml).
        if any(isinstance(node, pytest.Package) and node.path == REPO_ROOT for node in item.listchain()):
            raise pytest.UsageError("pytest collected the repo root as a package: run pytest from the repo root")
        if BLENDER_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.blender)


def _bpy_scripts_dir() -> Path:
    spec = importlib.util.find_spec("bpy")  # locates the wheel without importing (and starting) Blender
    if spec is None or spec.origin is None:
        pytest.fail("bpy is not installed: run the tests through `make test`")
    found = sorted(Path(spec.origin).parent.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        pytest.fail(f"Blender's extension tool not found in {Path(spec.origin).parent}")
    return found[-1].parents[3]


@pytest.fixture(scope="session")
def blender():
    import bpy

    return bpy


@pytest.fixture(scope="session")
def ext_tool():
    """`ext_tool("validate", dir)` / `ext_tool("build", "--source-dir", ...)`: a CompletedProcess (text output).

    A subprocess of this interpreter running blender_ext.py, with Blender's list of valid tags (as `blender -c
    extension` uses); needs no bpy import.
    """
    scripts = _bpy_scripts_dir()
    tool = scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    tags = scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"

    def run(command: str, *args: str) -> subprocess.CompletedProcess:
        argv = [sys.executable, str(tool), command, "--valid-tags", str(tags), *map(str, args)]
        return subprocess.run(argv, capture_output=True, text=True, timeout=300)

    return run


# The zip for this machine among the split-platform build's (`make extension`): the tests run on Linux x64.
TEST_PLATFORM = "linux_x64"


def _manifest() -> dict:
    import tomllib

    return tomllib.loads((REPO_ROOT / "blender_manifest.toml").read_text(encoding="utf-8"))


@pytest.fixture(scope="session")
def extension_zips(ext_tool, tmp_path_factory) -> dict[str, Path]:
    """The extension validated and built from the repo working tree as `make extension` does, one zip per platform
    of the manifest (--split-platforms, into a temp folder, not dist/): {"linux_x64": zip, ...}. The manifest's
    wheels must be in wheels/ (`make wheels`, which `make test` runs first)."""
    manifest = _manifest()
    missing = [w for w in manifest.get("wheels", ()) if not (REPO_ROOT / w).is_file()]
    if missing:
        pytest.fail(f"the wheels the manifest bundles are not downloaded (run `make wheels`): {missing}")
    out = tmp_path_factory.mktemp("extension-build")
    build = ("build", "--split-platforms", "--source-dir", REPO_ROOT, "--output-dir", out)
    for args in (("validate", REPO_ROOT), build):
        proc = ext_tool(*args)
        assert proc.returncode == 0, f"blender_ext {args[0]} failed:\n{proc.stdout}{proc.stderr}"
    zips = {z.stem.rpartition("-")[2]: z for z in out.glob(f"{PKG_ID}-*.zip")}
    assert TEST_PLATFORM in zips and len(zips) == len(manifest["platforms"]), f"zips built in {out}: {zips}"
    return zips


@pytest.fixture(scope="session")
def extension_zip(extension_zips) -> Path:
    """The Linux x64 zip of the split-platform build (the one a user of this machine installs)."""
    return extension_zips[TEST_PLATFORM]


@pytest.fixture(scope="session")
def ext(blender, extension_zip):
    """The installed, enabled extension package `bl_ext.user_default.aesthetic_edits` (as users get it)."""
    import addon_utils

    bpy = blender
    result = bpy.ops.extensions.package_install_files(
        filepath=str(extension_zip), repo="user_default", enable_on_install=True
    )
    assert result == {"FINISHED"}, result
    assert addon_utils.check(EXT_MODULE) == (True, True), "extension installed but not enabled"
    module = importlib.import_module(EXT_MODULE)
    assert Path(module.__file__).resolve().is_relative_to(USER_RESOURCES.resolve()), module.__file__
    return module


def _assert_ext_alive(ext) -> None:
    import addon_utils

    assert addon_utils.check(EXT_MODULE) == (True, True), "extension no longer enabled"
    assert sys.modules.get(EXT_MODULE) is ext, "extension module was reloaded or removed"
    unregistered = [cls.__name__ for cls in rigs.extension_classes(ext) if not cls.is_registered]
    assert not unregistered, f"extension classes not registered: {unregistered}"


@pytest.fixture
def scene(ext):
    """An empty scene per test; the extension stays loaded (read_homefile keeps add-ons and preferences)."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    _assert_ext_alive(ext)
    assert not (bpy.data.objects or bpy.data.actions or bpy.data.armatures), "read_homefile left data behind"
    yield bpy.context.scene
    _assert_ext_alive(ext)  # a test must not unload the extension for the tests after it
