# SPDX-License-Identifier: GPL-3.0-or-later
"""Many shots on a Dask cluster: one task per shot, each running the shot's subprocess on a worker, exactly as the
local pool does (pool.run_shot: its timeout, its process group, its log beside the report).

The task reads the shot's report on the worker and returns it, so the caller gets every report even when the
workers are other machines (the report and log files stay where the worker wrote them). The task's code is shipped
to the workers by value: a worker needs Python and `distributed`, not this package. Each worker thread runs one
shot at a time, so start the workers with `--nthreads 1` (one Blender per core or per GPU, as you see fit).

Cancelling a Dask future does not stop a task that is already running (dask/distributed issue 2617). So each shot
has its own timeout inside its task, and on Ctrl-C the caller sets a Dask `Event` that every running task checks
every few seconds: it then ends its shot's process group and returns a report saying it was cancelled.

`distributed` is imported only when run_dask is called; without it, a RuntimeError says how to install it.
"""

from __future__ import annotations

import pickle
import sys
import time
import uuid
from types import SimpleNamespace
from collections.abc import Callable, Sequence

from .pool import BatchCancelled, ShotJob, check_jobs, pool_report, run_shot

CONNECT_TIMEOUT = 30.0  # seconds to reach the scheduler
CANCEL_POLL = 2.0  # seconds between a running task's checks of the cancel event
CANCEL_WAIT = 15.0  # seconds to wait, after Ctrl-C, for the running tasks to end their shots and report


def _import_distributed():
    try:
        import distributed
    except ImportError as error:
        raise RuntimeError(f"--dask needs the 'distributed' package ({error}). Install it in the Python that runs "
                           "this command with `pip install dask distributed`, the same versions as the cluster's "
                           "scheduler and workers.") from None
    return distributed


def shot_task(shot: str, argv: list[str], report: str, timeout: float, cancel_event: str | None, poll: float
              ) -> dict:
    """What runs on a worker: the shot's subprocess, with its timeout; its report dict (read here, on the worker).
    `cancel_event` names a distributed.Event the caller sets on Ctrl-C (checked every `poll` seconds)."""
    # A plain namespace, not a ShotJob: a class shipped by value comes back as the original class where this
    # package is importable (an in-process scheduler) and would then be sent on to the worker by reference.
    job = SimpleNamespace(shot=shot, argv=list(argv), report=report, timeout=timeout)
    if cancel_event is None:
        return run_shot(job)
    from distributed import Event

    event = Event(cancel_event)
    state = {"next": 0.0, "set": False}

    def cancelled() -> bool:
        now = time.monotonic()
        if not state["set"] and now >= state["next"]:
            state["next"] = now + poll
            try:
                state["set"] = bool(event.is_set())
            except Exception:  # the scheduler is out of reach: the shot's own timeout still ends it
                state["set"] = False
        return state["set"]

    return run_shot(job, cancelled)


class _ByValue:
    """A function that pickles as its own code (cloudpickle, its modules by value): a worker unpickles it with
    `pickle.loads` alone, without importing this package (which may not be installed there, or be installed under
    Blender's extension name)."""

    def __init__(self, fn: Callable, modules: Sequence[str]):
        import cloudpickle  # a dependency of distributed

        registered = []
        try:
            for name in modules:
                module = sys.modules[name]
                if module.__name__ not in cloudpickle.list_registry_pickle_by_value():
                    cloudpickle.register_pickle_by_value(module)
                    registered.append(module)
            self.payload = cloudpickle.dumps(fn, protocol=pickle.DEFAULT_PROTOCOL)
        finally:
            for module in registered:
                cloudpickle.unregister_pickle_by_value(module)
        self.fn = fn
        self.__name__ = fn.__name__

    def __call__(self, *args, **kwargs):
        return self.fn(*args, **kwargs)

    def __reduce__(self):
        return pickle.loads, (self.payload,)


def _task_key(i: int, job: ShotJob, run: str) -> str:
    stem = job.shot.replace("\\", "/").rsplit("/", 1)[-1]
    return f"aesthetic-edits-shot-{run}-{i}-{stem}"


def run_dask(jobs: Sequence[ShotJob], address, progress: Callable[[dict], object] | None = None, *,
             connect_timeout: float = CONNECT_TIMEOUT, cancel_poll: float = CANCEL_POLL) -> list[dict]:
    """Submit one task per job to the Dask scheduler at `address` (or an existing distributed.Client), gather the
    reports as the tasks finish (`progress(report)` for each, in this thread), in the jobs' order. A task that
    fails in Dask itself (a worker lost too often) gets a report saying so. On Ctrl-C the running shots are ended
    and BatchCancelled is raised with every report."""
    jobs = check_jobs(jobs)
    distributed = _import_distributed()
    if not jobs:
        return []
    own_client = not isinstance(address, distributed.Client)
    if own_client:
        try:
            client = distributed.Client(address, timeout=connect_timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as error:
            raise RuntimeError(f"could not reach the Dask scheduler at {address!r}: {error}") from None
    else:
        client = address
    run = uuid.uuid4().hex[:12]
    event = distributed.Event(f"aesthetic-edits-cancel-{run}", client=client)
    reports: list[dict | None] = [None] * len(jobs)
    futures: dict = {}
    try:
        task = _ByValue(shot_task, [shot_task.__module__, run_shot.__module__])
        try:
            for i, job in enumerate(jobs):
                futures[client.submit(task, job.shot, list(job.argv), job.report, float(job.timeout), event.name,
                                      cancel_poll, key=_task_key(i, job, run), pure=False, retries=0)] = i
            for future in distributed.as_completed(list(futures), loop=client.loop):
                i = futures[future]
                reports[i] = _result(future, jobs[i])
                if progress is not None:
                    progress(reports[i])
        except KeyboardInterrupt:
            _cancel(distributed, client, event, futures, jobs, reports, cancel_poll)
            raise BatchCancelled(reports) from None  # type: ignore[arg-type]
        except BaseException:
            _cancel(distributed, client, event, futures, jobs, reports, cancel_poll)
            raise
    finally:
        try:
            event.clear()
        except Exception:
            pass
        if own_client:
            client.close()
    return reports  # type: ignore[return-value]


def _result(future, job: ShotJob) -> dict:
    try:
        report = future.result()
    except Exception as error:  # KilledWorker, a cancelled future, a lost scheduler
        return pool_report(job, f"the Dask task failed: {type(error).__name__}: {error}")
    if not isinstance(report, dict):
        return pool_report(job, f"the Dask task returned {type(report).__name__}, not a report")
    return report


def _cancel(distributed, client, event, futures, jobs, reports, poll: float) -> None:
    """Ctrl-C: tell the running tasks to end their shots (and the queued ones not to start them), wait for their
    reports a little, cancel what is left, and give every shot without a report one that says it was cancelled."""
    try:
        event.set()
        pending = [f for f, i in futures.items() if reports[i] is None]
        for _ in distributed.as_completed(pending, loop=client.loop, timeout=poll + CANCEL_WAIT):
            pass
    except (KeyboardInterrupt, Exception):  # a second Ctrl-C, the wait's timeout, a lost scheduler: go on
        pass
    for future, i in futures.items():
        if reports[i] is None and future.done():
            reports[i] = _result(future, jobs[i])
    try:
        client.cancel([f for f in futures if not f.done()])
    except Exception:
        pass
    for i, report in enumerate(reports):
        if report is None:
            reports[i] = pool_report(jobs[i], "cancelled (the batch was interrupted)")
