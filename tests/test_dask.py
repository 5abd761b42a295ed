# SPDX-License-Identifier: GPL-3.0-or-later
"""batch/farm_dask.py on a real Dask cluster: a LocalCluster on loopback (two worker processes, one thread each, no
dashboard) started here and closed in a finally, running the same stand-in shot program as test_pool.py.

Skipped, saying so, where `distributed` is not installed; the message for a missing `distributed` is tested
everywhere."""

from __future__ import annotations

import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

from batch import farm_dask
from batch.pool import REPORT_KEYS, BatchCancelled
from test_pool import dead_soon, folder, make_job, pid_in, program  # noqa: F401  (fixtures)


def test_without_distributed_run_dask_says_how_to_install_it(program, folder, monkeypatch):  # noqa: F811
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` now fails as if not installed
    pids = folder / "pids"
    with pytest.raises(RuntimeError, match=r"--dask needs the 'distributed' package .*pip install dask distributed"):
        farm_dask.run_dask([make_job(program, folder, "ok", "a", arg=pids)], "tcp://127.0.0.1:8786")
    assert not pids.exists()  # nothing ran


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed", reason="dask distributed is not installed in this venv")
    cluster = distributed.LocalCluster(host="127.0.0.1", dashboard_address=None, processes=True, n_workers=2,
                                       threads_per_worker=1)
    try:
        yield cluster
    finally:
        cluster.close()


def test_each_shot_runs_as_a_dask_task_and_its_report_comes_back(cluster, program, folder):  # noqa: F811
    pids = folder / "pids"
    jobs = [make_job(program, folder, "ok", "first ü", arg=pids), make_job(program, folder, "fail", "broken"),
            make_job(program, folder, "hang", "stuck", timeout=1.0, arg=pids),
            make_job(program, folder, "ok", "second", arg=pids)]
    seen = []
    reports = farm_dask.run_dask(jobs, cluster.scheduler_address, progress=lambda r: seen.append(r["shot"]))
    first, broken, stuck, second = reports
    assert first["ok"] and second["ok"] and first["shot"] == "first ü.json"
    assert first["pid"] == pid_in(pids, "ok-first ü.json")  # the report the shot wrote, read on the worker
    assert set(broken) == set(REPORT_KEYS) and broken["ok"] is False
    assert broken["errors"][0].startswith("exited with code 3: ") and "the shot broke" in broken["errors"][0]
    assert stuck["errors"] == ["timed out after 1 s"]
    assert dead_soon(pid_in(pids, "hang-stuck.json"))
    assert sorted(seen) == sorted(r["shot"] for r in reports)  # progress once per shot
    assert Path(jobs[1].report + ".log").is_file()  # the log beside the report, written by the worker


def _block_batch_imports() -> None:
    """On a worker: make `import batch` fail, as on a farm machine where this package is not installed."""
    import importlib.abc

    class Refuse(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name == "batch" or name.startswith("batch."):
                raise ImportError(f"{name} is not installed on this worker")
            return None

    for name in [n for n in sys.modules if n == "batch" or n.startswith("batch.")]:
        del sys.modules[name]
    sys.meta_path.insert(0, Refuse())


def _batch_importable() -> bool:
    try:
        import batch.pool  # noqa: F401
    except ImportError:
        return False
    return True


# A second cluster while the module's is up: its scheduler's health endpoint (no dashboard) takes another free port.
@pytest.mark.filterwarnings("ignore:Port 8787 is already in use")
def test_workers_need_not_have_this_package(program, folder):  # noqa: F811
    distributed = pytest.importorskip("distributed", reason="dask distributed is not installed in this venv")
    cluster = distributed.LocalCluster(host="127.0.0.1", dashboard_address=None, processes=True, n_workers=1,
                                       threads_per_worker=1)
    try:
        with distributed.Client(cluster) as client:
            # Both helpers go by value: a worker that cannot import batch cannot import this test module either.
            client.run(farm_dask._ByValue(_block_batch_imports, [__name__]))
            assert not any(client.run(farm_dask._ByValue(_batch_importable, [__name__])).values())
            # In a thread with a time limit: a task the worker cannot unpickle is never run, and never fails.
            found: list = []
            runner = threading.Thread(target=lambda: found.extend(farm_dask.run_dask(
                [make_job(program, folder, "ok", "shipped")], client)), daemon=True)
            runner.start()
            runner.join(60)
            if runner.is_alive():
                pytest.fail("the worker never ran the task (it could not unpickle it without batch)")
            [report] = found
            assert report["ok"] is True and report["keys_changed"] == 42
    finally:
        cluster.close()


def test_ctrl_c_ends_the_shots_running_on_the_workers(cluster, program, folder):  # noqa: F811
    pids = folder / "pids"
    jobs = [make_job(program, folder, "hang", f"hung {i}", timeout=120, arg=pids) for i in range(2)]
    jobs += [make_job(program, folder, "ok", f"queued {i}", arg=pids) for i in range(3)]

    def press_ctrl_c():
        deadline = time.monotonic() + 60
        while not all((pids / f"hang-hung {i}.json").exists() for i in range(2)) and time.monotonic() < deadline:
            time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGINT)

    presser = threading.Thread(target=press_ctrl_c)
    presser.start()
    start = time.monotonic()
    try:
        with pytest.raises(BatchCancelled) as caught:
            farm_dask.run_dask(jobs, cluster.scheduler_address, cancel_poll=0.3)
    finally:
        presser.join()
    assert time.monotonic() - start < 40  # not the 120 s timeouts
    for report in caught.value.reports:
        assert report["ok"] is False and report["errors"][0].startswith("cancelled")
    for i in range(2):  # ended by their tasks, though Dask cannot stop a running task
        assert dead_soon(pid_in(pids, f"hang-hung {i}.json"))
    assert not any(p.name.startswith("ok-queued") for p in pids.iterdir())


def test_an_unreachable_scheduler_gives_a_clear_message(program, folder):  # noqa: F811
    pytest.importorskip("distributed", reason="dask distributed is not installed in this venv")
    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with pytest.raises(RuntimeError, match=f"could not reach the Dask scheduler at 'tcp://127.0.0.1:{port}'"):
        farm_dask.run_dask([make_job(program, folder, "ok", "x")], f"tcp://127.0.0.1:{port}", connect_timeout=2)
