"""Fisheye lenses through the real command: calibrate --model kb4/auto, exports, bad input, rigs."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import yaml

import planecal
from planecal.geometry.pose import Pose
from planecal.geometry.rotation import R_from_rotvec
from planecal.models import Camera
from planecal.sim.scene import inside_image, planar_grid, random_views, random_views_fov, synthesize, wide_camera

from conftest import DATA, confirm_equal, no_traceback
from conftest import run_cli as run

FISHEYE = DATA / "opencv_fisheye_chessboard"
GOLD_K = [558.4780870585967, 560.5067667343917, 620.4585053962692, 381.9394122875291]
BOARD = planar_grid(9, 6, 40.0)


def _nodes(path, width):
    import re

    txt = path.read_text()
    d = {int(m.group(1)): np.array(m.group(2).split(), float).reshape(-1, width)
         for m in re.finditer(r"<image_(\d+)>(.*?)</image_\1>", txt, re.S)}
    return [d[k] for k in sorted(d)]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fisheye")
    obj = [o * 1000.0 for o in _nodes(FISHEYE / "object.xml", 3)]
    left = planecal.Observations.from_arrays(obj, _nodes(FISHEYE / "left.xml", 2), image_size=(1280, 800),
                                             units="mm")
    left.save(d / "left_obs.json")
    code, out, err = run("calibrate", d / "left_obs.json", "--model", "kb4", "-o", d / "kb4.json")
    assert code == 0, err
    assert "model kb4" in out and "k4" in out
    pin = Camera("opencv5", [800.0, 800.0, 640.0, 480.0, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0], (1280, 960))
    rng = np.random.default_rng(0)
    synthesize(pin, random_views(rng, 8, pin, BOARD, distance=(600.0, 900.0)), BOARD, 0.1, rng).save(
        d / "pin_obs.json")
    code, _, err = run("calibrate", d / "pin_obs.json", "-o", d / "pin.json", "-q")
    assert code == 0, err
    return d


def _one_line_error(code, err, *phrases):
    no_traceback(err)
    assert code == 2, err
    lines = [s for s in err.strip().splitlines() if s]
    assert lines[0].startswith("error: ") and all(s.startswith(("error: ", "hint: ")) for s in lines), err
    assert sum(s.startswith("error: ") for s in lines) == 1
    for p in phrases:
        assert p in err, err


def test_calibrate_kb4_reaches_opencvs_values(files):
    d = json.loads((files / "kb4.json").read_text())
    K = np.asarray(d["K"])
    confirm_equal([K[0, 0], K[1, 1], K[0, 2], K[1, 2]], GOLD_K, rtol=1e-7, what="K")
    assert d["camera"]["model"] == "kb4" and "dist" not in d  # no OpenCV calib3d vector for a fisheye
    assert d["rms"] <= 0.263782587133546 + 1e-12
    assert d["init"]["method"].startswith("wide-angle")


def test_export_opencv_fisheye_is_read_by_cv2(files, tmp_path):
    out = tmp_path / "fisheye.yml"
    code, _, err = run("export", files / "kb4.json", "--format", "opencv-fisheye", "-o", out)
    assert code == 0, err
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    K, D = fs.getNode("K").mat(), fs.getNode("D").mat().ravel()
    assert fs.getNode("planecal_model").string() == "kb4"
    fs.release()
    cam = json.loads((files / "kb4.json").read_text())["camera"]
    confirm_equal(K, np.asarray(json.loads((files / "kb4.json").read_text())["K"]), atol=0, what="K")
    confirm_equal(D, cam["params"][5:], atol=0, what="D")
    # what cv2.fisheye does with the file: undistort the test's corners, then project them back
    pts = _nodes(FISHEYE / "left.xml", 2)[0].reshape(-1, 1, 2)
    und = cv2.fisheye.undistortPoints(pts, K, D)
    back, _ = cv2.fisheye.projectPoints(np.c_[und.reshape(-1, 2), np.ones(len(pts))].reshape(-1, 1, 3),
                                        np.zeros(3), np.zeros(3), K, D)
    confirm_equal(back.reshape(-1, 2), pts.reshape(-1, 2), atol=1e-6, what="cv2 round trip")


def test_export_opencv_of_a_fisheye_camera_is_refused(files, tmp_path):
    out = tmp_path / "c.yml"
    code, _, err = run("export", files / "kb4.json", "--format", "opencv", "-o", out)
    _one_line_error(code, err, "opencv has no model for a wide camera", "opencv-fisheye")
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_fisheye_export_of_a_pinhole_camera_is_refused(files, tmp_path):
    out = tmp_path / "f.yml"
    code, _, err = run("export", files / "pin.json", "--format", "opencv-fisheye", "-o", out)
    _one_line_error(code, err, "opencv-fisheye has no model for a perspective camera", "opencv")
    assert list(tmp_path.iterdir()) == []


def test_terms_of_another_model_are_refused(files, tmp_path):
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", files / "left_obs.json", "--model", "kb4", "--distortion", "k1,k2,p1,p2",
                       "-o", out)
    _one_line_error(code, err, "model 'kb4' has no term(s) p1, p2", "its terms are k1, k2, k3, k4")
    assert not out.exists()


def test_a_start_outside_its_range_is_refused(files, tmp_path):
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", files / "left_obs.json", "--model", "ds", "--start", "xi=1.5", "-o", out)
    _one_line_error(code, err, "xi = 1.5 is outside its range [-1, 1]")
    assert not out.exists()
    code, _, err = run("calibrate", files / "left_obs.json", "--model", "ds", "--start", "xi", "-o", out)
    _one_line_error(code, err, "--start needs NAME=VALUE pairs")
    code, _, err = run("calibrate", files / "left_obs.json", "--model", "ds", "--start", "zeta=1", "-o", out)
    _one_line_error(code, err, "has no parameter 'zeta'")
    assert not out.exists()


def test_start_and_fix_keep_a_known_xi(files, tmp_path):
    out = tmp_path / "omni.json"
    code, _, err = run("calibrate", files / "left_obs.json", "--model", "omni", "--start", "xi=1",
                       "--fix", "xi", "-o", out, "-q")
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["camera"]["params"][5] == 1.0 and "xi" not in d["free_parameters"]
    assert d["rms"] < 0.3


def test_model_auto_says_why(files, tmp_path):
    out = tmp_path / "auto.json"
    code, stdout, err = run("calibrate", files / "left_obs.json", "--model", "auto", "-o", out)
    assert code == 0, err
    assert "model chosen automatically:" in stdout and "held-out" in stdout
    for m in ("opencv5", "kb4", "ds", "eucm", "omni"):
        assert m in stdout
    d = json.loads(out.read_text())
    sel = d["init"]["model_selection"]
    assert d["camera"]["model"] == sel["chosen"] and len(sel["candidates"]) == 5


@pytest.fixture(scope="module")
def mixed_rig(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    fish = wide_camera("kb4", 180.0)
    pin = Camera("opencv5", [800.0, 802.0, 640.0, 480.0, 0.0, -0.1, 0.02, 0.0, 0.0, 0.0], (1280, 960))
    rel = Pose(R_from_rotvec([0.0, np.radians(20.0), 0.05]), np.array([-100.0, 2.0, 5.0]))
    rng = np.random.default_rng(4)
    poses = []
    while len(poses) < 12:
        p = random_views_fov(rng, 1, pin, BOARD, fov_deg=60.0, distance=(400.0, 900.0))[0]
        if inside_image(fish.project((rel.inverse() @ p).apply(BOARD)), fish.image_size).all():
            poses.append(p)
    obs = planecal.RigObservations({"fish": synthesize(fish, [rel.inverse() @ p for p in poses], BOARD, 0.1, rng),
                                    "pin": synthesize(pin, poses, BOARD, 0.1, rng)})
    for o in obs.cameras.values():
        o.units = "mm"
    obs.save(d / "rig_obs.json")
    X = np.array([[100.0, 50.0, 700.0], [-200.0, 80.0, 900.0]])  # two points both cameras see
    pts = {"format": "planecal-image-points", "version": 1,
           "points": [fish.project(X).tolist(), pin.project(rel.apply(X)).tolist()]}
    (d / "points.json").write_text(json.dumps(pts))
    return d, rel, X


def test_calibrate_rig_with_a_fisheye_and_a_pinhole(mixed_rig, tmp_path):
    """Per-camera models on the command line; the rig is exported to Kalibr and measures points."""
    d, rel, X = mixed_rig
    out = tmp_path / "rig.json"
    code, stdout, err = run("calibrate-rig", d / "rig_obs.json", "--model", "fish=kb4,pin=opencv5", "--no-skew",
                            "-o", out)
    assert code == 0, err
    r = json.loads(out.read_text())
    assert r["cameras"]["fish"]["camera"]["model"] == "kb4" and r["cameras"]["pin"]["camera"]["model"] == "opencv5"
    assert r["init"]["method"].startswith("per-camera")
    confirm_equal(r["cam_from_ref"]["pin"]["t"], rel.t, atol=0.5, what="t (mm)")
    code, _, err = run("export", out, "--format", "kalibr", "-o", tmp_path / "camchain.yaml")
    assert code == 2 and "cannot hold k3" in err  # the pinhole camera's k3: refused, not silently dropped
    code, _, err = run("export", out, "--format", "kalibr", "-o", tmp_path / "camchain.yaml", "--max-refit-rms", "1")
    assert code == 0, err
    chain = yaml.safe_load((tmp_path / "camchain.yaml").read_text())
    assert (chain["cam0"]["camera_model"], chain["cam0"]["distortion_model"]) == ("pinhole", "equidistant")
    assert (chain["cam1"]["camera_model"], chain["cam1"]["distortion_model"]) == ("pinhole", "radtan")
    code, stdout, err = run("measure", d / "points.json", "--camera", f"{out}:fish", "--camera", f"{out}:pin",
                            "-o", tmp_path / "p3d.json")
    assert code == 0, err
    got = np.asarray(json.loads((tmp_path / "p3d.json").read_text())["points"])
    confirm_equal(got, X, atol=2.0, what="measured points (mm, fisheye frame)")
    code, _, err = run("calibrate-rig", d / "rig_obs.json", "--model", "fish=kb4,pin", "-o", tmp_path / "x.json")
    _one_line_error(code, err, "expected NAME=VALUE pairs")
