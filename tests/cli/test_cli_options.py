"""Options that were accepted and ignored or misreported (issue 7, items 4 and 6), run as the real
command: each is an error naming the conflict (exit 2), found before any work."""

from __future__ import annotations

import json

import numpy as np
import pytest

from .conftest import refused
from conftest import DATA
from conftest import run_cli as run

STEREO = DATA / "opencv_stereo_chessboard"
TARGET = "chessboard:9x6:30mm"


bad = refused


# ----------------------------------------------------------------------------- --max-iterations
@pytest.mark.parametrize("value", ["0", "-3"])
@pytest.mark.parametrize("method", ["bundle", "tsai", "classic"])
def test_max_iterations_must_be_positive_in_calibrate(tmp_path, known_planes_obs, method, value):
    bad("calibrate", known_planes_obs, "--method", method, "--max-iterations", value, "-o", tmp_path / "c.json",
        needles=("--max-iterations", "of at least 1"))
    assert not (tmp_path / "c.json").exists()


@pytest.mark.parametrize("cmd", [["calibrate-rig", "rigobs.json"], ["calibrate-twoplane", "planes.json"]])
def test_max_iterations_must_be_positive_elsewhere(tmp_path, cmd):
    bad(*cmd, "--max-iterations", "0", "-o", "out.json", cwd=tmp_path, needles=("--max-iterations", "of at least 1"))


# ----------------------------------------------------------------------------- --fix
def test_repeated_fix_accumulates(tmp_path, zhang_obs):
    for args in (["--fix", "k1", "--fix", "k2"], ["--fix", "k1,k2"], ["--fix", "k1", "--fix", "k2,p1"]):
        out = tmp_path / "c.json"
        code, stdout, err = run("calibrate", zhang_obs, *args, "-o", out, "--force")
        assert code == 0, err
        d = json.loads(out.read_text())
        assert d["std"]["k1"] == 0 and d["std"]["k2"] == 0 and "k1" not in d["free_parameters"]
        assert "k2" not in d["free_parameters"] and ("p1" in d["free_parameters"]) == ("p1" not in args[-1])
        assert "k1" in stdout and "(fixed)" in stdout


@pytest.mark.parametrize("args, needles", [
    (["--distortion", "k1,k2", "--fix", "k3"], ("k3", "not estimated", "--distortion")),
    (["--fix", "k9"], ("k9", "no parameter")),
    (["--fix", "skew", "--skew"], ("--fix skew", "--skew")),
    (["--fix", "skew"], ("skew", "not estimated")),
    (["--fix", "cx", "--fix-principal-point"], ("cx", "--fix-principal-point")),
    (["--fix", "fy", "--fix-aspect"], ("fy", "--fix-aspect")),
    (["--skew", "--no-skew"], ("--no-skew", "--skew")),
    (["--distortion", ""], ("--distortion", "empty", "none")),
    (["--distortion", "none,k1"], ("none", "cannot be combined")),
    (["--loss-scale", "2"], ("--loss-scale", "--loss")),
    (["--loss", "linear", "--loss-scale", "2"], ("--loss-scale", "--loss")),
    (["--board-sigma-z", "0.1"], ("--board-sigma-z", "--refine-board")),
    (["--image-sigma", "0.5"], ("--image-sigma", "--refine-board")),
    (["--sx", "1"], ("--sx", "--method tsai")),
    (["--full"], ("--full", "--method tsai")),
])
def test_conflicting_model_options(tmp_path, zhang_obs, args, needles):
    bad("calibrate", zhang_obs, *args, "-o", tmp_path / "c.json", needles=needles)
    assert not (tmp_path / "c.json").exists()


@pytest.mark.parametrize("method, args", [
    ("mmatrix", ["--distortion", "k1"]),
    ("mmatrix", ["--refine-board", "0.1"]),
    ("mmatrix", ["--max-iterations", "10"]),
    ("mmatrix", ["--skew"]),
    ("tsai", ["--distortion", "k1"]),
    ("tsai", ["--fix-principal-point"]),
    ("classic", ["--refine-board", "0.1"]),
    ("classic", ["--loss", "huber"]),
    ("classic", ["--init", "zhang"]),
])
def test_baseline_methods_refuse_options_they_do_not_use(tmp_path, known_planes_obs, method, args):
    bad("calibrate", known_planes_obs, "--method", method, *args, "-o", tmp_path / "c.json",
        needles=(f"--method {method}", args[0]))


def test_conflicts_are_found_before_the_detection(tmp_path):
    err = bad("calibrate", *sorted(STEREO.glob("left0*.jpg"))[:4], "--target", TARGET, "--fix", "k3",
              "--distortion", "k1", "-o", tmp_path / "c.json", needles=("k3",))
    assert "detecting" not in err


# ----------------------------------------------------------------------------- calibrate-rig
def test_rig_skew_options_and_init(tmp_path):
    bad("calibrate-rig", "rigobs.json", "--skew", "--no-skew", "-o", "r.json", cwd=tmp_path,
        needles=("--no-skew", "--skew"))
    bad("calibrate-rig", "rigobs.json", "--init", "zhang", "-o", "r.json", cwd=tmp_path,
        needles=("unrecognized arguments: --init",))
    bad("calibrate-rig", "rigobs.json", "--fix", "skew", "-o", "r.json", cwd=tmp_path,
        needles=("--fix skew", "--no-skew"))
    bad("calibrate-rig", "rigobs.json", "--method", "smz", "--refine-board", "0.1", "-o", "r.json", cwd=tmp_path,
        needles=("--refine-board", "--refine full"))
    bad("calibrate-rig", "rigobs.json", "--refine", "none", "--loss", "huber", "-o", "r.json", cwd=tmp_path,
        needles=("--loss", "--refine none"))


def test_one_camera_rig_is_refused_everywhere(tmp_path):
    bad("calibrate-rig", "--camera", f"left={STEREO}/left0*.jpg", "--target", TARGET, "-o", tmp_path / "r.json",
        needles=("at least two cameras", "planecal calibrate"))
    from planecal.sim.rig_scene import synthesize, ueshiba_scene

    rig = synthesize(ueshiba_scene(n_cameras=2), 0.0, np.random.default_rng(0))
    d = rig.to_dict()
    d["cameras"] = {k: v for k, v in list(d["cameras"].items())[:1]}
    f = tmp_path / "one.json"
    f.write_text(json.dumps(d))
    bad("calibrate-rig", f, "-o", tmp_path / "r.json", needles=("at least two cameras", "planecal calibrate"))
    assert not (tmp_path / "r.json").exists()


def test_save_observations_needs_camera_images(tmp_path):
    bad("calibrate-rig", "rigobs.json", "--save-observations", "o.json", "-o", "r.json", cwd=tmp_path,
        needles=("--save-observations", "--camera"))


# ----------------------------------------------------------------------------- other commands
def test_min_line_distance_must_be_a_fraction(tmp_path):
    for v in ("-1", "nan", "1.5"):
        bad("correct-radial", "obs.json", "--min-line-distance", v, "-o", "c.json", cwd=tmp_path,
            needles=("--min-line-distance",))


def test_simulate_seed_must_be_non_negative(tmp_path):
    bad("simulate", "zhang2003-fig1", "--seed", "-1", "--trials", "1", cwd=tmp_path, needles=("--seed",))


@pytest.mark.parametrize("target", ["chessboard:9x6:1e308m", "chessboard:9x6:1e-300mm", "chessboard:99999x6:1mm",
                                    "chessboard:9x6:1e12"])
def test_absurd_target_sizes(tmp_path, target):
    bad("detect", *sorted(STEREO.glob("left0*.jpg"))[:1], "--target", target, "-o", tmp_path / "o.json",
        needles=("target",))


def test_infinity_in_an_observations_file_is_named(tmp_path, zhang_obs):
    text = zhang_obs.read_text()
    d = json.loads(text)
    d["views"][1]["image_points"][4][0] = 12345.678
    f = tmp_path / "inf.json"
    f.write_text(json.dumps(d).replace("12345.678", "Infinity"))
    bad("calibrate", f, "-o", tmp_path / "c.json", needles=("data2", "Infinity", "index (4, 0)"))


def test_deeply_nested_observations_file(tmp_path):
    f = tmp_path / "deep.json"
    f.write_text('{"format": "planecal-observations", "version": 1, "views": ' + "[" * 200000 + "]" * 200000 + "}")
    bad("calibrate", f, "-o", tmp_path / "c.json", needles=("deep.json", "nested"))


def test_measure_rejects_nan_and_takes_null_for_missing(tmp_path, measuring_rig):
    f, (n1, n2), pixels = measuring_rig
    pix = pixels(np.column_stack([np.random.default_rng(1).uniform(-60, 60, (5, 2)), np.full(5, 480.0)]))
    pix[1][2] = None  # not seen by the second camera
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1, "points": pix}))
    code, stdout, err = run("measure", "--camera", f"{f}:{n1}", "--camera", f"{f}:{n2}", pts, "-o",
                            tmp_path / "p.json")
    assert code == 0, err
    assert json.loads((tmp_path / "p.json").read_text())["valid"] == [True, True, False, True, True]
    for bad_value in ("NaN", "Infinity", "true", '"3"'):
        text = json.dumps({"format": "planecal-image-points", "version": 1, "points": pix})
        text = text.replace(str(pix[0][3][0]), bad_value, 1)
        pts.write_text(text)
        bad("measure", "--camera", f"{f}:{n1}", "--camera", f"{f}:{n2}", pts,
            needles=("camera 1, point 3", "null"))


# ----------------------------------------------------------------------------- --fix-principal-point
def test_a_rejected_held_centre_is_named_in_flags(tmp_path):
    """--fix-principal-point on views whose principal point is 20, 15 px off the centre: the warning names
    the free centre and its remedies as flags (solvers/aspect.py:fixed_centre_warnings)."""
    from planecal.models.camera import Camera
    from planecal.sim.scene import planar_grid, random_views, synthesize

    rng = np.random.default_rng(0)
    board = planar_grid(9, 6, 30.0)
    cam = Camera("opencv5", [800.0, 800.0, 339.5, 224.5, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0], (640, 480))
    synthesize(cam, random_views(rng, 12, cam, board, distance=(500.0, 800.0)), board, 0.3, rng).save(
        tmp_path / "o.json")
    code, out, err = run("calibrate", tmp_path / "o.json", "--fix-principal-point", "-o", tmp_path / "c.json")
    assert code == 0, err
    (w,) = [ln for ln in (out + err).splitlines() if "the views reject the principal point held at" in ln]
    assert "(--fix-principal-point)" in w and "drop --fix-principal-point" in w, w
    assert "(--start cx=...,cy=..., with --fix cx,cy)" in w, w


def test_the_held_centre_with_a_start_centre_is_refused_with_a_hint_in_flags(tmp_path):
    """The hint was printed in API words (`--start {'cx': ..., 'cy': ...}`), which no shell takes."""
    imgs = sorted((DATA / "opencv_stereo_chessboard").glob("left0[1-6].jpg"))
    code, _, err = run("calibrate", *imgs, "--target", "chessboard:9x6:30mm", "--fix-principal-point",
                       "--start", "cx=320,cy=240", "-o", tmp_path / "c.json")
    assert code == 2 and "--start cx=...,cy=... with --fix cx,cy" in err and "{'cx'" not in err
    assert not (tmp_path / "c.json").exists()
