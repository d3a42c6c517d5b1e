"""Known rig intrinsics that do not fit their views (planecal.solvers.known_intrinsics.check_intrinsics_fit,
check_pnp_fit): refused before the bundle, naming the camera; the right and moderately wrong ones calibrate."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import InputError, calibrate_rig
from planecal.models import Camera
from planecal.sim.rig_scene import random_rig_scene, synthesize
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
