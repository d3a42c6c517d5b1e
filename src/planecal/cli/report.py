"""CLI commands for seeing and trusting a calibration (docs/report.md): ``report``, ``show`` and ``diff``.

    planecal report RESULT.json -o report.html [--distance D]
    planecal show RESULT.json
    planecal diff A.json[:CAMERA] B.json[:CAMERA] [-o diff.html] [--grid NXxNY]

``report`` writes one self-contained HTML page (no network access when opened; docs/report.md) of
a camera, rig or two-plane result; ``show`` prints the text summary of any planecal file;
``diff`` compares two calibrations of one camera (the best-fitting rotation between their camera
frames removed) beside the difference their uncertainties predict. A rig camera is named
``rig.json:NAME``. Commands register themselves with :func:`planecal.cli.main.command`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from .._errors import InputError, PlanecalError
from .main import add_output, add_quiet, check_outputs, cli_text, command, eprint, observations_refusals, refuse_folder

__all__ = ["describe_file", "split_camera_spec"]


def _load(path: str):
    from ..io.results import load

    return load(path)


def describe_file(path: str, obj, command: str = "report") -> InputError:
    """The refusal of a file that holds no calibration result (for ``report``, or ``diff``): what it is,
    by its content (:func:`~planecal.io.results.sniff`: another tool's camera file is named as one, not as
    planecal's intrinsics file, though both load as a :class:`~planecal.Camera`), and what the command
    takes instead."""
    from ..io.results import FOREIGN_FORMATS, sniff

    kind = type(obj).__name__
    diff = command == "diff"
    end = "there is no calibration to compare" if diff else "there is no calibration to report"
    try:
        tool = FOREIGN_FORMATS[sniff(path)][0]
    except (PlanecalError, KeyError):  # (a planecal file)
        tool = None
    if kind == "Camera" and tool is not None:
        return InputError(f"{path} is a camera file of another tool, {tool}, with one camera's parameters and no "
                          f"observations, residuals or covariance: {end}",
                          hint="report the planecal result it was exported from (planecal-camera); planecal show "
                               "prints its parameters, planecal diff compares it with another camera")
    takes = ("diff compares camera calibrations: camera results (planecal-camera), rig cameras (rig.json:CAMERA), "
             "intrinsics files or other tools' camera files" if diff else
             "give a camera result (planecal-camera), a rig result (planecal-rig) or a two-plane model "
             "(planecal-twoplane)")
    what = {
        **observations_refusals(path),
        "Camera": ("an intrinsics file (planecal-intrinsics): it has no observations, residuals or covariance",
                   "report the calibration result it was exported from (planecal-camera)"),
        "RadialCorrection": ("a radial correction (planecal-radial-correction), not a camera calibration",
                             "calibrate the camera and " + ("compare that result" if diff else "report that result")),
        "CameraRig": ("a rig file of another tool (cameras and their poses, without observations, residuals or "
                      "covariance)", "report the planecal result it was exported from (planecal-rig); planecal diff "
                      "compares its cameras (FILE:CAMERA)"),
        "ImagePoints": ("an image points file (planecal-image-points: pixels of points seen by several cameras, "
                        "what planecal measure reads), not a calibration", takes),
        "Points3D": ("a 3-D points file (planecal-points3d, what planecal measure writes), not a calibration", takes),
    }.get(kind, (f"a file of kind {kind}", takes))
    return InputError(f"{path} is {what[0]}: {end}", hint=what[1])


def _is_result(obj) -> bool:
    from ..solvers.results import CalibrationResult
    from ..solvers.rig import RigResult
    from ..solvers.twoplane import TwoPlaneCamera

    return isinstance(obj, CalibrationResult | RigResult | TwoPlaneCamera)


def _positive(text: str) -> float:
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive distance, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive distance, got {text!r}")
    return v


# ----------------------------------------------------------------------------- report
def _setup_report(p):
    p.add_argument("result", help="a calibration result: camera.json (planecal-camera), rig.json (planecal-rig) or "
                   "a two-plane model (planecal-twoplane)")
    add_output(p, what="HTML file to write (one self-contained page)")
    p.add_argument("--distance", type=_positive, default=None, metavar="D",
                   help="distance from the camera (board units, e.g. mm) of the first projection-uncertainty map "
                   "(default: the median distance of the observed boards; the second map is at infinity)")
    add_quiet(p)


@command("report", _setup_report)
def cmd_report(a) -> int:
    """Write the HTML report of a calibration: parameters, residuals, coverage, distortion, uncertainty, poses."""
    from ..report.figures import require_matplotlib
    from ..report.html import write_report

    path, name = split_camera_spec(a.result)
    refuse_folder(path, "report", "a result file (camera.json, rig.json or a two-plane model)")
    check_outputs(a.force, {"-o": a.output}, inputs=[path], examples={"-o": "report.html"})
    require_matplotlib()
    obj = _load(path)
    if not _is_result(obj):
        raise describe_file(path, obj)
    if name is not None:
        from ..solvers.rig import RigResult

        raise InputError(f"{a.result}: the report of a rig shows all its cameras, it takes no camera name"
                         if isinstance(obj, RigResult) else
                         f"{a.result}: ':{name}' names a camera of a rig, but {path} is a single-camera result",
                         hint=f"give {path}")
    write_report(obj, a.output, force=a.force, distance=a.distance, words=cli_text,  # (the words show prints)
                 title=f"{Path(a.result).name}: calibration report")
    if not a.quiet:
        print(f"-> {a.output}")
    return 0


# ----------------------------------------------------------------------------- show
def _setup_show(p):
    p.add_argument("file", metavar="FILE[:NAME]",
                   help="any file planecal reads: a camera, rig or two-plane result, an intrinsics file, a radial "
                   "correction, observations, image or 3-D points, or another tool's camera or rig file (OpenCV "
                   "YAML/XML and stereo YAML, Kalibr camchain, mrcal .cameramodel, COLMAP cameras.txt, ROS "
                   "camera_info); FILE:NAME shows one camera of a rig")


def _pose_lines(pose, std: dict | None, unit: str, base: tuple[float, float]) -> list[str]:
    """A camera's ``cam_from_ref`` (rotation vector in degrees, translation) and its baseline ``base``
    (distance, std) with the standard deviations when known (``std``: a rig result's
    ``extrinsics_std`` of the camera; None for another tool's file)."""
    import numpy as np

    from ..report.summary import format_value

    rv = np.degrees(pose.rotvec)
    s_rv, s_t = (std["rotvec_deg"], std["t"]) if std else ([None] * 3, [None] * 3)
    return ["  cam_from_ref: rotvec [deg] " + ", ".join(format_value(v, e) for v, e in zip(rv, s_rv)),
            f"                t [{unit}] " + ", ".join(format_value(v, e) for v, e in zip(pose.t, s_t)),
            f"                baseline {format_value(*base)} {unit}"]


def _show_camera_rig(rig, path: str, name: str | None = None) -> str:
    """A rig file of another tool (:class:`planecal.io.rigs.CameraRig`): every camera's parameters and
    pose (or only camera ``name``'s)."""
    import numpy as np

    from ..report.summary import parameter_lines

    unit = rig.units or "file units"
    names = [name] if name is not None else list(rig.cameras)
    lines = [] if name is not None else [
        f"rig of {len(rig.cameras)} camera(s), reference {rig.reference}, translations in "
        + (rig.units or "units the file does not record")
        + (f", RMS {rig.rms:.4f} px" if rig.rms is not None else "")]
    if rig.cam_from_ref is None:
        lines.append(f"(the file holds no camera poses: {path} has the intrinsics only)")
    for n in names:
        c = rig.camera(n)
        lines.append(f"camera {n}: model {c.model}, {c.image_size[0]} x {c.image_size[1]} px"
                     + (" (the reference)" if n == rig.reference and name is not None else ""))
        lines += parameter_lines(c, c.param_names, {})
        if rig.cam_from_ref is not None and n != rig.reference:
            pose = rig.cam_from_ref[n]
            lines += _pose_lines(pose, None, unit, (float(np.linalg.norm(pose.t)), None))
    lines.append("(another tool's file: no standard deviations, residuals or observations)")
    return "\n".join(lines)


def _show_rig_camera(rig, name: str) -> str:
    """Camera ``name`` of a planecal rig result: its parameters with their standard deviations, RMS
    and pose (``rig.json:NAME``)."""
    from ..report.summary import baseline, held_parameters, parameter_lines

    if name not in rig.cameras:
        raise InputError(f"no camera {name!r} in the rig (cameras: {', '.join(rig.cameras)})",
                         hint=f"name one of {', '.join(rig.cameras)}")
    rc = rig.cameras[name]
    c = rc.camera
    opts = rig.options if isinstance(rig.options, dict) else {}
    tied = opts.get("fix_aspect", {})
    tied = bool(tied.get(name)) if isinstance(tied, dict) else bool(tied)
    lines = [f"camera {name} of a rig of {len(rig.cameras)} cameras (reference {rig.reference}): model {c.model}, "
             f"{c.image_size[0]} x {c.image_size[1]} px, {len(rc.view_names)} views, RMS {rc.rms:.4f} px"]
    std, held = held_parameters(rig, name)  # (intrinsics held with a covariance: ± it, not "fixed")
    lines += parameter_lines(c, rc.free_names, std, tied_aspect=tied, estimated_by=held)
    if name != rig.reference:
        lines += _pose_lines(rig.cam_from_ref[name], rig.std.get(name), opts.get("units") or "board units",
                             baseline(rig, name))
    lines += [f"WARNING: {w}" for w in rig.warnings if w.startswith(f"camera {name!r}: ")]
    return cli_text("\n".join(lines))


def _show_points(obj) -> str:
    """Image points (``planecal-image-points``) or 3-D points (``planecal-points3d``)."""
    import numpy as np

    from ..io.points import ImagePoints

    if isinstance(obj, ImagePoints):
        n = len(obj.points[0]) if obj.points else 0
        seen = ", ".join(str(int(np.isfinite(np.asarray(p, dtype=float)).all(axis=-1).sum())) for p in obj.points)
        return (f"image points: {n} point(s) in {len(obj.points)} cameras (seen: {seen})"
                + (", with ids" if obj.ids is not None else ""))
    m = obj.measurement
    valid = int(np.asarray(m.valid).sum())
    return (f"3-D points: {valid} of {len(m.points)} measured, in {obj.units or 'units the file does not record'}, "
            f"from {', '.join(obj.cameras)}")


def _show_twoplane(cam, path: str) -> str:
    from .twoplane import format_twoplane

    if cam.observations is not None and len(cam.observations.views) == 2:
        from ..solvers.twoplane import saved_result

        return format_twoplane(saved_result(cam), None)  # (the file's model, as the report shows it: no re-fit)
    from ..report.twoplane import twoplane_diagnostics

    diag = twoplane_diagnostics(cam, trials=0)
    lines = [f"{k}: {v}" for k, v in diag.facts]
    lines.append("(the file holds no observations of its calibration planes: no residuals to show)")
    return "\n".join(lines)


def _show_camera_file(cam, path: str) -> str:
    """A file of one camera: its parameters, and what else it holds: a planecal intrinsics file's standard
    deviations, RMS and warnings (of the calibration it was exported from), a mrcal model's pose."""
    import numpy as np

    from ..io.results import read_intrinsics, sniff
    from ..report.summary import parameter_lines

    kind = sniff(path)
    head = f"intrinsics: model {cam.model}, image {cam.image_size[0]} x {cam.image_size[1]} px"
    if kind == "planecal":
        f = read_intrinsics(path)
        # (a std of 0 is a parameter the calibration held fixed; one the file does not give, a bare value)
        free = [n for n in cam.param_names if f.std.get(n, None) != 0.0]
        lines = [head + (f", RMS {f.rms:.4f} px" if f.rms is not None else "")
                 + (" (of the calibration it was exported from)" if f.rms is not None or f.std else ""),
                 *parameter_lines(cam, free, f.std)]
        if not f.std:
            lines.append("(the file holds no standard deviations)")
        lines += [f"WARNING: {w}" for w in f.warnings]
        return cli_text("\n".join(lines))
    lines = [head, *parameter_lines(cam, cam.param_names, {})]
    if kind == "mrcal":
        from ..io.mrcal import read_cameramodel

        pose = read_cameramodel(path)[1]
        if not (np.allclose(pose.R, np.eye(3), rtol=0, atol=0) and not np.any(pose.t)):
            lines.append("extrinsics (mrcal rt_fromref; t in the file's length unit, which its fields do not "
                         "name):")
            lines += _pose_lines(pose, None, "file units", (float(np.linalg.norm(pose.t)), None))
    return "\n".join(lines)


def _show_rectification(rect) -> str:
    """A stereo rectification file (``rectification.yml`` of ``planecal rectify``)."""
    unit = rect.units or "units the file does not record"
    f, cx, cy = rect.P1[0, 0], rect.P1[0, 2], rect.P1[1, 2]
    return "\n".join([
        f"stereo rectification (planecal rectify) of cameras {rect.names[0]} and {rect.names[1]}: rectified images "
        f"{rect.size[0]} x {rect.size[1]} px, epipolar lines are image {'columns' if rect.vertical else 'rows'}",
        f"  rectified camera: f {f:.6g} px, principal point {cx:.6g}, {cy:.6g} (camera 1) / "
        f"{rect.P2[0, 2]:.6g}, {rect.P2[1, 2]:.6g} (camera 2)",
        f"  baseline {rect.baseline:.6g} {rect.units or ''}".rstrip() + ("" if rect.units else f" ({unit})"),
        "  R1 R2 P1 P2 Q as cv2.stereoRectify gives them (Q for cv2.reprojectImageTo3D; the rectified cameras are "
        "the rectify_CAMERA.yml files beside it)"])


def _show_observations(obj) -> str:
    from ..observations import RigObservations
    from ..report.summary import skipped_lines

    if isinstance(obj, RigObservations):
        lines = [f"rig observations: {len(obj.cameras)} cameras, {len(obj.frames)} frames"]
        for n, o in obj.cameras.items():
            lines.append(f"  {n}: {o.image_size[0]} x {o.image_size[1]} px, {len(o)} views, {o.n_points} points")
            lines += [f"    {s}" for s in skipped_lines(o)]
        return "\n".join(lines)
    w, h = obj.image_size
    extra = f", target {obj.target}" if obj.target else ""
    return "\n".join([f"observations: {w} x {h} px, {len(obj)} views, {obj.n_points} points{extra}",
                      *skipped_lines(obj)])


@command("show", _setup_show)
def cmd_show(a) -> int:
    """Print the text summary of a saved planecal file (result, intrinsics, correction or observations)."""
    from ..io.points import ImagePoints, Points3D
    from ..io.readers import camera_of, split_spec
    from ..io.results import read_rectification, sniff
    from ..io.rigs import CameraRig
    from ..models.camera import Camera
    from ..observations import Observations, RigObservations
    from ..report.summary import format_calibration, format_rig
    from ..solvers.radial_invariants import RadialCorrection
    from ..solvers.results import CalibrationResult
    from ..solvers.rig import RigResult
    from ..solvers.twoplane import TwoPlaneCamera

    path, name = split_spec(a.file)
    refuse_folder(path, "show", "a planecal file (a result, intrinsics, a radial correction or observations)")
    if name is None and os.path.isfile(path) and sniff(path) == "opencv":
        rect = read_rectification(path)  # (planecal rectify's rectification.yml, which load refuses: no camera)
        if rect is not None:
            print(_show_rectification(rect))
            return 0
    obj = _load(str(path))
    if name is not None:  # FILE:NAME, one camera of a rig (the form every command takes)
        if isinstance(obj, RigResult):
            text = _show_rig_camera(obj, name)
        elif isinstance(obj, CameraRig):
            obj.camera(name)  # (no such camera: the rig's cameras named)
            text = _show_camera_rig(obj, str(path), name)
        elif isinstance(obj, RigObservations):
            if name not in obj.cameras:
                raise InputError(f"no camera {name!r} in {path} (cameras: {', '.join(obj.cameras)})",
                                 hint=f"name one of {', '.join(obj.cameras)}")
            text = f"camera {name}: " + _show_observations(obj.cameras[name])
        elif isinstance(obj, CalibrationResult | Camera):
            camera_of(obj, name, str(path))  # its refusal: the file holds one camera, drop ':NAME'
        else:
            raise InputError(f"{a.file}: ':{name}' picks a camera of a rig, but {path} holds no rig",
                             hint=f"give {path} alone")
        print(text)
        return 0
    if isinstance(obj, CalibrationResult):
        text = cli_text(format_calibration(obj))
    elif isinstance(obj, RigResult):
        text = cli_text(format_rig(obj))
    elif isinstance(obj, TwoPlaneCamera):
        text = _show_twoplane(obj, a.file)
    elif isinstance(obj, Camera):
        text = _show_camera_file(obj, str(path))
    elif isinstance(obj, RadialCorrection):
        from .twoplane import format_radial

        text = format_radial(obj)
    elif isinstance(obj, Observations | RigObservations):
        text = _show_observations(obj)
    elif isinstance(obj, CameraRig):
        text = _show_camera_rig(obj, str(path))
    elif isinstance(obj, ImagePoints | Points3D):
        text = _show_points(obj)
    else:  # a format planecal.load knows but show does not summarise (none today): say so, without a class name
        raise InputError(f"{path}: show has no summary of this kind of file",
                         hint="show takes results, intrinsics, corrections, observations, points and rig files")
    print(text)
    return 0


# ----------------------------------------------------------------------------- diff
def split_camera_spec(spec: str) -> tuple[str, str | None]:
    """``rig.json:NAME`` -> (``rig.json``, ``NAME``); a path that exists as given has no camera name."""
    if os.path.exists(spec) or ":" not in spec:
        return spec, None
    path, name = spec.rsplit(":", 1)
    if not name:
        raise InputError(f"{spec!r}: empty camera name after ':'", hint="write rig.json:NAME")
    return path, name


def _grid(text: str) -> tuple[int, int]:
    import argparse

    try:
        nx, ny = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must look like 40x30, got {text!r}") from None
    if not (2 <= nx <= 400 and 2 <= ny <= 400):
        raise argparse.ArgumentTypeError(f"each grid count must be 2 to 400, got {text!r}")
    return nx, ny


def _setup_diff(p):
    p.add_argument("a", help="first calibration: camera.json, an intrinsics file, or rig.json:CAMERA")
    p.add_argument("b", help="second calibration of the same camera (same forms)")
    p.add_argument("-o", "--output", default=None, metavar="FILE",
                   help="also write the maps as a self-contained HTML page; written atomically")
    p.add_argument("--force", action="store_true", help="overwrite the output file if it exists")
    p.add_argument("--grid", type=_grid, default=(40, 30), metavar="NXxNY",
                   help="grid of pixels the difference is evaluated and fitted on (default %(default)s)")


def _calibration(spec: str):
    from ..io.rigs import CameraRig
    from ..models.camera import Camera

    path, name = split_camera_spec(spec)
    obj = _load(path)
    if isinstance(obj, CameraRig):  # another tool's rig file (OpenCV stereo, Kalibr camchain): its camera NAME
        from ..io.readers import load_camera

        return path, None, load_camera(spec)  # (its errors name the rig's cameras)
    if not (_is_result(obj) or isinstance(obj, Camera)) or type(obj).__name__ == "TwoPlaneCamera":
        kind = type(obj).__name__
        if kind == "TwoPlaneCamera":
            raise InputError(f"{path} is a two-plane model: it has no camera frame to compare",
                             hint="diff compares central cameras (planecal-camera, rig cameras, intrinsics files)")
        raise describe_file(path, obj, "diff")
    return path, name, obj


@command("diff", _setup_diff)
def cmd_diff(a) -> int:
    """Compare two calibrations of one camera: projection difference (best-fitting rotation removed) and
    the difference their uncertainties predict."""
    from ..report.diff import projection_diff
    from ..report.html import diff_rows, render_diff_page

    for spec in (a.a, a.b):
        refuse_folder(split_camera_spec(spec)[0], "diff", "calibration files (camera.json, rig.json:CAMERA or an "
                      "intrinsics file)")
    check_outputs(a.force, {"-o": a.output}, inputs=[split_camera_spec(a.a)[0], split_camera_spec(a.b)[0]],
                  examples={"-o": "diff.html"})
    if a.output:
        from ..report.figures import require_matplotlib

        require_matplotlib()
    _, cam_a, obj_a = _calibration(a.a)
    _, cam_b, obj_b = _calibration(a.b)
    d = projection_diff(obj_a, obj_b, camera_a=cam_a, camera_b=cam_b, grid=a.grid)
    pred = d.predicted is not None
    header = f"{'':46}{'difference':>12}" + (f"{'predicted':>12}" if pred else "")
    print(f"projection difference B - A (pixels): A = {a.a}, B = {a.b}")
    print(header)
    for row in diff_rows(d):
        print(f"{row[0]:46}" + "".join(f"{x:>12}" for x in row[1:]))
    for n in d.notes:
        eprint(f"note: {n}")
    if a.output:
        from .._util import atomic_write_text

        atomic_write_text(a.output, render_diff_page(d, a.a, a.b), force=a.force)
        print(f"-> {a.output}")
    return 0
