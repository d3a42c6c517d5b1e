"""Distributed runs on Dask: speed-up, per-task overhead, and the cost of every experiment.

The measurements (docs/benchmarks.md, "Distributed runs"):

* ``speedup``: wall time of ``planecal simulate zhang2003-table1 --trials 100`` in-process and
  with ``--workers 2`` (a local cluster, its start included), alternated ``--repeat`` times so
  that a change of the machine's load hits both; the CSVs are compared byte for byte too;
* ``overhead``: the scheduler's cost per task on a local cluster of 2 workers: the round trip
  of one no-op task at a time (submit, wait, result), the time per task of a batch of no-op
  tasks submitted together, and the CPU time the workers spend on real trials against the same
  trials in-process (CPU time does not depend on the machine's load as wall time does);
* ``cpu``: where the CPU time of a ``--workers 2`` run goes, process by process: idle (the
  periodic callbacks of the scheduler, nannies and workers), then during a sweep the command's
  process (scheduler, nannies, client), each worker's CPU inside the trials and besides them,
  and when each chunk ran (the tail); ``--dask-defaults`` for the same with Dask's settings
  instead of planecal's (:data:`planecal.sim.executor.LOCAL_CLUSTER_CONFIG`);
* ``contention``: CPU time of an in-process run of half the trials alone and of two such runs
  at once (both cores busy, as on a cluster of 2 workers), alternated; ``--pin`` pins run k to
  core k, ``--python`` times a pure-Python loop instead (what two busy cores cost the machine
  itself, without numpy's memory traffic);
* ``tail``: on one local cluster of 2 workers, sweeps with the default (shrinking) chunks and
  with chunks of one size (``--uniform N`` trials), alternated: per sweep its wall time, the
  chunks, each worker's busy time (Dask's task stream) and the tail, the time from the first
  worker's last chunk to the end of the sweep;
* ``tasks``: CPU seconds per trial of every experiment of ``planecal simulate`` (in-process,
  one BLAS thread, a few trials each; CPU time, so that the load of a shared machine does not
  enter), and from them the CPU time of all experiments at 1000 trials and the time of the
  trials on a cluster of ``--nodes`` workers.

Usage::

    python benchmarks/bench_distributed.py speedup [--trials 100] [--repeat 2]
    python benchmarks/bench_distributed.py overhead [--tasks 400]
    python benchmarks/bench_distributed.py cpu [--trials 30] [--idle 5] [--dask-defaults]
    python benchmarks/bench_distributed.py contention [--trials 15] [--repeat 2] [--pin] [--python]
    python benchmarks/bench_distributed.py tail [--trials 100] [--uniform 44] [--repeat 2]
    python benchmarks/bench_distributed.py tasks [--trials 3] [--nodes 100]
"""

from __future__ import annotations

import argparse
import logging
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.1f} / {b:.1f} / {c:.1f} on {os.cpu_count()} cores"


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _simulate(args: list[str]) -> tuple[float, float]:
    """Wall time and CPU time (the command and its worker processes) of ``planecal simulate ARGS``."""
    c0, t0 = _cpu_children(), time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "planecal", "simulate", *args], capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"planecal simulate {' '.join(args)} exited {p.returncode}: {p.stderr[-300:]}")
    return time.perf_counter() - t0, _cpu_children() - c0


def speedup(trials: int, repeat: int, experiment: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        base = [experiment, "--trials", str(trials), "--seed", "0", "-q", "--force"]
        times: dict[str, list[float]] = {"in-process": [], "--workers 2": []}
        cpus: dict[str, list[float]] = {"in-process": [], "--workers 2": []}
        print(f"{experiment} --trials {trials}; {_load()}", flush=True)
        for k in range(repeat):
            order = ["in-process", "--workers 2"] if k % 2 == 0 else ["--workers 2", "in-process"]
            for mode in order:
                extra = [] if mode == "in-process" else ["--workers", "2"]
                csv = Path(tmp, f"{mode.strip('-').replace(' ', '')}_{k}.csv")
                t, cpu = _simulate(base + ["--csv", str(csv)] + extra)
                times[mode].append(t)
                cpus[mode].append(cpu)
                print(f"  run {k + 1} {mode:>12}: {t:7.1f} s wall, {cpu:7.1f} s CPU (the command and its workers), "
                      f"{cpu / t:.2f} cores on average   ({_load()})", flush=True)
        csvs = sorted(Path(tmp).glob("*.csv"))
        same = len({p.read_bytes() for p in csvs}) == 1
        a, b = min(times["in-process"]), min(times["--workers 2"])
        print(f"best in-process {a:.1f} s, best --workers 2 {b:.1f} s: speed-up {a / b:.2f}x "
              f"(medians {sorted(times['in-process'])[len(times['in-process']) // 2]:.1f} / "
              f"{sorted(times['--workers 2'])[len(times['--workers 2']) // 2]:.1f} s); "
              f"{len(csvs)} CSVs {'identical' if same else 'DIFFERENT'}")
        ci, cw = min(cpus["in-process"]), min(cpus["--workers 2"])
        print(f"CPU time: in-process {ci:.1f} s, --workers 2 {cw:.1f} s (the cluster's extra work: {cw - ci:+.1f} s); "
              f"on 2 free cores --workers 2 would take about {cw / 2:.0f} s + its start, a speed-up near "
              f"{ci / (cw / 2):.2f}x")


def _noop(x):
    return x


def overhead(n_tasks: int) -> None:
    import distributed

    from planecal.sim.executor import DaskExecutor

    print(_load(), flush=True)
    t0 = time.perf_counter()
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                       silence_logs=logging.ERROR)
    ex = DaskExecutor(distributed.Client(cluster), cluster=cluster)
    print(f"local cluster of 2 workers started in {time.perf_counter() - t0:.1f} s")
    try:
        ex.map(_noop, list(range(20)))  # warm up
        rtt = []
        for k in range(min(n_tasks, 200)):
            t = time.perf_counter()
            ex.map(_noop, [k])
            rtt.append(time.perf_counter() - t)
        rtt.sort()
        print(f"one task at a time (submit, wait, result): median {1e3 * rtt[len(rtt) // 2]:.1f} ms, "
              f"10 % {1e3 * rtt[len(rtt) // 10]:.1f} ms, 90 % {1e3 * rtt[9 * len(rtt) // 10]:.1f} ms "
              f"over {len(rtt)} round trips")
        for n in (n_tasks // 4, n_tasks):
            t = time.perf_counter()
            ex.map(_noop, list(range(n)))
            dt = time.perf_counter() - t
            print(f"{n} no-op tasks submitted together: {dt:.2f} s, {1e3 * dt / n:.2f} ms per task")
        # real trials: the CPU the workers spend on them against the same trials in-process
        import psutil

        from planecal.sim.experiments import get_experiment
        from planecal.sim.harness import Runner

        exp = get_experiment("zhang2003-fig1")
        procs = [psutil.Process(p) for p in ex.client.run(os.getpid).values()]
        exp.run(trials=1, seed=1, runner=Runner(ex))  # the workers import planecal once
        exp.run(trials=1, seed=1)
        for _ in range(2):
            c = time.process_time()
            exp.run(trials=6, seed=0)
            inproc = time.process_time() - c
            w0, c0, t0 = [sum(p.cpu_times()[:2]) for p in procs], time.process_time(), time.perf_counter()
            exp.run(trials=6, seed=0, runner=Runner(ex))
            w = sum(sum(p.cpu_times()[:2]) for p in procs) - sum(w0)
            print(f"zhang2003-fig1, 6 trials (90 trials in {len(ex.chunk_sizes(90))} chunks): CPU in-process "
                  f"{inproc:.1f} s; on 2 workers {w:.1f} s in the workers + {time.process_time() - c0:.1f} s in this "
                  f"process (scheduler, client), wall {time.perf_counter() - t0:.1f} s   ({_load()})")
    finally:
        ex.close()


def _cpu_of(proc) -> float:
    t = proc.cpu_times()
    return t.user + t.system


def _timed_chunk(chunk):
    """The harness's chunk, with the worker's pid, start/end time and CPU (its thread, its process)."""
    from planecal.sim.harness import _run_chunk

    w0, c0, p0 = time.time(), time.thread_time(), time.process_time()
    out = _run_chunk(chunk)
    return (os.getpid(), w0, time.time(), time.thread_time() - c0, time.process_time() - p0, len(chunk.tasks)), out


def cpu(trials: int, idle: float, experiment: str, dask_defaults: bool) -> None:
    import psutil

    from planecal import tune_allocator
    from planecal.sim import executor as E
    from planecal.sim.experiments import get_experiment
    from planecal.sim.harness import Runner

    tune_allocator()  # as the planecal command does for its own process
    if dask_defaults:
        E.LOCAL_CLUSTER_CONFIG = {}
    me = psutil.Process()
    exp = get_experiment(experiment)
    print(f"{experiment} --trials {trials}, a local cluster of 2 workers with "
          f"{'Dask defaults' if dask_defaults else 'planecal settings'}; {_load()}", flush=True)
    c0, t0 = _cpu_of(me), time.perf_counter()
    ex = E.open_executor(workers=2)
    print(f"cluster start: {time.perf_counter() - t0:.2f} s wall, {_cpu_of(me) - c0:.2f} s CPU in this process")
    try:
        workers = {pid: psutil.Process(pid) for pid in ex.client.run(os.getpid).values()}
        w0, m0 = {p: _cpu_of(w) for p, w in workers.items()}, _cpu_of(me)
        time.sleep(idle)
        print(f"idle {idle:g} s: this process (scheduler, nannies, client) {100 * (_cpu_of(me) - m0) / idle:.1f} % "
              f"of a core, workers " + ", ".join(f"{100 * (_cpu_of(w) - w0[p]) / idle:.1f} %" for p, w in
                                                 workers.items()))
        stats = []

        class Timed(E.Executor):
            """The cluster's executor, keeping the timings _timed_chunk sends back."""

            workers = ex.workers

            def as_completed(self, fn, items):
                for k, (st, res) in ex.as_completed(_timed_chunk, items):
                    stats.append(st)
                    yield k, res

            def chunk_size(self, n):
                return ex.chunk_size(n)

        w0, m0, t1 = {p: _cpu_of(w) for p, w in workers.items()}, _cpu_of(me), time.time()
        exp.run(trials=trials, seed=0, runner=Runner(Timed()))
        wall = time.time() - t1
        dm = _cpu_of(me) - m0
        print(f"sweep: {wall:.1f} s wall; this process {dm:.2f} s CPU ({100 * dm / wall:.1f} % of a core)")
        for pid, w in workers.items():
            mine = [st for st in stats if st[0] == pid]
            n, thread, proc = sum(st[5] for st in mine), sum(st[3] for st in mine), sum(st[4] for st in mine)
            total = _cpu_of(w) - w0[pid]
            print(f"  worker {pid}: {n} trials in {len(mine)} chunks, {total:.2f} s CPU: {thread:.2f} s in the "
                  f"trials ({1e3 * thread / max(n, 1):.1f} ms per trial), {proc - thread:.2f} s in its other threads "
                  f"during them, {total - proc:.2f} s between them; busy from +{min(st[1] for st in mine) - t1:.2f} "
                  f"to +{max(st[2] for st in mine) - t1:.2f} s")
        ends = sorted(max(st[2] for st in stats if st[0] == pid) - t1 for pid in workers)
        print(f"  tail: the first worker to run out of chunks waited {ends[-1] - ends[0]:.2f} s for the last one")
    finally:
        ex.close()


#: ``contention --python``: a pure-Python loop (no numpy, no memory traffic), CPU seconds
_PY_LOOP = ("import time\nc = time.process_time()\nx = 0\nfor i in range(6_000_000):\n    x += i * i % 7\n"
            "print(time.process_time() - c)\n")


def contention(trials: int, repeat: int, experiment: str, pin: bool = False, python: bool = False) -> None:
    code = ("import time, sys\nfrom planecal import tune_allocator\nfrom planecal.sim.experiments import "
            "get_experiment\ntune_allocator()\nexp = get_experiment(sys.argv[1])\nc = time.process_time()\n"
            "exp.run(trials=int(sys.argv[2]), seed=0)\nprint(time.process_time() - c)\n")
    cmd = [sys.executable, "-c", _PY_LOOP] if python else [sys.executable, "-c", code, experiment, str(trials)]

    def run(n: int) -> list[float]:
        # with ``pin`` run k on core k (os.sched_setaffinity): the kernel cannot move them around
        ps = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True,
                               preexec_fn=(lambda k=k: os.sched_setaffinity(0, {k})) if pin else None)
              for k in range(n)]
        return [float(p.communicate()[0]) for p in ps]

    what = "a pure-Python loop" if python else f"{experiment} --trials {trials} in-process"
    print(f"{what} (CPU s){', pinned to cores 0 and 1' if pin else ''}; {_load()}", flush=True)
    alone, pair = [], []
    for k in range(repeat):
        for mode in (("alone", "pair") if k % 2 == 0 else ("pair", "alone")):
            if mode == "alone":
                alone += run(1)
                print(f"  alone: {alone[-1]:.2f} s   ({_load()})", flush=True)
            else:
                pair += run(2)
                print(f"  two at once: {pair[-2]:.2f} s and {pair[-1]:.2f} s   ({_load()})", flush=True)
    a, b = sum(alone) / len(alone), sum(pair) / len(pair)
    print(f"mean CPU of one run: alone {a:.2f} s, with the other core busy {b:.2f} s ({100 * (b / a - 1):+.1f} %)")


def tail(trials: int, uniform: int, repeat: int, experiment: str) -> None:
    import distributed

    from planecal.sim.executor import open_executor
    from planecal.sim.experiments import get_experiment
    from planecal.sim.harness import Runner

    exp = get_experiment(experiment)
    print(f"{experiment} --trials {trials}; {_load()}", flush=True)
    with open_executor(workers=2) as ex:
        exp.run(trials=1, seed=1, runner=Runner(ex))  # the workers import planecal
        for k in range(repeat):
            for size in ((None, uniform) if k % 2 == 0 else (uniform, None)):
                with distributed.get_task_stream(ex.client) as ts:
                    t0 = time.perf_counter()
                    exp.run(trials=trials, seed=0, runner=Runner(ex, chunk_size=size))
                    wall = time.perf_counter() - t0
                spans: dict[str, list[tuple[float, float]]] = {}
                for rec in ts.data:
                    for ss in rec["startstops"]:
                        if ss["action"] == "compute":
                            spans.setdefault(rec["worker"], []).append((ss["start"], ss["stop"]))
                ends = sorted(max(e for _, e in v) for v in spans.values())
                busy = ", ".join(f"{sum(e - b for b, e in v):.1f}" for v in spans.values())
                label = "shrinking" if size is None else f"{size} each"
                print(f"  {label:>10}: {wall:6.2f} s wall, {sum(len(v) for v in spans.values())} chunks, workers busy "
                      f"{busy} s, tail {ends[-1] - ends[0]:.2f} s   ({_load()})", flush=True)


def tasks(trials: int, nodes: int, chunks_per_worker: int) -> None:
    from planecal.sim.executor import CHUNKS_PER_WORKER
    from planecal.sim.experiments import experiments, get_experiment
    from planecal.sim.harness import Runner

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    print(f"{_load()}; {trials} trial(s) per setting, in-process", flush=True)
    total_cpu = 0.0
    longest = 0.0
    print(f"{'experiment':>28} {'settings':>8} {'CPU s/trial':>11} {'wall s/trial':>12} {'CPU s at 1000 trials':>21}")
    for name in experiments():
        exp = get_experiment(name)
        seen = {}

        def progress(done, total, seen=seen):
            seen["n"] = total

        t0, c0 = time.perf_counter(), time.process_time()
        exp.run(trials=trials, seed=0, runner=Runner(progress=progress))
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        per = dc / seen["n"]  # CPU seconds: what a worker of its own core spends, whatever the load here
        settings = seen["n"] // trials
        cpu = per * settings * 1000
        total_cpu += cpu
        longest = max(longest, per)
        print(f"{name:>28} {settings:>8} {per:11.3f} {dt / seen['n']:12.3f} {cpu:21.0f}", flush=True)
    cpw = chunks_per_worker or CHUNKS_PER_WORKER
    print(f"all {len(experiments())} experiments at 1000 trials: {total_cpu:.0f} CPU s ({total_cpu / 3600:.1f} h) "
          f"on one core of this machine")
    print(f"on {nodes} workers with {cpw} chunks per worker per experiment: about {total_cpu / nodes:.0f} s of "
          f"trials ({total_cpu / nodes / 60:.1f} min) + per experiment the cluster's round trips and the slowest "
          f"chunk; the longest single trial is {longest:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speedup")
    s.add_argument("--trials", type=int, default=100)
    s.add_argument("--repeat", type=int, default=2)
    s.add_argument("--experiment", default="zhang2003-table1")
    o = sub.add_parser("overhead")
    o.add_argument("--tasks", type=int, default=400)
    c = sub.add_parser("cpu")
    c.add_argument("--trials", type=int, default=30)
    c.add_argument("--idle", type=float, default=5.0)
    c.add_argument("--experiment", default="zhang2003-table1")
    c.add_argument("--dask-defaults", action="store_true")
    k = sub.add_parser("contention")
    k.add_argument("--trials", type=int, default=15)
    k.add_argument("--repeat", type=int, default=2)
    k.add_argument("--experiment", default="zhang2003-table1")
    k.add_argument("--pin", action="store_true", help="run k on core k (alone: core 0)")
    k.add_argument("--python", action="store_true", help="a pure-Python loop instead of the experiment")
    tl = sub.add_parser("tail")
    tl.add_argument("--trials", type=int, default=100)
    tl.add_argument("--uniform", type=int, default=44, help="trials per chunk of the one-size chunking")
    tl.add_argument("--repeat", type=int, default=2)
    tl.add_argument("--experiment", default="zhang2003-table1")
    t = sub.add_parser("tasks")
    t.add_argument("--trials", type=int, default=3)
    t.add_argument("--nodes", type=int, default=100)
    t.add_argument("--chunks-per-worker", type=int, default=0)
    a = ap.parse_args()
    if a.cmd == "speedup":
        speedup(a.trials, a.repeat, a.experiment)
    elif a.cmd == "overhead":
        overhead(a.tasks)
    elif a.cmd == "cpu":
        cpu(a.trials, a.idle, a.experiment, a.dask_defaults)
    elif a.cmd == "contention":
        contention(a.trials, a.repeat, a.experiment, a.pin, a.python)
    elif a.cmd == "tail":
        tail(a.trials, a.uniform, a.repeat, a.experiment)
    else:
        tasks(a.trials, a.nodes, a.chunks_per_worker)


if __name__ == "__main__":
    main()
