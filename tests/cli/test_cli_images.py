"""`planecal undistort` and `planecal rectify` on the OpenCV sample pairs, run as the real command."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from planecal.io import load_camera

from .conftest import refused
from conftest import DATA, confirm_equal
from conftest import run_cli as run

STEREO = DATA / "opencv_stereo_chessboard"
TARGET = "chessboard:9x6:30mm"


@pytest.fixture(scope="module")
def rig_json(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    out = d / "rig.json"
    code, _, err = run("calibrate-rig", "--camera", f"left={STEREO}/left*.jpg", "--camera",
                       f"right={STEREO}/right*.jpg", "--target", TARGET, "-o", out, "-q")
    assert code == 0, err
    return out


@pytest.fixture(scope="module")
def pngs(tmp_path_factory):
    """Lossless copies of three left images (so that remapped pixels can be compared exactly)."""
    d = tmp_path_factory.mktemp("png")
    out = []
    for p in sorted(STEREO.glob("left0[1-3].jpg")):
        q = d / (p.stem + ".png")
        cv2.imwrite(str(q), cv2.imread(str(p), cv2.IMREAD_GRAYSCALE))
        out.append(q)
    return out


def test_undistort_images_and_maps(tmp_path, rig_json, pngs):
    out = tmp_path / "und"
    code, stdout, err = run("undistort", f"{rig_json}:left", *pngs, "-o", out, "--alpha", "0")
    assert code == 0, err
    assert "3 image(s) undistorted" in stdout
    cam = load_camera(f"{rig_json}:left")
    npz = np.load(out / "undistort.npz")
    mx = cv2.imread(str(out / "undistort_map_x.tiff"), cv2.IMREAD_UNCHANGED)
    my = cv2.imread(str(out / "undistort_map_y.tiff"), cv2.IMREAD_UNCHANGED)
    assert mx.dtype == np.float32 and (mx == npz["map_x"]).all() and (my == npz["map_y"]).all()
    # the YAML is the undistorted image's pinhole camera, read by planecal (and cv2.FileStorage)
    new = load_camera(out / "undistort.yml")
    assert new.model == "pinhole"
    confirm_equal(new.K, npz["K"], atol=0, what="K of the undistorted image")
    # the images are the source remapped by the maps
    for p in pngs:
        src = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        got = cv2.imread(str(out / p.name), cv2.IMREAD_UNCHANGED)
        ref = cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        assert (got == ref).all()
    # for this OpenCV camera (its skew is carried by planecal, which OpenCV's function would drop) the map is
    # what initUndistortRectifyMap gives for the skew-free camera plus the skew's shift of u, to 1e-3 px
    K0 = cam.K.copy()
    K0[0, 1] = 0.0
    cx, cy = cv2.initUndistortRectifyMap(K0, cam.params[5:], None, npz["K"], cam.image_size, cv2.CV_32FC1)
    yd = (cy - cam.params[3]) / cam.params[1]  # distorted y of each map entry, from OpenCV's v
    confirm_equal(mx, cx + cam.params[4] * yd, atol=1e-3, what="map_x vs OpenCV")
    confirm_equal(my, cy, atol=1e-3, what="map_y vs OpenCV")


def test_rectified_sample_pairs_have_their_corner_rows_aligned(tmp_path, rig_json):
    out = tmp_path / "rect"
    images = sorted(STEREO.glob("*.jpg"))
    code, stdout, err = run("rectify", rig_json, "--cameras", "left,right", *images, "-o", out)
    assert code == 0, err
    assert "26 image(s) rectified" in stdout and "horizontal pair" in stdout
    fs = cv2.FileStorage(str(out / "rectification.yml"), cv2.FILE_STORAGE_READ)
    P1, P2 = fs.getNode("P1").mat(), fs.getNode("P2").mat()
    assert fs.getNode("units").string() == "mm"  # the unit of P2[0, 3] and Q (it was not recorded)
    fs.release()
    assert P2[0, 3] < 0 and abs(P1[0, 0] - P2[0, 0]) == 0
    # detect the corners again in the rectified images: the rows of a pair agree
    obs = {}
    for cam in ("left", "right"):
        o = tmp_path / f"{cam}.json"
        code, _, err = run("detect", *sorted(out.glob(f"{cam}*.jpg")), "--target", TARGET, "-o", o, "-q")
        assert code == 0, err
        obs[cam] = {v["name"][len(cam):]: np.asarray(v["image_points"]) for v in json.loads(o.read_text())["views"]}
    common = sorted(set(obs["left"]) & set(obs["right"]))
    assert len(common) >= 10
    dy = np.concatenate([obs["left"][n][:, 1] - obs["right"][n][:, 1] for n in common])
    rms = float(np.sqrt(np.mean(dy**2)))
    assert rms < 0.2, f"row misalignment {rms:.3f} px RMS over {len(common)} pairs"


def test_bad_input_writes_nothing(tmp_path, rig_json, pngs):
    out = tmp_path / "o"
    refused("undistort", f"{rig_json}:left", *pngs, "-o", out, "--alpha", "2", needles=("--alpha", "[0, 1]"))
    refused("rectify", rig_json, "--cameras", "left,middle", *pngs, "-o", out,
            needles=("no camera 'middle' in the rig", "left, right"))
    refused("rectify", rig_json, "--cameras", "left,left", *pngs, "-o", out, needles=("twice",))
    refused("undistort", rig_json, *pngs, "-o", out, needles=("holds 2 cameras", f"{rig_json}:left"))
    k = tmp_path / "k2.yml"
    fs = cv2.FileStorage(str(k), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", np.eye(2))
    fs.release()
    refused("undistort", k, *pngs, "-o", out, needles=("camera_matrix is 2x2, expected a 3x3 camera matrix",))
    refused("undistort", f"{rig_json}:left", *pngs, "-o", tmp_path / "nope" / "o", needles=("does not exist",))
    odd = tmp_path / "odd"
    odd.mkdir()
    shutil.copy(pngs[0], odd / "x.png")
    refused("rectify", rig_json, "--cameras", "left,right", odd / "x.png", "-o", out,
            needles=("cannot tell which camera took",))
    assert not out.exists()
    # an existing output is not overwritten without --force, and nothing else is written either
    out.mkdir()
    (out / pngs[1].name).write_text("precious")
    refused("undistort", f"{rig_json}:left", *pngs, "-o", out, needles=("exists", "--force"))
    assert sorted(p.name for p in out.iterdir()) == [pngs[1].name]


def test_no_image_remapped_writes_no_maps_and_keeps_an_earlier_run(tmp_path, rig_json, pngs):
    """Maps are written only with the first remapped image: a run that remaps none leaves nothing behind."""
    big = tmp_path / "big.png"
    cv2.imwrite(str(big), np.zeros((720, 1280), np.uint8))  # not the camera's 640 x 480
    out = tmp_path / "u"
    refused("undistort", f"{rig_json}:left", big, "-o", out, needles=("no image could be remapped", "nothing"))
    assert not out.exists()
    left = tmp_path / "left"
    left.mkdir()
    shutil.copy(big, left / "01.png")
    refused("rectify", rig_json, "--cameras", "left,right", left / "01.png", "-o", out,
            needles=("no image could be remapped",))
    assert not out.exists()
    code, _, err = run("undistort", f"{rig_json}:left", pngs[0], "-o", out, "-q")
    assert code == 0, err
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    refused("undistort", f"{rig_json}:right", big, "-o", out, "--force", needles=("no image could be remapped",))
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before, "the earlier run's maps are kept"


def test_an_image_opencv_cannot_resample_is_skipped_by_name(tmp_path, rig_json, pngs):
    odd = tmp_path / "odd.tiff"
    cv2.imwrite(str(odd), np.zeros((480, 640), np.int32))
    if cv2.imread(str(odd), cv2.IMREAD_UNCHANGED).dtype != np.int32:
        pytest.skip("this OpenCV does not write int32 TIFF")
    out = tmp_path / "u"
    code, _, err = run("undistort", f"{rig_json}:left", pngs[0], odd, pngs[1], "-o", out)
    assert code == 0 and "odd.tiff holds int32 pixels" in err and "skipped" in err, err
    assert sorted(p.name for p in out.iterdir() if p.suffix == ".png") == sorted(p.name for p in pngs[:2])
