"""The one "did not converge" check (solvers/_converge.py) and the solvers that use it."""

from __future__ import annotations

import numpy as np
import pytest
from test_mmatrix import weima_scene

from planecal import ConvergenceError
from planecal.optim.lm import LMResult, Stop
from planecal.sim.rig_scene import random_rig_scene, synthesize
from planecal.solvers._converge import require_converged
from planecal.solvers.classic import classic
from planecal.solvers.smz import smz_initialize


def _lm(stop: Stop, reason: str) -> LMResult:
    return LMResult(None, 1.0, 3, stop in (Stop.GRADIENT, Stop.STEP, Stop.COST, Stop.FLOOR), reason, None, stop=stop)


def test_converged_result_passes():
    require_converged(_lm(Stop.COST, "cost"), "the fit", hint="check", max_iterations=5, rms=1.0)


def test_iteration_limit_suggests_more_iterations():
    with pytest.raises(ConvergenceError) as e:
        require_converged(_lm(Stop.MAX_ITERATIONS, "5 iterations"), "the fit", hint="check the data",
                          max_iterations=5, rms=0.1234)
    assert e.value.message == "the fit did not converge: 5 iterations (RMS 0.123 px)"
    assert e.value.hint == "check the data, or raise max_iterations=10"


@pytest.mark.parametrize("stop", [Stop.STALLED, Stop.SINGULAR])
def test_other_stops_do_not_suggest_more_iterations(stop):
    with pytest.raises(ConvergenceError) as e:
        require_converged(_lm(stop, "no step reduces the cost"), "the fit", hint="check the data", max_iterations=5)
    assert e.value.message == "the fit did not converge: no step reduces the cost"
    assert e.value.hint == "check the data"


def test_classic_refuses_an_unconverged_bundle():
    obs, _ = weima_scene((360, 500, 710), noise=0.05, rng=np.random.default_rng(3))
    with pytest.raises(ConvergenceError, match="the known-plane bundle did not converge") as e:
        classic(obs, max_iterations=1)
    assert "max_iterations=2" in e.value.hint


def test_smz_refuses_an_unconverged_camera():
    rng = np.random.default_rng(21)
    sc = random_rig_scene(2, 8, rng)
    obs = synthesize(sc, 0.3, rng)
    opts = {n: dict(distortion="none", skew=True) for n in sc.names}
    with pytest.raises(ConvergenceError, match="SMZ, camera .*: SMZ single-camera refinement did not converge") as e:
        smz_initialize(obs.cameras, sc.names[0], camera_options=opts, max_iterations=1)
    assert "max_iterations=2" in e.value.hint
