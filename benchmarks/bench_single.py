"""Single-camera benchmark: planecal's ``calibrate`` beside OpenCV's ``cv2.calibrateCamera``.

Issue 2, "Must show" (speed, memory, robustness). Usage::

    python benchmarks/bench_single.py            # full run (several minutes), writes docs/data/bench_single.json
    python benchmarks/bench_single.py --quick    # smoke run (< 1 min), prints the tables only
    python benchmarks/bench_single.py --parts speed,memory --markdown --json out.json

Both tools get the same float64 data and estimate the same model: fx fy cx cy k1 k2 p1 p2 k3
(OpenCV's default flags, planecal's default ``distortion``), skew 0, closed-form
initialisation included. The ground truth is projected with ``cv2.projectPoints``.

1. **Speed** (``speed``): a 1280 x 960 camera with realistic barrel distortion, a 10 x 7 point
   grid at 30 mm (270 x 180 mm; 30-60 % of the image width at 0.4-0.8 m), 0.3 px Gaussian
   noise, 20 / 100 / 500 / 2000 views. The two calls are timed alternately with repeats (min
   and median wall time, median CPU time); the ratio planecal/OpenCV is of the minima. Both
   must reach the same optimum (RMS equal to 1e-6 relative, fx fy cx cy equal within their
   standard deviations; OpenCV's from ``calibrateCameraExtended`` up to 500 views only, as it
   forms the dense covariance of all 18 + 6 V parameters, > 8 GB at 2000 views). Controls:
   OpenCV timed in a fresh process without planecal's allocator setting (``planecal._perf``);
   at 20 and 500 views, both tools restricted to one thread, and both in a fresh process with
   numpy's BLAS single-threaded (``OPENBLAS_NUM_THREADS=1``; the tools' own threads as by
   default), which isolates a slowdown of planecal's step test (a multithreaded triangular
   solve) when other processes compete for the cores.
2. **Memory** (``memory``): a 2000-view solve. planecal: the tracemalloc peak of the
   ``calibrate`` call (numpy buffers are traced); both tools: the growth of the resident set
   (peak during the call minus the RSS before it) in a fresh process.
3. **Mirrored poses** (``mirror``): the two-fold ambiguity of a planar pose. A board normal
   ``n`` can be reflected about the line of sight ``v`` through the board centre,
   ``n' = 2 (n.v) v - n``; under weak perspective both poses explain the image almost equally
   well and the reflected one is a separate local minimum. For each view and each fit, the
   view's pose is refined twice with the fit's intrinsics fixed (``cv2.solvePnPRefineLM``),
   from the true pose and from its mirror; the view is *mirrored* if the fit's pose is the
   second minimum (its normal closer to it; views whose two minima are less than 5 deg apart
   are not counted), and *stuck* if its RMS exceeds 3 x its RMS at the noise-only optimum
   (the bundle started at the truth, then every view whose data prefer its mirrored minimum
   switched to it and solved again; at least 0.01 px). Reported per data set: mirrored and
   stuck views, the global RMS divided by the noise-only optimum's, and the principal-point
   and focal-length bias against that optimum, for OpenCV and planecal (and whether
   planecal's guard ``init["mirrored_poses_fixed"]`` triggered).
4. **Two views** (``twoview``): Zhang Y-J 2003 §3.1 (docs/experiments/zhang2003.md §2):
   f = 4457 px, pp (650, 515), 1300 x 1030, 25 x 20 grid at 18 mm, camera 1.9-2.1 m from the
   grid centre, tilts 15-35 deg in random directions, random rolls, >= 80 % of the points
   in the image, sigma = 0.5 px, no distortion in the truth. Models: pinhole; 4 distortion
   terms (planecal ``K1 K2 P1 P2``, OpenCV ``k1 k2 p1 p2``); 5 terms (both defaults). A trial
   *fails* on an error (planecal refuses critical or degenerate views with an exception),
   no convergence, or an estimate with |f - f_true| > 10 % or a principal point more than
   50 px off.

Everything is seeded (``--seed``); the JSON file is written atomically.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import (  # noqa: E402
    format_table,
    machine_info,
    max_rss_mb,
    reset_peak_rss,
    rss_mb,
    run_worker,
    time_interleaved,
    traced_peak_mb,
    write_results,
)
from planecal import (  # noqa: E402
    CalibrationResult,
    ConvergenceError,
    Observations,
    PlanecalError,
    calibrate,
    get_model,
)
from planecal.geometry.rotation import R_from_rotvec, Rz  # noqa: E402
from planecal.optim import LMOptions  # noqa: E402
from planecal.solvers.bundle import BundleProblem, BundleState, CameraBlock, solve_bundle  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_JSON = ROOT / "docs" / "data" / "bench_single.json"
DIST5 = ("k1", "k2", "p1", "p2", "k3")
INTRINSIC_NAMES = ("fx", "fy", "cx", "cy")


# ----------------------------------------------------------------------------------- scenes
@dataclass(frozen=True)
class CameraTruth:
    """A true OpenCV camera: ``params = fx fy cx cy k1 k2 p1 p2 k3`` (pixels; zero skew)."""

    image_size: tuple[int, int]
    params: tuple[float, ...]

    @property
    def K(self) -> np.ndarray:
        fx, fy, cx, cy = self.params[:4]
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        return np.array(self.params[4:9], dtype=np.float64)

    @property
    def planecal_params(self) -> np.ndarray:
        """planecal ``opencv5`` vector ``fx fy cx cy skew k1 k2 p1 p2 k3``."""
        return np.r_[self.params[:4], 0.0, self.params[4:9]]

    def to_dict(self) -> dict[str, Any]:
        return {"image_size": list(self.image_size), **dict(zip(INTRINSIC_NAMES + DIST5, self.params))}


@dataclass(frozen=True)
class PoseDistribution:
    """Random board poses, all in the camera frame (x right, y down, z forward).

    Each view: the board is turned about its normal by ``roll`` (uniform, degrees), then
    tilted by ``tilt`` (uniform, degrees) about an axis in the image plane at a uniform random
    direction; its centre is put on the (undistorted) ray through a uniform random pixel of
    the central ``1 - 2 margin`` fraction of the image, at depth ``depth`` (uniform, mm).
    A draw is rejected unless every point projects at least ``border`` px inside the image
    (a detector needs the whole board).
    """

    depth: tuple[float, float]
    tilt: tuple[float, float]
    roll: tuple[float, float]
    margin: float
    border: float = 5.0

    def to_dict(self) -> dict[str, Any]:
        return {"depth_mm": list(self.depth), "tilt_deg": list(self.tilt), "roll_deg": list(self.roll),
                "centre_margin_fraction": self.margin, "border_px": self.border}


def grid(nx: int, ny: int, pitch: float) -> np.ndarray:
    """(nx*ny, 3) points of a centred planar grid in Z = 0 (mm); X varies fastest."""
    X, Y = np.meshgrid(np.arange(nx) * pitch, np.arange(ny) * pitch)
    P = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], -1)
    P[:, :2] -= P[:, :2].mean(0)
    return P


def project(K: np.ndarray, dist: np.ndarray, R: np.ndarray, t: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of board points X (N, 3) seen with pose (R, t), by ``cv2.projectPoints``."""
    rvec, _ = cv2.Rodrigues(R)
    uv, _ = cv2.projectPoints(X, rvec, t.reshape(3, 1), K, dist)
    return uv.reshape(-1, 2)


@dataclass
class Dataset:
    """Synthetic views with their truth.

    Attributes
    ----------
    camera
        True intrinsics.
    object_points, image_points
        Per view (N_v, 3) board points and (N_v, 2) noisy pixels (float64).
    R, t
        (V, 3, 3), (V, 3) true ``cam_from_board``.
    sigma
        Pixel noise (standard deviation per coordinate).
    """

    camera: CameraTruth
    object_points: list[np.ndarray]
    image_points: list[np.ndarray]
    R: np.ndarray
    t: np.ndarray
    sigma: float

    def __len__(self) -> int:
        return len(self.image_points)

    def observations(self) -> Observations:
        return Observations.from_arrays(self.object_points, self.image_points, self.camera.image_size)

    def opencv_inputs(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """float64 (N, 3) object and (N, 1, 2) image point arrays, as calibrateCamera takes them."""
        return list(self.object_points), [m.reshape(-1, 1, 2) for m in self.image_points]


def random_dataset(rng: np.random.Generator, camera: CameraTruth, board: np.ndarray, n_views: int,
                   poses: PoseDistribution, sigma: float, *, max_attempts: int = 200_000) -> Dataset:
    """``n_views`` views of ``board`` drawn from ``poses``, fully inside the image, with
    Gaussian noise ``sigma`` (px) on every coordinate (drawn after the poses, so a seed gives
    the same poses at every noise level)."""
    W, H = camera.image_size
    K, dist = camera.K, camera.dist
    Rs, ts, img = [], [], []
    attempts = 0
    while len(Rs) < n_views:
        attempts += 1
        if attempts > max_attempts:
            raise RuntimeError(f"only {len(Rs)} of {n_views} views fit in the image after {max_attempts} draws")
        tilt, axis, roll = np.radians([rng.uniform(*poses.tilt), rng.uniform(0.0, 360.0), rng.uniform(*poses.roll)])
        R = R_from_rotvec(tilt * np.array([np.cos(axis), np.sin(axis), 0.0])) @ Rz(roll)
        u = rng.uniform(poses.margin * W, (1.0 - poses.margin) * W)
        v = rng.uniform(poses.margin * H, (1.0 - poses.margin) * H)
        z = rng.uniform(*poses.depth)
        t = z * np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
        uv = project(K, dist, R, t, board)
        b = poses.border
        if np.all((uv[:, 0] >= b) & (uv[:, 0] <= W - 1 - b) & (uv[:, 1] >= b) & (uv[:, 1] <= H - 1 - b)):
            Rs.append(R)
            ts.append(t)
            img.append(uv)
    # the noise is drawn after all poses: the same seed gives the same poses at any sigma
    if sigma > 0:
        img = [uv + rng.normal(0.0, sigma, uv.shape) for uv in img]
    return Dataset(camera, [board.copy() for _ in Rs], img, np.array(Rs), np.array(ts), sigma)


# ------------------------------------------------------------------------------ solutions
@dataclass
class Fit:
    """A calibration by either tool in common form (OpenCV conventions).

    Attributes
    ----------
    K, dist
        3x3 intrinsics and (5,) distortion ``k1 k2 p1 p2 k3``.
    R, t
        (V, 3, 3), (V, 3) estimated ``cam_from_board``.
    rms, per_view_rms
        Reprojection RMS (px, sqrt of the mean squared residual norm) overall and per view,
        both recomputed with ``cv2.projectPoints``.
    std
        Standard deviations by parameter name (``fx`` ... ``k3``), when the tool gives them.
    info
        Tool-specific record (iterations, guard, ...).
    """

    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    rms: float
    per_view_rms: np.ndarray
    std: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def params(self) -> np.ndarray:
        """``fx fy cx cy k1 k2 p1 p2 k3``."""
        return np.r_[self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2], self.dist[:5]]


def _fit_from(K: np.ndarray, dist: np.ndarray, R: np.ndarray, t: np.ndarray, ds: Dataset, **kw: Any) -> Fit:
    d = np.zeros(5)
    flat = np.asarray(dist, dtype=np.float64).ravel()
    d[: min(5, flat.size)] = flat[:5]
    sq = [np.sum((project(K, d, R[i], t[i], ds.object_points[i]) - ds.image_points[i]) ** 2, -1)
          for i in range(len(ds))]
    per_view = np.array([np.sqrt(np.mean(s)) for s in sq])
    rms = float(np.sqrt(np.sum([s.sum() for s in sq]) / sum(s.size for s in sq)))
    return Fit(np.asarray(K, dtype=np.float64), d, np.asarray(R), np.asarray(t), rms, per_view, **kw)


def opencv_fit(ds: Dataset, out: tuple, *, extended: bool = False) -> Fit:
    """:class:`Fit` from the return value of ``cv2.calibrateCamera`` (or ``...Extended``)."""
    _, K, dist, rvecs, tvecs = out[:5]
    R = np.array([cv2.Rodrigues(np.asarray(r, dtype=np.float64))[0] for r in rvecs])
    t = np.array([np.asarray(x, dtype=np.float64).ravel() for x in tvecs])
    std = {}
    if extended:
        s = np.asarray(out[5]).ravel()
        std = dict(zip(INTRINSIC_NAMES + DIST5, s[:9].tolist()))
    return _fit_from(K, dist, R, t, ds, std=std, info={"rms_reported": float(out[0])})


def planecal_fit(ds: Dataset, res: CalibrationResult) -> Fit:
    """:class:`Fit` from a planecal result (``opencv5`` or ``pinhole`` model)."""
    R = np.array([p.R for p in res.poses])
    t = np.array([p.t for p in res.poses])
    info = {
        "rms_reported": res.rms,
        "iterations": res.iterations,
        "stop_reason": res.stop_reason,
        "mirrored_poses_fixed": list(res.init.get("mirrored_poses_fixed", [])),
        "init_fallback": res.init.get("fallback"),
    }
    std = {n: float(res.std[n]) for n in INTRINSIC_NAMES + DIST5 if n in res.std}
    return _fit_from(res.K, res.dist, R, t, ds, std=std, info=info)


def opencv_calibrate(ds: Dataset, flags: int = 0) -> tuple:
    obj, img = ds.opencv_inputs()
    return cv2.calibrateCamera(obj, img, ds.camera.image_size, None, None, flags=flags)


def reference_optimum(ds: Dataset, *, max_rounds: int = 4) -> Fit:
    """The noise-only optimum: planecal's bundle adjustment (same model, fx..k3 free) started
    at the true intrinsics and the true poses, so no view starts in a wrong basin.

    With noise, the mirrored minimum of a weakly foreshortened view can be the lower one; so
    after each solve every view whose mirrored minimum (intrinsics fixed, see :func:`basins`)
    fits better is switched to it and the bundle is solved again, until no view changes.
    ``info["views_preferring_mirror"]`` counts the switched views.
    """
    lens = get_model("opencv5")
    p0 = ds.camera.planecal_params
    free = np.ones(lens.n_params, dtype=bool)
    free[4] = False  # skew
    V = len(ds)
    npts = max(len(o) for o in ds.object_points)
    obj = np.zeros((V, npts, 3))
    img = np.zeros((V, npts, 2))
    mask = np.zeros((V, npts), dtype=bool)
    for i, (o, m) in enumerate(zip(ds.object_points, ds.image_points)):
        obj[i, : len(o)], img[i, : len(m)], mask[i, : len(m)] = o, m, True
    problem = BundleProblem([CameraBlock(lens, p0, free)], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj)
    R, t = ds.R.copy(), ds.t.copy()
    switched: set[int] = set()
    for _ in range(max_rounds):
        state = BundleState([p0.copy()], np.eye(3)[None], np.zeros((1, 3)), R, t, np.zeros((0, 3)))
        sol = solve_bundle(problem, state, options=LMOptions(max_iterations=200))
        p0 = sol.state.params[0]
        R, t = sol.state.R_f.copy(), sol.state.t_f.copy()
        K = np.array([[p0[0], 0.0, p0[2]], [0.0, p0[1], p0[3]], [0.0, 0.0, 1.0]])
        fit = _fit_from(K, p0[5:10], R, t, ds, info={"converged": sol.lm.converged, "iterations": sol.lm.iterations})
        bs = basins(fit, ds)
        flip = np.flatnonzero((bs.separation >= MIRROR_SEPARATION_DEG) & (bs.angle_mirror > bs.angle_true)
                              & (bs.rms_mirror < fit.per_view_rms * (1.0 - 1e-9)))
        if not len(flip):
            break
        switched.update(int(i) for i in flip)
        R[flip], t[flip] = bs.R_mirror[flip], bs.t_mirror[flip]
    fit.info["views_preferring_mirror"] = len(switched)
    return fit


# ------------------------------------------------------------------------------- part 1
def _same_optimum(pc: Fit, cv: Fit) -> dict[str, Any]:
    """RMS relative difference and parameter differences in units of both tools' sigmas."""
    names = INTRINSIC_NAMES + DIST5
    diff = pc.params - cv.params
    sig_pc = np.array([pc.std.get(n, np.nan) for n in names])
    sig_cv = np.array([cv.std.get(n, np.nan) for n in names])
    sig = np.fmin(sig_pc, sig_cv)
    rel_rms = abs(pc.rms - cv.rms) / cv.rms
    within = bool(np.all(np.abs(diff[:4]) <= sig[:4]))
    return {
        "rms_planecal": pc.rms,
        "rms_opencv": cv.rms,
        "rms_rel_diff": rel_rms,
        "param_diff": dict(zip(names, diff.tolist())),
        "std_planecal": dict(zip(names, sig_pc.tolist())),
        "std_opencv": dict(zip(names, sig_cv.tolist())),
        "max_abs_diff_over_sigma_fx_cy": float(np.max(np.abs(diff[:4]) / sig[:4])),
        "max_abs_diff_over_sigma_all": float(np.max(np.abs(diff) / sig)),
        "same_optimum": bool(rel_rms <= 1e-6 and within),
    }


#: ``cv2.calibrateCameraExtended`` (OpenCV's standard deviations) forms the dense covariance of
#: all 18 + 6 V parameters: at 2000 views it held more than 8 GB, so it is called up to here.
EXTENDED_MAX_VIEWS = 500


def bench_speed(view_counts: list[int], repeats: dict[int, int], seed: int, camera: CameraTruth,
                board: np.ndarray, poses: PoseDistribution, sigma: float, tmpdir: Path,
                control_views: int | None, single_thread_views: tuple[int, ...] = ()) -> dict[str, Any]:
    """Part 1 (see the module docstring)."""
    rows = []
    for n in view_counts:
        ds = random_dataset(np.random.default_rng([seed, 1, n]), camera, board, n, poses, sigma)
        obj, img = ds.opencv_inputs()
        t0 = time.perf_counter()
        obs = ds.observations()
        t_obs = time.perf_counter() - t0
        fns: dict[str, Callable[[], object]] = {
            "planecal": lambda obs=obs: calibrate(obs),
            "opencv": lambda obj=obj, img=img: cv2.calibrateCamera(obj, img, camera.image_size, None, None),
        }
        timings, results = time_interleaved(fns, repeats[n], warmup=1 if n <= 100 else 0)
        pc = planecal_fit(ds, cast(CalibrationResult, results["planecal"]))
        if n <= EXTENDED_MAX_VIEWS:
            cv = opencv_fit(ds, cv2.calibrateCameraExtended(obj, img, camera.image_size, None, None), extended=True)
        else:
            cv = opencv_fit(ds, cast(tuple, results["opencv"]))
        check = _same_optimum(pc, cv)
        tp, tc = timings["planecal"], timings["opencv"]
        rows.append({
            "views": n,
            "points": int(sum(len(m) for m in ds.image_points)),
            "planecal": tp.to_dict(),
            "opencv": tc.to_dict(),
            "ratio_min": tp.min / tc.min,
            "ratio_median": tp.median / tc.median,
            "ratio_cpu_median": tp.cpu_median / tc.cpu_median,
            "planecal_iterations": pc.info["iterations"],
            "planecal_mirrored_poses_fixed": len(pc.info["mirrored_poses_fixed"]),
            "observations_from_arrays_s": t_obs,
            "check": check,
        })
        print(f"  speed: {n} views done ({tp.min:.3f} s vs {tc.min:.3f} s)", flush=True)
    out: dict[str, Any] = {"rows": rows}
    if control_views:
        # OpenCV alone in a fresh interpreter, glibc's default allocator thresholds
        ds = random_dataset(np.random.default_rng([seed, 1, control_views]), camera, board, control_views,
                            poses, sigma)
        path = _save_npz(tmpdir / f"speed_{control_views}.npz", ds)
        w = run_worker([__file__, "--worker", "opencv", "--data", str(path), "--repeats", str(repeats[control_views])],
                       env={"PLANECAL_NO_MALLOC_TUNING": "1"})
        same = next(r for r in rows if r["views"] == control_views)
        out["opencv_fresh_process"] = {"views": control_views, "wall_min_s": min(w["times"]),
                                       "wall_s": w["times"], "in_process_wall_min_s": same["opencv"]["wall_min_s"]}
    if single_thread_views:
        out["single_thread"] = [_single_thread_row(n, repeats[n], seed, camera, board, poses, sigma)
                                for n in single_thread_views]
        out["blas_single_thread"] = []
        for n in single_thread_views:
            ds = random_dataset(np.random.default_rng([seed, 1, n]), camera, board, n, poses, sigma)
            path = _save_npz(tmpdir / f"speed_blas1_{n}.npz", ds)
            w = run_worker([__file__, "--worker", "both", "--data", str(path), "--repeats", str(repeats[n])],
                           env={"OPENBLAS_NUM_THREADS": "1"})
            out["blas_single_thread"].append({"views": n, **w, "ratio_min": w["planecal"]["wall_min_s"] /
                                              w["opencv"]["wall_min_s"], "ratio_median": w["planecal"]["wall_median_s"]
                                              / w["opencv"]["wall_median_s"]})
            print(f"  speed (OPENBLAS_NUM_THREADS=1): {n} views done", flush=True)
    return out


def _single_thread_row(n: int, repeats: int, seed: int, camera: CameraTruth, board: np.ndarray,
                       poses: PoseDistribution, sigma: float) -> dict[str, Any]:
    """Both tools restricted to one thread (``PLANECAL_THREADS=1``, ``cv2.setNumThreads(1)``):
    the comparison least disturbed by other processes competing for the cores."""
    ds = random_dataset(np.random.default_rng([seed, 1, n]), camera, board, n, poses, sigma)
    obs = ds.observations()
    obj, img = ds.opencv_inputs()
    old_env, old_cv = os.environ.get("PLANECAL_THREADS"), cv2.getNumThreads()
    os.environ["PLANECAL_THREADS"] = "1"
    cv2.setNumThreads(1)
    try:
        timings, _ = time_interleaved({
            "planecal": lambda: calibrate(obs),
            "opencv": lambda: cv2.calibrateCamera(obj, img, camera.image_size, None, None),
        }, repeats, warmup=1)
    finally:
        if old_env is None:
            os.environ.pop("PLANECAL_THREADS", None)
        else:
            os.environ["PLANECAL_THREADS"] = old_env
        cv2.setNumThreads(old_cv)
    tp, tc = timings["planecal"], timings["opencv"]
    print(f"  speed (1 thread): {n} views done ({tp.min:.3f} s vs {tc.min:.3f} s)", flush=True)
    return {"views": n, "planecal": tp.to_dict(), "opencv": tc.to_dict(), "ratio_min": tp.min / tc.min,
            "ratio_median": tp.median / tc.median}


def print_speed(res: dict[str, Any], md: bool) -> None:
    rows = []
    for r in res["rows"]:
        c = r["check"]
        tp, tc = r["planecal"], r["opencv"]
        rows.append([r["views"], f"{tp['wall_min_s'] * 1e3:.1f}", f"{tp['wall_median_s'] * 1e3:.1f}",
                     f"{tc['wall_min_s'] * 1e3:.1f}", f"{tc['wall_median_s'] * 1e3:.1f}",
                     f"{r['ratio_min']:.3f}", f"{r['ratio_median']:.3f}", f"{r['ratio_cpu_median']:.3f}",
                     r["planecal"]["repeats"], f"{c['rms_planecal']:.6f}", f"{c['rms_rel_diff']:.1e}",
                     f"{c['max_abs_diff_over_sigma_fx_cy']:.1e}", "yes" if c["same_optimum"] else "NO"])
    print(format_table("Part 1 - speed (ms; ratio = planecal/OpenCV)",
                       ["views", "pc min", "pc med", "cv min", "cv med", "ratio min", "ratio med", "ratio cpu",
                        "reps", "RMS px", "RMS rel diff", "max abs(d)/sigma", "same optimum"], rows, markdown=md))
    for key, title in (("single_thread", "Part 1b - one thread each (PLANECAL_THREADS=1, cv2.setNumThreads(1)), ms"),
                       ("blas_single_thread", "Part 1c - fresh process with OPENBLAS_NUM_THREADS=1 (numpy's BLAS "
                                              "single-threaded; default threads otherwise), ms")):
        if not res.get(key):
            continue
        rows1 = [[r["views"], f"{r['planecal']['wall_min_s'] * 1e3:.1f}", f"{r['planecal']['wall_median_s'] * 1e3:.1f}",
                  f"{r['opencv']['wall_min_s'] * 1e3:.1f}", f"{r['opencv']['wall_median_s'] * 1e3:.1f}",
                  f"{r['ratio_min']:.3f}", f"{r['ratio_median']:.3f}", r["planecal"]["repeats"]]
                 for r in res[key]]
        print(format_table(title, ["views", "pc min", "pc med", "cv min", "cv med", "ratio min", "ratio med", "reps"],
                           rows1, markdown=md))
    if "opencv_fresh_process" in res:
        f = res["opencv_fresh_process"]
        print(f"  control: OpenCV at {f['views']} views in a fresh process without planecal's allocator setting: "
              f"min {f['wall_min_s'] * 1e3:.1f} ms (in this process: {f['in_process_wall_min_s'] * 1e3:.1f} ms)\n")


# ------------------------------------------------------------------------------- part 2
def _save_npz(path: Path, ds: Dataset) -> Path:
    np.savez(path, object_points=np.stack(ds.object_points), image_points=np.stack(ds.image_points),
             image_size=np.array(ds.camera.image_size))
    return path


def worker(tool: str, data: Path, repeats: int) -> None:
    """Subprocess entry point: load a data set, reset the peak-RSS mark, solve ``repeats``
    times; print JSON with the wall times, the RSS before and the peak during the solves.
    ``tool == "both"``: time both tools alternately (:func:`time_interleaved`), no memory."""
    d = np.load(data)
    size = (int(d["image_size"][0]), int(d["image_size"][1]))
    objs, imgs = list(d["object_points"]), list(d["image_points"])
    fn: Callable[[], object]
    if tool == "both":
        img2 = [m.reshape(-1, 1, 2) for m in imgs]
        obs = Observations.from_arrays(objs, imgs, size)
        timings, _ = time_interleaved({"planecal": lambda: calibrate(obs),
                                       "opencv": lambda: cv2.calibrateCamera(objs, img2, size, None, None)},
                                      repeats, warmup=1)
        print(json.dumps({k: v.to_dict() for k, v in timings.items()}))
        return
    if tool == "opencv":
        img2 = [m.reshape(-1, 1, 2) for m in imgs]
        fn = lambda: cv2.calibrateCamera(objs, img2, size, None, None)  # noqa: E731
    else:
        obs = Observations.from_arrays(objs, imgs, size)
        fn = lambda: calibrate(obs)  # noqa: E731
    gc.collect()
    reset = reset_peak_rss()
    before = rss_mb() if reset else max_rss_mb()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    peak = max_rss_mb()
    print(json.dumps({"tool": tool, "times": times, "rss_before_mb": before, "peak_rss_mb": peak,
                      "growth_mb": peak - before, "peak_reset": reset}))


def bench_memory(n_views: int, seed: int, camera: CameraTruth, board: np.ndarray, poses: PoseDistribution,
                 sigma: float, tmpdir: Path) -> dict[str, Any]:
    """Part 2 (see the module docstring)."""
    ds = random_dataset(np.random.default_rng([seed, 2, n_views]), camera, board, n_views, poses, sigma)
    obs = ds.observations()
    out, traced = traced_peak_mb(lambda: calibrate(obs))
    res = cast(CalibrationResult, out)
    path = _save_npz(tmpdir / f"memory_{n_views}.npz", ds)
    pc = run_worker([__file__, "--worker", "planecal", "--data", str(path), "--repeats", "1"])
    cv = run_worker([__file__, "--worker", "opencv", "--data", str(path), "--repeats", "1"],
                    env={"PLANECAL_NO_MALLOC_TUNING": "1"})
    input_mb = (sum(o.nbytes for o in ds.object_points) + sum(m.nbytes for m in ds.image_points)) / 1e6
    return {"views": n_views, "points": int(sum(len(m) for m in ds.image_points)), "input_arrays_mb": input_mb,
            "planecal_tracemalloc_peak_mb": traced, "planecal_rss": pc, "opencv_rss": cv,
            "planecal_rms": res.rms}


def print_memory(res: dict[str, Any], md: bool) -> None:
    pc, cv = res["planecal_rss"], res["opencv_rss"]
    rows = [["planecal", f"{res['planecal_tracemalloc_peak_mb']:.1f}", f"{pc['growth_mb']:.1f}",
             f"{pc['rss_before_mb']:.0f}", f"{pc['times'][0]:.2f}"],
            ["OpenCV", "n/a (C++ heap not traced)", f"{cv['growth_mb']:.1f}", f"{cv['rss_before_mb']:.0f}",
             f"{cv['times'][0]:.2f}"]]
    print(format_table(f"Part 2 - peak memory of a {res['views']}-view solve ({res['points']} points, input arrays "
                       f"{res['input_arrays_mb']:.1f} MB; MB = 10^6 bytes)",
                       ["tool", "tracemalloc peak MB", "RSS growth MB", "RSS before MB", "time s"], rows,
                       markdown=md))


# ------------------------------------------------------------------------------- part 3
MIRROR_SEPARATION_DEG = 5.0
STUCK_FACTOR = 3.0
STUCK_FLOOR_PX = 0.01


def mirrored_poses(R: np.ndarray, t: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The other pose of the planar two-fold ambiguity: the board normal ``n`` reflected about
    the line of sight ``v`` through the board centre (``n' = 2 (n.v) v - n``, a rotation by pi
    about ``v``), the in-plane axes turned back by pi, the board centre kept in place.

    R, t: (V, 3, 3), (V, 3) ``cam_from_board``; centre: (V, 3) board centres (board frame).
    """
    c = np.einsum("vij,vj->vi", R, centre) + t
    v = c / np.linalg.norm(c, axis=1, keepdims=True)
    Q = 2.0 * v[:, :, None] * v[:, None, :] - np.eye(3)
    R2 = Q @ R @ np.diag([-1.0, -1.0, 1.0])
    return R2, c - np.einsum("vij,vj->vi", R2, centre)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise angle (deg) between unit vectors (V, 3)."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, 1), -1.0, 1.0)))


@dataclass
class Basins:
    """Per view, the two local minima of the view's reprojection error for a fit's intrinsics.

    Attributes
    ----------
    angle_true, angle_mirror
        (V,) angle (deg) of the fit's board normal to the normal of the minimum reached from
        the true pose and from its mirrored pose (``cv2.solvePnPRefineLM``, intrinsics fixed).
    separation
        (V,) angle (deg) between the two minima's normals (about 0 where the mirrored pose is
        not a separate minimum).
    rms_true, rms_mirror
        (V,) per-view RMS (px) at the two minima.
    R_mirror, t_mirror
        (V, 3, 3), (V, 3) the mirrored minima (``cam_from_board``).
    """

    angle_true: np.ndarray
    angle_mirror: np.ndarray
    separation: np.ndarray
    rms_true: np.ndarray
    rms_mirror: np.ndarray
    R_mirror: np.ndarray
    t_mirror: np.ndarray

    @property
    def mirrored(self) -> np.ndarray:
        """(V,) bool: the fit's pose is the mirrored minimum (the two are distinct, >= 5 deg)."""
        return (self.separation >= MIRROR_SEPARATION_DEG) & (self.angle_mirror < self.angle_true)


def basins(fit: Fit, ds: Dataset) -> Basins:
    """Refine every view's pose from the true pose and from its mirror with the fit's intrinsics
    fixed, and compare the fit's pose with the two minima (see :class:`Basins`)."""
    centre = np.array([o.mean(0) for o in ds.object_points])
    R_m, t_m = mirrored_poses(ds.R, ds.t, centre)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    out = {}
    for key, (Rs, ts) in {"true": (ds.R, ds.t), "mirror": (R_m, t_m)}.items():
        Ro, to, rms = [], [], []
        for i in range(len(ds)):
            rvec, tvec = cv2.Rodrigues(Rs[i])[0], ts[i].reshape(3, 1).copy()
            rvec, tvec = cv2.solvePnPRefineLM(ds.object_points[i], ds.image_points[i], fit.K, fit.dist, rvec, tvec,
                                              criteria=crit)
            R = cv2.Rodrigues(rvec)[0]
            Ro.append(R)
            to.append(tvec.ravel())
            uv = project(fit.K, fit.dist, R, tvec.ravel(), ds.object_points[i])
            rms.append(float(np.sqrt(np.mean(np.sum((uv - ds.image_points[i]) ** 2, -1)))))
        out[key] = (np.array(Ro), np.array(to), np.array(rms))
    n_e = fit.R[:, :, 2]
    n_a, n_b = out["true"][0][:, :, 2], out["mirror"][0][:, :, 2]
    return Basins(_angle_deg(n_e, n_a), _angle_deg(n_e, n_b), _angle_deg(n_a, n_b), out["true"][2],
                  out["mirror"][2], out["mirror"][0], out["mirror"][1])


WORST_VIEWS_KEPT = 20
#: below this optimum RMS (px) a data set is noise-free and RMS ratios are not reported
NOISE_FREE_RMS = 1e-9
#: a mirrored view whose normal is within this angle (deg) of the mirrored minimum's sits in it
AT_MINIMUM_DEG = 0.1


def _rounded(x: np.ndarray, digits: int = 4) -> list[float]:
    """A float array as a list rounded to ``digits`` significant digits (for the results file)."""
    return [float(f"{v:.{digits}g}") for v in np.asarray(x, dtype=np.float64).ravel()]


def analyse_fit(fit: Fit, ref: Fit, ds: Dataset) -> dict[str, Any]:
    """Mirrored and stuck views of ``fit`` and its bias against the noise-only optimum ``ref``."""
    bs = basins(fit, ds)
    mirrored = bs.mirrored
    thr = STUCK_FACTOR * np.maximum(ref.per_view_rms, STUCK_FLOOR_PX)
    stuck = fit.per_view_rms > thr
    noisy = ref.rms > NOISE_FREE_RMS
    ratio = fit.per_view_rms / np.maximum(ref.per_view_rms, 1e-300)
    sel = np.flatnonzero(stuck | mirrored)
    d = fit.params - ref.params
    return {
        "rms": fit.rms,
        "rms_over_optimum": fit.rms / ref.rms if noisy else None,
        "mirrored": int(mirrored.sum()),
        "mirrored_better_in_true_basin": int((mirrored & (bs.rms_true < fit.per_view_rms)).sum()),
        "views_with_two_minima": int((bs.separation >= MIRROR_SEPARATION_DEG).sum()),
        "stuck": int(stuck.sum()),
        "stuck_and_mirrored": int((stuck & mirrored).sum()),
        "mirrored_view_rms_over_optimum": _rounded(np.sort(ratio[mirrored])) if noisy else [],
        "mirrored_view_rms_px": _rounded(np.sort(fit.per_view_rms[mirrored])),
        "mirrored_view_angle_to_mirror_deg": _rounded(np.sort(bs.angle_mirror[mirrored])),
        "mirrored_view_angle_to_true_deg": _rounded(np.sort(bs.angle_true[mirrored])),
        # the worst views (largest RMS over the optimum's), to keep the results file small
        "worst_views": [
            {"view": int(i), "rms": float(fit.per_view_rms[i]), "optimum_rms": float(ref.per_view_rms[i]),
             "mirrored": bool(mirrored[i]), "rms_in_true_basin": float(bs.rms_true[i]),
             "rms_in_mirror_basin": float(bs.rms_mirror[i]), "angle_to_true_min_deg": float(bs.angle_true[i]),
             "angle_to_mirror_min_deg": float(bs.angle_mirror[i])}
            for i in sel[np.argsort(-ratio[sel])][:WORST_VIEWS_KEPT]],
        "pp_bias_px": d[2:4].tolist(),
        "pp_bias_norm_px": float(np.hypot(d[2], d[3])),
        "f_bias_px": d[0:2].tolist(),
        "params": fit.params.tolist(),
        **{k: v for k, v in fit.info.items() if k != "stop_reason"},
    }


def bench_mirrored(name: str, n_sets: int, n_views: int, seed: int, camera: CameraTruth, board: np.ndarray,
                   poses: PoseDistribution, sigma: float, *, reference_check: bool) -> dict[str, Any]:
    """Part 3 for one pose distribution (see the module docstring)."""
    sets = []
    for s in range(n_sets):
        ds = random_dataset(np.random.default_rng([seed, 3, s]), camera, board, n_views, poses, sigma)
        ref = reference_optimum(ds)
        row: dict[str, Any] = {"set": s, "optimum_rms": ref.rms, "optimum_pp_minus_truth": (ref.params[2:4] -
                               np.array(camera.params[2:4])).tolist(), "optimum_converged": ref.info["converged"]}
        bs = basins(ref, ds)
        row["optimum_mirrored"] = int(bs.mirrored.sum())
        row["optimum_views_preferring_mirror"] = ref.info["views_preferring_mirror"]
        row["views_with_two_minima"] = int((bs.separation >= MIRROR_SEPARATION_DEG).sum())
        if reference_check:
            # independent check of the optimum: OpenCV started at the true intrinsics
            obj, img = ds.opencv_inputs()
            out = cv2.calibrateCamera(obj, img, camera.image_size, camera.K.copy(), camera.dist.copy(),
                                      flags=cv2.CALIB_USE_INTRINSIC_GUESS)
            row["opencv_from_truth_rms"] = opencv_fit(ds, out).rms
        t0 = time.perf_counter()
        cv = opencv_fit(ds, opencv_calibrate(ds))
        t_cv = time.perf_counter() - t0
        row["opencv"] = analyse_fit(cv, ref, ds) | {"time_s": t_cv}
        t0 = time.perf_counter()
        try:
            pc_res = calibrate(ds.observations())
        except PlanecalError as exc:
            row["planecal"] = {"error": f"{type(exc).__name__}: {exc.message}"}
        else:
            pc = planecal_fit(ds, pc_res)
            row["planecal"] = analyse_fit(pc, ref, ds) | {"time_s": time.perf_counter() - t0}
        sets.append(row)
        print(f"  mirror[{name}]: set {s + 1}/{n_sets} done", flush=True)
    return {"name": name, "views": n_views, "sigma_px": sigma, "camera": camera.to_dict(),
            "board": {"nx": 10, "ny": 7, "pitch_mm": float(board[1, 0] - board[0, 0])},
            "poses": poses.to_dict(), "sets": sets, "summary": _mirror_summary(sets)}


def _median(x: list[float]) -> float | None:
    return float(np.median(x)) if len(x) else None


def _max(x: list[float]) -> float | None:
    return float(np.max(x)) if len(x) else None


def _mirror_summary(sets: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for tool in ("opencv", "planecal"):
        ok = [r[tool] for r in sets if "error" not in r[tool]]
        pp = np.array([r["pp_bias_norm_px"] for r in ok]) if ok else np.zeros(0)
        ratio = np.array([r["rms_over_optimum"] for r in ok if r["rms_over_optimum"] is not None])
        ratios = [x for r in ok for x in r["mirrored_view_rms_over_optimum"]]
        out[tool] = {
            "sets": len(sets),
            "errors": len(sets) - len(ok),
            "sets_with_mirrored": sum(r["mirrored"] > 0 for r in ok),
            "sets_with_stuck": sum(r["stuck"] > 0 for r in ok),
            "mirrored_views": sum(r["mirrored"] for r in ok),
            "stuck_views": sum(r["stuck"] for r in ok),
            "stuck_and_mirrored_views": sum(r["stuck_and_mirrored"] for r in ok),
            "mirrored_better_in_true_basin": sum(r["mirrored_better_in_true_basin"] for r in ok),
            "mirrored_at_the_mirrored_minimum": sum(a < AT_MINIMUM_DEG for r in ok
                                                    for a in r["mirrored_view_angle_to_mirror_deg"]),
            "pp_bias_rms_px": float(np.sqrt(np.mean(pp**2))) if len(pp) else None,
            "pp_bias_max_px": float(pp.max()) if len(pp) else None,
            "rms_over_optimum_max": float(ratio.max()) if len(ratio) else None,
            "rms_over_optimum_median": float(np.median(ratio)) if len(ratio) else None,
            "max_rms_px": max(r["rms"] for r in ok) if ok else None,
            "mirrored_view_rms_over_optimum_median": _median(ratios),
            "mirrored_view_rms_over_optimum_max": _max(ratios),
            "mirrored_view_rms_px_median": _median([x for r in ok for x in r["mirrored_view_rms_px"]]),
            "mirrored_view_rms_px_max": _max([x for r in ok for x in r["mirrored_view_rms_px"]]),
            "mirrored_view_angle_to_mirror_deg_median": _median(
                [x for r in ok for x in r["mirrored_view_angle_to_mirror_deg"]]),
            "mirrored_view_angle_to_true_deg_median": _median(
                [x for r in ok for x in r["mirrored_view_angle_to_true_deg"]]),
            "errors_text": [r[tool]["error"] for r in sets if "error" in r[tool]],
        }
        if tool == "planecal":
            out[tool]["sets_guard_triggered"] = sum(len(r["mirrored_poses_fixed"]) > 0 for r in ok)
            out[tool]["views_fixed_by_guard"] = sum(len(r["mirrored_poses_fixed"]) for r in ok)
    return out


def print_mirrored(res: dict[str, Any], md: bool) -> None:
    noisy = res["sigma_px"] > 0
    rows = []
    for r in res["sets"]:
        for tool in ("opencv", "planecal"):
            a = r[tool]
            if "error" in a:
                rows.append([r["set"], tool, a["error"][:60], "", "", "", "", ""])
                continue
            rms = f"{a['rms_over_optimum']:.4f}" if noisy else f"{a['rms']:.1e}"
            guard = len(a["mirrored_poses_fixed"]) if tool == "planecal" else ""
            rows.append([r["set"], tool, rms, a["mirrored"], a["stuck"], a["stuck_and_mirrored"],
                         f"{a['pp_bias_px'][0]:+.2f}, {a['pp_bias_px'][1]:+.2f}", guard])
    p = res["poses"]
    title = (f"Part 3 - mirrored planar poses, distribution {res['name']!r}: {res['views']} views, sigma "
             f"{res['sigma_px']} px, depth {p['depth_mm']} mm, tilt {p['tilt_deg']} deg, roll {p['roll_deg']} deg; "
             f"board pitch {res['board']['pitch_mm']:g} mm; noise-only optimum RMS "
             f"{np.mean([r['optimum_rms'] for r in res['sets']]):.4g} px (mean)")
    print(format_table(title, ["set", "tool", "RMS/optimum" if noisy else "RMS px", "mirrored", "stuck",
                               "stuck&mirr", "pp bias px", "guard fixed"], rows, markdown=md))
    pref = [r["optimum_views_preferring_mirror"] for r in res["sets"]]
    two = [r["views_with_two_minima"] for r in res["sets"]]
    print(f"  noise-only optimum: views with two distinct minima per set {two}; views whose data prefer the "
          f"mirrored minimum (counted as mirrored for every tool that finds the optimum) {pref}")
    chk = [abs(r["opencv_from_truth_rms"] - r["optimum_rms"]) for r in res["sets"] if "opencv_from_truth_rms" in r]
    if chk:
        ref = min(r["optimum_rms"] for r in res["sets"])
        rel = f"{max(chk) / ref:.1e} relative" if noisy else f"{max(chk):.1e} px"
        print(f"  check: OpenCV started at the true intrinsics reaches the optimum's RMS to {rel} (worst set)")
    srows = []
    for tool, s in res["summary"].items():
        srows.append([tool, f"{s['sets'] - s['errors']}/{s['sets']}", s["sets_with_mirrored"], s["sets_with_stuck"],
                      s["mirrored_views"], s["stuck_views"],
                      "" if s["pp_bias_rms_px"] is None else f"{s['pp_bias_rms_px']:.2f}",
                      "" if s["pp_bias_max_px"] is None else f"{s['pp_bias_max_px']:.2f}",
                      "" if s["rms_over_optimum_max"] is None or not noisy else f"{s['rms_over_optimum_max']:.4f}",
                      s.get("sets_guard_triggered", "")])
    for tool, s in res["summary"].items():
        if s["mirrored_views"]:
            if noisy:
                level = (f"per-view RMS / optimum median {s['mirrored_view_rms_over_optimum_median']:.2f}, "
                         f"max {s['mirrored_view_rms_over_optimum_max']:.2f}")
            else:
                level = (f"per-view RMS median {s['mirrored_view_rms_px_median']:.3f} px, "
                         f"max {s['mirrored_view_rms_px_max']:.3f} px")
            print(f"  {tool}: mirrored views: {level}; their normal is "
                  f"{s['mirrored_view_angle_to_mirror_deg_median']:.3f} deg from the mirrored minimum's and "
                  f"{s['mirrored_view_angle_to_true_deg_median']:.1f} deg from the true-basin minimum's (medians); "
                  f"{s['mirrored_at_the_mirrored_minimum']} of {s['mirrored_views']} within {AT_MINIMUM_DEG} deg of "
                  f"the mirrored minimum; {s['mirrored_better_in_true_basin']} would fit better in the true basin")
        for e in s["errors_text"]:
            print(f"  {tool} error: {e[:200]}")
    print()
    print(format_table(f"Part 3 summary ({res['name']!r})",
                       ["tool", "solved", "sets w/ mirrored", "sets w/ stuck", "mirrored views", "stuck views",
                        "pp bias RMS px", "pp bias max px", "max RMS/optimum", "guard triggered (sets)"], srows,
                       markdown=md))


# ------------------------------------------------------------------------------- part 4
PAPER_F = 4457.0
PAPER_PP = (650.0, 515.0)
PAPER_SIZE = (1300, 1030)


def paper_two_views(rng: np.random.Generator, board: np.ndarray, pp=PAPER_PP) -> Dataset:
    """Two views of the Zhang Yong-jun set-up (docs/experiments/zhang2003.md §2; see the module docstring);
    points outside dropped."""
    cam = CameraTruth(PAPER_SIZE, (PAPER_F, PAPER_F, *pp, 0.0, 0.0, 0.0, 0.0, 0.0))
    W, H = PAPER_SIZE
    Rs, ts, objs, imgs = [], [], [], []
    while len(Rs) < 2:
        tilt, az, roll = np.radians([rng.uniform(15.0, 35.0), rng.uniform(0.0, 360.0), rng.uniform(-180.0, 180.0)])
        dist = rng.uniform(1900.0, 2100.0)
        C = dist * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
        z = -C / np.linalg.norm(C)  # look at the grid centre; board +Y appears upwards before the roll
        x = np.cross(z, [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        R = Rz(roll) @ np.stack([x, np.cross(z, x), z])
        t = -R @ C
        uv = project(cam.K, cam.dist, R, t, board)
        inside = (uv[:, 0] >= -0.5) & (uv[:, 0] <= W - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= H - 0.5)
        if inside.mean() < 0.8:
            continue
        Rs.append(R)
        ts.append(t)
        objs.append(board[inside])
        imgs.append(uv[inside] + rng.normal(0.0, 0.5, (int(inside.sum()), 2)))
    return Dataset(cam, objs, imgs, np.array(Rs), np.array(ts), 0.5)


TWO_VIEW_MODELS: dict[str, tuple[str | tuple[str, ...], int]] = {
    # name: (planecal distortion, OpenCV flags)
    "pinhole": ("none", cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST),
    "4 terms": (("K1", "K2", "P1", "P2"), cv2.CALIB_FIX_K3),
    "5 terms": (DIST5, 0),
}


def _two_view_status(K: np.ndarray, pp=PAPER_PP) -> tuple[str, list[float]]:
    err = [K[0, 0] - PAPER_F, K[1, 1] - PAPER_F, K[0, 2] - pp[0], K[1, 2] - pp[1]]
    if not np.all(np.isfinite(err)):
        return "non-finite", err
    if max(abs(err[0]), abs(err[1])) > 0.1 * PAPER_F or np.hypot(err[2], err[3]) > 50.0:
        return "wrong", err
    return "ok", err


#: the paper's E2 (Fig. 2) moves the principal point 30 px away from the image centre; OpenCV
#: starts every calibration at the centre, which in the undisplaced set-up is the truth
PAPER_PP_DISPLACED = (680.0, 515.0)


def bench_two_views(n_trials: int, seed: int, pp=PAPER_PP) -> dict[str, Any]:
    """Part 4 (see the module docstring); ``pp`` is the true principal point."""
    board = grid(25, 20, 18.0)
    rng = np.random.default_rng([seed, 4])
    trials: dict[str, dict[str, list]] = {m: {"planecal": [], "opencv": []} for m in TWO_VIEW_MODELS}
    zs: dict[str, list] = {m: [] for m in TWO_VIEW_MODELS}
    zcv: dict[str, list] = {m: [] for m in TWO_VIEW_MODELS}
    for k in range(n_trials):
        ds = paper_two_views(rng, board, pp)
        obs = ds.observations()
        obj, img = ds.opencv_inputs()
        for model, (dist, flags) in TWO_VIEW_MODELS.items():
            try:
                res = calibrate(obs, distortion=dist, min_views=2)
                status, err = _two_view_status(res.K, pp)
                sd = [res.std["fx"], res.std["fy"], res.std["cx"], res.std["cy"]]
                zs[model].append([e / s if s > 0 else np.inf for e, s in zip(err, sd)])
            except ConvergenceError:
                status, err = "no convergence", [np.nan] * 4
            except PlanecalError as exc:
                status, err = f"refused: {type(exc).__name__}", [np.nan] * 4
            trials[model]["planecal"].append((status, err))
            try:
                out = cv2.calibrateCameraExtended(obj, img, PAPER_SIZE, None, None, flags=flags)
                status, err = _two_view_status(out[1], pp)
                sd = np.asarray(out[5]).ravel()[:4]
                zcv[model].append([e / s if s > 0 else np.inf for e, s in zip(err, sd)])
            except cv2.error:
                status, err = "exception", [np.nan] * 4
            trials[model]["opencv"].append((status, err))
        if (k + 1) % max(1, n_trials // 4) == 0:
            print(f"  two views: {k + 1}/{n_trials} trials", flush=True)
    summary: dict[str, Any] = {}
    for model, tools in trials.items():
        ok_both = np.array([a[0] == "ok" and b[0] == "ok" for a, b in zip(tools["planecal"], tools["opencv"])])
        summary[model] = {}
        for tool, rows in tools.items():
            status = [r[0] for r in rows]
            err = np.array([r[1] for r in rows], dtype=np.float64)
            ok = np.array([s == "ok" for s in status])
            counts: dict[str, int] = {}
            for s in status:
                counts[s] = counts.get(s, 0) + 1

            def rms(e: np.ndarray) -> list[float] | None:
                return np.sqrt(np.mean(e**2, 0)).tolist() if len(e) else None

            summary[model][tool] = {"trials": n_trials, "failures": int((~ok).sum()), "status_counts": counts,
                                    "rms_err_fx_fy_cx_cy_ok": rms(err[ok]),
                                    "rms_err_fx_fy_cx_cy_both_ok": rms(err[ok_both]),
                                    "trials_both_ok": int(ok_both.sum())}
        # what the other tool returns where one fails
        pc_fail = np.array([r[0] != "ok" for r in tools["planecal"]])
        cv_err = np.array([r[1] for r in tools["opencv"]], dtype=np.float64)
        cv_ok = np.array([r[0] == "ok" for r in tools["opencv"]])
        sel = pc_fail & cv_ok
        summary[model]["opencv_where_planecal_failed"] = {
            "trials": int(pc_fail.sum()), "opencv_ok": int(sel.sum()),
            "opencv_rms_err_fx_fy_cx_cy": np.sqrt(np.mean(cv_err[sel] ** 2, 0)).tolist() if sel.any() else None}
        # answers (ok or "wrong") against each tool's own standard deviations
        # (cv2.calibrateCameraExtended's stdDeviationsIntrinsics for OpenCV): a wrong answer whose
        # error is within 3 sigma is uncertain and says so; beyond 3 sigma it is silently wrong
        for tool, zlist in (("planecal", zs[model]), ("opencv", zcv[model])):
            z = np.abs(np.array(zlist, dtype=np.float64).reshape(-1, 4))
            answered = [r for r in tools[tool] if not r[0].startswith(("refused", "no conv", "exception"))]
            wrong = np.array([r[0] == "wrong" for r in answered], dtype=bool)
            within = np.all(z <= 3.0, 1) if len(z) else np.zeros(0, bool)
            summary[model][f"{tool}_within_3_sigma"] = {
                "answers": int(len(z)), "all_within_3_sigma": int(within.sum()),
                "wrong_answers": int(wrong.sum()), "wrong_answers_within_3_sigma": int((within & wrong).sum()),
                "silently_wrong": int((~within & wrong).sum())}
    return {"trials": n_trials, "setup": {"f_px": PAPER_F, "pp_px": list(pp), "image_size": list(PAPER_SIZE),
                                          "grid": "25x20 at 18 mm", "distance_mm": [1900, 2100], "tilt_deg": [15, 35],
                                          "sigma_px": 0.5, "min_visible": 0.8},
            "failure_rule": "exception / refusal / no convergence, or max(|fx-f|,|fy-f|) > 10 % of f, or "
                            "|pp - pp_true| > 50 px",
            "models": {m: {"planecal_distortion": list(d) if not isinstance(d, str) else d, "opencv_flags": int(f)}
                       for m, (d, f) in TWO_VIEW_MODELS.items()},
            "summary": summary,
            "per_trial_status_and_errors_fx_fy_cx_cy_px": {
                m: {t: [[s, *(round(float(x), 3) for x in e)] for s, e in rows] for t, rows in tools.items()}
                for m, tools in trials.items()}}


def print_two_views(res: dict[str, Any], md: bool) -> None:
    rows = []
    for model, tools in res["summary"].items():
        for tool in ("planecal", "opencv"):
            s = tools[tool]
            e = s["rms_err_fx_fy_cx_cy_ok"]
            b = s["rms_err_fx_fy_cx_cy_both_ok"]
            kinds = ", ".join(f"{k} {v}" for k, v in sorted(s["status_counts"].items()) if k != "ok")
            rows.append([model, tool, f"{s['failures']}/{s['trials']}", kinds or "-",
                         "" if e is None else " / ".join(f"{x:.2f}" for x in e),
                         "" if b is None else " / ".join(f"{x:.2f}" for x in b)])
    pp = res["setup"]["pp_px"]
    print(format_table(f"Part 4 - two views at the paper's set-up, true principal point ({pp[0]:g}, {pp[1]:g}) "
                       f"({res['trials']} trials; RMS errors in px of fx / fy / cx / cy)",
                       ["model", "tool", "failures", "kinds", "RMS err (own ok trials)",
                        "RMS err (both ok)"], rows, markdown=md))
    for model, tools in res["summary"].items():
        w = tools["opencv_where_planecal_failed"]
        if w["trials"]:
            e = w["opencv_rms_err_fx_fy_cx_cy"]
            print(f"  {model}: where planecal failed ({w['trials']} trials) OpenCV was ok in {w['opencv_ok']}"
                  + ("" if e is None else f", RMS err there {' / '.join(f'{x:.1f}' for x in e)} px"))
        for tool in ("planecal", "opencv"):
            z = tools.get(f"{tool}_within_3_sigma")
            if z:
                print(f"  {model}: {tool} answers within 3 of their own sigma {z['all_within_3_sigma']}/{z['answers']};"
                      f" wrong answers {z['wrong_answers']}, of which beyond 3 sigma (silently wrong) "
                      f"{z['silently_wrong']}")
    print()


# ------------------------------------------------------------------------------- driver
SPEED_CAMERA = CameraTruth((1280, 960), (1100.0, 1098.0, 652.0, 471.0, -0.28, 0.09, 8e-4, -6e-4, -0.012))
SPEED_BOARD_PITCH = 30.0
SPEED_POSES = PoseDistribution(depth=(400.0, 800.0), tilt=(5.0, 45.0), roll=(-30.0, 30.0), margin=0.25)
#: wide-angle camera (77 deg horizontal field of view), small board far away: weak perspective
WIDE_CAMERA = CameraTruth((1280, 960), (800.0, 800.0, 652.0, 471.0, -0.30, 0.10, 8e-4, -6e-4, -0.02))
MIRROR_SETUPS: dict[str, tuple[CameraTruth, float, PoseDistribution]] = {
    "wide-small-board": (WIDE_CAMERA, 15.0,
                         PoseDistribution(depth=(600.0, 1200.0), tilt=(5.0, 25.0), roll=(-30.0, 30.0), margin=0.05)),
    "wide-medium-board": (WIDE_CAMERA, 20.0,
                          PoseDistribution(depth=(600.0, 1200.0), tilt=(5.0, 35.0), roll=(-30.0, 30.0), margin=0.05)),
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run (< 1 min); prints only unless --json is given")
    ap.add_argument("--parts", default="speed,memory,mirror,twoview",
                    help="comma-separated subset of speed,memory,mirror,twoview")
    ap.add_argument("--json", type=Path, default=None,
                    help=f"results file (default for a full run: {DEFAULT_JSON.relative_to(ROOT)})")
    ap.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    ap.add_argument("--seed", type=int, default=20240611)
    ap.add_argument("--report", type=Path, default=None, metavar="JSON",
                    help="print the tables of a results file written earlier, without running anything")
    ap.add_argument("--worker", choices=("planecal", "opencv", "both"), help=argparse.SUPPRESS)
    ap.add_argument("--data", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--repeats", type=int, default=1, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        worker(a.worker, a.data, a.repeats)
        return 0
    if a.report is not None:
        print_all(json.loads(a.report.read_text(encoding="utf-8")), a.markdown)
        return 0
    parts = [p.strip() for p in a.parts.split(",") if p.strip()]
    bad = set(parts) - {"speed", "memory", "mirror", "twoview"}
    if bad:
        ap.error(f"unknown part(s) {', '.join(sorted(bad))}")
    out_path = a.json if a.json is not None else (None if a.quick else DEFAULT_JSON)
    md = a.markdown
    t_start = time.perf_counter()
    payload: dict[str, Any] = {
        "format": "planecal-bench-single",
        "version": 1,
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": " ".join([Path(sys.argv[0]).name, *(argv if argv is not None else sys.argv[1:])]),
        "quick": a.quick,
        "seed": a.seed,
        "machine": machine_info(),
    }
    m = payload["machine"]
    print(f"machine: {m['cpu_model']}, {m['usable_cpus']} usable CPUs, load {m['load_average_1_5_15']}; python "
          f"{m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, opencv {m['opencv']} ({m['opencv_threads']} "
          f"threads)\n", flush=True)
    speed_board = grid(10, 7, SPEED_BOARD_PITCH)
    with tempfile.TemporaryDirectory(prefix="bench_single_") as tmp:
        tmpdir = Path(tmp)
        if "speed" in parts:
            if a.quick:
                counts, reps, control = [20, 100, 500], {20: 5, 100: 3, 500: 1}, None
            else:
                counts, reps, control = [20, 100, 500, 2000], {20: 15, 100: 9, 500: 5, 2000: 3}, 500
            res = bench_speed(counts, reps, a.seed, SPEED_CAMERA, speed_board, SPEED_POSES, 0.3, tmpdir, control,
                              () if a.quick else (20, 500))
            res.update(camera=SPEED_CAMERA.to_dict(), board={"nx": 10, "ny": 7, "pitch_mm": SPEED_BOARD_PITCH},
                       poses=SPEED_POSES.to_dict(), sigma_px=0.3,
                       model_check=_model_check(speed_board))
            payload["speed"] = res
            print_speed(res, md)
        if "memory" in parts:
            res = bench_memory(200 if a.quick else 2000, a.seed, SPEED_CAMERA, speed_board, SPEED_POSES, 0.3, tmpdir)
            payload["memory"] = res
            print_memory(res, md)
    if "mirror" in parts:
        runs = ([("wide-small-board", 0.3, 1, 150)] if a.quick else
                [("wide-small-board", 0.3, 10, 500), ("wide-small-board", 0.0, 10, 500),
                 ("wide-medium-board", 0.3, 10, 500)])
        payload["mirror"] = []
        for name, sigma, n_sets, n_views in runs:
            cam, pitch, poses = MIRROR_SETUPS[name]
            res = bench_mirrored(name, n_sets, n_views, a.seed, cam, grid(10, 7, pitch), poses, sigma,
                                 reference_check=not a.quick)
            payload["mirror"].append(res)
            print_mirrored(res, md)
    if "twoview" in parts:
        res = bench_two_views(10 if a.quick else 200, a.seed)
        payload["two_views"] = res
        print_two_views(res, md)
        res = bench_two_views(10 if a.quick else 200, a.seed, PAPER_PP_DISPLACED)
        payload["two_views_displaced_pp"] = res
        print_two_views(res, md)
    payload["elapsed_s"] = time.perf_counter() - t_start
    if out_path is not None:
        write_results(out_path, payload)
        print(f"results written to {out_path}")
    print(f"elapsed {payload['elapsed_s']:.0f} s")
    return 0


def print_all(payload: dict[str, Any], md: bool) -> None:
    """Print every part present in a results payload (as written by :func:`main`)."""
    m = payload["machine"]
    print(f"machine: {m['cpu_model']}, {m['usable_cpus']} usable CPUs, load {m['load_average_1_5_15']}; python "
          f"{m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, opencv {m['opencv']} ({m['opencv_threads']} "
          f"threads); run {payload['created']}, {payload['elapsed_s']:.0f} s\n")
    if "speed" in payload:
        print_speed(payload["speed"], md)
    if "memory" in payload:
        print_memory(payload["memory"], md)
    for res in payload.get("mirror", []):
        print_mirrored(res, md)
    if "two_views" in payload:
        print_two_views(payload["two_views"], md)
    if "two_views_displaced_pp" in payload:
        print_two_views(payload["two_views_displaced_pp"], md)


def _model_check(board: np.ndarray) -> dict[str, float]:
    """planecal's ``opencv5`` projection against ``cv2.projectPoints`` at the speed camera."""
    rng = np.random.default_rng(0)
    ds = random_dataset(rng, SPEED_CAMERA, board, 20, SPEED_POSES, 0.0)
    lens = get_model("opencv5")
    uv = np.stack([lens.project(SPEED_CAMERA.planecal_params, board @ R.T + t) for R, t in zip(ds.R, ds.t)])
    return {"max_abs_px_planecal_minus_opencv": float(np.abs(uv - np.stack(ds.image_points)).max())}


if __name__ == "__main__":
    sys.exit(main())
