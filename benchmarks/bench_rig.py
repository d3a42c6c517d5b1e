"""Rig calibration benchmark: speed against OpenCV, accuracy where the peers fall short, and the
full Ueshiba & Tomita 2003 experiments.

Usage::

    python benchmarks/bench_rig.py speed [--sizes 2x50,4x100,8x100,4x500,8x500] [--no-opencv-500]
    python benchmarks/bench_rig.py accuracy [--trials 100]
    python benchmarks/bench_rig.py experiments [--trials 100] [--out docs]   # E1-E4 CSVs + figures

Speed: one run per size on the same synthetic data (0.3 px Gaussian noise, 9 x 6 chessboard at
30 mm, OpenCV 5-parameter distortion, zero skew, every camera sees every pose), initialisation
included. planecal: ``calibrate_rig(obs, distortion="k1,k2,p1,p2,k3", skew=False)``. OpenCV:
2 cameras: ``calibrateCamera`` per camera + ``stereoCalibrate(CALIB_USE_INTRINSIC_GUESS)``;
more cameras: ``calibrateMultiview`` (OpenCV 5, intrinsics initialised internally; board in
metres, see the note in ``_opencv_multiview``). Wall and CPU times are printed (the machine may
be shared: CPU time is the steadier number).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from planecal import tune_allocator
from planecal.geometry import rotation_angle
from planecal.sim.experiments import ueshiba2003 as U
from planecal.sim.rig_scene import random_rig_scene, synthesize, ueshiba_scene
from planecal.solvers.rig import calibrate_rig

# a benchmark times planecal as the planecal command runs it: with its allocator setting
# (planecal._perf; importing planecal alone leaves the allocator at glibc's defaults)
tune_allocator()

DIST = ("k1", "k2", "p1", "p2", "k3")


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def _errors(scene, K, poses):
    """Max focal error (px), max centre error (mm), max rotation error (deg) over the cameras."""
    ef = max(abs(K[c][0, 0] - scene.cameras[c].K[0, 0]) for c in range(len(K)))
    ep = max(np.linalg.norm(poses[c][1] - scene.cam_from_ref[c].centre) for c in range(len(K)))
    er = max(np.degrees(rotation_angle(poses[c][0], scene.cam_from_ref[c].R)) for c in range(len(K)))
    return ef, ep, er


def _planecal(scene, obs):
    res, wall, cpu = _timed(lambda: calibrate_rig(obs, distortion=DIST, skew=False))
    K = [res.cameras[n].K for n in scene.names]
    poses = [(res.cam_from_ref[n].R, res.cam_from_ref[n].centre) for n in scene.names]
    return wall, cpu, res.rms, _errors(scene, K, poses), res.iterations


def _opencv_stereo(scene, obs):
    F = len(scene.frame_names)
    op = [scene.board.astype(np.float32)] * F
    ip = [[v.image_points.astype(np.float32) for v in obs.cameras[n].views] for n in scene.names]
    size = scene.cameras[0].image_size

    def run():
        out = []
        for c in range(2):
            _, K, D, _, _ = cv2.calibrateCamera(op, ip[c], size, None, None)
            out.append((K, D))
        crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
        return cv2.stereoCalibrate(op, ip[0], ip[1], out[0][0], out[0][1], out[1][0], out[1][1], size,
                                   flags=cv2.CALIB_USE_INTRINSIC_GUESS, criteria=crit)

    ret, wall, cpu = _timed(run)
    rms, K1, _, K2, _, R, T = ret[:7]
    poses = [(np.eye(3), np.zeros(3)), (R, (-R.T @ T).ravel())]
    return wall, cpu, rms, _errors(scene, [K1, K2], poses)


def _opencv_multiview(scene, obs):
    C, F = len(scene.names), len(scene.frame_names)
    # calibrateMultiview normalises the board by the *squared* largest distance, so a board in
    # mm trips its collinearity guard ("Pattern points are collinear!"); metres work, and the
    # translations come back in metres.
    op = [(scene.board / 1000.0).astype(np.float32)] * F
    ip = [[v.image_points.astype(np.float32) for v in obs.cameras[n].views] for n in scene.names]
    mask = np.ones((C, F), np.uint8)
    models = np.full((C, 1), cv2.CALIB_MODEL_PINHOLE, np.uint8)
    sizes = [scene.cameras[c].image_size for c in range(C)]
    out, wall, cpu = _timed(lambda: cv2.calibrateMultiview(op, ip, sizes, mask, models, None, None, None, None))
    rms, Ks, _, Rs, Ts = out[:5]
    poses = []
    for c in range(C):
        R = np.asarray(Rs[c], dtype=np.float64)
        R = cv2.Rodrigues(R)[0] if R.size == 3 else R.reshape(3, 3)
        t = np.asarray(Ts[c], dtype=np.float64).ravel() * 1000.0
        poses.append((R, -R.T @ t))
    return wall, cpu, rms, _errors(scene, [np.asarray(k) for k in Ks], poses)


def speed(sizes, opencv_500: bool = True, seed: int = 0) -> list[dict]:
    rows = []
    for C, F in sizes:
        rng = np.random.default_rng(seed + 1000 * C + F)
        scene = random_rig_scene(C, F, rng, model="opencv5", skew=False)
        obs = synthesize(scene, 0.3, rng)
        w, c, rms, err, its = _planecal(scene, obs)
        row = {"size": f"{C}x{F}", "planecal_wall": w, "planecal_cpu": c, "planecal_rms": rms,
               "planecal_err": err, "planecal_iterations": its}
        if C == 2:
            row["peer"] = "stereoCalibrate"
            w2, c2, rms2, err2 = _opencv_stereo(scene, obs)
        elif F < 500 or opencv_500:
            row["peer"] = "calibrateMultiview"
            w2, c2, rms2, err2 = _opencv_multiview(scene, obs)
        else:
            row["peer"] = "calibrateMultiview (skipped)"
            w2 = c2 = rms2 = float("nan")
            err2 = (float("nan"),) * 3
        row.update(peer_wall=w2, peer_cpu=c2, peer_rms=rms2, peer_err=err2)
        rows.append(row)
        _print_speed([row], header=len(rows) == 1)
    return rows


def _print_speed(rows, header=True):
    if header:
        print(f"{'rig':>6} | {'planecal wall/cpu s':>19} {'rms':>6} {'df px':>7} {'dC mm':>7} {'dR deg':>7} | "
              f"{'peer':>20} {'wall/cpu s':>15} {'rms':>6} {'df px':>7} {'dC mm':>7} {'dR deg':>7}")
    for r in rows:
        e, q = r["planecal_err"], r["peer_err"]
        print(f"{r['size']:>6} | {r['planecal_wall']:9.2f}/{r['planecal_cpu']:<9.2f} {r['planecal_rms']:6.3f} "
              f"{e[0]:7.3f} {e[1]:7.3f} {e[2]:7.4f} | {r['peer']:>20} {r['peer_wall']:7.2f}/{r['peer_cpu']:<7.2f} "
              f"{r['peer_rms']:6.3f} {q[0]:7.3f} {q[1]:7.3f} {q[2]:7.4f}", flush=True)


# ---------------------------------------------------------------------- accuracy vs peers
def accuracy(trials: int = 100, sigmas=(0.5, 1.0), seed: int = 7) -> None:
    """Per-camera calibration + stereoCalibrate vs the joint fit at the paper's set-up; skew bias."""
    sc = ueshiba_scene()
    op = [sc.board.astype(np.float32)] * 3
    flags = cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    print("camera-position errors at the paper's set-up (3 cameras, 3 poses, no distortion), RMS over trials, mm")
    print(f"{'sigma':>5} | {'cam':>4} | {'OpenCV per-cam+stereo':>21} {'planecal SMZ':>12} {'planecal NL':>11} | "
          f"{'OpenCV/NL':>9}")
    for sigma in sigmas:
        rng = np.random.default_rng(seed)
        e = {"cv": [], "smz": [], "nl": []}
        for _ in range(trials):
            obs = synthesize(sc, sigma, rng)
            ip = {n: [v.image_points.astype(np.float32) for v in obs.cameras[n].views] for n in sc.names}
            cal = {n: cv2.calibrateCamera(op, ip[n], (512, 512), None, None, flags=flags)[1:3] for n in sc.names}
            row = []
            for c in (1, 2):
                n = sc.names[c]
                ret = cv2.stereoCalibrate(op, ip["cam1"], ip[n], cal["cam1"][0], cal["cam1"][1], cal[n][0],
                                          cal[n][1], (512, 512), flags=cv2.CALIB_FIX_INTRINSIC)
                R, T = ret[5], ret[6]
                row.append(np.linalg.norm((-R.T @ T).ravel() - sc.cam_from_ref[c].centre))
            e["cv"].append(row)
            for key, kw in (("smz", dict(method="smz")), ("nl", {})):
                res = calibrate_rig(obs, distortion="none", **kw)
                e[key].append([np.linalg.norm(res.cam_from_ref[sc.names[c]].centre - sc.cam_from_ref[c].centre)
                               for c in (1, 2)])
        for k in e:
            e[k] = np.sqrt(np.mean(np.square(e[k]), 0))
        for i, cam in enumerate(("cam2", "cam3")):
            print(f"{sigma:5.2f} | {cam:>4} | {e['cv'][i]:21.3f} {e['smz'][i]:12.3f} {e['nl'][i]:11.3f} | "
                  f"{e['cv'][i] / e['nl'][i]:9.2f}")
    # skew bias without noise
    obs = synthesize(sc, 0.0, np.random.default_rng(0))
    ip = [v.image_points.astype(np.float32) for v in obs.cameras["cam1"].views]
    _, K, *_ = cv2.calibrateCamera(op, ip, (512, 512), None, None, flags=flags)
    ours = calibrate_rig(obs, distortion="none", skew=True)
    zero = calibrate_rig(obs, distortion="none", skew=False)
    Kt = sc.cameras[0].K
    print("\nskew bias at sigma = 0 (camera 1; true fx 1249.92, fy 900, skew 1.0908, cx = cy = 255):")
    for label, Km in (("OpenCV calibrateCamera (no skew)", K), ("planecal, skew fixed at 0", zero.cameras["cam1"].K),
                      ("planecal, skew free", ours.cameras["cam1"].K)):
        d = Km - Kt
        print(f"  {label:34s} dfx {d[0, 0]:+9.4f} dfy {d[1, 1]:+9.4f} dcx {d[0, 2]:+9.4f} dcy {d[1, 2]:+9.4f} px")


# ---------------------------------------------------------------------- experiments
def experiments(trials: int = 100, out: Path = Path("docs")) -> None:
    (out / "data").mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    runs = [
        ("fig5", lambda: U.fig5(trials=trials, sigmas=(0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5)),
         "E1 (Fig. 5): camera 1 intrinsics vs noise", False),
        ("fig6", lambda: U.fig6(trials=trials, sigmas=(0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5)),
         "E2 (Fig. 6): cameras 2, 3 position/orientation vs noise", False),
        ("fig7", lambda: U.fig7(trials=trials), "E3 (Fig. 7): focal-length error vs d (sigma 0.5 px)", True),
        ("fig8", lambda: U.fig8(trials=trials), "E4 (Fig. 8): focal-length error vs theta (sigma 1 px)", True),
    ]
    for name, fn, title, log in runs:
        rows, wall, _ = _timed(fn)
        print(f"\n== {title} ({trials} trials, {wall:.0f} s)\n" + U.format_table(rows))
        U.to_csv(rows, out / "data" / f"ueshiba2003_{name}.csv", force=True)
        U.plot_rows(rows, out / "figures" / f"ueshiba2003_{name}.png", title=title, log=log)


def _sizes(text: str):
    return [tuple(int(x) for x in s.split("x")) for s in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speed")
    s.add_argument("--sizes", default="2x50,4x100,8x100,4x500,8x500")
    s.add_argument("--no-opencv-500", action="store_true", help="skip calibrateMultiview at 500 poses (minutes)")
    a = sub.add_parser("accuracy")
    a.add_argument("--trials", type=int, default=100)
    e = sub.add_parser("experiments")
    e.add_argument("--trials", type=int, default=100)
    e.add_argument("--out", type=Path, default=Path("docs"))
    args = ap.parse_args()
    if args.cmd == "speed":
        speed(_sizes(args.sizes), opencv_500=not args.no_opencv_500)
    elif args.cmd == "accuracy":
        accuracy(args.trials)
    else:
        experiments(args.trials, args.out)


if __name__ == "__main__":
    main()
