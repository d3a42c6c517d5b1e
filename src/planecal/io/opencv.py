"""Export to OpenCV's YAML (``cv2.FileStorage``) and to planecal's compact intrinsics JSON."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from .._errors import InputError
from .._util import atomic_path, write_json
from ..models.camera import Camera
from ..models.convert import to_foreign

__all__ = ["write_opencv_yaml", "write_intrinsics_json", "refit_note", "INTRINSICS_FORMAT"]

INTRINSICS_FORMAT = "planecal-intrinsics"


def _atomic_filestorage(path: Path, force: bool, write) -> Path:
    """Run ``write(fs)`` on a cv2.FileStorage of a temporary file, then rename it to ``path``."""
    with atomic_path(path, force=force, suffix=path.suffix or ".yml") as tmp:
        fs = cv2.FileStorage(tmp, cv2.FILE_STORAGE_WRITE)
        if not fs.isOpened():
            raise InputError(f"cannot write {path}")
        write(fs)
        fs.release()
    return path


def refit_note(camera: Camera, form) -> str:
    """One line saying that ``camera`` was re-fitted for an export, and how well."""
    return (f"model {camera.model} re-fitted as {form.tool} {form.name} "
            f"(fit RMS {form.fit_rms:.3g} px, max {form.fit_max:.3g} px over the image)")


def write_opencv_yaml(
    path: str | os.PathLike,
    camera: Camera,
    *,
    extra: dict | None = None,
    force: bool = False,
    notes: list[str] | None = None,
) -> Path:
    """Write ``camera_matrix``, ``distortion_coefficients``, ``image_width``, ``image_height``.

    The file is what ``cv2.FileStorage(path, cv2.FILE_STORAGE_READ)`` reads (OpenCV's sample
    calibration format). A lens model without an exact OpenCV form is re-fitted first
    (:func:`planecal.models.to_foreign`; the fit RMS is stored as ``refit_rms_px``). ``extra``
    scalars (e.g. ``avg_reprojection_error``) are written too. A re-fit is described in
    ``notes`` (a list the caller prints), if given.
    """
    path = Path(path)
    form = to_foreign(camera, "opencv", ignore=("skew",))
    cam = form.camera
    if not form.exact and notes is not None:
        notes.append(refit_note(camera, form))

    def write(fs):
        fs.write("image_width", int(cam.image_size[0]))
        fs.write("image_height", int(cam.image_size[1]))
        fs.write("camera_matrix", cam.K)
        fs.write("distortion_coefficients", np.asarray(cam.dist, dtype=np.float64).reshape(1, -1))
        fs.write("planecal_model", camera.model)
        if not form.exact:
            fs.write("refit_rms_px", float(form.fit_rms))
        for k, v in (extra or {}).items():
            fs.write(k, float(v) if np.isscalar(v) else np.asarray(v, dtype=np.float64))

    return _atomic_filestorage(path, force, write)


def write_intrinsics_json(
    path: str | os.PathLike, camera: Camera, *, std: dict | None = None, rms: float | None = None, force: bool = False
) -> Path:
    """Compact intrinsics file (``planecal-intrinsics``): model, parameters, K, dist, std, size."""
    d = {"format": INTRINSICS_FORMAT, "version": 1, **camera.to_dict()}
    d.update(K=camera.K.tolist())
    if camera.has_opencv_dist:
        d.update(dist=camera.dist.tolist())
    if std is not None:
        d["std"] = std
    if rms is not None:
        d["rms"] = rms
    return write_json(path, d, force=force)
