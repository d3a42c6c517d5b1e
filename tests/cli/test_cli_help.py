"""The command line says what it does (issue 7, item 7): help texts, usage on errors, summaries,
hints that name the real flags, and the export refusals of item 2."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np
import pytest

from .conftest import refused
from conftest import run_cli as run

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def camera_json(zhang_obs):
    cam = zhang_obs.parent / "camera.json"
    code, _, err = run("calibrate", zhang_obs, "--distortion", "k1,k2", "-o", cam, "-q")
    assert code == 0, err
    return cam


@pytest.fixture(scope="module")
def rig_obs(tmp_path_factory):
    """A noise-free synthetic stereo rig (Ueshiba's set-up), board in mm."""
    from planecal.sim.rig_scene import synthesize, ueshiba_scene

    obs = synthesize(ueshiba_scene(n_cameras=2), 0.05, np.random.default_rng(3))
    d = obs.to_dict()
    for c in d["cameras"].values():
        c["units"] = "mm"
    f = tmp_path_factory.mktemp("rig") / "rigobs.json"
    f.write_text(json.dumps(d))
    return f


@pytest.fixture(scope="module")
def rig_json(rig_obs):
    out = rig_obs.parent / "rig.json"
    code, stdout, err = run("calibrate-rig", rig_obs, "-o", out)
    assert code == 0, err
    return out, stdout


bad = refused


# ----------------------------------------------------------------------------- help texts
def test_every_subcommand_has_a_description_in_the_top_level_help():
    code, out, _ = run("--help")
    assert code == 0
    from planecal.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name in sub.choices:
        m = re.search(rf"^\s+{re.escape(name)}(\s+\S.*|\n\s{{10,}}\S.*)$", out, re.M)
        assert m, f"{name} has no description in planecal --help:\n{out}"


def test_every_option_has_a_help_text_and_lists_its_choices():
    from planecal.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        assert p.description, f"planecal {name} has no description"
        for act in p._actions:
            if isinstance(act, argparse._HelpAction):
                continue
            what = f"planecal {name} {'/'.join(act.option_strings) or act.dest}"
            assert act.help and act.help.strip(), f"{what} has no help text"
            for c in act.choices or ():
                assert str(c) in act.help or act.metavar is None, f"{what}: choice {c} not explained"


def test_format_model_and_quiet_help():
    code, out, _ = run("export", "--help")
    assert code == 0
    for f in ("opencv", "json", "opencv-stereo", "kalibr"):
        assert f in out
    code, out, _ = run("calibrate", "--help")
    assert code == 0
    block = out[out.index("  --model"):]
    for m in ("pinhole", "opencv5", "photogrammetric"):
        assert m in block[:600], block[:600]
    assert re.search(r"-q, --quiet\s+\S", out)


def test_rig_skew_help_is_consistent():
    code, out, _ = run("calibrate-rig", "--help")
    assert code == 0
    flat = " ".join(out.split())
    assert "fixed at 0" not in flat.split("--no-skew")[0].split("--skew")[-1]
    assert re.search(r"--skew\s+estimate the skew \(default\)", flat), flat
    code, out, _ = run("calibrate", "--help")
    flat = " ".join(out.split())
    assert re.search(r"--no-skew\s+fix the skew at 0 \(default\)", flat), flat


def test_unknown_option_prints_the_subcommand_usage(tmp_path):
    code, _, err = run("calibrate", "x.json", "--bogus", "-o", "c.json", cwd=tmp_path)
    assert code == 2 and "usage: planecal calibrate" in err and "--bogus" in err
    code, _, err = run("export", "x.json", "--format", "json", "-o", "y.json", "--nope", cwd=tmp_path)
    assert code == 2 and "usage: planecal export" in err


# ----------------------------------------------------------------------------- summaries
def test_summary_lists_fixed_distortion_terms_and_skew(tmp_path, zhang_obs):
    code, out, err = run("calibrate", zhang_obs, "--distortion", "k1,k2,p1,p2,k3", "--fix", "k3", "-o",
                         tmp_path / "c.json")
    assert code == 0, err
    assert re.search(r"^\s+k3\s+0\s+\(fixed\)$", out, re.M), out
    assert re.search(r"^\s+skew\s+0\s+\(fixed\)$", out, re.M), out
    code, out, err = run("calibrate", zhang_obs, "--distortion", "k1,k2", "--fix-aspect", "-o", tmp_path / "d.json")
    assert code == 0, err
    fy = next(line for line in out.splitlines() if line.strip().startswith("fy"))
    assert "tied to fx" in fy and "(fixed)" not in fy, fy
    for term in ("p1", "p2", "k3"):  # in the model, not estimated: held at 0
        assert re.search(rf"^\s+{term}\s+0\s+\(fixed\)$", out, re.M), out


def test_rig_summary_baseline_has_unit_and_sigma(rig_json):
    _, stdout = rig_json
    line = next(ln for ln in stdout.splitlines() if "baseline" in ln)
    assert re.search(r"baseline [0-9.]+ ± [0-9.e-]+ mm", line), line


def test_smz_prints_its_intrinsics_and_can_refine_them(rig_obs, tmp_path):
    code, out, err = run("calibrate-rig", rig_obs, "--method", "smz", "-o", tmp_path / "smz.json")
    assert code == 0, err
    # held at their SMZ calibrations, with the covariance the poses' sigma include (f5-report: was "(fixed)")
    held = r"^\s+fx\s+[0-9.]+ ± [0-9.]+\s+\(held at the camera's own calibration, the start\)"
    assert re.search(held, out, re.M), out
    assert "--refine full" in out
    d = json.loads((tmp_path / "smz.json").read_text())
    assert d["options"]["refine"] == "poses"
    code, out, err = run("calibrate-rig", rig_obs, "--method", "smz", "--refine", "full", "-o",
                         tmp_path / "smz_full.json")
    assert code == 0, err
    d = json.loads((tmp_path / "smz_full.json").read_text())
    assert d["options"]["refine"] == "full"
    assert "fx" in next(iter(d["cameras"].values()))["free_parameters"]
    assert re.search(r"^\s+fx\s+[0-9.]+ ± ", out, re.M), out
    assert "(held at" not in out


def test_twoplane_hint_names_the_cli_flag(tmp_path, zhang_obs):
    err = bad("calibrate-twoplane", zhang_obs, "-o", tmp_path / "m.json", needles=("--planes A,B",))
    assert "planes=(" not in err


def test_kalibr_without_a_board_unit(rig_obs, tmp_path):
    d = json.loads(rig_obs.read_text())
    for c in d["cameras"].values():
        c.pop("units")
    f = tmp_path / "nounit.json"
    f.write_text(json.dumps(d))
    code, _, err = run("calibrate-rig", f, "-o", tmp_path / "rig.json", "-q")
    assert code == 0, err
    err = bad("export", tmp_path / "rig.json", "--format", "kalibr", "-o", tmp_path / "k.yaml",
              needles=("unit", "--units"))
    assert "None" not in err
    code, _, err = run("export", tmp_path / "rig.json", "--format", "kalibr", "--units", "mm", "-o",
                       tmp_path / "k.yaml", "--max-refit-rms", "1")
    assert code == 0, err
    bad("export", tmp_path / "rig.json", "--format", "colmap", "--units", "mm", "-o", tmp_path / "s.txt",
        needles=("--units has no effect with --format colmap", "kalibr, opencv-stereo"))


def test_quick_start_outputs_are_ignored_by_git():
    lines = (ROOT / ".gitignore").read_text().splitlines()
    for name in ("camera.json", "rig.json"):
        assert any(ln.strip().lstrip("/") == name for ln in lines), name


# ----------------------------------------------------------------------------- export refusals (item 2)
def test_export_refuses_files_that_are_not_camera_results(tmp_path, zhang_obs, rig_obs):
    err = bad("export", zhang_obs, "--format", "json", "-o", tmp_path / "x.json",
              needles=("observations", "planecal calibrate"))
    bad("export", zhang_obs, "--format", "kalibr", "-o", tmp_path / "x.yaml", needles=("observations",))
    bad("export", rig_obs, "--format", "json", "-o", tmp_path / "x.json", needles=("rig observations",))
    from planecal.observations import Observations
    from planecal.solvers.radial_invariants import estimate_radial_correction

    corr = estimate_radial_correction(Observations.load(zhang_obs))
    rc = corr.save(tmp_path / "rc.json")
    bad("export", rc, "--format", "kalibr", "-o", tmp_path / "x.yaml", needles=("radial correction",))
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "x.yaml").exists()
    assert "internal error" not in err


def test_stereo_export_refuses_a_repeated_or_unknown_camera(rig_json, tmp_path):
    f, _ = rig_json
    names = list(json.loads(f.read_text())["cameras"])
    bad("export", f, "--format", "opencv-stereo", "--cameras", f"{names[0]},{names[0]}", "-o", tmp_path / "s.yml",
        needles=("twice",))
    bad("export", f, "--format", "opencv-stereo", "--cameras", f"{names[0]},nope", "-o", tmp_path / "s.yml",
        needles=("nope",))
    bad("export", f, "--format", "kalibr", "--cameras", ",".join(names), "-o", tmp_path / "s.yml",
        needles=("--cameras", "opencv-stereo"))
    assert not (tmp_path / "s.yml").exists()


@pytest.mark.parametrize("edit, needle", [
    (lambda c: c["params"].__setitem__(0, float("nan")), "fx"),
    (lambda c: c["params"].__setitem__(1, 0.0), "fy"),
    (lambda c: c["params"].__setitem__(0, -800.0), "fx"),
    (lambda c: c.__setitem__("image_size", [0, 0]), "image size"),
    (lambda c: c.__setitem__("image_size", [-640, 480]), "image size"),
])
def test_export_refuses_an_invalid_camera(tmp_path, camera_json, edit, needle):
    d = json.loads(camera_json.read_text())
    edit(d["camera"])
    cam = tmp_path / "c.json"
    cam.write_text(json.dumps(d))
    for fmt in ("opencv", "json"):
        bad("export", cam, "--format", fmt, "-o", tmp_path / "x.out", needles=(needle,))
    assert not (tmp_path / "x.out").exists()


def test_an_intrinsics_file_can_be_exported(tmp_path, camera_json):
    intr = tmp_path / "intrinsics.json"
    code, _, err = run("export", camera_json, "--format", "json", "-o", intr)
    assert code == 0, err
    code, _, err = run("export", intr, "--format", "opencv", "-o", tmp_path / "c.yml")
    assert code == 0, err
    import cv2

    fs = cv2.FileStorage(str(tmp_path / "c.yml"), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    fs.release()
    assert np.allclose(K, json.loads(camera_json.read_text())["K"], rtol=0, atol=0)


def test_auto_help_states_the_candidates_and_the_rule():
    """Probe real #4: the help promised "the richest OpenCV terms the data determine"; it names the
    candidates (those the code tries, in its order) and the rule's thresholds."""
    from planecal.solvers.model_choice import DISTORTION_CANDIDATES, SIGNIFICANCE, TIE_TOLERANCE

    code, out, _ = run("calibrate", "--help")
    assert code == 0
    text = " ".join(out.split())
    names = [",".join(c) or "none" for c in DISTORTION_CANDIDATES]
    assert "'auto' (of " + ", ".join(names[:-1]) + " and " + names[-1] + " the one of most terms" in text
    assert f"more than {SIGNIFICANCE:g} sigma from zero and p1,p2 jointly" in text
    assert f"beyond {TIE_TOLERANCE:.0%} and {SIGNIFICANCE:g} sigma" in text.replace("1 %", "1%")
    assert "the richest OpenCV terms the data determine" not in text
    assert "keep the best determined (no parameter undetermined or on a bound)" in text
