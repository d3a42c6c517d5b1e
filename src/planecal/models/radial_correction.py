"""Pure radial correction in the frame buffer: Wei & Ma 1994 eqs. 44-49, Tsai's kappa1 model.

docs/conventions.md §5.4 and §5.5, docs/methods/baselines.md §B3 and §B5. Parameters ``fx fy cx cy skew k1p``;
the distortion centre is the principal point ``(cx, cy)`` and the scale factor
``k = d_x/d_y = fy/fx`` is derived from the parameters (not free). With the *measured* pixel
``(u, v)``, ``du = u - cx``, ``dv = v - cy`` and ``S = k^2 du^2 + dv^2`` (px^2)::

    ubar = u + k1p du S          (eq. 48)
    vbar = v + k1p dv S          (eq. 49)

and ``(ubar, vbar)`` is the ideal pinhole projection ``(fx x + skew y + cx, fy y + cy)`` of the
normalised point ``(x, y) = (X/Z, Y/Z)``. ``k1p`` (px^-2) is Wei-Ma's ``k1' = k1 d_y^2`` and
Tsai's ``kappa1`` in units of v-pixels (``X_d = du/s_x``, ``Y_d = dv``, ``s_x = 1/k``).

Projection solves the radial cubic in closed form ("closed form for the radial case",
docs/methods/baselines.md §B5): in the metric coordinates ``(k du, dv)`` the model is
``r_u = r_d (1 + k1p r_d^2)``. With ``t = k1p r_u^2`` the ratio ``w = r_d/r_u`` is the root of
``t w^3 + w - 1 = 0`` on the monotonic branch::

    t > 0:           w = 2/sqrt(3t)  sinh(asinh(1.5 sqrt(3t))/3)
    -4/27 < t < 0:   w = 2/sqrt(-3t) sin(asin(1.5 sqrt(-3t))/3)

(both free of cancellation; a series for ``|t| < 1e-6``). For ``k1p < 0`` pixels beyond the
fold radius ``r_d^2 = -1/(3 k1p)`` are not images of any ray (projection NaN, unprojection
invalid). The Jacobians of the projection follow from the implicit function theorem applied
to ``m + D(m; theta) - ideal(theta) = 0``. Unprojection is explicit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .base import CameraModel, correction_model_jacobians, register_model

__all__ = ["RadialCorrectionModel", "radial_correct", "radial_distort", "RADIAL_CORRECTION"]

_SERIES_T = 1e-6
_T_FOLD = -4.0 / 27.0


def _w_of_t(t: np.ndarray) -> np.ndarray:
    """Root ``w`` of ``t w^3 + w - 1 = 0`` on the monotonic branch (NaN where ``t <= -4/27``)."""
    t = np.asarray(t, dtype=np.float64)
    w = np.full(t.shape, np.nan)
    small = np.abs(t) < _SERIES_T
    ts = t[small]
    w[small] = 1.0 + ts * (-1.0 + ts * (3.0 - 12.0 * ts))
    pos = (t >= _SERIES_T) & np.isfinite(t)
    if pos.any():
        s = np.sqrt(3.0 * t[pos])
        w[pos] = 2.0 / s * np.sinh(np.arcsinh(1.5 * s) / 3.0)
    neg = (t <= -_SERIES_T) & (t > _T_FOLD)
    if neg.any():
        s = np.sqrt(-3.0 * t[neg])
        w[neg] = 2.0 / s * np.sin(np.arcsin(np.minimum(1.5 * s, 1.0)) / 3.0)
    return w


def radial_correct(pixels: ArrayLike, centre: ArrayLike, k1p: float, k: float) -> np.ndarray:
    """Corrected (ideal) pixels of measured pixels ``(..., 2)`` (eqs. 48-49).

    Parameters
    ----------
    pixels
        (..., 2) measured frame-buffer coordinates (px).
    centre
        (2,) distortion centre ``(u0~, v0~)`` (px).
    k1p
        Distortion coefficient ``k1'`` (px^-2).
    k
        Image-plane scale factor ``d_x/d_y``.
    """
    m = np.asarray(pixels, dtype=np.float64)
    du = m[..., 0] - centre[0]
    dv = m[..., 1] - centre[1]
    s = k1p * (k * k * du * du + dv * dv)
    return np.stack([m[..., 0] + du * s, m[..., 1] + dv * s], -1)


def radial_distort(ideal: ArrayLike, centre: ArrayLike, k1p: float, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Measured pixels whose correction (eqs. 48-49) is ``ideal`` ``(..., 2)``: the radial cubic.

    ``centre`` (2,), ``k1p`` and ``k`` as for :func:`radial_correct`.

    Returns
    -------
    pixels
        (..., 2) distorted pixels (NaN where no solution exists on the monotonic branch).
    valid
        (...) bool.
    """
    t_ = np.asarray(ideal, dtype=np.float64)
    a = t_[..., 0] - centre[0]
    b = t_[..., 1] - centre[1]
    w = _w_of_t(k1p * (k * k * a * a + b * b))
    valid = np.isfinite(w)
    out = np.stack([centre[0] + a * w, centre[1] + b * w], -1)
    return out, valid


class RadialCorrectionModel(CameraModel):
    """Radial correction about the principal point: ``fx fy cx cy skew k1p`` (k = fy/fx)."""

    name = "radial_correction"
    param_names = ("fx", "fy", "cx", "cy", "skew", "k1p")
    kind = "correction"
    family = "perspective"
    default_terms = ("k1p",)
    by_terms = True
    extends = "pinhole"

    def correct(self, params: ArrayLike, pixels: ArrayLike) -> np.ndarray:
        """Ideal pixels of measured pixels ``(..., 2)`` (eqs. 48-49 with k = fy/fx)."""
        p = self.check_params(params)
        return radial_correct(pixels, p[2:4], p[5], p[1] / p[0])

    def distort(self, params: ArrayLike, ideal: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Measured pixels whose correction is ``ideal`` ``(..., 2)``; returns ``(pixels, valid)``."""
        p = self.check_params(params)
        return radial_distort(ideal, p[2:4], p[5], p[1] / p[0])

    def project_t(self, params: np.ndarray, XT: np.ndarray, *,
                  jacobians: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = params
        fx, fy, cx, cy, sk, k1p = p[:6]
        k = fy / fx
        z = XT[2]
        iz = 1.0 / np.where(z > 0, z, np.nan)
        x = XT[0] * iz
        y = XT[1] * iz
        a = fx * x + sk * y  # ideal - centre
        b = fy * y
        w = _w_of_t(k1p * (k * k * a * a + b * b))
        du = a * w
        dv = b * w
        mT = np.stack([cx + du, cy + dv])
        if not jacobians:
            return mT
        S = k * k * du * du + dv * dv
        # A = I + dD/dm with D = k1p (du, dv) S
        A00 = 1.0 + k1p * (S + 2.0 * k * k * du * du)
        A01 = 2.0 * k1p * du * dv
        A10 = 2.0 * k1p * k * k * du * dv
        A11 = 1.0 + k1p * (S + 2.0 * dv * dv)
        M = x.shape[0]
        # dF/dtheta with F = m + D(m; theta) - ideal(theta)
        dDdk_u = 2.0 * k * k1p * du * du * du  # d D_u / d k
        dDdk_v = 2.0 * k * k1p * dv * du * du
        dF = np.zeros((6, 2, M))
        dF[0, 0] = dDdk_u * (-k / fx) - x
        dF[0, 1] = dDdk_v * (-k / fx)
        dF[1, 0] = dDdk_u / fx
        dF[1, 1] = dDdk_v / fx - y
        dF[2, 0] = -A00
        dF[2, 1] = -A10
        dF[3, 0] = -A01
        dF[3, 1] = -A11
        dF[4, 0] = -y
        dF[5, 0] = du * S
        dF[5, 1] = dv * S
        JpT, JXT = correction_model_jacobians(dF, A00, A01, A10, A11, p, x, y, iz)
        return mT, JpT, JXT

    def unproject(self, params: ArrayLike, pixels: ArrayLike, *, max_iter: int = 50,
                  tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        p = self.check_params(params)
        m = self.check_pixels(pixels)
        fx, fy, cx, cy, sk, k1p = p[:6]
        k = fy / fx
        ideal = radial_correct(m, p[2:4], k1p, k)
        y = (ideal[..., 1] - cy) / fy
        x = (ideal[..., 0] - cx - sk * y) / fx
        rays = np.stack([x, y, np.ones_like(x)], -1)
        du = m[..., 0] - cx
        dv = m[..., 1] - cy
        # inside the fold of the radial map: d r_u / d r_d = 1 + 3 k1p r_d^2 > 0
        valid = np.isfinite(rays).all(-1) & (1.0 + 3.0 * k1p * (k * k * du * du + dv * dv) > 0.0)
        rays = np.where(valid[..., None], rays, np.nan)
        return rays, valid


RADIAL_CORRECTION = register_model(RadialCorrectionModel())
