# SPDX-License-Identifier: GPL-3.0-or-later
"""The console entry point `aesthetic-edits`, for Blender as a Python module (bpy from PyPI, no Blender binary).

It runs the same command as `blender -c aesthetic_edits`, from the extension installed in bpy's user extensions
(`bl_ext.user_default.aesthetic_edits`, under BLENDER_USER_RESOURCES when that is set), which it enables first:
the extension as users install it, not a copy. `aesthetic-edits install [ZIP]` installs it (the zip `make
extension` builds; without a zip, one built from this source tree). Installed by `make venv` (`pip install -e .`,
see pyproject.toml); this package is stdlib-only until Blender is imported.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

PACKAGE = "aesthetic_edits"
REPO = "user_default"
MODULE = f"bl_ext.{REPO}.{PACKAGE}"


def _enable():
    import addon_utils

    module = addon_utils.enable(MODULE, default_set=False, handle_error=lambda _e: None)
    return module


def _build_from_source(out: Path) -> Path:
    """The extension zip built from the source tree this launcher belongs to, with Blender's own tool."""
    import subprocess

    import bpy

    root = Path(__file__).resolve().parents[2]
    tool = Path(bpy.utils.system_resource('SCRIPTS')) / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    cmd = [sys.executable, str(tool), "build", "--source-dir", str(root), "--output-dir", str(out)]
    platform = {"linux": "linux-x64", "win32": "windows-x64", "darwin": "macos-arm64"}.get(sys.platform)
    if (root / "wheels").is_dir() and platform:
        cmd += ["--split-platforms"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    zips = sorted(out.glob(f"{PACKAGE}-*.zip"))
    mine = [z for z in zips if platform and platform.replace("-", "_") in z.name] or zips
    if not mine:
        raise RuntimeError(f"the build wrote no zip into {out}")
    return mine[0]


def install(zip_path: str | None) -> int:
    import tempfile

    import bpy

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(zip_path).resolve() if zip_path else _build_from_source(Path(tmp))
        if not path.is_file():
            print(f"error: no such zip: {path}", file=sys.stderr)
            return 2
        bpy.ops.extensions.package_install_files(filepath=str(path), repo=REPO, enable_on_install=True)
    print(f"installed {path.name} into {bpy.utils.user_resource('EXTENSIONS', path=REPO)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["install"]:
        if len(argv) > 2 or (len(argv) == 2 and argv[1].startswith("-")):
            print("usage: aesthetic-edits install [EXTENSION.zip]", file=sys.stderr)
            return 2
        return install(argv[1] if len(argv) == 2 else None)
    import bpy  # noqa: F401 (Blender's own modules, addon_utils among them, come with it)

    if _enable() is None:
        print(f"error: the Aesthetic Edits extension is not installed for this bpy module ({MODULE} not found "
              "in the user extensions); run `aesthetic-edits install [EXTENSION.zip]` first", file=sys.stderr)
        return 2
    return importlib.import_module(MODULE + ".batch.cli").main(argv)


def console() -> None:
    """The entry point: the command's exit code. It ends the process at once once the command is done (reports and
    outputs are written and closed by then): the bpy module's own teardown at exit can hang (seen on 4.5)."""
    import os

    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
