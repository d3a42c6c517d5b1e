"""Classic full nonlinear calibration from planes at known relative positions (docs/methods/baselines.md §B5).

Wei & Ma 1994's "Classic" method (their ref. [25], Weng et al.): one camera, several planes
whose rigid transforms ``world_from_board`` are known (e.g. a z-raiser), unknowns ``R, T``
(the single camera pose ``cam_from_world``), ``f_x, f_y, u0, v0`` and the radial correction
``k1'`` about the principal point with ``k = f_y/f_x`` (model ``radial_correction``,
docs/conventions.md §5.4)::

    ubar = u + k1' du (k^2 du^2 + dv^2),   vbar = v + k1' dv (k^2 du^2 + dv^2)
    (ubar, vbar) = (f_x x_c/z_c + u0, f_y y_c/z_c + v0),   X_c = R X_w + T

minimised as an image-space residual ``project(X_c) - m`` (the model projects by the radial
cubic in closed form), starting from the M-matrix on the raw points (docs/methods/baselines.md §B4) with
``k1' = 0``. At least 6 points (11 unknowns) on at least two planes (non-coplanar, for the
initialisation).

Implementation: the structured bundle of :mod:`planecal.solvers.bundle` with the reference
frame = the world frame, the frames fixed to each view's ``world_from_board`` and the camera
pose free. The other lens models of :func:`planecal.calibrate` (``--distortion`` terms) are
accepted too; Wei-Ma note that the non-radial terms did not converge on their data.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._perf import single_threaded_blas
from .._util import check_bool, check_int
from ..geometry.pose import Pose
from ..geometry.rotation import hat
from ..models.base import CameraModel, get_model
from ..observations import Observations
from ..optim.lm import LMOptions
from ._converge import require_converged
from .bundle import BundleProblem, BundleSolution, BundleState, CameraBlock, camera_block, solve_bundle
from .mmatrix import estimate_mmatrix, known_plane_points
from .results import CalibrationResult, result_from_bundle
from .single import check_fix, select_model

__all__ = ["classic", "known_plane_bundle", "bundle_result", "classic_model", "CLASSIC_DISTORTION"]

#: Wei & Ma's Classic: one radial term about the principal point.
CLASSIC_DISTORTION = ("k1p",)


def classic_model(
    distortion: Sequence[str] | str | None, model: str | None = None, *, names: dict[str, str] | None = None
) -> tuple[str, tuple[str, ...]]:
    """Lens model and free distortion terms of the classic calibration.

    As :func:`planecal.solvers.single.select_model` (``names`` spells the options in its
    messages), except that with neither terms nor a model the default is Wei-Ma's Classic,
    ``k1p`` (the registry's ``radial_correction`` model).
    """
    if distortion is None and model is None:
        distortion = CLASSIC_DISTORTION
    return select_model(distortion, model, names=names)


def known_plane_bundle(
    observations: Observations,
    lens: CameraModel,
    p0: np.ndarray,
    free: np.ndarray,
    ties: list[tuple[int, int, float]],
    cam_from_world: Pose,
    *,
    max_iterations: int = 100,
) -> BundleSolution:
    """Bundle over one camera (intrinsics + pose) with the planes fixed at ``world_from_board``."""
    obs = observations
    V = len(obs)
    obj, img, mask, _ = obs.padded(with_index=False)
    R_f = np.stack([v.world_from_board.R for v in obs.views])
    t_f = np.stack([v.world_from_board.t for v in obs.views])
    cb = CameraBlock(lens, p0, free, ties)
    problem = BundleProblem(
        [cb],
        np.zeros(V, dtype=np.int64),
        np.arange(V),
        img,
        mask,
        obj,
        camera_free=np.array([True]),
        frames_free=False,
    )
    state = BundleState(
        [cb.apply_ties(np.asarray(p0, dtype=np.float64).copy())],
        cam_from_world.R[None].copy(),
        cam_from_world.t[None].copy(),
        R_f,
        t_f,
        np.zeros((0, 3)),
    )
    sol = solve_bundle(problem, state, options=LMOptions(max_iterations=max_iterations),
                       param_labels=problem.param_labels(["camera"]))
    require_converged(sol.lm, "the known-plane bundle", max_iterations=max_iterations,
                      hint="check the plane transforms and the point correspondences")
    return sol


def bundle_result(
    observations: Observations, sol: BundleSolution, *, method: str, init: dict, options: dict
) -> CalibrationResult:
    """:class:`CalibrationResult` of a :func:`known_plane_bundle` solution."""
    obs = observations
    st = sol.state
    R_c, t_c = st.R_c[0], st.t_c[0]
    cam_from_world = Pose(R_c, t_c)
    cov_ext = sol.extrinsic_cov(0)
    pose_std = np.zeros((len(obs), 6))
    for i, v in enumerate(obs.views):
        # view pose = cam_from_world @ world_from_board: d t_v = -[R_c t_f]_x d rot + d t
        J = np.eye(6)
        J[3:, :3] = -hat(R_c @ v.world_from_board.t)
        pose_std[i] = np.sqrt(np.maximum(np.diag(J @ cov_ext @ J.T), 0.0))
    return result_from_bundle(
        obs, sol, poses=[cam_from_world @ v.world_from_board for v in obs.views], pose_std=pose_std,
        init=init, options=options, method=method, cam_from_world=cam_from_world,
    )


@single_threaded_blas
def classic(
    observations: Observations,
    *,
    distortion: Sequence[str] | str | None = None,
    model: str | None = None,
    skew: bool = False,
    fix: Sequence[str] = (),
    max_iterations: int = 100,
) -> CalibrationResult:
    """Classic nonlinear calibration with radial ``k1'`` from planes at known positions (B5).

    Parameters
    ----------
    observations
        Views of planes whose ``world_from_board`` is known; the points of all views together
        must not be coplanar (the M-matrix initialisation needs two or more planes).
    distortion
        None (default): ``k1p`` (model ``radial_correction``, Wei-Ma's Classic), or with a
        ``model`` its default terms; or any ``distortion`` list of :func:`planecal.calibrate`
        (OpenCV ``k1 k2 p1 p2 k3 ...``, the photogrammetric ``K1 K2 P1 P2``, ``k1p``, or ``none``).
    model
        Force a lens model (default from ``distortion``).
    skew
        Estimate the skew (default fixed at 0).
    fix
        Parameter names kept at their initial values.
    max_iterations
        LM iteration limit.

    Returns
    -------
    CalibrationResult
        ``method="classic"``; ``cam_from_world`` the camera pose in the world frame of the
        planes; ``std`` from the sigma0^2-scaled covariance; ``init["mmatrix"]`` the
        initialisation.

    Raises
    ------
    InputError
        Unknown plane transforms, coplanar points, too few points.
    ConvergenceError
        Singular normal equations or no convergence.
    """
    skew = check_bool(skew, "skew")
    check_int(max_iterations, "max_iterations", minimum=1)
    model_name, dist_terms = classic_model(distortion, model)
    lens = get_model(model_name)
    fix = check_fix(lens.param_names, dist_terms, fix, skew=skew, fix_aspect=False, fix_principal_point=False)
    world = known_plane_points(observations, "the classic calibration")
    obs = observations
    est = estimate_mmatrix(np.concatenate(world), np.concatenate([v.image_points for v in obs.views]))
    p0 = lens.default_params(est.alpha_u, est.alpha_v, est.u0, est.v0)
    cb = camera_block(lens, p0, dist_terms, skew=skew, fix_aspect=False, fix_principal_point=False, fix=fix)
    sol = known_plane_bundle(obs, lens, p0, cb.free, cb.ties, est.cam_from_world, max_iterations=max_iterations)
    init = {"method": "mmatrix", "mmatrix": est.to_dict(), "params": p0.tolist()}
    options = {"model": model_name, "distortion": list(dist_terms), "skew": skew, "fix": list(fix)}
    return bundle_result(obs, sol, method="classic", init=init, options=options)
