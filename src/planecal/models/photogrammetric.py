"""The photogrammetric correction model of Zhang Yong-jun et al. 2003, eq. 17.

docs/conventions.md §5.1, written in the pixel frame (v down). With the *measured* pixel
``(u, v)``, ``ub = u - cx``, ``vb = v - cy`` and ``r^2 = ub^2 + vb^2`` (px^2)::

    Du = ub (K1 r^2 + K2 r^4) + P1 (r^2 + 2 ub^2) + 2 P2 ub vb
    Dv = vb (K1 r^2 + K2 r^4) + P2 (r^2 + 2 vb^2) + 2 P1 ub vb

and the corrected point ``(u + Du, v + Dv)`` is the ideal pinhole projection
``(fx x + skew y + cx, fy y + cy)`` of the normalised point ``(x, y) = (X/Z, Y/Z)``.

Units: ``K1`` px^-2, ``K2`` px^-4, ``P1``, ``P2`` px^-1. ``K1, K2, P1`` equal the paper's values;
the paper's ``P2`` (photogrammetric frame, y up) is ``-P2`` here (:func:`to_paper_frame`).
Projection inverts the correction by Newton's method; its Jacobians follow from the implicit
function theorem. Unprojection is explicit. Both hold only inside the fold of the correction (both
eigenvalues of ``I + dD/dm`` positive, :func:`~planecal.models.base.unfolded`; for ``K1 < 0`` alone
``r^2 < -1/(3 K1)``): a ray whose ideal pixel lies beyond it projects to NaN, a pixel beyond it
unprojects to no ray (as :mod:`~planecal.models.radial_correction` and ``radial_decentering``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .base import CameraModel, correction_model_jacobians, register_model, unfolded

__all__ = ["PhotogrammetricModel", "to_paper_frame", "from_paper_frame"]


def _correction(p: np.ndarray, u: np.ndarray, v: np.ndarray, want_jac: bool):
    """``(Du, Dv, jac)`` at measured pixels ``(u, v)``; ``jac`` is ``(dDu/du, dDu/dv, dDv/du,
    dDv/dv)`` or None, and ``(ub, vb, r2)`` for :func:`_term_jacobians` (the derivatives with
    respect to ``K1, K2, P1, P2``, needed only at the solution, not in Newton's iterations)."""
    cx, cy, K1, K2, P1, P2 = p[2], p[3], p[5], p[6], p[7], p[8]
    ub = u - cx
    vb = v - cy
    r2 = ub * ub + vb * vb
    rad = K1 * r2 + K2 * r2 * r2
    Du = ub * rad + P1 * (r2 + 2.0 * ub * ub) + 2.0 * P2 * ub * vb
    Dv = vb * rad + P2 * (r2 + 2.0 * vb * vb) + 2.0 * P1 * ub * vb
    if not want_jac:
        return Du, Dv, None
    drad = K1 + 2.0 * K2 * r2  # d rad / d r2
    dDu_du = rad + 2.0 * ub * ub * drad + 6.0 * P1 * ub + 2.0 * P2 * vb
    dDu_dv = 2.0 * ub * vb * drad + 2.0 * P1 * vb + 2.0 * P2 * ub
    dDv_du = 2.0 * ub * vb * drad + 2.0 * P2 * ub + 2.0 * P1 * vb
    dDv_dv = rad + 2.0 * vb * vb * drad + 6.0 * P2 * vb + 2.0 * P1 * ub
    return Du, Dv, ((dDu_du, dDu_dv, dDv_du, dDv_dv), (ub, vb, r2))


def _term_jacobians(out: np.ndarray, ub: np.ndarray, vb: np.ndarray, r2: np.ndarray) -> None:
    """``out (4, 2, M)``: the derivatives of ``(Du, Dv)`` with respect to ``(K1, K2, P1, P2)``."""
    out[0, 0] = ub * r2
    out[1, 0] = ub * r2 * r2
    out[2, 0] = r2 + 2.0 * ub * ub
    out[3, 0] = 2.0 * ub * vb
    out[0, 1] = vb * r2
    out[1, 1] = vb * r2 * r2
    out[2, 1] = 2.0 * ub * vb
    out[3, 1] = r2 + 2.0 * vb * vb


class PhotogrammetricModel(CameraModel):
    """Zhang Y-J eq. 17 correction model: ``fx fy cx cy skew K1 K2 P1 P2`` (pixel frame)."""

    name = "photogrammetric"
    param_names = ("fx", "fy", "cx", "cy", "skew", "K1", "K2", "P1", "P2")
    kind = "correction"
    family = "perspective"
    default_terms = ("K1", "K2", "P1", "P2")
    by_terms = True
    extends = "pinhole"

    def correct(self, params: ArrayLike, pixels: ArrayLike) -> np.ndarray:
        """Ideal (corrected) pixels ``m + D(m)`` of measured pixels ``(..., 2)``."""
        p = self.check_params(params)
        m = np.asarray(pixels, dtype=np.float64)
        Du, Dv, _ = _correction(p, m[..., 0], m[..., 1], False)
        return m + np.stack([Du, Dv], -1)

    def distort(self, params: ArrayLike, ideal: ArrayLike, *, max_iter: int = 30,
                tol: float = 1e-11) -> tuple[np.ndarray, np.ndarray]:
        """Measured pixels whose correction equals ``ideal`` ``(..., 2)`` (Newton); returns
        ``(m (..., 2), valid (...))``."""
        p = self.check_params(params)
        t = np.asarray(ideal, dtype=np.float64)
        shape = t.shape[:-1]
        tu, tv = t[..., 0].ravel(), t[..., 1].ravel()
        u, v = tu.copy(), tv.copy()
        # Newton on the points not yet converged only (a point beyond the fold, which never converges,
        # kept every point iterating to max_iter: 6x the time of the converged ones)
        act = np.arange(u.size)
        for _ in range(max_iter):
            ua, va = u[act], v[act]
            Du, Dv, jac = _correction(p, ua, va, True)
            (a, b, c, d), _ = jac
            a = a + 1.0
            d = d + 1.0
            eu = ua + Du - tu[act]
            ev = va + Dv - tv[act]
            det = a * d - b * c
            det = np.where(np.abs(det) > 1e-300, det, 1e-300)
            u[act] = ua - (d * eu - b * ev) / det
            v[act] = va - (-c * eu + a * ev) / det
            err = np.hypot(eu, ev)
            act = act[~(err < tol) & np.isfinite(err)]  # (a NaN point, e.g. behind the camera, has no step)
            if not act.size:
                break
        u, v = u.reshape(shape), v.reshape(shape)
        Du, Dv, jac = _correction(p, u, v, True)
        (a, b, c, d), _ = jac
        res = np.hypot(u + Du - t[..., 0], v + Dv - t[..., 1])
        # inside the fold (det > 0 alone let through the mirrored solutions beyond a fold of K1 < 0)
        valid = (res < 1e-6) & unfolded(a, b, c, d) & np.isfinite(u) & np.isfinite(v)
        m = np.stack([u, v], -1)
        m[~valid] = np.nan
        return m, valid

    def project_t(self, params: np.ndarray, XT: np.ndarray, *,
                  jacobians: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = params
        fx, fy, cx, cy, sk = p[:5]
        z = XT[2]
        iz = 1.0 / np.where(z > 0, z, np.nan)
        x = XT[0] * iz
        y = XT[1] * iz
        ideal = np.stack([fx * x + sk * y + cx, fy * y + cy], -1)
        m, valid = self.distort(p, ideal)
        mT = np.ascontiguousarray(m.T)
        if not jacobians:
            return mT
        Du, Dv, ((a, b, c, d), (ub, vb, r2)) = _correction(p, mT[0], mT[1], True)
        # F(m, theta) = m + D(m; theta) - ideal(theta) = 0  =>  dm = -A^-1 dF, A = I + dD/dm
        A00 = 1.0 + a
        A11 = 1.0 + d
        M = x.shape[0]
        n = self.n_params
        dF = np.zeros((n, 2, M))
        dF[0, 0] = -x
        dF[1, 1] = -y
        dF[4, 0] = -y
        dF[2, 0] = -A00
        dF[2, 1] = -c
        dF[3, 0] = -b
        dF[3, 1] = -A11
        _term_jacobians(dF[5:9], ub, vb, r2)
        JpT, JXT = correction_model_jacobians(dF, A00, b, c, A11, p, x, y, iz)
        return mT, JpT, JXT

    def unproject(self, params: ArrayLike, pixels: ArrayLike, *, max_iter: int = 50,
                  tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        p = self.check_params(params)
        m = self.check_pixels(pixels)
        Du, Dv, ((a, b, c, d), _) = _correction(p, m[..., 0], m[..., 1], True)
        fx, fy, cx, cy, sk = p[:5]
        y = (m[..., 1] + Dv - cy) / fy
        x = (m[..., 0] + Du - cx - sk * y) / fx
        rays = np.stack([x, y, np.ones_like(x)], -1)
        # a pixel beyond the fold of the correction is the image of no ray (project gives it to none)
        valid = np.isfinite(rays).all(-1) & unfolded(a, b, c, d)
        rays = np.where(valid[..., None], rays, np.nan)
        return rays, valid


def to_paper_frame(params: ArrayLike) -> dict[str, float]:
    """The paper's interior orientation (photogrammetric frame, y up) of pixel-frame params ``(9,)``
    (``fx fy cx cy skew K1 K2 P1 P2``; pixels).

    Returns ``f_x, f_y, x0, y0, K1, K2, P1, P2`` with ``x0 = cx``, ``y0 = -cy``,
    ``P2 = -P2_pix`` (docs/conventions.md §3.3, §5.1). Exact.
    """
    p = np.asarray(params, dtype=np.float64)
    return {
        "f_x": p[0],
        "f_y": p[1],
        "x0": p[2],
        "y0": -p[3],
        "K1": p[5],
        "K2": p[6],
        "P1": p[7],
        "P2": -p[8],
    }


def from_paper_frame(f_x: float, f_y: float, x0: float, y0: float, K1: float = 0.0, K2: float = 0.0,
                     P1: float = 0.0, P2: float = 0.0) -> np.ndarray:
    """Pixel-frame parameter vector ``(9,)`` of the paper's interior orientation (inverse of above; pixels,
    ``y0`` up), zero skew."""
    return np.array([f_x, f_y, x0, -y0, 0.0, K1, K2, P1, -P2], dtype=np.float64)


PHOTOGRAMMETRIC = register_model(PhotogrammetricModel())
