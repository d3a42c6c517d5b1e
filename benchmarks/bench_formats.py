"""Figures of issue 12 items 4-6 on the OpenCV sample pairs: skew re-fit RMS, maps vs OpenCV, rectified rows.

    python benchmarks/bench_formats.py [--data data/opencv_stereo_chessboard]

Calibrates the sample rig twice (skew estimated, planecal's rig default; skew fixed at 0, as
cv2.stereoCalibrate) through the real command, then prints, as markdown:

* what ignoring the skew costs (OpenCV's functions drop K[0, 1]) and the RMS / max of the
  skew-free re-fit over the image that an export would write (item 5);
* the largest difference between planecal's undistortion / rectification maps and
  cv2.initUndistortRectifyMap's for the same R and new camera matrix (item 6);
* the row misalignment of the corners of the rectified pairs: the detected corners mapped
  through the rectification, and the corners detected again in the rectified images.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

import planecal
from planecal.models import to_foreign
from planecal.models.maps import undistort_map

ROOT = Path(__file__).resolve().parent.parent


def run(*args):
    p = subprocess.run([sys.executable, "-m", "planecal", *map(str, args)], capture_output=True, text=True)
    if p.returncode:
        sys.exit(f"planecal {' '.join(map(str, args[:2]))} failed: {p.stderr}")
    return p


def grid(cam, n=40):
    w, h = cam.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, n))
    return np.stack([uu.ravel(), vv.ravel()], -1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "opencv_stereo_chessboard")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="planecal-formats-"))
    run("calibrate-rig", "--camera", f"left={a.data}/left*.jpg", "--camera", f"right={a.data}/right*.jpg",
        "--target", "chessboard:9x6:30mm", "--save-observations", tmp / "obs.json", "-o", tmp / "rig.json", "-q")
    run("calibrate-rig", tmp / "obs.json", "--no-skew", "-o", tmp / "rig0.json", "-q")
    rig = planecal.load(tmp / "rig.json")

    print("### Skew in OpenCV exports (item 5)\n")
    print("| camera | skew (px) | OpenCV ignoring K[0,1]: RMS / max (px) | skew-free re-fit: RMS / max (px) |")
    print("|---|---|---|---|")
    for n in rig.camera_names:
        cam = rig.cameras[n].camera
        pix = grid(cam)
        rays, _ = cam.unproject(pix)
        uv, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), cam.K, cam.params[5:])
        e = np.linalg.norm(uv.reshape(-1, 2) - pix, axis=1)
        f = to_foreign(cam, "opencv")
        print(f"| {n} | {cam.params[4]:.3f} | {np.sqrt(np.mean(e**2)):.3f} / {e.max():.3f} | "
              f"{f.fit_rms:.3f} / {f.fit_max:.3f} |")

    print("\n### Maps vs cv2.initUndistortRectifyMap (item 6)\n")
    print("| map | camera | max difference (px) |")
    print("|---|---|---|")
    rig0 = planecal.load(tmp / "rig0.json")
    for n in rig0.camera_names:
        cam = rig0.cameras[n].camera
        for alpha in (None, 0.0, 1.0):
            m = undistort_map(cam, alpha=alpha)
            mx, my = cv2.initUndistortRectifyMap(cam.K, cam.params[5:], None, m.K, cam.image_size, cv2.CV_32FC1)
            d = max(np.abs(m.map_x - mx)[m.valid].max(), np.abs(m.map_y - my)[m.valid].max())
            print(f"| undistort, alpha {alpha} | {n} | {d:.2e} |")
    rect = planecal.rectify(rig0, "left", "right")
    for n, R in (("left", rect.R1), ("right", rect.R2)):
        cam = rig0.cameras[n].camera
        m = rect.map(n)
        mx, my = cv2.initUndistortRectifyMap(cam.K, cam.params[5:], R, rect.P1, cam.image_size, cv2.CV_32FC1)
        d = max(np.abs(m.map_x - mx)[m.valid].max(), np.abs(m.map_y - my)[m.valid].max())
        print(f"| rectify | {n} | {d:.2e} |")

    print("\n### Rectified sample pairs: corner rows (item 6)\n")
    print("| rig | corners mapped: RMS / max dy (px) | corners re-detected in the rectified images: RMS / max (px) |")
    print("|---|---|---|")
    obs = json.loads((tmp / "obs.json").read_text())["cameras"]
    for label, f in (("skew estimated (default)", tmp / "rig.json"), ("skew 0", tmp / "rig0.json")):
        r = planecal.load(f)
        rect = planecal.rectify(r, "left", "right")
        vl = {v["name"]: np.asarray(v["image_points"]) for v in obs["left"]["views"]}
        vr = {v["name"]: np.asarray(v["image_points"]) for v in obs["right"]["views"]}
        dy = np.concatenate([rect.map("left").forward(vl[k])[:, 1] - rect.map("right").forward(vr[k])[:, 1]
                             for k in sorted(set(vl) & set(vr))])
        out = tmp / f"rect-{f.stem}"
        run("rectify", f, "--cameras", "left,right", *sorted(a.data.glob("*.jpg")), "-o", out, "-q")
        det = {}
        for cam in ("left", "right"):
            run("detect", *sorted(out.glob(f"{cam}*.jpg")), "--target", "chessboard:9x6:30mm", "-o",
                tmp / f"{cam}-{f.stem}.json", "-q")
            views = json.loads((tmp / f"{cam}-{f.stem}.json").read_text())["views"]
            det[cam] = {v["name"][len(cam):]: np.asarray(v["image_points"]) for v in views}
        dd = np.concatenate([det["left"][k][:, 1] - det["right"][k][:, 1]
                             for k in sorted(set(det["left"]) & set(det["right"]))])
        print(f"| {label} | {np.sqrt(np.mean(dy**2)):.3f} / {np.abs(dy).max():.3f} | "
              f"{np.sqrt(np.mean(dd**2)):.3f} / {np.abs(dd).max():.3f} |")


if __name__ == "__main__":
    main()
