"""Tests of :mod:`planecal.optim.dense`: dense_lm against the truth and its covariance; the
dense system of (r, J); the old import path from solvers.mmatrix still works."""

from __future__ import annotations

import numpy as np

from planecal.optim.dense import dense_lm, dense_system

from conftest import confirm_equal


def test_dense_lm_recovers_truth_and_covariance(rng):
    t = np.linspace(0, 2, 40)
    x_true = np.array([2.0, -1.3, 0.5])

    def fun(x, jac, y):
        e = np.exp(x[1] * t)
        r = x[0] * e + x[2] - y
        if not jac:
            return r
        return r, np.stack([e, x[0] * t * e, np.ones_like(t)], 1)

    y0 = x_true[0] * np.exp(x_true[1] * t) + x_true[2]
    fit = dense_lm(lambda x, j: fun(x, j, y0), [1.0, 0.0, 0.0])
    confirm_equal(fit.x, x_true, rtol=1e-10, what="noise-free LM")
    y = y0 + rng.normal(0, 0.01, t.shape)
    fit = dense_lm(lambda x, j: fun(x, j, y), [1.0, 0.0, 0.0])
    _, J = fun(fit.x, True, y)
    cov = fit.sigma0**2 * np.linalg.inv(J.T @ J)
    confirm_equal(fit.covariance, cov, rtol=1e-8, what="covariance = sigma0^2 (J^T J)^-1")
    assert fit.converged and fit.rank_ok


def test_dense_system_is_the_normal_equations():
    rng = np.random.default_rng(5)
    r, J = rng.standard_normal(7), rng.standard_normal((7, 3))
    sys = dense_system(r, J)
    confirm_equal(sys.H_rr, J.T @ J, atol=1e-12, what="J^T J")
    confirm_equal(sys.g_r, J.T @ r, atol=1e-12, what="J^T r")
    assert sys.H_re.shape == (3, 0, 0) and sys.H_ee.shape == (0, 0, 0) and sys.g_e.shape == (0, 0)
    assert sys.cost == 0.5 * float(r @ r)


def test_dense_lm_stays_importable_from_mmatrix():
    from planecal.solvers import mmatrix

    assert mmatrix.dense_lm is dense_lm
