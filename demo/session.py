# SPDX-License-Identifier: GPL-3.0-or-later
"""Start Blender (the bpy module) with the extension installed the way a user installs it.

Used by `make demo` and `make bench`: the extension zip is built from this checkout with Blender's own extension
tool, installed into an isolated BLENDER_USER_RESOURCES, enabled, and imported under the name users get
(`bl_ext.user_default.aesthetic_edits`).
"""

from __future__ import annotations

import atexit
import importlib
import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
PKG_ID = "aesthetic_edits"


def _scripts_dir() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        raise SystemExit("bpy is not installed: run through `make demo` / `make bench`")
    return sorted(Path(spec.origin).parent.glob("*/scripts"))[-1]


def build_zip(out_dir: Path, source: Path = REPO_ROOT) -> Path:
    scripts = _scripts_dir()
    tool = scripts / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    tags = scripts / "modules" / "_bpy_internal" / "extensions" / "tags.py"
    out_dir.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, str(tool), "build", "--valid-tags", str(tags), "--source-dir", str(source),
                    "--output-dir", str(out_dir)], check=True, capture_output=True, text=True)
    return next(out_dir.glob(f"{PKG_ID}-*.zip"))


def compat():
    """The installed extension's compatibility module (operators/compat.py): every Blender version difference.

    The demo and the benchmarks call it instead of checking versions themselves. start() (or the test suite's `ext`
    fixture) must have installed the extension first.
    """
    return importlib.import_module(f"bl_ext.user_default.{PKG_ID}.operators.compat")


def start(source: Path = REPO_ROOT):
    """Returns (bpy, the installed extension package). `source`: the checkout to build it from (`make bench`
    measures an older commit's code, exported to a folder, beside this one's)."""
    if "bpy" in sys.modules:
        raise RuntimeError("start() must run before bpy is imported")
    resources = Path(tempfile.mkdtemp(prefix="aesthetic-edits-session-"))
    atexit.register(shutil.rmtree, resources, True)
    os.environ["BLENDER_USER_RESOURCES"] = str(resources)
    import bpy

    zip_path = build_zip(resources / "build", Path(source))
    result = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default",
                                                      enable_on_install=True)
    if result != {"FINISHED"}:
        raise RuntimeError(f"installing the extension failed: {result}")
    return bpy, importlib.import_module(f"bl_ext.user_default.{PKG_ID}")
