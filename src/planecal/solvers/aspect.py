"""Whether the views contradict a held aspect ratio (``fix_aspect``; docs/weak_data.md, "A fixed aspect
ratio") or a held principal point (``fix_principal_point``; docs/weak_data.md, "A fixed principal point").

``fix_aspect=True`` ties ``fy = r fx`` with ``r`` the ratio the user gave (``start`` fx and fy, an
``initial_camera``), else 1 (square pixels), as OpenCV's ``CALIB_FIX_ASPECT_RATIO`` keeps the ratio of
the camera matrix it is given. When the pixels are not of that ratio, the bundle still converges, with
the misfit spread over the principal point and the distortion (the exploratory test: a true ratio of
1.017 in a rig gave cx 235 for a true 332 at 0.28 px RMS on exact data).

:func:`fixed_aspect_warnings` solves the same problem once more with ``fy`` free, from the fixed-aspect
solution, and tests each camera's ratio there: ``z = |r_free - r_fixed| / sigma(r_free)`` (the standard
deviation of ``fy/fx`` from the free solution's covariance), ``|N(0, 1)|`` when the ratio is right. A
camera is warned of when ``z`` exceeds :data:`ASPECT_Z` *and* freeing ``fy`` lowers its RMS by at least
:data:`ASPECT_RMS_GAIN` (a difference that matters, not only one that a large data set detects). A rig's
cameras are freed together; each is tested on its own ratio.

:func:`fixed_centre_warnings` does the same for a principal point held at the image centre: one more
solve with ``cx, cy`` free, and a likelihood-ratio test of the two nested fits. With ``S`` the sum of
squared image residuals, ``D = (S_fixed - S_free) / sigma0_free^2`` is chi-square with 2 degrees of
freedom when the held centre is right; the centre is rejected when ``D`` exceeds :data:`CENTRE_LR`
(the 5-sigma level, ``P = 5.7e-7``) *and* the RMS gains :data:`ASPECT_RMS_GAIN`, as for the ratio.
(A principal point 20, 15 px off the centre, held there, left p2 20 sigma off and sigma0 20 % high.)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..optim.lm import LMOptions
from .bundle import BundleProblem, BundleSolution, CameraBlock, solve_bundle
from .options import SIGMA0_FLOOR_PX

__all__ = ["ASPECT_Z", "ASPECT_RMS_GAIN", "CENTRE_LR", "fixed_aspect_warnings", "fixed_centre_warnings"]

#: Likelihood-ratio statistic above which the views contradict the fixed ratio (5 sigma).
ASPECT_Z = 5.0
#: ... and the RMS with the ratio fixed at least this factor times the RMS with ``fy`` free.
ASPECT_RMS_GAIN = 1.01
#: Likelihood-ratio statistic (chi-square, 2 degrees of freedom) above which the views reject a held principal
#: point: ``-2 ln P`` with ``P = 5.73e-7``, the two-sided tail of 5 sigma, so the same level as :data:`ASPECT_Z`.
CENTRE_LR = 28.75


def _untied(cb: CameraBlock, params: np.ndarray) -> CameraBlock | None:
    """``cb`` with ``fy`` free instead of tied to ``fx`` (None if it is not tied)."""
    if not any(dst == 1 for dst, _, _ in cb.ties):
        return None
    free = cb.free.copy()
    free[1] = True
    return CameraBlock(cb.model, params.copy(), free, [t for t in cb.ties if t[0] != 1])


def resolve_with(sol: BundleSolution, blocks: list[CameraBlock], max_iterations: int) -> BundleSolution | None:
    """``sol``'s problem with the camera blocks ``blocks``, solved from ``sol``'s state (None if it has no
    redundancy)."""
    problem, st = sol.problem, sol.state
    free = BundleProblem(blocks, problem.vc, problem.vf, problem.img, problem.mask, problem.obj,
                         camera_free=problem.camera_free, frames_free=problem.frames_free, loss=problem.loss)
    if free.redundancy <= 0:
        return None
    s0 = dataclasses.replace(st, params=[p.copy() for p in st.params], R_c=st.R_c.copy(), t_c=st.t_c.copy(),
                             R_f=st.R_f.copy(), t_f=st.t_f.copy())
    return solve_bundle(free, s0, options=LMOptions(max_iterations=max_iterations), raise_on_singular=False)


def _camera_rms(problem: BundleProblem, c: int, res: np.ndarray) -> float:
    """RMS [px] of camera ``c``'s image residuals ``res`` (V, P, 2)."""
    m = problem.vc == c
    n = max(int(problem.mask[m].sum()), 1)
    return float(np.sqrt(np.sum(res[m] ** 2) / n))


def fixed_aspect_warnings(sol: BundleSolution, names: list[str] | None = None, *, remedy: str = "drop fix_aspect",
                          max_iterations: int = 50) -> list[str]:
    """Warnings for every camera of the bundle ``sol`` whose fixed ``fy/fx`` the views contradict.

    ``names``: the camera names of a rig (each message then starts ``camera 'NAME': ``); None for a
    single camera; ``remedy``: the advice ending each message. The bundle is solved once more with
    every tied ``fy`` free, from ``sol``'s state (at most ``max_iterations`` LM iterations); cameras
    without the tie are left as they are.
    """
    problem = sol.problem
    st = sol.state
    blocks, tied = [], []
    for c, cb in enumerate(problem.cameras):
        u = _untied(cb, st.params[c])
        blocks.append(cb if u is None else u)
        if u is not None:
            tied.append(c)
    if not tied or problem.board_free:
        return []
    fit = resolve_with(sol, blocks, max_iterations)
    if fit is None:
        return []
    r_fixed, r_free = sol.residuals, fit.residuals
    out = []
    for c in tied:
        p = fit.state.params[c]
        cov = fit.camera_cov(c)
        k = [int(np.searchsorted(blocks[c].free_idx, i)) for i in (0, 1)]
        g = np.array([-p[1] / p[0] ** 2, 1.0 / p[0]])  # d(fy/fx) / d(fx, fy)
        var = float(g @ cov[np.ix_(k, k)] @ g) if cov.size else float("nan")
        fixed_ratio, free_ratio = st.params[c][1] / st.params[c][0], p[1] / p[0]
        sd = max(np.sqrt(var), SIGMA0_FLOOR_PX / p[0]) if np.isfinite(var) and var >= 0 else float("nan")
        z = abs(free_ratio - fixed_ratio) / sd
        rms_fixed, rms_free = _camera_rms(problem, c, r_fixed), _camera_rms(problem, c, r_free)
        if not (z > ASPECT_Z and rms_fixed >= ASPECT_RMS_GAIN * rms_free and rms_fixed > SIGMA0_FLOOR_PX):
            continue
        where = "" if names is None else f"camera {names[c]!r}: "
        out.append(f"{where}the views contradict the fixed aspect ratio fy/fx = {fixed_ratio:.6g} (fix_aspect): with "
                   f"fy free it is {free_ratio:.6g} ± {sd:.2g} and the RMS {rms_free:.3g} px instead of "
                   f"{rms_fixed:.3g} px; a wrong fixed ratio shifts the principal point and the distortion: {remedy}")
    return out


def fixed_centre_warnings(sol: BundleSolution, names: list[str] | None = None, *,
                          remedy: str = "drop fix_principal_point", max_iterations: int = 50,
                          cameras: list[int] | None = None) -> list[str]:
    """Warnings for every camera of the bundle ``sol`` whose held principal point the views reject.

    The bundle is solved once more with ``cx, cy`` free for every camera that holds both (at most
    ``max_iterations`` LM iterations, from ``sol``'s state). A camera is named when the likelihood-ratio
    statistic ``D = (S_fixed - S_free) / sigma0_free^2`` of its image residuals exceeds :data:`CENTRE_LR`
    (chi-square with 2 degrees of freedom under a right centre: 5 sigma) and its RMS with the centre held
    is at least :data:`ASPECT_RMS_GAIN` times the free one. The message gives the free centre [px] with
    its standard deviations, ``D`` and the two RMS. ``names`` and ``remedy`` as in
    :func:`fixed_aspect_warnings`; ``cameras``: the indices of the cameras to test (None: every camera
    that holds its centre; a rig tests those held by ``fix_principal_point``, not the cameras whose
    intrinsics were given). A free solve whose normal equations are singular (the views do not
    determine the centre) rejects nothing.
    """
    problem = sol.problem
    if problem.board_free:
        return []
    blocks, held = [], []
    for c, cb in enumerate(problem.cameras):
        tied = {dst for dst, _, _ in cb.ties} | {src for _, src, _ in cb.ties}
        if cb.free[2] or cb.free[3] or {2, 3} & tied or (cameras is not None and c not in cameras):
            blocks.append(cb)
            continue
        free = cb.free.copy()
        free[[2, 3]] = True
        blocks.append(CameraBlock(cb.model, sol.state.params[c].copy(), free, list(cb.ties)))
        held.append(c)
    if not held:
        return []
    fit = resolve_with(sol, blocks, max_iterations)
    if fit is None or not fit.rank_ok or not np.isfinite(fit.sigma0) or fit.sigma0 <= 0:
        return []
    s0 = max(fit.sigma0, SIGMA0_FLOOR_PX)
    out = []
    for c in held:
        m = problem.vc == c
        lr = float(np.sum(sol.residuals[m] ** 2) - np.sum(fit.residuals[m] ** 2)) / s0 ** 2
        rms_fixed, rms_free = _camera_rms(problem, c, sol.residuals), _camera_rms(problem, c, fit.residuals)
        if not (lr > CENTRE_LR and rms_fixed >= ASPECT_RMS_GAIN * rms_free and rms_fixed > SIGMA0_FLOOR_PX):
            continue
        p, held_pp = fit.state.params[c], sol.state.params[c]
        k = [int(np.searchsorted(blocks[c].free_idx, i)) for i in (2, 3)]
        sd = np.sqrt(np.maximum(np.diag(fit.camera_cov(c))[k], 0.0))
        where = "" if names is None else f"camera {names[c]!r}: "
        out.append(f"{where}the views reject the principal point held at ({held_pp[2]:.6g}, {held_pp[3]:.6g}) px "
                   f"(fix_principal_point): with cx, cy free it is ({p[2]:.6g} ± {sd[0]:.2g}, {p[3]:.6g} ± "
                   f"{sd[1]:.2g}) px and the RMS {rms_free:.3g} px instead of {rms_fixed:.3g} px, a likelihood ratio "
                   f"of {lr:.3g} (chi-square, 2 dof; above {CENTRE_LR:g} is beyond 5 sigma); a wrong held centre "
                   f"biases the focal lengths and the distortion and inflates sigma0: {remedy}")
    return out
