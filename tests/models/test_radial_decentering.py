"""The radial + decentering correction model (Wei & Ma's replica lens); the shared contract tests
(Jacobians, round trips) run on it from tests/models/test_contract.py."""

from __future__ import annotations

import numpy as np

from planecal.models import get_model

from conftest import confirm_equal

P = np.array([929.7, 1428.3, 261.3, 238.8, 0.0, 1.307e-7, 1.2e-6, -0.8e-6])  # Table II left, p = 1e-4 mm^-1


def _points(rng, n=400):
    return np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), np.ones(n)]) * rng.uniform(400, 700, (n, 1))


def test_without_decentering_it_is_the_radial_model(rng):
    m, r = get_model("radial_decentering"), get_model("radial_correction")
    p = P.copy()
    p[6:] = 0.0
    X = _points(rng)
    confirm_equal(m.project(p, X), r.project(p[:6], X), atol=0, what="closed-form radial projection, same bits")
    uv = r.project(p[:6], X)
    confirm_equal(m.correct(p, uv), r.correct(p[:6], uv), atol=1e-12, what="correction")


def test_correction_is_the_ccd_model_divided_by_the_pitches():
    """CCD millimetres (docs/conventions.md §5.2): k1 r^2 radial + (p1, p2) decentering."""
    m = get_model("radial_decentering")
    fx, fy, u0, v0, _, k1p, p1p, p2p = P
    k = fy / fx
    dy = 16.0 / fy  # any pitch: the model only sees k1 dy^2, p1 dy, p2 dy
    dx = k * dy
    k1, p1, p2 = k1p / dy**2, p1p / dy, p2p / dy
    u, v = np.meshgrid(np.linspace(0, 511, 17), np.linspace(0, 511, 13))
    pix = np.column_stack([u.ravel(), v.ravel()])
    x, y = (pix[:, 0] - u0) * dx, (pix[:, 1] - v0) * dy
    r2 = x * x + y * y
    ddx = k1 * x * r2 + p1 * (3 * x * x + y * y) + 2 * p2 * x * y
    ddy = k1 * y * r2 + 2 * p1 * x * y + p2 * (x * x + 3 * y * y)
    ref = np.column_stack([(x + ddx) / dx + u0, (y + ddy) / dy + v0])
    confirm_equal(m.correct(P, pix), ref, atol=1e-10, what="frame-buffer form of the CCD model")


def test_projection_inverts_the_correction(rng):
    m = get_model("radial_decentering")
    X = _points(rng)
    uv = m.project(P, X)
    assert np.isfinite(uv).all()
    ideal = np.column_stack([P[0] * X[:, 0] / X[:, 2] + P[2], P[1] * X[:, 1] / X[:, 2] + P[3]])
    confirm_equal(m.correct(P, uv), ideal, atol=1e-9, what="Newton to machine precision")
    back, valid = m.distort(P, ideal)
    assert valid.all()
    confirm_equal(back, uv, atol=1e-9, what="distort = projection of the ideal pixel's ray")


def test_beyond_the_fold_is_nan():
    m = get_model("radial_decentering")
    p = P.copy()
    p[5] = -2e-6  # strong barrel correction: the map folds inside the field of view
    X = np.array([[0.0, 0.0, 1.0], [0.6, 0.5, 1.0]])
    uv = m.project(p, X)
    assert np.isfinite(uv[0]).all() and np.isnan(uv[1]).all()
    rays, valid = m.unproject(p, [[261.3, 238.8], [900.0, 900.0]])
    assert valid.tolist() == [True, False] and np.isnan(rays[1]).all()
