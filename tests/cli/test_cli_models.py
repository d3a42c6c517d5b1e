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


def test_the_rig_neither_offers_nor_takes_auto(tmp_path, zhang_obs):
    """calibrate-rig --help offered --distortion auto (shared with calibrate), which the rig refused
    as 'unknown distortion term(s) auto'."""
    from .conftest import refused

    code, text, _ = run("calibrate-rig", "--help")
    assert code == 0 and "'auto'" not in " ".join(text.split())
    assert "'auto'" in " ".join(run("calibrate", "--help")[1].split())
    for flag, what in (("--distortion", "terms"), ("--model", "model")):
        err = refused("calibrate-rig", "--camera", f"a={DATA}/opencv_stereo_chessboard/left0[1-3].jpg", "--camera",
                      f"b={DATA}/opencv_stereo_chessboard/right0[1-3].jpg", "--target", "chessboard:9x6:30mm",
                      flag, "auto", "-o", tmp_path / "r.json",
                      needles=(f"error: {flag} auto is for a single camera (calibrate chooses its {what} from held-out "
                               f"views); a rig needs the {what} named",
                               f"calibrate each camera alone with {flag} auto"))
        assert "detecting" not in err and "unknown" not in err and len(err.strip().splitlines()) == 2
    assert not (tmp_path / "r.json").exists()


def test_api_words_in_auto_messages_are_the_flags(tmp_path, zhang_obs):
    from .conftest import refused

    out = tmp_path / "c.json"
    refused("calibrate", zhang_obs, "--distortion", "auto", "--start", "k1=-0.2", "-o", out,
            needles=("itself; --start names k1",))
    err = refused("calibrate", zhang_obs, "--distortion", "auto", "--fix", "k1", "-o", out,
                  needles=("itself; --fix names k1",))
    assert "  " not in err
    refused("calibrate", zhang_obs, "--distortion", "auto", "--model", "kb4", "-o", out,
            needles=("hint: drop --model, or give --model opencv5, or name the distortion terms of --model kb4",))
    refused("calibrate", zhang_obs, "--distortion", "auto", "--model", "opencv8", "-o", out,  # (was opencv5 silently)
            needles=("k1,k2,p1,p2,k3 of the opencv5 model; --model opencv8 cannot go with it",))


def test_api_to_cli_spacing():
    from planecal.cli.main import api_to_cli

    assert api_to_cli("fix= names k1; max_iterations=500, start=") == "--fix names k1; --max-iterations 500, --start"
    assert api_to_cli("(fix=)") == "(--fix)" and api_to_cli('init="zhang"') == "--init zhang"
