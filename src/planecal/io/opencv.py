"""OpenCV's YAML/XML (``cv2.FileStorage``), mono and stereo, read and written; ``cv2.fisheye``'s
``K``/``D`` file written; planecal's intrinsics JSON.

Mono (OpenCV's ``calibration.cpp`` sample layout): ``image_width``, ``image_height``,
``camera_matrix`` (3x3), ``distortion_coefficients`` (1 x 4, 5, 8, 12 or 14). Stereo
(``cv2.stereoCalibrate``'s outputs): ``K1 D1 K2 D2 R T E F`` with ``X_2 = R X_1 + T``, camera 1
the first of the pair, ``T`` in the board unit, and per camera ``image_width1`` ... . The
extension picks the syntax (``.xml`` XML, ``.yml``/``.yaml`` YAML, ``.gz`` compressed), as
``cv2.FileStorage`` does. docs/file_formats.md, "OpenCV YAML/XML", lists every field.

Writing follows the export rule of :mod:`planecal.io.forms`: calib3d's functions ignore
``K[0, 1]``, so a skewed camera is re-fitted without its skew (or refused when that fit is
worse than 0.01 px), never written with a skew OpenCV would silently drop.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from .._errors import FileFormatError, InputError
from .._util import atomic_path, check_input_file, write_json
from ..models.base import foreign_models
from ..models.camera import Camera
from .forms import MAX_REFIT_RMS, camera_from_form, export_form, export_forms, pose_from_file, refit_note
from .rigs import CameraRig, as_camera_rig

__all__ = [
    "write_opencv_yaml",
    "write_opencv_fisheye_yaml",
    "write_opencv_stereo",
    "read_opencv",
    "write_intrinsics_json",
    "refit_note",
    "stereo_pair",
    "INTRINSICS_FORMAT",
]

INTRINSICS_FORMAT = "planecal-intrinsics"

#: the numbers of distortion coefficients OpenCV's calib3d takes (14: with the tilt tauX, tauY)
_OPENCV_COUNTS = (0, 4, 5, 8, 12, 14)


def _suffix(path: Path) -> str:
    """The extension cv2.FileStorage reads the syntax from (``.yml.gz`` kept whole)."""
    s = path.suffixes
    if s and s[-1] == ".gz":
        return "".join(s[-2:])
    return path.suffix or ".yml"


def _atomic_filestorage(path: Path, force: bool, write) -> Path:
    """Run ``write(fs)`` on a cv2.FileStorage of a temporary file, then rename it to ``path``."""
    with atomic_path(path, force=force, suffix=_suffix(path)) as tmp:
        fs = cv2.FileStorage(tmp, cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            raise InputError(f"cannot write {path}")
        write(fs)
        fs.release()
    return path


def _dist(form) -> np.ndarray:
    """OpenCV's ``distCoeffs`` of a form (``1 x n``, at least 5 entries; the pinhole: 5 zeros)."""
    d = np.zeros(max(5, len(form.values) - 4))
    d[: len(form.values) - 4] = form.values[4:]
    return d.reshape(1, -1)


def _fisheye_D(form) -> np.ndarray:
    """``cv2.fisheye``'s ``D`` of a kb4 form: ``k1 k2 k3 k4`` as 4 x 1."""
    return np.asarray(form.distortion, dtype=np.float64).reshape(-1, 1)


def _K(form) -> np.ndarray:
    fx, fy, cx, cy = (form.value(n) for n in ("fx", "fy", "cx", "cy"))
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def write_opencv_yaml(
    path: str | os.PathLike,
    camera: Camera,
    *,
    extra: dict | None = None,
    force: bool = False,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
) -> Path:
    """Write ``camera_matrix``, ``distortion_coefficients``, ``image_width``, ``image_height``.

    The file is what ``cv2.FileStorage(path, cv2.FILE_STORAGE_READ)`` reads (OpenCV's sample
    calibration format; XML for ``.xml``). A camera without an exact OpenCV form (a skew, a
    correction model) is re-fitted first under the rule of :mod:`planecal.io.forms` (the fit
    RMS is stored as ``refit_rms_px`` and described in ``notes``); a fit worse than
    ``max_refit_rms`` px is refused. ``extra`` scalars (e.g. ``avg_reprojection_error``) are
    written too; ``planecal_model`` names the model the file was written from.
    """
    form = export_form(camera, "opencv", notes=notes, max_refit_rms=max_refit_rms)
    return _write_camera(path, camera, form, [("camera_matrix", _K(form)), ("distortion_coefficients", _dist(form))],
                         extra, force)


def _write_camera(path, camera: Camera, form, fields: list[tuple[str, object]], extra: dict | None,
                  force: bool) -> Path:
    """One camera's FileStorage file: the image size, ``fields`` (the model's own entries, in
    order), ``planecal_model``, the re-fit RMS of an inexact form and the ``extra`` scalars."""

    def write(fs):
        fs.write("image_width", int(camera.image_size[0]))
        fs.write("image_height", int(camera.image_size[1]))
        for k, v in fields:
            fs.write(k, v)
        fs.write("planecal_model", camera.model)
        if not form.exact:
            fs.write("refit_rms_px", float(form.fit_rms))
        for k, v in (extra or {}).items():
            fs.write(k, float(v) if np.isscalar(v) else np.asarray(v, dtype=np.float64))

    return _atomic_filestorage(Path(path), force, write)


def write_opencv_fisheye_yaml(
    path: str | os.PathLike,
    camera: Camera,
    *,
    extra: dict | None = None,
    force: bool = False,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
) -> Path:
    """Write ``K``, ``D`` (4 x 1), ``image_width``, ``image_height`` for ``cv2.fisheye``.

    ``K`` and ``D`` are what ``cv2.fisheye.projectPoints``, ``undistortPoints``,
    ``initUndistortRectifyMap`` and ``calibrate`` take: ``D = (k1, k2, k3, k4)`` of the
    Kannala-Brandt model (docs/methods/wide_angle.md). ``cv2.fisheye``'s skew (``alpha``) must be
    passed to ``projectPoints`` separately and the other functions ignore it, so a skewed camera
    is re-fitted without it under the rule of :mod:`planecal.io.forms`, as a wide-angle camera of
    another model is (``refit_rms_px``, a line in ``notes``; refused above ``max_refit_rms``).
    ``planecal_model`` names the model the file was written from; ``extra`` scalars are written too.

    Raises
    ------
    InputError
        The camera is not a wide-angle camera (``cv2.fisheye`` has no model for it; export it
        with :func:`write_opencv_yaml`), or its re-fit is too poor. Nothing is written.
    """
    form = export_form(camera, "opencv-fisheye", notes=notes, max_refit_rms=max_refit_rms)
    return _write_camera(path, camera, form, [("K", _K(form)), ("D", _fisheye_D(form)),
                                              ("distortion_model", "fisheye")], extra, force)


def stereo_pair(rig: CameraRig, cameras: str | list[str] | tuple[str, ...] | None) -> tuple[str, str]:
    """The two camera names of a stereo export: ``"A,B"`` (or a pair), or the two cameras of a two-camera rig."""
    names = rig.camera_names
    if cameras:
        pair = [s.strip() for s in cameras.split(",") if s.strip()] if isinstance(cameras, str) else list(cameras)
        if len(pair) != 2:
            raise InputError(f"cameras needs two names, got {cameras!r}", hint="e.g. cameras='left,right'")
        if pair[0] == pair[1]:
            raise InputError(f"cameras names the camera {pair[0]!r} twice: a stereo pair is two different cameras",
                             hint=f"name two of the rig's cameras ({', '.join(names)})")
    elif len(names) == 2:
        pair = [rig.reference, next(n for n in names if n != rig.reference)]
    else:
        raise InputError(
            f"the rig has {len(names)} cameras ({', '.join(names)}); a stereo pair is two",
            hint="pass cameras='NAME1,NAME2'",
        )
    for n in pair:
        if n not in rig.cameras:
            raise InputError(f"no camera {n!r} in the rig (cameras: {', '.join(names)})",
                             hint=f"name two of the rig's cameras ({', '.join(names)})")
    return pair[0], pair[1]


def write_opencv_stereo(
    path,
    rig,
    *,
    cameras: str | None = None,
    force: bool = False,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
) -> Path:
    """OpenCV stereo calibration file of two cameras of a rig (``stereoCalibrate``'s R, T, E, F).

    ``rig`` is a rig result or a :class:`~planecal.io.CameraRig`. A pair of perspective cameras is
    written for calib3d (``cv2.stereoRectify``: ``D1``, ``D2`` 1 x 5, 8 or 12); a pair of wide-angle
    cameras for ``cv2.fisheye`` (``cv2.fisheye.stereoRectify``, ``initUndistortRectifyMap``:
    ``K1 D1 K2 D2`` as ``cv2.fisheye.stereoCalibrate`` returns them, ``D`` 4 x 1 = ``k1..k4`` of
    kb4, ``distortion_model: fisheye``; other wide models re-fitted as kb4). Cameras without an
    exact form are re-fitted under the rule of :mod:`planecal.io.forms` (``notes`` receives a line
    each; ``refit_rms_px1`` / ``2`` are written), or refused.

    Raises
    ------
    InputError
        One camera perspective and the other wide-angle (no OpenCV function takes such a pair), a
        camera that the rule refuses (a poor re-fit, an image reaching 90 degrees from the axis).
    """
    rig = as_camera_rig(rig)
    a, b = stereo_pair(rig, cameras)
    families = {n: rig.camera(n).lens.family for n in (a, b)}
    if families[a] != families[b]:
        wide, persp = (a, b) if families[a] == "wide" else (b, a)
        one = ((lambda n: f"{rig.source}:{n}") if rig.source not in ("rig", "input", "")
               else (lambda n: f"camera={n!r}"))
        raise InputError(
            f"opencv-stereo holds two calib3d cameras (cv2.stereoRectify) or two cv2.fisheye cameras "
            f"(cv2.fisheye.stereoRectify), but camera {wide} is a wide-angle {rig.camera(wide).model} camera and "
            f"camera {persp} a perspective {rig.camera(persp).model} camera",
            hint=f"export the pair with format kalibr (it holds both), or each camera on its own: "
            f"{one(wide)} with format opencv-fisheye and {one(persp)} with format opencv")
    fisheye = families[a] == "wide"
    tool = "opencv-fisheye" if fisheye else "opencv"
    forms = export_forms({a: rig.camera(a), b: rig.camera(b)}, tool, notes=notes, max_refit_rms=max_refit_rms)
    fa, fb = forms[a], forms[b]
    dist = _fisheye_D if fisheye else _dist
    rel = rig.relative_pose(b, a)  # X_b = R X_a + T
    T = rel.t
    tx = np.array([[0, -T[2], T[1]], [T[2], 0, -T[0]], [-T[1], T[0], 0]])
    E = tx @ rel.R
    K1, K2 = _K(fa), _K(fb)
    F = np.linalg.inv(K2).T @ E @ np.linalg.inv(K1)
    F = F / F[2, 2] if abs(F[2, 2]) > 1e-300 else F

    def write(fs):
        fs.write("camera1", a)
        fs.write("camera2", b)
        for i, n in enumerate((a, b), start=1):
            size = rig.camera(n).image_size
            fs.write(f"image_width{i}", int(size[0]))
            fs.write(f"image_height{i}", int(size[1]))
        fs.write("K1", K1)
        fs.write("D1", dist(fa))
        fs.write("K2", K2)
        fs.write("D2", dist(fb))
        if fisheye:
            fs.write("distortion_model", "fisheye")
        fs.write("R", rel.R)
        fs.write("T", T.reshape(3, 1))
        fs.write("E", E)
        fs.write("F", F)
        if rig.units:
            fs.write("units", rig.units)
        if rig.rms is not None:
            fs.write("rms", float(rig.rms))
        for i, f in enumerate((fa, fb), start=1):
            if not f.exact:
                fs.write(f"refit_rms_px{i}", float(f.fit_rms))

    return _atomic_filestorage(Path(path), force, write)


# ----------------------------------------------------------------------------- reading
def _open(path) -> cv2.FileStorage:
    p = check_input_file(path)
    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # a parse error (cv2 5 raises it as SystemError from the constructor)
        text = str(getattr(exc, "__cause__", None) or exc)
        msg = "a parse error" if "Parsing error" in text or "parse" in text.lower() else "cv2.FileStorage fails"
        raise FileFormatError(f"{p}: not a readable OpenCV YAML/XML file ({msg})") from None
    if not fs.isOpened():
        raise FileFormatError(f"{p}: not a readable OpenCV YAML/XML file")
    return fs


def _node(fs, *names: str):
    for n in names:
        node = fs.getNode(n)
        if not node.empty() and not node.isNone():
            return n, node
    return None, None


def _matrix(fs, where: str, names: tuple[str, ...], *, required: bool = True) -> tuple[str, np.ndarray | None]:
    name, node = _node(fs, *names)
    if node is None:
        if required:
            raise FileFormatError(f"{where}: no {names[0]}", hint=f"an OpenCV camera file has {', '.join(names[:1])}")
        return names[0], None
    if node.isSeq():
        items = [node.at(i) for i in range(node.size())]
        if not all(it.isReal() or it.isInt() for it in items):
            raise FileFormatError(f"{where}: {name} must be a list of numbers")
        m = np.array([it.real() for it in items], dtype=np.float64)
    else:
        try:
            m = node.mat()
        except cv2.error:  # rows x cols that do not match the data: OpenCV's assertion
            if not node.isMap():  # (a matrix cut short: its getNode below raised the assertion again, "internal error")
                raise FileFormatError(f"{where}: {name} is not a matrix (rows, cols, data); a file cut short "
                                      "after the key reads so", hint="write the file again") from None
            rows, cols, data = (node.getNode(k) for k in ("rows", "cols", "data"))
            n = data.size() if not data.empty() and data.isSeq() else "no"
            got = f"rows {rows.real():g}, cols {cols.real():g}" if rows.isInt() and cols.isInt() else "rows and cols"
            raise FileFormatError(f"{where}: {name} has {got} and {n} values",
                                  hint="make rows x cols the number of values in data") from None
        if m is None:
            raise FileFormatError(f"{where}: {name} is not a matrix")
    return name, np.asarray(m, dtype=np.float64)


def _check_K(K: np.ndarray, where: str, name: str) -> np.ndarray:
    if K.shape != (3, 3):
        shape = "x".join(str(s) for s in K.shape) if K.ndim == 2 else f"of {K.size} values"
        raise FileFormatError(f"{where}: {name} is {shape}, expected a 3x3 camera matrix",
                              hint="an OpenCV camera matrix is [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]")
    if not np.isfinite(K).all():
        raise FileFormatError(f"{where}: {name} has a non-finite entry")
    if abs(K[1, 0]) > 1e-12 or abs(K[2, 0]) > 1e-12 or abs(K[2, 1]) > 1e-12 or abs(K[2, 2] - 1.0) > 1e-12:
        raise FileFormatError(f"{where}: {name} is not a camera matrix (its last rows must be [0, fy, cy], [0, 0, 1])",
                              hint="an OpenCV camera matrix is [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]")
    return K


def _camera(K: np.ndarray, D: np.ndarray | None, size, where: str, prefer: str | None = None) -> Camera:
    d = np.zeros(0) if D is None else D.ravel()
    if d.size not in _OPENCV_COUNTS:
        raise FileFormatError(f"{where}: {d.size} distortion coefficients; OpenCV's calib3d takes 4, 5, 8, 12 or 14")
    forms = foreign_models("opencv")
    longest = max(len(f.params) - 4 for _, f in forms)
    if d.size > longest:
        if np.any(d[longest:] != 0.0):
            raise FileFormatError(
                f"{where}: coefficients {longest + 1}-{d.size} (OpenCV's tilted-sensor tauX, tauY) are not zero; "
                "planecal has no model holding them", hint="calibrate without CALIB_TILTED_MODEL")
        d = d[:longest]
    model, form = next((m, f) for m, f in forms if len(f.params) - 4 >= d.size)
    values = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], *d]
    return camera_from_form(model, form, values, size, skew=float(K[0, 1]), where=where, prefer=prefer)


#: ``distortion_model`` values that mark a ``cv2.fisheye`` file (planecal writes ``fisheye``; ROS
#: and others call the same Kannala-Brandt model ``equidistant``)
FISHEYE_NAMES = ("fisheye", "equidistant")


def _fisheye_camera(K: np.ndarray, D: np.ndarray | None, dn: str, size, where: str, prefer: str | None,
                    marker: str = "distortion_model fisheye") -> Camera:
    """The camera of a ``cv2.fisheye`` file: ``K`` (its ``K[0, 1]`` is ``alpha fx``, the skew as
    planecal's ``K`` has it) and ``D = (k1, k2, k3, k4)`` of the Kannala-Brandt model. ``marker``
    is the file's key that says so (see :func:`_fisheye_marker`)."""
    d = np.zeros(0) if D is None else D.ravel()
    if d.size != 4:
        undo = "set fisheye_model: 0" if marker.startswith("fisheye_model") else "remove distortion_model"
        raise FileFormatError(f"{where}: {marker} has 4 coefficients (k1 k2 k3 k4), but {dn} has "
                              f"{d.size}", hint=f"a cv2.fisheye D is 4 x 1; or {undo} for calib3d")
    model, form = foreign_models("opencv-fisheye")[0]
    values = [K[0, 0], K[1, 1], K[0, 2], K[1, 2], *d]
    return camera_from_form(model, form, values, size, skew=float(K[0, 1]), where=where, prefer=prefer)


def _fisheye_marker(fs, where: str) -> str | None:
    """The key that marks a ``cv2.fisheye`` file, or None for a calib3d file.

    ``distortion_model: fisheye`` (or ``equidistant``: planecal's, ROS's name) or ``fisheye_model: 1``:
    OpenCV's own calibration app (``samples/cpp/tutorial_code/calib3d/camera_calibration``,
    ``saveCameraParams``) writes its ``Calibrate_UseFisheyeModel`` setting as ``fisheye_model``
    (1: ``cv::fisheye::calibrate``'s ``K`` and ``D`` = ``k1..k4`` in ``camera_matrix`` and
    ``distortion_coefficients``; 0: ``calibrateCamera``'s) and no ``distortion_model``.
    """
    dm = (_string(fs, "distortion_model") or "").strip().lower()
    _, node = _node(fs, "fisheye_model")
    if node is None:
        return "distortion_model fisheye" if dm in FISHEYE_NAMES else None
    value = node.real() if node.isInt() or node.isReal() else None
    if value not in (0.0, 1.0):
        shown = repr(node.string()) if node.isString() else ("not a number" if value is None else f"{value:g}")
        raise FileFormatError(f"{where}: fisheye_model must be 0 or 1, got {shown}",
                              hint="OpenCV's calibration app writes 1 for a cv::fisheye camera (K, D = k1..k4), "
                              "0 for a calib3d one")
    if dm and (dm in FISHEYE_NAMES) != (value == 1.0):
        raise FileFormatError(f"{where}: fisheye_model {value:g} contradicts distortion_model {dm}",
                              hint="keep the key that is right (fisheye_model: 1 or distortion_model: fisheye for "
                              "a cv::fisheye camera) and remove the other")
    return "fisheye_model: 1" if value == 1.0 else None


def _size(fs, where: str, suffix: str = "") -> tuple[int, int]:
    wn, w = _node(fs, f"image_width{suffix}")
    hn, h = _node(fs, f"image_height{suffix}")
    if w is not None and h is not None:
        for n, node in ((wn, w), (hn, h)):
            if not (node.isInt() or node.isReal()):  # (FileNode.real() of a text is DBL_MAX)
                shown = repr(node.string()) if node.isString() else "not a number"
                raise FileFormatError(f"{where}: {n} must be a whole number of pixels, got {shown}",
                                      hint=f"write {n}: 640 (a number, no quotes)")
        return _whole(w.real(), where), _whole(h.real(), where)
    name, node = _node(fs, f"image_size{suffix}", f"imageSize{suffix}")
    if node is not None:
        v = _matrix(fs, where, (name,))[1].ravel()
        if v.size == 2:
            return _whole(v[0], where), _whole(v[1], where)
        raise FileFormatError(f"{where}: {name} must be [width, height]")
    raise FileFormatError(f"{where}: no image size (image_width{suffix}, image_height{suffix})",
                          hint="add image_width and image_height (pixels) to the file")


def _stereo_fields(fs, where: str) -> None:
    """Refuse a stereo file that lacks a field it needs, naming every missing one at once: each
    camera's matrix (``K2`` or ``M2``) and image size (``image_width1`` ..., or one shared size), and
    ``R`` with ``T`` (both, or neither: an intrinsics file, as OpenCV's ``stereo_calib`` sample's
    ``intrinsics.yml``, holds ``M1 D1 M2 D2`` alone and is read as cameras without poses)."""
    def has(*keys):
        return all(_node(fs, k)[1] is not None for k in keys)

    missing = [f"K{i} (or M{i})" for i in (1, 2) if not (has(f"K{i}") or has(f"M{i}"))]
    shared = has("image_width", "image_height") or has("image_size") or has("imageSize")
    sizes = [i for i in (1, 2) if not (shared or has(f"image_width{i}", f"image_height{i}")
                                      or has(f"image_size{i}") or has(f"imageSize{i}"))]
    if sizes:
        per = " and ".join(f"image_width{i}, image_height{i}" for i in sizes)
        missing.append(f"image size ({'image_width, image_height or image_size' if len(sizes) == 2 else per}"
                       + (f", or per camera {per}" if len(sizes) == 2 else "") + ")")
    if has("R") != has("T"):
        missing.append(f"{'T' if has('R') else 'R'} (a pose is R and T)")
    if missing:
        raise FileFormatError(
            f"{where}: no {'; no '.join(missing)}",
            hint="add " + "; ".join(("image_width and image_height (pixels; OpenCV's stereo_calib sample does not "
                                     "write them)" if m.startswith("image size") else m.split(" (")[0])
                                    for m in missing) + " to the file")


def _whole(x: float, where: str) -> int:
    if not (np.isfinite(x) and x == int(x) and x >= 1):
        raise FileFormatError(f"{where}: the image size must be positive whole numbers of pixels, got {x:g}")
    return int(x)


def _string(fs, name: str) -> str | None:
    _, node = _node(fs, name)
    return node.string() if node is not None and node.isString() else None


def read_opencv(path: str | os.PathLike) -> Camera | CameraRig:
    """Read an OpenCV YAML/XML camera file: a :class:`~planecal.Camera` (mono) or a :class:`CameraRig` (stereo).

    Mono: ``camera_matrix`` (also ``cameraMatrix``, ``K``), ``distortion_coefficients`` (also
    ``distCoeffs``, ``dist_coeffs``, ``D``; none: a pinhole camera), ``image_width`` and
    ``image_height`` (or ``image_size`` / ``imageSize`` = [w, h]). Stereo: ``K1``/``M1``, ``D1``,
    ``K2``/``M2``, ``D2``, ``R``, ``T`` and per camera ``image_width1`` ... (or one shared size);
    the cameras are named by ``camera1``/``camera2`` if present, else ``cam1``/``cam2``; the rig
    frame is camera 1's. Without ``R`` and ``T`` (OpenCV's ``stereo_calib`` sample writes
    ``M1 D1 M2 D2`` to ``intrinsics.yml``, the pose to ``extrinsics.yml``) the rig has no poses
    (``cam_from_ref`` None): its cameras serve where intrinsics are needed (``intrinsics.yml:cam2``).
    ``K[0, 1]`` is read as the skew (calib3d itself ignores it). The model is ``planecal_model``
    where planecal wrote it and it is exact, else the smallest model holding the coefficients'
    values (:func:`~planecal.models.convert.smallest_model`: 5 zeros are a pinhole). A
    ``cv2.fisheye`` file (``distortion_model: fisheye`` or ``equidistant``, or ``fisheye_model: 1``
    as OpenCV's calibration app writes it) is a kb4 camera, its 4 coefficients ``k1..k4``.

    Raises
    ------
    FileFormatError
        Not an OpenCV file, a matrix of the wrong shape (``camera_matrix is 2x2, expected a 3x3
        camera matrix``), a missing field (of a stereo file, every missing one at once), a non-zero
        tilt, a ``fisheye_model`` other than 0 or 1 or contradicting ``distortion_model``.
    """
    from ..geometry.pose import Pose

    fs = _open(path)
    where = str(path)
    try:
        if _node(fs, "K1", "M1")[1] is not None:
            names = (_string(fs, "camera1") or "cam1", _string(fs, "camera2") or "cam2")
            if names[0] == names[1]:
                raise FileFormatError(f"{where}: camera1 and camera2 are both named {names[0]!r}")
            _stereo_fields(fs, where)
            cams = {}
            fisheye = _fisheye_marker(fs, where)
            for i, n in enumerate(names, start=1):
                kn, K = _matrix(fs, where, (f"K{i}", f"M{i}"))
                dn, D = _matrix(fs, where, (f"D{i}",), required=False)
                try:
                    size = _size(fs, where, str(i))
                except FileFormatError:
                    size = _size(fs, where)
                if fisheye:
                    cams[n] = _fisheye_camera(_check_K(K, where, kn), D, dn, size, f"{where}: camera {n}", None,
                                              fisheye)
                else:
                    cams[n] = _camera(_check_K(K, where, kn), D, size, f"{where}: camera {n}")
            _, R = _matrix(fs, where, ("R",), required=False)
            _, T = _matrix(fs, where, ("T",), required=False)
            units = _string(fs, "units")
            if R is None:  # (an intrinsics file: OpenCV's stereo_calib sample writes R, T to another file)
                return CameraRig(cams, None, names[0], units, where)
            rel = pose_from_file(R, T, f"{where}: R, T")
            return CameraRig(cams, {names[0]: Pose.identity(), names[1]: rel}, names[0], units, where)
        kn, K = _matrix(fs, where, ("camera_matrix", "cameraMatrix", "K"))
        dn, D = _matrix(fs, where, ("distortion_coefficients", "distCoeffs", "dist_coeffs", "D"), required=False)
        prefer = _string(fs, "planecal_model")
        fisheye = _fisheye_marker(fs, where)
        if fisheye:
            return _fisheye_camera(_check_K(K, where, kn), D, dn, _size(fs, where), where, prefer, fisheye)
        return _camera(_check_K(K, where, kn), D, _size(fs, where), where, prefer=prefer)
    finally:
        fs.release()


def write_intrinsics_json(
    path: str | os.PathLike, camera: Camera, *, std: dict | None = None, rms: float | None = None, force: bool = False,
    warnings: list[str] | None = None,
) -> Path:
    """Compact intrinsics file (``planecal-intrinsics``): model, parameters, K, dist, std, size, and the
    calibration's ``warnings`` (its std's caveats go with them)."""
    d = {"format": INTRINSICS_FORMAT, "version": 1, **camera.to_dict()}
    d.update(K=camera.K.tolist())
    if camera.has_opencv_dist:
        d.update(dist=camera.dist.tolist())
    if std is not None:
        d["std"] = std
    if rms is not None:
        d["rms"] = rms
    if warnings:
        d["warnings"] = list(warnings)
    return write_json(path, d, force=force)
