"""Plane-to-image homographies: normalised DLT and robust refinement, batched over views.

docs/conventions.md §6. A homography ``H`` maps plane points ``(X, Y, 1)`` to image points
``(u, v, 1)`` up to scale: ``u = (h1 X + h2 Y + h3)/(h7 X + h8 Y + h9)``, etc.

Every function works on a batch of ``V`` views padded to a common point count ``N``:
``src (V, N, 2)``, ``dst (V, N, 2)`` and a boolean ``mask (V, N)`` marking the real points.
A single view may be passed without the leading dimension.

Implementation note: the 9x9 normal matrices of the DLT and of the Gauss-Newton refinement
have the block structure ``[[S0, 0, -Su], [0, S0, -Sv], [-Su, -Sv, Sq]]`` with weighted
second moments ``S = sum w p p^T`` of ``p = (X, Y, 1)``; they are built from the six
products of p instead of from the 2N x 9 design matrix.

Why the refinement has its own Levenberg-Marquardt loop (and not ``optim.lm``): it solves V
independent 9-parameter problems at once, each step one batched ``(V, 9, 9)`` solve with a
damping and a stop flag per view, where ``optim.lm.levenberg_marquardt`` solves one problem with
one scalar damping over a Schur-eliminated system (running it per view would be a Python loop
over views in the hot path of every calibration). The gauge ``||H||_F = 1`` is held by the
augmented normal matrix ``J^T J + h h^T`` and a renormalisation, not by a retraction; and
geometry sits below optim in the layer order. Its damping schedule is Marquardt's (1963):
``lambda * diag(A)`` on the unscaled normal matrix, divided by 10 on an accepted step and
multiplied by 10 on a rejected one (``_LAMBDA_*`` below); ``optim.lm`` uses Nielsen's gain-ratio
update on the Jacobi-scaled system, which needs the predicted reduction of every step. Either
schedule would serve; Marquardt's is kept here because it converges in a few steps on 9 unknowns
started at the DLT, and because every solver starts from these homographies, so another
schedule would move every downstream figure at the level of the stopping tolerance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._errors import DegenerateGeometryError, InputError
from .normalise import similarity_normaliser

__all__ = [
    "HomographyFit",
    "apply_homography",
    "homography_dlt",
    "refine_homographies",
    "estimate_homographies",
]


@dataclass
class HomographyFit:
    """Result of :func:`estimate_homographies`.

    Attributes
    ----------
    H
        (V, 3, 3) homographies, Frobenius norm 1, sign chosen so that the observed points have
        positive projective depth ``(H (X, Y, 1))_3 > 0`` (cheirality, docs/conventions.md §6).
    rms
        (V,) RMS reprojection error over inliers, pixels (sqrt of mean squared residual norm).
    inliers
        (V, N) boolean; False for padding and for points rejected as mismatches.
    residuals
        (V, N, 2) image residuals ``observed - H(src)`` in pixels (0 on padding).
    """

    H: np.ndarray
    rms: np.ndarray
    inliers: np.ndarray
    residuals: np.ndarray


def _views(idx, names) -> str:
    """``views [8]`` (batch positions) or, given the views' ``names``, ``view 'left08.jpg'``
    (the first five names and how many more): how the refusals name the views."""
    idx = [int(i) for i in idx]
    if names is None:
        return f"views {idx}"
    shown = ", ".join(repr(str(names[i])) for i in idx[:5]) + (f" and {len(idx) - 5} more" if len(idx) > 5 else "")
    return f"view{'s' if len(idx) != 1 else ''} {shown}"


def _batch(src, dst, mask, names=None):
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    given = (src.shape, dst.shape)
    single = src.ndim == 2
    if single:
        src, dst = src[None], dst[None]
        mask = None if mask is None else np.asarray(mask, dtype=bool)[None]
    if src.shape != dst.shape or src.ndim != 3 or src.shape[-1] != 2:
        raise InputError(
            f"homography: expected src and dst of shape (V, N, 2) or (N, 2), got {given[0]}, {given[1]}"
        )
    if mask is None:
        mask = np.ones(src.shape[:2], dtype=bool)
    else:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != src.shape[:2]:
            raise InputError(f"homography: expected a mask of shape {src.shape[:2]} (views, points), got {mask.shape}")
    if names is not None and len(names) != src.shape[0]:
        raise InputError(f"homography: {len(names)} names for {src.shape[0]} views")
    # a NaN or infinite coordinate made eigh raise numpy's "Eigenvalues did not converge"; on padding
    # (mask False) it is harmless and set to 0
    bad = ~(np.isfinite(src).all(-1) & np.isfinite(dst).all(-1))
    if np.any(bad & mask):
        views = np.flatnonzero((bad & mask).any(1))
        n = int(np.count_nonzero(bad & mask))
        which = _views(views, names) if names is not None else \
            f"view{'s' if len(views) != 1 else ''} {views.tolist()}"
        raise InputError(f"homography: {n} point{'s' if n != 1 else ''} of {which} "
                         f"{'have' if n != 1 else 'has'} a NaN or infinite coordinate",
                         hint="drop those points (or mark them False in the mask)")
    if np.any(bad):
        src = np.where(mask[..., None], src, 0.0)
        dst = np.where(mask[..., None], dst, 0.0)
    return src, dst, mask, single


def _collinear(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(V,) True where the centred points ``(x, y)`` (V, N) of weights ``w`` (the normalised
    coordinates of :class:`_Prepared`) lie on a line or at one point: their smaller principal spread
    is below 1e-6 of the larger (a board seen edge-on at 89.9 degrees still spans 1.7e-3)."""
    sxx = np.sum(w * x * x, 1)
    syy = np.sum(w * y * y, 1)
    sxy = np.sum(w * x * y, 1)
    half = 0.5 * (sxx + syy)
    rad = np.hypot(0.5 * (sxx - syy), sxy)
    lo, hi = half - rad, half + rad
    return ~(np.sqrt(np.maximum(lo, 0.0)) > 1e-6 * np.sqrt(np.maximum(hi, 0.0)))


def _apply_xy(H: np.ndarray, x: np.ndarray, y: np.ndarray):
    w = H[:, 2, 0, None] * x + H[:, 2, 1, None] * y + H[:, 2, 2, None]
    u = (H[:, 0, 0, None] * x + H[:, 0, 1, None] * y + H[:, 0, 2, None]) / w
    v = (H[:, 1, 0, None] * x + H[:, 1, 1, None] * y + H[:, 1, 2, None]) / w
    return u, v, w


def apply_homography(H: ArrayLike, pts: ArrayLike) -> np.ndarray:
    """Map plane points ``(..., N, 2)`` through ``H (..., 3, 3)``; returns ``(..., N, 2)``."""
    H = np.asarray(H, dtype=np.float64)
    pts = np.asarray(pts, dtype=np.float64)
    x = pts[..., 0]
    y = pts[..., 1]
    w = H[..., 2, 0, None] * x + H[..., 2, 1, None] * y + H[..., 2, 2, None]
    u = (H[..., 0, 0, None] * x + H[..., 0, 1, None] * y + H[..., 0, 2, None]) / w
    v = (H[..., 1, 0, None] * x + H[..., 1, 1, None] * y + H[..., 1, 2, None]) / w
    return np.stack([u, v], -1)


def _products(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The six distinct entries of ``p p^T`` for ``p = (x, y, 1)``: (V, N) -> (V, N, 6)."""
    return np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], -1)


_SYM = np.array([[0, 1, 3], [1, 2, 4], [3, 4, 5]])


def _normal9(prods: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``[[S0, 0, -Su], [0, S0, -Sv], [-Su, -Sv, Sq]]`` from weights (V, 4, N) -> (V, 9, 9).

    ``S_k = sum_n weights[:, k, n] p_n p_n^T``; k = 0..3 are S0, Su, Sv, Sq.
    """
    m = np.matmul(weights, prods)  # (V, 4, 6)
    S = m[:, :, _SYM]  # (V, 4, 3, 3)
    V = S.shape[0]
    M = np.zeros((V, 9, 9))
    M[:, 0:3, 0:3] = S[:, 0]
    M[:, 3:6, 3:6] = S[:, 0]
    M[:, 0:3, 6:9] = -S[:, 1]
    M[:, 6:9, 0:3] = -S[:, 1]
    M[:, 3:6, 6:9] = -S[:, 2]
    M[:, 6:9, 3:6] = -S[:, 2]
    M[:, 6:9, 6:9] = S[:, 3]
    return M


def _fix_sign(H: np.ndarray, x: np.ndarray, y: np.ndarray, mask: np.ndarray) -> np.ndarray:
    w = H[:, 2, 0, None] * x + H[:, 2, 1, None] * y + H[:, 2, 2, None]
    pos = np.sum((w > 0) & mask, 1)
    s = np.where(2 * pos >= mask.sum(1), 1.0, -1.0)
    return H * s[:, None, None]


class _Prepared:
    """Normalised coordinates of a batch, shared by the DLT and the refinement."""

    def __init__(self, src, dst, mask, names=None):
        self.mask = mask
        self.names = names
        self.w = mask.astype(np.float64)
        self.full = bool(mask.all())
        X, Y = np.ascontiguousarray(src[..., 0]), np.ascontiguousarray(src[..., 1])
        U, Vv = np.ascontiguousarray(dst[..., 0]), np.ascontiguousarray(dst[..., 1])
        self.X, self.Y, self.U, self.Vp = X, Y, U, Vv
        self.Ts = similarity_normaliser(src, mask)  # Hartley: centroid 0, mean distance sqrt 2
        self.Td = similarity_normaliser(dst, mask)
        ss, ds = self.Ts[:, 0, 0, None], self.Td[:, 0, 0, None]
        self.x = X * ss + self.Ts[:, 0, 2, None]
        self.y = Y * ss + self.Ts[:, 1, 2, None]
        self.u = U * ds + self.Td[:, 0, 2, None]
        self.v = Vv * ds + self.Td[:, 1, 2, None]
        self.prods = _products(self.x, self.y)
        # image points on a line (or one point): the DLT's null vector is then a singular "homography"
        # onto that line that fits exactly (rms 0), a silent garbage result; plane points so are the
        # DLT's own check (_dlt), named here first so that each message names the right points
        for pts, what in (((self.x, self.y), "plane"), ((self.u, self.v), "image")):
            flat = _collinear(*pts, self.w)
            if flat.any():
                raise DegenerateGeometryError(
                    f"homography: the {what} points of {_views(np.flatnonzero(flat), names)} are collinear or "
                    "coincident",
                    hint="use views in which the target's points span two directions"
                    + ("" if what == "plane" else " in the image (a board seen edge-on, or points detected "
                       "all on one line)"))

    def denormalise(self, Hn: np.ndarray) -> np.ndarray:
        H = np.linalg.inv(self.Td) @ Hn @ self.Ts
        H /= np.linalg.norm(H, axis=(1, 2), keepdims=True)
        return _fix_sign(H, self.X, self.Y, self.mask)

    def normalise(self, H: np.ndarray) -> np.ndarray:
        Hn = self.Td @ H @ np.linalg.inv(self.Ts)
        return Hn / np.linalg.norm(Hn, axis=(1, 2), keepdims=True)


def _dlt(prep: _Prepared, weight: np.ndarray) -> np.ndarray:
    u, v = prep.u, prep.v
    M = _normal9(prep.prods, np.stack([weight, weight * u, weight * v, weight * (u * u + v * v)], 1))
    w, Q = np.linalg.eigh(M)
    # degenerate (collinear) point sets: two (near-)null singular values
    ratio = np.sqrt(np.maximum(w[:, 1], 0.0) / np.maximum(w[:, -1], 1e-300))
    if np.any(ratio < 1e-6):
        bad = np.flatnonzero(ratio < 1e-6)
        raise DegenerateGeometryError(
            f"homography: the plane points of {_views(bad, prep.names)} are collinear or coincident",
            hint="use views in which the target's points span two directions",
        )
    return Q[:, :, 0].reshape(-1, 3, 3)


def homography_dlt(src: ArrayLike, dst: ArrayLike, mask: ArrayLike | None = None, *,
                   names: Sequence[str] | None = None) -> np.ndarray:
    """Normalised DLT (Hartley) for a batch of views.

    Parameters
    ----------
    src
        (V, N, 2) or (N, 2) plane points (any length unit).
    dst
        Same shape, image points in pixels.
    mask
        (V, N) boolean, True for real points; at least 4 per view, not all collinear.
    names
        Optional names of the V views (e.g. ``Observations.names``): the refusals name the views by
        them (``view 'left08.jpg'``) instead of their batch positions (``views [8]``).

    Returns
    -------
    H
        (V, 3, 3) (or (3, 3)), unit Frobenius norm, sign fixed by cheirality.

    Raises
    ------
    InputError
        ``src`` and ``dst`` not of one shape (V, N, 2) or (N, 2), a mask of another shape, a NaN or
        infinite coordinate of a real point, fewer than 4 points in a view.
    DegenerateGeometryError
        The plane or image points of a view are collinear or coincident.
    """
    src, dst, mask, single = _batch(src, dst, mask, names)
    _check_counts(mask, names)
    prep = _Prepared(src, dst, mask, names)
    H = prep.denormalise(_dlt(prep, prep.w))
    return H[0] if single else H


def _check_counts(mask: np.ndarray, names=None) -> None:
    counts = mask.sum(1)
    if np.any(counts < 4):
        bad = np.flatnonzero(counts < 4)
        raise InputError(f"homography: {_views(bad, names)} {'has' if names is not None and len(bad) == 1 else 'have'} "
                         "fewer than 4 points")


# Marquardt's damping schedule of the batched refinement (see the module docstring)
_LAMBDA_START = 1e-4  # initial damping, relative to diag(J^T J)
_LAMBDA_FACTOR = 10.0  # divide on an accepted step, multiply on a rejected one
_LAMBDA_MIN = 1e-12
_LAMBDA_MAX = 1e10  # a view whose damping exceeds this stops (no step reduces its cost)
_COST_RTOL = 1e-10  # a view stops when an accepted step reduces its cost by less (relative)
_COST_FLOOR = 1e-28  # ... or when its normalised cost is below this (exact data)


def _refine(prep: _Prepared, Hn: np.ndarray, *, robust: bool, max_iter: int, mask=None):
    """LM on the normalised image residual; returns (Hn, per-view robust sigma or None)."""
    x, y, u, v = prep.x, prep.y, prep.u, prep.v
    mask = prep.mask if mask is None else mask
    V = Hn.shape[0]

    def resid(Hx):
        pu, pv, w = _apply_xy(Hx, x, y)
        return u - pu, v - pv, pu, pv, w

    ru, rv, pu, pv, wd = resid(Hn)
    e2 = ru * ru + rv * rv
    sig = None
    if robust:
        ee = np.where(mask, e2, np.inf)
        k = np.maximum(mask.sum(1) // 2, 1)
        med = np.sqrt(np.take_along_axis(np.partition(ee, k - 1, axis=1), (k - 1)[:, None], 1)[:, 0])
        sig = np.maximum(med / 1.1774, 1e-12)  # Rayleigh: median norm = 1.1774 sigma
        c2 = (2.5 * sig[:, None]) ** 2

    w_plain = mask.astype(np.float64)

    def weights(e2):
        if not robust:
            return w_plain
        return np.where(e2 > c2, np.sqrt(c2 / np.maximum(e2, 1e-300)), 1.0) * mask

    ww = weights(e2)
    c0 = np.sum(ww * e2, axis=1)
    lam = np.full(V, _LAMBDA_START)
    active = np.ones(V, dtype=bool)
    eye9 = np.eye(9)
    P = [x, y, np.ones_like(x)]
    for _ in range(max_iter):
        h = Hn.reshape(V, 9)
        iw = 1.0 / wd
        cw = ww * iw * iw
        A = _normal9(prep.prods, np.stack([cw, cw * pu, cw * pv, cw * (pu * pu + pv * pv)], 1))
        ci = ww * iw
        a = ci * ru
        b = ci * rv
        c = -(ci * (pu * ru + pv * rv))
        coeff = np.stack([a, b, c], 1)  # (V, 3, N)
        g = np.matmul(coeff, np.stack(P, -1)).reshape(V, 9)
        diag = np.einsum("vaa->va", A)
        A = A + diag.sum(1)[:, None, None] * (h[:, :, None] * h[:, None, :])
        A = A + (lam[:, None] * diag + 1e-300)[:, :, None] * eye9
        dh = np.linalg.solve(A, g[..., None])[..., 0]
        Hc = (h + dh).reshape(V, 3, 3)
        Hc /= np.linalg.norm(Hc, axis=(1, 2), keepdims=True)
        ru_c, rv_c, pu_c, pv_c, wd_c = resid(Hc)
        e2c = ru_c * ru_c + rv_c * rv_c
        wc = weights(e2c)
        c1 = np.sum(wc * e2c, axis=1)
        ok = (c1 <= c0) & active
        okn = ok[:, None]
        Hn = np.where(ok[:, None, None], Hc, Hn)
        ru, rv = np.where(okn, ru_c, ru), np.where(okn, rv_c, rv)
        pu, pv, wd = np.where(okn, pu_c, pu), np.where(okn, pv_c, pv), np.where(okn, wd_c, wd)
        ww = np.where(okn, wc, ww)
        rel = np.abs(c0 - c1) / np.maximum(c0, 1e-300)
        c0 = np.where(ok, c1, c0)
        lam = np.where(ok, np.maximum(lam / _LAMBDA_FACTOR, _LAMBDA_MIN), lam * _LAMBDA_FACTOR)
        active &= ~((ok & (rel < _COST_RTOL)) | (c0 < _COST_FLOOR) | (lam > _LAMBDA_MAX))
        if not active.any():
            break
    return Hn, sig


def _inliers(prep: _Prepared, Hn: np.ndarray, sig, outlier_sigma: float, min_outlier_px: float) -> np.ndarray:
    """Points within ``max(outlier_sigma * sigma, min_outlier_px)`` pixels of the fit."""
    pu, pv, _ = _apply_xy(Hn, prep.x, prep.y)
    e2 = ((pu - prep.u) ** 2 + (pv - prep.v) ** 2) / prep.Td[:, 0, 0, None] ** 2  # pixels^2
    thr = np.maximum(outlier_sigma * sig / prep.Td[:, 0, 0], min_outlier_px)
    return prep.mask & (e2 <= (thr * thr)[:, None])


def _robust_refine(prep: _Prepared, Hn: np.ndarray, *, robust: bool, max_iter: int, outlier_sigma, min_outlier_px):
    """Huber IRLS, then (robust) rejection of the mismatches and a plain refit on the inliers."""
    Hn, sig = _refine(prep, Hn, robust=robust, max_iter=max_iter)
    if not robust:
        return Hn, prep.mask
    inl = _inliers(prep, Hn, sig, outlier_sigma, min_outlier_px)
    if (inl != prep.mask).any():
        Hn, _ = _refine(prep, Hn, robust=False, max_iter=max_iter, mask=inl)
        inl = _inliers(prep, Hn, sig, outlier_sigma, min_outlier_px)
    return Hn, inl


def _fit(prep: _Prepared, H: np.ndarray, inl: np.ndarray):
    pu, pv, _ = _apply_xy(H, prep.X, prep.Y)
    ru = np.where(prep.mask, pu - prep.U, 0.0)
    rv = np.where(prep.mask, pv - prep.Vp, 0.0)
    e2 = ru * ru + rv * rv
    rms = np.sqrt(np.sum(e2 * inl, 1) / np.maximum(inl.sum(1), 1))
    res = np.stack([-ru, -rv], -1)  # observed - predicted
    return HomographyFit(H, rms, inl, res)


def refine_homographies(
    H: ArrayLike,
    src: ArrayLike,
    dst: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    robust: bool = True,
    max_iter: int = 10,
    outlier_sigma: float = 4.0,
    min_outlier_px: float = 1.0,
    names: Sequence[str] | None = None,
) -> HomographyFit:
    """Levenberg-Marquardt refinement of homographies on the image reprojection error.

    Batched over views (one 9x9 system per view and iteration). With ``robust`` the residuals
    are reweighted by Huber's function (threshold 2.5 sigma) with a per-view scale sigma from
    the median residual norm of the initial fit; then points whose residual exceeds
    ``max(outlier_sigma * sigma, min_outlier_px)`` are rejected as mismatches
    (``HomographyFit.inliers``) and the homography is refitted on the inliers. The gauge
    ``||H||_F = 1`` is kept by an augmented normal
    matrix ``J^T J + h h^T``.

    Parameters
    ----------
    H
        (V, 3, 3) initial homographies (e.g. from :func:`homography_dlt`).
    src, dst, mask, names
        As for :func:`homography_dlt`.
    outlier_sigma, min_outlier_px
        The rejection threshold: ``outlier_sigma`` times the view's scale, at least ``min_outlier_px``
        pixels.

    Returns
    -------
    HomographyFit
        Batched (V, ...) as given, or single-view arrays for (N, 2) input.

    Raises
    ------
    InputError, DegenerateGeometryError
        As :func:`homography_dlt`.
    """
    src, dst, mask, single = _batch(src, dst, mask, names)
    _check_counts(mask, names)
    prep = _Prepared(src, dst, mask, names)
    Hn = prep.normalise(np.asarray(H, dtype=np.float64).reshape(-1, 3, 3))
    Hn, inl = _robust_refine(
        prep, Hn, robust=robust, max_iter=max_iter, outlier_sigma=outlier_sigma, min_outlier_px=min_outlier_px
    )
    fit = _fit(prep, prep.denormalise(Hn), inl)
    return _unbatch(fit, single)


def _unbatch(fit: HomographyFit, single: bool) -> HomographyFit:
    if single:
        return HomographyFit(fit.H[0], fit.rms[0], fit.inliers[0], fit.residuals[0])
    return fit


def estimate_homographies(
    src: ArrayLike,
    dst: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    refine: bool = True,
    robust: bool = True,
    max_iter: int = 10,
    outlier_sigma: float = 4.0,
    min_outlier_px: float = 1.0,
    names: Sequence[str] | None = None,
) -> HomographyFit:
    """Normalised DLT followed (optionally) by robust LM refinement; see the two functions (``names``:
    the views' names, for the refusals, as for :func:`homography_dlt`).

    ``src`` (V, N, 2) or (N, 2) plane points (any length unit), ``dst`` the same shape in pixels,
    ``mask`` (V, N) True for real points; returns a :class:`HomographyFit` (H (V, 3, 3), rms (V,) px,
    ...; single-view arrays for (N, 2) input). Raises :class:`InputError` /
    :class:`DegenerateGeometryError` as :func:`homography_dlt`.
    """
    src, dst, mask, single = _batch(src, dst, mask, names)
    _check_counts(mask, names)
    prep = _Prepared(src, dst, mask, names)
    Hn = _dlt(prep, prep.w)
    Hn /= np.linalg.norm(Hn, axis=(1, 2), keepdims=True)
    inl = prep.mask
    if refine:
        Hn, inl = _robust_refine(
            prep, Hn, robust=robust, max_iter=max_iter, outlier_sigma=outlier_sigma, min_outlier_px=min_outlier_px
        )
    fit = _fit(prep, prep.denormalise(Hn), inl)
    return _unbatch(fit, single)
