"""Export of rig results: OpenCV stereo YAML and Kalibr camchain YAML.

* ``opencv-stereo``: ``K1, D1, K2, D2, R, T`` (and ``E``, ``F``, image sizes) in the convention
  of ``cv2.stereoCalibrate``: ``X_2 = R X_1 + T`` with camera 1 the first of the pair, T in the
  board unit. Readable with ``cv2.FileStorage``.
* ``kalibr``: a camchain YAML (``cam0``, ``cam1``, ... with ``camera_model: pinhole``,
  ``intrinsics: [fu, fv, pu, pv]``, ``distortion_model: radtan``, ``distortion_coeffs: [k1, k2,
  r1, r2]``, ``resolution``, and for ``cam_n`` (n >= 1) ``T_cn_cnm1``, the 4x4 transform from camera
  n-1 to camera n, translation in metres, as Kalibr expects). Kalibr's radtan model is OpenCV's
  four-coefficient model without skew: cameras without an exact Kalibr form (the registry's
  :func:`~planecal.models.to_foreign`) are re-fitted to it over the image (K kept unless it must
  absorb a skew; the fit RMS printed and written as a comment).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._errors import InputError
from .._util import atomic_write_text
from ..geometry.pose import Pose
from ..models.camera import Camera
from ..models.convert import to_foreign
from ..solvers.rig import RigResult
from .opencv import _atomic_filestorage, refit_note

__all__ = ["export", "write_opencv_stereo", "write_kalibr"]

_TO_METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254}


def _pair(rig: RigResult, cameras: str | None) -> tuple[str, str]:
    names = rig.camera_names
    if cameras:
        pair = [s.strip() for s in cameras.split(",") if s.strip()]
        if len(pair) != 2:
            raise InputError(f"--cameras needs two names, got {cameras!r}")
        if pair[0] == pair[1]:
            raise InputError(f"--cameras names the camera {pair[0]!r} twice: a stereo pair is two different cameras",
                             hint=f"name two of the rig's cameras ({', '.join(names)})")
    elif len(names) == 2:
        pair = [rig.reference, next(n for n in names if n != rig.reference)]
    else:
        raise InputError(
            f"the rig has {len(names)} cameras ({', '.join(names)}); a stereo export needs two",
            hint="pass --cameras NAME1,NAME2",
        )
    for n in pair:
        if n not in rig.cameras:
            raise InputError(f"no camera {n!r} in the rig (cameras: {', '.join(names)})")
    return pair[0], pair[1]


def _opencv_form(camera: Camera, notes: list[str] | None) -> Camera:
    form = to_foreign(camera, "opencv", ignore=("skew",))
    if not form.exact and notes is not None:
        notes.append(refit_note(camera, form))
    return form.camera


def write_opencv_stereo(
    path, rig: RigResult, *, cameras: str | None = None, force: bool = False, notes: list[str] | None = None
) -> Path:
    """OpenCV stereo calibration file of two cameras of a rig (``stereoCalibrate``'s R, T, E, F).

    Cameras without an exact OpenCV form are re-fitted; ``notes`` (if given) receives a line each.
    """
    a, b = _pair(rig, cameras)
    ca = _opencv_form(rig.cameras[a].camera, notes)
    cb = _opencv_form(rig.cameras[b].camera, notes)
    rel = rig.relative_pose(b, a)  # X_b = R X_a + T
    T = rel.t
    tx = np.array([[0, -T[2], T[1]], [T[2], 0, -T[0]], [-T[1], T[0], 0]])
    E = tx @ rel.R
    F = np.linalg.inv(cb.K).T @ E @ np.linalg.inv(ca.K)
    F = F / F[2, 2] if abs(F[2, 2]) > 1e-300 else F

    def write(fs):
        fs.write("camera1", a)
        fs.write("camera2", b)
        fs.write("image_width1", int(ca.image_size[0]))
        fs.write("image_height1", int(ca.image_size[1]))
        fs.write("image_width2", int(cb.image_size[0]))
        fs.write("image_height2", int(cb.image_size[1]))
        fs.write("K1", ca.K)
        fs.write("D1", np.asarray(ca.dist, dtype=np.float64).reshape(1, -1))
        fs.write("K2", cb.K)
        fs.write("D2", np.asarray(cb.dist, dtype=np.float64).reshape(1, -1))
        fs.write("R", rel.R)
        fs.write("T", T.reshape(3, 1))
        fs.write("E", E)
        fs.write("F", F)
        fs.write("rms", float(rig.rms))

    return _atomic_filestorage(Path(path), force, write)


def _fmt(v) -> str:
    return "[" + ", ".join(f"{float(x):.17g}" for x in v) + "]"


def write_kalibr(
    path, rig: RigResult, *, units: str | None = None, force: bool = False, notes: list[str] | None = None
) -> Path:
    """Kalibr camchain YAML of all cameras, in the rig's camera order (reference first).

    Each camera is written in its exact Kalibr model, or re-fitted to Kalibr's pinhole-radtan
    (:func:`planecal.models.to_foreign`); a re-fit is a comment in the file and a line in ``notes``.
    """
    names = [rig.reference] + [n for n in rig.camera_names if n != rig.reference]
    unit = units or rig.options.get("units")
    if unit is None:
        raise InputError(
            "Kalibr needs translations in metres, but the rig result does not record the unit of the board "
            "(its target size was given without a unit)",
            hint="pass --units mm (or cm, m, in: the unit of the target size), or calibrate with a target size "
            "that has a unit (e.g. chessboard:9x6:30mm)",
        )
    if unit not in _TO_METRES:
        raise InputError(
            f"Kalibr needs translations in metres, but the board unit {unit!r} is not one of "
            f"{', '.join(_TO_METRES)}",
            hint="pass --units with the unit of the target size",
        )
    scale = _TO_METRES[unit]
    lines = [f"# planecal rig export (Kalibr camchain); board unit {unit} converted to metres"]
    prev: Pose | None = None
    for i, n in enumerate(names):
        form = to_foreign(rig.cameras[n].camera, "kalibr")
        camera_model, distortion_model = form.name.split("-", 1)
        lines.append(f"cam{i}:")
        if not form.exact:
            if notes is not None:
                notes.append(f"{n}: " + refit_note(rig.cameras[n].camera, form))
            lines.append(f"  # re-fitted from model {rig.cameras[n].camera.model} as {form.name}: "
                         f"{form.fit_rms:.3g} px RMS")
        lines.append(f"  camera_model: {camera_model}")
        lines.append(f"  intrinsics: {_fmt(form.values[:4])}")
        lines.append(f"  distortion_model: {distortion_model}")
        lines.append(f"  distortion_coeffs: {_fmt(form.values[4:])}")
        lines.append(f"  resolution: [{form.camera.image_size[0]}, {form.camera.image_size[1]}]")
        lines.append(f"  rostopic: /{n}/image_raw")
        cur = rig.cam_from_ref[n]
        if prev is not None:
            T = (cur @ prev.inverse()).matrix()
            T[:3, 3] *= scale
            lines.append("  T_cn_cnm1:")
            for row in T:
                lines.append(f"  - {_fmt(row)}")
        prev = cur
    return atomic_write_text(path, "\n".join(lines) + "\n", force=force)


def export(
    rig: RigResult,
    fmt: str,
    path: str | os.PathLike,
    *,
    force: bool = False,
    cameras: str | None = None,
    units: str | None = None,
    notes: list[str] | None = None,
):
    """Dispatch for ``planecal export rig.json --format opencv-stereo|kalibr|json``.

    ``units`` (Kalibr) is the board unit when the result does not record it; ``notes`` receives
    a line for every camera re-fitted to the format's model.
    """
    if fmt == "opencv-stereo":
        return write_opencv_stereo(path, rig, cameras=cameras, force=force, notes=notes)
    if fmt == "kalibr":
        return write_kalibr(path, rig, units=units, force=force, notes=notes)
    if fmt == "json":
        return rig.save(path, force=force)
    raise InputError(f"--format {fmt} is for single-camera results; a rig exports to opencv-stereo, kalibr or json")
