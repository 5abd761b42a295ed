# SPDX-License-Identifier: GPL-3.0-or-later
"""The engine before and after a change, key for key: every edit on every shared take (quaternion and Euler) and on
a real Rigify rig, run with the extension built from two sources, one after the other in child processes.

    .venv/bin/python -m bench.compare OLD_SOURCE [NEW_SOURCE]

Prints, per take and edit, the largest difference in any key's value or handle (keys are float32: 1e-6 is the
bar) and whether the key counts agree. Used before the per-joint path of an edit is replaced (issue 9).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
EDITS = (("amplitude", dict(factor=1.5)), ("amplitude", dict(factor=0.6)), ("succession", dict(offset=0.08)),
         ("extent", dict(method='SHOULDER', factor=0.7)), ("extent", dict(method='REACH', factor=1.2)),
         ("tension", dict(value=0.8)))


def _keys(obj) -> np.ndarray:
    cb = obj.animation_data.action.layers[0].strips[0].channelbag(obj.animation_data.action_slot)
    out = []
    for fc in sorted(cb.fcurves, key=lambda f: (f.data_path, f.array_index)):
        kp = fc.keyframe_points
        for name in ("co", "handle_left", "handle_right"):
            buf = np.empty(2 * len(kp), dtype=np.float32)
            kp.foreach_get(name, buf)
            out.append(buf)
    return np.concatenate(out) if out else np.zeros(0, np.float32)


def child(source: Path, out: Path) -> None:
    sys.path.insert(0, str(REPO / "tests"))
    from demo import session

    bpy, ext = session.start(source)
    import rigs
    from bench import rig, targets

    shots = [(p.stem, mode) for p in rigs.mocap_takes() for mode in ("QUATERNION", "NATIVE")] + [("rigify", None)]
    result = {}
    for name, mode in shots:
        for edit, props in EDITS:
            bpy.ops.wm.read_homefile(use_empty=True)
            if name == "rigify":
                import blendutil as bu
                from test_edits_blender import RIGIFY_FRAMES, RIGIFY_POSES, key_controls

                obj = rigs.make_rigify_rig()
                bu.new_action(obj, "Gesture")
                key_controls(bu, obj, RIGIFY_POSES, RIGIFY_FRAMES)
            else:
                obj = rigs.import_bvh(rigs.MOCAP_DIR / f"{name}.bvh", rotate_mode=mode)
            try:
                targets._operator(bpy, obj, edit, props)
                result[f"{name} {mode} {edit} {props}"] = _keys(obj)
            except RuntimeError as error:
                result[f"{name} {mode} {edit} {props}"] = str(error)
    np.savez(out, **{k: v for k, v in result.items() if not isinstance(v, str)})
    print("ERRORS " + json.dumps({k: v for k, v in result.items() if isinstance(v, str)}))


def main() -> None:
    old = Path(sys.argv[1]).resolve()
    new = Path(sys.argv[2]).resolve() if len(sys.argv) > 2 else REPO
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for source in (old, new):
            out = Path(tmp) / f"{len(files)}.npz"
            subprocess.run([sys.executable, "-m", "bench.compare", "--child", str(source), str(out)], cwd=REPO,
                           check=True)
            files.append(np.load(out))
        a, b = files
        worst = 0.0
        for key in sorted(set(a.files) | set(b.files)):
            if key not in a.files or key not in b.files:
                print(f"{key}: only in {'new' if key in b.files else 'old'}")
                continue
            if a[key].shape != b[key].shape:
                print(f"{key}: key counts differ ({a[key].size // 6} vs {b[key].size // 6})")
                continue
            d = float(np.max(np.abs(a[key].astype(np.float64) - b[key]))) if a[key].size else 0.0
            worst = max(worst, d)
            print(f"{key}: largest difference {d:.3g}")
        print(f"largest difference over all: {worst:.3g}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        main()
