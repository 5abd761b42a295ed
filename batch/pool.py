# SPDX-License-Identifier: GPL-3.0-or-later
"""Many shots on one machine: one subprocess per shot, at most `workers` at once, each with its own timeout.

The pool knows nothing of what a shot does: a `ShotJob` is a command line (`argv`), the report file the command
writes, and a timeout. `run_local` returns one report dict per job, in the jobs' order: the one the shot wrote, or,
when the process died, timed out, could not start or wrote no readable report, one made here with the spec's keys
(`ok` false and the reason in `errors`). One shot failing or hanging never stops the others.

Each shot runs in a process group of its own, so a timeout or a cancel ends the whole group (a Blender and anything
it started), and anything a finished shot left running in its group is ended too. Its stdout and stderr go to
`<report>.log`, never to the console. Ctrl-C stops the running shots and raises `BatchCancelled` (a
KeyboardInterrupt) carrying every shot's report, the cancelled ones saying so.

Standard library only: `run_shot` is also what a Dask task runs on a worker (farm_dask.py), shipped there by value.
"""

from __future__ import annotations

import collections
import concurrent.futures
import json
import math
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

REPORT_KEYS = ("shot", "output", "ok", "seconds", "edits", "bones_changed", "keys_changed", "warnings", "errors")
TAIL_LINES = 20  # lines of stderr quoted in the report of a shot that died
GRACE = 3.0  # seconds between SIGTERM and SIGKILL when a shot is ended
POLL = 0.05  # seconds between checks of a running shot's state
PUMP_WAIT = 5.0  # seconds to wait, once a shot has ended, for the end of its stderr
WINDOWS = os.name == "nt"
# A process group (POSIX: a session) of its own per shot: Ctrl-C in the terminal reaches only the pool, which ends
# the shots itself, and ending a shot ends everything it started.
GROUP = {"creationflags": subprocess.CREATE_NEW_PROCESS_GROUP} if WINDOWS else {"start_new_session": True}


@dataclass(frozen=True)
class ShotJob:
    """One shot: the command that runs it, the JSON report it writes, and the seconds it may take (math.inf: no
    limit)."""

    shot: str
    argv: list[str]
    report: str
    timeout: float


class BatchCancelled(KeyboardInterrupt):
    """Raised by run_local / run_dask on Ctrl-C once no shot is left running; `reports` has one per job."""

    def __init__(self, reports: list[dict]):
        super().__init__(f"batch cancelled: {sum(1 for r in reports if r.get('ok'))} of {len(reports)} shots done")
        self.reports = reports


def default_workers() -> int:
    """The cores this process may use (its CPU affinity where the system has one, else os.cpu_count()), >= 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def log_path(report: str) -> str:
    return report + ".log"


def pool_report(job: ShotJob, error: str, seconds: float = 0.0, warnings: Sequence[str] = ()) -> dict:
    """A report made by the pool for a shot that wrote none it could use: ok false, the reason in errors."""
    return {"shot": job.shot, "output": None, "ok": False, "seconds": round(seconds, 3), "edits": [],
            "bones_changed": 0, "keys_changed": 0, "warnings": list(warnings), "errors": [error]}


def check_jobs(jobs: Sequence[ShotJob]) -> list[ShotJob]:
    """The jobs as a list, or ValueError naming the first bad one (before anything runs)."""
    jobs = list(jobs)
    seen: dict[str, str] = {}
    for i, job in enumerate(jobs):
        where = f"job {i} ({getattr(job, 'shot', job)!r})"
        if not isinstance(job, ShotJob):
            raise ValueError(f"{where}: expected a ShotJob, got {type(job).__name__}")
        if not isinstance(job.argv, (list, tuple)) or not job.argv or not all(isinstance(a, str) for a in job.argv):
            raise ValueError(f"{where}: argv must be a non-empty list of strings, got {job.argv!r}")
        if not isinstance(job.report, str) or not job.report:
            raise ValueError(f"{where}: report must be a file path, got {job.report!r}")
        timeout = job.timeout
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or math.isnan(timeout) \
                or timeout <= 0:
            raise ValueError(f"{where}: timeout must be a positive number of seconds (math.inf: no limit), "
                             f"got {timeout!r}")
        key = os.path.normcase(os.path.abspath(job.report))
        if key in seen:
            raise ValueError(f"{where}: its report {job.report!r} is also {seen[key]}'s; each shot needs its own")
        seen[key] = where
    return jobs


def check_workers(workers: int | None) -> int:
    if workers is None:
        return default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a whole number >= 1, got {workers!r}")
    return workers


# -- one shot -----------------------------------------------------------------------------------------------------
def _signal_group(pgid: int, sig: int) -> bool:
    """Send `sig` to a process group; False once the group has no process left."""
    try:
        os.killpg(pgid, sig)
        return True
    except (ProcessLookupError, PermissionError):  # gone, or a member changed its user id: nothing more to do
        return False


def _end_group(proc: subprocess.Popen, grace: float, exited: threading.Event) -> None:
    """End the shot's whole process group: SIGTERM, then SIGKILL after `grace` seconds (or at once if 0); `exited`
    is set once the shot's process has exited. On Windows: taskkill of the process tree."""
    if WINDOWS:
        subprocess.run(["taskkill", "/T", "/F", "/PID", str(proc.pid)], capture_output=True)
    else:
        if grace > 0 and _signal_group(proc.pid, signal.SIGTERM):
            exited.wait(grace)
        _signal_group(proc.pid, signal.SIGKILL)
    proc.wait()


def _end_leftovers(proc: subprocess.Popen) -> None:
    """What a shot that has exited left running in its process group (POSIX; its stderr pipe would stay open)."""
    if not WINDOWS:
        _signal_group(proc.pid, signal.SIGKILL)


def _pump(stream, log, tail: collections.deque) -> None:
    """Copy the shot's stderr into its log as it comes, keeping its last lines."""
    pending = b""
    try:
        for chunk in iter(lambda: stream.read1(65536), b""):
            log.write(chunk)
            log.flush()
            pending += chunk
            *lines, pending = pending.split(b"\n")
            tail.extend(lines)
    except (OSError, ValueError):  # the log was closed: a process that left the shot's group still writes
        pass
    if pending:
        tail.append(pending)


def _tail_text(tail: collections.deque) -> str:
    lines = [line.decode("utf-8", "replace").rstrip() for line in tail]
    return "\n".join(line for line in lines if line.strip())


def _read_report(job: ShotJob) -> tuple[dict | None, str]:
    """(the shot's report, "") or (None, why it cannot be used)."""
    try:
        with open(job.report, "rb") as f:
            report = json.loads(f.read().decode("utf-8"))
    except FileNotFoundError:
        return None, f"wrote no report {job.report}"
    except (OSError, ValueError) as error:
        return None, f"wrote a report that cannot be read ({job.report}: {error})"
    if not isinstance(report, dict):
        return None, f"wrote a report that is not a JSON object ({job.report})"
    missing = [key for key in REPORT_KEYS if key not in report]
    if missing:
        return None, f"wrote a report without {', '.join(missing)} ({job.report})"
    return report, ""


def _exit_words(code: int) -> str:
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"was killed by {name}"
    return f"exited with code {code}"


def run_shot(job: ShotJob, cancelled: Callable[[], bool] = lambda: False, grace: float | None = None) -> dict:
    """Run one shot to its end, its timeout or a cancel (`cancelled()` true, checked every few hundredths of a
    second); its report, or one made here saying why there is none. Never raises for what the shot does."""
    start = time.monotonic()
    grace = GRACE if grace is None else grace
    try:
        os.makedirs(os.path.dirname(os.path.abspath(job.report)), exist_ok=True)
        if os.path.lexists(job.report):  # an earlier run's report must not pass for this run's
            os.remove(job.report)
        # O_APPEND: the shot's stdout and the stderr copied here both land at the end, in the order written.
        log = os.fdopen(os.open(log_path(job.report), os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644), "wb")
    except OSError as error:
        return pool_report(job, f"could not prepare its report and log ({error})")
    tail: collections.deque = collections.deque(maxlen=TAIL_LINES)
    with log:
        if cancelled():
            return pool_report(job, "cancelled before it started")
        try:
            proc = subprocess.Popen(list(job.argv), stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.PIPE,
                                    close_fds=True, **GROUP)
        except OSError as error:
            return pool_report(job, f"could not start {job.argv[0]!r}: {error}")
        pump = threading.Thread(target=_pump, args=(proc.stderr, log, tail), daemon=True)
        pump.start()
        exited = threading.Event()  # set by a thread blocked in wait(): the shot's end is seen at once
        threading.Thread(target=lambda: (proc.wait(), exited.set()), daemon=True).start()
        ended = None  # why the pool ended it, if it did
        try:
            while not exited.wait(POLL):
                if time.monotonic() - start > job.timeout:
                    ended = f"timed out after {job.timeout:g} s"
                elif cancelled():
                    ended = "cancelled (the batch was interrupted)"
                if ended:
                    _end_group(proc, grace if ended.startswith("timed") else min(grace, 1.0), exited)
                    break
        finally:
            if not exited.is_set():  # an exception here (a second Ctrl-C): never leave the shot running
                _end_group(proc, 0, exited)
            _end_leftovers(proc)
            pump.join(PUMP_WAIT)
    report = _outcome(job, ended, proc.returncode, tail, time.monotonic() - start)
    if pump.is_alive():  # a process that left the shot's group (setsid) still holds its stderr open
        report["warnings"] = list(report["warnings"]) + [
            "a process the shot started left its process group and still runs; the pool could not end it"]
    return report


def _outcome(job: ShotJob, ended: str | None, code: int, tail: collections.deque, seconds: float) -> dict:
    """The shot's report, or one made here, once its process has ended (`ended`: why the pool ended it)."""
    report, why_not = _read_report(job)
    if ended:
        if report is not None:
            # The shot did its work (the report comes last) but its process had not exited (Blender's teardown
            # can hang): keep its report, say so.
            report["warnings"] = list(report["warnings"]) + [f"the process had not exited after writing its "
                                                             f"report and was ended: {ended}"]
            return report
        return pool_report(job, ended, seconds)
    if report is not None:
        if code != 0 and report.get("ok"):
            report["ok"] = False
            report["errors"] = list(report["errors"]) + [f"{_exit_words(code)} after writing an ok report"]
        return report
    if code == 0:
        error = f"exited with code 0 but {why_not}"
    else:
        text = _tail_text(tail)
        error = f"{_exit_words(code)}: {text}" if text else f"{_exit_words(code)} (nothing on stderr)"
    return pool_report(job, f"{error} (log: {log_path(job.report)})", seconds)


# -- many shots ---------------------------------------------------------------------------------------------------
def run_local(jobs: Sequence[ShotJob], workers: int | None = None,
              progress: Callable[[dict], object] | None = None) -> list[dict]:
    """Run every job as its own subprocess, at most `workers` at once (default: the cores); one report per job, in
    the jobs' order. `progress(report)` is called in this thread as each shot ends. On Ctrl-C the running shots are
    ended and BatchCancelled is raised with every report; any other exception also ends them first."""
    jobs = check_jobs(jobs)
    workers = min(check_workers(workers), max(1, len(jobs)))
    stop = threading.Event()
    reports: list[dict | None] = [None] * len(jobs)
    executor = concurrent.futures.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="aesthetic-shot")
    futures = {executor.submit(run_shot, job, stop.is_set): i for i, job in enumerate(jobs)}
    try:
        for future in concurrent.futures.as_completed(futures):
            i = futures[future]
            reports[i] = future.result()
            if progress is not None:
                progress(reports[i])
    except BaseException as error:
        stop.set()
        _drain(executor, futures, reports)
        filled = [r if r is not None else pool_report(jobs[i], "cancelled (the batch was interrupted)")
                  for i, r in enumerate(reports)]
        if isinstance(error, KeyboardInterrupt):
            raise BatchCancelled(filled) from None
        raise
    executor.shutdown(wait=True)
    return reports  # type: ignore[return-value]


def _drain(executor, futures, reports) -> None:
    """After a cancel: wait until every started shot has ended (they see `stop` within a poll), keeping the
    reports of those that finished; a further Ctrl-C only makes the wait go on."""
    for future in futures:
        future.cancel()
    while True:
        try:
            executor.shutdown(wait=True, cancel_futures=True)
            break
        except KeyboardInterrupt:
            continue
    for future, i in futures.items():
        if reports[i] is None and future.done() and not future.cancelled():
            reports[i] = future.result()
