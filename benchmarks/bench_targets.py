"""ChArUco and AprilGrid on the two real sets (issue 9): corners found, agreement, calibration.

    python benchmarks/bench_targets.py [--shared ../shared/datasets]

* pyCamSet ChArUco 20 x 20 (22 photos): corners of ``CharucoDetector`` (OpenCV, default) vs
  planecal; on the corners both find, their distance; calibration RMS of ``cv2.calibrateCamera``
  (k3 fixed) with each corner set.
* yac AprilGrid 6 x 6 (30 frames): OpenCV ``ArucoDetector`` defaults, OpenCV with
  ``markerBorderBits = 2`` and tuned thresholds, planecal; planecal's corners vs yac's own
  detections (matched by board point), and calibration RMS with each corner set.
* For each set: planecal's ``calibrate`` (opencv5 model with k3 fixed, i.e. ``k1,k2,p1,p2``) vs
  ``cv2.calibrateCamera`` on the **same** corners: relative differences of fx, fy, cx, cy.
"""

from __future__ import annotations

import argparse
import collections
import csv
import time
from pathlib import Path

import cv2
import numpy as np

from planecal import tune_allocator
from planecal.observations import Observations, View
from planecal.solvers.single import calibrate
from planecal.targets import detect, parse_target

# a benchmark times planecal as the planecal command runs it: with its allocator setting
# (planecal._perf; importing planecal alone leaves the allocator at glibc's defaults)
tune_allocator()


def _cv_calib(obj, img, size):
    rms, K, *_ = cv2.calibrateCamera([o.astype(np.float32) for o in obj], [p.astype(np.float32) for p in img],
                                     size, None, None, flags=cv2.CALIB_FIX_K3)
    return rms, K


def _agree(obj, img, size, names):
    views = [View(n, o, p) for n, o, p in zip(names, obj, img)]
    res = calibrate(Observations(size, views), distortion="k1,k2,p1,p2")
    _, K = _cv_calib(obj, img, size)
    Kp = res.camera.K
    return {k: abs(Kp[i, j] - K[i, j]) / K[0, 0] for k, (i, j) in
            {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}.items()}, res.rms


def charuco(root: Path):
    t = parse_target("charuco:20x20:4mm:3.2mm:DICT_4X4_1000")
    det = cv2.aruco.CharucoDetector(t.board)
    n_cv = n_pc = 0
    diff, O, P, Oc, Pc, names = [], [], [], [], [], []
    t_cv = t_pc = 0.0
    for f in sorted(root.glob("cal*.jpg"), key=lambda p: int(p.stem[3:])):
        g = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        t0 = time.perf_counter()
        cc, ci, _, _ = det.detectBoard(g)
        t1 = time.perf_counter()
        d = detect(g, t)
        t2 = time.perf_counter()
        t_cv += t1 - t0
        t_pc += t2 - t1
        ci = ci.ravel()
        n_cv += len(ci)
        n_pc += len(d.ids)
        com, a, b = np.intersect1d(d.ids, ci, return_indices=True)
        diff.append(np.linalg.norm(d.points[a] - cc.reshape(-1, 2)[b], axis=1))
        O.append(t.object_points()[d.ids])
        P.append(d.points)
        Oc.append(t.object_points()[ci])
        Pc.append(cc.reshape(-1, 2).astype(float))
        names.append(f.name)
    diff = np.concatenate(diff)
    print(f"ChArUco 20x20, {len(names)} photos: OpenCV CharucoDetector {n_cv} corners ({t_cv:.1f} s), "
          f"planecal {n_pc} corners ({t_pc:.1f} s); on the common corners median distance {np.median(diff):.3f} px")
    size = (1280, 1024)
    print(f"  cv2.calibrateCamera RMS (k3 = 0): OpenCV's corners {_cv_calib(Oc, Pc, size)[0]:.4f} px; "
          f"planecal's corners {_cv_calib(O, P, size)[0]:.4f} px")
    agree, rms = _agree(O, P, size, names)
    print("  planecal calibrate vs cv2.calibrateCamera on planecal's corners: "
          + ", ".join(f"{k} {100 * v:.3f} %" for k, v in agree.items()) + f" (planecal RMS {rms:.4f} px)")


def aprilgrid(root: Path):
    t = parse_target("aprilgrid:6x6:88mm:0.3")
    ref = collections.defaultdict(list)
    for f in (root / "grid0" / "cam0" / "data").glob("*.csv"):
        with open(f) as fh:
            for r in csv.DictReader(fh):
                ref[r["#ts"]].append((float(r["kp_x"]), float(r["kp_y"]),
                                      1000 * float(r["p_x"]), 1000 * float(r["p_y"])))
    dic = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    p_def = cv2.aruco.DetectorParameters()
    p_tuned = cv2.aruco.DetectorParameters()
    p_tuned.markerBorderBits = 2
    p_tuned.adaptiveThreshWinSizeMin, p_tuned.adaptiveThreshWinSizeMax, p_tuned.adaptiveThreshWinSizeStep = 3, 63, 4
    counts = collections.Counter()
    frames = collections.Counter()
    d_ref, O, P, names = [], [], [], []
    t_pc = 0.0
    for f in sorted((root / "cam0" / "data").glob("*.jpg")):
        g = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        for name, p in (("OpenCV defaults", p_def), ("OpenCV borderBits 2 + thresholds", p_tuned)):
            _, ids, _ = cv2.aruco.ArucoDetector(dic, p).detectMarkers(g)
            n = 0 if ids is None else int((np.asarray(ids) < 36).sum())
            counts[name] += 4 * n
            frames[name] += n > 0
        t0 = time.perf_counter()
        d = detect(g, t)
        t_pc += time.perf_counter() - t0
        if not d.found:
            continue
        counts["planecal"] += len(d.ids)
        frames["planecal"] += 1
        R = np.array(ref[f.stem])
        obj = t.object_points()[d.ids]
        for uv, X in zip(d.points, obj):
            m = np.flatnonzero(np.hypot(R[:, 2] - X[0], R[:, 3] - X[1]) < 0.01)
            if len(m):
                d_ref.append(np.hypot(*(uv - R[m[0], :2])))
        O.append(obj)
        P.append(d.points)
        names.append(f.stem)
    n_ref = sum(len(v) for v in ref.values())
    d_ref = np.array(d_ref)
    print(f"AprilGrid 6x6, 30 frames: yac {n_ref} corners in 30 frames; "
          + "; ".join(f"{k} {v} corners in {frames[k]} frames" for k, v in counts.items())
          + f" (planecal {t_pc:.1f} s)")
    print(f"  planecal vs yac, same board point: {len(d_ref)} corners, median {np.median(d_ref):.3f} px, "
          f"p95 {np.percentile(d_ref, 95):.3f} px")
    Y_O = [np.array(v)[:, 2:] for v in ref.values()]
    Y_P = [np.array(v)[:, :2] for v in ref.values()]
    Y_O = [np.c_[o, np.zeros(len(o))] for o in Y_O]
    size = (640, 480)
    print(f"  cv2.calibrateCamera RMS (k3 = 0): yac's corners {_cv_calib(Y_O, Y_P, size)[0]:.4f} px; "
          f"planecal's corners {_cv_calib(O, P, size)[0]:.4f} px")
    agree, rms = _agree(O, P, size, names)
    print("  planecal calibrate vs cv2.calibrateCamera on planecal's corners: "
          + ", ".join(f"{k} {100 * v:.3f} %" for k, v in agree.items()) + f" (planecal RMS {rms:.4f} px)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--shared", default=str(Path(__file__).resolve().parents[1].parent / "shared" / "datasets"))
    a = ap.parse_args()
    root = Path(a.shared)
    for sub in ("pycamset_charuco_20x20", "yac_aprilgrid_6x6"):
        if not (root / sub).is_dir():
            raise SystemExit(f"bench_targets: {root / sub} is not a folder; pass --shared DIR, the folder that holds "
                             "the two data sets (e.g. /work/shared/datasets)")
    charuco(root / "pycamset_charuco_20x20")
    aprilgrid(root / "yac_aprilgrid_6x6")
