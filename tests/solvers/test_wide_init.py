"""The wide-angle initialisation (solvers/wide_init.py) and single-camera calibration with the
wide-angle models, against synthetic ground truth (docs/methods/wide_angle.md)."""

from __future__ import annotations

import numpy as np
import pytest

import planecal
from planecal import DegenerateGeometryError, InputError
from planecal.geometry.pose import Pose
from planecal.models import Camera
from planecal.sim.crlb import crlb
from planecal.sim.scene import planar_grid, random_views_fov, synthesize, wide_camera
from planecal.solvers.wide_init import initialize_wide, poses_from_rays, radial_alignment_residual

from conftest import confirm_equal

BOARD = planar_grid(9, 6, 40.0)


def _scene(model, fov, seed, n=20, **kw):
    cam = wide_camera(model, fov)
    rng = np.random.default_rng(seed)
    return cam, random_views_fov(rng, n, cam, BOARD, fov_deg=fov, **kw), rng


@pytest.mark.parametrize("fov", [120.0, 180.0, 195.0])
@pytest.mark.parametrize("model", ["kb4", "ds", "eucm", "omni"])
def test_noise_free_data_are_recovered(model, fov):
    cam, poses, _ = _scene(model, fov, seed=int(fov) + len(model))
    obs = synthesize(cam, poses, BOARD, 0.0, None)
    res = planecal.calibrate(obs, model=model)
    assert res.init["method"].startswith("wide-angle")
    confirm_equal(res.camera.params, cam.params, rtol=1e-8, atol=1e-8, what=f"{model} {fov:g} deg")
    assert res.rms < 1e-8
    for est, true in zip(res.poses, poses):
        confirm_equal(est.t, true.t, atol=1e-6, what="board position (mm)")


def test_boards_at_the_border_of_a_180_degree_lens():
    """Every board centred 70-88 degrees off the axis (and two near it): seen edge-on by the image plane."""
    cam = wide_camera("kb4", 180.0)
    rng = np.random.default_rng(3)
    poses = []
    while len(poses) < 12:
        p = random_views_fov(rng, 1, cam, BOARD, fov_deg=180.0, tilt_deg=(0.0, 40.0))[0]
        ang = np.degrees(np.arccos(p.t[2] / np.linalg.norm(p.t)))
        if 70.0 <= ang <= 88.0:
            poses.append(p)
    poses += random_views_fov(rng, 2, cam, BOARD, fov_deg=40.0)
    X = np.concatenate([p.apply(BOARD) for p in poses])
    assert np.degrees(np.arccos(X[:, 2] / np.linalg.norm(X, axis=1))).max() > 88.0
    obs = synthesize(cam, poses, BOARD, 0.0, None)
    res = planecal.calibrate(obs, model="kb4")
    confirm_equal(res.camera.params, cam.params, rtol=1e-8, atol=1e-8, what="kb4 from border views")


def test_initial_values_are_close_and_need_no_guess():
    cam, poses, rng = _scene("eucm", 195.0, seed=11)
    obs = synthesize(cam, poses, BOARD, 0.3, rng)
    obj, img, mask, _ = obs.padded(with_index=False)
    wi = initialize_wide(cam.lens, obj, img, mask, cam.image_size)
    confirm_equal(wi.params[2:4], cam.params[2:4], atol=5.0, what="principal point from the centre search")
    assert abs(wi.params[0] / cam.params[0] - 1) < 0.05
    assert wi.record["initial_rms_px"] < 2.0
    assert wi.record["generic_model"]["model"] == "kb4"


def test_poses_from_rays_include_boards_behind_the_image_plane():
    rng = np.random.default_rng(5)
    poses = []
    for ang in (0.0, 30.0, 60.0, 85.0, 95.0, 100.0, 120.0, 150.0):  # board centre's angle off the axis
        a = np.radians(ang)
        centre = 400.0 * np.array([np.sin(a), 0.0, np.cos(a)])
        n = -centre / 400.0 + 0.4 * rng.normal(size=3)  # the board faces the camera, tilted
        n /= np.linalg.norm(n)
        x = np.cross(n, rng.normal(size=3))
        x /= np.linalg.norm(x)
        poses.append(Pose(np.stack([x, np.cross(n, x), n], 1), centre))
    X = np.stack([p.apply(BOARD) for p in poses])
    assert (X[..., 2] < 0).all(-1).sum() >= 2  # whole boards behind the image plane
    rays = X / np.linalg.norm(X, axis=-1, keepdims=True)
    R, t = poses_from_rays(rays, np.broadcast_to(BOARD, X.shape), np.ones(X.shape[:2], bool))
    for k, p in enumerate(poses):
        confirm_equal(R[k], p.R, atol=1e-10, what="R")
        confirm_equal(t[k], p.t, atol=1e-7, what="t")


def test_radial_alignment_holds_only_at_the_distortion_centre():
    cam, poses, _ = _scene("ds", 180.0, seed=2)
    obs = synthesize(cam, poses, BOARD, 0.0, None)
    obj, img, mask, _ = obs.padded(with_index=False)
    c = cam.params[2:4]
    r = radial_alignment_residual(obj, img, mask, [c, c + [5.0, 0.0], c + [0.0, -5.0]], 800.0)
    assert r[0] < 1e-20 and r[1] > 1e6 * max(r[0], 1e-30) and r[2] > 1e6 * max(r[0], 1e-30)


def test_centre_search_finds_an_offset_principal_point():
    cam = wide_camera("kb4", 180.0, pp_offset=(-31.0, 22.0))
    poses = random_views_fov(np.random.default_rng(8), 15, cam, BOARD, fov_deg=180.0)
    obs = synthesize(cam, poses, BOARD, 0.0, None)
    obj, img, mask, _ = obs.padded(with_index=False)
    wi = initialize_wide(cam.lens, obj, img, mask, cam.image_size)
    confirm_equal(wi.record["centre"], cam.params[2:4], atol=0.05, what="distortion centre")


def test_start_values_are_kept_with_fix():
    """Mei's model with xi known (e.g. from the mirror's design): --start xi=1.3 --fix xi."""
    cam, poses, _ = _scene("omni", 180.0, seed=4)
    obs = synthesize(cam, poses, BOARD, 0.0, None)
    res = planecal.calibrate(obs, model="omni", start={"xi": 1.3}, fix=["xi"])
    assert res.camera.params[5] == 1.3 and "xi" not in res.free_names
    confirm_equal(res.camera.params, cam.params, rtol=1e-8, atol=1e-8, what="omni, xi fixed")


def test_start_outside_its_range_is_refused_before_any_work():
    cam, poses, _ = _scene("ds", 180.0, seed=4, n=5)
    obs = synthesize(cam, poses, BOARD, 0.0, None)
    with pytest.raises(InputError, match=r"start: model 'ds': xi = 1.5 is outside its range \[-1, 1\]"):
        planecal.calibrate(obs, model="ds", start={"xi": 1.5})
    with pytest.raises(InputError, match=r"camera model 'ds': xi = -1.2 is outside its range \[-1, 1\]"):
        Camera("ds", [300.0, 300.0, 640.0, 480.0, 0.0, -1.2, 0.6], cam.image_size)
    bad = Camera("ds", [300.0, 300.0, 640.0, 480.0, 0.0, -0.2, 0.6], cam.image_size)
    bad.params[5] = -1.2  # (a camera edited in place after its construction is checked again)
    with pytest.raises(InputError, match="initial_camera: model 'ds': xi = -1.2 is outside"):
        planecal.calibrate(obs, model="ds", initial_camera=bad)


def test_initial_camera_of_another_wide_model():
    cam, poses, _ = _scene("kb4", 180.0, seed=6)
    obs = synthesize(cam, poses, BOARD, 0.0, None)
    start = Camera("eucm", [420.0, 420.0, 640.0, 480.0, 0.0, 0.6, 1.0], cam.image_size)
    res = planecal.calibrate(obs, model="kb4", initial_camera=start)
    assert res.init["method"] == "given" and res.init["initial_camera_refit_rms_px"] < 50
    confirm_equal(res.camera.params, cam.params, rtol=1e-8, atol=1e-8, what="kb4 from an eucm start")


def test_fronto_parallel_views_alone_are_refused():
    cam = wide_camera("kb4", 180.0)
    poses = [Pose(np.eye(3) @ np.diag([1.0, -1.0, -1.0]) @ np.diag([1.0, -1.0, -1.0]), np.array([x, y, 500.0]))
             for x, y in [(-150, -100), (150, -100), (-150, 100), (150, 100), (0, 0)]]
    obs = synthesize(cam, poses, BOARD, 0.0, None)
    with pytest.raises(DegenerateGeometryError, match="radial profile|do not determine"):
        planecal.calibrate(obs, model="kb4")


# ---------------------------------------------------------------------- noise: the CRLB, no failures
@pytest.mark.parametrize("fov", [120.0, 180.0, 195.0])
@pytest.mark.parametrize("model", ["kb4", "ds", "eucm"])
def test_noisy_data_reach_the_optimum_within_the_bound(model, fov):
    """CI-sized version of benchmarks/bench_fisheye.py's Monte-Carlo part: two data sets each.

    The optimum is the least-squares optimum (no higher than LM started at the truth); where it is
    that one, each parameter lies within 5 Cramer-Rao standard deviations of the truth. It may be
    a lower one only for the double sphere, whose two parameter sets (xi < 0 and xi > 0)
    reproduce such lenses to 0.005-0.07 px, so that the noise may prefer the other one
    (docs/methods/wide_angle.md, "Two double-sphere solutions").
    """
    for seed in (100, 101):
        cam, poses, rng = _scene(model, fov, seed)
        obs = synthesize(cam, poses, BOARD, 0.3, rng)
        res = planecal.calibrate(obs, model=model)
        ref = planecal.calibrate(obs, model=model, initial_camera=cam)
        assert res.rms <= ref.rms * (1 + 1e-9), f"{model} {fov}: a worse optimum than from the truth"
        if res.rms < ref.rms * (1 - 1e-9):
            assert model == "ds"  # the other basin of the double sphere, a lower optimum
            continue
        names = ("fx", "fy", "cx", "cy") + cam.lens.default_terms
        bound = crlb(cam, poses, BOARD, 0.3, free=names)
        z = [(res.params[n] - cam.params[cam.lens.index(n)]) / bound.std[n] for n in names]
        assert np.max(np.abs(z)) < 5.0, f"{model} {fov}: errors {np.round(z, 1)} sigma"


def test_terms_not_estimated_keep_their_neutral_value():
    """kb4 with k1, k2 only (k3 = k4 = 0, as OpenCV's CALIB_FIX_K3 | CALIB_FIX_K4 from zero), and
    EUCM with beta fixed at 1: the unified camera model."""
    rng = np.random.default_rng(3)
    cam = wide_camera("kb4", 180.0, distortion=(0.02, -0.005, 0.0, 0.0))
    obs = synthesize(cam, random_views_fov(rng, 15, cam, BOARD, fov_deg=180.0), BOARD, 0.0, None)
    res = planecal.calibrate(obs, model="kb4", distortion="k1,k2")
    assert res.free_names == ["fx", "fy", "cx", "cy", "k1", "k2"] and res.camera.params[7:].tolist() == [0.0, 0.0]
    confirm_equal(res.camera.params, cam.params, rtol=1e-8, atol=1e-8, what="kb4 k1 k2")
    ucm = wide_camera("eucm", 180.0, distortion=(0.6, 1.0))
    obs = synthesize(ucm, random_views_fov(rng, 15, ucm, BOARD, fov_deg=180.0), BOARD, 0.0, None)
    res = planecal.calibrate(obs, model="eucm", distortion="alpha")
    assert res.camera.params[6] == 1.0 and "beta" not in res.free_names
    confirm_equal(res.camera.params, ucm.params, rtol=1e-8, atol=1e-8, what="unified camera model")
