"""Result type of single-camera calibration and its versioned JSON file (``planecal-camera``)."""

from __future__ import annotations

import contextlib
import copy
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._errors import FileFormatError, InputError
from .._util import atomic_write_text, format_mismatch, json_kind, json_text, same_version
from ..geometry.frames import exterior_from_cam_from_world
from ..geometry.pose import Pose
from ..models.camera import Camera
from ..models.photogrammetric import to_paper_frame
from ..observations import FORMAT as OBSERVATIONS_FORMAT
from ..observations import VERSION as OBSERVATIONS_VERSION
from ..observations import Observations
from .observability import FOCAL_REL_STD, board_fraction, findings, fold_warning
from .outliers import outlier_rows
from .view_scatter import frame_scatter, view_scatter_warning

__all__ = ["CalibrationResult", "CAMERA_FORMAT", "RESULT_VERSION", "embedded_observations", "nan_to_none",
           "quality_warnings", "result_from_bundle", "write_result_json"]

CAMERA_FORMAT = "planecal-camera"
RESULT_VERSION = 1

# Thresholds of the result warnings (docs/user_guide.md, "Warnings in a result").
DETECTOR_NOISE_PX = 0.5
"""Noise of a sub-pixel corner detector on sharp images: at most about 0.5 px (typically 0.02-0.3 px)."""
RMS_WARNING_FACTOR = 10.0
"""A reprojection RMS above ``RMS_WARNING_FACTOR * DETECTOR_NOISE_PX`` (5 px) is not detector noise:
wrong detections or correspondences, a wrong target size, or a lens model that does not fit."""
FOCAL_REL_STD_WARNING = FOCAL_REL_STD
"""A focal length whose standard deviation exceeds 5 % of it is not determined by the views (a
good calibration gives 0.1-1 %); the value may be many sigma from the truth."""
ASPECT_RANGE = (0.5, 2.0)
"""Plausible range of ``fy / fx`` (pixel aspect ratio): outside it the estimate is implausible."""


def duplicate_view_warnings(views, where: str = "") -> list[str]:
    """One warning per view whose image points equal an earlier view's, pixel for pixel (one for all of
    them beyond :data:`DUPLICATE_PAIRS_SHOWN`).

    Two images of a real camera never give bit-identical corners, so such a view is one image
    given twice (under two names): it counts twice in the adjustment and makes the reported
    standard deviations too small (by sqrt(2) where every view is doubled). ``views``: the
    :class:`~planecal.observations.View` list; ``where`` prefixes each message.
    """
    first: dict[bytes, str] = {}
    pairs = []
    for v in views:  # (a hash per view, not per point)
        key = np.ascontiguousarray(v.image_points, dtype=np.float64).tobytes()
        if key in first:
            pairs.append((first[key], v.name))
        else:
            first[key] = v.name
    why = "one image given twice counts twice and makes the standard deviations too small"
    if len(pairs) <= DUPLICATE_PAIRS_SHOWN:
        return [f"{where}views {a!r} and {b!r} have the same image points, pixel for pixel: {why}; remove the copy"
                for a, b in pairs]
    # (one warning: a folder given twice gave one per view, 1287 warnings for 1300 views)
    shown = ", ".join(f"{a!r} and {b!r}" for a, b in pairs[:DUPLICATE_PAIRS_SHOWN])
    return [f"{where}{len(pairs)} views have the same image points as an earlier view, pixel for pixel ({shown} and "
            f"{len(pairs) - DUPLICATE_PAIRS_SHOWN} more): {why}; remove the copies"]


#: Views repeating earlier ones that :func:`duplicate_view_warnings` names one warning each; more are one warning.
DUPLICATE_PAIRS_SHOWN = 3


def quality_warnings(camera: Camera, std: dict[str, float], rms: float, *, where: str = "",
                     points: np.ndarray | None = None, covariance: np.ndarray | None = None,
                     free_names: list[str] | None = None, board_fraction: float | None = None,
                     fewer: str = "distortion auto", method: str = "bundle") -> list[str]:
    """Warnings about a calibration that converged but whose numbers should not be trusted.

    Checks (thresholds in this module): the principal point lies outside the image area
    ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``; an aspect ratio
    ``fy/fx`` outside :data:`ASPECT_RANGE`; the reprojection RMS exceeds
    ``RMS_WARNING_FACTOR * DETECTOR_NOISE_PX``; the relative standard deviation of ``fx`` or
    ``fy`` exceeds :data:`FOCAL_REL_STD_WARNING`; the image ``points`` (all views, (N, 2)) all
    lie in the top-left quarter of the image (a wrong ``image_size``, e.g. declared at twice
    the resolution of the images); every parameter the views do not determine, with what to
    add (:func:`planecal.solvers.observability.findings`, given ``covariance``, ``free_names``
    for the correlations and ``board_fraction``). ``where`` prefixes each message (e.g.
    ``"camera 'left': "``); ``fewer`` says how to estimate fewer distortion terms; ``method``: the
    method that calibrated (``bundle``, ``classic``, ``tsai``; the advice names only what it accepts).
    """
    out = []
    K = camera.K
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    W, H = camera.image_size
    if not (-0.5 <= cx <= W - 0.5 and -0.5 <= cy <= H - 0.5):
        out.append(f"{where}the principal point ({cx:.1f}, {cy:.1f}) lies outside the {W} x {H} image: the "
                   "views do not determine it (add views tilted in varied directions, or fix it at the centre)")
    # (a non-positive focal length is no camera at all: Camera refuses it, solve_bundle raises)
    if not (ASPECT_RANGE[0] <= fy / fx <= ASPECT_RANGE[1]):
        out.append(f"{where}implausible aspect ratio fy/fx = {fy / fx:.3g} (fx = {fx:.4g}, fy = {fy:.4g})")
    limit = RMS_WARNING_FACTOR * DETECTOR_NOISE_PX
    if np.isfinite(rms) and rms > limit:
        out.append(f"{where}the reprojection RMS {rms:.3g} px is {rms / DETECTOR_NOISE_PX:.0f} times the noise of a "
                   f"sub-pixel corner detector (<= {DETECTOR_NOISE_PX} px): check the detections, the target size "
                   "and the lens model")
    if points is not None and len(points):
        lo, hi = np.min(points, 0), np.max(points, 0)
        if hi[0] < 0.5 * W and hi[1] < 0.5 * H:
            out.append(f"{where}the image points of all views lie in the top-left quarter of the declared {W} x {H} "
                       f"image (within [{lo[0]:.0f}, {hi[0]:.0f}] x [{lo[1]:.0f}, {hi[1]:.0f}]): check image_size "
                       "(the size of the images, in pixels)")
    fold = fold_warning(camera, points, where)
    if fold is not None:
        out.append(fold)
    found = findings(camera, std, covariance, free_names, board_fraction=board_fraction, where=where, fewer=fewer,
                     points=points, method=method)
    out += [f.message for f in found]
    if found:
        out.append(f"{where}the standard deviations are unreliable here: they are linearised at a solution the views "
                   "do not determine well, so they hold only near it (on weak synthetic sets another minimum of about "
                   "the same cost may lie tens of pixels of fx away; docs/benchmarks.md, 'Weak data')")
    return out


def nan_to_none(obj):
    """JSON has no NaN: write "not estimated" (NaN) values as null, recursively.

    A numeric array is converted in one go (no walk over its numbers: the residuals of a 10 000-view
    result are 1.4 million of them), with None where it is not finite."""
    if isinstance(obj, float):
        return None if not np.isfinite(obj) else obj
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "biu":
            return obj.tolist()
        if obj.dtype.kind == "f":
            bad = ~np.isfinite(obj)
            if not bad.any():
                return obj.tolist()
            out = obj.astype(object)
            out[bad] = None
            return out.tolist()
        return nan_to_none(obj.tolist())
    if isinstance(obj, np.floating):
        return nan_to_none(float(obj))
    if isinstance(obj, dict):
        return {k: nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [nan_to_none(v) for v in obj]
    return obj


def _float(v) -> float:
    return float("nan") if v is None else float(v)


class CameraQuantities:
    """``K``, ``dist``, ``params`` and ``image_size`` of a result's ``camera`` (a :class:`Camera`).

    A base of the result classes that hold one calibrated camera (:class:`CalibrationResult`,
    :class:`~planecal.solvers.rig.RigCamera`): the quantities are the camera's, never copies.
    """

    __slots__ = ()

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        return self.camera.K

    @property
    def dist(self) -> np.ndarray:
        """Distortion coefficients in OpenCV order (see :attr:`Camera.dist`)."""
        return self.camera.dist

    @property
    def params(self) -> dict[str, float]:
        """Every model parameter by name."""
        return dict(zip(self.camera.param_names, self.camera.params.tolist()))

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the camera's images, pixels."""
        return self.camera.image_size


@dataclass(eq=False)  # identity (a generated == compared arrays: numpy's ambiguous-truth error)
class CalibrationResult(CameraQuantities):
    """Calibration of one camera from views of a planar target.

    Attributes
    ----------
    camera
        The calibrated :class:`~planecal.models.Camera` (model, parameters, image size).
    std
        Standard deviation of every model parameter by name (``fx``, ``fy``, ``cx``, ``cy``,
        ``skew``, ``k1``, ...); 0 for fixed parameters. sigma0^2-scaled (Zhang Y-J §2.3).
    free_names
        Names of the estimated parameters, the order of ``covariance``.
    covariance
        Covariance of the free parameters (sigma0^2 scaled).
    rms
        Reprojection RMS in pixels, ``sqrt(sum |r|^2 / n_points)`` (as OpenCV reports it).
    sigma0
        A-posteriori standard deviation of unit weight, ``sqrt(v^T P v / redundancy)``; for unit
        image weights, the per-coordinate residual sigma in pixels.
    redundancy
        Number of observations minus number of unknowns.
    view_names, per_view_rms
        Per view: name and RMS (pixels).
    poses
        Per view ``cam_from_board`` (:class:`~planecal.geometry.Pose`).
    pose_std
        (V, 6) standard deviations of each pose: rotation (rad, about the camera axes, left
        increment) and translation (board units).
    residuals
        Per view (N_v, 2) residuals ``projected - measured`` (pixels).
    iterations, converged, stop_reason
        Optimiser record.
    init
        Initialisation record (method, initial f and principal point, principal lines...).
    board, board_std
        Refined board coordinates and their standard deviations (rigorous mode), else None.
    outliers
        ``(view, point id, residual norm px)`` of the points with a residual coordinate above
        3 sigma0 (data snooping; :func:`~planecal.solvers.outliers.outlier_rows`); they are
        reported, not removed. A point is named as in ``removed_points``: by its id where the
        view has ids, else by its index in the view as given. Empty where sigma0 is not
        estimated (not evaluated).
    options
        The options of the call, for the record.
    cam_from_world
        For calibrations from planes at known positions (``View.world_from_board`` given):
        the single camera pose in the world frame; ``poses`` are then
        ``cam_from_world @ world_from_board`` of each view. None otherwise.
    method
        Name of the method that produced the result (``"bundle"``, ``"tsai"``, ...).
    warnings
        Reasons not to trust the numbers although the optimiser converged (principal point
        outside the image, RMS far above detector noise, poorly determined focal length; see
        :func:`quality_warnings`). Saved in the file; empty for a sound result.
    observations
        A copy of the observations the result was computed from (image points, board points,
        ids; the caller's later edits of theirs do not change it), saved
        in the file so that everything in the result can be recomputed from it (the residual
        vectors at their image positions, the coverage, the full joint covariance of
        :func:`planecal.projection_uncertainty`; docs/report.md). None in files written before
        they were saved.
    removed_points
        ``(view, point id, residual px, round)`` of every point removed by ``reject_outliers``
        (:mod:`planecal.solvers.outliers`); the result is computed without them, and
        ``observations`` no longer hold them. Empty without outlier rejection.
    scatter_factors
        Parameter name -> factor by which the scatter of the estimates over the views exceeds
        what its reported standard deviation allows, for the parameters where the check of
        :mod:`planecal.solvers.view_scatter` rejects independent corner errors (the factors the
        "standard deviations are likely too small" warning names, from 1.5 on). Empty where the
        check passes or does not apply (fewer than 3 views, a refined board, other methods).
    """

    camera: Camera
    std: dict[str, float]
    free_names: list[str]
    covariance: np.ndarray
    rms: float
    sigma0: float
    redundancy: int
    view_names: list[str]
    per_view_rms: np.ndarray
    poses: list[Pose]
    pose_std: np.ndarray
    residuals: list[np.ndarray]
    iterations: int
    converged: bool
    stop_reason: str
    init: dict = field(default_factory=dict)
    board: np.ndarray | None = None
    board_std: np.ndarray | None = None
    outliers: list[tuple[str, int, float]] = field(default_factory=list)
    options: dict = field(default_factory=dict)
    cam_from_world: Pose | None = None
    method: str = "bundle"
    warnings: list[str] = field(default_factory=list)
    observations: Observations | None = None
    removed_points: list[tuple[str, int, float, int]] = field(default_factory=list)
    scatter_factors: dict[str, float] = field(default_factory=dict)

    # ------------------------------------------------------------------ convenience
    # (K, dist, params, image_size: CameraQuantities)
    def __repr__(self) -> str:
        """A one-line summary, as :class:`~planecal.Observations` has: the generated repr printed every
        residual, pose and covariance entry (35 kB for 13 views of 54 points, the output of a notebook cell
        holding a result). :func:`planecal.report.summary.format_calibration` prints the full summary."""
        w, h = self.camera.image_size
        K = self.camera.K
        focal = "".join(f", {n} {v:.6g}" for n, v in (("fx", K[0, 0]), ("fy", K[1, 1]), ("cx", K[0, 2]),
                                                        ("cy", K[1, 2])))
        state = "converged" if self.converged else "not converged"
        extra = (f", {len(self.removed_points)} points removed" if self.removed_points else "") + (
            f", {len(self.warnings)} warning{'s' if len(self.warnings) != 1 else ''}" if self.warnings else "")
        return (f"CalibrationResult({self.camera.model}, {w}x{h} px, {len(self.view_names)} views, {self.n_points} "
                f"points{focal}, RMS {self.rms:.4g} px, {self.method}, {state}{extra})")

    @property
    def n_points(self) -> int:
        """Number of image points the result was computed from (the rows of every view's ``residuals``)."""
        return int(sum(len(r) for r in self.residuals))

    def worst_views(self, n: int = 3) -> list[tuple[str, float]]:
        """The ``n`` views with the largest RMS, worst first (all of them when ``n`` exceeds their number)."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:  # (-1 was a slice: all but the best)
            raise InputError(f"worst_views: n must be a whole number of views (0 or more), got {n!r}")
        k = np.argsort(-self.per_view_rms)[:n]
        return [(self.view_names[i], float(self.per_view_rms[i])) for i in k]

    def paper_frame(self) -> dict | None:
        """For the photogrammetric model: interior orientation in the paper's frame (y up)."""
        if self.camera.model != "photogrammetric":
            return None
        d = to_paper_frame(self.camera.params)
        s = to_paper_frame(np.array([self.std[n] for n in self.camera.param_names]))
        return {k: float(v) for k, v in d.items()} | {f"{k}_std": float(abs(v)) for k, v in s.items()}

    # ------------------------------------------------------------------ file
    def to_dict(self) -> dict:
        """The result file's JSON object (docs/file_formats.md; :meth:`save` writes it, ``from_dict`` reads it)."""
        views = []
        for i, name in enumerate(self.view_names):
            ext = exterior_from_cam_from_world(self.poses[i])
            views.append(
                {
                    "name": name,
                    "rms": float(self.per_view_rms[i]),
                    "n_points": int(len(self.residuals[i])),
                    "cam_from_board": self.poses[i].to_dict(),
                    "pose_std": self.pose_std[i],  # (arrays: nan_to_none converts them whole)
                    "exterior_photogrammetric": {
                        "phi": ext["phi"],
                        "omega": ext["omega"],
                        "kappa": ext["kappa"],
                        "S": ext["S"],
                    },
                    "residuals": np.round(self.residuals[i], 6),
                }
            )
        d = {
            "format": CAMERA_FORMAT,
            "version": RESULT_VERSION,
            "camera": self.camera.to_dict(),
            "K": self.K.tolist(),
            **({"dist": self.dist.tolist()} if self.camera.has_opencv_dist else {}),
            "std": self.std,
            "free_parameters": self.free_names,
            "covariance": self.covariance.tolist(),
            "rms": self.rms,
            "sigma0": self.sigma0,
            "redundancy": self.redundancy,
            "iterations": self.iterations,
            "converged": self.converged,
            "stop_reason": self.stop_reason,
            "views": views,
            "init": self.init,
            "outliers": [list(o) for o in self.outliers],
            "options": self.options,
            "method": self.method,
            "warnings": list(self.warnings),
            "removed_points": [list(p) for p in self.removed_points],
            "scatter_factors": dict(self.scatter_factors),
        }
        if self.cam_from_world is not None:
            d["cam_from_world"] = self.cam_from_world.to_dict()
        pf = self.paper_frame()
        if pf is not None:
            d["paper_frame"] = pf
        if self.board is not None:
            d["board"] = {"points": self.board.tolist(), "std": self.board_std.tolist()}
        d = nan_to_none(d)
        if self.observations is not None:  # finite by construction: no NaN to translate
            d["observations"] = self.observations.to_dict()
        return d

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write the result as a ``planecal-camera`` JSON file, atomically."""
        return write_result_json(path, self.to_dict(), force=force)

    @classmethod
    def from_dict(cls, d: dict, where: str = "result") -> CalibrationResult:
        """Read a ``planecal-camera`` dictionary (see :meth:`to_dict`), every field checked.

        Raises
        ------
        FileFormatError
            A missing field, a field of the wrong JSON type or shape, or a value no calibration
            gives (a negative RMS or count, ``converged`` not a boolean, a covariance that is
            not symmetric with a non-negative diagonal, ...): one line naming ``where`` and the field.
        """
        if d.get("format") != CAMERA_FORMAT:
            raise format_mismatch(where, d.get("format"), CAMERA_FORMAT,
                               hint="planecal.load reads every planecal file as what it is")
        if not same_version(d.get("version"), RESULT_VERSION):
            raise FileFormatError(f"{where}: unsupported version {d.get('version')!r}")
        if "views" in d and (not isinstance(d["views"], list) or not d["views"]):
            raise FileFormatError(f"{where}: malformed camera result (no views: a calibration has at least one; "
                                  "the file was edited or truncated)")
        with reading_fields(where, "camera result"):
            cam = Camera.from_dict(d["camera"])  # (its messages name the camera and the field)
            check_copies(d, cam)
            free = read_free_names(d["free_parameters"], cam)
            views = [read_object(v, f"views[{i}]") for i, v in enumerate(d["views"])]
            board = d.get("board")
            if board is not None:
                board = read_object(board, "board")
                points = read_array(board["points"], "board.points", (-1, 3))
                board_std = read_array(board["std"], "board.std", points.shape, null=True, nonneg=True)
            cam_from_world = d.get("cam_from_world")
            result = cls(
                camera=cam,
                std=read_std(d["std"], "std"),
                free_names=free,
                covariance=read_covariance(d["covariance"], "covariance", len(free)),
                rms=read_number(d["rms"], "rms", nonneg=True),
                sigma0=read_number(d["sigma0"], "sigma0", nonneg=True, null=True),
                redundancy=read_count(d["redundancy"], "redundancy"),
                view_names=[read_text(v["name"], f"views[{i}].name") for i, v in enumerate(views)],
                per_view_rms=np.array([read_number(v["rms"], f"views[{i}].rms", nonneg=True)
                                       for i, v in enumerate(views)], dtype=np.float64),
                poses=[read_pose(v["cam_from_board"], f"views[{i}].cam_from_board") for i, v in enumerate(views)],
                pose_std=np.array([read_array(v["pose_std"], f"views[{i}].pose_std", (6,), null=True, nonneg=True)
                                   for i, v in enumerate(views)], dtype=np.float64).reshape(-1, 6),
                residuals=[read_array(v["residuals"], f"views[{i}].residuals", (-1, 2), empty=(0, 2))
                           for i, v in enumerate(views)],
                iterations=read_count(d["iterations"], "iterations"),
                converged=read_bool(d["converged"], "converged"),
                stop_reason=read_text(d["stop_reason"], "stop_reason"),
                init=read_object(d.get("init", {}), "init"),
                board=None if board is None else points,
                board_std=None if board is None else board_std,
                outliers=read_rows(d.get("outliers", []), "outliers", OUTLIER_COLUMNS),
                options=read_object(d.get("options", {}), "options"),
                cam_from_world=None if cam_from_world is None else read_pose(cam_from_world, "cam_from_world"),
                method=read_text(d.get("method", "bundle"), "method"),
                warnings=_string_list(d.get("warnings", []), "warnings"),  # absent in older files: none
                observations=embedded_observations(d, where),
                removed_points=read_rows(d.get("removed_points", []), "removed_points", REMOVED_COLUMNS),
                scatter_factors=read_scatter_factors(d.get("scatter_factors", {}), free),  # absent in older files
            )
            _check_residual_counts(result, views)
            check_std_covariance(result.std, result.free_names, result.covariance)
            if result.observations is not None and tuple(result.observations.image_size) != cam.image_size:
                w, h = result.observations.image_size
                raise InputError(f"field 'camera.image_size' is {cam.image_size[0]} x {cam.image_size[1]} px but the "
                                 f"saved observations are of {w} x {h} px images: the camera was calibrated from them",
                                 hint=_EDITED)
            return result


def check_std_covariance(std: dict[str, float], free: list[str], cov: np.ndarray, where: str = "") -> None:
    """Each estimated parameter's ``std`` must be the root of its covariance's diagonal entry (they are
    written from it): an edited ``free_parameters`` (another parameter named) or ``std`` was loaded and
    gave other numbers in the summary and in every propagated uncertainty. ``where``: the fields' prefix."""
    var = np.diag(np.asarray(cov, dtype=np.float64)) if len(free) else np.zeros(0)
    for n, v in zip(free, var):
        s = std.get(n)
        if s is None or not (np.isfinite(v) and np.isfinite(s)):
            continue
        r = float(np.sqrt(max(v, 0.0)))
        if abs(s - r) > 1e-9 * max(s, r) + 1e-300:
            raise InputError(f"field '{where}std.{n}' is {s:.12g} but the covariance of '{where}free_parameters' gives "
                             f"{n} a standard deviation of {r:.12g}: the two were written together",
                             hint=_EDITED)


def _check_residual_counts(result: CalibrationResult, views: list) -> None:
    """Each view's residuals: as many as its ``n_points`` says (when given) and as its points in the
    embedded observations (when saved); an edited or truncated list failed later, in the report's
    plots, as an internal error."""
    obs = None if result.observations is None else {v.name: len(v) for v in result.observations.views}
    for i, (v, r) in enumerate(zip(views, result.residuals)):
        if "n_points" in v:
            n = read_count(v["n_points"], f"views[{i}].n_points")
            if n != len(r):
                raise InputError(f"field 'views[{i}].residuals' holds {len(r)} points but 'views[{i}].n_points' is {n}",
                                 hint=_EDITED)
        if obs is not None and result.view_names[i] in obs and obs[result.view_names[i]] != len(r):
            raise InputError(f"field 'views[{i}].residuals' holds {len(r)} points but the saved observations of view "
                             f"{result.view_names[i]!r} have {obs[result.view_names[i]]}", hint=_EDITED)


# ------------------------------------------------------------------ reading a result's fields
# Each reader takes a field's JSON value and its name (``views[3].rms``) and returns the value, or
# raises an InputError naming the field and what it must be; :func:`reading_fields` adds the file.
_EDITED = "the file was edited or damaged: correct the field, or calibrate again to write a new file"


def _bad(name: str, must: str, v) -> InputError:
    """``field NAME must be MUST, got V`` (V as JSON spells it: null, true, "yes"; a list or object by its type)."""
    shown = json.dumps(v) if isinstance(v, int | float | str | bool | type(None)) else json_kind(v)
    return InputError(f"field '{name}' must be {must}, got {shown[:60]}", hint=_EDITED)


@contextlib.contextmanager
def in_field(name: str):
    """An :class:`InputError` of reading a part (a camera, a pose) prefixed with the field's name."""
    try:
        yield
    except InputError as exc:
        raise InputError(f"field '{name}': {exc.message}", hint=exc.hint or _EDITED) from None


def read_object(v, name: str) -> dict:
    """A JSON object (a dict)."""
    if not isinstance(v, dict):
        raise _bad(name, "an object", v)
    return v


def read_list(v, name: str) -> list:
    if not isinstance(v, list):
        raise _bad(name, "a list", v)
    return v


def read_text(v, name: str) -> str:
    if not isinstance(v, str):
        raise _bad(name, "a text", v)
    return v


def read_bool(v, name: str) -> bool:
    """A JSON boolean (``true``/``false``; ``"yes"`` or ``1`` is not one)."""
    if not isinstance(v, bool):
        raise _bad(name, "true or false (a JSON boolean)", v)
    return v


def read_number(v, name: str, *, nonneg: bool = False, null: bool = False) -> float:
    """A finite number (non-negative if ``nonneg``); ``null`` (not estimated: NaN) where ``null``."""
    if null and (v is None or (isinstance(v, float) and np.isnan(v))):
        return float("nan")
    must = ("a non-negative number" if nonneg else "a number") + (" or null" if null else "")
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _bad(name, must, v)
    try:
        x = float(v)
    except OverflowError:
        raise _bad(name, must, v) from None
    if not np.isfinite(x) or (nonneg and x < 0):
        raise _bad(name, must, v)
    return x


def read_count(v, name: str) -> int:
    """A whole number >= 0 (a count)."""
    if isinstance(v, bool) or not isinstance(v, int | float) or not (isinstance(v, int) or float(v).is_integer()) \
            or v < 0:
        raise _bad(name, "a whole number >= 0", v)
    return int(v)


def _shape_text(shape) -> str:
    if len(shape) == 1:
        return f"a list of {shape[0]} numbers" if shape[0] >= 0 else "a list of numbers"
    rows = f"{shape[0]} lists" if shape[0] >= 0 else "a list of lists"
    return f"{rows} of {shape[1]} numbers" if shape[0] < 0 else f"a list of {rows} of {shape[1]} numbers"


def read_array(v, name: str, shape, *, null: bool = False, nonneg: bool = False, empty=None) -> np.ndarray:
    """A (nested) list of numbers of ``shape`` (-1: any length) as a float array.

    ``null`` admits ``null`` entries (not estimated: NaN); ``nonneg`` requires the others >= 0;
    ``empty`` is the shape of ``[]`` where an empty list is allowed (``(0, 2)`` for no residuals).
    """
    must = _shape_text(tuple(shape)) + (" (or null)" if null else "") + (", each >= 0" if nonneg else "")
    if empty is not None and isinstance(v, list) and not v:
        return np.zeros(empty)
    if not isinstance(v, list):
        raise _bad(name, must, v)
    try:
        a = np.array(v, dtype=object)
    except ValueError:
        raise _bad(name, must, v) from None
    flat = a.ravel().tolist()
    if any(isinstance(x, list) for x in flat):
        raise InputError(f"field '{name}' must be {must}, got lists of different lengths", hint=_EDITED)
    if a.ndim != len(shape) or any(n >= 0 and n != m for n, m in zip(shape, a.shape)):
        raise InputError(f"field '{name}' must be {must}, got shape {' x '.join(map(str, a.shape)) or '()'}",
                         hint=_EDITED)
    if not all((type(x) is float or type(x) is int) or (null and x is None) for x in flat):
        bad = next(x for x in flat if not ((type(x) is float or type(x) is int) or (null and x is None)))
        raise _bad(name, must, bad)
    try:
        out = a.astype(np.float64)
    except OverflowError:
        raise InputError(f"field '{name}': a number too large for a float", hint=_EDITED) from None
    finite = np.isfinite(out)
    if not null and not finite.all() or np.isinf(out).any():
        raise InputError(f"field '{name}' holds a non-finite number", hint=_EDITED)
    if nonneg and (out[finite] < 0).any():
        raise InputError(f"field '{name}' must be {must}, got {out[finite][out[finite] < 0][0]:g}", hint=_EDITED)
    return out


def read_std(v, name: str) -> dict[str, float]:
    """Standard deviations by parameter name: each >= 0 or null (not estimated)."""
    v = read_object(v, name)
    return {k: read_number(x, f"{name}.{k}", nonneg=True, null=True) for k, x in v.items()}


def read_free_names(v, camera: Camera, name: str = "free_parameters") -> list[str]:
    """The names of the estimated parameters: distinct parameter names of ``camera``'s model."""
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise _bad(name, "a list of parameter names", v)
    unknown = [x for x in v if x not in camera.param_names]
    if unknown or len(set(v)) != len(v):
        what = f"{unknown[0]!r} is not a parameter of model {camera.model!r}" if unknown else "a name is given twice"
        raise InputError(f"field '{name}': {what} ({', '.join(camera.param_names)})", hint=_EDITED)
    return list(v)


#: Tolerances of a covariance read from a file. One written by planecal is computed as
#: ``Q diag(1/w) Q^T`` (exactly non-negative diagonal; symmetric to a few ulp of sqrt(C_ii C_jj))
#: or propagated as ``J C J^T`` (a few ulp of the largest variance): 1e-6 relative and 1e-12 of
#: the largest variance are far above rounding and far below any edit.
COV_SYM_RTOL = 1e-6
COV_ATOL = 1e-12


def read_covariance(v, name: str, n: int) -> np.ndarray:
    """An ``n x n`` covariance: symmetric with a non-negative diagonal, or all null (not estimated)."""
    C = read_array(v, name, (n, n), null=True, empty=(0, 0) if n == 0 else None)
    if n == 0 or np.isnan(C).all():
        return C
    if np.isnan(C).any():
        raise InputError(f"field '{name}' has null entries among numbers (a covariance is all numbers, or all "
                         "null when not estimated)", hint=_EDITED)
    d = np.diag(C)
    scale = float(np.abs(d).max())
    if (d < -COV_ATOL * scale).any():
        i = int(np.argmin(d))
        raise InputError(f"field '{name}' has the negative variance {d[i]:g} at [{i}][{i}] (a covariance's diagonal "
                         "is >= 0)", hint=_EDITED)
    dd = np.sqrt(np.maximum(d, 0.0))
    off = np.abs(C - C.T) > COV_SYM_RTOL * np.outer(dd, dd) + COV_ATOL * scale
    if off.any():
        i, j = map(int, np.argwhere(off)[0])
        raise InputError(f"field '{name}' is not symmetric: [{i}][{j}] = {C[i, j]:g} but [{j}][{i}] = {C[j, i]:g}",
                         hint=_EDITED)
    return C


def read_pose(v, name: str) -> Pose:
    """A pose ``{"R", "t"}`` whose ``R`` is a rotation (:class:`~planecal.geometry.Pose`)."""
    try:
        return Pose.from_dict(v)
    except InputError as exc:
        raise InputError(f"field '{name}': {exc.message}", hint=_EDITED) from None


_ROW_READERS = {"text": read_text, "count": read_count,
                "px": lambda v, name: read_number(v, name, nonneg=True)}


def read_rows(v, name: str, columns: Sequence[tuple[str, str]]) -> list[tuple]:
    """The rows of a list of fixed-length lists (``outliers``, ``removed_points``), every cell checked.

    ``columns``: ``(label, kind)`` per column, ``kind`` one of ``"text"``, ``"count"`` (a whole number
    >= 0) and ``"px"`` (a non-negative number); the labels name the columns in the message.
    """
    rows = read_list(v, name)
    must = f"[{', '.join(label for label, _ in columns)}]"
    out = []
    for i, r in enumerate(rows):
        if not isinstance(r, list) or len(r) != len(columns):
            raise _bad(f"{name}[{i}]", f"a list {must}", r)
        out.append(tuple(_ROW_READERS[kind](x, f"{name}[{i}] ({label})") for x, (label, kind) in zip(r, columns)))
    return out


#: the columns of a single camera's ``outliers`` and ``removed_points`` rows
OUTLIER_COLUMNS = (("view", "text"), ("point", "count"), ("residual px", "px"))
REMOVED_COLUMNS = OUTLIER_COLUMNS + (("round", "count"),)


def check_copies(d: dict, camera: Camera, where: str = "", camera_at: str = "camera.") -> None:
    """The copies of the camera a file holds for other tools must agree with ``camera``.

    A result or intrinsics file writes ``K`` (and ``dist`` for the models whose distortion is
    OpenCV's, and a rig camera its ``image_size``) beside the camera's ``params`` so that other
    programs need not know planecal's models; planecal reads only the ``params``. An edited copy
    would be ignored without a word, so a copy that differs from ``camera`` beyond the round trip
    of its numbers (1e-9 relative) is an error naming the field. ``where``: the prefix of the
    copies' names (``"cameras.cam0."``); ``camera_at``: that of the camera's fields (``""`` when
    they are at the top level, as in an intrinsics file).
    """
    copies = [("K", camera.K)]
    if camera.has_opencv_dist:
        copies.append(("dist", camera.dist))
    if camera_at and "image_size" in d:
        copies.append(("image_size", np.asarray(camera.image_size, dtype=np.float64)))
    for key, value in copies:
        if key not in d:
            continue
        name = where + key
        got = read_array(d[key], name, value.shape)
        off = np.abs(got - value) > 1e-9 * (1.0 + np.abs(value))
        if off.any():
            at = np.unravel_index(int(np.argmax(off)), value.shape)
            cell = "".join(f"[{int(i)}]" for i in at)
            field_ = f"{where}{camera_at}{'image_size' if key == 'image_size' else 'params'}"
            raise InputError(
                f"field '{name}' disagrees with '{field_}' ({name}{cell} is {got[at]:.12g}, the camera's "
                f"{value[at]:.12g}): '{key}' is a copy for other tools, planecal reads '{field_}'",
                hint=f"edit '{field_}'" + ("" if key == "image_size" else
                                           f" (in the order of '{where}{camera_at}param_names')")
                + f" instead, and restore or delete '{name}'")


@contextlib.contextmanager
def reading_fields(where: str, what: str, *, type_names: bool = False):
    """Errors of reading a result dictionary's fields as one :class:`FileFormatError` naming the file.

    A planecal check of a part (an :class:`InputError`) keeps its message (prefixed with ``where``
    unless it names it already) and its hint; a missing key is named; any other error of a field of
    the wrong type or shape is ``malformed WHAT (...)``, with the exception's type if ``type_names``.
    """
    try:
        yield
    except InputError as exc:
        text = exc.message if exc.message.startswith(str(where)) else f"{where}: {exc.message}"
        raise FileFormatError(text, exc.hint) from None
    except KeyError as exc:
        raise FileFormatError(f"{where}: malformed {what} (missing key {exc.args[0]!r})") from None
    except (TypeError, ValueError, IndexError, AttributeError) as exc:
        detail = f"{type(exc).__name__}: {exc}" if type_names else str(exc)
        raise FileFormatError(f"{where}: malformed {what} ({detail})") from None


def _string_list(v, key: str) -> list[str]:
    """A result file's list of texts (``warnings``); a bare string or another type is malformed
    (a ``TypeError``, which the readers report as a malformed result naming the file)."""
    if not isinstance(v, list) or not all(isinstance(w, str) for w in v):
        raise TypeError(f"{key!r} must be a list of texts, got {type(v).__name__}")
    return list(v)


def write_result_json(path: str | os.PathLike, payload: dict, *, force: bool = False) -> Path:
    """Write a result dictionary as indented JSON, atomically, with its ``observations`` block compact.

    Everything is indented as :func:`planecal._util.write_json` does, except the embedded
    observations, whose views take one line each: indenting every coordinate on a line of its own
    would triple the size of a 500-view result (docs/report.md, "Recomputable results").
    """
    d = dict(payload)
    obs = d.pop("observations", None)
    text = json_text(d)
    if obs is not None:
        block = json_text(obs, " ", one_line_keys=("views",))
        text = (text[: text.rindex("}")].rstrip() + ",\n" if d else "{\n") + ' "observations": ' + block + "\n}"
    return atomic_write_text(path, text + "\n", force=force)


def embedded_block(d: dict, where: str, fmt: str) -> dict | None:
    """The observations document saved in a result dictionary (field ``observations``, with its
    own ``format``, which must be ``fmt``, and ``version``), or None for files written without it."""
    block = d.get("observations")
    if block is None:
        return None
    if not isinstance(block, dict) or block.get("format") != fmt:
        got = block.get("format") if isinstance(block, dict) else type(block).__name__
        raise FileFormatError(f"{where}: the saved observations have format {got!r}, expected {fmt!r}")
    if not same_version(block.get("version"), OBSERVATIONS_VERSION):
        raise FileFormatError(f"{where}: unsupported version {block.get('version')!r} of the saved observations")
    return block


def embedded_observations(d: dict, where: str) -> Observations | None:
    """The observations saved in a result dictionary (:func:`embedded_block`), or None."""
    block = embedded_block(d, where, OBSERVATIONS_FORMAT)
    return None if block is None else Observations.from_dict(block, f"{where}: observations")


def own_copy(obs: Observations) -> Observations:
    """A copy of ``obs`` that shares no array with it: a result keeps the observations it was
    computed from, and the caller's later edits of theirs must not change what it saves."""
    views = [copy.copy(v) for v in obs.views]
    for v in views:
        v.object_points, v.image_points = v.object_points.copy(), v.image_points.copy()
        if v.ids is not None:
            v.ids = v.ids.copy()
        if v.world_from_board is not None:
            v.world_from_board = copy.deepcopy(v.world_from_board)
    out = copy.copy(obs)
    out.views, out.skipped, out.skipped_reasons = views, list(obs.skipped), dict(obs.skipped_reasons)
    return out


_INTRINSICS = ("fx", "fy", "cx", "cy")


def scatter_check(sol, labels: list[str], cols, camera_names: list[str] | None = None,
                  held_cameras: Sequence[str] = ()) -> tuple[list[str], dict[str, float]]:
    """The check of the scatter over frames (:func:`~planecal.solvers.view_scatter.frame_scatter`)
    of the reduced parameters ``cols`` of ``sol`` (named ``labels``): its warning (as a list) and
    the factors of the parameters where it rejects independent errors (``scatter_factors``).

    The warning's advice names the held intrinsics (fixed, or ``fy`` tied to ``fx``: "fy/fx";
    ``held_cameras``: cameras whose intrinsics were given and held, "NAME's intrinsics") and more
    distortion terms only where a model has terms that were not estimated. ``camera_names``
    prefix the held parameters of a rig's cameras (None: one camera, no prefix)."""
    vs = frame_scatter(sol, labels, cols)
    factors = {} if vs is None else {n: float(f) for n, f, r in zip(vs.names, vs.factor, vs.rejected) if r}
    held, more = [f"{n}'s intrinsics" for n in held_cameras], False
    for c, cb in enumerate(sol.problem.cameras):
        names = cb.model.param_names
        tied = {names[d]: names[s] for d, s, _ in cb.ties}
        fixed = [n for n, f in zip(names, cb.free) if not f]
        cam = None if camera_names is None else camera_names[c]
        if cam in held_cameras or not cb.free.any():
            continue
        pre = "" if cam is None else f"{cam}."
        held += [pre + (f"{n}/{tied[n]}" if n in tied else n) for n in fixed if n in _INTRINSICS]
        more = more or any(n not in _INTRINSICS and n != "skew" and n not in tied for n in fixed)
    w = view_scatter_warning(vs, more_terms=more, held=held, clusters="views" if camera_names is None else "frames")
    return ([] if w is None else [w]), factors


def read_scatter_factors(d, labels: Sequence[str]) -> dict[str, float]:
    """``scatter_factors`` of a result file: estimated parameters (``labels``) -> factors >= 0."""
    d = read_object(d, "scatter_factors")
    out = {}
    for n, f in d.items():
        if n not in labels:
            raise InputError(f"field 'scatter_factors' names {n!r}, which is not an estimated parameter "
                             f"({', '.join(labels)})", hint=_EDITED)
        out[n] = read_number(f, f"scatter_factors.{n}", nonneg=True)
    return out


def result_from_bundle(
    observations,
    sol,
    *,
    poses: list[Pose],
    pose_std: np.ndarray,
    init: dict,
    options: dict,
    method: str = "bundle",
    cam_from_world: Pose | None = None,
) -> CalibrationResult:
    """:class:`CalibrationResult` of a one-camera :class:`~planecal.solvers.bundle.BundleSolution`.

    Computes what every single-camera method reports the same way: the camera and its
    standard deviations, the RMS (overall and per view, ``sqrt(sum |r|^2 / n_points)``), the
    residuals, the points with a residual coordinate above 3 sigma0 (data snooping; reported, not
    removed; :func:`~planecal.solvers.outliers.outlier_rows`), the check of the scatter over views
    (:mod:`planecal.solvers.view_scatter`) and a copy of ``observations`` of its own. The caller
    gives the per-view poses and their standard deviations.
    """
    obs = observations
    cb = sol.problem.cameras[0]
    lens = cb.model
    cam = Camera(lens.name, sol.state.params[0], obs.image_size)
    res = sol.residuals
    mask = sol.problem.mask
    sq = np.sum(res * res, -1)
    n_v = mask.sum(1)
    names = obs.names
    residuals = [res[i, : n_v[i]] for i in range(len(obs))]
    std = {n: float(s) for n, s in zip(lens.param_names, sol.camera_std(0))}
    free = [lens.param_names[i] for i in cb.free_idx]
    rms = float(np.sqrt(np.sum(sq * mask) / max(mask.sum(), 1)))
    scatter_warnings, scatter_factors = scatter_check(sol, free, sol.problem.cam_cols[0])
    return CalibrationResult(
        camera=cam,
        std=std,
        free_names=free,
        covariance=sol.camera_cov(0),
        rms=rms,
        sigma0=sol.sigma0,
        redundancy=int(sol.problem.redundancy),
        view_names=names,
        per_view_rms=np.sqrt(np.sum(sq * mask, 1) / np.maximum(n_v, 1)),
        poses=poses,
        pose_std=pose_std,
        residuals=residuals,
        iterations=sol.lm.iterations,
        converged=sol.lm.converged,
        stop_reason=sol.lm.stop_reason,
        init=init,
        outliers=outlier_rows(names, residuals, obs.views, sol.sigma0),
        options=options,
        cam_from_world=cam_from_world,
        method=method,
        warnings=quality_warnings(cam, std, rms, points=np.concatenate([v.image_points for v in obs.views]),
                                  covariance=sol.camera_cov(0), free_names=free,
                                  board_fraction=board_fraction(obs), method=method)
        + duplicate_view_warnings(obs.views) + scatter_warnings,
        observations=own_copy(obs),
        scatter_factors=scatter_factors,
    )
