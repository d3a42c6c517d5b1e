"""Scene synthesis and Cramer-Rao bounds with the wide-angle models (sim/scene.py, sim/crlb.py)."""

from __future__ import annotations

import numpy as np
import pytest

import planecal
from planecal.sim.crlb import crlb
from planecal.sim.scene import planar_grid, random_views_fov, synthesize, wide_camera

from conftest import confirm_equal

BOARD = planar_grid(9, 6, 40.0)


@pytest.mark.parametrize("model", ["kb4", "ds", "eucm", "omni"])
@pytest.mark.parametrize("fov", [120.0, 195.0])
def test_wide_camera_sees_its_field_of_view_to_the_image_sides(model, fov):
    cam = wide_camera(model, fov, (1280, 960))
    th = np.radians(fov / 2)
    u = cam.project([np.sin(th), 0.0, np.cos(th)])[0]
    assert u == pytest.approx(cam.params[2] + 640.0, abs=1e-9)
    assert cam.params[1] == pytest.approx(1.002 * cam.params[0])


def test_random_views_fov_fill_the_field_up_to_its_border():
    cam = wide_camera("kb4", 195.0)
    poses = random_views_fov(np.random.default_rng(1), 60, cam, BOARD, fov_deg=195.0)
    X = np.stack([p.apply(BOARD) for p in poses])
    ang = np.degrees(np.arccos(X[..., 2] / np.linalg.norm(X, axis=-1)))
    assert ang.max() <= 97.5 and ang.max() > 90.0 and ang.min() < 20.0
    obs = synthesize(cam, poses, BOARD, 0.0, None)
    assert all(len(v) == len(BOARD) for v in obs.views)  # every point inside the image
    again = random_views_fov(np.random.default_rng(1), 60, cam, BOARD, fov_deg=195.0)
    confirm_equal(again[7].t, poses[7].t, atol=0, what="seeded")


def test_random_views_fov_says_when_the_board_cannot_be_seen():
    cam = wide_camera("kb4", 120.0)
    with pytest.raises(planecal.InputError, match="random_views_fov: only 0 of 3 views"):
        random_views_fov(np.random.default_rng(0), 3, cam, planar_grid(9, 6, 400.0), fov_deg=120.0,
                         distance=(100.0, 120.0), max_attempts=50)


@pytest.mark.parametrize("model", ["kb4", "ds", "eucm"])
def test_crlb_agrees_with_the_estimators_covariance(model):
    """At 0.3 px the bound and the sigma0-scaled covariance of the estimate agree to a few percent."""
    cam = wide_camera(model, 180.0)
    rng = np.random.default_rng(12)
    poses = random_views_fov(rng, 20, cam, BOARD, fov_deg=180.0)
    obs = synthesize(cam, poses, BOARD, 0.3, rng)
    res = planecal.calibrate(obs, model=model, initial_camera=cam)
    names = ("fx", "fy", "cx", "cy") + cam.lens.default_terms
    bound = crlb(cam, poses, BOARD, 0.3, free=names)
    assert bound.rank_ok and bound.free_names == list(names)
    est = np.array([res.std[n] / res.sigma0 * 0.3 for n in names])
    confirm_equal(est, [bound.std[n] for n in names], rtol=0.1, what=f"{model} std vs CRLB")
