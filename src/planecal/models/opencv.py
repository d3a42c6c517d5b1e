"""Pinhole and OpenCV Brown-Conrady models (forward distortion in normalised coordinates).

docs/conventions.md §5.7. With ``x = X/Z``, ``y = Y/Z``, ``r^2 = x^2 + y^2``::

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6)/(1 + k4 r^2 + k5 r^4 + k6 r^6)
          + 2 p1 x y + p2 (r^2 + 2 x^2) + s1 r^2 + s2 r^4
    y_d = y (...)/(...) + p1 (r^2 + 2 y^2) + 2 p2 x y + s3 r^2 + s4 r^4
    u = fx x_d + skew y_d + cx,    v = fy y_d + cy

Registered models (parameters after ``fx fy cx cy skew``):

* ``pinhole``: none;
* ``opencv5``: ``k1 k2 p1 p2 k3`` (OpenCV's default 5-vector);
* ``opencv8``: ``+ k4 k5 k6`` (CALIB_RATIONAL_MODEL);
* ``opencv12``: ``+ s1 s2 s3 s4`` (CALIB_THIN_PRISM_MODEL).

The distortion coefficients are in OpenCV's order, so ``params[5:]`` is OpenCV's ``distCoeffs``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .base import CameraModel, ForeignModel, register_model

__all__ = ["OpenCVModel", "OPENCV_DIST_NAMES"]

OPENCV_DIST_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4")


def _distort(c: np.ndarray, n: int, x: np.ndarray, y: np.ndarray, want_jac: bool, want_coeffs: bool = True):
    """Forward distortion with the first ``n`` of 12 coefficients ``c`` (zero-padded).

    Returns ``xd, yd`` and, if ``want_jac``, ``((dxd/dx, dxd/dy, dyd/dx, dyd/dy), Jc)`` where
    ``Jc`` has shape ``(n, 2, M)`` (coefficient-major, contiguous rows), None without
    ``want_coeffs`` (Newton's inversion needs only the derivatives in x and y).
    """
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = c
    r2 = x * x + y * y
    r4 = r2 * r2
    r6 = r4 * r2
    num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    rational = n > 5 and ((k4 != 0.0) or (k5 != 0.0) or (k6 != 0.0))
    if rational:
        den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
        inv_den = 1.0 / den
        rad = num * inv_den
    else:
        inv_den = 1.0
        rad = num
    xy = x * y
    xd = x * rad + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
    yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
    if n > 8:
        xd = xd + s1 * r2 + s2 * r4
        yd = yd + s3 * r2 + s4 * r4
    if not want_jac:
        return xd, yd, None
    dnum = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    if rational:
        dden = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
        drad = (dnum - rad * dden) * inv_den
    else:
        drad = dnum
    two_xy_drad = 2.0 * xy * drad
    dxd_dx = rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
    dxd_dy = two_xy_drad + 2.0 * p1 * x + 2.0 * p2 * y
    dyd_dx = two_xy_drad + 2.0 * p1 * x + 2.0 * p2 * y
    dyd_dy = rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
    if n > 8:
        dxd_dx = dxd_dx + 2.0 * s1 * x + 4.0 * s2 * r2 * x
        dxd_dy = dxd_dy + 2.0 * s1 * y + 4.0 * s2 * r2 * y
        dyd_dx = dyd_dx + 2.0 * s3 * x + 4.0 * s4 * r2 * x
        dyd_dy = dyd_dy + 2.0 * s3 * y + 4.0 * s4 * r2 * y
    if not want_coeffs:
        return xd, yd, ((dxd_dx, dxd_dy, dyd_dx, dyd_dy), None)
    Jc = np.zeros((n, 2) + x.shape)
    if n:
        xa = x * inv_den
        ya = y * inv_den
        Jc[0, 0] = xa * r2
        Jc[0, 1] = ya * r2
        Jc[1, 0] = xa * r4
        Jc[1, 1] = ya * r4
        Jc[2, 0] = 2.0 * xy
        Jc[2, 1] = r2 + 2.0 * y * y
        Jc[3, 0] = r2 + 2.0 * x * x
        Jc[3, 1] = 2.0 * xy
        Jc[4, 0] = xa * r6
        Jc[4, 1] = ya * r6
    if n > 5:
        xb = -x * rad * inv_den
        yb = -y * rad * inv_den
        Jc[5, 0] = xb * r2
        Jc[5, 1] = yb * r2
        Jc[6, 0] = xb * r4
        Jc[6, 1] = yb * r4
        Jc[7, 0] = xb * r6
        Jc[7, 1] = yb * r6
    if n > 8:
        Jc[8, 0] = r2
        Jc[9, 0] = r4
        Jc[10, 1] = r2
        Jc[11, 1] = r4
    return xd, yd, ((dxd_dx, dxd_dy, dyd_dx, dyd_dy), Jc)


_K = ("fx", "fy", "cx", "cy")


def _forms(n_dist: int) -> tuple[ForeignModel, ...]:
    """The exact equivalents of the ``n_dist``-coefficient model in other tools.

    OpenCV's calib3d functions ignore the skew entry of K, and Kalibr, COLMAP, mrcal and ROS
    have no skew: no form holds ``skew`` (an exporter that keeps it says so).
    """
    d = OPENCV_DIST_NAMES[:n_dist]
    if n_dist == 0:
        return (
            ForeignModel("opencv", "pinhole", _K),
            ForeignModel("colmap", "PINHOLE", _K),
            ForeignModel("mrcal", "LENSMODEL_PINHOLE", _K),
        )
    if n_dist == 5:
        return (
            ForeignModel("opencv", "opencv5", _K + d, default=True),
            ForeignModel("kalibr", "pinhole-radtan", _K + d[:4], default=True),
            ForeignModel("colmap", "OPENCV", _K + d[:4], default=True),
            ForeignModel("mrcal", "LENSMODEL_OPENCV4", _K + d[:4]),
            ForeignModel("mrcal", "LENSMODEL_OPENCV5", _K + d, default=True),
            ForeignModel("ros", "plumb_bob", _K + d, default=True),
        )
    if n_dist == 8:
        return (
            ForeignModel("opencv", "opencv8", _K + d),
            ForeignModel("colmap", "FULL_OPENCV", _K + d),
            ForeignModel("mrcal", "LENSMODEL_OPENCV8", _K + d),
            ForeignModel("ros", "rational_polynomial", _K + d),
        )
    return (
        ForeignModel("opencv", "opencv12", _K + d),
        ForeignModel("mrcal", "LENSMODEL_OPENCV12", _K + d),
    )


class OpenCVModel(CameraModel):
    """Pinhole camera with OpenCV's Brown-Conrady distortion of ``n_dist`` coefficients."""

    kind = "forward"
    family = "perspective"
    by_terms = True

    def __init__(self, name: str, n_dist: int, extends: str | None = None) -> None:
        """The model ``name`` with the first ``n_dist`` of OpenCV's 12 coefficients; ``extends`` names the
        model it contains (for the registry)."""
        self.name = name  # type: ignore[misc]
        self.n_dist = n_dist
        self.param_names = ("fx", "fy", "cx", "cy", "skew") + OPENCV_DIST_NAMES[:n_dist]  # type: ignore[misc]
        self.default_terms = OPENCV_DIST_NAMES[:n_dist]  # type: ignore[misc]
        self.extends = extends  # type: ignore[misc]
        self.foreign = _forms(n_dist)  # type: ignore[misc]

    def _coeffs(self, p: np.ndarray) -> np.ndarray:
        c = np.zeros(12)
        c[: self.n_dist] = p[5:]
        return c

    def distort_normalized(self, params: ArrayLike, xn: ArrayLike, *,
                           jacobians: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Apply the distortion to normalised points ``(..., 2)``; optional d/d(x, y) (..., 2, 2)."""
        p = self.check_params(params)
        xn = np.asarray(xn, dtype=np.float64)
        xd, yd, jac = _distort(self._coeffs(p), self.n_dist, xn[..., 0], xn[..., 1], jacobians)
        out = np.stack([xd, yd], -1)
        if not jacobians:
            return out
        (a, b, c, d), _ = jac
        J = np.stack([np.stack([a, b], -1), np.stack([c, d], -1)], -2)
        return out, J

    def project_t(self, params: np.ndarray, XT: np.ndarray, *,
                  jacobians: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = params
        fx, fy, cx, cy, sk = p[:5]
        z = XT[2]
        iz = 1.0 / np.where(z > 0, z, np.nan)
        x = XT[0] * iz
        y = XT[1] * iz
        xd, yd, jac = _distort(self._coeffs(p), self.n_dist, x, y, jacobians)
        M = x.shape[0]
        uv = np.empty((2, M))
        uv[0] = fx * xd + sk * yd + cx
        uv[1] = fy * yd + cy
        if not jacobians:
            return uv
        (a, b, c, d), Jc = jac
        n = self.n_params
        JpT = np.zeros((n, 2, M))
        JpT[0, 0] = xd
        JpT[1, 1] = yd
        JpT[2, 0] = 1.0
        JpT[3, 1] = 1.0
        JpT[4, 0] = yd
        if self.n_dist:
            JpT[5:, 0] = fx * Jc[:, 0]
            if sk != 0.0:
                JpT[5:, 0] += sk * Jc[:, 1]
            JpT[5:, 1] = fy * Jc[:, 1]
        m00 = fx * a + sk * c
        m01 = fx * b + sk * d
        m10 = fy * c
        m11 = fy * d
        JXT = np.empty((3, 2, M))
        JXT[0, 0] = m00 * iz
        JXT[1, 0] = m01 * iz
        JXT[2, 0] = -(m00 * x + m01 * y) * iz
        JXT[0, 1] = m10 * iz
        JXT[1, 1] = m11 * iz
        JXT[2, 1] = -(m10 * x + m11 * y) * iz
        return uv, JpT, JXT

    def fold_radius2(self, params: ArrayLike) -> float:
        """``r^2`` (normalised units) for parameters ``(n_params,)``: the fold of the radial profile
        ``r_d(r) = r (1 + k1 r^2 + k2 r^4 + k3 r^6) /
        (1 + k4 r^2 + k5 r^4 + k6 r^6)``: its first stationary point or pole (``inf`` if none).

        Beyond it the profile turns back (or jumps through infinity), so every distorted radius there
        is also the image of a ray inside it: the rays beyond are not the lens's (a ray past the point
        where the radial factor turns negative is imaged on the other side of the centre).
        ``d r_d / d r`` vanishes where ``(N + 2 t N') D - 2 t N D' = 0`` with ``t = r^2``; the smallest
        positive real root of that polynomial (or of ``D``), as :meth:`KannalaBrandt4.theta_max` does
        for ``theta``.
        """
        c = self._coeffs(self.check_params(params))
        k1, k2, k3, k4, k5, k6 = (float(v) for v in (c[0], c[1], c[4], c[5], c[6], c[7]))
        pp = np.polynomial.polynomial  # (coefficient arrays, lowest power first: no Polynomial objects)
        N, D = np.array([1.0, k1, k2, k3]), np.array([1.0, k4, k5, k6])
        N2 = np.array([1.0, 3.0 * k1, 5.0 * k2, 7.0 * k3])  # N + 2 t N'
        tD1 = np.array([0.0, k4, 2.0 * k5, 3.0 * k6])  # t D'
        out = np.inf
        for co in (pp.polysub(pp.polymul(N2, D), 2.0 * pp.polymul(N, tD1)), D):
            co = np.trim_zeros(co, "b")
            if len(co) < 2:
                continue
            roots = np.polynomial.polynomial.polyroots(co)
            real = roots[np.abs(roots.imag) <= 1e-9 * np.maximum(np.abs(roots), 1.0)].real
            real = real[real > 0]
            if real.size:
                out = min(out, float(real.min()))
        return out

    def undistort_normalized(self, params: ArrayLike, xd: ArrayLike, *, max_iter: int = 50,
                             tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:

        """Invert the distortion by Newton's method: normalised distorted ``(..., 2)`` to ideal.

        Returns ``(xn, valid)``; invalid where Newton did not reach ``tol`` (in normalised
        units), the distortion map is not locally invertible (Jacobian determinant <= 0) or the
        solution lies beyond the fold of the radial profile (:meth:`fold_radius2`: there Newton can
        land on a second preimage, e.g. a ray on the other side of the centre whose radial factor is
        negative, which the lens does not image there).
        """
        p = self.check_params(params)
        xd = np.asarray(xd, dtype=np.float64)
        lead = xd.shape[:-1]
        t = xd.reshape(-1, 2)
        c = self._coeffs(p)
        x = t[:, 0].copy()
        y = t[:, 1].copy()
        if self.n_dist == 0 or not np.any(c):
            out = t.copy()
            return out.reshape(lead + (2,)), np.isfinite(out).all(-1).reshape(lead)
        # Newton on the points not yet converged only (a point's last step is taken where its error
        # fell below tol): iterating all of them until the last converged made a full image of a camera
        # whose distortion folds inside it (its pixels beyond never converge) 50 iterations of 1e6 points
        act = np.arange(x.size)
        tx, ty = t[:, 0], t[:, 1]
        for _ in range(max_iter):
            xa, ya = x[act], y[act]
            fx_, fy_, jac = _distort(c, self.n_dist, xa, ya, True, False)
            (a, b, cc, d), _ = jac
            ex = fx_ - tx[act]
            ey = fy_ - ty[act]
            det = a * d - b * cc
            safe = np.where(np.abs(det) > 1e-300, det, 1e-300)
            dx = (d * ex - b * ey) / safe
            dy = (-cc * ex + a * ey) / safe
            # damp very large Newton steps (far outside the valid region)
            step = np.hypot(dx, dy)
            lim = np.maximum(0.5 * np.hypot(xa, ya), 0.1)
            f = np.where(step > lim, lim / np.maximum(step, 1e-300), 1.0)
            x[act] = xa - f * dx
            y[act] = ya - f * dy
            err = np.hypot(ex, ey)
            act = act[~(err < tol) & np.isfinite(err)]  # (a NaN pixel has no step)
            if not act.size:
                break
        fx_, fy_, jac = _distort(c, self.n_dist, x, y, True, False)
        (a, b, cc, d), _ = jac
        det = a * d - b * cc
        res = np.hypot(fx_ - t[:, 0], fy_ - t[:, 1])
        valid = (res < max(tol * 10, 1e-10)) & (det > 0) & np.isfinite(x) & np.isfinite(y)
        valid &= x * x + y * y < self.fold_radius2(p)
        out = np.stack([x, y], -1)
        out[~valid] = np.nan
        return out.reshape(lead + (2,)), valid.reshape(lead)

    def unproject(self, params: ArrayLike, pixels: ArrayLike, *, max_iter: int = 50,
                  tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        p = self.check_params(params)
        uv = self.check_pixels(pixels)
        fx, fy, cx, cy, sk = p[:5]
        yd = (uv[..., 1] - cy) / fy
        xd = (uv[..., 0] - cx - sk * yd) / fx
        xn, valid = self.undistort_normalized(p, np.stack([xd, yd], -1), max_iter=max_iter, tol=tol)
        rays = np.concatenate([xn, np.ones(xn.shape[:-1] + (1,))], -1)
        rays[~valid] = np.nan
        return rays, valid


PINHOLE = register_model(OpenCVModel("pinhole", 0))
OPENCV5 = register_model(OpenCVModel("opencv5", 5, extends="pinhole"))
OPENCV8 = register_model(OpenCVModel("opencv8", 8, extends="opencv5"))
OPENCV12 = register_model(OpenCVModel("opencv12", 12, extends="opencv8"))
