"""Files of undistortion and rectification maps (:mod:`planecal.models.maps`) and of remapped images.

For a map saved under ``PREFIX`` (``undistort``, ``rectify_left``):

* ``PREFIX.npz`` (numpy): ``map_x``, ``map_y`` (float32, height x width), ``valid`` (bool), ``K``
  (the output camera matrix), ``R`` (source to output rotation), ``image_size`` (output
  width, height), ``source_model``, ``source_params``, ``source_image_size``;
* ``PREFIX_map_x.tiff``, ``PREFIX_map_y.tiff``: the maps as 32-bit float TIFF images, read by
  ``cv2.imread(path, cv2.IMREAD_UNCHANGED)`` and used as ``cv2.remap(image, map_x, map_y,
  cv2.INTER_LINEAR)`` (a binary format: exact, and fast for large images);
* ``PREFIX.yml`` (``cv2.FileStorage``): the output image's camera (``camera_matrix``,
  ``distortion_coefficients`` = 0, ``image_width``, ``image_height``: a pinhole camera
  planecal and OpenCV read back), ``rectification_matrix`` R, and the names of the TIFF files.

A rectification adds ``rectification.yml`` with ``cv2.stereoRectify``'s ``R1 R2 P1 P2 Q``, the
camera names and ``units``, the length unit of ``P2[0, 3]`` (``-f B``), of ``Q``'s ``1/B`` and so of
every point ``cv2.reprojectImageTo3D`` gives (the rig's: mm from a planecal rig of a board in mm, m
from a Kalibr camchain). docs/file_formats.md, "Undistortion and rectification maps".
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from .._errors import InputError, OutputError
from .._util import atomic_path
from ..models.maps import PixelMap, StereoRectification
from .opencv import _atomic_filestorage

__all__ = ["map_paths", "write_map", "write_rectification", "write_image", "read_image", "RECTIFICATION_FILE",
           "MIN_BASELINE_MM", "check_baseline"]

RECTIFICATION_FILE = "rectification.yml"

#: The shortest baseline (mm) a stereo pair is rectified with. No two cameras' centres are closer
#: than about a lens diameter (a few mm even for phone modules); below 0.1 mm the direction of the
#: baseline, which the rectifying rotations follow, is no longer determined by any calibration (its
#: translations are known to a tenth of a millimetre at best), and Q's 1/baseline entry explodes
#: (a depth from a disparity of one pixel of ~f x 0.1 mm).
MIN_BASELINE_MM = 0.1


def check_baseline(t, units: str | None, names: tuple[str, str], where: str) -> float:
    """The baseline ``|t|`` of a stereo pair (``t`` the second camera's translation from the first,
    in ``units``), or an :class:`InputError` naming it when it is below :data:`MIN_BASELINE_MM`.

    A rig of unknown unit is taken to be in metres, the largest unit of a board (``m``; ``mm``,
    ``cm`` and ``in`` are smaller), so that no real pair of any unit is refused: the threshold is
    then 1e-4 of the file's unit.
    """
    from ..observations import BOARD_UNIT_MM

    b = float(np.linalg.norm(np.asarray(t, dtype=np.float64)))
    limit = MIN_BASELINE_MM / BOARD_UNIT_MM.get(units or "m", BOARD_UNIT_MM["m"])
    if not b >= limit:  # (also NaN)
        unit = f" {units}" if units else ""
        q = f"Q's 1/baseline entry would be {1 / b:.3g}" if b > 0 else "Q's 1/baseline entry would be infinite"
        raise InputError(
            f"cameras {names[0]} and {names[1]} of {where} are {b:.3g}{unit} apart, less than the {limit:g}{unit} a "
            f"stereo pair needs: the direction of their baseline is undetermined and {q}",
            hint="check the rig's translation (T) of the two cameras, or rectify two cameras that stand apart")
    return b


def map_paths(folder, prefix: str) -> list[Path]:
    """The files :func:`write_map` writes for ``prefix`` in ``folder``."""
    f = Path(folder)
    return [f / f"{prefix}.npz", f / f"{prefix}_map_x.tiff", f / f"{prefix}_map_y.tiff", f / f"{prefix}.yml"]


def write_image(path: str | os.PathLike, image: np.ndarray, *, force: bool = False) -> Path:
    """Write ``image`` atomically in the format of the file's extension (``cv2.imwrite``)."""
    path = Path(path)
    with atomic_path(path, force=force, suffix=path.suffix or ".png") as tmp:
        try:
            ok = cv2.imwrite(tmp, image)
        except cv2.error:
            ok = False
        if not ok:
            raise OutputError(f"cannot write the image {path} (OpenCV has no encoder for {path.suffix!r} or "
                              "for this image)", hint="name the output with .png, .jpg or .tiff")
    return path


def read_image(path: str | os.PathLike) -> np.ndarray | None:
    """The image at ``path`` as stored (any depth and channels), or None if it cannot be decoded."""
    try:
        return cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        return None


def write_map(folder, prefix: str, m: PixelMap, *, force: bool = False) -> list[Path]:
    """Write ``m`` as the files of :func:`map_paths` (each atomically)."""
    npz, tx, ty, yml = map_paths(folder, prefix)
    with atomic_path(npz, force=force, suffix=".npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, map_x=m.map_x, map_y=m.map_y, valid=m.valid, K=m.K, R=m.R,
                     image_size=np.array(m.size), source_model=np.array(m.camera.model),
                     source_params=m.camera.params, source_image_size=np.array(m.camera.image_size))
    for path, a in ((tx, m.map_x), (ty, m.map_y)):
        write_image(path, a, force=force)

    def write(fs):
        fs.write("image_width", int(m.size[0]))
        fs.write("image_height", int(m.size[1]))
        fs.write("camera_matrix", m.K)
        fs.write("distortion_coefficients", np.zeros((1, 5)))
        fs.write("planecal_model", "pinhole")
        fs.write("rectification_matrix", m.R)
        fs.write("map_x_file", tx.name)
        fs.write("map_y_file", ty.name)
        fs.write("source_model", m.camera.model)
        fs.write("source_params", m.camera.params.reshape(1, -1))

    _atomic_filestorage(yml, force, write)
    return [npz, tx, ty, yml]


def write_rectification(folder, rect: StereoRectification, *, units: str | None = None, force: bool = False) -> Path:
    """``FOLDER/rectification.yml``: ``camera1 camera2 image_width image_height R1 R2 P1 P2 Q vertical``
    and ``units``, the length unit of the baseline in ``P2`` and ``Q`` (the rig's translations';
    written when the rig records it)."""
    path = Path(folder) / RECTIFICATION_FILE

    def write(fs):
        fs.write("camera1", rect.names[0])
        fs.write("camera2", rect.names[1])
        fs.write("image_width", int(rect.size[0]))
        fs.write("image_height", int(rect.size[1]))
        for k in ("R1", "R2", "P1", "P2", "Q"):
            fs.write(k, getattr(rect, k))
        fs.write("vertical", int(rect.vertical))
        if units:
            fs.write("units", str(units))

    if not isinstance(rect, StereoRectification):
        raise InputError("write_rectification needs a StereoRectification")
    return _atomic_filestorage(path, force, write)
