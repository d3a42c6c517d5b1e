"""Full Monte-Carlo reproduction of the simulations of Zhang Yong-jun et al. 2003, §3.1.

Runs E1 (Fig. 1), E2 (Fig. 2, both readings), E3 (Table 1) and, unless ``--skip-e4``, the E4
simulation of Table 2, with 100 trials per swept value by default, and writes

* ``docs/data/zhang2003_{fig1,fig2a,fig2b,table1}.csv`` (columns of
  :func:`planecal.sim.experiments.zhang2003.to_csv`) and ``..._diagnostics.csv`` next to
  them (bias, normalised RMS, effective trial counts);
* ``docs/data/zhang2003_table2_sim.csv`` (E4) and ``docs/data/zhang2003_crlb_tilt.csv`` (the
  bound of 5 views versus their tilt);
* ``docs/figures/zhang2003_{fig1,fig2,table1}.png`` (ours vs CRLB vs the paper).

Usage::

    python benchmarks/zhang2003_experiments.py [--trials 100] [--workers 2] [--skip-e4]

``--workers N`` runs the trials on a local Dask cluster of N processes (``--scheduler ADDRESS``:
an existing cluster; both need ``planecal[distributed]``); the tables are the same bytes as
in-process. It prints every table and the "within 15 % of the CRLB" check.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _tails(label: str, summary) -> str:
    """Per-trial diagnosis of a random-pose row: bias, tails of e/crlb, spread of the bounds."""
    from scipy import stats

    lines = [f"  {label}: {summary.n_ok} successful trials, {len(summary.failures)} failures"]
    for k, q in enumerate(summary.names):
        e, b = summary.errors[:, k], summary.bounds[:, k]
        ok = np.isfinite(b)
        z = e[ok] / b[ok]
        bq = np.quantile(b, [0.0, 0.5, 0.9, 1.0])
        top = np.sort(b**2)[-5:].sum() / np.sum(b**2) if np.all(ok) else float("nan")
        m = b <= np.quantile(b, 0.9)
        big = b > 1000.0
        big_rms = np.sqrt(np.mean(e[big] ** 2)) if np.any(big) else 0.0
        lines.append(
            f"    {q}: bias {e.mean():+.2f} px (s.e. {e.std(ddof=1) / np.sqrt(len(e)):.2f}); e/crlb: rms "
            f"{np.sqrt(np.mean(z**2)):.3f}, kurtosis {stats.kurtosis(z, fisher=False):.2f}, max |.| "
            f"{np.abs(z).max():.2f}; crlb min/median/90%/max {bq[0]:.1f}/{bq[1]:.1f}/{bq[2]:.1f}/{bq[3]:.4g} px; "
            f"5 largest crlb^2 carry {top:.0%}; rms/crlb without the 10% largest bounds "
            f"{np.sqrt(np.mean(e[m] ** 2) / np.mean(b[m] ** 2)):.3f}; trials with crlb > 1000 px: "
            f"{int(np.sum(big))}, their rms {big_rms:.1f} px")
    return "\n".join(lines)


def _run(name: str, trials: int, seed: int, e4_trials: int, runner=None):
    from planecal.sim.experiments import zhang2003 as z

    t0 = time.perf_counter()
    if name == "fig1":
        out = z.fig1(trials=trials, seed=seed + 1, runner=runner)
    elif name == "fig2a":
        out = z.fig2(trials=trials, seed=seed + 2, reading="principal-line", runner=runner)
    elif name == "fig2b":
        out = z.fig2(trials=trials, seed=seed + 3, reading="fixed-y0", runner=runner)
    elif name == "table1":
        summ: list = []
        out = z.table1(trials=trials, seed=seed + 4, summaries=summ, runner=runner)
        out = (out, [_tails(f"n_images={r.value:g}", s) for r, s in zip(out, summ) if min(
            r.f_neff, r.x0_neff, r.y0_neff) < 20])
    elif name == "table2":
        out = z.table2_sim(trials=e4_trials, seed=seed + 5, runner=runner)
    else:
        raise ValueError(name)
    return name, out, time.perf_counter() - t0


def _confirm(cells: list[tuple[str, float]], trials: int, seed: int, runner=None) -> list:
    """Re-run single cells (experiment, swept value) with more trials and an independent seed."""
    from planecal.sim.experiments import zhang2003 as z

    out = []
    for k, (name, v) in enumerate(cells):
        sd = seed + 1000 + k
        if name == "fig1":
            rows = z.fig1(trials=trials, seed=sd, sigmas=[v], runner=runner)
        elif name in ("fig2a", "fig2b"):
            rows = z.fig2(trials=trials, seed=sd, offsets=[v],
                          reading="principal-line" if name == "fig2a" else "fixed-y0", runner=runner)
        elif name == "table1":
            summ: list = []
            rows = z.table1(trials=trials, seed=sd, n_images=[int(v)], summaries=summ, runner=runner)
            print(_tails(f"re-run n_images={v:g}", summ[0]))
        else:
            raise ValueError(f"cannot confirm {name}")
        out.append((name, rows[0]))
    return out


def _confirm_csv(confirmed, path: Path) -> None:
    from planecal.sim.harness import write_csv

    cols = ["f_rms", "x0_rms", "y0_rms", "f_crlb", "x0_crlb", "y0_crlb", "failures", "trials", "f_nrms", "x0_nrms",
            "y0_nrms", "f_neff", "x0_neff", "y0_neff"]
    write_csv(["experiment", "variable", "value"] + cols,
              [[name, r.variable, f"{r.value:g}"] + [f"{getattr(r, c):.6g}" for c in cols] for name, r in confirmed],
              path, force=True)


def _check_15(rows) -> list[str]:
    """Rows/quantities where rms/crlb is outside [0.85, 1.15], with the 95 % sampling interval."""
    from scipy import stats

    bad = []
    for r in rows:
        for q in ("f", "x0", "y0"):
            ratio = r.ratio(q)
            nu = getattr(r, f"{q}_neff")
            lo, hi = np.sqrt(stats.chi2.ppf([0.025, 0.975], nu) / nu)
            if not (0.85 <= ratio <= 1.15):
                bad.append(f"  {r.variable}={r.value:g} {q}: rms/crlb = {ratio:.3f} "
                           f"(95 % sampling interval of an efficient estimator [{lo:.2f}, {hi:.2f}], "
                           f"n_eff {nu:.1f}; normalised rms {getattr(r, f'{q}_nrms'):.3f}; "
                           f"bias {getattr(r, f'{q}_bias'):+.3f} px)")
    return bad


def _plot(results, figdir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    qs = ("f", "x0", "y0")
    labels = {"f": "f", "x0": "x0", "y0": "y0"}
    if "fig1" in results:
        rows = results["fig1"]
        x = [r.value for r in rows]
        fig, ax = plt.subplots(1, 3, figsize=(12, 3.8), sharey=True)
        for a, q in zip(ax, qs):
            a.plot(x, [getattr(r, f"{q}_rms") for r in rows], "o-", label="planecal (RMS, 100 trials)")
            a.plot(x, [getattr(r, f"{q}_crlb") for r in rows], "k--", label="Cramér-Rao bound")
            a.set_title(f"E1: RMS error of {labels[q]}")
            a.set_xlabel("image noise sigma (px)")
            a.grid(alpha=0.3)
        ax[0].set_ylabel("RMS error (px)")
        ax[0].legend()
        fig.suptitle("Zhang Y-J 2003 Fig. 1 reproduced: 5 fixed images, 500 points, 8-parameter interior model")
        fig.tight_layout()
        fig.savefig(figdir / "zhang2003_fig1.png", dpi=110)
        plt.close(fig)
    if "fig2a" in results or "fig2b" in results:
        fig, ax = plt.subplots(1, 3, figsize=(12, 3.8), sharey=True)
        for key, style, lab in (("fig2a", "o-", "y0 on image 1's principal line"), ("fig2b", "s-", "y0 = 515 fixed")):
            if key not in results:
                continue
            rows = results[key]
            x = [r.value for r in rows]
            for a, q in zip(ax, qs):
                line, = a.plot(x, [getattr(r, f"{q}_rms") for r in rows], style, label=f"planecal, {lab}")
                a.plot(x, [getattr(r, f"{q}_crlb") for r in rows], "--", color=line.get_color(), alpha=0.7,
                       label=f"CRLB, {lab}")
        for a, q in zip(ax, qs):
            a.axhline(1.0, color="grey", lw=0.8, ls=":")
            a.set_title(f"E2: RMS error of {labels[q]}")
            a.set_xlabel("principal-point displacement (px)")
            a.grid(alpha=0.3)
            a.set_ylim(bottom=0)
        ax[0].set_ylabel("RMS error (px), sigma = 0.3 px")
        ax[0].legend(fontsize=7)
        fig.suptitle("Zhang Y-J 2003 Fig. 2 reproduced (paper: principal-point errors 'all below 1 pixel', dotted)")
        fig.tight_layout()
        fig.savefig(figdir / "zhang2003_fig2.png", dpi=110)
        plt.close(fig)
    if "table1" in results:
        rows = results["table1"]
        x = [r.value for r in rows]
        fig, ax = plt.subplots(1, 3, figsize=(12, 3.8), sharey=True)
        for a, q in zip(ax, qs):
            a.semilogy(x, [getattr(r, f"{q}_rms") for r in rows], "o-", label="planecal (RMS)")
            a.semilogy(x, [getattr(r, f"{q}_crlb") for r in rows], "k--", label="CRLB (rms over trials)")
            a.semilogy(x, [getattr(r, f"{q}_paper") for r in rows], "r^:", label="paper, Table 1")
            a.set_title(f"E3: RMS error of {labels[q]}")
            a.set_xlabel("number of images")
            a.grid(alpha=0.3, which="both")
        ax[0].set_ylabel("RMS error (px), sigma = 0.5 px")
        ax[0].legend()
        fig.suptitle("Zhang Y-J 2003 Table 1 reproduced: random poses (tilt 15-35 deg) per trial")
        fig.tight_layout()
        fig.savefig(figdir / "zhang2003_table1.png", dpi=110)
        plt.close(fig)


def _table2_csv(summary, path: Path) -> None:
    from planecal.sim.harness import write_csv

    write_csv(["param", "truth", "rms", "mean_std", "crlb", "paper_std", "trials", "failures", "sigma0_mean",
               "points_per_view"],
              [[r.name, f"{r.truth:.10g}", f"{r.rms:.6g}", f"{r.mean_std:.6g}", f"{r.crlb:.6g}", f"{r.paper_std:.6g}",
                summary.trials, summary.failures, f"{summary.sigma0_mean:.6g}", f"{summary.points_per_view:.1f}"]
               for r in summary.rows], path, force=True)


def _tilt_table(path: Path | None) -> str:
    """CRLB of f, x0, y0 vs the tilt of 5 views (8- and 4-parameter interior models), sigma 0.5."""
    from planecal.sim.experiments import zhang2003 as z
    from planecal.sim.harness import write_csv

    rows8 = z.crlb_vs_tilt()
    rows4 = z.crlb_vs_tilt(free=("fx", "fy", "cx", "cy"))
    records = []
    lines = ["CRLB (px) of 5 views at equal tilt, sigma 0.5 px; 8-parameter | 4-parameter (no distortion) model",
             f"{'tilt':>5} | {'f':>6} {'x0':>6} {'y0':>6} | {'f':>6} {'x0':>6} {'y0':>6} | visible"]
    for a, b in zip(rows8, rows4):
        records.append([f"{a.tilt_deg:g}", f"{a.f:.4f}", f"{a.x0:.4f}", f"{a.y0:.4f}", f"{b.f:.4f}", f"{b.x0:.4f}",
                        f"{b.y0:.4f}", f"{a.min_visible:.3f}"])
        lines.append(f"{a.tilt_deg:5g} | {a.f:6.2f} {a.x0:6.2f} {a.y0:6.2f} | {b.f:6.2f} {b.x0:6.2f} {b.y0:6.2f} | "
                     f"{a.min_visible:.2f}")
    if path is not None:
        write_csv(["tilt_deg", "f_crlb", "x0_crlb", "y0_crlb", "f_crlb_4par", "x0_crlb_4par", "y0_crlb_4par",
                   "min_visible"], records, path, force=True)
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100, help="trials per swept value (paper: 100)")
    ap.add_argument("--e4-trials", type=int, default=20, help="trials of the E4 (Table 2) simulation")
    ap.add_argument("--seed", type=int, default=2003, help="master seed")
    ap.add_argument("--workers", type=int, default=None, help="run the trials on a local Dask cluster of N processes")
    ap.add_argument("--scheduler", default=None, help="run the trials on the Dask cluster at this address")
    ap.add_argument("--skip-e4", action="store_true", help="do not run the slow E4 simulation")
    ap.add_argument("--only", default="fig1,fig2a,fig2b,table1,table2", help="comma-separated experiments")
    ap.add_argument("--suffix", default="", help="suffix of the output names (e.g. _400 for a longer run)")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--confirm-trials", type=int, default=1000,
                    help="re-run every cell outside 15 %% of the CRLB with this many trials (0: do not)")
    ap.add_argument("--confirm", default="",
                    help="cells to re-run, e.g. fig1:0.3,table1:2 (default: the cells outside 15 %%)")
    args = ap.parse_args(argv)

    from planecal.sim.experiments import zhang2003 as z

    names = [n for n in args.only.split(",") if n]
    if args.skip_e4 and "table2" in names:
        names.remove("table2")
    from planecal.sim.executor import open_executor
    from planecal.sim.harness import Runner

    t0 = time.perf_counter()
    results, times = {}, {}
    executor = open_executor(args.workers, args.scheduler, echo=lambda m: print(m, file=sys.stderr))
    runner = Runner(executor)
    for n in names:
        _, out, dt = _run(n, args.trials, args.seed, args.e4_trials, runner)
        results[n], times[n] = out, dt
        print(f"{n}: {dt:.0f} s", file=sys.stderr)

    data = ROOT / "docs" / "data"
    figs = ROOT / "docs" / "figures"
    if not args.no_write:
        data.mkdir(parents=True, exist_ok=True)
        figs.mkdir(parents=True, exist_ok=True)
    titles = {
        "fig1": "E1 / Fig. 1: 5 fixed images, RMS error vs noise (px)",
        "fig2a": "E2 / Fig. 2, reading 1: x0 = 650 + d, y0 on image 1's principal line; sigma 0.3 px",
        "fig2b": "E2 / Fig. 2, reading 2: x0 = 650 + d, y0 = 515; sigma 0.3 px",
        "table1": "E3 / Table 1: random poses, sigma 0.5 px",
    }
    flagged: list[tuple[str, float]] = []
    tails = []
    if "table1" in results:
        results["table1"], tails = results["table1"]
    for n in ("fig1", "fig2a", "fig2b", "table1"):
        if n not in results:
            continue
        rows = results[n]
        print(f"\n{titles[n]}  [{times[n]:.0f} s]")
        print(z.format_table(rows))
        bad = _check_15(rows)
        flagged += sorted({(n, r.value) for r in rows if any(not 0.85 <= r.ratio(q) <= 1.15 for q in z.QUANTITIES)})
        print("within 15 % of the CRLB everywhere" if not bad else "outside 15 % of the CRLB:")
        for b in bad:
            print(b)
        if n == "table1" and tails:
            print("diagnosis of the rows with few effective trials (min n_eff < 20):")
            print("\n".join(tails))
        fails = [m for r in rows for m in r.failure_messages]
        if fails:
            kinds: dict[str, int] = {}
            for m in fails:
                k = m.split(":")[1].strip()
                kinds[k] = kinds.get(k, 0) + 1
            print(f"failures: {len(fails)} ({kinds}); first: {fails[0]}")
        if not args.no_write:
            z.to_csv(rows, data / f"zhang2003_{n}{args.suffix}.csv", force=True)
            z.to_csv(rows, data / f"zhang2003_{n}{args.suffix}_diagnostics.csv", force=True, diagnostics=True)
    if "table2" in results:
        print(f"\n[{times['table2']:.0f} s]")
        print(z.format_table2(results["table2"]))
        if not args.no_write:
            _table2_csv(results["table2"], data / f"zhang2003_table2_sim{args.suffix}.csv")
    if args.confirm:
        flagged = [(c.split(":")[0], float(c.split(":")[1])) for c in args.confirm.split(",") if c]
    if flagged and args.confirm_trials > 0:
        t1 = time.perf_counter()
        confirmed = _confirm(flagged, args.confirm_trials, args.seed, runner)
        print(f"\nre-run of the cells outside 15 %, {args.confirm_trials} trials each, independent seeds "
              f"[{time.perf_counter() - t1:.0f} s]")
        for name, r in confirmed:
            print(f"{name}: " + z.format_table([r]).splitlines()[-1].strip()
                  + "  nrms " + " ".join(f"{getattr(r, q + '_nrms'):.3f}" for q in z.QUANTITIES)
                  + "  n_eff " + " ".join(f"{getattr(r, q + '_neff'):.0f}" for q in z.QUANTITIES))
        if not args.no_write:
            _confirm_csv(confirmed, data / f"zhang2003_confirm{args.suffix}.csv")
    if not args.no_write and not args.suffix:
        _plot(results, figs)
    print("\n" + _tilt_table(None if args.no_write else data / "zhang2003_crlb_tilt.csv"))
    executor.close()
    print(f"\ntotal {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
