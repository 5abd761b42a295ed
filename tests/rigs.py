"""Test helpers: the shared mocap takes, BVH import and a real Rigify rig, all done the way a user does it.

Import as `import rigs` (tests/ is on sys.path: pytest's default "prepend" import mode puts the folder of a
rootdir-less conftest there). Nothing here imports bpy at module level: engine-only tests stay Blender-free.
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
# Real mocap beside the clone (never copied into the repo); absent in a user's fresh clone.
MOCAP_DIR = REPO_ROOT.parent / "shared" / "data" / "mocap"
EXT_MODULE = "bl_ext.user_default.aesthetic_edits"


def compat():
    """The installed extension's compatibility module (operators/compat.py): every Blender version difference.

    Tests call it for anything that differs between 4.4, 4.5 and 5.0 instead of checking versions themselves.
    Needs the extension installed (the `ext` fixture, which `scene` uses).
    """
    return importlib.import_module(EXT_MODULE + ".operators.compat")


def mocap_takes() -> list[Path]:
    """Every .bvh take in MOCAP_DIR, sorted by name (empty if the folder is absent)."""
    return sorted(MOCAP_DIR.glob("*.bvh")) if MOCAP_DIR.is_dir() else []


def require_mocap() -> list[Path]:
    """Skip the calling test when the shared mocap data is missing; otherwise return the takes."""
    takes = mocap_takes()
    if not takes:
        pytest.skip(f"shared mocap data not found at {MOCAP_DIR}")
    return takes


def import_bvh(path, rotate_mode: str = "QUATERNION", **options):
    """Import a BVH take with Blender's bundled importer and return the new armature object.

    `path` is a file path or a take's file name in MOCAP_DIR (then the test skips if the data is absent).
    Extra keyword options go to `bpy.ops.import_anim.bvh` (e.g. update_scene_fps=True, use_fps_scale=True);
    by default the importer keeps one key per BVH frame and leaves the scene's fps alone.
    """
    import bpy
    import addon_utils  # only importable once bpy is

    path = Path(path)
    if not path.is_absolute() and not path.exists():
        require_mocap()
        path = MOCAP_DIR / path
    if not path.is_file():
        raise FileNotFoundError(path)
    addon_utils.enable("io_anim_bvh", default_set=True)
    before = set(bpy.data.objects.keys())
    result = bpy.ops.import_anim.bvh(filepath=str(path), rotate_mode=rotate_mode, **options)
    if result != {"FINISHED"}:
        raise RuntimeError(f"BVH import of {path} returned {result}")
    new = [ob for ob in bpy.data.objects if ob.name not in before and ob.type == "ARMATURE"]
    if len(new) != 1:
        raise RuntimeError(f"BVH import of {path} made {len(new)} armatures")
    return new[0]


def make_rigify_rig(keep_metarig: bool = False):
    """Generate a real Rigify rig from the human metarig and return the rig object (active and selected).

    Takes about 5-7 s. The metarig (and its armature data) is deleted unless keep_metarig=True, in which case it
    is kept hidden; the widget meshes of the rig (collection "WGTS_rig", hidden) stay, as in a user's file.
    Rigify must be enabled with default_set=True: its add-on preferences must exist, otherwise generating fails
    with "'RigifyParameters' object has no attribute ...". rigify_generate runs without temp_override (the
    generator asserts on the active object under an override).
    """
    import bpy
    import addon_utils  # only importable once bpy is

    addon_utils.enable("rigify", default_set=True)
    view_layer = bpy.context.view_layer
    if view_layer.objects.active is not None and view_layer.objects.active.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.object.armature_human_metarig_add()
    metarig = view_layer.objects.active
    bpy.ops.pose.rigify_generate()
    rig = metarig.data.rigify_target_rig
    if rig is None or rig.type != "ARMATURE":
        raise RuntimeError("Rigify generated no rig")
    for ob in view_layer.objects:
        ob.select_set(False)
    view_layer.objects.active = rig
    rig.select_set(True)
    if keep_metarig:
        metarig.hide_set(True)
    else:
        data = metarig.data
        bpy.data.objects.remove(metarig)
        bpy.data.armatures.remove(data)
        view_layer.update()  # otherwise iterating view_layer.objects yields None for the removed object
    return rig


def extension_classes(pkg) -> list[type]:
    """Every class in the `classes` tuples of the extension's operators and panels modules (package or module).

    `pkg` is the imported extension package (e.g. the `ext` fixture, bl_ext.user_default.aesthetic_edits).
    """
    found: list[type] = []
    for part in (pkg.operators, pkg.panels):
        modules = [part]
        if hasattr(part, "__path__"):
            prefix = part.__name__ + "."
            modules += [importlib.import_module(info.name) for info in pkgutil.walk_packages(part.__path__, prefix)]
        for module in modules:
            found += [cls for cls in getattr(module, "classes", ()) if cls not in found]
    return found
