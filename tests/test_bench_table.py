# SPDX-License-Identifier: GPL-3.0-or-later
"""`make bench`'s targets table (bench/targets.py) from figures given here: every row prints, a target met or missed
says so, the floor rows (no target) print '-', and an older commit's figures sit beside (no Blender needed)."""

from __future__ import annotations

from bench import targets


def figures(scale: float = 1.0) -> dict:
    cases = {"keys": 48000, "scale_average": 0.0066, "raw get, set and update": 0.0063,
             "raw read of every array": 0.015, "live amplitude": 0.05 * scale, "live succession": 0.07 * scale,
             "live extent reach": 0.012 * scale, "modal amplitude drag": 0.05 * scale,
             "stack re-edit first": 0.3 * scale, "stack re-edit last": 0.2 * scale, "raw foreach_get co": 0.0017}
    cases.update({f"operator {targets._label(e, p)}": 0.1 * scale for e, p in targets.OPERATOR_EDITS})
    return {"48k": cases}


def test_the_targets_table_says_met_missed_and_no_target():
    memory = {"edit": 3.0e8, "build": 1.3e8, "keys": 2_000_000, "evaluated": 1.3e8}
    lines = targets.table(figures(), figures(2.0), memory, memory)
    row = {line.split(" vs ")[0].strip(): line for line in lines if " vs " in line}
    assert row["48k (48,000 keys): LiveEdit.update extent reach"].split()[-5:] == ["1.82x", "2.0x", "yes", "24.0",
                                                                                 "3.64x"]
    assert " NO " in row["48k (48,000 keys): LiveEdit.update amplitude"]
    floor = row["48k: floor (no target): get, set co and update()"]
    assert floor.split()[-5:-2] == ["0.95x", "-", "-"], floor
    assert "2.27x" in row["48k: floor (no target): read all 11 key arrays"]
    assert all(len(line.split(" vs ")[0]) <= 72 for line in row.values()), "labels fit the case column"
    assert any("peak memory" in line and "2.31x" in line for line in lines)
