"""Classic nonlinear calibration from planes at known positions (docs/methods/baselines.md §B5): exact on
noise-free distorted data from the M-matrix start, consistent standard deviations, other
distortion models, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from test_mmatrix import weima_scene

from planecal import CalibrationResult, InputError
from planecal.geometry import rotation_angle
from planecal.models import get_model
from planecal.observations import Observations, View
from planecal.solvers.classic import classic

from conftest import confirm_equal


def test_classic_recovers_the_weima_left_camera_exactly():
    obs, tr = weima_scene((360, 710))
    res = classic(obs)
    confirm_equal(res.camera.params, tr["params"], rtol=1e-11, atol=1e-22, what="fx fy u0 v0 skew k1'")
    assert rotation_angle(res.cam_from_world.R, tr["pose"].R) < 1e-13
    confirm_equal(res.cam_from_world.t, tr["pose"].t, atol=1e-9, what="T (mm)")
    assert res.rms < 1e-10 and res.method == "classic" and res.camera.model == "radial_correction"
    assert res.init["method"] == "mmatrix" and res.init["params"][5] == 0.0
    for pose, v in zip(res.poses, obs.views):
        confirm_equal(pose.R, (tr["pose"] @ v.world_from_board).R, atol=1e-12, what="view pose")


def test_classic_with_noise_std_and_file_round_trip(rng, tmp_path):
    obs, tr = weima_scene((360, 500, 710), noise=0.05, rng=rng)
    res = classic(obs)
    names = res.camera.param_names
    err = res.camera.params - tr["params"]
    std = np.array([res.std[n] for n in names])
    free = [0, 1, 2, 3, 5]
    assert np.all(np.abs(err[free]) < 4 * std[free]), (err, std)
    assert res.sigma0 == pytest.approx(0.05, rel=0.1)
    assert np.all(res.pose_std > 0)
    back = CalibrationResult.from_dict(res.to_dict())
    confirm_equal(back.camera.params, res.camera.params, atol=0, what="JSON round trip")
    confirm_equal(back.cam_from_world.t, res.cam_from_world.t, atol=0, what="cam_from_world round trip")
    res.save(tmp_path / "classic.json")


def test_classic_with_an_opencv_model():
    # data from a forward (OpenCV) model: the classic calibration with that model is exact
    obs0, tr = weima_scene((360, 600, 710), k1p=0.0)
    m = get_model("opencv5")
    p = m.default_params(*tr["params"][:4])
    p[5:7] = (-0.25, 0.1)
    views = [View(v.name, v.object_points, m.project(p, tr["pose"].apply(v.world_points)),
                  world_from_board=v.world_from_board) for v in obs0.views]
    obs = Observations(obs0.image_size, views)
    res = classic(obs, distortion="k1,k2")
    confirm_equal(res.camera.params, p, rtol=1e-9, atol=1e-11, what="opencv5 k1, k2")
    assert res.camera.model == "opencv5"


def test_bad_input():
    obs, _ = weima_scene((400, 650))
    bare = Observations(obs.image_size, [View(v.name, v.object_points, v.image_points) for v in obs.views])
    with pytest.raises(InputError, match="unknown plane transforms"):
        classic(bare)
    with pytest.raises(InputError, match="non-coplanar"):
        classic(obs.subset([0]))
    with pytest.raises(InputError, match="has no term"):
        classic(obs, distortion="k1p", model="opencv5")
