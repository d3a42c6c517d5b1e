"""Fisheye benchmark: planecal's wide-angle models beside OpenCV's ``cv2.fisheye`` (issue 11).

Usage::

    python benchmarks/bench_fisheye.py                      # everything (about 40 min on 2 shared cores)
    python benchmarks/bench_fisheye.py --quick              # smoke run (a few minutes)
    python benchmarks/bench_fisheye.py --parts speed,opencv --markdown --json out.json
    python benchmarks/bench_fisheye.py --parts crlb --update   # re-run one part into docs/data/bench_fisheye.json
    python benchmarks/bench_fisheye.py --report docs/data/bench_fisheye.json --markdown

Parts (all seeded; the JSON file is written atomically, default docs/data/bench_fisheye.json):

1. ``equivalence``: ``kb4`` against ``cv2.fisheye.projectPoints`` (with skew, ``alpha = skew/fx``)
   and ``cv2.fisheye.undistortPoints`` (no skew: it ignores K's skew) on 10^5 random rays over the
   whole field up to 89.9 degrees; the analytic Jacobians of every model against central
   differences (relative to the largest entry); noise-free recovery of every model at 120, 180
   and 195 degrees (max relative parameter error).
2. ``montecarlo``: 120, 180 and 195 degree lenses (``planecal.sim.scene.wide_camera``, truth each
   of kb4, ds, eucm), 20 random views of a 9 x 6 board at 40 mm (``random_views_fov``: board
   centres uniform over the field of view, up to its border, 0.3-0.7 m, tilts 0-50 degrees),
   0.3 px noise, ``--trials`` data sets each (default 100). Per data set: planecal (the truth's
   model; skew fixed), the same bundle started at the truth (the reference optimum), the
   Cramer-Rao bound of the data set's poses (``planecal.sim.crlb``), and ``cv2.fisheye.calibrate``
   (``CALIB_RECOMPUTE_EXTRINSIC | CALIB_FIX_SKEW``, OpenCV's test criteria ``(3, 20, 1e-6)``).
   planecal *fails* on an exception or an optimum worse than the reference's; a lower optimum in
   another basin (the double sphere's ``xi > 0`` solution) is counted separately. The figure:
   per parameter ``sqrt(mean((error / bound)^2))`` over the data sets, each error divided by its own
   data set's bound (1 = the bound; sampling error about ``1/sqrt(2 n)``, 7 % at 100 data sets).
   OpenCV fails on an exception or an RMS above 1.5 x planecal's.
   ``crlb``: the classical version, one fixed scene per lens and ``--noise-trials`` noise draws
   (default 300, sampling error of the ratio about 4 %); an estimate more than 10 bounds away
   counts as the other basin when its cost is below the truth-started optimum's, else as a failure.
3. ``opencv``: OpenCV's fisheye test set (``--data``, default the shared copy; the corner files
   are also in data/): K, D, RMS against test_fisheye.cpp's gold values, the stereo pair against
   its stereoCalibrate values, planecal's sigma beside EstimateUncertainties, and K from the images
   with planecal's own detection (needs the images).
4. ``speed``: a 120 degree kb4 lens (every ray in front of the image plane, so that cv2.fisheye
   applies), 20 and 500 views, 0.3 px noise: ``planecal.calibrate(model="kb4")`` and
   ``cv2.fisheye.calibrate`` (criteria ``(3, 20, 1e-6)``) timed alternately with repeats (min and
   median); both must reach the same optimum (RMS to 1e-6 relative). The real test set too.
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
import sys
import time
import warnings
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import planecal  # noqa: E402
from common import format_table, machine_info, time_interleaved, write_results  # noqa: E402
from planecal import PlanecalError  # noqa: E402
from planecal.geometry.rotation import rotvec_from_R  # noqa: E402
from planecal.models import get_model  # noqa: E402
from planecal.sim.crlb import crlb  # noqa: E402
from planecal.sim.scene import planar_grid, random_views_fov, synthesize, wide_camera  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_JSON = ROOT / "docs" / "data" / "bench_fisheye.json"
SHARED = Path("/work/shared/datasets/opencv_fisheye_chessboard")
BOARD = planar_grid(9, 6, 40.0)
FLAGS = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 20, 1e-6)
GOLD_K = np.array([558.4780870585967, 560.5067667343917, 620.4585053962692, 381.9394122875291])
GOLD_D = np.array([-0.00146136, -0.00329847, 0.00605742, -0.00374201])
GOLD_RMS = 0.263782587133546
GOLD_3SIGMA = np.array([1.34250246865020720, 1.36037536429654530, 0.92070526160049848, 0.84383585812851514])
STEREO_R = np.array([[0.9975587205950972, 0.06953016383322372, 0.006492709911733523],
                     [-0.06956823121068059, 0.9975601387249519, 0.005833595226966235],
                     [-0.006071257768382089, -0.006271040135405457, 0.9999619062167968]])
STEREO_T = np.array([-0.099402724724121, 0.00270812139265413, 0.00129330292472699])


def _cv2_calibrate(obs, size, criteria=CRITERIA):
    objp = [v.object_points.reshape(-1, 1, 3).astype(np.float64) for v in obs.views]
    imgp = [v.image_points.reshape(-1, 1, 2).astype(np.float64) for v in obs.views]
    rms, K, D, _, _ = cv2.fisheye.calibrate(objp, imgp, size, None, None, flags=FLAGS, criteria=criteria)
    return rms, np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], 0.0, D.ravel()]


def _field(rng, n, max_deg):
    cos_t = rng.uniform(np.cos(np.radians(max_deg)), 1.0, n)
    az = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - cos_t**2)
    return np.stack([s * np.cos(az), s * np.sin(az), cos_t], 1) * rng.uniform(0.1, 10.0, (n, 1))


# ------------------------------------------------------------------------------ 1. equivalence
def part_equivalence(args) -> dict:
    rng = np.random.default_rng(args.seed)
    kb4 = get_model("kb4")
    p = np.array([350.0, 352.0, 640.0, 400.0, 0.7, -0.02, 0.004, -0.001, 2e-4])
    X = _field(rng, 100000, 89.9)
    K = np.array([[p[0], p[4], p[2]], [0.0, p[1], p[3]], [0.0, 0.0, 1.0]])
    ref, _ = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, p[5:], alpha=p[4] / p[0])
    d_proj = float(np.abs(kb4.project(p, X) - ref.reshape(-1, 2)).max())
    p0 = p.copy()
    p0[4] = 0.0
    K[0, 1] = 0.0
    uv = kb4.project(p0, X)
    und = cv2.fisheye.undistortPoints(uv.reshape(-1, 1, 2), K, p0[5:],
                                      criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-15))
    back = kb4.project(p0, np.c_[und.reshape(-1, 2), np.ones(len(X))])
    d_und = float(np.abs(back - uv).max())
    jac = {}
    examples = {"kb4": p, "ds": [300.0, 301.0, 640.0, 400.0, 0.2, -0.2, 0.6],
                "eucm": [400.0, 401.0, 640.0, 400.0, 0.2, 0.6, 1.1],
                "omni": [700.0, 702.0, 640.0, 400.0, 0.2, 1.2, -0.1, 0.02, 1e-3, -1e-3]}
    for name, q in examples.items():
        m = get_model(name)
        q = np.asarray(q, dtype=np.float64)
        d = rng.normal(size=(3000, 3))
        Y = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.5, 3.0, (3000, 1))
        ok = m.valid(q, Y)
        for k in range(3):
            for s in (-1, 1):
                ok &= m.valid(q, Y + s * 1e-4 * np.linalg.norm(Y, axis=1, keepdims=True) * np.eye(3)[k])
        Y = Y[ok]
        _, Jp, JX = m.project(q, Y, jacobians=True)
        ep = ex = 0.0
        for k in range(m.n_params):
            h = 1e-5 / max(np.abs(Jp[:, :, k]).max(), 1e-30)
            dq = np.zeros_like(q)
            dq[k] = h
            num = (m.project(q + dq, Y) - m.project(q - dq, Y)) / (2 * h)
            ep = max(ep, float(np.abs(Jp[:, :, k] - num).max() / max(np.abs(num).max(), 1e-30)))
        for k in range(3):
            dx = np.zeros(3)
            dx[k] = 1e-6
            num = (m.project(q, Y + dx) - m.project(q, Y - dx)) / 2e-6
            ex = max(ex, float(np.abs(JX[:, :, k] - num).max() / max(np.abs(num).max(), 1e-30)))
        jac[name] = {"params": ep, "points": ex, "n_points": len(Y),
                     "max_angle_deg": float(np.degrees(np.arccos(Y[:, 2] / np.linalg.norm(Y, axis=1))).max())}
    recovery = {}
    for name in examples:
        for fov in (120.0, 180.0, 195.0):
            cam = wide_camera(name, fov)
            poses = random_views_fov(np.random.default_rng(int(fov) + len(name)), 20, cam, BOARD, fov_deg=fov)
            res = planecal.calibrate(synthesize(cam, poses, BOARD, 0.0, None), model=name)
            err = np.abs(res.camera.params - cam.params) / np.maximum(np.abs(cam.params), 1.0)
            recovery[f"{name} {fov:g}"] = float(err.max())
    return {"kb4_vs_projectPoints_px": d_proj, "kb4_vs_undistortPoints_px": d_und, "n_rays": len(X),
            "jacobians": jac, "noise_free_max_rel_error": recovery}


def report_equivalence(r, md) -> str:
    out = [f"kb4 vs cv2.fisheye.projectPoints: max {r['kb4_vs_projectPoints_px']:.2g} px over {r['n_rays']} rays "
           f"(up to 89.9 deg, skew 0.7); vs undistortPoints (re-projected): {r['kb4_vs_undistortPoints_px']:.2g} px\n"]
    rows = [[n, f"{j['params']:.1e}", f"{j['points']:.1e}", j["n_points"], f"{j['max_angle_deg']:.0f}"]
            for n, j in r["jacobians"].items()]
    out.append(format_table("Analytic Jacobians vs central differences (max relative error)",
                            ["model", "d/d params", "d/d point", "points", "max angle deg"], rows, markdown=md))
    rows = [[k, f"{v:.1e}"] for k, v in r["noise_free_max_rel_error"].items()]
    out.append(format_table("Noise-free recovery (20 views)", ["model, field of view", "max relative error"], rows,
                            markdown=md))
    return "\n".join(out)


# ------------------------------------------------------------------------------ 2. Monte Carlo
def _mc_config(model, fov, trials, seed):
    cam = wide_camera(model, fov)
    lens = cam.lens
    names = ("fx", "fy", "cx", "cy") + lens.default_terms
    truth = np.array([cam.params[lens.index(n)] for n in names])
    rec = {"err": [], "bound": [], "err_same": [], "bound_same": [], "fail": 0, "other_basin": 0, "time": [],
           "cv2_fail": 0, "cv2_time": [], "cv2_err": [], "cv2_bound": [], "fail_msgs": []}
    for k in range(trials):
        rng = np.random.default_rng([seed, int(fov), len(model), k])
        poses = random_views_fov(rng, 20, cam, BOARD, fov_deg=fov)
        obs = synthesize(cam, poses, BOARD, 0.3, rng)
        bound = crlb(cam, poses, BOARD, 0.3, free=names)
        sd = np.array([bound.std[n] for n in names])
        t = time.perf_counter()
        try:
            res = planecal.calibrate(obs, model=model)
            rec["time"].append(time.perf_counter() - t)
            ref = planecal.calibrate(obs, model=model, initial_camera=cam)
        except PlanecalError as exc:
            rec["fail"] += 1
            rec["fail_msgs"].append(f"{k}: {exc.message}")
            res = None
        if res is not None:
            est = np.array([res.params[n] for n in names])
            if res.rms > ref.rms * (1 + 1e-9):
                rec["fail"] += 1
                rec["fail_msgs"].append(f"{k}: optimum {res.rms:.6f} px above the truth's {ref.rms:.6f} px")
            else:
                rec["err"].append(est - truth)
                rec["bound"].append(sd)
                if res.rms < ref.rms * (1 - 1e-9):
                    rec["other_basin"] += 1
                else:
                    rec["err_same"].append(est - truth)
                    rec["bound_same"].append(sd)
        t = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                rms_cv, p_cv = _cv2_calibrate(obs, cam.image_size)
            ok = np.isfinite(rms_cv) and (res is None or rms_cv <= 1.5 * res.rms)
        except cv2.error:
            ok = False
        rec["cv2_time"].append(time.perf_counter() - t)
        if not ok:
            rec["cv2_fail"] += 1
        elif model == "kb4":
            rec["cv2_err"].append(p_cv[[0, 1, 2, 3, 5, 6, 7, 8]] - truth)
            rec["cv2_bound"].append(sd)
    # the figure: per parameter the RMS over the data sets of error / that data set's bound (1 = the
    # bound; its sampling error is about 1/sqrt(2 n), 7 % for 100 data sets); also the pooled ratio
    ratio = lambda e, b: np.sqrt(np.mean(np.square(np.asarray(e) / np.asarray(b)), 0)).tolist()  # noqa: E731
    pooled = lambda e, b: (np.sqrt(np.mean(np.square(e), 0)) / np.sqrt(np.mean(np.square(b), 0))).tolist()  # noqa: E731
    out = {"model": model, "fov": fov, "trials": trials, "names": list(names),
           "failures": rec["fail"], "failure_messages": rec["fail_msgs"][:5], "other_basin": rec["other_basin"],
           "rms_over_crlb": ratio(rec["err"], rec["bound"]) if rec["err"] else None,
           "rms_over_crlb_same_basin": ratio(rec["err_same"], rec["bound_same"]) if rec["err_same"] else None,
           "pooled_ratio_same_basin": pooled(rec["err_same"], rec["bound_same"]) if rec["err_same"] else None,
           "z": (np.asarray(rec["err"]) / np.asarray(rec["bound"])).tolist() if rec["err"] else [],
           "time_median_s": float(np.median(rec["time"])) if rec["time"] else None,
           "cv2_failures": rec["cv2_fail"], "cv2_time_median_s": float(np.median(rec["cv2_time"])),
           "cv2_rms_over_crlb": ratio(rec["cv2_err"], rec["cv2_bound"]) if rec["cv2_err"] else None}
    return out


def part_montecarlo(args) -> dict:
    rows = []
    for model in ("kb4", "ds", "eucm"):
        for fov in (120.0, 180.0, 195.0):
            t = time.time()
            r = _mc_config(model, fov, args.trials, args.seed)
            print(f"  montecarlo {model} {fov:g}: {time.time() - t:.0f} s", file=sys.stderr)
            rows.append(r)
    return {"sigma_px": 0.3, "views": 20, "configs": rows}


def report_montecarlo(r, md) -> str:
    rows = []
    for c in r["configs"]:
        ratio = c["rms_over_crlb_same_basin"] or []
        cells = ", ".join(f"{n} {v:.2f}" for n, v in zip(c["names"], ratio))
        worst = max(abs(v - 1) for v in ratio) if ratio else float("nan")
        cv = c["cv2_rms_over_crlb"]
        allr = c["rms_over_crlb"] or [float("nan")]
        rows.append([f"{c['model']} {c['fov']:g}", f"{c['failures']}/{c['trials']}", c["other_basin"], cells,
                     f"{worst:.0%}", f"{max(allr):.2f}", f"{c['time_median_s'] * 1e3:.0f}",
                     f"{c['cv2_failures']}/{c['trials']}",
                     f"{c['cv2_time_median_s'] * 1e3:.0f}",
                     "-" if cv is None else ", ".join(f"{v:.2f}" for v in cv)])
    return format_table(
        "Monte-Carlo RMS of error / Cramer-Rao bound (20 views, 0.3 px; in the truth's basin)",
        ["lens", "planecal failures", "other basin (lower optimum)", "RMS / CRLB per parameter", "max |ratio - 1|",
         "max RMS / CRLB, all data sets", "planecal ms (median)", "cv2.fisheye failures", "cv2 ms (median)",
         "cv2 RMS / CRLB (kb4)"], rows, markdown=md)


def part_crlb(args) -> dict:
    """One fixed scene per lens, ``--noise-trials`` noise draws: the classical Monte-Carlo figure."""
    rows = []
    for model in ("kb4", "ds", "eucm"):
        for fov in (120.0, 180.0, 195.0):
            t0 = time.time()
            cam = wide_camera(model, fov)
            lens = cam.lens
            names = ("fx", "fy", "cx", "cy") + lens.default_terms
            truth = np.array([cam.params[lens.index(n)] for n in names])
            poses = random_views_fov(np.random.default_rng([args.seed, int(fov), len(model)]), 20, cam, BOARD,
                                     fov_deg=fov)
            sd = np.array([crlb(cam, poses, BOARD, 0.3, free=names).std[n] for n in names])
            err, fail, other = [], 0, 0
            for k in range(args.noise_trials):
                obs = synthesize(cam, poses, BOARD, 0.3, np.random.default_rng([args.seed, 7, int(fov), len(model), k]))
                try:
                    res = planecal.calibrate(obs, model=model)
                except PlanecalError:
                    fail += 1
                    continue
                e = np.array([res.params[n] for n in names]) - truth
                if np.max(np.abs(e / sd)) > 10:  # another basin: keep it if it is the lower optimum
                    ref = planecal.calibrate(obs, model=model, initial_camera=cam)
                    if res.rms < ref.rms * (1 - 1e-9):
                        other += 1
                    else:
                        fail += 1
                    continue
                err.append(e)
            z = np.asarray(err) / sd
            rows.append({"model": model, "fov": fov, "trials": args.noise_trials, "names": list(names),
                         "failures": fail, "other_basin": other, "crlb": sd.tolist(),
                         "rms_over_crlb": np.sqrt(np.mean(z**2, 0)).tolist(), "mean_over_crlb": z.mean(0).tolist()})
            print(f"  crlb {model} {fov:g}: {time.time() - t0:.0f} s", file=sys.stderr)
    return {"sigma_px": 0.3, "views": 20, "configs": rows}


def report_crlb(r, md) -> str:
    rows = []
    for c in r["configs"]:
        ratio = c["rms_over_crlb"]
        rows.append([f"{c['model']} {c['fov']:g}", f"{c['failures']}/{c['trials']}", c["other_basin"],
                     ", ".join(f"{n} {v:.2f}" for n, v in zip(c["names"], ratio)),
                     f"{max(abs(v - 1) for v in ratio):.0%}",
                     ", ".join(f"{v:+.2f}" for v in c["mean_over_crlb"])])
    return format_table("Monte-Carlo RMS / Cramer-Rao bound, one scene per lens (20 views, 0.3 px)",
                        ["lens", "failures", "other basin (lower optimum)", "RMS / CRLB per parameter",
                         "max |ratio - 1|", "bias / CRLB"], rows, markdown=md)


# ------------------------------------------------------------------------------ 3. OpenCV's test set
def _nodes(path, width):
    txt = path.read_text()
    d = {int(m.group(1)): np.array(m.group(2).split(), float).reshape(-1, width)
         for m in re.finditer(r"<image_(\d+)>(.*?)</image_\1>", txt, re.S)}
    return [d[k] for k in sorted(d)]


def part_opencv(args) -> dict:
    data = Path(args.data)
    corners = data if (data / "left.xml").exists() else ROOT / "data" / "opencv_fisheye_chessboard"
    obj = _nodes(corners / "object.xml", 3)
    img = {c: _nodes(corners / f"{c}.xml", 2) for c in ("left", "right")}
    names = [str(i) for i in range(len(obj))]
    obs = {c: planecal.Observations.from_arrays([o * 1000 for o in obj], img[c], image_size=(1280, 800), names=names)
           for c in img}
    out: dict = {}
    for c in ("left", "right"):
        res = planecal.calibrate(obs[c], model="kb4")
        rms_cv, p_cv = _cv2_calibrate(obs[c], (1280, 800))
        out[c] = {"params": res.camera.params.tolist(), "rms": res.rms, "cv2_params": p_cv.tolist(), "cv2_rms": rms_cv,
                  "std": res.std, "K_rel_vs_cv2": float(np.max(np.abs(res.camera.params[:4] / p_cv[:4] - 1)))}
    L = out["left"]
    L["K_rel_vs_gold"] = float(np.max(np.abs(np.asarray(L["params"][:4]) / GOLD_K - 1)))
    L["D_abs_vs_gold"] = float(np.max(np.abs(np.asarray(L["params"][5:]) - GOLD_D)))
    L["three_sigma"] = [3 * L["std"][n] for n in ("fx", "fy", "cx", "cy")]
    L["gold_three_sigma"] = GOLD_3SIGMA.tolist()
    rig = planecal.calibrate_rig({c: planecal.Observations.from_arrays(obj, img[c], image_size=(1280, 800),
                                                                       names=names) for c in img},
                                 model="kb4", skew=False)
    rel = rig.relative_pose("right", "left")
    out["stereo"] = {"dR_deg": float(np.degrees(np.linalg.norm(rotvec_from_R(rel.R @ STEREO_R.T)))),
                     "dT_m": float(np.abs(rel.t - STEREO_T).max()), "rms": rig.rms,
                     "T_std_m": rig.std["right"]["t"], "R_std_deg": rig.std["right"]["rotvec_deg"]}
    images = sorted((data / "left").glob("*.jpg"))
    if len(images) >= 30:
        t = time.time()
        det = planecal.detect_images([str(p) for p in images], planecal.parse_target("chessboard:8x6:24.4mm"))
        res = planecal.calibrate(det, model="kb4")
        out["images"] = {"n_views": len(det), "params": res.camera.params.tolist(), "rms": res.rms,
                         "K_rel_vs_gold": float(np.max(np.abs(res.camera.params[:4] / GOLD_K - 1))),
                         "time_s": time.time() - t}
    return out


def report_opencv(r, md) -> str:
    L = r["left"]
    rows = [
        ["left K vs goldK (max relative)", f"{L['K_rel_vs_gold']:.1e}", "1e-6"],
        ["left D vs goldD (max abs)", f"{L['D_abs_vs_gold']:.1e}", "1e-6"],
        ["left RMS px (planecal / cv2 here / test)", f"{L['rms']:.12f} / {L['cv2_rms']:.12f} / {GOLD_RMS}",
         "no higher"],
        ["left 3 sigma fx fy cx cy (planecal)", ", ".join(f"{v:.7f}" for v in L["three_sigma"]), ""],
        ["left 3 sigma fx fy cx cy (EstimateUncertainties)", ", ".join(f"{v:.7f}" for v in L["gold_three_sigma"]), ""],
        ["right K vs cv2.fisheye.calibrate (max relative)", f"{r['right']['K_rel_vs_cv2']:.1e}", ""],
        ["right RMS px (planecal / cv2)", f"{r['right']['rms']:.12f} / {r['right']['cv2_rms']:.12f}", ""],
        ["stereo R vs stereoCalibrate (deg)", f"{r['stereo']['dR_deg']:.1e}", ""],
        ["stereo T vs stereoCalibrate (max, m)", f"{r['stereo']['dT_m']:.1e}",
         f"sigma {max(r['stereo']['T_std_m']):.1e} m"],
    ]
    if "images" in r:
        im = r["images"]
        rows.append([f"from the images ({im['n_views']} views, planecal detection): K vs goldK",
                     f"{im['K_rel_vs_gold']:.1e}", "3e-3"])
    return format_table("OpenCV's fisheye test set (test_fisheye.cpp)", ["quantity", "value", "target"], rows,
                        markdown=md)


# ------------------------------------------------------------------------------ 4. speed
def part_speed(args) -> dict:
    cam = wide_camera("kb4", 120.0)
    out = []
    for n in args.views:
        rng = np.random.default_rng([args.seed, n])
        obs = synthesize(cam, random_views_fov(rng, n, cam, BOARD, fov_deg=120.0), BOARD, 0.3, rng)
        reps = args.repeats if n <= 100 else max(2, args.repeats // 3)
        tm, res = time_interleaved({"planecal": lambda o=obs: planecal.calibrate(o, model="kb4"),
                                    "cv2": lambda o=obs: _cv2_calibrate(o, cam.image_size)}, reps)
        pr, cr = res["planecal"], res["cv2"]
        tp, tc = tm["planecal"], tm["cv2"]
        out.append({"views": n, "planecal": tp.to_dict(), "cv2": tc.to_dict(), "ratio_min": tp.min / tc.min,
                    "ratio_median": tp.median / tc.median, "rms_rel_diff": abs(pr.rms / cr[0] - 1),
                    "K_rel_diff": float(np.max(np.abs(pr.camera.params[:4] / cr[1][:4] - 1)))})
        print(f"  speed {n}: ratio {out[-1]['ratio_min']:.3f}", file=sys.stderr)
    data = Path(args.data)
    corners = data if (data / "left.xml").exists() else ROOT / "data" / "opencv_fisheye_chessboard"
    obj, img = _nodes(corners / "object.xml", 3), _nodes(corners / "left.xml", 2)
    obs = planecal.Observations.from_arrays([o * 1000 for o in obj], img, image_size=(1280, 800))
    tm, res = time_interleaved({"planecal": lambda: planecal.calibrate(obs, model="kb4"),
                                "cv2": lambda: _cv2_calibrate(obs, (1280, 800))}, args.repeats)
    tp, tc = tm["planecal"], tm["cv2"]
    real = {"views": f"{len(obs)} (OpenCV's left.xml)", "planecal": tp.to_dict(), "cv2": tc.to_dict(),
            "ratio_min": tp.min / tc.min, "ratio_median": tp.median / tc.median,
            "rms_rel_diff": abs(res["planecal"].rms / res["cv2"][0] - 1),
            "K_rel_diff": float(np.max(np.abs(res["planecal"].camera.params[:4] / res["cv2"][1][:4] - 1)))}
    return {"lens": "kb4 120 deg", "runs": out + [real]}


def report_speed(r, md) -> str:
    rows = []
    for x in r["runs"]:
        p, c = x["planecal"], x["cv2"]
        rows.append([x["views"], f"{p['wall_min_s'] * 1e3:.1f} / {p['wall_median_s'] * 1e3:.1f}",
                     f"{c['wall_min_s'] * 1e3:.1f} / {c['wall_median_s'] * 1e3:.1f}", f"**{x['ratio_min']:.3f}**",
                     f"{x['ratio_median']:.3f}", f"RMS to {x['rms_rel_diff']:.0e}, K to {x['K_rel_diff']:.0e}"])
    return format_table("Speed: planecal.calibrate(model='kb4') vs cv2.fisheye.calibrate (120 deg lens)",
                        ["views", "planecal min / median ms", "cv2 min / median ms", "ratio (min)", "ratio (median)",
                         "same optimum"], rows, markdown=md)


PARTS = {"equivalence": (part_equivalence, report_equivalence), "montecarlo": (part_montecarlo, report_montecarlo),
         "crlb": (part_crlb, report_crlb),
         "opencv": (part_opencv, report_opencv), "speed": (part_speed, report_speed)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parts", default=",".join(PARTS), help="comma-separated: " + ", ".join(PARTS))
    ap.add_argument("--quick", action="store_true", help="smoke run: 5 Monte-Carlo trials, 2 repeats, 20/100 views")
    ap.add_argument("--trials", type=int, default=100, help="Monte-Carlo data sets per lens (default 100)")
    ap.add_argument("--noise-trials", type=int, default=300, help="crlb: noise draws per fixed scene (default 300)")
    ap.add_argument("--repeats", type=int, default=7, help="timed repeats per tool (default 7)")
    ap.add_argument("--views", default="20,500", help="speed: view counts (default 20,500)")
    ap.add_argument("--data", default=str(SHARED), help="OpenCV's fisheye test set (corner files, images)")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--json", default=None, help=f"write the results (default {DEFAULT_JSON} for a full run)")
    ap.add_argument("--markdown", action="store_true", help="print Markdown tables")
    ap.add_argument("--update", action="store_true", help="replace only the parts run in the existing JSON file")
    ap.add_argument("--report", default=None, metavar="JSON", help="print the tables of a saved run and exit")
    args = ap.parse_args(argv)
    args.views = [int(v) for v in args.views.split(",")]
    if args.quick:
        args.trials, args.noise_trials, args.repeats, args.views = 5, 10, 2, [20, 100]
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    if args.report:
        saved = json.loads(Path(args.report).read_text())
        for p in PARTS:
            if p in saved:
                print(PARTS[p][1](saved[p], args.markdown))
        return 0
    path = args.json or (None if args.quick else DEFAULT_JSON)
    stamp = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "machine": machine_info(),
             "args": {k: v for k, v in vars(args).items()}}
    results = json.loads(Path(path).read_text()) if args.update and path and Path(path).exists() else {}
    results.update(stamp if not results else {})
    for p in parts:
        t = time.time()
        results[p] = PARTS[p][0](args)
        results[p]["seconds"] = time.time() - t
        results[p]["run"] = stamp
        print(PARTS[p][1](results[p], args.markdown))
    if path:
        write_results(path, results)
        print(f"-> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
