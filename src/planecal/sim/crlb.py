"""Cramér-Rao lower bound of planar-target calibration, from the project's own bundle problem.

For image points with i.i.d. Gaussian noise of standard deviation ``sigma`` (pixels) on u and
v, the Fisher information of the bundle parameters ``theta`` (intrinsics, every board pose,
optionally the board points) is ``J^T J / sigma^2`` with ``J = d project / d theta`` at the
truth, so every unbiased estimator satisfies

    Cov(theta_hat) >= sigma^2 (J^T J)^-1.

:func:`crlb` builds the *same* :class:`~planecal.solvers.bundle.BundleProblem` the estimator
(:func:`planecal.calibrate`) solves -- same lens model, same free and tied parameters, same
rotation increments, same observed points -- linearises it at the true state and inverts the
normal equations with :func:`~planecal.optim.lm.schur_covariance`. The intrinsic covariance it
returns is the Schur complement over the poses, i.e. the marginal covariance with every pose
unknown. With ``board_sigma`` the board points are weighted unknowns (the rigorous bundle of
Zhang Y-J §3.2): their design errors then count as pseudo-observations of sigma ``board_sigma``.

Derived quantities (their gradient applied to the full parameter covariance):

* ``f = (fx + fy) / 2`` -- the paper's single focal length (eqs. 2-16 assume ``fx = fy``);
* ``x0 = cx``;
* ``y0 = -cy`` (photogrammetric y up, docs/conventions.md §3.3); its error magnitude equals cy's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._errors import InputError
from .._perf import single_threaded_blas
from .._util import check_real
from ..geometry.pose import Pose
from ..models.camera import Camera
from ..models.convert import express_in
from ..observations import Observations
from ..optim.lm import schur_covariance
from ..solvers.bundle import BundleProblem, BundleState, CameraBlock
from .scene import synthesize

__all__ = ["CRLB", "crlb", "DERIVED", "PAPER_FREE"]

#: The paper's interior model estimated by the bundle (Zhang Y-J eq. 17-18).
PAPER_FREE = ("fx", "fy", "cx", "cy", "K1", "K2", "P1", "P2")
#: Derived quantities: name -> gradient by full-parameter name.
DERIVED = {
    "f": {"fx": 0.5, "fy": 0.5},
    "x0": {"cx": 1.0},
    "y0": {"cy": -1.0},
}


@dataclass
class CRLB:
    """Cramér-Rao bound of one configuration.

    Attributes
    ----------
    std
        Bound on the standard deviation of every free parameter (by model name, e.g. ``fx``,
        ``K1``; tied parameters included) and of the derived ``f``, ``x0``, ``y0``; units of
        the parameter (pixels for ``fx fy cx cy f x0 y0``).
    free_names
        Names of the free parameters, the order of ``covariance``.
    covariance
        Bound on the covariance of the free parameters (``sigma^2 (J^T J)^-1`` marginalised
        over the poses and board points).
    full_covariance
        The same over the full parameter vector of the model (zeros for fixed parameters,
        tied ones included).
    sigma
        Image noise (pixels) of the bound.
    n_points
        Number of observed image points.
    rank_ok
        False if the information matrix is singular (some parameter not determined); the
        bound is then infinite in that direction and ``std`` holds ``inf`` for it.
    """

    std: dict[str, float]
    free_names: list[str]
    covariance: np.ndarray
    full_covariance: np.ndarray
    sigma: float
    n_points: int
    rank_ok: bool

    def __getitem__(self, name: str) -> float:
        return self.std[name]

    def variance(self, name: str) -> float:
        """Bound on the variance of ``name`` (``std[name] ** 2``)."""
        return self.std[name] ** 2


def _camera_in_model(camera: Camera, model: str | None) -> Camera:
    return camera if model is None else express_in(camera, model)


@single_threaded_blas
def crlb(
    camera: Camera,
    poses: Sequence[Pose],
    board,
    sigma: float,
    *,
    free: Sequence[str] = PAPER_FREE,
    fix_aspect: bool = False,
    model: str | None = None,
    image_size: tuple[int, int] | None = None,
    drop_outside: bool = True,
    board_sigma=None,
    observations: Observations | None = None,
) -> CRLB:
    """Cramér-Rao bound on the intrinsics estimated from views of a planar board.

    Parameters
    ----------
    camera
        True camera. Its model is the estimator's model unless ``model`` is given.
    poses
        True ``cam_from_board`` of every view.
    board
        (N, 3) true board points (Z = 0).
    sigma
        Image noise, pixels (i.i.d. Gaussian on u and v).
    free
        Estimated parameters (model names); the others are fixed at the truth. Default: the
        paper's ``fx fy cx cy K1 K2 P1 P2`` (skew fixed), as ``calibrate(distortion=K1..P2)``.
    fix_aspect
        Tie ``fy = (fy/fx) fx`` as ``calibrate(fix_aspect=True)`` does (``fy`` must not be in
        ``free``; it is removed if it is).
    model
        Estimator's lens model if it differs from ``camera.model`` (the camera is re-expressed
        in it; its distortion must be representable).
    image_size, drop_outside
        Which points are observed: as in :func:`~planecal.sim.scene.synthesize` (points whose
        noise-free projection is inside the image).
    board_sigma
        None (board known exactly), or the a-priori sigma of the board's (X, Y, Z) design
        coordinates (scalar or (3,), board units): the rigorous bundle with the board points
        as weighted unknowns.
    observations
        Use exactly these views' points (object points = true board points) instead of
        synthesising; ``poses`` must match its views.

    Returns
    -------
    CRLB
    """
    cam = _camera_in_model(camera, model)
    lens = cam.lens
    sigma = check_real(sigma, "the noise sigma", positive=True, unit="pixels")
    poses = list(poses)
    if not poses:
        raise InputError("no poses: the bound needs at least one view of the board")
    board = np.asarray(board, dtype=np.float64)
    obs = observations if observations is not None else synthesize(
        cam, poses, board, 0.0, None, image_size, drop_outside)
    if len(obs) != len(poses):
        raise InputError(f"{len(obs)} views but {len(poses)} poses")
    free_mask = np.zeros(lens.n_params, dtype=bool)
    for n in free:
        free_mask[lens.index(n)] = True
    ties = []
    if fix_aspect:
        free_mask[1] = False
        if not free_mask[0]:
            raise InputError("fix_aspect needs fx free")
        ties.append((1, 0, cam.params[1] / cam.params[0]))
    cb = CameraBlock(lens, cam.params, free_mask, ties)
    obj, img, mask, _ = obs.padded(with_index=False)
    V = len(obs)
    R = np.stack([p.R for p in poses])
    t = np.stack([p.t for p in poses])
    kw: dict = {}
    board_state = np.zeros((0, 3))
    if board_sigma is not None:
        bpts, index = obs.board_index()
        pidx = np.full(mask.shape, -1, dtype=np.int64)
        for i, ix in enumerate(index):
            pidx[i, : len(ix)] = ix
        kw = dict(point_index=pidx, board=bpts, board_sigma=np.broadcast_to(np.asarray(board_sigma, float), (3,)),
                  image_sigma=float(sigma))
        board_state = bpts.copy()
    problem = BundleProblem([cb], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj, **kw)
    state = BundleState([cb.apply_ties(cam.params.copy())], np.eye(3)[None], np.zeros((1, 3)), R, t, board_state)
    system = problem.linearize(state)
    cov_r, _, rank_ok, _ = schur_covariance(system, eliminated=False)
    null = np.zeros((problem.n_r, 0))
    if not rank_ok:
        # schur_covariance flags condition numbers above 1e12 (right for a solver); a bound
        # needs the inverse wherever it exists numerically, and inf only along true null
        # directions: redo the inverse with a machine-precision threshold.
        cov_r, null = _careful_inverse(system)
        rank_ok = null.shape[1] == 0
    cols = problem.cam_cols[0]
    cov = cov_r[np.ix_(cols, cols)] * sigma**2
    # full-parameter covariance: T (n_params x n_free), T[free_idx[k], k] = 1, ties folded in
    T = np.zeros((lens.n_params, cb.n_free))
    T[cb.free_idx, np.arange(cb.n_free)] = 1.0
    for dst, src, ratio in ties:
        T[dst, int(np.searchsorted(cb.free_idx, src))] = ratio
    full = T @ cov @ T.T
    null_cam = null[cols]  # null directions of the free intrinsics (other reduced unknowns: board)

    def _var(g_full: np.ndarray) -> float:
        g = T.T @ g_full  # gradient w.r.t. the free parameters
        if null_cam.shape[1] and np.any(np.abs(g @ null_cam) > 1e-6 * max(np.linalg.norm(g), 1e-300)):
            return np.inf  # not estimable from these views
        return float(g @ cov @ g)

    std = {}
    for i, n in enumerate(lens.param_names):
        if free_mask[i] or any(d == i for d, _, _ in ties):
            std[n] = float(np.sqrt(max(_var(np.eye(lens.n_params)[i]), 0.0)))
    for name, grad in DERIVED.items():
        g = np.zeros(lens.n_params)
        for n, w in grad.items():
            g[lens.index(n)] = w
        std[name] = float(np.sqrt(max(_var(g), 0.0)))
    free_names = [lens.param_names[i] for i in cb.free_idx]
    return CRLB(std, free_names, cov, full, float(sigma), int(mask.sum()), bool(rank_ok))


def _careful_inverse(system) -> tuple[np.ndarray, np.ndarray]:
    """Marginal covariance of the reduced unknowns (unscaled) and its null directions.

    Schur complement ``S = H_rr - sum_e H_re,e H_ee,e^-1 H_re,e^T``, Jacobi-scaled, inverted by
    eigen-decomposition; eigenvalues below ``n eps`` times the largest are null directions
    (returned as columns, in unscaled units, normalised), excluded from the pseudo-inverse.
    """
    Hrr, Hre, Hee = system.H_rr, system.H_re, system.H_ee
    S = Hrr.copy()
    if Hee.size:
        X = np.linalg.solve(Hee, np.transpose(Hre, (1, 2, 0)))  # (ne, b, nr) = H_ee^-1 H_er
        S -= np.einsum("reb,ebs->rs", Hre, X)
    d = np.sqrt(np.maximum(np.diag(S), 1e-300))
    w, Q = np.linalg.eigh(S / np.outer(d, d))
    tol = len(w) * np.finfo(float).eps * max(w[-1], 1e-300)
    keep = w > tol
    inv = (Q[:, keep] / w[keep]) @ Q[:, keep].T
    null = Q[:, ~keep] / d[:, None]
    if null.size:
        null = null / np.linalg.norm(null, axis=0)
    return inv / np.outer(d, d), null
