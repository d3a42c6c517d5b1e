"""The ``radial_correction`` model (Wei-Ma eqs. 48-49 about the principal point; Tsai's kappa1):
the closed-form radial cubic, eqs. 48-49 verbatim, Tsai's equations, barrel and pincushion
Jacobians, the fold of a negative k1'."""

from __future__ import annotations

import numpy as np
import pytest

from planecal.models import Camera
from planecal.models.radial_correction import RADIAL_CORRECTION as M
from planecal.models.radial_correction import _w_of_t, radial_correct, radial_distort

from conftest import confirm_equal

# Wei & Ma 1994 Table II "Classic" left camera, and a barrel-type (k1' < 0) variant
PARAMS = {
    "weima": np.array([929.7, 1428.3, 261.3, 238.8, 0.0, 1.307e-7]),
    "negative": np.array([800.0, 760.0, 330.0, 250.0, 0.8, -2.5e-7]),
}


def _points(rng, n=80):
    X = np.c_[rng.uniform(-0.3, 0.3, (n, 2)), rng.uniform(1.0, 3.0, n)]
    X[:, :2] *= X[:, 2:]
    return X


def test_cubic_root_closed_form_everywhere():
    t = np.r_[-np.logspace(-12, np.log10(4 / 27 * (1 - 1e-9)), 200), 0.0, np.logspace(-12, 3, 200),
              [1e-6, -1e-6, 1e-6 * (1 + 1e-12), -1e-6 * (1 + 1e-12)]]
    w = _w_of_t(t)
    confirm_equal(t * w**3 + w - 1.0, np.zeros_like(t), atol=2e-15, what="t w^3 + w - 1 = 0")
    # relative accuracy of w: one Newton step in extended precision does not move it (away from
    # the fold t = -4/27, where the root itself is ill-conditioned)
    tl, wl = t.astype(np.longdouble), w.astype(np.longdouble)
    g1 = 3 * tl * wl**2 + 1
    rel = np.asarray((tl * wl**3 + wl - 1) / g1 / wl, dtype=np.float64)
    confirm_equal(rel[g1 > 1e-2], 0.0 * rel[g1 > 1e-2], atol=1e-15, what="w relative")
    # the monotonic branch: d/dw (t w^3 + w) = 3 t w^2 + 1 > 0
    assert np.all(3 * t * w * w + 1 > 0)
    assert np.isnan(_w_of_t(np.array([-4 / 27 * (1 + 1e-9), -1.0]))).all()


def test_correction_is_eqs_48_49_and_its_inverse(rng):
    c = np.array([258.0, 236.0])
    k1p, k = 1.33e-7, 1.536
    m = rng.uniform(0, 511, (500, 2))
    du, dv = m[:, 0] - c[0], m[:, 1] - c[1]
    ub = m[:, 0] + du**3 * k1p * k**2 + du * dv**2 * k1p  # eq. 48
    vb = m[:, 1] + du**2 * dv * k1p * k**2 + dv**3 * k1p  # eq. 49
    confirm_equal(radial_correct(m, c, k1p, k), np.c_[ub, vb], atol=1e-12, what="eqs. 48-49")
    back, ok = radial_distort(np.c_[ub, vb], c, k1p, k)
    assert ok.all()
    confirm_equal(back, m, atol=1e-10, what="radial cubic inverts eqs. 48-49")


def test_tsai_equations_give_the_same_projection(rng):
    # Tsai (docs/conventions.md §5.5): X_u = X_d (1 + kappa1 r_d^2), u = s_x X_d + C_x, v = Y_d + C_y
    p = PARAMS["weima"]
    f, sx, kap = p[1], p[0] / p[1], p[5]
    X = _points(rng)
    uv = M.project(p, X)
    Xd = (uv[:, 0] - p[2]) / sx
    Yd = uv[:, 1] - p[3]
    r2 = Xd**2 + Yd**2
    confirm_equal(Xd * (1 + kap * r2), f * X[:, 0] / X[:, 2], atol=1e-9, what="X_u")
    confirm_equal(Yd * (1 + kap * r2), f * X[:, 1] / X[:, 2], atol=1e-9, what="Y_u")


@pytest.mark.parametrize("which", sorted(PARAMS))
def test_jacobians_against_central_differences(which, rng):
    p = PARAMS[which]
    X = _points(rng)
    uv, Jp, JX = M.project(p, X, jacobians=True)
    for k in range(M.n_params):
        h = 1e-3 if k != 5 else 1e-6 * abs(p[5])
        dp = np.zeros(6)
        dp[k] = h
        num = (M.project(p + dp, X) - M.project(p - dp, X)) / (2 * h)
        confirm_equal(Jp[..., k], num, atol=1e-7 * np.abs(num).max() + 1e-12, what=f"d/d{M.param_names[k]}")
    for k in range(3):
        d = np.zeros(3)
        d[k] = 1e-6
        num = (M.project(p, X + d) - M.project(p, X - d)) / 2e-6
        confirm_equal(JX[..., k], num, atol=1e-6 * np.abs(num).max(), what=f"d/dX{k}")
    rays, ok = M.unproject(p, uv)
    assert ok.all()
    confirm_equal(rays[:, :2], X[:, :2] / X[:, 2:], atol=1e-12, what="unproject(project(X))")


def test_negative_k1p_fold():
    p = PARAMS["negative"]
    k = p[1] / p[0]
    # pixels beyond the fold radius r_d^2 = -1/(3 k1p) (metric (k du, dv)) are not images of rays
    rd_fold = np.sqrt(-1.0 / (3 * p[5]))
    inside = p[2:4] + [0.0, 0.99 * rd_fold]
    outside = p[2:4] + [0.0, 1.01 * rd_fold]
    _, ok = M.unproject(p, np.array([inside, outside]))
    assert ok.tolist() == [True, False]
    # ideal radius beyond the maximum of r_d (1 + k1p r_d^2) has no pre-image: NaN
    ru_max = rd_fold * (1 + p[5] * rd_fold**2)
    y = 1.01 * ru_max / p[1]
    assert np.isnan(M.project(p, [0.0, y, 1.0])).all()
    assert np.isfinite(M.project(p, [0.0, 0.99 * ru_max / p[1], 1.0])).all()
    assert k != 1.0


def test_camera_file_round_trip_and_correct_distort():
    cam = Camera("radial_correction", PARAMS["weima"], (512, 512))
    back = Camera.from_dict(cam.to_dict())
    confirm_equal(back.params, cam.params, atol=0, what="camera dict")
    m = np.array([[10.0, 20.0], [500.0, 490.0], [261.3, 238.8]])
    ideal = M.correct(cam.params, m)
    confirm_equal(ideal[2], m[2], atol=0, what="the principal point is not moved")
    d, ok = M.distort(cam.params, ideal)
    assert ok.all()
    confirm_equal(d, m, atol=1e-10, what="distort(correct(m))")
    # about 10 px of distortion at the corners of the 512 x 512 frame (Wei & Ma 1994, Table I)
    assert 8.0 < np.hypot(*(ideal[0] - m[0])) < 14.0
