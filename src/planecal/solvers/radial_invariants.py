"""Explicit radial-distortion correction by projective invariants (Wei & Ma 1994, §IV).

docs/methods/radial_invariants.md steps A-D; model docs/conventions.md §5.4 (pure radial correction in the
frame buffer about a distortion centre ``(u0~, v0~)``, coefficient ``k1'`` in px^-2 and scale
factor ``k = d_x/d_y``). No pose, focal length or plane position is needed: any set of images of
a grid works, its rows and columns being the collinear sets.

**Step A, distortion centre (eqs. 40-43).** Four collinear world points at positions
``t1 < t2 < t3 < t4`` have the cross ratio ``c = (t3 - t1)(t4 - t2)/((t4 - t3)(t2 - t1))``; the
pencil of their distorted images seen from the centre has the same cross ratio::

    F = c - f13 f24/(f34 f12) = 0,   f_ij = (u_j - u0~)(v_i - v0~) - (u_i - u0~)(v_j - v0~)  (eq. 43)

``f_ij`` is affine in the centre (``d f_ij/d u0~ = v_j - v_i``, ``d f_ij/d v0~ = u_i - u_j``), so
each quadruple constrains the centre to the conic ``R = c f34 f12 - f13 f24 = 0`` through its
four points. Two residuals are offered: the paper's ``F`` (``centre_residual="paper"``) and the
default ``"sampson"``: ``R / |grad_p R|``, the conic residual divided by its gradient with
respect to the eight image coordinates (a first-order pixel distance; weights recomputed
between passes until the centre moves less than 1e-9 px). The Sampson form weighs each
quadruple by its sensitivity to pixel noise, so quadruples on lines near the centre (where all
``f_ij -> 0``) no longer dominate, and its RMS is in pixels. Both vanish at the true centre.
Solved by Levenberg-Marquardt from the frame centre with analytic derivatives. Without
distortion ``F = 0`` for any centre: the 2x2 normal matrix is singular and the centre is
reported as undetermined (``centre_determined = False``, centre kept at the start) instead of
returning an arbitrary point.

**Step B, k1' and k (eqs. 44-47).** With ``du = u - u0~``, ``dv = v - v0~`` the corrected points
``ubar = u + k1' du (k^2 du^2 + dv^2)``, ``vbar = v + k1' dv (k^2 du^2 + dv^2)`` (eqs. 48-49) of
three collinear world points must be collinear (eq. 46)::

    F = (ubar3 - ubar1)(vbar2 - vbar1) - (ubar2 - ubar1)(vbar3 - vbar1) = 0

normalised by ``|pbar3 - pbar1|`` (the pixel distance of ``pbar2`` from the chord). Gauss-Newton
/ LM from ``(k1', k) = (0, 1)``: at ``k1' = 0``, ``dF/dk = 0`` and the first step updates ``k1'``
alone (eq. 47, the paper's special first step). ``parametrisation="alpha-beta"`` solves instead
for ``alpha = k1' k^2``, ``beta = k1'``, in which the corrected points are linear and no special
step is needed; ``k = sqrt(alpha/beta)``.

**Step C (eqs. 48-49):** :meth:`RadialCorrection.correct`. **Step D (C'M-matrix):**
:func:`cm_matrix` runs the M-matrix (docs/methods/baselines.md §B4) on the corrected points.

**Extension (docs/methods/radial_invariants.md §6, not in the paper):** ``refine=True``
re-estimates ``(u0~, v0~, k1', k)`` jointly over the Sampson cross-ratio residuals and the collinearity residuals.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._errors import FileFormatError, InputError
from .._perf import single_threaded_blas
from .._util import check_bool, check_int, read_json, write_json
from ..geometry.pose import Pose
from ..models import radial_correction as _radial_correction  # noqa: F401  (registers the model)
from ..models.camera import Camera
from ..models.radial_correction import radial_correct, radial_distort
from ..observations import Observations
from ..optim.dense import dense_lm
from .mmatrix import MMatrixEstimate, estimate_mmatrix, known_plane_points, linear_result
from .results import CalibrationResult

__all__ = [
    "CollinearSet",
    "CentreFit",
    "KFit",
    "grid_lines",
    "RadialCorrection",
    "RadialDiagnostics",
    "estimate_radial_correction",
    "estimate_distortion_centre",
    "estimate_k1_k",
    "line_bending",
    "cross_ratio_residuals",
    "collinearity_residuals",
    "quadruples",
    "triplets",
    "cm_matrix",
    "CMMatrixResult",
    "CorrectedPosedCamera",
    "RADIAL_FORMAT",
    "RADIAL_VERSION",
]

RADIAL_FORMAT = "planecal-radial-correction"
RADIAL_VERSION = 1


# ---------------------------------------------------------------------------------------------
# collinear sets
@dataclass
class CollinearSet:
    """Image points of collinear world points, ordered along the line.

    Attributes
    ----------
    view
        Name of the view the points come from.
    kind
        ``"row"`` (points sharing a board Y), ``"column"`` (sharing a board X) or ``"given"``.
    image_points
        (n, 2) measured pixels, ordered by ``t``.
    t
        (n,) increasing positions along the world line (board units).
    index
        (n,) indices of the points in the view.
    """

    view: str
    kind: str
    image_points: np.ndarray
    t: np.ndarray
    index: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    @property
    def label(self) -> str:
        return f"{self.view}:{self.kind}"


def _group(keys: np.ndarray) -> list[np.ndarray]:
    """Indices of the rows of ``keys`` (N, k) that are equal, one array per group."""
    if len(keys) == 0:
        return []
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(inv, kind="stable")
    bounds = np.flatnonzero(np.diff(inv[order])) + 1
    return np.split(order, bounds)


def grid_lines(observations: Observations, *, min_points: int = 3) -> list[CollinearSet]:
    """Rows and columns of a grid target in every view, from the board coordinates.

    Points of a view that share a board ``Y`` (and ``Z``) form a row, ordered by ``X``; points
    sharing ``X`` (and ``Z``) form a column, ordered by ``Y``. Only lines with at least
    ``min_points`` points are returned.
    """
    out: list[CollinearSet] = []
    for v in observations.views:
        P = v.object_points
        scale = max(float(np.abs(P).max(initial=0.0)), 1.0)
        q = np.round(P / (scale * 1e-9)).astype(np.int64)
        for kind, key_cols, t_col in (("row", [1, 2], 0), ("column", [0, 2], 1)):
            for idx in _group(q[:, key_cols]):
                if len(idx) < min_points:
                    continue
                t = P[idx, t_col]
                o = np.argsort(t, kind="stable")
                idx = idx[o]
                t = t[o]
                if np.any(np.diff(t) <= 0):
                    continue  # repeated points: not a proper line
                out.append(CollinearSet(v.name, kind, v.image_points[idx].copy(), t.copy(), idx))
    return out


def _explicit_lines(observations: Observations, lines) -> list[CollinearSet]:
    out: list[CollinearSet] = []
    names = observations.names
    for j, item in enumerate(lines):
        if isinstance(item, CollinearSet):
            out.append(item)
            continue
        try:
            view, idx = item
        except (TypeError, ValueError):
            raise InputError(
                f"line {j}: expected a CollinearSet or a (view, point indices) pair, got {item!r}"
            ) from None
        if isinstance(view, str | np.str_):
            if view not in names:
                raise InputError(f"line {j}: no view named {view!r}")
            v = observations.views[names.index(view)]
        else:
            v = observations.views[int(view)]
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        if len(idx) < 3 or idx.min() < 0 or idx.max() >= len(v):
            raise InputError(f"line {j}: needs at least 3 valid point indices of view {v.name!r}")
        P = v.object_points[idx]
        c = P.mean(0)
        _, s, Vt = np.linalg.svd(P - c)
        if s[0] <= 0 or s[1] > 1e-9 * s[0]:
            raise InputError(f"line {j}: the board points of view {v.name!r} are not collinear")
        t = (P - c) @ Vt[0]
        o = np.argsort(t)
        t = t[o] - t[o][0]
        if np.any(np.diff(t) <= 0):
            raise InputError(f"line {j}: repeated points")
        out.append(CollinearSet(v.name, "given", v.image_points[idx[o]].copy(), t, idx[o]))
    return out


def quadruples(lines: Sequence[CollinearSet], mode: str = "spread", min_points: int = 4):
    """Point quadruples for the cross ratio and their world cross ratios.

    ``mode="spread"``: one quadruple per line, indices ``0, n//3, 2n//3, n-1`` (the paper's
    "as distant as possible"); ``"strided"``: ``n//4`` disjoint quadruples
    ``j, j+s, j+2s, j+3s`` with ``s = (n - n//4)//3``.

    Returns
    -------
    P
        (Q, 4, 2) image points.
    c
        (Q,) cross ratios ``(t3 - t1)(t4 - t2)/((t4 - t3)(t2 - t1))``.
    line
        (Q,) index of the line of each quadruple.
    """
    if mode not in ("spread", "strided"):
        raise InputError(f"unknown quadruple mode {mode!r}; use spread or strided")
    Ps, cs, ls = [], [], []
    for i, ln in enumerate(lines):
        n = len(ln)
        if n < max(4, min_points):
            continue
        if mode == "spread":
            sel = np.array([[0, n // 3, (2 * n) // 3, n - 1]])
        else:
            m = n // 4
            s = (n - m) // 3
            sel = np.arange(m)[:, None] + s * np.arange(4)[None, :]
        t = ln.t[sel]
        c = (t[:, 2] - t[:, 0]) * (t[:, 3] - t[:, 1]) / ((t[:, 3] - t[:, 2]) * (t[:, 1] - t[:, 0]))
        Ps.append(ln.image_points[sel])
        cs.append(c)
        ls.append(np.full(len(sel), i))
    if not Ps:
        return np.zeros((0, 4, 2)), np.zeros(0), np.zeros(0, dtype=np.int64)
    return np.concatenate(Ps), np.concatenate(cs), np.concatenate(ls)


def triplets(lines: Sequence[CollinearSet], mode: str = "all"):
    """Point triplets for the collinearity condition.

    ``mode="all"``: ``(0, i, n-1)`` for every interior ``i``; ``"middle"``: ``(0, n//2, n-1)``.

    Returns
    -------
    P
        (T, 3, 2) image points.
    line
        (T,) index of the line of each triplet.
    """
    if mode not in ("all", "middle"):
        raise InputError(f"unknown triplet mode {mode!r}; use all or middle")
    Ps, ls = [], []
    for i, ln in enumerate(lines):
        n = len(ln)
        if n < 3:
            continue
        mid = np.arange(1, n - 1) if mode == "all" else np.array([n // 2])
        sel = np.stack([np.zeros_like(mid), mid, np.full_like(mid, n - 1)], 1)
        Ps.append(ln.image_points[sel])
        ls.append(np.full(len(sel), i))
    if not Ps:
        return np.zeros((0, 3, 2)), np.zeros(0, dtype=np.int64)
    return np.concatenate(Ps), np.concatenate(ls)


# ---------------------------------------------------------------------------------------------
# step A: cross ratio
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


def _conic_gradient_norm(P: np.ndarray, c: np.ndarray, o) -> np.ndarray:
    """``|grad_p R|`` of ``R = c f34 f12 - f13 f24`` w.r.t. the 8 image coordinates."""
    f, _, a, b = _f_terms(P, o)
    Q = len(P)
    g = np.zeros((Q, 4, 2))

    def add(i, j, coef):  # coef * grad f_ij
        g[:, i, 0] += coef * -b[:, j]
        g[:, i, 1] += coef * a[:, j]
        g[:, j, 0] += coef * b[:, i]
        g[:, j, 1] += coef * -a[:, i]

    add(2, 3, c * f[(0, 1)])
    add(0, 1, c * f[(2, 3)])
    add(0, 2, -f[(1, 3)])
    add(1, 3, -f[(0, 2)])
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
    chord = P[:, 3] - P[:, 0]
    chord_len = np.maximum(np.hypot(chord[:, 0], chord[:, 1]), 1e-300)
    for _ in range(passes):
        dist = np.abs(chord[:, 0] * (o[1] - P[:, 0, 1]) - chord[:, 1] * (o[0] - P[:, 0, 0])) / chord_len
        far = dist >= exclude_radius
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
    return CentreFit(o, std, rms, cond, determined, fit.iterations, fit.converged, n_used, residual, msg)


# ---------------------------------------------------------------------------------------------
# step B: collinearity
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


# ---------------------------------------------------------------------------------------------
# the correction
@dataclass
class RadialDiagnostics:
    """Diagnostics of :func:`estimate_radial_correction`.

    Attributes
    ----------
    n_lines, n_quadruples, n_triplets
        Data used.
    centre_residual
        ``"sampson"`` (pixels) or ``"paper"`` (dimensionless F).
    centre_rms, centre_condition, centre_std, centre_iterations
        Step A: residual RMS, condition number of ``J^T J``, implied standard deviation of
        ``(u0~, v0~)`` (pixels), iterations.
    centre_determined
        False when the data do not determine the centre (then ``centre`` is the start).
    k_rms, k_condition, k_std, k_iterations
        Step B: collinearity RMS (pixels), condition number (Jacobi-scaled), standard
        deviations of ``(k1', k)``.
    distortion_detected, k_determined
        Significance of ``k1'`` (3 sigma) and of ``k``.
    refined
        True if the joint refinement (docs/methods/radial_invariants.md §6 extension) was run; ``joint_rms`` its RMS and
        ``joint_std`` the standard deviations of ``(u0~, v0~, k1', k)``.
    line_labels, line_rms_before, line_rms_after
        Per collinear set (``view:row``/``view:column``): RMS distance (pixels) of its points
        from their total-least-squares line, before and after correction.
    messages
        Warnings (undetermined centre, no distortion...).
    line_bend_rms, line_noise_rms, lines_bent
        Straightness test of the collinear sets before correction (:func:`line_bending`): RMS
        distance from straight lines, noise RMS (cubic fits), and whether they bend beyond the
        noise. "No measurable radial distortion" is only said when they do not.
    """

    n_lines: int
    n_quadruples: int
    n_triplets: int
    centre_residual: str
    centre_rms: float
    centre_condition: float
    centre_std: list[float]
    centre_iterations: int
    centre_determined: bool
    k_rms: float
    k_condition: float
    k_std: list[float]
    k_iterations: int
    distortion_detected: bool
    k_determined: bool
    parametrisation: str
    refined: bool = False
    joint_rms: float | None = None
    joint_std: list[float] | None = None
    line_labels: list[str] = field(default_factory=list)
    line_rms_before: list[float] = field(default_factory=list)
    line_rms_after: list[float] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    line_bend_rms: float | None = None
    line_noise_rms: float | None = None
    lines_bent: bool | None = None

    @property
    def collinearity_rms_after(self) -> float:
        """RMS over all lines of the per-line RMS after correction (pixels)."""
        a = np.asarray(self.line_rms_after)
        return float(np.sqrt(np.mean(a * a))) if a.size else 0.0

    @property
    def collinearity_rms_before(self) -> float:
        a = np.asarray(self.line_rms_before)
        return float(np.sqrt(np.mean(a * a))) if a.size else 0.0

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        return {k: (_finite_or_none(v)) for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> RadialDiagnostics:
        d = dict(d)
        for k in ("centre_std", "k_std", "joint_std"):
            if d.get(k) is not None:
                d[k] = [np.inf if x is None else float(x) for x in d[k]]
        for k in ("centre_condition", "k_condition"):
            if d.get(k) is None:
                d[k] = np.inf
        return cls(**d)


def _finite_or_none(v):
    if isinstance(v, float | np.floating):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, list | tuple | np.ndarray):
        return [_finite_or_none(x) for x in v]
    if isinstance(v, np.bool_):
        return bool(v)
    return v


LINE_BEND_P_VALUE = 1e-3
"""Significance level of the straightness test of :func:`line_bending`."""


def line_bending(sets: Sequence[CollinearSet]) -> tuple[float, float, bool]:
    """Are the collinear sets bent beyond their own noise?

    Each set of ``n >= 5`` points is expressed in the frame of its total-least-squares line
    (``t`` along, ``d`` across) and ``d`` is fitted by a line (2 parameters) and by a cubic in
    ``t`` (4 parameters: the bow of radial distortion is even and odd in ``t``). Pooled over
    the sets, the cubic's residual gives the noise and the F test of the two extra terms
    decides whether the sets bend (p < :data:`LINE_BEND_P_VALUE`).

    Returns
    -------
    bend_rms
        RMS distance of the points from their straight lines (pixels).
    noise_rms
        RMS residual of the cubic fits, corrected for their degrees of freedom (pixels).
    bent
        True if the bending is significant.
    """
    from scipy.stats import f as f_dist

    rss1 = rss3 = 0.0
    n1 = n3 = n_pts = 0
    for ln in sets:  # one small least-squares fit per line (not per point)
        P = ln.image_points
        if len(P) < 5:
            continue
        c = P - P.mean(0)
        _, _, vt = np.linalg.svd(c, full_matrices=False)
        t, d = c @ vt[0], c @ vt[1]
        t = t / max(float(np.abs(t).max()), 1e-300)
        A = np.vander(t, 4, increasing=True)
        r1 = d - A[:, :2] @ np.linalg.lstsq(A[:, :2], d, rcond=None)[0]
        r3 = d - A @ np.linalg.lstsq(A, d, rcond=None)[0]
        rss1 += float(r1 @ r1)
        rss3 += float(r3 @ r3)
        n1 += len(P) - 2
        n3 += len(P) - 4
        n_pts += len(P)
    if n3 <= 0:
        return float("nan"), float("nan"), False
    bend = float(np.sqrt(rss1 / n_pts))
    noise = float(np.sqrt(rss3 / n3))
    if rss3 <= 1e-30 * max(rss1, 1e-300):  # exactly cubic (noise-free): bent iff rss1 > 0 measurably
        return bend, noise, bool(rss1 > 1e-20 * n_pts)
    F = ((rss1 - rss3) / (n1 - n3)) / (rss3 / n3)
    return bend, noise, bool(f_dist.sf(F, n1 - n3, n3) < LINE_BEND_P_VALUE)


def _line_rms(pts: np.ndarray) -> float:
    c = pts - pts.mean(0)
    s = np.linalg.svd(c, compute_uv=False)
    return float(s[-1] / np.sqrt(len(pts)))


@dataclass
class RadialCorrection:
    """Correction parameters ``(u0~, v0~, k1', k)`` of the explicit radial model (eqs. 48-49).

    Attributes
    ----------
    centre
        (2,) distortion centre ``(u0~, v0~)`` (pixels).
    k1p
        ``k1'`` (px^-2).
    k
        Scale factor ``d_x/d_y``.
    image_size
        ``(width, height)`` of the images the correction was estimated on, or None.
    diagnostics
        :class:`RadialDiagnostics` of the estimation, or None.
    """

    centre: np.ndarray
    k1p: float
    k: float
    image_size: tuple[int, int] | None = None
    diagnostics: RadialDiagnostics | None = None

    def __post_init__(self) -> None:
        self.centre = np.asarray(self.centre, dtype=np.float64).reshape(2)
        self.k1p = float(self.k1p)
        self.k = float(self.k)
        if not (np.all(np.isfinite(self.centre)) and np.isfinite(self.k1p) and np.isfinite(self.k) and self.k > 0):
            raise InputError(
                f"invalid radial correction: centre {self.centre.tolist()}, k1' {self.k1p}, k {self.k}"
            )

    def correct(self, pixels) -> np.ndarray:
        """Ideal pixels ``(..., 2)`` of measured pixels (eqs. 48-49)."""
        return radial_correct(pixels, self.centre, self.k1p, self.k)

    def distort(self, ideal):
        """Measured pixels whose correction is ``ideal`` ``(..., 2)`` (radial cubic); ``(pixels, valid)``."""
        return radial_distort(ideal, self.centre, self.k1p, self.k)

    def displacement(self, pixels) -> np.ndarray:
        """Correction vectors ``correct(m) - m`` (..., 2) in pixels."""
        m = np.asarray(pixels, dtype=np.float64)
        return self.correct(m) - m

    def to_dict(self) -> dict:
        d = {
            "format": RADIAL_FORMAT,
            "version": RADIAL_VERSION,
            "centre": self.centre.tolist(),
            "k1p": self.k1p,
            "k": self.k,
            "model": "ubar = u + k1p du (k^2 du^2 + dv^2), vbar = v + k1p dv (k^2 du^2 + dv^2), "
            "du = u - centre[0], dv = v - centre[1] (Wei & Ma 1994, eqs. 48-49)",
        }
        if self.image_size is not None:
            d["image_size"] = list(self.image_size)
        if self.diagnostics is not None:
            d["diagnostics"] = self.diagnostics.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict, where: str = "radial correction") -> RadialCorrection:
        if not isinstance(d, dict):
            raise FileFormatError(f"{where}: expected a JSON object")
        if d.get("format") != RADIAL_FORMAT:
            raise FileFormatError(f"{where}: format is {d.get('format')!r}, expected {RADIAL_FORMAT!r}")
        if d.get("version") != RADIAL_VERSION:
            raise FileFormatError(f"{where}: unsupported version {d.get('version')!r} (this planecal reads 1)")
        for old, new in (("center", "centre"), ("k1", "k1p")):
            if old in d and new not in d:
                raise FileFormatError(f"{where}: field {old!r} is called {new!r}")
        try:
            diag = d.get("diagnostics")
            return cls(
                np.asarray(d["centre"], dtype=np.float64),
                float(d["k1p"]),
                float(d["k"]),
                None if d.get("image_size") is None else tuple(int(x) for x in d["image_size"]),
                None if diag is None else RadialDiagnostics.from_dict(diag),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise FileFormatError(f"{where}: malformed radial correction ({exc})") from None

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write the ``planecal-radial-correction`` JSON file atomically."""
        return write_json(path, self.to_dict(), force=force)

    @classmethod
    def load(cls, path: str | os.PathLike) -> RadialCorrection:
        """Read a file written by :meth:`save`."""
        return cls.from_dict(read_json(path), str(path))


def _joint_fun(Pq, cq, wq, T):
    def fun(x, jac):
        o = x[:2]
        if not jac:
            r1 = cross_ratio_residuals(Pq, cq, o, residual="conic", weights=wq)
            r2 = collinearity_residuals(T, o, x[2], x[3])
            return np.concatenate([r1, r2])
        r1, J1 = cross_ratio_residuals(Pq, cq, o, residual="conic", weights=wq, jacobian=True)
        r2, J2 = collinearity_residuals(T, o, x[2], x[3], jacobian=True)
        J1f = np.concatenate([J1, np.zeros((len(r1), 2))], 1)
        return np.concatenate([r1, r2]), np.concatenate([J1f, J2], 0)

    return fun


@single_threaded_blas
def estimate_radial_correction(
    observations: Observations,
    *,
    lines: Sequence | None = None,
    centre0=None,
    quadruple_mode: str = "spread",
    triplet_mode: str = "all",
    centre_residual: str = "sampson",
    parametrisation: str = "paper",
    min_line_distance: float = 0.1,
    max_centre_std: float | None = None,
    refine: bool = False,
    max_iterations: int = 100,
) -> RadialCorrection:
    """Explicit radial correction from collinear sets (Wei & Ma 1994 §IV, steps A-C).

    Parameters
    ----------
    observations
        Images of a grid target (plane poses not needed; several views are pooled).
    lines
        Collinear sets: :class:`CollinearSet` objects or ``(view name or index, point indices)``
        pairs. Default: the rows and columns of every view (:func:`grid_lines`).
    centre0
        Start of the centre search (pixels); default the frame centre ``((W-1)/2, (H-1)/2)``.
    quadruple_mode, triplet_mode
        See :func:`quadruples` and :func:`triplets`.
    centre_residual
        ``"sampson"`` (default) or ``"paper"`` (eq. 43 as printed).
    parametrisation
        ``"paper"`` (``(k1', k)`` with the special first step, eq. 47) or ``"alpha-beta"``.
    min_line_distance
        Step A uses only lines whose chord passes at least this fraction of the half image
        diagonal from the current centre (the paper's "border lines"; 0 keeps all lines). With
        noise, lines through the centre pull the solution onto themselves; 0.1 removes that
        bias on the synthetic replica (docs/methods/radial_invariants.md).
    max_centre_std
        Implied centre standard deviation (pixels) above which the centre is declared
        undetermined; default 10 % of the image diagonal.
    refine
        Joint refinement of ``(u0~, v0~, k1', k)`` over both residual sets (docs/methods/radial_invariants.md §6; an
        extension, not in the paper).

    Returns
    -------
    RadialCorrection
        With :class:`RadialDiagnostics`.

    Raises
    ------
    InputError
        Too few collinear sets (fewer than 2 quadruples of >= 4 points, or 2 triplets).
    """
    if not isinstance(observations, Observations):
        raise InputError(f"expected Observations, got {type(observations).__name__}")
    refine = check_bool(refine, "refine")
    check_int(max_iterations, "max_iterations", minimum=1)
    if not (isinstance(min_line_distance, int | float | np.number) and not isinstance(min_line_distance, bool)
            and 0.0 <= min_line_distance < 1.0):
        raise InputError(
            f"min_line_distance must be a fraction in [0, 1) of the half diagonal, got {min_line_distance!r}")
    W, H = observations.image_size
    o0 = np.array([(W - 1) / 2.0, (H - 1) / 2.0]) if centre0 is None else np.asarray(centre0, float).reshape(2)
    diag = float(np.hypot(W, H))
    if max_centre_std is None:
        max_centre_std = 0.1 * diag
    if not (np.all(np.isfinite(o0)) and -0.5 * W <= o0[0] <= 1.5 * W and -0.5 * H <= o0[1] <= 1.5 * H):
        raise InputError(
            f"centre0 {tuple(float(x) for x in o0)} lies far outside the {W} x {H} image: the distortion "
            "centre of a lens is near the image centre, and the search only converges from nearby",
            hint="start at the image centre (the default) or at a point inside the image",
        )
    sets = grid_lines(observations, min_points=3) if lines is None else _explicit_lines(observations, lines)
    if not sets:
        raise InputError(
            "no collinear sets of at least 3 points in the observations",
            hint="the target needs rows and columns of points (a grid), or pass lines= explicitly",
        )
    Pq, cq, _ = quadruples(sets, quadruple_mode)
    if len(cq) < 2:
        raise InputError(
            f"the distortion centre needs at least 2 collinear sets of >= 4 points, found {len(cq)} "
            f"(of {len(sets)} sets of >= 3 points)",
            hint="use a grid with rows and columns of at least 4 points (points on a single line do "
            "not determine the centre)",
        )
    Tp, _ = triplets(sets, triplet_mode)
    bend_rms, noise_rms, bent = line_bending(sets)
    straight = (f"the lines bend by {bend_rms:.3g} px RMS against {noise_rms:.3g} px of noise, so radial distortion "
                "IS measurable" if bent else "the lines are straight to their noise level (no measurable radial "
                "distortion)")
    messages: list[str] = []
    cf = estimate_distortion_centre(
        Pq,
        cq,
        o0,
        residual=centre_residual,
        exclude_radius=min_line_distance * diag / 2,
        max_centre_std=max_centre_std,
        max_iterations=max_iterations,
    )
    if cf.message:
        messages.append(f"{cf.message}; {straight}" + ("" if not bent else
                        ": the centre is left at the start point, the correction may be poor"))
    kf = estimate_k1_k(Tp, cf.centre, parametrisation=parametrisation, max_iterations=max_iterations)
    centre_determined = cf.determined
    if cf.determined and not kf.distortion_detected:
        # no significant distortion: whatever point step A converged to is not a centre
        centre_determined = False
        messages.append(
            f"distortion centre undetermined: k1' is not significant; {straight}; the centre is left at the "
            "start point and the correction is near the identity"
        )
        kf = estimate_k1_k(Tp, o0, parametrisation=parametrisation, max_iterations=max_iterations)
    if kf.message:
        messages.append(kf.message)
    centre = cf.centre if centre_determined else o0.copy()
    k1p, k = kf.k1p, kf.k
    refined = False
    joint_rms = joint_std = None
    if refine and centre_determined and kf.distortion_detected:
        gn = _conic_gradient_norm(Pq, cq, centre)
        ok = gn > 1e-12 * np.median(gn)
        wq = np.where(ok, 1.0 / np.where(ok, gn, 1.0), 0.0)
        x = np.r_[centre, k1p, k]
        for _ in range(10):
            fit = dense_lm(_joint_fun(Pq, cq, wq, Tp), x, max_iterations=max_iterations)
            moved = float(np.linalg.norm(fit.x[:2] - x[:2]))
            x = fit.x
            gn = _conic_gradient_norm(Pq, cq, x[:2])
            ok = gn > 1e-12 * np.median(gn)
            wq = np.where(ok, 1.0 / np.where(ok, gn, 1.0), 0.0)
            if moved < 1e-9:
                break
        centre, k1p, k = x[:2].copy(), float(x[2]), abs(float(x[3]))
        refined = True
        joint_rms = fit.rms
        joint_std = fit.std.tolist()
    labels = [ln.label for ln in sets]
    before = [_line_rms(ln.image_points) for ln in sets]
    after = [_line_rms(radial_correct(ln.image_points, centre, k1p, k)) for ln in sets]
    diag_rec = RadialDiagnostics(
        n_lines=len(sets),
        n_quadruples=cf.n_quadruples,
        n_triplets=kf.n_triplets,
        centre_residual=centre_residual,
        centre_rms=cf.rms,
        centre_condition=cf.condition,
        centre_std=cf.std.tolist() if centre_determined else [np.inf, np.inf],
        centre_iterations=cf.iterations,
        centre_determined=centre_determined,
        k_rms=kf.rms,
        k_condition=kf.condition,
        k_std=kf.std.tolist(),
        k_iterations=kf.iterations,
        distortion_detected=kf.distortion_detected,
        k_determined=kf.k_determined,
        parametrisation=parametrisation,
        refined=refined,
        joint_rms=joint_rms,
        joint_std=joint_std,
        line_labels=labels,
        line_rms_before=before,
        line_rms_after=after,
        messages=messages,
        line_bend_rms=bend_rms,
        line_noise_rms=noise_rms,
        lines_bent=bent,
    )
    return RadialCorrection(centre, k1p, k, observations.image_size, diag_rec)


# ---------------------------------------------------------------------------------------------
# step D: C'M-matrix
@dataclass
class CorrectedPosedCamera:
    """A pinhole camera on radially corrected pixels, with a pose: the C'M-matrix camera.

    Implements :class:`~planecal.models.LineOfSight`: :meth:`rays` and :meth:`project_world`.

    Attributes
    ----------
    correction
        The explicit radial correction applied to the measured pixels first.
    camera
        Pinhole intrinsics on the corrected pixels.
    cam_from_world
        Camera pose.
    """

    correction: RadialCorrection
    camera: Camera
    cam_from_world: Pose

    def rays(self, pixels):
        """Lines of sight ``(origins, unit directions, valid)`` in the world frame of pixels ``(..., 2)``."""
        ideal = self.correction.correct(pixels)
        d_cam, valid = self.camera.backproject(ideal)
        R, t = self.cam_from_world.R, self.cam_from_world.t
        d = d_cam @ R
        origin = np.broadcast_to(-R.T @ t, d.shape).copy()
        return origin, d, valid

    def project_world(self, points):
        """Measured (distorted) pixels ``(..., 2)`` of world points ``(..., 3)``."""
        ideal = self.camera.project(self.cam_from_world.apply(points))
        m, _ = self.correction.distort(ideal)
        return m


@dataclass
class CMMatrixResult:
    """Outcome of :func:`cm_matrix`.

    Attributes
    ----------
    correction
        The radial correction used.
    mmatrix
        The M-matrix estimate on the corrected points.
    result
        :class:`CalibrationResult` (``method="cm-matrix"``): ``camera`` is the pinhole camera
        of the *corrected* pixels; residuals, ``rms`` and ``per_view_rms`` are in measured
        pixels (``distort(project(X)) - m``); ``options["radial_correction"]`` holds the
        correction, so the file is self-contained.
    """

    correction: RadialCorrection
    mmatrix: MMatrixEstimate
    result: CalibrationResult

    def posed_camera(self) -> CorrectedPosedCamera:
        return CorrectedPosedCamera(self.correction, self.result.camera, self.result.cam_from_world)


@single_threaded_blas
def cm_matrix(observations: Observations, correction: RadialCorrection) -> CMMatrixResult:
    """C'M-matrix: the M-matrix (docs/methods/baselines.md §B4) on radially corrected points.

    docs/methods/radial_invariants.md §5.

    Parameters
    ----------
    observations
        Views with known plane transforms (``world_from_board``), not all coplanar.
    correction
        From :func:`estimate_radial_correction` (possibly on other images).

    Raises
    ------
    InputError
        Unknown plane transforms, coplanar points, too few points.
    """
    world = known_plane_points(observations, "the C'M-matrix method")
    corrected = [correction.correct(v.image_points) for v in observations.views]
    est = estimate_mmatrix(np.concatenate(world), np.concatenate(corrected))
    cam = Camera("pinhole", [est.alpha_u, est.alpha_v, est.u0, est.v0, 0.0], observations.image_size)
    pose = est.cam_from_world
    res = []
    for v, X in zip(observations.views, world):
        m, _ = correction.distort(cam.project(pose.apply(X)))
        res.append(m - v.image_points)
    result = linear_result(
        observations,
        cam,
        pose,
        res,
        method="cm-matrix",
        n_unknowns=10,
        init={"mmatrix": est.to_dict()},
        options={
            "std": "not available: the M-matrix is a linear closed form (NaN)",
            "image_points": "the camera applies to pixels corrected by radial_correction (eqs. 48-49)",
            "radial_correction": correction.to_dict(),
        },
    )
    return CMMatrixResult(correction, est, result)
