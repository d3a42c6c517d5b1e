"""The edge-model X-corner fit: its Jacobian, and its accuracy against OpenCV's refinements."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planecal.models.camera import Camera
from planecal.sim.render import front_view, render, truth
from planecal.targets import detect, parse_target
from planecal.targets.refine import _model, fit_xcorners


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
