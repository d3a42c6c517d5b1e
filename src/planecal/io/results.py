"""Read any file planecal reads: ``planecal.load(path)``, by the file's content.

planecal's own JSON files dispatch on their ``format`` field. The other tools' files are
recognised by their content (never by the file name), in this order:

* gzip, ``%YAML``, ``<?xml``/``<opencv_storage>``, or JSON whose nodes are OpenCV matrices:
  OpenCV's ``cv2.FileStorage`` (:func:`planecal.io.opencv.read_opencv`);
* a Python-literal dict with ``'lensmodel'``: mrcal's ``.cameramodel``;
* a YAML mapping with ``cam0``: Kalibr's camchain; with ``camera_matrix`` ``rows``/``cols``/
  ``data``: ROS's camera_info;
* lines ``ID MODEL WIDTH HEIGHT PARAMS...``: COLMAP's cameras.txt.

A file of one camera (OpenCV mono, mrcal, ROS, and a Kalibr camchain or COLMAP cameras.txt of one
camera) loads as a :class:`~planecal.Camera`, a file of several (OpenCV stereo, Kalibr, COLMAP) as
a :class:`~planecal.io.CameraRig`.
:func:`planecal.io.load_camera` and :func:`planecal.io.load_rig` take the same files (and
``FILE:NAME`` for one camera of a rig). docs/file_formats.md.
"""

from __future__ import annotations

import copy
import json
import os
from dataclasses import dataclass, field

import numpy as np

from .._errors import FileFormatError, InputError
from .._util import check_input_file, read_json, same_version
from ..models.camera import Camera
from ..observations import FORMAT as OBS_FORMAT
from ..observations import RIG_OBSERVATIONS_FORMAT as RIG_OBS_FORMAT
from ..observations import Observations, RigObservations
from ..solvers.radial_invariants import RADIAL_FORMAT, RadialCorrection
from ..solvers.results import CAMERA_FORMAT, CalibrationResult, check_copies, read_number, read_std
from ..solvers.rig import RIG_RESULT_FORMAT, RigResult
from ..solvers.twoplane import TWOPLANE_FORMAT, TwoPlaneCamera
from ..targets.observed import read_observations
from .opencv import INTRINSICS_FORMAT
from .points import IMAGE_POINTS_FORMAT, POINTS3D_FORMAT, ImagePoints, Points3D
from .rigs import CameraRig

__all__ = ["load", "load_entry", "known_formats", "sniff", "FOREIGN_FORMATS", "check_result_observations",
           "IntrinsicsFile", "read_intrinsics", "RectificationFile", "read_rectification"]


def check_result_observations(result, where: str = "result") -> None:
    """Check the observations a result saved (``result.observations``) against their own target, as
    an observations file is checked (:func:`planecal.targets.check_target_agreement`), and a rig's
    recorded board unit (``options["units"]``) against them.

    A result computed from observations whose ``units`` contradict their target (``cm`` under
    ``chessboard:9x6:30mm``) has every length wrong by the ratio (a Kalibr baseline 10 times too
    long); the solvers do not parse targets (the layers: ``solvers < targets``), so the check runs
    where results are read (:func:`load`) and before anything is exported
    (:func:`planecal.io.export`). A result without saved observations is not checked.

    Raises
    ------
    InputError
        The saved observations contradict their target, or a rig's ``units`` contradicts them; the
        message names ``where`` (and the camera).
    """
    from ..targets.observed import check_target_agreement

    if isinstance(result, CalibrationResult):
        saved = {None: result.observations}
    elif isinstance(result, RigResult):
        saved = dict(result.observations.cameras) if result.observations is not None else {}
    else:
        return
    units = {}
    for name, obs in saved.items():
        if obs is None:
            continue
        who = f"{where}, camera {name!r}" if name is not None else where
        try:  # (a copy: the check fills in a missing unit from the target)
            units[name] = check_target_agreement(copy.copy(obs), f"{who} (its saved observations)").units
        except InputError as exc:
            raise InputError(exc.message, hint="the result was calibrated from observations that contradict their "
                             f"target: correct them ({exc.hint}) and calibrate again") from None
    recorded = result.options.get("units") if isinstance(result, RigResult) else None
    wrong = {n: u for n, u in units.items() if u is not None and recorded is not None and u != recorded}
    if wrong:
        n, u = next(iter(wrong.items()))
        raise InputError(f"{where}: its board unit (options.units) is {recorded!r}, but the saved observations of "
                         f"camera {n!r} are in {u}", hint=f"a rig result records the unit of its observations: "
                         f"set options.units to \"{u}\", or calibrate again")


def _checked(result, path):
    """``result`` read from ``path``, its saved observations checked (:func:`check_result_observations`)."""
    try:
        check_result_observations(result, str(path))
    except InputError as exc:
        raise FileFormatError(exc.message, hint=exc.hint) from None
    return result


_LOADERS = {
    CAMERA_FORMAT: lambda d, p: _checked(CalibrationResult.from_dict(d, str(p)), p),
    RIG_RESULT_FORMAT: lambda d, p: _checked(RigResult.from_dict(d, str(p)), p),
    TWOPLANE_FORMAT: lambda d, p: TwoPlaneCamera.from_dict(d, str(p)),
    RADIAL_FORMAT: lambda d, p: RadialCorrection.from_dict(d, str(p)),
    INTRINSICS_FORMAT: lambda d, p: _intrinsics(d, p),
    OBS_FORMAT: lambda d, p: read_observations(p, Observations, document=d),
    RIG_OBS_FORMAT: lambda d, p: read_observations(p, RigObservations, document=d),
    IMAGE_POINTS_FORMAT: lambda d, p: ImagePoints.from_dict(d, str(p)),
    POINTS3D_FORMAT: lambda d, p: Points3D.from_dict(d, str(p)),
}


@dataclass
class IntrinsicsFile:
    """What a ``planecal-intrinsics`` file holds (:func:`read_intrinsics`): the camera, and what the
    calibration it was exported from said of it.

    Attributes
    ----------
    camera
        The :class:`~planecal.Camera`.
    std
        Parameter name -> standard deviation (the camera's units: px, unit-free); 0 for a parameter
        the calibration held fixed; empty when the file records none.
    rms
        RMS reprojection error of that calibration (px), or None.
    warnings
        That calibration's warnings (e.g. that its standard deviations are unreliable).
    """

    camera: Camera
    std: dict = field(default_factory=dict)
    rms: float | None = None
    warnings: list = field(default_factory=list)


def _intrinsics_file(d: dict, path) -> IntrinsicsFile:
    if not same_version(d.get("version"), 1):  # (version 99 was read as 1: every other planecal file checks it)
        raise FileFormatError(
            f"{path}: unsupported {INTRINSICS_FORMAT} version {d.get('version')!r} (this planecal reads 1)")
    try:
        camera = Camera.from_dict(d)
        check_copies(d, camera, camera_at="")
        std = {}
        if "std" in d:  # (written for other tools and people; checked, so that an edit is not passed on)
            std = read_std(d["std"], "std")
            unknown = [n for n in std if n not in camera.param_names]
            if unknown:
                raise InputError(f"field 'std': {unknown[0]!r} is not a parameter of model {camera.model!r}")
        rms = read_number(d["rms"], "rms", nonneg=True) if "rms" in d else None
        warnings = d.get("warnings", [])
        if not (isinstance(warnings, list) and all(isinstance(w, str) for w in warnings)):
            raise InputError("field 'warnings' must be a list of strings")
        return IntrinsicsFile(camera, dict(std), rms, list(warnings))
    except InputError as exc:
        raise FileFormatError(f"{path}: {exc.message}", hint=exc.hint) from None


def _intrinsics(d: dict, path) -> Camera:
    """The camera of a ``planecal-intrinsics`` file; a bad field is named with the file."""
    return _intrinsics_file(d, path).camera


def read_intrinsics(path: str | os.PathLike) -> IntrinsicsFile:
    """Everything a ``planecal-intrinsics`` file holds (:class:`IntrinsicsFile`); :func:`load` gives its
    camera alone.

    Raises
    ------
    FileFormatError
        Not a ``planecal-intrinsics`` file, or a malformed one (the field named).
    """
    d = read_json(path)
    if d.get("format") != INTRINSICS_FORMAT:
        raise FileFormatError(f"{path}: not a planecal-intrinsics file (format {d.get('format')!r})")
    return _intrinsics_file(d, path)


@dataclass
class RectificationFile:
    """A stereo rectification file (``rectification.yml``, written by ``planecal rectify``;
    :func:`planecal.io.maps.write_rectification`): ``cv2.stereoRectify``'s matrices of a pair.

    Attributes
    ----------
    names
        The two cameras, ``(first, second)``.
    size
        ``(width, height)`` of the rectified images (px).
    R1, R2, P1, P2, Q
        As :class:`planecal.models.maps.StereoRectification` (``P2[0, 3] = -f B``, or ``P2[1, 3]``
        when ``vertical``).
    vertical
        True if the cameras are stacked (epipolar lines are columns).
    units
        Length unit of the baseline in ``P2`` and ``Q``, or None when the file records none.
    """

    names: tuple[str, str]
    size: tuple[int, int]
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    vertical: bool
    units: str | None

    @property
    def baseline(self) -> float:
        """Distance of the two camera centres (``units``), from ``P2``."""
        i = 1 if self.vertical else 0  # P2[i, 3] = -f B, f = P2[i, i]
        return float(abs(self.P2[i, 3] / self.P2[i, i]))


_RECTIFICATION_SHAPES = {"R1": (3, 3), "R2": (3, 3), "P1": (3, 4), "P2": (3, 4), "Q": (4, 4)}


def read_rectification(path: str | os.PathLike) -> RectificationFile | None:
    """The stereo rectification ``path`` holds (:class:`RectificationFile`), or None if it is no such
    file (an OpenCV file without finite ``R1 R2 P1 P2 Q`` of their shapes; anything else)."""
    import cv2

    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):  # a parse error (cv2 5 raises it as SystemError: it was an "internal error")
        return None
    try:
        if not fs.isOpened():
            return None
        mats = {}
        for k, shape in _RECTIFICATION_SHAPES.items():
            node = fs.getNode(k)
            m = None if node.empty() or not node.isMap() else node.mat()
            if m is None or m.shape != shape or not np.all(np.isfinite(m)):
                return None
            mats[k] = np.asarray(m, dtype=np.float64)

        def text(key, default):
            node = fs.getNode(key)
            return node.string() if not node.empty() and node.isString() else default

        def whole(key):
            node = fs.getNode(key)
            return int(node.real()) if not node.empty() and (node.isReal() or node.isInt()) else 0

        names = (text("camera1", "camera 1"), text("camera2", "camera 2"))
        return RectificationFile(names, (whole("image_width"), whole("image_height")), vertical=bool(whole("vertical")),
                                 units=text("units", None), **mats)
    finally:
        fs.release()


def _read_opencv(p):
    from .opencv import read_opencv

    try:
        return read_opencv(p)
    except FileFormatError:
        rect = read_rectification(p)  # (planecal rectify's rectification.yml: no camera, say what it is)
        if rect is None:
            raise
        raise FileFormatError(
            f"{p} is a stereo rectification of cameras {rect.names[0]} and {rect.names[1]} (R1 R2 P1 P2 Q, as "
            "planecal rectify writes rectification.yml), not a camera file",
            hint="planecal show prints it; the rectified cameras are the rectify_CAMERA.yml files beside it (each "
                 "a pinhole camera planecal and OpenCV read); cv2.reprojectImageTo3D takes its Q",
        ) from None


def _read_mrcal(p):
    from .mrcal import read_cameramodel

    return read_cameramodel(p)[0]


def _one_camera(rig):
    """The camera of a rig file of one camera (a one-camera camchain or cameras.txt), else the rig."""
    return rig.cameras[rig.reference] if len(rig.cameras) == 1 else rig


def _kalibr_rig(p):
    from .kalibr import read_kalibr

    return read_kalibr(p)


def _read_kalibr(p):
    return _one_camera(_kalibr_rig(p))


def _read_ros(p):
    from .ros import read_camera_info

    return read_camera_info(p).camera


def _colmap_rig(p):
    from .colmap import read_colmap_cameras

    return read_colmap_cameras(p)


def _read_colmap(p):
    return _one_camera(_colmap_rig(p))


#: the formats whose files name their cameras (``camchain.yaml:cam0``, ``cameras.txt:1``) even when
#: they hold one: their readers of the whole file
_NAMED_RIGS = {"kalibr": _kalibr_rig, "colmap": _colmap_rig}


#: the other tools' formats :func:`load` recognises, and their readers
FOREIGN_FORMATS = {
    "opencv": ("OpenCV YAML/XML (cv2.FileStorage)", _read_opencv),
    "mrcal": ("mrcal .cameramodel", _read_mrcal),
    "kalibr": ("Kalibr camchain YAML", _read_kalibr),
    "ros": ("ROS camera_info YAML", _read_ros),
    "colmap": ("COLMAP cameras.txt", _read_colmap),
}

_HEAD = 1 << 16


def known_formats() -> list[str]:
    """The planecal ``format`` values :func:`load` understands (the other tools' are :data:`FOREIGN_FORMATS`)."""
    return sorted(_LOADERS)


def _opencv_json(d: dict) -> bool:
    return any(isinstance(v, dict) and v.get("type_id") == "opencv-matrix" for v in d.values())


def sniff(path: str | os.PathLike) -> str:
    """What ``path`` holds: ``"planecal"`` (a JSON file with a ``format``) or a key of :data:`FOREIGN_FORMATS`.

    Raises
    ------
    FileFormatError
        No such file, not text, or none of the formats planecal reads.
    """
    p = check_input_file(path, example="camera.json")
    try:
        with open(p, "rb") as f:
            raw = f.read(_HEAD)
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot be read ({exc.strerror or exc})") from None
    if raw[:2] == b"\x1f\x8b":
        return "opencv"  # cv2.FileStorage reads .yml.gz / .xml.gz
    head = raw.decode("utf-8", errors="replace").lstrip("\ufeff").lstrip()
    if not head:
        return "planecal"  # (read_json says it is empty; it was "not a file planecal reads")
    if head.startswith(("%YAML", "<?xml", "<opencv_storage")):
        return "opencv"
    from .mrcal import looks_like_cameramodel

    if looks_like_cameramodel(head):
        return "mrcal"
    if head.startswith(("{", "[")):
        if "opencv-matrix" not in head:
            return "planecal"  # read_json parses it (once) and names any problem
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError, RecursionError):
            return "planecal"
        return "opencv" if isinstance(d, dict) and "format" not in d and _opencv_json(d) else "planecal"
    if head.startswith(("null", "true", "false", '"')) or head[:1] in "-0123456789":
        try:  # a JSON document that is no object (a number would also begin a COLMAP cameras.txt line)
            json.loads(p.read_text(encoding="utf-8-sig"))
            return "planecal"  # read_json names what it holds instead
        except (ValueError, UnicodeDecodeError, RecursionError):
            pass
    from .colmap import looks_like_colmap

    try:
        import yaml

        y = yaml.safe_load(p.read_text(encoding="utf-8"))
    except Exception:  # noqa: BLE001 - any parse failure means: not YAML
        y = None
    if isinstance(y, dict):
        if "cam0" in y:
            return "kalibr"
        cm = y.get("camera_matrix")
        if isinstance(cm, dict) and "data" in cm:
            return "ros"
    try:
        if looks_like_colmap(p.read_text(encoding="utf-8")):
            return "colmap"
    except UnicodeDecodeError:
        pass
    kinds = "planecal JSON, " + ", ".join(d for d, _ in FOREIGN_FORMATS.values())
    raise FileFormatError(f"{p}: not a file planecal reads", hint=f"planecal reads {kinds}")


def load(path: str | os.PathLike) -> (CalibrationResult | RigResult | TwoPlaneCamera | RadialCorrection | Camera
                                      | Observations | RigObservations | ImagePoints | Points3D | CameraRig):
    """Read a planecal file, or another tool's camera file, and return the matching object.

    planecal files (by their ``format``): ``planecal-camera`` -> :class:`~planecal.CalibrationResult`,
    ``planecal-rig`` -> :class:`~planecal.solvers.rig.RigResult`, ``planecal-twoplane`` ->
    :class:`~planecal.TwoPlaneCamera`, ``planecal-radial-correction`` ->
    :class:`~planecal.solvers.radial_invariants.RadialCorrection`, ``planecal-intrinsics`` ->
    :class:`~planecal.Camera`, observations files -> :class:`~planecal.Observations` /
    :class:`~planecal.RigObservations`, ``planecal-image-points`` ->
    :class:`~planecal.io.points.ImagePoints`, ``planecal-points3d`` ->
    :class:`~planecal.io.points.Points3D`. Other tools' files (see the module): a
    :class:`~planecal.Camera` (one camera) or a :class:`~planecal.io.CameraRig` (several).

    Raises
    ------
    FileFormatError
        Not a file planecal reads, or a malformed one; the message names the problem in one line.
    InputError
        ``path`` is not a path (a str or os.PathLike).
    """
    if not isinstance(path, str | os.PathLike):
        raise InputError(f"load needs a file path (str or os.PathLike), got {type(path).__name__}")
    kind = sniff(path)
    if kind != "planecal":
        return FOREIGN_FORMATS[kind][1](path)
    d = read_json(path)
    fmt = d.get("format")
    if not isinstance(fmt, str) or fmt not in _LOADERS:
        raise FileFormatError(f"{path}: unknown format {fmt!r}", hint=f"planecal reads: {', '.join(known_formats())}")
    return _LOADERS[fmt](d, path)


def load_entry(path: str | os.PathLike, name: str | None = None):
    """What ``PATH:NAME`` reads from: :func:`load` of ``path``, except that a file which names its
    cameras (a Kalibr camchain, a COLMAP cameras.txt) is read as a :class:`~planecal.io.CameraRig`
    when ``name`` is given, also when it holds one camera (``camchain.yaml:cam0`` of a one-camera
    camchain picks its camera, as it does in a camchain of several).

    Raises
    ------
    FileFormatError, InputError
        As :func:`load`.
    """
    if name is not None and isinstance(path, str | os.PathLike):
        kind = sniff(path)
        if kind in _NAMED_RIGS:
            return _NAMED_RIGS[kind](path)
    return load(path)
