"""Tests of planecal.sim.crlb: the bound against an independent finite-difference Fisher matrix,
its invariances, and against the empirical covariance of a Monte-Carlo run of calibrate."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from planecal import InputError
from planecal.geometry.rotation import R_from_rotvec, rotvec_from_R
from planecal.models.camera import Camera
from planecal.sim.crlb import PAPER_FREE, crlb
from planecal.sim.experiments.zhang2003 import estimate_paper
from planecal.sim.montecarlo import Trial, run_trials
from planecal.sim.scene import paper_camera, paper_poses, planar_grid, synthesize, table2_camera

from conftest import confirm_equal

BOARD = planar_grid(8, 6, 60.0)  # 420 x 300 mm, 48 points: small and fast


def _fd_crlb(camera: Camera, poses, board, sigma, free, ties=()):
    """sigma^2 (J^T J)^-1 with J by central differences, poses as absolute rotation vectors.

    Written independently of the bundle code: a different pose parametrisation (absolute
    Rodrigues vectors instead of left increments) gives the same marginal covariance of the
    intrinsics, because the marginal is invariant under reparametrisation of the nuisance
    parameters.
    """
    lens = camera.lens
    fidx = [lens.index(n) for n in free]
    obs = synthesize(camera, poses, board, 0.0, None)
    pts = [board[v.ids] for v in obs.views]
    theta0 = [camera.params[fidx]]
    for p in poses:
        theta0 += [rotvec_from_R(p.R), p.t]
    theta0 = np.concatenate(theta0)
    # steps giving ~1e-4 px of image motion for each parameter
    scale = {"fx": 1e-3, "fy": 1e-3, "cx": 1e-4, "cy": 1e-4, "K1": 2e-13, "K2": 3e-19, "P1": 1.5e-10,
             "P2": 1.5e-10}
    steps = np.concatenate([[scale[n] for n in free]] + [[1e-7] * 3 + [1e-4] * 3 for _ in poses])

    def residuals(theta):
        p = camera.params.copy()
        p[fidx] = theta[: len(fidx)]
        for dst, src, ratio in ties:
            p[dst] = ratio * p[src]
        out = []
        for k, X in enumerate(pts):
            o = len(fidx) + 6 * k
            R = R_from_rotvec(theta[o : o + 3])
            out.append(lens.project(p, X @ R.T + theta[o + 3 : o + 6]).ravel())
        return np.concatenate(out)

    J = np.empty((len(residuals(theta0)), len(theta0)))
    for j in range(len(theta0)):
        d = np.zeros_like(theta0)
        d[j] = steps[j]
        J[:, j] = (residuals(theta0 + d) - residuals(theta0 - d)) / (2 * steps[j])
    # column scaling for a well-conditioned inverse
    s = np.linalg.norm(J, axis=0)
    cov = np.linalg.inv((J / s).T @ (J / s)) / np.outer(s, s)
    k = len(fidx)
    return sigma**2 * cov[:k, :k]


@pytest.mark.parametrize(
    "camera, free",
    [(paper_camera("pinhole"), ("fx", "fy", "cx", "cy")), (paper_camera(), PAPER_FREE), (table2_camera(), PAPER_FREE)],
    ids=["pinhole", "photogrammetric-0", "photogrammetric-table2"],
)
def test_crlb_matches_finite_difference_fisher(camera, free):
    poses = paper_poses()[:4]
    b = crlb(camera, poses, BOARD, 0.4, free=free)
    ref = _fd_crlb(camera, poses, BOARD, 0.4, free)
    assert b.free_names == list(free) and b.rank_ok
    d = np.sqrt(np.diag(ref))
    confirm_equal(b.covariance / np.outer(d, d), ref / np.outer(d, d), atol=2e-5, what="correlation-scaled covariance")
    confirm_equal(np.sqrt(np.diag(b.covariance)), d, rtol=2e-5, what="std")
    assert b.n_points == sum(len(v) for v in synthesize(camera, poses, BOARD, 0.0, None).views)


def test_crlb_tied_aspect_matches_finite_difference():
    cam = table2_camera()
    poses = paper_poses()
    free = ("fx", "cx", "cy", "K1", "K2", "P1", "P2")
    ratio = cam.params[1] / cam.params[0]
    b = crlb(cam, poses, BOARD, 0.3, free=free + ("fy",), fix_aspect=True)
    ref = _fd_crlb(cam, poses, BOARD, 0.3, free, ties=[(1, 0, ratio)])
    assert b.free_names == list(free)
    confirm_equal(np.sqrt(np.diag(b.covariance)), np.sqrt(np.diag(ref)), rtol=2e-5, what="std with tie")
    confirm_equal(b["fy"], ratio * b["fx"], rtol=1e-12, what="tied fy")
    confirm_equal(b["f"], 0.5 * (1 + ratio) * b["fx"], rtol=1e-12, what="f with tie")


def test_derived_quantities_and_scaling():
    cam = paper_camera()
    poses = paper_poses()
    board = planar_grid(12, 10, 36.0)
    b = crlb(cam, poses, board, 0.5)
    C = b.covariance  # order fx fy cx cy K1 K2 P1 P2
    confirm_equal(b["f"] ** 2, 0.25 * (C[0, 0] + C[1, 1] + 2 * C[0, 1]), rtol=1e-12, what="var f")
    confirm_equal(b["x0"], b["cx"], rtol=1e-15, what="x0 = cx")
    confirm_equal(b["y0"], b["cy"], rtol=1e-15, what="|y0| = |cy|")
    confirm_equal(b.variance("K1"), C[4, 4], rtol=1e-12, what="variance()")
    b2 = crlb(cam, poses, board, 1.5)
    for k in ("fx", "cy", "K2", "f"):
        confirm_equal(b2[k], 3.0 * b[k], rtol=1e-12, what=f"{k} scales with sigma")
    # fewer free parameters can only tighten the bound
    b4 = crlb(cam, poses, board, 0.5, free=("fx", "fy", "cx", "cy"))
    for k in ("f", "x0", "y0"):
        assert b4[k] <= b[k] * (1 + 1e-12)
    # the estimator's model may differ from the camera's: a pinhole truth bounded in the paper's model
    bp = crlb(paper_camera("pinhole"), poses, board, 0.5, model="photogrammetric")
    confirm_equal(bp["f"], b["f"], rtol=1e-10, what="pinhole truth, photogrammetric estimator")
    with pytest.raises(InputError):
        crlb(table2_camera(), poses, board, 0.5, model="pinhole")
    with pytest.raises(InputError):
        crlb(cam, poses, board, 0.0)


def test_crlb_rigorous_board_is_between_known_and_free():
    cam = table2_camera()
    poses = paper_poses()
    known = crlb(cam, poses, BOARD, 0.1)
    soft = crlb(cam, poses, BOARD, 0.1, board_sigma=0.1)
    loose = crlb(cam, poses, BOARD, 0.1, board_sigma=10.0)
    for k in PAPER_FREE:
        assert known[k] <= soft[k] * (1 + 1e-9) <= loose[k] * (1 + 1e-9)
    tight = crlb(cam, poses, BOARD, 0.1, board_sigma=1e-6)
    for k in ("fx", "cx", "K1"):
        confirm_equal(tight[k], known[k], rtol=1e-4, what=f"{k}: a very tight prior is a known board")


def test_crlb_matches_monte_carlo_covariance():
    # 200 trials of the paper's estimator at small noise: the errors are then linear in the
    # noise, so the estimator is unbiased and efficient, and e_i^T C^-1 e_i summed over the
    # n trials is chi^2 with 8 n degrees of freedom when C is the true covariance.
    cam = paper_camera()
    poses = paper_poses()
    sigma = 0.05
    b = crlb(cam, poses, BOARD, sigma)
    idx = [cam.lens.index(n) for n in PAPER_FREE]
    truth = {n: cam.params[i] for n, i in zip(PAPER_FREE, idx)}

    def trial(rng, i):
        res = estimate_paper(synthesize(cam, poses, BOARD, sigma, rng))
        return Trial({n: res.camera.params[j] for n, j in zip(PAPER_FREE, idx)}, truth)

    n = 200
    s = run_trials(trial, n, 515, names=PAPER_FREE)
    assert s.n_ok == n, s.failure_messages()
    E = s.errors
    Ci = np.linalg.inv(b.covariance)
    m = float(np.einsum("ti,ij,tj->", E, Ci, E))
    alpha = 1e-3
    lo, hi = stats.chi2.ppf([alpha / 2, 1 - alpha / 2], 8 * n)
    assert lo < m < hi, f"Mahalanobis sum {m:.1f} outside [{lo:.1f}, {hi:.1f}]"
    # per parameter: n var_hat / var_crlb ~ chi^2_n (Bonferroni over the 8 parameters)
    q = np.sum(E**2, 0) / np.diag(b.covariance)
    lo1, hi1 = stats.chi2.ppf([alpha / 16, 1 - alpha / 16], n)
    assert np.all((q > lo1) & (q < hi1)), f"per-parameter ratios {np.sqrt(q / n)}"
    # and the derived f, x0, y0
    for k, col in (("x0", 2), ("y0", 3)):
        r = np.sqrt(np.mean(E[:, col] ** 2)) / b[k]
        assert np.sqrt(lo1 / n) < r < np.sqrt(hi1 / n), (k, r)


def test_critical_motion_gives_infinite_bound_and_near_critical_a_finite_one():
    # turntable (docs/methods/planar_dlt_bundle.md §1.3): the board turns about its own normal, so every view has the
    # same principal line and f and the principal point along it are not determined
    from planecal.geometry.pose import Pose
    from planecal.geometry.rotation import Rx, Rz

    p0 = paper_poses()[0]
    turns = (0.0, 0.7, 1.5, 2.4)
    cms = [Pose(p0.R @ Rz(a), p0.t) for a in turns]
    b = crlb(paper_camera(), cms, BOARD, 0.5)
    assert not b.rank_ok
    assert np.isinf([b["f"], b["x0"], b["y0"], b["fx"]]).all()
    assert np.isfinite([b["K1"], b["P2"]]).all()  # the distortion is still determined
    # tilting the turntable axis by eps makes the views nearly critical: a finite bound ~ 1/eps.
    # At eps = 1e-5 schur_covariance's 1e-12 condition test flags the system as singular (crlb
    # then inverts it itself), at 1e-4 not: the bound must be continuous across the two paths.
    stds = []
    for eps in (1e-4, 1e-5):
        near = [Pose(p0.R @ Rx(eps * k) @ Rz(a), p0.t) for k, a in enumerate(turns)]
        nb = crlb(paper_camera("pinhole"), near, BOARD, 0.5, free=("fx", "fy", "cx", "cy"))
        assert nb.rank_ok
        stds.append(nb["f"])
    assert stds[0] > 1e4
    confirm_equal(stds[1] / stds[0], 10.0, rtol=0.05, what="bound ~ 1/eps near a critical motion")


def test_bad_arguments_are_named():
    """crlb(cam, [], ...) was numpy's 'need at least one array to stack'; a string sigma a TypeError; a summary
    of no successful trial without names numpy's reshape error."""
    from planecal.sim import montecarlo
    from planecal.sim.harness import TrialFailure
    from planecal.sim.scene import paper_board, paper_camera, paper_poses

    with pytest.raises(InputError, match="no poses: the bound needs at least one view"):
        crlb(paper_camera(), [], paper_board(), 0.5)
    with pytest.raises(InputError, match=r"the noise sigma must be a positive number \(pixels\), got '0.5'"):
        crlb(paper_camera(), paper_poses(), paper_board(), "0.5")
    s = montecarlo.summarize([TrialFailure(0, "CriticalMotionError", "m")])
    assert s.n_trials == 1 and s.n_ok == 0 and s.failure_messages() == ["trial 0: CriticalMotionError: m"]
    with pytest.raises(InputError, match="no trial succeeded"):
        s.rms("f")
    assert np.isnan(montecarlo.summarize([TrialFailure(0, "X", "m")], names=["f"]).rms("f"))
