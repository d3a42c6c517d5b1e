"""Known rig intrinsics that do not fit their views (planecal.solvers.known_intrinsics.check_intrinsics_fit,
check_pnp_fit): refused before the bundle, naming the camera; the right and moderately wrong ones calibrate."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import InputError, calibrate_rig
from planecal.geometry import Pose, R_from_rotvec, rotation_angle
from planecal.models import Camera
from planecal.observations import Observations, View
from planecal.sim.rig_scene import random_rig_scene, synthesize
from planecal.sim.scene import inside_image, planar_grid, random_views_fov, wide_camera
from planecal.solvers.known_intrinsics import FOCAL_FIT_FACTOR, PNP_RMS_LIMIT, implied_focal


def _rig(seed: int, model: str = "opencv5", noise: float = 0.3):
    rng = np.random.default_rng(seed)
    sc = random_rig_scene(2, 6, rng, skew=False, model=model)
    return sc, synthesize(sc, noise, rng)


def _scaled(cam: Camera, factor: float) -> Camera:
    p = cam.params.copy()
    p[:2] *= factor
    return Camera(cam.model, p, cam.image_size)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_implied_focal_length_measures_the_factor(seed):
    sc, ro = _rig(seed)
    cam, obs = sc.cameras[0], ro.cameras[sc.names[0]]
    for factor in (1.0, 0.8, 1.2, 2.0, 0.5, 100.0):
        ratio = _scaled(cam, factor).K[0, 0] / implied_focal(_scaled(cam, factor), obs)
        # the noise of a few views: within 30 % of the factor (72 sets: the right ones within 0.75-1.12)
        assert abs(np.log(ratio / factor)) < np.log(1.3), (factor, ratio)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("factor", [1.0, 0.8, 1.2])
def test_the_right_and_moderately_wrong_intrinsics_calibrate(seed, factor):
    sc, ro = _rig(seed)
    n = sc.names[0]
    res = calibrate_rig(ro, intrinsics={n: _scaled(sc.cameras[0], factor)})
    assert res.converged and res.fixed_intrinsics == [n]


@pytest.mark.parametrize("model", ["pinhole", "opencv5"])
@pytest.mark.parametrize("factor", [100.0, 0.01])
def test_far_off_intrinsics_are_refused_naming_the_camera(model, factor):
    """(were: "the bundle adjustment's normal equations are singular", which blames the views)"""
    sc, ro = _rig(3, model)
    n = sc.names[0]
    with pytest.raises(InputError) as e:
        calibrate_rig(ro, intrinsics={n: _scaled(sc.cameras[0], factor)})
    msg = e.value.message
    assert msg.startswith(f"the given intrinsics of camera {n!r} (Camera) do not fit its views") and "\n" not in msg
    assert f"more than {FOCAL_FIT_FACTOR:g}x off" in msg or f"more than {PNP_RMS_LIMIT:g} px" in msg
    assert "leave the camera out of intrinsics=" in e.value.hint


def test_fx_times_a_hundredth_with_distortion_that_the_focal_test_misses_is_caught_by_the_pnp_fit():
    """The first opencv5 set of benchmarks/bench_known_intrinsics_fit.py's sweep where fx x 0.01 implies a
    focal length less than 3x off (3 of 36 do: 0.34-0.54x; PnP leaves 89-119 px)."""
    found = None
    for k in range(37, 73):  # the opencv5 half of the sweep
        rng = np.random.default_rng(1000 + k)
        frames = (3, 5, 8)[(k - 37) // 12]
        tilt = (10.0, 25.0, 45.0)[((k - 37) // 4) % 3]
        noise = (0.2, 1.0)[((k - 37) // 2) % 2]
        sc = random_rig_scene(2, frames, rng, skew=False, model="opencv5", max_tilt_deg=tilt)
        ro = synthesize(sc, noise, rng)
        cam = _scaled(sc.cameras[0], 0.01)
        if cam.K[0, 0] / implied_focal(cam, ro.cameras[sc.names[0]]) > 1.0 / FOCAL_FIT_FACTOR:
            found = (sc, ro, cam)
            break
    assert found is not None, "no set of the sweep escapes the focal test any more: drop this test"
    sc, ro, cam = found
    with pytest.raises(InputError, match=f"more than {PNP_RMS_LIMIT:g} px"):
        calibrate_rig(ro, intrinsics={sc.names[0]: cam})


def _fisheye_pair_190(seed: int = 4, n: int = 16, noise: float = 0.2):
    """A true 190-degree kb4 stereo pair and its views, boards reaching behind the image plane."""
    c0 = wide_camera("kb4", 190.0, (1280, 960))
    p1 = c0.params.copy()
    p1[2] += 5.0
    c1 = Camera("kb4", p1, c0.image_size)
    rel = Pose(R_from_rotvec(np.radians([1.0, -2.0, 0.5])), np.array([-100.0, 2.0, 1.0]))  # right_from_left
    board = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(seed)
    poses = random_views_fov(rng, n, c0, board, fov_deg=190.0, distance=(250.0, 500.0), min_visible=0.5)
    cams, behind = {"left": [], "right": []}, 0
    for i, p in enumerate(poses):
        for name, cam, pose in (("left", c0, p), ("right", c1, rel @ p)):
            X = pose.apply(board)
            uv = cam.project(X) + rng.normal(0.0, noise, (len(board), 2))
            ok = inside_image(uv, cam.image_size)
            behind += int((X[ok, 2] < 0).sum()) if name == "left" else 0
            if ok.sum() >= 10:
                cams[name].append(View(f"f{i:02d}", board[ok], uv[ok]))
    obs = {k: Observations(c0.image_size, v, units="mm") for k, v in cams.items()}
    return c0, c1, rel, obs, behind


@pytest.mark.parametrize("refine", [False, True])
def test_known_fisheye_intrinsics_beyond_90_degrees_calibrate(refine):
    """(were: "frame(s) ...: no view determines the board's pose (too few or nearly collinear points)",
    for views of 41-54 points with some of them beyond 90 degrees from the optical axis)"""
    c0, c1, rel, obs, behind = _fisheye_pair_190()
    assert behind >= 30
    res = calibrate_rig(obs, intrinsics={"left": c0, "right": c1}, refine_intrinsics=refine)
    assert res.converged and len(res.frames) == 16
    est = res.relative_pose("right", "left")
    assert np.degrees(rotation_angle(est.R, rel.R)) < 0.05
    assert np.linalg.norm(est.t - rel.t) < 0.5
    assert res.rms < 0.3


def test_the_implied_focal_length_of_a_fisheye_takes_rays_behind_the_image_plane():
    """x/z of a ray with z < 0 is where its line meets the image plane, as the board's homography says."""
    c0, _, _, obs, behind = _fisheye_pair_190(noise=0.0)
    assert behind >= 30
    assert abs(implied_focal(c0, obs["left"]) / c0.K[0, 0] - 1.0) < 1e-9
