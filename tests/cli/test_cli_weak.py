"""calibrate --strict, --reject-outliers, --distortion auto as the real command (issue 10)."""

from __future__ import annotations

import json

import pytest

from planecal.sim.weak import weak_dataset

from conftest import no_traceback
from conftest import run_cli as run


@pytest.fixture(scope="module")
def weak_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("weak") / "weak0.json"
    weak_dataset(0).observations.save(p)
    return p


@pytest.mark.parametrize("k", ["0", "-1", "nan", "x"])
def test_reject_outliers_needs_a_positive_k(weak_file, tmp_path, k):
    out = tmp_path / "cam.json"
    code, _, err = run("calibrate", weak_file, "-o", out, "--reject-outliers", k)
    no_traceback(err)
    assert code == 2 and "--reject-outliers: must be a positive number" in err and not out.exists()


@pytest.mark.parametrize("k", ["1e-9", "2"])
def test_reject_outliers_below_the_bound_is_the_apis_message_in_flag_terms(weak_file, tmp_path, k):
    out = tmp_path / "cam.json"
    code, _, err = run("calibrate", weak_file, "-o", out, "--reject-outliers", k)
    no_traceback(err)
    assert code == 2 and "error: --reject-outliers must be at least 2.5 (K, in units of sigma0)" in err
    assert not out.exists()


def test_strict_refuses_an_undetermined_parameter(weak_file, tmp_path):
    out = tmp_path / "cam.json"
    code, _, err = run("calibrate", weak_file, "-o", out, "--strict")
    no_traceback(err)
    assert code == 3 and "error: --strict: the views do not determine" in err and "drop --strict" in err
    assert not out.exists()


def test_auto_distortion_and_outliers_are_recorded(weak_file, tmp_path):
    out = tmp_path / "cam.json"
    code, stdout, err = run("calibrate", weak_file, "-o", out, "--distortion", "auto", "--reject-outliers", "4")
    assert code == 0, err
    d = json.loads(out.read_text())
    assert "distortion chosen automatically" in stdout and d["init"]["distortion_selection"]["chosen"] is not None
    assert d["options"]["reject_outliers"]["k"] == 4.0 and isinstance(d["removed_points"], list)
    assert d["init"]["start"] and all("status" in s for s in d["init"]["starts"])


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    """3 cameras, 8 frames, 0.2 px noise and 2 % of the points 15 px off (tests/solvers/test_outliers.py)."""
    import numpy as np

    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize

    p = tmp_path_factory.mktemp("rig") / "rig_obs.json"
    scene = random_rig_scene(3, 8, np.random.default_rng(3), skew=False, model="opencv5")
    rig_synthesize(scene, 0.2, np.random.default_rng(4), outliers=0.02, outlier_px=15.0).save(p)
    return p


def test_calibrate_rig_rejects_outliers_and_lists_them(rig_file, tmp_path):
    out = tmp_path / "rig.json"
    code, stdout, err = run("calibrate-rig", rig_file, "-o", out, "--reject-outliers", "4", "--no-skew")
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["options"]["reject_outliers"]["k"] == 4.0 and d["options"]["reject_outliers"]["converged"]
    rows = d["removed_points"]
    assert len(rows) >= 15 and all(len(r) == 5 and r[0] in d["cameras"] and r[3] > 5.0 for r in rows)
    assert f"{len(rows)} point(s) removed as outliers (camera cam0: " in stdout and d["rms"] < 0.5


def test_calibrate_rig_strict_and_its_bad_input(rig_file, tmp_path):
    out = tmp_path / "rig.json"
    code, _, err = run("calibrate-rig", rig_file, "-o", out, "--strict", "--no-skew", "--distortion", "k1,k2")
    no_traceback(err)
    assert code == 3 and "error: --strict: the views do not determine cam0.k1,k2" in err and "drop --strict" in err
    # the warnings it quotes in the flags' words, as the summary prints them (STRICT_WORDS lacked this one)
    # (and it advises a simpler model than the one given: it said k1,k2)
    assert "(e.g. --distortion cam0=k1)" in err and " distortion k1" not in err.replace("--distortion", "")
    assert not out.exists()
    for extra, needle in ((["--reject-outliers", "2"], "error: --reject-outliers must be at least 2.5"),
                          (["--reject-outliers", "0"], "--reject-outliers: must be a positive number"),
                          (["--refine", "none", "--strict"], "error: --strict has no effect with --method "
                           "factorization --refine none"),
                          (["--refine", "none", "--reject-outliers", "4"], "--refine full, --refine poses; drop it")):
        code, _, err = run("calibrate-rig", rig_file, "-o", out, *extra)
        no_traceback(err)
        assert code == 2 and needle in err and not out.exists(), (extra, err)


def test_warnings_are_printed_in_the_command_lines_words(tmp_path):
    """A result's warnings state their advice as the API does (fix_aspect, start fx and fy); calibrate,
    calibrate-rig and show print them with the flags (the reviewer's case: a true fy/fx of 1.03)."""
    import dataclasses

    import numpy as np

    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize

    scene = random_rig_scene(2, 12, np.random.default_rng(3), skew=False, cols=9, rows=6, model="opencv5")
    p = scene.cameras[0].params.copy()
    p[1] = 1.03 * p[0]
    scene = dataclasses.replace(scene, cameras=[dataclasses.replace(scene.cameras[0], params=p), scene.cameras[1]])
    rig = rig_synthesize(scene, 0.1, np.random.default_rng(4))
    rig.cameras["cam0"].save(tmp_path / "cam0.json")
    rig.save(tmp_path / "rig_obs.json")
    code, stdout, err = run("calibrate", tmp_path / "cam0.json", "-o", tmp_path / "c.json", "--fix-aspect")
    assert code == 0, err
    line = next(w for w in stdout.splitlines() if "contradict the fixed aspect ratio" in w)
    assert "(--fix-aspect)" in line and "drop --fix-aspect, or give the pixels' ratio (--start fx=...,fy=...)" in line
    assert "fix_aspect" not in stdout and "start fx and fy" not in stdout
    code, shown, err = run("show", tmp_path / "c.json")
    assert code == 0 and line in shown, err
    assert "fix_aspect" in json.loads((tmp_path / "c.json").read_text())["warnings"][-1]  # (the file: the API's)
    code, stdout, err = run("calibrate-rig", tmp_path / "rig_obs.json", "-o", tmp_path / "r.json", "--fix-aspect",
                            "--no-skew")
    assert code == 0, err
    assert "camera 'cam0': the views contradict the fixed aspect ratio" in stdout and "fix_aspect" not in stdout
    assert "drop --fix-aspect (it holds every camera's ratio on the command line)" in stdout


def test_outlier_rejection_that_removes_nothing_says_so(tmp_path):
    """r7-doccmds: --reject-outliers K with no point beyond K sigma0 printed nothing at all about it."""
    import glob

    from conftest import DATA

    imgs = sorted(glob.glob(str(DATA / "opencv_stereo_chessboard" / "left0*.jpg")))
    out = tmp_path / "c.json"
    code, stdout, err = run("calibrate", *imgs, "--target", "chessboard:9x6:30mm", "-o", out, "--reject-outliers", "8",
                            "--distortion", "k1,k2,p1,p2")
    assert code == 0, err
    assert json.loads(out.read_text())["removed_points"] == []
    assert "outlier rejection at 8 sigma0: no point above it, none removed" in stdout
