"""Projection difference of two calibrations of the same camera (docs/report.md, "Comparing calibrations").

Given two calibrations A and B of one camera, a pixel ``q`` is unprojected by A to the direction
``u_A(q)``, rotated by the rotation ``R`` between the two camera frames and projected by B:
``d(q) = project_B(R u_A(q)) - q``. Each calibration's camera frame is only defined up to a small
motion that the intrinsics absorb (mrcal, "Model differencing"), so ``R`` is fitted: it minimises
the weighted sum of ``|d(q)|^2`` over a grid covering the image, the weight of each pixel being
``1 / (trace Var_A(q) + trace Var_B(q))`` when both results hold their observations (the pixels
where the calibrations are certain dominate the fit) and 1 otherwise. Only a rotation is fitted:
the difference is that of directions, i.e. of points at infinity, where a translation of the
camera has no effect.

Beside the measured difference, what the two uncertainties predict. Two independent calibrations
differ at the pixels of the grid by a random vector ``e`` of covariance ``Sigma_A + Sigma_B`` (the
joint covariances of the projections at infinity, correlations between pixels included,
:meth:`~planecal.report.uncertainty.ProjectionUncertainty.covariance_apply`). The rotation fit removes
part of it: to first order the fitted rotation is ``w = N^-1 J^T W e`` (``J`` the Jacobian of the
projections with respect to the rotation, ``W`` the weights, ``N = J^T W J``), and the difference
left is ``(I - J N^-1 J^T W) e``, whose covariance at each pixel is formed from ``Sigma_A + Sigma_B``
times the three columns ``W J``. The predicted difference is the square root of its trace: the
expected length of the difference if only the noise of the observations separated the two
calibrations. A difference well above it is not noise (a lens that changed, a model that does not
fit, a bad view).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._errors import InputError, PlanecalError
from ..geometry.rotation import R_from_rotvec, rotvec_from_R
from ..models.camera import Camera
from .uncertainty import ProjectionUncertainty

__all__ = ["ProjectionDiff", "projection_diff", "camera_of", "image_grid", "AGREE_PX"]

AGREE_PX = 1e-6
"""Cameras whose difference stays below this (px) at every grid point agree: what is left is the
round-off of the unprojection and projection (1e-13 px for a file and its exact export), which a map
would only magnify. Far below any calibration's uncertainty (0.01 px and more)."""


def image_grid(image_size: tuple[int, int], n: tuple[int, int] = (40, 30)) -> np.ndarray:
    """(ny, nx, 2) pixel centres of an ``nx x ny`` grid spanning the image (pixel-centre convention)."""
    W, H = image_size
    nx, ny = n
    u = np.linspace(0.0, W - 1.0, nx)
    v = np.linspace(0.0, H - 1.0, ny)
    return np.stack(np.meshgrid(u, v), -1)


def camera_of(result, name: str | None = None) -> Camera:
    """The :class:`~planecal.Camera` of a camera result, a rig camera or an intrinsics file."""
    if isinstance(result, Camera):
        return result
    if hasattr(result, "cameras") and hasattr(result, "cam_from_ref"):
        if name is None:
            raise InputError(f"the rig has several cameras ({', '.join(result.cameras)}): name one",
                             hint="write rig.json:NAME")
        if name not in result.cameras:
            raise InputError(f"no camera named {name!r} in the rig (cameras: {', '.join(result.cameras)})")
        return result.cameras[name].camera
    if hasattr(result, "camera") and isinstance(result.camera, Camera):
        if name is not None:
            raise InputError(f"camera {name!r}: a single-camera result has no camera names")
        return result.camera
    raise InputError(f"a {type(result).__name__} is not a camera calibration",
                     hint="compare camera results (planecal-camera), rig cameras (rig.json:NAME) or intrinsics files")


@dataclass
class ProjectionDiff:
    """Outcome of :func:`projection_diff` (pixels unless stated).

    Attributes
    ----------
    pixels
        (ny, nx, 2) grid of A's image.
    difference
        (ny, nx, 2) ``project_B(R u_A(q)) - q``; NaN where a pixel cannot be unprojected.
    magnitude
        (ny, nx) its length.
    predicted
        (ny, nx) ``sqrt(trace(Var_A + Var_B))`` at infinity, the expected length of the
        difference of two independent calibrations; None without the uncertainties.
    R
        (3, 3) the fitted rotation ``b_from_a`` between the camera frames.
    rotation_deg
        Its angle (degrees).
    weighted
        True if the fit was weighted by the uncertainties.
    covered
        (ny, nx) bool: the pixel lies inside the region both calibrations observed (the convex
        hull of each one's image points), or None without observations.
    notes
        Why something is missing (e.g. no uncertainty for a result without observations), and that the
        two calibrations share observations (then the prediction, that of independent ones, overstates).
    shared
        Number of observed image points the two calibrations share (the same detections, e.g. a
        calibration and one from a subset of its images, or one data set under two models); 0 when they
        share none or either holds no observations.
    centre_point
        What :meth:`centre` returns: the difference (and prediction) at the image centre
        ``((W - 1) / 2, (H - 1) / 2)``, evaluated there (not at a grid point) with the rotation the grid
        fitted; None only for objects built without it.
    """

    pixels: np.ndarray
    difference: np.ndarray
    magnitude: np.ndarray
    predicted: np.ndarray | None
    R: np.ndarray
    rotation_deg: float
    weighted: bool
    covered: np.ndarray | None
    notes: list[str]
    shared: int = 0
    centre_point: dict | None = None

    def stats(self, region: str = "all") -> dict[str, float]:
        """RMS, median and maximum of the difference (and of the prediction) over ``all`` the grid
        or over the ``covered`` region."""
        m = np.isfinite(self.magnitude)
        if region == "covered":
            if self.covered is None:
                return {}
            m &= self.covered
        out = {"n": int(m.sum())}
        if not m.any():
            return out
        d = self.magnitude[m]
        out.update(rms=float(np.sqrt(np.mean(d * d))), median=float(np.median(d)), max=float(d.max()))
        if self.predicted is not None:
            p = self.predicted[m]
            out.update(predicted_rms=float(np.sqrt(np.mean(p * p))), predicted_median=float(np.median(p)),
                       ratio=float(np.sqrt(np.mean(d * d) / np.mean(p * p))))
        return out

    @property
    def agree(self) -> bool:
        """True if the difference is below :data:`AGREE_PX` at every grid point A unprojects."""
        m = self.magnitude[np.isfinite(self.magnitude)]
        return bool(len(m)) and float(m.max()) < AGREE_PX

    def centre(self) -> dict[str, float]:
        """The difference (and prediction) at the image centre (``u``, ``v``: its pixel)."""
        if self.centre_point is not None:
            return dict(self.centre_point)
        ny, nx = self.magnitude.shape  # (an object built without it: the grid point nearest to the centre)
        j, i = ny // 2, nx // 2
        out = {"u": float(self.pixels[j, i, 0]), "v": float(self.pixels[j, i, 1]),
               "difference": float(self.magnitude[j, i])}
        if self.predicted is not None:
            out["predicted"] = float(self.predicted[j, i])
        return out


def _observed_points(result, camera) -> np.ndarray | None:
    """(N, 2) every image point the result's observations hold (of ``camera`` for a rig), or None."""
    obs = getattr(result, "observations", None)
    if obs is None:
        return None
    if hasattr(obs, "cameras"):
        obs = obs.cameras.get(camera)
        if obs is None:
            return None
    pts = [np.asarray(v.image_points, dtype=np.float64).reshape(-1, 2) for v in obs.views]
    return np.concatenate(pts) if pts else None


def _shared_points(pts_a: np.ndarray | None, pts_b: np.ndarray | None) -> int:
    """Number of image points both calibrations observed: the same detection gives the same coordinates to
    the last bit (a file's numbers are written at full precision), independent images never do."""
    if pts_a is None or pts_b is None or not len(pts_a) or not len(pts_b):
        return 0
    row = np.dtype((np.void, 16))
    ka = np.unique(np.ascontiguousarray(pts_a + 0.0).view(row).ravel())  # (+ 0.0: -0.0 and 0.0 alike)
    kb = np.unique(np.ascontiguousarray(pts_b + 0.0).view(row).ravel())
    return int(len(np.intersect1d(ka, kb, assume_unique=True)))


def _covered(result, camera, pixels) -> np.ndarray | None:
    """(ny, nx) bool: the pixel lies inside the convex hull of the result's image points (None without
    observations or for a degenerate hull). The hull's facets as half-planes: a Delaunay triangulation's
    point location took 2 s per result of 500 views."""
    pts = _observed_points(result, camera)
    if pts is None:
        return None
    from scipy.spatial import ConvexHull, QhullError

    try:
        eq = ConvexHull(pts).equations  # (K, 3): unit outward normal n and offset c, inside where n.q + c <= 0
    except (QhullError, ValueError):
        return None
    q = pixels.reshape(-1, 2)
    inside = (q @ eq[:, :2].T + eq[:, 2] <= 1e-9 * (1.0 + np.abs(q).max())).all(axis=1)
    return inside.reshape(pixels.shape[:-1])


def _uncertainty(result, camera, notes, label) -> ProjectionUncertainty | None:
    if isinstance(result, Camera):
        notes.append(f"{label} is an intrinsics file without a covariance: no predicted difference")
        return None
    try:
        return ProjectionUncertainty(result, camera)
    except PlanecalError as exc:
        notes.append(f"{label}: no projection uncertainty ({exc.message})")
        return None


def _rotation_jacobian(cam_b: Camera, X: np.ndarray) -> np.ndarray:
    """(N, 2, 3) derivative of ``project_B(exp([w]_x) X)`` with respect to ``w`` at 0."""
    _, _, JX = cam_b.project(X, jacobians=True)
    return np.cross(X[:, None, :], JX)  # each Jacobian row j: j (-[X]_x) = (X x j)^T


def _predicted(pa: ProjectionUncertainty, pb: ProjectionUncertainty, q, cov_nn, J, w) -> np.ndarray:
    """sqrt(trace) of the covariance of the difference left after the rotation fit (module docstring)."""
    WJ = w[:, None, None] * J  # (N, 2, 3)
    T = pa.covariance_apply(q, WJ) + pb.covariance_apply(q, WJ)  # Sigma W J
    T = np.where(np.isfinite(T), T, 0.0)
    Ninv = np.linalg.inv(np.einsum("nia,nib->ab", WJ, J))
    M = Ninv @ np.einsum("nia,nib->ab", WJ, T) @ Ninv  # N^-1 J^T W Sigma W J N^-1
    JN = J @ Ninv  # (N, 2, 3)
    cov = (cov_nn - np.einsum("nia,nja->nij", JN, T) - np.einsum("nia,nja->nij", T, JN)
           + np.einsum("nia,ab,njb->nij", J, M, J))
    return np.sqrt(np.maximum(np.trace(cov, axis1=-2, axis2=-1), 0.0))


def _fit_rotation(cam_b: Camera, u: np.ndarray, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Rotation minimising sum w |project_B(R u) - q|^2: Kabsch on B's rays, then Gauss-Newton."""
    rays_b, ok_b = cam_b.unproject(q)
    ub = rays_b / np.linalg.norm(rays_b, axis=-1, keepdims=True)
    ok = ok_b & np.isfinite(ub).all(-1)
    M = (w[ok, None] * ub[ok]).T @ u[ok]
    U, _, Vt = np.linalg.svd(M)
    R = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    for _ in range(20):
        X = u @ R.T
        qb, _, JX = cam_b.project(X, jacobians=True)
        r = qb - q
        good = np.isfinite(r).all(-1)
        if not good.any():
            break
        # d project(exp(w) X) / d w = JX (-[X]_x): rows (X x j) of each Jacobian row j
        J = np.cross(X[:, None, :], JX)[good]  # (n, 2, 3)
        ww = w[good][:, None, None]
        H = np.einsum("nia,nib->ab", J * ww, J)
        g = np.einsum("nia,ni->a", J * ww, r[good])
        step = -np.linalg.solve(H + 1e-12 * np.trace(H) * np.eye(3), g)
        R = R_from_rotvec(step) @ R
        if np.linalg.norm(step) < 1e-12:
            break
    return R


def projection_diff(a, b, *, camera_a: str | None = None, camera_b: str | None = None,
                    grid: tuple[int, int] = (40, 30)) -> ProjectionDiff:
    """The projection difference of two calibrations of one camera (module docstring).

    Parameters
    ----------
    a, b
        Camera results (:class:`~planecal.CalibrationResult`), rigs (with ``camera_a`` /
        ``camera_b``) or intrinsics (:class:`~planecal.Camera`); the same image size.
    camera_a, camera_b
        Camera names for rig results.
    grid
        ``(nx, ny)`` grid points across the image.

    Returns
    -------
    ProjectionDiff

    Raises
    ------
    InputError
        Different image sizes, a rig without a camera name, not a camera calibration.
    """
    cam_a, cam_b = camera_of(a, camera_a), camera_of(b, camera_b)
    if tuple(cam_a.image_size) != tuple(cam_b.image_size):
        raise InputError(f"the calibrations have different image sizes ({cam_a.image_size[0]} x {cam_a.image_size[1]} "
                         f"and {cam_b.image_size[0]} x {cam_b.image_size[1]} px): they are not of the same camera",
                         hint="compare two calibrations of one camera at one resolution")
    try:
        nx, ny = (int(g) for g in grid)
    except (TypeError, ValueError):
        raise InputError(f"grid must be (nx, ny), got {grid!r}") from None
    if nx < 2 or ny < 2:
        raise InputError(f"grid must have at least 2 x 2 points, got {nx} x {ny}")
    pix = image_grid(cam_a.image_size, (nx, ny))
    W, H = cam_a.image_size
    # the grid's pixels and, last, the image centre: it enters the fit with weight 0 (the rotation is the
    # grid's) and gets its own difference and prediction (an even grid has no point there: 2 x 2 is corners)
    q = np.vstack([pix.reshape(-1, 2), [[(W - 1) / 2.0, (H - 1) / 2.0]]])
    notes: list[str] = []
    pa = _uncertainty(a, camera_a, notes, "A")
    pb = _uncertainty(b, camera_b, notes, "B")
    rays, ok = cam_a.unproject(q)
    with np.errstate(invalid="ignore"):
        u = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    cov_nn = None
    if pa is not None and pb is not None:
        cov_nn = pa.covariance(q, None) + pb.covariance(q, None)
        tr = np.trace(cov_nn, axis1=-2, axis2=-1)
        w = np.where(np.isfinite(tr) & (tr > 0), 1.0 / np.where(tr > 0, tr, 1.0), 0.0)
    else:
        w = np.ones(len(q))
    w = np.where(ok & np.isfinite(u).all(-1), w, 0.0)
    use = w > 0  # (where the difference is evaluated; the centre's weight in the fit is then set to 0)
    w[-1] = 0.0
    if not w.any():
        raise InputError("no pixel of the grid can be unprojected by calibration A")
    uu = np.where(use[:, None], u, np.array([0.0, 0.0, 1.0]))
    R = _fit_rotation(cam_b, uu, q, w)
    X = uu @ R.T
    dq = cam_b.project(X) - q
    dq[~use] = np.nan
    predicted = None
    if cov_nn is not None:
        predicted = _predicted(pa, pb, q, np.where(np.isfinite(cov_nn), cov_nn, 0.0),
                               _rotation_jacobian(cam_b, X) * use[:, None, None], w)
        predicted[~use] = np.nan
    centre = {"u": float(q[-1, 0]), "v": float(q[-1, 1]), "difference": float(np.linalg.norm(dq[-1]))}
    if predicted is not None:
        centre["predicted"] = float(predicted[-1])
    dq, predicted = dq[:-1], None if predicted is None else predicted[:-1]
    cov_a, cov_b = _covered(a, camera_a, pix), _covered(b, camera_b, pix)
    covered = None if cov_a is None or cov_b is None else cov_a & cov_b
    shape = pix.shape[:-1]
    mag = np.linalg.norm(dq, axis=-1)
    agree = np.isfinite(mag).any() and np.nanmax(mag) < AGREE_PX
    pts_a, pts_b = _observed_points(a, camera_a), _observed_points(b, camera_b)
    shared = _shared_points(pts_a, pts_b)
    if shared and predicted is not None and not agree:
        na, nb = len(np.unique(pts_a, axis=0)), len(np.unique(pts_b, axis=0))
        notes.append(f"A and B share {shared} observed points ({shared / na:.0%} of A's, {shared / nb:.0%} of B's: "
                     "the same detections): they are not independent calibrations, so the predicted difference, "
                     "that of independent ones, overstates what the noise gives (the noise they share cancels); "
                     "a difference below it does not show that they agree within their noise. Calibrate A and B "
                     "from disjoint sets of images to test that")
    if agree:
        notes.append(f"the two cameras agree to {AGREE_PX:g} px at every grid point (max {np.nanmax(mag):.2g} px, "
                     "round-off): there is no difference to draw")
    return ProjectionDiff(
        pixels=pix,
        difference=dq.reshape(shape + (2,)),
        magnitude=mag.reshape(shape),
        predicted=None if predicted is None else predicted.reshape(shape),
        R=R,
        rotation_deg=float(np.degrees(np.linalg.norm(rotvec_from_R(R)))),
        weighted=cov_nn is not None,
        covered=covered,
        notes=notes,
        shared=shared,
        centre_point=centre,
    )
