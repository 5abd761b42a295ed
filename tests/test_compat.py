# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender 4.4, 4.5 LTS and 5.0 alike: the compatibility module (operators/compat.py) on the running Blender, the
operators' fallback selection that goes through it, and the promise that the manifest's minimum is what is tested.

The Blender tests run on every tested release (`make test` on 5.0, `make test-compat` on 4.5 and 4.4).
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest

import rigs

# API spellings that differ between the tested releases: only operators/compat.py may use them.
VERSION_DEPENDENT = {
    "a version check": re.compile(r"\bapp\.version\b(?!_string)"),
    "5.0's animdata_get_channelbag_for_assigned_slot": re.compile(r"animdata_get_channelbag_for_assigned_slot"),
    "5.0's fcurves.new(..., group_name=...)": re.compile(r"fcurves\.new\([^)]*group_name"),
    "4.x's Bone.select": re.compile(r"\.bone\.select\b"),
    # A pose bone's own select flag (5.0 only), in the names the code gives pose bones.
    "5.0's PoseBone.select": re.compile(r"\b(pb|pose_bone|pbone)\.select\b(?!_)"),
}


@pytest.fixture
def bu(scene):
    import blendutil

    return blendutil


def _keyed(bu):
    obj = bu.make_rig("Rig")
    bu.new_action(obj, "Wave")
    frames = np.array([1, 12, 24], float)
    for bone in ("hips", "upper_arm.L", "upper_arm.R"):  # QUATERNION in CHAIN_RIG
        bu.key_bone(obj, bone, frames, [[1, 0, 0, 0], [0.92388, 0.38268, 0, 0], [0.96593, 0, 0.25882, 0]])
    bu.key_bone(obj, "spine", frames, np.radians([[0, 0, 0], [20, 5, 0], [-10, 0, 5]]))
    return obj


def test_only_selected_without_a_context_selection_reads_the_bones_selection(ext, bu, blender):
    """A script that overrides only the object: the operator falls back to the bones' own selection flags."""
    compat = bu.compat
    obj = _keyed(bu)
    for pb in obj.pose.bones:
        compat.select_pose_bone(pb, pb.name in ("hips", "spine"))
    assert [pb.name for pb in obj.pose.bones if compat.pose_bone_selected(pb)] == ["hips", "spine"]
    action = obj.animation_data.action
    before = bu.snapshot(action)
    blender.context.view_layer.objects.active = obj
    with blender.context.temp_override(object=obj, active_object=obj):
        assert blender.context.selected_pose_bones is None  # so the fallback is what runs
        assert blender.ops.aesthetic.amplitude(factor=1.5, only_selected=True) == {"FINISHED"}
    after = bu.snapshot(action)
    changed = {k[1].split('"')[1] for k in before if isinstance(k, tuple) and bu.differences({k: before[k]},
                                                                                            {k: after[k]})}
    assert changed == {"hips", "spine"}


def test_new_fcurve_puts_curves_in_named_groups(ext, bu, blender):
    compat = bu.compat
    obj = bu.make_rig("Rig")
    bu.new_action(obj, "Act")
    cb = compat.assigned_channelbag(obj.animation_data)
    path = 'pose.bones["hips"].location'
    grouped = [compat.new_fcurve(cb, path, i, "hips") for i in range(3)]
    loose = compat.new_fcurve(cb, 'pose.bones["spine"].location', 0)
    assert [fc.array_index for fc in grouped] == [0, 1, 2] and all(fc.data_path == path for fc in grouped)
    assert [g.name for g in cb.groups] == ["hips"]
    assert [(fc.data_path, fc.array_index) for fc in cb.groups["hips"].channels] == [(path, i) for i in range(3)]
    assert loose.group is None
    with pytest.raises(RuntimeError, match="already exists"):
        compat.new_fcurve(cb, path, 1, "hips")
    assert len(cb.fcurves) == 4


def test_assigned_channelbag_follows_the_assigned_slot(ext, bu, blender):
    compat = bu.compat
    obj = bu.make_rig("Rig")
    act = bu.new_action(obj, "Act")
    other = act.slots.new(id_type='OBJECT', name="Other")
    bag = act.layers[0].strips[0].channelbag(other, ensure=True)
    compat.new_fcurve(bag, "location", 2)
    ad = obj.animation_data
    assert compat.assigned_channelbag(ad) == act.layers[0].strips[0].channelbag(act.slots[0])
    ad.action_slot = other
    found = compat.assigned_channelbag(ad)
    assert [(fc.data_path, fc.array_index) for fc in found.fcurves] == [("location", 2)]
    ad.action = None
    assert compat.assigned_channelbag(ad) is None
    assert compat.assigned_channelbag(None) is None


def test_compat_module_describes_the_running_blender(ext, blender):
    compat = rigs.compat()
    assert compat.VERSION == blender.app.version
    assert compat.VERSION_STRING == blender.app.version_string
    assert compat.__name__ == f"{rigs.EXT_MODULE}.operators.compat"  # the shipped module, not a copy


@pytest.mark.slow
def test_a_test_run_with_a_rigify_rig_ends_with_its_status(blender):
    """bpy 4.5.17 deadlocks at interpreter exit once Rigify has generated a rig; the suite must end all the same."""
    test = "tests/test_mapping.py::test_rigify_rig_with_keyed_controls_roundtrips"
    try:
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", test],
                              cwd=rigs.REPO_ROOT, capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired as hung:
        pytest.fail(f"the test run did not end: {hung.stdout}")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 passed" in proc.stdout


def test_no_version_dependent_api_outside_the_compat_module():
    compat_file = rigs.REPO_ROOT / "operators" / "compat.py"
    ours = ("aesthetic_edits", "operators", "panels", "demo", "bench", "sim", "tests")
    files = [p for part in ours for p in (rigs.REPO_ROOT / part).rglob("*.py")] + [rigs.REPO_ROOT / "__init__.py"]
    found = []
    for path in files:
        if path == compat_file or path == rigs.REPO_ROOT / "tests" / "test_compat.py":
            continue
        text = path.read_text()
        found += [f"{path.relative_to(rigs.REPO_ROOT)}: {what}" for what, pattern in VERSION_DEPENDENT.items()
                  if pattern.search(text)]
    assert not found, "call operators/compat.py instead:\n" + "\n".join(found)


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in text.split("."))


def test_manifest_minimum_is_the_oldest_tested_blender_and_readme_names_them():
    manifest = tomllib.loads((rigs.REPO_ROOT / "blender_manifest.toml").read_text())
    tested = {}
    for req in sorted(rigs.REPO_ROOT.glob("requirements*.txt")):
        pins = re.findall(r"^bpy==([\d.]+)\s*$", req.read_text(), re.MULTILINE)
        assert len(pins) == 1, f"{req.name} must pin bpy exactly once"
        tested[req.name] = pins[0]
    assert {"requirements.txt", "requirements-4.5.txt", "requirements-4.4.txt"} <= set(tested)
    oldest = min(tested.values(), key=_version)
    assert _version(manifest["blender_version_min"]) == _version(oldest), (manifest["blender_version_min"], tested)
    readme = (rigs.REPO_ROOT / "README.md").read_text()
    missing = [v for v in tested.values() if v not in readme]
    assert not missing, f"README.md does not name the tested Blender versions {missing}"
