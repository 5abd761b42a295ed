# SPDX-License-Identifier: GPL-3.0-or-later
"""Demo section 5: the batch command on two shots saved here (the bow and the twist), one process per shot, with
an edit script in the presets' format; what the reports say."""

from __future__ import annotations

import json
import shutil

STYLE = """version = 1
description = "the demo's style: larger, with the joints following one another"

[[edit]]
type = "amplitude"
factor = 1.3

[[edit]]
type = "succession"
offset = 0.08
"""


def section(ext, bpy, out, step, summary, problems) -> None:
    from . import character

    folder = out / "batch"
    shutil.rmtree(folder, ignore_errors=True)
    shots = []
    for name, make in (("bow", character.make_bow), ("twist", character.make_twist)):
        bpy.ops.wm.read_homefile(use_empty=True)
        make(character.build_default_character())
        path = folder / "shots" / f"{name}.blend"
        path.parent.mkdir(parents=True, exist_ok=True)
        bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
        shots.append(path)
    script = folder / "style.toml"
    script.write_text(STYLE, encoding="utf-8")
    edited = folder / "edited"
    command = ["apply", "--script", str(script), "--output", str(edited), *map(str, shots)]
    step("aesthetic-edits " + " ".join(a if " " not in a else repr(a) for a in command))
    code = ext.batch.main(command)
    summary_file = edited / "reports" / "summary.json"
    if code != 0 or not summary_file.is_file():
        problems.append(f"batch: the command exited {code}; see {edited / 'reports'}")
        return
    data = json.loads(summary_file.read_text(encoding="utf-8"))
    for report in data["reports"]:
        print(f"  {report['shot']}: {report['keys_changed']} keys on {report['bones_changed']} bones in "
              f"{report['seconds']:.1f} s -> {report['output']}")
    summary.append(f"Batch: {data['succeeded']} of {data['shots']} shots edited by one script, one process each "
                   f"(reports in {summary_file.relative_to(out.parent)})")
