"""A ring of webcams around a hand-held ChArUco board (issue 10; docs/benchmarks.md "Ring rig").

The set-up people record with small boards: ``n_cameras`` 1280x720 webcams on a horizontal
ring of ``radius`` mm around the centre of a working volume, all looking at it; a 4x5-square
ChArUco board of 54 mm squares (its 3x4 = 12 inner corners, with ids; no images are rendered)
carried by hand through a cube of ``volume`` mm side. A ChArUco board is printed on one side,
so a camera sees it only from the front (the angle between the board normal and the direction
to the camera below ``max_view_angle_deg``); the corners outside the image and, in a fraction
``occlusion`` of the views, the corners on one side of a random line (the hand) are missing;
a view with fewer than ``min_points`` corners, or with nearly collinear ones, is not detected.
So each camera sees some 30-50 % of the frames (many of them partially), and the visibility
graph is a ring (neighbours share frames, opposite cameras hardly any).

The intrinsics "known beforehand" come from a separate simulated close-up calibration of every
camera (:func:`closeup_calibration`: the same board at 0.35-0.6 m, ``closeup_views`` views
spread over the image, calibrated by :func:`planecal.solvers.single.calibrate` with
``k1,k2,p1,p2``), so they carry the errors of a real one, and their covariance.

Frames: the rig frame is camera 0's; lengths in mm; pixels with the centre of the top-left
pixel at (0, 0). Every random draw comes from the generator passed in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._errors import InputError
from ..geometry.pose import Pose
from ..geometry.rotation import R_from_rotvec
from ..models.base import get_model
from ..models.camera import Camera
from ..observations import Observations, RigObservations, View
from ..solvers.results import CalibrationResult
from ..solvers.single import calibrate
from .rig_scene import RigScene, _rebase
from .scene import inside_image, look_at, planar_grid

__all__ = ["RingRig", "charuco_corners", "ring_scene", "ring_observations", "closeup_calibration", "ring_rig"]


@dataclass
class RingRig:
    """A simulated ring rig: truth, observations and the close-up calibrations.

    Attributes
    ----------
    scene
        Ground truth (:class:`~planecal.sim.rig_scene.RigScene`; ``visibility`` = the views
        detected).
    observations
        Noisy partial views (point ids = ChArUco corner ids), frames named ``"000"``, ...
    closeup
        Camera name -> the close-up calibration of that camera (its ``camera`` and
        ``covariance`` are the "known" intrinsics).
    sigma
        Pixel noise (px, per coordinate) of the rig views.
    """

    scene: RigScene
    observations: RigObservations
    closeup: dict[str, CalibrationResult]
    sigma: float


def charuco_corners(squares_x: int = 4, squares_y: int = 5, square: float = 54.0) -> np.ndarray:
    """Inner corners ``((squares_x-1)(squares_y-1), 3)`` of a ChArUco board, centred, ``Z = 0`` (mm);
    the row index is the corner id."""
    if squares_x < 2 or squares_y < 2:
        raise InputError(f"a ChArUco board needs at least 2x2 squares, got {squares_x}x{squares_y}")
    return planar_grid(squares_x - 1, squares_y - 1, square)


def webcam(rng: np.random.Generator, image_size: tuple[int, int] = (1280, 720)) -> Camera:
    """A 720p webcam lens: f ~ 900 px, the principal point near the centre, k1 in [-0.3, 0.1]."""
    W, H = image_size
    f = rng.uniform(860.0, 940.0)
    lens = get_model("opencv5")
    p = lens.default_params(f * rng.uniform(0.995, 1.005), f, W / 2 + rng.uniform(-20, 20),
                            H / 2 + rng.uniform(-15, 15))
    p[5:9] = [rng.uniform(-0.3, 0.1), rng.uniform(-0.05, 0.15), rng.normal(0, 5e-4), rng.normal(0, 5e-4)]
    return Camera("opencv5", p, image_size)


def ring_scene(
    rng: np.random.Generator,
    *,
    n_cameras: int = 4,
    n_frames: int = 100,
    image_size: tuple[int, int] = (1280, 720),
    radius: float = 1300.0,
    volume: float = 1000.0,
    squares: tuple[int, int] = (4, 5),
    square: float = 54.0,
    max_view_angle_deg: float = 85.0,
    min_points: int = 6,
) -> RigScene:
    """Truth of a ring rig: cameras, board poses and which camera could see which frame.

    Parameters
    ----------
    n_cameras, radius
        Cameras evenly spaced on a horizontal ring of this radius (mm) about the volume centre,
        each at a random height (+-100 mm) looking at the centre (+-50 mm).
    n_frames, volume
        Board poses, centres uniform in a cube of side ``volume`` (mm); the board faces a
        random horizontal direction (+-15 deg elevation), tilted up to 30 deg, any roll.
    squares, square
        The ChArUco board (squares along x and y, square side in mm).
    max_view_angle_deg, min_points
        A camera sees the board's face only below this angle between the board normal and the
        direction to the camera, and with at least ``min_points`` corners inside its image.

    Every frame is seen by at least one camera. ``visibility`` is the geometric one; the
    detected views (minus the hand's occlusions) are drawn by :func:`ring_observations`.
    """
    if n_cameras < 2:
        raise InputError(f"a ring rig needs at least 2 cameras, got {n_cameras}")
    board = charuco_corners(*squares, square)
    cams = [webcam(rng, image_size) for _ in range(n_cameras)]
    ang = 2 * np.pi * np.arange(n_cameras) / n_cameras
    centres = np.stack([radius * np.cos(ang), rng.uniform(-100, 100, n_cameras), radius * np.sin(ang)], 1)
    cam_world = [look_at(C, rng.uniform(-50, 50, 3)) for C in centres]
    frames, vis = [], []
    cos_max = np.cos(np.radians(max_view_angle_deg))
    while len(frames) < n_frames:
        X0 = rng.uniform(-0.5, 0.5, 3) * volume
        az = rng.uniform(0, 2 * np.pi)
        el = np.radians(rng.uniform(-15, 15))
        face = np.array([np.cos(az) * np.cos(el), np.sin(el), np.sin(az) * np.cos(el)])  # towards the viewers
        R = look_at(X0 + face, X0).R.T  # columns: board x, y, z = -face (a camera sees Z = 0 from -z)
        tilt = R_from_rotvec(rng.normal(size=3) * np.radians(12.0))
        roll = R_from_rotvec(-face * rng.uniform(-np.pi, np.pi))
        pose = Pose(tilt @ roll @ R, X0)
        normal = -pose.R[:, 2]
        ok = []
        for c in range(n_cameras):
            to_cam = centres[c] - X0
            facing = normal @ to_cam / np.linalg.norm(to_cam) > cos_max
            X = (cam_world[c] @ pose).apply(board)
            inside = inside_image(cams[c].project(X), image_size) if np.all(X[:, 2] > 100.0) else False
            ok.append(bool(facing and np.sum(inside) >= min_points))
        if any(ok):
            frames.append(pose)
            vis.append(ok)
    cams_ref, frames_ref = _rebase(cam_world, frames)
    return RigScene(cameras=cams, names=[f"cam{i}" for i in range(n_cameras)], cam_from_ref=cams_ref,
                    frames=frames_ref, frame_names=[f"{j:03d}" for j in range(n_frames)], board=board,
                    visibility=np.array(vis).T)


def _partial(uv: np.ndarray, board: np.ndarray, size, rng, occlusion: float) -> np.ndarray:
    """Mask of the detected corners: inside the image (2 px margin), minus a hand's half-plane."""
    W, H = size
    keep = inside_image(uv, (W - 4, H - 4)) & inside_image(uv - 2.0, (W - 4, H - 4))
    if rng.random() < occlusion:
        d = rng.normal(size=2)
        s = board[:, :2] @ d / np.linalg.norm(d)
        keep &= s < rng.uniform(s.min(), s.max())
    return keep


def _spread(points: np.ndarray) -> bool:
    """The corners span both board directions (not nearly collinear: a detector's pose check)."""
    xy = points[:, :2] - points[:, :2].mean(0)
    s = np.linalg.svd(xy, compute_uv=False)
    return bool(s[-1] > 0.25 * s[0])


def ring_observations(scene: RigScene, sigma: float, rng: np.random.Generator, *, occlusion: float = 0.3,
                      min_points: int = 6) -> RigObservations:
    """Detected partial views of a ring scene with Gaussian pixel noise ``sigma`` (px).

    Updates ``scene.visibility`` to the views kept (frames detected by no camera stay in the
    scene but are in no camera's observations).
    """
    cams = {}
    vis = np.zeros_like(scene.visibility)
    for c, name in enumerate(scene.names):
        views = []
        for f, fname in enumerate(scene.frame_names):
            if not scene.visibility[c, f]:
                continue
            uv = scene.project(c, f)
            keep = _partial(uv, scene.board, scene.cameras[c].image_size, rng, occlusion)
            if keep.sum() < min_points or not _spread(scene.board[keep]):
                continue
            ids = np.flatnonzero(keep)
            noisy = uv[ids] + rng.normal(0.0, sigma, (len(ids), 2))
            views.append(View(fname, scene.board[ids], noisy, ids))
            vis[c, f] = True
        cams[name] = Observations(scene.cameras[c].image_size, views, units="mm")
    scene.visibility = vis
    return RigObservations(cams)


def closeup_calibration(camera: Camera, board: np.ndarray, rng: np.random.Generator, *, n_views: int = 15,
                        sigma: float = 0.3, distance: tuple[float, float] = (350.0, 600.0),
                        tilt_deg: float = 40.0) -> CalibrationResult:
    """A separate calibration of ``camera`` from close-up views of the board (k1, k2, p1, p2).

    Each view: a random image point, the board centre on its line of sight at a random depth in
    ``distance`` (mm), tilted up to ``tilt_deg`` about a random axis, any roll; the corners
    outside the image are dropped (views with fewer than 8 kept are redrawn).
    """
    W, H = camera.image_size
    views = []
    attempts = 0
    while len(views) < n_views:
        attempts += 1
        if attempts > 1000 * n_views:
            raise InputError("closeup_calibration: could not place the board in the image")
        px = rng.uniform([0.1 * W, 0.1 * H], [0.9 * W, 0.9 * H])
        ray, _ = camera.unproject(px)
        X0 = ray / np.linalg.norm(ray) * rng.uniform(*distance)
        axis = rng.normal(size=3)
        axis[2] = 0.0
        R = R_from_rotvec(axis / np.linalg.norm(axis) * np.radians(rng.uniform(10.0, tilt_deg))) @ \
            R_from_rotvec([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        X = (Pose(R, X0)).apply(board)
        if np.any(X[:, 2] <= 50.0):
            continue
        uv = camera.project(X)
        keep = inside_image(uv, (W, H))
        if keep.sum() < 8:
            continue
        ids = np.flatnonzero(keep)
        views.append(View(f"{len(views):03d}", board[ids], uv[ids] + rng.normal(0.0, sigma, (len(ids), 2)), ids))
    obs = Observations(camera.image_size, views, units="mm")
    return calibrate(obs, distortion=["k1", "k2", "p1", "p2"])


def ring_rig(seed: int, *, sigma: float = 0.3, n_frames: int = 100, closeup_views: int = 15,
             closeup_sigma: float = 0.3, **scene_options: Any) -> RingRig:
    """A complete ring-rig experiment (truth, partial noisy views, close-up calibrations) from one seed.

    ``sigma`` and ``closeup_sigma`` are the pixel noise (px) of the rig's and of the close-up views;
    ``scene_options`` go to :func:`ring_scene` (``n_cameras``, ``image_size``, ``radius`` and ``volume`` in mm,
    ``squares``, ``square`` mm, ``max_view_angle_deg``, ``min_points``).
    """
    rng = np.random.default_rng(seed)
    scene = ring_scene(rng, n_frames=n_frames, **scene_options)
    obs = ring_observations(scene, sigma, rng)
    closeup = {n: closeup_calibration(scene.cameras[c], scene.board, rng, n_views=closeup_views, sigma=closeup_sigma)
               for c, n in enumerate(scene.names)}
    return RingRig(scene, obs, closeup, sigma)
