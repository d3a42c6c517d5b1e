"""ROS ``camera_info`` YAML in camera_calibration_parsers' layout, read and written.

Fields: ``image_width``, ``image_height``, ``camera_name``, ``camera_matrix`` (K),
``distortion_model`` (``plumb_bob``, ``rational_polynomial``, ``equidistant``...: the registry
maps the name to a planecal model), ``distortion_coefficients`` (D), ``rectification_matrix`` (R)
and ``projection_matrix`` (P), each matrix as ``rows``, ``cols``, ``data`` (row-major). ROS's
pixel convention is OpenCV's and planecal's.

* A mono camera: R = I and P = [K' | 0], as ROS's camera_calibration writes it
  (``camera_calibration/calibrator.py``, ``MonoCalibrator.set_alpha``): for ``plumb_bob`` and
  ``rational_polynomial`` K' is the undistorted image's camera matrix at ``alpha`` (0 by default:
  no black border; ``cv2.getOptimalNewCameraMatrix``,
  :func:`planecal.models.maps.new_camera_matrix`); for ``equidistant`` (a fisheye camera) it is K
  with ``fx, fy`` divided by ``1 + alpha`` (ROS's own rule, which does not use
  ``cv2.fisheye.estimateNewCameraMatrixForUndistortRectify``): P = [K | 0] at alpha 0.
* Each camera of a rectified stereo pair: R its rectifying rotation and P its projection in the
  rectified frame of the first camera, ``P[0, 3] = -fx' B`` for the second (B the baseline in
  metres), as ``stereo_image_proc`` expects (:func:`planecal.models.maps.rectify_pair`).

docs/file_formats.md, "ROS camera_info".
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import FileFormatError, InputError
from .._util import atomic_write_text
from ..models.base import foreign_models, form_by_name
from ..models.camera import Camera
from ..models.maps import check_alpha, new_camera_matrix, rectify_pair
from .forms import (
    MAX_REFIT_RMS,
    camera_from_form,
    export_form,
    export_forms,
    holding_hint,
    numbers,
    output_folder,
    read_yaml,
)
from .kalibr import metres_per_unit
from .maps import check_baseline
from .opencv import stereo_pair
from .rigs import as_camera_rig

__all__ = ["CameraInfo", "write_camera_info", "write_ros_stereo", "read_camera_info", "ros_pair", "ros_stereo_paths"]

#: ROS's distortion model of a fisheye camera (image_geometry and camera_calibration: cv2.fisheye)
FISHEYE = "equidistant"


@dataclass
class CameraInfo:
    """A ROS camera_info: the camera, its name, and the rectification R and projection P."""

    camera: Camera
    name: str
    R: np.ndarray
    P: np.ndarray


def _matrix(name: str, M: np.ndarray) -> list[str]:
    M = np.atleast_2d(M)
    return [f"{name}:", f"  rows: {M.shape[0]}", f"  cols: {M.shape[1]}",
            "  data: [" + ", ".join(f"{float(x):.17g}" for x in M.ravel()) + "]"]


def _text(form, name: str, size, R: np.ndarray, P: np.ndarray, comment: str) -> str:
    fx, fy, cx, cy = (form.value(n) for n in ("fx", "fy", "cx", "cy"))
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    D = np.array([v for n, v in zip(form.param_names, form.values) if n not in ("fx", "fy", "cx", "cy")])
    lines = [f"# {comment}", f"image_width: {size[0]}", f"image_height: {size[1]}", f"camera_name: {name}"]
    lines += _matrix("camera_matrix", K)
    lines.append(f"distortion_model: {form.name}")
    lines += _matrix("distortion_coefficients", D.reshape(1, -1))
    lines += _matrix("rectification_matrix", R)
    lines += _matrix("projection_matrix", P)
    return "\n".join(lines) + "\n"


def _name(name: str) -> str:
    if not re.fullmatch(r"[A-Za-z0-9_]+", name):
        raise InputError(f"ROS camera name {name!r} must be letters, digits and underscores",
                         hint="pass another camera name")
    return name


def write_camera_info(
    path: str | os.PathLike,
    camera: Camera,
    *,
    name: str = "camera",
    alpha: float = 0.0,
    force: bool = False,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
) -> Path:
    """Write a mono camera's camera_info (R = I, P = [K' | 0], K' at ``alpha`` as ROS's
    camera_calibration has it; see the module).

    Raises
    ------
    InputError
        The camera has no ROS form (a poor re-fit), its image reaches 90 degrees from the axis
        (``cv2.fisheye`` reads those pixels as other rays), or, for the OpenCV models, it has no
        pinhole view of the whole image at ``alpha`` (the message gives the maps' cause: e.g. a
        fitted distortion that folds before the image border); ``alpha`` None.
    """
    a = check_alpha(alpha)
    if a is None:
        raise InputError("alpha must be a number in [0, 1] for a mono camera_info, got None",
                         hint="0 (ROS's camera_calibration: no black border) to 1 (every source pixel kept)")
    form = export_form(camera, "ros", notes=notes, max_refit_rms=max_refit_rms)
    if form.name == FISHEYE:  # ROS's MonoCalibrator.set_alpha of CAMERA_MODEL.FISHEYE
        K_new = np.array([[form.value("fx") / (1.0 + a), 0.0, form.value("cx")],
                          [0.0, form.value("fy") / (1.0 + a), form.value("cy")], [0.0, 0.0, 1.0]])
    else:
        try:
            K_new = new_camera_matrix(form.camera, a)
        except InputError as exc:  # (alpha is checked: the cause is the camera's, and the maps name it)
            raise _no_pinhole_view([camera], exc, alpha=a, rig=False, refit=None if form.exact else form.name,
                                   max_refit_rms=max_refit_rms) from None
    text = _text(form, _name(name), camera.image_size, np.eye(3), np.c_[K_new, np.zeros(3)],
                 f"planecal export of a camera of model {camera.model}"
                 + ("" if form.exact else f", re-fitted as {form.name}: {form.fit_rms:.3g} px RMS"))
    return atomic_write_text(path, text, force=force)


def _no_pinhole_view(cameras: list[Camera], cause: InputError, *, alpha: float, rig: bool, culprit: str = "",
                     refit: str | None = None, max_refit_rms: float = MAX_REFIT_RMS) -> InputError:
    """The refusal of ``cameras`` (one, or the pair) that have no pinhole view of their whole image at
    ``alpha`` (ROS's P), for the reason ``cause``.

    ``cause`` is the maps' refusal (:mod:`planecal.models.maps`: a fitted distortion that folds
    before the image border, a border beyond 90 degrees from the (rectified) axis, rectified views
    that do not overlap), of the camera ``culprit`` of a pair (empty: of the mono camera or of the
    pair); ``refit`` names the ROS form when the failing camera is its re-fit. The hint keeps the
    cause's advice on the calibration (its advice on ``alpha`` or a new camera matrix is for the
    maps, which a camera_info cannot take) and names the formats that hold the cameras (re-fitted
    within ``max_refit_rms``).
    """
    models = sorted({c.model for c in cameras})
    ros = ", ".join(sorted({f.name for _, f in foreign_models("ros")}))
    which = (f"this {models[0]} camera" if len(cameras) == 1 else f"this pair of {' and '.join(models)} cameras")
    view = ("without black border (alpha 0, as ROS's camera_calibration)" if not alpha else f"at alpha {alpha:g}")
    who = f"camera {culprit}" if culprit else ("this camera" if len(cameras) == 1 else "this pair")
    if refit is not None:
        who += f" (its re-fit as {refit})"
    advice = [c.strip() for c in (cause.hint or "").split(";")
              if c.strip() and not any(w in c for w in ("alpha", "camera matrix", "K_new"))]
    formats = holding_hint(cameras, rig=rig, exclude=("ros",), max_refit_rms=max_refit_rms)
    return InputError(
        f"ros cannot hold {which}: a camera_info (distortion models {ros}) holds the projection P of a pinhole "
        f"view of the undistorted image {view}, and {who} has none: {cause.message}",
        hint="; or ".join(advice + [formats]),
    )


def _pair_refusal(rig, forms: dict, pose, alpha: float | None, cause: InputError,
                  max_refit_rms: float) -> InputError:
    """:func:`_no_pinhole_view` of a pair whose rectification failed: the camera that has no view in
    its rectified frame and its own reason (the maps of that camera alone), else the pair's (the
    rectified views do not overlap)."""
    (a, fa), (b, fb) = forms.items()
    culprit, refit = "", None
    turned = rectify_pair(fa.camera, fb.camera, pose, names=(a, b))  # (alpha None: the rotations alone)
    for n, f, R in ((a, fa, turned.R1), (b, fb, turned.R2)):
        try:
            new_camera_matrix(f.camera, alpha, R=R)
        except InputError as exc:
            cause, culprit, refit = exc, n, (None if f.exact else f.name)
            break
    return _no_pinhole_view([rig.camera(a), rig.camera(b)], cause, alpha=alpha, rig=True, culprit=culprit,
                            refit=refit, max_refit_rms=max_refit_rms)


def ros_pair(rig, cameras=None, *, units: str | None = None) -> tuple[str, str]:
    """The stereo pair ``(first, second)`` in ROS's order: the second camera on the +x side of the first
    in the rectified frame (below it, +y, for a vertical pair), so that its ``P[0, 3] = -fx' B`` is
    negative, as ROS's camera_info and ``image_geometry.StereoCameraModel`` take it (its baseline
    ``-Tx / fx`` of the second camera, its depth ``-Tx / disparity``).

    ``cameras`` ``"A,B"`` names the pair in that order (refused when B is on the other side of A);
    without it, the two cameras of a two-camera rig, the reference first unless it is the camera on
    the +x side (a rig calibrated with ``reference="right"``: its reference first gave the left camera
    a positive ``Tx`` and the right one 0, a stereo model of baseline 0). A baseline too short to have
    a side is refused (:func:`planecal.io.maps.check_baseline`, ``units`` the rig's unit if it records
    none).
    """
    rig = as_camera_rig(rig)
    a, b = stereo_pair(rig, cameras)
    rel = rig.relative_pose(b, a)
    check_baseline(rel.t, units or rig.units, (a, b), rig.source)
    turned = rectify_pair(rig.camera(a), rig.camera(b), rel, names=(a, b))  # (alpha None: the rotations alone)
    i = 1 if turned.vertical else 0
    if turned.P2[i, 3] < 0:
        return a, b
    if cameras:
        side = ("above", "below") if turned.vertical else ("on the -x side of", "on the +x side of")
        raise InputError(
            f"cameras names the camera {a!r} first, but a ROS stereo pair has the second camera {side[1]} the "
            f"first in the rectified frame (its P[{i}, 3] = -f' B < 0: image_geometry's StereoCameraModel takes "
            f"-P[0, 3] / fx of the second camera as the baseline), and {b!r} is {side[0]} {a!r}",
            hint=f"name {b!r} first ({b},{a}), or no pair for a two-camera rig (ROS's order is then chosen)")
    return b, a


def ros_stereo_paths(folder, rig, cameras) -> list[Path]:
    """The two files :func:`write_ros_stereo` writes: ``FOLDER/<first>.yaml``, ``FOLDER/<second>.yaml``
    (:func:`ros_pair`'s order)."""
    a, b = ros_pair(rig, cameras)
    return [Path(folder) / f"{a}.yaml", Path(folder) / f"{b}.yaml"]


def write_ros_stereo(
    folder: str | os.PathLike,
    rig,
    *,
    cameras: str | None = None,
    units: str | None = None,
    alpha: float | None = 0.0,
    force: bool = False,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
) -> list[Path]:
    """Write the camera_info of both cameras of a rectified stereo pair (``FOLDER/<name>.yaml`` each).

    ``cameras`` ``"A,B"`` picks the pair (A is the first: its rectified frame is the stereo
    frame; B must be on its +x side, :func:`ros_pair`, which also orders the default pair of a
    two-camera rig); ``alpha`` as :func:`planecal.models.maps.rectify_pair` (ROS's default 0);
    translations are converted to metres (``units`` gives the board unit when the rig does not
    record it). Each camera follows the export rule of :mod:`planecal.io.forms`.
    """
    rig = as_camera_rig(rig)
    a, b = ros_pair(rig, cameras, units=units)
    scale = metres_per_unit(units or rig.units, "ROS")
    forms = export_forms({a: rig.camera(a), b: rig.camera(b)}, "ros", notes=notes, max_refit_rms=max_refit_rms)
    fa, fb = forms[a], forms[b]
    rel = rig.relative_pose(b, a)  # (its baseline checked by ros_pair)
    from ..geometry.pose import Pose

    try:
        rect = rectify_pair(fa.camera, fb.camera, Pose(rel.R, rel.t * scale), alpha=alpha, names=(a, b))
    except InputError as exc:  # (alpha is checked: the cause is a camera's or the pair's, and the maps name it)
        raise _pair_refusal(rig, forms, Pose(rel.R, rel.t * scale), alpha, exc, max_refit_rms) from None
    if rect.vertical and notes is not None:  # (consistent files, but ROS's own stereo model reads them as baseline 0)
        notes.append(f"{a}, {b} is a vertical pair: its second camera's P[1, 3] = -fy' B carries the baseline, and "
                     "ROS's image_geometry StereoCameraModel reads it from P[0, 3] only (horizontal pairs): it takes "
                     "this pair's baseline as 0; rotate the images by 90 degrees for ROS's stereo tools")
    out = ros_stereo_paths(folder, rig, (a, b))
    texts = []
    for (n, f, R, P), path in zip(((a, fa, rect.R1, rect.P1), (b, fb, rect.R2, rect.P2)), out):
        note = f"planecal export of camera {n} ({rig.camera(n).model}) of the stereo pair {a}, {b}"
        if not f.exact:
            note += f", re-fitted as {f.name}: {f.fit_rms:.3g} px RMS"
        texts.append((path, _text(f, _name(n), rig.camera(n).image_size, R, P, note)))
    output_folder(folder)
    for path, text in texts:  # both checked and computed before either is written
        atomic_write_text(path, text, force=force)
    return out


def _read_matrix(d: dict, key: str, shape: tuple[int, int], where: str, *, required: bool = True):
    if key not in d:
        if required:
            raise FileFormatError(f"{where}: no {key}")
        return None
    m = d[key]
    if not isinstance(m, dict) or "data" not in m:
        raise FileFormatError(f"{where}: {key} must have rows, cols and data")
    data = numbers(m["data"], f"{where}: {key}")
    rows, cols = m.get("rows"), m.get("cols")
    if not isinstance(rows, int) or not isinstance(cols, int) or rows * cols != data.size:
        raise FileFormatError(f"{where}: {key} has rows {rows!r}, cols {cols!r} and {data.size} values")
    if shape[0] and (rows, cols) != shape:
        raise FileFormatError(f"{where}: {key} is {rows}x{cols}, expected {shape[0]}x{shape[1]}")
    return data.reshape(rows, cols)


def read_camera_info(path: str | os.PathLike) -> CameraInfo:
    """Read a camera_info YAML: the raw camera (K, D), its name, R and P; the camera in the smallest model
    that holds its numbers (:func:`~planecal.models.convert.smallest_model`: ``plumb_bob`` zeros are a
    pinhole).

    Raises
    ------
    FileFormatError
        A missing field, a matrix of the wrong shape (``camera_matrix is 2x2, expected 3x3``), a
        distortion model planecal does not have (the message lists those it reads).
    """
    d = read_yaml(path)
    where = str(path)
    for k in ("image_width", "image_height", "camera_matrix"):
        if k not in d:
            raise FileFormatError(f"{where}: no {k}: not a ROS camera_info file")
    K = _read_matrix(d, "camera_matrix", (3, 3), where)
    if abs(K[1, 0]) > 1e-12 or abs(K[2, 0]) > 1e-12 or abs(K[2, 1]) > 1e-12 or abs(K[2, 2] - 1) > 1e-12:
        raise FileFormatError(f"{where}: camera_matrix is not a camera matrix "
                              "(rows 2, 3 must be [0, fy, cy], [0, 0, 1])")
    D = _read_matrix(d, "distortion_coefficients", (0, 0), where, required=False)
    D = np.zeros(0) if D is None else D.ravel()
    model_name = d.get("distortion_model", "plumb_bob")
    try:
        model, form = form_by_name("ros", str(model_name))
    except InputError as exc:
        raise FileFormatError(f"{where}: {exc.message}", hint=exc.hint) from None
    n = len(form.params) - 4
    if D.size > n and np.any(D[n:] != 0):
        raise FileFormatError(f"{where}: {D.size} distortion coefficients for {model_name}, which has {n}")
    size = (numbers(d["image_width"], f"{where}: image_width", 1)[0], numbers(d["image_height"],
                                                                                f"{where}: image_height", 1)[0])
    cam = camera_from_form(model, form, np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], D[:n]], size,
                           skew=float(K[0, 1]), where=where)
    R = _read_matrix(d, "rectification_matrix", (3, 3), where, required=False)
    P = _read_matrix(d, "projection_matrix", (3, 4), where, required=False)
    return CameraInfo(cam, str(d.get("camera_name", Path(path).stem)), np.eye(3) if R is None else R,
                      np.c_[cam.K, np.zeros(3)] if P is None else P)
