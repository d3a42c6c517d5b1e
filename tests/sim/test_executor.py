"""Executors on a real Dask LocalCluster of 2 worker processes (CI-sized; no mocks).

The same experiment CSV, bit for bit, in-process and on the cluster; a worker killed in the
middle of a sweep costs its chunk, which is recomputed, not the sweep; a scheduler nobody
listens at and a missing Dask give one-line errors.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from planecal import InputError
from planecal.sim.executor import CHUNKS_PER_WORKER, CONNECT_TIMEOUT_S, DaskExecutor, InProcessExecutor, open_executor
from planecal.sim.experiments import get_experiment
from planecal.sim.harness import Runner


@pytest.fixture(scope="module")
def dask2():
    """The local cluster ``--workers 2`` starts (planecal's Dask settings, LOCAL_CLUSTER_CONFIG)."""
    ex = open_executor(workers=2)
    assert isinstance(ex, DaskExecutor) and ex.cluster is not None
    yield ex
    ex.close()


def _pid_after(seconds):
    time.sleep(seconds)
    return os.getpid()


def _square(x):
    return x * x


def _buggy(x):
    return 1 // (x - x)


def test_map_runs_on_two_processes_and_keeps_the_order(dask2):
    assert dask2.workers == 2 and "local cluster" in dask2.description
    assert dask2.map(_square, list(range(20))) == [x * x for x in range(20)]
    pids = dask2.map(_pid_after, [0.3] * 6)
    assert len(set(pids)) == 2 and os.getpid() not in pids
    assert dask2.chunk_size(100) == math.ceil(100 / (CHUNKS_PER_WORKER * 2))
    assert InProcessExecutor().chunk_size(100) == 1
    sizes = dask2.chunk_sizes(1400)  # guided: 88 trials first, shrinking to a quarter of the mean size
    assert sum(sizes) == 1400 and sizes[0] == math.ceil(1400 / (CHUNKS_PER_WORKER // 2 * 2))
    assert min(sizes[:-1]) == math.ceil(1400 / (4 * CHUNKS_PER_WORKER * 2)) and sizes == sorted(sizes, reverse=True)
    assert InProcessExecutor().chunk_sizes(5) == [1] * 5
    with pytest.raises(ZeroDivisionError):  # a bug in a task reaches the caller (after one retry)
        dask2.map(_buggy, [1, 2, 3])


@pytest.mark.parametrize("name", ["zhang2003-fig1", "weima1994-explicit"])
def test_simulate_on_the_cluster_is_bit_identical(dask2, name):
    exp = get_experiment(name)
    ref_rows = exp.run(trials=2, seed=3)
    ref, table = exp.to_csv(ref_rows), exp.format_table(ref_rows)
    for chunk in (None, 1, 4):
        rows = exp.run(trials=2, seed=3, runner=Runner(dask2, chunk_size=chunk))
        assert exp.to_csv(rows) == ref, f"chunk size {chunk}"
        assert exp.format_table(rows) == table


def test_a_killed_worker_costs_its_chunk_not_the_sweep(dask2):
    """SIGKILL a busy worker process after the first chunk is back: the CSV is complete and identical."""
    import psutil

    exp = get_experiment("ueshiba2003-fig8")  # 7 settings x 2 trials, about 0.3 s per trial
    ref = exp.to_csv(exp.run(trials=2, seed=5))
    client = dask2.client
    killed = []

    def progress(done, total):
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys]
        assert busy, "the sweep is still running on some worker"
        pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
        os.kill(pid, signal.SIGKILL)
        killed.append((done, total, pid))

    rows = exp.run(trials=2, seed=5, runner=Runner(dask2, chunk_size=1, progress=progress))
    assert killed and killed[0][0] < killed[0][1], "a worker was killed in the middle of the sweep"
    try:
        gone = psutil.Process(killed[0][2]).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        gone = True
    assert gone, "the worker process is dead"
    assert exp.to_csv(rows) == ref
    client.wait_for_workers(2, timeout=60)  # the nanny restarts the worker for the other tests


def _crash_on_one(x):
    if x == 1:
        os._exit(1)  # (the worker process dies, as out of memory or a crash in a library would take it)
    return x * 10


def test_a_task_that_takes_down_its_workers_is_its_item_lost_when_asked(dask2):
    """A batch entry whose task killed every worker it was given to stopped the whole batch ('nothing was
    written', though other results were): with on_lost, that item's result is on_lost(message) and the others
    finish; without it, the run stops with one error."""
    got = dict(dask2.as_completed(_crash_on_one, [0, 1, 2, 3], on_lost=lambda m: ("lost", m)))
    assert got[0] == 0 and got[2] == 20 and got[3] == 30
    assert got[1][0] == "lost" and "took down the Dask workers" in got[1][1]
    dask2.client.wait_for_workers(2, timeout=60)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_no_scheduler_at_the_address_is_an_error_within_10_s():
    t0 = time.perf_counter()
    with pytest.raises(InputError, match=r"no Dask scheduler answers at tcp://127\.0\.0\.1:\d+ within") as e:
        open_executor(scheduler=f"tcp://127.0.0.1:{_free_port()}")
    assert time.perf_counter() - t0 < 10.0 and CONNECT_TIMEOUT_S < 10.0
    assert "\n" not in e.value.message and e.value.hint


class _Banner:
    """A TCP server that sends ``greeting`` to every connection and keeps it open (an SSH server's banner,
    or nothing: a service that waits for its client to speak first)."""

    def __init__(self, greeting: bytes) -> None:
        import threading

        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.greeting, self.conns = greeting, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        with contextlib.suppress(OSError):
            while True:
                c, _ = self.sock.accept()
                self.conns.append(c)
                c.sendall(self.greeting)

    def close(self) -> None:
        for c in [*self.conns, self.sock]:
            c.close()


@pytest.mark.parametrize("greeting", [b"SSH-2.0-OpenSSH_8.9p1 Ubuntu-3ubuntu0.6\r\n", b""],
                         ids=["banner", "silent"])
def test_a_service_that_is_not_dask_is_an_error_within_the_timeout(greeting):
    """Dask's handshake read the SSH banner as a frame length ('MemoryError: Unable to allocate 2.82 EiB',
    an internal error) and waited forever on a server that waits for its client (a web server)."""
    server = _Banner(greeting)
    try:
        t0 = time.perf_counter()
        with pytest.raises(InputError, match=r"no Dask scheduler answers at tcp://127\.0\.0\.1:\d+ within 5 s "
                           r"\(something accepts connections there but does not answer in Dask's protocol") as e:
            open_executor(scheduler=server.address)
        assert time.perf_counter() - t0 < CONNECT_TIMEOUT_S + 2.0
        assert "\n" not in e.value.message and "Scheduler at:" in e.value.hint
    finally:
        server.close()


def test_the_dashboard_or_a_worker_of_a_cluster_is_not_its_scheduler(dask2):
    """The dashboard's port (which --workers prints) hung; a worker's gives its identity."""
    dashboard = "tcp://" + dask2.client.dashboard_link.split("://", 1)[1].split("/", 1)[0]
    worker = next(iter(dask2.client.scheduler_info()["workers"]))
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="does not answer in Dask's protocol"):
        open_executor(scheduler=dashboard)
    assert time.perf_counter() - t0 < CONNECT_TIMEOUT_S + 2.0
    with pytest.raises(InputError, match=rf"no Dask scheduler answers at {worker} within 5 s \(a Dask Worker "
                                         r"answers there, not the scheduler\)"):
        open_executor(scheduler=worker)
    with open_executor(scheduler=dask2.client.scheduler.address) as ex:  # the scheduler itself: connected
        assert ex.map(_square, [3, 4]) == [9, 16]
    with pytest.raises(InputError, match=r"^http://127\.0\.0\.1:8786 is not the address of a Dask scheduler "
                                         r"\(unknown address scheme 'http'"):
        open_executor(scheduler="http://127.0.0.1:8786")


def test_bad_executor_arguments():
    assert isinstance(open_executor(), InProcessExecutor)
    with pytest.raises(InputError, match="not both"):
        open_executor(2, "tcp://127.0.0.1:8786")
    with pytest.raises(InputError, match="at least 1"):
        open_executor(0)


def test_without_dask_the_error_names_the_extra():
    """Dask's import is made to fail (as on a machine without the extra)."""
    code = ("import sys; sys.modules['distributed'] = None; sys.modules['dask'] = None\n"
            "from planecal import InputError\n"
            "from planecal.sim.executor import open_executor\n"
            "assert open_executor().__class__.__name__ == 'InProcessExecutor'\n"
            "try:\n    open_executor(2)\nexcept InputError as e:\n    print(e.message); print(e.hint)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    msg, hint = p.stdout.strip().splitlines()
    assert "planecal[distributed]" in msg and "not installed" in msg
    assert "pip install 'planecal[distributed]'" in hint


def _allocator_tuned() -> bool:
    from planecal import _perf

    return _perf._done


def _worker_settings(dask_worker) -> tuple:
    """What a worker runs besides its tasks: the profiler's callbacks and the periodic intervals."""
    import dask

    return ("profile" in dask_worker.periodic_callbacks,
            dask.config.get("distributed.worker.profile.enabled"),
            dask.config.get("distributed.admin.tick.interval"),
            dask.config.get("distributed.admin.system-monitor.interval"),
            dask.config.get("distributed.worker.memory.monitor-interval"))


def test_a_local_cluster_tunes_its_workers_also_a_replacement():
    """The workers of a cluster planecal starts get the command line's allocator setting (without
    it a worker spent 1.7 times the CPU of an in-process run) and planecal's Dask settings (no
    stack sampling, slower periodic callbacks), also after a restart; this process's Dask
    configuration is left as it was."""
    import dask
    import distributed  # noqa: F401  (loads Dask's distributed defaults)

    from planecal.sim.executor import LOCAL_CLUSTER_CONFIG

    before = dask.config.get("distributed.worker.profile.enabled")
    cfg = LOCAL_CLUSTER_CONFIG
    expected = (False, False, cfg["distributed.admin.tick.interval"], cfg["distributed.admin.system-monitor.interval"],
                cfg["distributed.worker.memory.monitor-interval"])
    assert before is True and expected[2:] != ("20ms", "500ms", "100ms")  # Dask's defaults differ
    with open_executor(workers=2) as ex:
        for _ in range(2):
            assert set(ex.client.run(_allocator_tuned).values()) == {True}
            assert set(ex.client.run(_worker_settings).values()) == {expected}
            ex.client.restart()
            ex.client.wait_for_workers(2, timeout=60)
        scheduler_tick = ex.client.run_on_scheduler(
            lambda dask_scheduler: dask_scheduler.periodic_callbacks["tick"].callback_time)
        assert scheduler_tick == 1000.0  # ms: the scheduler runs in this process, created under the settings
        saturation = ex.client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.WORKER_SATURATION)
        assert saturation == cfg["distributed.scheduler.worker-saturation"] == 1.0  # one chunk per worker at a time
    assert dask.config.get("distributed.worker.profile.enabled") is True
