"""CLI commands of the Wei & Ma 1994 methods: the two-plane model, the explicit radial correction, 3-D measurement.

    planecal calibrate-twoplane observations.json [--order 2] [--no-perspectivity] [--planes A,B]
                                [--parallel | --ordinary] [--margin PX] [--camera NAME] -o model.json
    planecal correct-radial observations.json [--views A,B] [--centre U,V] [--refine] -o correction.json
    planecal measure --camera left.json --camera right.json points.json [-o points3d.json]

``measure`` takes two or more cameras of any kind in one world frame: a ``planecal-twoplane``
model, a ``planecal-camera`` result with ``cam_from_world`` (a calibration from planes at known
positions: Tsai, Classic, M-matrix, C'M-matrix; the C'M-matrix result carries its radial
correction and is applied to corrected pixels), or one camera of a ``planecal-rig`` result as
``rig.json:NAME`` (:func:`planecal.io.readers.load_measuring_camera`). The image points
and the output are the formats of :mod:`planecal.io.points` (``planecal-image-points``,
``planecal-points3d``; docs/file_formats.md).
Commands register themselves with :func:`planecal.cli.main.command`.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from .._errors import ConvergenceError, InputError
from .._util import read_json
from .main import (
    add_output,
    add_quiet,
    check_outputs,
    cli_text,
    command,
    eprint,
    fraction,
    positive_int,
    print_summary,
    translate,
)

__all__: list[str] = []


# ----------------------------------------------------------------------------- shared helpers
def _read_observations(path: str, camera: str | None):
    """One camera's Observations from a single-camera or rig observations file."""
    from ..observations import RIG_OBSERVATIONS_FORMAT, Observations, RigObservations
    from ..targets.observed import read_observations

    d = read_json(path)
    if d.get("format") == RIG_OBSERVATIONS_FORMAT:
        rig = read_observations(path, RigObservations)
        if camera is None:
            raise InputError(
                f"{path} holds the observations of several cameras ({', '.join(rig.cameras)})",
                hint="pick one with --camera NAME; each camera is calibrated separately",
            )
        if camera not in rig.cameras:
            raise InputError(f"{path}: no camera named {camera!r} (cameras: {', '.join(rig.cameras)})")
        return rig.cameras[camera]
    if camera is not None:
        raise InputError(f"--camera {camera}: {path} holds the observations of a single camera")
    return read_observations(path, Observations)


def _names(text: str | None, option: str) -> list[str] | None:
    if text is None:
        return None
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise InputError(f"{option} needs comma-separated view names, got {text!r}")
    return names


def _fmt_xyz(p) -> str:
    return "(" + ", ".join(f"{x:.6g}" for x in p) + ")"  # (not a fixed 3 decimals: in metres they lose the mm)


# ----------------------------------------------------------------------------- calibrate-twoplane
def _setup_calibrate_twoplane(p):
    p.add_argument("observations", help="observations file whose calibration views have world_from_board")
    p.add_argument("--order", type=int, default=2, choices=[1, 2, 3],
                   help="order n of the projective mappings: 1, 2 (the paper's TP1, TP2) or 3 (default %(default)s)")
    p.add_argument("--no-perspectivity", action="store_true",
                   help="do not impose the pinhole constraint B = C A (four independent mappings)")
    p.add_argument("--planes", default=None, metavar="A,B",
                   help="names of the two calibration views (plane 1 first); default: the pair farthest apart")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--parallel", dest="parallel", action="store_const", const=True, default=None,
                   help="the planes are parallel (constraints C1p-C5p); checked against the transforms")
    g.add_argument("--ordinary", dest="parallel", action="store_const", const=False,
                   help="the planes are in ordinary position (C1-C5); checked against the transforms")
    p.add_argument("--margin", type=float, default=0.0, metavar="PX",
                   help="pixels by which the valid image region is grown (default %(default)s: no extrapolation)")
    p.add_argument("--camera", default=None, metavar="NAME", help="the camera of a rig observations file")
    p.add_argument("--max-iterations", type=positive_int, default=100, metavar="N",
                   help="LM iteration limit per mapping (default %(default)s)")
    add_output(p, what="two-plane model file to write (planecal-twoplane)")
    add_quiet(p)


def format_twoplane(res, path: str | None = None) -> str:
    """Plain-text summary of a :class:`~planecal.solvers.twoplane.TwoPlaneResult`."""
    from ..report.twoplane import world_unit

    cam = res.camera
    u = world_unit(cam)
    kind = "parallel (C1p-C5p)" if cam.parallel else "ordinary position (C1-C5)"
    lines = [
        f"two-plane model: order {cam.order}, {'with' if cam.perspectivity else 'without'} the perspectivity, "
        f"image {cam.image_size[0]} x {cam.image_size[1]} px",
        f"calibration planes: 1 = {res.planes[0]}, 2 = {res.planes[1]} ({kind}, separation "
        f"{abs(cam.plane1_from_plane2.R[:, 2] @ cam.plane1_from_plane2.t):.6g} {u} along plane 2's normal)",
        "residuals            plane 1 RMS / max      plane 2 RMS / max",
        f"  back-projection    {res.backprojection_rms_mm[0]:.4g} / {res.backprojection_max_mm[0]:.4g} {u}"
        f"{'':6}{res.backprojection_rms_mm[1]:.4g} / {res.backprojection_max_mm[1]:.4g} {u}",
        f"  projection         {res.projection_rms_px[0]:.4g} / {res.projection_max_px[0]:.4g} px"
        f"{'':6}{res.projection_rms_px[1]:.4g} / {res.projection_max_px[1]:.4g} px",
        f"perspective centre (world): {_fmt_xyz(res.centre)} {u} "
        f"({'Lemma 3' if res.centre_method == 'lemma3' else 'ray intersection'})",
    ]
    c = res.constraints
    worst = int(np.argmax(c.relative)) if len(c.relative) else 0
    state = "imposed" if cam.perspectivity else "not imposed; of the best homography between the back-projections"
    lines.append(
        f"perspectivity constraints ({state}): max relative violation {c.max_relative:.2e}"
        + (f" ({c.names[worst]})" if len(c.names) else "") + f", coordinate-free {c.coordinate_free:.2e}"
    )
    if res.physical is not None:
        K = res.physical.K
        lines.append(f"Lemma 4: fx {K[0, 0]:.6g}, fy {K[1, 1]:.6g}, cx {K[0, 2]:.6g}, cy {K[1, 2]:.6g}, "
                     f"skew {K[0, 1]:.3g} px")
    limit = f" (limit {cam.max_iterations})" if cam.max_iterations is not None else ""
    if res.iterations:
        lm = "LM iterations " + ", ".join(f"{k} {v}" for k, v in res.iterations.items()) + limit
    else:
        lm = "LM iterations not recorded (a file of an older planecal)"
    lines.append(f"valid region margin {cam.margin:g} px; {lm}" + ("" if res.converged else " (NOT all converged)"))
    lines += [f"WARNING: {w}" for w in getattr(res, "warnings", [])]
    if path:
        lines.append(f"-> {path}")
    return "\n".join(lines)


# the Python API's argument spellings in the solvers' messages, and the flags of these commands
_TWOPLANE_WORDS = {"planes=(a, b)": "--planes A,B", "planes must": "--planes must", "parallel=True": "--parallel",
                   "parallel=False": "--ordinary", "parallel=None": "neither --parallel nor --ordinary",
                   "max_iterations=": "--max-iterations ", "max_iterations": "--max-iterations"}
_RADIAL_WORDS = {", or pass lines= explicitly": "", "min_line_distance": "--min-line-distance"}


def _check_position(obs, planes, parallel: bool) -> None:
    """``--parallel`` / ``--ordinary`` must match the plane transforms (in the command's words)."""
    from ..solvers.twoplane import planes_parallel, select_planes

    v1, v2 = select_planes(obs, planes)
    rel = v1.world_from_board.inverse() @ v2.world_from_board
    is_par = planes_parallel(rel)
    if parallel == is_par:
        return
    angle = float(np.degrees(np.arccos(np.clip(abs(rel.R[2, 2]), 0.0, 1.0))))
    if parallel:
        raise InputError(
            f"--parallel was given, but the calibration planes {v1.name!r} and {v2.name!r} are not parallel "
            f"(their normals differ by {angle:.3g} deg)",
            hint="use --ordinary (constraints C1-C5), or omit both to decide from the plane transforms",
        )
    raise InputError(
        f"--ordinary was given, but the calibration planes {v1.name!r} and {v2.name!r} are parallel "
        f"(their normals differ by {angle:.2g} deg)",
        hint="use --parallel (constraints C1p-C5p), or omit both to decide from the plane transforms",
    )


@command("calibrate-twoplane", _setup_calibrate_twoplane)
def cmd_calibrate_twoplane(a) -> int:
    """Calibrate the implicit two-plane camera model (Wei & Ma 1994) from two planes at known positions."""
    from ..solvers.twoplane import calibrate_twoplane

    if not (math.isfinite(a.margin) and a.margin >= 0):
        raise InputError(f"--margin must be a non-negative number of pixels, got {a.margin}")
    planes = _names(a.planes, "--planes")
    check_outputs(a.force, {"-o": a.output}, inputs=[a.observations])
    obs = _read_observations(a.observations, a.camera)
    try:
        if a.parallel is not None:
            _check_position(obs, planes, a.parallel)
        res = calibrate_twoplane(
            obs,
            planes=planes,
            order=a.order,
            perspectivity=not a.no_perspectivity,
            parallel=a.parallel,
            margin=a.margin,
            max_iterations=a.max_iterations,
        )
    except (InputError, ConvergenceError) as exc:
        raise translate(exc, _TWOPLANE_WORDS) from None
    res.camera.save(a.output, force=a.force)
    print_summary(format_twoplane(res, a.output), a.quiet)
    return 0


# ----------------------------------------------------------------------------- correct-radial
def _setup_correct_radial(p):
    p.add_argument("observations", help="observations of a grid target (its rows and columns are the collinear sets)")
    p.add_argument("--views", default=None, metavar="A,B,...", help="use only these views (default: all, pooled)")
    p.add_argument("--camera", default=None, metavar="NAME", help="the camera of a rig observations file")
    p.add_argument("--centre", default=None, metavar="U,V", help="start of the centre search (default: frame centre)")
    p.add_argument("--centre-residual", default="sampson", choices=["sampson", "paper"],
                   help="step A residual: sampson (the Sampson distance, default) or paper (eq. 43 as printed)")
    p.add_argument("--parametrisation", default="paper", choices=["paper", "alpha-beta"],
                   help="step B unknowns: paper ((k1', k) with the special first step, default) or alpha-beta "
                   "((k1' k^2, k1'))")
    p.add_argument("--min-line-distance", type=fraction, default=0.1, metavar="FRACTION",
                   help="step A uses lines at least this fraction (in [0, 1)) of the half diagonal from the centre "
                   "(default %(default)s)")
    p.add_argument("--refine", action="store_true", help="joint refinement of all four parameters (extension)")
    add_output(p, what="radial correction file to write (planecal-radial-correction)")
    add_quiet(p)


def format_radial(corr, path: str | None = None) -> str:
    """Plain-text summary of a :class:`~planecal.solvers.radial_invariants.RadialCorrection`."""
    d = corr.diagnostics
    lines = [f"distortion centre (u0~, v0~): ({corr.centre[0]:.3f}, {corr.centre[1]:.3f}) px",
             f"k1' = {corr.k1p:.6e} px^-2, k = {corr.k:.6f}"]
    if d is not None:
        cs = d.centre_std
        lines += [
            f"data: {d.n_lines} collinear sets, {d.n_quadruples} quadruples (step A), {d.n_triplets} triplets (step B)",
            f"step A: {d.centre_residual} residual RMS {d.centre_rms:.3g}, condition {d.centre_condition:.3g}, "
            f"centre std ({cs[0]:.3g}, {cs[1]:.3g}) px, {d.centre_iterations} iterations"
            + ("" if d.centre_determined else " -- centre UNDETERMINED"),
            f"step B: collinearity RMS {d.k_rms:.3g} px, condition {d.k_condition:.3g}, std k1' {d.k_std[0]:.3g}, "
            f"k {d.k_std[1]:.3g}, {d.k_iterations} iterations",
            f"line straightness (RMS from the fitted line): {d.collinearity_rms_before:.3f} px before, "
            f"{d.collinearity_rms_after:.3f} px after the correction",
        ]
        if d.refined:
            lines.append(f"joint refinement: RMS {d.joint_rms:.3g}")
        lines += [f"note: {m}" for m in d.messages]
    if path:
        lines.append(f"-> {path}")
    return "\n".join(lines)


def _pair(text: str, option: str) -> tuple[float, float]:
    try:
        u, v = (float(x) for x in text.split(","))
    except ValueError:
        raise InputError(f"{option} must look like 255.5,255.5, got {text!r}") from None
    if not (math.isfinite(u) and math.isfinite(v)):
        raise InputError(f"{option} must be finite, got {text!r}")
    return u, v


@command("correct-radial", _setup_correct_radial)
def cmd_correct_radial(a) -> int:
    """Explicit radial-distortion correction by cross ratios and collinearity (Wei & Ma 1994 §IV)."""
    from ..solvers.radial_invariants import estimate_radial_correction

    views = _names(a.views, "--views")
    centre0 = None if a.centre is None else _pair(a.centre, "--centre")
    check_outputs(a.force, {"-o": a.output}, inputs=[a.observations])
    obs = _read_observations(a.observations, a.camera)
    if views is not None:
        missing = [n for n in views if n not in obs.names]
        if missing:
            raise InputError(f"--views: no view named {', '.join(map(repr, missing))} "
                             f"(views: {', '.join(obs.names)})")
        obs = dataclasses.replace(obs, views=[v for v in obs.views if v.name in views])  # (skipped images kept)
    try:
        corr = estimate_radial_correction(
            obs,
            centre0=centre0,
            centre_residual=a.centre_residual,
            parametrisation=a.parametrisation,
            min_line_distance=a.min_line_distance,
            refine=a.refine,
        )
    except InputError as exc:
        raise translate(exc, _RADIAL_WORDS) from None
    corr.save(a.output, force=a.force)
    print_summary(cli_text(format_radial(corr, a.output)), a.quiet, warnings=("WARNING: ", "note: "))  # (notes warn)
    return 0


# ----------------------------------------------------------------------------- measure
# the API's wording in the point files' and camera loader's messages, and the command's flags
_MEASURE_WORDS = {"pass one camera per list of points": "give one --camera per list of points",
                  "name one of them: ": "name one of them: --camera "}


def _setup_measure(p):
    p.add_argument("points", help="planecal-image-points file: the corresponding pixels of each camera")
    p.add_argument("--camera", action="append", required=True, metavar="FILE[:NAME]",
                   help="a camera (give it two or more times): planecal-twoplane, planecal-camera with "
                   "cam_from_world, or rig.json:NAME")
    add_output(p, required=False, what="points file to write (planecal-points3d; default: print only)")
    add_quiet(p)


def _one_world(specs: list[str]) -> None:
    """The cameras' lines of sight must be in one world frame: a rig camera's world is its rig's
    reference camera, so rig cameras (``rig.json:NAME``, the only form with a name) must all come
    from one rig file; cameras calibrated on planes at known positions (two-plane models, results
    with ``cam_from_world``) share the world of those planes and may come from several files."""
    from ..io.readers import split_spec

    parts = [split_spec(s) for s in specs]
    rigs = {str(Path(p).resolve()): s for s, (p, n) in zip(specs, parts) if n is not None}
    if not rigs:
        return
    alone = [s for s, (_, n) in zip(specs, parts) if n is None]
    if len(rigs) > 1 or alone:
        other = alone[0] if alone else list(rigs.values())[1]
        raise InputError(f"--camera {specs[0]} and --camera {other} are not in one world frame: a rig camera's world "
                         "is its own rig's reference camera", hint="measure with cameras of one rig (rig.json:A, "
                         "rig.json:B), or with cameras calibrated on planes at known positions")


@command("measure", _setup_measure)
def cmd_measure(a) -> int:
    """Triangulate corresponding image points of two or more calibrated cameras (3-D measurement)."""
    from ..io.points import read_image_points, write_points3d
    from ..io.readers import load_measuring_cameras
    from ..solvers.measure import measure

    if len(a.camera) < 2:
        raise InputError(f"measure needs at least two cameras, got {len(a.camera)}",
                         hint="give --camera once per camera, e.g. --camera left.json --camera right.json")
    camera_files = [s if Path(s).is_file() or ":" not in s else s.rsplit(":", 1)[0] for s in a.camera]
    check_outputs(a.force, {"-o": a.output}, inputs=[a.points, *camera_files])
    try:
        pix, ids = read_image_points(a.points, len(a.camera))
        cams, units = load_measuring_cameras(a.camera)
    except InputError as exc:
        raise translate(exc, _MEASURE_WORDS) from None
    _one_world(a.camera)
    m = measure(cams, pix)
    n = len(m.points)
    if a.output:
        write_points3d(a.output, m, a.camera, ids, units=units, force=a.force)
    if not a.quiet:
        labels = ids if ids is not None else list(range(n))
        show = range(n) if n <= 50 else list(range(10))
        unit = f" [{units}]" if units else ""
        print(f"{'point':>8} {'X' + unit:>12} {'Y' + unit:>12} {'Z' + unit:>12} {'distance':>10} rays")
        for k in show:
            if m.valid[k]:
                X = m.points[k]
                print(f"{str(labels[k]):>8} {X[0]:12.4f} {X[1]:12.4f} {X[2]:12.4f} {m.distance[k]:10.4f} "
                      f"{m.n_rays[k]:>4}")
            else:
                print(f"{str(labels[k]):>8} {'-':>12} {'-':>12} {'-':>12} {'-':>10} {m.n_rays[k]:>4}")
        if n > 50:
            print(f"... ({n - 10} more; write them with -o)")
        nv = int(m.valid.sum())
        if nv:
            dist = m.distance[m.valid]
            print(f"{nv}/{n} points measured; closest-approach distance median {np.median(dist):.4g}, "
                  f"max {np.max(dist):.4g} ({units or 'world units: the camera files do not record them'})")
        else:
            print(f"0/{n} points measured")
        if a.output:
            print(f"-> {a.output}")
    if not m.valid.all():  # (a warning: also with -q)
        bad = int(np.argmin(m.valid))
        eprint(f"warning: {n - int(m.valid.sum())} point(s) not measured, e.g. point "
               f"{(ids if ids is not None else list(range(n)))[bad]}: {m.reason[bad]}")
    return 0
