"""Ring rig with intrinsics known beforehand: planecal beside OpenCV (issue 10; docs/benchmarks.md "Ring rig").

Usage::

    python benchmarks/bench_ring_rig.py [--trials 20] [--seed 0]

Every trial: :func:`planecal.sim.ring.ring_rig` (4 webcams 1280x720 on a ring of 1.3 m, a 4x5
ChArUco of 54 mm carried through 1 m^3, 0.3 px noise, partial views with corner ids) and each
camera's close-up calibration (15 views, k1,k2,p1,p2) as the known intrinsics. The same views go
to every method:

* planecal ``calibrate_rig(intrinsics=closeup)`` (intrinsics fixed) and with
  ``refine_intrinsics=True`` (the close-up covariance as the prior);
* OpenCV ``stereoCalibrate(CALIB_FIX_INTRINSIC)`` per camera pair, on the corners both cameras
  of a frame saw, chained from camera 0 along the maximum spanning tree of shared frames;
* OpenCV ``calibrateMultiview`` with the intrinsics given (``CALIB_USE_INTRINSIC_GUESS``) and
  fixed (``CALIB_FIX_INTRINSIC`` for every camera). Its API takes one point list per frame for
  all cameras, of one length for all frames: a frame gets the corners every camera that sees it
  detected (a camera is dropped from a frame while fewer than 5 corners are common), repeated
  cyclically to the board's 12 (a repeated observation changes the weights, not the solution's
  bias); the board in metres (its collinearity guard, see bench_rig.py).

Errors of the camera poses relative to camera 0 against the truth: rotation (deg) and camera
centre (mm), RMS over the 3 non-reference cameras and the trials; the ratio is planecal's
error over the better OpenCV's.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from planecal.geometry import Pose
from planecal.sim.rig_scene import pose_errors
from planecal.sim.ring import ring_rig
from planecal.solvers.rig import calibrate_rig
from planecal.solvers.smz import spanning_tree

MIN_COMMON = 5


def _common(views_a, views_b):
    """Per shared frame, the corners both cameras saw: (object points, pixels a, pixels b)."""
    out = []
    for f in sorted(set(views_a) & set(views_b)):
        va, vb = views_a[f], views_b[f]
        ids, ia, ib = np.intersect1d(va.ids, vb.ids, return_indices=True)
        if len(ids) >= MIN_COMMON:
            out.append((va.object_points[ia], va.image_points[ia], vb.image_points[ib]))
    return out


def opencv_stereo_chain(rr) -> list[Pose]:
    sc, obs = rr.scene, rr.observations
    names = sc.names
    views = {n: {v.name: v for v in obs.cameras[n].views} for n in names}
    pairs = {}
    frames_of = {}
    for a in names:
        for b in names:
            if a < b:
                pairs[(a, b)] = _common(views[a], views[b])
    for n in names:  # edge weight = frames with enough common corners
        frames_of[n] = set()
    for (a, b), data in pairs.items():
        for k in range(len(data)):
            frames_of[a].add(f"{a}|{b}|{k}")
            frames_of[b].add(f"{a}|{b}|{k}")
    tree = spanning_tree(names, frames_of, names[0])
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
    cams = {names[0]: Pose.identity()}
    for parent, child, _ in tree:
        a, b = sorted((parent, child))
        data = pairs[(a, b)]
        op = [d[0].astype(np.float32) for d in data]
        ia = [d[1].astype(np.float32) for d in data]
        ib = [d[2].astype(np.float32) for d in data]
        ka, kb = rr.closeup[a], rr.closeup[b]
        ret = cv2.stereoCalibrate(op, ia, ib, ka.K, ka.dist, kb.K, kb.dist, sc.cameras[0].image_size,
                                  flags=cv2.CALIB_FIX_INTRINSIC, criteria=crit)
        R, T = ret[5], ret[6].ravel()
        b_from_a = Pose(R, T)
        child_from_parent = b_from_a if parent == a else b_from_a.inverse()
        cams[child] = child_from_parent @ cams[parent]
    return [cams[n] for n in names]


def opencv_multiview(rr) -> list[Pose]:
    sc, obs = rr.scene, rr.observations
    names = sc.names
    C, N = len(names), len(sc.board)
    views = {n: {v.name: v for v in obs.cameras[n].views} for n in names}
    frames = sorted({f for n in names for f in views[n]})
    op, ip, mask = [], [[] for _ in names], []
    for f in frames:
        cams = [c for c, n in enumerate(names) if f in views[n]]
        while True:
            common = set.intersection(*[set(views[names[c]][f].ids.tolist()) for c in cams])
            if len(common) >= MIN_COMMON or len(cams) == 1:
                break
            cams.remove(min(cams, key=lambda c: len(views[names[c]][f].ids)))
        ids = np.resize(np.array(sorted(common)), N)
        op.append((sc.board[ids] / 1000.0).astype(np.float32))
        row = []
        for c, n in enumerate(names):
            if c in cams:
                v = views[n][f]
                pos = {i: k for k, i in enumerate(v.ids.tolist())}
                ip[c].append(v.image_points[[pos[i] for i in ids.tolist()]].astype(np.float32))
            else:
                ip[c].append(np.zeros((N, 2), np.float32))
            row.append(int(c in cams))
        mask.append(row)
    mask = np.ascontiguousarray(np.array(mask, np.uint8).T)
    Ks = [rr.closeup[n].K.copy() for n in names]
    Ds = [rr.closeup[n].dist.reshape(1, -1).copy() for n in names]
    models = np.full((C, 1), cv2.CALIB_MODEL_PINHOLE, np.uint8)
    flags = np.full((C, 1), cv2.CALIB_FIX_INTRINSIC, np.int32)
    out = cv2.calibrateMultiview(op, ip, [sc.cameras[c].image_size for c in range(C)], mask, models, Ks, Ds,
                                 None, None, flags, cv2.CALIB_USE_INTRINSIC_GUESS)
    Rs, Ts = out[3], out[4]
    poses = []
    for c in range(C):
        R = np.asarray(Rs[c], dtype=np.float64)
        R = cv2.Rodrigues(R)[0] if R.size == 3 else R.reshape(3, 3)
        poses.append(Pose(R, np.asarray(Ts[c], dtype=np.float64).ravel() * 1000.0))
    return poses


def planecal_rig(rr, refine: bool) -> list[Pose]:
    res = calibrate_rig(rr.observations, intrinsics=rr.closeup, refine_intrinsics=refine)
    return [res.cam_from_ref[n] for n in rr.scene.names]


METHODS = {
    "planecal --intrinsics": lambda rr: planecal_rig(rr, False),
    "planecal --intrinsics --refine-intrinsics": lambda rr: planecal_rig(rr, True),
    "OpenCV stereoCalibrate chain": opencv_stereo_chain,
    "OpenCV calibrateMultiview": opencv_multiview,
}


def run(trials: int, seed: int) -> dict:
    errs = {m: ([], []) for m in METHODS}
    times = {m: 0.0 for m in METHODS}
    frac = []
    for k in range(trials):
        rr = ring_rig(seed + k)
        frac.append(rr.scene.visibility.mean(1))
        for m, fn in METHODS.items():  # same data, one after the other in the same run
            t0 = time.perf_counter()
            poses = fn(rr)
            times[m] += time.perf_counter() - t0
            pos, ang = pose_errors(poses, rr.scene)
            errs[m][0].extend(ang[1:])
            errs[m][1].extend(pos[1:])
    rms = {m: (float(np.sqrt(np.mean(np.square(a)))), float(np.sqrt(np.mean(np.square(p)))),
               float(np.median(a)), float(np.median(p)), times[m] / trials) for m, (a, p) in errs.items()}
    return {"rms": rms, "fraction": np.array(frac)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    out = run(a.trials, a.seed)
    fr = out["fraction"]
    print(f"{a.trials} trials; frames seen per camera: {fr.min():.0%}-{fr.max():.0%} (mean {fr.mean():.0%})")
    rms = out["rms"]
    best_r = min(rms[m][0] for m in rms if m.startswith("OpenCV"))
    best_t = min(rms[m][1] for m in rms if m.startswith("OpenCV"))
    print("| method | rotation RMS (deg) | centre RMS (mm) | rotation median | centre median | "
          "ratio rot / centre to the better OpenCV | s per rig |")
    print("|---|---|---|---|---|---|---|")
    for m, (r, t, mr, mt, s) in rms.items():
        print(f"| {m} | {r:.4f} | {t:.2f} | {mr:.4f} | {mt:.2f} | {r / best_r:.2f} / {t / best_t:.2f} | {s:.2f} |")


if __name__ == "__main__":
    main()
