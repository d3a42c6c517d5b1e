"""The lower bound of reject_outliers (planecal.solvers.outliers, planecal.solvers.options.MIN_REJECT_OUTLIERS)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.stats import norm

from planecal import InputError, calibrate
from planecal.models.camera import Camera
from planecal.sim.scene import planar_grid, random_views, synthesize
from planecal.solvers.options import MIN_REJECT_OUTLIERS, check_common_options, check_reject_outliers
from planecal.solvers.outliers import MAX_ROUNDS

from conftest import confirm_equal


def _clean(seed: int):
    """12 views of a 10 x 7 board, 0.3 px Gaussian noise, no outlier."""
    rng = np.random.default_rng(seed)
    cam = Camera("opencv5", np.array([1000.0, 1001.0, 645.0, 478.0, 0, -0.2, 0.05, 0, 0, 0]), (1280, 960))
    B = planar_grid(10, 7, 30.0)
    poses = random_views(rng, 12, cam, B, distance=(500, 800), tilt_deg=(20, 45), min_visible=1.0)
    return synthesize(cam, poses, B, 0.3, rng)


def _shares(k: float) -> tuple[float, float]:
    """Share of sound Gaussian points with a coordinate beyond k sigma (the first round), and the
    share removed where repeated trimming with sigma re-estimated ends (the MIN_REJECT_OUTLIERS note)."""
    def point(c):
        return 1.0 - (1.0 - 2.0 * norm.sf(c)) ** 2

    def sigma_trunc(c):  # standard deviation of the standard normal truncated at +-c
        return np.sqrt(1.0 - 2.0 * c * norm.pdf(c) / (2.0 * norm.cdf(c) - 1.0))

    c = brentq(lambda c: c - k * sigma_trunc(c), 1e-3, k)
    return point(k), point(c)


def test_the_shares_behind_the_bound_are_those_documented():
    # (first round, end point) of the table in MIN_REJECT_OUTLIERS' note, to its printed digits
    for k, first, end in ((4.0, 1.3e-4, 1.3e-4), (3.0, 5.4e-3, 6.3e-3), (2.5, 2.5e-2, 3.8e-2), (2.0, 8.9e-2, 0.27)):
        got = _shares(k)
        confirm_equal(got, (first, end), rtol=0.03, what=f"shares at K = {k}")
    # below sqrt(3) the trimming has no end point: c = K sigma_c has no root c > 0
    c = np.linspace(1e-3, 1.7, 500)
    s = np.sqrt(1.0 - 2.0 * c * norm.pdf(c) / (2.0 * norm.cdf(c) - 1.0))
    assert np.all(1.7 * s < c)


@pytest.mark.parametrize("k", [1e-9, 0.5, 1.0, 2.0, 2.4999])
def test_a_k_below_the_bound_is_refused_naming_the_argument_and_the_bound(k):
    with pytest.raises(InputError) as e:
        calibrate(_clean(0), reject_outliers=k)
    msg = e.value.message
    assert msg.startswith(f"reject_outliers must be at least {MIN_REJECT_OUTLIERS:g} (K, in units of sigma0)")
    assert "\n" not in msg and "e.g. 4" in e.value.hint
    # the command line's validator (check_common_options with the flag names) says the same in flag terms
    with pytest.raises(InputError) as e2:
        check_common_options(reject_outliers=k, names={"reject_outliers": "--reject-outliers"})
    assert e2.value.message == "--reject-outliers" + msg[len("reject_outliers"):]


def test_the_bound_itself_and_above_are_taken():
    assert check_reject_outliers(MIN_REJECT_OUTLIERS) == 2.5
    assert check_reject_outliers(np.float32(3)) == 3.0
    assert check_reject_outliers(None) is None


def test_on_clean_data_the_bound_stops_trimming_and_below_it_goes_on_to_the_round_limit():
    """Why 2.5 and not lower: on sound data K = 2 removes points until MAX_ROUNDS (like 1e-9 did),
    K = 2.5 ends by itself within the expected share (3.8 %), K = 4 removes next to nothing."""
    for seed in (0, 1):
        obs = _clean(seed)
        n = obs.n_points
        at = {}
        for k in (2.5, 4.0):
            r = calibrate(obs, reject_outliers=k)
            at[k] = (r.options["reject_outliers"], len(r.removed_points) / n)
        assert at[2.5][0]["converged"] and at[2.5][1] < 0.06, at
        assert at[4.0][0]["converged"] and at[4.0][1] < 0.005, at
        # K = 2 (refused now) with the check bypassed: the loop alone
        from planecal.solvers.outliers import reject_outliers

        r2 = reject_outliers(lambda o: calibrate(o), obs, 2.0)
        assert r2.options["reject_outliers"]["rounds"] == MAX_ROUNDS and not r2.options["reject_outliers"]["converged"]
        assert len(r2.removed_points) / n > 0.08
