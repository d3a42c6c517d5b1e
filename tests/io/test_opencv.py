"""OpenCV YAML/XML, mono and stereo: written, read back by planecal and by cv2.FileStorage; refusals."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planecal import Camera, FileFormatError, InputError
from planecal.geometry import Pose
from planecal.geometry.rotation import R_from_rotvec
from planecal.io import CameraRig, load, load_camera, load_rig
from planecal.io.opencv import read_opencv, write_opencv_stereo, write_opencv_yaml

from conftest import confirm_equal

CAM5 = Camera("opencv5", [800.0, 805.0, 320.5, 240.25, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.01], (640, 480))
CAM8 = Camera("opencv8", [700.0, 702.0, 330.0, 250.0, 0.0, 0.1, -0.02, 1e-3, 2e-3, 0.001, 0.05, 0.001, 1e-4],
              (640, 480))
CAM12 = Camera("opencv12", [700.0, 702.0, 330.0, 250.0, 0.0, 0.1, -0.02, 1e-3, 2e-3, 0.001, 0.05, 0.001, 1e-4,
                            1e-3, -1e-3, 2e-3, 1e-4], (640, 480))
PIN = Camera("pinhole", [500.0, 501.0, 319.5, 239.5, 0.0], (640, 480))


@pytest.mark.parametrize("cam", [PIN, CAM5, CAM8, CAM12], ids=lambda c: c.model)
@pytest.mark.parametrize("ext", [".yml", ".xml", ".yml.gz"])
def test_mono_round_trip_and_cv2_reads_it(tmp_path, cam, ext):
    path = write_opencv_yaml(tmp_path / f"c{ext}", cam)
    back = read_opencv(path)
    assert back.model == cam.model and back.image_size == cam.image_size
    confirm_equal(back.params, cam.params, atol=0, what="parameters")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)  # the other tool
    confirm_equal(fs.getNode("camera_matrix").mat(), cam.K, atol=0, what="camera_matrix")
    d = fs.getNode("distortion_coefficients").mat().ravel()
    confirm_equal(d[: len(cam.params) - 5], cam.params[5:], atol=0, what="distortion_coefficients")
    fs.release()
    assert isinstance(load(path), Camera)  # planecal.load sniffs the content


def test_cv2_projects_the_written_camera_as_planecal_does(tmp_path):
    path = write_opencv_yaml(tmp_path / "c.yml", CAM8)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    K, D = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    fs.release()
    X = np.random.default_rng(1).uniform([-1, -0.8, 2], [1, 0.8, 4], (50, 3))
    uv, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, D)
    confirm_equal(uv.reshape(-1, 2), CAM8.project(X), atol=1e-9, what="cv2.projectPoints")


def test_a_file_written_by_opencv_is_read(tmp_path):
    # the layout of OpenCV's calibration sample, 4 coefficients, written by cv2 itself
    p = str(tmp_path / "out_camera_data.xml")
    fs = cv2.FileStorage(p, cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 1280)
    fs.write("image_height", 720)
    fs.write("camera_matrix", np.array([[900.0, 0, 640], [0, 905.0, 360], [0, 0, 1]]))
    fs.write("distortion_coefficients", np.array([[0.1, -0.05, 0.001, 0.002]]))
    fs.release()
    cam = load_camera(p)
    assert cam.model == "opencv5" and cam.image_size == (1280, 720)
    confirm_equal(cam.params, [900, 905, 640, 360, 0, 0.1, -0.05, 0.001, 0.002, 0.0], atol=0, what="params")


def _tutorial_file(path, K, D, fisheye: int) -> str:
    """A file in the layout of OpenCV's calibration app (samples/cpp/tutorial_code/calib3d/
    camera_calibration/camera_calibration.cpp, saveCameraParams), written by cv2 itself."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("calibration_time", "Thu Dec 18 2026")
    fs.write("nr_of_frames", 34)
    fs.write("image_width", 1280)
    fs.write("image_height", 800)
    fs.write("flags", 14)
    fs.write("fisheye_model", fisheye)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", D)
    fs.write("avg_reprojection_error", 0.26)
    fs.release()
    return str(path)


def test_the_fisheye_file_of_opencvs_calibration_app_is_a_kb4_camera(tmp_path):
    """The tutorial app writes fisheye_model: 1 beside camera_matrix and a 4 x 1
    distortion_coefficients (cv::fisheye::calibrate's k1..k4) and no distortion_model: it was read
    as calib3d's k1 k2 p1 p2, 85 px off at the image border, without a word."""
    K = np.array([[_FISH_K["left"][0], 0, _FISH_K["left"][2]], [0, _FISH_K["left"][1], _FISH_K["left"][3]], [0, 0, 1]])
    D = np.array(_FISH_D["left"]).reshape(4, 1)
    for ext in (".xml", ".yml"):
        cam = load_camera(_tutorial_file(tmp_path / f"out_camera_data{ext}", K, D, 1))
        assert cam.model == "kb4" and cam.image_size == (1280, 800)
        confirm_equal(cam.params, [*_FISH_K["left"], 0.0, *_FISH_D["left"]], atol=0, what="K, D")
        X = np.random.default_rng(4).uniform([-1.0, -0.6, 1.0], [1.0, 0.6, 1.2], (200, 3))
        ref = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)[0].reshape(-1, 2)
        confirm_equal(cam.project(X), ref, atol=1e-9, what="cv2.fisheye.projectPoints")  # (float64 round-off)
    # fisheye_model: 0 is calibrateCamera's file (8 coefficients in the app): calib3d's model
    D8 = np.array([[0.1, -0.05, 0.001, 0.002, 0.01, 0.0, 0.0, 0.0]])
    cam = load_camera(_tutorial_file(tmp_path / "calib3d.yml", K, D8, 0))
    assert cam.lens.family == "perspective"
    confirm_equal(cam.params[5:10], D8[0, :5], atol=0, what="k1 k2 p1 p2 k3")
    with pytest.raises(FileFormatError, match="fisheye_model: 1 has 4 coefficients .* has 8"):
        read_opencv(_tutorial_file(tmp_path / "f8.yml", K, D8.T, 1))
    with pytest.raises(FileFormatError, match="fisheye_model must be 0 or 1, got 2"):
        read_opencv(_tutorial_file(tmp_path / "f2.yml", K, D, 2))
    p = _write(tmp_path, image_width=1280, image_height=800, camera_matrix=K, distortion_coefficients=D,
               fisheye_model=0, distortion_model="fisheye")
    with pytest.raises(FileFormatError, match="fisheye_model 0 contradicts distortion_model fisheye"):
        read_opencv(p)


def test_planecal_model_never_turns_a_zero_distortion_camera_into_another_lens(tmp_path):
    """A calib3d file with 5 zero coefficients and planecal_model: kb4 was read as a kb4 camera (the
    equidistant lens, 44 px off what cv2.projectPoints gives), a cv2.fisheye file with D = 0 and
    planecal_model: pinhole as a pinhole (44 px off cv2.fisheye.projectPoints): express_in took a zero
    kb4 for a pinhole. The hint is kept only where it is the same camera."""
    K = np.array([[554.86, 0.0, 359.5], [0.0, 558.92, 236.3], [0.0, 0.0, 1.0]])
    X = np.random.default_rng(5).uniform([-0.6, -0.45, 1.0], [0.6, 0.45, 1.2], (200, 3))
    base = dict(image_width=640, image_height=480)
    calib3d = load_camera(_write(tmp_path, camera_matrix=K, distortion_coefficients=np.zeros((1, 5)),
                                 planecal_model="kb4", **base))
    assert calib3d.lens.family == "perspective"
    ref = cv2.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.zeros(5))[0].reshape(-1, 2)
    confirm_equal(calib3d.project(X), ref, atol=1e-9, what="cv2.projectPoints")
    fisheye = load_camera(_write(tmp_path, K=K, D=np.zeros((4, 1)), distortion_model="fisheye",
                                 planecal_model="pinhole", **base))
    assert fisheye.model == "kb4"
    ref = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.zeros(4))[0].reshape(-1, 2)
    confirm_equal(fisheye.project(X), ref, atol=1e-9, what="cv2.fisheye.projectPoints")
    # the same camera is kept: planecal's pinhole written with 5 zero coefficients reads back as a pinhole
    assert load_camera(_write(tmp_path, camera_matrix=K, distortion_coefficients=np.zeros((1, 5)),
                              planecal_model="pinhole", **base)).model == "pinhole"


def _write(tmp_path, **nodes):
    p = str(tmp_path / "x.yml")
    fs = cv2.FileStorage(p, cv2.FILE_STORAGE_WRITE)
    for k, v in nodes.items():
        fs.write(k, v)
    fs.release()
    return p


def test_malformed_files_are_one_line_errors(tmp_path):
    base = dict(image_width=640, image_height=480, distortion_coefficients=np.zeros((1, 5)))
    p = _write(tmp_path, camera_matrix=np.eye(2), **base)
    with pytest.raises(FileFormatError, match="camera_matrix is 2x2, expected a 3x3 camera matrix"):
        read_opencv(p)
    p = _write(tmp_path, camera_matrix=np.array([[500.0, 0, 320], [0, 500, 240], [0, 1, 1]]), **base)
    with pytest.raises(FileFormatError, match="not a camera matrix"):
        read_opencv(p)
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    p = _write(tmp_path, camera_matrix=K, image_width=640, image_height=480, distortion_coefficients=np.zeros((1, 6)))
    with pytest.raises(FileFormatError, match="6 distortion coefficients"):
        read_opencv(p)
    tilt = np.zeros((1, 14))
    tilt[0, 13] = 0.01
    p = _write(tmp_path, camera_matrix=K, image_width=640, image_height=480, distortion_coefficients=tilt)
    with pytest.raises(FileFormatError, match="tilted"):
        read_opencv(p)
    p = _write(tmp_path, camera_matrix=K, distortion_coefficients=np.zeros((1, 5)))
    with pytest.raises(FileFormatError, match="no image size"):
        read_opencv(p)
    p = _write(tmp_path, camera_matrix=np.array([[-500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), **base)
    with pytest.raises(FileFormatError, match="fx must be positive"):
        read_opencv(p)
    (tmp_path / "bad.yml").write_text("%YAML:1.0\ncamera_matrix: [1, 2\n")
    with pytest.raises(FileFormatError, match="bad.yml"):
        read_opencv(tmp_path / "bad.yml")


def test_a_skew_is_never_written_for_opencv_to_ignore(tmp_path):
    skewed = Camera("opencv5", [800.0, 805.0, 320.5, 240.25, 0.5, -0.2, 0.05, 1e-3, -2e-3, 0.01], (640, 480))
    with pytest.raises(InputError, match=r"cannot hold skew 0.5.*more than 0.01 px") as e:
        write_opencv_yaml(tmp_path / "s.yml", skewed)
    assert "skew=False" in e.value.hint and "max_refit_rms=" in e.value.hint
    assert not (tmp_path / "s.yml").exists()
    notes = []
    path = write_opencv_yaml(tmp_path / "s.yml", skewed, notes=notes, max_refit_rms=0.5)
    assert len(notes) == 1 and "without skew 0.5" in notes[0]
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    K, D, rms = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat(), \
        fs.getNode("refit_rms_px").real()
    fs.release()
    assert K[0, 1] == 0.0
    # what OpenCV computes with the file is within the stated fit of the skewed camera
    g = np.stack(np.meshgrid(np.linspace(0, 639, 30), np.linspace(0, 479, 20)), -1).reshape(-1, 2)
    rays, _ = skewed.unproject(g)
    uv, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, D)
    err = np.linalg.norm(uv.reshape(-1, 2) - g, axis=1)
    assert np.sqrt(np.mean(err**2)) <= rms * 1.5 and rms < 0.5


def _rig():
    a = CAM5
    b = Camera("opencv5", [810.0, 812.0, 318.0, 242.0, 0.0, -0.18, 0.04, -1e-3, 1e-3, 0.0], (640, 480))
    rel = Pose(R_from_rotvec([0.01, -0.02, 0.005]), [-120.0, 1.5, 0.8])
    return CameraRig({"left": a, "right": b}, {"left": Pose.identity(), "right": rel}, "left", "mm", "test rig")


@pytest.mark.parametrize("ext", [".yml", ".xml"])
def test_stereo_round_trip_and_cv2_reads_it(tmp_path, ext):
    rig = _rig()
    path = write_opencv_stereo(tmp_path / f"stereo{ext}", rig)
    back = load_rig(path)
    assert back.camera_names == ["left", "right"] and back.units == "mm"
    for n in ("left", "right"):
        confirm_equal(back.camera(n).params, rig.camera(n).params, atol=0, what=n)
    rel = back.relative_pose("right", "left")
    confirm_equal(rel.R, rig.pose("right").R, atol=1e-12, what="R")
    confirm_equal(rel.t, rig.pose("right").t, atol=1e-12, what="T")
    confirm_equal(load_camera(f"{path}:right").params, rig.camera("right").params, atol=0, what="stereo.yml:right")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    R, T, E = fs.getNode("R").mat(), fs.getNode("T").mat(), fs.getNode("E").mat()
    fs.release()
    tx = np.array([[0, -T[2, 0], T[1, 0]], [T[2, 0], 0, -T[0, 0]], [-T[1, 0], T[0, 0], 0]])
    confirm_equal(E, tx @ R, atol=1e-12, what="E = [T]x R")


def test_stereo_files_of_opencvs_own_sample_names(tmp_path):
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    p = _write(tmp_path, M1=K, D1=np.zeros((1, 5)), M2=K, D2=np.zeros((1, 5)), R=np.eye(3),
               T=np.array([[-100.0], [0], [0]]), image_size=np.array([[640.0, 480.0]]))
    rig = load_rig(p)
    assert rig.camera_names == ["cam1", "cam2"] and rig.camera("cam2").image_size == (640, 480)
    p = _write(tmp_path, M1=K, D1=np.zeros((1, 5)), M2=K, D2=np.zeros((1, 5)), R=2 * np.eye(3),
               T=np.zeros((3, 1)), image_width=640, image_height=480)
    with pytest.raises(FileFormatError, match="not a rotation"):
        load_rig(p)


def test_a_quoted_size_a_matrix_of_the_wrong_shape_and_a_huge_size_are_one_line_errors(tmp_path):
    """FileNode.real() of the text "640" is DBL_MAX (a 309-digit width was read); rows x cols that do not
    match the data raised OpenCV's assertion; a width of 5e9 px made a camera (and was written as true)."""
    good = ("%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
            "   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]\n")
    dist = ("distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: {c}\n   dt: d\n"
            "   data: [ 0., 0., 0., 0., 0. ]\n")
    cases = [(good + dist.format(c=5) + 'image_width: "640"\nimage_height: 480\n',
              "image_width must be a whole number of pixels, got '640'"),
             (good + dist.format(c=4) + "image_width: 640\nimage_height: 480\n",
              "distortion_coefficients has rows 1, cols 4 and 5 values"),
             (good + dist.format(c=5) + "image_width: 5000000000\nimage_height: 480\n",
              "is larger than 1048576 pixels on a side")]
    for k, (text, needle) in enumerate(cases):
        p = tmp_path / f"c{k}.yml"
        p.write_text(text)
        with pytest.raises((FileFormatError, InputError)) as info:
            read_opencv(p)
        assert needle in info.value.message and "\n" not in info.value.message, info.value.message
    with pytest.raises(InputError, match="larger than 1048576 pixels on a side"):
        Camera("pinhole", [500.0, 500.0, 320.0, 240.0, 0.0], (2**40, 480))


# OpenCV's fisheye stereo test (test_fisheye.cpp, fisheyeTest.stereoCalibrate; data/opencv_fisheye_chessboard/README.md)
_FISH_R = [[0.9975587205950972, 0.06953016383322372, 0.006492709911733523],
           [-0.06956823121068059, 0.9975601387249519, 0.005833595226966235],
           [-0.006071257768382089, -0.006271040135405457, 0.9999619062167968]]
_FISH_T = [-0.099402724724121, 0.00270812139265413, 0.00129330292472699]  # metres
_FISH_K = {"left": [561.195925927249, 562.849402029712, 621.282400272412, 380.555455380889],
           "right": [560.395452535348, 561.90171021422, 678.971652040359, 380.401340535339]}
_FISH_D = {"left": [-7.44253716539556e-05, -0.00702662033932424, 0.00737569823650885, -0.00342230256441771],
           "right": [-0.0130785435677431, 0.0284434505383497, -0.0360333869900506, 0.0144724062347222]}


def _fisheye_pair() -> CameraRig:
    cams = {n: Camera("kb4", [*_FISH_K[n], 0.0, *_FISH_D[n]], (1280, 800)) for n in ("left", "right")}
    return CameraRig(cams, {"left": Pose.identity(), "right": Pose(np.asarray(_FISH_R), np.asarray(_FISH_T))},
                     "left", "m")


def test_a_fisheye_pair_is_written_for_cv2_fisheye_stereo_rectify(tmp_path):
    """A kb4 pair had no OpenCV export (opencv-stereo sent the user to opencv-fisheye, which sent
    them back): it is K1 D1 K2 D2 R T as cv2.fisheye.stereoCalibrate returns them, which
    cv2.fisheye.stereoRectify takes and which rectifies OpenCV's own corners of the vendored pair."""
    from planecal.io.writers import export

    from conftest import DATA

    path = export(_fisheye_pair(), "opencv-stereo", tmp_path / "fs.yml")[0]
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    K1, D1, K2, D2, R, T = (fs.getNode(k).mat() for k in ("K1", "D1", "K2", "D2", "R", "T"))
    assert fs.getNode("distortion_model").string() == "fisheye" and fs.getNode("units").string() == "m"
    fs.release()
    assert D1.shape == D2.shape == (4, 1)
    confirm_equal(D2.ravel(), _FISH_D["right"], atol=0, what="D2")
    flags = cv2.CALIB_ZERO_DISPARITY
    R1, R2, P1, P2, Q = cv2.fisheye.stereoRectify(K1, D1, K2, D2, (1280, 800), R, T, flags)
    gold_K = {n: np.array([[k[0], 0, k[2]], [0, k[1], k[3]], [0, 0, 1.0]]) for n, k in _FISH_K.items()}
    gold = cv2.fisheye.stereoRectify(gold_K["left"], np.asarray(_FISH_D["left"]), gold_K["right"],
                                     np.asarray(_FISH_D["right"]), (1280, 800), np.asarray(_FISH_R),
                                     np.asarray(_FISH_T), flags)
    for got, ref, n in zip((R1, R2, P1, P2, Q), gold, ("R1", "R2", "P1", "P2", "Q")):
        confirm_equal(got, ref, atol=1e-9, rtol=1e-12, what=f"{n} from the file vs OpenCV's own values")
    corners = {}
    for n in ("left", "right"):  # image_0 of OpenCV's corner files: one board seen by both cameras
        import re

        m = re.search(r"<image_0>(.*?)</image_0>", (DATA / "opencv_fisheye_chessboard" / f"{n}.xml").read_text(), re.S)
        corners[n] = np.array(m.group(1).split(), float).reshape(-1, 1, 2)
    yl = cv2.fisheye.undistortPoints(corners["left"], K1, D1, R=R1, P=P1).reshape(-1, 2)[:, 1]
    yr = cv2.fisheye.undistortPoints(corners["right"], K2, D2, R=R2, P=P2).reshape(-1, 2)[:, 1]
    assert np.abs(yl - yr).max() < 1.0  # rows aligned to the corners' noise (0.67 px; with R.T and -T: 31 px)
    back = load(path)
    assert isinstance(back, CameraRig) and [c.model for c in back.cameras.values()] == ["kb4", "kb4"]
    for n in ("left", "right"):
        confirm_equal(back.camera(n).params, _fisheye_pair().camera(n).params, atol=0, what=f"{n} read back")
    confirm_equal(back.relative_pose("right", "left").t, _FISH_T, atol=1e-15, what="T read back")


def test_a_mixed_pair_has_no_opencv_stereo_file_and_the_hint_names_what_works(tmp_path):
    from planecal.io.writers import export

    rig = _fisheye_pair()
    rig.cameras["right"] = Camera("opencv5", [800.0, 801.0, 640.0, 400.0, 0.0, -0.2, 0.05, 0, 0, 0], (1280, 800))
    with pytest.raises(InputError, match="camera left is a wide-angle kb4 camera and camera right a perspective") as e:
        export(rig, "opencv-stereo", tmp_path / "x.yml")
    assert "format kalibr" in e.value.hint and "camera='left' with format opencv-fisheye" in e.value.hint
    assert list(tmp_path.iterdir()) == []


def test_the_intrinsics_file_of_opencvs_stereo_calib_sample_is_cameras_without_a_pose(tmp_path):
    """OpenCV's samples/cpp/stereo_calib.cpp writes M1 D1 M2 D2 to intrinsics.yml and R T ... to
    extrinsics.yml, neither with an image size. With the size added (the first error said so) the file
    was refused for 'no R' ('an OpenCV camera file has R'), so --intrinsics right=intrinsics.yml:cam2
    could not use it: it reads as cameras without poses; the first error names everything missing."""
    from planecal.io.readers import load_intrinsics

    K2 = CAM8.K.copy()
    fields = dict(M1=CAM5.K, D1=CAM5.dist, M2=K2, D2=CAM8.dist)
    p = _write(tmp_path, **fields)  # as the sample writes it
    with pytest.raises(FileFormatError) as e:
        read_opencv(p)
    assert e.value.message == (f"{p}: no image size (image_width, image_height or image_size, or per camera "
                               "image_width1, image_height1 and image_width2, image_height2)")
    assert e.value.hint.startswith("add image_width and image_height (pixels")
    p = _write(tmp_path, M1=CAM5.K, D1=CAM5.dist, R=np.eye(3), image_width1=640, image_height1=480)
    with pytest.raises(FileFormatError) as e:  # everything missing, at once
        read_opencv(p)
    assert e.value.message == (f"{p}: no K2 (or M2); no image size (image_width2, image_height2); "
                               "no T (a pose is R and T)")
    assert e.value.hint == ("add K2; image_width and image_height (pixels; OpenCV's stereo_calib sample does not "
                            "write them); T to the file")
    p = _write(tmp_path, image_width=640, image_height=480, **fields)
    rig = read_opencv(p)
    assert isinstance(rig, CameraRig) and rig.cam_from_ref is None and rig.camera_names == ["cam1", "cam2"]
    assert load_camera(f"{p}:cam1") == CAM5 and load_camera(f"{p}:cam2") == CAM8
    assert load_intrinsics(f"{p}:cam2").camera == CAM8  # (what calibrate-rig --intrinsics right=FILE:cam2 reads)
    with pytest.raises(InputError, match="holds no camera poses, only intrinsics"):
        write_opencv_stereo(tmp_path / "s.yml", rig)


def test_a_rig_without_poses_is_not_exported_to_mrcal_as_cameras_at_one_place(tmp_path):
    """Review 5 #2: stereo_calib's intrinsics.yml (no R, T) loads as cameras without poses; its mrcal export
    wrote identity extrinsics for both, i.e. cam2 exactly where cam1 is. Refused; one camera exports."""
    import cv2
    import pytest

    from planecal import InputError
    from planecal.io.readers import load
    from planecal.io.writers import export

    path = tmp_path / "intrinsics.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k in ("1", "2"):
        fs.write(f"M{k}", np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]]))
        fs.write(f"D{k}", np.array([[-0.1, 0.01, 0.0, 0.0, 0.0]]))
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.release()
    rig = load(path)
    with pytest.raises(InputError, match="holds no poses of its cameras"):
        export(rig, "mrcal", tmp_path / "m")
    assert not (tmp_path / "m").exists()
    export(rig.camera(rig.camera_names[1]), "mrcal", tmp_path / "one.cameramodel")
    assert (tmp_path / "one.cameramodel").is_file()
