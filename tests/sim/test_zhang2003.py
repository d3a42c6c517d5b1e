"""Zhang Yong-jun 2003 on synthetic data: the noise-free identities of the method, and the
Monte-Carlo experiments of §3.1 against the Cramér-Rao bound (a fast version; the full run is
benchmarks/zhang2003_experiments.py)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy import stats

from planecal import OutputExistsError
from planecal.geometry.frames import exterior_from_cam_from_world
from planecal.geometry.homography import estimate_homographies
from planecal.models.camera import Camera
from planecal.sim.experiments import zhang2003 as z
from planecal.sim.scene import paper_board, paper_camera, paper_poses, synthesize, table2_camera
from planecal.solvers.principal_lines import (
    exterior_from_homographies,
    focal_from_homographies,
    principal_lines,
    principal_point_from_lines,
)

from conftest import confirm_equal


def _noise_free(camera):
    obs = synthesize(camera, paper_poses(), paper_board(), 0.0, None)
    obj, img, mask, _ = obs.padded(with_index=False)
    H = estimate_homographies(obj[..., :2], img, mask).H
    return obs, obj, mask, H


@pytest.fixture(scope="module")
def clean():
    return _noise_free(paper_camera())


def test_true_principal_point_on_every_principal_line(clean):
    _, _, _, H = clean
    L = principal_lines(H)
    d = L[:, :2] @ np.array([650.0, 515.0]) - L[:, 2]
    confirm_equal(d, 0.0, atol=1e-9, what="distance of the true pp from each principal line (px)")
    pp, s_min = principal_point_from_lines(L)
    confirm_equal(pp, [650.0, 515.0], atol=1e-9, what="least-squares intersection")
    assert s_min > 0.12


def test_displaced_principal_point_lies_on_image1_line():
    # E2 reading 1: the point (650 + d, v0(d)) is on image 1's principal line, and that line does
    # not move when the camera's principal point moves along it
    u0, v0 = z.fig2_principal_point(30.0, "principal-line")
    base = paper_camera()
    p = base.params.copy()
    p[2], p[3] = u0, v0
    _, _, _, H = _noise_free(Camera(base.model, p, base.image_size))
    L = principal_lines(H)
    confirm_equal(L[:, :2] @ [u0, v0] - L[:, 2], 0.0, atol=1e-9, what="displaced pp on every line")
    L0 = principal_lines(_noise_free(base)[3])
    confirm_equal(L[0] * np.sign(L[0, 0]), L0[0] * np.sign(L0[0, 0]), atol=1e-9, what="image 1's line unchanged")
    assert abs(v0 - 515.0) > 1.0  # a real move in v as well
    assert z.fig2_principal_point(30.0, "fixed-y0") == (680.0, 515.0)
    with pytest.raises(ValueError):
        z.fig2_principal_point(5.0, "other")


def test_eq11_least_squares_focal_length(clean):
    _, _, _, H = clean
    confirm_equal(focal_from_homographies(H, [650.0, 515.0]), 4457.0, rtol=1e-9, what="f from eqs. 11/12")
    for i in range(5):  # and from every single image
        confirm_equal(focal_from_homographies(H[i : i + 1], [650.0, 515.0]), 4457.0, rtol=1e-9, what=f"f image {i}")


def test_decomposition_returns_the_true_exterior(clean):
    _, obj, mask, H = clean
    R, t, ang, S = exterior_from_homographies(H, 4457.0, np.array([650.0, 515.0]), obj, mask)
    kappas = []
    for i, pose in enumerate(paper_poses()):
        e = exterior_from_cam_from_world(pose)
        confirm_equal(ang[i], [e["phi"], e["omega"], e["kappa"]], atol=1e-9, what=f"phi omega kappa, image {i}")
        confirm_equal(S[i], e["S"], atol=1e-6, what=f"projection centre, image {i}")
        confirm_equal(R[i], pose.R, atol=1e-10, what=f"R image {i}")
        confirm_equal(t[i], pose.t, atol=1e-6, what=f"t image {i}")
        kappas.append(e["kappa"])
    assert max(abs(k) for k in kappas) > np.pi / 2  # the case the paper's kappa rule gets wrong
    assert np.all(S[:, 2] > 1700)  # in front of the board


@pytest.mark.parametrize("camera", [paper_camera(), table2_camera()], ids=["no-distortion", "table2-distortion"])
def test_calibrate_converges_to_the_truth(camera):
    obs = synthesize(camera, paper_poses(), paper_board(), 0.0, None)
    res = z.estimate_paper(obs)
    p = res.camera.params
    idx = [camera.lens.index(n) for n in ("fx", "fy", "cx", "cy")]
    confirm_equal(p[idx], camera.params[idx], rtol=1e-8, what="fx fy cx cy")
    # distortion: 1e-8 of each coefficient's magnitude (or of the Table 2 value when the truth is 0)
    for n, ref in (("K1", 7.4e-9), ("K2", 4.5e-15), ("P1", 6.5e-7), ("P2", 6.7e-7)):
        i = camera.lens.index(n)
        confirm_equal(p[i], camera.params[i], atol=1e-8 * ref, what=n)
    for pose, est in zip(paper_poses(), res.poses):
        confirm_equal(est.R, pose.R, atol=1e-9, what="rotation")
        confirm_equal(est.t, pose.t, atol=1e-6, what="translation")
    assert res.rms < 1e-8
    if camera.params[5] != 0.0:
        # the initial values are biased by the unmodelled distortion, the bundle removes it
        assert abs(res.init["f"] - camera.params[0]) > 1.0


# ------------------------------------------------------------------ Monte-Carlo against the CRLB
def _tolerance(n_eff: float, alpha: float) -> tuple[float, float]:
    """Acceptance interval of rms / crlb for "within 15 % of the bound" with n_eff trials.

    For an estimator whose true RMS is rho * CRLB, n rms^2 / (rho CRLB)^2 is chi^2 with n
    degrees of freedom (Gaussian errors; for per-trial random poses chi^2_nu / nu with nu the
    Satterthwaite effective count). The observed ratio is consistent with some rho in
    [0.85, 1.15] at level alpha iff it lies in
    [0.85 sqrt(chi2_{alpha/2}(n)/n), 1.15 sqrt(chi2_{1-alpha/2}(n)/n)]. alpha is Bonferroni-
    corrected over the comparisons of a test, so a correct estimator fails with probability
    < 1e-3 per test; with n = 40 the interval is about [0.66, 1.41].
    """
    lo, hi = stats.chi2.ppf([alpha / 2, 1 - alpha / 2], n_eff)
    return 0.85 * np.sqrt(lo / n_eff), 1.15 * np.sqrt(hi / n_eff)


def _check_rows(rows, n_comparisons):
    alpha = 1e-3 / n_comparisons
    for r in rows:
        assert r.failures == 0, r.failure_messages
        for q in z.QUANTITIES:
            lo, hi = _tolerance(getattr(r, f"{q}_neff"), alpha)
            ratio = r.ratio(q)
            assert lo < ratio < hi, f"{r.variable}={r.value}: {q} rms/crlb = {ratio:.3f} outside [{lo:.3f}, {hi:.3f}]"
            # the bias is a small part of the RMS (efficiency, not a lucky cancellation)
            assert abs(getattr(r, f"{q}_bias")) < 5 * getattr(r, f"{q}_crlb") / np.sqrt(r.trials)


def test_fig1_noise_levels_reach_the_crlb():
    rows = z.fig1(trials=40, seed=11, sigmas=(0.2, 1.5))
    assert [r.value for r in rows] == [0.2, 1.5]
    _check_rows(rows, 6)
    # the bound is linear in sigma (fixed poses)
    confirm_equal(rows[1].f_crlb, 7.5 * rows[0].f_crlb, rtol=1e-10, what="CRLB linear in sigma")


def test_fig2_displaced_principal_point():
    rows = z.fig2(trials=30, seed=12, offsets=(30,), reading="principal-line")
    _check_rows(rows, 3)


def test_table1_random_poses_reach_the_crlb():
    rows = z.table1(trials=30, seed=13, n_images=(3, 8))
    _check_rows(rows, 6)
    for r in rows:
        assert (r.f_paper, r.x0_paper, r.y0_paper) == z.TABLE1_PAPER[int(r.value)]
        assert r.f_neff <= r.trials


# ------------------------------------------------------------------ output
def _row(v, paper=None):
    return z.ExperimentRow("n_images", v, 1.5, 2.0, 2.5, 1.4, 1.9, 2.4, *(paper or (None, None, None)),
                           failures=2, trials=100)


def test_to_csv_columns_and_atomic_overwrite(tmp_path):
    path = tmp_path / "t.csv"
    z.to_csv([_row(2, (2.36, 1.84, 1.69)), _row(3, (1.4, 1.09, 0.92))], path)
    rows = list(csv.reader(path.open()))
    assert rows[0] == ["n_images", "f_rms", "x0_rms", "y0_rms", "f_crlb", "x0_crlb", "y0_crlb",
                       "f_paper", "x0_paper", "y0_paper", "failures"]
    assert rows[1] == ["2", "1.5", "2", "2.5", "1.4", "1.9", "2.4", "2.36", "1.84", "1.69", "2"]
    with pytest.raises(OutputExistsError):
        z.to_csv([_row(2)], path)
    sig = z.ExperimentRow("sigma_px", 0.3, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, trials=100)
    z.to_csv([sig], path, force=True, diagnostics=True)
    rows = list(csv.reader(path.open()))
    assert rows[0][:8] == ["sigma_px", "f_rms", "x0_rms", "y0_rms", "f_crlb", "x0_crlb", "y0_crlb", "failures"]
    assert rows[0][8] == "trials" and "f_neff" in rows[0]
    assert rows[1][0] == "0.3"
    assert not list(tmp_path.glob(".*.tmp"))
    with pytest.raises(ValueError):
        z.to_csv([], tmp_path / "empty.csv")


def test_format_table_shows_ours_crlb_and_paper():
    text = z.format_table([_row(2, (2.36, 1.84, 1.69))])
    assert "paper" in text and "CRLB" in text and "2.360" in text and "1.07" in text and "2/100" in text
    assert "paper" not in z.format_table([z.ExperimentRow("sigma_px", 0.3, 1, 1, 1, 1, 1, 1)])


def test_table2_simulation_unit_weight_rms():
    s = z.table2_sim(trials=1, seed=3, grid=(15, 15, 30.0))  # same extent, fewer unknowns
    assert s.failures == 0, s.failure_messages
    # sigma0 of one trial: ~2000 image coordinates, relative sd ~2 %
    confirm_equal(s.sigma0_mean, 0.08, rtol=0.08, what="unit-weight rms")
    for r in s.rows:
        confirm_equal(r.mean_std, r.crlb, rtol=0.1, what=f"a-posteriori std of {r.name} vs CRLB")
    assert "E4" in z.format_table2(s)


def test_bad_reading_and_no_rows_are_input_errors_and_seeds_are_the_tables():
    """Both were ValueError (the ueshiba and weima modules raise InputError); the defaults are the committed tables'."""
    import inspect

    from planecal import InputError

    with pytest.raises(InputError, match="unknown reading 'x'"):
        z.fig2_principal_point(10, "x")
    with pytest.raises(InputError, match="unknown reading 'x'"):
        z.fig2(trials=1, reading="x")
    with pytest.raises(InputError, match="no rows to write"):
        z.to_csv([])
    assert z.SEEDS == {"fig1": 2004, "fig2a": 2005, "fig2b": 2006, "table1": 2007, "table2_sim": 2008}
    for f, key in ((z.fig1, "fig1"), (z.table1, "table1"), (z.table2_sim, "table2_sim")):
        assert inspect.signature(f).parameters["seed"].default == z.SEEDS[key]
