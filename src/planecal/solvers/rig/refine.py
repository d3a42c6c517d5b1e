"""The joint bundle of a rig: bundle blocks of known intrinsics, the problem with priors, the
convergence check.
"""

from __future__ import annotations

import numpy as np

from ..._errors import ConvergenceError
from ..bundle import BundleProblem, BundleSolution, CameraBlock
from ..known_intrinsics import KnownIntrinsics, PriorBundleProblem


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
    if not sol.lm.converged:
        raise ConvergenceError(
            f"the rig bundle adjustment did not converge: {sol.lm.stop_reason} "
            f"(RMS {np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1)):.3g} px)",
            hint="check the target size, the frame matching between cameras and the detections",
        )
