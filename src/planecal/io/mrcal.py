"""mrcal's ``.cameramodel``, read and written (pinhole and OpenCV lens models).

A ``.cameramodel`` is a Python literal (a dict, ``#`` comments allowed) with ``lensmodel``
(``LENSMODEL_PINHOLE``, ``LENSMODEL_OPENCV4/5/8/12``: the registry maps these names to planecal
models), ``intrinsics`` (``fx fy cx cy`` then the distortion in OpenCV's order),
``imagersize`` ``[width, height]`` and ``extrinsics``, mrcal's ``rt_fromref``: the Rodrigues
vector (rad) and translation of the transform from the reference frame into the camera
(``X_cam = R X_ref + t``, planecal's ``cam_from_ref``), in the calibration's length unit. mrcal's
pixel convention is planecal's. One camera per file. docs/file_formats.md, "mrcal .cameramodel".
"""

from __future__ import annotations

import ast
import os
from pathlib import Path

import numpy as np

from .._errors import FileFormatError, InputError
from .._util import atomic_write_text
from .._version import __version__
from ..geometry.pose import Pose
from ..models.base import form_by_name
from ..models.camera import Camera
from .forms import MAX_REFIT_RMS, camera_from_form, export_form, numbers, read_text

__all__ = ["write_cameramodel", "cameramodel_text", "read_cameramodel", "looks_like_cameramodel"]


def _list(v) -> str:
    return "[ " + ", ".join(f"{float(x):.17g}" for x in v) + ",]"


def write_cameramodel(
    path: str | os.PathLike,
    camera: Camera,
    *,
    cam_from_ref: Pose | None = None,
    units: str | None = None,
    force: bool = False,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
    who: str = "",
) -> Path:
    """Write ``camera`` (and its pose ``cam_from_ref``, default the identity) as a ``.cameramodel``.

    The model is the camera's exact mrcal form, or a re-fit under the rule of
    :mod:`planecal.io.forms` (noted in the file and in ``notes``), or refused. ``units`` (the
    unit of the translation) is written as a comment: mrcal itself has no unit.
    """
    text = cameramodel_text(camera, cam_from_ref=cam_from_ref, units=units, notes=notes, max_refit_rms=max_refit_rms,
                            who=who)
    return atomic_write_text(path, text, force=force)


def cameramodel_text(
    camera: Camera,
    *,
    cam_from_ref: Pose | None = None,
    units: str | None = None,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
    who: str = "",
    form=None,
) -> str:
    """The text of :func:`write_cameramodel` (for writers of several files that check all first:
    ``form`` is the camera's mrcal form when the writer has it, :func:`planecal.io.forms.export_forms`)."""
    if form is None:
        form = export_form(camera, "mrcal", notes=notes, max_refit_rms=max_refit_rms, who=who)
    pose = Pose.identity() if cam_from_ref is None else cam_from_ref
    lines = [f"# planecal {__version__} export of a camera of model {camera.model}"]
    if not form.exact:
        lines.append(f"# re-fitted as {form.name}: {form.fit_rms:.3g} px RMS over the image")
    lines += [
        "{",
        f"    'lensmodel':  '{form.name}',",
        "",
        "    # intrinsics are fx,fy,cx,cy,distortion0,distortion1,....",
        f"    'intrinsics': {_list(form.values)},",
        "",
        "    # extrinsics are rt_fromref" + (f" (translation in {units})" if units else ""),
        f"    'extrinsics': {_list(np.r_[pose.rotvec, pose.t])},",
        "",
        f"    'imagersize': [ {camera.image_size[0]}, {camera.image_size[1]},],",
        "}",
    ]
    return "\n".join(lines) + "\n"


def looks_like_cameramodel(text: str) -> bool:
    """True if ``text`` is a Python-literal dict with a ``lensmodel`` key (mrcal's text format)."""
    body = "\n".join(ln for ln in text.splitlines() if not ln.lstrip().startswith("#")).lstrip()
    return body.startswith("{") and ("'lensmodel'" in body or '"lensmodel"' in body)


def read_cameramodel(path: str | os.PathLike) -> tuple[Camera, Pose]:
    """Read a ``.cameramodel``: the camera and its pose ``cam_from_ref`` (mrcal's ``rt_fromref``); the
    camera in the smallest model that holds its numbers (:func:`~planecal.models.convert.smallest_model`).

    Raises
    ------
    FileFormatError
        Not a cameramodel, a lens model planecal does not have (the message lists those it
        reads), a wrong number of intrinsics.
    """
    text = read_text(path)
    where = str(path)
    try:
        d = ast.literal_eval(text.strip())
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        raise FileFormatError(f"{where}: not a mrcal .cameramodel (not a Python-literal dict)") from None
    if not isinstance(d, dict) or "lensmodel" not in d:
        raise FileFormatError(f"{where}: not a mrcal .cameramodel (no 'lensmodel')")
    for k in ("intrinsics", "imagersize"):
        if k not in d:
            raise FileFormatError(f"{where}: no '{k}'")
    if not isinstance(d["lensmodel"], str):
        raise FileFormatError(f"{where}: 'lensmodel' must be a string")
    try:
        model, form = form_by_name("mrcal", d["lensmodel"])
    except InputError as exc:
        raise FileFormatError(f"{where}: {exc.message}", hint=exc.hint) from None
    intr = numbers(list(d["intrinsics"]) if isinstance(d["intrinsics"], tuple) else d["intrinsics"],
                   f"{where}: intrinsics", len(form.params))
    size = numbers(d["imagersize"], f"{where}: imagersize", 2)
    cam = camera_from_form(model, form, intr, tuple(size), where=where)
    rt = numbers(d.get("extrinsics", [0.0] * 6), f"{where}: extrinsics", 6)
    return cam, Pose.from_rotvec(rt[:3], rt[3:])
