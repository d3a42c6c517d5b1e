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


def _corner_error(points, uv):
    return np.min(np.linalg.norm(points[:, None] - uv[None], axis=2), axis=1)


def test_a_corner_cut_by_the_border_that_no_fit_confirms_is_not_kept_off():
    """A 13 x 12 board tilted 56 deg with a corner 5.7 px from the left border: findChessboardCorners
    reports that corner 4.5 px off, no refinement can fit it (its junction is cut by the border),
    and the whole-board checks pass; the corner is tested against where its fitted neighbours put
    it, the classic detection refused, and the SB detector's corners (all within 0.5 px) taken."""
    t = parse_target("chessboard:13x12:20mm")
    cam = Camera("opencv5", np.array([600.0, 600.0, 319.5, 239.5, 0.0, -0.0863, 0, 0, 0, 0]), (640, 480))
    pose = front_view(t, (130.0, 120.0, 0.0), 503.45, np.radians(56.257), 5.1845, 5.5257)
    R = Rx(0.036095) @ Ry(-0.229584)
    pose = Pose(R @ pose.R, R @ pose.t)
    uv = truth(t, cam, pose)
    for seed in range(3):
        img = render(t, cam, pose, blur=0.974, noise=2.0, rng=np.random.default_rng(seed))
        d = detect(img, t)
        assert d.found, d.reason
        assert _corner_error(d.points, uv).max() < 0.5, (seed, d.method)


def test_stray_corner_rule_on_a_perspective_grid():
    """Unit test of the rule: on the true corners of a tilted, distorted board, a corner no fit
    confirmed is accepted where it belongs and refused 4.5 px away (the border corner above was
    4.5-4.8 px off; its local square there 9-16 px, the tolerance 2.1-3.2 px); a confirmed corner is
    never questioned. A board close to a strongly distorting wide-angle lens (f = 600 px on 1280 x 960,
    k1 = -0.3, 180 mm away, tilted 65 deg: squares 60-120 px, the grid bent far beyond a homography at
    the board's corners) keeps every true corner: the tolerance grows with the local homography's
    misfit."""
    import importlib

    d = importlib.import_module("planecal.targets.detect")
    t = parse_target("chessboard:13x12:20mm")
    cam = Camera("opencv5", np.array([600.0, 600.0, 319.5, 239.5, 0.0, -0.3, 0, 0, 0, 0]), (640, 480))
    uv = truth(t, cam, front_view(t, (130.0, 120.0, 0.0), 600.0, np.radians(60.0), 0.4, 0.3))
    for i in (0, 12, 77, len(uv) - 1):  # two board corners, an interior corner, the last corner
        fitted = np.ones(len(uv), bool)
        fitted[i] = False
        assert d._stray_corner(uv, fitted, t) is None
        moved = uv.copy()
        moved[i] += [4.5, 0.0]
        assert f"corner {i} " in d._stray_corner(moved, fitted, t)
        assert d._stray_corner(moved, np.ones(len(uv), bool), t) is None
    t = parse_target("chessboard:9x6:30mm")
    cam = Camera("opencv5", np.array([600.0, 600.0, 639.5, 479.5, 0.0, -0.3, 0, 0, 0, 0]), (1280, 960))
    for az in np.linspace(0, 2 * np.pi, 8, endpoint=False):
        uv = truth(t, cam, front_view(t, (120.0, 75.0, 0.0), 180.0, np.radians(65.0), az, 0.3))
        for i in range(len(uv)):
            fitted = np.ones(len(uv), bool)
            fitted[i] = False
            assert d._stray_corner(uv, fitted, t) is None, (az, i)
