"""Every registered perspective model and term list is usable from the command line (the registry decides)."""

from __future__ import annotations

import json

import pytest

from conftest import DATA, no_traceback
from conftest import run_cli as run

STEREO = DATA / "opencv_stereo_chessboard"


@pytest.mark.parametrize(
    "args, model, free",
    [
        (("--distortion", "k1p"), "radial_correction", ["k1p"]),
        (("--model", "radial_correction"), "radial_correction", ["k1p"]),
        (("--model", "photogrammetric"), "photogrammetric", ["K1", "K2", "P1", "P2"]),
        (("--distortion", "K1,K2"), "photogrammetric", ["K1", "K2"]),
        (("--model", "opencv8", "--distortion", "k1,k2,k4"), "opencv8", ["k1", "k2", "k4"]),
        (("--distortion", "none"), "pinhole", []),
    ],
)
def test_calibrate_with_any_registered_model(tmp_path, zhang_obs, args, model, free):
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", zhang_obs, "-o", out, "-q", *args)
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["camera"]["model"] == model
    assert d["free_parameters"] == ["fx", "fy", "cx", "cy"] + free
    # Zhang's data: 0.33-0.34 px with any distortion model, 1.12 px without one
    assert d["rms"] < (1.2 if model == "pinhole" else 0.5)
    assert ("dist" in d) == (model in ("pinhole", "opencv8"))  # no hidden conversion on save


def test_terms_of_another_model_are_refused(tmp_path, zhang_obs):
    out = tmp_path / "c.json"
    code, _, err = run("calibrate", zhang_obs, "-o", out, "--model", "photogrammetric", "--distortion", "k1,k2")
    assert code == 2 and "model 'photogrammetric' has no term(s) k1, k2" in err and "K1, K2, P1, P2" in err
    no_traceback(err)
    assert not out.exists()


def test_export_of_a_correction_model_reports_the_refit(tmp_path, zhang_obs):
    cam = tmp_path / "c.json"
    assert run("calibrate", zhang_obs, "-o", cam, "-q", "--model", "photogrammetric")[0] == 0
    code, _, err = run("export", cam, "--format", "opencv", "-o", tmp_path / "c.yml")
    assert code == 0, err
    assert "note: model photogrammetric re-fitted as opencv opencv5 (fit RMS" in err


def test_rig_with_k1p(tmp_path):
    out = tmp_path / "rig.json"
    code, _, err = run("calibrate-rig", "--camera", f"left={STEREO}/left0[1-6].jpg", "--camera",
                       f"right={STEREO}/right0[1-6].jpg", "--target", "chessboard:9x6:30mm",
                       "--distortion", "k1p", "-o", out, "-q")
    assert code == 0, err
    d = json.loads(out.read_text())
    assert {c["camera"]["model"] for c in d["cameras"].values()} == {"radial_correction"}
