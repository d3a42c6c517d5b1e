"""Importer for Zhang's 1998 calibration data format (``Model.txt`` + ``data1.txt`` ...).

Format (Microsoft Research technical report MSR-TR-98-71 example data):

* ``Model.txt``: whitespace-separated numbers, 8 per line (4 corners of one square as (X, Y)
  pairs), the planar model in its own unit (inches for Zhang's target), Z = 0;
* ``dataK.txt`` (K = 1, 2, ...): the image (u, v) of the same points in the same order, one
  file per image, pixels.

The image size is not in the files; Zhang's images are 640 x 480 (the default here).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from .._errors import FileFormatError, InputError
from ..observations import Observations, View

__all__ = ["read_zhang1998"]


def _read_numbers(path: Path) -> np.ndarray:
    try:
        text = path.read_text(encoding="ascii", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{path}: cannot be read as text ({exc})") from None
    try:
        vals = np.array([float(t) for t in text.split()], dtype=np.float64)
    except ValueError as exc:
        raise FileFormatError(f"{path}: non-numeric entry ({exc})") from None
    if vals.size == 0 or vals.size % 2:
        raise FileFormatError(f"{path}: expected an even, non-zero count of numbers (x y pairs), got {vals.size}")
    pts = vals.reshape(-1, 2)
    bad = ~np.isfinite(pts)
    if bad.any():
        raise FileFormatError(f"{path}: non-finite value at point {int(np.argwhere(bad)[0, 0])}")
    return pts


def read_zhang1998(
    folder: str | os.PathLike,
    *,
    image_size: tuple[int, int] = (640, 480),
    units: str = "in",
) -> Observations:
    """Read ``Model.txt`` and every ``data<K>.txt`` in ``folder`` into :class:`Observations`.

    Views are named ``data1`` ... in numeric order. Every data file must have as many points
    as the model.

    Raises
    ------
    FileFormatError
        Missing or malformed files, or point counts that do not match.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder", hint="give the folder holding Model.txt and data*.txt")
    model_path = folder / "Model.txt"
    if not model_path.is_file():
        raise FileFormatError(f"{folder}: no Model.txt", hint="the Zhang 1998 format needs Model.txt and data*.txt")
    model = _read_numbers(model_path)
    obj = np.c_[model, np.zeros(len(model))]
    files = []
    for p in folder.iterdir():
        m = re.fullmatch(r"data(\d+)\.txt", p.name)
        if m:
            files.append((int(m.group(1)), p))
    if not files:
        raise FileFormatError(f"{folder}: no data*.txt files")
    views = []
    for k, p in sorted(files):
        img = _read_numbers(p)
        if len(img) != len(obj):
            raise FileFormatError(f"{p}: {len(img)} points, but Model.txt has {len(obj)}")
        views.append(View(f"data{k}", obj, img, np.arange(len(obj))))
    return Observations(image_size, views, target="zhang1998", units=units)
