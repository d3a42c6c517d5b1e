"""The edge-model X-corner fit: its Jacobian, and its accuracy against OpenCV's refinements."""

from __future__ import annotations

import math
import subprocess
import sys

import cv2
import numpy as np
import pytest

from planecal.models.camera import Camera
from planecal.sim.render import front_view, render, truth
from planecal.targets import detect, parse_target
from planecal.targets.refine import _erf_gauss, _model, _window_groups, fit_xcorners


def test_erf_within_its_bound_and_its_derivative_exact():
    """Hastings' erf: |error| < 1.5e-7 against math.erf; the derivative is the approximation's own."""
    z = np.linspace(-7.0, 7.0, 28001)
    e, de = _erf_gauss(z)
    exact = np.array([math.erf(v) for v in z])
    assert np.abs(e - exact).max() < 1.5e-7
    assert np.abs(de - 2 / math.sqrt(math.pi) * np.exp(-z * z)).max() < 1e-5
    h = 1e-5
    zz = z[np.abs(z) > 2 * h]  # away from the 2e-9 step of the approximation at 0
    num = (_erf_gauss(zz + h)[0] - _erf_gauss(zz - h)[0]) / (2 * h)
    np.testing.assert_allclose(_erf_gauss(zz)[1], num, rtol=0, atol=1e-9)


def test_window_batches_do_not_change_the_fit(rng):
    """Corners of different windows fitted in one batch or each alone: the same corners (also the
    blurred one whose sigma reaches its own window's bound, not the batch's)."""
    w = np.array([3, 3, 3, 7, 8, 12, 12, 2])  # the 2 px window is batched with the 3 px ones
    groups = _window_groups(w)
    assert sorted(np.concatenate(groups).tolist()) == list(range(len(w)))
    assert 1 < len(groups) < len(np.unique(w))
    yy, xx = np.mgrid[0:60, 0:200].astype(np.float64)
    centres = np.column_stack([10 + 24 * np.arange(len(w)), np.full(len(w), 30.0)])
    img = np.full(xx.shape, 128.0)
    blur = np.where(w == 2, 3.0, 1.2)  # the 2 px window's sigma is bounded by 0.5 w + 1 = 2 px
    for c, b in zip(centres, blur):  # a junction in each 24 px cell
        p = np.array([[c[0], c[1], 0.1, 1.7, 0.0, 90.0, np.log(b)]])
        cell = np.abs(xx - c[0]) <= 12
        img[cell] = 128.0 + _model(p, xx[cell][None], yy[cell][None], False)[0][0]
    img += rng.normal(0, 2.0, img.shape)
    start = centres + rng.uniform(-0.5, 0.5, centres.shape)
    ex = np.tile(10 * np.array([np.cos(0.1), np.sin(0.1)]), (len(w), 1))
    ey = np.tile(10 * np.array([np.cos(1.7), np.sin(1.7)]), (len(w), 1))
    together = fit_xcorners(img, start, ex, ey, window=w)
    alone = [fit_xcorners(img, start[i : i + 1], ex[i : i + 1], ey[i : i + 1], window=int(w[i])) for i in range(len(w))]
    np.testing.assert_allclose(together[0], np.concatenate([a[0] for a in alone]), atol=1e-9)
    np.testing.assert_allclose(together[2], np.concatenate([a[2] for a in alone]), atol=1e-9, equal_nan=True)
    sharp = w != 2
    assert together[1][sharp].all() and np.abs(together[0][sharp] - centres[sharp]).max() < 0.3


def test_detection_path_does_not_import_scipy():
    """Importing the detectors loads no scipy (its import costs ~0.4 s of every `calibrate`)."""
    code = ("import sys, planecal.targets.detect, planecal.targets.boards\n"
            "print(any(m.startswith('scipy') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_model_jacobian_matches_central_differences(rng):
    p = np.array([[3.2, -1.1, 0.3, 1.9, 120.0, -80.0, np.log(0.9)], [0.0, 0.5, -0.4, 1.2, 90.0, 60.0, np.log(1.4)]])
    x = rng.uniform(-5, 5, (2, 30))
    y = rng.uniform(-5, 5, (2, 30))
    _, J = _model(p, x, y, True)
    h = 1e-6
    for k in range(7):
        dp = np.zeros_like(p)
        dp[:, k] = h
        num = (_model(p + dp, x, y, False)[0] - _model(p - dp, x, y, False)[0]) / (2 * h)
        np.testing.assert_allclose(J[..., k], num, rtol=1e-6, atol=1e-6 * np.abs(num).max())


def test_fit_recovers_a_sharp_corner_exactly(rng):
    """A blurred ideal junction (the model itself) is recovered to 1e-6 px from 1 px off."""
    yy, xx = np.mgrid[0:41, 0:41].astype(np.float64)
    truth_c = np.array([20.3, 19.6])
    p = np.array([[truth_c[0], truth_c[1], 0.2, 1.9, 128.0, 90.0, np.log(1.1)]])
    img = _model(p, xx.ravel()[None], yy.ravel()[None], False)[0].reshape(41, 41)
    ex = 12 * np.array([[np.cos(0.2), np.sin(0.2)]])
    ey = 12 * np.array([[np.cos(1.9), np.sin(1.9)]])
    out, ok, sigma = fit_xcorners(img, truth_c[None] + [0.8, -0.6], ex, ey, iterations=30)
    assert ok[0] and np.abs(out[0] - truth_c).max() < 1e-6 and abs(sigma[0] - 1.1) < 1e-6


@pytest.mark.parametrize("blur", [0.5, 1.5])
def test_chessboard_corners_at_most_half_opencvs_error(blur, rng):
    """Rendered 9x6 boards (tilt up to 60 deg, k1 = -0.2, noise 2): planecal <= 0.5 x OpenCV's best RMS."""
    t = parse_target("chessboard:9x6:25mm")
    cam = Camera("opencv5", np.array([800.0, 800.0, 319.5, 239.5, 0.0, -0.2, 0.0, 0.0, 0.0, 0.0]), (640, 480))
    err = {"planecal": [], "subpix11": [], "sb": []}
    for k in range(4):
        pose = front_view(t, (100.0, 62.5, 0.0), 520.0, np.radians(15 * k), 0.7 * k, 0.4 + k)
        img = render(t, cam, pose, blur=blur, noise=2.0, rng=rng)
        uv = truth(t, cam, pose)

        def e(p, uv=uv):
            return np.min(np.linalg.norm(p[:, None] - uv[None], axis=2), axis=1)

        err["planecal"].append(e(detect(img, t).points))
        ok, c = cv2.findChessboardCorners(img, (9, 6))
        c = cv2.cornerSubPix(img, c, (11, 11), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 1e-3))
        err["subpix11"].append(e(c.reshape(-1, 2).astype(float)))
        ok, c = cv2.findChessboardCornersSB(img, (9, 6), flags=cv2.CALIB_CB_ACCURACY)
        err["sb"].append(e(c.reshape(-1, 2).astype(float)))
    rms = {k: float(np.sqrt(np.mean(np.concatenate(v) ** 2))) for k, v in err.items()}
    assert rms["planecal"] <= 0.5 * min(rms["subpix11"], rms["sb"]), rms
