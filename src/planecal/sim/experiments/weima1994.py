"""The §V experiments of Wei & Ma 1994 (PAMI 16(5)) on a synthetic replica of their set-up.

The replica: docs/experiments/weima1994.md §1.

Set-up and results: docs/experiments/weima1994.md (§1 the replica; E1, E2, E3, E5 and E3 of the
explicit method); methods docs/methods/twoplane.md §1-§5 (TP1, TP2, TP2pers), docs/methods/baselines.md §B3
(Tsai), §B4 (M-matrix), §B5 (Classic) and docs/methods/radial_invariants.md §2-§5 (C'M-matrix).

**Replica (docs/experiments/weima1994.md §1).** Two cameras with the Table II "Classic"
parameters, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (world to camera) and ``X_c = R X_w + T``, image
512 x 512, the radial correction model of docs/conventions.md §5.4 about ``(u0, v0)``, optionally with
decentering (docs/conventions.md §5.2) of ``p1, p2`` in mm^-1 on a CCD of pitch ``d_y = 16 mm / f_y``
(the 16 mm lens of §V-A; ``d_x = k d_y``): the registered camera model ``radial_decentering``
(:mod:`planecal.models.radial_decentering`) with parameters ``fx fy u0 v0 0 k1' p1 d_y p2 d_y``
(:meth:`ReplicaCamera.lens_camera`; without decentering it is the model ``radial_correction``).
The measured pixel ``(u, v)`` of a world point is that camera's projection. Planes
Dis36 ... Dis71 at ``Z = 36 ... 71`` cm (world frame, board frame translated along ``Z``), points
on a 20 mm grid over ``X`` in [-200, 600], ``Y`` in [-200, 400] mm, a point being kept by a camera
where its noise-free image lies in ``[0, 511]^2``; Gaussian centroid noise of 0.05 px (our
choice) and optionally Gaussian errors of the plane ``Z`` readings (the recorded
``world_from_board``; the 3-D and projection errors are measured against the *recorded*
positions, as the paper could only do).

**Methods** (per camera, from the calibration planes): ``TP1``, ``TP2`` (1st/2nd-order
two-plane model without the perspectivity), ``TP2pers`` (2nd order with it), all with a
valid-region margin of 60 px (the hull of the Dis36 grid leaves up to ~50 px of the image
border uncovered); ``Classic`` (B5), ``Tsai`` (B3, 3-D RAC with the Lenz-Tsai centre and the
``(f, T_z, kappa1)`` stage), ``Mmatrix`` (B4), ``CMmatrix`` (M-matrix on points corrected by the
explicit radial correction estimated from the Dis58 image alone, as in the paper's Fig. 5).
Stereo 3-D reconstruction by :func:`planecal.solvers.measure.measure` (midpoint of the common
perpendicular).

**Statistics.** For each noise realisation (trial) and plane: mean, standard deviation and
maximum of the error over the plane's points; the rows report the average over the trials of
each of the three (so ``max_mm`` is the expected per-plane maximum of one experiment, the
quantity of the paper's single real experiment, and does not grow with the number of trials).

Experiments (``planecal simulate NAME``; :data:`EXPERIMENTS`):

* ``weima1994-3d`` (E1 + E2 + Fig. 5): :func:`run_3d`; calibration planes Dis36 and Dis71;
  :func:`run_pairs` sweeps the pairs (E1); :func:`conclusions_3d` sets the paper's published
  conclusions beside ours;
* ``weima1994-points`` (E3, Fig. 7): :func:`run_points`, error on Dis56 against the total
  number of calibration points on Dis36 and Dis71 (evenly resampled);
* ``weima1994-projection`` (E5, Fig. 8): :func:`run_projection`, errors of the generated image
  coordinates (px) of all points of the 15 planes.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from itertools import combinations

import numpy as np

from ..._errors import InputError, PlanecalError
from ...geometry.pose import Pose
from ...geometry.rotation import R_from_rpy
from ...models import radial_correction as _radial_correction  # noqa: F401  (registers the models)
from ...models import radial_decentering as _radial_decentering  # noqa: F401
from ...models.camera import Camera, PosedCamera
from ...observations import Observations, View
from ...solvers.classic import classic
from ...solvers.measure import measure
from ...solvers.mmatrix import mmatrix
from ...solvers.radial_invariants import cm_matrix, estimate_radial_correction
from ...solvers.tsai import tsai
from ...solvers.twoplane import calibrate_twoplane
from ..harness import Experiment, Runner, Study, TrialFailure, write_csv

__all__ = [
    "PLANES_CM",
    "METHODS",
    "TP_METHODS",
    "PUBLISHED",
    "ReplicaCamera",
    "TABLE2_CLASSIC",
    "ReplicaConfig",
    "VARIANTS",
    "Replica",
    "simulate_replica",
    "replica_project",
    "replica_correct",
    "plane_name",
    "even_subsample",
    "calibrate_method",
    "ErrorRow",
    "PairRow",
    "PointsRow",
    "ProjectionRow",
    "Conclusion",
    "run_3d",
    "run_pairs",
    "run_points",
    "run_projection",
    "conclusions_3d",
    "conclusions_pairs",
    "conclusions_points",
    "conclusions_projection",
    "csv_table",
    "to_csv",
    "format_table",
    "EXPERIMENTS",
    "DEFAULT_PAIRS",
    "DEFAULT_POINT_COUNTS",
]

#: The 15 raiser positions of §V-A (cm): planes Dis36 ... Dis71.
PLANES_CM = (36, 40, 44, 46, 48, 50, 52, 54, 56, 58, 60, 62, 65, 68, 71)
#: Method names of the experiments (the CSV ``method`` column).
METHODS = ("TP1", "TP2", "TP2pers", "Classic", "Tsai", "Mmatrix", "CMmatrix")
#: The two-plane variants: name -> (order, perspectivity).
TP_METHODS = {"TP1": (1, False), "TP2": (2, False), "TP2pers": (2, True), "TP1pers": (1, True),
              "TP3": (3, False), "TP3pers": (3, True)}
#: Published conclusions of §V (docs/experiments/weima1994.md §3); numbers in mm or px.
PUBLISHED = {
    "max_reduction_tp2pers_classic_mm": 0.59,
    "max_reduction_tp2pers_tsai_mm": 0.67,
    "max_reduction_cm_m_mm": 3.29,  # Fig. 5, calibration planes Dis62 and Dis71
    "min_points": {"TP2pers": 10, "Classic": 6, "Tsai": 9},
    "saturation_points": 18,
    "proj_reduction_classic_px": 0.76,
    "proj_reduction_tsai_px": 1.16,
    "proj_reduction_constraints_px": 0.33,
}


def plane_name(z_cm: float) -> str:
    """``Dis36`` for 36 cm."""
    return f"Dis{z_cm:g}"


# ---------------------------------------------------------------------------------------------
# the replica
@dataclass(frozen=True)
class ReplicaCamera:
    """A camera of Table II ("Classic" rows): roll, pitch, yaw (deg), ``T`` (mm), intrinsics (px).

    ``R = Rz(yaw) Ry(pitch) Rx(roll)`` maps world to camera, ``X_c = R X_w + T``.
    """

    name: str
    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    T: tuple[float, float, float]
    u0: float
    v0: float
    fx: float
    fy: float
    k1p: float

    @property
    def cam_from_world(self) -> Pose:
        return Pose(R_from_rpy(*np.radians([self.roll_deg, self.pitch_deg, self.yaw_deg])), np.array(self.T))

    @property
    def k(self) -> float:
        """Scale factor ``k = d_x/d_y = f_y/f_x``."""
        return self.fy / self.fx

    def camera(self, image_size: tuple[int, int] = (512, 512)) -> Camera:
        """The radial part as the registered ``radial_correction`` camera."""
        return Camera("radial_correction", [self.fx, self.fy, self.u0, self.v0, 0.0, self.k1p], image_size)

    def lens_camera(self, config: ReplicaConfig) -> Camera:
        """The replica's lens (radial + the config's decentering) as a ``radial_decentering`` camera.

        The decentering coefficients ``p1, p2`` (mm^-1 on the CCD) become ``p1 d_y``, ``p2 d_y``
        (px^-1) with ``d_y = config.focal_mm / f_y``.
        """
        d_y = config.focal_mm / self.fy
        return Camera("radial_decentering", [self.fx, self.fy, self.u0, self.v0, 0.0, self.k1p, config.p1 * d_y,
                                             config.p2 * d_y], config.image_size)


#: Table II, "Classic" rows (the replica cameras).
TABLE2_CLASSIC = {
    "left": ReplicaCamera("left", -1.13, 9.79, -0.28, (-277.2, -100.8, 70.6), 261.3, 238.8, 929.7, 1428.3, 1.307e-7),
    "right": ReplicaCamera("right", -1.06, -7.12, 0.14, (-95.8, -100.5, 9.6), 241.7, 225.3, 934.7, 1436.4, 1.332e-7),
}


@dataclass(frozen=True)
class ReplicaConfig:
    """Settings of the synthetic replica (docs/experiments/weima1994.md §1).

    Attributes
    ----------
    sigma_px
        Standard deviation of the Gaussian centroid noise on ``u`` and ``v`` (px).
    z_sigma_mm
        Standard deviation of the errors of the recorded plane ``Z`` readings (mm; the
        optional 0.1 mm).
    p1, p2
        Decentering (docs/conventions.md §5.2, mm^-1 on the CCD). Default 1e-4 (up to 0.65 px in the
        frame buffer): a lens error that the radial-only explicit models cannot represent
        (:data:`VARIANTS`; the suggested "~1e-5" gives 0.065 px, at the level of the noise). 0 = the
        pure radial replica, in which the Classic model is exact.
    focal_mm
        Lens focal length giving the CCD pitch ``d_y = focal_mm / f_y`` used by ``p1, p2``.
    pitch_mm, x_range_mm, y_range_mm
        The calibration grid.
    planes_cm
        Plane positions (cm).
    image_size
        Frame buffer (px).
    cameras
        The two cameras.
    """

    sigma_px: float = 0.05
    z_sigma_mm: float = 0.0
    p1: float = 1e-4
    p2: float = 1e-4
    focal_mm: float = 16.0
    pitch_mm: float = 20.0
    x_range_mm: tuple[float, float] = (-200.0, 600.0)
    y_range_mm: tuple[float, float] = (-200.0, 400.0)
    planes_cm: tuple[float, ...] = PLANES_CM
    image_size: tuple[int, int] = (512, 512)
    cameras: tuple[ReplicaCamera, ...] = (TABLE2_CLASSIC["left"], TABLE2_CLASSIC["right"])

    def describe(self) -> str:
        """One-line summary of the settings."""
        lens = "radial k1' only" if self.p1 == 0 and self.p2 == 0 else \
            f"radial k1' + decentering p1 = {self.p1:g}, p2 = {self.p2:g} mm^-1"
        z = f", Z readings +- {self.z_sigma_mm:g} mm" if self.z_sigma_mm > 0 else ""
        return f"replica: Table II Classic cameras, {lens}, {self.pitch_mm:g} mm grid, noise {self.sigma_px:g} px{z}"

    def board(self) -> np.ndarray:
        """(N, 3) grid points in the board frame (mm, ``Z = 0``), row-major in ``Y`` then ``X``."""
        x = np.arange(self.x_range_mm[0], self.x_range_mm[1] + 1e-9, self.pitch_mm)
        y = np.arange(self.y_range_mm[0], self.y_range_mm[1] + 1e-9, self.pitch_mm)
        gx, gy = np.meshgrid(x, y)
        return np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])


#: Named replica variants: ``decentered`` (the default :class:`ReplicaConfig`) and ``radial``
#: (pure radial distortion: the generating model of the Classic and Tsai methods).
VARIANTS = {"decentered": ReplicaConfig(), "radial": ReplicaConfig(p1=0.0, p2=0.0)}


def replica_correct(pixels, cam: ReplicaCamera, config: ReplicaConfig) -> np.ndarray:
    """Ideal pixels ``(..., 2)`` of measured pixels under the replica's correction model."""
    lens = cam.lens_camera(config)
    return lens.lens.correct(lens.params, pixels)


def replica_project(cam: ReplicaCamera, config: ReplicaConfig, X_world) -> np.ndarray:
    """Noise-free measured pixels ``(..., 2)`` of world points ``(..., 3)`` (NaN behind the camera).

    The projection of the registered ``radial_decentering`` camera (:meth:`ReplicaCamera.lens_camera`).
    """
    return cam.lens_camera(config).project(cam.cam_from_world.apply(np.asarray(X_world, dtype=np.float64)))


@dataclass
class Replica:
    """One realisation of the replica.

    Attributes
    ----------
    config
        Its settings.
    observations
        Camera name -> :class:`~planecal.observations.Observations` with one view per plane
        (``Dis36`` ...), board points on ``Z = 0``, ``ids`` = grid indices, ``world_from_board`` =
        the *recorded* plane position.
    board
        (N, 3) grid (board frame).
    true_world_from_board, recorded_world_from_board
        Plane name -> true / recorded pose (they differ by the ``Z`` reading errors).
    """

    config: ReplicaConfig
    observations: dict[str, Observations]
    board: np.ndarray
    true_world_from_board: dict[str, Pose]
    recorded_world_from_board: dict[str, Pose]

    @property
    def plane_names(self) -> list[str]:
        return [plane_name(z) for z in self.config.planes_cm]

    def view(self, camera: str, plane: str) -> View:
        obs = self.observations[camera]
        return obs.views[obs.names.index(plane)]

    def common_ids(self, plane: str, cameras: Sequence[str] | None = None) -> np.ndarray:
        """Grid indices of the plane's points seen by all ``cameras`` (default: all), sorted."""
        names = list(self.observations) if cameras is None else list(cameras)
        ids = self.view(names[0], plane).ids
        for c in names[1:]:
            ids = np.intersect1d(ids, self.view(c, plane).ids)
        return np.sort(ids)

    def pixels(self, camera: str, plane: str, ids: np.ndarray) -> np.ndarray:
        """(n, 2) measured pixels of the grid points ``ids`` in a view."""
        v = self.view(camera, plane)
        pos = np.searchsorted(v.ids, ids)
        if np.any(pos >= len(v.ids)) or np.any(v.ids[np.minimum(pos, len(v.ids) - 1)] != ids):
            raise InputError(f"plane {plane}: some points are not seen by camera {camera}")
        return v.image_points[pos]

    def recorded_points(self, plane: str, ids: np.ndarray) -> np.ndarray:
        """(n, 3) recorded world coordinates (mm) of grid points of a plane: the error reference."""
        return self.recorded_world_from_board[plane].apply(self.board[ids])


def simulate_replica(config: ReplicaConfig | None = None, rng: np.random.Generator | None = None) -> Replica:
    """Synthesise one realisation of the replica (noise from ``rng``; none if ``rng`` is None).

    The set of points kept per camera and plane depends only on the noise-free images, so all
    realisations observe the same points.
    """
    cfg = ReplicaConfig() if config is None else config
    if (cfg.sigma_px > 0 or cfg.z_sigma_mm > 0) and rng is None:
        raise InputError("a random generator is needed for noisy replicas")
    board = cfg.board()
    names = [plane_name(z) for z in cfg.planes_cm]
    true = {n: Pose(np.eye(3), [0.0, 0.0, 10.0 * z]) for n, z in zip(names, cfg.planes_cm)}
    dz = rng.normal(0.0, cfg.z_sigma_mm, len(names)) if cfg.z_sigma_mm > 0 else np.zeros(len(names))
    rec = {n: Pose(np.eye(3), [0.0, 0.0, 10.0 * z + e]) for n, z, e in zip(names, cfg.planes_cm, dz)}
    W, H = cfg.image_size
    obs = {}
    ids_all = np.arange(len(board))
    for cam in cfg.cameras:
        views = []
        for n in names:
            uv = replica_project(cam, cfg, true[n].apply(board))
            keep = np.all(np.isfinite(uv), 1) & np.all((uv >= 0) & (uv <= np.array([W - 1, H - 1])), 1)
            m = uv[keep]
            if cfg.sigma_px > 0:
                m = m + rng.normal(0.0, cfg.sigma_px, m.shape)
            views.append(View(n, board[keep], m, ids_all[keep], world_from_board=rec[n]))
        obs[cam.name] = Observations(cfg.image_size, views, target=f"weima1994-replica:{cfg.pitch_mm:g}mm",
                                     units="mm")
    return Replica(cfg, obs, board, true, rec)


def even_subsample(points_xy: np.ndarray, n: int) -> np.ndarray:
    """Indices of ``n`` points spread evenly over a 2-D point set (farthest-point sampling).

    Deterministic: starts from the point nearest to the centroid's farthest corner (largest
    ``x + y`` distance from the centroid) and adds, one at a time, the point farthest from
    those chosen. Returns the indices in the order chosen (all points if ``n >= len``).
    """
    P = np.asarray(points_xy, dtype=np.float64)
    N = len(P)
    if n >= N:
        return np.arange(N)
    if n < 1:
        raise InputError(f"need at least one point, got n = {n}")
    c = P - P.mean(0)
    chosen = [int(np.argmax(c[:, 0] + c[:, 1]))]
    d = np.linalg.norm(P - P[chosen[0]], axis=1)
    for _ in range(n - 1):
        j = int(np.argmax(d))
        chosen.append(j)
        d = np.minimum(d, np.linalg.norm(P - P[j], axis=1))
    return np.array(chosen)


# ---------------------------------------------------------------------------------------------
# calibration by method
def _subset(obs: Observations, names: Sequence[str]) -> Observations:
    idx = {n: i for i, n in enumerate(obs.names)}
    missing = [n for n in names if n not in idx]
    if missing:
        raise InputError(f"no view named {', '.join(missing)}; the views are {', '.join(obs.names)}")
    return Observations(obs.image_size, [obs.views[idx[n]] for n in names], obs.target, obs.units)


def calibrate_method(
    method: str,
    observations: Observations,
    calibration: Sequence[str] = ("Dis36", "Dis71"),
    *,
    correction_planes: Sequence[str] = ("Dis58",),
    margin: float = 60.0,
):
    """Calibrate one camera by a method of the experiments; return a measuring camera.

    Parameters
    ----------
    method
        One of :data:`METHODS` (or another key of :data:`TP_METHODS`).
    observations
        The camera's views (with ``world_from_board``).
    calibration
        The two calibration planes (plane 1 first for the two-plane model).
    correction_planes
        Views the explicit radial correction of ``CMmatrix`` is estimated from.
    margin
        Valid-region margin (px) of the two-plane cameras.

    Returns
    -------
    camera
        An object with ``rays(pixels)`` and ``project_world(points)`` in the world frame:
        :class:`~planecal.solvers.twoplane.TwoPlaneCamera`, :class:`~planecal.models.PosedCamera`
        or :class:`~planecal.solvers.radial_invariants.CorrectedPosedCamera`.
    """
    if method in TP_METHODS:
        order, pers = TP_METHODS[method]
        return calibrate_twoplane(observations, planes=tuple(calibration), order=order, perspectivity=pers,
                                  margin=margin).camera
    cal = _subset(observations, calibration)
    if method == "Classic":
        r = classic(cal)
        return PosedCamera(r.camera, r.cam_from_world)
    if method == "Tsai":
        r = tsai(cal)
        return PosedCamera(r.camera, r.cam_from_world)
    if method == "Mmatrix":
        r = mmatrix(cal)
        return PosedCamera(r.camera, r.cam_from_world)
    if method == "CMmatrix":
        corr = estimate_radial_correction(_subset(observations, correction_planes))
        return cm_matrix(cal, corr).posed_camera()
    raise InputError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")


def _calibrate_all(rep: Replica, methods, calibration, correction_planes, margin):
    """Method -> {camera name: measuring camera} (a method that fails on a camera is absent)."""
    out: dict[str, dict] = {}
    fails: dict[str, str] = {}
    for m in methods:
        cams = {}
        try:
            for c, obs in rep.observations.items():
                cams[c] = calibrate_method(m, obs, calibration, correction_planes=correction_planes, margin=margin)
        except PlanecalError as exc:
            fails[m] = f"{type(exc).__name__}: {exc.message}"
            continue
        out[m] = cams
    return out, fails


def _stats(e: np.ndarray) -> tuple[float, float, float]:
    e = e[np.isfinite(e)]
    if len(e) == 0:
        return math.nan, math.nan, math.nan
    return float(np.mean(e)), float(np.std(e)), float(np.max(e))


def _stereo_errors(rep: Replica, cams: dict, plane: str, components: bool = False):
    """3-D errors (mm) of the plane's stereo points and the number of invalid reconstructions.

    With ``components``, also the depth (``|dZ|``, along the plane normal = the viewing
    direction) and lateral (``|(dX, dY)|``) parts.
    """
    names = list(cams)
    ids = rep.common_ids(plane, names)
    pix = [rep.pixels(c, plane, ids) for c in names]
    m = measure([cams[c] for c in names], pix)
    d = m.points - rep.recorded_points(plane, ids)
    d[~m.valid] = np.nan
    err = np.linalg.norm(d, axis=1)
    if components:
        return err, int(np.sum(~m.valid)), np.abs(d[:, 2]), np.hypot(d[:, 0], d[:, 1])
    return err, int(np.sum(~m.valid))


# ---------------------------------------------------------------------------------------------
# rows
@dataclass
class ErrorRow:
    """3-D reconstruction error on one plane (``weima1994-3d``; CSV ``plane_z_cm,method,mean_mm,std_mm,max_mm``).

    ``mean_mm``, ``std_mm``, ``max_mm``: averages over the trials of the per-trial mean,
    standard deviation and maximum of ``|X_measured - X_recorded|`` over the plane's points seen
    by both cameras; ``depth_mean_mm`` / ``lateral_mean_mm`` the same mean of ``|dZ|`` and
    ``|(dX, dY)|`` (not in the CSV). ``n_points``: points per trial; ``invalid``: reconstructions outside a
    camera's valid region (all trials); ``trials``: successful trials; ``failures``: trials in
    which the method failed (message in ``messages``).
    """

    plane_z_cm: float
    method: str
    mean_mm: float
    std_mm: float
    max_mm: float
    n_points: int = 0
    invalid: int = 0
    trials: int = 0
    failures: int = 0
    calibration: tuple[str, str] = ("Dis36", "Dis71")
    messages: list[str] = field(default_factory=list)
    setup: str = ""
    depth_mean_mm: float = math.nan
    lateral_mean_mm: float = math.nan

    CSV_COLUMNS = ("plane_z_cm", "method", "mean_mm", "std_mm", "max_mm")


@dataclass
class PairRow:
    """E1 sweep (:func:`run_pairs`): error on plane ``plane_z_cm`` for the calibration pair ``(z1_cm, z2_cm)``."""

    z1_cm: float
    z2_cm: float
    plane_z_cm: float
    method: str
    mean_mm: float
    std_mm: float
    max_mm: float
    trials: int = 0
    failures: int = 0
    setup: str = ""

    CSV_COLUMNS = ("z1_cm", "z2_cm", "plane_z_cm", "method", "mean_mm", "std_mm", "max_mm", "failures")


@dataclass
class PointsRow:
    """E3 (``weima1994-points``): error on the test plane against the number of calibration points.

    ``n_points`` is the total over the two calibration planes (``ceil(n/2)`` on plane 1,
    ``floor(n/2)`` on plane 2, evenly resampled per camera by :func:`even_subsample`).
    """

    n_points: int
    method: str
    mean_mm: float
    std_mm: float
    max_mm: float
    trials: int = 0
    failures: int = 0
    messages: list[str] = field(default_factory=list)
    setup: str = ""

    CSV_COLUMNS = ("n_points", "method", "mean_mm", "std_mm", "max_mm", "trials", "failures")


@dataclass
class ProjectionRow:
    """E5 (``weima1994-projection``): error of the generated image coordinates on one plane (px).

    Pooled over both cameras: ``|project_world(X_recorded) - m_measured|`` for every point a
    camera sees; statistics averaged over the trials like :class:`ErrorRow`. ``invalid``:
    projections outside the valid region (all trials).
    """

    plane_z_cm: float
    method: str
    mean_px: float
    std_px: float
    max_px: float
    n_points: int = 0
    invalid: int = 0
    trials: int = 0
    failures: int = 0
    messages: list[str] = field(default_factory=list)
    setup: str = ""

    CSV_COLUMNS = ("plane_z_cm", "method", "mean_px", "std_px", "max_px")


@dataclass
class Conclusion:
    """A published conclusion and ours: ``agrees`` is None where no comparison is meaningful."""

    label: str
    paper: str
    ours: str
    agrees: bool | None

    def __post_init__(self) -> None:
        if self.agrees is not None:
            self.agrees = bool(self.agrees)


def _measure(e: np.ndarray, invalid: int = 0) -> tuple[tuple[float, float, float], int, int]:
    """One trial's ``((mean, std, max), points counted, invalid)`` of the errors ``e`` of a cell."""
    return _stats(e), int(np.sum(np.isfinite(e)) + invalid), int(invalid)


@dataclass
class _Summary:
    """The statistics of a cell (plane, method, ...) over the trials."""

    mean: float
    std: float
    max: float
    n_points: int
    invalid: int
    trials: int
    failures: int
    messages: list[str]


@dataclass
class _Cell:
    """Per-trial ``(mean, std, max)`` of one cell and its failures, accumulated in trial order."""

    stats: list = field(default_factory=list)
    n_points: int = 0
    invalid: int = 0
    failures: int = 0
    messages: list[str] = field(default_factory=list)

    def add(self, measured: tuple[tuple[float, float, float], int, int]) -> None:
        st, n, inv = measured
        self.stats.append(st)
        self.n_points = n  # the same in every trial (the kept points do not depend on the noise)
        self.invalid += inv

    def failed(self, message: str) -> None:
        self.failures += 1
        if message not in self.messages:
            self.messages.append(message)

    def summary(self) -> _Summary:
        """Averages over the trials of the per-trial mean, std and maximum (NaN if no trial succeeded)."""
        vals = np.array(self.stats, dtype=np.float64).reshape(-1, 3)
        with np.errstate(all="ignore"):
            s = np.nanmean(vals, 0) if len(vals) and np.isfinite(vals).any() else np.full(3, np.nan)
        return _Summary(float(s[0]), float(s[1]), float(s[2]), self.n_points, self.invalid, len(vals), self.failures,
                        list(self.messages))


class _Cells(dict):
    """Key -> :class:`_Cell`, created on first use."""

    def __missing__(self, key) -> _Cell:
        cell = self[key] = _Cell()
        return cell

    def record(self, key, outcome) -> None:
        """Add one trial's outcome of a cell: a failure message or a measurement."""
        if isinstance(outcome, str):
            self[key].failed(outcome)
        else:
            self[key].add(outcome)


def _failure_message(f: TrialFailure) -> str:
    return f"{f.error_type}: {f.message}"


# ---------------------------------------------------------------------------------------------
# E1 + E2: 3-D reconstruction
@dataclass(frozen=True)
class _Plan:
    """What every trial of a Wei-Ma experiment does (picklable)."""

    config: ReplicaConfig
    methods: tuple[str, ...]
    calibration: tuple[str, str] = ("Dis36", "Dis71")
    correction_planes: tuple[str, ...] = ("Dis58",)
    margin: float = 60.0
    pairs: tuple[tuple[float, float], ...] = ()
    counts: tuple[int, ...] = ()
    test_plane: str = "Dis56"

    def __post_init__(self) -> None:
        """The method and plane names, checked before any trial (a typo made every trial fail)."""
        known = list(dict.fromkeys(METHODS + tuple(TP_METHODS)))
        bad = [m for m in self.methods if m not in known]
        if bad:
            raise InputError(f"unknown method(s) {', '.join(map(repr, bad))}; use {', '.join(known)}")
        if not self.methods:
            raise InputError("no methods given", hint=f"e.g. methods={METHODS[:3]!r}")
        names = [plane_name(z) for z in self.config.planes_cm]
        hint = "the planes are " + ", ".join(names)

        def check(what: str, planes) -> None:
            unknown = [p for p in planes if p not in names]
            if unknown:
                raise InputError(f"{what}: no plane {', '.join(map(repr, unknown))} in the replica", hint=hint)

        if len(self.calibration) != 2 or self.calibration[0] == self.calibration[1]:
            raise InputError(f"calibration must name two different planes, got {tuple(self.calibration)!r}",
                             hint=hint)
        check("calibration", self.calibration)
        if "CMmatrix" in self.methods:
            check("correction_planes", self.correction_planes)
        if self.counts:
            check("test_plane", (self.test_plane,))
        for z1, z2 in self.pairs:
            check("pairs", [plane_name(z) for z in (z1, z2)])
            if z1 == z2:
                raise InputError(f"pairs: ({z1:g}, {z2:g}) is one plane twice", hint="a pair needs two planes")
        if any(isinstance(n, bool) or int(n) != n or n < 0 for n in self.counts):
            raise InputError(f"counts must be whole numbers >= 0 (0: all points), got {list(self.counts)!r}")


def _run_plan(trial, plan: _Plan, trials: int, seed, runner: Runner | None) -> list:
    """The outcomes of ``trials`` realisations of the replica, trial ``i`` from child ``i`` of the seed."""
    if isinstance(trials, bool) or not isinstance(trials, int | np.integer) or trials < 1:
        raise InputError(f"trials must be at least 1, got {trials}")
    return (runner or Runner()).run(Study(partial(trial, plan), int(trials), seed))[0]


def _trial_planes(plan: _Plan, rng: np.random.Generator, index: int, *, per_plane) -> dict:
    """One realisation: per method a failure message or ``per_plane(replica, cameras, plane)`` of every plane."""
    rep = simulate_replica(plan.config, rng)
    cams, fails = _calibrate_all(rep, plan.methods, plan.calibration, plan.correction_planes, plan.margin)
    out: dict = dict(fails)
    for m, cm in cams.items():
        out[m] = [per_plane(rep, cm, n) for n in rep.plane_names]
    return out


def _plane_3d(rep: Replica, cams: dict, plane: str) -> tuple:
    """The 3-D, depth and lateral errors of a plane's stereo points (:func:`_measure` each)."""
    e, inv, dz, dxy = _stereo_errors(rep, cams, plane, components=True)
    return _measure(e, inv), _measure(dz), _measure(dxy)


_trial_3d = partial(_trial_planes, per_plane=_plane_3d)


def run_3d(
    trials: int = 3,
    seed: int = 1994,
    *,
    calibration: Sequence[str] = ("Dis36", "Dis71"),
    methods: Sequence[str] = METHODS,
    config: ReplicaConfig | None = None,
    correction_planes: Sequence[str] = ("Dis58",),
    margin: float = 60.0,
    runner: Runner | None = None,
) -> list[ErrorRow]:
    """E2 (Fig. 6) and, with ``calibration=("Dis62", "Dis71")``, Fig. 5: 3-D error per plane and method.

    Parameters
    ----------
    trials
        Noise realisations.
    seed
        Master seed (trial ``i`` uses ``SeedSequence(seed).spawn`` child ``i``).
    calibration
        The two calibration planes.
    methods
        Method names (:data:`METHODS`, or any key of :data:`TP_METHODS`).
    config
        Replica settings (default :class:`ReplicaConfig`).
    correction_planes
        Planes of the explicit radial correction (``CMmatrix``).
    margin
        Valid-region margin of the two-plane cameras (px).
    runner
        Where the trials run (:class:`~planecal.sim.harness.Runner`; default in-process).

    Returns
    -------
    list[ErrorRow]
        One row per (plane, method), planes in increasing ``Z``.
    """
    cfg = ReplicaConfig() if config is None else config
    plan = _Plan(cfg, tuple(methods), tuple(calibration), tuple(correction_planes), margin)
    cells = _Cells()
    names = [plane_name(z) for z in cfg.planes_cm]
    for oc in _run_plan(_trial_3d, plan, trials, seed, runner):
        for m in methods:
            res = _failure_message(oc) if isinstance(oc, TrialFailure) else oc[m]
            for k, n in enumerate(names):
                if isinstance(res, str):
                    cells[(n, m)].failed(res)
                    continue
                err, dz, dxy = res[k]
                cells[(n, m)].add(err)
                cells[(n, m, "depth")].add(dz)
                cells[(n, m, "lateral")].add(dxy)
    rows = []
    for z, n in zip(cfg.planes_cm, names):
        for m in methods:
            c = cells[(n, m)].summary()
            rows.append(ErrorRow(float(z), m, c.mean, c.std, c.max, c.n_points, c.invalid, c.trials, c.failures,
                                 tuple(calibration), c.messages, cfg.describe(), cells[(n, m, "depth")].summary().mean,
                                 cells[(n, m, "lateral")].summary().mean))
    return rows


def _trial_pairs(plan: _Plan, rng: np.random.Generator, index: int) -> dict:
    """One realisation: per pair and method a failure message or the errors on every plane."""
    rep = simulate_replica(plan.config, rng)
    out = {}
    for z1, z2 in plan.pairs:
        cams, fails = _calibrate_all(rep, plan.methods, (plane_name(z1), plane_name(z2)), (), plan.margin)
        for m, msg in fails.items():
            out[(z1, z2, m)] = msg
        for m, cm in cams.items():
            out[(z1, z2, m)] = [_measure(*_stereo_errors(rep, cm, n)) for n in rep.plane_names]
    return out


def run_pairs(
    trials: int = 1,
    seed: int = 1994,
    *,
    pairs: Sequence[tuple[float, float]] | None = None,
    methods: Sequence[str] = ("TP1", "TP2", "TP2pers"),
    config: ReplicaConfig | None = None,
    margin: float = 60.0,
    runner: Runner | None = None,
) -> list[PairRow]:
    """E1: the implicit methods for pairs of calibration planes; 3-D error on every plane.

    ``pairs`` of plane positions (cm), default all 105 pairs of :data:`PLANES_CM` (nearer plane
    first). The same noise realisations serve all pairs. ``runner``: where the trials run.
    """
    cfg = ReplicaConfig() if config is None else config
    if pairs is None:
        pairs = list(combinations(cfg.planes_cm, 2))
    pairs = tuple((z1, z2) for z1, z2 in pairs)
    names = [plane_name(z) for z in cfg.planes_cm]
    plan = _Plan(cfg, tuple(methods), margin=margin, pairs=pairs)
    cells = _Cells()
    for oc in _run_plan(_trial_pairs, plan, trials, seed, runner):
        for z1, z2 in pairs:
            for m in methods:
                res = _failure_message(oc) if isinstance(oc, TrialFailure) else oc[(z1, z2, m)]
                for k, n in enumerate(names):
                    cells.record((z1, z2, n, m), res if isinstance(res, str) else res[k])
    rows = []
    for z1, z2 in pairs:
        for z, n in zip(cfg.planes_cm, names):
            for m in methods:
                c = cells[(z1, z2, n, m)].summary()
                rows.append(PairRow(float(z1), float(z2), float(z), m, c.mean, c.std, c.max, c.trials, c.failures,
                                    cfg.describe()))
    return rows


# ---------------------------------------------------------------------------------------------
# E3: number of calibration points
def _resampled(obs: Observations, calibration: Sequence[str], n_total: int) -> Observations:
    """The calibration views with ``ceil(n/2)`` and ``floor(n/2)`` evenly resampled points."""
    counts = (n_total - n_total // 2, n_total // 2)
    views = []
    for name, k in zip(calibration, counts):
        v = obs.views[obs.names.index(name)]
        idx = np.sort(even_subsample(v.object_points[:, :2], k))
        views.append(View(v.name, v.object_points[idx], v.image_points[idx], v.ids[idx],
                          world_from_board=v.world_from_board))
    return Observations(obs.image_size, views, obs.target, obs.units)


DEFAULT_POINT_COUNTS = (6, 8, 9, 10, 12, 14, 16, 18, 20, 24, 30, 40, 60, 100, 0)


def _trial_points(plan: _Plan, rng: np.random.Generator, index: int) -> dict:
    """One realisation: per point count and method a failure message or the errors on the test plane."""
    rep = simulate_replica(plan.config, rng)
    out = {}
    for n in plan.counts:
        sub = {}
        for c, obs in rep.observations.items():
            cal = _resampled(obs, plan.calibration, n) if n > 0 else _subset(obs, plan.calibration)
            others = [v for v in obs.views if v.name not in plan.calibration]
            sub[c] = Observations(obs.image_size, list(cal.views) + others, obs.target, obs.units)
        r2 = replace(rep, observations=sub)
        cams, fails = _calibrate_all(r2, plan.methods, plan.calibration, (), plan.margin)
        for m, msg in fails.items():
            out[(n, m)] = msg
        for m, cm in cams.items():
            out[(n, m)] = _measure(*_stereo_errors(r2, cm, plan.test_plane))
    return out


def run_points(
    trials: int = 3,
    seed: int = 1994,
    *,
    counts: Sequence[int] = DEFAULT_POINT_COUNTS,
    methods: Sequence[str] = ("TP2pers", "Classic", "Tsai"),
    calibration: Sequence[str] = ("Dis36", "Dis71"),
    test_plane: str = "Dis56",
    config: ReplicaConfig | None = None,
    margin: float = 60.0,
    runner: Runner | None = None,
) -> list[PointsRow]:
    """E3 (Fig. 7): 3-D error on ``test_plane`` against the number of calibration points.

    ``counts``: total numbers of calibration points over both planes (0 = all points). A
    method that rejects a count (too few points, a degenerate or pole-crossing fit) is counted
    as a failure for that count; the message is kept. ``runner``: where the trials run.
    """
    cfg = ReplicaConfig() if config is None else config
    plan = _Plan(cfg, tuple(methods), tuple(calibration), (), margin, counts=tuple(int(n) for n in counts),
                 test_plane=test_plane)
    cells = _Cells()
    for oc in _run_plan(_trial_points, plan, trials, seed, runner):
        for n in plan.counts:
            for m in methods:
                cells.record((n, m), _failure_message(oc) if isinstance(oc, TrialFailure) else oc[(n, m)])
    total = {c: sum(len(obs.views[obs.names.index(p)]) for p in calibration)
             for c, obs in simulate_replica(replace(cfg, sigma_px=0.0, z_sigma_mm=0.0)).observations.items()}
    rows = []
    for n in plan.counts:
        for m in methods:
            c = cells[(n, m)].summary()
            rows.append(PointsRow(n if n > 0 else min(total.values()), m, c.mean, c.std, c.max, c.trials, c.failures,
                                  c.messages, cfg.describe()))
    return rows


# ---------------------------------------------------------------------------------------------
# E5: generating image coordinates
def _plane_projection(rep: Replica, cams: dict, plane: str) -> tuple:
    """The errors of the generated image coordinates of a plane's points, both cameras pooled (:func:`_measure`)."""
    errs = []
    for c, cam in cams.items():
        v = rep.view(c, plane)
        uv = cam.project_world(rep.recorded_points(plane, v.ids))
        errs.append(np.linalg.norm(uv - v.image_points, axis=1))
    e = np.concatenate(errs)
    return _measure(e, int(np.sum(~np.isfinite(e))))


_trial_projection = partial(_trial_planes, per_plane=_plane_projection)


def run_projection(
    trials: int = 3,
    seed: int = 1994,
    *,
    calibration: Sequence[str] = ("Dis36", "Dis71"),
    methods: Sequence[str] = METHODS,
    config: ReplicaConfig | None = None,
    correction_planes: Sequence[str] = ("Dis58",),
    margin: float = 60.0,
    runner: Runner | None = None,
) -> list[ProjectionRow]:
    """E5 (Fig. 8): errors (px) of the generated image coordinates of all points of every plane.

    Each camera projects the recorded world points of every plane it sees
    (``project_world``: the two-plane projection through ``Bbar``, §2.6 / §3.7, or the explicit
    model with the radial cubic, B5); the error is the distance to the measured pixel.
    ``runner``: where the trials run.
    """
    cfg = ReplicaConfig() if config is None else config
    plan = _Plan(cfg, tuple(methods), tuple(calibration), tuple(correction_planes), margin)
    cells = _Cells()
    names = [plane_name(z) for z in cfg.planes_cm]
    for oc in _run_plan(_trial_projection, plan, trials, seed, runner):
        for m in methods:
            res = _failure_message(oc) if isinstance(oc, TrialFailure) else oc[m]
            for k, n in enumerate(names):
                cells.record((n, m), res if isinstance(res, str) else res[k])
    rows = []
    for z, n in zip(cfg.planes_cm, names):
        for m in methods:
            c = cells[(n, m)].summary()
            rows.append(ProjectionRow(float(z), m, c.mean, c.std, c.max, c.n_points - c.invalid, c.invalid, c.trials,
                                      c.failures, c.messages, cfg.describe()))
    return rows


# ---------------------------------------------------------------------------------------------
# conclusions
def _table(rows, value: str) -> dict:
    return {(r.plane_z_cm, r.method): getattr(r, value) for r in rows}


def _max_reduction(rows, a: str, b: str, value: str) -> float:
    """``max over planes of (value[b] - value[a])``: the paper's "maximum reduction" of ``a`` vs ``b``."""
    t = _table(rows, value)
    zs = sorted({r.plane_z_cm for r in rows})
    d = [t.get((z, b), math.nan) - t.get((z, a), math.nan) for z in zs]
    d = [x for x in d if np.isfinite(x)]
    return max(d) if d else math.nan


def _avg(rows, method: str, value: str, zs=None) -> float:
    v = [getattr(r, value) for r in rows if r.method == method and (zs is None or r.plane_z_cm in zs)]
    v = [x for x in v if np.isfinite(x)]
    return float(np.mean(v)) if v else math.nan


def _has(rows, *methods) -> bool:
    present = {r.method for r in rows if np.isfinite(r.mean_mm if hasattr(r, "mean_mm") else r.mean_px)}
    return all(m in present for m in methods)


def conclusions_3d(rows: Sequence[ErrorRow]) -> list[Conclusion]:
    """The paper's §V-B / §V-D conclusions on the 3-D error beside ours (same rows)."""
    out = []
    if _has(rows, "TP1", "TP2"):
        a, b = _avg(rows, "TP1", "mean_mm"), _avg(rows, "TP2", "mean_mm")
        out.append(Conclusion("TP2 beats TP1 (E1a)", "2nd-order mappings outperform 1st-order ones",
                              f"mean error over the planes TP1 {a:.3f} mm, TP2 {b:.3f} mm", b < a))
    if _has(rows, "TP2", "TP2pers"):
        cal = rows[0].calibration
        zc = sorted(float(s[3:]) for s in cal)
        far = [r.plane_z_cm for r in rows if r.method == "TP2" and not zc[0] <= r.plane_z_cm <= zc[1]]
        a, b = _avg(rows, "TP2", "mean_mm"), _avg(rows, "TP2pers", "mean_mm")
        txt = f"mean over all planes TP2 {a:.3f} mm, TP2pers {b:.3f} mm ({100 * (b / a - 1):+.1f} %)"
        if far:
            fa, fb = _avg(rows, "TP2", "mean_mm", far), _avg(rows, "TP2pers", "mean_mm", far)
            txt += f"; on the planes outside {cal[0]}-{cal[1]}: TP2 {fa:.3f}, TP2pers {fb:.3f} mm"
            ok = fb < fa
        else:
            txt += f"; no plane lies outside {cal[0]}-{cal[1]} (see the pair sweep)"
            ok = None
        out.append(Conclusion("perspectivity helps far from the calibration planes (E1b)",
                              "the constraints improve accuracy, especially far from the calibration planes", txt, ok))
    for other, key in (("Classic", "max_reduction_tp2pers_classic_mm"), ("Tsai", "max_reduction_tp2pers_tsai_mm")):
        if _has(rows, "TP2pers", other):
            red = _max_reduction(rows, "TP2pers", other, "max_mm")
            zs = sorted({r.plane_z_cm for r in rows})
            t = _table(rows, "max_mm")
            wins = sum(1 for z in zs if t[(z, "TP2pers")] < t[(z, other)])
            a, b = _avg(rows, "TP2pers", "max_mm"), _avg(rows, other, "max_mm")
            out.append(Conclusion(f"TP2pers beats {other} in maximum 3-D error",
                                  f"yes; largest reduction of the max error {PUBLISHED[key]:.2f} mm",
                                  f"max error averaged over the planes TP2pers {a:.3f} mm, {other} {b:.3f} mm; "
                                  f"TP2pers smaller on {wins}/{len(zs)} planes; largest reduction {red:.3f} mm",
                                  a < b))
    if _has(rows, "Mmatrix", "CMmatrix"):
        red = _max_reduction(rows, "CMmatrix", "Mmatrix", "max_mm")
        out.append(Conclusion("max reduction of the max error, C'M vs M",
                              f"{PUBLISHED['max_reduction_cm_m_mm']:.2f} mm (calibration planes Dis62, Dis71)",
                              f"{red:.3f} mm ({rows[0].calibration[0]}, {rows[0].calibration[1]})", red > 0))
    if _has(rows, "Classic", "Tsai"):
        a, b = _avg(rows, "Classic", "max_mm"), _avg(rows, "Tsai", "max_mm")
        am, bm = _avg(rows, "Classic", "mean_mm"), _avg(rows, "Tsai", "mean_mm")
        out.append(Conclusion("Classic beats Tsai", "Classic outperforms Tsai",
                              f"mean / max error over the planes: Classic {am:.3f} / {a:.3f} mm, "
                              f"Tsai {bm:.3f} / {b:.3f} mm", a < b))
    ms = [m for m in ("TP2pers", "Classic", "Tsai") if _has(rows, m)]
    if ms and all(np.isfinite(_avg(rows, m, "depth_mean_mm")) for m in ms):
        d = {m: (_avg(rows, m, "depth_mean_mm"), _avg(rows, m, "lateral_mean_mm")) for m in ms}
        out.append(Conclusion("the errors lie mainly in depth", "depth errors exceed lateral ones for all methods",
                              "mean |dZ| / |(dX, dY)| over the planes: "
                              + ", ".join(f"{m} {a:.3f} / {b:.3f} mm" for m, (a, b) in d.items()),
                              all(a > b for a, b in d.values())))
    if _has(rows, "TP2pers", "Classic", "Tsai"):
        z0 = min(r.plane_z_cm for r in rows)
        t = _table(rows, "mean_mm")
        v = [t[(z0, m)] for m in ("TP2pers", "Classic", "Tsai")]
        out.append(Conclusion("near the cameras the three methods are almost equal", "almost the same",
                              f"mean error at Z = {z0:g} cm: TP2pers {v[0]:.3f}, Classic {v[1]:.3f}, "
                              f"Tsai {v[2]:.3f} mm", None))
    return out


#: Relative excess of the mean 3-D error over the best pair's within which Dis36 + Dis71 counts as "the best".
BEST_PAIR_TOL = 0.02


def conclusions_pairs(rows: Sequence[PairRow]) -> list[Conclusion]:
    """E1 over the pair sweep: TP2 vs TP1, and TP2pers vs TP2 on planes outside the pair."""
    out = []
    methods = {r.method for r in rows}
    key = {(r.z1_cm, r.z2_cm, r.plane_z_cm, r.method): r for r in rows}
    pairs = sorted({(r.z1_cm, r.z2_cm) for r in rows})
    if {"TP1", "TP2"} <= methods:
        w = [np.nanmean([key[(a, b, z, "TP2")].mean_mm for z in {r.plane_z_cm for r in rows}])
             < np.nanmean([key[(a, b, z, "TP1")].mean_mm for z in {r.plane_z_cm for r in rows}]) for a, b in pairs]
        out.append(Conclusion("TP2 beats TP1 (E1a)", "2nd order better than 1st order",
                              f"TP2 has the smaller mean error for {sum(w)}/{len(pairs)} pairs", sum(w) == len(pairs)))
    if {"TP2", "TP2pers"} <= methods:
        ratios_far, ratios_in = [], []
        for (a, b, z, m), r in key.items():
            if m != "TP2":
                continue
            p = key[(a, b, z, "TP2pers")]
            if not (np.isfinite(r.mean_mm) and np.isfinite(p.mean_mm)):
                continue
            (ratios_in if a <= z <= b else ratios_far).append(p.mean_mm / r.mean_mm)
        if ratios_far:
            gf = float(np.exp(np.mean(np.log(ratios_far))))
            gi = float(np.exp(np.mean(np.log(ratios_in)))) if ratios_in else math.nan
            better = float(np.mean(np.array(ratios_far) < 1))
            out.append(Conclusion("perspectivity helps far from the calibration planes (E1b)",
                                  "the constraints improve accuracy, especially far from the calibration planes",
                                  f"TP2pers/TP2 mean-error ratio: geometric mean {gf:.3f} on planes outside the pair "
                                  f"({100 * better:.0f} % of {len(ratios_far)} cases below 1), {gi:.3f} between",
                                  gf < 1 and gf < gi))
    wide = (float(min(PLANES_CM)), float(max(PLANES_CM)))
    for m in sorted(methods):
        tot = {(a, b): np.nanmean([key[(a, b, z, m)].mean_mm for z in {r.plane_z_cm for r in rows}])
               for a, b in pairs}
        tot = {k: v for k, v in tot.items() if np.isfinite(v)}
        if not tot:
            continue
        best = min(tot, key=tot.get)
        rank = sorted(tot, key=tot.get).index(wide) + 1 if wide in tot else None
        if rank is None:
            ours = f"best pair Dis{best[0]:g} + Dis{best[1]:g} ({tot[best]:.3f} mm); Dis36 + Dis71 not swept"
            ok = None
        else:
            excess = tot[wide] / tot[best] - 1.0
            ours = (f"best pair Dis{best[0]:g} + Dis{best[1]:g} ({tot[best]:.3f} mm); Dis36 + Dis71 "
                    f"{tot[wide]:.3f} mm, rank {rank}/{len(tot)}, {100 * excess:+.1f} % (agreement: within "
                    f"{100 * BEST_PAIR_TOL:.0f} %)")
            ok = bool(excess <= BEST_PAIR_TOL) if m in ("TP2pers", "Classic", "Tsai") else None
        out.append(Conclusion(f"Dis36 + Dis71 is the best calibration pair, {m}",
                              "Dis36 + Dis71 best for TP2pers, Classic and Tsai", ours, ok))
    return out


def conclusions_points(rows: Sequence[PointsRow]) -> list[Conclusion]:
    """E3: minimum numbers of points, saturation beyond 18 points, Classic least affected."""
    out = []
    methods = list(dict.fromkeys(r.method for r in rows))
    for m in methods:
        mine = sorted((r for r in rows if r.method == m), key=lambda r: r.n_points)
        ok = [r.n_points for r in mine if r.trials > 0 and np.isfinite(r.mean_mm)]
        pub = PUBLISHED["min_points"].get(m)
        if ok:
            out.append(Conclusion(f"minimum number of calibration points, {m}",
                                  "-" if pub is None else str(pub),
                                  f"smallest tested count that calibrates: {min(ok)}", None if pub is None else
                                  min(ok) >= pub))
    full = max((r.n_points for r in rows), default=0)
    few = sorted({r.n_points for r in rows if 10 <= r.n_points <= 14})
    rel = {}
    for m in methods:
        t = {r.n_points: r.mean_mm for r in rows if r.method == m}
        if few and np.isfinite(t.get(full, math.nan)) and all(np.isfinite(t.get(n, math.nan)) for n in few):
            rel[m] = float(np.mean([t[n] / t[full] for n in few]))
    if "Classic" in rel and len(rel) > 1:
        out.append(Conclusion("Classic is the least affected by few points", "yes",
                              f"mean error at {few[0]}-{few[-1]} points relative to all points: "
                              + ", ".join(f"{m} {v:.2f}x" for m, v in rel.items()),
                              min(rel, key=rel.get) == "Classic"))
    sat = PUBLISHED["saturation_points"]
    for m in methods:
        mine = {r.n_points: r for r in rows if r.method == m}
        big = [n for n in mine if n >= sat and np.isfinite(mine[n].mean_mm)]
        if sat in mine and big and np.isfinite(mine[sat].mean_mm):
            best = min(mine[n].mean_mm for n in big)
            out.append(Conclusion(f"no improvement beyond {sat} points, {m}", f"saturates at {sat}",
                                  f"mean error at {sat}: {mine[sat].mean_mm:.3f} mm, best at >= {sat}: {best:.3f} mm "
                                  f"(ratio {mine[sat].mean_mm / best:.2f})", mine[sat].mean_mm / best < 1.25))
    return out


def conclusions_projection(rows: Sequence[ProjectionRow]) -> list[Conclusion]:
    """E5: TP2pers against Classic, Tsai and TP2 (no constraints) in maximum projection error."""
    out = []
    for a, b, key in (("TP2pers", "Classic", "proj_reduction_classic_px"),
                      ("TP2pers", "Tsai", "proj_reduction_tsai_px"),
                      ("TP2pers", "TP2", "proj_reduction_constraints_px")):
        if _has(rows, a, b):
            red = _max_reduction(rows, a, b, "max_px")
            zs = sorted({r.plane_z_cm for r in rows})
            t = _table(rows, "max_px")
            wins = sum(1 for z in zs if t[(z, a)] < t[(z, b)])
            ma, mb = _avg(rows, a, "max_px"), _avg(rows, b, "max_px")
            label = "the constraints reduce the max projection error" if b == "TP2" else \
                f"{a} beats {b} in maximum projection error"
            out.append(Conclusion(label, f"yes; largest reduction of the max error {PUBLISHED[key]:.2f} px",
                                  f"max error averaged over the planes {a} {ma:.3f} px, {b} {mb:.3f} px; {a} smaller "
                                  f"on {wins}/{len(zs)} planes; largest reduction {red:.3f} px", ma < mb))
    return out


# ---------------------------------------------------------------------------------------------
# output
def csv_table(rows: Sequence) -> tuple[list[str], list[list]]:
    """CSV columns (``type(rows[0]).CSV_COLUMNS``) and records of experiment rows."""
    cols = list(type(rows[0]).CSV_COLUMNS)
    return cols, [[getattr(r, c) for c in cols] for r in rows]


def to_csv(rows: Sequence, path: str | os.PathLike | None = None, *, force: bool = False) -> str:
    """CSV text of experiment rows (columns ``type(rows[0]).CSV_COLUMNS``); written atomically to ``path``.

    :class:`ErrorRow`: exactly ``plane_z_cm,method,mean_mm,std_mm,max_mm`` (mm). An existing
    file is replaced only with ``force`` (:class:`~planecal.OutputExistsError` otherwise).
    Failed entries (no successful trial) have empty numbers
    (:func:`~planecal.sim.harness.write_csv`).
    """
    if not rows:
        raise InputError("no rows to write")
    header, records = csv_table(rows)
    return write_csv(header, records, path, force=force)


def _grid(rows, key_row: str, value: str, unit: str, digits: int = 3) -> list[str]:
    methods = list(dict.fromkeys(r.method for r in rows))
    keys = list(dict.fromkeys(getattr(r, key_row) for r in rows))
    t = {(getattr(r, key_row), r.method): getattr(r, value) for r in rows}
    w = max(9, max(len(m) for m in methods) + 1)
    head = f"{key_row:>10} |" + "".join(f"{m:>{w}}" for m in methods)
    lines = [f"{value} ({unit})", head, "-" * len(head)]
    for k in keys:
        cells = []
        for m in methods:
            v = t.get((k, m), math.nan)
            cells.append(f"{v:>{w}.{digits}f}" if np.isfinite(v) else f"{'fail':>{w}}")
        lines.append(f"{k:>10g} |" + "".join(cells))
    return lines


def _conclusion_lines(cons: Sequence[Conclusion]) -> list[str]:
    lines = ["", "published conclusions (Wei & Ma 1994 §V) and ours:"]
    for c in cons:
        mark = {True: "agrees", False: "DISAGREES", None: "-"}[c.agrees]
        lines.append(f"* {c.label}: paper {c.paper}; ours {c.ours} [{mark}]")
    return lines


def _failure_lines(rows) -> list[str]:
    key_name = "n_points" if rows and isinstance(rows[0], PointsRow) else "plane_z_cm"
    seen: dict[str, tuple[list, list]] = {}
    for r in rows:
        if r.failures:
            keys, msgs = seen.setdefault(r.method, ([], []))
            keys.append(f"{getattr(r, key_name):g}")
            msgs.extend(m for m in r.messages if m not in msgs)
    unit = "points" if key_name == "n_points" else "cm"
    return [f"! {m} failed at {', '.join(k)} {unit} ({'; '.join(msg)})" for m, (k, msg) in seen.items()]


def format_table(rows: Sequence) -> str:
    """Text tables of experiment rows and the paper's conclusions beside ours."""
    if not rows:
        return "(no rows)"
    r0 = rows[0]
    if isinstance(r0, ErrorRow):
        lines = [f"3-D reconstruction error per plane (calibration planes {r0.calibration[0]}, {r0.calibration[1]}; "
                 f"{r0.trials} trial(s); per-trial statistics averaged over the trials)", r0.setup]
        for v in ("mean_mm", "std_mm", "max_mm"):
            lines += [""] + _grid(rows, "plane_z_cm", v, "mm")
        lines += _failure_lines(rows) + _conclusion_lines(conclusions_3d(rows))
        return "\n".join(lines)
    if isinstance(r0, PointsRow):
        lines = ["3-D error on the test plane against the total number of calibration points (both planes)", r0.setup]
        for v in ("mean_mm", "std_mm", "max_mm"):
            lines += [""] + _grid(rows, "n_points", v, "mm")
        lines += _failure_lines(rows) + _conclusion_lines(conclusions_points(rows))
        return "\n".join(lines)
    if isinstance(r0, ProjectionRow):
        lines = ["errors of the generated image coordinates per plane (both cameras pooled)", r0.setup]
        for v in ("mean_px", "std_px", "max_px"):
            lines += [""] + _grid(rows, "plane_z_cm", v, "px")
        inv = {r.method: 0 for r in rows}
        for r in rows:
            inv[r.method] += r.invalid
        if any(inv.values()):
            lines.append("invalid projections (outside the valid region): "
                         + ", ".join(f"{m} {n}" for m, n in inv.items() if n))
        lines += _failure_lines(rows) + _conclusion_lines(conclusions_projection(rows))
        return "\n".join(lines)
    if isinstance(r0, PairRow):
        pairs = sorted({(r.z1_cm, r.z2_cm) for r in rows})
        methods = list(dict.fromkeys(r.method for r in rows))
        zs = sorted({r.plane_z_cm for r in rows})
        key = {(r.z1_cm, r.z2_cm, r.plane_z_cm, r.method): r for r in rows}
        head = f"{'pair':>12} |" + "".join(f"{m + ' mean':>14}{m + ' max':>13}" for m in methods)
        lines = ["E1: 3-D error averaged over the 15 planes, per calibration pair (mm)", r0.setup, head,
                 "-" * len(head)]
        for a, b in pairs:
            s = f"{f'{a:g}+{b:g}':>12} |"
            for m in methods:
                mean = np.nanmean([key[(a, b, z, m)].mean_mm for z in zs])
                mx = np.nanmean([key[(a, b, z, m)].max_mm for z in zs])
                s += f"{mean:>14.3f}{mx:>13.3f}"
            lines.append(s)
        lines += _conclusion_lines(conclusions_pairs(rows))
        return "\n".join(lines)
    raise InputError(f"no table format for {type(r0).__name__}")


# ---------------------------------------------------------------------------------------------
# registration with `planecal simulate`
#: Calibration pairs of the ``weima1994-pairs`` experiment (cm): wide, near, far and close pairs.
DEFAULT_PAIRS = ((36, 71), (36, 56), (36, 48), (36, 40), (44, 52), (48, 56), (52, 60), (56, 71), (62, 71), (68, 71))


def _register() -> dict[str, Experiment]:
    def exp(name, description, run):
        return Experiment(name, description, run, format_table, csv_table)

    exps = {}
    for variant, suffix in (("decentered", ""), ("radial", "-radial")):
        cfg = VARIANTS[variant]
        note = "" if not suffix else " (pure radial replica: Classic/Tsai are the generating model)"
        exps[f"weima1994-3d{suffix}"] = exp(
            f"weima1994-3d{suffix}",
            "E1/E2 (Fig. 6): 3-D error per plane, TP1 TP2 TP2pers Classic Tsai Mmatrix CMmatrix, "
            "calibration planes Dis36+Dis71" + note,
            lambda trials=3, seed=1994, runner=None, cfg=cfg: run_3d(trials, seed, config=cfg, runner=runner),
        )
        exps[f"weima1994-points{suffix}"] = exp(
            f"weima1994-points{suffix}",
            "E3 (Fig. 7): 3-D error on Dis56 vs the number of calibration points on Dis36+Dis71" + note,
            lambda trials=3, seed=1994, runner=None, cfg=cfg: run_points(trials, seed, config=cfg, runner=runner),
        )
        exps[f"weima1994-projection{suffix}"] = exp(
            f"weima1994-projection{suffix}",
            "E5 (Fig. 8): errors of the generated image coordinates (px) per plane" + note,
            lambda trials=3, seed=1994, runner=None, cfg=cfg: run_projection(trials, seed, config=cfg, runner=runner),
        )
    exps["weima1994-pairs"] = exp(
        "weima1994-pairs",
        "E1: TP1, TP2, TP2pers for 10 calibration pairs; 3-D error on all planes",
        lambda trials=1, seed=1994, runner=None: run_pairs(trials, seed, pairs=DEFAULT_PAIRS, runner=runner),
    )
    exps["weima1994-explicit"] = exp(
        "weima1994-explicit",
        "E3 of the explicit method (Fig. 5): Mmatrix, CMmatrix (Dis58 correction), Classic; planes Dis62+Dis71",
        lambda trials=3, seed=1994, runner=None: run_3d(trials, seed, calibration=("Dis62", "Dis71"),
                                                        methods=("Mmatrix", "CMmatrix", "Classic"), runner=runner),
    )
    return exps


#: ``planecal simulate`` names -> :class:`~planecal.sim.harness.Experiment` (``weima1994-3d``,
#: ``-points``, ``-projection`` on the default replica, the same with ``-radial`` on the pure
#: radial replica, ``weima1994-pairs`` and ``weima1994-explicit``).
EXPERIMENTS: dict[str, Experiment] = _register()
