"""``planecal simulate EXPERIMENT``: the papers' Monte-Carlo experiments, here or on Dask.

    planecal simulate zhang2003-table1 --trials 100 --csv table1.csv
    planecal simulate zhang2003-table1 --trials 100 --workers 2 --csv table1.csv   # local Dask cluster
    planecal simulate zhang2003-table1 --scheduler tcp://10.0.0.5:8786 --csv t.csv  # existing cluster

The trials run in chunks on the executor of :mod:`planecal.sim.executor`; the CSV is the same,
byte for byte, whatever the executor, the number of workers or the chunk size, and is written
only when every chunk has come back.
"""

from __future__ import annotations

import argparse

from .._errors import InputError
from .main import check_outputs, command, eprint
from .progress import Progress

__all__ = ["add_executor_options", "cli_executor"]


def add_executor_options(p: argparse.ArgumentParser) -> None:
    """``--workers N`` / ``--scheduler ADDRESS`` (shared by ``simulate`` and ``batch``)."""
    g = p.add_argument_group("where the work runs (default: in this process; Dask needs planecal[distributed])")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="start a local Dask cluster of N worker processes")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="use the running Dask cluster whose scheduler is at ADDRESS, e.g. tcp://10.0.0.5:8786")


def cli_executor(a: argparse.Namespace):
    """The executor of ``--workers`` / ``--scheduler`` (flag names in the errors); prints the dashboard."""
    from ..sim.executor import open_executor

    if a.workers is not None and a.scheduler is not None:
        raise InputError("give either --workers (a local Dask cluster) or --scheduler (an existing one), not both")
    if a.workers is not None and a.workers < 1:
        raise InputError(f"--workers must be at least 1, got {a.workers}")
    if a.scheduler is not None and not a.scheduler.strip():
        raise InputError("--scheduler needs an address", hint="e.g. --scheduler tcp://10.0.0.5:8786")
    quiet = getattr(a, "quiet", False)
    return open_executor(a.workers, a.scheduler, echo=None if quiet else eprint)


def _setup(p):
    p.add_argument("experiment", help="e.g. zhang2003-fig1, zhang2003-table1, ueshiba2003-fig5, weima1994-3d "
                                      "(an unknown name lists them all)")
    p.add_argument("--trials", type=int, default=None,
                   help="Monte-Carlo trials per setting (default: the experiment's: 100 for zhang2003-* and "
                        "ueshiba2003-*, 3 for weima1994-*, 1 for weima1994-pairs)")
    p.add_argument("--csv", default=None, help="also write the table as CSV")
    p.add_argument("--seed", type=int, default=None,
                   help="master random seed, >= 0 (default: the experiment's own, the seed of its table in "
                        "docs/data, so that the trials of docs/experiments reproduce it byte for byte)")
    p.add_argument("--force", action="store_true", help="overwrite the CSV file if it exists")
    p.add_argument("--chunk-size", type=int, default=None, metavar="N",
                   help="at most N trials per task, chunks of (nearly) one size (default: one in-process; "
                        "on Dask chunks shrinking from 1/8 to 1/64 of a worker's share)")
    add_executor_options(p)
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")


@command("simulate", _setup)
def cmd_simulate(a) -> int:
    """Run a reproduction of a paper's simulation experiment (in-process or on Dask)."""
    from ..sim.experiments import get_experiment
    from ..sim.harness import Runner

    if a.force and not a.csv:
        raise InputError("--force has no effect without --csv (only the CSV file is written)",
                         hint="add --csv FILE, or drop --force")
    check_outputs(a.force, {"--csv": a.csv}, examples={"--csv": f"{a.experiment}.csv"})
    if a.trials is not None and a.trials < 1:
        raise InputError(f"--trials must be at least 1, got {a.trials}")
    if a.seed is not None and a.seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {a.seed}")
    if a.chunk_size is not None and a.chunk_size < 1:
        raise InputError(f"--chunk-size must be at least 1, got {a.chunk_size}")
    exp = get_experiment(a.experiment)
    with cli_executor(a) as ex:
        runner = Runner(ex, a.chunk_size, Progress(exp.name, a.quiet, unit="trials").count)
        kw = {"runner": runner} | ({} if a.trials is None else {"trials": a.trials}) \
            | ({} if a.seed is None else {"seed": a.seed})
        rows = exp.run(**kw)
    if not a.quiet:
        print(exp.format_table(rows))
    if a.csv:
        exp.to_csv(rows, a.csv, force=a.force)
        if not a.quiet:
            print(f"-> {a.csv}")
    return 0
