"""Exports of wide-angle cameras: OpenCV fisheye YAML (read back by cv2) and Kalibr camchains."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from planecal import Camera, InputError
from planecal.geometry.pose import Pose
from planecal.io.kalibr import write_kalibr
from planecal.io.opencv import write_opencv_fisheye_yaml
from planecal.solvers.rig import RigCamera, RigResult

from conftest import confirm_equal

# (fx 560 px: the image corners at 77 degrees from the axis, which cv2.fisheye, Kalibr and COLMAP hold)
KB4 = Camera("kb4", [560.0, 562.0, 640.0, 400.0, 0.0, -0.02, 0.004, -0.001, 2e-4], (1280, 800))
SKEWED = Camera("kb4", [560.0, 562.0, 640.0, 400.0, 0.4, -0.02, 0.004, -0.001, 2e-4], (1280, 800))


def test_opencv_fisheye_yaml_is_what_cv2_fisheye_projects(tmp_path, rng):
    path = write_opencv_fisheye_yaml(tmp_path / "f.yml", KB4, extra={"avg_reprojection_error": 0.3})
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    K, D = fs.getNode("K").mat(), fs.getNode("D").mat()
    assert fs.getNode("planecal_model").string() == "kb4" and fs.getNode("distortion_model").string() == "fisheye"
    assert int(fs.getNode("image_width").real()) == 1280 and fs.getNode("refit_rms_px").empty()
    fs.release()
    assert D.shape == (4, 1)
    confirm_equal(K, KB4.K, atol=0, what="K")
    X = rng.normal(size=(500, 3)) + [0, 0, 3]
    X = X[X[:, 2] > 0.1]  # cv2.fisheye projects X/Z: rays up to 90 degrees only
    uv, _ = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
    confirm_equal(uv.reshape(-1, 2), KB4.project(X), atol=1e-10, what="cv2.fisheye with the file's K, D")


def test_a_skew_cv2_fisheye_would_ignore_is_refitted_or_refused(tmp_path):
    """cv2.fisheye's undistortPoints and initUndistortRectifyMap ignore alpha: one export rule
    (planecal.io.forms) re-fits the skew away, and refuses when that costs more than 0.01 px."""
    with pytest.raises(InputError, match="skew"):
        write_opencv_fisheye_yaml(tmp_path / "s.yml", SKEWED)
    assert list(tmp_path.iterdir()) == []
    notes: list[str] = []
    path = write_opencv_fisheye_yaml(tmp_path / "s.yml", SKEWED, notes=notes, max_refit_rms=1.0)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.getNode("K").mat()[0, 1] == 0.0 and 0 < fs.getNode("refit_rms_px").real() < 1.0
    fs.release()
    assert len(notes) == 1 and "without skew 0.4" in notes[0]


def test_opencv_fisheye_export_refuses_a_perspective_camera(tmp_path):
    cam = Camera("opencv5", [800.0, 800.0, 320.0, 240.0, 0.0, -0.2, 0.05, 0, 0, 0], (640, 480))
    with pytest.raises(InputError, match="opencv-fisheye has no model for a perspective camera") as e:
        write_opencv_fisheye_yaml(tmp_path / "f.yml", cam)
    assert "opencv" in e.value.hint
    assert list(tmp_path.iterdir()) == []


def test_opencv_fisheye_export_refits_other_wide_models(tmp_path):
    ds = Camera("ds", [500.0, 501.0, 640.0, 400.0, 0.0, -0.2, 0.6], (1280, 800))  # (corners below 90 degrees)
    notes: list[str] = []
    path = write_opencv_fisheye_yaml(tmp_path / "ds.yml", ds, notes=notes)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.getNode("planecal_model").string() == "ds" and 0 < fs.getNode("refit_rms_px").real() < 0.01
    fs.release()
    assert len(notes) == 1 and "re-fitted as opencv-fisheye fisheye" in notes[0]


def _rig(cameras: dict[str, Camera]) -> RigResult:
    names = list(cameras)
    poses = {n: Pose.from_rotvec([0.0, 0.1 * i, 0.0], [-100.0 * i, 0.0, 0.0]) for i, n in enumerate(names)}
    z = {"rotvec_deg": [0.0] * 3, "t": [0.0] * 3, "center": [0.0] * 3}
    rc = {n: RigCamera(n, c, {k: 0.0 for k in c.param_names}, [], np.zeros((0, 0)), 0.1, 10, [], np.zeros(0))
          for n, c in cameras.items()}
    return RigResult(rc, names[0], poses, {n: z for n in names}, {n: np.zeros((6, 6)) for n in names}, {}, {}, {},
                     0.1, 0.1, 10, 1, True, "converged", options={"units": "mm"})


def test_kalibr_camchain_names_every_wide_model(tmp_path):
    cams = {
        "eq": SKEWED,
        "ds": Camera("ds", [300.0, 301.0, 640.0, 400.0, 0.0, -0.2, 0.6], (1280, 800)),
        "eucm": Camera("eucm", [400.0, 401.0, 640.0, 400.0, 0.0, 0.6, 1.1], (1280, 800)),
        "omni": Camera("omni", [700.0, 702.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 1e-3, -1e-3], (1280, 800)),
        "pin": Camera("opencv5", [800.0, 801.0, 320.0, 240.0, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.0], (640, 480)),
    }
    notes: list[str] = []
    path = write_kalibr(tmp_path / "camchain.yaml", _rig(cams), notes=notes, max_refit_rms=1.0)
    d = yaml.safe_load(path.read_text())
    got = {k: (v["camera_model"], v["distortion_model"], v["intrinsics"], v["distortion_coeffs"]) for k, v in d.items()}
    assert got["cam1"] == ("ds", "none", [-0.2, 0.6, 300.0, 301.0, 640.0, 400.0], [])
    assert got["cam2"] == ("eucm", "none", [0.6, 1.1, 400.0, 401.0, 640.0, 400.0], [])
    assert got["cam3"] == ("omni", "radtan", [1.2, 700.0, 702.0, 640.0, 400.0], [-0.1, 0.02, 1e-3, -1e-3])
    assert got["cam4"] == ("pinhole", "radtan", [800.0, 801.0, 320.0, 240.0], [-0.2, 0.05, 1e-3, -2e-3])
    # the kb4 camera has a skew: not exact in pinhole-equi, re-fitted (K absorbs it), said so
    assert got["cam0"][:2] == ("pinhole", "equidistant") and len(got["cam0"][3]) == 4
    assert len(notes) == 1
    assert notes[0].startswith("camera eq: model kb4 re-fitted as kalibr pinhole-equidistant without skew")
    assert "# re-fitted from model kb4 as pinhole-equidistant" in path.read_text()


def test_ros_refuses_a_lens_with_no_pinhole_view_naming_its_model_and_the_formats_that_hold_it(tmp_path):
    """ROS's P is a pinhole view without black border; a lens seeing 180 degrees or more has none (the
    error named kb4, the re-fit's model, and a new camera matrix, an argument export does not take)."""
    from planecal.io.export_formats import formats_holding
    from planecal.io.rigs import CameraRig
    from planecal.io.writers import export

    ds = Camera("ds", [300.0, 300.0, 640.0, 400.0, 0.0, -0.2, 0.6], (1280, 800))  # 240 degrees across
    with pytest.raises(InputError) as e:
        export(ds, "ros", tmp_path / "c.yaml")
    msg, hint = e.value.message, e.value.hint
    assert msg.startswith("ros cannot hold this ds camera: 17 % of its image sees 90 degrees or more") \
        and "kb4" not in msg + hint and "camera matrix" not in msg + hint  # (the rule of every format)
    assert hint == "export it with format kalibr (ds-none)"  # (cv2.fisheye and COLMAP cannot hold it either)
    rig = CameraRig({"a": ds, "b": ds}, {"a": Pose.identity(), "b": Pose(np.eye(3), np.array([-100.0, 0, 0]))}, "a",
                    "mm")
    with pytest.raises(InputError, match="camera a: ros cannot hold this ds camera: 17 % of its image") as e:
        export(rig, "ros", tmp_path / "ros")
    assert e.value.hint == "export it with format kalibr (ds-none)"
    assert list(tmp_path.iterdir()) == []
    assert formats_holding(KB4) == {"opencv-fisheye": "fisheye", "kalibr": "pinhole-equidistant",
                                    "colmap": "OPENCV_FISHEYE", "ros": "equidistant"}
    assert formats_holding(KB4, rig=True, exclude=("ros",)) == {
        "opencv-stereo": "fisheye", "kalibr": "pinhole-equidistant", "colmap": "OPENCV_FISHEYE"}


def test_an_opencv_fisheye_file_reads_back_as_the_fisheye_camera(tmp_path):
    """distortion_model fisheye (planecal's own export; 'equidistant' as ROS names it) is the Kannala-Brandt
    model: the file was read as calib3d's k1 k2 p1 p2, 7838 px off at the image border."""
    from planecal import FileFormatError
    from planecal.io import load_camera

    path = write_opencv_fisheye_yaml(tmp_path / "f.yml", KB4)
    back = load_camera(path)
    assert back.model == "kb4" and back.image_size == KB4.image_size
    confirm_equal(back.params, KB4.params, atol=0, what="kb4 params read back")
    fs = cv2.FileStorage(str(tmp_path / "ros.yml"), cv2.FILE_STORAGE_WRITE)  # another tool's file, alpha in K
    K = KB4.K.copy()
    K[0, 1] = 0.001 * K[0, 0]
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", np.array([[-0.02, 0.004, -0.001, 2e-4]]))
    fs.write("distortion_model", "equidistant")
    fs.write("image_width", 1280)
    fs.write("image_height", 800)
    fs.release()
    other = load_camera(tmp_path / "ros.yml")
    assert other.model == "kb4" and abs(other.params[4] - 0.001 * K[0, 0]) < 1e-12
    uv, _ = cv2.fisheye.projectPoints(np.array([[[0.3, -0.2, 1.0]]]), np.zeros(3), np.zeros(3), K,
                                      np.array([-0.02, 0.004, -0.001, 2e-4]), alpha=0.001)
    confirm_equal(other.project(np.array([[0.3, -0.2, 1.0]])), uv.reshape(1, 2), atol=1e-9, what="skewed fisheye")
    fs = cv2.FileStorage(str(tmp_path / "five.yml"), cv2.FILE_STORAGE_WRITE)
    fs.write("K", KB4.K)
    fs.write("D", np.zeros((5, 1)))
    fs.write("distortion_model", "fisheye")
    fs.write("image_width", 1280)
    fs.write("image_height", 800)
    fs.release()
    with pytest.raises(FileFormatError, match="distortion_model fisheye has 4 coefficients"):
        load_camera(tmp_path / "five.yml")


def test_cv2_fisheye_ignores_k01_so_the_export_never_writes_the_skew_there(tmp_path):
    """docs/file_formats.md said the skew is written in K[0, 1] 'as cv2.fisheye.calibrate returns it';
    the code re-fits it away or refuses, which is right: cv2.fisheye's undistortPoints,
    initUndistortRectifyMap and projectPoints all ignore K[0, 1] (a skew only through projectPoints'
    own alpha), so a skew written there would be silently dropped by every function given K, D."""
    K = SKEWED.K
    K0 = K.copy()
    K0[0, 1] = 0.0
    D = SKEWED.params[5:]
    px = np.array([[[100.0, 100.0]], [[900.0, 700.0]]])
    assert np.array_equal(cv2.fisheye.undistortPoints(px, K, D), cv2.fisheye.undistortPoints(px, K0, D))
    maps = [cv2.fisheye.initUndistortRectifyMap(k, D, np.eye(3), K0, (1280, 800), cv2.CV_32FC1)[0] for k in (K, K0)]
    assert np.array_equal(maps[0], maps[1])
    X = np.array([[[0.3, 0.2, 1.0]]])
    assert np.array_equal(cv2.fisheye.projectPoints(X, np.zeros(3), np.zeros(3), K, D)[0],
                          cv2.fisheye.projectPoints(X, np.zeros(3), np.zeros(3), K0, D)[0])
    notes: list[str] = []
    path = write_opencv_fisheye_yaml(tmp_path / "s.yml", SKEWED, notes=notes, max_refit_rms=1.0)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.getNode("K").mat()[0, 1] == 0.0
    fs.release()
