"""The real `planecal` command, run as a subprocess: outputs, messages, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import DATA, confirm_equal, no_traceback
from conftest import run_cli as run


def test_calibrate_and_export_opencv(tmp_path, zhang_obs):
    cam = tmp_path / "camera.json"
    code, out, err = run("calibrate", zhang_obs, "-o", cam, "--distortion", "k1,k2", "--skew")
    assert code == 0, err
    assert "fx" in out and "RMS reprojection error 0.336" in out and "worst views" in out
    d = json.loads(cam.read_text())
    assert d["format"] == "planecal-camera" and d["camera"]["model"] == "opencv5"
    confirm_equal(d["K"][0][0], 832.5, rtol=1e-5, what="alpha")
    yml = tmp_path / "camera.yml"
    # OpenCV's functions ignore K[0, 1]: the skewed camera is refused (its re-fit is worse than 0.01 px) ...
    code, _, err = run("export", cam, "--format", "opencv", "-o", yml)
    assert code == 2 and "skew" in err and "--no-skew" in err and not yml.exists(), err
    # ... or re-fitted without the skew when the user accepts the fit
    code, _, err = run("export", cam, "--format", "opencv", "-o", yml, "--max-refit-rms", "0.1")
    assert code == 0 and "re-fitted as opencv opencv5 without skew" in err, err
    fs = cv2.FileStorage(str(yml), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    assert K[0, 1] == 0.0 and 0 < fs.getNode("refit_rms_px").real() < 0.1
    confirm_equal(K, d["K"], rtol=1e-2, atol=1.0, what="K in the YAML")
    assert fs.getNode("distortion_coefficients").mat().size == 5
    fs.release()
    js = tmp_path / "intrinsics.json"
    code, _, err = run("export", cam, "--format", "json", "-o", js)
    assert code == 0 and json.loads(js.read_text())["format"] == "planecal-intrinsics"


def test_existing_output_is_not_overwritten(tmp_path, zhang_obs):
    out = tmp_path / "camera.json"
    out.write_text("precious")
    code, _, err = run("calibrate", zhang_obs, "-o", out)
    assert code == 2 and "exists" in err and "--force" in err
    no_traceback(err)
    assert out.read_text() == "precious"
    code, _, err = run("calibrate", zhang_obs, "-o", out, "--force", "--distortion", "k1,k2")
    assert code == 0 and json.loads(out.read_text())["format"] == "planecal-camera"


def _obs_json(tmp_path, zhang_obs, edit):
    d = json.loads(Path(zhang_obs).read_text())
    edit(d)
    p = tmp_path / "edited.json"
    p.write_text(json.dumps(d).replace("12345.678", "NaN"))
    return p


def test_nan_in_observations_file(tmp_path, zhang_obs):
    def edit(d):
        d["views"][2]["image_points"][7][1] = 12345.678

    bad = _obs_json(tmp_path, zhang_obs, edit)
    code, _, err = run("calibrate", bad, "-o", tmp_path / "c.json")
    assert code == 2 and "data3" in err and "non-finite" in err and "index (7, 1)" in err
    no_traceback(err)
    assert not (tmp_path / "c.json").exists()


def test_one_view_only(tmp_path, zhang_obs):
    def edit(d):
        d["views"] = d["views"][:1]

    bad = _obs_json(tmp_path, zhang_obs, edit)
    code, _, err = run("calibrate", bad, "-o", tmp_path / "c.json")
    assert code == 2 and "at least 3 views" in err and "hint:" in err
    no_traceback(err)
    assert not (tmp_path / "c.json").exists()


def test_renamed_field_and_wrong_format(tmp_path, zhang_obs):
    def edit(d):
        d["views"][0]["imagePoints"] = d["views"][0].pop("image_points")

    code, _, err = run("calibrate", _obs_json(tmp_path, zhang_obs, edit), "-o", tmp_path / "c.json")
    assert code == 2 and "'imagePoints' is now called 'image_points'" in err
    junk = tmp_path / "junk.json"
    junk.write_text("[1, 2")
    code, _, err = run("calibrate", junk, "-o", tmp_path / "c.json")
    assert code == 2 and "not valid JSON" in err
    no_traceback(err)


def test_critical_motion_views_exit_with_a_named_error(tmp_path):
    from planecal import Observations, Pose, get_model
    from planecal.geometry import R_from_rotvec

    gx, gy = np.meshgrid(np.arange(9) * 30.0, np.arange(6) * 30.0)
    board = np.c_[gx.ravel(), gy.ravel(), np.zeros(54)]
    m = get_model("opencv5")
    p = m.default_params(800, 800, 320, 240)
    views = []
    for a in np.linspace(0, 2.5, 4):
        R = R_from_rotvec([0.5, 0, 0]) @ R_from_rotvec([0, 0, a])
        views.append(m.project(p, Pose(R, np.array([0, 0, 700.0]) - R @ board.mean(0)).apply(board)))
    obs = Observations.from_arrays([board] * 4, views, (640, 480), names=[f"turntable{i}.png" for i in range(4)])
    path = obs.save(tmp_path / "cms.json")
    code, _, err = run("calibrate", path, "-o", tmp_path / "c.json")
    assert code == 2 and "critical motion" in err and "turntable0.png" in err and "tilt" in err
    no_traceback(err)


def test_images_without_target_argument(tmp_path):
    code, _, err = run("calibrate", "a.jpg", "b.jpg", "-o", tmp_path / "c.json")
    assert code == 2 and "--target" in err
    no_traceback(err)


def test_help_and_version():
    code, out, _ = run("--help")
    assert code == 0 and "calibrate" in out and "detect" in out
    code, out, _ = run("--version")
    assert code == 0 and "planecal" in out


LEFT = sorted((DATA / "opencv_stereo_chessboard").glob("left*.jpg"))


def test_calibrate_from_images_with_a_corrupt_one(tmp_path):
    import shutil

    imgs = []
    for p in LEFT[:6]:
        q = tmp_path / p.name
        shutil.copy(p, q)
        imgs.append(q)
    bad = tmp_path / "left99.jpg"
    bad.write_bytes(b"\xff\xd8\xff\xe0 this is not a jpeg at all")
    out = tmp_path / "camera.json"
    code, stdout, err = run("calibrate", *imgs, bad, "--target", "chessboard:9x6:30mm", "-o", out,
                            "--distortion", "k1,k2")
    assert code == 0, err
    assert "warning" in err and "left99.jpg" in err
    assert "detecting" in err  # the progress bar
    d = json.loads(out.read_text())
    assert [v["name"] for v in d["views"]] == [p.name for p in imgs]
    assert d["rms"] < 0.5
    no_traceback(err)


def test_wrong_pattern_size_finds_no_views(tmp_path):
    out = tmp_path / "camera.json"
    code, _, err = run("calibrate", *LEFT[:4], "--target", "chessboard:10x7:30mm", "-o", out)
    assert code == 2 and "inner corners" in err
    no_traceback(err)
    assert not out.exists()


def test_detect_writes_observations(tmp_path):
    out = tmp_path / "obs.json"
    code, stdout, err = run("detect", *LEFT[:3], "--target", "chessboard:9x6:30mm", "-o", out)
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["format"] == "planecal-observations" and d["target"] == "chessboard:9x6:30mm" and d["units"] == "mm"
    assert len(d["views"]) == 3 and len(d["views"][0]["image_points"]) == 54
    code, stdout, err = run("calibrate", out, "-o", tmp_path / "c.json", "--distortion", "k1,k2")
    assert code == 0, err
    assert json.loads((tmp_path / "c.json").read_text())["rms"] < 0.5


@pytest.mark.parametrize("method", ["tsai", "mmatrix", "classic"])
def test_calibrate_baseline_methods(tmp_path, known_planes_obs, method):
    out = tmp_path / f"{method}.json"
    code, stdout, err = run("calibrate", known_planes_obs, "--method", method, "-o", out)
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["method"].startswith(method[:4]) or method in d["method"].lower()
    assert "cam_from_world" in d
    # the replica's left camera (Table II Classic row): fx 929.7, fy 1428.3
    tol = 0.02 if method == "mmatrix" else 0.002  # the M-matrix ignores the distortion
    confirm_equal([d["K"][0][0], d["K"][1][1]], [929.7, 1428.3], rtol=tol, what=f"{method} fx fy")


def test_baseline_methods_need_known_planes(tmp_path, zhang_obs):
    code, _, err = run("calibrate", zhang_obs, "--method", "tsai", "-o", tmp_path / "t.json")
    assert code == 2 and "known relative positions" in err and "world_from_board" in err
    no_traceback(err)
    assert not (tmp_path / "t.json").exists()


def test_nonconvergence_exits_3_without_output(tmp_path, zhang_obs):
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", zhang_obs, "-o", out, "--max-iterations", "1")
    assert code == 3 and "did not converge" in err and "--max-iterations" in err
    no_traceback(err)
    assert not out.exists()


def test_a_reader_that_goes_away_ends_the_command_quietly(tmp_path):
    """planecal show x | head: 'internal error: BrokenPipeError' was printed; it ends with 141 (128 + SIGPIPE)
    and says nothing, small outputs (left in the buffer until exit) too."""
    import subprocess
    import sys

    from conftest import DATA

    obs = tmp_path / "obs.json"
    left = sorted(str(p) for p in (DATA / "opencv_stereo_chessboard").glob("left*.jpg"))[:3]
    assert subprocess.run([sys.executable, "-m", "planecal", "detect", *left, "--target", "chessboard:9x6:30mm",
                           "-o", obs, "-q"], capture_output=True).returncode == 0
    p = subprocess.Popen([sys.executable, "-m", "planecal", "show", obs], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait() == 141 and err == "", err
