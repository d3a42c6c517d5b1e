"""COLMAP's ``cameras.txt``, read and written.

One line per camera, ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS...``, ``#`` lines are comments. The
models are those the registry names for COLMAP (``PINHOLE``, ``OPENCV``, ``FULL_OPENCV``, and
every model a registered lens declares, e.g. ``OPENCV_FISHEYE``); the parameters are in COLMAP's
order, which is the form's (:class:`planecal.models.ForeignModel`).

COLMAP's pixel convention differs from planecal's: COLMAP puts the *corner* of the image at
(0, 0), so the centre of the top-left pixel is (0.5, 0.5) (``src/colmap/sensor/models.h``).
planecal writes ``cx + 0.5, cy + 0.5`` and reads ``cx - 0.5, cy - 0.5``; nothing else changes.
docs/file_formats.md, "COLMAP cameras.txt".
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._errors import FileFormatError, InputError
from .._util import atomic_write_text
from ..models.base import form_by_name
from .forms import MAX_REFIT_RMS, camera_from_form, export_forms, read_text
from .rigs import CameraRig

__all__ = ["write_colmap_cameras", "read_colmap_cameras", "PIXEL_OFFSET", "looks_like_colmap"]

#: COLMAP's principal point minus planecal's (pixels): COLMAP's (0, 0) is the image corner.
PIXEL_OFFSET = 0.5


def write_colmap_cameras(
    path: str | os.PathLike,
    cameras: dict,
    *,
    force: bool = False,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
) -> Path:
    """Write ``cameras`` (name -> :class:`~planecal.Camera`, in order) as COLMAP's cameras.txt.

    The cameras get ids 1, 2, ... in order; a comment names each. Each is written in its exact
    COLMAP model, or re-fitted under the rule of :mod:`planecal.io.forms`, or refused.
    """
    lines = ["# Camera list with one line of data per camera:",
             "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
             f"# Number of cameras: {len(cameras)}",
             "# planecal export; principal points shifted by +0.5 px to COLMAP's pixel convention"]
    body = []
    forms = export_forms(cameras, "colmap", notes=notes, max_refit_rms=max_refit_rms)
    for i, (name, cam) in enumerate(cameras.items(), start=1):
        form = forms[name]
        values = form.values.copy()
        for n in ("cx", "cy"):
            values[form.param_names.index(n)] += PIXEL_OFFSET
        refit = "" if form.exact else f", re-fitted as {form.name}: {form.fit_rms:.3g} px RMS"
        lines.append(f"# camera {i}: {name} (planecal model {cam.model}{refit})")
        body.append(f"{i} {form.name} {cam.image_size[0]} {cam.image_size[1]} "
                    + " ".join(f"{float(v):.17g}" for v in values))
    return atomic_write_text(path, "\n".join(lines + body) + "\n", force=force)


def _data_lines(text: str) -> list[tuple[int, list[str]]]:
    return [(i, ln.split()) for i, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def looks_like_colmap(text: str) -> bool:
    """True if every data line of ``text`` reads ``INTEGER WORD NUMBER NUMBER NUMBERS...`` (a width
    that is no whole number is a COLMAP file with a bad field: the reader names it)."""
    rows = _data_lines(text)
    if not rows:
        return False
    for _, f in rows:
        if len(f) < 5 or not f[0].isdigit() or not _number(f[2]) or not _number(f[3]) or not f[1].isupper():
            return False
    return True


def read_colmap_cameras(path: str | os.PathLike) -> CameraRig:
    """Read cameras.txt: a :class:`~planecal.io.CameraRig` of the cameras named by their ids, without poses
    (:func:`planecal.load` gives the :class:`~planecal.Camera` of a file of one camera), each in the
    smallest model that holds its numbers (:func:`~planecal.models.convert.smallest_model`: an
    ``opencv5`` camera written as ``FULL_OPENCV`` reads back as ``opencv5``).

    Raises
    ------
    FileFormatError
        A line that is not a camera, a model planecal does not have (the message lists those it
        reads), a wrong number of parameters, a repeated id.
    """
    text = read_text(path)
    rows = _data_lines(text)
    if not rows:
        raise FileFormatError(f"{path}: no camera lines (CAMERA_ID MODEL WIDTH HEIGHT PARAMS...)")
    cams = {}
    for line, f in rows:
        where = f"{path}, line {line}"
        if len(f) < 4 or not f[0].isdigit():
            raise FileFormatError(f"{where}: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS..., got {' '.join(f)[:80]!r}")
        try:
            model, form = form_by_name("colmap", f[1])
        except InputError as exc:
            raise FileFormatError(f"{where}: {exc.message}", hint=exc.hint) from None
        if not (f[2].isdigit() and f[3].isdigit()):
            raise FileFormatError(f"{where}: WIDTH and HEIGHT must be whole numbers of pixels, got {f[2]} {f[3]}")
        try:
            w, h = int(f[2]), int(f[3])
            values = np.array([float(x) for x in f[4:]])
        except ValueError:
            raise FileFormatError(f"{where}: WIDTH, HEIGHT and PARAMS must be numbers") from None
        if values.size != len(form.params):
            raise FileFormatError(f"{where}: COLMAP's {f[1]} has {len(form.params)} parameters "
                                  f"({', '.join(form.params)}), got {values.size}")
        if not np.isfinite(values).all():
            raise FileFormatError(f"{where}: non-finite parameter")
        for n in ("cx", "cy"):
            values[form.params.index(n)] -= PIXEL_OFFSET
        if f[0] in cams:
            raise FileFormatError(f"{where}: camera id {f[0]} appears twice")
        cams[f[0]] = camera_from_form(model, form, values, (w, h), where=where)
    return CameraRig(cams, None, next(iter(cams)), None, str(path))
