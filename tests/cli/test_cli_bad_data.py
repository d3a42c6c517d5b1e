"""Issue 7 (hardening), data and solver cases run as the real command: bad or degenerate data
gets a clear message (or an honest result), never a confident wrong answer."""

from __future__ import annotations

import json

import pytest

from conftest import DATA, no_traceback
from conftest import run_cli as run

STEREO = DATA / "opencv_stereo_chessboard"
TARGET = "chessboard:9x6:30mm"


@pytest.fixture(scope="module")
def small_rig(tmp_path_factory):
    """A rig of 4 stereo pairs, and its observations file."""
    d = tmp_path_factory.mktemp("rig")
    code, _, err = run("calibrate-rig", "--camera", f"left={STEREO}/left0[1-4].jpg", "--camera",
                       f"right={STEREO}/right0[1-4].jpg", "--target", TARGET, "-o", d / "rig.json",
                       "--save-observations", d / "rig_obs.json", "-q")
    assert code == 0, err
    return d / "rig.json", d / "rig_obs.json"


def test_measure_with_the_same_camera_twice_measures_nothing(small_rig, tmp_path):
    rig, _ = small_rig
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1,
                               "points": [[[300, 200], [310, 210]], [[250, 200], [260, 210]]], "ids": [0, 1]}))
    out = tmp_path / "p.json"
    code, stdout, err = run("measure", "--camera", f"{rig}:left", "--camera", f"{rig}:left", pts, "-o", out)
    no_traceback(err)
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["valid"] == [False, False] and d["points"] == [None, None]
    assert all("triangulation angle" in r for r in d["reason"])
    assert "0/2 points measured" in stdout and "triangulation angle" in err


def test_rig_whose_cameras_disagree_on_the_board_is_refused(small_rig, tmp_path):
    _, obs = small_rig
    d = json.loads(obs.read_text())
    for v in d["cameras"]["right"]["views"]:
        v["object_points"] = [[2 * x, 2 * y, z] for x, y, z in v["object_points"]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    out = tmp_path / "r.json"
    code, _, err = run("calibrate-rig", bad, "-o", out)
    no_traceback(err)
    assert code == 2 and not out.exists()
    assert "board point id 1 has object coordinates" in err
    assert "camera 'left', view '1'" in err and "camera 'right', view '1'" in err
