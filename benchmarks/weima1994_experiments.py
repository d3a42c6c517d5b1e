"""Full runs of the Wei & Ma 1994 §V experiments on the synthetic replica (docs/experiments/weima1994.md).

Writes (``docs/data``, ``docs/figures``; columns of :func:`planecal.sim.experiments.weima1994.to_csv`):

* ``weima1994_3d.csv`` -- E2 / Fig. 6 (and E1a), calibration planes Dis36 + Dis71, all seven
  methods, the default (decentered) replica; ``weima1994_3d_radial.csv`` the pure radial
  replica; ``weima1994_3d_p1e-5.csv`` the suggested decentering magnitude (1e-5 mm^-1);
  ``weima1994_3d_zread.csv`` the default replica with 0.1 mm errors in the plane Z readings;
* ``weima1994_explicit.csv`` -- Fig. 5: M-matrix, C'M-matrix (Dis58 correction), Classic,
  calibration planes Dis62 + Dis71;
* ``weima1994_pairs.csv`` -- E1: TP1, TP2, TP2pers, Classic, Tsai for all 105 calibration pairs;
* ``weima1994_points.csv`` -- E3 / Fig. 7 (test plane Dis56);
* ``weima1994_projection.csv`` (and ``_radial``) -- E5 / Fig. 8;
* figures ``weima1994_fig5.png``, ``_fig6.png``, ``_fig6_radial.png``, ``_fig7.png``,
  ``_fig8.png``, ``_e1_pairs.png``.

Usage::

    python benchmarks/weima1994_experiments.py [--trials 20] [--pair-trials 2] [--quick] [--force]
        [--workers N | --scheduler ADDRESS]

It prints every table with the paper's conclusions beside ours. One BLAS thread is used (the
small dense solves of the two-plane LM slow down with several threads on a loaded machine).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

STYLE = {
    "TP1": dict(color="0.6", ls=":", marker="."),
    "TP2": dict(color="tab:blue", ls="--", marker="x"),
    "TP2pers": dict(color="tab:blue", ls="-", marker="o"),
    "Classic": dict(color="tab:red", ls="-", marker="s"),
    "Tsai": dict(color="tab:green", ls="-", marker="^"),
    "Mmatrix": dict(color="0.3", ls=":", marker="+"),
    "CMmatrix": dict(color="tab:purple", ls="--", marker="d"),
}


def _plot_planes(rows, path: Path, title: str, unit: str, log: bool = True) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    suffix = "mm" if unit == "mm" else "px"
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    methods = list(dict.fromkeys(r.method for r in rows))
    for ax, (stat, name) in zip(axes, (("mean", "(a) average"), ("std", "(b) standard deviation"),
                                       ("max", "(c) maximum"))):
        for m in methods:
            rr = [r for r in rows if r.method == m]
            ax.plot([r.plane_z_cm for r in rr], [getattr(r, f"{stat}_{suffix}") for r in rr], label=m,
                    **STYLE.get(m, {}))
        ax.set_xlabel("plane Z (cm)")
        ax.set_ylabel(f"{name.split(') ')[1]} error ({unit})")
        ax.set_title(name)
        if log:
            ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_points(rows, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    methods = list(dict.fromkeys(r.method for r in rows))
    for ax, (stat, name) in zip(axes, (("mean", "(a) average"), ("std", "(b) standard deviation"),
                                       ("max", "(c) maximum"))):
        for m in methods:
            rr = sorted((r for r in rows if r.method == m and np.isfinite(r.mean_mm)), key=lambda r: r.n_points)
            ax.plot([r.n_points for r in rr], [getattr(r, f"{stat}_mm") for r in rr], label=m, **STYLE.get(m, {}))
        ax.axvline(18, color="k", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("calibration points on Dis36 + Dis71 (total)")
        ax.set_ylabel(f"{name.split(') ')[1]} error on Dis56 (mm)")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_pairs(rows, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    key = {(r.z1_cm, r.z2_cm, r.plane_z_cm, r.method): r for r in rows}
    dist, ratio_mean, ratio_max = [], [], []
    for (a, b, z, m), r in key.items():
        if m != "TP2":
            continue
        p = key[(a, b, z, "TP2pers")]
        d = max(a - z, z - b, 0.0)
        dist.append(d)
        ratio_mean.append(p.mean_mm / r.mean_mm)
        ratio_max.append(p.max_mm / r.max_mm)
    dist, ratio_mean, ratio_max = map(np.asarray, (dist, ratio_mean, ratio_max))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, rat, name in ((axes[0], ratio_mean, "mean"), (axes[1], ratio_max, "maximum")):
        ax.scatter(dist + np.random.default_rng(0).uniform(-0.3, 0.3, len(dist)), rat, s=6, alpha=0.35)
        ds = np.unique(dist)
        ax.plot(ds, [np.median(rat[dist == d]) for d in ds], "k-", lw=1.5, label="median")
        ax.axhline(1.0, color="r", lw=0.8)
        ax.set_xlabel("test plane outside the calibration pair by (cm); 0 = between")
        ax.set_ylabel(f"TP2pers / TP2, {name} 3-D error")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    from planecal.sim.experiments import weima1994 as w

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=20, help="noise realisations per experiment (default 20)")
    ap.add_argument("--pair-trials", type=int, default=2, help="noise realisations of the pair sweep (default 2)")
    ap.add_argument("--seed", type=int, default=1994)
    ap.add_argument("--quick", action="store_true", help="2 trials, 12 pairs: a smoke run (outputs to /tmp)")
    ap.add_argument("--force", action="store_true", help="overwrite existing outputs")
    ap.add_argument("--workers", type=int, default=None, help="run the trials on a local Dask cluster of N processes")
    ap.add_argument("--scheduler", default=None, help="run the trials on the Dask cluster at this address")
    a = ap.parse_args()
    from planecal.sim.executor import open_executor
    from planecal.sim.harness import Runner

    executor = open_executor(a.workers, a.scheduler, echo=print)
    R = Runner(executor)
    data = ROOT / "docs" / "data"
    figs = ROOT / "docs" / "figures"
    if a.quick:
        a.trials, a.pair_trials = 2, 1
        data = figs = Path("/tmp/weima1994_quick")
        data.mkdir(exist_ok=True)
        a.force = True
    data.mkdir(parents=True, exist_ok=True)
    figs.mkdir(parents=True, exist_ok=True)
    T, S = a.trials, a.seed
    dec, rad = w.VARIANTS["decentered"], w.VARIANTS["radial"]
    t_all = time.perf_counter()

    def step(label, fn, csv_name, plot=None):
        t0 = time.perf_counter()
        rows = fn()
        dt = time.perf_counter() - t0
        print(f"\n===== {label} ({dt:.1f} s) =====")
        print(w.format_table(rows))
        w.to_csv(rows, data / csv_name, force=a.force)
        print(f"-> {data / csv_name}")
        if plot is not None:
            plot(rows)
        return rows

    step("E2 / Fig. 6: Dis36 + Dis71, decentered replica", lambda: w.run_3d(T, S, config=dec, runner=R),
         "weima1994_3d.csv",
         lambda r: _plot_planes(r, figs / "weima1994_fig6.png",
                                f"3-D error, calibration planes Dis36 + Dis71 ({T} trials).\n{dec.describe()}", "mm"))
    step("E2 / Fig. 6: Dis36 + Dis71, pure radial replica", lambda: w.run_3d(T, S, config=rad, runner=R),
         "weima1994_3d_radial.csv",
         lambda r: _plot_planes(r, figs / "weima1994_fig6_radial.png",
                                f"3-D error, calibration planes Dis36 + Dis71 ({T} trials).\n{rad.describe()}", "mm"))
    step("E2: the suggested decentering magnitude 1e-5 mm^-1",
         lambda: w.run_3d(T, S, config=replace(dec, p1=1e-5, p2=1e-5), runner=R), "weima1994_3d_p1e-5.csv")
    step("E2: decentered replica with 0.1 mm errors in the plane Z readings",
         lambda: w.run_3d(T, S, config=replace(dec, z_sigma_mm=0.1), runner=R), "weima1994_3d_zread.csv")
    step("Fig. 5: explicit methods, Dis62 + Dis71",
         lambda: w.run_3d(T, S, calibration=("Dis62", "Dis71"), methods=("Mmatrix", "CMmatrix", "Classic"),
                          config=dec, runner=R), "weima1994_explicit.csv",
         lambda r: _plot_planes(r, figs / "weima1994_fig5.png",
                                f"3-D error of the explicit methods, calibration planes Dis62 + Dis71, C'M correction "
                                f"from Dis58 ({T} trials).\n{dec.describe()}", "mm"))
    pairs = None if not a.quick else list(w.DEFAULT_PAIRS) + [(40, 44), (46, 65)]
    step("E1: pair sweep", lambda: w.run_pairs(a.pair_trials, S, pairs=pairs,
                                                methods=("TP1", "TP2", "TP2pers", "Classic", "Tsai"), config=dec,
                                                runner=R),
         "weima1994_pairs.csv",
         lambda r: _plot_pairs(r, figs / "weima1994_e1_pairs.png",
                               f"E1: effect of the perspectivity, all calibration pairs ({a.pair_trials} trial(s)). "
                               f"\n{dec.describe()}"))
    step("E3 / Fig. 7: number of calibration points", lambda: w.run_points(max(T // 2, 1), S, config=dec, runner=R),
         "weima1994_points.csv",
         lambda r: _plot_points(r, figs / "weima1994_fig7.png",
                                f"3-D error on Dis56 vs the number of calibration points ({max(T // 2, 1)} trials). "
                                f"\n{dec.describe()}"))
    step("E5 / Fig. 8: generating image coordinates", lambda: w.run_projection(T, S, config=dec, runner=R),
         "weima1994_projection.csv",
         lambda r: _plot_planes(r, figs / "weima1994_fig8.png",
                                f"errors of the generated image coordinates, Dis36 + Dis71 ({T} trials).\n"
                                f"{dec.describe()}", "px"))
    step("E5: pure radial replica", lambda: w.run_projection(T, S, config=rad, runner=R),
         "weima1994_projection_radial.csv")
    executor.close()
    print(f"\ntotal {time.perf_counter() - t_all:.0f} s")


if __name__ == "__main__":
    main()
