"""calibrate(model="auto"): held-out-view choice between the perspective and wide-angle families."""

from __future__ import annotations

import numpy as np
import pytest

import planecal
from planecal import InputError
from planecal.models import Camera
from planecal.sim.scene import planar_grid, random_views, random_views_fov, synthesize, wide_camera
from planecal.solvers.model_choice import candidate_models, held_out_rms

BOARD = planar_grid(9, 6, 40.0)


def test_candidates_are_both_families():
    c = candidate_models()
    assert c[0] == "opencv5" and set(c[1:]) == {"kb4", "ds", "eucm", "omni"}


def test_a_fisheye_lens_gets_a_wide_angle_model():
    cam = wide_camera("kb4", 180.0)
    rng = np.random.default_rng(1)
    obs = synthesize(cam, random_views_fov(rng, 15, cam, BOARD, fov_deg=180.0), BOARD, 0.3, rng)
    res = planecal.calibrate(obs, model="auto")
    sel = res.init["model_selection"]
    assert res.camera.lens.family == "wide" and res.camera.model == sel["chosen"]
    assert sel["held_out_views"] == ["img03", "img08", "img13"]
    rows = {r["model"]: r for r in sel["candidates"]}
    assert set(rows) == set(candidate_models())
    best = min(r["held_out_rms"] for r in rows.values() if "held_out_rms" in r)
    assert rows[sel["chosen"]]["held_out_rms"] <= 1.01 * best
    assert best < 0.5  # noise 0.3 px per coordinate: about 0.42 px per point
    persp = rows["opencv5"]
    assert "error" in persp or persp["held_out_rms"] > 2 * best
    assert "lowest held-out RMS" in sel["reason"] and res.options["model_selection"] == "auto"
    assert len(res.view_names) == 15  # the chosen model is calibrated on all views


def test_a_pinhole_lens_with_decentring_keeps_its_model():
    """opencv5 ties with the best (Mei's omni has opencv5's terms but k3, and its xi acts as barrel
    distortion over a narrow field: a tie, either is right)."""
    cam = Camera("opencv5", [900.0, 902.0, 640.0, 480.0, 0.0, -0.25, 0.08, 1.5e-3, -1e-3, 0.0], (1280, 960))
    rng = np.random.default_rng(2)
    poses = random_views(rng, 12, cam, BOARD, distance=(600.0, 900.0), tilt_deg=(15.0, 45.0))
    obs = synthesize(cam, poses, BOARD, 0.2, rng)
    res = planecal.calibrate(obs, model="auto")
    rows = {r["model"]: r for r in res.init["model_selection"]["candidates"] if "held_out_rms" in r}
    best = min(r["held_out_rms"] for r in rows.values())
    assert rows["opencv5"]["held_out_rms"] <= 1.01 * best
    assert rows["kb4"]["held_out_rms"] > 1.02 * best  # no decentring in Kannala-Brandt
    assert res.camera.model in ("opencv5", "omni")


def test_held_out_rms_of_the_true_camera_is_the_noise():
    cam = wide_camera("eucm", 195.0)
    rng = np.random.default_rng(3)
    obs = synthesize(cam, random_views_fov(rng, 6, cam, BOARD, fov_deg=195.0), BOARD, 0.5, rng)
    rms, per_view = held_out_rms(cam, obs)
    assert 0.5 < rms < 0.8 and per_view.shape == (6,)  # sqrt(2) 0.5 px, less the 6 pose dof


def test_auto_refuses_options_of_one_model_and_too_few_views():
    cam = wide_camera("kb4", 180.0)
    rng = np.random.default_rng(4)
    obs = synthesize(cam, random_views_fov(rng, 3, cam, BOARD, fov_deg=180.0), BOARD, 0.0, None)
    with pytest.raises(InputError, match="distortion= cannot go with it"):
        planecal.calibrate(obs, model="auto", distortion="k1,k2")
    with pytest.raises(InputError, match="start= cannot go with it"):
        planecal.calibrate(obs, model="auto", start={"xi": 0.5})
    with pytest.raises(InputError, match="holds out 1 of the 3 views"):
        planecal.calibrate(obs, model="auto")
