"""Zhang 1998 real data: importer, Zhang's published calibration, and cv2.calibrateCamera."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planecal import FileFormatError, calibrate
from planecal.io.zhang1998 import read_zhang1998

from conftest import DATA, confirm_equal

ZHANG = DATA / "zhang1998"
# completecalibration.txt (Zhang's page): alpha gamma beta u0 v0, then k1 k2
PUBLISHED = dict(alpha=832.5, gamma=0.204494, beta=832.53, u0=303.959, v0=206.585, k1=-0.228601, k2=0.190353)


@pytest.fixture(scope="module")
def obs():
    return read_zhang1998(ZHANG)


def test_importer(obs):
    assert len(obs) == 5 and obs.names == ["data1", "data2", "data3", "data4", "data5"]
    assert all(len(v) == 256 for v in obs.views)
    assert obs.image_size == (640, 480) and obs.units == "in"
    confirm_equal(obs.views[0].object_points[1], [0.5, -0.5, 0.0], atol=1e-12, what="second model point")


def test_published_calibration_is_reproduced(obs):
    r = calibrate(obs, distortion="k1,k2", skew=True)
    K, d = r.K, r.dist
    confirm_equal(K[0, 0], PUBLISHED["alpha"], rtol=1e-3, what="alpha (0.1 %)")
    confirm_equal(K[1, 1], PUBLISHED["beta"], rtol=1e-3, what="beta (0.1 %)")
    confirm_equal(K[0, 1], PUBLISHED["gamma"], atol=1e-3 * PUBLISHED["alpha"], what="gamma (0.1 % of alpha)")
    confirm_equal(K[0, 2], PUBLISHED["u0"], atol=0.5, what="u0 (0.5 px)")
    confirm_equal(K[1, 2], PUBLISHED["v0"], atol=0.5, what="v0 (0.5 px)")
    confirm_equal(d[0], PUBLISHED["k1"], rtol=1e-2, what="k1 (1 %)")
    confirm_equal(d[1], PUBLISHED["k2"], rtol=1e-2, what="k2 (1 %)")
    # in fact they agree to the published digits
    confirm_equal(K[0, 0], PUBLISHED["alpha"], rtol=1e-6, what="alpha to the printed digits")
    confirm_equal(K[0, 1], PUBLISHED["gamma"], atol=1e-4, what="gamma to the printed digits")
    # the RMS of Zhang's own parameters over the 1280 points (dataset README: 0.336 px)
    assert abs(r.rms - 0.336) < 5e-4


def test_zero_skew_matches_opencv(obs):
    r = calibrate(obs, distortion="k1,k2")
    # float32: OpenCV 4.8 (pyproject admits it) takes no float64 points; later ones take both
    O = [v.object_points.astype(np.float32) for v in obs.views]
    I = [v.image_points.astype(np.float32) for v in obs.views]
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    flags = cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    rms, K, d, _, _ = cv2.calibrateCamera(O, I, (640, 480), None, None, flags=flags, criteria=crit)
    ours = [r.K[0, 0], r.K[1, 1], r.K[0, 2], r.K[1, 2], r.dist[0], r.dist[1]]
    theirs = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], d.ravel()[0], d.ravel()[1]]
    confirm_equal(ours, theirs, rtol=1e-4, what="planecal vs cv2.calibrateCamera (0.01 %)")
    confirm_equal(r.rms, rms, rtol=1e-6, what="RMS")


def test_bad_folders(tmp_path):
    with pytest.raises(FileFormatError, match="Model.txt"):
        read_zhang1998(tmp_path)
    (tmp_path / "Model.txt").write_text("0 0 1 0 1 1 0 1\n")
    (tmp_path / "data1.txt").write_text("1 2 3\n")
    with pytest.raises(FileFormatError, match="even"):
        read_zhang1998(tmp_path)
    (tmp_path / "data1.txt").write_text("1 2 3 4 5 6 nan 8\n")
    with pytest.raises(FileFormatError, match="non-finite"):
        read_zhang1998(tmp_path)
    (tmp_path / "data1.txt").write_text("1 2 3 4\n")
    with pytest.raises(FileFormatError, match="points, but Model.txt has 4"):
        read_zhang1998(tmp_path)
