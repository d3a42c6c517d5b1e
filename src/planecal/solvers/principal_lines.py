"""Zhang Yong-jun et al. 2003: linear initialisation from 2D-DLT homographies.

docs/methods/planar_dlt_bundle.md §1 (equation numbers are the paper's).

* eq. 13, principal line of one view: ``Lx x0 + Ly y0 = Lc`` with
  ``Lx = h1 h8 - h2 h7``, ``Ly = h4 h8 - h5 h7``,
  ``Lc = [Lx (h1 h7 + h2 h8) + Ly (h4 h7 + h5 h8)] / (h7^2 + h8^2)``; it contains the principal
  point and is homogeneous of degree 2 in H (any scale of H may be used);
* principal point: least-squares intersection of the row-normalised lines (perpendicular
  distances in pixels), with the critical-motion test on the smaller singular value;
* eqs. 11-12, focal length: the least-squares combination of docs/methods/planar_dlt_bundle.md §1.4 over all views;
* eqs. 14-16, exterior orientation: rows ``a = lambda u``, ``b = lambda v``, ``c = a x b`` with
  the sign of lambda from cheirality (``sign(lambda) = sign(h7 X + h8 Y + 1)``) instead of the
  paper's kappa rule, and ``S = R (lambda (x0 - h3)/f, lambda (y0 - h6)/f, lambda)^T``.

The principal line, the principal point and f are computed in pixels (they are equivariant
under the y flip, docs/conventions.md §3.3); the exterior orientation in the photogrammetric frame
``(x, y) = (u, -v)``, then converted exactly to ``cam_from_board``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._errors import CriticalMotionError, DegenerateGeometryError, InputError
from ..geometry.frames import D_FLIP, H_pg_from_H_pix
from ..geometry.rotation import nearest_rotation, opk_from_R

__all__ = [
    "principal_lines",
    "principal_point_from_lines",
    "focal_from_homographies",
    "exterior_from_homographies",
    "PrincipalLineInit",
    "initialize_principal_lines",
    "CMS_THRESHOLD",
    "FRONTO_PARALLEL_THRESHOLD",
]

#: Minimum normalised smaller singular value of the stacked principal lines (docs/methods/planar_dlt_bundle.md §1.3:
#: about 10 degrees between two lines).
CMS_THRESHOLD = 0.12
#: Minimum perspective foreshortening ``(max w - min w)/(2 median w)`` over a view's points,
#: ``w = h7 X + h8 Y + 1``, for its principal line to be used (docs/methods/planar_dlt_bundle.md §1.2).
FRONTO_PARALLEL_THRESHOLD = 0.02


def principal_lines(H) -> np.ndarray:
    """Principal lines ``(Lx, Ly, Lc)`` of homographies ``(V, 3, 3)`` (pixels), row-normalised.

    The returned rows satisfy ``Lx^2 + Ly^2 = 1``, so ``Lx u + Ly v - Lc`` is the signed
    distance in pixels of ``(u, v)`` from the line. Rows of views with ``h7 = h8 = 0``
    (exactly fronto-parallel) are NaN.
    """
    H = np.asarray(H, dtype=np.float64).reshape(-1, 3, 3)
    H = H / np.linalg.norm(H, axis=(1, 2), keepdims=True)
    h1, h2 = H[:, 0, 0], H[:, 0, 1]
    h4, h5 = H[:, 1, 0], H[:, 1, 1]
    h7, h8 = H[:, 2, 0], H[:, 2, 1]
    Lx = h1 * h8 - h2 * h7
    Ly = h4 * h8 - h5 * h7
    den = h7 * h7 + h8 * h8
    with np.errstate(invalid="ignore", divide="ignore"):
        Lc = (Lx * (h1 * h7 + h2 * h8) + Ly * (h4 * h7 + h5 * h8)) / den
        n = np.hypot(Lx, Ly)
        L = np.stack([Lx, Ly, Lc], -1) / n[:, None]
    return L


def foreshortening(H, obj, mask) -> np.ndarray:
    """Perspective foreshortening of each view: ``(max w - min w) / (2 median w)``, ``w = h7X+h8Y+h9``."""
    H = np.asarray(H, dtype=np.float64).reshape(-1, 3, 3)
    w = H[:, 2, 0, None] * obj[..., 0] + H[:, 2, 1, None] * obj[..., 1] + H[:, 2, 2, None]
    w = np.where(mask, w, np.nan)
    med = np.nanmedian(np.abs(w), axis=1)
    return (np.nanmax(w, axis=1) - np.nanmin(w, axis=1)) / (2.0 * med)


def principal_point_from_lines(lines, names: Sequence[str] | None = None, *, threshold: float = CMS_THRESHOLD):
    """Least-squares intersection of principal lines, with the critical-motion test.

    Parameters
    ----------
    lines
        (n, 3) row-normalised lines from :func:`principal_lines` (NaN rows are ignored).
    names
        View names, used in the error message.

    Returns
    -------
    pp, s_min
        Principal point ``(u0, v0)`` in pixels, and the normalised smaller singular value
        ``s_min / sqrt(n/2)`` (about ``sqrt(1 - cos alpha)`` for two lines at angle alpha).

    Raises
    ------
    CriticalMotionError
        If fewer than 2 usable lines, or all lines are (nearly) parallel or coincident.
    """
    L = np.asarray(lines, dtype=np.float64)
    names = list(names) if names is not None else [f"view{i}" for i in range(len(L))]
    ok = np.isfinite(L).all(1)
    used = [n for n, o in zip(names, ok) if o]
    hint = (
        "add views in which the board is tilted about a different axis (e.g. tilt it "
        "left-right in some images and up-down in others, or roll the camera between shots); "
        "a board that only turns about its own normal (all boards parallel), or tilts about one "
        "axis to only two angles, cannot locate the principal point. Alternatively pass "
        "fix_principal_point=True to keep it at the image centre."
    )
    if ok.sum() < 2:
        raise CriticalMotionError(
            f"the principal point is not observable: only {int(ok.sum())} view(s) "
            f"({', '.join(used) or 'none'}) are tilted enough to give a principal line "
            f"(need at least 2)",
            used,
            hint,
        )
    A = L[ok, :2]
    c = L[ok, 2]
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    s_norm = s[-1] / np.sqrt(len(A) / 2.0)
    if s_norm < threshold:
        ang = np.degrees(2 * np.arcsin(min(s_norm / np.sqrt(2.0), 1.0)))
        raise CriticalMotionError(
            "critical motion sequence: the principal lines of views "
            f"{', '.join(used)} are parallel or coincident (spread {ang:.1f} deg, need about "
            f"{np.degrees(2 * np.arcsin(threshold / np.sqrt(2.0))):.0f}); the principal point "
            "is not determined by these views",
            used,
            hint,
        )
    pp = Vt.T @ ((U.T @ c) / s)
    return pp, float(s_norm)


def focal_from_homographies(H, pp) -> float:
    """Focal length (pixels) from eqs. 11 and 12 combined by least squares over all views.

    ``f^2 = -sum(g1 c1 + g2 c2) / sum(c1^2 + c2^2)`` with ``A1 = h1 - h7 x0`` etc.
    (docs/methods/planar_dlt_bundle.md §1.4); each H is normalised to unit Frobenius norm so every view weighs the same.

    Raises
    ------
    DegenerateGeometryError
        If the estimate of ``f^2`` is not positive (inconsistent principal point or
        degenerate views).
    """
    H = np.asarray(H, dtype=np.float64).reshape(-1, 3, 3)
    H = H / np.linalg.norm(H, axis=(1, 2), keepdims=True)
    x0, y0 = pp
    h1, h2, h4, h5 = H[:, 0, 0], H[:, 0, 1], H[:, 1, 0], H[:, 1, 1]
    h7, h8 = H[:, 2, 0], H[:, 2, 1]
    A1 = h1 - h7 * x0
    A2 = h2 - h8 * x0
    B1 = h4 - h7 * y0
    B2 = h5 - h8 * y0
    g1 = A1 * A2 + B1 * B2
    c1 = h7 * h8
    g2 = A1 * A1 - A2 * A2 + B1 * B1 - B2 * B2
    c2 = h7 * h7 - h8 * h8
    num = -np.sum(g1 * c1 + g2 * c2)
    den = np.sum(c1 * c1 + c2 * c2)
    if not (den > 0) or not (num > 0):
        raise DegenerateGeometryError(
            "the focal length is not determined by these views (eq. 11/12 give f^2 <= 0)",
            hint="use views with more perspective (tilt the board 20-45 degrees in varied directions)",
        )
    return float(np.sqrt(num / den))


def exterior_from_homographies(H_pix, f: float, pp, obj, mask):
    """Exterior orientation of every view by eqs. 14-16 with the cheirality rule.

    Parameters
    ----------
    H_pix
        (V, 3, 3) homographies board (X, Y) -> pixels.
    f, pp
        Focal length and principal point ``(u0, v0)`` in pixels.
    obj, mask
        (V, P, 3) board points (Z = 0) and their mask, for the cheirality sign.

    Returns
    -------
    R, t
        (V, 3, 3), (V, 3): ``cam_from_board`` in the CV convention.
    angles
        (V, 3) photogrammetric ``(phi, omega, kappa)`` (rad) of the same orientation.
    S
        (V, 3) projection centres in board coordinates.
    """
    H_pix = np.asarray(H_pix, dtype=np.float64).reshape(-1, 3, 3)
    V = H_pix.shape[0]
    # Work in a board frame centred on the observed points so that h9 is far from 0.
    w = mask.astype(np.float64)
    c0 = (obj[..., :2] * w[..., None]).sum(1) / np.maximum(w.sum(1), 1)[:, None]
    T = np.tile(np.eye(3), (V, 1, 1))
    T[:, 0, 2] = c0[:, 0]
    T[:, 1, 2] = c0[:, 1]
    Hc = H_pix @ T
    Hpg = H_pg_from_H_pix(Hc)
    Hpg = Hpg / Hpg[:, 2:3, 2:3]
    x0, y0 = pp[0], -pp[1]
    h1, h2, h3 = Hpg[:, 0, 0], Hpg[:, 0, 1], Hpg[:, 0, 2]
    h4, h5, h6 = Hpg[:, 1, 0], Hpg[:, 1, 1], Hpg[:, 1, 2]
    h7, h8 = Hpg[:, 2, 0], Hpg[:, 2, 1]
    u = np.stack([(h1 - h7 * x0) / f, (h4 - h7 * y0) / f, -h7], -1)
    v = np.stack([(h2 - h8 * x0) / f, (h5 - h8 * y0) / f, -h8], -1)
    nu = np.linalg.norm(u, axis=1)
    nv = np.linalg.norm(v, axis=1)
    lam = 2.0 / (nu + nv)
    Xc = obj[..., 0] - c0[:, None, 0]
    Yc = obj[..., 1] - c0[:, None, 1]
    wv = h7[:, None] * Xc + h8[:, None] * Yc + 1.0
    sgn = np.sign(np.nanmedian(np.where(mask, np.sign(wv), np.nan), axis=1))
    sgn = np.where(sgn == 0, 1.0, sgn)
    lam = lam * sgn
    a = lam[:, None] * u
    b = lam[:, None] * v
    c = np.cross(a, b)
    R_pg = nearest_rotation(np.stack([a, b, c], 1))
    # refit lambda against the orthonormal rows (docs/methods/planar_dlt_bundle.md §1.5)
    lam = (np.sum(u * R_pg[:, 0], 1) + np.sum(v * R_pg[:, 1], 1)) / (nu**2 + nv**2)
    wvec = np.stack([lam * (x0 - h3) / f, lam * (y0 - h6) / f, lam], -1)
    S = np.einsum("vij,vj->vi", R_pg, wvec)
    R_cv = D_FLIP @ np.swapaxes(R_pg, 1, 2)
    t = -np.einsum("vij,vj->vi", R_cv, S)
    # back to the original board frame: X_cam = R (X - c0) + t
    c03 = np.concatenate([c0, np.zeros((V, 1))], 1)
    t = t - np.einsum("vij,vj->vi", R_cv, c03)
    S = S + c03
    phi, omega, kappa = opk_from_R(R_pg)
    return R_cv, t, np.stack([phi, omega, kappa], -1), S


@dataclass
class PrincipalLineInit:
    """Result of :func:`initialize_principal_lines`.

    Attributes
    ----------
    f, pp
        Focal length and principal point ``(u0, v0)``, pixels.
    lines
        (V, 3) principal lines (NaN for views not used).
    used
        (V,) bool, views whose principal line entered the intersection.
    s_min
        Normalised smaller singular value of the line system (critical-motion measure).
    R, t
        ``cam_from_board`` of every view.
    angles, S
        Photogrammetric exterior orientation (phi, omega, kappa; projection centre).
    """

    f: float
    pp: np.ndarray
    lines: np.ndarray
    used: np.ndarray
    s_min: float
    R: np.ndarray
    t: np.ndarray
    angles: np.ndarray
    S: np.ndarray


def initialize_principal_lines(
    H,
    obj,
    mask,
    names: Sequence[str],
    *,
    fixed_pp=None,
    threshold: float = CMS_THRESHOLD,
) -> PrincipalLineInit:
    """The paper's full initialisation: principal lines, principal point, f, exterior.

    ``fixed_pp`` skips the principal-point estimate (``--fix-principal-point``).
    """
    H = np.asarray(H, dtype=np.float64)
    if H.shape[0] < 1:
        raise InputError("no views")
    L = principal_lines(H)
    fs = foreshortening(H, obj, mask)
    used = np.isfinite(L).all(1) & (fs >= FRONTO_PARALLEL_THRESHOLD)
    Lu = np.where(used[:, None], L, np.nan)
    if fixed_pp is None:
        pp, s_min = principal_point_from_lines(Lu, names, threshold=threshold)
    else:
        pp, s_min = np.asarray(fixed_pp, dtype=np.float64), float("nan")
    f = focal_from_homographies(H, pp)
    R, t, ang, S = exterior_from_homographies(H, f, pp, obj, mask)
    return PrincipalLineInit(f, np.asarray(pp), Lu, used, s_min, R, t, ang, S)
