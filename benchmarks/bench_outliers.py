"""Outlier rejection (``reject_outliers=K``, issue 10 item 3): what it removes on clean and on
contaminated data, single cameras and rigs (the figures of docs/weak_data.md, "Outlier rejection",
and of planecal.solvers.options.MIN_REJECT_OUTLIERS).

* ``clean``: 12 views of a 10 x 7 board, 0.3 px Gaussian noise, no outlier, 6 draws; per K the
  share of points removed, the rounds, whether the rounds ended by themselves; beside the shares
  the rule predicts for a Gaussian sample (first round, and where repeated trimming ends).
* ``single``: the same sets with 2 % of the points moved 15 px (and 5 %, 8 px); recall (displaced
  points removed) and false removals per K, and the K error (fx fy cx cy, px) without and with
  the rejection against the truth.
* ``rig``: 3-camera rigs (8 frames of a 9 x 6 board, opencv5, 0.2 px) with 2 % of the points 15 px
  off, 6 seeds: recall, false removals and the relative pose errors without and with.

There is no peer: ``cv2.calibrateCamera`` and ``cv2.stereoCalibrate`` keep every point. Run:
``PYTHONPATH=src python benchmarks/bench_outliers.py [clean|single|rig ...] [--json FILE]`` (~3 min).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import brentq
from scipy.stats import norm

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import format_table, machine_info, write_results  # noqa: E402
from planecal import calibrate  # noqa: E402
from planecal.models.camera import Camera  # noqa: E402
from planecal.sim.scene import planar_grid, random_views, synthesize  # noqa: E402
from planecal.solvers.outliers import reject_outliers  # noqa: E402

KS = (2.0, 2.5, 3.0, 3.5, 4.0)
CAM = Camera("opencv5", np.array([1000.0, 1001.0, 645.0, 478.0, 0, -0.2, 0.05, 0, 0, 0]), (1280, 960))


def shares(k: float) -> tuple[float, float]:
    """A Gaussian sample's share beyond k sigma in a coordinate (first round), and where repeated
    trimming with sigma re-estimated ends (planecal.solvers.options.MIN_REJECT_OUTLIERS)."""
    def point(c):
        return 1.0 - (1.0 - 2.0 * norm.sf(c)) ** 2

    def sigma_trunc(c):
        return np.sqrt(1.0 - 2.0 * c * norm.pdf(c) / (2.0 * norm.cdf(c) - 1.0))

    if k <= np.sqrt(3.0):
        return point(k), 1.0
    return point(k), point(brentq(lambda c: c - k * sigma_trunc(c), 1e-3, k))


def single_set(seed: int, share: float = 0.0, px: float = 15.0):
    rng = np.random.default_rng(seed)
    B = planar_grid(10, 7, 30.0)
    poses = random_views(rng, 12, CAM, B, distance=(500, 800), tilt_deg=(20, 45), min_visible=1.0)
    obs = synthesize(CAM, poses, B, 0.3, rng)
    off = set()
    for v in obs.views:
        bad = rng.random(len(v)) < share
        d = rng.normal(size=(int(bad.sum()), 2))
        v.image_points[bad] += px * d / np.linalg.norm(d, axis=1, keepdims=True)
        off |= {(v.name, int(i)) for i in (v.ids if v.ids is not None else np.arange(len(v)))[bad]}
    return obs, off


def k_error(cam) -> float:
    return float(np.linalg.norm(cam.params[:4] - CAM.params[:4]))


def part_clean(draws: int = 6) -> dict:
    rows = []
    for k in KS:
        removed, rounds, ended = [], [], 0
        for seed in range(draws):
            obs, _ = single_set(seed)
            r = reject_outliers(lambda o: calibrate(o), obs, k)  # (the loop: K = 2 is refused by calibrate)
            removed.append(len(r.removed_points) / obs.n_points)
            rounds.append(r.options["reject_outliers"]["rounds"])
            ended += bool(r.options["reject_outliers"]["converged"])
        first, end = shares(k)
        rows.append({"k": k, "predicted_first": first, "predicted_end": end, "removed_mean": float(np.mean(removed)),
                     "rounds": [int(min(rounds)), int(max(rounds))], "ended": ended, "draws": draws})
    return {"rows": rows}


def part_single(draws: int = 6) -> dict:
    rows = []
    for share, px in ((0.02, 15.0), (0.05, 8.0)):
        for k in (2.5, 3.0, 4.0):
            recall, false, e0, e1 = [], [], [], []
            for seed in range(draws):
                obs, off = single_set(100 + seed, share, px)
                plain = calibrate(obs)
                r = calibrate(obs, reject_outliers=k)
                got = {(n, i) for n, i, _, _ in r.removed_points}
                recall.append(len(got & off) / max(len(off), 1))
                false.append(len(got - off))
                e0.append(k_error(plain.camera))
                e1.append(k_error(r.camera))
            rows.append({"share": share, "px": px, "k": k, "recall_min": float(min(recall)),
                         "false_mean": float(np.mean(false)), "K_error_without": float(np.median(e0)),
                         "K_error_with": float(np.median(e1))})
    return {"rows": rows}


def pose_error(scene, res) -> tuple[float, float]:
    """The largest rotation (deg) and translation (mm) error of cameras 1, 2 relative to camera 0."""
    out = []
    for c in (1, 2):
        rel = res.relative_pose(scene.names[c], scene.names[0])
        tr = scene.cam_from_ref[c] @ scene.cam_from_ref[0].inverse()
        ang = np.degrees(np.arccos(np.clip((np.trace(rel.R.T @ tr.R) - 1) / 2, -1, 1)))
        out.append((float(ang), float(np.linalg.norm(rel.t - tr.t))))
    return max(a for a, _ in out), max(t for _, t in out)


def part_rig(seeds: int = 6) -> dict:
    from planecal.sim.rig_scene import displaced_points, random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.solvers.rig import calibrate_rig

    rows = []
    for seed in range(seeds):
        scene = random_rig_scene(3, 8, np.random.default_rng(seed), skew=False, model="opencv5")
        obs = rig_synthesize(scene, 0.2, np.random.default_rng(seed + 1), outliers=0.02, outlier_px=15.0)
        off = displaced_points(scene, obs)

        plain = calibrate_rig(obs)
        r = calibrate_rig(obs, reject_outliers=4.0)
        got = {(c, f, i) for c, f, i, _, _ in r.removed_points}
        (a0, t0), (a1, t1) = pose_error(scene, plain), pose_error(scene, r)
        rows.append({"seed": seed, "displaced": len(off), "removed": len(got), "found": len(got & off),
                     "false": len(got - off), "rounds": r.options["reject_outliers"]["rounds"],
                     "rms_without": plain.rms, "rms_with": r.rms, "rot_deg_without": a0, "rot_deg_with": a1,
                     "t_mm_without": t0, "t_mm_with": t1})
    return {"rows": rows}


def report(res: dict) -> str:
    out = []
    if "clean" in res:
        head = ["K", "Gaussian, 1st round", "Gaussian, end", "removed (mean)", "rounds", "ended by itself"]
        rows = [[f"{r['k']:g}", f"{100 * r['predicted_first']:.3g} %", f"{100 * r['predicted_end']:.3g} %",
                 f"{100 * r['removed_mean']:.3g} %", f"{r['rounds'][0]}-{r['rounds'][1]}", f"{r['ended']}/{r['draws']}"]
                for r in res["clean"]["rows"]]
        out.append(format_table("Clean data (12 views x 70 points, 0.3 px): removed share per K", head, rows,
                                markdown=True))
    if "single" in res:
        head = ["outliers", "K", "recall (min)", "false removals (mean)", "K error without", "K error with"]
        rows = [[f"{100 * r['share']:g} % at {r['px']:g} px", f"{r['k']:g}", f"{r['recall_min']:.3f}",
                 f"{r['false_mean']:.2f}", f"{r['K_error_without']:.3g} px", f"{r['K_error_with']:.3g} px"]
                for r in res["single"]["rows"]]
        out.append(format_table("Single camera, contaminated (6 draws; K error: median)", head, rows, markdown=True))
    if "rig" in res:
        head = ["seed", "displaced", "found", "false", "rounds", "RMS without / with", "rotation err without / with",
                "translation err without / with"]
        rows = [[r["seed"], r["displaced"], r["found"], r["false"], r["rounds"],
                 f"{r['rms_without']:.3f} / {r['rms_with']:.3f} px",
                 f"{r['rot_deg_without']:.3f} / {r['rot_deg_with']:.3f} deg",
                 f"{r['t_mm_without']:.3f} / {r['t_mm_with']:.3f} mm"] for r in res["rig"]["rows"]]
        out.append(format_table("3-camera rigs, 2 % of the points 15 px off, K = 4", head, rows, markdown=True))
    return "\n\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", metavar="PART", help="clean, single, rig (default: all)")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    a.parts = a.parts or ["clean", "single", "rig"]
    unknown = [p for p in a.parts if p not in ("clean", "single", "rig")]
    if unknown:
        ap.error(f"unknown part {unknown[0]!r}: choose from clean, single, rig")
    res = {"machine": machine_info()}
    for part in a.parts:
        res[part] = {"clean": part_clean, "single": part_single, "rig": part_rig}[part]()
    print(report(res))
    if a.json:
        write_results(a.json, res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
