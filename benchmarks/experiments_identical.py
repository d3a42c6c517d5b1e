"""Check that the papers' experiments give the same bytes as before: CSVs and printed tables.

Two checks, both byte for byte:

* ``docs``: re-runs the experiments behind some of the committed tables in ``docs/data`` with
  their seeds and trial counts (the ones the benchmarks used) and compares the CSV text with
  the committed file::

      python benchmarks/experiments_identical.py docs [--only weima1994_explicit.csv,...] [--workers 2]

* ``docs-cli``: runs the command lines of docs/experiments/*.md, ``planecal simulate NAME
  --trials T --csv ...`` without ``--seed`` (every experiment's own seed is that of its committed
  table), and compares each CSV with the committed file (:data:`DOCS_CLI`)::

      python benchmarks/experiments_identical.py docs-cli [--only zhang2003_fig1.csv,...] [--workers 2]

* ``cli``: runs ``planecal simulate NAME --trials T --seed S --csv ...`` for every experiment
  with this source tree and with a reference tree (e.g. an export of the commit before a
  change: ``git archive BASE | tar -x -C /tmp/base``) and compares the CSV files and the
  printed tables::

      python benchmarks/experiments_identical.py cli --reference /tmp/base/src [--trials 2] [--seed 7]
          [--workers 2] [--only zhang2003-fig1,...]

  ``--workers`` runs this tree's side on a local Dask cluster (the reference side in-process).

Exit status 0 when everything is identical. Each side runs with one BLAS thread, as the
Monte-Carlo harness does.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "docs" / "data"


def _docs_jobs(runner):
    """Committed CSV -> a function producing its text (the benchmarks' seeds and trial counts)."""
    from planecal.sim.experiments import ueshiba2003 as U
    from planecal.sim.experiments import weima1994 as w
    from planecal.sim.experiments import zhang2003 as z

    dec = w.VARIANTS["decentered"]
    return {
        # benchmarks/weima1994_experiments.py: 20 trials, seed 1994
        "weima1994_explicit.csv": lambda: w.to_csv(w.run_3d(20, 1994, calibration=("Dis62", "Dis71"),
                                                            methods=("Mmatrix", "CMmatrix", "Classic"), config=dec,
                                                            runner=runner)),
        "weima1994_3d.csv": lambda: w.to_csv(w.run_3d(20, 1994, config=dec, runner=runner)),
        "weima1994_3d_p1e-5.csv": lambda: w.to_csv(w.run_3d(20, 1994, config=replace(dec, p1=1e-5, p2=1e-5),
                                                            runner=runner)),
        "weima1994_3d_zread.csv": lambda: w.to_csv(w.run_3d(20, 1994, config=replace(dec, z_sigma_mm=0.1),
                                                            runner=runner)),
        "weima1994_projection_radial.csv": lambda: w.to_csv(w.run_projection(20, 1994, config=w.VARIANTS["radial"],
                                                                             runner=runner)),
        # benchmarks/bench_rig.py experiments: 100 trials, the functions' seeds
        "ueshiba2003_fig7.csv": lambda: U.to_csv(U.fig7(trials=100, runner=runner)),
        "ueshiba2003_fig8.csv": lambda: U.to_csv(U.fig8(trials=100, runner=runner)),
        # benchmarks/zhang2003_experiments.py: 100 trials, master seed 2003 (+2: fig2a)
        "zhang2003_fig2a.csv": lambda: z.to_csv(z.fig2(trials=100, seed=2005, reading="principal-line",
                                                       runner=runner)),
    }


#: Committed CSV -> the ``planecal simulate`` experiment and trial count that reproduce it (default seed).
DOCS_CLI = {
    "zhang2003_fig1.csv": ("zhang2003-fig1", 100),
    "zhang2003_fig2a.csv": ("zhang2003-fig2", 100),
    "zhang2003_fig2b.csv": ("zhang2003-fig2-fixed-y0", 100),
    "zhang2003_table1.csv": ("zhang2003-table1", 100),  # DIFFERENT until re-run: rows 2, 3 (zhang2003.md)
    # ueshiba2003_fig5.csv, _fig6.csv: the same trials, but their sigma = 0 rows hold round-off (1e-12 px)
    # that changed with the arithmetic since they were made; the other rows are the same
    "ueshiba2003_fig7.csv": ("ueshiba2003-fig7", 100),
    "ueshiba2003_fig8.csv": ("ueshiba2003-fig8", 100),
    "weima1994_3d.csv": ("weima1994-3d", 20),
    "weima1994_3d_radial.csv": ("weima1994-3d-radial", 20),
    "weima1994_explicit.csv": ("weima1994-explicit", 20),
    "weima1994_points.csv": ("weima1994-points", 10),
    "weima1994_projection.csv": ("weima1994-projection", 20),
    "weima1994_projection_radial.csv": ("weima1994-projection-radial", 20),
}


def docs_cli(only: list[str], workers: int | None) -> int:
    bad = 0
    with tempfile.TemporaryDirectory(prefix="planecal-docs-cli-") as tmp:
        for name in only or list(DOCS_CLI):
            experiment, trials = DOCS_CLI[name]
            t0 = time.perf_counter()
            text, _ = _simulate(ROOT / "src", experiment, trials, None, Path(tmp), workers)
            same = text == (DATA / name).read_bytes()
            bad += not same
            print(f"{name}: planecal simulate {experiment} --trials {trials}: {'identical' if same else 'DIFFERENT'} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    return int(bad > 0)


def docs(only: list[str], workers: int | None) -> int:
    from planecal.sim.executor import open_executor
    from planecal.sim.harness import Runner

    bad = 0
    with open_executor(workers) as ex:
        jobs = _docs_jobs(Runner(ex))
        for name in only or list(jobs):
            t0 = time.perf_counter()
            text = jobs[name]()
            same = text == (DATA / name).read_text(encoding="utf-8")
            bad += not same
            print(f"{name}: {'identical' if same else 'DIFFERENT'} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return int(bad > 0)


def _simulate(src: Path, name: str, trials: int, seed: int | None, out: Path,
              workers: int | None) -> tuple[bytes, bytes]:
    """CSV bytes and printed table of ``planecal simulate`` (``seed`` None: the experiment's own)."""
    env = dict(os.environ, PYTHONPATH=str(src), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    csv = out / f"{name}.csv"
    cmd = [sys.executable, "-m", "planecal", "simulate", name, "--trials", str(trials), "--csv", str(csv)] \
        + ([] if seed is None else ["--seed", str(seed)]) + ([] if workers is None else ["--workers", str(workers)])
    p = subprocess.run(cmd, capture_output=True, env=env)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} (PYTHONPATH={src}) exited {p.returncode}: {p.stderr.decode()[-300:]}")
    table = p.stdout.replace(str(csv).encode(), b"CSV")  # the "-> path" line names the file
    return csv.read_bytes(), table


def cli(reference: Path, trials: int, seed: int, workers: int | None, only: list[str]) -> int:
    from planecal.sim.experiments import experiments

    names = only or list(experiments())
    bad = 0
    with tempfile.TemporaryDirectory(prefix="planecal-identical-") as tmp:
        a, b = Path(tmp, "reference"), Path(tmp, "this")
        a.mkdir()
        b.mkdir()
        for name in names:
            t0 = time.perf_counter()
            ref = _simulate(reference, name, trials, seed, a, None)
            mine = _simulate(ROOT / "src", name, trials, seed, b, workers)
            same_csv, same_table = ref[0] == mine[0], ref[1] == mine[1]
            bad += not (same_csv and same_table)
            print(f"{name}: CSV {'identical' if same_csv else 'DIFFERENT'} ({len(mine[0])} bytes), table "
                  f"{'identical' if same_table else 'DIFFERENT'} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return int(bad > 0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("docs", help="re-run committed docs/data tables")
    d.add_argument("--only", default="", help="comma-separated CSV names")
    d.add_argument("--workers", type=int, default=None, help="run on a local Dask cluster of N workers")
    dc = sub.add_parser("docs-cli", help="the command lines of docs/experiments against the committed tables")
    dc.add_argument("--only", default="", help="comma-separated CSV names")
    dc.add_argument("--workers", type=int, default=None, help="run on a local Dask cluster of N workers")
    c = sub.add_parser("cli", help="planecal simulate, this tree against a reference tree")
    c.add_argument("--reference", type=Path, required=True, help="the reference tree's src folder")
    c.add_argument("--trials", type=int, default=2)
    c.add_argument("--seed", type=int, default=7)
    c.add_argument("--workers", type=int, default=None, help="run this tree's side on N local Dask workers")
    c.add_argument("--only", default="", help="comma-separated experiment names")
    a = ap.parse_args()
    only = [s for s in a.only.split(",") if s]
    if a.cmd == "docs":
        return docs(only, a.workers)
    if a.cmd == "docs-cli":
        return docs_cli(only, a.workers)
    return cli(a.reference, a.trials, a.seed, a.workers, only)


if __name__ == "__main__":
    raise SystemExit(main())
