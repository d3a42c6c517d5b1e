"""Fixtures of the command-line tests: observation files written by the real command."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import DATA
from conftest import run_cli as run


@pytest.fixture(scope="module")
def zhang_obs(tmp_path_factory):
    """Zhang's 1998 data (5 views, 1280 points) converted by ``planecal convert``."""
    out = tmp_path_factory.mktemp("z") / "obs.json"
    code, stdout, err = run("convert", "zhang1998", DATA / "zhang1998", "-o", out)
    assert code == 0, err
    assert "5 view(s), 1280 points" in stdout
    return out


@pytest.fixture(scope="module")
def known_planes_obs(tmp_path_factory):
    """The Wei & Ma replica's left camera: four planes at known depths (world_from_board)."""
    from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica

    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    obs = rep.observations["left"]
    keep = [i for i, v in enumerate(obs.views) if v.name in ("Dis36", "Dis50", "Dis62", "Dis71")]
    path = tmp_path_factory.mktemp("wm") / "planes.json"
    obs.subset(keep).save(path)
    return path


@pytest.fixture(scope="module")
def measuring_rig(tmp_path_factory):
    """A noise-free two-camera rig (Ueshiba's set-up) calibrated by the API and saved as ``rig.json``,
    with a function giving the pixels of world points in each camera.

    Returns ``(rig.json path, camera names, pixels(X) -> list of (N, 2) lists)``.
    """
    from planecal.sim.rig_scene import synthesize, ueshiba_scene
    from planecal.solvers.rig import calibrate_rig

    sc = ueshiba_scene(n_cameras=2)
    rig = calibrate_rig(synthesize(sc, 0.0, np.random.default_rng(0)), distortion="none")
    f = rig.save(tmp_path_factory.mktemp("rig") / "rig.json")

    def pixels(X):
        return [cam.project(pose.apply(X)).tolist() for cam, pose in zip(sc.cameras, sc.cam_from_ref)]

    return f, list(sc.names), pixels


def refused(*args, needles=(), cwd=None):
    """Run the command; it must exit 2 with every needle in stderr, no traceback, no internal error.

    Returns stderr.
    """
    code, out, err = run(*args, cwd=cwd)
    assert code == 2, (code, out, err)
    assert "internal error" not in err and "Traceback" not in err, err
    for n in needles:
        assert n in err, (n, err)
    return err
