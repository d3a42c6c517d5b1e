"""Perspectivity between two calibration planes, the perspective centre and the camera matrix.

Wei & Ma 1994 §III (eqs. 15-37, Lemmas 1-4); docs/methods/twoplane.md §2-§6.

Frames: ``O1`` and ``O2`` are the frames of the calibration planes (``Z = 0`` on each plane),
related by the known rigid transform ``X1 = Rbar X2 + tbar`` (eq. 16; ``plane1_from_plane2``).
``C`` (3x3, eq. 15) maps homogeneous ``pi1`` coordinates ``x_w1 = (X1, Y1, 1)`` of a line of
sight to its ``pi2`` coordinates: ``rho x_w2 = C x_w1``. ``Rhat = (rbar_1, rbar_2, tbar)`` and
``C' = Rhat C`` (eq. 18) give the ``pi2`` point in ``O1``: ``C' x_w1 / (c3 . x_w1)``.

* Common line ``l`` of the planes in ``O1`` (eq. 19): ``k1 X1 + k2 Y1 + k3 = 0`` with
  ``k1 = rbar_13``, ``k2 = rbar_23``, ``k3 = -(rbar_13 t1 + rbar_23 t2 + rbar_33 t3)``.
* Lemma 1: ``C`` is a perspectivity iff ``l`` is pointwise invariant. Lemma 2 (eqs. 20-24):
  constraints C1-C5 (ordinary position); Lemma 2' (eqs. 25-29): C1p-C5p (parallel planes).
* Coordinate-free implementation (docs/methods/twoplane.md §2.1, :func:`constraint_matrix`): for three distinct
  points ``x`` of ``l`` (points at infinity for parallel planes) the 3-D point
  ``y = [Rhat C x ; c3 . x]`` must be proportional to ``(x1, x2, 0, x3)``: 6 minors each, 18
  rows linear in ``vec(C)``, rank 5; ``C = reshape(N gamma)`` with the 9x4 null-space basis
  ``N`` covers both cases without branching.
* Lemma 3 (eqs. 33-37, :func:`viewing_matrix`, :func:`perspective_centre`): the viewing vector
  ``v = (c'1.x - X1 c3.x, c'2.x - Y1 c3.x, c'3.x)`` (eq. 33 with its OCR error corrected,
  docs/methods/twoplane.md §4) equals ``(k.x) V x`` with
  ``V = [[v11, 0, v13], [0, v11, v23], [0, 0, v33]]`` (eqs. 35, 36), and the
  centre is ``Cc = (-v13, -v23, -v33)/v11`` (eq. 37). When ``k1`` or ``k2`` is near 0 in the
  ordinary case (excluded by the paper) the centre is the least-squares intersection of the
  lines of sight instead (docs/methods/twoplane.md §4).
* Lemma 4 (docs/methods/twoplane.md §6, our reconstruction; :func:`camera_matrix_lemma4`): with 1st-order
  mappings and ``H1 = A^-1``, ``P = [h1, h2, -(h1 Cx + h2 Cy + h3)/Cz, h3]`` is the 3x4
  camera matrix in ``O1``; an RQ decomposition gives ``K, R, t``.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
import scipy.linalg

from ..._errors import DegenerateGeometryError
from ...geometry.pose import Pose
from ...geometry.rotation import nearest_rotation

__all__ = [
    "PARALLEL_TOL",
    "common_line",
    "planes_parallel",
    "idealised_parallel",
    "constraint_matrix",
    "perspectivity_basis",
    "PerspectivityCheck",
    "constraint_residuals",
    "perspectivity_from_centre",
    "viewing_matrix",
    "ViewingMatrix",
    "perspective_centre",
    "CameraMatrix",
    "camera_matrix_lemma4",
]

PARALLEL_TOL = 1e-6
"""Planes are parallel when ``|rbar_13|, |rbar_23| < PARALLEL_TOL`` (docs/methods/twoplane.md §2)."""


def _rhat(plane1_from_plane2: Pose) -> np.ndarray:
    R, t = plane1_from_plane2.R, plane1_from_plane2.t
    return np.column_stack([R[:, 0], R[:, 1], t])


def common_line(plane1_from_plane2: Pose) -> np.ndarray:
    """``(k1, k2, k3)`` of the common line ``k1 X1 + k2 Y1 + k3 = 0`` in ``O1`` (eq. 19)."""
    R, t = plane1_from_plane2.R, plane1_from_plane2.t
    return np.array([R[0, 2], R[1, 2], -(R[:, 2] @ t)])


def planes_parallel(plane1_from_plane2: Pose, tol: float = PARALLEL_TOL) -> bool:
    """True when ``|rbar_13|, |rbar_23| < tol`` (the planes are parallel, docs/methods/twoplane.md §2)."""
    R = plane1_from_plane2.R
    return bool(abs(R[0, 2]) < tol and abs(R[1, 2]) < tol)


def idealised_parallel(plane1_from_plane2: Pose) -> Pose:
    """The transform with ``rbar_13 = rbar_23 = rbar_31 = rbar_32 = 0`` (re-orthonormalised).

    Planes within :data:`PARALLEL_TOL` of parallel are treated as exactly parallel in the
    constraints C1p-C5p and in eq. 36 (the neglected tilt is below 1e-6 rad).
    """
    R = plane1_from_plane2.R
    M = np.array([[R[0, 0], R[0, 1], 0.0], [R[1, 0], R[1, 1], 0.0], [0.0, 0.0, np.sign(R[2, 2]) or 1.0]])
    return Pose(nearest_rotation(M), plane1_from_plane2.t)


def _line_points(plane1_from_plane2: Pose, centre_xy, radius: float, parallel: bool) -> np.ndarray:
    """Three distinct homogeneous points of the common line (unit norm), (3, 3) rows."""
    if parallel:
        pts = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    else:
        k = common_line(plane1_from_plane2)
        nrm = np.hypot(k[0], k[1])
        n = k[:2] / nrm
        dirn = np.array([-n[1], n[0]])
        c = np.asarray(centre_xy, dtype=np.float64)
        foot = c - (n @ c + k[2] / nrm) * n  # point of l nearest to the working region's centre
        spread = max(radius, np.linalg.norm(foot - c), 1e-300)
        pts = np.array([[*(foot + s * spread * dirn), 1.0] for s in (-1.0, 0.0, 1.0)])
    return pts / np.linalg.norm(pts, axis=1, keepdims=True)


def constraint_matrix(
    plane1_from_plane2: Pose,
    *,
    parallel: bool | None = None,
    centre_xy=(0.0, 0.0),
    radius: float = 1.0,
) -> np.ndarray:
    """The 18 x 9 linear perspectivity constraints on row-major ``vec(C)`` (docs/methods/twoplane.md §2.1).

    Parameters
    ----------
    plane1_from_plane2
        ``(Rbar, tbar)``: ``X1 = Rbar X2 + tbar`` (mm).
    parallel
        Use the three points at infinity ``(1,0,0), (0,1,0), (1,1,0)`` (parallel planes); the
        default decides by :func:`planes_parallel`.
    centre_xy, radius
        Centre (mm, ``O1``) and radius of the working region on ``pi1``: the finite points of
        the common line are placed around the foot of ``centre_xy``, spread by ``radius`` (or by
        the distance to the line, if larger).

    Returns
    -------
    (18, 9) array
        Rows ``t_b L_a - t_a L_b`` of the 2x2 minors, each scaled to unit norm (zero rows kept).
    """
    if parallel is None:
        parallel = planes_parallel(plane1_from_plane2)
    if parallel:
        plane1_from_plane2 = idealised_parallel(plane1_from_plane2)
    Rh = _rhat(plane1_from_plane2)
    rows = []
    for x in _line_points(plane1_from_plane2, centre_xy, radius, parallel):
        L = np.zeros((4, 9))
        Ix = np.kron(np.eye(3), x[None, :])  # C x = Ix vec(C)
        L[:3] = Rh @ Ix
        L[3, 6:9] = x
        t = np.array([x[0], x[1], 0.0, x[2]])
        for a, b in combinations(range(4), 2):
            rows.append(t[b] * L[a] - t[a] * L[b])
    Phi = np.array(rows)
    nr = np.linalg.norm(Phi, axis=1, keepdims=True)
    return Phi / np.where(nr > 0, nr, 1.0)


def perspectivity_basis(Phi: np.ndarray, T1: np.ndarray | None = None, T2: np.ndarray | None = None) -> np.ndarray:
    """Orthonormal 9x4 null-space basis ``N`` of the constraints (docs/methods/twoplane.md §2.1).

    With plane normalisers ``T1``, ``T2`` the basis is for ``C_n = T2 C T1^-1`` (normalised
    coordinates), ``vec(C) = (T2^-1 kron T1^T) vec(C_n)``.

    Raises
    ------
    DegenerateGeometryError
        If the constraint system does not have rank 5 (e.g. coincident planes).
    """
    if T1 is not None:
        Phi = Phi @ np.kron(np.linalg.inv(T2), T1.T)
        Phi = Phi / np.maximum(np.linalg.norm(Phi, axis=1, keepdims=True), 1e-300)
    _, sv, Vt = np.linalg.svd(Phi)
    if sv[4] <= 1e-9 * sv[0] or sv[5] > 1e-9 * sv[0]:
        raise DegenerateGeometryError(
            f"the perspectivity constraints do not have rank 5 (singular values {sv[3:7] / sv[0]})",
            hint="check the known plane transforms: the calibration planes must be distinct",
        )
    return Vt[5:].T


@dataclass
class PerspectivityCheck:
    """How well a plane-to-plane map ``C`` satisfies the perspectivity constraints.

    Attributes
    ----------
    parallel
        True: C1p-C5p (Lemma 2'); False: C1-C5 and the redundant C6-C8 (Lemma 2).
    names
        Constraint names.
    relative
        Each constraint's value, unit-free (0 for a perspectivity, about 1e-3 for a 0.1 % perturbation).
        Parallel planes: C1p, C2p as ``|c31| scale / |c33|``, ``|c32| scale / |c33|``; C3p, C5p
        relative to ``|c'11|``; C4p relative to ``|c'11| + |c'22|``. Ordinary position: the constraint
        in plane coordinates divided by ``scale`` (where it keeps its form and every term is unit-free),
        divided by ``|k| |(C, C')|`` there (docs/methods/twoplane.md §2).
    coordinate_free
        ``|Phi vec(C_n)| / |vec(C_n)|`` of the docs/methods/twoplane.md §2.1 system in normalised plane coordinates.
    """

    parallel: bool
    names: tuple[str, ...]
    relative: np.ndarray
    coordinate_free: float

    @property
    def max_relative(self) -> float:
        return float(np.max(self.relative))


def _rel(*terms) -> float:
    den = sum(abs(t) for t in terms)
    return abs(sum(terms)) / den if den > 0 else 0.0


def constraint_residuals(
    C: np.ndarray,
    plane1_from_plane2: Pose,
    *,
    parallel: bool | None = None,
    scale: float = 1.0,
    T1: np.ndarray | None = None,
    T2: np.ndarray | None = None,
) -> PerspectivityCheck:
    """Evaluate C1-C5 (eqs. 20-24; with C6-C8) or C1p-C5p (eqs. 25-29) for ``C``.

    Parameters
    ----------
    C
        (3, 3) map ``pi1 -> pi2`` in metric plane coordinates (mm).
    plane1_from_plane2
        ``(Rbar, tbar)``.
    parallel
        Constraint set; default :func:`planes_parallel`.
    scale
        Typical ``|X1|, |Y1|`` of the working region (mm); C1p and C2p compare
        ``c31 X1`` and ``c32 Y1`` with ``c33``; the ordinary constraints are evaluated in plane
        coordinates divided by it.
    T1, T2
        Plane normalisers for the coordinate-free residual (identity by default).
    """
    if parallel is None:
        parallel = planes_parallel(plane1_from_plane2)
    if parallel:
        plane1_from_plane2 = idealised_parallel(plane1_from_plane2)
    C = np.asarray(C, dtype=np.float64)
    Cp = _rhat(plane1_from_plane2) @ C
    c = lambda i, j: C[i - 1, j - 1]  # noqa: E731
    cp = lambda i, j: Cp[i - 1, j - 1]  # noqa: E731
    if parallel:
        names = ("C1p", "C2p", "C3p", "C4p", "C5p")
        c33 = max(abs(c(3, 3)), 1e-300)
        c11 = max(abs(cp(1, 1)), 1e-300)
        rel = [
            abs(c(3, 1)) * scale / c33,
            abs(c(3, 2)) * scale / c33,
            abs(cp(2, 1)) / c11,
            _rel(cp(1, 1), -cp(2, 2)),
            abs(cp(1, 2)) / c11,
        ]
    else:
        # Each constraint is bilinear in the common line k and the entries of C and C', and keeps its form
        # when the plane coordinates are divided by the working size L (k -> (k1, k2, k3 / L),
        # C -> D^-1 C D, C' -> (r1, r2, tbar / L) (D^-1 C D), D = diag(L, L, 1)): in those coordinates every
        # term is unit-free, and a constraint's value relative to |k| |(C, C')| is ~1e-16 for one that holds
        # to round-off. (Relative to its own terms' magnitudes, a constraint that reduces to one term, as
        # C1, C3, C6 and C8 do for planes tilted about the X1 axis, k1 = 0, read 1 however well it held.)
        L = float(scale) if scale > 0 else 1.0
        D = np.array([L, L, 1.0])
        Cs = C * D[None, :] / D[:, None]
        Rs = _rhat(plane1_from_plane2) * np.array([1.0, 1.0, 1.0 / L])[None, :]
        Cps = Rs @ Cs
        k1, k2, k3 = np.asarray(common_line(plane1_from_plane2), dtype=np.float64) * np.array([1.0, 1.0, 1.0 / L])
        c = lambda i, j: Cs[i - 1, j - 1]  # noqa: E731
        cp = lambda i, j: Cps[i - 1, j - 1]  # noqa: E731
        names = ("C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8")
        values = np.array([
            k2 * cp(3, 1) - k1 * cp(3, 2),
            k3 * cp(3, 2) - k2 * cp(3, 3),
            k2 * c(3, 1) - k1 * c(3, 2),
            k2 * cp(1, 1) - k2 * c(3, 3) - k1 * cp(1, 2) + k3 * c(3, 2),
            k3 * cp(1, 2) - k2 * cp(1, 3),
            k1 * cp(3, 3) - k3 * cp(3, 1),
            k1 * cp(2, 2) - k1 * c(3, 3) + k3 * c(3, 1) - k2 * cp(2, 1),
            k1 * cp(2, 3) - k3 * cp(2, 1),
        ])
        size = float(np.sqrt(k1 * k1 + k2 * k2 + k3 * k3) * np.sqrt(np.sum(Cs * Cs) + np.sum(Cps * Cps)))
        rel = np.abs(values) / max(size, 1e-300)
    Phi = constraint_matrix(plane1_from_plane2, parallel=parallel)
    Cn = C if T1 is None else T2 @ C @ np.linalg.inv(T1)
    if T1 is not None:
        Phi = Phi @ np.kron(np.linalg.inv(T2), T1.T)
        Phi = Phi / np.maximum(np.linalg.norm(Phi, axis=1, keepdims=True), 1e-300)
    cf = float(np.linalg.norm(Phi @ Cn.ravel()) / np.linalg.norm(Cn))
    return PerspectivityCheck(bool(parallel), names, np.array(rel, dtype=np.float64), cf)


def perspectivity_from_centre(centre: np.ndarray, plane1_from_plane2: Pose) -> np.ndarray:
    """``C(Cc) = S M4`` (docs/methods/twoplane.md §2.1, alternative parametrisation): the perspectivity of a centre.

    Parameters
    ----------
    centre
        (3,) perspective centre in ``O1`` (mm), on neither plane.
    plane1_from_plane2
        ``(Rbar, tbar)``.

    Returns
    -------
    (3, 3) C, unit Frobenius norm.
    """
    Rb, tb = plane1_from_plane2.R, plane1_from_plane2.t
    Cc = np.asarray(centre, dtype=np.float64)
    n2 = Rb[:, 2]
    d2 = n2 @ tb
    Bm = np.diag([1.0, 1.0, 0.0])
    e3 = np.array([0.0, 0.0, 1.0])
    M4 = np.vstack([
        np.outer(Cc, n2 @ Bm) - d2 * np.outer(Cc, e3) + (d2 - n2 @ Cc) * Bm,
        (n2 @ Bm - (n2 @ Cc) * e3)[None, :],
    ])
    RbT = Rb.T
    S = np.zeros((3, 4))
    S[:2, :3] = RbT[:2]
    S[:2, 3] = -(RbT @ tb)[:2]
    S[2, 3] = 1.0
    C = S @ M4
    return C / np.linalg.norm(C)


@dataclass
class ViewingMatrix:
    """Lemma 3: ``v = (k.x) V x`` (eqs. 34-36) and the perspective centre (eq. 37).

    Attributes
    ----------
    V
        (3, 3) ``[[v11, 0, v13], [0, v11, v23], [0, 0, v33]]``.
    centre
        (3,) ``(-v13/v11, -v23/v11, -v33/v11)`` in ``O1`` (mm).
    parallel
        Which formula was used: eq. 36 (parallel) or eq. 35 (ordinary).
    """

    V: np.ndarray
    centre: np.ndarray
    parallel: bool


def viewing_matrix(C: np.ndarray, plane1_from_plane2: Pose, *, parallel: bool | None = None) -> ViewingMatrix:
    """Viewing matrix and perspective centre by Lemma 3 (eqs. 35-37).

    Ordinary position (eq. 35): ``v11 = -c32/k2, v13 = c'12/k2, v23 = c'21/k1, v33 = c'32/k2``.
    Parallel planes (eq. 36): ``v11 = c'11 - c33, v13 = c'13, v23 = c'23, v33 = tbar_3 c33``.

    Raises
    ------
    DegenerateGeometryError
        If ``v11`` vanishes (centre at infinity or on a plane, coincident planes), or, in the
        ordinary case, ``k1`` or ``k2`` is 0 (use :func:`perspective_centre` with rays).
    """
    if parallel is None:
        parallel = planes_parallel(plane1_from_plane2)
    if parallel:
        plane1_from_plane2 = idealised_parallel(plane1_from_plane2)
    C = np.asarray(C, dtype=np.float64)
    C = C / np.linalg.norm(C)
    Cp = _rhat(plane1_from_plane2) @ C
    if parallel:
        v11 = Cp[0, 0] - C[2, 2]
        v13, v23 = Cp[0, 2], Cp[1, 2]
        v33 = plane1_from_plane2.t[2] * C[2, 2]
    else:
        k1, k2, _ = common_line(plane1_from_plane2)
        if k1 == 0 or k2 == 0:
            raise DegenerateGeometryError(
                "Lemma 3 (eq. 35) needs k1 != 0 and k2 != 0: the common line of the planes is parallel to an axis",
                hint="compute the centre as the intersection of the lines of sight",
            )
        v11 = -C[2, 1] / k2
        v13 = Cp[0, 1] / k2
        v23 = Cp[1, 0] / k1
        v33 = Cp[2, 1] / k2
    V = np.array([[v11, 0.0, v13], [0.0, v11, v23], [0.0, 0.0, v33]])
    if not np.all(np.isfinite(V)) or abs(v11) <= 1e-12 * np.linalg.norm(V):
        raise DegenerateGeometryError(
            "the perspective centre is undefined (v11 = 0 in Lemma 3): coincident planes, or the "
            "centre on a calibration plane or at infinity",
            hint="use two distinct calibration planes, both in front of the camera",
        )
    return ViewingMatrix(V, np.array([-v13, -v23, -v33]) / v11, bool(parallel))


def perspective_centre(
    C: np.ndarray,
    plane1_from_plane2: Pose,
    *,
    method: str = "auto",
    region_xy: np.ndarray | None = None,
    min_k: float = 1e-3,
) -> tuple[np.ndarray, str]:
    """Perspective centre in ``O1`` (mm) of a perspectivity ``C``.

    Parameters
    ----------
    C
        (3, 3) perspectivity ``pi1 -> pi2`` (metric).
    method
        ``"lemma3"`` (eq. 37), ``"rays"`` (least-squares intersection of the lines joining
        ``x`` and ``C x`` over ``region_xy``), or ``"auto"``: Lemma 3 unless the planes are in
        ordinary position with ``min(|k1|, |k2|) < min_k |(k1, k2)|`` (eq. 35 divides by
        ``k1``, ``k2``) or nearly parallel, ``|(k1, k2)| < min_k``.
    region_xy
        (N, 2) ``pi1`` points (mm) spanning the working region, for ``"rays"``.

    Returns
    -------
    centre, method used
    """
    if method == "auto":
        k = common_line(plane1_from_plane2)
        par = planes_parallel(plane1_from_plane2)
        kn = np.hypot(k[0], k[1])
        method = "lemma3" if par or (min(abs(k[0]), abs(k[1])) >= min_k * kn and kn >= min_k) else "rays"
    if method == "lemma3":
        return viewing_matrix(C, plane1_from_plane2).centre, "lemma3"
    if method != "rays":
        raise ValueError(f"unknown centre method {method!r}")
    if region_xy is None:
        raise ValueError("method='rays' needs region_xy")
    x = np.column_stack([region_xy, np.ones(len(region_xy))])
    y = x @ np.asarray(C, dtype=np.float64).T
    P2 = plane1_from_plane2.apply(np.column_stack([y[:, :2] / y[:, 2:], np.zeros(len(y))]))
    P1 = np.column_stack([region_xy, np.zeros(len(region_xy))])
    return ls_centre(P1, P2 - P1), "rays"


def ls_centre(origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Least-squares intersection ``argmin sum |(I - d d^T)(X - o)|^2`` of many lines (docs/methods/twoplane.md §1.2).

    Raises
    ------
    DegenerateGeometryError
        If the lines are (nearly) parallel: no finite centre.
    """
    d = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    ok = np.all(np.isfinite(d), axis=1) & np.all(np.isfinite(origins), axis=1)
    d, o = d[ok], origins[ok]
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    A = P.sum(0)
    b = np.einsum("nij,nj->i", P, o)
    w = np.linalg.eigvalsh(A)
    if len(d) < 2 or w[0] <= 1e-12 * w[-1]:
        raise DegenerateGeometryError(
            "the lines of sight are parallel: the perspective centre is at infinity",
            hint="check the plane transforms and the image points",
        )
    return np.linalg.solve(A, b)


@dataclass
class CameraMatrix:
    """Lemma 4: the camera matrix and the physical parameters from 1st-order mappings.

    Attributes
    ----------
    P
        (3, 4) camera matrix in ``O1`` coordinates (``lambda m = P (X1, Y1, Z1, 1)``), scaled
        so that ``P = K [R | t]``.
    K
        (3, 3) intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` (pixels).
    cam_from_plane1
        Pose ``X_cam = R X1 + t`` (mm).
    """

    P: np.ndarray
    K: np.ndarray
    cam_from_plane1: Pose


def _rq(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M = K R`` with K upper triangular (positive diagonal) and R orthogonal."""
    K, R = scipy.linalg.rq(M)
    D = np.diag(np.sign(np.diag(K)))
    return K @ D, D @ R


def camera_matrix_lemma4(A1: np.ndarray, centre: np.ndarray) -> CameraMatrix:
    """Lemma 4 (docs/methods/twoplane.md §6): ``P = [h1, h2, -(h1 Cx + h2 Cy + h3)/Cz, h3]`` and its decomposition.

    Parameters
    ----------
    A1
        (3, 3) 1st-order back-projection ``rho (X1, Y1, 1) = A1 (u, v, 1)`` in raw pixels
        (``RationalMap.expanded()``).
    centre
        (3,) perspective centre in ``O1`` (mm), ``Cz != 0``.

    Returns
    -------
    CameraMatrix
        ``P = K [R | t]`` with ``det R = 1``, ``K[2, 2] = 1``, positive diagonal.
    """
    H1 = np.linalg.inv(np.asarray(A1, dtype=np.float64))
    Cx, Cy, Cz = np.asarray(centre, dtype=np.float64)
    if abs(Cz) <= 1e-12 * max(abs(Cx), abs(Cy), 1.0):
        raise DegenerateGeometryError(
            "Lemma 4 needs the centre off plane 1 (Cz != 0)", hint="use planes that do not contain the camera"
        )
    h1, h2, h3 = H1.T
    P = np.column_stack([h1, h2, -(h1 * Cx + h2 * Cy + h3) / Cz, h3])
    if np.linalg.det(P[:, :3]) < 0:
        P = -P
    K, R = _rq(P[:, :3])
    lam = K[2, 2]
    K = K / lam
    t = np.linalg.solve(K, P[:, 3] / lam)
    return CameraMatrix(P / lam, K, Pose(R, t))
