"""ROS camera_info (camera_calibration_parsers' layout): mono and rectified stereo, read back by planecal
and by camera_calibration_parsers itself where Debian's python3-camera-calibration-parsers is installed."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from planecal import Camera, FileFormatError, InputError
from planecal.geometry import Pose
from planecal.geometry.rotation import R_from_rotvec
from planecal.io import CameraRig, load, load_camera
from planecal.io.ros import read_camera_info, write_camera_info, write_ros_stereo
from planecal.models import foreign_models, get_model
from planecal.models.maps import new_camera_matrix

from conftest import confirm_equal

ROS_PYTHON = "/usr/bin/python3"
LEFT = Camera("opencv5", [800.0, 805.0, 320.5, 240.25, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.01], (640, 480))
RIGHT = Camera("opencv8", [810, 812, 318, 242, 0, -0.18, 0.04, -1e-3, 1e-3, 0, 0.01, 0, 0], (640, 480))


def _camera_of_form(model, form):
    m = get_model(model)
    p = m.default_params(500.0, 501.0, 319.5, 239.5)
    for j, n in enumerate(form.params):
        if n not in ("fx", "fy", "cx", "cy"):
            p[m.index(n)] = 1e-3 * (j + 1) * (-1) ** j
    return Camera(model, p, (640, 480))


def test_every_ros_model_of_the_registry_round_trips_mono(tmp_path):
    """plumb_bob, rational_polynomial, and equidistant once a fisheye model declares it."""
    forms = foreign_models("ros")
    assert {"plumb_bob", "rational_polynomial"} <= {f.name for _, f in forms}
    for model, form in forms:
        cam = _camera_of_form(model, form)
        path = write_camera_info(tmp_path / f"{form.name}.yaml", cam, name="front")
        info = read_camera_info(path)
        assert info.name == "front" and info.camera.model == model, form.name
        confirm_equal(info.camera.params, cam.params, atol=0, what=form.name)
        confirm_equal(info.R, np.eye(3), atol=0, what="R")
        # P = [K' | 0] as ROS's camera_calibration writes it: K' of cv2.getOptimalNewCameraMatrix at alpha 0,
        # and for the fisheye model K itself (MonoCalibrator.set_alpha of CAMERA_MODEL.FISHEYE)
        want = cam.K * [[1, 0, 1], [1, 1, 1], [1, 1, 1]] if form.name == "equidistant" else new_camera_matrix(cam, 0.0)
        confirm_equal(info.P[:, :3], want, atol=1e-9, what=f"{form.name}: P = [K' | 0] at alpha 0")
        assert not info.P[:, 3].any()
        assert isinstance(load(path), Camera)


def test_a_fisheye_camera_info_has_the_p_of_ros_camera_calibration(tmp_path):
    """ROS's camera_calibration writes a fisheye camera's P as K with fx, fy divided by 1 + alpha
    (calibrator.py, MonoCalibrator.set_alpha; it does not use estimateNewCameraMatrixForUndistortRectify);
    planecal wrote getOptimalNewCameraMatrix-like K' of independent scales (fx'/fy' = 0.62 for
    OpenCV's own fisheye camera: a squeezed image)."""
    cam = Camera("kb4", [561.195925927249, 562.849402029712, 621.282400272412, 380.555455380889, 0.0,
                         -7.44253716539556e-05, -0.00702662033932424, 0.00737569823650885, -0.00342230256441771],
                 (1280, 800))
    for alpha in (0.0, 0.5):
        P = read_camera_info(write_camera_info(tmp_path / f"f{alpha}.yaml", cam, alpha=alpha)).P
        K = cam.K.copy()
        K[0, 0] /= 1 + alpha
        K[1, 1] /= 1 + alpha
        confirm_equal(P, np.c_[K, np.zeros(3)], atol=1e-12, what=f"P at alpha {alpha}")


def _rig():
    rel = Pose(R_from_rotvec([0.01, -0.02, 0.005]), [-120.0, 1.5, 0.8])
    return CameraRig({"left": LEFT, "right": RIGHT}, {"left": Pose.identity(), "right": rel}, "left", "mm")


def test_stereo_pair_r_and_p(tmp_path):
    rig = _rig()
    paths = write_ros_stereo(tmp_path / "stereo", rig)
    assert [p.name for p in paths] == ["left.yaml", "right.yaml"]
    left, right = (read_camera_info(p) for p in paths)
    confirm_equal(left.camera.params, LEFT.params, atol=0, what="left")
    confirm_equal(right.camera.params, RIGHT.params, atol=0, what="right")
    # both rectified frames share one orientation: R2 (R X_left + t) and R1 X_left differ by a translation only
    rel = rig.relative_pose("right", "left")
    confirm_equal(right.R @ rel.R, left.R, atol=1e-12, what="R2 R = R1")
    confirm_equal(left.P[:, :3], right.P[:, :3], atol=0, what="one rectified camera matrix")
    baseline_m = np.linalg.norm(rel.t) * 1e-3
    confirm_equal(right.P[0, 3], -right.P[0, 0] * baseline_m, rtol=1e-12, what="Tx = -fx B (metres)")
    assert left.P[0, 3] == 0 and right.P[1, 3] == 0
    assert load_camera(paths[1]).model == "opencv8"


def _has_parsers() -> bool:
    if shutil.which(ROS_PYTHON) is None:
        return False
    return subprocess.run([ROS_PYTHON, "-c", "import camera_calibration_parsers"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _has_parsers(), reason="python3-camera-calibration-parsers (Debian) is not installed")
def test_camera_calibration_parsers_read_them(tmp_path):
    mono = write_camera_info(tmp_path / "mono.yaml", LEFT, name="front")
    paths = [mono] + write_ros_stereo(tmp_path / "stereo", _rig())
    for p in paths:
        code = ("import json, camera_calibration_parsers as c\n"
                f"name, ci = c.readCalibration({str(p)!r})\n"
                "print(json.dumps({'name': name, 'w': ci.width, 'h': ci.height, 'model': ci.distortion_model, "
                "'K': list(ci.K), 'D': list(ci.D), 'R': list(ci.R), 'P': list(ci.P)}))\n")
        r = subprocess.run([ROS_PYTHON, "-c", code], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        got = json.loads(r.stdout)
        ours = read_camera_info(p)
        assert got["name"] == ours.name and (got["w"], got["h"]) == ours.camera.image_size
        assert got["model"] == ("rational_polynomial" if ours.camera.model == "opencv8" else "plumb_bob")
        confirm_equal(got["K"], ours.camera.K.ravel(), atol=0, what="K")
        confirm_equal(got["D"], ours.camera.params[5:], atol=0, what="D")
        confirm_equal(got["R"], ours.R.ravel(), atol=0, what="R")
        confirm_equal(got["P"], ours.P.ravel(), atol=0, what="P")


def test_refusals(tmp_path):
    with pytest.raises(InputError, match="ROS needs translations in metres"):
        write_ros_stereo(tmp_path / "s", CameraRig(_rig().cameras, _rig().cam_from_ref, "left", None))
    assert not (tmp_path / "s").exists()
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 2\n  cols: 2\n  data: [1, 0, 0, 1]\n"
                   "distortion_model: plumb_bob\n")
    with pytest.raises(FileFormatError, match="camera_matrix is 2x2, expected 3x3"):
        read_camera_info(bad)
    bad.write_text("image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
                   "  data: [500, 0, 320, 0, 500, 240, 0, 0, 1]\ndistortion_model: fov\n")
    with pytest.raises(FileFormatError, match="ros model 'fov' is not one planecal reads"):
        read_camera_info(bad)


#: a 33-degree lens whose fitted k1..k3 fold at r ~ 0.42 (views of the image centre only): no ray reaches the corners
FOLDED = Camera("opencv5", [600.0, 600.0, 320.0, 240.0, 0.0, -0.177, 3.0, 0.0, 0.0, -35.0], (640, 480))


def test_a_camera_without_a_pinhole_view_is_refused_by_its_own_cause(tmp_path):
    """The refusal said 'its image reaches 90 degrees or more from the optical axis' of every camera
    without a pinhole view at alpha 0, e.g. of this 33-degree lens whose fitted distortion folds inside
    the image: the maps' cause is the reason, with the camera of a pair named, and the hint keeps the
    maps' advice on the calibration (not on alpha or a new camera matrix, which export does not take)."""
    with pytest.raises(InputError) as e:
        write_camera_info(tmp_path / "c.yaml", FOLDED)
    msg, hint = e.value.message, e.value.hint
    assert msg.startswith("ros cannot hold this opencv5 camera: ") and "90 degrees" not in msg
    assert msg.endswith("and this camera has none: the opencv5 camera's model maps no ray onto 121 points of its "
                        "image border (its fitted distortion folds before the image edges, e.g. the corners: the "
                        "calibration's views did not reach there, or the lens is wider than the model describes), "
                        "so no new view can be fitted to its image")
    assert hint == ("calibrate with views near the image corners and edges, or with fewer distortion terms, or (a "
                    "lens this wide) with a wide-angle model (model='kb4', or model='auto'); "
                    "or export it with format opencv (opencv5), or format mrcal (LENSMODEL_OPENCV5), "
                    "or format colmap (FULL_OPENCV)")
    rel = Pose(np.eye(3), [-0.12, 0.0, 0.0])
    with pytest.raises(InputError) as e:
        write_ros_stereo(tmp_path / "s", CameraRig({"left": LEFT, "top": FOLDED}, {"left": Pose.identity(), "top": rel},
                                                   "left", "m"))
    assert "and camera top has none: the opencv5 camera's model maps no ray onto" in e.value.message
    assert e.value.hint.startswith("calibrate with views near the image corners and edges, or with fewer distortion "
                                   "terms, or (a lens this wide) with a wide-angle model (model='kb4', or "
                                   "model='auto'); or export it with format opencv-stereo (opencv5)")
    # a fisheye pair turned by 60 degrees: its rectified frames put an edge of the image beyond 90 degrees
    kb4 = Camera("kb4", [300.0, 300.0, 320.0, 240.0, 0.0, 0.0, 0.0, 0.0, 0.0], (640, 480))
    turned = Pose(R_from_rotvec(np.radians([0.0, 60.0, 0.0])), [-0.1, 0.0, 0.0])
    with pytest.raises(InputError) as e:
        write_ros_stereo(tmp_path / "s", CameraRig({"a": kb4, "b": kb4}, {"a": Pose.identity(), "b": turned}, "a", "m"))
    assert "and camera a has none: the kb4 camera's image border reaches 123.6 degrees from the new camera's axis, " \
           "a whole edge of it beyond 90 degrees" in e.value.message
    assert e.value.hint == ("export it with format opencv-stereo (fisheye), or format kalibr (pinhole-equidistant), "
                            "or format colmap (OPENCV_FISHEYE)")
    # two narrow cameras turned apart by 60 degrees: each has a view, the pair none in common
    narrow = Camera("opencv5", [600.0, 600.0, 320.0, 240.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], (640, 480))
    with pytest.raises(InputError) as e:
        write_ros_stereo(tmp_path / "s", CameraRig({"a": narrow, "b": narrow}, {"a": Pose.identity(), "b": turned},
                                                   "a", "m"))
    assert e.value.message.endswith("and this pair has none: the two cameras' rectified images do not overlap")
    assert "alpha=None" not in e.value.hint
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match="alpha must be a number in"):  # (was a TypeError for a fisheye camera)
        write_camera_info(tmp_path / "k.yaml", kb4, alpha=None)


def test_formats_holding_names_ros_only_for_cameras_with_a_pinhole_view():
    """A hint listed `--format ros` for a camera whose export to ROS is refused (no pinhole view at
    alpha 0: a fitted distortion that folds before the image border)."""
    from planecal.io.export_formats import formats_holding

    folded, fine = formats_holding(FOLDED), formats_holding(LEFT)
    assert "ros" in fine and "ros" not in folded
    assert folded == {"opencv": "opencv5", "mrcal": "LENSMODEL_OPENCV5", "colmap": "FULL_OPENCV"}
    assert "ros" not in formats_holding([LEFT, FOLDED], rig=True) and "ros" in formats_holding([LEFT, LEFT], rig=True)


def test_a_stereo_pair_is_written_in_ros_order_whatever_the_rigs_reference(tmp_path):
    """ROS's stereo model (image_geometry's StereoCameraModel: baseline -Tx / fx of the second camera,
    depth -Tx / disparity) needs the second camera on the +x side of the first in the rectified frame.
    A rig calibrated with the right camera as reference was written with the reference first: left.yaml
    with P[0, 3] = +fx' B and right.yaml with 0, a stereo model of baseline 0, without a word."""
    from planecal.io.ros import ros_pair

    rel = _rig().relative_pose("right", "left")
    X = np.array([150.0, -80.0, 2500.0])  # a point seen by both, in the left camera's frame (mm)
    for ref in ("left", "right"):
        poses = {"left": Pose.identity(), "right": rel} if ref == "left" else {"left": rel.inverse(),
                                                                               "right": Pose.identity()}
        rig = CameraRig({ref: _rig().cameras[ref], **_rig().cameras}, poses, ref, "mm")
        assert rig.camera_names[0] == ref and ros_pair(rig) == ("left", "right")
        paths = write_ros_stereo(tmp_path / ref, rig)
        assert [p.name for p in paths] == ["left.yaml", "right.yaml"]
        left, right = (read_camera_info(p) for p in paths)
        assert left.P[0, 3] == 0 and right.P[0, 3] < 0
        # the point through both rectified cameras: the depth ROS computes from the disparity is the point's
        xl = left.R @ X
        xr = right.R @ rel.apply(X)
        ul, ur = (left.P[0, 0] * x[0] / x[2] + left.P[0, 2] for x in (xl, xr))
        confirm_equal(-right.P[0, 3] / (ul - ur), xl[2] * 1e-3, rtol=1e-9, what=f"reference {ref}: ROS's depth (m)")
        confirm_equal(-right.P[0, 3] / right.P[0, 0], np.linalg.norm(rel.t) * 1e-3, rtol=1e-12,
                      what="image_geometry's baseline (m)")
    with pytest.raises(InputError) as e:  # the pair named the other way round: refused, naming the order
        write_ros_stereo(tmp_path / "rl", rig, cameras="right,left")
    assert e.value.message.startswith("cameras names the camera 'right' first, but a ROS stereo pair has the second "
                                      "camera on the +x side of the first in the rectified frame")
    assert e.value.message.endswith("and 'left' is on the -x side of 'right'")
    assert e.value.hint.startswith("name 'left' first (left,right)")
    assert not (tmp_path / "rl").exists()
    # a vertical pair: the second camera below the first (P[1, 3] = -fy' B < 0)
    top_from_bottom = Pose(np.eye(3), [0.0, 100.0, 0.0])  # the bottom camera's centre is 100 mm below (+y)
    rig = CameraRig({"bottom": LEFT, "top": LEFT}, {"bottom": Pose.identity(), "top": top_from_bottom}, "bottom", "mm")
    assert ros_pair(rig) == ("top", "bottom")
    notes = []
    top, bottom = (read_camera_info(p) for p in write_ros_stereo(tmp_path / "v", rig, notes=notes))
    assert top.P[1, 3] == 0 and bottom.P[1, 3] < 0 and bottom.P[0, 3] == 0
    # (ROS's StereoCameraModel takes -P[0, 3] / fx as the baseline: 0 here; the export says so)
    assert any("vertical pair" in n and "baseline as 0" in n for n in notes), notes
