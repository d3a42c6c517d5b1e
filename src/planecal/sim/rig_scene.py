"""Synthetic multi-camera rigs viewing a planar target (Ueshiba & Tomita 2003 §4; docs/experiments/ueshiba2003.md §1).

* :func:`ueshiba_scene`: the paper's simulation set-up as reconstructed in docs/experiments/ueshiba2003.md §1:
  ``n_cameras`` cameras on a straight line at ``spacing`` mm, all looking at the fixation point
  ``F`` at ``distance`` mm; common intrinsics ``k = 900, u0 = v0 = 255, a = 1.3888,
  s = 0.001212`` (``K = [[a k, s k, u0], [0, k, v0], [0, 0, 1]]``); a 10 x 14 grid at 18 mm; plane
  1 at ``F - d z`` rotated by ``theta`` about the rig y axis, plane 2 at ``F`` fronto-parallel,
  plane 3 at ``F + d z`` rotated by ``theta`` about the rig x axis. Camera 1 (the leftmost) is
  the world frame.
* :func:`random_rig_scene`: cameras with distinct intrinsics on an arc around a common working
  volume and boards at random poses, with full or partial (connected) visibility.
* :func:`synthesize`: noisy :class:`~planecal.observations.RigObservations` of a scene.
* :func:`rig_crlb`: Cramér-Rao bound ``sigma^2 (J^T J)^-1`` at the truth, computed with the
  same :class:`~planecal.solvers.bundle.BundleProblem` the joint refinement uses.

Frames: rig frame = camera 0 (``cam_from_ref[0] = I``); boards ``ref_from_board`` with the
board points on ``Z = 0``; pixels with the centre of the top-left pixel at (0, 0). Grids and
camera poses come from :func:`~planecal.sim.scene.planar_grid` and
:func:`~planecal.sim.scene.look_at` (default ``up = -y``: image v grows with rig y).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .._errors import InputError
from ..geometry.pose import Pose
from ..geometry.rotation import R_from_rotvec, Rx, Ry, rotvec_from_R
from ..models.base import get_model
from ..models.camera import Camera
from ..observations import Observations, RigObservations, View
from ..optim.lm import schur_covariance
from ..solvers.bundle import BundleProblem, BundleState, CameraBlock
from ..solvers.rig import pose_covariance
from .scene import look_at, planar_grid

__all__ = [
    "RigScene",
    "ueshiba_K",
    "ueshiba_scene",
    "random_rig_scene",
    "displaced_points",
    "synthesize",
    "RigCRLB",
    "rig_crlb",
    "paper_intrinsics",
    "pose_errors",
]


@dataclass
class RigScene:
    """Ground truth of a synthetic rig.

    Attributes
    ----------
    cameras
        Per camera intrinsics (:class:`~planecal.models.Camera`).
    names
        Camera names (camera 0 is the reference).
    cam_from_ref
        Per camera pose, ``X_cam = R X_ref + t`` (mm).
    frames
        Per board pose ``ref_from_board``.
    frame_names
        Names of the board poses (the view names of the observations).
    board
        (N, 3) board points (``Z = 0``, mm).
    visibility
        (C, F) bool: camera c sees frame f.
    """

    cameras: list[Camera]
    names: list[str]
    cam_from_ref: list[Pose]
    frames: list[Pose]
    frame_names: list[str]
    board: np.ndarray
    visibility: np.ndarray

    def project(self, c: int, f: int) -> np.ndarray:
        """Noise-free pixels (N, 2) of the board at frame f in camera c."""
        X = (self.cam_from_ref[c] @ self.frames[f]).apply(self.board)
        return self.cameras[c].project(X)

    def depths(self, c: int, f: int) -> np.ndarray:
        return (self.cam_from_ref[c] @ self.frames[f]).apply(self.board)[:, 2]


def ueshiba_K(k: float = 900.0, a: float = 1.3888, s: float = 0.001212, u0: float = 255.0, v0: float = 255.0):
    """Ueshiba's intrinsic matrix ``[[a k, s k, u0], [0, k, v0], [0, 0, 1]]`` (docs/conventions.md §2.1)."""
    return np.array([[a * k, s * k, u0], [0.0, k, v0], [0.0, 0.0, 1.0]])


def grid_board(cols: int, rows: int, pitch: float, *, centred: bool = True) -> np.ndarray:
    """Deprecated name of :func:`planecal.sim.scene.planar_grid` (``cols x rows`` points, x fastest)."""
    return planar_grid(cols, rows, pitch, centred=centred)


def _rebase(cam_from_rig: list[Pose], rig_from_board: list[Pose]):
    ref_from_rig = cam_from_rig[0]
    rig_from_ref = ref_from_rig.inverse()
    cams = [p @ rig_from_ref for p in cam_from_rig]
    cams[0] = Pose.identity()
    frames = [ref_from_rig @ f for f in rig_from_board]
    return cams, frames


def ueshiba_scene(
    *,
    d: float = 50.0,
    theta_deg: float = 15.0,
    n_cameras: int = 3,
    spacing: float = 50.0,
    distance: float = 500.0,
    n_planes: int = 3,
    k: float = 900.0,
    a: float = 1.3888,
    s: float = 0.001212,
    u0: float = 255.0,
    v0: float = 255.0,
    image_size: tuple[int, int] = (512, 512),
    cols: int = 10,
    rows: int = 14,
    pitch: float = 18.0,
    order: str = "left-to-right",
) -> RigScene:
    """The paper's simulation set-up (docs/experiments/ueshiba2003.md §1, our reconstruction of the missing Fig. 4).

    Parameters
    ----------
    d, theta_deg
        Plane separation along the viewing direction (mm) and plane tilt (degrees).
    n_cameras, spacing, distance
        Cameras on the rig x axis at ``spacing`` mm, centred on 0, all looking at
        ``F = (0, 0, distance)``.
    n_planes
        3 = the paper's configuration. Otherwise plane j sits at ``F + z_j`` with ``z_j``
        spread evenly over ``[-d, d]`` and is tilted by ``theta`` about the rig-xy axis at
        angle ``180 deg * j / n_planes`` (so J = 3 is not this rule: the paper's middle plane is
        fronto-parallel).
    k, a, s, u0, v0
        Intrinsics shared by all cameras.
    cols, rows, pitch
        Board grid (10 x 14 points at 18 mm; the 14-point direction vertical).
    order
        ``"left-to-right"``: camera 1 (the reference) is the leftmost; ``"centre-first"``: the
        middle camera is the reference.
    """
    if n_cameras < 1 or n_planes < 1:
        raise InputError("ueshiba_scene needs at least one camera and one plane")
    K = ueshiba_K(k, a, s, u0, v0)
    params = get_model("pinhole").default_params(K[0, 0], K[1, 1], K[0, 2], K[1, 2])
    params[4] = K[0, 1]
    F = np.array([0.0, 0.0, distance])
    xs = (np.arange(n_cameras) - (n_cameras - 1) / 2.0) * spacing
    if order == "centre-first":
        idx = np.argsort(np.abs(xs), kind="stable")
        xs = xs[idx]
    elif order != "left-to-right":
        raise InputError(f"unknown camera order {order!r}")
    cam_rig = [look_at([x, 0.0, 0.0], F) for x in xs]
    th = np.radians(theta_deg)
    planes = []
    if n_planes == 3:
        planes = [
            Pose(Ry(th), F - [0, 0, d]),
            Pose(np.eye(3), F),
            Pose(Rx(th), F + [0, 0, d]),
        ]
    else:
        zs = np.linspace(-d, d, n_planes) if n_planes > 1 else np.zeros(1)
        for j in range(n_planes):
            phi = np.pi * j / n_planes
            axis = np.array([np.cos(phi), np.sin(phi), 0.0])
            planes.append(Pose(R_from_rotvec(th * axis), F + [0, 0, zs[j]]))
    cams, frames = _rebase(cam_rig, planes)
    return RigScene(
        cameras=[Camera("pinhole", params, image_size) for _ in range(n_cameras)],
        names=[f"cam{i + 1}" for i in range(n_cameras)],
        cam_from_ref=cams,
        frames=frames,
        frame_names=[f"{j + 1:03d}" for j in range(n_planes)],
        board=planar_grid(cols, rows, pitch),
        visibility=np.ones((n_cameras, n_planes), dtype=bool),
    )


def random_rig_scene(
    n_cameras: int,
    n_frames: int,
    rng: np.random.Generator,
    *,
    visibility: str = "full",
    model: str = "pinhole",
    image_size: tuple[int, int] = (640, 480),
    cols: int = 9,
    rows: int = 6,
    pitch: float = 30.0,
    radius: float = 150.0,
    distance: float = 800.0,
    max_tilt_deg: float = 40.0,
    skew: bool = True,
    see_fraction: float = 0.6,
) -> RigScene:
    """A rig of cameras with distinct intrinsics on an arc, boards at random poses.

    Parameters
    ----------
    visibility
        ``"full"`` (every camera sees every board) or ``"partial"`` (each camera sees a random
        ``see_fraction`` of the frames, every frame is seen by at least one camera, and the
        camera-frame graph is connected).
    model
        ``pinhole`` or ``opencv5`` (then small random distortion).
    radius, distance
        Cameras on an arc of this radius (mm) around the rig origin, looking at
        ``(0, 0, distance)``; boards around that point.
    """
    if visibility not in ("full", "partial"):
        raise InputError(f"unknown visibility {visibility!r}")
    lens = get_model(model)
    W, H = image_size
    cams = []
    for _ in range(n_cameras):
        f = rng.uniform(700, 1000)
        cx, cy = W / 2 + rng.uniform(-15, 15), H / 2 + rng.uniform(-15, 15)
        p = lens.default_params(f * rng.uniform(0.97, 1.03), f, cx, cy)
        if skew:
            p[4] = rng.uniform(-1.5, 1.5)
        if model == "opencv5":
            p[5:10] = [rng.uniform(-0.2, 0.0), rng.uniform(0.0, 0.1), rng.normal(0, 5e-4), rng.normal(0, 5e-4), 0.0]
        cams.append(Camera(model, p, image_size))
    F = np.array([0.0, 0.0, distance])
    ang = np.linspace(-0.5, 0.5, n_cameras) if n_cameras > 1 else np.zeros(1)
    cam_rig = []
    for i, a in enumerate(ang):
        C = np.array([radius * np.sin(a), rng.uniform(-30, 30) if i else 0.0, radius * (1 - np.cos(a))])
        target = F + rng.normal(0, 20, 3)
        pose = look_at(C, target)
        roll = R_from_rotvec(pose.R[2] * rng.uniform(-0.1, 0.1))
        cam_rig.append(Pose(roll @ pose.R, roll @ pose.t))
    board = planar_grid(cols, rows, pitch)
    frames = []
    tries = 0
    while len(frames) < n_frames:
        tries += 1
        if tries > 200 * n_frames:
            raise InputError("random_rig_scene: could not place the boards inside the images")
        axis = rng.normal(size=3)
        axis[2] = 0.2 * axis[2]
        axis /= np.linalg.norm(axis)
        R = R_from_rotvec(axis * np.radians(rng.uniform(10, max_tilt_deg)))
        pose = Pose(R, F + rng.uniform(-1, 1, 3) * [60, 40, 150])
        ok = []
        for c in range(n_cameras):
            X = (cam_rig[c] @ pose).apply(board)
            uv = cams[c].project(X) if np.all(X[:, 2] > 0) else np.full((len(board), 2), np.nan)
            ok.append(bool(np.all(np.isfinite(uv)) and np.all((uv > 5) & (uv < [W - 6, H - 6]))))
        if visibility == "full" and not all(ok):
            continue
        if visibility == "partial" and sum(ok) < min(2, n_cameras):
            continue
        frames.append((pose, ok))
    vis = np.array([ok for _, ok in frames]).T
    if visibility == "partial":
        vis = _partial_visibility(vis, rng, see_fraction)
    cams_ref, frames_ref = _rebase(cam_rig, [p for p, _ in frames])
    return RigScene(
        cameras=cams,
        names=[f"cam{i}" for i in range(n_cameras)],
        cam_from_ref=cams_ref,
        frames=frames_ref,
        frame_names=[f"{j:03d}" for j in range(n_frames)],
        board=board,
        visibility=vis,
    )


def _connected(vis: np.ndarray) -> bool:
    C, F = vis.shape
    seen_c = np.zeros(C, bool)
    seen_c[0] = True
    seen_f = np.zeros(F, bool)
    while True:
        nf = vis[seen_c].any(0) & ~seen_f
        seen_f |= nf
        nc = vis[:, seen_f].any(1) & ~seen_c
        seen_c |= nc
        if not nf.any() and not nc.any():
            break
    return bool(seen_c.all() and seen_f.all())


def _partial_visibility(possible: np.ndarray, rng, frac: float) -> np.ndarray:
    """Random connected sub-visibility (each frame kept by >= 1 camera, each camera >= 3 frames)."""
    C, F = possible.shape
    for _ in range(1000):
        vis = possible & (rng.random(possible.shape) < frac)
        # every frame seen by at least one camera (keep one possible camera)
        for f in np.flatnonzero(~vis.any(0)):
            vis[rng.choice(np.flatnonzero(possible[:, f])), f] = True
        if np.all(vis.sum(1) >= 3) and _connected(vis) and not vis.all():
            return vis
    raise InputError("could not draw a connected partial visibility; raise see_fraction or n_frames")


def synthesize(
    scene: RigScene,
    sigma: float,
    rng: np.random.Generator,
    *,
    outliers: float = 0.0,
    outlier_px: float = 20.0,
) -> RigObservations:
    """Rig observations of ``scene`` with Gaussian pixel noise ``sigma`` (px, per coordinate).

    Every board point is observed in every (camera, frame) of ``scene.visibility``, also where its
    image lies outside the camera's image (no clipping; docs/experiments/ueshiba2003.md §1).
    ``outliers``: fraction of points displaced by ``outlier_px`` in a random direction.
    """
    cams = {}
    for c, name in enumerate(scene.names):
        views = []
        for f, fname in enumerate(scene.frame_names):
            if not scene.visibility[c, f]:
                continue
            uv = scene.project(c, f)
            uv = uv + rng.normal(0.0, sigma, uv.shape) if sigma > 0 else uv
            if outliers > 0:
                bad = rng.random(len(uv)) < outliers
                dirs = rng.normal(size=(int(bad.sum()), 2))
                uv[bad] += outlier_px * dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
            views.append(View(fname, scene.board, uv))
        cams[name] = Observations(scene.cameras[c].image_size, views, units="mm")
    return RigObservations(cams)


@dataclass
class RigCRLB:
    """Cramér-Rao bound of a rig calibration at the truth (unbiased estimators, Gaussian noise).

    Attributes
    ----------
    sigma
        Pixel noise per coordinate.
    intrinsics
        Per camera: covariance (5, 5) of the paper's ``(k, a, s, u0, v0)``.
    intrinsics_std
        Per camera dict ``{k, a, s, u0, v0}`` -> standard deviation.
    centre_cov
        Per camera (3, 3) covariance of the camera centre in the reference frame (mm^2)
        (Ueshiba's ``t_i``); zero for the reference.
    rotation_cov
        Per camera (3, 3) covariance of the rotation error vector (left increment of
        ``cam_from_ref.R``, rad^2); the orientation error is its norm.
    cov_r
        Full reduced covariance (bundle layout).
    """

    sigma: float
    intrinsics: list[np.ndarray]
    intrinsics_std: list[dict]
    centre_cov: list[np.ndarray]
    rotation_cov: list[np.ndarray]
    cov_r: np.ndarray

    @property
    def center_cov(self) -> list[np.ndarray]:
        """Deprecated spelling of :attr:`centre_cov`."""
        warnings.warn("center_cov is deprecated; use centre_cov", DeprecationWarning, stacklevel=2)
        return self.centre_cov

    def position_rms(self, c: int) -> float:
        """RMS of ``||t_c - t_c_true||`` at the bound: ``sqrt(trace(cov))``."""
        return float(np.sqrt(np.trace(self.centre_cov[c])))

    def orientation_rms(self, c: int) -> float:
        return float(np.sqrt(np.trace(self.rotation_cov[c])))

    def norm_mean(self, cov: np.ndarray, n: int = 20000, seed: int = 7) -> float:
        """Expected ``||e||`` for ``e ~ N(0, cov)`` (Monte Carlo, fixed seed)."""
        if not np.any(cov):
            return 0.0
        L = np.linalg.cholesky(cov + 1e-300 * np.eye(len(cov)))
        e = np.random.default_rng(seed).normal(size=(n, len(cov))) @ L.T
        return float(np.mean(np.linalg.norm(e, axis=1)))


def paper_intrinsics(params) -> np.ndarray:
    """``(k, a, s, u0, v0)`` of Ueshiba's K from ``fx fy cx cy skew``."""
    fx, fy, cx, cy, sk = np.asarray(params, dtype=np.float64)[:5]
    return np.array([fy, fx / fy, sk / fy, cx, cy])


def _paper_jacobian(params) -> np.ndarray:
    fx, fy, _, _, sk = np.asarray(params, dtype=np.float64)[:5]
    J = np.zeros((5, 5))
    J[0, 1] = 1.0
    J[1, 0], J[1, 1] = 1.0 / fy, -fx / fy**2
    J[2, 4], J[2, 1] = 1.0 / fy, -sk / fy**2
    J[3, 2] = 1.0
    J[4, 3] = 1.0
    return J


def rig_crlb(scene: RigScene, sigma: float, *, skew: bool = True) -> RigCRLB:
    """Cramér-Rao bound ``sigma^2 (J^T J)^-1`` of the joint refinement at the true parameters.

    Uses the same :class:`BundleProblem` as :func:`planecal.solvers.rig.calibrate_rig`: all
    pinhole intrinsics free (skew free unless ``skew=False``), all non-reference camera poses
    free, all board poses free (eliminated), board fixed.
    """
    C = len(scene.cameras)
    blocks, params = [], []
    for cam in scene.cameras:
        free = np.zeros(cam.lens.n_params, dtype=bool)
        free[:4] = True
        free[4] = skew
        blocks.append(CameraBlock(cam.lens, cam.params, free))
        params.append(cam.params.copy())
    vc, vf = np.nonzero(scene.visibility)
    P = len(scene.board)
    img = np.stack([scene.project(c, f) for c, f in zip(vc, vf)])
    obj = np.broadcast_to(scene.board, (len(vc), P, 3)).copy()
    mask = np.ones((len(vc), P), dtype=bool)
    camera_free = np.ones(C, dtype=bool)
    camera_free[0] = False
    prob = BundleProblem(blocks, vc, vf, img, mask, obj, camera_free=camera_free)
    state = BundleState(
        params,
        np.stack([p.R for p in scene.cam_from_ref]),
        np.stack([p.t for p in scene.cam_from_ref]),
        np.stack([p.R for p in scene.frames]),
        np.stack([p.t for p in scene.frames]),
        np.zeros((0, 3)),
    )
    cov_r, _, rank_ok, _ = schur_covariance(prob.linearize(state), eliminated=False)
    if not rank_ok:
        raise InputError("rig_crlb: the Fisher information is singular for this scene")
    cov_r = cov_r * sigma**2
    intr, intr_std, ccov, rcov = [], [], [], []
    for c in range(C):
        cols = prob.cam_cols[c]
        full = np.zeros((5, 5))
        fi = blocks[c].free_idx
        sub = cov_r[np.ix_(cols, cols)]
        idx = [int(np.flatnonzero(fi == k)[0]) if k in fi else -1 for k in range(5)]
        for a_, ia in enumerate(idx):
            for b_, ib in enumerate(idx):
                if ia >= 0 and ib >= 0:
                    full[a_, b_] = sub[ia, ib]
        Jp = _paper_jacobian(params[c])
        cv = Jp @ full @ Jp.T
        intr.append(cv)
        intr_std.append(dict(zip(("k", "a", "s", "u0", "v0"), np.sqrt(np.maximum(np.diag(cv), 0)).tolist())))
        e = prob.ext_cols[c]
        if e is None:
            ccov.append(np.zeros((3, 3)))
            rcov.append(np.zeros((3, 3)))
            continue
        ce = cov_r[np.ix_(e, e)]
        ccov.append(pose_covariance(scene.cam_from_ref[c], ce).centre)
        rcov.append(ce[:3, :3])
    return RigCRLB(sigma, intr, intr_std, ccov, rcov, cov_r)


def pose_errors(est_cam_from_ref: list[Pose], scene: RigScene) -> tuple[np.ndarray, np.ndarray]:
    """Per camera position error ``||C - C_true||`` (mm) and orientation error (deg)."""
    pos, ang = [], []
    for est, tru in zip(est_cam_from_ref, scene.cam_from_ref):
        pos.append(np.linalg.norm(est.centre - tru.centre))
        ang.append(np.degrees(np.linalg.norm(rotvec_from_R(est.R @ tru.R.T))))
    return np.array(pos), np.array(ang)


def displaced_points(scene: RigScene, observations, threshold_px: float = 5.0) -> set[tuple[str, str, int]]:
    """``(camera, frame, point index)`` of every observed point farther than ``threshold_px`` from the
    scene's noise-free projection: the outliers :func:`synthesize` displaced (by ``outlier_px`` far
    above the noise), the truth an outlier rejection is scored against."""
    out = set()
    for c, n in enumerate(scene.names):
        for v in observations.cameras[n].views:
            d = np.linalg.norm(v.image_points - scene.project(c, scene.frame_names.index(v.name)), axis=1)
            out |= {(n, v.name, int(i)) for i in np.flatnonzero(d > threshold_px)}
    return out
