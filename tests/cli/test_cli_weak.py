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
