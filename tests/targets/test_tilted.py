"""No false rejection of strongly tilted chessboards (issue 9, item 6), on a CI-sized rendered set.

The full study (tilts 0-70 deg, rolls 0-360 deg, k1 -0.4 .. 0.1) is ``benchmarks/bench_corners.py
--tilted``; here 9 views of the hard end: a 13 x 12 board turned 50-68 deg away, squares 5-10 px
wide along one axis, near the image border, k1 -0.4 .. 0.1, blur up to 1.5 px. Every view in which
``findChessboardCornersSB`` returns the right corners must be accepted with the right corners.
"""

from __future__ import annotations

import cv2
import numpy as np

from planecal.geometry.pose import Pose
from planecal.geometry.rotation import Rx, Ry
from planecal.models.camera import Camera
from planecal.sim.render import front_view, render, truth
from planecal.targets import detect, parse_target


def tilted_views(rng, n):
    t = parse_target("chessboard:13x12:20mm")
    k = 0
    while k < n:
        k1 = rng.uniform(-0.4, 0.1)
        cam = Camera("opencv5", np.array([600.0, 600.0, 319.5, 239.5, 0.0, k1, 0, 0, 0, 0]), (640, 480))
        pose = front_view(t, (130.0, 120.0, 0.0), rng.uniform(650, 950), np.radians(rng.uniform(50, 68)),
                          rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi))
        a = np.radians(rng.uniform(-24, 24, 2))
        R = Rx(a[0]) @ Ry(a[1])
        pose = Pose(R @ pose.R, R @ pose.t)
        uv = truth(t, cam, pose)
        if not (np.isfinite(uv).all() and (uv > 3).all() and (uv[:, 0] < 636).all() and (uv[:, 1] < 476).all()):
            continue
        k += 1
        yield t, render(t, cam, pose, blur=rng.uniform(0.5, 1.5), noise=2.0, rng=rng), uv


def test_no_false_rejection_of_tilted_boards():
    rng = np.random.default_rng(9)
    sb_right = accepted = 0
    for t, img, uv in tilted_views(rng, 9):
        ok, c = cv2.findChessboardCornersSB(img, (13, 12), flags=cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not ok or np.min(np.linalg.norm(c.reshape(-1, 2)[:, None] - uv[None], axis=2), axis=1).max() > 1.0:
            continue
        sb_right += 1
        d = detect(img, t)
        assert d.found, d.reason
        assert np.min(np.linalg.norm(d.points[:, None] - uv[None], axis=2), axis=1).max() < 0.5
        accepted += 1
    assert sb_right >= 3 and accepted == sb_right
