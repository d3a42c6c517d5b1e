"""Results the report tests share: a synthetic camera, a synthetic rig and a two-plane model, each
calibrated once per module by the public API."""

from __future__ import annotations

import numpy as np
import pytest

import planecal
from planecal.models import Camera
from planecal.sim.scene import planar_grid, random_views, synthesize

#: A wide-ish OpenCV camera (640 x 480, strong barrel distortion, as the OpenCV sample camera).
CAMERA = Camera("opencv5", np.array([530.0, 531.0, 321.0, 238.0, 0.0, -0.28, 0.07, 0.001, -0.0005, 0.0]), (640, 480))
BOARD = planar_grid(9, 6, 30.0)


def single_scene(seed: int, n_views: int = 12, sigma: float = 0.2):
    """Noisy observations of BOARD by CAMERA from ``n_views`` random poses 350-500 mm away."""
    rng = np.random.default_rng(seed)
    poses = random_views(rng, n_views, CAMERA, BOARD, distance=(350.0, 500.0))
    return poses, synthesize(CAMERA, poses, BOARD, sigma, rng)


@pytest.fixture(scope="module")
def single_result():
    _, obs = single_scene(11)
    return planecal.calibrate(obs)


@pytest.fixture(scope="module")
def rig_result():
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.sim.rig_scene import ueshiba_scene

    sc = ueshiba_scene(n_cameras=3, n_planes=6)
    return planecal.calibrate_rig(rig_synthesize(sc, 0.3, np.random.default_rng(0)), distortion="k1,k2")


@pytest.fixture(scope="module")
def twoplane_camera():
    from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica

    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    obs = rep.observations["left"]
    keep = [i for i, v in enumerate(obs.views) if v.name in ("Dis36", "Dis71")]
    return planecal.calibrate_twoplane(obs.subset(keep)).camera
