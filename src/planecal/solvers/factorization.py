"""Linear multi-camera calibration by factorisation of homographies (Ueshiba & Tomita, ICCV 2003).

docs/methods/factorization.md §2-§4 (the paper's §2-§3, eqs. 1-15, Appendices A-B).
Conventions: docs/conventions.md §2.1 (``P_i = K_i R_i^T [I | -t_i]``); the outputs are returned in
the CV convention (``cam_from_ref``: ``X_cam = R X_ref + t``; ``ref_from_board``), the reference
being camera 0 of the block (the paper's camera 1).

Equation solved. ``I >= 2`` cameras see a planar target at ``J >= 3`` poses (every camera every
pose). The measured homographies ``Ht_i^j = lambda_i^j P_i Q^j`` (eq. 2, ``Q^j`` the 4x3 plane
matrix ``[[p q d], [0 0 1]]``) are rescaled so that the ``3I x 3J`` matrix ``W = [Ht_i^j]`` has
rank 4 (eqs. 6-8), factorised by SVD (eq. 9) and upgraded to metric with the image of the
absolute conic of camera 1 and the plane at infinity (eqs. 10-15).

Steps (docs/methods/factorization.md §3; "added" = not in the paper, shown to be necessary by the tests):

0. homographies (the caller's; normalised DLT + LM);
1. normalisation ``Hn_i^j = N_i Ht_i^j N_p^-1 / ||.||`` (added);
2. sign of camera 1's homographies: positive projective depth of the board (added);
3. scale factors ``mu_i^j`` of the relative homographies ``Gt = Hn_1^j (Hn_i^j)^-1 Hn_i^1
   (Hn_1^1)^-1 = mu G`` (a planar homology, App. A) by Appendix B (eq. 18), refined by the
   frame-invariant 1-D minimisation of ``sigma_2(Gt - mu I)/|mu|`` (docs/methods/factorization.md §4: fixes d ~ 0);
   ``Hn_i^j <- mu_i^j Hn_i^j`` (eq. 7);
4. rank-4 SVD ``W = U S V^T``, ``P' = U_4 S_4^1/2``, ``Q' = S_4^1/2 V_4^T`` (eq. 9), un-normalised;
5. gauge ``P'_1 = [I | 0]`` (``M = [P'_1; n^T]``, ``n`` the null vector of ``P'_1``);
6. IAC ``w`` of camera 1 from ``p'^T w p' = q'^T w q'``, ``p'^T w q' = 0`` (eq. 13), positive-
   definiteness test, ``beta^j = sqrt((p'^T w p' + q'^T w q')/2)`` (eq. 14), plane at infinity
   ``[h^T h4] Q'^j = [0 0 beta^j]`` (eq. 15), ``T = [[K_1^-1, 0], [h^T, h4]]`` (eq. 11);
7. cameras ``P_i ~ P'_i T^-1`` (the paper prints ``T^-1 P'_i``), RQ decomposition;
8. planes ``Q^j = T Q'^j / beta^j`` (eq. 12), nearest orthonormal ``[p q]``; cheirality check.

Preconditions: complete visibility (use :mod:`planecal.solvers.rig` for missing views); board
points on ``Z = 0``; at least 3 non-parallel planes (2 with ``zero_skew``). Noise-free
homographies give the exact cameras and planes (to ~1e-10).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .._errors import DegenerateGeometryError, InputError
from ..geometry.normalise import image_normaliser, similarity_normaliser
from ..geometry.rotation import nearest_rotation
from .zhang_iac import iac_constraints, solve_iac

__all__ = [
    "FactorizationResult",
    "factorize_homographies",
    "image_normalizer",
    "board_normalizer",
    "relative_homographies",
    "mu_appendix_b",
    "mu_sigma2",
]

_GOLDEN = 0.5 * (np.sqrt(5.0) - 1.0)


@dataclass
class FactorizationResult:
    """Linear (L-proposed) rig calibration from a complete block of homographies.

    Attributes
    ----------
    K
        (I, 3, 3) intrinsic matrices (pixels), ``K[2, 2] = 1``.
    R, t
        (I, 3, 3), (I, 3) ``cam_from_ref`` of every camera (CV convention); camera 0 is the
        reference (``R[0] = I``, ``t[0] = 0``).
    R_f, t_f
        (J, 3, 3), (J, 3) ``ref_from_board`` of every plane (board units, e.g. mm).
    singular_values
        Singular values of the rescaled, normalised measurement matrix W (Fig. 9 "after").
    singular_values_raw
        Singular values of the normalised W before rescaling (Fig. 9 "before").
    sigma_ratio
        ``sigma5/sigma4`` of the rescaled W (0 for noise-free data; 0 if W has 4 rows... i.e.
        fewer than 5 singular values).
    mu, mu_appendix_b
        (I, J) scale factors used (1 on row 0 and column 0) and the Appendix-B estimates.
    offdiag_ratio
        (I, J) ``||offdiag(Gt)|| / ||Gt||`` of the relative homologies (NaN on row/column 0).
        Small values mean a nearly diagonal Gt: the d ~ 0 configuration of docs/methods/factorization.md §4, where the
        Appendix-B estimate degenerates and only the sigma_2 refinement is reliable.
    iac_singular_values
        Singular values of the (normalised) IAC constraint system of camera 1; fewer than 5
        significant ones = parallel planes.
    beta
        (J,) plane scales of eq. 14.
    cheirality_ok
        True if every board centre lies in front of every camera.
    """

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    R_f: np.ndarray
    t_f: np.ndarray
    singular_values: np.ndarray
    singular_values_raw: np.ndarray
    sigma_ratio: float
    mu: np.ndarray
    mu_appendix_b: np.ndarray
    offdiag_ratio: np.ndarray
    iac_singular_values: np.ndarray
    beta: np.ndarray
    cheirality_ok: bool
    notes: list[str] = field(default_factory=list)

    def diagnostics(self) -> dict:
        """JSON-ready summary (for :attr:`RigResult.init`)."""
        off = self.offdiag_ratio[1:, 1:]
        return {
            "sigma5_over_sigma4": float(self.sigma_ratio),
            "singular_values": self.singular_values[:8].tolist(),
            "singular_values_before_rescaling": self.singular_values_raw[:8].tolist(),
            "iac_singular_values": self.iac_singular_values.tolist(),
            "min_offdiag_ratio": float(np.nanmin(off)) if off.size else None,
            "beta": self.beta.tolist(),
            "cheirality_ok": bool(self.cheirality_ok),
            "notes": list(self.notes),
        }


# ---------------------------------------------------------------------------- normalisation
# ``N_i`` of docs/methods/factorization.md §3, step 1 is the image normaliser (centre ``((W-1)/2, (H-1)/2)``, scale
# ``2/max(W, H)``); ``N_p`` centres the model plane with RMS radius 1 (step 1 leaves the board
# scale free; a normaliser changes only the rounding). Both are geometry.normalise's;
# ``image_normalizer`` and ``board_normalizer`` stay as the names of this module's API.
image_normalizer = image_normaliser


def board_normalizer(board_xy) -> np.ndarray:
    """Similarity ``N_p`` of the model plane: centroid to 0, RMS radius to 1 (board units)."""
    return similarity_normaliser(np.asarray(board_xy, dtype=np.float64).reshape(-1, 2), spread="rms")


# ---------------------------------------------------------------------------- scale factors
def relative_homographies(Hn: np.ndarray) -> np.ndarray:
    """``Gt_i^j = Hn_1^j (Hn_i^j)^-1 Hn_i^1 (Hn_1^1)^-1`` for ``i, j >= 1`` (0-based: ``>= 1``).

    Parameters
    ----------
    Hn
        (I, J, 3, 3) homographies (board -> image).

    Returns
    -------
    (I-1, J-1, 3, 3) relative homographies ``mu_i^j G_i1^j1`` (docs/methods/factorization.md §2.1).
    """
    H1j = Hn[0, 1:][None]  # (1, J-1)
    Hij_inv = np.linalg.inv(Hn[1:, 1:])  # (I-1, J-1)
    Hi1 = Hn[1:, 0][:, None]  # (I-1, 1)
    H11_inv = np.linalg.inv(Hn[0, 0])
    return H1j @ Hij_inv @ Hi1 @ H11_inv


def mu_appendix_b(G: np.ndarray) -> np.ndarray:
    """Appendix B (eq. 18): least-squares ``mu`` of ``Gt = mu I + e f^T``; ``(..., 3, 3) -> (...)``.

    Six equations ``g_m + mu h_m = 0`` (docs/methods/factorization.md §2.2 table); the ``h_m`` are the off-diagonal
    entries of ``Gt``.
    """
    a, b, c = G[..., :, 0], G[..., :, 1], G[..., :, 2]
    ab = np.cross(a, b)
    bc = np.cross(b, c)
    ca = np.cross(c, a)
    g = np.stack([ab[..., 0], ab[..., 1], bc[..., 1], bc[..., 2], ca[..., 2], ca[..., 0]], -1)
    h = np.stack([G[..., 2, 0], G[..., 2, 1], G[..., 0, 1], G[..., 0, 2], G[..., 1, 2], G[..., 1, 0]], -1)
    hh = np.sum(h * h, -1)
    return -np.sum(g * h, -1) / np.where(hh > 0, hh, 1e-300)


def _sigma2_objective(G: np.ndarray, mu: np.ndarray, *, exact: bool = True) -> np.ndarray:
    """``sigma_2(G - mu I) / |mu|`` batched (G (n, 3, 3), mu (n,) or (n, k)).

    ``exact=False`` uses the eigenvalues of ``A^T A`` (3x faster, but ``sigma_2`` is resolved
    only down to ``~1e-8 sigma_1``: for the coarse phase of the search).
    """
    if mu.ndim == 1:
        A = G - mu[:, None, None] * np.eye(3)
    else:
        A = G[:, None] - mu[:, :, None, None] * np.eye(3)
    if exact:
        s2 = np.linalg.svd(A, compute_uv=False)[..., 1]
    else:
        s2 = np.sqrt(np.maximum(np.linalg.eigvalsh(np.swapaxes(A, -1, -2) @ A)[..., 1], 0.0))
    return s2 / np.abs(mu)


def _golden(G, a, b, iterations: int, exact: bool):
    x1 = b - _GOLDEN * (b - a)
    x2 = a + _GOLDEN * (b - a)
    f1 = _sigma2_objective(G, x1, exact=exact)
    f2 = _sigma2_objective(G, x2, exact=exact)
    for _ in range(iterations):
        left = f1 < f2  # the minimum is in [a, x2]
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        x1n = np.where(left, b - _GOLDEN * (b - a), x2)
        x2n = np.where(left, x1, a + _GOLDEN * (b - a))
        fx = _sigma2_objective(G, np.where(left, x1n, x2n), exact=exact)
        f1, f2 = np.where(left, fx, f2), np.where(left, f1, fx)
        x1, x2 = x1n, x2n
    return a, b


def mu_sigma2(G: np.ndarray, mu0: np.ndarray | None = None, *, iterations: int = 42) -> np.ndarray:
    """Frame-invariant scale of planar homologies: ``argmin_mu sigma_2(Gt - mu I)/|mu|``.

    docs/methods/factorization.md §4.

    ``Gt - mu I = mu e f^T`` has rank 1 at the true ``mu``. Seeds: the Appendix-B value
    ``mu0``, the real parts of the three eigenvalues and the mean of the two closest ones;
    the best seed ``c`` is refined by a golden-section search on ``[0.7 c, 1.3 c]``, batched over
    the homologies (``iterations`` in all; bracket ``0.6 * 0.618^42 |c| = 1e-9 |c|``). The first
    20 steps use the cheaper eigenvalue-based sigma_2, which resolves sigma_2 only to
    ``~sqrt(eps) sigma_1``; they stop at a bracket of ``4e-5 |c|``, where the objective still
    differs across the bracket by far more than that resolution, and the exact SVD-based sigma_2
    takes over. Finally the bracket's midpoint competes with **every** seed: on exact data the
    Appendix-B value and the double eigenvalue are exact minimisers (objective ~eps), while the
    bracket can only localise a V-shaped minimum to its width, so the refinement never returns
    a worse value of the objective than its best seed.

    Parameters
    ----------
    G
        (n, 3, 3) relative homographies.
    mu0
        (n,) Appendix-B estimates (computed if None).

    Returns
    -------
    (n,) scale factors.
    """
    G = np.asarray(G, dtype=np.float64).reshape(-1, 3, 3)
    n = G.shape[0]
    if n == 0:
        return np.zeros(0)
    if mu0 is None:
        mu0 = mu_appendix_b(G)
    ev = np.linalg.eigvals(G)
    evr = ev.real
    d01 = np.abs(ev[:, 0] - ev[:, 1])
    d02 = np.abs(ev[:, 0] - ev[:, 2])
    d12 = np.abs(ev[:, 1] - ev[:, 2])
    pair = np.argmin(np.stack([d01, d02, d12], 1), 1)
    means = np.stack([evr[:, 0] + evr[:, 1], evr[:, 0] + evr[:, 2], evr[:, 1] + evr[:, 2]], 1) / 2.0
    closest = means[np.arange(n), pair]
    cand = np.stack([mu0, evr[:, 0], evr[:, 1], evr[:, 2], closest], 1)
    scale = np.max(np.abs(cand), 1, keepdims=True)
    cand = np.where(np.abs(cand) > 1e-12 * scale, cand, scale)  # avoid mu = 0
    obj = _sigma2_objective(G, cand)
    obj = np.where(np.isfinite(obj), obj, np.inf)
    c = cand[np.arange(n), np.argmin(obj, 1)]
    coarse = min(20, iterations)
    a, b = _golden(G, c - 0.3 * np.abs(c), c + 0.3 * np.abs(c), coarse, exact=False)
    a, b = _golden(G, a, b, iterations - coarse, exact=True)
    fin = np.concatenate([(0.5 * (a + b))[:, None], cand], 1)
    fo = _sigma2_objective(G, fin)
    fo = np.where(np.isfinite(fo), fo, np.inf)
    return fin[np.arange(n), np.argmin(fo, 1)]


# ---------------------------------------------------------------------------- helpers
def _rq_camera(P: np.ndarray):
    """K (K[2,2]=1), R_cv, t_cv of a 3x4 camera ``P ~ K [R | t]`` with positive depth sign."""
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    Rt, Q = scipy.linalg.rq(P[:, :3])
    sg = np.sign(np.diag(Rt))
    D = np.diag(np.where(sg == 0, 1.0, sg))
    Rt = Rt @ D
    Q = D @ Q
    t = np.linalg.solve(Rt, P[:, 3])
    K = Rt / Rt[2, 2]
    return K, Q, t


def _iac(p: np.ndarray, q: np.ndarray, N1: np.ndarray, zero_skew: bool):
    """Normalised IAC ``w_n`` of camera 1 from the plane columns (docs/methods/factorization.md §3, step 6)."""
    J = p.shape[0]
    H = np.zeros((J, 3, 3))
    H[:, :, 0] = p @ N1.T
    H[:, :, 1] = q @ N1.T
    H[:, :, 2] = H[:, :, 0]  # unused by the constraints
    return solve_iac(iac_constraints(H), zero_skew=zero_skew)



def _cameras_and_planes(Pp, Qp, K1inv, beta, centre):
    """Steps 6 (plane at infinity, eq. 15), 7 and 8 for given plane scales ``beta``.

    Returns K, R, t (``cam_from_ref``, ref = camera 0 exactly), R_f, t_f (``ref_from_board``)
    and the depth (I, J) of the board centre in every camera.
    """
    n_cam, n_pl = Pp.shape[0], Qp.shape[0]
    A = Qp.transpose(0, 2, 1).reshape(3 * n_pl, 4)
    rhs = np.zeros((n_pl, 3))
    rhs[:, 2] = beta
    cs = np.linalg.norm(A, axis=0)
    cs = np.where(cs > 0, cs, 1.0)
    hv = np.linalg.lstsq(A / cs, rhs.reshape(-1), rcond=None)[0] / cs
    T = np.zeros((4, 4))
    T[:3, :3] = K1inv
    T[3] = hv
    if not np.isfinite(hv).all() or abs(hv[3]) <= 1e-14 * np.linalg.norm(hv):
        raise DegenerateGeometryError(
            "factorisation: the plane at infinity is undetermined (singular metric upgrade)",
            hint="use board poses at several distances and orientations",
        )
    Tinv = np.linalg.inv(T)
    Ks = np.zeros((n_cam, 3, 3))
    Rs = np.zeros((n_cam, 3, 3))
    ts = np.zeros((n_cam, 3))
    for i in range(n_cam):
        Ks[i], Rs[i], ts[i] = _rq_camera(Pp[i] @ Tinv)
    Q = (T @ Qp) / beta[:, None, None]
    U2, _, V2 = np.linalg.svd(Q[:, :3, :2], full_matrices=False)
    r12 = U2 @ V2
    R_f = np.concatenate([r12, np.cross(r12[:, :, 0], r12[:, :, 1])[:, :, None]], 2)
    t_f = Q[:, :3, 2].copy()
    # rebase exactly on camera 0 (it is [I 0] up to rounding)
    R0, t0 = nearest_rotation(Rs[0]), ts[0]
    Rs = Rs @ R0.T
    ts = ts - np.einsum("iab,b->ia", Rs, t0)
    R_f = np.einsum("ab,jbc->jac", R0, R_f)
    t_f = t_f @ R0.T + t0
    Rs[0], ts[0] = np.eye(3), 0.0
    Xc = np.einsum("jab,b->ja", R_f[:, :, :2], centre) + t_f
    zc = np.einsum("iab,jb->ija", Rs, Xc)[..., 2] + ts[:, None, 2]
    return Ks, Rs, ts, R_f, t_f, zc

# ---------------------------------------------------------------------------- main
def factorize_homographies(
    H,
    image_sizes,
    board_xy,
    *,
    centroids=None,
    refine_mu: bool = True,
    zero_skew: bool = False,
) -> FactorizationResult:
    """Linear rig calibration from a complete ``I x J`` block of plane homographies (docs/methods/factorization.md §3).

    Parameters
    ----------
    H
        (I, J, 3, 3) homographies board ``(X, Y, 1)`` -> pixels of camera i at pose j, any
        scale and sign. Camera 0 is the reference (the paper's camera 1).
    image_sizes
        (I, 2) ``(width, height)`` of every camera (for the normalisation ``N_i``).
    board_xy
        (N, 2) board coordinates (board units), for the board normalisation ``N_p``.
    centroids
        (J, 2) a board point seen by camera 0 in every pose (default: the board centroid),
        for the sign normalisation of step 2.
    refine_mu
        Refine Appendix B's ``mu`` by the sigma_2 minimisation (docs/methods/factorization.md §4; recommended).
    zero_skew
        Add the prior ``skew = 0`` to the IAC system of camera 1 (allows J = 2).

    Returns
    -------
    FactorizationResult

    Raises
    ------
    InputError
        Fewer than 2 cameras or too few planes.
    DegenerateGeometryError
        Parallel planes (IAC undetermined), non-positive-definite IAC (near-parallel planes or
        noise; docs/methods/factorization.md §4), or a singular metric upgrade.
    """
    H = np.asarray(H, dtype=np.float64)
    if H.ndim != 4 or H.shape[2:] != (3, 3):
        raise InputError(f"factorisation: expected homographies of shape (I, J, 3, 3), got {H.shape}")
    n_cam, n_pl = H.shape[:2]
    min_planes = 2 if zero_skew else 3
    if n_cam < 2:
        raise InputError("factorisation needs at least 2 cameras (W must have rank 4)")
    if n_pl < min_planes:
        raise InputError(
            f"factorisation needs at least {min_planes} board poses seen by every camera of the block, got {n_pl}",
            hint="add board poses seen by all cameras, or fix the skew",
        )
    try:
        sizes = np.asarray(image_sizes, dtype=np.float64).reshape(n_cam, 2)
    except (TypeError, ValueError):
        sizes = np.full((n_cam, 2), np.nan)
    if not np.all(np.isfinite(sizes) & (sizes > 0)):
        raise InputError(
            f"factorisation: image_sizes must be {n_cam} positive (width, height) pairs, got {image_sizes!r}"
        )
    Ni = np.stack([image_normalizer(s) for s in sizes])
    Np = board_normalizer(board_xy)
    Np_inv = np.linalg.inv(Np)
    notes: list[str] = []

    # step 1: normalise
    Hn = Ni[:, None] @ H @ Np_inv
    Hn = Hn / np.linalg.norm(Hn, axis=(2, 3), keepdims=True)
    # step 2: positive projective depth of the board in camera 0
    if centroids is None:
        cxy = np.broadcast_to(np.linalg.solve(Np, [0.0, 0.0, 1.0])[:2], (n_pl, 2))
    else:
        cxy = np.asarray(centroids, dtype=np.float64).reshape(n_pl, 2)
    cn = np.c_[cxy, np.ones(n_pl)] @ Np.T  # normalised board points
    depth = np.einsum("jk,jk->j", Hn[0, :, 2, :], cn)
    Hn[0] *= np.where(depth < 0, -1.0, 1.0)[:, None, None]
    W_raw = Hn.transpose(0, 2, 1, 3).reshape(3 * n_cam, 3 * n_pl)
    sv_raw = np.linalg.svd(W_raw, compute_uv=False)

    # step 3: rescale by mu (eq. 7)
    mu = np.ones((n_cam, n_pl))
    mu_b = np.ones((n_cam, n_pl))
    off = np.full((n_cam, n_pl), np.nan)
    if n_pl > 1:
        G = relative_homographies(Hn)
        Gf = G.reshape(-1, 3, 3)
        mb = mu_appendix_b(Gf)
        m = mu_sigma2(Gf, mb) if refine_mu else mb
        mu_b[1:, 1:] = mb.reshape(n_cam - 1, n_pl - 1)
        mu[1:, 1:] = m.reshape(n_cam - 1, n_pl - 1)
        od = Gf.copy()
        od[:, [0, 1, 2], [0, 1, 2]] = 0.0
        off[1:, 1:] = (np.linalg.norm(od, axis=(1, 2)) / np.linalg.norm(Gf, axis=(1, 2))).reshape(
            n_cam - 1, n_pl - 1
        )
    if not np.all(np.isfinite(mu)) or np.any(mu == 0):
        raise DegenerateGeometryError(
            "factorisation: the scale factors of the relative homographies are undetermined",
            hint="check that the homographies are not singular (board seen edge-on?)",
        )
    Hs = Hn * mu[:, :, None, None]
    W = Hs.transpose(0, 2, 1, 3).reshape(3 * n_cam, 3 * n_pl)

    # step 4: rank-4 factorisation (eq. 9)
    U, S, Vt = np.linalg.svd(W, full_matrices=False)
    if len(S) < 4 or S[3] <= 1e-14 * S[0]:
        raise DegenerateGeometryError(
            "factorisation: the rescaled measurement matrix has rank below 4",
            hint="the cameras must not share a centre, and the planes must not be parallel",
        )
    ratio = float(S[4] / S[3]) if len(S) > 4 else 0.0
    sq = np.sqrt(S[:4])
    Pp = (U[:, :4] * sq).reshape(n_cam, 3, 4)
    Qp = (sq[:, None] * Vt[:4]).reshape(4, n_pl, 3).transpose(1, 0, 2)  # (J, 4, 3)
    Pp = np.linalg.solve(Ni, Pp)  # N_i^-1 P'_i
    Qp = Qp @ Np  # Q'^j N_p
    # step 5: gauge P'_1 = [I 0]
    _, _, vt = np.linalg.svd(Pp[0])
    M = np.vstack([Pp[0], vt[-1]])
    Minv = np.linalg.inv(M)
    Pp = Pp @ Minv
    Qp = M @ Qp
    # step 6: metric upgrade
    pq = Qp[:, :3, :]  # [p' q' d'] = denoised H_1^j
    wn, iac_sv = _iac(pq[:, :, 0], pq[:, :, 1], Ni[0], zero_skew)
    if iac_sv[-2] < 1e-9 * iac_sv[0]:
        raise DegenerateGeometryError(
            "factorisation: the board poses give fewer than 5 independent IAC constraints "
            "(parallel or near-parallel board poses)",
            hint="tilt the board in different directions between poses",
        )
    try:
        L = np.linalg.cholesky(wn)
    except np.linalg.LinAlgError:
        L = None
    if L is None or np.any(np.linalg.eigvalsh(wn) <= 0):
        raise DegenerateGeometryError(
            "factorisation: the image of the absolute conic of camera 1 is not positive definite "
            "(near-parallel board poses or too much noise)",
            hint="add board poses with larger, varied tilts, or fix the skew",
        )
    K1 = np.linalg.solve(Ni[0], np.linalg.inv(L.T))
    K1 = K1 / K1[2, 2]
    K1inv = np.linalg.inv(K1)
    w = K1inv.T @ K1inv
    p, q = pq[:, :, 0], pq[:, :, 1]
    bsq = 0.5 * (np.einsum("ja,ab,jb->j", p, w, p) + np.einsum("ja,ab,jb->j", q, w, q))
    if np.any(bsq <= 0):
        raise DegenerateGeometryError("factorisation: non-positive plane scale (beta^2 <= 0)")
    beta = np.sqrt(bsq)
    centre = np.linalg.solve(Np, [0.0, 0.0, 1.0])[:2]
    Ks, Rs, ts, R_f, t_f, zc = _cameras_and_planes(Pp, Qp, K1inv, beta, centre)
    if np.all(zc < 0):
        notes.append("all depths negative: negated beta and re-solved the plane at infinity")
        beta = -beta
        Ks, Rs, ts, R_f, t_f, zc = _cameras_and_planes(Pp, Qp, K1inv, beta, centre)
    cheir = bool(np.all(zc > 0))
    if not cheir:
        notes.append("some board poses lie behind some cameras in the linear solution")
    return FactorizationResult(
        K=Ks,
        R=Rs,
        t=ts,
        R_f=R_f,
        t_f=t_f,
        singular_values=S,
        singular_values_raw=sv_raw,
        sigma_ratio=ratio,
        mu=mu,
        mu_appendix_b=mu_b,
        offdiag_ratio=off,
        iac_singular_values=iac_sv,
        beta=np.abs(beta),
        cheirality_ok=cheir,
        notes=notes,
    )
