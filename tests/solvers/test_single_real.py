"""OpenCV's left*.jpg sample images: planecal from the images vs cv2.calibrateCamera on the same corners."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planecal import calibrate, detect_images, parse_target

from conftest import DATA, confirm_equal

IMAGES = sorted((DATA / "opencv_stereo_chessboard").glob("left*.jpg"))


@pytest.fixture(scope="module")
def left_obs():
    assert len(IMAGES) == 13
    return detect_images(IMAGES, parse_target("chessboard:9x6:30mm"))


def test_left_images_against_opencv(left_obs):
    res = calibrate(left_obs)
    assert res.rms <= 0.5
    O = [v.object_points for v in left_obs.views]
    I = [v.image_points for v in left_obs.views]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    rms, K, d, _, _ = cv2.calibrateCamera(O, I, left_obs.image_size, None, None, criteria=crit)
    ours = [res.K[0, 0], res.K[1, 1], res.K[0, 2], res.K[1, 2]]
    theirs = [K[0, 0], K[1, 1], K[0, 2], K[1, 2]]
    confirm_equal(ours, theirs, rtol=3e-3, what="fx fy cx cy within 0.3 % of OpenCV")
    # both solve the same problem: the same optimum to far better than 0.3 %
    confirm_equal(ours, theirs, rtol=1e-6, what="fx fy cx cy, same optimum")
    confirm_equal(res.dist, d.ravel(), atol=1e-5, what="distortion")
    confirm_equal(res.rms, rms, rtol=1e-7, what="RMS as OpenCV reports it")


def test_standard_deviations_are_consistent_with_a_split(left_obs):
    # two disjoint halves of the views give estimates that differ by about their combined sigma
    a = calibrate(left_obs.subset(range(0, 13, 2)), distortion="k1,k2")
    b = calibrate(left_obs.subset(range(1, 13, 2)), distortion="k1,k2")
    for n in ("fx", "fy", "cx", "cy"):
        z = abs(a.params[n] - b.params[n]) / np.hypot(a.std[n], b.std[n])
        assert z < 4.0, (n, z)
