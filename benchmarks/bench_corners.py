"""Corner accuracy, planecal vs OpenCV, on rendered targets with known truth (issue 9, item 8);
and the false-rejection study of strongly tilted chessboards (item 6, ``--tilted``).

    python benchmarks/bench_corners.py            # the accuracy table (docs/benchmarks.md)
    python benchmarks/bench_corners.py --tilted   # 0 false rejections on the tilted set
    python benchmarks/bench_corners.py --hard     # the fixed grid of hard tilted views

Accuracy: chessboard ``9x6:25mm`` and ChArUco ``6x8:30mm:22mm:DICT_5X5_100`` rendered by
:func:`planecal.sim.render.render` (4 x 4 super-sampling, 640 x 480, f = 800 px, k1 = -0.2,
k2 = 0.05, Gaussian noise sigma 2 grey levels, vignetting 0.3) at tilts 0-70 deg (uniform),
random azimuth and roll, for blur sigma 0, 0.5, 1.0, 1.5 px. For every view the same corners
are compared (those every method found): RMS distance to the projected truth, px.

Peers, in the same run on the same images: ``findChessboardCorners`` + ``cornerSubPix`` 11 x 11
(the tutorial's refinement), ``findChessboardCornersSB`` with ``CALIB_CB_ACCURACY``, and for the
ChArUco board ``CharucoDetector`` (default parameters: its own ``cornerSubPix``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import format_table  # noqa: E402
from planecal.geometry.pose import Pose  # noqa: E402
from planecal.geometry.rotation import Rx, Ry  # noqa: E402
from planecal.models.camera import Camera  # noqa: E402
from planecal.sim.render import front_view, render, truth  # noqa: E402
from planecal.targets import detect, parse_target  # noqa: E402

CAM = Camera("opencv5", np.array([800.0, 800.0, 319.5, 239.5, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0]), (640, 480))
CRIT = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 1e-3)


def _nearest(p, uv):
    d = np.linalg.norm(p[:, None] - uv[None], axis=2)
    return d.argmin(1), d.min(1)


def _rendered_view(t, centre, rng, blur):
    """A random pose (tilt 0-70 deg) whose corners lie 8 px inside the image, its truth and image."""
    for _ in range(50):
        pose = front_view(t, centre, rng.uniform(450, 650), np.radians(rng.uniform(0, 70)),
                          rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi))
        uv = truth(t, CAM, pose)
        if np.isfinite(uv).all() and (uv > 8).all() and (uv[:, 0] < 632).all() and (uv[:, 1] < 472).all():
            break
    return uv, render(t, CAM, pose, blur=blur, noise=2.0, vignetting=0.3, rng=rng)


def chessboard_trial(rng, blur):
    t = parse_target("chessboard:9x6:25mm")
    uv, img = _rendered_view(t, (100.0, 62.5, 0.0), rng, blur)
    res = {}
    d = detect(img, t)
    res["planecal"] = d.points if d.found else None
    ok, c = cv2.findChessboardCorners(img, (9, 6), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    res["findChessboardCorners + cornerSubPix 11x11"] = (
        cv2.cornerSubPix(img, c, (11, 11), (-1, -1), CRIT).reshape(-1, 2).astype(float) if ok else None)
    ok, c = cv2.findChessboardCornersSB(img, (9, 6), flags=cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE)
    res["findChessboardCornersSB (ACCURACY)"] = c.reshape(-1, 2).astype(float) if ok else None
    return uv, res


def charuco_trial(rng, blur):
    t = parse_target("charuco:6x8:30mm:22mm:DICT_5X5_100")
    uv, img = _rendered_view(t, (90.0, 120.0, 0.0), rng, blur)
    res = {}
    d = detect(img, t)
    res["planecal"] = (d.points, d.ids) if d.found else None
    cc, ci, _, _ = cv2.aruco.CharucoDetector(t.board).detectBoard(img)
    res["CharucoDetector"] = (cc.reshape(-1, 2).astype(float), ci.ravel()) if ci is not None and len(ci) else None
    return uv, res


def accuracy(trials: int, seed: int):
    rng = np.random.default_rng(seed)
    rows = []
    for blur in (0.0, 0.5, 1.0, 1.5):
        err: dict[str, list] = {}
        for _ in range(trials):
            uv, res = chessboard_trial(rng, blur)
            if any(v is None for v in res.values()):
                continue  # compare on views every method finds
            for k, p in res.items():
                err.setdefault(("chessboard", k), []).append(_nearest(p, uv)[1])
            uv, res = charuco_trial(rng, blur)
            if any(v is None for v in res.values()):
                continue
            common = np.intersect1d(res["planecal"][1], res["CharucoDetector"][1])
            for k, (p, ids) in res.items():
                sel = np.searchsorted(ids, common) if np.all(np.diff(ids) > 0) else \
                    np.array([np.flatnonzero(ids == c)[0] for c in common])
                err.setdefault(("charuco", k), []).append(np.linalg.norm(p[sel] - uv[common], axis=1))
        for (board, k), e in err.items():
            e = np.concatenate(e)
            rows.append((board, blur, k, len(e), float(np.sqrt(np.mean(e**2))), float(np.percentile(e, 95))))
    # ratio planecal / best OpenCV per board and blur
    table = []
    for board in ("chessboard", "charuco"):
        for blur in (0.0, 0.5, 1.0, 1.5):
            rs = [r for r in rows if r[0] == board and r[1] == blur]
            if not rs:
                continue
            best = min(r[4] for r in rs if r[2] != "planecal")
            for r in rs:
                ratio = f"{r[4] / best:.2f}" if r[2] == "planecal" else ""
                table.append([board, f"{blur:g}", r[2], str(r[3]), f"{r[4]:.4f}", f"{r[5]:.4f}", ratio])
    head = ["board", "blur px", "method", "corners", "RMS px", "p95 px", "planecal / best OpenCV"]
    print(format_table("Corner RMS vs truth (same corners for every method)", head,
                       table, markdown=True))


def tilted(n: int, seed: int):
    """Rendered 13x12 boards, tilts 0-70 deg (half of them 55-70), rolls 0-360, k1 -0.4..0.1, near the border."""
    rng = np.random.default_rng(seed)
    t = parse_target("chessboard:13x12:20mm")
    sb_right = accepted = wrong = 0
    k = 0
    while k < n:
        k1 = rng.uniform(-0.4, 0.1)
        cam = Camera("opencv5", np.array([600.0, 600.0, 319.5, 239.5, 0.0, k1, 0, 0, 0, 0]), (640, 480))
        tilt = rng.uniform(0, 70) if k % 2 else rng.uniform(55, 70)
        pose = front_view(t, (130.0, 120.0, 0.0), rng.uniform(500, 1000), np.radians(tilt),
                          rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi))
        a = np.radians(rng.uniform(-24, 24, 2))
        R = Rx(a[0]) @ Ry(a[1])
        pose = Pose(R @ pose.R, R @ pose.t)
        uv = truth(t, cam, pose)
        if not (np.isfinite(uv).all() and (uv > 3).all() and (uv[:, 0] < 636).all() and (uv[:, 1] < 476).all()):
            continue
        k += 1
        img = render(t, cam, pose, blur=rng.uniform(0.3, 1.5), noise=2.0, rng=rng)
        ok, c = cv2.findChessboardCornersSB(img, (13, 12), flags=cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not ok or _nearest(c.reshape(-1, 2), uv)[1].max() > 1.0:
            continue
        sb_right += 1
        d = detect(img, t)
        if d.found:
            if _nearest(d.points, uv)[1].max() < 0.5:
                accepted += 1
            else:
                wrong += 1
    print(f"tilted set: {n} views in the image, findChessboardCornersSB right in {sb_right}; planecal accepts "
          f"{accepted} of them with the right corners, {sb_right - accepted - wrong} rejected (false rejections), "
          f"{wrong} wrong")


def hard(blur: float = 1.5, seed: int = 5):
    """The hard end of item 6 on a fixed grid: tilt 60 deg, k1 = -0.25, blur 1.5 px, squares 5-7 px wide."""
    import itertools

    rng = np.random.default_rng(seed)
    t = parse_target("chessboard:13x12:20mm")
    cam = Camera("opencv5", np.array([600.0, 600.0, 319.5, 239.5, 0.0, -0.25, 0, 0, 0, 0]), (640, 480))
    sb_right = accepted = 0
    for roll, az, (ax, ay), dist in itertools.product(np.radians([0, 40, 80, 130]), np.radians([0, 90]),
                                                      [(18, 0), (0, 24), (-18, 0), (0, -24)], [900, 1000]):
        pose = front_view(t, (130.0, 120.0, 0.0), dist, np.radians(60), az, roll)
        R = Rx(np.radians(ax)) @ Ry(np.radians(ay))
        pose = Pose(R @ pose.R, R @ pose.t)
        uv = truth(t, cam, pose)
        if not (np.isfinite(uv).all() and (uv > 3).all() and (uv[:, 0] < 636).all() and (uv[:, 1] < 476).all()):
            continue
        img = render(t, cam, pose, blur=blur, noise=2.0, rng=rng)
        ok, c = cv2.findChessboardCornersSB(img, (13, 12), flags=cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not ok or _nearest(c.reshape(-1, 2), uv)[1].max() > 1.0:
            continue
        sb_right += 1
        d = detect(img, t)
        accepted += bool(d.found and _nearest(d.points, uv)[1].max() < 0.5)
    print(f"hard grid: findChessboardCornersSB right in {sb_right} views; planecal accepts {accepted} "
          f"({sb_right - accepted} false rejections)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=12, help="views per blur level and board (default 12)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tilted", type=int, nargs="?", const=200, default=None, metavar="N",
                    help="run the false-rejection study on N tilted views (default 200)")
    ap.add_argument("--hard", action="store_true", help="the fixed grid of hard tilted views (item 6)")
    a = ap.parse_args()
    if a.hard:
        hard()
    elif a.tilted:
        tilted(a.tilted, a.seed)
    else:
        accuracy(a.trials, a.seed)
