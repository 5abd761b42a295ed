# SPDX-License-Identifier: GPL-3.0-or-later
"""batch/pool.py and batch/progress.py with real subprocesses: a stand-in shot program (below, written into a folder
whose path has spaces and non-ASCII letters) that writes a report, fails, hangs, starts children, or records how many
shots run at once. No Blender: the pool knows nothing of what a shot does."""

from __future__ import annotations

import io
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from batch import pool
from batch.pool import REPORT_KEYS, BatchCancelled, ShotJob, run_local
from batch.progress import Progress

ODD = "batch with spaces, ünïcödé é 日本"
STAND_IN_SOURCE = r'''# SPDX-License-Identifier: GPL-3.0-or-later
"""A stand-in for one shot's subprocess in the pool and Dask tests (standard library only, no bpy).

    python shot_stand_in.py MODE REPORT [ARG]

MODE: ok (writes a report; ARG, if given, is a folder where it records its pid), fail (stderr lines, exit 3),
hang (records its pid in ARG, sleeps), stubborn (the same, ignoring SIGTERM), spawn (starts a sleeping child,
records both pids in ARG, sleeps), leave (starts a sleeping child that keeps stderr open, records its pid in ARG,
writes a report, exits 0), escape (the same, but the child starts a session of its own), count (records in folder
ARG how many shots run at the same time), noreport (exits 0), badjson (writes a broken report), kill (kills itself
with SIGKILL), report-then-hang (writes its report, records its pid in ARG, sleeps).
"""

import json
import os
import subprocess
import sys
import time

SLEEPER = [sys.executable, "-c", "import time; time.sleep(600)"]


def write_report(path: str, **extra) -> None:
    report = {"shot": os.path.basename(path), "output": None, "ok": True, "seconds": 0.01, "edits": ["amplitude"],
              "bones_changed": 3, "keys_changed": 42, "warnings": [], "errors": [], "pid": os.getpid()}
    report.update(extra)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(report, f, ensure_ascii=False)
    os.replace(tmp, path)


def record(folder: str, name: str, pid: int) -> None:
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, name), "w") as f:
        f.write(str(pid))


def count(folder: str, report: str) -> None:
    """Mark this shot running and sample how many marks there are (shots running now) until 0.3 s after it first
    sees 2, or 1.5 s; the highest count seen goes into the report. The mark goes before the process exits."""
    running = os.path.join(folder, "running")
    os.makedirs(running, exist_ok=True)
    mark = os.path.join(running, str(os.getpid()))
    open(mark, "w").close()
    most, deadline, until = 0, time.monotonic() + 1.5, None
    while time.monotonic() < (deadline if until is None else min(until, deadline)):
        most = max(most, len(os.listdir(running)))
        if until is None and most >= 2:
            until = time.monotonic() + 0.3
        time.sleep(0.01)
    most = max(most, len(os.listdir(running)))
    write_report(report, most_at_once=most)
    os.remove(mark)


def main() -> int:
    mode, report = sys.argv[1], sys.argv[2]
    arg = sys.argv[3] if len(sys.argv) > 3 else None
    print(f"stdout of {mode} shot é", flush=True)
    print(f"stderr of {mode} shot", file=sys.stderr, flush=True)
    if mode == "ok":
        if arg:
            record(arg, "ok-" + os.path.basename(report), os.getpid())
        write_report(report)
    elif mode == "fail":
        for i in range(30):
            print(f"traceback line {i}", file=sys.stderr)
        print("RuntimeError: the shot broke", file=sys.stderr, flush=True)
        return 3
    elif mode == "hang":
        record(arg, "hang-" + os.path.basename(report), os.getpid())
        time.sleep(600)
    elif mode == "stubborn":
        import signal
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        record(arg, "stubborn", os.getpid())
        time.sleep(600)
    elif mode == "spawn":
        child = subprocess.Popen(SLEEPER)
        record(arg, "child", child.pid)
        record(arg, "parent", os.getpid())
        time.sleep(600)
    elif mode == "leave":
        child = subprocess.Popen(SLEEPER)  # inherits stdout and stderr: the pool's pipe stays open through it
        record(arg, "left", child.pid)
        write_report(report)
    elif mode == "escape":
        child = subprocess.Popen(SLEEPER, start_new_session=True)  # leaves the shot's process group, keeps stderr
        record(arg, "escaped", child.pid)
        write_report(report)
    elif mode == "count":
        count(arg, report)
    elif mode == "noreport":
        pass
    elif mode == "badjson":
        with open(report, "w") as f:
            f.write("{not json")
    elif mode == "kill":
        os.kill(os.getpid(), 9)
    elif mode == "report-then-hang":
        write_report(report)
        record(arg, "hung", os.getpid())
        time.sleep(600)
    else:
        print(f"unknown mode {mode}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
'''


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    path = tmp_path / ODD
    path.mkdir()
    return path


@pytest.fixture
def program(folder: Path) -> Path:
    path = folder / "stand-in shot ü.py"
    path.write_text(STAND_IN_SOURCE, encoding="utf-8")
    return path


def make_job(program: Path, folder: Path, mode: str, name: str, timeout: float = 30.0, arg: Path | None = None
             ) -> ShotJob:
    report = folder / "reports é" / f"{name}.json"
    argv = [sys.executable, str(program), mode, str(report)] + ([str(arg)] if arg is not None else [])
    return ShotJob(shot=str(folder / f"{name}.blend"), argv=argv, report=str(report), timeout=timeout)


def alive(pid: int) -> bool:
    """Whether the process exists and is not a zombie (an orphan's zombie may wait for a reaper)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def dead_soon(pid: int, within: float = 5.0) -> bool:
    deadline = time.monotonic() + within
    while alive(pid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def pid_in(folder: Path, name: str) -> int:
    return int((folder / name).read_text())


# -- reports ------------------------------------------------------------------------------------------------------
def test_each_shots_report_is_read_from_its_own_report_file(program, folder):
    jobs = [make_job(program, folder, "ok", f"shot {i} ß") for i in range(3)]
    reports = run_local(jobs, workers=2)
    assert [r["shot"] for r in reports] == [f"shot {i} ß.json" for i in range(3)]  # in the jobs' order
    for job, report in zip(jobs, reports):
        assert report == json.loads(Path(job.report).read_text(encoding="utf-8"))  # the shot's own, unchanged
        assert report["ok"] is True and report["keys_changed"] == 42


def test_a_failing_shot_reports_its_exit_code_and_last_stderr_lines_and_the_others_complete(program, folder):
    jobs = [make_job(program, folder, "ok", "a"), make_job(program, folder, "fail", "b"),
            make_job(program, folder, "ok", "c")]
    a, b, c = run_local(jobs, workers=1)
    assert a["ok"] and c["ok"]
    assert set(b) == set(REPORT_KEYS)
    assert b["ok"] is False and b["shot"] == jobs[1].shot and b["output"] is None
    [error] = b["errors"]
    assert error.startswith("exited with code 3: ")
    assert "RuntimeError: the shot broke" in error and "traceback line 29" in error
    lines = error.splitlines()
    assert lines[0].endswith("traceback line 11") and "traceback line 10" not in error  # only the last 20 lines
    assert error.endswith(f"(log: {jobs[1].report}.log)")


def test_a_hanging_shot_is_ended_by_its_timeout_and_the_others_complete(program, folder):
    pids = folder / "pids"
    jobs = [make_job(program, folder, "hang", "stuck", timeout=1.0, arg=pids)]
    jobs += [make_job(program, folder, "ok", f"fine {i}", arg=pids) for i in range(4)]
    start = time.monotonic()
    reports = run_local(jobs, workers=2)
    assert time.monotonic() - start < 20
    assert reports[0]["ok"] is False and reports[0]["errors"] == ["timed out after 1 s"]
    assert reports[0]["seconds"] >= 1.0
    assert all(r["ok"] for r in reports[1:])
    assert dead_soon(pid_in(pids, "hang-stuck.json"))


def test_a_shot_that_ignores_sigterm_is_killed_after_the_grace(program, folder, monkeypatch):
    monkeypatch.setattr(pool, "GRACE", 0.5)
    pids = folder / "pids"
    start = time.monotonic()
    [report] = run_local([make_job(program, folder, "stubborn", "stubborn", timeout=1.0, arg=pids)])
    assert report["errors"] == ["timed out after 1 s"]
    assert 1.5 <= time.monotonic() - start < 10  # the timeout, then the grace, then SIGKILL
    assert dead_soon(pid_in(pids, "stubborn"))


def test_a_timeout_ends_the_children_a_shot_started_too(program, folder):
    pids = folder / "pids"
    [report] = run_local([make_job(program, folder, "spawn", "parent", timeout=1.5, arg=pids)])
    assert report["errors"] == ["timed out after 1.5 s"]
    assert dead_soon(pid_in(pids, "parent"))
    assert dead_soon(pid_in(pids, "child"))


def test_a_child_left_running_by_a_finished_shot_is_ended(program, folder):
    pids = folder / "pids"
    start = time.monotonic()
    [report] = run_local([make_job(program, folder, "leave", "leaver", timeout=60, arg=pids)])
    assert time.monotonic() - start < 15  # not held up by the child keeping the stderr pipe open
    assert report["ok"] is True
    assert dead_soon(pid_in(pids, "left"))


def test_a_process_that_left_the_shots_group_is_reported_not_waited_for(program, folder, monkeypatch):
    monkeypatch.setattr(pool, "PUMP_WAIT", 0.5)
    pids = folder / "pids"
    start = time.monotonic()
    [report] = run_local([make_job(program, folder, "escape", "escaper", timeout=60, arg=pids)])
    try:
        assert time.monotonic() - start < 15
        assert report["ok"] is True
        assert report["warnings"] == ["a process the shot started left its process group and still runs; the "
                                      "pool could not end it"]
    finally:
        os.kill(pid_in(pids, "escaped"), signal.SIGKILL)


def test_a_shot_that_wrote_its_report_but_did_not_exit_keeps_its_report_with_a_warning(program, folder):
    pids = folder / "pids"
    [report] = run_local([make_job(program, folder, "report-then-hang", "slow exit", timeout=1.0, arg=pids)])
    assert report["ok"] is True and report["keys_changed"] == 42
    assert report["warnings"] == ["the process had not exited after writing its report and was ended: "
                                  "timed out after 1 s"]
    assert dead_soon(pid_in(pids, "hung"))


def test_shots_without_a_usable_report_get_one_saying_why(program, folder):
    missing = ShotJob(shot="nowhere.blend", argv=[str(folder / "no such blender")],
                      report=str(folder / "reports é" / "missing.json"), timeout=5)
    jobs = [make_job(program, folder, "noreport", "none"), make_job(program, folder, "badjson", "broken"),
            make_job(program, folder, "kill", "killed"), missing]
    none, broken, killed, absent = run_local(jobs, workers=2)
    for report in (none, broken, killed, absent):
        assert set(report) == set(REPORT_KEYS) and report["ok"] is False and len(report["errors"]) == 1
    assert none["errors"][0].startswith(f"exited with code 0 but wrote no report {jobs[0].report}")
    assert broken["errors"][0].startswith("exited with code 0 but wrote a report that cannot be read")
    assert killed["errors"][0].startswith("was killed by SIGKILL: stderr of kill shot")
    assert absent["errors"][0].startswith("could not start ") and "no such blender" in absent["errors"][0]


def test_an_earlier_runs_report_is_not_taken_for_this_runs(program, folder):
    job = make_job(program, folder, "noreport", "again")
    Path(job.report).parent.mkdir(parents=True)
    Path(job.report).write_text(json.dumps({key: None for key in REPORT_KEYS} | {"ok": True}))
    [report] = run_local([job])
    assert report["ok"] is False and "wrote no report" in report["errors"][0]
    assert not Path(job.report).exists()


def test_shot_output_goes_to_its_log_beside_the_report_not_the_console(program, folder, capfd):
    jobs = [make_job(program, folder, "ok", "quiet"), make_job(program, folder, "fail", "loud")]
    run_local(jobs, workers=2)
    out, err = capfd.readouterr()
    assert "stdout of" not in out + err and "stderr of" not in out + err and "traceback" not in out + err
    quiet = Path(jobs[0].report + ".log").read_text(encoding="utf-8")
    assert "stdout of ok shot é" in quiet and "stderr of ok shot" in quiet
    loud = Path(jobs[1].report + ".log").read_text(encoding="utf-8")
    assert "stdout of fail shot" in loud and "RuntimeError: the shot broke" in loud


# -- parallelism --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("workers, shots", [(1, 2), (2, 6)])
def test_at_most_workers_shots_run_at_once(program, folder, workers, shots):
    """Each shot marks itself running with a file and samples how many marks there are while it runs."""
    jobs = [make_job(program, folder, "count", f"count {i}", arg=folder / "marks") for i in range(shots)]
    reports = run_local(jobs, workers=workers)
    assert all(r["ok"] for r in reports)
    most = max(r["most_at_once"] for r in reports)
    assert most == workers  # never more than `workers`, and the pool did run that many together


def test_default_workers_is_the_cores_this_process_may_use():
    expected = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert pool.default_workers() == max(1, expected)


# -- Ctrl-C -------------------------------------------------------------------------------------------------------
def test_ctrl_c_ends_the_running_shots_and_reports_every_other_one_cancelled(program, folder):
    pids = folder / "pids"
    jobs = [make_job(program, folder, "ok", "done first", arg=pids),
            make_job(program, folder, "hang", "hung 1", timeout=120, arg=pids),
            make_job(program, folder, "hang", "hung 2", timeout=120, arg=pids)]
    jobs += [make_job(program, folder, "ok", f"queued {i}", arg=pids) for i in range(2)]

    def press_ctrl_c():  # once both hanging shots run: the signal a terminal sends
        deadline = time.monotonic() + 30
        while not ((pids / "hang-hung 1.json").exists() and (pids / "hang-hung 2.json").exists()):
            if time.monotonic() > deadline:
                break
            time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGINT)

    presser = threading.Thread(target=press_ctrl_c)
    presser.start()
    start = time.monotonic()
    try:
        with pytest.raises(BatchCancelled) as caught:
            run_local(jobs, workers=2)
    finally:
        presser.join()
    assert time.monotonic() - start < 20
    assert isinstance(caught.value, KeyboardInterrupt)
    reports = caught.value.reports
    assert reports[0]["ok"] is True
    for report in reports[1:]:
        assert report["ok"] is False and report["errors"] == ["cancelled (the batch was interrupted)"]
    assert dead_soon(pid_in(pids, "hang-hung 1.json")) and dead_soon(pid_in(pids, "hang-hung 2.json"))
    assert not any(p.name.startswith("ok-queued") for p in pids.iterdir())  # the queued shots never started


def test_an_error_in_the_progress_callable_ends_the_running_shots_before_it_is_raised(program, folder):
    pids = folder / "pids"
    jobs = [make_job(program, folder, "hang", "left hanging", timeout=120, arg=pids),
            make_job(program, folder, "ok", "quick", arg=pids)]

    def broken(report):
        while not (pids / "hang-left hanging.json").exists():
            time.sleep(0.05)
        raise RuntimeError("the display broke")

    start = time.monotonic()
    with pytest.raises(RuntimeError, match="the display broke"):
        run_local(jobs, workers=2, progress=broken)
    assert time.monotonic() - start < 20
    assert dead_soon(pid_in(pids, "hang-left hanging.json"))


def test_an_infinite_timeout_is_no_limit(program, folder):
    [report] = run_local([make_job(program, folder, "ok", "unlimited", timeout=float("inf"))])
    assert report["ok"] is True


def test_no_jobs_is_no_work():
    assert run_local([]) == []


# -- bad input ----------------------------------------------------------------------------------------------------
def test_bad_jobs_are_refused_before_any_shot_runs(program, folder):
    pids = folder / "pids"
    good = make_job(program, folder, "ok", "good", arg=pids)
    bad = {"a report shared by two shots": ([good, good], "each shot needs its own"),
           "no timeout": ([good, ShotJob("x.blend", good.argv, good.report + "2", 0)], "timeout must be"),
           "NaN timeout": ([good, ShotJob("x.blend", good.argv, good.report + "2", float("nan"))], "timeout must"),
           "empty argv": ([good, ShotJob("x.blend", [], good.report + "2", 5)], "argv must be"),
           "argv not strings": ([good, ShotJob("x.blend", ["python", 3], good.report + "2", 5)], "argv must be"),
           "not a job": ([good, ("x.blend", good.argv)], "expected a ShotJob")}
    for what, (jobs, message) in bad.items():
        with pytest.raises(ValueError, match=message):
            run_local(jobs)
    for workers in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="workers must be"):
            run_local([good], workers=workers)
    assert not pids.exists() and not Path(good.report).parent.exists()  # nothing ran, nothing was written


# -- progress -----------------------------------------------------------------------------------------------------
class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def report(ok=True, shot="s.blend", errors=()):
    return {"shot": shot, "ok": ok, "errors": list(errors)}


def test_progress_prints_done_failed_elapsed_and_time_left_as_plain_lines_when_not_a_terminal():
    stream, clock = io.StringIO(), Clock()
    progress = Progress(4, stream=stream, clock=clock)
    assert progress.tty is False  # a StringIO is no terminal
    clock.now += 10
    progress(report())
    clock.now += 10
    progress(report(ok=False, shot="bad shot.blend", errors=["timed out after 5 s\nmore"]))
    progress.close()
    assert stream.getvalue().splitlines() == [
        "shots 1/4 done, 0 failed, 0:10 elapsed, about 0:30 left",
        "FAILED bad shot.blend: timed out after 5 s",
        "shots 2/4 done, 1 failed, 0:20 elapsed, about 0:20 left"]
    assert Progress(3, stream=io.StringIO(), clock=clock).line() == \
        "shots 0/3 done, 0 failed, 0:00 elapsed, time left unknown"


def test_progress_rewrites_one_line_on_a_terminal():
    stream, clock = io.StringIO(), Clock()
    progress = Progress(3, stream=stream, tty=True, clock=clock)
    for _ in range(3):
        clock.now += 1250
        progress(report())
    progress.close()
    text = stream.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n")  # one line, ended when the batch is over
    assert text.count("\r\x1b[K") == 3
    assert text.rstrip("\n").rsplit("\r\x1b[K", 1)[1] == "shots 3/3 done, 0 failed, 1:02:30 elapsed, about 0:00 left"


def test_the_pool_calls_progress_once_per_shot_in_the_callers_thread(program, folder):
    seen = []
    jobs = [make_job(program, folder, "ok", "p1"), make_job(program, folder, "fail", "p2")]
    stream = io.StringIO()
    progress = Progress(len(jobs), stream=stream)

    def record(report):
        seen.append((report["shot"], threading.current_thread() is threading.main_thread()))
        progress(report)

    run_local(jobs, workers=2, progress=record)
    assert sorted(seen) == sorted([("p1.json", True), (jobs[1].shot, True)])
    assert "shots 2/2 done, 1 failed" in stream.getvalue()


def test_the_batch_bench_times_one_worker_beside_the_pool_and_the_process_start():
    from bench import batch as bench_batch

    lines = bench_batch.bench_batch(bench_batch.stand_in_jobs, 2, noop_argv=lambda: [sys.executable, "-c", "pass"],
                                    workers=2, start_reps=1, progress=lambda message: None)
    text = "\n".join(lines)
    assert "1 worker " in text and "2 workers (pool)" in text and "throughput ratio pool / 1 worker" in text
    assert "WARNING" not in text  # every stand-in shot reported ok
    assert "the shot command's start" in text and "through the pool" in text
