"""Synthetic scenes: planar grids, camera poses and noisy observations with known truth.

The simulator behind the experiments of :mod:`planecal.sim.experiments` and the project's
synthetic-truth tests. Everything follows docs/conventions.md:

* board points in the board frame, ``Z = 0`` on a flat board (mm);
* poses are ``cam_from_board`` (``X_cam = R X_board + t``), CV camera frame (x right, y down,
  z forward);
* pixels ``(u, v)`` with the centre of the top-left pixel at (0, 0), so a ``W x H`` image
  covers ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``.

The Zhang Yong-jun 2003 set-up (docs/experiments/zhang2003.md §2; the poses are our
"our choice"): :func:`paper_camera`, :func:`paper_board`, :func:`paper_poses`,
:func:`random_views`. The Table 2 camera with its lens distortion: :func:`table2_camera`.

Construction of a pose (:func:`look_at`, the one pose helper of the simulators): the optical
axis ``z_c`` points from the camera centre ``C`` to the target; ``x_c = normalise(z_c x up)``,
``y_c = z_c x x_c``, so the world direction ``up`` appears upwards (towards -v) in the image;
then the camera is rolled about its optical axis: ``R = Rz(roll) R_0``. A positive roll turns
the image of the scene from the u axis towards the v axis (clockwise on the screen).

The convention of ``up``: the default is ``-Y`` because world frames are CV frames (x right,
y down, z forward, docs/conventions.md), so that a camera at the origin looking along ``+Z``
has ``R = I`` and, generally, image ``v`` grows with world ``y``, as in the rig frames of
:mod:`planecal.sim.rig_scene`. The views of a board in ``Z = 0`` seen from above (the
Zhang Y-J 2003 set-up: :func:`paper_poses`, :func:`view_on_sphere`, :func:`random_views`)
pass ``up = +Y`` (:data:`BOARD_UP`) explicitly, so that at zero roll the board's +X axis
points right and +Y up in the image.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._errors import InputError
from .._util import as_coords, check_int, check_real, is_real
from ..geometry.pose import Pose
from ..geometry.rotation import R_from_rotvec, Rz
from ..models.base import get_model
from ..models.camera import Camera
from ..models.photogrammetric import from_paper_frame
from ..observations import Observations, View

__all__ = [
    "Scene",
    "planar_grid",
    "look_at",
    "BOARD_UP",
    "view_on_sphere",
    "project_board",
    "inside_image",
    "inside_fold",
    "visible_fraction",
    "random_views",
    "random_views_fov",
    "wide_camera",
    "synthesize",
    "paper_camera",
    "table2_camera",
    "paper_board",
    "paper_poses",
    "paper_scene",
    "PAPER_F",
    "PAPER_PP",
    "PAPER_IMAGE_SIZE",
    "PAPER_CENTRES",
    "PAPER_ROLLS",
    "TABLE2_INTERIOR",
]

#: ``up`` of the views of a board in ``Z = 0`` from above: +Y appears upwards in the image.
BOARD_UP = (0.0, 1.0, 0.0)
#: Zhang Y-J 2003 §3.1 simulated camera: focal length (px), principal point (u0, v0) (px), image size.
PAPER_F = 4457.0
PAPER_PP = (650.0, 515.0)
PAPER_IMAGE_SIZE = (1300, 1030)
#: Camera centres (mm, board frame) of the five fixed poses of docs/experiments/zhang2003.md §2 ("our choice").
PAPER_CENTRES = np.array(
    [[600.0, 300.0, 1900.0], [-700.0, 200.0, 1850.0], [100.0, -800.0, 1800.0], [-300.0, -500.0, 1950.0],
     [500.0, -400.0, 1900.0]]
)
#: Rolls (rad) about the optical axis of the five fixed poses (docs/experiments/zhang2003.md §2).
PAPER_ROLLS = np.array([0.2, -0.4, 1.0, 2.3, -2.0])
#: Table 2 of the paper (estimated interior orientation, photogrammetric frame, y up; P2 in that frame).
TABLE2_INTERIOR = {
    "f_x": 4426.135,
    "f_y": 4418.137,
    "x0": 652.120,
    "y0": 514.730,
    "K1": -7.4160e-9,
    "K2": -4.5220e-15,
    "P1": 6.4890e-7,
    "P2": 6.6840e-7,
}


@dataclass
class Scene:
    """A camera, its poses and a board: everything needed to synthesise observations.

    Attributes
    ----------
    camera
        True intrinsics (any registered model).
    poses
        ``cam_from_board`` of every view.
    board
        (N, 3) true board points (board frame, mm).
    design
        (N, 3) design (nominal) board coordinates written into the observations, or None for
        ``design == board`` (a perfect target).
    """

    camera: Camera
    poses: list[Pose]
    board: np.ndarray
    design: np.ndarray | None = None

    def observe(self, sigma: float, rng: np.random.Generator, *, drop_outside: bool = True) -> Observations:
        """Noisy observations of this scene (see :func:`synthesize`)."""
        return synthesize(self.camera, self.poses, self.board, sigma, rng, drop_outside=drop_outside,
                          design=self.design)


def planar_grid(nx: int, ny: int, pitch: float, *, centred: bool = True, centered: bool | None = None) -> np.ndarray:
    """Points of an ``nx x ny`` planar grid in its plane ``Z = 0`` (the one grid of the simulators).

    Parameters
    ----------
    nx, ny
        Number of points along X and Y (at least 2 each).
    pitch
        Spacing (length unit of the board, e.g. mm).
    centred
        Put the grid's centre at the origin (default); otherwise the first point is at the
        origin and the grid extends along +X and +Y.

    Returns
    -------
    (nx * ny, 3) array; X varies fastest (point ``k`` is at column ``k % nx``, row ``k // nx``).
    """
    for n, what in ((nx, "nx"), (ny, "ny")):  # (int() made 2.5 points 2, silently)
        if not is_real(n) or not float(n).is_integer():
            raise InputError(f"{what} must be a whole number of points, got {n!r}")
    if int(nx) < 2 or int(ny) < 2:
        raise InputError(f"a grid needs at least 2 x 2 points, got {nx} x {ny}")
    pitch = check_real(pitch, "grid pitch", positive=True)
    nx, ny = int(nx), int(ny)
    X, Y = np.meshgrid(np.arange(nx) * float(pitch), np.arange(ny) * float(pitch))
    P = np.stack([X.ravel(), Y.ravel(), np.zeros(nx * ny)], -1)
    if centered is not None:
        warnings.warn("planar_grid(centered=) is deprecated; use centred=", DeprecationWarning, stacklevel=2)
        centred = centered
    if centred:
        P[:, 0] -= (nx - 1) * pitch / 2.0
        P[:, 1] -= (ny - 1) * pitch / 2.0
    return P


def look_at(centre, target, up=(0.0, -1.0, 0.0), roll: float = 0.0) -> Pose:
    """``cam_from_world`` of a camera at ``centre`` looking at ``target`` (CV frame).

    Parameters
    ----------
    centre, target
        (3,) camera centre and the point on the optical axis (world frame).
    up
        (3,) world direction that appears upwards (towards -v) in the image before the roll;
        must not be parallel to the viewing direction. The default ``-Y`` (world frames are
        CV frames, y down): a camera at the origin looking along +Z has ``R = I``. For a
        camera above a board in ``Z = 0`` pass :data:`BOARD_UP` (+Y): at zero roll the
        board's +X axis then points right and +Y up.
    roll
        Rotation about the optical axis (rad): ``R = Rz(roll) R_0``.

    Returns
    -------
    Pose
        With ``pose.centre == centre`` and ``pose.R @ (target - centre)`` along +z.
    """
    C = np.asarray(centre, dtype=np.float64).reshape(3)
    T = np.asarray(target, dtype=np.float64).reshape(3)
    u = np.asarray(up, dtype=np.float64).reshape(3)
    z = T - C
    nz = np.linalg.norm(z)
    if not nz > 0:
        raise InputError("look_at: the camera centre coincides with the target")
    z = z / nz
    x = np.cross(z, u)
    nx = np.linalg.norm(x)
    if not nx > 1e-9 * max(np.linalg.norm(u), 1e-300):
        raise InputError("look_at: the up vector is parallel to the viewing direction",
                         hint="choose another up direction")
    x = x / nx
    y = np.cross(z, x)
    R = Rz(float(roll)) @ np.stack([x, y, z])
    return Pose(R, -R @ C)


def view_on_sphere(target, distance: float, tilt: float, azimuth: float, roll: float = 0.0,
                   up=BOARD_UP) -> Pose:
    """Camera on a sphere about ``target`` above the plane ``Z = 0``, looking at ``target``.

    The centre is ``target + distance (sin(tilt) cos(az), sin(tilt) sin(az), cos(tilt))``:
    ``tilt`` (rad) is the angle between the optical axis and the board normal, ``azimuth``
    (rad) the direction of the tilt in the board plane, measured from +X towards +Y; ``up``
    as in :func:`look_at` (default :data:`BOARD_UP`).
    """
    T = np.asarray(target, dtype=np.float64).reshape(3)
    d = np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
    return look_at(T + float(distance) * d, T, up, roll)


def project_board(camera: Camera, pose: Pose, board) -> np.ndarray:
    """Pixels ``(N, 2)`` of board points ``(N, 3)`` seen from ``pose`` (NaN behind the camera)."""
    return camera.project(pose.apply(np.asarray(board, dtype=np.float64)))


def inside_image(uv, image_size: tuple[int, int]) -> np.ndarray:
    """Mask of pixels ``(..., 2)`` inside a ``(W, H)`` image, ``[-0.5, W-0.5] x [-0.5, H-0.5]``."""
    uv = np.asarray(uv, dtype=np.float64)
    W, H = image_size
    with np.errstate(invalid="ignore"):
        return (
            np.isfinite(uv).all(-1)
            & (uv[..., 0] >= -0.5) & (uv[..., 0] <= W - 0.5)
            & (uv[..., 1] >= -0.5) & (uv[..., 1] <= H - 0.5)
        )


#: Steps along each ray's radius at which :func:`inside_fold` tests the projection's Jacobian.
FOLD_SAMPLES = 64


def inside_fold(camera: Camera, points: ArrayLike) -> np.ndarray:
    """Mask ``(...)`` of camera-frame points ``(..., 3)`` that a real lens with this model would image.

    A perspective model's distortion polynomial folds over: past the radius where the distorted
    radius ``r (1 + k1 r^2 + k2 r^4 + ...)`` has its maximum, rays beyond it land back inside
    the image (on top of rays nearer the axis). A real lens shows no such ray. A point is inside
    the fold when the Jacobian ``d(u, v) / d(x, y)`` of the projection (``x = X/Z``,
    ``y = Y/Z``) keeps the sign it has on the optical axis all the way from the axis to the
    point's ray (tested at :data:`FOLD_SAMPLES` steps of its radius and at the ray itself);
    tangential and thin-prism terms are included, as the Jacobian is the model's own. Points
    behind the camera (``Z <= 0``) or that do not project are outside. The wide-angle models
    already give NaN beyond their folds (their validity regions, docs/methods/wide_angle.md),
    so for them this is ``isfinite(project)``.
    """
    X = as_coords(points, 3, "points")
    lead = X.shape[:-1]
    X = X.reshape(-1, 3)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        ok = np.isfinite(camera.project(X)).all(-1)
        if camera.lens.family != "perspective" or not ok.any():
            return ok.reshape(lead)
        ok &= X[:, 2] > 0
        xy = np.where(ok[:, None], X[:, :2] / np.where(ok, X[:, 2], 1.0)[:, None], 0.0)
        lam = np.arange(FOLD_SAMPLES + 1) / FOLD_SAMPLES  # 0: the optical axis, 1: the ray itself
        P = np.concatenate([lam[:, None, None] * xy[None], np.ones((len(lam), len(xy), 1))], -1)
        _, _, J = camera.project(P, jacobians=True)  # at Z = 1, d(u, v)/d(X, Y) = d(u, v)/d(x, y)
        det = J[..., 0, 0] * J[..., 1, 1] - J[..., 0, 1] * J[..., 1, 0]
        ok &= np.all(det[1:] * det[:1] > 0, axis=0)
    return ok.reshape(lead)


def visible_fraction(camera: Camera, pose: Pose, board, image_size: tuple[int, int] | None = None) -> float:
    """Fraction of the board points whose noise-free projection falls inside the image."""
    size = camera.image_size if image_size is None else image_size
    return float(inside_image(project_board(camera, pose, board), size).mean())


def _check_generator(rng) -> None:
    if not isinstance(rng, np.random.Generator):
        raise InputError(f"rng must be a numpy random Generator, got {type(rng).__name__}",
                         hint="pass np.random.default_rng(seed)")


def _check_range(rg, what: str) -> None:
    """``(low, high)`` of a uniform draw: two finite numbers, ``low <= high``."""
    try:
        lo, hi = rg
    except (TypeError, ValueError):
        raise InputError(f"{what} must be a (low, high) pair, got {rg!r}") from None
    lo, hi = check_real(lo, f"{what}[0]"), check_real(hi, f"{what}[1]")
    if lo > hi:
        raise InputError(f"{what} = ({lo:g}, {hi:g}) is reversed: low > high", hint=f"give {what}=({hi:g}, {lo:g})")


def random_views(
    rng: np.random.Generator,
    n: int,
    camera: Camera,
    board,
    *,
    tilt_deg: tuple[float, float] = (15.0, 35.0),
    azimuth_deg: tuple[float, float] = (0.0, 360.0),
    roll_deg: tuple[float, float] = (-180.0, 180.0),
    distance: tuple[float, float] = (1900.0, 2100.0),
    target=(0.0, 0.0, 0.0),
    min_visible: float = 0.8,
    max_attempts: int = 10000,
) -> list[Pose]:
    """Random camera poses above a board, per docs/experiments/zhang2003.md §2.

    Each view: tilt uniform in ``tilt_deg``, azimuth uniform in ``azimuth_deg``, roll uniform
    in ``roll_deg`` (all degrees), distance from ``target`` uniform in ``distance`` (mm; ours:
    1.9-2.1 m, the range of the five fixed poses), camera looking at ``target`` (the grid
    origin) with ``up = +Y`` (see :func:`view_on_sphere`). A draw in which fewer than
    ``min_visible`` of the board points project inside the image is rejected and redrawn.

    Raises
    ------
    InputError
        If ``max_attempts`` draws do not give ``n`` acceptable views (board too large).
    """
    _check_generator(rng)
    n = check_int(n, "n", minimum=0)
    for rg, what in ((tilt_deg, "tilt_deg"), (azimuth_deg, "azimuth_deg"), (roll_deg, "roll_deg"),
                     (distance, "distance")):
        _check_range(rg, what)
    board = np.asarray(board, dtype=np.float64)
    poses: list[Pose] = []
    attempts = 0
    while len(poses) < n:
        if attempts >= max_attempts:
            raise InputError(
                f"random_views: only {len(poses)} of {n} views had {min_visible:.0%} of the points in the "
                f"image after {max_attempts} draws",
                hint="move the camera further away or use a smaller board",
            )
        attempts += 1
        tilt, az, roll = np.radians([rng.uniform(*tilt_deg), rng.uniform(*azimuth_deg), rng.uniform(*roll_deg)])
        d = rng.uniform(*distance)
        pose = view_on_sphere(target, d, tilt, az, roll)
        if visible_fraction(camera, pose, board) >= min_visible:
            poses.append(pose)
    return poses


def wide_camera(model: str, fov_deg: float, image_size: tuple[int, int] = (1280, 960), *,
                distortion: Sequence[float] | None = None, aspect: float = 1.002,
                pp_offset: tuple[float, float] = (3.2, -2.1)) -> Camera:
    """A wide-angle camera whose image circle of ``fov_deg`` touches the image's left and right sides.

    The focal length is chosen so that a ray ``fov_deg / 2`` from the optical axis lands at
    the radius ``W / 2`` (along u) from the principal point ``((W-1)/2, (H-1)/2) + pp_offset``;
    ``fy = aspect fx``, no skew. ``distortion`` (the model's parameters after ``fx fy cx cy
    skew``) defaults to a typical lens of that model: kb4 ``(0.02, -0.005, 0.001, -1e-4)``,
    ds ``(xi, alpha) = (-0.2, 0.6)``, eucm ``(alpha, beta) = (0.6, 1.1)``, omni
    ``(xi, k1, k2, p1, p2) = (1.3, -0.05, 0.01, 2e-4, -1e-4)``.
    """
    defaults = {"kb4": (0.02, -0.005, 0.001, -1e-4), "ds": (-0.2, 0.6), "eucm": (0.6, 1.1),
                "omni": (1.3, -0.05, 0.01, 2e-4, -1e-4)}
    lens = get_model(model)
    q = np.asarray(defaults.get(model, ()) if distortion is None else distortion, dtype=np.float64)
    W, H = image_size
    c = np.array([(W - 1) / 2.0, (H - 1) / 2.0]) + np.asarray(pp_offset, dtype=np.float64)
    p = lens.default_params(1.0, aspect, c[0], c[1])
    p[5:] = q
    th = np.radians(fov_deg / 2.0)
    u = lens.project(p, [np.sin(th), 0.0, np.cos(th)])[0] - c[0]
    if not (np.isfinite(u) and u > 0):
        raise InputError(f"model {model!r} with distortion {q.tolist()} does not see {fov_deg} degrees")
    f = (W / 2.0) / u
    p[0], p[1] = f, aspect * f
    return Camera(model, p, image_size)


def random_views_fov(
    rng: np.random.Generator,
    n: int,
    camera: Camera,
    board,
    *,
    fov_deg: float,
    distance: tuple[float, float] = (300.0, 700.0),
    tilt_deg: tuple[float, float] = (0.0, 50.0),
    min_visible: float = 1.0,
    max_attempts: int = 20000,
) -> list[Pose]:
    """Random board poses spread over a (wide) field of view, up to its border.

    The board centre lies in a direction uniform over the cone of half-angle ``fov_deg / 2``
    about the optical axis (uniform in solid angle), at a distance uniform in ``distance``;
    the board faces the camera, tilted from the line of sight by an angle uniform in
    ``tilt_deg`` about a random axis, and turned in its plane at random. A draw is kept when at
    least ``min_visible`` of the points are seen: inside the image, projected by the camera's
    model and within ``fov_deg / 2`` of the axis (what the lens sees).

    Returns
    -------
    list of ``cam_from_board`` poses.

    Raises
    ------
    InputError
        ``max_attempts`` draws give fewer than ``n`` views.
    """
    board = np.asarray(board, dtype=np.float64)
    half = np.radians(fov_deg / 2.0)
    poses: list[Pose] = []
    attempts = 0
    while len(poses) < n:
        if attempts >= max_attempts:
            raise InputError(
                f"random_views_fov: only {len(poses)} of {n} views were seen after {max_attempts} draws",
                hint="use a smaller board, a larger distance or a lower min_visible",
            )
        attempts += 1
        cos_t = rng.uniform(np.cos(half), 1.0)
        az = rng.uniform(0.0, 2.0 * np.pi)
        s = np.sqrt(max(1.0 - cos_t * cos_t, 0.0))
        ray = np.array([s * np.cos(az), s * np.sin(az), cos_t])
        normal = -ray  # board +Z towards the camera
        axis = np.cross(ray, rng.normal(size=3))
        axis /= np.linalg.norm(axis)
        normal = R_from_rotvec(axis * np.radians(rng.uniform(*tilt_deg))) @ normal
        x = np.cross(normal, rng.normal(size=3))
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(normal, x), normal], 1)
        pose = Pose(R, ray * rng.uniform(*distance))
        Xc = pose.apply(board)
        uv = camera.project(Xc)
        ang = np.arccos(np.clip(Xc[:, 2] / np.linalg.norm(Xc, axis=1), -1.0, 1.0))
        seen = inside_image(uv, camera.image_size) & (ang <= half)
        if seen.mean() >= min_visible:
            poses.append(pose)
    return poses


def synthesize(
    camera: Camera,
    poses: Sequence[Pose],
    board: ArrayLike,
    sigma: float,
    rng: np.random.Generator | None,
    image_size: tuple[int, int] | None = None,
    drop_outside: bool = True,
    *,
    design: ArrayLike | None = None,
    names: Sequence[str] | None = None,
) -> Observations:
    """Observations of ``board`` by ``camera`` from each pose, with Gaussian pixel noise.

    Parameters
    ----------
    camera
        True camera (any registered model; distortion is applied by its ``project``).
    poses
        ``cam_from_board`` of every view.
    board
        (N, 3) true board points.
    sigma
        Standard deviation (pixels) of the i.i.d. zero-mean Gaussian noise added to u and v.
    rng
        Random generator (may be None when ``sigma == 0``).
    image_size
        ``(W, H)``; default ``camera.image_size``.
    drop_outside
        Drop the points whose *noise-free* projection is outside the image (or behind the
        camera), so the set of observed points does not depend on the noise. Points behind
        the camera and points beyond the fold of the distortion polynomial (:func:`inside_fold`:
        rays past the largest distorted radius, which the model maps back into the image but a
        real lens does not show) are always dropped.
    design
        (N, 3) design coordinates written as the object points (default: ``board``), e.g. a
        perturbed copy of the true board for the rigorous-bundle simulations.
    names
        View names (default ``img01``, ``img02``, ...).

    Returns
    -------
    Observations
        With ``ids`` = board-point indices, so the board points can be refined.
    """
    board = np.asarray(board, dtype=np.float64)
    if board.ndim != 2 or board.shape[1] != 3:
        raise InputError(f"board must have shape (N, 3), got {board.shape}")
    design = board if design is None else np.asarray(design, dtype=np.float64)
    if design.shape != board.shape:
        raise InputError(f"design points {design.shape} do not match the board {board.shape}")
    sigma = check_real(sigma, "noise sigma", minimum=0.0, unit="pixels")
    if sigma > 0 and rng is None:
        raise InputError("a random generator is needed for sigma > 0")
    if rng is not None:
        _check_generator(rng)
    size = camera.image_size if image_size is None else tuple(int(s) for s in image_size)
    names = [f"img{i + 1:02d}" for i in range(len(poses))] if names is None else list(names)
    if len(names) != len(poses):
        raise InputError(f"{len(names)} names for {len(poses)} poses")
    views = []
    ids_all = np.arange(len(board))
    for name, pose in zip(names, poses):
        uv = project_board(camera, pose, board)
        keep = inside_image(uv, size) if drop_outside else np.isfinite(uv).all(-1)
        keep &= inside_fold(camera, pose.apply(board))
        m = uv[keep]
        if sigma > 0:
            m = m + rng.normal(0.0, sigma, m.shape)
        views.append(View(name, design[keep], m, ids_all[keep]))
    return Observations(size, views, target=f"synthetic:{len(board)}pts", units="mm")


# ---------------------------------------------------------------------- the paper's set-up
def paper_camera(model: str = "photogrammetric") -> Camera:
    """The simulated camera of Zhang Y-J 2003 §3.1: f = 4457 px, (u0, v0) = (650, 515), 1300 x 1030.

    Square pixels, zero skew, no distortion. The default model is ``photogrammetric`` (the
    estimator's model, distortion zero); any registered model may be asked for.
    """
    p = get_model(model).default_params(PAPER_F, PAPER_F, *PAPER_PP)
    return Camera(model, p, PAPER_IMAGE_SIZE)


def table2_camera() -> Camera:
    """Camera with the interior orientation of the paper's Table 2 (model ``photogrammetric``).

    The paper's ``(x0, y0) = (652.120, 514.730)`` is used as the pixel principal point
    ``(u0, v0)`` (its sign convention for y is unknown, docs/conventions.md §3.3); ``K1, K2, P1, P2`` are
    the paper's values in its y-up frame, converted by :func:`from_paper_frame`
    (``P2_pix = -P2``). Image 1300 x 1030.
    """
    t = TABLE2_INTERIOR
    p = from_paper_frame(t["f_x"], t["f_y"], t["x0"], -t["y0"], t["K1"], t["K2"], t["P1"], t["P2"])
    return Camera("photogrammetric", p, PAPER_IMAGE_SIZE)


def paper_board(nx: int = 25, ny: int = 20, pitch: float = 18.0) -> np.ndarray:
    """The simulated grid: 25 x 20 = 500 points at 18 mm (432 x 342 mm), centred, Z = 0.

    docs/experiments/zhang2003.md §2.
    """
    return planar_grid(nx, ny, pitch, centred=True)


def paper_poses(centres=None, rolls=None, target=(0.0, 0.0, 0.0), *, centers=None) -> list[Pose]:
    """The five fixed poses of docs/experiments/zhang2003.md §2.

    Camera centres :data:`PAPER_CENTRES` (mm), each looking at ``target`` (default: exactly
    the grid origin, the centre of :func:`paper_board`) with ``up = +Y`` and the rolls
    :data:`PAPER_ROLLS` (rad) about the optical axis (:func:`look_at`). Tilts 16.6-24.1 deg,
    distances 1.97-2.04 m; views 4 and 5 (rolls 2.3 and -2.0 rad) have ``|kappa| > 90 deg``.
    """
    if centers is not None:
        warnings.warn("paper_poses(centers=) is deprecated; use centres=", DeprecationWarning, stacklevel=2)
        centres = centers
    C = PAPER_CENTRES if centres is None else np.asarray(centres, dtype=np.float64)
    r = PAPER_ROLLS if rolls is None else np.asarray(rolls, dtype=np.float64)
    return [look_at(c, target, BOARD_UP, float(k)) for c, k in zip(C, r)]


def paper_scene(camera: Camera | None = None) -> Scene:
    """Camera (default :func:`paper_camera`), the five fixed poses and the 500-point grid."""
    return Scene(paper_camera() if camera is None else camera, paper_poses(), paper_board())


def __getattr__(name: str):
    """Deprecated module names: ``PAPER_CENTERS`` is :data:`PAPER_CENTRES`."""
    if name == "PAPER_CENTERS":
        warnings.warn("planecal.sim.scene.PAPER_CENTERS is deprecated; use PAPER_CENTRES", DeprecationWarning,
                      stacklevel=2)
        return PAPER_CENTRES
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
