"""Zhang / Sturm-Maybank closed form via the image of the absolute conic (docs/methods/baselines.md §B1).

Each homography ``H = [h1 h2 h3]`` of a plane gives two linear constraints on
``b = (B11, B12, B22, B13, B23, B33)`` of ``B = K^-T K^-1``::

    v12^T b = 0,    (v11 - v22)^T b = 0,
    v_ij = (hi1 hj1, hi1 hj2 + hi2 hj1, hi2 hj2, hi3 hj1 + hi1 hj3, hi3 hj2 + hi2 hj3, hi3 hj3)

``b`` is the smallest right singular vector of the stacked system, built in Hartley-normalised
image coordinates and mapped back (``B = N^T B_n N``). K follows from Zhang 2000 App. B. The
IAC must be positive definite; otherwise the views are (near-)degenerate ("non-PD IAC").

Minimum views: 3 with skew free, 2 with zero skew, 1 with zero skew and unit aspect and a known
principal point... (only the first two are exposed here).
"""

from __future__ import annotations

import numpy as np

from .._errors import DegenerateGeometryError, InputError

__all__ = ["iac_constraints", "intrinsics_from_iac", "solve_iac", "zhang_intrinsics"]


def _v(H: np.ndarray, i: int, j: int) -> np.ndarray:
    hi = H[:, :, i]
    hj = H[:, :, j]
    return np.stack(
        [
            hi[:, 0] * hj[:, 0],
            hi[:, 0] * hj[:, 1] + hi[:, 1] * hj[:, 0],
            hi[:, 1] * hj[:, 1],
            hi[:, 2] * hj[:, 0] + hi[:, 0] * hj[:, 2],
            hi[:, 2] * hj[:, 1] + hi[:, 1] * hj[:, 2],
            hi[:, 2] * hj[:, 2],
        ],
        -1,
    )


def iac_constraints(H) -> np.ndarray:
    """(2V, 6) stacked IAC constraints of homographies ``(V, 3, 3)``."""
    H = np.asarray(H, dtype=np.float64).reshape(-1, 3, 3)
    H = H / np.linalg.norm(H, axis=(1, 2), keepdims=True)
    return np.concatenate([_v(H, 0, 1), _v(H, 0, 0) - _v(H, 1, 1)], 0)


def solve_iac(A: np.ndarray, *, zero_skew: bool = False, unit_aspect: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The IAC closed form: the symmetric ``w`` whose 6-vector spans the null space of ``A``.

    Parameters
    ----------
    A
        (2V, 6) constraints of :func:`iac_constraints` (in normalised image coordinates).
    zero_skew, unit_aspect
        Add the priors ``w_12 = 0`` (zero skew) and ``w_11 = w_22`` (unit aspect ratio), each
        weighted ``10 sqrt(V)`` so that they hold to the noise of the V views.

    Returns
    -------
    w
        (3, 3) symmetric, signed so that its trace is positive (positive definite for views
        that determine it; the caller checks).
    singular_values
        Singular values of the stacked system, descending (fewer than 6 if it has fewer rows):
        the second smallest of six near 0 means fewer than 5 independent constraints.
    """
    big = np.sqrt(A.shape[0] / 2) * 10.0
    extra = []
    if zero_skew:
        extra.append(big * np.array([0, 1.0, 0, 0, 0, 0]))
    if unit_aspect:
        extra.append(big * np.array([1.0, 0, -1.0, 0, 0, 0]))
    if extra:
        A = np.concatenate([A, np.array(extra)], 0)
    # the null vector is the last right singular vector of the full 6x6 V (A may have < 6 rows)
    _, sv, Vt = np.linalg.svd(A, full_matrices=A.shape[0] < 6)
    b = Vt[-1]
    w = np.array([[b[0], b[1], b[3]], [b[1], b[2], b[4]], [b[3], b[4], b[5]]])
    return (-w if np.trace(w) < 0 else w), sv


def intrinsics_from_iac(B: np.ndarray) -> np.ndarray:
    """K (with skew) from a positive-definite IAC ``B`` (Zhang 2000, App. B)."""
    B11, B12, B22, B13, B23, B33 = B[0, 0], B[0, 1], B[1, 1], B[0, 2], B[1, 2], B[2, 2]
    den = B11 * B22 - B12 * B12
    v0 = (B12 * B13 - B11 * B23) / den
    lam = B33 - (B13 * B13 + v0 * (B12 * B13 - B11 * B23)) / B11
    alpha = np.sqrt(lam / B11)
    beta = np.sqrt(lam * B11 / den)
    gamma = -B12 * alpha * alpha * beta / lam
    u0 = gamma * v0 / beta - B13 * alpha * alpha / lam
    return np.array([[alpha, gamma, u0], [0.0, beta, v0], [0.0, 0.0, 1.0]])


def zhang_intrinsics(H, image_size, *, skew: bool = True, fix_aspect: bool = False, names=None) -> np.ndarray:
    """Intrinsic matrix from plane homographies by the IAC closed form.

    Parameters
    ----------
    H
        (V, 3, 3) homographies (board -> pixels).
    image_size
        ``(width, height)``, for the normalisation of the image coordinates.
    skew
        Estimate the skew (needs 3 views); if False the row ``B12 = 0`` is added (2 views).
    fix_aspect
        Add ``B11 = B22`` (unit aspect ratio).

    Raises
    ------
    InputError
        Too few views for the requested parameters.
    DegenerateGeometryError
        The IAC is not positive definite, or the constraint system is rank deficient
        (parallel planes).
    """
    H = np.asarray(H, dtype=np.float64).reshape(-1, 3, 3)
    need = 3 - (0 if skew else 1) - (1 if fix_aspect else 0)
    need = max(need, 2)
    if H.shape[0] < need:
        raise InputError(
            f"Zhang's closed form needs at least {need} views for these parameters, got {H.shape[0]}",
            hint="add views, or fix the skew (default) / the aspect ratio",
        )
    w, h = image_size
    s = 2.0 / max(w, h)
    N = np.array([[s, 0, -s * (w - 1) / 2], [0, s, -s * (h - 1) / 2], [0, 0, 1.0]])
    Hn = N @ H
    Bn, sv = solve_iac(iac_constraints(Hn), zero_skew=not skew, unit_aspect=fix_aspect)
    if len(sv) < 6:
        sv = np.concatenate([sv, np.zeros(6 - len(sv))])
    if sv[-2] < 1e-9 * sv[0]:
        raise DegenerateGeometryError(
            "Zhang's closed form: the views give fewer than 5 independent IAC constraints "
            "(parallel or near-parallel board poses)",
            hint="tilt the board in different directions between views",
        )
    B = N.T @ Bn @ N
    ev = np.linalg.eigvalsh(Bn)
    if np.any(ev <= 0):
        raise DegenerateGeometryError(
            "Zhang's closed form: the image of the absolute conic is not positive definite "
            "(near-degenerate views or too much noise)",
            hint='add views with larger, varied tilts, or use init="principal-lines"',
        )
    K = intrinsics_from_iac(B / B[2, 2] if abs(B[2, 2]) > 0 else B)
    if not np.all(np.isfinite(K)):
        raise DegenerateGeometryError("Zhang's closed form produced non-finite intrinsics")
    if not skew:
        K[0, 1] = 0.0
    return K
