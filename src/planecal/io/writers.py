"""``planecal export`` (module ``planecal.io.writers``, the counterpart of ``planecal.io.readers``; not
``planecal.io.export``, so that importing it cannot shadow the function :func:`planecal.io.export`):
one dispatch over every format, for a camera, a camera of a rig, or a rig.

:data:`FORMATS` lists what each format holds. What is exported is a camera
(:class:`~planecal.Camera`, a single-camera result) or a rig (a rig result or a
:class:`~planecal.io.CameraRig` read from another tool), and optionally the ``camera`` name of
one camera of the rig. Every camera goes through the export rule of :mod:`planecal.io.forms`.
:func:`output_paths` gives the files an export will write, so that the CLI checks them all
before any work.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from .._errors import InputError
from .._util import atomic_write_text
from ..models.camera import Camera
from ..solvers.results import CalibrationResult
from ..solvers.rig import RigResult
from .export_formats import FORMATS, ExportFormat
from .forms import MAX_REFIT_RMS, export_forms, output_folder
from .rigs import CameraRig, as_camera_rig

__all__ = ["FORMATS", "ExportFormat", "export", "output_paths"]


def _check(fmt: str) -> ExportFormat:
    if fmt not in FORMATS:
        raise InputError(f"unknown export format {fmt!r}", hint=f"formats: {', '.join(FORMATS)}")
    return FORMATS[fmt]


def _subject(obj, camera: str | None, fmt: str, where: str):
    """``("camera", Camera, pose, rig, name)`` or ``("rig", CameraRig, None, None, None)`` for ``fmt``."""
    from .readers import camera_of

    info = _check(fmt)
    is_rig = isinstance(obj, RigResult | CameraRig)
    if not is_rig or camera is not None:
        cam, pose, rig = camera_of(obj, camera, where)
        if not info.camera:
            if not is_rig:
                raise InputError(f"format {fmt} needs a rig result, {where} is a single-camera result",
                                 hint="use format opencv (or json) for one camera; calibrate a rig "
                                 "(planecal calibrate-rig) for a stereo pair")
            raise InputError(f"format {fmt} holds a pair of cameras, not one ({where}:{camera})",
                             hint=f"export the whole rig ({where}), or use format opencv or json for one camera")
        return "camera", cam, pose, rig, camera
    if not info.rig:
        raise InputError(f"format {fmt} holds one camera, {where} is a rig",
                         hint=f"use format opencv-stereo for a pair, or name one camera ({where}:NAME)")
    return "rig", as_camera_rig(obj, where), None, None, None


def _with_units(rig: CameraRig, units: str | None, fmt: str, where: str) -> CameraRig:
    """``rig`` with the unit of its translations that ``fmt`` writes: the rig's own, or ``units``
    when it records none (docs/file_formats.md: Kalibr and ROS convert to metres, the OpenCV stereo
    file states the unit of T in ``units``).

    Raises
    ------
    InputError
        ``units`` contradicts the unit the rig records (the translations would be scaled or
        labelled wrong: they are in the rig's unit); ``opencv-stereo`` of a rig without a unit
        (its T would be a number of nothing known) or with a unit that is not a board unit.
    """
    from ..observations import BOARD_UNIT_MM

    if units is not None and units not in BOARD_UNIT_MM:
        raise InputError(f"units must be one of {', '.join(BOARD_UNIT_MM)}, got {units!r}")
    if units is not None and rig.units is not None and units != rig.units:
        raise InputError(f"units={units!r} contradicts {where}, whose translations are in {rig.units}",
                         hint=f"drop units: the rig's own unit ({rig.units}) is the one {fmt} can write")
    unit = units or rig.units
    if fmt == "opencv-stereo":
        if unit is None:
            raise InputError(
                f"format opencv-stereo states the unit of T, but {where} does not record the unit of its translations "
                "(its target size was given without a unit)",
                hint="pass units='mm' (or cm, m, in: the unit of the target size), or calibrate with a target size "
                "that has a unit (e.g. chessboard:9x6:30mm)")
        if unit not in BOARD_UNIT_MM:
            raise InputError(f"{where} gives its translations in {unit!r}, which is not one of "
                             f"{', '.join(BOARD_UNIT_MM)}", hint="fix the unit in the file (e.g. units: mm)")
    return rig if unit == rig.units else dataclasses.replace(rig, units=unit)


def output_paths(obj, fmt: str, path, *, camera: str | None = None, cameras: str | None = None,
                 where: str = "input") -> list[Path]:
    """The files :func:`export` will write (the CLI checks each before any work)."""
    kind, subject, _, _, _ = _subject(obj, camera, fmt, where)
    if kind == "rig" and FORMATS[fmt].rig_output == "folder":
        if fmt == "ros":
            from .ros import ros_stereo_paths

            return ros_stereo_paths(path, subject, cameras)
        return [Path(path) / f"{n}.cameramodel" for n in subject.camera_names]
    return [Path(path)]


def export(
    obj: Camera | CalibrationResult | RigResult | CameraRig,
    fmt: str,
    path: str | os.PathLike,
    *,
    camera: str | None = None,
    cameras: str | None = None,
    units: str | None = None,
    force: bool = False,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
    where: str = "input",
) -> list[Path]:
    """Export ``obj`` (a camera, a single-camera result, a rig result or a CameraRig) as ``fmt``.

    Parameters
    ----------
    camera
        One camera of a rig (for the one-camera formats, or one camera in a multi-camera format).
    cameras
        ``"A,B"``: the stereo pair of ``opencv-stereo`` and ``ros`` (default: the two cameras of a
        two-camera rig, reference first; for ``ros`` in ROS's order, :func:`planecal.io.ros.ros_pair`).
    units
        The unit of the rig's translations when it does not record it (Kalibr and ROS need metres;
        the OpenCV stereo file states it): ``"mm"``, ``"cm"``, ``"m"`` or ``"in"``. A rig without
        a unit is refused by these formats, and ``units`` contradicting the rig's by every one.
    force, notes, max_refit_rms
        Overwrite; receives a line per re-fitted camera; the largest accepted re-fit RMS (px).
    where
        Names ``obj`` in messages (its file).

    Returns
    -------
    list of Path
        The files written (:func:`output_paths`).
    """
    from . import colmap, kalibr, mrcal, opencv, ros
    from .results import check_result_observations

    check_result_observations(obj, where)  # (a result built in Python was never read by planecal.load)
    kind, subject, pose, rig, name = _subject(obj, camera, fmt, where)
    if cameras is not None and not (kind == "rig" and fmt in ("opencv-stereo", "ros")):
        one = f" of one camera ({where}:{name})" if name else ""
        raise InputError(f"cameras has no effect with format {fmt}{one}",
                         hint="cameras is for format opencv-stereo and ros of a rig")
    if units is not None and not (fmt == "kalibr" or (fmt in ("ros", "opencv-stereo") and kind == "rig")):
        raise InputError(f"units has no effect with format {fmt}",
                         hint="units is for format kalibr, opencv-stereo and ros (stereo)")
    if kind == "rig":
        subject = _with_units(subject, units, fmt, where)
    kw = dict(force=force, notes=notes, max_refit_rms=max_refit_rms)
    out = output_paths(obj, fmt, path, camera=camera, cameras=cameras, where=where)
    if fmt == "json":
        from .opencv import write_intrinsics_json

        if kind == "rig":
            if not isinstance(obj, RigResult):
                raise InputError(f"{where} is a rig read from another tool: it has no planecal rig result to write",
                                 hint="export it to opencv-stereo, kalibr, ros or colmap, or one camera to json")
            obj.save(path, force=force)
        elif isinstance(obj, CalibrationResult):
            write_intrinsics_json(path, subject, std=obj.std, rms=obj.rms, force=force, warnings=obj.warnings)
        elif isinstance(obj, RigResult):
            rc = obj.cameras[name]
            write_intrinsics_json(path, subject, std=rc.std, rms=rc.rms, force=force,
                                  warnings=[w for w in obj.warnings if w.startswith(f"camera {name!r}: ")])
        else:
            write_intrinsics_json(path, subject, force=force)
    elif fmt == "opencv":
        extra = {"avg_reprojection_error": obj.rms} if isinstance(obj, CalibrationResult) else {}
        opencv.write_opencv_yaml(path, subject, extra=extra, **kw)
    elif fmt == "opencv-fisheye":
        extra = {"avg_reprojection_error": obj.rms} if isinstance(obj, CalibrationResult) else {}
        opencv.write_opencv_fisheye_yaml(path, subject, extra=extra, **kw)
    elif fmt == "opencv-stereo":
        opencv.write_opencv_stereo(path, subject, cameras=cameras, **kw)
    elif fmt == "kalibr":
        kalibr.write_kalibr(path, subject, units=units, **kw)
    elif fmt == "colmap":
        colmap.write_colmap_cameras(path, subject.cameras if kind == "rig" else {name or "camera": subject}, **kw)
    elif fmt == "mrcal":
        if kind == "rig":  # every camera converted (or refused) before any file is written
            if not subject.cam_from_ref:  # (each cameramodel holds its camera's pose: identity would place all at one)
                raise InputError(f"{subject.source} holds no poses of its cameras (intrinsics only), and "
                                 "a mrcal rig is one cameramodel per camera with its pose in the rig",
                                 hint="export one camera at a time (FILE:NAME), or a rig result with poses")
            forms = export_forms(subject.cameras, "mrcal", notes=notes, max_refit_rms=max_refit_rms)
            texts = [mrcal.cameramodel_text(subject.camera(n), cam_from_ref=subject.pose(n) if subject.cam_from_ref
                                            else None, units=subject.units, form=forms[n])
                     for n in subject.camera_names]
            output_folder(path)
            for p, text in zip(out, texts):
                atomic_write_text(p, text, force=force)
        else:
            mrcal.write_cameramodel(path, subject, cam_from_ref=pose, units=rig.units if rig else None, **kw)
    elif fmt == "ros":
        if kind == "rig":
            ros.write_ros_stereo(path, subject, cameras=cameras, units=units, **kw)
        else:
            ros.write_camera_info(path, subject, name=name or "camera", **kw)
    return out
