"""Packaging: the manifest validates, the zip holds only the extension, and it installs, enables, disables and
uninstalls the way a user does it, with nothing left behind."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import rigs

PKG_ID = "aesthetic_edits"
EXT_MODULE = f"bl_ext.user_default.{PKG_ID}"
REQUIRED = ("blender_manifest.toml", "__init__.py", "aesthetic_edits/", "operators/", "panels/")
FORBIDDEN = ("tests/", "bench/", "demo/", "Makefile", ".ci/", ".venv/", ".venv-", ".git/", "dist/", "build/",
             "requirements", "pyproject.toml", ".gitignore", ".hypothesis/", ".pytest_cache/")
ERROR_TEXT = re.compile(r"error|traceback|exception|warning", re.IGNORECASE)


def test_manifest_validates_with_blenders_validator(ext_tool):
    proc = ext_tool("validate", rigs.REPO_ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Success" in proc.stdout, proc.stdout + proc.stderr


def test_zip_holds_only_the_extension(extension_zip):
    names = zipfile.ZipFile(extension_zip).namelist()
    for required in REQUIRED:
        assert any(n == required or n.startswith(required) for n in names), f"{required} missing from {names}"
    bad = [n for n in names if n.startswith(FORBIDDEN) or "__pycache__" in n or n.endswith((".pyc", ".blend1"))]
    assert not bad, f"not part of the extension: {bad}"


def test_installed_extension_registers_every_class(ext):
    assert ext.__name__ == EXT_MODULE
    classes = rigs.extension_classes(ext)
    unregistered = [cls.__name__ for cls in classes if not cls.is_registered]
    assert not unregistered, f"listed in `classes` but not registered: {unregistered}"


def test_install_disable_uninstall_leaves_nothing(extension_zip, tmp_path):
    # The whole user lifecycle runs in a fresh interpreter with its own BLENDER_USER_RESOURCES: uninstalling in this
    # process would drop bl_ext.user_default.aesthetic_edits from sys.modules and leave the session's `ext` fixture
    # (used by every other Blender test) pointing at a dead module. A subprocess keeps the two fully independent,
    # whatever the test order, and lets us check everything Blender printed.
    user = tmp_path / "blender-user"
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    proc = subprocess.run([sys.executable, __file__, str(extension_zip)], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output
    assert "LIFECYCLE OK" in proc.stdout, output
    noisy = [line for line in output.splitlines() if ERROR_TEXT.search(line)]
    assert not noisy, f"Blender printed errors:\n{output}"
    leftovers = [str(p.relative_to(user)) for p in user.rglob("*") if PKG_ID in p.name]
    assert not leftovers, f"left behind in the user resources: {leftovers}"


def _lifecycle(zip_path: str) -> None:
    """Run in a subprocess (see the test above): install, enable, disable, re-enable, uninstall; assert each step."""
    import importlib

    user = Path(os.environ["BLENDER_USER_RESOURCES"])
    import bpy
    import addon_utils  # only importable once bpy is

    def files():
        return {str(p.relative_to(user)) for p in user.rglob("*") if p.is_file()}

    files_before = files()
    result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    assert result == {"FINISHED"}, result
    repo = next(r for r in bpy.context.preferences.extensions.repos if r.module == "user_default")
    install_dir = Path(repo.directory) / PKG_ID
    assert Path(repo.directory).resolve().is_relative_to(user.resolve()), repo.directory
    assert (install_dir / "blender_manifest.toml").is_file()
    assert addon_utils.check(EXT_MODULE) == (True, True)
    ext = importlib.import_module(EXT_MODULE)
    classes = rigs.extension_classes(ext)
    assert all(cls.is_registered for cls in classes), "not registered after install"

    assert bpy.ops.preferences.addon_disable(module=EXT_MODULE) == {"FINISHED"}
    assert addon_utils.check(EXT_MODULE) == (False, False)
    assert EXT_MODULE not in bpy.context.preferences.addons
    assert not any(cls.is_registered for cls in classes), "still registered after disable"
    assert install_dir.is_dir(), "disabling must not remove the files"

    assert bpy.ops.preferences.addon_enable(module=EXT_MODULE) == {"FINISHED"}
    assert all(cls.is_registered for cls in rigs.extension_classes(sys.modules[EXT_MODULE])), "re-enable failed"

    result = bpy.ops.extensions.package_uninstall(repo_directory=repo.directory, pkg_id=PKG_ID)
    assert result == {"FINISHED"}, result
    assert not install_dir.exists(), "package folder left after uninstall"
    assert addon_utils.check(EXT_MODULE) == (False, False)
    assert EXT_MODULE not in bpy.context.preferences.addons
    assert not any(cls.is_registered for cls in classes), "classes still registered after uninstall"
    stale = [name for name in sys.modules if name == EXT_MODULE or name.startswith(EXT_MODULE + ".")]
    assert not stale, f"modules left in sys.modules: {stale}"
    # Nothing new but Blender's own caches (bundled wheels, user data, ... must all be gone).
    new_files = sorted(f for f in files() - files_before if not f.startswith("extensions/.cache/"))
    assert not new_files, f"files left in BLENDER_USER_RESOURCES: {new_files}"
    print("LIFECYCLE OK")


if __name__ == "__main__":
    _lifecycle(sys.argv[1])
