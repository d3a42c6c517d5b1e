"""The one rule by which every exporter puts a camera into another tool's model.

An exporter asks :func:`export_form` for the camera in the tool's model. The registry answers
(:func:`planecal.models.to_foreign`): the exact form when the tool has one, else a re-fit over
the image without the parameters the tool cannot hold (the skew: OpenCV's ``projectPoints``,
``undistortPoints`` and ``initUndistortRectifyMap`` ignore ``K[0, 1]``, and Kalibr, COLMAP, mrcal
and ROS have none; a correction model's terms). The rule (docs/file_formats.md, "Parameters a
format cannot hold"):

* an exact form is written as it is;
* a re-fit whose RMS over the image is at most ``max_refit_rms`` (0.01 px by default) is
  written, and a line in ``notes`` says so with the RMS and maximum (the CLI prints it);
* a worse re-fit is refused with an :class:`~planecal.InputError` naming the parameters the
  format cannot hold, the RMS, and the fix (calibrate without them, or accept the fit with a
  larger ``max_refit_rms``).

Nothing is written with a parameter that the reading tool would silently ignore.
"""

from __future__ import annotations

import math

import numpy as np

from .._errors import FileFormatError, InputError
from ..models.base import ForeignModel, exact_form, get_model
from ..models.camera import Camera
from ..models.convert import ForeignForm, express_in, smallest_model, to_foreign
from .export_formats import formats_holding, share_beyond_90, through_pinhole

__all__ = ["MAX_REFIT_RMS", "export_form", "export_forms", "refit_note", "check_max_refit_rms", "camera_from_form",
           "pose_from_file", "read_text", "read_yaml", "numbers", "output_folder"]

#: Largest re-fit RMS (pixels, over the image) an export accepts without being asked to.
MAX_REFIT_RMS = 0.01


def check_max_refit_rms(value) -> float:
    """``max_refit_rms`` as a non-negative finite float, else :class:`InputError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"max_refit_rms must be a number of pixels, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v) or v < 0:
        raise InputError(f"max_refit_rms must be a non-negative finite number of pixels, got {value!r}")
    return v


def refit_note(camera: Camera, form: ForeignForm) -> str:
    """One line saying that ``camera`` was re-fitted for an export, and how well."""
    return (f"model {camera.model} re-fitted as {form.tool} {form.name}{_dropped(camera, form)} "
            f"(fit RMS {form.fit_rms:.3g} px, max {form.fit_max:.3g} px over the image)")


def _unheld(camera: Camera, form: ForeignForm) -> list[str]:
    """The camera's non-zero parameters that the form's model has but the form drops (``skew``, Kalibr's ``k3``).

    A correction model's terms are not listed: they are converted by the re-fit, not dropped.
    """
    model_names = set(form.camera.param_names)
    return [f"{n} {v:.4g}" for n, v in zip(camera.param_names, camera.params)
            if v != 0.0 and n in model_names and n not in form.param_names]


def _dropped(camera: Camera, form: ForeignForm) -> str:
    lost = _unheld(camera, form)
    return f" without {', '.join(lost)}" if lost else ""


def export_form(
    camera: Camera,
    tool: str,
    *,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
    who: str = "",
) -> ForeignForm:
    """``camera`` in ``tool``'s model under the export rule of this module.

    Parameters
    ----------
    camera
        The camera to export.
    tool
        ``"opencv"``, ``"opencv-fisheye"``, ``"kalibr"``, ``"colmap"``, ``"mrcal"``, ``"ros"``
        (:attr:`planecal.models.ForeignModel.tool`).
    notes
        Receives a line for a re-fit (prefixed with ``who``).
    max_refit_rms
        Largest accepted re-fit RMS in pixels.
    who
        Names the camera in messages (e.g. ``"camera right"``); empty for a single camera.

    Raises
    ------
    InputError
        The tool has no model of the camera's family, or the re-fit is worse than ``max_refit_rms``.
    """
    limit = check_max_refit_rms(max_refit_rms)
    prefix = f"{who}: " if who else ""
    form = _convert(camera, tool, prefix, rig=False, max_refit_rms=limit)
    if form.exact:
        return form
    if form.fit_rms > limit:
        message, fix = _refusal(camera, form, tool, limit, prefix)
        raise InputError(message, hint=f"{fix}, or accept the re-fit with max_refit_rms={_ceil(form.fit_rms)}")
    if notes is not None:
        notes.append(prefix + refit_note(camera, form))
    return form


def export_forms(
    cameras: dict[str, Camera],
    tool: str,
    *,
    notes: list[str] | None = None,
    max_refit_rms: float = MAX_REFIT_RMS,
) -> dict[str, ForeignForm]:
    """:func:`export_form` of every camera of a file of several (a rig export), checked together.

    Every camera is converted before any is refused, so that one refusal names every camera whose
    re-fit is worse than ``max_refit_rms`` and its hint a ``max_refit_rms`` that covers them all
    (the hint of the first camera alone was not enough for the second). ``notes`` receives a line
    per re-fitted camera (``camera NAME: ...``) only when none is refused.

    Raises
    ------
    InputError
        As :func:`export_form`, for all refused cameras in one message.
    """
    limit = check_max_refit_rms(max_refit_rms)
    many = len(cameras) > 1
    forms = {n: _convert(cam, tool, f"camera {n}: " if many else "", rig=many, max_refit_rms=limit,
                         hint_cameras=list(cameras.values())) for n, cam in cameras.items()}
    bad = [n for n, f in forms.items() if not f.exact and f.fit_rms > limit]
    if bad:
        parts = [_refusal(cameras[n], forms[n], tool, limit, f"camera {n}: " if many else "") for n in bad]
        fixes = list(dict.fromkeys(fix for _, fix in parts))
        worst = max(forms[n].fit_rms for n in bad)
        accept = "the re-fit" if len(bad) == 1 else f"the re-fits of cameras {', '.join(bad)}"
        raise InputError("; ".join(m for m, _ in parts),
                         hint=f"{'; '.join(fixes)}, or accept {accept} with max_refit_rms={_ceil(worst)}")
    if notes is not None:
        for n, f in forms.items():
            if not f.exact:
                notes.append((f"camera {n}: " if many else "") + refit_note(cameras[n], f))
    return forms


def holding_hint(camera: Camera | list[Camera], *, rig: bool, exclude: tuple[str, ...] = (),
                 max_refit_rms: float = MAX_REFIT_RMS) -> str:
    """``export it with format kalibr (ds-none), or format colmap (re-fitted)``: the formats that hold
    ``camera``, or every camera of a rig export (a list;
    :func:`~planecal.io.export_formats.formats_holding`, re-fitted within ``max_refit_rms``), else
    planecal's own JSON."""
    held = formats_holding(camera, rig=rig, exclude=exclude, max_refit_rms=max_refit_rms)
    if not held:
        text = "export it with format json (planecal's own file holds every model)"
        if any(share_beyond_90(c) > 0.0 for c in (camera if isinstance(camera, list) else [camera])):
            text += ("; or calibrate with model=\"ds\", model=\"eucm\" or model=\"omni\", which Kalibr holds "
                     "beyond 90 degrees (kalibr ds-none, eucm-none, omni-radtan)")
        return text
    return "export it with " + ", or ".join(f"format {f} ({name or 're-fitted'})" for f, name in held.items())


def _convert(camera: Camera, tool: str, prefix: str, *, rig: bool, max_refit_rms: float,
             hint_cameras: list[Camera] | None = None) -> ForeignForm:
    """:func:`~planecal.models.to_foreign` of ``camera``, refused where ``tool`` cannot hold it: no
    model of its family, or an image reaching 90 degrees or more from the axis in a model that
    projects through the pinhole coordinates (docs/file_formats.md, "Rays at 90 degrees or more").
    The refusal's hint names the formats that hold ``hint_cameras`` (every camera of a rig export;
    default ``camera``) at ``max_refit_rms``."""
    def hint() -> str:  # (only for a refusal: it re-fits the cameras into every format)
        return holding_hint(hint_cameras or camera, rig=rig, max_refit_rms=max_refit_rms)

    try:  # (refused when the tool has no model of its family: has_foreign_form's rule, without its re-fit twice)
        form = to_foreign(camera, tool)
    except InputError as exc:  # (its message says why: "no model for a wide camera like this 'omni' camera (...)")
        raise InputError(prefix + exc.message, hint=hint()) from None
    if through_pinhole(tool, form.name):
        share = share_beyond_90(form.camera)
        if share > 0.0:
            raise InputError(
                f"{prefix}{tool} cannot hold this {camera.model} camera: {100 * share:.3g} % of its image sees 90 "
                f"degrees or more from the optical axis, and {tool}'s model {form.name} projects through x/z, y/z "
                "(theta = atan r), so it would read those pixels as other rays",
                hint=hint())
    return form


def _refusal(camera: Camera, form: ForeignForm, tool: str, limit: float, prefix: str) -> tuple[str, str]:
    """The message of a re-fit worse than ``limit`` and its fix (without the max_refit_rms one).

    The fix is the calibration whose export is exact: without the skew (``skew=False``) and with
    the terms the form holds (``distortion=...``) when the camera's own model, with the values the
    form cannot hold at zero, has an exact form (a skewed ``opencv5`` in COLMAP's ``FULL_OPENCV``,
    which is planecal's ``opencv8``: ``skew=False`` alone; an ``opencv8`` in Kalibr's
    ``pinhole-radtan``: ``distortion=k1,k2,p1,p2``); else the model of the form (``model="kb4"``
    for ROS's ``equidistant`` of an omni camera), with ``skew=False`` where the camera has a skew.
    """
    lost = _unheld(camera, form)
    what = f" (it cannot hold {', '.join(lost)})" if lost else ""
    m = camera.lens
    unheld = [i for i, (n, v) in enumerate(zip(camera.param_names, camera.params))
              if v != 0.0 and n not in form.param_names and n not in ("fx", "fy", "cx", "cy")]
    skew = any(camera.param_names[i] == "skew" for i in unheld)
    drop = any(camera.param_names[i] != "skew" for i in unheld)  # terms the form cannot hold
    held = [n for n in m.distortion_names if n in form.param_names]  # the camera's terms the form holds
    zeroed = camera.params.copy()
    zeroed[unheld] = 0.0
    # the camera's own model without what the form cannot hold is exact (terms dropped by distortion=)
    own = exact_form(camera.model, zeroed, tool) is not None and (not drop or (m.by_terms and bool(held)))
    fixes = ["skew=False (the skew fixed at 0)"] if skew else []
    target = getattr(form.camera, "model", camera.model)
    if own or target == camera.model:
        if drop or not unheld:
            terms = held if own else [n for n in form.param_names if n not in ("fx", "fy", "cx", "cy")]
            fixes.append(f"distortion={','.join(terms) or 'none'} (the terms {tool} {form.name} holds)")
    else:  # another model than the camera's: its terms alone do not select it
        family = get_model(target).family
        fit = ("" if family == m.family else
               f", a {family} model: it fits this {m.family} lens about as the re-fit does")
        fixes.append(f'model="{target}" ({tool} {form.name} is planecal\'s {target}{fit})')
    fix = f"calibrate with {' and '.join(fixes)} so that the export is exact"
    exact = [f"{fmt} ({name})" for fmt, name in formats_holding(camera).items() if name is not None]
    if exact:
        fix += f"; or export to a format that holds this {camera.model} camera exactly: {', '.join(exact)}"
    return (f"{prefix}{tool} has no exact form of this {camera.model} camera{what}: the re-fit as {form.name} is "
            f"off by {form.fit_rms:.3g} px RMS ({form.fit_max:.3g} px max) over the image, more than {limit:g} px"), fix


def _ceil(x: float) -> str:
    """A round number just above ``x`` (for a hint)."""
    e = 10.0 ** math.floor(math.log10(x)) if x > 0 else 0.01
    return f"{math.ceil(x / e * 1.0001) * e:.2g}"


def camera_from_form(
    model: str,
    form: ForeignModel,
    values,
    image_size,
    *,
    skew: float = 0.0,
    where: str = "file",
    prefer: str | None = None,
) -> Camera:
    """The planecal camera of another tool's model and values (the importers' common step): in the
    model ``prefer`` where it is the same camera, else in the smallest model that holds the values
    (:func:`~planecal.models.convert.smallest_model`: a pinhole written as ROS's ``plumb_bob`` with
    zeros reads back as ``pinhole``, an ``opencv5`` with ``k3`` written as COLMAP's ``FULL_OPENCV``
    as ``opencv5``). Every importer reads its cameras through this, so every format's round trip
    gives one answer (docs/file_formats.md, "Which model is read back").

    Parameters
    ----------
    model, form
        The planecal model and the form (:func:`planecal.models.base.form_by_name`).
    values
        The tool's parameters, in the order of ``form.params``; missing trailing values are 0.
    image_size
        ``(width, height)`` in pixels.
    skew
        ``K[0, 1]`` where the format stores one (OpenCV's K).
    where
        Names the file (and entry) in messages.
    prefer
        A planecal model the file says it was written from (e.g. OpenCV's ``planecal_model``):
        used when the camera is exactly expressible in it (a ``pinhole`` camera written with
        five zero coefficients reads back as ``pinhole``).

    Raises
    ------
    FileFormatError
        Too many values, or values that make no valid camera (the message names ``where``).
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size > len(form.params):
        raise FileFormatError(f"{where}: {v.size} parameters for the model {form.name}, which has {len(form.params)}")
    m = get_model(model)
    p = np.zeros(m.n_params)
    for n, x in zip(form.params, v):
        p[m.index(n)] = x
    p[m.index("skew")] = skew
    try:
        cam = Camera(model, p, tuple(image_size))
    except InputError as exc:
        raise FileFormatError(f"{where}: {exc.message}", hint=exc.hint) from None
    if prefer is not None:
        try:
            return express_in(cam, prefer)
        except InputError:
            pass  # the file's values are not exactly that model: the smallest that holds them
    return smallest_model(cam)


def pose_from_file(R, t, where: str):
    """A :class:`~planecal.geometry.Pose` from a file's rotation and translation, checked.

    ``R`` must be a rotation to :data:`~planecal.geometry.pose.ROTATION_TOL` (text files round), as
    every pose; it is re-orthonormalised.
    """
    from ..geometry.pose import ROTATION_TOL, Pose
    from ..geometry.rotation import nearest_rotation

    try:
        R = np.asarray(R, dtype=np.float64)
        t = np.asarray(t, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise FileFormatError(f"{where}: the rotation and translation must be numbers") from None
    if R.shape != (3, 3) or t.shape != (3,):
        raise FileFormatError(f"{where}: expected a 3x3 rotation and a 3-vector translation, "
                              f"got shapes {R.shape} and {t.shape}")
    if not (np.isfinite(R).all() and np.isfinite(t).all()):
        raise FileFormatError(f"{where}: the pose has a non-finite entry")
    if np.abs(R.T @ R - np.eye(3)).max() > ROTATION_TOL or np.linalg.det(R) < 0:
        raise FileFormatError(f"{where}: the matrix is not a rotation (R^T R is not the identity to {ROTATION_TOL:g})")
    return Pose(nearest_rotation(R), t)


def read_text(path, what: str = "file") -> str:
    """The UTF-8 text of ``path``; a missing or unreadable file is a :class:`FileFormatError`."""
    from .._util import check_input_file

    p = check_input_file(path)
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"{p}: cannot be read as UTF-8 text ({exc})") from None


def read_yaml(path) -> dict:
    """A YAML mapping (Kalibr's camchain, ROS's camera_info) by PyYAML's safe loader, errors as one line."""
    import yaml

    text = read_text(path)
    try:
        d = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise FileFormatError(f"{path}: not valid YAML{where}") from None
    if not isinstance(d, dict):
        raise FileFormatError(f"{path}: expected a YAML mapping at the top level")
    return d


def numbers(value, where: str, count: int | None = None) -> np.ndarray:
    """``value`` as a flat float array of finite numbers (of ``count`` entries if given), else FileFormatError."""
    if isinstance(value, bool) or not isinstance(value, list | tuple | int | float):
        raise FileFormatError(f"{where}: expected numbers, got {value!r}"[:200])
    vals = value if isinstance(value, list | tuple) else [value]
    if any(isinstance(v, bool) or not isinstance(v, int | float) for v in vals):
        raise FileFormatError(f"{where}: expected numbers, got {value!r}"[:200])
    a = np.asarray(vals, dtype=np.float64)
    if not np.isfinite(a).all():
        raise FileFormatError(f"{where}: non-finite number in {value!r}"[:200])
    if count is not None and a.size != count:
        raise FileFormatError(f"{where}: expected {count} numbers, got {a.size}")
    return a


def output_folder(path) -> None:
    """Create the output folder ``path`` if it does not exist (its parent must); else :class:`OutputError`."""
    import os
    from pathlib import Path

    from .._errors import OutputError

    p = Path(path)
    if p.is_dir():
        return
    if os.path.lexists(p):
        raise OutputError(f"output {p} is not a folder", hint="name a folder (it is created if missing)")
    if not p.parent.is_dir():
        raise OutputError(f"output folder {p.parent} does not exist", hint="create it first, or name another folder")
    try:
        p.mkdir()
    except OSError as exc:
        raise OutputError(f"cannot create the output folder {p} ({exc.strerror or exc})") from None
