"""Step A: the distortion centre from the cross ratios of collinear quadruples (eqs. 40-43).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._errors import InputError
from ...models import radial_correction as _radial_correction  # noqa: F401  (registers the model)
from ...optim.dense import dense_lm


def _f_terms(P: np.ndarray, o):
    """``f_ij`` for the pairs 12, 13, 24, 34 and their derivatives w.r.t. the centre."""
    a = P[..., 0] - o[0]
    b = P[..., 1] - o[1]

    def f(i, j):
        return a[:, j] * b[:, i] - a[:, i] * b[:, j]

    def df(i, j):  # (Q, 2): d f_ij / d(u0, v0)
        return np.stack([P[:, j, 1] - P[:, i, 1], P[:, i, 0] - P[:, j, 0]], -1)

    pairs = ((0, 1), (0, 2), (1, 3), (2, 3))
    return {p: f(*p) for p in pairs}, {p: df(*p) for p in pairs}, a, b


def _gradient_of_f_combination(P: np.ndarray, o, coefs: dict) -> np.ndarray:
    """(Q, 4, 2) ``sum_ij coef_ij grad_p f_ij`` w.r.t. the 8 image coordinates (``coefs``: pair -> (Q,))."""
    _, _, a, b = _f_terms(P, o)
    g = np.zeros((len(P), 4, 2))
    for (i, j), coef in coefs.items():  # f_ij = a_j b_i - a_i b_j
        g[:, i, 0] += coef * -b[:, j]
        g[:, i, 1] += coef * a[:, j]
        g[:, j, 0] += coef * b[:, i]
        g[:, j, 1] += coef * -a[:, i]
    return g


def _conic_gradient(P: np.ndarray, c: np.ndarray, o) -> np.ndarray:
    """(Q, 4, 2) ``grad_p R`` of ``R = c f34 f12 - f13 f24`` w.r.t. the 8 image coordinates."""
    f, _, _, _ = _f_terms(P, o)
    return _gradient_of_f_combination(P, o, {(2, 3): c * f[(0, 1)], (0, 1): c * f[(2, 3)], (0, 2): -f[(1, 3)],
                                             (1, 3): -f[(0, 2)]})


def residual_point_gradient(P, c, centre, *, residual: str = "paper", weights=None) -> np.ndarray:
    """(Q, 4, 2) derivative of :func:`cross_ratio_residuals` with respect to the quadruples' image points.

    For ``residual="conic"`` the weights are held fixed: exact where ``R = 0`` (at noise-free points,
    where it is used: the covariance of the centre, docs/methods/radial_invariants.md §2).
    """
    P = np.asarray(P, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    if residual == "conic":
        w = np.ones_like(c) if weights is None else np.asarray(weights, dtype=np.float64)
        return w[:, None, None] * _conic_gradient(P, c, centre)
    f, _, _, _ = _f_terms(P, centre)
    G = f[(0, 2)] * f[(1, 3)] / (f[(2, 3)] * f[(0, 1)])
    return _gradient_of_f_combination(P, centre, {(0, 2): -G / f[(0, 2)], (1, 3): -G / f[(1, 3)],
                                                  (2, 3): G / f[(2, 3)], (0, 1): G / f[(0, 1)]})


def _conic_gradient_norm(P: np.ndarray, c: np.ndarray, o) -> np.ndarray:
    """``|grad_p R|`` of ``R = c f34 f12 - f13 f24`` w.r.t. the 8 image coordinates."""
    g = _conic_gradient(P, c, o)
    return np.sqrt(np.sum(g * g, (1, 2)))


def cross_ratio_residuals(P, c, centre, *, residual: str = "paper", weights=None, jacobian: bool = False):
    """Residuals of the cross-ratio condition (eq. 43) at a distortion centre.

    Parameters
    ----------
    P
        (Q, 4, 2) image points of the quadruples (pixels), ordered along their lines.
    c
        (Q,) world cross ratios.
    centre
        (2,) candidate distortion centre (pixels).
    residual
        ``"paper"``: ``F = c - f13 f24/(f34 f12)`` (dimensionless); ``"conic"``:
        ``R = c f34 f12 - f13 f24`` times ``weights`` (the Sampson residual in pixels when
        ``weights = 1/|grad_p R|``).
    weights
        (Q,) weights of the conic residuals (default 1).
    jacobian
        Also return the (Q, 2) derivative w.r.t. the centre.
    """
    P = np.asarray(P, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    f, df, _, _ = _f_terms(P, centre)
    f12, f13, f24, f34 = f[(0, 1)], f[(0, 2)], f[(1, 3)], f[(2, 3)]
    if residual == "paper":
        G = f13 * f24 / (f34 * f12)
        r = c - G
        if not jacobian:
            return r
        dlog = (
            df[(0, 2)] / f13[:, None]
            + df[(1, 3)] / f24[:, None]
            - df[(2, 3)] / f34[:, None]
            - df[(0, 1)] / f12[:, None]
        )
        return r, -G[:, None] * dlog
    if residual != "conic":
        raise InputError(f"unknown cross-ratio residual {residual!r}; use paper or conic")
    w = np.ones_like(c) if weights is None else np.asarray(weights, dtype=np.float64)
    R = c * f34 * f12 - f13 * f24
    r = w * R
    if not jacobian:
        return r
    dR = c[:, None] * (df[(2, 3)] * f12[:, None] + f34[:, None] * df[(0, 1)]) - (
        df[(0, 2)] * f24[:, None] + f13[:, None] * df[(1, 3)]
    )
    return r, w[:, None] * dR


def far_from_centre(P: np.ndarray, centre, radius: float) -> np.ndarray:
    """(Q,) bool: the quadruples whose chord (first to last point) passes at least ``radius`` px from
    ``centre``. Lines through the centre carry no information and, with noise, attract the solution."""
    chord = P[:, 3] - P[:, 0]
    chord_len = np.maximum(np.hypot(chord[:, 0], chord[:, 1]), 1e-300)
    return np.abs(chord[:, 0] * (centre[1] - P[:, 0, 1]) - chord[:, 1] * (centre[0] - P[:, 0, 0])) / chord_len >= radius


@dataclass
class CentreFit:
    """Outcome of :func:`estimate_distortion_centre` (step A)."""

    centre: np.ndarray
    std: np.ndarray
    rms: float
    condition: float
    determined: bool
    iterations: int
    converged: bool
    n_quadruples: int
    residual: str
    message: str = ""
    used: np.ndarray | None = None
    """(Q,) bool: the quadruples of the last pass (the others lie on lines near the centre)."""


def estimate_distortion_centre(
    P,
    c,
    centre0,
    *,
    residual: str = "sampson",
    exclude_radius: float | None = None,
    max_centre_std: float = np.inf,
    max_passes: int = 10,
    max_iterations: int = 100,
) -> CentreFit:
    """Distortion centre from the cross ratios of collinear quadruples (step A, eq. 43).

    Parameters
    ----------
    P, c
        (Q, 4, 2) quadruple image points and (Q,) world cross ratios (:func:`quadruples`).
    centre0
        (2,) start, normally the frame-buffer centre.
    residual
        ``"sampson"`` (default) or ``"paper"`` (see the module docstring).
    exclude_radius
        Quadruples whose chord (first to last point) passes within this distance (pixels) of
        the current centre are left out (re-selected after every pass). Lines through the
        centre carry no information (all ``f_ij -> 0``) and, with noise, attract the solution
        onto themselves (docs/methods/radial_invariants.md §2: use lines near the border).
        Default: 5 % of the diagonal of the points' bounding box (10 % of its half diagonal).
    max_centre_std
        The centre is declared undetermined (and ``centre0`` returned) when its implied
        standard deviation exceeds this (pixels).

    Returns
    -------
    CentreFit
        ``std`` is ``sqrt(diag((J^T J)^-1)) * rms`` (the implied standard deviation,
        docs/methods/radial_invariants.md §2;
        rms floored at 1e-12 relative so that noise-free data without distortion are
        recognised as undetermined); ``condition`` the condition number of ``J^T J``.
    """
    P = np.asarray(P, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    o0 = np.asarray(centre0, dtype=np.float64).reshape(2)
    Q = len(c)
    if Q < 2:
        raise InputError(
            f"the distortion centre needs at least 2 quadruples of collinear points, got {Q}",
            hint="use a grid with rows and columns of at least 4 points, in several views or lines",
        )
    if residual not in ("sampson", "paper"):
        raise InputError(f"unknown centre residual {residual!r}; use sampson or paper")
    span = float(np.ptp(P.reshape(-1, 2), 0).max()) or 1.0
    if exclude_radius is None:
        exclude_radius = 0.05 * float(np.hypot(*np.ptp(P.reshape(-1, 2), 0)))
    o = o0.copy()
    fit = None
    passes = max_passes
    keep = np.ones(Q, dtype=bool)
    w = None
    for _ in range(passes):
        far = far_from_centre(P, o, exclude_radius)
        if far.sum() < 2:
            raise InputError(
                f"only {int(far.sum())} quadruples lie on lines farther than {exclude_radius:.3g} px from the "
                "distortion centre; at least 2 are needed",
                hint="use images whose grid lines reach the image border, or lower min_line_distance",
            )
        if residual == "sampson":
            gn = _conic_gradient_norm(P, c, o)
            keep = far & (gn > 1e-12 * np.median(gn))
            w = np.where(keep, 1.0 / np.where(keep, gn, 1.0), 0.0)

            def fun(x, jac, w=w):
                return cross_ratio_residuals(P, c, x, residual="conic", weights=w, jacobian=jac)
        else:
            f, _, _, _ = _f_terms(P, o)
            mags = np.min(np.abs(np.stack(list(f.values()))), 0)
            keep = far & (mags > 1e-6 * np.median(np.abs(np.stack(list(f.values())))))
            Pk, ck = P[keep], c[keep]

            def fun(x, jac, Pk=Pk, ck=ck):
                return cross_ratio_residuals(Pk, ck, x, residual="paper", jacobian=jac)

        fit = dense_lm(fun, o, max_iterations=max_iterations)
        moved = float(np.linalg.norm(fit.x - o))
        o = fit.x
        if moved < 1e-9 or not np.all(np.isfinite(o)):
            break
    J = fit.jacobian
    r = fit.residuals
    n_used = int(keep.sum())
    # RMS over the quadruples used (excluded ones carry weight 0), with 2 degrees of freedom removed
    rms = float(np.sqrt(np.sum(r**2) / max(n_used - 2, 1)))
    floor = 1e-12 * (span if residual == "sampson" else 1.0)
    H = J.T @ J
    ev = np.linalg.eigvalsh(H) if np.all(np.isfinite(H)) else np.array([0.0, 0.0])
    cond = float(ev[-1] / ev[0]) if ev[0] > 0 else np.inf
    try:
        cov = np.linalg.inv(H) if ev[0] > 1e-300 else np.full((2, 2), np.inf)
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.inf)
    std = np.sqrt(np.abs(np.diag(cov))) * max(rms, floor)
    determined = bool(
        np.all(np.isfinite(std))
        and np.all(np.isfinite(o))
        and float(std.max()) <= max_centre_std
        and float(np.linalg.norm(o - o0)) <= 2.0 * span
        and cond < 1e14
    )
    msg = ""
    if not determined:
        moved = float(np.linalg.norm(o - o0)) if np.all(np.isfinite(o)) else np.inf
        if moved > 2.0 * span:
            why = f"the search moved {moved:.3g} px from its start, more than twice the extent of the points"
        elif np.all(np.isfinite(std)) and cond < 1e14 and float(std.max()) > max_centre_std:
            why = f"its implied std is above max_centre_std = {max_centre_std:.3g} px"
        else:
            why = "the cross ratios do not locate it (singular normal equations)"
        msg = f"distortion centre undetermined (implied std {std.max():.3g} px, condition {cond:.3g}): {why}"
        o = o0.copy()
    return CentreFit(o, std, rms, cond, determined, fit.iterations, fit.converged, n_used, residual, msg, keep.copy())
