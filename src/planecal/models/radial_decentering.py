"""Radial and decentering correction in the frame buffer (Wei & Ma 1994 §IV, the replica's lens).

Parameters ``fx fy cx cy skew k1p p1p p2p``; the distortion centre is the principal point
``(cx, cy)`` and the scale factor ``k = d_x/d_y = fy/fx`` is derived from the parameters (not
free), as in :mod:`planecal.models.radial_correction`, which is this model with
``p1p = p2p = 0``. With the *measured* pixel ``(u, v)``, ``du = u - cx``, ``dv = v - cy`` and
``S = k^2 du^2 + dv^2`` (px^2)::

    ubar = u + k1p du S + p1p (3 k^2 du^2 + dv^2) / k + 2 p2p du dv
    vbar = v + k1p dv S + 2 p1p k du dv + p2p (k^2 du^2 + 3 dv^2)

and ``(ubar, vbar)`` is the ideal pinhole projection ``(fx x + skew y + cx, fy y + cy)`` of the
normalised point ``(x, y) = (X/Z, Y/Z)``. This is the radial + decentering model of the CCD
plane (docs/conventions.md, "Distortion models": ``k1`` mm^-2, ``p1, p2`` mm^-1 in CCD
millimetres with pitches ``d_x = k d_y``) divided by the pitches: ``k1p = k1 d_y^2`` (px^-2, Wei
& Ma's ``k1'``), ``p1p = p1 d_y`` and ``p2p = p2 d_y`` (px^-1).

Projection starts from the closed form of the radial cubic (:mod:`~planecal.models.radial_correction`)
and, with decentering, refines it by Newton's method on ``m + D(m) = ideal`` to machine
precision; a pixel whose refinement does not converge, or beyond the fold of the map (an
eigenvalue of ``I + dD/dm`` not positive), is NaN. The Jacobians follow from the implicit function theorem
(:func:`~planecal.models.base.correction_model_jacobians`). Unprojection is explicit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .base import CameraModel, correction_model_jacobians, register_model
from .base import unfolded as _unfolded
from .radial_correction import RADIAL_CORRECTION

__all__ = ["RadialDecenteringModel", "RADIAL_DECENTERING"]

_MAX_NEWTON = 30


def _terms(p: np.ndarray, u: np.ndarray, v: np.ndarray):
    """``k, du, dv, S``, the correction ``(Du, Dv)`` and ``dD/dm`` (entries 00, 01, 10, 11) at measured pixels."""
    fx, fy, cx, cy = p[0], p[1], p[2], p[3]
    k1p, P1, P2 = p[5], p[6], p[7]
    k = fy / fx
    du = u - cx
    dv = v - cy
    S = k * k * du * du + dv * dv
    Du = k1p * du * S + P1 * (3.0 * k * k * du * du + dv * dv) / k + 2.0 * P2 * du * dv
    Dv = k1p * dv * S + 2.0 * P1 * k * du * dv + P2 * (k * k * du * du + 3.0 * dv * dv)
    J00 = k1p * (S + 2.0 * k * k * du * du) + 6.0 * P1 * k * du + 2.0 * P2 * dv
    J01 = 2.0 * k1p * du * dv + 2.0 * P1 * dv / k + 2.0 * P2 * du
    J10 = 2.0 * k1p * k * k * du * dv + 2.0 * P1 * k * dv + 2.0 * P2 * k * k * du
    J11 = k1p * (S + 2.0 * dv * dv) + 2.0 * P1 * k * du + 6.0 * P2 * dv
    return k, du, dv, S, Du, Dv, (J00, J01, J10, J11)


class RadialDecenteringModel(CameraModel):
    """Radial + decentering correction about the principal point: ``fx fy cx cy skew k1p p1p p2p``."""

    name = "radial_decentering"
    param_names = ("fx", "fy", "cx", "cy", "skew", "k1p", "p1p", "p2p")
    kind = "correction"

    def correct(self, params: ArrayLike, pixels: ArrayLike) -> np.ndarray:
        """Ideal pixels ``m + D(m)`` of measured pixels ``(..., 2)``."""
        p = self.check_params(params)
        m = np.asarray(pixels, dtype=np.float64)
        _, _, _, _, Du, Dv, _ = _terms(p, m[..., 0], m[..., 1])
        return m + np.stack([Du, Dv], -1)

    def distort(self, params: ArrayLike, ideal: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Measured pixels whose correction is ``ideal`` ``(..., 2)``; returns ``(pixels, valid)``."""
        p = self.check_params(params)
        t = np.asarray(ideal, dtype=np.float64)
        # the rays through the ideal pixels, projected: the closed-form radial start, then Newton
        fx, fy, cx, cy, sk = p[:5]
        y = (t[..., 1] - cy) / fy
        x = (t[..., 0] - cx - sk * y) / fx
        XT = np.stack([x.ravel(), y.ravel(), np.ones(x.size)])
        mT = self.project_t(p, XT)
        m = mT.T.reshape(t.shape)
        valid = np.isfinite(m).all(-1)
        return m, valid

    def _solve(self, p: np.ndarray, ideal: np.ndarray, m: np.ndarray) -> np.ndarray:
        """Newton on ``m + D(m) = ideal`` (pixels (M, 2)) from ``m``; NaN where it does not converge."""
        # on the points not yet converged only (one that never converges, beyond the fold, kept every
        # point iterating), each 2 x 2 step by its explicit inverse (np.linalg.solve of (M, 2, 2) was 30 %
        # of a projection with Jacobians)
        m = m.copy()
        act = np.arange(len(m))
        for _ in range(_MAX_NEWTON):
            ma = m[act]
            _, _, _, _, Du, Dv, (j00, j01, j10, j11) = _terms(p, ma[:, 0], ma[:, 1])
            fu = ma[:, 0] + Du - ideal[act, 0]
            fv = ma[:, 1] + Dv - ideal[act, 1]
            a00, a11 = 1.0 + j00, 1.0 + j11
            with np.errstate(divide="ignore", invalid="ignore"):
                idet = 1.0 / (a00 * a11 - j01 * j10)
            step = np.stack([(a11 * fu - j01 * fv) * idet, (a00 * fv - j10 * fu) * idet], -1)
            ma = ma - step
            m[act] = ma
            act = act[np.any(np.abs(step) > 1e-12 * (1.0 + np.abs(ma)), 1)]
            if not act.size:
                break
        _, _, _, _, Du, Dv, (j00, j01, j10, j11) = _terms(p, m[:, 0], m[:, 1])
        ok = (np.hypot(m[:, 0] + Du - ideal[:, 0], m[:, 1] + Dv - ideal[:, 1]) < 1e-6) & _unfolded(j00, j01, j10, j11)
        m[~ok] = np.nan
        return m

    def project_t(self, params: np.ndarray, XT: np.ndarray, *,
                  jacobians: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = params
        fx, fy, cx, cy, sk = p[:5]
        z = XT[2]
        with np.errstate(invalid="ignore", divide="ignore"):
            iz = 1.0 / np.where(z > 0, z, np.nan)
        x = XT[0] * iz
        y = XT[1] * iz
        mT = RADIAL_CORRECTION.project_t(p[:6], XT)  # exact without decentering
        if (p[6] != 0.0 or p[7] != 0.0) and XT.shape[1]:
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                h = XT.T @ CameraModel.K_from_params(p).T  # homogeneous ideal pixels, (M, 3)
                ideal = h[:, :2] / h[:, 2:]
                mT = np.ascontiguousarray(self._solve(p, ideal, mT.T).T)
        if not jacobians:
            return mT
        k1p, P1, P2 = p[5], p[6], p[7]
        k, du, dv, S, _, _, (j00, j01, j10, j11) = _terms(p, mT[0], mT[1])
        A00, A01, A10, A11 = 1.0 + j00, j01, j10, 1.0 + j11
        # dF/dtheta with F = m + D(m; theta) - ideal(theta); k = fy/fx
        dDdk_u = 2.0 * k * k1p * du * du * du + P1 * (3.0 * du * du - dv * dv / (k * k))
        dDdk_v = 2.0 * k * k1p * dv * du * du + 2.0 * P1 * du * dv + 2.0 * k * P2 * du * du
        dF = np.zeros((8, 2, x.shape[0]))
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
        dF[6, 0] = (3.0 * k * k * du * du + dv * dv) / k
        dF[6, 1] = 2.0 * k * du * dv
        dF[7, 0] = 2.0 * du * dv
        dF[7, 1] = k * k * du * du + 3.0 * dv * dv
        JpT, JXT = correction_model_jacobians(dF, A00, A01, A10, A11, p, x, y, iz)
        return mT, JpT, JXT

    def unproject(self, params: ArrayLike, pixels: ArrayLike, *, max_iter: int = 50,
                  tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        p = self.check_params(params)
        m = self.check_pixels(pixels)
        fx, fy, cx, cy, sk = p[:5]
        _, _, _, _, Du, Dv, (j00, j01, j10, j11) = _terms(p, m[..., 0], m[..., 1])
        y = (m[..., 1] + Dv - cy) / fy
        x = (m[..., 0] + Du - cx - sk * y) / fx
        rays = np.stack([x, y, np.ones_like(x)], -1)
        valid = np.isfinite(rays).all(-1) & _unfolded(j00, j01, j10, j11)
        rays = np.where(valid[..., None], rays, np.nan)
        return rays, valid


RADIAL_DECENTERING = register_model(RadialDecenteringModel())
