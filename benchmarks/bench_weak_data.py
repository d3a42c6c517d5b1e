"""planecal vs cv2.calibrateCamera on 200 weak data sets (issue 10; docs/benchmarks.md, "Weak data").

    python benchmarks/bench_weak_data.py [--sets 200] [--json docs/data/bench_weak_data.json]
    python benchmarks/bench_weak_data.py --report docs/data/bench_weak_data.json   # reprint a saved run

Each set is :func:`planecal.sim.weak.weak_dataset` ``(seed)`` for seed 0..N-1: small boards
(12-35 corners), partial hand-held views, 720p webcam lenses with k1 in [-0.35, 0.2]. Both tools
get the same float64 corners and estimate the same model (fx fy cx cy k1 k2 p1 p2 k3, zero skew:
OpenCV's default flags and planecal's default ``distortion``). Per set: the final RMS of each, the
error of fx fy cx cy against the truth (the Euclidean norm of the four errors, px), planecal's
error / sigma per parameter and the warnings of its result. "RMS <= OpenCV" allows 1e-6 relative
(the two optimisers' stopping tolerances: at one optimum the RMS agree to 1e-9).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cv2  # noqa: E402

import planecal  # noqa: E402
from planecal.sim.weak import weak_dataset  # noqa: E402

PARAMS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
RMS_TOL = 1e-6
K_TIE = 0.01  # K errors that differ by less than this fraction of planecal's sigma(K) are a tie


def run_set(seed: int) -> dict:
    ds = weak_dataset(seed)
    obs = ds.observations
    truth = dict(zip(ds.camera.param_names, ds.camera.params.tolist()))
    row: dict = {"seed": seed, "views": len(obs), "corners": len(ds.board), "points": obs.n_points,
                 "k1": truth["k1"], "sigma": ds.sigma}
    o = [v.object_points.astype(np.float64) for v in obs.views]
    i = [v.image_points.astype(np.float64) for v in obs.views]
    t0 = time.perf_counter()
    try:
        rms, K, d, _, _ = cv2.calibrateCamera(o, i, obs.image_size, None, None)
        row["cv_rms"] = float(rms)
        row["cv_K_err"] = float(np.linalg.norm([K[0, 0] - truth["fx"], K[1, 1] - truth["fy"],
                                                K[0, 2] - truth["cx"], K[1, 2] - truth["cy"]]))
        row["cv_fx"] = float(K[0, 0])
    except cv2.error as exc:
        row["cv_error"] = str(exc).strip().splitlines()[-1][:120]
    row["cv_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        r = planecal.calibrate(obs)
        row["pc_rms"] = r.rms
        row["pc_K_err"] = float(np.linalg.norm([r.params[n] - truth[n] for n in ("fx", "fy", "cx", "cy")]))
        row["pc_fx"] = r.params["fx"]
        row["pc_K_sigma"] = float(np.linalg.norm([r.std[n] for n in ("fx", "fy", "cx", "cy")]))
        row["z"] = {n: (r.params[n] - truth[n]) / r.std[n] for n in PARAMS if r.std[n] > 0}
        row["warnings"] = r.warnings
        row["start"] = r.init.get("start")
        row["starts_refined"] = sum(1 for s in r.init.get("starts", []) if "cost" in s)
    except planecal.PlanecalError as exc:
        row["pc_error"] = f"{type(exc).__name__}: {exc.message[:160]}"
    row["pc_s"] = time.perf_counter() - t0
    if "pc_rms" in row and "cv_rms" in row and row["pc_K_err"] > row["cv_K_err"] + K_TIE * row["pc_K_sigma"]:
        # where OpenCV's K lies nearer the truth: which minimum does the truth itself lead to?
        try:
            t = planecal.calibrate(obs, initial_camera=ds.camera)
            row["truth_start_rms"] = t.rms
            row["truth_start_K_err"] = float(np.linalg.norm([t.params[n] - truth[n] for n in ("fx", "fy", "cx", "cy")]))
        except planecal.PlanecalError as exc:
            row["truth_start_error"] = f"{type(exc).__name__}: {exc.message[:160]}"
    return row


def kinds(warnings: list[str]) -> set[str]:
    """What the warnings flag, by kind."""
    out = set()
    for w in warnings:
        if "standard deviations are unreliable" in w:
            out.add("sigma unreliable")
        elif "lens distortion is not determined" in w:
            out.add("distortion at the corners")
        elif w.startswith(("cx ", "cy ")):
            out.add("principal point")
        elif "poorly determined" in w:
            out.add("focal length")
        elif "not determined separately" in w:
            out.add("correlation")
        elif "principal point" in w and "outside" in w:
            out.add("principal point outside the image")
        else:
            out.add("other")
    return out


def summarise(rows: list[dict]) -> dict:
    both = [r for r in rows if "pc_rms" in r and "cv_rms" in r]
    pc_only = [r for r in rows if "pc_rms" in r and "cv_rms" not in r]
    cv_only = [r for r in rows if "cv_rms" in r and "pc_rms" not in r]
    neither = [r for r in rows if "cv_rms" not in r and "pc_rms" not in r]
    worse = [r for r in both if r["pc_rms"] > r["cv_rms"] * (1 + RMS_TOL)]
    lower = [r for r in both if r["pc_rms"] < r["cv_rms"] * (1 - RMS_TOL)]
    # "no larger": planecal's error exceeds OpenCV's by less than 1 % of its standard deviation
    # (two runs to the same optimum differ by their stopping rules, ~1e-5 relative: a tie, not a loss)
    k_ok = [r for r in both if r["pc_K_err"] <= r["cv_K_err"] + K_TIE * r["pc_K_sigma"]]
    flagged = [r for r in rows if "pc_rms" in r and r["warnings"]]
    clean = [r for r in rows if "pc_rms" in r and not r["warnings"]]
    kind_count: dict[str, int] = {}
    for r in flagged:
        for k in kinds(r["warnings"]):
            kind_count[k] = kind_count.get(k, 0) + 1

    def zstats(rs):
        out = {}
        for n in PARAMS:
            z = np.array([r["z"][n] for r in rs if n in r.get("z", {})])
            if len(z):
                out[n] = {"mean": float(np.mean(z)), "std": float(np.std(z)), "n": len(z)}
        return out

    return {
        "sets": len(rows), "both": len(both), "planecal_only": len(pc_only), "opencv_only": len(cv_only),
        "neither": len(neither), "pc_worse_rms": [r["seed"] for r in worse], "pc_lower_rms": len(lower),
        "pc_K_not_worse": len(k_ok), "pc_K_worse": [r["seed"] for r in both if r not in k_ok],
        # of those, the sets where the bundle started from the true camera ends at planecal's minimum
        "truth_start_same": [r["seed"] for r in both if r not in k_ok and "truth_start_rms" in r
                             and abs(r["truth_start_rms"] - r["pc_rms"]) <= RMS_TOL * r["pc_rms"]],
        "truth_start_lower": [r["seed"] for r in both if r not in k_ok and "truth_start_rms" in r
                              and r["truth_start_rms"] < r["pc_rms"] * (1 - RMS_TOL)],
        "median_K_err": {"planecal": float(np.median([r["pc_K_err"] for r in both])),
                         "opencv": float(np.median([r["cv_K_err"] for r in both]))},
        "gross_K_err_100px": {"planecal": sum(r["pc_K_err"] > 100 for r in both),
                              "opencv": sum(r["cv_K_err"] > 100 for r in both)},
        "z_all": zstats([r for r in rows if "z" in r]), "z_flagged": zstats(flagged), "z_clean": zstats(clean),
        "flagged": len(flagged), "clean": len(clean), "flag_kinds": kind_count,
        "pc_errors": {r["seed"]: r["pc_error"] for r in rows if "pc_error" in r},
        "cv_errors": {r["seed"]: r["cv_error"] for r in rows if "cv_error" in r},
        "time_s": {"planecal_median": float(np.median([r["pc_s"] for r in rows])),
                   "opencv_median": float(np.median([r["cv_s"] for r in rows]))},
    }


def markdown(s: dict) -> str:
    n = s["both"]
    lines = [
        "| sets | both solved | planecal only | OpenCV only | neither |", "|---|---|---|---|---|",
        f"| {s['sets']} | {n} | {s['planecal_only']} | {s['opencv_only']} | {s['neither']} |", "",
        "| on the sets both solved | planecal | OpenCV |", "|---|---|---|",
        f"| final RMS lower by > 1e-6 | {s['pc_lower_rms']} | {len(s['pc_worse_rms'])} |",
        f"| fx fy cx cy error <= the other's | {s['pc_K_not_worse']} ({s['pc_K_not_worse'] / max(n, 1):.1%}) | "
        f"{n - s['pc_K_not_worse']} sets where OpenCV's is smaller |",
        f"| of those, started from the true camera: planecal's minimum / a lower one | "
        f"{len(s.get('truth_start_same', []))} / {len(s.get('truth_start_lower', []))} | |",
        f"| median fx fy cx cy error (px) | {s['median_K_err']['planecal']:.2f} | {s['median_K_err']['opencv']:.2f} |",
        f"| fx fy cx cy error > 100 px | {s['gross_K_err_100px']['planecal']} | {s['gross_K_err_100px']['opencv']} |",
        "",
        "| parameter | error/σ mean (all) | std (all) | std (no warning) | std (with warnings) |",
        "|---|---|---|---|---|",
    ]
    for p in PARAMS:
        a, c, f = s["z_all"].get(p), s["z_clean"].get(p), s["z_flagged"].get(p)
        if a:
            cs = f"{c['std']:.2f} ({c['n']})" if c else "-"
            fs = f"{f['std']:.2f} ({f['n']})" if f else "-"
            lines.append(f"| {p} | {a['mean']:+.2f} | {a['std']:.2f} | {cs} | {fs} |")
    lines += ["", f"Warnings: {s['flagged']} of {s['flagged'] + s['clean']} results carry some; by kind: "
              + ", ".join(f"{k} {v}" for k, v in sorted(s["flag_kinds"].items(), key=lambda kv: -kv[1])) + "."]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=200)
    ap.add_argument("--json", default=None, help="write the rows and the summary here")
    ap.add_argument("--report", default=None, help="reprint the summary of a saved run")
    a = ap.parse_args(argv)
    cv2.setNumThreads(1)
    if a.report:  # the summary again from the saved rows (with this version's summary rules)
        print(markdown(summarise(json.loads(Path(a.report).read_text())["rows"])))
        return 0
    rows = []
    for seed in range(a.sets):
        rows.append(run_set(seed))
        r = rows[-1]
        print(f"{seed:3d} pc {r.get('pc_rms', float('nan')):.4f} cv {r.get('cv_rms', float('nan')):.4f} "
              f"dK pc {r.get('pc_K_err', float('nan')):7.2f} cv {r.get('cv_K_err', float('nan')):7.2f}", flush=True)
    s = summarise(rows)
    if a.json:
        Path(a.json).write_text(json.dumps({"summary": s, "rows": rows}, indent=1) + "\n")
    print(markdown(s))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
