"""Kalibr's camchain YAML, read and written.

A camchain holds ``cam0``, ``cam1``, ... each with ``camera_model`` and ``distortion_model``
(together Kalibr's model name, e.g. ``pinhole`` + ``radtan``, which the registry maps to a
planecal model: :func:`planecal.models.base.form_by_name` with ``"pinhole-radtan"``),
``intrinsics`` (the projection parameters, ending with ``fu fv pu pv``), ``distortion_coeffs``,
``resolution`` ``[width, height]``, ``rostopic`` and, for ``cam_n`` (n >= 1), ``T_cn_cnm1``: the
4x4 transform from camera n-1 to camera n (``X_n = T X_n-1``), translation in **metres**.
Kalibr's pixel convention is planecal's (the centre of the top-left pixel is (0, 0)).

The ``distortion_model`` names are those Kalibr's camchain reader takes
(``kalibr_common/ConfigReader.py``, ``CameraParameters.checkDistortion``: ``radtan``,
``equidistant``, ``fov``, ``none``); ``equi`` is only the short name of Kalibr's command-line
``--models pinhole-equi``, and files planecal wrote before it wrote ``equidistant`` say ``equi``:
both are read. ``pinhole`` + ``none`` and ``omni`` + ``none`` are read as the pinhole and the omni
camera without distortion (exactly).
docs/file_formats.md, "Kalibr camchain".
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from .._errors import FileFormatError, InputError
from .._util import atomic_write_text
from ..geometry.pose import Pose
from ..models.base import foreign_models, form_by_name
from .forms import MAX_REFIT_RMS, camera_from_form, export_forms, numbers, pose_from_file, read_yaml
from .rigs import CameraRig, as_camera_rig

__all__ = ["write_kalibr", "read_kalibr", "TO_METRES", "metres_per_unit", "KALIBR_ALIASES"]

#: Kalibr model names (``camera_model-distortion_model``) read as a registered name: the short
#: ``equi`` (Kalibr's ``--models`` spelling, and what planecal wrote before) and the models without
#: distortion, which are the registered ones with zero coefficients
KALIBR_ALIASES = {"pinhole-equi": "pinhole-equidistant", "pinhole-none": "pinhole-radtan",
                  "omni-none": "omni-radtan"}

#: metres per board unit (the units planecal's targets take)
TO_METRES = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "in": 0.0254}


def metres_per_unit(unit: str | None, fmt: str) -> float:
    """Metres per ``unit`` for a format that needs metres, or an :class:`InputError` asking for it."""
    if unit is None:
        raise InputError(
            f"{fmt} needs translations in metres, but the rig result does not record the unit of the board "
            "(its target size was given without a unit)",
            hint="pass units='mm' (or cm, m, in: the unit of the target size), or calibrate with a target size "
            "that has a unit (e.g. chessboard:9x6:30mm)",
        )
    if unit not in TO_METRES:
        raise InputError(
            f"{fmt} needs translations in metres, but the board unit {unit!r} is not one of {', '.join(TO_METRES)}",
            hint="pass units= with the unit of the target size",
        )
    return TO_METRES[unit]


def _fmt(v) -> str:
    return "[" + ", ".join(f"{float(x):.17g}" for x in v) + "]"


def write_kalibr(
    path,
    rig,
    *,
    units: str | None = None,
    force: bool = False,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
) -> Path:
    """Kalibr camchain YAML of all cameras of ``rig``, reference first.

    ``rig``: a rig result, a :class:`~planecal.io.CameraRig`, or a :class:`~planecal.Camera`
    (a one-camera camchain). Each camera is written in its exact Kalibr model, or re-fitted
    under the rule of :mod:`planecal.io.forms` (a comment in the file and a line in ``notes``),
    or refused. ``units`` is the board unit when the rig does not record it (translations are
    converted to metres).
    """
    from ..models.camera import Camera

    if isinstance(rig, Camera):
        rig = CameraRig({"cam0": rig}, {"cam0": Pose.identity()}, "cam0", "m", "camera")
    rig = as_camera_rig(rig)
    names = rig.camera_names
    scale = metres_per_unit(units or rig.units, "Kalibr") if len(names) > 1 else 1.0
    unit = units or rig.units
    head = f"board unit {unit} converted to metres" if len(names) > 1 else "one camera"
    lines = [f"# planecal export (Kalibr camchain); {head}"]
    prev: Pose | None = None
    forms = export_forms({n: rig.camera(n) for n in names}, "kalibr", notes=notes, max_refit_rms=max_refit_rms)
    for i, n in enumerate(names):
        cam = rig.camera(n)
        form = forms[n]
        camera_model, distortion_model = form.name.split("-", 1)
        k = form.n_intrinsics
        lines.append(f"cam{i}:")
        if not form.exact:
            lines.append(f"  # re-fitted from model {cam.model} as {form.name}: {form.fit_rms:.3g} px RMS")
        lines.append(f"  camera_model: {camera_model}")
        lines.append(f"  intrinsics: {_fmt(form.values[:k])}")
        lines.append(f"  distortion_model: {distortion_model}")
        lines.append(f"  distortion_coeffs: {_fmt(form.values[k:])}")
        lines.append(f"  resolution: [{cam.image_size[0]}, {cam.image_size[1]}]")
        lines.append(f"  rostopic: /{n}/image_raw")
        if rig.cam_from_ref is not None:
            cur = rig.pose(n)
            if prev is not None:
                T = (cur @ prev.inverse()).matrix()
                T[:3, 3] *= scale
                lines.append("  T_cn_cnm1:")
                for row in T:
                    lines.append(f"  - {_fmt(row)}")
            prev = cur
    return atomic_write_text(path, "\n".join(lines) + "\n", force=force)


def read_kalibr(path: str | os.PathLike) -> CameraRig:
    """Read a Kalibr camchain: a :class:`~planecal.io.CameraRig` named ``cam0``, ``cam1``, ... in metres
    (:func:`planecal.load` gives the :class:`~planecal.Camera` of a camchain of one camera).

    The cameras' poses chain ``T_cn_cnm1`` from ``cam0`` (the rig frame); without them (a
    camchain of one camera, or of intrinsics only) the poses are None. Other keys (``T_cam_imu``,
    ``cam_overlaps``, ``timeshift_cam_imu``) are not read. Each camera is in the smallest model that
    holds its numbers (:func:`~planecal.models.convert.smallest_model`: ``pinhole-radtan`` zeros, and
    ``pinhole-none``, are a pinhole).

    Raises
    ------
    FileFormatError
        Not a camchain, a model planecal does not have (the message lists those it reads), a
        wrong number of values, a ``T_cn_cnm1`` that is not a rigid transform.
    """
    d = read_yaml(path)
    keys = sorted((k for k in d if isinstance(k, str) and re.fullmatch(r"cam\d+", k)), key=lambda k: int(k[3:]))
    if not keys:
        raise FileFormatError(f"{path}: no cam0, cam1, ... entries: not a Kalibr camchain")
    if keys != [f"cam{i}" for i in range(len(keys))]:
        raise FileFormatError(f"{path}: the cameras must be cam0, cam1, ... without gaps, got {', '.join(keys)}")
    cams: dict = {}
    poses: dict = {}
    for i, k in enumerate(keys):
        e = d[k]
        where = f"{path}: {k}"
        if not isinstance(e, dict):
            raise FileFormatError(f"{where}: expected a mapping")
        for field in ("camera_model", "intrinsics", "distortion_model", "resolution"):
            if field not in e:
                raise FileFormatError(f"{where}: no {field}")
        name = f"{e['camera_model']}-{e['distortion_model']}"
        try:
            model, form = form_by_name("kalibr", KALIBR_ALIASES.get(name, name))
        except InputError as exc:
            known = sorted({f.name for _, f in foreign_models("kalibr")} | set(KALIBR_ALIASES))
            raise FileFormatError(f"{where}: {exc.message}",
                                  hint=f"planecal reads these kalibr models: {', '.join(known)}") from None
        n = form.n_intrinsics  # the registry declares the intrinsics / distortion split
        intr = numbers(e["intrinsics"], f"{where}: intrinsics", n)
        n_dist = 0 if name.endswith("-none") and name in KALIBR_ALIASES else len(form.params) - n
        dist = numbers(e.get("distortion_coeffs", []), f"{where}: distortion_coeffs", n_dist)
        size = numbers(e["resolution"], f"{where}: resolution", 2)
        cams[k] = camera_from_form(model, form, np.r_[intr, dist], tuple(size), where=where)
        if i:
            T = e.get("T_cn_cnm1")
            if T is None:
                poses = None
            elif poses is not None:
                M = np.asarray([numbers(row, f"{where}: T_cn_cnm1", 4) for row in T]) if isinstance(T, list) else None
                if M is None or M.shape != (4, 4) or np.abs(M[3] - [0, 0, 0, 1]).max() > 1e-9:
                    raise FileFormatError(f"{where}: T_cn_cnm1 must be a 4x4 rigid transform")
                poses[k] = pose_from_file(M[:3, :3], M[:3, 3], f"{where}: T_cn_cnm1") @ poses[keys[i - 1]]
        else:
            poses[k] = Pose.identity()
    if poses is not None and len(poses) < len(keys):
        poses = None
    return CameraRig(cams, poses if len(keys) > 1 else {keys[0]: Pose.identity()}, keys[0], "m", str(path))
