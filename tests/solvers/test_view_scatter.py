"""The scatter of the estimates over views against the reported standard deviations
(planecal.solvers.view_scatter; docs/weak_data.md, "Standard deviations on real data")."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from planecal import calibrate
from planecal.models.camera import Camera
from planecal.observations import Observations
from planecal.sim.scene import planar_grid, random_views, synthesize
from planecal.solvers import results as results_module
from planecal.solvers import single
from planecal.solvers.view_scatter import ALPHA, FACTOR_WARNING, view_scatter

CAM = Camera("opencv5", np.array([1000.0, 1001.0, 645.0, 478.0, 0, -0.2, 0.05, 0, 0, 0]), (1280, 960))
DIST = "k1,k2,p1,p2"


def _views(seed: int, n: int = 14) -> Observations:
    rng = np.random.default_rng(seed)
    B = planar_grid(10, 7, 30.0)
    poses = random_views(rng, n, CAM, B, distance=(500, 800), tilt_deg=(20, 45), min_visible=1.0)
    return synthesize(CAM, poses, B, 0.0, None)


def _noisy(obs: Observations, seed: int, smooth: float, iid: float) -> Observations:
    """Every view's points plus iid noise of ``iid`` px and, for ``smooth`` > 0, a smooth field of
    its own (a random quadratic in the image coordinates, ``smooth`` px at the image corners): the
    errors of neighbouring points are then correlated within a view, as on real boards."""
    rng = np.random.default_rng(seed)
    W, H = obs.image_size
    views = []
    for v in obs.views:
        x = (v.image_points - [W / 2, H / 2]) / [W / 2, H / 2]  # in [-1, 1]
        basis = np.stack([x[:, 0] ** 2, x[:, 0] * x[:, 1], x[:, 1] ** 2], 1)
        field = basis @ rng.normal(0.0, smooth / np.sqrt(3), (3, 2))
        views.append(replace(v, image_points=v.image_points + field + rng.normal(0.0, iid, v.image_points.shape)))
    return Observations(obs.image_size, views)


@pytest.fixture
def solution(monkeypatch):
    """Calibrate and keep the bundle solution the result was built from."""
    kept = {}
    build = results_module.result_from_bundle

    def spy(observations, sol, **kw):
        kept["sol"] = sol
        return build(observations, sol, **kw)

    monkeypatch.setattr(single, "result_from_bundle", spy)

    def run(obs):
        r = calibrate(obs, distortion=DIST)
        return r, view_scatter(kept["sol"], r.free_names)

    return run


def _warned(r) -> list[str]:
    return [w for w in r.warnings if "standard deviations are likely too small" in w]


def test_correlated_errors_within_views_warn_with_the_jackknife_factor(solution):
    obs = _noisy(_views(1), 2, smooth=1.0, iid=0.05)
    r, vs = solution(obs)
    assert vs.rejected.any()
    [w] = _warned(r)
    assert "fx" in w or "cx" in w or "cy" in w or "fy" in w
    # the factor is the linearised delete-one-view jackknife: compare with the real one (14 re-solves)
    est = np.array([r.camera.params[r.camera.param_names.index(n)] for n in vs.names])
    th = []
    for i in range(len(obs.views)):
        ri = calibrate(obs.subset([j for j in range(len(obs.views)) if j != i]), distortion=DIST)
        th.append([ri.camera.params[ri.camera.param_names.index(n)] for n in vs.names])
    th = np.array(th)
    n = len(th)
    jack = np.sqrt((n - 1) / n * np.sum((th - th.mean(0)) ** 2, 0))
    formal = np.array([r.std[k] for k in vs.names])
    big = vs.factor > 2
    assert big.sum() >= 2
    # (the jackknife's (n-1)/n and the leverage correction differ by O(1/n) of the variance, and the
    # linearisation by the curvature over a view's influence: up to 15 % here; 25 % allowed)
    np.testing.assert_allclose(vs.factor[big], (jack / formal)[big], rtol=0.25)
    assert np.all(np.isfinite(est))


def test_independent_errors_do_not_warn_and_the_ratio_is_one(solution):
    """iid noise: no warning in 12 seeded sets, and the variance ratio averages 1. Each ratio is a
    chi-square over about 6-12 effective views divided by its mean (sd ~ 0.5); the mean over 12 sets
    and 8 parameters (correlated, about 30 independent) has sd ~ 0.1: within 0.3 of 1."""
    ratios = []
    for seed in range(12):
        r, vs = solution(_noisy(_views(100 + seed), 200 + seed, smooth=0.0, iid=0.3))
        assert not _warned(r), r.warnings
        ratios.append(vs.factor**2)
    assert abs(np.mean(ratios) - 1.0) < 0.3


def test_threshold_is_the_rejection_boundary(solution):
    _, vs = solution(_noisy(_views(1), 2, smooth=1.0, iid=0.05))
    assert np.array_equal(vs.rejected, vs.factor > vs.threshold)
    assert np.all(vs.threshold > 1.0) and 0 < ALPHA < 0.01 and FACTOR_WARNING > 1


def test_not_evaluated_with_a_refined_board(monkeypatch):
    kept = {}
    build = results_module.result_from_bundle

    def spy(observations, sol, **kw):
        kept["sol"] = sol
        return build(observations, sol, **kw)

    monkeypatch.setattr(single, "result_from_bundle", spy)
    r = calibrate(_noisy(_views(1), 2, smooth=1.0, iid=0.05), distortion=DIST, refine_board=0.1)
    assert view_scatter(kept["sol"], r.free_names) is None


def test_chi_square_tail_is_wilson_hilferty_close_to_the_exact_one():
    """The test's chi-square tail in numpy (scipy.special costs 0.2-0.3 s of every calibration's start):
    the quantile at the tails used (Bonferroni over up to 20 parameters) within 5 % of scipy's at 3
    degrees of freedom, 0.5 % from 30 on, and never below it (a test no more liberal than its level)."""
    from scipy.stats import chi2

    from planecal.solvers.view_scatter import chi2_isf, chi2_sf

    for k in (3.0, 4.7, 10.0, 30.0, 120.0, 600.0):
        for q in (1e-3, 1e-4, 5e-5):
            exact = chi2.isf(q, k)
            rel = chi2_isf(q, k) / exact - 1
            assert 0 <= rel < (0.05 if k < 30 else 0.005), (k, q, rel)
            assert abs(chi2_sf(chi2_isf(q, k), k) / q - 1) < 1e-9  # (the two are one transformation)
    x = np.array([2.0, 10.0, 25.0])
    np.testing.assert_allclose(chi2_sf(x, 10.0), chi2.sf(x, 10.0), rtol=0.02, atol=1e-4)


def test_result_records_the_factors_of_the_rejected_parameters_and_saves_them(solution):
    from planecal import CalibrationResult
    from planecal._errors import FileFormatError

    r, vs = solution(_noisy(_views(1), 2, smooth=1.0, iid=0.05))
    assert r.scatter_factors == {n: float(f) for n, f, k in zip(vs.names, vs.factor, vs.rejected) if k}
    assert r.scatter_factors and all(f > 1 for f in r.scatter_factors.values())
    back = CalibrationResult.from_dict(r.to_dict())
    assert back.scatter_factors == r.scatter_factors
    d = r.to_dict()
    d["scatter_factors"] = {"zz": 2.0}
    with pytest.raises(FileFormatError, match="scatter_factors.*'zz'"):
        CalibrationResult.from_dict(d)
    d["scatter_factors"] = {r.free_names[0]: -1.0}
    with pytest.raises(FileFormatError, match="scatter_factors"):
        CalibrationResult.from_dict(d)
    del d["scatter_factors"]  # files written before the field: none
    assert CalibrationResult.from_dict(d).scatter_factors == {}
    r_iid, _ = solution(_noisy(_views(100), 200, smooth=0.0, iid=0.3))
    assert r_iid.scatter_factors == {}


def test_advice_names_held_values_and_more_terms_only_where_the_model_has_them():
    from planecal.solvers.view_scatter import ViewScatter, view_scatter_warning

    vs = ViewScatter(["fx", "cx"], np.array([3.0, 1.0]), np.array([8.0, 8.0]), np.array([1e-6, 0.5]),
                     np.array([True, False]), np.array([1.8, 1.8]))
    w = view_scatter_warning(vs)
    assert "fx 3.0x" in w and "cx" not in w.split("(by ")[1].split(",")[0] and "(more distortion terms)" in w
    assert "held" not in w
    w = view_scatter_warning(vs, more_terms=False, held=["cx", "cy"])
    assert "(a richer lens model)" in w and "more distortion terms" not in w
    assert "the held cx, cy" in w and "held values that are not the camera's" in w
    assert view_scatter_warning(replace(vs, rejected=np.array([False, False]))) is None


def test_a_held_principal_point_is_named_in_the_advice():
    obs = _noisy(_views(1), 2, smooth=1.0, iid=0.05)
    r = calibrate(obs, distortion=DIST, fix_principal_point=True)
    [w] = _warned(r)
    assert "the held cx, cy" in w and "(more distortion terms)" in w  # k3 is not estimated with DIST
    r = calibrate(obs, distortion="k1,k2,p1,p2,k3")
    [w] = _warned(r)
    assert "richer lens model" in w and "held" not in w


# ------------------------------------------------------------------ rigs: the frames are the clusters
def _rig(seed: int, noise: float, smooth: float, visibility: str = "full") -> tuple:
    """A 3-camera rig of 20 frames; each image's points get iid noise and, for ``smooth`` > 0, a
    smooth field of their own (correlated within each view, as on real boards)."""
    from planecal.observations import View
    from planecal.sim.rig_scene import random_rig_scene

    sc = random_rig_scene(3, 20, np.random.default_rng(seed), model="opencv5", skew=False, visibility=visibility)
    rng = np.random.default_rng(1000 + seed)
    per = {}
    for c, cam in enumerate(sc.cameras):
        W, H = cam.image_size
        views = []
        for j, name in enumerate(sc.frame_names):
            if not sc.visibility[c, j]:
                continue
            uv = sc.project(c, j)
            x = (uv - [W / 2, H / 2]) / [W / 2, H / 2]
            basis = np.stack([x[:, 0] ** 2, x[:, 0] * x[:, 1], x[:, 1] ** 2], 1)
            uv = uv + basis @ rng.normal(0.0, smooth / np.sqrt(3), (3, 2)) + rng.normal(0.0, noise, uv.shape)
            views.append(View(name, sc.board, uv))
        per[sc.names[c]] = Observations(cam.image_size, views)
    return sc, per


def test_rig_frames_that_scatter_warn_and_the_factor_is_the_jackknife_over_frames():
    from planecal import calibrate_rig

    _, per = _rig(0, 0.05, 1.0)
    r = calibrate_rig(per, distortion="k1,k2")
    [w] = _warned(r)
    assert r.scatter_factors and all(f > 1 for f in r.scatter_factors.values())
    big = {k: f for k, f in r.scatter_factors.items() if k.split(".")[1] not in ("rx", "ry", "rz", "tx", "ty", "tz")}
    label, factor = max(big.items(), key=lambda kv: kv[1])
    top = max(r.scatter_factors, key=r.scatter_factors.get)
    assert label.split(".")[0] in per and f"{top} {r.scatter_factors[top]:.1f}x" in w  # (the 4 largest are named)
    # against a real delete-one-frame jackknife of the largest intrinsic factor (20 re-solves)
    cam, name = label.split(".")
    frames = [v.name for v in next(iter(per.values())).views]
    th = []
    for f in frames:
        sub = {n: o.subset([i for i, v in enumerate(o.views) if v.name != f]) for n, o in per.items()}
        th.append(calibrate_rig(sub, distortion="k1,k2").cameras[cam].params[name])
    th = np.array(th)
    n = len(th)
    jack = np.sqrt((n - 1) / n * np.sum((th - th.mean()) ** 2))
    # the factor is the infinitesimal (linearised) jackknife: a frame's real deletion moves the
    # estimate by its leverage more, 1 / (1 - h), and a rig's frames carry more leverage than a single
    # camera's views (3 cameras' 36 parameters over 20 frames): here 4.0x against the real 5.9x
    assert factor < jack / r.cameras[cam].std[name] < 1.6 * factor


def test_rig_iid_noise_does_not_warn_and_results_save_the_factors():
    from planecal import RigResult, calibrate_rig
    from planecal._errors import FileFormatError

    for seed in range(3):
        _, per = _rig(10 + seed, 0.3, 0.0, visibility="partial" if seed else "full")
        r = calibrate_rig(per, distortion="k1,k2")
        assert not _warned(r) and r.scatter_factors == {}, r.warnings
    _, per = _rig(0, 0.05, 1.0)
    r = calibrate_rig(per, distortion="k1,k2")
    back = RigResult.from_dict(r.to_dict())
    assert back.scatter_factors == r.scatter_factors != {}
    d = r.to_dict()
    d["scatter_factors"] = {"nocam.fx": 2.0}
    with pytest.raises(FileFormatError, match="scatter_factors.*nocam.fx"):
        RigResult.from_dict(d)


def test_rig_check_is_not_made_against_a_covariance_with_more_than_the_views():
    """A refined board, or held intrinsics with their covariance: the reported sigma carry more than
    the views, so the views' scatter is not the measure (docs/weak_data.md)."""
    from planecal import calibrate_rig

    _, per = _rig(0, 0.05, 1.0)
    r = calibrate_rig(per, distortion="k1,k2", refine_board=0.1)
    assert not _warned(r) and r.scatter_factors == {}
