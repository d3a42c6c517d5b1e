"""Faugeras-Toscani linear perspective-matrix ("M-matrix") calibration and its decomposition.

docs/methods/baselines.md §B4 (Wei & Ma 1994, Table II "M-matrix"; Faugeras & Toscani 1986). Equation solved,
for non-coplanar world points ``X_k`` and pixels ``(u_k, v_k)``::

    m1.X + m14 - u (m3.X + m34) = 0,     m2.X + m24 - v (m3.X + m34) = 0

written ``A w + B m3 = 0`` with ``w = (m1, m14, m2, m24, m34)`` and minimised subject to
``||m3|| = 1`` (a constraint invariant to Euclidean changes of the world frame):
``m3`` is the right singular vector of the smallest singular value of ``(I - A A^+) B`` and
``w = -A^+ B m3``. The world points and the pixels are normalised by similarity transforms
first; the constrained criterion is invariant to both, so the normalisation changes only the
conditioning, not the estimate.

Decomposition (zero-skew camera ``K = [[alpha_u, 0, u0], [0, alpha_v, v0], [0, 0, 1]]``):
``eps = sign(median(m3.X + m34))``, ``u0 = m1.m3``, ``v0 = m2.m3``, ``alpha_u = |m1 x m3|``,
``alpha_v = |m2 x m3|``, ``r3 = eps m3``, ``r1 = eps (m1 - u0 m3)/alpha_u``,
``r2 = eps (m2 - v0 m3)/alpha_v``, ``t = eps ((m14 - u0 m34)/alpha_u, (m24 - v0 m34)/alpha_v, m34)``,
``R = nearest_rotation([r1; r2; r3])`` with the orthogonality error ``|R_raw R_raw^T - I|``
reported. ``k = alpha_v/alpha_u`` (Wei-Ma's scale factor).

Preconditions: at least 6 points, not coplanar (``[X Y Z 1]`` must have rank 4; two distinct
planes suffice). Without distortion correction the estimate is biased by lens distortion
(docs/methods/baselines.md §B4); the C'M-matrix applies the explicit radial correction first
(:func:`planecal.solvers.radial_invariants.cm_matrix`).

This module also holds a helper shared by the baseline solvers (Tsai, Classic, the radial
invariants): :func:`known_plane_points`, the world points of observations of planes at known
relative positions. (:func:`dense_lm`, the Levenberg-Marquardt on a small dense problem, is
:func:`planecal.optim.dense.dense_lm`; the name stays importable from here.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .._errors import InputError
from .._perf import single_threaded_blas
from ..geometry.normalise import apply_similarity, similarity_normaliser
from ..geometry.pose import Pose
from ..geometry.rotation import nearest_rotation
from ..models.camera import Camera
from ..observations import Observations
from ..optim.dense import DenseFit, dense_lm
from .outliers import outlier_rows
from .results import CalibrationResult, own_copy, quality_warnings

__all__ = [
    "MMatrixEstimate",
    "estimate_mmatrix",
    "mmatrix",
    "DenseFit",
    "dense_lm",
    "known_plane_points",
    "coplanarity",
    "linear_result",
]

#: ``options["estimated_by"]`` of the M-matrix results: the intrinsics come from the closed form, which
#: gives no covariance (the summary shows them so, not "(fixed)").
CLOSED_FORM = {n: "closed form, no standard deviation" for n in ("fx", "fy", "cx", "cy")}

#: Points whose world coordinates span less than this relative thickness are coplanar.
COPLANAR_TOL = 1e-6


# ---------------------------------------------------------------------------------------------
# shared helpers
def known_plane_points(observations: Observations, method: str) -> list[np.ndarray]:
    """Per view (N_v, 3) world points ``world_from_board @ object_points``.

    Raises
    ------
    InputError
        If a view lacks its plane transform (``world_from_board``).
    """
    if not isinstance(observations, Observations):
        raise InputError(f"expected Observations, got {type(observations).__name__}")
    if not observations.views:
        raise InputError(f"{method}: no views")
    missing = [v.name for v in observations.views if v.world_from_board is None]
    if missing:
        raise InputError(
            f"{method} needs planes at known relative positions, but views {', '.join(missing[:5])}"
            f"{' ...' if len(missing) > 5 else ''} have unknown plane transforms (no world_from_board)",
            hint="give every view its world_from_board (e.g. the z-raiser positions), or use the "
            "planar calibration (planecal calibrate) for a board at unknown poses",
        )
    return [v.world_points for v in observations.views]


def coplanarity(X: np.ndarray) -> float:
    """Relative thickness of a point set: smallest/largest singular value of the centred points."""
    Xc = X - X.mean(0)
    s = np.linalg.svd(Xc, compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def linear_result(
    obs: Observations,
    camera: Camera,
    cam_from_world: Pose,
    residuals: list[np.ndarray],
    *,
    method: str,
    n_unknowns: int,
    init: dict,
    options: dict,
    std: dict[str, float] | None = None,
    free_names: list[str] | None = None,
    covariance: np.ndarray | None = None,
    pose_std: np.ndarray | None = None,
    iterations: int = 0,
    converged: bool = True,
    stop_reason: str = "closed form",
) -> CalibrationResult:
    """A :class:`CalibrationResult` for a known-plane calibration (one camera pose in the world), holding
    ``obs`` (the observations the ``residuals`` refer to: residuals, coverage and the world unit of the
    report, measure and diff come from them)."""
    n = sum(len(r) for r in residuals)
    sq = np.concatenate([np.sum(r * r, -1) for r in residuals]) if n else np.zeros(0)
    rms = float(np.sqrt(np.mean(sq))) if n else 0.0
    per_view = np.array([np.sqrt(np.mean(np.sum(r * r, -1))) if len(r) else 0.0 for r in residuals])
    redundancy = int(2 * n - n_unknowns)
    sigma0 = float(np.sqrt(np.sum(sq) / redundancy)) if redundancy > 0 else float("nan")
    names = list(camera.param_names)
    if std is None:
        std = {k: float("nan") for k in names}
    if free_names is None:
        free_names = []
    if covariance is None:
        covariance = np.full((len(free_names), len(free_names)), np.nan)
    V = len(obs.views)
    if pose_std is None:
        pose_std = np.full((V, 6), np.nan)
    poses = [cam_from_world @ v.world_from_board for v in obs.views]
    return CalibrationResult(
        camera=camera,
        std=std,
        free_names=free_names,
        covariance=covariance,
        rms=rms,
        sigma0=sigma0,
        redundancy=redundancy,
        view_names=obs.names,
        per_view_rms=per_view,
        poses=poses,
        pose_std=pose_std,
        residuals=residuals,
        iterations=iterations,
        converged=converged,
        stop_reason=stop_reason,
        init=init,
        options=options,
        cam_from_world=cam_from_world,
        method=method,
        outliers=outlier_rows(obs.names, residuals, obs.views, sigma0),
        warnings=quality_warnings(camera, std, rms, points=np.concatenate([v.image_points for v in obs.views])),
        observations=own_copy(obs),
    )


def reprojection_residuals(camera: Camera, cam_from_world: Pose, obs: Observations, world: list[np.ndarray]):
    """Per view (N_v, 2) residuals ``project - measured`` (pixels)."""
    return [camera.project(cam_from_world.apply(X)) - v.image_points for v, X in zip(obs.views, world)]


# ---------------------------------------------------------------------------------------------
# the M-matrix
@dataclass
class MMatrixEstimate:
    """Perspective matrix and its decomposition (docs/methods/baselines.md §B4).

    Attributes
    ----------
    M
        (3, 4) perspective matrix (pixels from world), scaled so that ``||m3|| = 1`` and the
        points have positive depth ``m3.X + m34 > 0``.
    u0, v0, alpha_u, alpha_v
        Principal point and focal lengths (pixels) of the zero-skew decomposition.
    R_raw
        (3, 3) rows ``r1, r2, r3`` before orthogonalisation.
    R, t
        ``cam_from_world``: ``X_c = R X_w + t`` (``R`` the nearest rotation to ``R_raw``).
    orthogonality
        ``|R_raw R_raw^T - I|`` (Frobenius); 0 for a perfect zero-skew perspective camera.
    n_points
        Number of points.
    """

    M: np.ndarray
    u0: float
    v0: float
    alpha_u: float
    alpha_v: float
    R_raw: np.ndarray
    R: np.ndarray
    t: np.ndarray
    orthogonality: float
    n_points: int

    @property
    def k(self) -> float:
        """Wei-Ma's scale factor ``alpha_v/alpha_u`` (= f_y/f_x)."""
        return self.alpha_v / self.alpha_u

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.alpha_u, 0.0, self.u0], [0.0, self.alpha_v, self.v0], [0.0, 0.0, 1.0]])

    @property
    def cam_from_world(self) -> Pose:
        return Pose(self.R, self.t)

    def to_dict(self) -> dict:
        return {
            "M": self.M.tolist(),
            "u0": self.u0,
            "v0": self.v0,
            "alpha_u": self.alpha_u,
            "alpha_v": self.alpha_v,
            "k": self.k,
            "R_raw": self.R_raw.tolist(),
            "orthogonality": self.orthogonality,
            "n_points": self.n_points,
        }


def estimate_mmatrix(world_points, pixels) -> MMatrixEstimate:
    """Faugeras-Toscani M-matrix with ``||m3|| = 1`` and its decomposition.

    Parameters
    ----------
    world_points
        (N, 3) world points (e.g. mm), not coplanar, N >= 6.
    pixels
        (N, 2) pixels (distortion-free, or corrected).

    Raises
    ------
    InputError
        Fewer than 6 points, or coplanar points (M undetermined).
    """
    X = np.asarray(world_points, dtype=np.float64).reshape(-1, 3)
    uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    N = len(X)
    if N != len(uv):
        raise InputError(f"{N} world points but {len(uv)} pixels")
    if N < 6:
        raise InputError(f"the M-matrix needs at least 6 points, got {N}")
    thick = coplanarity(X)
    if thick < COPLANAR_TOL:
        raise InputError(
            f"the M-matrix needs non-coplanar points, but all {N} points lie in one plane "
            f"(relative thickness {thick:.2g})",
            hint="use points of at least two distinct planes (e.g. two z-raiser positions)",
        )
    TX = similarity_normaliser(X, spread="rms")  # centroid 0, RMS radius 1
    Tu = similarity_normaliser(uv, spread="rms")
    Xn = apply_similarity(TX, X)
    un = apply_similarity(Tu, uv)
    A = np.zeros((2 * N, 9))
    B = np.zeros((2 * N, 3))
    A[0::2, 0:3] = Xn
    A[0::2, 3] = 1.0
    A[0::2, 8] = -un[:, 0]
    A[1::2, 4:7] = Xn
    A[1::2, 7] = 1.0
    A[1::2, 8] = -un[:, 1]
    B[0::2] = -un[:, :1] * Xn
    B[1::2] = -un[:, 1:] * Xn
    Q, _ = np.linalg.qr(A)
    Bp = B - Q @ (Q.T @ B)
    _, _, Vt = np.linalg.svd(Bp, full_matrices=False)
    m3 = Vt[-1]
    w = -np.linalg.lstsq(A, B @ m3, rcond=None)[0]
    Mn = np.array(
        [
            [w[0], w[1], w[2], w[3]],
            [w[4], w[5], w[6], w[7]],
            [m3[0], m3[1], m3[2], w[8]],
        ]
    )
    M = np.linalg.inv(Tu) @ Mn @ TX
    M = M / np.linalg.norm(M[2, :3])
    depth = X @ M[2, :3] + M[2, 3]
    eps = 1.0 if np.median(depth) >= 0 else -1.0
    M = eps * M
    m1, m2, m3 = M[0, :3], M[1, :3], M[2, :3]
    m14, m24, m34 = M[0, 3], M[1, 3], M[2, 3]
    u0 = float(m1 @ m3)
    v0 = float(m2 @ m3)
    au = float(np.linalg.norm(np.cross(m1, m3)))
    av = float(np.linalg.norm(np.cross(m2, m3)))
    R_raw = np.array([(m1 - u0 * m3) / au, (m2 - v0 * m3) / av, m3])
    t = np.array([(m14 - u0 * m34) / au, (m24 - v0 * m34) / av, m34])
    R = nearest_rotation(R_raw)
    ortho = float(np.linalg.norm(R_raw @ R_raw.T - np.eye(3)))
    return MMatrixEstimate(M, u0, v0, au, av, R_raw, R, t, ortho, N)


@single_threaded_blas
def mmatrix(observations: Observations, *, image_points: list[np.ndarray] | None = None) -> CalibrationResult:
    """Calibrate a pinhole camera (zero skew) by the M-matrix from planes at known positions.

    Parameters
    ----------
    observations
        Views whose ``world_from_board`` is known (planes at known relative positions); the
        world points of all views together must not be coplanar.
    image_points
        Per view (N_v, 2) pixels to use instead of the measured ones (e.g. radially corrected
        points for the C'M-matrix); the residuals are still computed against these.

    Returns
    -------
    CalibrationResult
        ``method="mmatrix"``, model ``pinhole``; ``std`` is NaN (a linear method gives no
        covariance, ``options["estimated_by"]`` says "closed form, no standard deviation" for
        ``fx, fy, cx, cy``); ``init["mmatrix"]`` holds the decomposition record.

    Raises
    ------
    InputError
        Unknown plane transforms, fewer than 6 points, coplanar points.
    """
    world = known_plane_points(observations, "the M-matrix method")
    pix = [v.image_points for v in observations.views] if image_points is None else list(image_points)
    est = estimate_mmatrix(np.concatenate(world), np.concatenate(pix))
    cam = Camera("pinhole", [est.alpha_u, est.alpha_v, est.u0, est.v0, 0.0], observations.image_size)
    pose = est.cam_from_world
    res = [cam.project(pose.apply(X)) - m for X, m in zip(world, pix)]
    used = observations if image_points is None else replace(  # (the points the residuals refer to)
        observations, views=[replace(v, image_points=m) for v, m in zip(observations.views, pix)])
    return linear_result(
        used,
        cam,
        pose,
        res,
        method="mmatrix",
        n_unknowns=10,
        init={"mmatrix": est.to_dict()},
        options={"std": "not available: the M-matrix is a linear closed form (NaN)", "estimated_by": dict(CLOSED_FORM)},
    )
