"""Bundle adjustment of planar-target observations (Zhang Y-J 2003 §2.3, eq. 18; Ueshiba §3.4).

One problem structure covers the single camera, the rig and calibration from planes at known
positions:

* cameras ``c`` with intrinsics (any registered model; any parameter free, fixed or tied),
  and a pose ``cam_from_ref`` (fixed for the reference camera, or free);
* frames ``f`` (board poses) ``ref_from_board``, free (then eliminated by the Schur
  complement, one 6x6 block each) or known;
* board points ``X_j`` fixed, or weighted unknowns with a-priori sigma (rigorous mode,
  paper §3.2: pseudo-observations ``(X_j - X_j_design) sigma_img / sigma_XY``);
* views ``v`` = (camera, frame) with padded image points.

Observation equation (CV frame, image-space residual)::

    X_cam = R_c (R_f X_j + t_f) + t_c,    r = project(theta_c, X_cam) - m_vj

Rotations are updated by left increments ``R <- exp([d]_x) R`` (no gimbal lock; the angles of
any convention are computed for output only). All Jacobians are analytic. Cost per iteration
is linear in the number of frames.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .._errors import ConvergenceError, DegenerateGeometryError, InputError
from ..geometry.rotation import R_from_rotvec
from ..models.base import CameraModel
from ..optim.lm import LMOptions, LMResult, SchurSystem, levenberg_marquardt, schur_covariance
from ..optim.loss import Loss

__all__ = ["CameraBlock", "BundleState", "BundleProblem", "BundleSolution", "solve_bundle", "camera_block",
           "refine_board_points"]

#: Views per work chunk of the linearisation: small enough for the temporaries to stay in
#: cache, large enough to amortise the Python overhead (measured best at 64-128).
_CHUNK_VIEWS = 96
_POOL: ThreadPoolExecutor | None = None


def _n_threads() -> int:
    """Worker threads of the linearisation: ``PLANECAL_THREADS`` (default 1).

    Measured on 2 cores, threads did not pay off (the chunks' numpy calls are too short to
    release the GIL for long): 500 views 0.12 s single-threaded vs 0.14 s with 2 threads, and
    no gain on an 8-camera x 500-pose rig. The option stays for machines where they do.
    """
    try:
        return max(1, int(os.environ.get("PLANECAL_THREADS", "1")))
    except ValueError:
        return 1


def _parallel_map(fn, items: list) -> list:
    """``map`` over a small thread pool (numpy releases the GIL in its array loops)."""
    global _POOL
    if len(items) <= 1 or _n_threads() == 1:
        return [fn(t) for t in items]
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=_n_threads(), thread_name_prefix="planecal")
    return list(_POOL.map(fn, items))


@dataclass
class CameraBlock:
    """One camera's intrinsic parametrisation inside a bundle.

    Attributes
    ----------
    model
        The lens model.
    params
        Initial full parameter vector.
    free
        (n_params,) bool: parameters to estimate.
    ties
        ``(dst, src, ratio)`` triples: ``params[dst] = ratio * params[src]`` (e.g. a fixed
        aspect ratio ``fy = (fy0/fx0) fx``); ``dst`` must not be free, ``src`` must be.
    """

    model: CameraModel
    params: np.ndarray
    free: np.ndarray
    ties: list[tuple[int, int, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.params = np.asarray(self.params, dtype=np.float64).copy()
        self.free = np.asarray(self.free, dtype=bool).copy()
        self.free_idx = np.flatnonzero(self.free)
        for dst, src, _ in self.ties:
            if self.free[dst] or not self.free[src]:
                raise InputError("invalid parameter tie: destination must be fixed, source free")

    @property
    def n_free(self) -> int:
        return len(self.free_idx)

    def apply_ties(self, p: np.ndarray) -> np.ndarray:
        for dst, src, ratio in self.ties:
            p[dst] = ratio * p[src]
        return p

    def reduce_jacobian_t(self, JpT: np.ndarray) -> np.ndarray:
        """Like :meth:`reduce_jacobian` for parameter-major ``(n_params, ...)`` Jacobians."""
        J = JpT[self.free_idx]
        for dst, src, ratio in self.ties:
            k = int(np.searchsorted(self.free_idx, src))
            J[k] += ratio * JpT[dst]
        return J

    def reduce_jacobian(self, Jp: np.ndarray) -> np.ndarray:
        """Jacobian w.r.t. the free parameters (ties folded in): ``(..., n_params) -> (..., n_free)``."""
        J = Jp[..., self.free_idx]
        for dst, src, ratio in self.ties:
            k = int(np.searchsorted(self.free_idx, src))
            J[..., k] += ratio * Jp[..., dst]
        return J


def camera_block(
    lens: CameraModel,
    p0: np.ndarray,
    dist_terms,
    *,
    skew: bool,
    fix_aspect: bool,
    fix_principal_point: bool,
    fix=(),
    free_intrinsics: bool = True,
) -> CameraBlock:
    """Bundle parametrisation of one camera with the options of :func:`~planecal.solvers.single.calibrate`.

    ``fx fy cx cy`` free, ``skew`` if asked, the listed distortion terms, minus the principal
    point (``fix_principal_point``) and the names in ``fix``; ``fix_aspect`` ties ``fy`` to
    ``fx`` at the initial ratio. ``free_intrinsics=False``: everything fixed.
    """
    free = np.zeros(lens.n_params, dtype=bool)
    ties = []
    if free_intrinsics:
        free[[0, 1, 2, 3]] = True
        if skew:
            free[4] = True
        for n in dist_terms:
            free[lens.index(n)] = True
        if fix_principal_point:
            free[[2, 3]] = False
        for n in fix:
            free[lens.index(n)] = False
        if fix_aspect:
            free[1] = False
            ties.append((1, 0, p0[1] / p0[0]))
    return CameraBlock(lens, p0, free, ties)


@dataclass
class BundleState:
    """Current estimate: per-camera params, camera poses, frame poses, board points."""

    params: list[np.ndarray]
    R_c: np.ndarray  # (C, 3, 3) cam_from_ref
    t_c: np.ndarray  # (C, 3)
    R_f: np.ndarray  # (F, 3, 3) ref_from_board
    t_f: np.ndarray  # (F, 3)
    board: np.ndarray  # (M, 3)


class BundleProblem:
    """Least-squares problem of :mod:`planecal.solvers.bundle` in Schur form.

    Parameters
    ----------
    cameras
        One :class:`CameraBlock` per camera.
    view_camera, view_frame
        (V,) camera and frame index of every view.
    image_points, mask, object_points
        (V, P, 2) measured pixels, (V, P) validity, (V, P, 3) design board coordinates of
        each observation.
    point_index, board
        (V, P) index of each observation into ``board`` (M, 3), the design board points;
        required when the board is refined (``board_sigma``).
    camera_free
        (C,) bool: camera poses to estimate (the reference camera is normally fixed).
    frames_free
        Estimate the frame poses (eliminated blocks) or keep them known.
    board_sigma
        None (board fixed) or (3,) a-priori sigma of (X, Y, Z) in board units (rigorous mode).
    image_sigma
        A-priori sigma of image coordinates (pixels), used to weight the board priors.
    loss
        Robust loss on each point's residual norm (pixels).
    """

    def __init__(
        self,
        cameras: list[CameraBlock],
        view_camera: np.ndarray,
        view_frame: np.ndarray,
        image_points: np.ndarray,
        mask: np.ndarray,
        object_points: np.ndarray,
        *,
        point_index: np.ndarray | None = None,
        board: np.ndarray | None = None,
        camera_free: np.ndarray | None = None,
        frames_free: bool = True,
        board_sigma: np.ndarray | None = None,
        image_sigma: float = 1.0,
        loss: Loss | None = None,
    ) -> None:
        self.cameras = cameras
        C = len(cameras)
        self.vc = np.asarray(view_camera, dtype=np.int64)
        self.vf = np.asarray(view_frame, dtype=np.int64)
        self.img = np.asarray(image_points, dtype=np.float64)
        self.mask = np.asarray(mask, dtype=bool)
        self.obj = np.asarray(object_points, dtype=np.float64)
        if board_sigma is not None and (point_index is None or board is None):
            raise InputError("refining the board needs point_index and board")
        if point_index is not None:
            self.pidx = np.where(self.mask, np.asarray(point_index, dtype=np.int64), 0)
            self.board0 = np.asarray(board, dtype=np.float64)
        else:
            self.pidx = None
            self.board0 = np.zeros((0, 3))
        self.n_frames = int(self.vf.max()) + 1 if len(self.vf) else 0
        self.camera_free = np.zeros(C, dtype=bool) if camera_free is None else np.asarray(camera_free, bool)
        self.frames_free = frames_free
        self.board_free = board_sigma is not None
        self.loss = loss or Loss()
        if self.board_free:
            bs = np.broadcast_to(np.asarray(board_sigma, dtype=np.float64), (3,))
            if np.any(bs <= 0):
                raise InputError("board sigma must be positive (a weight of 0 leaves a 7-dof datum defect)")
            self.prior_w = image_sigma / bs  # sqrt weight per coordinate
        # reduced layout
        off = 0
        self.cam_cols: list[np.ndarray] = []
        for cb in cameras:
            cols = list(range(off, off + cb.n_free))
            off += cb.n_free
            self.cam_cols.append(np.array(cols, dtype=np.int64))
        self.ext_cols: list[np.ndarray | None] = []
        for c in range(C):
            if self.camera_free[c]:
                self.ext_cols.append(np.arange(off, off + 6))
                off += 6
            else:
                self.ext_cols.append(None)
        self.M = len(self.board0) if self.board_free else 0
        if self.board_free:
            self.board_off = off
            off += 3 * self.M
        self.n_r = off
        self.n_e = self.n_frames if frames_free else 0
        self.views_of_cam = [np.flatnonzero(self.vc == c) for c in range(C)]
        self.n_obs = int(self.mask.sum())
        n_prior = 3 * self.M if self.board_free else 0
        self.n_params = self.n_r + 6 * self.n_e
        self.redundancy = 2 * self.n_obs + n_prior - self.n_params
        # per-camera data in the solver's layout: points (Vc, 3, P), pixels (2, Vc, P)
        self._cam = []
        for c in range(C):
            vs = self.views_of_cam[c]
            m = self.mask[vs]
            d = {
                "vs": vs,
                "fv": self.vf[vs],
                "unique_frames": len(np.unique(self.vf[vs])) == len(vs),
                "full": bool(m.all()),
                "mask": m,
                "obj": np.ascontiguousarray(np.swapaxes(self.obj[vs], 1, 2)),
                "imgT": np.ascontiguousarray(np.moveaxis(self.img[vs], -1, 0)),
            }
            if self.board_free:
                import scipy.sparse  # only the rigorous mode needs it (start-up time)

                pid = self.pidx[vs]
                d["pid"] = pid
                rows = np.flatnonzero(m.reshape(-1))
                d["S"] = scipy.sparse.csr_matrix(
                    (np.ones(len(rows)), (rows, pid.reshape(-1)[rows])), shape=(m.size, self.M)
                )
            self._cam.append(d)

    def param_labels(self, camera_names: list[str]) -> list[str]:
        """A name for every reduced parameter (``fx``, ``right.k1``, ``right.tx``, ``board[3].Y``),
        in the column order of the normal equations; for messages about undetermined parameters."""
        single = len(self.cameras) == 1
        labels: list[str] = []
        for c, cb in enumerate(self.cameras):
            prefix = "" if single else f"{camera_names[c]}."
            labels += [prefix + cb.model.param_names[i] for i in cb.free_idx]
        for c, cols in enumerate(self.ext_cols):
            if cols is not None:
                labels += [f"{camera_names[c]}.{n}" for n in ("rx", "ry", "rz", "tx", "ty", "tz")]
        if self.board_free:
            labels += [f"board[{j}].{a}" for j in range(self.M) for a in "XYZ"]
        return labels

    # -------------------------------------------------------------- residuals
    def _points(self, s: BundleState, c: int, sl: slice = slice(None)):
        """Board points, R_f X, R_c Y and camera-frame points of camera c's views ``sl``.

        Returns X, B = R_f X, A = R_c (B + t_f) (each (Vk, 3, P)) and the camera-frame
        points XcT = A + t_c (3, Vk*P).
        """
        d = self._cam[c]
        if self.board_free:
            X = np.swapaxes(s.board[d["pid"][sl]], 1, 2)
        else:
            X = d["obj"][sl]
        fv = d["fv"][sl]
        B = np.matmul(s.R_f[fv], X)  # R_f X
        Y = B + s.t_f[fv][:, :, None]
        if self._is_identity(s, c):
            A = Y
            Xc = Y
        else:
            A = np.matmul(s.R_c[c], Y)  # R_c Y (the rotation Jacobian needs it without t_c)
            Xc = A + s.t_c[c][:, None]
        XcT = np.moveaxis(Xc, 1, 0).reshape(3, -1)
        return X, B, A, XcT

    def _is_identity(self, s: BundleState, c: int) -> bool:
        return (not self.camera_free[c]) and np.array_equal(s.R_c[c], np.eye(3)) and not s.t_c[c].any()

    def residuals(self, s: BundleState):
        """Image residuals ``project - measured`` (V, P, 2), zero on padding."""
        r = np.zeros_like(self.img)
        for c, cb in enumerate(self.cameras):
            d = self._cam[c]
            if not len(d["vs"]):
                continue
            _, _, _, XcT = self._points(s, c)
            uvT = cb.model.project_t(s.params[c], XcT).reshape(2, len(d["vs"]), -1)
            r[d["vs"]] = np.moveaxis(uvT - d["imgT"], 0, -1)
        return np.where(self.mask[..., None], r, 0.0)

    def _prior(self, s: BundleState):
        return (s.board - self.board0) * self.prior_w

    def cost(self, s: BundleState) -> float:
        total = 0.0
        for c, cb in enumerate(self.cameras):
            d = self._cam[c]
            if not len(d["vs"]):
                continue
            _, _, _, XcT = self._points(s, c)
            rT = cb.model.project_t(s.params[c], XcT).reshape(2, len(d["vs"]), -1) - d["imgT"]
            sq = rT[0] * rT[0] + rT[1] * rT[1]
            if not d["full"]:
                sq = np.where(d["mask"], sq, 0.0)
            if self.loss.kind == "linear":
                total += 0.5 * float(np.sum(sq))
            else:
                sc2 = self.loss.scale**2
                total += 0.5 * sc2 * float(np.sum(self.loss.rho(sq / sc2) * d["mask"]))
        if not np.isfinite(total):
            return np.inf
        if self.board_free:
            pr = self._prior(s)
            total += 0.5 * float(np.sum(pr * pr))
        return total

    # -------------------------------------------------------------- linearisation
    def _chunks(self, c: int) -> list[slice]:
        n = len(self._cam[c]["vs"])
        if self.board_free or n <= _CHUNK_VIEWS:
            return [slice(0, n)]
        k = -(-n // _CHUNK_VIEWS)
        step = -(-n // k)
        return [slice(i, min(i + step, n)) for i in range(0, n, step)]

    def _linearize_chunk(self, s: BundleState, c: int, sl: slice) -> dict:
        """Weighted Jacobian rows of camera c's views ``sl`` and their Gram blocks."""
        cb = self.cameras[c]
        d = self._cam[c]
        fv = d["fv"][sl]
        Vc = len(fv)
        P = self.img.shape[1]
        X, B, A, XcT = self._points(s, c, sl)
        uvT, JpT, JXT = cb.model.project_t(s.params[c], XcT, jacobians=True)
        rT = uvT.reshape(2, Vc, P) - d["imgT"][:, sl]
        m = d["mask"][sl]
        sq = rT[0] * rT[0] + rT[1] * rT[1]
        wgt = None
        full = d["full"]
        if not full:
            sq = np.where(m, sq, 0.0)
            rT = np.where(m, rT, 0.0)
            wgt = m.astype(np.float64)
        if self.loss.kind == "linear":
            cost = 0.5 * float(np.sum(sq))
        else:
            sc2 = self.loss.scale**2
            z = sq / sc2
            cost = 0.5 * sc2 * float(np.sum(self.loss.rho(z) * m))
            wgt = self.loss.weight(z) * m
        if wgt is not None:
            sw = np.sqrt(wgt)
            rT = rT * sw
        JpT = JpT.reshape(-1, 2, Vc, P)
        JXT = JXT.reshape(3, 2, Vc, P)
        nz = cb.n_free
        ext = self.ext_cols[c] is not None
        ncc = nz + (6 if ext else 0)
        n_all = ncc + (6 if self.frames_free else 0)
        J = np.empty((Vc, n_all, 2, P))
        J[:, :nz] = np.moveaxis(cb.reduce_jacobian_t(JpT), 2, 0)
        k = nz
        if ext:
            # d Xc / d rot_c = -[A]_x: a row rho of JX gives (A x rho)
            Ai = [A[:, i][None] for i in range(3)]
            J[:, k + 0] = np.moveaxis(Ai[1] * JXT[2] - Ai[2] * JXT[1], 1, 0)
            J[:, k + 1] = np.moveaxis(Ai[2] * JXT[0] - Ai[0] * JXT[2], 1, 0)
            J[:, k + 2] = np.moveaxis(Ai[0] * JXT[1] - Ai[1] * JXT[0], 1, 0)
            J[:, k + 3 : k + 6] = np.moveaxis(JXT, 2, 0)
            k += 6
        if self._is_identity(s, c):
            JXR = JXT
        else:
            Rc = s.R_c[c]
            JXR = np.stack([sum(JXT[j] * Rc[j, kk] for j in range(3)) for kk in range(3)])
        if self.frames_free:
            # d Xc / d rot_f = R_c (-[B]_x), d Xc / d t_f = R_c
            Bi = [B[:, i][None] for i in range(3)]
            J[:, k + 0] = np.moveaxis(Bi[1] * JXR[2] - Bi[2] * JXR[1], 1, 0)
            J[:, k + 1] = np.moveaxis(Bi[2] * JXR[0] - Bi[0] * JXR[2], 1, 0)
            J[:, k + 2] = np.moveaxis(Bi[0] * JXR[1] - Bi[1] * JXR[0], 1, 0)
            J[:, k + 3 : k + 6] = np.moveaxis(JXR, 2, 0)
        if wgt is not None:
            J *= sw[:, None, None, :]
        if not full:  # (a padding point may lie where the model is not finite: 0 * NaN would poison the sums)
            np.copyto(J, 0.0, where=~m[:, None, None, :])
        Jf = J.reshape(Vc, n_all, 2 * P)
        rv = np.moveaxis(rT, 1, 0).reshape(Vc, 2 * P, 1)
        out = {
            "G": np.matmul(Jf, np.swapaxes(Jf, 1, 2)),
            "gv": np.matmul(Jf, rv)[..., 0],
            "cost": cost,
            "ncc": ncc,
            "fv": fv,
        }
        if self.board_free:
            out.update(J=J, rT=rT, JXR=JXR, wgt=wgt)
        return out

    def linearize(self, s: BundleState) -> SchurSystem:
        nr, ne = self.n_r, self.n_e
        H_rr = np.zeros((nr, nr))
        H_re = np.zeros((nr, ne, 6))
        H_ee = np.zeros((ne, 6, 6))
        g_r = np.zeros(nr)
        g_e = np.zeros((ne, 6))
        cost = 0.0
        if self.board_free:
            HXX = np.zeros((self.M, 3, 3))
            gX = np.zeros((self.M, 3))
        tasks = [(c, sl) for c in range(len(self.cameras)) if len(self._cam[c]["vs"]) for sl in self._chunks(c)]
        results = _parallel_map(lambda t: self._linearize_chunk(s, *t), tasks)
        for (c, _sl), res in zip(tasks, results):
            d = self._cam[c]
            G, gv, ncc, fv = res["G"], res["gv"], res["ncc"], res["fv"]
            cost += res["cost"]
            ext = self.ext_cols[c] is not None
            cc = np.concatenate([self.cam_cols[c]] + ([self.ext_cols[c]] if ext else []))
            if ncc:
                H_rr[np.ix_(cc, cc)] += G[:, :ncc, :ncc].sum(0)
                g_r[cc] += gv[:, :ncc].sum(0)
            if self.frames_free:
                if d["unique_frames"]:
                    H_ee[fv] += G[:, ncc:, ncc:]
                    g_e[fv] += gv[:, ncc:]
                else:
                    np.add.at(H_ee, fv, G[:, ncc:, ncc:])
                    np.add.at(g_e, fv, gv[:, ncc:])
                if ncc:
                    H_re[cc[:, None], fv[None, :], :] += np.transpose(G[:, :ncc, ncc:], (1, 0, 2))
            if self.board_free:
                self._board_terms(s, c, d, res["J"], res["rT"], res["JXR"], ncc, H_rr, H_re, HXX, gX, res["wgt"])
        if self.board_free:
            pr = self._prior(s)
            cost += 0.5 * float(np.sum(pr * pr))
            HXX[:, [0, 1, 2], [0, 1, 2]] += self.prior_w**2
            gX += pr * self.prior_w
            bo = self.board_off
            idx = bo + 3 * np.arange(self.M)[:, None, None] + np.arange(3)[None, :, None]
            idy = bo + 3 * np.arange(self.M)[:, None, None] + np.arange(3)[None, None, :]
            H_rr[idx, idy] += HXX
            g_r[bo:] += gX.reshape(-1)
        system = SchurSystem(H_rr, H_re, H_ee, g_r, g_e, float(cost))
        # per view the Gram block and gradient, kept (not copied) for the check of the residuals'
        # independence across views (planecal.solvers.view_scatter)
        system.view_terms = [(c, sl, r["ncc"], r["G"], r["gv"]) for (c, sl), r in zip(tasks, results)]
        return system

    def _board_terms(self, s, c, d, J, rT, JXR, ncc, H_rr, H_re, HXX, gX, wgt):
        """Normal-equation terms of the board points seen by camera c (rigorous mode)."""
        Vc, n_all, _, P = J.shape
        fv = d["fv"]
        Rf = s.R_f[fv]  # (Vc, 3, 3)
        # d r / d X_j = JXR R_f: JB[k] (2, Vc, P)
        JB = np.stack([sum(JXR[j] * Rf[:, j, kk][None, :, None] for j in range(3)) for kk in range(3)])
        if wgt is not None:
            JB = JB * np.sqrt(wgt)
        S = d["S"]
        pidf = d["pid"].reshape(-1)
        for a in range(3):
            gX[:, a] += np.bincount(pidf, weights=(JB[a] * rT).sum(0).reshape(-1), minlength=self.M)
            for b in range(a, 3):
                v = np.bincount(pidf, weights=(JB[a] * JB[b]).sum(0).reshape(-1), minlength=self.M)
                HXX[:, a, b] += v
                if b != a:
                    HXX[:, b, a] += v
        bo = self.board_off
        Jm = np.moveaxis(J, 1, 0)  # (n_all, Vc, 2, P)
        JBv = np.moveaxis(JB, 1, 2)  # (3, Vc, 2, P)
        if ncc:
            cc = np.concatenate([self.cam_cols[c]] + ([self.ext_cols[c]] if self.ext_cols[c] is not None else []))
            for b in range(3):
                Q = (Jm[:ncc] * JBv[b][None]).sum(2).reshape(ncc, -1)  # (ncc, Vc*P)
                blk = np.asarray((S.T @ Q.T).T)  # (ncc, M)
                cols = bo + 3 * np.arange(self.M) + b
                H_rr[np.ix_(cc, cols)] += blk
                H_rr[np.ix_(cols, cc)] += blk.T
        if self.frames_free:
            Jfr = Jm[ncc:]  # (6, Vc, 2, P)
            vals = np.einsum("avip,bvip->vpab", JBv, Jfr)  # (Vc, P, 3, 6)
            rows = bo + 3 * d["pid"][..., None] + np.arange(3)  # (Vc, P, 3)
            fidx = np.broadcast_to(fv[:, None, None], rows.shape)
            ok = np.broadcast_to(d["mask"][..., None], rows.shape)
            np.add.at(H_re, (rows[ok], fidx[ok]), vals[ok])

    # -------------------------------------------------------------- update
    def retract(self, s: BundleState, d_r: np.ndarray, d_e: np.ndarray) -> BundleState:
        params = []
        for c, cb in enumerate(self.cameras):
            p = s.params[c].copy()
            p[cb.free_idx] += d_r[self.cam_cols[c]]
            params.append(cb.apply_ties(p))
        R_c, t_c = s.R_c.copy(), s.t_c.copy()
        for c in range(len(self.cameras)):
            cols = self.ext_cols[c]
            if cols is not None:
                d = d_r[cols]
                R_c[c] = R_from_rotvec(d[:3]) @ R_c[c]
                t_c[c] = t_c[c] + d[3:]
        R_f, t_f = s.R_f, s.t_f
        if self.frames_free and self.n_e:
            R_f = R_from_rotvec(d_e[:, :3]) @ s.R_f
            t_f = s.t_f + d_e[:, 3:]
        board = s.board
        if self.board_free:
            board = s.board + d_r[self.board_off :].reshape(-1, 3)
        return BundleState(params, R_c, t_c, R_f, t_f, board)


@dataclass
class BundleSolution:
    """Outcome of :func:`solve_bundle`.

    Attributes
    ----------
    state
        Final estimate.
    lm
        Optimiser record (iterations, stop reason, cost history).
    residuals
        (V, P, 2) final image residuals (pixels; project - measured).
    sigma0
        A-posteriori standard deviation of unit weight (pixels for unit image weight).
    cov_r
        Covariance of the reduced parameters, scaled by sigma0^2.
    cov_frames
        (F, 6, 6) covariance of each frame's (rotation increment, translation), scaled.
    rank_ok
        False if the normal equations are singular at the solution.
    null_vector
        Reduced-parameter direction that is not determined (if singular).
    problem
        The problem (layout for interpreting ``cov_r``).
    """

    state: BundleState
    lm: LMResult
    residuals: np.ndarray
    sigma0: float
    cov_r: np.ndarray
    cov_frames: np.ndarray | None
    rank_ok: bool
    null_vector: np.ndarray | None
    problem: BundleProblem

    def camera_std(self, c: int) -> np.ndarray:
        """Standard deviations of camera ``c``'s full parameter vector (0 for fixed ones)."""
        cb = self.problem.cameras[c]
        std = np.zeros(cb.model.n_params)
        cols = self.problem.cam_cols[c]
        std[cb.free_idx] = np.sqrt(np.maximum(np.diag(self.cov_r)[cols], 0.0))
        for dst, src, ratio in cb.ties:
            std[dst] = abs(ratio) * std[src]
        return std

    def camera_cov(self, c: int) -> np.ndarray:
        """Covariance of camera ``c``'s free parameters (order of ``free_idx``)."""
        cols = self.problem.cam_cols[c]
        return self.cov_r[np.ix_(cols, cols)]

    def extrinsic_cov(self, c: int) -> np.ndarray | None:
        cols = self.problem.ext_cols[c]
        return None if cols is None else self.cov_r[np.ix_(cols, cols)]

    def board_std(self) -> np.ndarray | None:
        if not self.problem.board_free:
            return None
        bo = self.problem.board_off
        return np.sqrt(np.maximum(np.diag(self.cov_r)[bo:], 0.0)).reshape(-1, 3)


def refine_board_points(
    make_problem: Callable[..., BundleProblem],
    sol: BundleSolution,
    board: np.ndarray,
    point_index: np.ndarray,
    *,
    sigma: float,
    sigma_z: float | None,
    image_sigma: float | None,
    max_iterations: int,
    names: Sequence[str],
) -> tuple[BundleSolution, dict]:
    """The rigorous bundle (``refine_board``): the board points as weighted unknowns, from ``sol``.

    The board points are unknowns with a-priori standard deviations ``(sigma, sigma, sigma_z)``
    [board units] about ``board``, weighted against the image residuals of standard deviation
    ``image_sigma`` [px]; the start is ``sol``'s state with the board at ``board``.

    Parameters
    ----------
    make_problem
        ``make_problem(**board_kw)``: the problem of ``sol`` with the board arguments of
        :class:`BundleProblem` added (``point_index``, ``board``, ``board_sigma``, ``image_sigma``).
    sol
        The solution with the board fixed.
    board, point_index
        (M, 3) board points and (V, P) index of each observed point in them (-1 on padding), as
        :meth:`~planecal.observations.Observations.padded` gives them.
    sigma, sigma_z
        A-priori sigma of the board points in the board's plane and across it (default ``sigma``).
    image_sigma
        Image sigma [px]; at least 1e-6. Default: estimated with the board, by the fixed point
        ``image_sigma = sigma0(image_sigma)`` of the refined solution (docs/methods/planar_dlt_bundle.md
        §1.6), started at ``sol.sigma0`` and iterated at most :data:`IMAGE_SIGMA_ROUNDS` times, until
        it changes by less than :data:`IMAGE_SIGMA_RTOL`. (``sol.sigma0`` itself holds the board
        errors the refinement models: 0.71 px for a true 0.3 px at 0.5 mm board errors, which made
        the board points' standard deviations 1.6 times too small.)
    max_iterations, names
        Iteration limit; camera names for the parameter labels.

    Returns
    -------
    sol, record
        The solution (its convergence is the caller's to check) and ``{"board_sigma": [sx, sy,
        sz], "image_sigma": s}``, with ``"image_sigma_rounds"`` (the number of solves) when the
        image sigma was estimated.
    """
    sz = sigma if sigma_z is None else sigma_z
    isig = max(sol.sigma0 if image_sigma is None else image_sigma, 1e-6)
    st = sol.state
    st = BundleState(st.params, st.R_c, st.t_c, st.R_f, st.t_f, board.copy())
    rounds = 1 if image_sigma is not None else IMAGE_SIGMA_ROUNDS
    for k in range(rounds):
        problem = make_problem(point_index=point_index, board=board, board_sigma=np.array([sigma, sigma, sz]),
                               image_sigma=isig)
        out = solve_bundle(problem, st, options=LMOptions(max_iterations=max_iterations),
                           param_labels=problem.param_labels(list(names)))
        if image_sigma is not None:
            break
        new = max(out.sigma0, 1e-6)
        settled = abs(new - isig) <= IMAGE_SIGMA_RTOL * isig
        if settled or k == rounds - 1 or not np.isfinite(new):
            break
        isig, st = new, out.state  # (the next round starts at this solution: a few iterations)
    rec = {"board_sigma": [sigma, sigma, sz], "image_sigma": isig}
    if image_sigma is None:
        rec["image_sigma_rounds"] = k + 1
    return out, rec


#: At most this many solves estimate the image sigma of :func:`refine_board_points` (each changes the
#: error of the last by the board points' share of the redundancy, a few per cent: two or three suffice).
IMAGE_SIGMA_ROUNDS = 5
#: ... stopping when it changes by less than this fraction (the estimate's own relative standard error is
#: ``1/sqrt(2 r)`` for the redundancy ``r``: 1 % at ``r`` = 5000, more on smaller sets).
IMAGE_SIGMA_RTOL = 0.01


#: Relative rounding of a computed image point: a projection (rotation, distortion, intrinsics) of
#: a few tens of operations, each rounding by eps = 2.2e-16, lands within ~1e3 eps of its size.
#: Noise-free data reach it: an omni lens of 120 degrees stopped at RMS 1.2e-13 px of 640 x 480
#: images with "no step reduces the cost" (LMOptions.cost_floor).
PROJECTION_ROUNDING = 1e3 * float(np.finfo(np.float64).eps)


def residual_cost_floor(problem: BundleProblem) -> float:
    """The cost (0.5 sum of squared residuals, px^2) of residuals at the rounding level of the
    projections: :data:`PROJECTION_ROUNDING` times the largest image coordinate, per coordinate."""
    scale = float(np.max(np.abs(problem.img[problem.mask]), initial=1.0))
    return 0.5 * 2 * int(problem.n_obs) * (PROJECTION_ROUNDING * scale) ** 2


def solve_bundle(
    problem: BundleProblem,
    state: BundleState,
    *,
    options: LMOptions | None = None,
    raise_on_singular: bool = True,
    param_labels: list[str] | None = None,
) -> BundleSolution:
    """Run Levenberg-Marquardt on a :class:`BundleProblem` and compute covariances.

    Raises
    ------
    ConvergenceError
        If the normal equations are singular (some parameter is not determined by the
        data) and ``raise_on_singular``; the message names the undetermined parameters when
        ``param_labels`` (one per reduced column) is given.
    """
    if problem.redundancy <= 0:
        raise InputError(
            f"too few observations: {2 * problem.n_obs} coordinates for {problem.n_params} unknowns",
            hint='add views or points, or fix parameters (e.g. distortion="k1,k2")',
        )
    opt = options or LMOptions()
    opt.redundancy = problem.redundancy
    opt.cost_floor = residual_cost_floor(problem)
    lm = levenberg_marquardt(problem, state, opt)
    if raise_on_singular:
        _check_focal_lengths(lm.state, param_labels)
    if "not positive definite" in lm.stop_reason and raise_on_singular:
        raise ConvergenceError(
            "the bundle adjustment's normal equations are singular: " + _null_message(problem, lm, param_labels),
            hint="fix the undetermined parameters or add views with varied orientations",
        )
    res = problem.residuals(lm.state)
    sq = np.sum(res * res)
    if problem.board_free:
        pr = problem._prior(lm.state)
        sq += np.sum(pr * pr)
    sigma0 = float(np.sqrt(sq / problem.redundancy))
    cov_r, cov_e, rank_ok, null_vec = schur_covariance(lm.system)
    if not rank_ok and raise_on_singular:
        raise ConvergenceError(
            "the solution is not unique (singular normal equations): "
            + _describe_null(null_vec, param_labels, lm.system),
            hint="fix the undetermined parameters or add views with varied orientations",
        )
    s2 = sigma0**2
    return BundleSolution(
        lm.state, lm, res, sigma0, cov_r * s2, None if cov_e is None else cov_e * s2, rank_ok, null_vec, problem
    )


def _check_focal_lengths(state: BundleState, labels: list[str] | None) -> None:
    """A solution with a non-positive focal length is no camera: the views do not determine it.

    (Every model's parameters start with ``fx fy``, docs of :mod:`planecal.models.base`.)
    """
    for c, p in enumerate(state.params):
        if not (p[0] > 0 and p[1] > 0):
            who = "" if len(state.params) == 1 else f" of camera {c}"
            raise DegenerateGeometryError(
                f"the bundle adjustment reached a non-positive focal length{who} (fx = {p[0]:.4g}, fy = {p[1]:.4g}): "
                "the views do not determine the camera",
                hint="add views tilted 20-45 degrees in varied directions, or start from known intrinsics",
            )


def null_participation(null_vec: np.ndarray | None, system) -> np.ndarray | None:
    """How much each reduced parameter takes part in the undetermined direction ``null_vec``.

    ``null_vec`` is in the parameters' own units (:func:`~planecal.optim.lm.schur_covariance`), where
    a focal length in pixels outweighs a unitless term by its scale: 1 px of ``fx`` moves the image
    by about as much as 1e-3 of ``xi``, so the direction (fx, fy, xi, alpha) of a narrow lens read
    "not determined: fx, fy". Each component is weighted by its column norm of the Jacobian
    (``sqrt(diag(J^T J))``: the image motion per unit), and the result normalised to unit length;
    None without a null vector or with a system that is not finite.
    """
    if null_vec is None or system is None:
        return None
    d = np.sqrt(np.maximum(np.diag(system.H_rr), 0.0))
    if d.shape != np.shape(null_vec) or not np.all(np.isfinite(d)):
        return None
    w = np.asarray(null_vec) * d
    n = np.linalg.norm(w)
    return w / n if n > 0 and np.isfinite(n) else None


def _describe_null(null_vec, labels, system=None) -> str:
    if null_vec is None or labels is None or len(labels) != len(null_vec):
        return "some parameter combination is not determined by the data"
    w = null_participation(null_vec, system)
    w = np.asarray(null_vec) if w is None else w
    k = np.argsort(-np.abs(w))[:4]
    parts = [labels[i] for i in k if abs(w[i]) > 0.1]
    return "not determined: " + ", ".join(parts or [labels[k[0]]])


def _null_message(problem, lm, labels) -> str:
    try:
        _, _, _, null_vec = schur_covariance(lm.system, eliminated=False)
    except np.linalg.LinAlgError:
        null_vec = None
    return _describe_null(null_vec, labels, lm.system)
