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
from planecal.targets.refine import _FINE_TOL, _erf, _model, _window_groups, fit_xcorners


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_erf_within_its_bound_and_the_gaussian_returned(dtype):
    """Hastings' erf: |error| < 1.5e-7 against math.erf, plus the rounding of about eight float
    operations on values <= 1 (8 eps: 1e-6 in float32, 1e-4 of a grey level at a contrast of 100);
    the second value is exp(-z^2), so that 2 / sqrt(pi) times it is erf's derivative."""
    z = np.linspace(-7.0, 7.0, 28001)
    e, g = _erf(z.astype(dtype))
    assert e.dtype == dtype and g.dtype == dtype
    exact = np.array([math.erf(v) for v in z.astype(dtype).astype(np.float64)])
    assert np.abs(e - exact).max() < 1.5e-7 + 8 * np.finfo(dtype).eps
    zz = z.astype(dtype).astype(np.float64)
    exact_g = np.exp(-zz**2)  # rounding z^2 (relative eps) changes exp(-z^2) by a relative z^2 eps
    assert (np.abs(g - exact_g) <= 2 * np.finfo(dtype).eps * (1 + zz**2) * exact_g).all()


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
    # the same pixels and bounds; the float32 sums over a larger box may round differently (the
    # corners then differ by 2e-8 to 2e-7 px, seeds 0-4); a step more or less would move a corner by
    # at most the fit's stop, which is far below what a batching error (wrong pixels or bounds) does
    np.testing.assert_allclose(together[0], np.concatenate([a[0] for a in alone]), rtol=0, atol=1e-5)
    np.testing.assert_allclose(together[2], np.concatenate([a[2] for a in alone]), rtol=1e-5, equal_nan=True)
    sharp = w != 2
    assert together[1][sharp].all() and np.abs(together[0][sharp] - centres[sharp]).max() < 0.3


def test_detection_path_does_not_import_scipy():
    """Importing the detectors loads no scipy (its import costs ~0.4 s of every `calibrate`)."""
    code = ("import sys, planecal.targets.detect, planecal.targets.boards\n"
            "print(any(m.startswith('scipy') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_model_jacobian_matches_central_differences(rng):
    """The Jacobian rows (N, 7, P) against central differences of the model; the rows use erf's
    exact derivative, which differs from the approximation's by < 1e-5 (relative to the row's
    scale); in float32 the same to float32's resolution."""
    p = np.array([[3.2, -1.1, 0.3, 1.9, 120.0, -80.0, np.log(0.9)], [0.0, 0.5, -0.4, 1.2, 90.0, 60.0, np.log(1.4)]])
    x = rng.uniform(-5, 5, (2, 30))
    y = rng.uniform(-5, 5, (2, 30))
    _, J = _model(p, x, y, True)
    assert J.shape == (2, 7, 30)
    h = 1e-6
    for k in range(7):
        dp = np.zeros_like(p)
        dp[:, k] = h
        num = (_model(p + dp, x, y, False)[0] - _model(p - dp, x, y, False)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, k], num, rtol=0, atol=2e-5 * np.abs(num).max())
    v32, J32 = _model(p, x.astype(np.float32), y.astype(np.float32), True, np.float32)
    assert J32.dtype == np.float32
    np.testing.assert_allclose(J32, J, rtol=0, atol=1e-5 * np.abs(J).max())
    np.testing.assert_allclose(v32, _model(p, x, y, False)[0], rtol=0, atol=1e-4)
    # with the roots of the weights, every row is scaled by them and the values are not
    sw = rng.uniform(0.1, 1.0, (2, 30))
    vw, Jw = _model(p, x, y, True, np.float64, sw)
    np.testing.assert_allclose(Jw, J * sw[:, None, :], rtol=1e-12, atol=1e-12 * np.abs(J).max())
    np.testing.assert_array_equal(vw, _model(p, x, y, False)[0])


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


@pytest.mark.parametrize("blur", [0.6, 1.6])
def test_blur_is_fitted_also_from_a_start_at_the_corner(blur):
    """A start already within the position tolerance still fits the blur (the stop asks both the
    position and log sigma to settle): the model's own sigma to 0.1 %, the corner to a tenth of the
    stop's step (the step below the stop is taken, and on noise-free data the iteration contracts by
    far more than 10x per step near the fixed point)."""
    yy, xx = np.mgrid[0:41, 0:41].astype(np.float64)
    c = np.array([20.3, 19.6])
    p = np.array([[c[0], c[1], 0.2, 1.9, 128.0, 90.0, np.log(blur)]])
    img = _model(p, xx.ravel()[None], yy.ravel()[None], False)[0].reshape(41, 41)
    ex = 12 * np.array([[np.cos(0.2), np.sin(0.2)]])
    ey = 12 * np.array([[np.cos(1.9), np.sin(1.9)]])
    out, ok, sigma = fit_xcorners(img, c[None], ex, ey)
    assert ok[0] and abs(sigma[0] / blur - 1) < 1e-3 and np.abs(out[0] - c).max() < 0.1 * _FINE_TOL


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


def test_a_nan_start_is_not_ok_and_leaves_the_others_alone(rng):
    """A corner without a start (NaN) is returned as it came, not ok; the others of its batch are
    fitted as if alone."""
    yy, xx = np.mgrid[0:41, 0:41].astype(np.float64)
    c = np.array([20.3, 19.6])
    p = np.array([[c[0], c[1], 0.2, 1.9, 128.0, 90.0, np.log(1.1)]])
    img = _model(p, xx.ravel()[None], yy.ravel()[None], False)[0].reshape(41, 41) + rng.normal(0, 2.0, (41, 41))
    ex = np.tile(12 * np.array([np.cos(0.2), np.sin(0.2)]), (2, 1))
    ey = np.tile(12 * np.array([np.cos(1.9), np.sin(1.9)]), (2, 1))
    start = np.array([[np.nan, 5.0], c + [0.4, -0.3]])
    out, ok, sigma = fit_xcorners(img, start, ex, ey)
    alone = fit_xcorners(img, start[1:], ex[1:], ey[1:])
    assert not ok[0] and np.isnan(out[0, 0]) and out[0, 1] == 5.0 and np.isnan(sigma[0])
    assert ok[1] and np.abs(out[1] - alone[0][0]).max() < 1e-5


def test_degenerate_board_axes_are_not_fitted_and_leave_the_others_alone(rng):
    """Board axes that are parallel, zero or not finite (a local homography of collinear points)
    give no window: such corners are returned as they came, not ok, and the others are fitted as
    if alone (no numpy error from a window of NaN size or a singular axis matrix)."""
    yy, xx = np.mgrid[0:41, 0:41].astype(np.float64)
    c = np.array([20.3, 19.6])
    p = np.array([[c[0], c[1], 0.2, 1.9, 128.0, 90.0, np.log(1.1)]])
    img = _model(p, xx.ravel()[None], yy.ravel()[None], False)[0].reshape(41, 41) + rng.normal(0, 2.0, (41, 41))
    good_x, good_y = 12 * np.array([np.cos(0.2), np.sin(0.2)]), 12 * np.array([np.cos(1.9), np.sin(1.9)])
    ex = np.array([good_x, good_x, [0.0, 0.0], [np.inf, 1.0], good_x])
    ey = np.array([good_x, [np.nan, 1.0], good_y, good_y, good_y])
    start = np.tile(c + [0.4, -0.3], (5, 1))
    for extent in (None, 0.3):
        out, ok, sigma = fit_xcorners(img, start, ex, ey, extent=extent)
        alone = fit_xcorners(img, start[4:], ex[4:], ey[4:], extent=extent)
        assert not ok[:4].any() and np.array_equal(out[:4], start[:4]) and np.isnan(sigma[:4]).all()
        assert ok[4] and np.array_equal(out[4], alone[0][0])
    for window in (6, np.array([6]), np.full(5, 6)):  # a window of any broadcastable shape
        out, ok, _ = fit_xcorners(img, start, ex, ey, window=window)
        assert not ok[:4].any() and ok[4]
