"""The rig result (:class:`RigResult`, file format ``planecal-rig``), pose covariances and the
assembly of a result from the bundle solution.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..._errors import FileFormatError, InputError
from ..._util import format_mismatch, read_json, same_version
from ...geometry.pose import Pose
from ...geometry.rotation import left_jacobian_inverse, rotvec_from_R
from ...models.camera import Camera, PosedCamera
from ...observations import RIG_OBSERVATIONS_FORMAT, Observations, RigObservations
from ..bundle import BundleSolution
from ..observability import board_fraction, edge_on_warnings
from ..outliers import rig_outlier_rows
from ..results import (
    CameraQuantities,
    _string_list,
    check_copies,
    check_std_covariance,
    duplicate_view_warnings,
    embedded_block,
    nan_to_none,
    own_copy,
    quality_warnings,
    read_array,
    read_bool,
    read_count,
    read_covariance,
    read_free_names,
    read_list,
    read_number,
    read_object,
    read_pose,
    read_rows,
    read_scatter_factors,
    read_std,
    read_text,
    reading_fields,
    write_result_json,
)
from .data import _RigData, single_frame_links
from .initialise import RigInit
from .orient import board_symmetries
from .pairing import pairing_warnings

#: the columns of a rig's ``outliers`` and ``removed_points`` rows
_OUTLIER_COLUMNS = (("camera", "text"), ("frame", "text"), ("point", "count"), ("residual px", "px"))
_REMOVED_COLUMNS = _OUTLIER_COLUMNS + (("round", "count"),)

RIG_RESULT_FORMAT = "planecal-rig"
#: Deprecated name of :data:`RIG_RESULT_FORMAT` (it collided with the rig observations' format).
RIG_FORMAT = RIG_RESULT_FORMAT
RIG_VERSION = 1


@dataclass(eq=False)  # identity (a generated == compared arrays: numpy's ambiguous-truth error)
class RigCamera(CameraQuantities):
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
        """Camera ``name`` of a rig file (its entry of ``cameras``), every field checked (see the readers
        of :mod:`planecal.solvers.results`)."""
        at = f"cameras.{name}"
        d = read_object(d, at)
        try:
            cam = Camera.from_dict(d["camera"])
        except InputError as exc:
            raise InputError(f"{at}: {exc.message}", hint=exc.hint) from None
        check_copies(d, cam, f"{at}.")
        free = read_free_names(d["free_parameters"], cam, f"{at}.free_parameters")
        std = read_std(d["std"], f"{at}.std")
        cov = read_covariance(d["covariance"], f"{at}.covariance", len(free))
        check_std_covariance(std, free, cov, f"{at}.")
        views = [read_object(v, f"{at}.views[{i}]") for i, v in enumerate(read_list(d.get("views", []), f"{at}.views"))]
        return cls(
            name=name,
            camera=cam,
            std=std,
            free_names=free,
            covariance=cov,
            rms=read_number(d["rms"], f"{at}.rms", nonneg=True),
            n_points=read_count(d["n_points"], f"{at}.n_points"),
            view_names=[read_text(v["name"], f"{at}.views[{i}].name") for i, v in enumerate(views)],
            per_view_rms=np.array([read_number(v["rms"], f"{at}.views[{i}].rms", nonneg=True)
                                   for i, v in enumerate(views)], dtype=np.float64),
            residuals=[read_array(v.get("residuals", []), f"{at}.views[{i}].residuals", (-1, 2), empty=(0, 2))
                       for i, v in enumerate(views)],
            options=read_object(d.get("options", {}), f"{at}.options"),
        )


@dataclass(eq=False)  # identity (see RigCamera)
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
    removed_points
        ``(camera, frame, point id, residual px, round)`` of every point removed by
        ``reject_outliers`` (:mod:`planecal.solvers.outliers`); the result is computed without them,
        and ``observations`` no longer hold them. Empty without outlier rejection.
    scatter_factors
        Parameter label (``right.fx``, ``right.tx``) -> factor by which the estimates scatter over the
        frames more than their reported standard deviations allow, where the check of
        :func:`~planecal.solvers.view_scatter.frame_scatter` rejects independent corner errors (the
        factors the "standard deviations are likely too small" warning names). Empty where it passes
        or does not apply (no refinement, a refined board, held intrinsics with a covariance or as
        priors).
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
    removed_points: list[tuple[str, str, int, float, int]] = field(default_factory=list)
    scatter_factors: dict[str, float] = field(default_factory=dict)

    def __repr__(self) -> str:
        """A one-line summary (the generated repr printed every pose, covariance and observation: tens of
        kB in a notebook cell); :func:`planecal.report.summary.format_rig` prints the full summary."""
        cams = ", ".join(f"{n} {c.camera.model}" for n, c in self.cameras.items())
        state = "converged" if self.converged else "not converged"
        extra = (f", {len(self.removed_points)} points removed" if self.removed_points else "") + (
            f", {len(self.warnings)} warning{'s' if len(self.warnings) != 1 else ''}" if self.warnings else "")
        return (f"RigResult({len(self.cameras)} cameras: {cams}; reference {self.reference}, {len(self.frames)} "
                f"frames, RMS {self.rms:.4g} px, {self.method}, {state}{extra})")

    # ------------------------------------------------------------------ convenience
    @property
    def camera_names(self) -> list[str]:
        """The cameras' names, in the rig's order (the reference camera is among them)."""
        return list(self.cameras)

    @property
    def frame_names(self) -> list[str]:
        """The frames' names (the board poses, the views' shared names), in order."""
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
        """The rig result file's JSON object (docs/file_formats.md; :meth:`save` writes it, :meth:`from_dict`
        reads it)."""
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
            "init": nan_to_none(self.init),  # (JSON has no NaN or infinity: null, as a single camera's file)
            "initial": nan_to_none(self.initial),
            "outliers": [list(o) for o in self.outliers],
            "removed_points": [list(p) for p in self.removed_points],
            "scatter_factors": dict(self.scatter_factors),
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
            raise format_mismatch(where, got, RIG_RESULT_FORMAT, hint="planecal.load reads every planecal file as what "
                                                                   "it is")
        if not same_version(d.get("version"), RIG_VERSION):
            raise FileFormatError(f"{where}: unsupported {RIG_RESULT_FORMAT} version {d.get('version')!r}")
        if "frames" in d and (not isinstance(d["frames"], dict) or not d["frames"]):
            raise FileFormatError(f"{where}: malformed rig result (no frames: a rig calibration has at least one; "
                                  "the file was edited or truncated)")
        with reading_fields(where, "rig result", type_names=True):
            cams = {n: RigCamera.from_dict(n, c) for n, c in read_object(d["cameras"], "cameras").items()}
            if not cams:
                raise InputError("field 'cameras' is empty: a rig result has at least one camera")
            reference = read_text(d["reference"], "reference")
            if reference not in cams:
                raise InputError(f"field 'reference' names {reference!r}, which is not one of the cameras "
                                 f"({', '.join(cams)})")
            cam_from_ref = _per_camera(d["cam_from_ref"], "cam_from_ref", cams)
            ref_pose = read_pose(cam_from_ref[reference], f"cam_from_ref.{reference}")
            if not (np.allclose(ref_pose.R, np.eye(3), atol=1e-9) and np.allclose(ref_pose.t, 0.0, atol=1e-9)):
                raise InputError(f"field 'cam_from_ref.{reference}' is not the identity, but {reference!r} is the "
                                 "reference camera, whose frame is the rig frame",
                                 hint="the file was edited: the reference is the camera with the identity pose; "
                                 "calibrate again with --reference to change it")
            ext_std = _per_camera(d["extrinsics_std"], "extrinsics_std", cams)
            ext_cov = _per_camera(d["extrinsics_cov"], "extrinsics_cov", cams)
            frames = {n: read_object(f, f"frames.{n}") for n, f in read_object(d["frames"], "frames").items()}
            board = d.get("board")
            if board is not None:
                board = read_object(board, "board")
                points = read_array(board["points"], "board.points", (-1, 3))
                board_std = read_array(board["std"], "board.std", points.shape, null=True, nonneg=True)
            return cls(
                cameras=cams,
                reference=reference,
                cam_from_ref={n: read_pose(p, f"cam_from_ref.{n}") for n, p in cam_from_ref.items()},
                std={n: {k: read_array(v, f"extrinsics_std.{n}.{k}", (3,), null=True, nonneg=True).tolist()
                         for k, v in read_object(s, f"extrinsics_std.{n}").items()}
                     for n, s in ext_std.items()},
                extrinsic_cov={n: read_covariance(c, f"extrinsics_cov.{n}", 6) for n, c in ext_cov.items()},
                frames={n: read_pose(f["ref_from_board"], f"frames.{n}.ref_from_board") for n, f in frames.items()},
                frame_std={n: read_array(f["std"], f"frames.{n}.std", (6,), null=True, nonneg=True)
                           for n, f in frames.items()},
                frame_rms={n: read_number(f["rms"], f"frames.{n}.rms", nonneg=True) for n, f in frames.items()},
                rms=read_number(d["rms"], "rms", nonneg=True),
                sigma0=read_number(d["sigma0"], "sigma0", nonneg=True, null=True),  # null: not refined
                redundancy=read_count(d["redundancy"], "redundancy"),
                iterations=read_count(d["iterations"], "iterations"),
                converged=read_bool(d["converged"], "converged"),
                stop_reason=read_text(d["stop_reason"], "stop_reason"),
                init=read_object(d.get("init", {}), "init"),
                initial=read_object(d.get("initial", {}), "initial"),
                outliers=read_rows(d.get("outliers", []), "outliers", _OUTLIER_COLUMNS),
                removed_points=read_rows(d.get("removed_points", []), "removed_points", _REMOVED_COLUMNS),
                options=read_object(d.get("options", {}), "options"),
                method=read_text(d.get("method", "factorization"), "method"),
                board=None if board is None else points,
                board_std=None if board is None else board_std,
                warnings=_string_list(d.get("warnings", []), "warnings"),  # absent in older files: none
                observations=_embedded_rig_observations(d, where),
                scatter_factors=read_scatter_factors(d.get("scatter_factors", {}), [  # absent in older files
                    f"{n}.{p}" for n, c in cams.items()
                    for p in (*c.camera.param_names, "rx", "ry", "rz", "tx", "ty", "tz")]),
            )

    @classmethod
    def load(cls, path: str | os.PathLike) -> RigResult:
        """Read a file written by :meth:`save`."""
        return cls.from_dict(read_json(path), str(path))


def _per_camera(v, name: str, cams: dict) -> dict:
    """A rig file's object of one entry per camera (``cam_from_ref``, ...): exactly its cameras."""
    v = read_object(v, name)
    if set(v) != set(cams):
        missing, extra = [n for n in cams if n not in v], [n for n in v if n not in cams]
        what = f"lacks camera {missing[0]!r}" if missing else f"has {extra[0]!r}, which is not one of the cameras"
        raise InputError(f"field '{name}' {what} ({', '.join(cams)})")
    return v


def _embedded_rig_observations(d: dict, where: str) -> RigObservations | None:
    """The rig observations saved in a rig result (field ``observations``, a rig observations
    document with its own ``format`` and ``version``), or None for files written without them."""
    block = embedded_block(d, where, RIG_OBSERVATIONS_FORMAT)
    if block is None:
        return None
    cams = block.get("cameras")
    if not isinstance(cams, dict) or not cams:
        raise FileFormatError(f"{where}: the saved observations need a non-empty 'cameras' object")
    return RigObservations({k: Observations.from_dict(v, f"{where}: observations of camera {k!r}")
                            for k, v in cams.items()})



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


def fewer_terms(lens, estimated, camera: str | None = None) -> str:
    """The advice of a finding that the lens distortion is not determined: the next simpler set of
    the terms the camera estimated (a rig has no ``distortion auto``), the last term left out (and
    its partner with it: ``p1``, ``p2`` come as a pair), or none when one term was estimated; never
    the set that was already applied (``--distortion k1,k2`` was advised ``e.g. distortion k1,k2``).
    For a ``camera`` of a rig the advice is for that camera alone, ``e.g. distortion left=k1`` (the
    command line's ``--distortion NAME=TERMS``; in Python ``distortion={"left": "k1"}``): the terms
    for all cameras would drop terms of the others too.

    Parameters
    ----------
    lens
        The camera's lens model.
    estimated
        Names of the parameters the camera estimated (its distortion terms among them, in model order).
    camera
        The camera's name in its rig, or None (the advice names the terms alone).
    """
    terms = [q for q in lens.distortion_names if q in set(estimated)]
    fewer = terms[:-1]
    if ("p1" in fewer) != ("p2" in fewer):
        fewer = [q for q in fewer if q not in ("p1", "p2")]
    return "e.g. distortion " + ("" if camera is None else f"{camera}=") + (",".join(fewer) if fewer else "none")


def rig_findings_args(cam: RigCamera, obs: Observations, estimated=None) -> dict:
    """The arguments of :func:`~planecal.solvers.observability.findings` (and of ``quality_warnings``)
    for one camera of a rig: its covariance for the correlations, its board's extent, the advice
    (:func:`fewer_terms` of ``estimated``, default the camera's free parameters, for that camera)."""
    return dict(covariance=cam.covariance, free_names=cam.free_names, board_fraction=board_fraction(obs),
                fewer=fewer_terms(cam.camera.lens, cam.free_names if estimated is None else estimated, cam.name))


def _rig_warnings(cams: dict[str, RigCamera], data: _RigData, cam_from_ref: dict[str, Pose],
                  frames: dict[str, Pose]) -> list[str]:
    """:func:`~planecal.solvers.results.quality_warnings` of every camera, named, and its views
    seen nearly edge-on (:func:`~planecal.solvers.observability.edge_on_warnings`; a view's
    ``cam_from_board`` is ``cam_from_ref @ frames[view]``)."""
    out = []
    for (n, c), o in zip(cams.items(), data.obs):
        where = f"camera {n!r}: "
        out += quality_warnings(c.camera, c.std, c.rms, where=where,
                                points=np.concatenate([v.image_points for v in o.views]), **rig_findings_args(c, o))
        out += duplicate_view_warnings(o.views, where=where)
        poses = [cam_from_ref[n] @ frames[v.name] for v in o.views]
        out += edge_on_warnings(np.array([p.R for p in poses]), np.array([p.t for p in poses]), o.views, where)
    return out + link_warnings(data)


def link_warnings(data: _RigData) -> list[str]:
    """A warning for every frame on which alone the link between camera groups rests
    (:func:`~planecal.solvers.rig.data.single_frame_links`): the groups' relative pose comes from
    that one board pose, and nothing checks it. For views without ids whose points look the same
    turned (a board whose order a detector may take from the image), the warning adds that their
    numbering, and with it the pose, may be turned: a camera so linked cannot be oriented
    (:mod:`planecal.solvers.rig.orient`), both orders fit one frame equally."""
    out = []
    for f, comps in single_frame_links(data.vis):
        name = data.frames[f]
        groups = " and ".join("[" + ", ".join(data.names[c] for c in comp) + "]" for comp in comps)
        views = [data.obs[c].views[data.view_of[(c, f)]] for c in np.flatnonzero(data.vis[:, f])]
        turnable = any(v.ids is None and np.allclose(v.object_points[:, 2], 0.0)
                       and board_symmetries(v.object_points[:, :2]) for v in views)
        out.append(
            f"frame {name!r} alone links the cameras {groups}: their relative pose rests on that one board pose, "
            "which no other view checks (a frame paired with the wrong board pose would fit as well"
            + ("; and if the board looks the same turned by 180 degrees (a chessboard of even cols + rows, a "
               "symmetric circle grid), a camera may number its points the other way round, which fits one frame "
               "as well and puts that camera's pose 180 degrees off about the board" if turnable else "")
            + "): record more frames that cameras of these groups see at the same time")
    return out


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
        warnings=_rig_warnings(cams, data, init.cam_from_ref, init.frames),
        observations=_observations_of(data),
    )


def _observations_of(data: _RigData) -> RigObservations:
    """The observations a rig result was computed from (one entry per camera, in camera order)."""
    return RigObservations({n: own_copy(data.obs[c]) for c, n in enumerate(data.names)})  # (not the caller's)


def _make_result(data, sol: BundleSolution, names, ref_name, init, initial, options, method,
                 held: dict | None = None, alone: dict | None = None) -> RigResult:
    """The result of the bundle ``sol``; ``held``: the cameras whose intrinsics it held fixed,
    ``alone``: the RMS of cameras calibrated alone (:func:`~planecal.solvers.rig.pairing.pairing_warnings`)."""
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
        options=options,
        method=method,
        warnings=(_rig_warnings(cams, data, cam_from_ref, frames)
                  + pairing_warnings(sol, names, data.undecided, held, alone)),
        observations=_observations_of(data),
    )
    result.outliers = rig_outlier_rows(result)  # (by point id, as removed_points: planecal.solvers.outliers)
    if problem.board_free:
        result.board = st.board.copy()
        result.board_std = sol.board_std()
    return result
