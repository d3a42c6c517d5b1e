"""Multi-camera rig calibration from views of a planar target (Ueshiba & Tomita 2003).

Pipeline of :func:`calibrate_rig` (docs/methods/factorization.md):

1. **Homographies** of every (camera, board pose) view: normalised DLT + robust LM.
2. **Visibility graph** cameras x frames (a frame = a board pose, identified by the view name
   in every camera). It must be connected.
3. **Initialisation** (``method="factorization"``, the paper's L-proposed):

   a. the largest *complete block* (a set of >= 2 cameras and the >= 3 frames all of them see,
      maximising the number of homographies ``|cameras| x |frames|``; exhaustive over camera
      subsets up to 12 cameras, greedy beyond) is factorised by
      :func:`planecal.solvers.factorization.factorize_homographies` (rank-4 SVD of the rescaled
      measurement matrix, metric upgrade);
   b. **growth**: repeatedly (i) every frame seen by a calibrated camera gets its pose from the
      plane-pose formula (docs/methods/baselines.md §B2) with that camera's K, averaged over the calibrated
      cameras that see it; (ii) every uncalibrated camera seeing known frames is calibrated by
      the better (lower reprojection RMS on those frames) of: *resection from known planes*
      (linear DLT of ``P`` from ``H_j ~ P A_j``, ``A_j`` the 4x3 plane matrix, >= 2 known frames),
      and *Zhang's closed form on its own views* (>= 3 views) followed by B2 pose averaging over
      the known frames;
   c. **fallback**: if the factorisation fails (non-positive-definite IAC of near-parallel
      poses, no complete block of >= 2 cameras, singular upgrade), the growth starts instead from
      a single camera calibrated by Zhang's closed form (per-camera Zhang + plane-pose chaining);
      the result records it in ``init["fallback"]``.

   ``method="smz"``: the baseline of :mod:`planecal.solvers.smz` (per camera Zhang + bundle, B2
   relative poses along a maximum spanning tree).

   A rig with a wide-angle camera (``family == "wide"``: no homographies of raw fisheye points)
   is started camera by camera instead, with either method: each camera calibrated alone by
   :func:`~planecal.solvers.single.calibrate` (its own model's initialisation,
   docs/methods/wide_angle.md), relative poses averaged along a maximum spanning tree
   (:func:`_initialize_per_camera`).
4. **Joint refinement** (NL-proposed, eq. 16): :class:`~planecal.solvers.bundle.BundleProblem`
   with every camera's intrinsics (model options as in :func:`~planecal.solvers.single.calibrate`,
   skew and aspect free by default as in the paper), all camera poses ``cam_from_ref`` except the
   reference (gauge), all board poses ``ref_from_board`` (Schur-eliminated), optional board-point
   refinement, robust loss; standard deviations from ``sigma0^2 (J^T J)^-1``.

Frames: ``X_cam = R X_ref + t`` (``cam_from_ref``); the reference camera's frame is the rig
frame. Board poses ``ref_from_board``. Lengths in board units (e.g. mm), pixels with the centre
of the top-left pixel at (0, 0).
"""

from __future__ import annotations

import itertools
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ConvergenceError, DegenerateGeometryError, FileFormatError, InputError, PlanecalError
from .._perf import single_threaded_blas
from .._util import check_bool, read_json
from ..geometry.homography import HomographyFit, estimate_homographies
from ..geometry.pose import Pose
from ..geometry.rotation import left_jacobian_inverse, nearest_rotation, rotvec_from_R
from ..models.base import get_model
from ..models.camera import Camera, PosedCamera
from ..observations import RIG_OBSERVATIONS_FORMAT, Observations, RigObservations
from ..observations import VERSION as OBSERVATIONS_VERSION
from ..optim.lm import LMOptions
from ..optim.loss import make_loss
from .bundle import BundleProblem, BundleSolution, BundleState, CameraBlock, solve_bundle
from .factorization import FactorizationResult, _rq_camera, factorize_homographies, image_normalizer
from .known_intrinsics import KnownIntrinsics, PriorBundleProblem, as_known_intrinsics, rescale_sigma0
from .multistart import plausible
from .plane_pose import poses_from_homographies, relative_pose_average
from .pose_graph import average_rig_poses, pnp_poses
from .results import quality_warnings, write_result_json
from .single import calibrate, check_common_options, check_fix, check_views, select_model
from .smz import average_poses, camera_block, smz_initialize
from .zhang_iac import zhang_intrinsics

__all__ = [
    "RIG_RESULT_FORMAT",
    "RIG_FORMAT",
    "RIG_VERSION",
    "RigCamera",
    "RigResult",
    "RigInit",
    "PoseCovariance",
    "pose_covariance",
    "DisconnectedRigError",
    "UnmatchedFramesError",
    "calibrate_rig",
    "initialize_rig",
    "complete_block",
    "visibility_components",
]

RIG_RESULT_FORMAT = "planecal-rig"
#: Deprecated name of :data:`RIG_RESULT_FORMAT` (it collided with the rig observations' format).
RIG_FORMAT = RIG_RESULT_FORMAT
RIG_VERSION = 1
_MODEL_OPTIONS = ("distortion", "model", "skew", "fix_aspect", "fix_principal_point", "fix")


class DisconnectedRigError(DegenerateGeometryError):
    """The camera-frame visibility graph has several components (relative poses undetermined).

    Attributes
    ----------
    components
        Camera names of every connected component.
    """

    def __init__(self, message: str, components: list[list[str]], hint: str | None = None) -> None:
        super().__init__(message, hint)
        self.components = [list(c) for c in components]


class UnmatchedFramesError(InputError):
    """No frame (view name) is shared by two cameras: the views cannot be matched across cameras."""


# =============================================================================== results
@dataclass
class RigCamera:
    """One calibrated camera of a rig.

    Attributes
    ----------
    name
        Camera name.
    camera
        Intrinsics (:class:`~planecal.models.Camera`: model, parameters, image size).
    std
        Standard deviation of every model parameter by name (0 for fixed parameters).
    free_names, covariance
        Estimated parameters and their covariance (sigma0^2 scaled).
    rms
        Reprojection RMS of this camera (pixels, ``sqrt(sum |r|^2 / n_points)``).
    n_points
        Number of image points of this camera.
    view_names, per_view_rms
        Frames seen by this camera and the RMS of each view (pixels).
    residuals
        Per view (N_v, 2) residuals ``projected - measured`` (pixels).
    options
        The model options used for this camera.
    """

    name: str
    camera: Camera
    std: dict[str, float]
    free_names: list[str]
    covariance: np.ndarray
    rms: float
    n_points: int
    view_names: list[str]
    per_view_rms: np.ndarray
    residuals: list[np.ndarray] = field(default_factory=list)
    options: dict = field(default_factory=dict)

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        return self.camera.K

    @property
    def dist(self) -> np.ndarray:
        """Distortion coefficients in OpenCV order (see :attr:`~planecal.models.Camera.dist`)."""
        return self.camera.dist

    @property
    def params(self) -> dict[str, float]:
        return dict(zip(self.camera.param_names, self.camera.params.tolist()))

    @property
    def image_size(self) -> tuple[int, int]:
        return self.camera.image_size

    def to_dict(self) -> dict:
        return {
            "camera": self.camera.to_dict(),
            "K": self.K.tolist(),
            **({"dist": self.dist.tolist()} if self.camera.has_opencv_dist else {}),
            "image_size": list(self.camera.image_size),
            "std": self.std,
            "free_parameters": self.free_names,
            "covariance": self.covariance.tolist(),
            "rms": self.rms,
            "n_points": self.n_points,
            "options": self.options,
            "views": [
                {"name": n, "rms": float(r), "residuals": np.round(res, 6).tolist()}
                for n, r, res in zip(self.view_names, self.per_view_rms, self.residuals)
            ],
        }

    @classmethod
    def from_dict(cls, name: str, d: dict) -> RigCamera:
        cam = Camera.from_dict(d["camera"])
        free = list(d["free_parameters"])
        views = d.get("views", [])
        return cls(
            name=name,
            camera=cam,
            std={k: float(v) for k, v in d["std"].items()},
            free_names=free,
            covariance=np.asarray(d["covariance"], dtype=np.float64).reshape(len(free), len(free)),
            rms=float(d["rms"]),
            n_points=int(d["n_points"]),
            view_names=[v["name"] for v in views],
            per_view_rms=np.array([v["rms"] for v in views], dtype=np.float64),
            residuals=[np.asarray(v.get("residuals", []), dtype=np.float64).reshape(-1, 2) for v in views],
            options=d.get("options", {}),
        )


@dataclass
class RigResult:
    """Calibration of a camera rig.

    Attributes
    ----------
    cameras
        Camera name -> :class:`RigCamera` (``.K``, ``.dist``, ``.std``, ``.camera``).
    reference
        Name of the reference camera; its frame is the rig frame.
    cam_from_ref
        Camera name -> :class:`~planecal.geometry.Pose` ``X_cam = R X_ref + t`` (board units).
    std
        Camera name -> standard deviations of the extrinsics: ``rotvec_deg`` (3, of the
        Rodrigues vector of ``cam_from_ref.R``, degrees), ``t`` (3, board units), ``center`` (3,
        camera centre in the rig frame, board units). Zero for the reference (gauge).
    extrinsic_cov
        Camera name -> (6, 6) covariance of ``(rotvec [rad], t)`` of ``cam_from_ref``.
    frames
        Frame name -> ``ref_from_board``.
    frame_std
        Frame name -> (6,) standard deviations: rotation increment (rad, about the rig axes)
        and translation (board units).
    frame_rms
        Frame name -> reprojection RMS over all cameras that see it (pixels).
    rms
        Overall reprojection RMS, ``sqrt(sum |r|^2 / n_points)`` over all cameras (pixels).
    sigma0, redundancy
        A-posteriori standard deviation of unit weight (NaN without a refinement; ``null`` in the
        file) and degrees of freedom.
    iterations, converged, stop_reason
        Optimiser record of the joint refinement (0 / True / "not refined" without one).
    init
        Initialisation diagnostics (method, complete block, sigma5/sigma4, singular values,
        IAC test, fallback, how each camera and frame was added).
    initial
        The initial (linear) solution: per camera ``params`` and ``cam_from_ref``.
    outliers
        ``(camera, frame, point index, residual norm px)`` of points with a residual above
        3 sigma0 per coordinate (reported, not removed).
    options
        The options of the call.
    method
        ``"factorization"`` or ``"smz"``.
    board, board_std
        Refined board points and their standard deviations (board refinement), else None.
    warnings
        Reasons not to trust the numbers although the refinement converged, per camera
        (:func:`~planecal.solvers.results.quality_warnings`); saved in the file.
    observations
        The rig observations the result was computed from, saved in the file so that everything
        in the result can be recomputed from it (residual vectors at their image positions,
        coverage, the full joint covariance of :func:`planecal.projection_uncertainty`;
        docs/report.md). None in files written before they were saved.
    """

    cameras: dict[str, RigCamera]
    reference: str
    cam_from_ref: dict[str, Pose]
    std: dict[str, dict[str, list[float]]]
    extrinsic_cov: dict[str, np.ndarray]
    frames: dict[str, Pose]
    frame_std: dict[str, np.ndarray]
    frame_rms: dict[str, float]
    rms: float
    sigma0: float
    redundancy: int
    iterations: int
    converged: bool
    stop_reason: str
    init: dict = field(default_factory=dict)
    initial: dict = field(default_factory=dict)
    outliers: list[tuple[str, str, int, float]] = field(default_factory=list)
    options: dict = field(default_factory=dict)
    method: str = "factorization"
    board: np.ndarray | None = None
    board_std: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    observations: RigObservations | None = None

    # ------------------------------------------------------------------ convenience
    @property
    def camera_names(self) -> list[str]:
        return list(self.cameras)

    @property
    def frame_names(self) -> list[str]:
        return list(self.frames)

    @property
    def fixed_intrinsics(self) -> list[str]:
        """Cameras whose intrinsics were given (``intrinsics=``) and kept fixed."""
        return [n for n, k in self.options.get("intrinsics", {}).items() if k.get("fixed")]

    @property
    def camera_rms(self) -> dict[str, float]:
        """Per camera reprojection RMS (pixels)."""
        return {n: c.rms for n, c in self.cameras.items()}

    def relative_pose(self, a: str, b: str) -> Pose:
        """``a_from_b = cam_from_ref[a] @ cam_from_ref[b]^-1``.

        For a stereo pair ``relative_pose(right, left)`` is OpenCV's ``(R, T)`` of
        ``cv2.stereoCalibrate`` (``X_right = R X_left + T``).
        """
        for n in (a, b):
            if n not in self.cam_from_ref:
                raise InputError(f"no camera named {n!r} in the rig (cameras: {', '.join(self.cameras)})")
        return self.cam_from_ref[a] @ self.cam_from_ref[b].inverse()

    def posed_camera(self, name: str) -> PosedCamera:
        """The camera with its pose in the rig frame (line-of-sight interface)."""
        if name not in self.cameras:
            raise InputError(f"no camera named {name!r} in the rig (cameras: {', '.join(self.cameras)})")
        return PosedCamera(self.cameras[name].camera, self.cam_from_ref[name])

    def paper_extrinsics(self, name: str) -> dict[str, list[float]]:
        """Ueshiba's parametrisation (docs/conventions.md §2.1): centre ``t_i`` and ``theta_i`` (deg) of the
        camera-to-world rotation ``R_i = R_cv^T``, with standard deviations."""
        p = self.cam_from_ref[name]
        s = self.std[name]
        return {
            "t": p.centre.tolist(),
            "t_std": list(s["center"]),
            "theta_deg": np.degrees(rotvec_from_R(p.R.T)).tolist(),
            "theta_std_deg": list(s["rotvec_deg"]),
        }

    # ------------------------------------------------------------------ file
    def to_dict(self) -> dict:
        d = {
            "format": RIG_RESULT_FORMAT,
            "version": RIG_VERSION,
            "method": self.method,
            "reference": self.reference,
            "cameras": {n: c.to_dict() for n, c in self.cameras.items()},
            "cam_from_ref": {n: p.to_dict() for n, p in self.cam_from_ref.items()},
            "extrinsics_std": self.std,
            "extrinsics_cov": {n: np.asarray(c).tolist() for n, c in self.extrinsic_cov.items()},
            "frames": {
                n: {"ref_from_board": p.to_dict(), "std": np.asarray(self.frame_std[n]).tolist(),
                    "rms": float(self.frame_rms[n])}
                for n, p in self.frames.items()
            },
            "rms": self.rms,
            "sigma0": self.sigma0 if np.isfinite(self.sigma0) else None,  # None: not refined
            "redundancy": self.redundancy,
            "iterations": self.iterations,
            "converged": self.converged,
            "stop_reason": self.stop_reason,
            "init": self.init,
            "initial": self.initial,
            "outliers": [list(o) for o in self.outliers],
            "options": self.options,
            "warnings": list(self.warnings),
        }
        if self.board is not None:
            d["board"] = {"points": self.board.tolist(), "std": self.board_std.tolist()}
        if self.observations is not None:
            d["observations"] = self.observations.to_dict()
        return d

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write the result as a ``planecal-rig`` JSON file atomically (refuses to overwrite unless ``force``)."""
        return write_result_json(path, self.to_dict(), force=force)

    @classmethod
    def from_dict(cls, d: dict, where: str = "rig result") -> RigResult:
        """Read a ``planecal-rig`` dictionary (see :meth:`to_dict`)."""
        if not isinstance(d, dict) or d.get("format") != RIG_RESULT_FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise FileFormatError(f"{where}: format is {got!r}, expected {RIG_RESULT_FORMAT!r}")
        if d.get("version") != RIG_VERSION:
            raise FileFormatError(f"{where}: unsupported {RIG_RESULT_FORMAT} version {d.get('version')!r}")
        try:
            cams = {n: RigCamera.from_dict(n, c) for n, c in d["cameras"].items()}
            frames = d["frames"]
            board = d.get("board")
            return cls(
                cameras=cams,
                reference=str(d["reference"]),
                cam_from_ref={n: Pose.from_dict(p) for n, p in d["cam_from_ref"].items()},
                std={n: {k: [float(x) for x in v] for k, v in s.items()} for n, s in d["extrinsics_std"].items()},
                extrinsic_cov={
                    n: np.asarray(c, dtype=np.float64).reshape(6, 6) for n, c in d["extrinsics_cov"].items()
                },
                frames={n: Pose.from_dict(f["ref_from_board"]) for n, f in frames.items()},
                frame_std={n: np.asarray(f["std"], dtype=np.float64).reshape(6) for n, f in frames.items()},
                frame_rms={n: float(f["rms"]) for n, f in frames.items()},
                rms=float(d["rms"]),
                sigma0=float("nan") if d["sigma0"] is None else float(d["sigma0"]),
                redundancy=int(d["redundancy"]),
                iterations=int(d["iterations"]),
                converged=bool(d["converged"]),
                stop_reason=str(d["stop_reason"]),
                init=d.get("init", {}),
                initial=d.get("initial", {}),
                outliers=[tuple(o) for o in d.get("outliers", [])],
                options=d.get("options", {}),
                method=str(d.get("method", "factorization")),
                board=None if board is None else np.asarray(board["points"], dtype=np.float64),
                board_std=None if board is None else np.asarray(board["std"], dtype=np.float64),
                warnings=[str(w) for w in d.get("warnings", [])],  # absent in older files: none
                observations=_embedded_rig_observations(d, where),
            )
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise FileFormatError(f"{where}: malformed rig result ({type(exc).__name__}: {exc})") from None

    @classmethod
    def load(cls, path: str | os.PathLike) -> RigResult:
        """Read a file written by :meth:`save`."""
        return cls.from_dict(read_json(path), str(path))


def _embedded_rig_observations(d: dict, where: str) -> RigObservations | None:
    """The rig observations saved in a rig result (field ``observations``, a rig observations
    document with its own ``format`` and ``version``), or None for files written without them."""
    block = d.get("observations")
    if block is None:
        return None
    if not isinstance(block, dict) or block.get("format") != RIG_OBSERVATIONS_FORMAT:
        got = block.get("format") if isinstance(block, dict) else type(block).__name__
        raise FileFormatError(f"{where}: the saved observations have format {got!r}, expected "
                              f"{RIG_OBSERVATIONS_FORMAT!r}")
    if block.get("version") != OBSERVATIONS_VERSION:
        raise FileFormatError(f"{where}: unsupported version {block.get('version')!r} of the saved observations")
    cams = block.get("cameras")
    if not isinstance(cams, dict) or not cams:
        raise FileFormatError(f"{where}: the saved observations need a non-empty 'cameras' object")
    return RigObservations({k: Observations.from_dict(v, f"{where}: observations of camera {k!r}")
                            for k, v in cams.items()})


# =============================================================================== data
@dataclass
class _RigData:
    names: list[str]
    frames: list[str]
    obs: list[Observations]
    vis: np.ndarray  # (C, F) bool
    view_of: dict[tuple[int, int], int]  # (camera, frame) -> view index within the camera
    H: list[np.ndarray]  # per camera (V_c, 3, 3)
    hfit: list[HomographyFit]
    board_xy: np.ndarray
    padded: list[tuple[np.ndarray, np.ndarray, np.ndarray]]  # per camera obj (V,P,3), img (V,P,2), mask (V,P)

    def frame_idx(self, c: int) -> np.ndarray:
        fi = {n: j for j, n in enumerate(self.frames)}
        return np.array([fi[n] for n in self.obs[c].names], dtype=np.int64)


def _as_rig(observations) -> RigObservations:
    if isinstance(observations, RigObservations):
        return observations
    if isinstance(observations, Mapping):
        for k, v in observations.items():
            if not isinstance(v, Observations):
                raise InputError(f"camera {k!r}: expected Observations, got {type(v).__name__}")
        return RigObservations(dict(observations))
    raise InputError(
        "calibrate_rig expects RigObservations or a dict camera name -> Observations, "
        f"got {type(observations).__name__}"
    )


def visibility_components(vis: np.ndarray) -> list[np.ndarray]:
    """Connected components of the camera-frame graph, as arrays of camera indices."""
    C = vis.shape[0]
    left = set(range(C))
    comps = []
    while left:
        start = min(left)
        cams = np.zeros(C, bool)
        cams[start] = True
        while True:
            fr = vis[cams].any(0)
            new = vis[:, fr].any(1) | cams
            if (new == cams).all():
                break
            cams = new
        idx = np.flatnonzero(cams)
        comps.append(idx)
        left -= set(idx.tolist())
    return comps


def _prepare(rig: RigObservations) -> _RigData:
    names = list(rig.cameras)
    # degenerate views (too few points, one row of the board) are left out, not fatal
    obs = [check_views(rig.cameras[n], where=f"camera {n!r}: ")[0] for n in names]
    rig = RigObservations(dict(zip(names, obs)))
    for n, o in zip(names, obs):
        if len(o) == 0:
            skipped = f" (target not found in {len(o.skipped)} images)" if o.skipped else ""
            raise InputError(
                f"camera {n!r} never sees the board: it has no views{skipped}",
                hint="check that camera's images (and the target description), or remove the camera",
            )
    if all(v.ids is not None for o in obs for v in o.views):
        rig.board_index()  # the cameras must agree on the board (same id, same coordinates)
    frames = rig.frames
    fi = {f: j for j, f in enumerate(frames)}
    C, F = len(names), len(frames)
    vis = np.zeros((C, F), dtype=bool)
    view_of = {}
    for c, o in enumerate(obs):
        for k, v in enumerate(o.views):
            vis[c, fi[v.name]] = True
            view_of[(c, fi[v.name])] = k
    if C > 1 and not (vis.sum(0) >= 2).any():
        listing = "; ".join(f"{n}: {', '.join(o.names[:3])}{', ...' if len(o) > 3 else ''}" for n, o in zip(names, obs))
        raise UnmatchedFramesError(
            f"no frame name is shared by two cameras ({listing}): views with the same name are the same "
            "board pose, so these views cannot be matched across cameras",
            hint="name each view by its frame id in every camera (e.g. left03.jpg and right03.jpg -> '03')",
        )
    comps = visibility_components(vis)
    if len(comps) > 1:
        groups = [[names[i] for i in comp] for comp in comps]
        desc = " | ".join(", ".join(g) for g in groups)
        raise DisconnectedRigError(
            f"the rig is disconnected: no board pose links the camera groups [{desc}], so their "
            "relative poses are undetermined",
            groups,
            hint="record board poses seen at the same time by cameras of different groups",
        )
    H, fits, pads = [], [], []
    for o in obs:
        ob, img, mask, _ = o.padded(with_index=False)
        fit = estimate_homographies(ob[..., :2], img, mask)
        H.append(fit.H)
        fits.append(fit)
        pads.append((ob, img, mask))
    board_xy = np.concatenate([v.object_points[:, :2] for o in obs for v in o.views])
    board_xy = np.unique(np.round(board_xy, 9), axis=0)
    return _RigData(names, frames, obs, vis, view_of, H, fits, board_xy, pads)


# =============================================================================== initialisation
@dataclass
class RigInit:
    """Initial rig solution (before the joint refinement).

    Attributes
    ----------
    K
        Camera name -> 3x3 intrinsic matrix (linear estimate, includes skew).
    params
        Camera name -> initial model parameter vector (skew zeroed when not estimated).
    cam_from_ref
        Camera name -> initial pose (reference = identity).
    frames
        Frame name -> initial ``ref_from_board``.
    diagnostics
        What was done (block, factorisation diagnostics, fallback, per camera/frame method).
    factorization
        The :class:`FactorizationResult` of the complete block (None if not used).
    """

    K: dict[str, np.ndarray]
    params: dict[str, np.ndarray]
    cam_from_ref: dict[str, Pose]
    frames: dict[str, Pose]
    diagnostics: dict
    factorization: FactorizationResult | None = None
    smz: Any = None


def complete_block(vis: np.ndarray, *, min_frames: int = 3, prefer: int = 0, exhaustive_max: int = 12):
    """The largest complete camera x frame block of a visibility matrix.

    Maximises ``|cameras| * |frames|`` (the number of homographies factorised) over camera
    subsets of size >= 2 whose common frames number >= ``min_frames``; ties prefer blocks that
    contain camera ``prefer``, then more cameras. Exhaustive up to ``exhaustive_max`` cameras,
    greedy beyond.

    Returns
    -------
    (cams, frames) index arrays, or None if no such block exists.
    """
    vis = np.asarray(vis, dtype=bool)
    C = vis.shape[0]
    best = None

    def consider(S):
        nonlocal best
        common = vis[list(S)].all(0)
        nf = int(common.sum())
        if len(S) < 2 or nf < min_frames:
            return nf
        key = (len(S) * nf, prefer in S, len(S))
        if best is None or key > best[0]:
            best = (key, tuple(S), np.flatnonzero(common))
        return nf

    if C <= exhaustive_max:
        for r in range(2, C + 1):
            for S in itertools.combinations(range(C), r):
                consider(S)
    else:
        for seed in range(C):
            S = [seed]
            while True:
                cand = []
                for c in range(C):
                    if c in S:
                        continue
                    nf = int(vis[S + [c]].all(0).sum())
                    cand.append(((len(S) + 1) * nf, c))
                if not cand:
                    break
                score, c = max(cand)
                if score == 0:
                    break
                S = S + [c]
                consider(S)
    if best is None:
        return None
    return np.array(sorted(best[1]), dtype=np.int64), best[2]


def _resect_from_planes(H: np.ndarray, A: np.ndarray, image_size) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera ``P`` from homographies of known planes: ``lambda_j H_j = P A_j`` (linear DLT).

    ``H`` (J, 3, 3) board -> pixels; ``A`` (J, 4, 3) = ``[[r1 r2 t], [0 0 1]]`` of each
    ``ref_from_board``. Minimises ``sum_j ||P A_j - lambda_j Hn_j||^2`` over ``P`` (``||P|| = 1``)
    and the scales ``lambda_j`` in normalised image and world coordinates; the scales are
    eliminated in closed form (``lambda_j = <P A_j, Hn_j>`` for unit ``Hn_j``), which leaves
    ``min ||M p||`` with the stacked ``M_j = B_j - h_j g_j^T`` (9 x 12 each; ``B_j p = vec(P A_j)``,
    ``h_j = vec(Hn_j)``, ``g_j = vec(Hn_j A_j^T)``, ``p = vec(P)`` row-major), solved by a thin SVD.
    Needs >= 2 non-coplanar planes.
    Returns K, R, t (``cam_from_ref``).
    """
    N = image_normalizer(image_size)
    pts = A[:, :3, 2]
    c = pts.mean(0)
    s = 1.0 / max(np.sqrt(np.mean(np.sum((pts - c) ** 2, 1))), 1e-12)
    Tw = np.eye(4)
    Tw[:3, :3] *= s
    Tw[:3, 3] = -s * c
    An = Tw @ A  # H_j ~ (P Tw^-1) (Tw A_j)
    Hn = N @ H
    Hn = Hn / np.linalg.norm(Hn, axis=(1, 2), keepdims=True)
    J = len(H)
    B = np.einsum("rs,jmk->jrksm", np.eye(3), An).reshape(J, 9, 12)  # B[(r,k), (s,m)] = d_rs A[m,k]
    h = Hn.reshape(J, 9)
    g = np.einsum("jrk,jmk->jrm", Hn, An).reshape(J, 12)
    M = (B - h[:, :, None] * g[:, None, :]).reshape(9 * J, 12)
    Rm = np.linalg.qr(M, mode="r")  # same right singular vectors, 12 x 12
    P = np.linalg.svd(Rm)[2][-1].reshape(3, 4)
    P = np.linalg.solve(N, P) @ Tw
    return _rq_camera(P)


def _reproj_rms(data: _RigData, c: int, K: np.ndarray, cam_from_ref: Pose, known: list[int],
                frames: dict[int, Pose]) -> float:
    """Pinhole reprojection RMS (px) of camera c on its views of the frames ``known``."""
    ob, img, mask = data.padded[c]
    vidx = np.array([data.view_of[(c, j)] for j in known])
    R = np.stack([cam_from_ref.R @ frames[j].R for j in known])
    t = np.stack([cam_from_ref.R @ frames[j].t + cam_from_ref.t for j in known])
    X = np.einsum("vab,vpb->vpa", R, ob[vidx]) + t[:, None, :]
    m = mask[vidx]
    if np.any((X[..., 2] <= 0) & m):
        return np.inf
    uvw = X @ K.T
    uv = uvw[..., :2] / uvw[..., 2:3]
    sq = np.sum((uv - img[vidx]) ** 2, -1)
    return float(np.sqrt(np.sum(sq * m) / max(int(m.sum()), 1)))


def _pose_average_from_planes(K, H_c: np.ndarray, known: list[int], frames_known: dict[int, Pose]) -> Pose:
    """``cam_from_ref`` of a camera with intrinsics K from B2 poses on known frames."""
    R, t = poses_from_homographies(K, H_c)
    Rb = np.stack([frames_known[j].R for j in known])
    tb = np.stack([frames_known[j].t for j in known])
    Rr, tr = relative_pose_average(R, t, Rb, tb)
    return Pose(Rr, tr)


def _camera_candidates(data: _RigData, c: int, known: list[int], frames: dict[int, Pose], skew: bool,
                       zhang: bool = True):
    """Initial values of camera c from known frames, best first: ``[(rms px, label, K, cam_from_ref)]``.

    Candidates: resection from the known planes (>= 2 frames) and (if ``zhang``) Zhang's closed
    form on the camera's own views (>= 3, or 2 with zero skew) + B2 pose averaging; scored by
    the pinhole reprojection RMS on the views of the known frames.
    """
    vidx = [data.view_of[(c, j)] for j in known]
    Hk = data.H[c][vidx]
    cands = []
    if len(known) >= 2:
        A = np.zeros((len(known), 4, 3))
        for a, j in enumerate(known):
            A[a, :3, :2] = frames[j].R[:, :2]
            A[a, :3, 2] = frames[j].t
            A[a, 3, 2] = 1.0
        try:
            K, R, t = _resect_from_planes(Hk, A, data.obs[c].image_size)
            if np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0:
                cands.append(("resection from known planes", K, Pose(nearest_rotation(R), t)))
        except (np.linalg.LinAlgError, PlanecalError):
            pass
    if zhang and len(data.obs[c]) >= (3 if skew else 2):
        try:
            K = zhang_intrinsics(data.H[c], data.obs[c].image_size, skew=skew)
            cands.append(("Zhang closed form + plane poses", K, _pose_average_from_planes(K, Hk, known, frames)))
        except PlanecalError:
            pass
    scored = []
    for label, K, pose in cands:
        rms = _reproj_rms(data, c, K, pose, known, frames)
        if np.isfinite(rms):
            scored.append((rms, label, K, pose))
    return sorted(scored, key=lambda x: x[0])


def _grow(data: _RigData, Ks: dict[int, np.ndarray], cams: dict[int, Pose], frames: dict[int, Pose],
          skew: list[bool], how: dict) -> None:
    """Add the remaining frames (plane pose) and cameras (resection / Zhang), in place."""
    C, F = data.vis.shape
    while True:
        changed = False
        # frames seen by calibrated cameras
        for j in range(F):
            if j in frames:
                continue
            seen = [c for c in cams if data.vis[c, j]]
            if not seen:
                continue
            est = []
            for c in seen:
                R, t = poses_from_homographies(Ks[c], data.H[c][data.view_of[(c, j)]][None])
                est.append(cams[c].inverse() @ Pose(R[0], t[0]))
            frames[j] = average_poses(est)
            how["frames"][data.frames[j]] = f"plane pose from {len(seen)} camera(s)"
            changed = True
        # cameras seeing known frames
        for c in range(C):
            if c in cams:
                continue
            known = [j for j in range(F) if data.vis[c, j] and j in frames]
            if not known:
                continue
            scored = _camera_candidates(data, c, known, frames, skew[c])
            if not scored:
                continue
            rms, label, K, pose = scored[0]
            Ks[c], cams[c] = K, pose
            how["cameras"][data.names[c]] = f"{label} ({len(known)} known frames, rms {rms:.3g} px)"
            changed = True
        if not changed:
            break
    missing_c = [data.names[c] for c in range(C) if c not in cams]
    if missing_c:
        raise DegenerateGeometryError(
            f"cameras {', '.join(missing_c)} could not be initialised: they see too few board poses "
            "(a camera needs >= 3 views for Zhang's closed form, or >= 2 views of poses seen by "
            "already calibrated cameras)",
            hint="record more board poses with those cameras",
        )


def _repair_block_cameras(data, bc, bf, Ks, cams, frames, skew, how, diag) -> None:
    """Replace factorised cameras whose linear solution is clearly broken.

    The planes of the factorisation depend only on camera 1's IAC and the plane scales, the other
    cameras also on the plane at infinity; in near-degenerate configurations (e.g. d ~ 0 with
    noise) the latter can be far off while the planes are good. A block camera (other than
    camera 1) whose reprojection RMS on the block's views exceeds 3 times (+ 0.1 px) that of the
    best alternative of :func:`_camera_candidates` is replaced by it; the result records it.
    """
    fixed = {}
    known = [int(j) for j in bf]
    for c in bc[1:]:
        rms = _reproj_rms(data, c, Ks[c], cams[c], known, frames)
        alt = _camera_candidates(data, c, known, frames, skew[c], zhang=False)
        if not alt or not (rms <= 3.0 * alt[0][0] + 0.1):
            alt = _camera_candidates(data, c, known, frames, skew[c])
        if alt and not (rms <= 3.0 * alt[0][0] + 0.1):
            r2, label, K, pose = alt[0]
            Ks[c], cams[c] = K, pose
            how["cameras"][data.names[c]] = f"{label} (replaced the factorised camera: rms {rms:.3g} -> {r2:.3g} px)"
            fixed[data.names[c]] = {"factorisation_rms": float(rms), "replacement_rms": float(r2), "by": label}
    if fixed:
        diag["repaired_cameras"] = fixed


def _seed_single_camera(data: _RigData, skew: list[bool], order: list[int]):
    """Fallback seed: one camera calibrated by Zhang's closed form, its frames by plane pose."""
    errors = []
    for c in order:
        try:
            K = zhang_intrinsics(data.H[c], data.obs[c].image_size, skew=skew[c])
        except PlanecalError as exc:
            errors.append(f"{data.names[c]}: {exc.message}")
            continue
        R, t = poses_from_homographies(K, data.H[c])
        frames = {int(j): Pose(R[k], t[k]) for k, j in enumerate(data.frame_idx(c))}
        return c, K, frames
    raise DegenerateGeometryError(
        "no camera can be calibrated alone by Zhang's closed form (" + "; ".join(errors) + ")",
        hint="add board poses with larger, varied tilts",
    )


def initialize_rig(
    observations,
    *,
    reference: str | None = None,
    skew: bool | Mapping[str, bool] = True,
    refine_mu: bool = True,
) -> RigInit:
    """Linear rig initialisation (factorisation of the largest complete block + growth).

    See the module docstring, step 3. ``skew`` (per camera or for all): estimate the skew;
    without it the IAC of the block's camera 1 gets the prior ``skew = 0``.

    Raises
    ------
    InputError, UnmatchedFramesError, DisconnectedRigError, DegenerateGeometryError
    """
    rig = _as_rig(observations)
    data = _prepare(rig)
    ref = _resolve_reference(data.names, reference)
    skews = [bool(v) for v in _per_camera(skew, data.names, "skew")]
    return _initialize_factorization(data, data.names.index(ref), skews, refine_mu)


def _initialize_factorization(data: _RigData, ref: int, skew: list[bool], refine_mu: bool) -> RigInit:
    C, F = data.vis.shape
    how: dict = {"cameras": {}, "frames": {}}
    diag: dict = {"method": "factorization", "frames_total": F, "cameras_total": C}
    Ks: dict[int, np.ndarray] = {}
    cams: dict[int, Pose] = {}
    frames: dict[int, Pose] = {}
    fact = None
    fallback = None
    zero_skew_any = not all(skew)
    block = complete_block(data.vis, min_frames=3, prefer=ref)
    if block is None and zero_skew_any:
        block = complete_block(data.vis, min_frames=2, prefer=ref)
    if block is None:
        fallback = "no complete block of >= 2 cameras and >= 3 common board poses"
    else:
        bc, bf = block
        # reference first if it is in the block (the factorisation's camera 1)
        if ref in bc:
            bc = np.r_[ref, bc[bc != ref]]
        diag["block"] = {"cameras": [data.names[c] for c in bc], "frames": [data.frames[j] for j in bf]}
        Hb = np.stack([data.H[c][[data.view_of[(c, j)] for j in bf]] for c in bc])
        sizes = [data.obs[c].image_size for c in bc]
        cen = np.stack([data.obs[bc[0]].views[data.view_of[(bc[0], j)]].object_points[:, :2].mean(0) for j in bf])
        try:
            fact = factorize_homographies(
                Hb, sizes, data.board_xy, centroids=cen, refine_mu=refine_mu, zero_skew=not skew[bc[0]]
            )
        except (DegenerateGeometryError, InputError) as exc:  # InputError: too few poses for this block
            fallback = f"factorisation failed: {exc.message}"
        else:
            diag["factorization"] = fact.diagnostics()
            for a, c in enumerate(bc):
                Ks[c] = fact.K[a]
                cams[c] = Pose(fact.R[a], fact.t[a])
                how["cameras"][data.names[c]] = "factorisation"
            for b, j in enumerate(bf):
                frames[j] = Pose(fact.R_f[b], fact.t_f[b])
                how["frames"][data.frames[j]] = "factorisation"
            _repair_block_cameras(data, bc, bf, Ks, cams, frames, skew, how, diag)
    if fallback is not None:
        order = [ref] + sorted((c for c in range(C) if c != ref), key=lambda c: -int(data.vis[c].sum()))
        c0, K0, fr = _seed_single_camera(data, skew, order)
        Ks = {c0: K0}
        cams = {c0: Pose.identity()}
        frames = fr
        how = {"cameras": {data.names[c0]: "Zhang closed form (fallback seed)"},
               "frames": {data.frames[j]: f"plane pose from {data.names[c0]}" for j in fr}}
        diag["fallback"] = fallback + "; used per-camera Zhang + plane-pose chaining"
    _grow(data, Ks, cams, frames, skew, how)
    diag["how"] = how
    return _finish_init(data, ref, Ks, cams, frames, diag, fact)


def _initialize_per_camera(data: _RigData, ref_name: str, opts: dict, models, max_iterations: int,
                           known: Mapping[str, KnownIntrinsics] | None = None, reason: str | None = None):
    """Rig start camera by camera: each camera's board poses alone, then the camera and board
    poses robustly averaged over the visibility graph.

    Used for rigs with known intrinsics, rigs with a wide-angle camera and as the fallback when
    the linear start gives a camera no plausible intrinsics (``reason``). A camera with known
    intrinsics gets the pose of every view by planar PnP (:func:`~planecal.solvers.pose_graph.pnp_poses`;
    one view is enough). Any other camera is calibrated alone with
    :func:`~planecal.solvers.single.calibrate` (a wide-angle camera by its own initialisation,
    docs/methods/wide_angle.md; a perspective camera by the principal lines and its other starts),
    which gives its intrinsics and ``cam_from_board`` for each of its frames (>= 3 views). The
    relative poses are then chained along a maximum spanning tree of the camera graph from
    robust (chordal L1 / geometric median) means and refined by alternating robust averaging over
    every shared frame (:func:`~planecal.solvers.pose_graph.average_rig_poses`).

    Returns ``(RigInit, initial parameters by camera name)``.
    """
    names = data.names
    known = dict(known or {})
    plane, params, how, rms = {}, {}, {}, {}
    for c, n in enumerate(names):
        if n in known:
            cam = known[n].camera
            poses, view_rms = pnp_poses(cam, data.obs[c], where=f"camera {n!r}: ")
            ok = np.isfinite(view_rms)
            if not ok.any():
                raise DegenerateGeometryError(
                    f"camera {n!r}: no view gives a board pose in front of the camera with the known intrinsics",
                    hint="check that the intrinsics file belongs to this camera and the board description")
            params[n] = cam.params.copy()
            rms[n] = float(np.sqrt(np.mean(view_rms[ok] ** 2)))
            how[n] = "PnP with the known intrinsics" + ("" if ok.all() else f" ({int((~ok).sum())} view(s) "
                                                        "without a pose left out of the start)")
            plane[n] = {f: p for f, p in zip(data.obs[c].names, poses) if p is not None}
            continue
        model, terms = models[c]
        try:
            cal = calibrate(
                data.obs[c], model=model, distortion=list(terms), skew=opts["skew"][c],
                fix_aspect=opts["fix_aspect"][c], fix_principal_point=opts["fix_principal_point"][c],
                fix=opts["fix"][c], max_iterations=max_iterations,
            )
        except PlanecalError as exc:
            raise type(exc)(f"camera {n!r} (calibrated alone to start the rig): {exc.message}", exc.hint) from None
        params[n] = cal.camera.params.copy()
        rms[n] = cal.rms
        how[n] = f"calibrated alone ({cal.init.get('method')})"
        plane[n] = dict(zip(cal.view_names, cal.poses))
    cam_from_ref, frames, graph = average_rig_poses(plane, ref_name)
    lost = [f for f in data.frames if f not in frames]
    if lost:
        raise DegenerateGeometryError(
            f"frame(s) {', '.join(lost[:5])}: no view determines the board's pose (too few or nearly collinear "
            "points in every camera that sees it)", hint="remove those views or detect more corners in them")
    if reason:
        method = "per-camera start + robust pose averaging (fallback)"
    elif known:
        method = "known intrinsics: PnP + robust pose averaging"
    else:
        method = "per-camera calibration + robust pose averaging (a wide-angle camera in the rig)"
    diag = {"method": method, "tree": graph["tree"], "averaging": {k: v for k, v in graph.items() if k != "tree"},
            "per_camera_rms": rms, "how": {"cameras": how}}
    if reason:
        diag["fallback"] = reason
    init = RigInit(
        K={n: Camera(models[c][0], params[n], data.obs[c].image_size).K for c, n in enumerate(names)},
        params={},
        cam_from_ref={n: cam_from_ref[n] for n in names},
        frames={f: frames[f] for f in data.frames},
        diagnostics=diag,
    )
    return init, params


def _implausible_cameras(init_params: dict[str, np.ndarray], data: _RigData) -> list[str]:
    """Cameras whose initial intrinsics are no camera: ``fx, fy <= 0``, not finite, or the
    principal point outside the image by more than half its size (a bundle started there ends
    in singular normal equations or a non-positive focal length)."""
    bad = []
    for c, n in enumerate(data.names):
        p = np.asarray(init_params[n], dtype=np.float64)
        if not (np.all(np.isfinite(p)) and p[1] > 0 and plausible(p[0], p[2:4], data.obs[c].image_size)):
            bad.append(f"{n} (fx = {p[0]:.4g}, fy = {p[1]:.4g}, cx = {p[2]:.4g}, cy = {p[3]:.4g})")
    return bad


def _finish_init(data, ref, Ks, cams, frames, diag, fact=None) -> RigInit:
    """Express everything relative to the reference camera."""
    ref_from_b = cams[ref]
    b_from_ref = ref_from_b.inverse()
    K_out, p_out, c_out, f_out = {}, {}, {}, {}
    for c, n in enumerate(data.names):
        K_out[n] = Ks[c]
        pose = cams[c] @ b_from_ref
        c_out[n] = Pose(nearest_rotation(pose.R), pose.t) if c != ref else Pose.identity()
    for j, n in enumerate(data.frames):
        f_out[n] = ref_from_b @ frames[j]
    return RigInit(K_out, p_out, c_out, f_out, diag, fact)


def _resolve_reference(names: list[str], reference: str | None) -> str:
    if reference is None:
        return names[0]
    if reference not in names:
        raise InputError(f"reference camera {reference!r} is not in the rig (cameras: {', '.join(names)})")
    return reference


def _per_camera(value, names: list[str], option: str) -> list:
    """An option given once for all cameras or as a dict camera name -> value."""
    if isinstance(value, Mapping):
        unknown = [k for k in value if k not in names]
        if unknown:
            raise InputError(
                f"option {option!r} names unknown camera(s) {', '.join(map(str, unknown))} "
                f"(cameras: {', '.join(names)})"
            )
        default = _DEFAULTS[option]
        return [value.get(n, default) for n in names]
    return [value] * len(names)


_DEFAULTS = {
    "distortion": None,
    "model": None,
    "skew": True,
    "fix_aspect": False,
    "fix_principal_point": False,
    "fix": (),
}


# =============================================================================== refinement
@dataclass
class PoseCovariance:
    """Covariances of a ``cam_from_ref`` pose in the parametrisations users report.

    Attributes
    ----------
    rotvec_t
        (6, 6) covariance of (Rodrigues vector of R [rad], t [board units]).
    centre
        (3, 3) covariance of the camera centre ``C = -R^T t`` in the reference frame.
    """

    rotvec_t: np.ndarray
    centre: np.ndarray

    @property
    def center(self) -> np.ndarray:
        """Deprecated spelling of :attr:`centre`."""
        warnings.warn("PoseCovariance.center is deprecated; use .centre", DeprecationWarning, stacklevel=2)
        return self.centre

    def std(self) -> dict[str, list[float]]:
        """``rotvec_deg``, ``t`` and ``center`` (the centre; the key of the rig file) standard deviations."""
        sd = lambda m: np.sqrt(np.maximum(np.diag(m), 0.0))  # noqa: E731
        return {
            "rotvec_deg": np.degrees(sd(self.rotvec_t[:3, :3])).tolist(),
            "t": sd(self.rotvec_t[3:, 3:]).tolist(),
            "center": sd(self.centre).tolist(),
        }


def pose_covariance(pose: Pose, cov_increment: np.ndarray | None) -> PoseCovariance:
    """Propagate the bundle's pose covariance to the reported parametrisations.

    The bundle updates ``R <- exp([d]_x) R``, ``t <- t + dt``; ``cov_increment`` is the (6, 6)
    covariance of ``(d, dt)``. Then ``d rotvec = J_l(rotvec)^-1 d`` (left Jacobian) and
    ``dC = -R^T [t]_x d - R^T dt`` for the centre ``C = -R^T t``. None (a fixed pose) gives zeros.
    """
    if cov_increment is None:
        return PoseCovariance(np.zeros((6, 6)), np.zeros((3, 3)))
    r = rotvec_from_R(pose.R)
    J = np.zeros((6, 6))
    J[:3, :3] = left_jacobian_inverse(r)
    J[3:, 3:] = np.eye(3)
    R, t = pose.R, pose.t
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0.0]])
    Jc = np.hstack([-R.T @ tx, -R.T])
    return PoseCovariance(J @ cov_increment @ J.T, Jc @ cov_increment @ Jc.T)


@single_threaded_blas
def calibrate_rig(
    observations,
    *,
    reference: str | None = None,
    method: str = "factorization",
    distortion: Sequence[str] | str | None | Mapping = None,
    model: str | None | Mapping = None,
    skew: bool | Mapping[str, bool] = True,
    fix_aspect: bool | Mapping[str, bool] = False,
    fix_principal_point: bool | Mapping[str, bool] = False,
    fix: Sequence[str] | Mapping = (),
    refine: bool | str = True,
    refine_board: float | None = None,
    board_sigma_z: float | None = None,
    image_sigma: float | None = None,
    loss: str = "linear",
    loss_scale: float = 1.0,
    max_iterations: int = 200,
    refine_mu: bool = True,
    intrinsics: Mapping[str, Any] | None = None,
    refine_intrinsics: bool = False,
) -> RigResult:
    """Calibrate a multi-camera rig from views of a planar target (Ueshiba & Tomita 2003).

    Parameters
    ----------
    observations
        :class:`~planecal.observations.RigObservations`, or a dict camera name ->
        :class:`~planecal.observations.Observations` whose view names are frame ids (views
        with the same name are the same board pose). At least two cameras (one camera is
        :func:`planecal.calibrate`); each may see only some frames, as long as the
        camera-frame graph is connected.
    reference
        Camera whose frame is the rig frame (default: the first camera).
    method
        ``"factorization"`` (linear factorisation + growth, the paper's proposal) or ``"smz"``
        (per-camera Zhang + Sturm relative poses, the paper's baseline).
    distortion, model, skew, fix_aspect, fix_principal_point, fix
        Camera model options, as for :func:`planecal.solvers.single.calibrate`, for all
        cameras or as a dict camera name -> value (booleans must be ``bool``; ``fix`` is
        checked per camera by :func:`~planecal.solvers.single.check_fix`). Unlike the
        single-camera default, the skew is free by default (as in the paper).
    refine
        ``True`` (the method's default: ``"full"`` for the factorisation, ``"poses"`` for SMZ),
        ``"full"`` (all intrinsics, camera and board poses), ``"poses"`` (intrinsics fixed at
        the initial values), or ``False``/``"none"`` (return the initial solution).
    refine_board, board_sigma_z, image_sigma
        Rigorous mode: board points as weighted unknowns with a-priori sigma (board units); see
        :func:`~planecal.solvers.single.calibrate`.
    loss, loss_scale
        Robust loss (``linear``, ``huber``, ``cauchy``) and its scale (pixels).
    max_iterations
        Iteration limit of the joint refinement (200: from a poor linear estimate in a
        near-degenerate configuration, e.g. theta = 5 deg, LM may need over 100 iterations).
    refine_mu
        Refine the scale factors by the sigma_2 minimisation (docs/methods/factorization.md §4);
        False = Appendix B only.
    intrinsics
        Camera name -> intrinsics calibrated beforehand: a :class:`~planecal.models.Camera`, a
        :class:`~planecal.solvers.results.CalibrationResult`, a :class:`RigCamera`, a
        :class:`~planecal.solvers.known_intrinsics.KnownIntrinsics`, or the name of any camera
        file :func:`planecal.load_camera` reads (``camera.json``, an OpenCV YAML/XML,
        ``camchain.yaml:cam0``, ``rig.json:left``, ...). Those cameras keep their model and
        parameters (their model options must not be given per camera); the rig starts from
        per-view PnP poses averaged robustly over the visibility graph (docs/methods/factorization.md,
        "Rigs with known intrinsics"). The image size must be the camera's.
    refine_intrinsics
        Refine the known intrinsics too (needs ``refine="full"``): they are the start and, when
        the source carries a covariance (planecal's results do), a Gaussian prior with that
        covariance, weighted by ``image_sigma`` (default: sigma0 of the solution with the
        intrinsics fixed). Without a covariance fx, fy, cx, cy and the terms that are not at
        their neutral value are refined freely.

    Returns
    -------
    RigResult
        ``options["intrinsics"]`` and :attr:`RigResult.fixed_intrinsics` say which cameras'
        intrinsics were known, fixed or refined, and with which prior.

    Raises
    ------
    InputError
        Invalid option, a camera that never sees the board (no views), too few points; an
        ``intrinsics`` entry for no camera of the rig, of another image size, or that is no camera.
    UnmatchedFramesError
        No frame name is shared between cameras.
    DisconnectedRigError
        The visibility graph is disconnected (lists the camera groups).
    DegenerateGeometryError
        The views do not determine the rig (too few or parallel board poses).
    ConvergenceError
        The joint refinement does not converge or its normal equations are singular.
    """
    if method not in ("factorization", "smz"):
        raise InputError(f"unknown rig method {method!r}; use factorization or smz")
    if refine is True:
        mode = "full" if method == "factorization" else "poses"
    elif refine is False:
        mode = "none"
    elif isinstance(refine, str) and refine in ("full", "poses", "none"):
        mode = refine
    else:
        raise InputError(f"unknown refine mode {refine!r}; use full, poses or none")
    refine_mu = check_bool(refine_mu, "refine_mu")
    if refine_board is not None and mode != "full":
        raise InputError(f"board refinement needs the full joint refinement (refine='full'), not refine={refine!r}")
    check_common_options(loss=loss, loss_scale=loss_scale, refine_board=refine_board, board_sigma_z=board_sigma_z,
                         image_sigma=image_sigma, max_iterations=max_iterations)
    lossf = make_loss(loss, loss_scale)
    rig = _as_rig(observations)
    names = list(rig.cameras)
    if len(names) < 2:
        raise InputError(
            f"a rig needs at least two cameras, got {len(names)} ({', '.join(names)})",
            hint="calibrate a single camera with planecal.calibrate (command line: planecal calibrate)",
        )
    opts = {
        "distortion": _per_camera(distortion, names, "distortion"),
        "model": _per_camera(model, names, "model"),
        "skew": [check_bool(v, f"skew[{n!r}]") for n, v in zip(names, _per_camera(skew, names, "skew"))],
        "fix_aspect": [check_bool(v, f"fix_aspect[{n!r}]")
                       for n, v in zip(names, _per_camera(fix_aspect, names, "fix_aspect"))],
        "fix_principal_point": [check_bool(v, f"fix_principal_point[{n!r}]")
                                for n, v in zip(names, _per_camera(fix_principal_point, names, "fix_principal_point"))],
    }
    models = [select_model(opts["distortion"][c], opts["model"][c]) for c in range(len(names))]
    opts["fix"] = []
    for c, (n, f) in enumerate(zip(names, _per_camera(fix, names, "fix"))):
        try:
            opts["fix"].append(check_fix(get_model(models[c][0]).param_names, models[c][1], f, skew=opts["skew"][c],
                                         fix_aspect=opts["fix_aspect"][c],
                                         fix_principal_point=opts["fix_principal_point"][c]))
        except InputError as exc:
            raise InputError(f"camera {n!r}: {exc.message}", exc.hint) from None
    ref_name = _resolve_reference(names, reference)
    ref = names.index(ref_name)
    refine_intrinsics = check_bool(refine_intrinsics, "refine_intrinsics")
    known = _known_intrinsics(intrinsics, rig, {"distortion": distortion, "model": model, "skew": skew,
                                                "fix_aspect": fix_aspect, "fix": fix,
                                                "fix_principal_point": fix_principal_point})
    if refine_intrinsics and not known:
        raise InputError("refine_intrinsics refines intrinsics given by intrinsics=, but none were given",
                         hint="give intrinsics={camera: file} or drop refine_intrinsics")
    if refine_intrinsics and mode != "full":
        raise InputError(f"refine_intrinsics needs the full joint refinement (refine='full'), not refine={refine!r}")
    for c, n in enumerate(names):
        if n in known:
            models[c] = (known[n].camera.model, ())
    data = _prepare(rig)

    # ---------------------------------------------------------------- initialisation
    if known or any(get_model(m).family == "wide" for m, _ in models):  # no homographies for a fisheye
        init, init_params = _initialize_per_camera(data, ref_name, opts, models, max_iterations, known)
    elif method == "factorization":
        init = _initialize_factorization(data, ref, opts["skew"], refine_mu)
        init_params = {}
        for c, n in enumerate(names):
            lens = get_model(models[c][0])
            K = init.K[n]
            p = lens.default_params(K[0, 0], K[1, 1], K[0, 2], K[1, 2])
            p[4] = K[0, 1]
            init_params[n] = p
    else:
        cam_opts = {
            n: {k: opts[k][c] for k in _MODEL_OPTIONS} for c, n in enumerate(names)
        }
        smz = smz_initialize({n: data.obs[c] for c, n in enumerate(names)}, ref_name,
                             camera_options=cam_opts, max_iterations=max_iterations)
        init = RigInit(
            K={n: smz.calibrations[n].K for n in names},
            params={},
            cam_from_ref=dict(smz.cam_from_ref),
            frames={f: smz.frames[f] for f in data.frames},
            diagnostics={"method": "smz", "tree": [list(e) for e in smz.tree],
                         "per_camera_rms": {n: smz.calibrations[n].rms for n in names}},
            smz=smz,
        )
        init_params = {n: smz.calibrations[n].camera.params.copy() for n in names}
    bad = _implausible_cameras(init_params, data) if not known else []
    if bad:  # never start the bundle from a camera that is none (issue 10: fx = 0, singular equations)
        reason = f"the {method} start gave camera(s) {'; '.join(bad)} no plausible intrinsics"
        try:
            init, init_params = _initialize_per_camera(data, ref_name, opts, models, max_iterations, reason=reason)
        except PlanecalError as exc:
            focal_ok = all(np.all(np.isfinite(init_params[n][:4])) and init_params[n][0] > 0 and init_params[n][1] > 0
                           for n in names)
            if not focal_ok:  # no camera to start from: say which and why the fallback failed too
                raise type(exc)(f"{reason}, and the per-camera start failed: {exc.message}", exc.hint) from None
            init.diagnostics["implausible_start"] = f"{reason}; kept (the per-camera start failed: {exc.message})"
    # model constraints on the initial values
    for c, n in enumerate(names):
        if n in known:
            continue
        p = init_params[n]
        W, Hh = data.obs[c].image_size
        if not opts["skew"][c]:
            p[4] = 0.0
        if opts["fix_principal_point"][c] and method == "factorization":
            p[2], p[3] = (W - 1) / 2.0, (Hh - 1) / 2.0
        if opts["fix_aspect"][c] and method == "factorization" and p[0] != p[1]:
            p[1] = p[0]
    init.params = init_params
    initial = {
        "params": {n: init_params[n].tolist() for n in names},
        "K": {n: np.asarray(init.K[n]).tolist() for n in names},
        "cam_from_ref": {n: init.cam_from_ref[n].to_dict() for n in names},
    }

    # ---------------------------------------------------------------- bundle problem
    blocks = []
    for c, n in enumerate(names):
        lens = get_model(models[c][0])
        if n in known:  # fixed; refined (stage 2 below) only with refine_intrinsics
            blocks.append(camera_block(lens, init_params[n], (), skew=False, fix_aspect=False,
                                       fix_principal_point=False, free_intrinsics=False))
            continue
        blocks.append(camera_block(lens, init_params[n], models[c][1], skew=opts["skew"][c],
                                   fix_aspect=opts["fix_aspect"][c], fix_principal_point=opts["fix_principal_point"][c],
                                   fix=opts["fix"][c], free_intrinsics=mode == "full"))
    vc_list, vf_list, views = [], [], []
    for c in range(len(names)):
        fidx = data.frame_idx(c)
        for k, v in enumerate(data.obs[c].views):
            vc_list.append(c)
            vf_list.append(int(fidx[k]))
            views.append(v)
    V = len(views)
    P = max(len(v) for v in views)
    obj = np.zeros((V, P, 3))
    img = np.zeros((V, P, 2))
    mask = np.zeros((V, P), dtype=bool)
    for i, v in enumerate(views):
        obj[i, : len(v)] = v.object_points
        img[i, : len(v)] = v.image_points
        mask[i, : len(v)] = True
    vc = np.array(vc_list, dtype=np.int64)
    vf = np.array(vf_list, dtype=np.int64)
    camera_free = np.ones(len(names), dtype=bool)
    camera_free[ref] = False
    if mode == "none":
        camera_free[:] = False
    kw: dict = {}
    board = None
    if refine_board is not None:
        board, index = rig.board_index()  # views in the order of vc_list: cameras, then their views
        pidx = np.full(mask.shape, -1, dtype=np.int64)
        for i, ix in enumerate(index):
            pidx[i, : len(ix)] = ix
        kw = dict(point_index=pidx, board=board)
    R_c = np.stack([init.cam_from_ref[n].R for n in names])
    t_c = np.stack([init.cam_from_ref[n].t for n in names])
    R_f = np.stack([init.frames[f].R for f in data.frames])
    t_f = np.stack([init.frames[f].t for f in data.frames])
    params0 = [blocks[c].apply_ties(init_params[n].copy()) for c, n in enumerate(names)]
    state0 = BundleState(params0, R_c, t_c, R_f, t_f, np.zeros((0, 3)) if board is None else board.copy())
    problem = BundleProblem(blocks, vc, vf, img, mask, obj, camera_free=camera_free,
                            frames_free=mode != "none", loss=lossf)
    options = {
        "method": method,
        "reference": ref_name,
        "refine": mode,
        "distortion": {n: list(models[c][1]) for c, n in enumerate(names)},
        "model": {n: models[c][0] for c, n in enumerate(names)},
        "skew": dict(zip(names, opts["skew"])),
        "fix_aspect": dict(zip(names, opts["fix_aspect"])),
        "fix_principal_point": dict(zip(names, opts["fix_principal_point"])),
        "fix": {n: list(f) for n, f in zip(names, opts["fix"])},
        "refine_board": refine_board,
        "board_sigma_z": board_sigma_z,
        "loss": loss,
        "loss_scale": loss_scale,
        "refine_mu": refine_mu,
    }
    if known:
        options["intrinsics"] = {n: {"source": k.source, "fixed": not refine_intrinsics,
                                     "covariance": k.covariance is not None} for n, k in known.items()}
        options["refine_intrinsics"] = refine_intrinsics
        for n in known:  # the model options of a known camera are its own
            c = names.index(n)
            options["distortion"][n] = []
            options["skew"][n] = options["fix_aspect"][n] = options["fix_principal_point"][n] = False
            options["fix"][n] = []
    if mode == "none":
        return _result_unrefined(data, problem, state0, names, ref_name, init, initial, options, method)
    labels = problem.param_labels(names)
    sol = solve_bundle(problem, state0, options=LMOptions(max_iterations=max_iterations), param_labels=labels)
    _require_converged(sol)
    priors: dict = {}
    prior_sigma = 1.0
    if refine_intrinsics:  # stage 2: the known intrinsics free, from the stage-1 solution
        prior_sigma = max(sol.sigma0 if image_sigma is None else image_sigma, 1e-6)
        for n, k in known.items():
            c = names.index(n)
            blocks[c], prior = _known_block(k, sol.state.params[c])
            if prior is not None:
                priors[c] = prior
            options["intrinsics"][n].update(
                refined=[blocks[c].model.param_names[i] for i in blocks[c].free_idx],
                prior=[] if prior is None else [blocks[c].model.param_names[i] for i in prior[0]])
        options["intrinsics_prior_sigma"] = prior_sigma if priors else None
        problem = _bundle_problem(blocks, vc, vf, img, mask, obj, priors, prior_sigma, camera_free=camera_free,
                                  frames_free=True, loss=lossf)
        sol = rescale_sigma0(solve_bundle(problem, sol.state, options=LMOptions(max_iterations=max_iterations),
                                          param_labels=problem.param_labels(names)))
        _require_converged(sol)
    rigorous = None
    if refine_board is not None:
        sz = refine_board if board_sigma_z is None else board_sigma_z
        isig = max(sol.sigma0 if image_sigma is None else image_sigma, 1e-6)
        problem2 = _bundle_problem(blocks, vc, vf, img, mask, obj, priors, prior_sigma, camera_free=camera_free,
                                   loss=lossf, board_sigma=np.array([refine_board, refine_board, sz]),
                                   image_sigma=isig, **kw)
        st = sol.state
        st = BundleState(st.params, st.R_c, st.t_c, st.R_f, st.t_f, board.copy())
        sol = rescale_sigma0(solve_bundle(problem2, st, options=LMOptions(max_iterations=max_iterations),
                                          param_labels=problem2.param_labels(names)))
        _require_converged(sol)
        rigorous = {"board_sigma": [refine_board, refine_board, sz], "image_sigma": isig}
        options["rigorous"] = rigorous
    return _make_result(data, sol, names, ref_name, init, initial, options, method)


def _known_intrinsics(intrinsics, rig: RigObservations, per_camera: dict) -> dict[str, KnownIntrinsics]:
    """The ``intrinsics=`` argument checked: camera name -> :class:`KnownIntrinsics`."""
    if intrinsics is None:
        return {}
    if not isinstance(intrinsics, Mapping):
        raise InputError(f"intrinsics must be a dict camera name -> camera or file, got {type(intrinsics).__name__}",
                         hint="e.g. intrinsics={'cam0': 'cam0.yml'}")
    names = list(rig.cameras)
    out = {}
    for n, value in intrinsics.items():
        if n not in rig.cameras:
            raise InputError(f"intrinsics given for {n!r}, which is not a camera of the rig "
                             f"(cameras: {', '.join(names)})", hint="name the cameras as in the observations")
        k = as_known_intrinsics(value, f"intrinsics[{n!r}]")
        size = tuple(rig.cameras[n].image_size)
        if tuple(k.camera.image_size) != size:
            raise InputError(
                f"the intrinsics of camera {n!r} ({k.source}) are for images of {k.camera.image_size[0]}x"
                f"{k.camera.image_size[1]} px, but its observations are {size[0]}x{size[1]} px",
                hint="give the intrinsics calibrated at this camera's resolution")
        for opt, v in per_camera.items():
            if isinstance(v, Mapping) and n in v:
                raise InputError(f"option {opt!r} is given for camera {n!r}, whose intrinsics are known "
                                 f"({k.source}): its model and parameters are those of the intrinsics",
                                 hint=f"drop {opt!r} for {n!r}")
        out[n] = k
    return out


def _known_block(known: KnownIntrinsics, p0: np.ndarray):
    """Bundle block of a known camera whose intrinsics are refined, and its prior (or None).

    Free: the parameters of the covariance when there is one (what its calibration estimated),
    else fx, fy, cx, cy and every term away from the model's neutral value.
    """
    lens = known.camera.lens
    names = lens.param_names
    free = np.zeros(lens.n_params, dtype=bool)
    if known.covariance is not None:
        free[[names.index(n) for n in known.cov_names]] = True
    else:
        neutral = lens.default_params(*known.camera.params[:4])
        free[:4] = True
        free[4:] = known.camera.params[4:] != neutral[4:]
    block = CameraBlock(lens, p0, free)
    pr = known.prior([names[i] for i in np.flatnonzero(free)])
    if pr is None:
        return block, None
    keep, L = pr
    pos = np.array([names.index(n) for n in keep], dtype=np.int64)
    return block, (pos, known.camera.params[pos].copy(), L)


def _bundle_problem(blocks, vc, vf, img, mask, obj, priors, prior_sigma, **kw) -> BundleProblem:
    """The rig's bundle problem, with the known intrinsics' priors when there are any."""
    if priors:
        return PriorBundleProblem(blocks, vc, vf, img, mask, obj, priors=priors, prior_sigma=prior_sigma, **kw)
    return BundleProblem(blocks, vc, vf, img, mask, obj, **kw)


def _require_converged(sol: BundleSolution) -> None:
    if not sol.lm.converged:
        raise ConvergenceError(
            f"the rig bundle adjustment did not converge: {sol.lm.stop_reason} "
            f"(RMS {np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1)):.3g} px)",
            hint="check the target size, the frame matching between cameras and the detections",
        )


def _residual_tables(data, problem, res, names):
    mask = problem.mask
    sq = np.sum(res * res, -1) * mask
    n_v = mask.sum(1)
    per_view = np.sqrt(sq.sum(1) / np.maximum(n_v, 1))
    cam_rms, frame_rms = {}, {}
    for c, n in enumerate(names):
        m = problem.vc == c
        cam_rms[n] = float(np.sqrt(sq[m].sum() / max(n_v[m].sum(), 1)))
    for j, f in enumerate(data.frames):
        m = problem.vf == j
        frame_rms[f] = float(np.sqrt(sq[m].sum() / max(n_v[m].sum(), 1)))
    rms = float(np.sqrt(sq.sum() / max(n_v.sum(), 1)))
    return sq, n_v, per_view, cam_rms, frame_rms, rms


def _rig_cameras(data, problem, params, res, per_view, n_v, cam_rms, names, options, stds=None, covs=None):
    out = {}
    for c, n in enumerate(names):
        cb = problem.cameras[c]
        lens = cb.model
        vs = np.flatnonzero(problem.vc == c)
        std = {k: 0.0 for k in lens.param_names} if stds is None else dict(zip(lens.param_names, stds[c].tolist()))
        out[n] = RigCamera(
            name=n,
            camera=Camera(lens.name, params[c], data.obs[c].image_size),
            std={k: float(v) for k, v in std.items()},
            free_names=[lens.param_names[i] for i in cb.free_idx],
            covariance=np.zeros((cb.n_free, cb.n_free)) if covs is None else covs[c],
            rms=cam_rms[n],
            n_points=int(n_v[vs].sum()),
            view_names=list(data.obs[c].names),
            per_view_rms=per_view[vs],
            residuals=[res[v, : n_v[v]] for v in vs],
            options={k: (options[k][n] if isinstance(options.get(k), dict) else options.get(k))
                     for k in ("model", "distortion", "skew", "fix_aspect", "fix_principal_point", "fix")},
        )
    return out


def _rig_warnings(cams: dict[str, RigCamera], data: _RigData) -> list[str]:
    """:func:`~planecal.solvers.results.quality_warnings` of every camera, named."""
    return [w for (n, c), o in zip(cams.items(), data.obs)
            for w in quality_warnings(c.camera, c.std, c.rms, where=f"camera {n!r}: ",
                                      points=np.concatenate([v.image_points for v in o.views]))]


def _init_record(init: RigInit) -> dict:
    return dict(init.diagnostics)


def _result_unrefined(data, problem, state, names, ref_name, init, initial, options, method) -> RigResult:
    res = problem.residuals(state)
    sq, n_v, per_view, cam_rms, frame_rms, rms = _residual_tables(data, problem, res, names)
    cams = _rig_cameras(data, problem, state.params, res, per_view, n_v, cam_rms, names, options)
    z6 = np.zeros(6)
    ext_cov, std = {}, {}
    for n in names:
        pc = pose_covariance(init.cam_from_ref[n], None)
        ext_cov[n], std[n] = pc.rotvec_t, pc.std()
    return RigResult(
        cameras=cams,
        reference=ref_name,
        cam_from_ref=dict(init.cam_from_ref),
        std=std,
        extrinsic_cov=ext_cov,
        frames={f: init.frames[f] for f in data.frames},
        frame_std={f: z6.copy() for f in data.frames},
        frame_rms=frame_rms,
        rms=rms,
        sigma0=float("nan"),
        redundancy=int(problem.redundancy),
        iterations=0,
        converged=True,
        stop_reason="not refined (initial solution)",
        init=_init_record(init),
        initial=initial,
        outliers=[],
        options=options,
        method=method,
        warnings=_rig_warnings(cams, data),
        observations=_observations_of(data),
    )


def _observations_of(data: _RigData) -> RigObservations:
    """The observations a rig result was computed from (one entry per camera, in camera order)."""
    return RigObservations({n: data.obs[c] for c, n in enumerate(data.names)})


def _make_result(data, sol: BundleSolution, names, ref_name, init, initial, options, method) -> RigResult:
    st = sol.state
    problem = sol.problem
    res = sol.residuals
    sq, n_v, per_view, cam_rms, frame_rms, rms = _residual_tables(data, problem, res, names)
    stds = [sol.camera_std(c) for c in range(len(names))]
    covs = [sol.camera_cov(c) for c in range(len(names))]
    cams = _rig_cameras(data, problem, st.params, res, per_view, n_v, cam_rms, names, options, stds, covs)
    cam_from_ref, ext_cov, std = {}, {}, {}
    for c, n in enumerate(names):
        pose = Pose(st.R_c[c], st.t_c[c]) if c != names.index(ref_name) else Pose.identity()
        cam_from_ref[n] = pose
        pc = pose_covariance(pose, sol.extrinsic_cov(c))
        ext_cov[n], std[n] = pc.rotvec_t, pc.std()
    frames = {f: Pose(st.R_f[j], st.t_f[j]) for j, f in enumerate(data.frames)}
    if sol.cov_frames is not None:
        fstd = np.sqrt(np.maximum(np.einsum("eii->ei", sol.cov_frames), 0.0))
    else:
        fstd = np.zeros((len(data.frames), 6))
    outliers = []
    thr = 3.0 * sol.sigma0
    if thr > 0:
        big = (np.abs(res).max(-1) > thr) & problem.mask
        for v, k in zip(*np.nonzero(big)):
            outliers.append((names[problem.vc[v]], data.frames[problem.vf[v]], int(k), float(np.sqrt(sq[v, k]))))
    result = RigResult(
        cameras=cams,
        reference=ref_name,
        cam_from_ref=cam_from_ref,
        std=std,
        extrinsic_cov=ext_cov,
        frames=frames,
        frame_std={f: fstd[j] for j, f in enumerate(data.frames)},
        frame_rms=frame_rms,
        rms=rms,
        sigma0=sol.sigma0,
        redundancy=int(problem.redundancy),
        iterations=sol.lm.iterations,
        converged=sol.lm.converged,
        stop_reason=sol.lm.stop_reason,
        init=_init_record(init),
        initial=initial,
        outliers=outliers,
        options=options,
        method=method,
        warnings=_rig_warnings(cams, data),
        observations=_observations_of(data),
    )
    if problem.board_free:
        result.board = st.board.copy()
        result.board_std = sol.board_std()
    return result
