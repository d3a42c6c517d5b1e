"""Rigs with wide-angle cameras (solvers/rig.py, per-camera start) and 3-D measurement through them."""

from __future__ import annotations

import numpy as np
import pytest

import planecal
from planecal.geometry.pose import Pose
from planecal.geometry.rotation import R_from_rotvec, rotvec_from_R
from planecal.models import Camera
from planecal.sim.scene import inside_image, planar_grid, random_views_fov, synthesize, wide_camera

from conftest import confirm_equal

BOARD = planar_grid(9, 6, 40.0)
PIN = Camera("opencv5", [800.0, 802.0, 640.0, 480.0, 0.0, -0.1, 0.02, 0.0, 0.0, 0.0], (1280, 960))
#: pin_from_fish: 100 mm to the side, turned 20 degrees
REL = Pose(R_from_rotvec([0.0, np.radians(20.0), 0.05]), np.array([-100.0, 2.0, 5.0]))


def _mixed_rig(sigma, seed=4, n=25):
    fish = wide_camera("kb4", 180.0)
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < n:  # boards both cameras see completely
        p = random_views_fov(rng, 1, PIN, BOARD, fov_deg=60.0, distance=(400.0, 900.0))[0]
        if inside_image(fish.project((REL.inverse() @ p).apply(BOARD)), fish.image_size).all():
            poses.append(p)
    obs = {"fish": synthesize(fish, [REL.inverse() @ p for p in poses], BOARD, sigma, rng),
           "pin": synthesize(PIN, poses, BOARD, sigma, rng)}
    return fish, obs


def test_mixed_rig_noise_free_is_exact():
    fish, obs = _mixed_rig(0.0)
    rig = planecal.calibrate_rig(obs, model={"fish": "kb4", "pin": "opencv5"}, skew=False)
    assert rig.init["method"].startswith("per-camera")
    est = rig.relative_pose("pin", "fish")
    confirm_equal(est.R, REL.R, atol=1e-10, what="R pin_from_fish")
    confirm_equal(est.t, REL.t, atol=1e-8, what="t pin_from_fish (mm)")
    confirm_equal(rig.cameras["fish"].camera.params, fish.params, rtol=1e-8, atol=1e-8, what="fisheye")
    confirm_equal(rig.cameras["pin"].camera.params, PIN.params, rtol=1e-8, atol=1e-8, what="pinhole")


def test_mixed_rig_relative_pose_to_noise():
    """With 0.3 px noise the relative pose is within 4 of its standard deviations of the truth."""
    _, obs = _mixed_rig(0.3, seed=9)
    rig = planecal.calibrate_rig(obs, model={"fish": "kb4", "pin": "opencv5"}, skew=False)
    est = rig.cam_from_ref["pin"]
    s = rig.std["pin"]
    dr = np.degrees(rotvec_from_R(est.R @ REL.R.T))
    assert np.all(np.abs(dr) < 4 * np.asarray(s["rotvec_deg"]) + 1e-9), (dr, s["rotvec_deg"])
    assert np.all(np.abs(est.t - REL.t) < 4 * np.asarray(s["t"])), (est.t - REL.t, s["t"])
    assert 0.25 < rig.sigma0 < 0.35


def test_smz_method_with_a_wide_camera_uses_the_per_camera_start():
    _, obs = _mixed_rig(0.0, n=8)
    rig = planecal.calibrate_rig(obs, model={"fish": "kb4", "pin": "opencv5"}, skew=False, method="smz")
    confirm_equal(rig.relative_pose("pin", "fish").t, REL.t, atol=1e-8, what="t")


def test_measure_through_two_fisheye_cameras_beyond_90_degrees():
    """Two 195-degree cameras back to back-ish: points seen beside and behind their image planes."""
    a = wide_camera("ds", 195.0)
    b = wide_camera("eucm", 195.0)
    b_from_a = Pose(R_from_rotvec([0.0, np.radians(100.0), 0.0]), np.array([-200.0, 0.0, 0.0]))
    rng = np.random.default_rng(1)
    X = rng.uniform(-1500, 1500, (1000, 3))
    cams = [planecal.models.PosedCamera(a, Pose.identity()), planecal.models.PosedCamera(b, b_from_a)]
    seen = a.lens.valid(a.params, X) & b.lens.valid(b.params, b_from_a.apply(X))
    for c in cams:  # and inside both images (a camera sees nothing outside its image)
        uv = c.project_world(X)
        seen &= np.all((uv >= -0.5) & (uv <= np.asarray(c.camera.image_size) - 0.5), axis=1)
    ang = np.degrees(np.arccos(X[:, 2] / np.linalg.norm(X, axis=1)))
    X, ang = X[seen], ang[seen]
    assert (ang > 90).sum() > 20
    pix = [cams[0].project_world(X), cams[1].project_world(X)]
    m = planecal.measure(cams, pix)
    # every point is measured but those seen under less than min_angle_deg (nearly on the baseline)
    assert m.valid.mean() > 0.9
    assert all("triangulation angle" in r for r, v in zip(m.reason, m.valid) if not v)
    assert (ang[m.valid] > 90).sum() > 20
    confirm_equal(m.points[m.valid], X[m.valid], atol=1e-7, what="triangulated points (mm)")


@pytest.mark.parametrize("model", ["ds", "eucm", "omni"])
def test_all_wide_models_in_a_rig(model):
    fish = wide_camera(model, 190.0)
    rng = np.random.default_rng(2)
    poses_a = random_views_fov(rng, 12, fish, BOARD, fov_deg=150.0)
    b_from_a = Pose(R_from_rotvec([0.02, -0.03, 0.01]), np.array([-120.0, 0.0, 0.0]))
    obs = {"a": synthesize(fish, poses_a, BOARD, 0.0, None),
           "b": synthesize(fish, [b_from_a @ p for p in poses_a], BOARD, 0.0, None)}
    rig = planecal.calibrate_rig(obs, model=model, skew=False)
    confirm_equal(rig.relative_pose("b", "a").t, b_from_a.t, atol=1e-7, what=f"{model} rig t")
