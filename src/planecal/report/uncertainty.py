"""Projection uncertainty of a calibration (docs/report.md, "Projection uncertainty").

The question answered: a point is seen at pixel ``q`` at distance ``d`` from the camera; if the
calibration were repeated with new noise on the same observations, how far would the projection
of *that point* move? "That point" must be fixed in something that does not move with the
calibration. The camera frame does move (a perturbation of the intrinsics and of the poses moves
the camera relative to the observed board frames), so, as mrcal does (its "mean-frames"
method), the point is fixed relative to the board frames taken together:

1. ``p_c = d * unproject(q)`` in camera ``c``'s frame, ``p_r = R_c^T (p_c - t_c)`` in the rig
   (reference) frame (``R_c, t_c`` = ``cam_from_ref``; identity for a single camera);
2. in every board frame ``f`` (``ref_from_board`` = ``R_f, t_f``): ``p_f = R_f^T (p_r - t_f)``;
3. after a perturbation of the calibration (superscript +): ``p_r+ = mean_f (R_f+ p_f + t_f+)``,
   ``p_c+ = R_c+ p_r+ + t_c+`` and ``q+ = project(theta+, p_c+)``.

To first order ``q+ - q = G dx`` with ``dx`` the increment of every estimated parameter
(intrinsics, camera poses, board poses, refined board points), so
``Var(q) = G Cov(x) G^T`` with the full joint covariance ``Cov(x) = sigma0^2 (J^T J)^-1`` of the
bundle adjustment, rebuilt from the observations saved in the result
(:func:`planecal.solvers.reconstruct.rebuild_bundle`). The product is formed block-wise through
the Schur complement over the board poses, so its cost is linear in the number of views; the
per-pixel covariance (:meth:`ProjectionUncertainty.covariance`) goes further: the gradient by a board
pose is affine in that pose's position, so the frames enter through a few sums taken once and the
cost is that of the pixels plus that of the frames (not their product).
At infinite distance only rotations act (the translations drop out).

:func:`monte_carlo_projection` checks this by re-calibration: the result's fitted image points are
re-noised with sigma0, the bundle is solved again from the saved solution, and the spread of
``q+`` over the trials is measured.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .._errors import ConvergenceError, InputError
from .._perf import blas_threads
from .._util import as_coords, check_bool, check_int, check_real, is_real
from ..optim.lm import LMOptions
from ..solvers.bundle import BundleState, solve_bundle
from ..solvers.reconstruct import RebuiltBundle, rebuild_bundle
from ..solvers.rig.refine import held_from_record, held_sensitivity

if TYPE_CHECKING:
    from ..solvers.results import CalibrationResult
    from ..solvers.rig.results import RigResult


__all__ = [
    "ProjectionUncertainty",
    "projection_uncertainty",
    "reproject",
    "monte_carlo_projection",
    "MonteCarloProjection",
    "rms_stdev",
]

_CHUNK = 192  # pixels per block of the gradient (memory ~ chunk x frames x 12 doubles)


def rms_stdev(cov: np.ndarray) -> np.ndarray:
    """``sqrt(trace(cov) / 2)`` of (..., 2, 2) covariances: the standard deviation per pixel coordinate."""
    cov = np.asarray(cov, dtype=np.float64)
    return np.sqrt(np.maximum(0.5 * (cov[..., 0, 0] + cov[..., 1, 1]), 0.0))


def _skew(a: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices ``[a]_x``."""
    z = np.zeros(a.shape[:-1])
    return np.stack([np.stack([z, -a[..., 2], a[..., 1]], -1),
                     np.stack([a[..., 2], z, -a[..., 0]], -1),
                     np.stack([-a[..., 1], a[..., 0], z], -1)], -2)


def _frame_block(cn: np.ndarray) -> np.ndarray:
    """``P_n = [-[c_n]_x | 0]`` (N, 3, 6) of :meth:`ProjectionUncertainty._parts`."""
    P = np.zeros((len(cn), 3, 6))
    P[:, :, :3] = -_skew(cn)
    return P


def _pixels(pixels) -> tuple[np.ndarray, tuple]:
    q = as_coords(pixels, 2, "pixels")
    return q.reshape(-1, 2), q.shape[:-1]


def _distance(distance) -> float:
    if distance is None:
        return np.inf
    try:
        d = float(distance) if is_real(distance) else float("nan")  # (True is not 1 board unit)
    except (TypeError, ValueError):
        raise InputError(f"distance must be a positive number (board units) or None for infinity, "
                         f"got {distance!r}") from None
    if np.isnan(d):
        raise InputError(f"distance must be a positive number (board units) or None for infinity, "
                         f"got {distance!r}")
    if not d > 0:
        raise InputError(f"distance must be positive (board units), got {distance!r}",
                         hint="give the distance from the camera at which the point is seen, or None for infinity")
    return d


def _camera_points(state: BundleState, lens, c: int, q: np.ndarray, d: float):
    """``p_c`` (N, 3) of pixels q at distance d (inf: unit directions) and the validity mask."""
    rays, valid = lens.unproject(state.params[c], q)
    with np.errstate(invalid="ignore"):
        u = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    u = np.where(valid[:, None], u, np.nan)
    return (u if np.isinf(d) else d * u), valid


def reproject(rebuilt: RebuiltBundle, perturbed: BundleState, pixels, distance=None, *, camera: str | None = None):
    """``q+`` of the module docstring: where the point seen at ``pixels`` (distance ``distance``, board
    units; None = infinity) in the calibration ``rebuilt`` projects in the calibration ``perturbed``
    (a state of the same problem, e.g. a re-solve with other noise). Returns (..., 2) pixels."""
    q, lead = _pixels(pixels)
    d = _distance(distance)
    w = 0.0 if np.isinf(d) else 1.0
    s0 = rebuilt.state
    c = rebuilt.camera_index(camera)
    lens = rebuilt.problem.cameras[c].model
    P, _ = _camera_points(s0, lens, c, q, d)
    p_r = (P - w * s0.t_c[c]) @ s0.R_c[c]  # R_c^T (P - t_c)
    if rebuilt.problem.frames_free and len(s0.R_f):
        # p_f = R_f^T (p_r - t_f);  p_r+ = mean_f (R_f+ p_f + t_f+)
        p_f = np.einsum("fki,nfk->nfi", s0.R_f, p_r[:, None, :] - w * s0.t_f[None])
        p_r = np.einsum("fik,nfk->nfi", perturbed.R_f, p_f).mean(1) + w * perturbed.t_f.mean(0)
    P2 = p_r @ perturbed.R_c[c].T + w * perturbed.t_c[c]
    return lens.project(perturbed.params[c], P2).reshape(lead + (2,))


class ProjectionUncertainty:
    """The linearised projection uncertainty of one camera of a result (module docstring).

    Builds the bundle problem of ``result`` at its solution once (the Schur complement and the
    inverse of the board-pose blocks); :meth:`covariance` then evaluates any pixels.

    Parameters
    ----------
    result
        A :class:`~planecal.CalibrationResult` (bundle or classic method) or a
        :class:`~planecal.RigResult` with a joint refinement, holding its observations.
    camera
        The camera of a rig (None for a single camera).

    Raises
    ------
    NoObservationsError, InputError
        See :func:`~planecal.solvers.reconstruct.rebuild_bundle`.
    ConvergenceError
        The normal equations are singular at the solution (some parameter undetermined).

    ``held_intrinsics`` (default True): a rig's intrinsics held at an estimate with a covariance
    (``options["held_covariance"]`` of :func:`~planecal.solvers.rig.calibrate_rig`: given with
    ``intrinsics=`` and kept fixed, or SMZ's per-camera calibrations under ``refine='poses'``) add
    ``D Sigma_k D^T``, ``D`` the derivative of the projection by those intrinsics through the
    re-solved bundle (:func:`~planecal.solvers.rig.refine.held_sensitivity`); False: the bundle's
    own covariance, the intrinsics taken as exact.
    """

    def __init__(self, result, camera: str | None = None, *, held_intrinsics: bool = True) -> None:
        from ..solvers.results import CalibrationResult

        if camera is not None and isinstance(result, CalibrationResult):  # (was: "no camera named 'left' in the
            raise InputError(f"camera {camera!r}: a single-camera result has no camera names",  # result (cameras:
                             hint="leave camera=None (it names a camera of a rig result)")  # camera)")
        self.rebuilt = rb = rebuild_bundle(result)
        self.c = rb.camera_index(camera)
        self.camera = None if len(rb.camera_names) == 1 else rb.camera_names[self.c]
        if not np.isfinite(rb.sigma0):
            raise InputError("the result has no a-posteriori sigma0: its covariance is not defined")
        with blas_threads():
            self._factor(rb.problem.linearize(rb.state))
            opts = getattr(result, "options", None)
            held = held_from_record(opts.get("held_covariance") if isinstance(opts, dict) else None,
                                    rb.camera_names, rb.problem, rb.state) if held_intrinsics else {}
            self.held = (held, *held_sensitivity(rb.problem, rb.state, held)) if held else None

    def for_camera(self, camera: str) -> ProjectionUncertainty:
        """The projection uncertainty of another camera of the same rig result, sharing this one's
        rebuilt bundle and factorisation (which are the whole rig's: building them again per camera
        made a rig's report rebuild and factor the rig once per camera)."""
        other = copy.copy(self)
        other.c = self.rebuilt.camera_index(camera)
        other.camera = None if len(self.rebuilt.camera_names) == 1 else self.rebuilt.camera_names[other.c]
        return other

    def _held_gradient(self, q: np.ndarray, distance, G_r: np.ndarray, GeX: np.ndarray | None) -> np.ndarray:
        """``D`` (N, 2, n_k) of the class docstring: the projection's derivative by the held intrinsics,
        directly (the camera's own) and through the bundle's optimum (``-X``, the poses moving with them);
        ``GeX`` = ``sum_f G_e[:, f] X_e[f]`` (None without board poses)."""
        held, X_r, X_e, _ = self.held
        D = -G_r @ X_r
        if GeX is not None:
            D -= GeX
        if self.c in held:
            rb = self.rebuilt
            block = held[self.c][0]
            P, valid = _camera_points(rb.state, block.model, self.c, q, _distance(distance))
            Pz = np.where(valid[:, None], P, np.array([0.0, 0.0, 1.0]))
            _, Jp, _ = block.model.project(rb.state.params[self.c], Pz, jacobians=True)
            at = sum(held[c][0].n_free for c in sorted(held) if c < self.c)
            D[:, :, at:at + block.n_free] += block.reduce_jacobian(np.ascontiguousarray(Jp))
        return D

    def _factor(self, sys) -> None:
        dr = np.sqrt(np.maximum(np.diag(sys.H_rr), 0.0))
        self.dr = np.where(dr > 1e-150, dr, 1.0)
        n_r = len(self.dr)
        Hrr = sys.H_rr / np.outer(self.dr, self.dr)
        if sys.H_ee.size:
            de = np.sqrt(np.maximum(np.einsum("eii->ei", sys.H_ee), 0.0))
            self.de = np.where(de > 1e-150, de, 1.0)
            Hee = sys.H_ee / (self.de[:, :, None] * self.de[:, None, :])
            Hre = sys.H_re / (self.dr[:, None, None] * self.de[None])
            L = np.linalg.cholesky(Hee)
            Linv = np.linalg.inv(L)
            self.Vinv = np.einsum("fkc,fkd->fcd", Linv, Linv)  # (L L^T)^-1 = L^-T L^-1
            self.B = np.einsum("fab,rfb->far", self.Vinv, Hre)  # V^-1 W^T, (F, 6, n_r)
            S = Hrr - np.einsum("rfa,fas->rs", Hre, self.B)
        else:
            self.de = np.zeros((0, 6))
            self.Vinv = np.zeros((0, 6, 6))
            self.B = np.zeros((0, 6, n_r))
            S = Hrr
        if n_r:
            wv, Q = np.linalg.eigh(S)
            if wv[0] <= 1e-12 * max(wv[-1], 1e-300):
                raise ConvergenceError("the normal equations of the result are singular: its covariance is not defined",
                                       hint="fix the undetermined parameters and calibrate again")
            self.Sinv = (Q / wv) @ Q.T
        else:
            self.Sinv = np.zeros((0, 0))

    def _parts(self, q: np.ndarray, d: float):
        """The factors of :meth:`gradient` for pixels ``q`` (N, 2) at distance ``d``: ``G_r``, ``M``
        (N, 2, 3) the derivative of the projection by the rig-frame point ``p_r``, ``c`` (N, 3) =
        ``p_r - w tbar`` (``tbar`` the mean board position, :meth:`_frame_sums`), ``w`` (0 at infinity,
        else 1) and the validity. Every board pose's block is then
        ``G_e[n, f] = M_n ([-[c_n]_x | 0] + w [[t_f - tbar]_x | I]) / F``."""
        w = 0.0 if np.isinf(d) else 1.0
        rb = self.rebuilt
        prob, s = rb.problem, rb.state
        c = self.c
        cb = prob.cameras[c]
        P, valid = _camera_points(s, cb.model, c, q, d)
        Pz = np.where(valid[:, None], P, np.array([0.0, 0.0, 1.0]))  # harmless values where invalid
        _, Jp, JX = cb.model.project(s.params[c], Pz, jacobians=True)
        N = len(q)
        G_r = np.zeros((N, 2, prob.n_r))
        G_r[:, :, prob.cam_cols[c]] = cb.reduce_jacobian(np.ascontiguousarray(Jp))
        ext = prob.ext_cols[c]
        a = Pz - w * s.t_c[c]  # R_c p_r
        if ext is not None:  # p_c+ = exp(w_c) R_c p_r + t_c + tau_c
            G_r[:, :, ext[:3]] = -JX @ _skew(a)
            G_r[:, :, ext[3:]] = w * JX
        if not prob.n_e:
            return G_r, None, None, w, valid
        p_r = a @ s.R_c[c]
        JXR = JX @ s.R_c[c]  # d q / d p_r
        return G_r, JXR, p_r - w * self._frame_sums()[0], w, valid

    def _held_frames(self, M, cn, w) -> np.ndarray | None:
        """``sum_f G_e[:, f] X_e[f]`` (N, 2, n_k) of the held intrinsics' ``X_e`` by the frame sums (None
        without board poses or without their ``X_e``)."""
        X_e = self.held[2]
        if M is None or X_e is None:
            return None
        T = self._frame_sums()[1]
        return M @ (_frame_block(cn) @ X_e.sum(0) + w * np.einsum("fak,fkl->al", T, X_e)) / len(X_e)

    def _frame_sums(self):
        """Sums over the board poses, once: ``tbar``, the frames' ``T_f = [[t_f - tbar]_x | I]``
        (F, 3, 6) and, with ``E_f = diag(1 / de_f)`` the scaling of :meth:`covariance`,
        ``Y0 = sum E_f B_f`` (6, n_r), ``Y1 = sum T_f E_f B_f`` (3, n_r), ``Z0 = sum E_f V_f^-1 E_f``
        (6, 6), ``Z1 = sum T_f E_f V_f^-1 E_f`` (3, 6), ``Z2 = sum T_f E_f V_f^-1 E_f T_f^T`` (3, 3)."""
        if getattr(self, "_sums", None) is None:
            t_f = self.rebuilt.state.t_f
            tbar = t_f.mean(0)
            T = np.zeros((len(t_f), 3, 6))
            T[:, :, :3] = _skew(t_f - tbar)
            T[:, :, 3:] = np.eye(3)
            e = 1.0 / self.de
            EB = self.B * e[:, :, None]
            EVE = self.Vinv * e[:, :, None] * e[:, None, :]
            TEVE = T @ EVE
            self._sums = (tbar, T, EB.sum(0), np.einsum("fak,fkr->ar", T, EB), EVE.sum(0), TEVE.sum(0),
                          np.einsum("fak,fbk->ab", TEVE, T))
        return self._sums

    def gradient(self, pixels, distance=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``G`` of the module docstring for pixels (N, 2): ``(G_r (N, 2, n_r), G_e (N, F, 2, 6), valid (N,))``.

        Columns follow the problem's layout: ``G_r`` over the reduced parameters (intrinsics of
        every camera, free camera poses, refined board points), ``G_e`` over each board pose's
        (rotation increment, translation); all increments are the solver's (left rotation
        increments, :meth:`~planecal.solvers.bundle.BundleProblem.retract`).
        """
        q, _ = _pixels(pixels)
        G_r, M, cn, w, valid = self._parts(q, _distance(distance))
        n_e = self.rebuilt.problem.n_e
        G_e = np.zeros((len(q), n_e, 2, 6))
        if n_e:
            # p_r+ = mean_f (exp(w_f) R_f p_f + t_f + tau_f), R_f p_f = p_r - w t_f = c_n - w (t_f - tbar)
            _, T = self._frame_sums()[:2]
            G_e[:] = np.einsum("nik,nfkl->nfil", M, _frame_block(cn)[:, None] + w * T[None]) / n_e
        return G_r, G_e, valid

    def covariance(self, pixels, distance=None) -> np.ndarray:
        """(..., 2, 2) covariance of the projection (pixels^2); NaN where a pixel cannot be unprojected."""
        q, lead = _pixels(pixels)
        d = _distance(distance)
        out = np.full((len(q), 2, 2), np.nan)
        s2 = self.rebuilt.sigma0 ** 2
        n_e = self.rebuilt.problem.n_e
        with blas_threads():
            if n_e:
                _, _, Y0, Y1, Z0, Z1, Z2 = self._frame_sums()
            for k in range(0, len(q), _CHUNK):
                G_r, M, cn, w, valid = self._parts(q[k : k + _CHUNK], d)
                Gr = G_r / self.dr
                GeX = None
                if n_e:
                    # G_e[n, f] = M_n (P_n + w T_f) / F (see _parts): the sums over the frames are those of
                    # _frame_sums, so the cost does not grow with pixels x frames
                    P = _frame_block(cn)
                    A = Gr - M @ (P @ Y0 + w * Y1) / n_e
                    PZ1 = P @ Z1.T
                    inner = P @ Z0 @ P.transpose(0, 2, 1) + w * (PZ1 + PZ1.transpose(0, 2, 1)) + w * w * Z2
                    V = M @ inner @ M.transpose(0, 2, 1) / n_e**2
                    if self.held is not None:
                        GeX = self._held_frames(M, cn, w)
                else:
                    A, V = Gr, 0.0
                cov = s2 * (np.einsum("nir,rs,njs->nij", A, self.Sinv, A, optimize=True) + V)
                if self.held is not None:
                    D = self._held_gradient(q[k : k + _CHUNK], distance, G_r, GeX)
                    cov = cov + np.einsum("nik,kl,njl->nij", D, self.held[3], D)
                out[k : k + _CHUNK] = np.where(valid[:, None, None], cov, np.nan)
        return out.reshape(lead + (2, 2))

    def covariance_apply(self, pixels, Y: np.ndarray, distance=None) -> np.ndarray:
        """``Sigma Y``: the joint (2N x 2N) covariance of the projections of all N ``pixels`` (their
        correlations included) times ``Y`` (N, 2, k), without forming ``Sigma``: returns (N, 2, k).

        ``Sigma = sigma0^2 G H^-1 G^T``; ``H^-1`` is applied through the Schur complement and ``G``
        through the frame sums of :meth:`covariance`, so the cost is linear in the number of pixels
        plus that of board poses.
        """
        q, _ = _pixels(pixels)
        Y = np.asarray(Y, dtype=np.float64)
        if Y.shape[:2] != (len(q), 2) or Y.ndim != 3:
            raise InputError(f"Y must have shape ({len(q)}, 2, k), got {Y.shape}")
        k = Y.shape[2]
        d = _distance(distance)
        wd = 0.0 if np.isinf(d) else 1.0
        n_r, n_e = len(self.dr), self.B.shape[0]
        z_r = np.zeros((n_r, k))
        a_e, b_e = np.zeros((6, k)), np.zeros((3, k))  # sum_n P_n^T M_n^T y_n, sum_n M_n^T y_n
        chunks = range(0, len(q), _CHUNK)
        with blas_threads():
            if n_e:
                T = self._frame_sums()[1]
                e = 1.0 / self.de  # (F, 6): the scaling E_f
            for s in chunks:  # z = G^T Y (scaled parameters); G_e through the frame sums (see covariance)
                G_r, M, cn, _, valid = self._parts(q[s : s + _CHUNK], d)
                y = np.where(valid[:, None, None], Y[s : s + _CHUNK], 0.0)
                z_r += np.einsum("nir,nik->rk", G_r / self.dr, y)
                if n_e:
                    u = M.transpose(0, 2, 1) @ y  # (N, 3, k)
                    a_e += (_frame_block(cn).transpose(0, 2, 1) @ u).sum(0)
                    b_e += u.sum(0)
            # z_e[f] = E_f (a + w T_f^T b) / F
            z_e = (e[:, :, None] * (a_e[None] + wd * np.einsum("fka,kj->faj", T, b_e)) / n_e if n_e
                   else np.zeros((0, 6, k)))
            # x = H^-1 z by the Schur complement: x_r = S^-1 (z_r - W V^-1 z_e), x_e = V^-1 z_e - V^-1 W^T x_r
            x_r = self.Sinv @ (z_r - np.einsum("far,fak->rk", self.B, z_e))
            x_e = np.einsum("fab,fbk->fak", self.Vinv, z_e) - np.einsum("far,rk->fak", self.B, x_r)
            if n_e:  # sum_f G_e[n, f] E_f x_e[f] = M_n (P_n s0 + w s1) / F
                Ex = e[:, :, None] * x_e
                s0, s1 = Ex.sum(0), np.einsum("fak,fkj->aj", T, Ex)
            out = np.zeros(Y.shape)
            s2 = self.rebuilt.sigma0 ** 2
            Ds, w = [], 0.0
            if self.held is not None:  # (the held intrinsics' term D Sigma_k D^T Y: D^T Y first, as G^T Y)
                for s in chunks:
                    G_r, M, cn, _, valid = self._parts(q[s : s + _CHUNK], d)
                    GeX = self._held_frames(M, cn, wd)
                    D = np.where(valid[:, None, None], self._held_gradient(q[s : s + _CHUNK], distance, G_r, GeX), 0.0)
                    Ds.append(D)
                    w = w + np.einsum("nik,nij->kj", D, Y[s : s + _CHUNK])
            for i, s in enumerate(chunks):  # G x
                G_r, M, cn, _, valid = self._parts(q[s : s + _CHUNK], d)
                o = np.einsum("nir,rk->nik", G_r / self.dr, x_r)
                if n_e:
                    o += M @ (_frame_block(cn) @ s0 + wd * s1) / n_e
                o = s2 * o
                if self.held is not None:
                    o = o + np.einsum("nik,kl,lj->nij", Ds[i], self.held[3], w)
                out[s : s + _CHUNK] = np.where(valid[:, None, None], o, np.nan)
        return out

    def stdev(self, pixels, distance=None) -> np.ndarray:
        """(...) standard deviation per pixel coordinate, ``sqrt(trace(Var q) / 2)`` (pixels)."""
        return rms_stdev(self.covariance(pixels, distance))


def projection_uncertainty(result: CalibrationResult | RigResult, pixels: ArrayLike, distance: float | None = None,
                           *, camera: str | None = None, covariance: bool = False) -> np.ndarray:
    """Standard deviation of the projection of the point seen at ``pixels`` at ``distance``.

    The mrcal way (docs/report.md, "Projection uncertainty"): the point is held fixed relative to
    the observed board frames while the calibration is perturbed, and the perturbation is
    propagated from the *full* joint covariance of the intrinsics and all poses.

    Parameters
    ----------
    result
        A :class:`~planecal.CalibrationResult` (methods ``bundle``, ``classic``) or a
        :class:`~planecal.RigResult` with a joint refinement; it must hold its observations
        (every result written by this planecal does).
    pixels
        (..., 2) pixels (centre of the top-left pixel = (0, 0)).
    distance
        Distance of the point from the camera centre, in board units (e.g. mm); None: at infinity.
    camera
        Camera of a rig (required for a rig).
    covariance
        Return the (..., 2, 2) covariance (pixels^2) instead of the standard deviation.

    Returns
    -------
    numpy.ndarray
        (...) ``sqrt(trace(Var q) / 2)`` in pixels (the standard deviation per coordinate; the
        expected length of the projection error is ``sqrt(2)`` times it), NaN where a pixel
        cannot be unprojected; or the covariances.

    Raises
    ------
    InputError
        Pixels not of shape (..., 2); a distance that is not a positive number (or None); ``camera``
        given for a single-camera result, or missing or unknown for a rig; a result without its
        observations, of another method, or without sigma0.
    ConvergenceError
        The result's normal equations are singular (its covariance is not defined).

    Examples
    --------
    >>> sigma = planecal.projection_uncertainty(result, [[640, 480], [20, 20]], 1000.0)  # doctest: +SKIP
    """
    covariance = check_bool(covariance, "covariance")
    pu = ProjectionUncertainty(result, camera)
    return pu.covariance(pixels, distance) if covariance else pu.stdev(pixels, distance)


@dataclass
class MonteCarloProjection:
    """Outcome of :func:`monte_carlo_projection`.

    Attributes
    ----------
    stdev
        (...) empirical ``sqrt(trace(Cov q+) / 2)`` over the trials (pixels).
    covariance
        (..., 2, 2) empirical covariance of ``q+``.
    predicted
        (...) the linearised :func:`projection_uncertainty` at the same pixels.
    trials
        Number of re-calibrations.
    sigma
        Noise added to every image coordinate (pixels).
    """

    stdev: np.ndarray
    covariance: np.ndarray
    predicted: np.ndarray
    trials: int
    sigma: float


def monte_carlo_projection(result, pixels, distance=None, *, camera: str | None = None, trials: int = 100,
                           sigma: float | None = None, seed: int = 0) -> MonteCarloProjection:
    """Projection uncertainty by re-calibration from re-noised observations (a parametric bootstrap).

    Every trial adds independent Gaussian noise ``sigma`` (default: the result's sigma0) to the
    image points the result predicts (its observations plus its residuals), solves the same bundle
    adjustment again from the saved solution, and moves the points seen at ``pixels`` through the
    re-solved calibration (:func:`reproject`). The spread of those projections is what
    :func:`projection_uncertainty` predicts to first order.
    """
    if not (isinstance(trials, int | np.integer) and trials >= 2):
        raise InputError(f"trials must be an integer of at least 2, got {trials!r}")
    sigma = None if sigma is None else check_real(sigma, "sigma", positive=True, unit="pixels")
    seed = check_int(seed, "seed", minimum=0)
    pu = ProjectionUncertainty(result, camera, held_intrinsics=False)  # (the trials hold them as the result did)
    rb = pu.rebuilt
    sig = rb.sigma0 if sigma is None else sigma
    q, lead = _pixels(pixels)
    mask = rb.problem.mask[..., None]
    fitted = np.where(mask, rb.problem.img + rb.residuals, 0.0)
    rng = np.random.default_rng(seed)
    samples = np.empty((trials, len(q), 2))
    with blas_threads():
        for k in range(trials):
            img = np.where(mask, fitted + rng.normal(0.0, sig, fitted.shape), 0.0)
            s0 = rb.state
            start = BundleState([p.copy() for p in s0.params], s0.R_c.copy(), s0.t_c.copy(), s0.R_f.copy(),
                                s0.t_f.copy(), s0.board.copy())
            sol = solve_bundle(rb.with_image_points(img), start, options=LMOptions(max_iterations=100))
            samples[k] = reproject(rb, sol.state, q, distance, camera=pu.camera)
    dev = samples - samples.mean(0)
    cov = np.einsum("tni,tnj->nij", dev, dev) / (trials - 1)
    pred = pu.stdev(q, distance) * (sig / rb.sigma0)
    return MonteCarloProjection(rms_stdev(cov).reshape(lead), cov.reshape(lead + (2, 2)), pred.reshape(lead),
                                int(trials), sig)
