"""Weak calibration data: small boards, partial hand-held views, 720p webcam lenses (docs/weak_data.md).

The data people actually record with a webcam and a small printed ChArUco board: few corners
(12-35), views that show only part of the board, the board held by hand 0.8-1.5 m away and
tilted little, and a lens with noticeable radial distortion (k1 from -0.35 to +0.2). On such
data the closed-form starts of a calibration disagree and the cost has several minima
(docs/weak_data.md). :func:`weak_dataset` draws one data set from a seed, so the benchmark's
200 sets (``benchmarks/bench_weak_data.py``) and the tests' handful are reproducible.

Frames and units as in :mod:`planecal.sim.scene`: board points in mm in ``Z = 0``, poses
``cam_from_board``, pixels with the centre of the top-left pixel at (0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._errors import InputError
from .._util import check_int, check_real
from ..geometry.pose import Pose
from ..geometry.rotation import R_from_rotvec, Rz
from ..models.camera import Camera
from ..observations import Observations, View
from .scene import inside_fold, inside_image, planar_grid, project_board

__all__ = ["WeakDataset", "weak_camera", "weak_board", "weak_poses", "weak_dataset", "WEBCAM_SIZE",
           "BOARD_SHAPES"]

#: Image size of a 720p webcam (W, H).
WEBCAM_SIZE = (1280, 720)
#: Inner-corner grids of the small boards (nx, ny): 12 to 35 corners; (4, 3) is a 4 x 5-square
#: ChArUco.
BOARD_SHAPES = ((4, 3), (5, 3), (4, 4), (6, 3), (5, 4), (6, 4), (7, 4), (6, 5), (7, 5))
#: Fewest corners of a kept view (a ChArUco detector reports a board from about this many).
MIN_CORNERS = 6


def _spread(points: np.ndarray, keep: np.ndarray, pitch: float) -> bool:
    """At least :data:`MIN_CORNERS` kept corners, not all on one line: the smaller principal
    extent of their board coordinates is at least half a pitch (a corner row alone fits no
    homography; a detector's pose check refuses it as well)."""
    if keep.sum() < MIN_CORNERS:
        return False
    xy = points[keep, :2] - points[keep, :2].mean(0)
    return bool(np.linalg.eigvalsh(xy.T @ xy / len(xy))[0] >= (0.25 * pitch) ** 2)


@dataclass
class WeakDataset:
    """One weak data set with its truth.

    Attributes
    ----------
    camera
        True camera (``opencv5``: fx fy cx cy skew k1 k2 p1 p2 k3; pixels).
    observations
        The noisy, partial views (ids = board-point indices); the frames dropped for missed
        detections are in its ``skipped`` list (see :func:`weak_dataset`).
    poses
        True ``cam_from_board`` of every kept view.
    board
        (N, 3) board points (mm).
    sigma
        Pixel noise (standard deviation per coordinate, px).
    seed
        The seed it was drawn from.
    """

    camera: Camera
    observations: Observations
    poses: list[Pose]
    board: np.ndarray
    sigma: float
    seed: int


def weak_camera(rng: np.random.Generator, k1: float | None = None) -> Camera:
    """A 1280 x 720 webcam: fx 850-1000 px, fy/fx within 0.3 %, principal point within 40 px (u) and
    30 px (v) of the centre, k1 uniform in [-0.35, 0.2] (or ``k1``), k2 a fraction (0-0.5) of k1 of
    the opposite sign, tangential terms p1, p2 ~ N(0, 5e-4), k3 = 0."""
    W, H = WEBCAM_SIZE
    fx = rng.uniform(850.0, 1000.0)
    fy = fx * (1.0 + rng.uniform(-0.003, 0.003))
    cx = (W - 1) / 2.0 + rng.uniform(-40.0, 40.0)
    cy = (H - 1) / 2.0 + rng.uniform(-30.0, 30.0)
    k1 = rng.uniform(-0.35, 0.2) if k1 is None else float(k1)
    k2 = -k1 * rng.uniform(0.0, 0.5)
    p1, p2 = rng.normal(0.0, 5e-4, 2)
    return Camera("opencv5", np.array([fx, fy, cx, cy, 0.0, k1, k2, p1, p2, 0.0]), WEBCAM_SIZE)


def weak_board(rng: np.random.Generator, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Inner corners of a small board (one of :data:`BOARD_SHAPES`, or ``shape``) at a pitch of
    30-60 mm (54 mm for the 4 x 3 ChArUco); (N, 3) mm, centred."""
    nx, ny = BOARD_SHAPES[rng.integers(len(BOARD_SHAPES))] if shape is None else shape
    pitch = 54.0 if (nx, ny) == (4, 3) else rng.uniform(30.0, 60.0)
    return planar_grid(int(nx), int(ny), pitch)


def weak_poses(
    rng: np.random.Generator,
    n: int,
    camera: Camera,
    board: np.ndarray,
    *,
    distance: tuple[float, float] = (800.0, 1500.0),
    max_tilt_deg: float = 30.0,
    max_roll_deg: float = 25.0,
    max_attempts: int = 100000,
) -> list[Pose]:
    """Hand-held board poses: the board centre 0.8-1.5 m in front of the camera anywhere over the
    image (up to a quarter of the image beyond its border, so that views are partial), facing the
    camera, tilted by at most ``max_tilt_deg`` about a random axis of the image plane and turned
    by at most ``max_roll_deg`` in its plane. A pose is kept when at least :data:`MIN_CORNERS`
    corners fall inside the image, not all on one line.
    """
    W, H = camera.image_size
    K = camera.K
    pitch = float(np.min(np.abs(np.diff(np.unique(board[:, 0])))))
    flip = np.diag([1.0, -1.0, -1.0])  # board +X right, +Y up, normal towards the camera
    poses: list[Pose] = []
    for _ in range(max_attempts):
        if len(poses) == n:
            return poses
        z = rng.uniform(*distance)
        u = rng.uniform(-0.25 * W, 1.25 * W)
        v = rng.uniform(-0.25 * H, 1.25 * H)
        c = z * np.linalg.solve(K, np.array([u, v, 1.0]))
        axis = rng.uniform(0.0, 2.0 * np.pi)
        tilt = np.radians(max_tilt_deg) * np.sqrt(rng.uniform())  # uniform over the disc of tilts
        R = R_from_rotvec(tilt * np.array([np.cos(axis), np.sin(axis), 0.0])) @ Rz(
            np.radians(rng.uniform(-max_roll_deg, max_roll_deg))) @ flip
        pose = Pose(R, c)
        if _spread(board, inside_image(project_board(camera, pose, board), (W, H)), pitch):
            poses.append(pose)
    raise InputError(f"weak_poses: only {len(poses)} of {n} poses showed {MIN_CORNERS} corners "
                     f"after {max_attempts} draws", hint="use a larger board or a closer distance")


def weak_dataset(seed: int, *, n_views: int | None = None, sigma: float | None = None,
                 k1: float | None = None, shape: tuple[int, int] | None = None,
                 max_tilt_deg: float | None = None) -> WeakDataset:
    """One weak data set drawn from ``seed`` (:func:`weak_camera`, :func:`weak_board`,
    :func:`weak_poses`).

    Per set (unless given): 15-60 views, noise 0.15-0.5 px, the largest tilt 15-35 degrees;
    corners outside the image and 0-20 % of the others (missed detections) are dropped.

    ``n_views`` board poses are drawn, but, as with a real detector, a view whose missed
    detections leave fewer than :data:`MIN_CORNERS` corners (or only one row) is dropped: the
    observations may hold *fewer* than ``n_views`` views. The dropped frames are listed in
    ``observations.skipped`` (with the reason in ``observations.skipped_reasons``), so
    ``len(observations) + len(observations.skipped) == n_views``.

    Raises
    ------
    InputError
        ``seed`` not a non-negative integer, ``n_views`` not a positive integer, ``sigma``
        negative or not a number, ``k1`` not a number, ``max_tilt_deg`` not in (0, 90) degrees.
    """
    seed = check_int(seed, "seed", minimum=0)
    n_views = None if n_views is None else check_int(n_views, "n_views", minimum=1)
    sigma = None if sigma is None else check_real(sigma, "sigma", minimum=0.0, unit="pixels")
    k1 = None if k1 is None else check_real(k1, "k1")
    if max_tilt_deg is not None and not 0 < check_real(max_tilt_deg, "max_tilt_deg", unit="degrees") < 90:
        raise InputError(f"max_tilt_deg must be in (0, 90) degrees, got {max_tilt_deg!r}")
    rng = np.random.default_rng([10, seed])
    camera = weak_camera(rng, k1)
    board = weak_board(rng, shape)
    n = int(rng.integers(15, 61)) if n_views is None else n_views
    sig = rng.uniform(0.15, 0.5) if sigma is None else sigma
    tilt = rng.uniform(15.0, 35.0) if max_tilt_deg is None else float(max_tilt_deg)
    poses = weak_poses(rng, n, camera, board, max_tilt_deg=tilt)
    miss = rng.uniform(0.0, 0.2)
    views = []
    kept = []
    missed = {}
    ids = np.arange(len(board))
    pitch = float(np.min(np.abs(np.diff(np.unique(board[:, 0])))))
    for i, pose in enumerate(poses):
        uv = project_board(camera, pose, board)
        # (a point beyond the fold of the distortion polynomial lands back in the image, which no real
        # lens does: 9 of the sets 0-199 had such points before, e.g. 73 in set 65)
        keep = (inside_image(uv, camera.image_size) & inside_fold(camera, pose.apply(board))
                & (rng.uniform(size=len(board)) >= miss))
        if not _spread(board, keep, pitch):  # the detector missed too many: no board in this image
            missed[f"frame{i:03d}"] = (f"simulated missed detections left {int(keep.sum())} corners "
                                       f"(a view needs {MIN_CORNERS}, not all on one line)")
            continue
        m = uv[keep] + rng.normal(0.0, sig, (int(keep.sum()), 2))
        views.append(View(f"frame{i:03d}", board[keep], m, ids[keep]))
        kept.append(pose)
    obs = Observations(camera.image_size, views, target=f"synthetic-weak:{len(board)}pts", units="mm",
                       skipped=list(missed), skipped_reasons=missed)
    return WeakDataset(camera, obs, kept, board, sig, int(seed))
