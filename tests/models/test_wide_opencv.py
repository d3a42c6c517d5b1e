"""kb4 on OpenCV's own fisheye test set (data/opencv_fisheye_chessboard): planecal reaches the values
OpenCV's test_fisheye.cpp asserts, from the test's corner files (see that folder's README)."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

import planecal
from planecal.geometry.rotation import rotvec_from_R

from conftest import DATA, confirm_equal

FISHEYE = DATA / "opencv_fisheye_chessboard"
SIZE = (1280, 800)
# test_fisheye.cpp (5.x ff9820ea), fisheyeTest.Calibration and EstimateUncertainties
GOLD_K = [558.4780870585967, 560.5067667343917, 620.4585053962692, 381.9394122875291]
GOLD_D = [-0.00146136, -0.00329847, 0.00605742, -0.00374201]
GOLD_RMS = 0.263782587133546
GOLD_3SIGMA = [1.34250246865020720, 1.36037536429654530, 0.92070526160049848, 0.84383585812851514]
# fisheyeTest.stereoCalibrate (T in metres)
STEREO_R = [[0.9975587205950972, 0.06953016383322372, 0.006492709911733523],
            [-0.06956823121068059, 0.9975601387249519, 0.005833595226966235],
            [-0.006071257768382089, -0.006271040135405457, 0.9999619062167968]]
STEREO_T = [-0.099402724724121, 0.00270812139265413, 0.00129330292472699]
STEREO_K = {"left": [561.195925927249, 562.849402029712, 621.282400272412, 380.555455380889],
            "right": [560.395452535348, 561.90171021422, 678.971652040359, 380.401340535339]}
STEREO_D = {"left": [-7.44253716539556e-05, -0.00702662033932424, 0.00737569823650885, -0.00342230256441771],
            "right": [-0.0130785435677431, 0.0284434505383497, -0.0360333869900506, 0.0144724062347222]}
FLAGS = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_CHECK_COND | cv2.fisheye.CALIB_FIX_SKEW


def read_nodes(path, width: int) -> list[np.ndarray]:
    """The ``image_i`` nodes of an OpenCV test corner file (plain sequences), in index order."""
    txt = path.read_text()
    nodes = {int(m.group(1)): np.array(m.group(2).split(), float).reshape(-1, width)
             for m in re.finditer(r"<image_(\d+)>(.*?)</image_\1>", txt, re.S)}
    return [nodes[k] for k in sorted(nodes)]


@pytest.fixture(scope="module")
def corners():
    obj = read_nodes(FISHEYE / "object.xml", 3)
    return obj, {c: read_nodes(FISHEYE / f"{c}.xml", 2) for c in ("left", "right")}


def _obs(obj, img, scale=1000.0):
    names = [str(i) for i in range(len(img))]
    return planecal.Observations.from_arrays([o * scale for o in obj], img, image_size=SIZE, names=names)


@pytest.fixture(scope="module")
def left(corners):
    obj, img = corners
    return planecal.calibrate(_obs(obj, img["left"]), model="kb4")


def test_left_camera_reaches_opencvs_asserted_values(left):
    p = left.camera.params
    confirm_equal(p[:4], GOLD_K, rtol=1e-7, what="K (fx fy cx cy) vs goldK")
    confirm_equal(p[5:], GOLD_D, atol=1e-7, what="D vs goldD")
    assert p[4] == 0.0 and left.free_names == ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"]
    assert left.rms <= GOLD_RMS + 1e-12


def test_sigmas_are_opencvs_estimate_uncertainties(left):
    """OpenCV's EstimateUncertainties reports 3 sigma (errors.f, errors.c)."""
    three = [3 * left.std[n] for n in ("fx", "fy", "cx", "cy")]
    confirm_equal(three, GOLD_3SIGMA, rtol=1e-5, what="3 sigma vs EstimateUncertainties")


def test_right_camera_reaches_cv2_fisheye_calibrate(corners):
    obj, img = corners
    res = planecal.calibrate(_obs(obj, img["right"]), model="kb4")
    rms, K, D, _, _ = cv2.fisheye.calibrate([o.reshape(-1, 1, 3) for o in obj],
                                             [i.reshape(-1, 1, 2) for i in img["right"]], SIZE, None, None,
                                             flags=FLAGS, criteria=(3, 20, 1e-6))
    confirm_equal(res.camera.params[:4], [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], rtol=1e-7, what="right K")
    confirm_equal(res.camera.params[5:], D.ravel(), atol=1e-7, what="right D")
    assert res.rms <= rms + 1e-12


def test_stereo_pair_reaches_opencvs_stereo_calibrate(corners):
    obj, img = corners
    rig = planecal.calibrate_rig({c: _obs(obj, img[c], scale=1.0) for c in ("left", "right")}, model="kb4",
                                 skew=False)
    rel = rig.relative_pose("right", "left")  # X_right = R X_left + T, metres
    assert np.degrees(np.linalg.norm(rotvec_from_R(rel.R @ np.asarray(STEREO_R).T))) < 1e-6
    confirm_equal(rel.t, STEREO_T, atol=1e-8, what="T (m)")
    for c in ("left", "right"):
        p = rig.cameras[c].camera.params
        confirm_equal(p[:4], STEREO_K[c], rtol=1e-7, what=f"K {c}")
        confirm_equal(p[5:], STEREO_D[c], atol=1e-7, what=f"D {c}")


def test_detection_reproduces_the_test_corners(corners):
    """planecal's chessboard detection on the vendored first pair gives the test's corners."""
    _, img = corners
    target = planecal.parse_target("chessboard:8x6:24.4mm")
    for c in ("left", "right"):
        obs = planecal.detect_images([str(FISHEYE / c / "stereo_pair_000.jpg")], target, min_views=1)
        got = obs.views[0].image_points
        ref = img[c][0]
        d = min(np.abs(got - ref).max(), np.abs(got[::-1] - ref).max())  # the 8x6 board's two orders
        assert d < 0.3, f"{c}: detection differs from {c}.xml image_0 by {d:.3f} px"
