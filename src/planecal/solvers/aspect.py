"""Whether the views contradict a fixed aspect ratio (``fix_aspect``; docs/weak_data.md, "A fixed aspect
ratio").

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
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..optim.lm import LMOptions
from .bundle import BundleProblem, BundleSolution, CameraBlock, solve_bundle
from .options import SIGMA0_FLOOR_PX

__all__ = ["ASPECT_Z", "ASPECT_RMS_GAIN", "fixed_aspect_warnings"]

#: Likelihood-ratio statistic above which the views contradict the fixed ratio (5 sigma).
ASPECT_Z = 5.0
#: ... and the RMS with the ratio fixed at least this factor times the RMS with ``fy`` free.
ASPECT_RMS_GAIN = 1.01


def _untied(cb: CameraBlock, params: np.ndarray) -> CameraBlock | None:
    """``cb`` with ``fy`` free instead of tied to ``fx`` (None if it is not tied)."""
    if not any(dst == 1 for dst, _, _ in cb.ties):
        return None
    free = cb.free.copy()
    free[1] = True
    return CameraBlock(cb.model, params.copy(), free, [t for t in cb.ties if t[0] != 1])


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
    free = BundleProblem(blocks, problem.vc, problem.vf, problem.img, problem.mask, problem.obj,
                         camera_free=problem.camera_free, frames_free=problem.frames_free, loss=problem.loss)
    if free.redundancy <= 0:
        return []
    s0 = dataclasses.replace(st, params=[p.copy() for p in st.params], R_c=st.R_c.copy(), t_c=st.t_c.copy(),
                             R_f=st.R_f.copy(), t_f=st.t_f.copy())
    fit = solve_bundle(free, s0, options=LMOptions(max_iterations=max_iterations), raise_on_singular=False)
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
        m = problem.vc == c
        n = max(int(problem.mask[m].sum()), 1)
        rms_fixed = float(np.sqrt(np.sum(r_fixed[m] ** 2) / n))
        rms_free = float(np.sqrt(np.sum(r_free[m] ** 2) / n))
        if not (z > ASPECT_Z and rms_fixed >= ASPECT_RMS_GAIN * rms_free and rms_fixed > SIGMA0_FLOOR_PX):
            continue
        where = "" if names is None else f"camera {names[c]!r}: "
        out.append(f"{where}the views contradict the fixed aspect ratio fy/fx = {fixed_ratio:.6g} (fix_aspect): with "
                   f"fy free it is {free_ratio:.6g} ± {sd:.2g} and the RMS {rms_free:.3g} px instead of "
                   f"{rms_fixed:.3g} px; a wrong fixed ratio shifts the principal point and the distortion: {remedy}")
    return out
