"""calibrate(model="auto"): held-out-view choice between the perspective and wide-angle families."""

from __future__ import annotations

import numpy as np
import pytest

import planecal
from planecal import InputError
from planecal.models import Camera
from planecal.sim.scene import planar_grid, random_views, random_views_fov, synthesize, wide_camera
from planecal.solvers.model_choice import (
    PAIR_CHI2,
    SIGNIFICANCE,
    TIE_TOLERANCE,
    candidate_models,
    held_out_rms,
    held_out_worse,
)

BOARD = planar_grid(9, 6, 40.0)


def test_candidates_are_both_families():
    c = candidate_models()
    assert c[0] == "opencv5" and set(c[1:]) == {"kb4", "ds", "eucm", "omni"}


def test_a_fisheye_lens_gets_a_wide_angle_model():
    cam = wide_camera("kb4", 180.0)
    rng = np.random.default_rng(1)
    obs = synthesize(cam, random_views_fov(rng, 15, cam, BOARD, fov_deg=180.0), BOARD, 0.3, rng)
    res = planecal.calibrate(obs, model="auto")
    sel = res.init["model_selection"]
    assert res.camera.lens.family == "wide" and res.camera.model == sel["chosen"]
    assert sel["held_out_views"] == ["img03", "img08", "img13"]
    rows = {r["model"]: r for r in sel["candidates"]}
    assert set(rows) == set(candidate_models())
    best = min(r["held_out_rms"] for r in rows.values() if "held_out_rms" in r)
    assert rows[sel["chosen"]]["held_out_rms"] <= 1.01 * best
    assert best < 0.5  # noise 0.3 px per coordinate: about 0.42 px per point
    persp = rows["opencv5"]
    assert "error" in persp or persp["held_out_rms"] > 2 * best
    assert "held-out RMS" in sel["reason"] and res.options["model_selection"] == "auto"
    assert len(res.view_names) == 15  # the chosen model is calibrated on all views


def test_a_pinhole_lens_with_decentring_keeps_its_model():
    """opencv5 ties with the best (Mei's omni has opencv5's terms but k3, and its xi acts as barrel
    distortion over a narrow field: a tie, either is right)."""
    cam = Camera("opencv5", [900.0, 902.0, 640.0, 480.0, 0.0, -0.25, 0.08, 1.5e-3, -1e-3, 0.0], (1280, 960))
    rng = np.random.default_rng(2)
    poses = random_views(rng, 12, cam, BOARD, distance=(600.0, 900.0), tilt_deg=(15.0, 45.0))
    obs = synthesize(cam, poses, BOARD, 0.2, rng)
    res = planecal.calibrate(obs, model="auto")
    rows = {r["model"]: r for r in res.init["model_selection"]["candidates"] if "held_out_rms" in r}
    best = min(r["held_out_rms"] for r in rows.values())
    assert rows["opencv5"]["held_out_rms"] <= 1.01 * best
    assert rows["kb4"]["held_out_rms"] > 1.02 * best  # no decentring in Kannala-Brandt
    assert res.camera.model in ("opencv5", "omni")


def test_held_out_rms_of_the_true_camera_is_the_noise():
    cam = wide_camera("eucm", 195.0)
    rng = np.random.default_rng(3)
    obs = synthesize(cam, random_views_fov(rng, 6, cam, BOARD, fov_deg=195.0), BOARD, 0.5, rng)
    rms, per_view = held_out_rms(cam, obs)
    assert 0.5 < rms < 0.8 and per_view.shape == (6,)  # sqrt(2) 0.5 px, less the 6 pose dof


def test_auto_refuses_options_of_one_model_and_too_few_views():
    cam = wide_camera("kb4", 180.0)
    rng = np.random.default_rng(4)
    obs = synthesize(cam, random_views_fov(rng, 3, cam, BOARD, fov_deg=180.0), BOARD, 0.0, None)
    with pytest.raises(InputError, match="distortion= cannot go with it"):
        planecal.calibrate(obs, model="auto", distortion="k1,k2")
    with pytest.raises(InputError, match="start= cannot go with it"):
        planecal.calibrate(obs, model="auto", start={"xi": 0.5})
    with pytest.raises(InputError, match="holds out 1 of the 3 views"):
        planecal.calibrate(obs, model="auto")


# ----------------------------------------------------------------------------- third round of probes (2026-12-18)
BOARD10 = planar_grid(10, 7, 40.0)


def _spread_views(cam, seed, n, spread, distance, min_visible):
    """``n`` views tilted 20-45 degrees, each aimed at a random point of a +-spread mm area (the probes' scenes)."""
    rng = np.random.default_rng(seed)
    return [random_views(rng, 1, cam, BOARD10, tilt_deg=(20, 45), distance=distance, min_visible=min_visible,
                         target=(rng.uniform(-spread, spread), rng.uniform(-0.75 * spread, 0.75 * spread), 0))[0]
            for _ in range(n)]


def _rows(sel):
    return {",".join(c["terms"]) or "none": c for c in sel["candidates"]}


def test_a_radial_lens_with_k3_and_no_decentring_gets_k3():
    """Probe sigma #1: the rungs with k3 carried p1, p2 too, which a lens without decentring fails, so
    auto gave k1,k2 with k1 28 sigma and k2 57 sigma off the truth, without a word."""
    cam = Camera("opencv5", [800, 800.5, 640, 480, 0, -0.25, 0.08, 0, 0, 0.02], (1280, 960))
    obs = synthesize(cam, _spread_views(cam, 3, 30, 500, (450, 700), 0.7), BOARD10, 0.3, np.random.default_rng([6, 0]))
    r = planecal.calibrate(obs, distortion="auto")
    sel = r.init["distortion_selection"]
    assert sel["chosen"] == ["k1", "k2", "k3"], sel["reason"]
    for name, truth in (("k1", -0.25), ("k2", 0.08), ("k3", 0.02), ("cx", 640.0), ("cy", 480.0)):
        assert abs(r.params[name] - truth) < 4 * r.std[name], name
    rows = _rows(sel)
    assert rows["k1,k2,k3"]["rejected"] == "chosen" and rows["k1,k2"]["rejected"] == "fewer terms"
    assert "p1,p2 jointly within 3 sigma" in rows["k1,k2,p1,p2,k3"]["rejected"]
    assert "rejected: " in sel["reason"] and "k1,k2,p1,p2: p1,p2 jointly within 3 sigma" in sel["reason"]


def test_the_tangential_pair_is_kept_when_jointly_significant():
    """Probe sigma #1, second symptom: p1 at 6 sigma was dropped with p2 at 2.6 sigma (each term of the
    rung had to pass alone), and cy ended 3 sigma off. The pair is one decentring of arbitrary direction."""
    cam = Camera("opencv5", [800, 800.5, 640, 480, 0, -0.2, 0.05, 1e-3, -5e-4, 0.0], (1280, 960))
    obs = synthesize(cam, _spread_views(cam, 1, 20, 350, (600, 900), 0.9), BOARD10, 0.3, np.random.default_rng([4, 0]))
    r = planecal.calibrate(obs, distortion="auto")
    sel = r.init["distortion_selection"]
    assert sel["chosen"] == ["k1", "k2", "p1", "p2"], sel["reason"]
    row = _rows(sel)["k1,k2,p1,p2"]
    assert row["z"]["p2"] < SIGNIFICANCE < row["z"]["p1"] and row["pair_chi2"] > PAIR_CHI2
    for name, truth in (("p1", 1e-3), ("p2", -5e-4), ("cx", 640.0), ("cy", 480.0)):
        assert abs(r.params[name] - truth) < 3 * r.std[name], name


def test_pair_threshold_has_the_false_alarm_rate_of_three_sigma():
    # chi-square of 2 degrees of freedom: P(X > x) = exp(-x/2); the two-sided 3 sigma rate is 0.0027
    assert np.exp(-PAIR_CHI2 / 2) == pytest.approx(0.0026998, rel=1e-4)


def test_held_out_noise_does_not_veto_a_term_determined_at_many_sigma():
    """Probe sigma #2 (its weak5_draw6.json): k1 at 13.5 sigma, but its held-out RMS 1 % above none's on 10
    small views, so auto chose no distortion and fx ended 7 sigma off, without a word."""
    from planecal.observations import Observations, View
    from planecal.sim.weak import weak_dataset

    ds = weak_dataset(5)
    cam = ds.camera
    rng = np.random.default_rng([99, 5, 6])
    views = []
    for v, p in zip(ds.observations.views, ds.poses):
        uv = cam.project(p.apply(ds.board[v.ids]))
        views.append(View(v.name, v.object_points, uv + rng.normal(0, ds.sigma, uv.shape), v.ids))
    obs = Observations(cam.image_size, views, target=ds.observations.target, units="mm")
    r = planecal.calibrate(obs, distortion="auto")
    sel = r.init["distortion_selection"]
    rows = _rows(sel)
    assert rows["k1"]["held_out_rms"] > rows["none"]["held_out_rms"]  # the noisy comparison of the report
    assert rows["k1"]["z"]["k1"] > 10
    assert sel["chosen"] == ["k1"], sel["reason"]
    truth = dict(zip(cam.param_names, cam.params))
    assert abs(r.params["fx"] - truth["fx"]) < 3 * r.std["fx"]


def test_held_out_worse_needs_both_the_tolerance_and_the_paired_test():
    rng = np.random.default_rng(7)
    mask = np.ones((4, 50), dtype=bool)
    base = rng.chisquare(2, mask.shape) * 0.09  # |r|^2 of 0.3 px per coordinate
    same = base + rng.normal(0, 0.001, mask.shape)
    assert not held_out_worse(same, base, mask)[0]
    worse, rel, z = held_out_worse(base * 1.1, base, mask)  # 5 % higher RMS at every point: certain
    assert worse and rel == pytest.approx(np.sqrt(1.1) - 1) and z > 10
    worse, rel, z = held_out_worse(base * 1.015, base, mask)  # certain but within TIE_TOLERANCE
    assert not worse and 0 < rel < TIE_TOLERANCE and z > 10
    e = rng.normal(0, 1, mask.shape)
    e = (e - e.mean()) / e.std(ddof=1)  # mean 0, standard deviation 1 exactly
    for z_true, verdict in ((2.0, False), (4.0, True)):  # the mean difference 0.01 px^2 (rel > 1 %) at z sigma
        noisy = base + 0.01 + 0.01 * np.sqrt(mask.size) / z_true * e
        worse, rel, z = held_out_worse(noisy, base, mask)
        assert worse == verdict and rel > TIE_TOLERANCE and z == pytest.approx(z_true)


def _opencv_left():
    from planecal import detect_images, parse_target

    from conftest import DATA

    images = sorted((DATA / "opencv_stereo_chessboard").glob("left*.jpg"))
    assert len(images) == 13
    return detect_images(images, parse_target("chessboard:9x6:30mm"))


def test_an_undetermined_fit_does_not_win_within_the_noise_on_opencv_left_images():
    """Probe real #3: on OpenCV's left*.jpg auto chose omni (0.1758 px against opencv5's 0.1776 px on 3
    held-out views) with xi on its bound 0 and fx +- 104 px; opencv5 gives fx +- 0.36 px."""
    r = planecal.calibrate(_opencv_left(), model="auto")
    sel = r.init["model_selection"]
    rows = {c["model"]: c for c in sel["candidates"]}
    assert rows["omni"]["held_out_rms"] < rows["opencv5"]["held_out_rms"]  # the report's margin
    assert "xi on its bound" in rows["omni"]["undetermined"] and "fx" in rows["omni"]["undetermined"]
    assert sel["chosen"] == "opencv5" and r.camera.model == "opencv5", sel["reason"]
    assert r.std["fx"] < 0.01 * r.params["fx"]
    assert "better determined than omni's" in sel["reason"]


def test_an_undetermined_fit_does_not_win_within_the_noise_on_a_fisheye():
    """Probe real #3, OpenCV's fisheye left.xml corners: omni won on 0.2400 px against kb4's 0.2468 px (3 %,
    on 7 views within the paired test's noise) with fx 1742 +- 161 and fy-xi correlation 1.0000."""
    from conftest import opencv_fisheye_observations

    obs = opencv_fisheye_observations()
    r = planecal.calibrate(obs, model="auto")
    sel = r.init["model_selection"]
    rows = {c["model"]: c for c in sel["candidates"] if "held_out_rms" in c}
    best = min(rows.values(), key=lambda c: c["held_out_rms"])
    assert best["model"] == "omni" and best["undetermined"]
    chosen = rows[sel["chosen"]]
    assert chosen["model"] != "omni" and chosen["undetermined"] == [] and not chosen["worse_than_best"]
    # (no finding; the one warning is the view-scatter check's: on these real corners the standard
    # deviations are too small, solvers/view_scatter.py)
    assert r.camera.lens.family == "wide"
    assert [w for w in r.warnings if "standard deviations are likely too small" not in w] == []


def test_terms_are_tested_against_sigma_times_the_scatter_over_views():
    """Real detections make the formal sigma 2-7x small (planecal.solvers.view_scatter): a term at 5
    formal sigma whose views scatter 2x more than that is at 2.5 sigma, not determined; the pair's
    chi-square scales by the factors of p1 and p2."""
    from types import SimpleNamespace

    from planecal.solvers.model_choice import _terms_test

    cov = np.diag([1e-4, 1e-8, 1e-8])
    r = SimpleNamespace(params={"k1": 0.05, "p1": 6e-4, "p2": 0.0}, std={"k1": 0.01, "p1": 1e-4, "p2": 1e-4},
                        free_names=["k1", "p1", "p2"], covariance=cov, scatter_factors={})
    z, chi2, fails = _terms_test(r, ["k1", "p1", "p2"])
    assert z["k1"] == pytest.approx(5.0) and chi2 == pytest.approx(36.0) and not fails
    r.scatter_factors = {"k1": 2.0, "p1": 2.0, "p2": 3.0}
    z, chi2, fails = _terms_test(r, ["k1", "p1", "p2"])
    assert z["k1"] == pytest.approx(2.5) and chi2 == pytest.approx(9.0)
    assert any(f.startswith("k1 within 3 sigma") for f in fails) and any(f.startswith("p1,p2 jointly") for f in fails)
    r.scatter_factors = {"k1": 0.5}  # a factor below 1 never shrinks a sigma
    assert _terms_test(r, ["k1"])[0]["k1"] == pytest.approx(5.0)


def test_auto_scales_by_the_scatter_on_opencv_left_images():
    """On OpenCV's left*.jpg the views scatter about 2x more than the formal sigma allow: the candidates
    record the factors and their z are the scaled ones (k3 of the full model 3.5 formal sigma, 1.6 scaled)."""
    r = planecal.calibrate(_opencv_left(), distortion="auto")
    sel = r.init["distortion_selection"]
    rows = _rows(sel)
    full = rows["k1,k2,p1,p2,k3"]
    assert full["scatter_factors"]["k3"] > 1.5 and full["z"]["k3"] < SIGNIFICANCE
    assert sel["chosen"] == ["k1", "k2", "p1", "p2"] and "scatter over views" in sel["reason"]


def test_the_advice_after_distortion_auto_names_fewer_terms_not_auto_itself():
    """f5-api #7: distortion="auto" chose k1 on a small central board and warned "... or estimate fewer terms
    (distortion auto)" (the CLI: "(--distortion auto)"), the option just used; strict=True refused with the
    same words. The advice is now the chosen terms but the last."""
    from planecal.solvers.model_choice import auto_fewer
    from planecal.solvers.observability import UndeterminedError

    assert auto_fewer(["k1", "k2"]) == 'e.g. distortion="k1"' and auto_fewer(["k1"]) == 'e.g. distortion="none"'
    assert auto_fewer(["k1", "k2", "p1", "p2"]) == 'e.g. distortion="k1,k2"'
    assert auto_fewer(["k1", "k2", "p1", "p2", "k3"]) == 'e.g. distortion="k1,k2,p1,p2"'
    cam = Camera("opencv5", np.array([800.0, 800.0, 640, 480, 0, -0.3, 0.1, 0, 0, 0]), (1280, 960))
    board = planar_grid(9, 6, 20.0)
    rng = np.random.default_rng(0)
    obs = synthesize(cam, random_views(rng, 10, cam, board, distance=(700, 900)), board, 0.3, rng)
    r = planecal.calibrate(obs, distortion="auto")
    assert r.init["distortion_selection"]["chosen"] == ["k1"]
    warned = [w for w in r.warnings if "the lens distortion is not determined" in w]
    assert len(warned) == 1 and warned[0].endswith('or estimate fewer terms (e.g. distortion="none")')
    assert not any("distortion auto" in w for w in r.warnings)
    with pytest.raises(UndeterminedError) as e:
        planecal.calibrate(obs, distortion="auto", strict=True)
    assert e.value.message.endswith('or estimate fewer terms (e.g. distortion="none"))')


def _ordinary_lens_obs(seed):
    cam = Camera("opencv5", [1000.0, 1000.0, 640.0, 480.0, 0.0, -0.2, 0.1, 0.0, 0.0, 0.0], (1280, 960))
    rng = np.random.default_rng(seed)
    poses = random_views(rng, 12, cam, BOARD, distance=(600.0, 900.0), tilt_deg=(15.0, 40.0))
    return synthesize(cam, poses, BOARD, 0.3, rng)


def test_an_ordinary_lens_in_a_tie_keeps_the_perspective_model():
    """Sixth round: within the 1 % tie the candidate with fewer parameters won, and the wide-angle models have
    fewer (eucm 6, kb4 8 against opencv5's 9): an opencv5 lens went to kb4 or eucm (none of which
    ``export --format opencv`` holds) in 3 of 3 synthetic sets. In a tie the perspective model now wins; a
    clear case (a fisheye, test_a_fisheye_lens_gets_a_wide_angle_model) is unchanged."""
    ties = 0
    for seed in range(4):
        res = planecal.calibrate(_ordinary_lens_obs(seed), model="auto")
        sel = res.init["model_selection"]
        rows = {r["model"]: r for r in sel["candidates"] if "held_out_rms" in r}
        o5 = rows["opencv5"]
        # the old rule's pick: a wide model as well determined, within 1 % of opencv5, with fewer parameters
        tied = [r for r in rows.values() if r["family"] == "wide" and r["n_params"] < o5["n_params"]
                and abs(r["held_out_rms"] / o5["held_out_rms"] - 1) <= TIE_TOLERANCE and not r["worse_than_best"]
                and len(r["undetermined"]) <= len(o5["undetermined"])]
        ties += bool(tied)
        assert sel["chosen"] == "opencv5" and res.camera.model == "opencv5", sel["reason"]
        assert not any(w.startswith("model='auto' chose") for w in res.warnings)
        if o5["held_out_rms"] > min(r["held_out_rms"] for r in rows.values()):  # not the lowest: the reason says why
            assert "the perspective model in a tie with wide-angle ones" in sel["reason"] or \
                "better determined" in sel["reason"], sel["reason"]
    assert ties >= 2  # the sets are ties, where the old rule chose a wide model


def test_a_wide_model_chosen_where_the_held_out_views_cannot_tell_it_from_opencv5_says_so():
    """A wide model chosen while opencv5 is not significantly worse (less well determined, or within the noise
    of the lowest held-out RMS): the result's warnings name opencv5 and the formats the wide model misses."""
    from planecal.solvers.model_choice import _family_tie_warnings

    eucm = {"model": "eucm", "family": "wide", "held_out_rms": 0.398, "undetermined": [],
            "vs_best": {"relative": 0.0, "z": 0.0}}
    o5 = {"model": "opencv5", "family": "perspective", "held_out_rms": 0.400, "undetermined": ["k1,k2,p1,p2,k3"],
          "vs_best": {"relative": 0.005, "z": 0.4}}
    (w,) = _family_tie_warnings(eucm, [eucm, o5], [eucm])
    assert w.startswith("model='auto' chose eucm (held-out RMS 0.398 px) over opencv5 (0.4 px, +0.5% of the lowest, "
                        "paired difference 0.4 sigma), which the held-out views do not tell apart from it, because "
                        "the views determine eucm's fit better (not opencv5's: k1,k2,p1,p2,k3)")
    assert w.endswith("(export --format opencv) do not hold: calibrate with the opencv5 model where those are needed")
    (w,) = _family_tie_warnings(eucm, [eucm, o5], [eucm, o5])
    assert "because its held-out RMS is the lower, within the comparison's noise" in w
    assert _family_tie_warnings(o5, [eucm, o5], [eucm, o5]) == [] and _family_tie_warnings(eucm, [eucm], [eucm]) == []


def test_the_undetermined_parameters_are_named_once():
    """r7-doccmds: the model-choice reason listed omni's findings as they came, single parameters and correlated
    groups that share them (``undetermined: fx, fy, xi,k1,k2,p1,p2, fx,fy,xi,k1``)."""
    from planecal.solvers.model_choice import undetermined_names

    assert undetermined_names(["fx", "fy", "xi,k1,k2,p1,p2", "fx,fy,xi,k1", "xi on its bound"]) == [
        "fx", "fy", "xi", "k1", "k2", "p1", "p2", "xi on its bound"]
    assert undetermined_names([]) == []
