"""The joint bundle of a rig (step 4 of :mod:`planecal.solvers.rig`): the camera blocks, the start
state, stage 1 (the bundle), stage 2 (known intrinsics refined under their priors), stage 3 (the
board points as weighted unknowns), the convergence check.
"""

from __future__ import annotations

import numpy as np

from ...models.base import get_model
from ...optim.lm import LMOptions
from .._converge import require_converged
from ..bundle import BundleProblem, BundleSolution, BundleState, CameraBlock, refine_board_points, solve_bundle
from ..known_intrinsics import KnownIntrinsics, PriorBundleProblem, rescale_sigma0
from ..smz import camera_block
from .data import _RigData
from .initialise import RigInit


def camera_blocks(names: list[str], models: list, opts: dict, known: dict, init_params: dict,
                  mode: str) -> list[CameraBlock]:
    """Each camera's bundle block: its model options; a known camera fixed (stage 2 frees it)."""
    blocks = []
    for c, n in enumerate(names):
        lens = get_model(models[c][0])
        if n in known:  # fixed; refined (stage 2) only with refine_intrinsics
            blocks.append(camera_block(lens, init_params[n], (), skew=False, fix_aspect=False,
                                       fix_principal_point=False, free_intrinsics=False))
            continue
        blocks.append(camera_block(lens, init_params[n], models[c][1], skew=opts["skew"][c],
                                   fix_aspect=opts["fix_aspect"][c], fix_principal_point=opts["fix_principal_point"][c],
                                   fix=opts["fix"][c], free_intrinsics=mode == "full"))
    return blocks


def initial_state(data: _RigData, init: RigInit, blocks: list[CameraBlock]) -> BundleState:
    """The bundle's start: the initial parameters (model ties applied), camera and board poses."""
    names = data.names
    R_c = np.stack([init.cam_from_ref[n].R for n in names])
    t_c = np.stack([init.cam_from_ref[n].t for n in names])
    R_f = np.stack([init.frames[f].R for f in data.frames])
    t_f = np.stack([init.frames[f].t for f in data.frames])
    params0 = [blocks[c].apply_ties(init.params[n].copy()) for c, n in enumerate(names)]
    return BundleState(params0, R_c, t_c, R_f, t_f, np.zeros((0, 3)))


def solve_rig_bundle(problem: BundleProblem, state: BundleState, names: list[str],
                     max_iterations: int) -> BundleSolution:
    """Stage 1: the joint bundle, required to converge."""
    labels = problem.param_labels(names)
    sol = solve_bundle(problem, state, options=LMOptions(max_iterations=max_iterations), param_labels=labels)
    _require_converged(sol)
    return sol


def refine_known_intrinsics(sol: BundleSolution, blocks: list[CameraBlock], known: dict[str, KnownIntrinsics],
                            names: list[str], options: dict, image_sigma: float | None, max_iterations: int,
                            **kw) -> tuple[BundleSolution, dict, float]:
    """Stage 2: the known intrinsics free (under their covariance priors), from the stage-1 solution.

    Replaces the known cameras' entries of ``blocks`` and records in ``options`` what was refined
    and with which prior. ``kw``: the problem's ``camera_free`` and ``loss``.

    Returns
    -------
    sol, priors, prior_sigma
        The solution; camera index -> prior ``(positions, mean, L)``; the priors' image sigma [px].
    """
    priors: dict = {}
    prior_sigma = max(sol.sigma0 if image_sigma is None else image_sigma, 1e-6)
    for n, k in known.items():
        c = names.index(n)
        blocks[c], prior = _known_block(k, sol.state.params[c])
        if prior is not None:
            priors[c] = prior
        pnames = [] if prior is None else [blocks[c].model.param_names[i] for i in prior[0]]
        idx = [k.cov_names.index(q) for q in pnames]
        options["intrinsics"][n].update(
            refined=[blocks[c].model.param_names[i] for i in blocks[c].free_idx], prior=pnames,
            # the prior itself (mean, covariance of its parameters), so that the saved result's bundle
            # can be rebuilt with it (solvers.reconstruct; without it the rebuilt covariance was the
            # one without the prior)
            prior_mean=[] if prior is None else prior[1].tolist(),
            prior_covariance=[] if prior is None else k.covariance[np.ix_(idx, idx)].tolist())
    options["intrinsics_prior_sigma"] = prior_sigma if priors else None
    p = sol.problem
    problem = _bundle_problem(blocks, p.vc, p.vf, p.img, p.mask, p.obj, priors, prior_sigma, frames_free=True, **kw)
    sol = rescale_sigma0(solve_bundle(problem, sol.state, options=LMOptions(max_iterations=max_iterations),
                                      param_labels=problem.param_labels(names)))
    _require_converged(sol)
    return sol, priors, prior_sigma


def refine_rig_board(sol: BundleSolution, board: tuple[np.ndarray, np.ndarray], blocks: list[CameraBlock],
                     priors: dict, prior_sigma: float, names: list[str], refine_board: float,
                     board_sigma_z: float | None, image_sigma: float | None, max_iterations: int,
                     **kw) -> tuple[BundleSolution, dict]:
    """Stage 3 (rigorous mode): the board points as weighted unknowns, from the previous solution
    (:func:`~planecal.solvers.bundle.refine_board_points`).

    ``board``: (board points, point index) of :func:`~.data.bundle_views`. ``kw``: the problem's
    ``camera_free`` and ``loss``. Returns the solution and the record of the a-priori sigmas
    (``options["rigorous"]``).
    """
    p = sol.problem

    def with_board(**board_kw) -> BundleProblem:
        return _bundle_problem(blocks, p.vc, p.vf, p.img, p.mask, p.obj, priors, prior_sigma, **board_kw, **kw)

    sol, record = refine_board_points(with_board, sol, *board, sigma=refine_board, sigma_z=board_sigma_z,
                                      image_sigma=image_sigma, max_iterations=max_iterations, names=names)
    sol = rescale_sigma0(sol)
    _require_converged(sol)
    return sol, record


def _known_block(known: KnownIntrinsics, p0: np.ndarray):
    """Bundle block of a known camera whose intrinsics are refined, and its prior (or None).

    Free: the parameters of the covariance when there is one (what its calibration estimated),
    else fx, fy, cx, cy and every term away from the model's neutral value.
    """
    lens = known.camera.lens
    names = lens.param_names
    free = np.zeros(lens.n_params, dtype=bool)
    if known.covariance is not None:
        free[[names.index(n) for n in known.cov_names]] = True
    else:
        neutral = lens.default_params(*known.camera.params[:4])
        free[:4] = True
        free[4:] = known.camera.params[4:] != neutral[4:]
    block = CameraBlock(lens, p0, free)
    pr = known.prior([names[i] for i in np.flatnonzero(free)])
    if pr is None:
        return block, None
    keep, L = pr
    pos = np.array([names.index(n) for n in keep], dtype=np.int64)
    return block, (pos, known.camera.params[pos].copy(), L)


def _bundle_problem(blocks, vc, vf, img, mask, obj, priors, prior_sigma, **kw) -> BundleProblem:
    """The rig's bundle problem, with the known intrinsics' priors when there are any."""
    if priors:
        return PriorBundleProblem(blocks, vc, vf, img, mask, obj, priors=priors, prior_sigma=prior_sigma, **kw)
    return BundleProblem(blocks, vc, vf, img, mask, obj, **kw)


def _require_converged(sol: BundleSolution) -> None:
    require_converged(sol.lm, "the rig bundle adjustment",
                      hint="check the target size, the frame matching between cameras and the detections",
                      rms=float(np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1))))
