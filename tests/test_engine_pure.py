"""The engine (`aesthetic_edits`) is pure Python + numpy: every module imports with Blender made unimportable."""

from __future__ import annotations

import subprocess
import sys

import rigs

BLENDER_MODULES = ("bpy", "mathutils", "bpy_extras", "bmesh", "gpu", "addon_utils")

SCRIPT = f"""
import importlib, pkgutil, sys
sys.path.insert(0, {str(rigs.REPO_ROOT)!r})
for name in {BLENDER_MODULES!r}:
    sys.modules[name] = None  # `import name` now raises ImportError
import aesthetic_edits

def fail(name):
    raise  # walk_packages calls this inside the failed import's except block; the default swallows ImportError

names = ["aesthetic_edits"]
for info in pkgutil.walk_packages(aesthetic_edits.__path__, "aesthetic_edits.", onerror=fail):
    importlib.import_module(info.name)
    names.append(info.name)
leaked = [n for n in {BLENDER_MODULES!r} if sys.modules.get(n) is not None]
assert not leaked, leaked
print("\\n".join(names))
"""


def test_engine_imports_without_blender():
    proc = subprocess.run([sys.executable, "-I", "-c", SCRIPT], cwd=rigs.REPO_ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    modules = proc.stdout.split()
    assert len(modules) > 1, f"no engine modules found under aesthetic_edits: {modules}"
