"""Step B: the coefficient ``k1'`` and the scale factor ``k`` from the collinearity of
corrected triplets (eqs. 44-47).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..._errors import InputError
from ...models import radial_correction as _radial_correction  # noqa: F401  (registers the model)
from ...optim.dense import dense_lm


def _corrected_with_derivatives(U: np.ndarray, centre, k1p: float, k: float):
    """Corrected points (eqs. 48-49) and their derivatives w.r.t. (u0, v0, k1p, k).

    Returns ubar, vbar (shape of U[..., 0]) and dU, dV (..., 4).
    """
    du = U[..., 0] - centre[0]
    dv = U[..., 1] - centre[1]
    S = k * k * du * du + dv * dv
    ub = U[..., 0] + k1p * du * S
    vb = U[..., 1] + k1p * dv * S
    dU = np.stack(
        [
            -(1.0 + k1p * (S + 2.0 * k * k * du * du)),
            -2.0 * k1p * du * dv,
            du * S,
            2.0 * k * k1p * du * du * du,
        ],
        -1,
    )
    dV = np.stack(
        [
            -2.0 * k1p * k * k * du * dv,
            -(1.0 + k1p * (S + 2.0 * dv * dv)),
            dv * S,
            2.0 * k * k1p * dv * du * du,
        ],
        -1,
    )
    return ub, vb, dU, dV


def _triplet_residual(ub, vb, dU, dV, jacobian: bool):
    """Distance of the middle corrected point from the chord (eq. 46 / |pbar3 - pbar1|)."""
    X2 = ub[:, 1] - ub[:, 0]
    Y2 = vb[:, 1] - vb[:, 0]
    X3 = ub[:, 2] - ub[:, 0]
    Y3 = vb[:, 2] - vb[:, 0]
    F = X3 * Y2 - X2 * Y3
    L = np.sqrt(X3 * X3 + Y3 * Y3)
    e = F / L
    if not jacobian:
        return e
    dX2 = dU[:, 1] - dU[:, 0]
    dY2 = dV[:, 1] - dV[:, 0]
    dX3 = dU[:, 2] - dU[:, 0]
    dY3 = dV[:, 2] - dV[:, 0]
    dF = dX3 * Y2[:, None] + X3[:, None] * dY2 - dX2 * Y3[:, None] - X2[:, None] * dY3
    dL = (X3[:, None] * dX3 + Y3[:, None] * dY3) / L[:, None]
    return e, dF / L[:, None] - (F / (L * L))[:, None] * dL


def collinearity_residuals(T, centre, k1p: float, k: float, *, jacobian: bool = False):
    """Collinearity residuals (eq. 46 divided by ``|pbar3 - pbar1|``, pixels) of triplets.

    Parameters
    ----------
    T
        (T, 3, 2) triplets of measured pixels (ends first and last).
    centre, k1p, k
        Correction parameters.
    jacobian
        Also return the (T, 4) derivative w.r.t. ``(u0~, v0~, k1', k)``.
    """
    T = np.asarray(T, dtype=np.float64)
    ub, vb, dU, dV = _corrected_with_derivatives(T, centre, k1p, k)
    return _triplet_residual(ub, vb, dU, dV, jacobian)


def collinearity_point_gradient(T, centre, k1p: float, k: float) -> np.ndarray:
    """(T, 3, 2) derivative of :func:`collinearity_residuals` with respect to the triplets' measured pixels
    (the correction's own 2x2 derivative at each point, chained through the residual)."""
    T = np.asarray(T, dtype=np.float64)
    ub, vb, dU, dV = _corrected_with_derivatives(T, centre, k1p, k)
    n = len(T)
    # d(ubar_j, vbar_j)/d(u_j, v_j) = -(d/d(u0, v0)): the point enters through u - u0, v - v0 (and u, v)
    dUp = np.zeros((n, 3, 6))
    dVp = np.zeros((n, 3, 6))
    for j in range(3):  # (the three points of a triplet)
        dUp[:, j, 2 * j:2 * j + 2] = -dU[:, j, :2]
        dVp[:, j, 2 * j:2 * j + 2] = -dV[:, j, :2]
    _, J = _triplet_residual(ub, vb, dUp, dVp, True)
    return J.reshape(n, 3, 2)


def _alpha_beta_residuals(T, centre, ab, jacobian: bool):
    du = T[..., 0] - centre[0]
    dv = T[..., 1] - centre[1]
    al, be = ab
    ub = T[..., 0] + al * du**3 + be * du * dv * dv
    vb = T[..., 1] + al * du * du * dv + be * dv**3
    dU = np.stack([du**3, du * dv * dv], -1)
    dV = np.stack([du * du * dv, dv**3], -1)
    return _triplet_residual(ub, vb, dU, dV, jacobian)


@dataclass
class KFit:
    """Outcome of :func:`estimate_k1_k` (step B)."""

    k1p: float
    k: float
    std: np.ndarray  # (k1p, k)
    rms: float
    condition: float
    distortion_detected: bool
    k_determined: bool
    iterations: int
    converged: bool
    n_triplets: int
    parametrisation: str
    message: str = ""


def estimate_k1_k(
    T, centre, *, parametrisation: str = "paper", max_iterations: int = 100, k0: float = 1.0
) -> KFit:
    """``k1'`` and ``k`` from the collinearity of corrected triplets (step B, eqs. 46-47).

    Parameters
    ----------
    T
        (T, 3, 2) triplets (:func:`triplets`).
    centre
        (2,) distortion centre (step A).
    parametrisation
        ``"paper"``: ``(k1', k)`` from ``(0, k0)`` with the special first step of eq. 47;
        ``"alpha-beta"``: ``(alpha, beta) = (k1' k^2, k1')`` from ``(0, 0)``.

    Notes
    -----
    ``distortion_detected`` is False when ``|k1'|`` is below 3 standard deviations: then the
    correction is (statistically) the identity and ``k`` is undetermined (``k_determined``
    False, ``k`` returned as ``k0``).
    """
    T = np.asarray(T, dtype=np.float64)
    o = np.asarray(centre, dtype=np.float64).reshape(2)
    nT = len(T)
    if nT < 2:
        raise InputError(
            f"k1' and k need at least 2 triplets of collinear points, got {nT}",
            hint="use a grid with rows and columns of at least 3 points",
        )
    if parametrisation == "paper":
        # special first step (eq. 47): at k1' = 0, dF/dk = 0; update k1' alone
        e, J = collinearity_residuals(T, o, 0.0, k0, jacobian=True)
        j1 = J[:, 2]
        d1 = -(j1 @ e) / (j1 @ j1) if j1 @ j1 > 0 else 0.0
        x0 = np.array([d1, k0])

        def fun(x, jac):
            out = collinearity_residuals(T, o, x[0], x[1], jacobian=jac)
            return (out[0], out[1][:, 2:]) if jac else out

        fit = dense_lm(fun, x0, max_iterations=max_iterations)
        k1p, k = float(fit.x[0]), float(fit.x[1])
        std = fit.std
        if k < 0:  # k enters squared: the sign is a gauge
            k = -k
    elif parametrisation == "alpha-beta":

        def fun(x, jac):
            return _alpha_beta_residuals(T, o, x, jac)

        fit = dense_lm(fun, np.zeros(2), max_iterations=max_iterations)
        al, be = fit.x
        k1p = float(be)
        cov = fit.covariance
        if be != 0 and al / be > 0:
            k = float(np.sqrt(al / be))
            # propagate: d k / d(al, be) = (1/(2 k be), -k/(2 be))
            g = np.array([[0.0, 1.0], [1.0 / (2 * k * be), -k / (2 * be)]])
            std = np.sqrt(np.maximum(np.diag(g @ cov @ g.T), 0.0))
        else:
            k = float("nan")
            std = np.array([math.sqrt(max(cov[1, 1], 0.0)), np.inf])
    else:
        raise InputError(f"unknown parametrisation {parametrisation!r}; use paper or alpha-beta")
    detected = bool(np.isfinite(std[0]) and abs(k1p) > 3.0 * std[0] and std[0] < np.inf)
    k_ok = bool(detected and np.isfinite(k) and np.isfinite(std[1]) and std[1] < 0.5 * k)
    msg = ""
    if parametrisation == "alpha-beta" and not np.isfinite(k) and detected:
        msg = "alpha/beta <= 0: no real scale factor k (failure of the alpha-beta parametrisation)"
    if not k_ok:
        if not msg:
            msg = "no measurable distortion: k is undetermined" if not detected else "k is poorly determined"
        if not np.isfinite(k) or not detected:
            k = k0
    return KFit(
        k1p, k, np.asarray(std, dtype=np.float64), fit.rms, fit.condition, detected, k_ok, fit.iterations,
        fit.converged, nT, parametrisation, msg,
    )
