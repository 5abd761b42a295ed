# SPDX-License-Identifier: GPL-3.0-or-later
"""Bench section: batch throughput (issue 12), N shots through the local pool with 1 worker and with one per core,
side by side in one run (their ratio beside the ideal, min(cores, N)), and the per-shot cost of starting a process.

`bench_batch(make_jobs, n_shots, noop_argv=...)` takes the shots as a factory, `make_jobs(n, folder) -> [ShotJob]`
(reports written under `folder`, a fresh one per run), so `make bench` plugs in the real `aesthetic-edits shot`
command; `noop_argv() -> argv` is a process that does nothing but start (for the real command: the same
interpreter importing bpy and the extension, and exiting). The process start is timed with subprocess.run alone and
through the pool's run_shot (its log, its stderr pipe, its process group), so the pool's own share shows.

`python -m bench.batch [N]` runs it standalone with a stand-in shot (a Python process that computes for about
0.3 s and writes a report) and, where bpy is installed, also times a process that starts and imports bpy.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from batch import pool

STAND_IN = r"""
import json, sys, time
end = time.process_time() + 0.3
while time.process_time() < end:
    sum(i * i for i in range(1000))
report = {"shot": sys.argv[1], "output": None, "ok": True, "seconds": 0.3, "edits": [], "bones_changed": 0,
          "keys_changed": 0, "warnings": [], "errors": []}
with open(sys.argv[2], "w") as f:
    json.dump(report, f)
"""


def stand_in_jobs(n: int, folder: Path) -> list[pool.ShotJob]:
    """n stand-in shots (about 0.3 s of CPU each) reporting into `folder`."""
    return [pool.ShotJob(f"shot{i}.blend", [sys.executable, "-c", STAND_IN, f"shot{i}.blend",
                                            str(folder / f"shot{i}.json")], str(folder / f"shot{i}.json"), 120.0)
            for i in range(n)]


def _timed_batch(make_jobs, n: int, workers: int, root: Path, tag: str) -> tuple[float, int]:
    folder = root / tag
    folder.mkdir()
    jobs = make_jobs(n, folder)
    start = time.perf_counter()
    reports = pool.run_local(jobs, workers=workers)
    return time.perf_counter() - start, sum(1 for r in reports if not r.get("ok"))


def start_costs(noop_argv: Callable[[], list[str]], reps: int, root: Path) -> tuple[float, float]:
    """Median seconds to run a process that only starts: with subprocess.run, and through pool.run_shot."""
    plain, pooled = [], []
    for i in range(reps):  # interleaved, so a busy machine slows both alike
        argv = noop_argv()
        start = time.perf_counter()
        subprocess.run(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        plain.append(time.perf_counter() - start)
        job = pool.ShotJob("noop", argv, str(root / f"noop{i}.json"), 120.0)
        start = time.perf_counter()
        pool.run_shot(job)  # writes no report: only the time counts here
        pooled.append(time.perf_counter() - start)
    return statistics.median(plain), statistics.median(pooled)


def bench_batch(make_jobs: Callable[[int, Path], list[pool.ShotJob]], n_shots: int,
                noop_argv: Callable[[], list[str]] | None = None, workers: int | None = None, start_reps: int = 7,
                extra_noops: dict[str, Callable[[], list[str]]] | None = None,
                progress: Callable[[str], object] = print) -> list[str]:
    """The section's lines: throughput of `n_shots` with 1 worker and with `workers` (default: the cores), and the
    median cost of starting each `noop_argv` process (plus any `extra_noops`, by label)."""
    workers = pool.check_workers(workers)
    root = Path(tempfile.mkdtemp(prefix="aesthetic-edits-bench-batch-"))
    progress(f"batch: {n_shots} shots with {workers} workers")
    parallel, parallel_failed = _timed_batch(make_jobs, n_shots, workers, root, "pool")
    progress(f"batch: {n_shots} shots with 1 worker")
    serial, serial_failed = _timed_batch(make_jobs, n_shots, 1, root, "serial")
    ideal = min(workers, n_shots)
    lines = [f"Batch (issue 12): {n_shots} shots through the local pool, 1 worker vs {workers} (one per core), "
             "one process per shot; wall seconds",
             f"  {'case':<26}{'seconds':>9}{'shots/s':>9}{'failed':>8}",
             f"  {'1 worker':<26}{serial:9.2f}{n_shots / serial:9.2f}{serial_failed:>8}",
             f"  {f'{workers} workers (pool)':<26}{parallel:9.2f}{n_shots / parallel:9.2f}{parallel_failed:>8}",
             f"  throughput ratio pool / 1 worker: {serial / parallel:.2f}x (ideal {ideal}x on {workers} cores)"]
    if serial_failed or parallel_failed:
        lines.append("  WARNING: some shots failed; their reports and logs are in " + str(root))
    noops = dict(extra_noops or {})
    if noop_argv is not None:
        noops = {"the shot command's start": noop_argv, **noops}
    if noops:
        lines.append(f"  per-shot cost of starting a process that does nothing (median of {start_reps}):")
        for label, argv in noops.items():
            progress(f"batch: starting '{label}' {start_reps} times")
            plain, pooled = start_costs(argv, start_reps, root)
            lines.append(f"    {label:<34} {plain * 1000:7.1f} ms  through the pool {pooled * 1000:7.1f} ms "
                         f"(pool's share {(pooled - plain) * 1000:+.1f} ms)")
    return lines


def main(argv: list[str]) -> int:
    n = int(argv[0]) if argv else 8
    noops = {"python -c pass": lambda: [sys.executable, "-c", "pass"]}
    try:
        import importlib.util

        if importlib.util.find_spec("bpy") is not None:
            noops["python -c 'import bpy'"] = lambda: [sys.executable, "-c", "import bpy"]
    except (ImportError, ValueError):
        pass
    print("\n".join(bench_batch(stand_in_jobs, n, extra_noops=noops, progress=lambda m: print(m, file=sys.stderr))))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
