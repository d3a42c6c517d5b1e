"""Where the trials of an experiment and the calibrations of a batch run: here, or on Dask.

This module is planecal's only contact with Dask (``dask.distributed``, the optional extra
``pip install 'planecal[distributed]'``). The Monte-Carlo harness (:mod:`planecal.sim.harness`)
and ``planecal batch`` hand it a module-level function and a list of picklable items; an
:class:`Executor` runs ``fn(item)`` for every item and gives the results back, each with the
position of its item, as they finish. No solver knows about it.

* :class:`InProcessExecutor` (the default): one item after the other, in this process.
* :class:`DaskExecutor`: every item is one Dask task. :func:`open_executor` starts a
  ``LocalCluster`` of ``workers`` worker processes (one thread each; Dask settings
  :data:`LOCAL_CLUSTER_CONFIG`) or connects to the scheduler of an existing cluster at
  ``scheduler``.

Failures of the machinery, not of the work: a worker that dies (killed, out of memory, its
machine lost) takes its running task with it; the scheduler re-runs that task on another
worker (up to ``distributed.scheduler.allowed-failures`` times, default 3). A task that raises
is retried ``retries`` times (default 1) before its exception reaches the caller, with the
remaining tasks cancelled; the caller then writes nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import copy
import logging
import math
import threading
import uuid
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import CancelledError
from typing import Any

from .._errors import InputError, PlanecalError

__all__ = ["Executor", "InProcessExecutor", "DaskExecutor", "open_executor", "EXTRA", "CONNECT_TIMEOUT_S",
           "LOCAL_CLUSTER_CONFIG"]

#: The optional dependency that provides Dask.
EXTRA = "planecal[distributed]"
#: Seconds to wait for an existing scheduler before giving up.
CONNECT_TIMEOUT_S = 5.0
#: Chunks per worker by default, counted as if they were all of one size: enough that the
#: last chunks are short (the run ends when the slowest worker finishes its last one; workers of
#: one machine run at different speeds too), few enough to keep the scheduler's per-task
#: overhead (about 10 ms) negligible (docs/benchmarks.md, "Distributed runs"). With 4, a worker
#: that was 20 % slower per trial kept the other waiting 2 s at the end of a 12 s sweep; with 16
#: (and one task per worker at a time), 0.4 s. The chunks shrink towards the end of a sweep
#: (:meth:`Executor.chunk_sizes`), down to a quarter of that size.
CHUNKS_PER_WORKER = 16

#: Dask settings of a local cluster planecal starts (its scheduler, nannies and workers; a
#: cluster named by ``scheduler`` keeps its own). Dask's defaults suit interactive work: every
#: worker samples its own stack every 10 ms for the dashboard's profile page, every process runs
#: a 20 ms event-loop tick, the nannies and workers poll the workers' memory every 100 ms and
#: the system monitor runs every 500 ms. During a sweep that cost the workers 9 % of their
#: trials' CPU time in their other threads and the command's process 4 % of a core; with these
#: settings 1 % and 1.3 % (docs/benchmarks.md, "Distributed runs"). The dashboard is served all
#: the same (its profile page stays empty), and a worker over its memory limit is still
#: stopped, within half a second. A worker is given one chunk at a time (``worker-saturation``
#: 1.0; Dask's 1.1 hands a worker of one thread a second chunk to queue), so that a chunk waits
#: on the scheduler for the first worker that is free, not in a slow worker's queue.
LOCAL_CLUSTER_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.scheduler.worker-saturation": 1.0,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "1s",
    "distributed.worker.memory.monitor-interval": "500ms",
}


class Executor:
    """Runs ``fn(item)`` for every item of a list (see the module docstring).

    Attributes
    ----------
    workers
        Number of items that can run at the same time (1 in-process).
    description
        One line saying where the work runs (for the user).
    """

    workers: int = 1
    description: str = "in this process"

    def as_completed(self, fn: Callable[[Any], Any], items: Sequence, *,
                     on_lost: Callable[[str], Any] | None = None) -> Iterator[tuple[int, Any]]:
        """Yield ``(position, fn(items[position]))`` for every item, in the order they finish.

        An exception of ``fn`` propagates (after the executor's retries); the other items are
        then abandoned. ``on_lost(message)``: for an item whose task took down every worker it was
        given to (a Dask ``KilledWorker``: out of memory, a crash in a library), its result is
        ``on_lost(message)`` and the others go on (a batch records that entry as failed); without
        it, that is an error of the whole run. In-process the process itself would be lost: ignored.
        """
        raise NotImplementedError

    def map(self, fn: Callable[[Any], Any], items: Sequence,
            progress: Callable[[int, int], None] | None = None) -> list:
        """``[fn(item) for item in items]``, computed by this executor; ``progress(done, total)`` per item."""
        out: list = [None] * len(items)
        for done, (k, res) in enumerate(self.as_completed(fn, items), 1):
            out[k] = res
            if progress is not None:
                progress(done, len(items))
        return out

    def chunk_size(self, n_tasks: int) -> int:
        """Trials per task if ``n_tasks`` trials were cut into chunks of one size,
        :data:`CHUNKS_PER_WORKER` per worker; :meth:`chunk_sizes` cuts them into chunks that
        shrink, down to a quarter of this size."""
        return max(1, math.ceil(n_tasks / (CHUNKS_PER_WORKER * max(self.workers, 1))))

    def chunk_sizes(self, n_tasks: int) -> list[int]:
        """Trials per task, in the order the tasks are sent, for ``n_tasks`` trials (sum ``n_tasks``).

        Guided: each chunk takes ``1 / (CHUNKS_PER_WORKER / 2 * workers)`` of the trials not yet
        given out, and no chunk but the last is smaller than a quarter of :meth:`chunk_size`
        (the last takes what is left). The workers take the tasks in this order, so the first
        are long and the last short: the sweep ends at most one short chunk after the first
        worker runs out of work (with chunks of one size, one long chunk). For 1400 trials on 2
        workers: 88 trials first, 11 near the end, 48 chunks in all (32 of 44 trials with one
        size).
        """
        n = int(n_tasks)
        w = max(self.workers, 1)
        smallest = max(1, math.ceil(self.chunk_size(n) / 4))
        share = max(1, CHUNKS_PER_WORKER // 2) * w
        sizes: list[int] = []
        left = n
        while left > 0:
            k = min(left, max(smallest, math.ceil(left / share)))
            sizes.append(k)
            left -= k
        return sizes

    def close(self) -> None:
        """Release the workers (a no-op in-process)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class InProcessExecutor(Executor):
    """Runs every item in this process, one after the other (the default)."""

    def as_completed(self, fn, items, *, on_lost=None):
        for k, item in enumerate(items):
            yield k, fn(item)

    def chunk_size(self, n_tasks: int) -> int:
        """One trial per task: the progress advances trial by trial, and chunking costs nothing here."""
        return 1

    def chunk_sizes(self, n_tasks: int) -> list[int]:
        """One trial per task (see :meth:`chunk_size`)."""
        return [1] * int(n_tasks)


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(
            f"running on Dask needs the optional dependency {EXTRA} (dask and distributed), which is not installed",
            hint=f"pip install '{EXTRA}', or run in-process (without workers or a scheduler)",
        ) from None
    return distributed


def _AllocatorPlugin(distributed):
    """A worker plugin that calls :func:`planecal._perf.tune_allocator` in every worker process."""

    class AllocatorPlugin(distributed.WorkerPlugin):
        name = "planecal-allocator"

        def setup(self, worker) -> None:
            from .._perf import tune_allocator

            tune_allocator()

    return AllocatorPlugin()


class DaskExecutor(Executor):
    """Runs every item as one task on a Dask cluster.

    Parameters
    ----------
    client
        A connected ``distributed.Client``.
    cluster
        The ``LocalCluster`` this executor started and closes with the client, or None.
    retries
        Re-runs of a task that raised before its exception is passed on (a lost worker is
        handled by the scheduler, independently of this number).
    """

    def __init__(self, client, *, cluster=None, retries: int = 1) -> None:
        self.client = client
        self.cluster = cluster
        self.retries = int(retries)
        where = "local cluster" if cluster is not None else f"cluster at {client.scheduler.address}"
        self.description = f"Dask {where}, {self.workers} worker(s)"

    @property
    def workers(self) -> int:
        """Worker threads currently connected (at least 1)."""
        info = self.client.scheduler_info()
        n = sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values())
        return max(n, 1)

    @property
    def dashboard_link(self) -> str | None:
        """Address of Dask's dashboard (None if it is not served, e.g. without bokeh)."""
        try:
            import bokeh  # noqa: F401
        except ImportError:
            return None
        return self.client.dashboard_link

    def as_completed(self, fn, items, *, on_lost=None):
        distributed = _import_distributed()
        tag = uuid.uuid4().hex[:10]
        name = getattr(fn, "__name__", "task").strip("_") or "task"
        keys = [f"planecal-{name}-{tag}-{k}" for k in range(len(items))]
        futures = self.client.map(fn, list(items), key=keys, retries=self.retries, pure=False)
        position = {f.key: k for k, f in enumerate(futures)}
        try:
            for fut in distributed.as_completed(futures):
                try:
                    res = fut.result()
                except CancelledError:
                    raise PlanecalError(
                        "a task was cancelled on the Dask cluster (the scheduler restarted or dropped it); "
                        "nothing was written", hint="run the command again") from None
                except distributed.KilledWorker as exc:
                    if on_lost is not None:
                        yield position[fut.key], on_lost(
                            f"its task took down the Dask workers it ran on several times ({exc}): out of memory, or "
                            "a crash in a library")
                        continue
                    raise PlanecalError(
                        f"a task killed the Dask workers it ran on several times ({exc}); nothing was written",
                        hint="look for a worker running out of memory (the dashboard's worker logs)") from None
                yield position[fut.key], res
        finally:
            with contextlib.suppress(Exception):
                self.client.cancel(futures)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def open_executor(
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    echo: Callable[[str], None] | None = None,
    retries: int = 1,
) -> Executor:
    """The executor the user asked for: in-process, a local Dask cluster, or an existing one.

    Parameters
    ----------
    workers
        Start a ``LocalCluster`` of this many worker processes (one thread each).
    scheduler
        Address of the scheduler of a running Dask cluster (``tcp://host:8786``); an error
        unless a Dask scheduler answers within :data:`CONNECT_TIMEOUT_S` seconds (the
        connection, Dask's handshake and the scheduler's identity under one deadline: another
        service at the address, its dashboard port or a worker is an error too).
    echo
        Called with one line naming the cluster and, for a local cluster, the dashboard's
        address (nothing is printed when None).
    retries
        See :class:`DaskExecutor`.

    Returns
    -------
    Executor
        Use it as a context manager, so that a local cluster is shut down.

    Raises
    ------
    InputError
        Both or an invalid value given; Dask not installed (naming the extra
        :data:`EXTRA`); no scheduler at ``scheduler``, or no scheduler's address.
    """
    if workers is not None and scheduler is not None:
        raise InputError("give either workers (a local cluster) or scheduler (an existing cluster), not both")
    if workers is None and scheduler is None:
        return InProcessExecutor()
    if workers is not None and int(workers) < 1:
        raise InputError(f"the number of workers must be at least 1, got {workers}")
    distributed = _import_distributed()
    if workers is not None:
        import dask

        with warnings.catch_warnings(), dask.config.set(LOCAL_CLUSTER_CONFIG):
            warnings.simplefilter("ignore")  # e.g. "port 8787 is already in use" (another one is picked)
            # the scheduler reads the settings now; the nannies hand their ``config`` to every worker
            # process they start, a replacement of a lost one too, so it must be a copy (the nested
            # dicts of the global configuration are restored in place when this block ends)
            cluster = distributed.LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                               silence_logs=logging.ERROR, config=copy.deepcopy(dask.config.config))
            client = distributed.Client(cluster)
            # the workers of a cluster planecal starts are its own processes: they get the
            # allocator setting the command line makes for itself (planecal._perf), also a worker
            # that replaces a lost one (without it a worker spent 1.7x the CPU of an in-process run)
            client.register_plugin(_AllocatorPlugin(distributed))
        ex = DaskExecutor(client, cluster=cluster, retries=retries)
        if echo is not None:
            link = ex.dashboard_link
            echo(f"Dask: local cluster of {int(workers)} worker process(es); dashboard "
                 + (link if link else "not available (it needs bokeh)"))
        return ex
    addr = str(scheduler).strip()
    if not addr:
        raise InputError("the scheduler address is empty", hint="e.g. tcp://10.0.0.5:8786")
    _check_scheduler(addr)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            client = distributed.Client(addr, timeout=f"{CONNECT_TIMEOUT_S:g}s")
    except Exception as exc:  # (it answered the check a moment ago: it stopped, or refused this client)
        raise InputError(f"no Dask scheduler answers at {addr} within {CONNECT_TIMEOUT_S:g} s "
                         f"({_first_line(exc)})", hint=_SCHEDULER_HINT) from None
    ex = DaskExecutor(client, retries=retries)
    if echo is not None:
        echo(f"Dask: cluster at {addr}, {len(client.scheduler_info().get('workers', {}))} worker(s) connected; "
             f"dashboard {client.dashboard_link}")
    return ex


_SCHEDULER_HINT = ("give the address the scheduler prints as 'Scheduler at: tcp://HOST:PORT' (port 8786 unless "
                   "set; 8787 is its dashboard), or start one: dask scheduler, then dask worker ADDRESS on each "
                   "machine")
#: Address schemes whose connections are TCP connections (checked for a listener first).
_TCP_SCHEMES = ("tcp", "tls", "ws", "wss")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


async def _probe(addr: str, state: dict) -> dict:
    """Connect to ``addr`` as Dask does and ask it who it is (its ``identity``, of a scheduler type
    ``"Scheduler"``). ``state["listening"]`` is set once a TCP connection was accepted, so that a
    failure after it is known to be another service's (whose bytes Dask's handshake reads as frames)."""
    from distributed.comm import connect
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.security import Security

    scheme, loc = parse_address(addr)
    if scheme in _TCP_SCHEMES:
        host, port = parse_host_port(loc)
        while True:  # (until the deadline: a scheduler that is starting gets its seconds, as Dask's retries give)
            try:
                _, writer = await asyncio.open_connection(host, port)
            except OSError as exc:
                state["refused"] = exc
                await asyncio.sleep(0.25)
                continue
            writer.close()
            break
        state["listening"] = True
    comm = await connect(addr, timeout=CONNECT_TIMEOUT_S, **Security().get_connection_args("client"))
    state["listening"] = True
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def _check_scheduler(addr: str) -> None:
    """An :class:`InputError` unless a Dask scheduler answers at ``addr`` within :data:`CONNECT_TIMEOUT_S`.

    The whole exchange (TCP connection, Dask's handshake, the scheduler's identity) runs under one
    deadline, in a thread of its own (its own event loop, also when the caller runs one). Dask's
    ``Client(timeout=)`` bounds the TCP connection only: its handshake waited forever on a service that
    does not answer in Dask's protocol (a web server, Dask's dashboard), or read another service's
    greeting as the length of a frame (a MemoryError of exabytes).
    """
    state: dict = {}

    def run() -> None:
        try:
            state["info"] = asyncio.run(asyncio.wait_for(_probe(addr, state), CONNECT_TIMEOUT_S))
        except BaseException as exc:  # anything at all: this is the check, the caller gets one line
            state["error"] = exc

    t = threading.Thread(target=run, name="planecal-scheduler-check", daemon=True)
    t.start()
    t.join(CONNECT_TIMEOUT_S + 2.0)  # (the deadline inside ends it; this is a backstop)
    info, exc = state.get("info"), state.get("error")
    if info is None and exc is None:
        exc = TimeoutError()
    within = f"within {CONNECT_TIMEOUT_S:g} s"
    if isinstance(exc, ValueError | TypeError | OverflowError) and not state.get("listening"):  # (a scheme, no port)
        raise InputError(f"{addr} is not the address of a Dask scheduler ({_first_line(exc)})",
                         hint="e.g. tcp://10.0.0.5:8786 (the address the scheduler prints as 'Scheduler at:')")
    if exc is not None:
        if state.get("listening"):
            why = ("something accepts connections there but does not answer in Dask's protocol: a web server, "
                   "Dask's dashboard or another service")
        elif "refused" in state:
            why = f"nothing accepts connections there: {_first_line(state['refused'])}"
        else:
            why = "no answer" if isinstance(exc, TimeoutError | asyncio.TimeoutError) else _first_line(exc)
        raise InputError(f"no Dask scheduler answers at {addr} {within} ({why})", hint=_SCHEDULER_HINT)
    kind = info.get("type") if isinstance(info, dict) else None
    if kind != "Scheduler":
        what = f"a Dask {kind}" if isinstance(kind, str) and kind else "a Dask server of an unknown kind"
        raise InputError(f"no Dask scheduler answers at {addr} {within} ({what} answers there, not the scheduler)",
                         hint=_SCHEDULER_HINT)
