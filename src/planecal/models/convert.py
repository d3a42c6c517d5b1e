"""Conversion of a calibrated camera between lens models by dense least-squares re-fit.

Distortion models of different families (forward/correction, normalised/pixel) are not
exactly convertible (CONVENTIONS.md §5.8); the exact parts (frames, signs) are handled by
:mod:`planecal.models.photogrammetric`. The re-fit samples a dense grid over the image,
computes each pixel's ray with the source model, and fits the target model's intrinsics and
distortion to reproduce those pixels, minimising the pixel error with analytic Jacobians.
"""

from __future__ import annotations

import numpy as np

from .._errors import InputError
from .base import get_model

__all__ = ["refit_camera"]


def refit_camera(
    camera,
    target_model: str,
    *,
    grid: int = 40,
    margin: float = 0.0,
    free_intrinsics: bool = False,
    free=None,
    drop_skew: bool = False,
):
    """Re-fit ``camera`` (a :class:`~planecal.models.camera.Camera`) as ``target_model``.

    Parameters
    ----------
    grid
        Samples per image axis.
    margin
        Fraction of the image excluded at each border.
    free_intrinsics
        Also re-fit ``fx fy cx cy skew`` (default: keep them; only the distortion is fitted,
        as in CONVENTIONS §5.8, so K keeps its meaning).
    free
        Names of the target parameters to fit (overrides ``free_intrinsics``); the others keep
        their starting values (the source's ``fx fy cx cy skew``, zero distortion).
    drop_skew
        Start from zero skew (for targets that cannot represent it, e.g. Kalibr's radtan);
        pass ``fx fy cx cy`` in ``free`` to let K absorb it.

    Returns
    -------
    camera, stats
        The fitted camera and ``{"rms": px, "max": px}`` of the fit over the grid.
    """
    from .camera import Camera

    w, h = camera.image_size
    us = np.linspace(margin * (w - 1), (1 - margin) * (w - 1), grid)
    vs = np.linspace(margin * (h - 1), (1 - margin) * (h - 1), grid)
    uu, vv = np.meshgrid(us, vs)
    pix = np.stack([uu.ravel(), vv.ravel()], -1)
    rays, valid = camera.unproject(pix)
    if valid.sum() < 20:
        raise InputError("refit: the source model is not invertible over the image")
    pix = pix[valid]
    rays = rays[valid]
    tm = get_model(target_model)
    p0 = tm.default_params(*camera.params[:4])
    p0[4] = 0.0 if drop_skew else camera.params[4]
    if free is not None:
        free = np.array([tm.index(n) for n in free], dtype=np.int64)
    else:
        free = np.arange(tm.n_params) if free_intrinsics else np.arange(5, tm.n_params)

    def full(z):
        p = p0.copy()
        p[free] = z
        return p

    def fun(z):
        return (tm.project(full(z), rays) - pix).ravel()

    def jac(z):
        _, Jp, _ = tm.project(full(z), rays, jacobians=True)
        return Jp.reshape(-1, tm.n_params)[:, free]

    if len(free):
        import scipy.optimize  # here, not at import: scipy.optimize costs ~0.3 s of start-up

        sol = scipy.optimize.least_squares(fun, p0[free], jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
        p = full(sol.x)
    else:
        p = p0
    res = (tm.project(p, rays) - pix).reshape(-1, 2)
    e = np.linalg.norm(res, axis=1)
    cam = Camera(target_model, p, camera.image_size)
    return cam, {"rms": float(np.sqrt(np.mean(e**2))), "max": float(e.max())}
