"""Wide-angle (fisheye and omnidirectional) camera models: ``kb4``, ``ds``, ``eucm``, ``omni``.

docs/methods/wide_angle.md states every formula with its paper, the validity regions and the
conventions; docs/conventions.md ("Distortion models") the parameter ranges. Each model maps a
camera-frame point ``X = (x, y, z)`` (any direction, rays beyond 90 degrees from the optical
axis included where the model allows) to normalised coordinates ``(m_x, m_y)``, then::

    u = fx m_x + skew m_y + cx,    v = fy m_y + cy

(pixel centres, (0, 0) the centre of the top-left pixel). Parameters after ``fx fy cx cy skew``:

* ``kb4`` -- Kannala & Brandt (2006), OpenCV's ``cv2.fisheye``: ``k1 k2 k3 k4``;
  ``theta = atan2(sqrt(x^2 + y^2), z)``,
  ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``,
  ``m = theta_d (x, y) / sqrt(x^2 + y^2)``. ``cv2.fisheye``'s skew ``alpha`` is
  ``skew / fx`` (``u = fx (x_d + alpha y_d) + cx``). Valid for ``theta < theta_max``, the first
  stationary point of ``theta_d(theta)`` (or pi).
* ``ds`` -- double sphere, Usenko, Demmel & Cremers (2018), eqs. 40-50: ``xi alpha``;
  ``d1 = |X|``, ``d2 = |(x, y, xi d1 + z)|``, ``m = (x, y) / (alpha d2 + (1 - alpha)(xi d1 + z))``.
* ``eucm`` -- enhanced unified camera model, Khomutenko, Garcia & Martinet (2016): ``alpha beta``;
  ``d = sqrt(beta (x^2 + y^2) + z^2)``, ``m = (x, y) / (alpha d + (1 - alpha) z)``.
* ``omni`` -- Mei & Rives (2007) unified model with radial-tangential distortion, Kalibr's
  ``omni-radtan``: ``xi k1 k2 p1 p2``; ``(x_u, y_u) = (x, y) / (z + xi |X|)``, then OpenCV's
  distortion with ``k1 k2 p1 p2`` (docs/conventions.md §5.7, ``k3 = 0``).

``unproject`` returns unit rays (their ``z`` may be <= 0); ``project`` gives NaN outside the
validity region (:meth:`~planecal.models.base.CameraModel.valid`). All Jacobians are analytic.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from .._util import as_coords
from .base import CameraModel, ForeignModel, register_model
from .opencv import OPENCV5, _distort

__all__ = ["WideModel", "KannalaBrandt4", "DoubleSphere", "EUCM", "OmniRadtan", "fold_cosine", "GENERIC"]

_K = ("fx", "fy", "cx", "cy")


def fold_cosine(alpha: float) -> float:
    """The unified-model bound ``w`` of the double sphere and EUCM papers.

    ``alpha/(1 - alpha)`` for ``alpha <= 1/2`` (the projection's denominator vanishes at
    ``z/d = -w``), ``(1 - alpha)/alpha`` above (the projection folds over at ``z/d = -w``).
    Usenko et al. 2018, eq. 45 (``w1``).
    """
    if alpha <= 0.5:
        return alpha / (1.0 - alpha)
    return (1.0 - alpha) / alpha


def _quotient_jacobians(m, iden, dden_X, dden_q):
    """Jacobians of ``m = (x, y) / den``: ``dm/dX_k = e_k / den - m (d den/dX_k) / den`` (3, 2, M)
    and ``dm/dq_j = -m (d den/dq_j) / den`` (len(dden_q), 2, M), from ``1/den`` and the
    derivatives of ``den`` (lists of (M,) arrays)."""
    dmX = -m[None] * (np.stack(dden_X)[:, None] * iden)
    dmX[0, 0] += iden
    dmX[1, 1] += iden
    dmq = -m[None] * (np.stack(dden_q)[:, None] * iden)
    return dmX, dmq


class WideModel(CameraModel):
    """Common part of the wide-angle models: the pixel affinity, its Jacobians, the ray lift.

    A subclass implements ``_normalised(q, XT, jacobians)`` (``q`` = the parameters after
    ``fx fy cx cy skew``) returning ``m (2, M)`` (NaN where invalid) and, with ``jacobians``,
    ``dm_dX (3, 2, M)`` and ``dm_dq (len(q), 2, M)``; ``_valid(q, XT)``; and ``_lift(q, m)``
    returning unit rays ``(3, M)`` and their validity.

    Attributes
    ----------
    radial_terms
        The parameters after ``fx`` that shape the radial profile ``r(theta)`` (what
        :meth:`fit_profile` fits; tangential terms stay 0).
    radial_starts
        Starting values of ``radial_terms`` tried by :meth:`fit_profile` (the best by the
        closed-form focal length's residual is refined).
    """

    kind = "forward"
    family = "wide"
    by_terms = False
    radial_terms: ClassVar[tuple[str, ...]] = ()
    radial_starts: ClassVar[tuple[tuple[float, ...], ...]] = ((),)

    # ------------------------------------------------------------------ model-specific parts
    def _normalised(self, q: np.ndarray, XT: np.ndarray, jacobians: bool):  # pragma: no cover - abstract
        raise NotImplementedError

    def _valid(self, q: np.ndarray, XT: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _lift(self, q: np.ndarray, m: np.ndarray, max_iter: int, tol: float):  # pragma: no cover - abstract
        raise NotImplementedError

    # ------------------------------------------------------------------ the contract
    def valid(self, params: ArrayLike, points: ArrayLike) -> np.ndarray:
        p = self.check_params(params)
        X = as_coords(points, 3, "points")
        XT = X.reshape(-1, 3).T
        ok = np.isfinite(XT).all(0)
        with np.errstate(invalid="ignore"):
            ok &= self._valid(p[5:], np.where(ok, XT, 0.0)) if self.in_ranges(p) else False
        return ok.reshape(X.shape[:-1])

    def project_t(self, params: np.ndarray, XT: np.ndarray, *,
                  jacobians: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        fx, fy, cx, cy, sk = params[:5]
        q = params[5:]
        M = XT.shape[1]
        if not self.in_ranges(params):
            m, dmX, dmq = np.full((2, M), np.nan), np.full((3, 2, M), np.nan), np.full((len(q), 2, M), np.nan)
        else:
            with np.errstate(invalid="ignore", divide="ignore"):
                m, dmX, dmq = self._normalised(q, XT, jacobians)
        uv = np.empty((2, M))
        uv[0] = fx * m[0] + sk * m[1] + cx
        uv[1] = fy * m[1] + cy
        if not jacobians:
            return uv
        n = self.n_params
        JpT = np.zeros((n, 2, M))
        JpT[0, 0] = m[0]
        JpT[1, 1] = m[1]
        JpT[2, 0] = 1.0
        JpT[3, 1] = 1.0
        JpT[4, 0] = m[1]
        JpT[5:, 0] = fx * dmq[:, 0] + sk * dmq[:, 1]
        JpT[5:, 1] = fy * dmq[:, 1]
        JXT = np.empty((3, 2, M))
        JXT[:, 0] = fx * dmX[:, 0] + sk * dmX[:, 1]
        JXT[:, 1] = fy * dmX[:, 1]
        return uv, JpT, JXT

    def unproject(self, params: ArrayLike, pixels: ArrayLike, *, max_iter: int = 50,
                  tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        p = self.check_params(params)
        uv = self.check_pixels(pixels)
        lead = uv.shape[:-1]
        t = uv.reshape(-1, 2).T
        fx, fy, cx, cy, sk = p[:5]
        my = (t[1] - cy) / fy
        mx = (t[0] - cx - sk * my) / fx
        m = np.stack([mx, my])
        if self.in_ranges(p):
            with np.errstate(invalid="ignore", divide="ignore"):
                rays, ok = self._lift(p[5:], m, max_iter, tol)
            ok &= np.isfinite(rays).all(0)
        else:
            rays, ok = np.full((3, m.shape[1]), np.nan), np.zeros(m.shape[1], dtype=bool)
        rays = np.where(ok, rays, np.nan)
        return rays.T.reshape(lead + (3,)), ok.reshape(lead)

    # ------------------------------------------------------------------ radial profile fit
    def fit_profile(self, theta: ArrayLike, rho: ArrayLike, cx: float, cy: float, *, aspect: float = 1.0,
                    fixed: dict[str, float] | None = None, max_iter: int = 100) -> tuple[np.ndarray, float]:
        """Parameters whose radial profile best matches samples ``rho(theta)``.

        The least-squares fit of ``fx`` and the :attr:`radial_terms` to
        ``rho_i = fx m(theta_i)`` along the image's u axis, for a camera with principal point
        ``(cx, cy)``, ``fy = aspect fx``, no skew and the other terms 0: the best of
        :meth:`profile_minima`.

        Parameters
        ----------
        theta
            (N,) angles of the rays from the optical axis (rad), in [0, pi).
        rho
            (N,) their image radii from the principal point (pixels, along u).
        cx, cy
            Principal point (pixels).
        fixed
            Parameters (name -> value, e.g. ``{"xi": 1.0}``) that keep their values.

        Returns
        -------
        params, rms
            The parameter vector and the RMS of the profile fit (pixels); ``rms`` is inf if
            no start projects every sample.
        """
        minima = self.profile_minima(theta, rho, cx, cy, aspect=aspect, fixed=fixed, max_iter=max_iter)
        return minima[0]

    def profile_minima(self, theta: ArrayLike, rho: ArrayLike, cx: float, cy: float, *, aspect: float = 1.0,
                       fixed: dict[str, float] | None = None,
                       max_iter: int = 100) -> list[tuple[np.ndarray, float]]:
        """Every local minimum of the profile fit of :meth:`fit_profile` (``theta``, ``rho`` (N,)), best first:
        ``(params (n_params,), rms px)`` each.

        Levenberg-Marquardt from every :attr:`radial_starts` entry, each with its closed-form
        focal length ``fx = sum(m rho) / sum(m^2)``; steps that leave the validity region or
        :attr:`param_ranges` are rejected; minima closer than 1e-4 (relative) are merged. A
        model may have several (the double sphere has one with ``xi < 0`` and one with
        ``xi > 0`` for many lenses): the caller can tell them apart on the image data.

        Returns
        -------
        list of (params, rms px); ``[(params, inf)]`` if no start projects every sample.
        """
        theta = np.asarray(theta, dtype=np.float64).ravel()
        rho = np.asarray(rho, dtype=np.float64).ravel()
        fixed = dict(fixed or {})
        terms = tuple(n for n in self.radial_terms if n not in fixed)
        XT = np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)])
        cols = np.array(([] if "fx" in fixed else [0]) + [self.index(n) for n in terms], dtype=np.int64)

        def base_params(fx, values):
            p = self.default_params(fx, aspect * fx, cx, cy)
            for i, n in enumerate(self.radial_terms):
                p[self.index(n)] = values[i] if i < len(values) else 0.0
            for n, v in fixed.items():
                p[self.index(n)] = v
            p[1] = aspect * p[0]
            return p

        def cost_of(p):
            u = self.project_t(p, XT)[0] - cx
            r = u - rho
            c = float(np.dot(r, r))
            return c if np.isfinite(c) else np.inf

        def refine(p, cost):
            lam = 1e-3
            for _ in range(max_iter if len(cols) else 0):
                uv, JpT, _ = self.project_t(p, XT, jacobians=True)
                r = uv[0] - cx - rho
                J = JpT[cols, 0].T  # d u / d (fx, terms); fy follows fx (u does not depend on it)
                A = J.T @ J
                g = J.T @ r
                d = np.sqrt(np.maximum(np.diag(A), 1e-300))
                As = A / np.outer(d, d)
                improved = False
                for _ in range(20):
                    try:
                        step = -np.linalg.solve(As + lam * np.eye(len(cols)), g / d) / d
                    except np.linalg.LinAlgError:
                        lam *= 10.0
                        continue
                    pn = p.copy()
                    pn[cols] += step
                    pn[1] = aspect * pn[0]
                    cn = cost_of(pn) if self.in_ranges(pn) else np.inf
                    if cn < cost:
                        small = cost - cn <= 1e-15 * cost
                        p, cost = pn, cn
                        lam = max(lam / 3.0, 1e-12)
                        improved = not small
                        break
                    lam *= 4.0
                if not improved:
                    break
            return p, cost

        found: list[tuple[np.ndarray, float]] = []
        linear = self._linear_profile(theta, rho, fixed)
        starts = [None] if linear is not None else self.radial_starts
        for start in starts:
            if start is None:
                p = base_params(linear[0], linear[1:])
            else:
                p = base_params(1.0, start)
                m = self.project_t(p, XT)[0] - cx
                if not np.all(np.isfinite(m)) or not np.dot(m, m) > 0:
                    continue
                f = float(fixed.get("fx", np.dot(m, rho) / np.dot(m, m)))
                if not f > 0:
                    continue
                p = base_params(f, start)
            c = cost_of(p)
            if not np.isfinite(c):
                continue
            p, c = refine(p, c)
            same = [k for k, (q, _) in enumerate(found)
                    if np.all(np.abs(q[cols] - p[cols]) <= 1e-4 * np.maximum(np.abs(q[cols]), 1.0))]
            if same:
                k = same[0]
                if c < found[k][1]:
                    found[k] = (p, c)
            else:
                found.append((p, c))
        if not found:
            return [(base_params(1.0, self.radial_starts[0]), np.inf)]
        found.sort(key=lambda pc: pc[1])
        return [(p, float(np.sqrt(c / len(theta)))) for p, c in found]

    def _linear_profile(self, theta, rho, fixed):
        """``(fx, radial terms...)`` in closed form where the profile is linear in them, else None."""
        return None


# =============================================================================== Kannala-Brandt
class KannalaBrandt4(WideModel):
    """Kannala-Brandt with four coefficients on theta: OpenCV's ``cv2.fisheye`` model."""

    name = "kb4"
    param_names = ("fx", "fy", "cx", "cy", "skew", "k1", "k2", "k3", "k4")
    default_terms = ("k1", "k2", "k3", "k4")
    radial_terms = ("k1", "k2", "k3", "k4")
    radial_starts = ((0.0, 0.0, 0.0, 0.0),)
    foreign = (
        ForeignModel("opencv-fisheye", "fisheye", _K + ("k1", "k2", "k3", "k4"), default=True),
        ForeignModel("kalibr", "pinhole-equidistant", _K + ("k1", "k2", "k3", "k4"), default=True),
        ForeignModel("colmap", "OPENCV_FISHEYE", _K + ("k1", "k2", "k3", "k4"), default=True),
        ForeignModel("ros", "equidistant", _K + ("k1", "k2", "k3", "k4"), default=True),
    )

    def __init__(self) -> None:
        """The registry's ``kb4`` model (one instance; it caches :meth:`theta_max` per parameter vector)."""
        self._tmax: dict[bytes, float] = {}

    def theta_max(self, q: ArrayLike) -> float:
        """Largest valid ray angle (rad) of parameters ``q`` ``(n_params,)``: the first root of
        ``d theta_d / d theta`` in (0, pi], else pi.

        ``d theta_d / d theta = 1 + 3 k1 t + 5 k2 t^2 + 7 k3 t^3 + 9 k4 t^4`` with ``t = theta^2``:
        its smallest positive real root below ``pi^2`` (the eigenvalues of the companion matrix).
        """
        q = np.asarray(q, dtype=np.float64)
        key = q.tobytes()
        hit = self._tmax.get(key)
        if hit is not None:
            return hit
        k1, k2, k3, k4 = q
        c = np.array([9.0 * k4, 7.0 * k3, 5.0 * k2, 3.0 * k1, 1.0])
        nz = np.flatnonzero(c != 0.0)
        tmax = np.pi
        if nz[0] < 4:
            c = c[nz[0]:]
            n = len(c) - 1
            comp = np.zeros((n, n))
            comp[0] = -c[1:] / c[0]
            comp[np.arange(1, n), np.arange(n - 1)] = 1.0
            roots = np.linalg.eigvals(comp)
            real = roots[np.abs(roots.imag) <= 1e-9 * np.maximum(np.abs(roots), 1.0)].real
            real = real[(real > 0) & (real < np.pi**2)]
            if real.size:
                tmax = float(np.sqrt(real.min()))
        if len(self._tmax) > 64:
            self._tmax.clear()
        self._tmax[key] = tmax
        return tmax

    def _linear_profile(self, theta, rho, fixed):
        """``rho = fx theta + fx k1 theta^3 + ... + fx k4 theta^9`` is linear in ``fx, fx k_i``."""
        if fixed:
            return None
        A = np.stack([theta ** (2 * i + 1) for i in range(5)], 1)
        s = np.abs(A).max(0)
        s = np.where(s > 0, s, 1.0)
        c = np.linalg.lstsq(A / s, rho, rcond=None)[0] / s
        if not c[0] > 0:
            return None
        return np.r_[c[0], c[1:] / c[0]]

    def _valid(self, q, XT):
        rho = np.hypot(XT[0], XT[1])
        theta = np.arctan2(rho, XT[2])
        return (theta < self.theta_max(q)) & ((rho > 0) | (XT[2] > 0))

    @staticmethod
    def _poly(q, t2):
        k1, k2, k3, k4 = q
        return 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))), 1.0 + t2 * (
            3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)))

    def _normalised(self, q, XT, jacobians):
        X, Y, Z = XT
        rho2 = X * X + Y * Y
        rho = np.sqrt(rho2)
        theta = np.arctan2(rho, Z)
        ok = (theta < self.theta_max(q)) & ((rho > 0) | (Z > 0))
        pos = rho > 0
        rs = np.where(pos, rho, 1.0)
        a = np.where(pos, theta / rs, 1.0 / Z)  # theta / rho, its limit 1/Z on the axis
        t2 = theta * theta
        P, dP = self._poly(q, t2)  # theta_d = theta P, d theta_d / d theta = dP
        g = a * P  # theta_d / rho
        g = np.where(ok, g, np.nan)
        m = np.stack([g * X, g * Y])
        if not jacobians:
            return m, None, None
        n2 = rho2 + Z * Z
        # h = (d g / d rho) / rho = (dP Z / n2 - g) / rho^2 (0 on the axis, where X = Y = 0)
        h = np.where(pos, (dP * Z / n2 - g) / (rs * rs), 0.0)
        gz = -dP / n2  # d g / d Z
        dmX = np.empty((3, 2) + X.shape)
        dmX[0, 0] = g + X * X * h
        dmX[1, 0] = X * Y * h
        dmX[2, 0] = X * gz
        dmX[0, 1] = dmX[1, 0]
        dmX[1, 1] = g + Y * Y * h
        dmX[2, 1] = Y * gz
        dmq = np.empty((4, 2) + X.shape)
        tp = a * t2  # theta^3 / rho
        for k in range(4):
            dmq[k, 0] = tp * X
            dmq[k, 1] = tp * Y
            tp = tp * t2
        dmq = np.where(ok, dmq, np.nan)
        return m, dmX, dmq

    def _lift(self, q, m, max_iter, tol):
        rd = np.hypot(m[0], m[1])
        tmax = self.theta_max(q)
        P, _ = self._poly(q, tmax * tmax)
        rd_max = tmax * P
        ok = np.isfinite(rd) & (rd < rd_max)
        th = np.where(ok, np.minimum(rd, 0.999 * tmax), 0.0)
        lo = np.zeros_like(th)
        hi = np.full_like(th, tmax)
        target = np.where(ok, rd, 0.0)
        conv = np.zeros(th.shape, dtype=bool)
        for _ in range(max_iter):
            P, dP = self._poly(q, th * th)
            f = th * P - target
            lo = np.where(f < 0, th, lo)
            hi = np.where(f > 0, th, hi)
            step = f / np.where(dP > 0, dP, 1.0)
            tn = th - step
            bad = ~((tn >= lo) & (tn <= hi)) | (dP <= 0)
            tn = np.where(bad, 0.5 * (lo + hi), tn)
            conv = np.abs(tn - th) <= tol * np.maximum(th, 1.0)
            th = tn
            if conv.all():
                break
        P, _ = self._poly(q, th * th)
        ok &= np.abs(th * P - target) <= 10 * tol * np.maximum(target, 1.0)
        s = np.where(rd > 0, np.sin(th) / np.where(rd > 0, rd, 1.0), 1.0)
        rays = np.stack([s * m[0], s * m[1], np.cos(th)])
        return rays, ok


# =============================================================================== double sphere
class DoubleSphere(WideModel):
    """Double sphere model (Usenko, Demmel & Cremers 2018): ``xi`` in [-1, 1], ``alpha`` in [0, 1]."""

    name = "ds"
    param_names = ("fx", "fy", "cx", "cy", "skew", "xi", "alpha")
    default_terms = ("xi", "alpha")
    radial_terms = ("xi", "alpha")
    radial_starts = tuple((xi, al) for xi in (-0.3, 0.0, 0.3, 0.6) for al in (0.4, 0.5, 0.6, 0.7))
    param_ranges = {"xi": (-1.0, 1.0), "alpha": (0.0, 1.0)}
    foreign = (ForeignModel("kalibr", "ds-none", ("xi", "alpha") + _K, n_intrinsics=6),)

    @staticmethod
    def _w2(xi, alpha):
        """The bound ``w2`` of the validity region ``z > -w2 |X|``: minus the cosine of the largest
        valid angle, where the shifted point ``(x, y, z + xi |X|)`` reaches the second (unified)
        step's bound ``cos psi = -w1`` (:func:`fold_cosine`). A unit ray ``(sin t, 0, cos t)`` moves on
        the unit circle about ``(0, xi)``, seen from the origin inside it (``|xi| <= 1``) at an angle
        that grows with ``t``; ``(c + xi)^2 = w1^2 (1 + 2 xi c + xi^2)`` with ``c + xi <= 0`` gives
        ``c = -xi (1 - w1^2) - w1 sqrt(1 - xi^2 (1 - w1^2))``.

        The paper's eq. 45, ``(w1 + xi) / sqrt(2 w1 xi + xi^2 + 1)`` (also Basalt's), is
        this only at ``xi = 0``: for ``xi > 0`` it cuts valid rays (116.6 instead of 120 degrees at
        ``xi = 0.5, alpha = 0``), for ``xi < 0`` it admits rays beyond the fold, imaged onto pixels of
        rays inside it (at ``xi = -0.9, alpha = 1``: 48 instead of 25.8 degrees), or beyond the zero of
        the denominator (project NaN where ``valid`` said True).
        """
        w1 = fold_cosine(alpha)
        return xi * (1.0 - w1 * w1) + w1 * np.sqrt(max(1.0 - xi * xi * (1.0 - w1 * w1), 0.0))

    def _valid(self, q, XT):
        xi, alpha = q
        d1 = np.sqrt(np.sum(XT * XT, 0))
        return (XT[2] > -self._w2(xi, alpha) * d1) & (d1 > 0)

    def _normalised(self, q, XT, jacobians):
        xi, al = q
        X, Y, Z = XT
        rho2 = X * X + Y * Y
        d1 = np.sqrt(rho2 + Z * Z)
        zx = xi * d1 + Z
        d2 = np.sqrt(rho2 + zx * zx)
        den = al * d2 + (1.0 - al) * zx
        ok = (Z > -self._w2(xi, al) * d1) & (d1 > 0) & (den > 0)
        iden = np.where(ok, 1.0 / np.where(ok, den, 1.0), np.nan)
        m = np.stack([X * iden, Y * iden])
        if not jacobians:
            return m, None, None
        id1 = 1.0 / np.where(d1 > 0, d1, 1.0)
        id2 = 1.0 / np.where(d2 > 0, d2, 1.0)
        # d zx / dX = xi X / d1, ...; d d2 / dX = (X + zx dzx/dX) / d2; d den = al dd2 + (1-al) dzx
        dzx = [xi * X * id1, xi * Y * id1, xi * Z * id1 + 1.0]
        own = [X, Y, 0.0]
        dden = [al * (own[k] + zx * dzx[k]) * id2 + (1.0 - al) * dzx[k] for k in range(3)]
        dmX, dmq = _quotient_jacobians(m, iden, dden, [al * zx * d1 * id2 + (1.0 - al) * d1, d2 - zx])
        return m, dmX, dmq

    def _lift(self, q, m, max_iter, tol):
        xi, al = q
        r2 = m[0] * m[0] + m[1] * m[1]
        ok = np.isfinite(r2)
        if al > 0.5:
            ok &= r2 <= 1.0 / (2.0 * al - 1.0)
        root = np.sqrt(np.maximum(1.0 - (2.0 * al - 1.0) * r2, 0.0))
        mz = (1.0 - al * al * r2) / (al * root + 1.0 - al)
        disc = mz * mz + (1.0 - xi * xi) * r2
        ok &= disc >= 0
        k = (mz * xi + np.sqrt(np.maximum(disc, 0.0))) / (mz * mz + r2)
        rays = np.stack([k * m[0], k * m[1], k * mz - xi])
        rays = rays / np.linalg.norm(rays, axis=0)
        ok &= self._valid(q, np.where(ok, rays, 0.0))
        return rays, ok


# =============================================================================== EUCM
class EUCM(WideModel):
    """Enhanced unified camera model (Khomutenko et al. 2016): ``alpha`` in [0, 1], ``beta`` >= 0 (0: pinhole)."""

    name = "eucm"
    param_names = ("fx", "fy", "cx", "cy", "skew", "alpha", "beta")
    default_terms = ("alpha", "beta")
    radial_terms = ("alpha", "beta")
    radial_starts = tuple((al, be) for al in (0.4, 0.5, 0.6, 0.7) for be in (0.7, 1.0, 1.4))
    param_ranges = {"alpha": (0.0, 1.0), "beta": (0.0, np.inf)}
    neutral_values = {"beta": 1.0}  # beta = 1: the unified camera model
    foreign = (ForeignModel("kalibr", "eucm-none", ("alpha", "beta") + _K, n_intrinsics=6),)

    def _valid(self, q, XT):
        al, be = q
        d = np.sqrt(be * (XT[0] ** 2 + XT[1] ** 2) + XT[2] ** 2)
        return (XT[2] > -fold_cosine(al) * d) & (d > 0)

    def _normalised(self, q, XT, jacobians):
        al, be = q
        X, Y, Z = XT
        rho2 = X * X + Y * Y
        d = np.sqrt(be * rho2 + Z * Z)
        den = al * d + (1.0 - al) * Z
        ok = (Z > -fold_cosine(al) * d) & (d > 0) & (den > 0)
        iden = np.where(ok, 1.0 / np.where(ok, den, 1.0), np.nan)
        m = np.stack([X * iden, Y * iden])
        if not jacobians:
            return m, None, None
        idd = 1.0 / np.where(d > 0, d, 1.0)
        dden = [al * be * X * idd, al * be * Y * idd, al * Z * idd + 1.0 - al]
        dmX, dmq = _quotient_jacobians(m, iden, dden, [d - Z, 0.5 * al * rho2 * idd])
        return m, dmX, dmq

    def _lift(self, q, m, max_iter, tol):
        al, be = q
        r2 = m[0] * m[0] + m[1] * m[1]
        ok = np.isfinite(r2)
        if al > 0.5:
            ok &= r2 * be * (2.0 * al - 1.0) <= 1.0
        root = np.sqrt(np.maximum(1.0 - (2.0 * al - 1.0) * be * r2, 0.0))
        mz = (1.0 - be * al * al * r2) / (al * root + 1.0 - al)
        rays = np.stack([m[0], m[1], mz])
        rays = rays / np.linalg.norm(rays, axis=0)
        ok &= self._valid(q, np.where(ok, rays, 0.0))
        return rays, ok


# =============================================================================== Mei / omni-radtan
class OmniRadtan(WideModel):
    """Mei's unified model with radial-tangential distortion (Kalibr ``omni-radtan``): ``xi`` >= 0."""

    name = "omni"
    param_names = ("fx", "fy", "cx", "cy", "skew", "xi", "k1", "k2", "p1", "p2")
    default_terms = ("xi", "k1", "k2", "p1", "p2")
    radial_terms = ("xi", "k1", "k2")
    radial_starts = tuple((xi, 0.0, 0.0) for xi in (0.5, 1.0, 1.5, 2.0))
    param_ranges = {"xi": (0.0, np.inf)}
    foreign = (ForeignModel("kalibr", "omni-radtan", ("xi",) + _K + ("k1", "k2", "p1", "p2"), n_intrinsics=5),)

    @staticmethod
    def _w(xi):
        return xi if xi <= 1.0 else 1.0 / xi

    def _valid(self, q, XT):
        d = np.sqrt(np.sum(XT * XT, 0))
        return (XT[2] > -self._w(q[0]) * d) & (d > 0)

    @staticmethod
    def _coeffs(q):
        c = np.zeros(12)
        c[:4] = q[1:5]
        return c

    def _normalised(self, q, XT, jacobians):
        xi = q[0]
        X, Y, Z = XT
        d = np.sqrt(X * X + Y * Y + Z * Z)
        den = Z + xi * d
        ok = (Z > -self._w(xi) * d) & (d > 0) & (den > 0)
        iden = np.where(ok, 1.0 / np.where(ok, den, 1.0), np.nan)
        xu, yu = X * iden, Y * iden
        xd, yd, jac = _distort(self._coeffs(q), 5, xu, yu, jacobians)
        m = np.stack([xd, yd])
        if not jacobians:
            return m, None, None
        (a, b, c, e), Jc = jac
        idd = 1.0 / np.where(d > 0, d, 1.0)
        dden = [xi * X * idd, xi * Y * idd, 1.0 + xi * Z * idd]
        duX, duxi = _quotient_jacobians(np.stack([xu, yu]), iden, dden, [d])  # of (x_u, y_u)
        dmX = np.empty((3, 2) + X.shape)
        dmX[:, 0] = a * duX[:, 0] + b * duX[:, 1]  # chained with the distortion's Jacobian
        dmX[:, 1] = c * duX[:, 0] + e * duX[:, 1]
        dmq = np.empty((5, 2) + X.shape)
        dmq[0, 0] = a * duxi[0, 0] + b * duxi[0, 1]
        dmq[0, 1] = c * duxi[0, 0] + e * duxi[0, 1]
        dmq[1:] = Jc[:4]
        return m, dmX, dmq

    def _lift(self, q, m, max_iter, tol):
        xi = q[0]
        pu = OPENCV5.default_params(1.0, 1.0, 0.0, 0.0)
        pu[5:9] = q[1:5]
        xu, ok = OPENCV5.undistort_normalized(pu, m.T, max_iter=max_iter, tol=tol)
        xu = xu.T
        r2 = xu[0] * xu[0] + xu[1] * xu[1]
        disc = 1.0 + (1.0 - xi * xi) * r2
        ok &= disc >= 0
        k = (xi + np.sqrt(np.maximum(disc, 0.0))) / (1.0 + r2)
        rays = np.stack([k * xu[0], k * xu[1], k - xi])
        rays = rays / np.linalg.norm(rays, axis=0)
        ok &= self._valid(q, np.where(ok, rays, 0.0))
        return rays, ok


KB4 = register_model(KannalaBrandt4())
#: The generic radial camera of the wide-angle initialisation (solvers/wide_init.py): its
#: profile ``r(theta)`` is linear in ``fx, fx k1, ..., fx k4``, so its fit has one minimum, and an
#: odd polynomial in theta represents every radially symmetric lens (Kannala & Brandt 2006).
GENERIC = KB4
DS = register_model(DoubleSphere())
EUCM_MODEL = register_model(EUCM())
OMNI = register_model(OmniRadtan())
