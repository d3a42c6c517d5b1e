"""The self-contained HTML report of a calibration result (docs/report.md).

``render_report(result)`` returns one HTML page: every figure is inline SVG (raster maps inside
them as ``data:`` PNG), the style and the small check script are inline, and a Content Security
Policy forbids every network request, so the page opens anywhere, offline. Each section is a
``<section data-section=NAME>``; the script marks every section that holds a figure, a table or a
note with ``data-rendered="yes"`` and the page with ``data-report-ok`` (what the browser test reads).

The report reads only result objects (:class:`~planecal.CalibrationResult`,
:class:`~planecal.RigResult`, :class:`~planecal.TwoPlaneCamera`); what needs the observations or
the joint covariance is recomputed from the observations saved in the result
(:mod:`planecal.solvers.reconstruct`). A result written before results carried their observations
still gets a report, whose sections that need them say so.
"""

from __future__ import annotations

import html as _html
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._errors import InputError, PlanecalError
from .._util import atomic_write_text
from .._version import __version__
from ..models.camera import Camera
from . import figures as fg
from .diff import AGREE_PX, image_grid
from .summary import (
    format_calibration,
    format_rig,
    format_value,
    held_parameters,
    parameter_entries,
    sigma0_text,
    skipped_lines,
)
from .uncertainty import ProjectionUncertainty

if TYPE_CHECKING:
    from ..solvers.results import CalibrationResult
    from ..solvers.rig.results import RigResult
    from ..solvers.twoplane import TwoPlaneCamera

__all__ = ["render_report", "write_report", "render_diff_page", "diff_rows", "report_sections", "SINGLE_SECTIONS",
           "RIG_SECTIONS",
           "TWOPLANE_SECTIONS", "WORST_VIEWS"]

WORST_VIEWS = 6
"""Views drawn one panel each (the worst by RMS); the others enter the pooled figures only."""

_COMMON = ["summary", "parameters", "view-errors", "residuals-per-view", "residuals-pooled", "histogram",
           "coverage", "distortion", "uncertainty", "poses"]
SINGLE_SECTIONS = list(_COMMON)
RIG_SECTIONS = _COMMON[:3] + ["camera-errors", "frame-errors"] + _COMMON[3:] + ["rig-top-view"]
TWOPLANE_SECTIONS = list(_COMMON)

_TITLES = {
    "summary": "Summary",
    "parameters": "Parameters and their correlations",
    "view-errors": "Reprojection error per view",
    "camera-errors": "Reprojection error per camera",
    "frame-errors": "Reprojection error per frame (board pose)",
    "residuals-per-view": "Residual vectors of the worst views",
    "residuals-pooled": "Residual vectors over the image",
    "histogram": "Distribution of the residuals",
    "coverage": "Coverage: where the observations fall in the image",
    "distortion": "Distortion field",
    "uncertainty": "Projection uncertainty",
    "poses": "Cameras and board poses in 3-D",
    "rig-top-view": "The rig from above",
    "diff-numbers": "The difference in numbers",
    "diff-map": "Difference over the image",
    "diff-predicted": "Predicted difference",
}


@dataclass
class _Section:
    name: str
    body: str
    intro: str = ""


def _outlier_count(res) -> str:
    """The count of the outlier report, or "not evaluated" where sigma0 is not estimated."""
    return f"{len(res.outliers)} (kept)" if np.isfinite(res.sigma0) else "not evaluated (sigma0 not estimated)"


def _esc(x) -> str:
    return _html.escape(str(x))


def _note(text: str) -> str:
    return f'<p class="note">{_esc(text)}</p>'


def _fig(svg_text: str, caption: str = "") -> str:
    cap = f"<figcaption>{_esc(caption)}</figcaption>" if caption else ""
    return f'<figure class="plot">{svg_text}{cap}</figure>'


def _table(header: list[str], rows: list[list], cls: str = "") -> str:
    h = "".join(f"<th>{_esc(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    head = f"<thead><tr>{h}</tr></thead>" if any(header) else ""  # (a table of facts has no header: no empty row)
    return f'<table class="{cls}">{head}<tbody>{body}</tbody></table>'


# ============================================================================ shared pieces
def _no_obs(what: str) -> str:
    return _note(f"{what} needs the observations, which this result file does not hold (it was written by a "
                 "planecal that did not save them): calibrate again to get them.")


def _param_rows(camera: Camera, free_names, std: dict, tied: bool, estimated_by: dict | None = None) -> list[list]:
    return [[name, text, how or "estimated"]
            for name, text, how in parameter_entries(camera, free_names, std, tied_aspect=tied,
                                                     estimated_by=estimated_by)]


def _hull(points2d: np.ndarray) -> np.ndarray:
    """Convex hull vertices (K, 2) of 2-D points (the points themselves if degenerate)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return points2d[ConvexHull(points2d).vertices]
    except (QhullError, ValueError):
        return points2d


def _board_outline(obj: np.ndarray) -> np.ndarray:
    """(K, 3) outline of a view's board points (convex hull in the board plane)."""
    hull = _hull(obj[:, :2])
    return np.column_stack([hull, np.full(len(hull), float(np.mean(obj[:, 2])))])


def _axis_pinhole(camera: Camera) -> np.ndarray:
    """The 3x3 matrix of the distortion-free pinhole that agrees with ``camera`` on its optical axis: the
    pixel of the axis and the projection's derivative there (to first order the two cameras agree near
    the axis). That is ``camera.K`` for the perspective models, kb4 and eucm; for the unified (omni) and
    double-sphere (ds) models, whose ``fx`` is not the focal length on the axis, it has ``fx / (1 + xi)``
    (a pinhole with their ``K`` is a zoomed image, not the lens without its distortion)."""
    q, _, JX = camera.project(np.array([[0.0, 0.0, 1.0]]), jacobians=True)
    K = np.eye(3)
    K[:2, :2] = JX[0][:, :2]
    K[:2, 2] = q[0]
    return K


def _distortion_field(camera: Camera, n=(32, 24)):
    """Grid (ny, nx, 2) and the displacement of every pixel from where the distortion-free pinhole that
    agrees with the lens on its axis (:func:`_axis_pinhole`) would put its ray (pixels)."""
    grid = image_grid(camera.image_size, n)
    rays, ok = camera.unproject(grid.reshape(-1, 2))
    K = _axis_pinhole(camera)
    ideal = rays @ K.T
    with np.errstate(invalid="ignore", divide="ignore"):
        ideal = ideal[:, :2] / ideal[:, 2:]
    d = grid.reshape(-1, 2) - ideal
    d[~ok | ~(rays[:, 2] > 0)] = np.nan  # a wide lens's rays at 90 degrees or more have no pinhole pixel
    return grid, d.reshape(grid.shape)


_DISTORTION_CAPTION = ("where each pixel's ray would fall in the distortion-free pinhole camera that agrees with the "
                       "lens on its axis (same principal point and focal lengths there), and how far it is displaced")


def _median_distance(poses, outlines) -> float:
    """Median distance of the board centres from the camera (board units)."""
    c = [p.apply(np.mean(o, 0)[None])[0] for p, o in zip(poses, outlines)]
    return float(np.median(np.linalg.norm(np.array(c), axis=1))) if c else 1.0


def _uncertainty_body(result, camera_name, image_size, distance, points, label: str, unit: str,
                      shared: dict | None = None) -> tuple[str, str]:
    """Two maps (at ``distance``, in the board's ``unit``, and at infinity) of one camera; returns (html,
    one-line summary). ``shared``: a dict kept across the cameras of one rig, whose factorisation (the
    whole rig's) is then built once."""
    try:
        if shared is not None and "pu" in shared:
            pu = shared["pu"].for_camera(camera_name)
        else:
            pu = ProjectionUncertainty(result, camera_name)
            if shared is not None:
                shared["pu"] = pu
    except PlanecalError as exc:
        return _note(f"{label}: no projection uncertainty: {exc.message}"), ""
    grid = image_grid(image_size, (32, 24))
    parts, summary = [], []
    for d in (distance, None):
        sd = pu.stdev(grid, d)
        where = f"{d:.4g} {unit}" if d is not None else "infinity"
        c = sd[sd.shape[0] // 2, sd.shape[1] // 2]
        summary.append(f"{where}: {c:.3g} px at the centre, median {np.nanmedian(sd):.3g}, max {np.nanmax(sd):.3g}")
        parts.append(_fig(fg.scalar_map(grid, sd, image_size, title=f"{label}: at {where}",
                                        label="projection sigma [px]", points=points),
                          f"{label}, distance {where}: standard deviation of the projection "
                          f"(centre {c:.3g} px, median {np.nanmedian(sd):.3g} px, max {np.nanmax(sd):.3g} px); "
                          "red dots: observed points"))
    return "".join(parts), "; ".join(summary)


# ============================================================================ single camera
def _as_is(text: str) -> str:
    return text


def _single(res, distance: float | None, words=_as_is) -> list[_Section]:
    cam = res.camera
    size = cam.image_size
    obs = res.observations
    opts = res.options if isinstance(res.options, dict) else {}
    unit = (obs.units if obs is not None else None) or "board units"
    S: list[_Section] = []
    warn = getattr(res, "warnings", []) or []
    facts = [["model", cam.model], ["image", f"{size[0]} x {size[1]} px"], ["views", len(res.view_names)],
             ["points", res.n_points], ["RMS reprojection error", f"{res.rms:.4f} px"],
             ["sigma0", sigma0_text(res.sigma0, res.redundancy).removeprefix("sigma0 ")], ["method", res.method],
             ["optimiser", f"{res.stop_reason} ({res.iterations} iterations)"],
             ["points with a residual coordinate above 3 sigma0", _outlier_count(res)]]
    skipped = skipped_lines(obs) if obs is not None else []
    if skipped:
        facts.append(["images skipped (in the observations)", len(obs.skipped)])
    body = _table(["", ""], facts, "facts")
    body += "".join(_note(words(f"warning: {w}")) for w in warn)
    body += "".join(_note(s) for s in skipped)
    body += f"<pre>{_esc(words(format_calibration(res)))}</pre>"
    S.append(_Section("summary", body))

    body = _table(["parameter", "value ± sigma", ""], _param_rows(cam, res.free_names, res.std,
                                                                 bool(opts.get("fix_aspect")),
                                                                 opts.get("estimated_by")))
    if len(res.free_names) >= 2:
        body += _fig(fg.correlation(res.free_names, res.covariance, title="correlation of the estimated parameters"),
                     "correlation matrix of the estimated intrinsics (from their sigma0^2-scaled covariance)")
    S.append(_Section("parameters", body, "Every parameter of the model with its standard deviation (sigma0^2 "
                                          "scaled), then how strongly the estimates are correlated."))

    worst = res.worst_views(5)
    body = _fig(fg.bars(res.view_names, res.per_view_rms, ylabel="RMS [px]", title="RMS reprojection error per view"),
                "worst views: " + ", ".join(f"{n} ({r:.3f} px)" for n, r in worst))
    body += _table(["worst views", "RMS [px]"], [[n, f"{r:.4f}"] for n, r in worst])
    S.append(_Section("view-errors", body))

    if obs is None:
        for name in ("residuals-per-view", "residuals-pooled", "coverage"):
            S.append(_Section(name, _no_obs(_TITLES[name])))
        pts = None
    else:
        pts = np.concatenate([v.image_points for v in obs.views])
        allres = np.concatenate(res.residuals)
        idx = np.argsort(-res.per_view_rms)[:WORST_VIEWS]
        views = [(obs.views[i].name, obs.views[i].image_points, res.residuals[i], float(res.per_view_rms[i]))
                 for i in idx]
        S.append(_Section("residuals-per-view", _fig(fg.residual_views(views, size, title=(
            f"the {len(views)} worst of {len(obs)} views")), "residual = projected - measured, per point")))
        S.append(_Section("residuals-pooled", _fig(fg.residuals_pooled(pts, allres, size, title="all views"))))
        outlines = [_hull(v.image_points) for v in obs.views] if len(obs.views) <= fg.MAX_OUTLINES else None
        S.append(_Section("coverage", _fig(fg.coverage(pts, size, title="all views", outlines=outlines),
                                           "board outlines drawn for up to 60 views")))
    allres = np.concatenate(res.residuals) if res.residuals else np.zeros((0, 2))
    S.append(_Section("histogram", _fig(fg.histogram(allres, res.sigma0, title="u and v residuals of every point"))))
    grid, dfield = _distortion_field(cam)
    S.append(_Section("distortion", _fig(fg.vector_field(grid, dfield, size, title=f"{cam.model} distortion",
                                                         label="displacement from the pinhole [px]"),
                                         _DISTORTION_CAPTION)))
    outlines3 = [_board_outline(v.object_points) for v in obs.views] if obs is not None else []
    d = distance if distance is not None else (_median_distance(res.poses, outlines3) if outlines3 else None)
    if obs is None:
        S.append(_Section("uncertainty", _no_obs("The projection uncertainty")))
    else:
        body, summ = _uncertainty_body(res, None, size, d, pts, "camera", unit)
        S.append(_Section("uncertainty", body, "Standard deviation of the projection of the point seen at each pixel "
                                               "(docs/report.md)" + (f": {summ}" if summ else ".")))
    if outlines3:
        boards = [p.apply(o) for p, o in zip(res.poses, outlines3)]
    else:
        boards = [p.t[None] for p in res.poses]
    cams = [("camera", np.eye(3), np.zeros(3))]
    if res.cam_from_world is not None:
        boards = [res.cam_from_world.inverse().apply(b) for b in boards]
        cams = [("camera", res.cam_from_world.R, res.cam_from_world.t)]
    S.append(_Section("poses", _fig(fg.scene_3d(boards, cams, title=f"{len(boards)} board poses", unit=unit))))
    order = {n: i for i, n in enumerate(SINGLE_SECTIONS)}
    return sorted(S, key=lambda s: order[s.name])


# ============================================================================ rig
def _centre_cov(rig, name) -> np.ndarray:
    from ..geometry.rotation import left_jacobian_inverse, rotvec_from_R
    from ..solvers.rig import pose_covariance

    pose = rig.cam_from_ref[name]
    C = np.asarray(rig.extrinsic_cov.get(name, np.zeros((6, 6))), dtype=np.float64)
    Jl = np.linalg.inv(left_jacobian_inverse(rotvec_from_R(pose.R)))
    T = np.zeros((6, 6))
    T[:3, :3] = Jl
    T[3:, 3:] = np.eye(3)
    return pose_covariance(pose, T @ C @ T.T).centre


def _rig(rig, distance: float | None, words=_as_is) -> list[_Section]:
    from .summary import baseline

    names = list(rig.cameras)
    frames = list(rig.frames)
    obs = rig.observations
    opts = rig.options if isinstance(rig.options, dict) else {}
    unit = opts.get("units") or "board units"
    S: list[_Section] = []
    facts = [["cameras", ", ".join(names)], ["reference", rig.reference], ["frames", len(frames)],
             ["method", f"{rig.method}, refine {opts.get('refine', 'full')}"],
             ["RMS reprojection error", f"{rig.rms:.4f} px"],
             ["sigma0", sigma0_text(rig.sigma0, rig.redundancy, "no joint refinement" if opts.get("refine") == "none"
                                    else "").removeprefix("sigma0 ")],
             ["optimiser", f"{rig.stop_reason} ({rig.iterations} iterations)"],
             ["points with a residual coordinate above 3 sigma0", _outlier_count(rig)]]
    skipped = [f"camera {n}: {s}" for n, o in (obs.cameras.items() if obs is not None else ())
               for s in skipped_lines(o)]
    if skipped:
        facts.append(["images skipped (in the observations)",
                      sum(len(o.skipped) for o in obs.cameras.values())])
    body = _table(["", ""], facts, "facts") + "".join(_note(words(f"warning: {w}"))
                                                      for w in getattr(rig, "warnings", []))
    body += "".join(_note(s) for s in skipped)
    body += f"<pre>{_esc(words(format_rig(rig)))}</pre>"
    S.append(_Section("summary", body))

    fa = opts.get("fix_aspect", {})
    body = ""
    for n, rc in rig.cameras.items():
        tied = bool(fa.get(n)) if isinstance(fa, dict) else bool(fa)
        std, held = held_parameters(rig, n)
        body += f"<h3>camera {_esc(n)}</h3>" + _table(["parameter", "value ± sigma", ""],
                                                      _param_rows(rc.camera, rc.free_names, std, tied, held))
        if len(rc.free_names) >= 2:
            body += _fig(fg.correlation(rc.free_names, rc.covariance, title=f"{n}: correlation"))
    rows = []
    for n in names:
        if n == rig.reference:
            rows.append([n, "reference (identity)", "", ""])
            continue
        p, s = rig.cam_from_ref[n], rig.std[n]
        b, bs = baseline(rig, n)
        rows.append([n, ", ".join(format_value(v, e) for v, e in zip(np.degrees(p.rotvec), s["rotvec_deg"])),
                     ", ".join(format_value(v, e) for v, e in zip(p.t, s["t"])), format_value(b, bs)])
    body += "<h3>camera poses (cam_from_ref)</h3>" + _table(["camera", "rotation vector [deg]", f"t [{unit}]",
                                                              f"baseline [{unit}]"], rows)
    S.append(_Section("parameters", body))

    # per (camera, frame) RMS
    M = np.full((len(names), len(frames)), np.nan)
    fi = {f: j for j, f in enumerate(frames)}
    for c, n in enumerate(names):
        for f, r in zip(rig.cameras[n].view_names, rig.cameras[n].per_view_rms):
            M[c, fi[f]] = r
    S.append(_Section("view-errors", _fig(fg.matrix(M, names, frames, title="RMS per camera and frame",
                                                    label="RMS [px] (blank: not seen)"))))
    S.append(_Section("camera-errors", _fig(fg.bars(names, [rig.cameras[n].rms for n in names], ylabel="RMS [px]",
                                                    title="RMS reprojection error per camera", highlight=1))
                      + _table(["camera", "views", "points", "RMS [px]"],
                               [[n, len(rig.cameras[n].view_names), rig.cameras[n].n_points,
                                 f"{rig.cameras[n].rms:.4f}"] for n in names])))
    frms = [rig.frame_rms[f] for f in frames]
    worst = sorted(rig.frame_rms.items(), key=lambda kv: -kv[1])[:5]
    S.append(_Section("frame-errors", _fig(fg.bars(frames, frms, ylabel="RMS [px]",
                                                   title="RMS reprojection error per frame (all cameras)"),
                                           "worst frames: " + ", ".join(f"{n} ({r:.3f} px)" for n, r in worst))))
    allres = np.concatenate([r for n in names for r in rig.cameras[n].residuals])
    S.append(_Section("histogram", _fig(fg.histogram(allres, rig.sigma0, title="u and v residuals, all cameras"))))
    dist_body, cov_body, pool_body, unc_body, summ = "", "", "", "", []
    views = []
    outline_of: dict[str, np.ndarray] = {}
    shared_uncertainty: dict = {}  # (one rebuilt and factored bundle for every camera's maps)
    for n in names:
        rc = rig.cameras[n]
        size = rc.camera.image_size
        grid, dfield = _distortion_field(rc.camera)
        dist_body += _fig(fg.vector_field(grid, dfield, size, title=f"{n}: {rc.camera.model} distortion",
                                          label="displacement from the pinhole [px]"))
        if obs is None or n not in obs.cameras:
            continue
        o = obs.cameras[n]
        pts = np.concatenate([v.image_points for v in o.views])
        res = np.concatenate(rc.residuals)
        pool_body += _fig(fg.residuals_pooled(pts, res, size, title=n))
        outlines = [_hull(v.image_points) for v in o.views] if len(o.views) <= fg.MAX_OUTLINES else None
        cov_body += _fig(fg.coverage(pts, size, title=n, outlines=outlines))  # (hulls only where drawn)
        for v, r, rms in zip(o.views, rc.residuals, rc.per_view_rms):
            views.append((f"{n}/{v.name}", v.image_points, r, float(rms), size))
            outline_of.setdefault(v.name, _board_outline(v.object_points))
        seen = [rig.cam_from_ref[n] @ rig.frames[v.name] for v in o.views]
        d = distance if distance is not None else _median_distance(seen, [_board_outline(v.object_points)
                                                                          for v in o.views])
        b, s1 = _uncertainty_body(rig, n, size, d, pts, n, unit, shared_uncertainty)
        unc_body += b
        if s1:
            summ.append(f"{n}: {s1}")
    S.append(_Section("distortion", dist_body))
    if obs is None:
        for name in ("residuals-per-view", "residuals-pooled", "coverage", "uncertainty"):
            S.append(_Section(name, _no_obs(_TITLES[name])))
    else:
        views.sort(key=lambda v: -v[3])
        sel = views[:WORST_VIEWS]
        sizes = {v[4] for v in sel}
        size = sel[0][4] if len(sizes) == 1 else max(sizes)
        S.append(_Section("residuals-per-view", _fig(fg.residual_views([v[:4] for v in sel], size, title=(
            f"the {len(sel)} worst of {len(views)} camera views")))))
        S.append(_Section("residuals-pooled", pool_body))
        S.append(_Section("coverage", cov_body))
        S.append(_Section("uncertainty", unc_body, "Standard deviation of the projection of the point seen at each "
                                                   "pixel (docs/report.md). " + " | ".join(summ)))
    boards = [rig.frames[f].apply(outline_of[f]) if f in outline_of else rig.frames[f].t[None] for f in frames]
    cams = [(n, rig.cam_from_ref[n].R, rig.cam_from_ref[n].t) for n in names]
    S.append(_Section("poses", _fig(fg.scene_3d(boards, cams, title=f"{len(names)} cameras, {len(frames)} frames "
                                                "(rig frame = the reference camera's)", unit=unit))))
    centres = [rig.cam_from_ref[n].centre for n in names]
    S.append(_Section("rig-top-view", _fig(fg.rig_top_view(names, centres, [_centre_cov(rig, n) for n in names],
                                                           unit=unit, title="camera centres"))))
    order = {n: i for i, n in enumerate(RIG_SECTIONS)}
    return sorted(S, key=lambda s: order[s.name])


# ============================================================================ two-plane
def _looking_at(centre: np.ndarray, boards) -> tuple[np.ndarray, np.ndarray]:
    """A ``cam_from_world`` pose at ``centre`` whose z axis points at the boards (for drawing only)."""
    z = np.mean(np.concatenate(boards), 0) - centre
    z = z / np.linalg.norm(z) if np.linalg.norm(z) > 0 else np.array([0.0, 0.0, 1.0])
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    return R, -R @ centre


def _twoplane_warnings(cam) -> list[str]:
    """The warnings ``planecal show`` prints of a saved two-plane model (planes too close together for the
    working distance, a centre the mappings do not give): of the model as the file holds it, no re-fit."""
    if cam.observations is None or len(cam.observations.views) != 2:
        return []
    from ..solvers.twoplane import saved_result

    return list(saved_result(cam).warnings)


def _twoplane(cam, distance: float | None, trials: int, words=_as_is) -> list[_Section]:
    from .twoplane import twoplane_diagnostics

    size = cam.image_size
    diag = twoplane_diagnostics(cam, distance=distance, trials=trials)
    S: list[_Section] = []
    body = _table(["", ""], diag.facts, "facts")
    body += "".join(_note(words(f"warning: {w}")) for w in _twoplane_warnings(cam))
    if diag.summary:
        body += f"<pre>{_esc(diag.summary)}</pre>"
    S.append(_Section("summary", body))
    body = _table(["quantity", "value ± sigma", ""], diag.parameter_rows)
    for name, coef in diag.mappings:
        body += f"<h3>mapping {_esc(name)}</h3>" + _table(["monomial", "u or X", "v or Y", "w"], coef)
    S.append(_Section("parameters", body, "The implicit model has no physical parameters: the perspective centre "
                                          "(standard deviation by re-fitting re-noised observations) and the mapping "
                                          "coefficients (projective, defined up to scale)."))
    if diag.planes is None:
        for name in ("view-errors", "residuals-per-view", "residuals-pooled", "histogram", "coverage"):
            S.append(_Section(name, _no_obs(_TITLES[name])))
    else:
        names = [p.name for p in diag.planes]
        rms = [p.rms for p in diag.planes]
        S.append(_Section("view-errors", _fig(fg.bars(names, rms, ylabel="RMS [px]", highlight=1,
                                                      title="projection RMS per calibration plane"))
                          + _table(["plane", "projection RMS [px]", f"back-projection RMS [{diag.unit}]"],
                                   [[p.name, f"{p.rms:.4f}", f"{p.backprojection_rms:.4g}"] for p in diag.planes])))
        S.append(_Section("residuals-per-view", _fig(fg.residual_views(
            [(p.name, p.image_points, p.residuals, p.rms) for p in diag.planes], size,
            title="projection residuals of the two calibration planes"))))
        pts = np.concatenate([p.image_points for p in diag.planes])
        allres = np.concatenate([p.residuals for p in diag.planes])
        S.append(_Section("residuals-pooled", _fig(fg.residuals_pooled(pts, allres, size, title="both planes"))))
        S.append(_Section("histogram", _fig(fg.histogram(allres, float("nan"), title="projection residuals"))))
        S.append(_Section("coverage", _fig(fg.coverage(pts, size, title="both planes",
                                                       outlines=[cam.region.polygons[0]] if hasattr(
                                                           cam.region, "polygons") else None),
                                           "the blue outline: the calibrated image region")))
    S.append(_Section("distortion", _fig(fg.vector_field(diag.grid, diag.nonlinearity, size,
                                                         title="departure from a projective map",
                                                         label="displacement [px]"),
                                         "pixel of each plane-2 point by Bbar minus by the homography that best "
                                         "fits Bbar over the calibrated region (the lens distortion the mapping "
                                         "absorbs)")))
    if diag.uncertainty is None:
        S.append(_Section("uncertainty", _note(diag.uncertainty_note)))
    else:
        S.append(_Section("uncertainty", _fig(fg.scalar_map(diag.grid, diag.uncertainty, size,
                                                            title=diag.uncertainty_title, label="projection sigma [px]",
                                                            points=diag.points)),
                          diag.uncertainty_note))
    S.append(_Section("poses", _fig(fg.scene_3d(diag.boards, [("centre", *_looking_at(diag.centre, diag.boards))],
                                                title="calibration planes and the perspective centre (world frame)",
                                                unit=diag.unit))))
    order = {n: i for i, n in enumerate(TWOPLANE_SECTIONS)}
    return sorted(S, key=lambda s: order[s.name])


# ============================================================================ page
_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;margin:0;color:#222;background:#fafafa}
header{background:#234;color:#fff;padding:14px 24px}header h1{margin:0;font-size:22px}
header p{margin:4px 0 0;font-size:13px;color:#cde}
nav{padding:8px 24px;background:#eef;font-size:13px;position:sticky;top:0;z-index:2}
nav a{margin-right:12px;color:#235}
main{padding:8px 24px 40px;max-width:1200px}
section{background:#fff;border:1px solid #ddd;border-radius:6px;margin:16px 0;padding:8px 16px}
section h2{font-size:18px;margin:8px 0}section h3{font-size:15px;margin:12px 0 4px}
p.intro{font-size:13px;color:#444}p.note{font-size:13px;color:#842;background:#fff6ee;padding:6px 8px}
table{border-collapse:collapse;font-size:13px;margin:6px 0}td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}
th{background:#f0f0f0}pre{font-size:12px;background:#f6f6f6;padding:8px;overflow-x:auto}
figure.plot{margin:8px 0}figure.plot svg{max-width:100%;height:auto}
figcaption{font-size:12px;color:#555}
"""

_SCRIPT = """
(function () {
  var sections = document.querySelectorAll('section[data-section]');
  var missing = [];
  for (var i = 0; i < sections.length; i++) {
    var s = sections[i];
    var ok = s.querySelector('figure svg, table, p.note, pre') !== null;
    s.setAttribute('data-rendered', ok ? 'yes' : 'no');
    if (!ok) { missing.push(s.getAttribute('data-section')); }
  }
  document.body.setAttribute('data-sections-rendered', String(sections.length - missing.length));
  document.body.setAttribute('data-sections-missing', missing.join(','));
  document.body.setAttribute('data-report-ok', missing.length === 0 ? 'true' : 'false');
})();
"""


def report_sections(kind: str) -> list[str]:
    """The section names of a report of ``kind`` (``single``, ``rig``, ``twoplane``), in page order."""
    return {"single": SINGLE_SECTIONS, "rig": RIG_SECTIONS, "twoplane": TWOPLANE_SECTIONS}[kind]


def _kind(result) -> str:
    from ..solvers.results import CalibrationResult
    from ..solvers.rig import RigResult
    from ..solvers.twoplane import TwoPlaneCamera

    if isinstance(result, CalibrationResult):
        return "single"
    if isinstance(result, RigResult):
        return "rig"
    if isinstance(result, TwoPlaneCamera):
        return "twoplane"
    raise InputError(f"a {type(result).__name__} is not a calibration result",
                     hint="report a camera result (planecal-camera), a rig result (planecal-rig) or a two-plane "
                          "model (planecal-twoplane)")


def render_report(result: CalibrationResult | RigResult | TwoPlaneCamera, *, title: str | None = None,
                  distance: float | None = None,
                  bootstrap_trials: int = 40, words: Callable[[str], str] | None = None) -> str:
    """The HTML report of ``result`` (module docstring) as a string.

    Parameters
    ----------
    result
        A :class:`~planecal.CalibrationResult`, :class:`~planecal.RigResult` or
        :class:`~planecal.TwoPlaneCamera`.
    title
        Page title (default: the kind of result).
    distance
        Distance (board units) of the first projection-uncertainty map; default: the median
        distance of the observed boards from the camera. The second map is at infinity.
    bootstrap_trials
        Re-fits of a two-plane model for its uncertainty (the physical models need none).
    words
        Rewrites the result's warnings and its text summary before they are shown (default: as
        they are, in the Python API's words; ``planecal report`` passes the translation ``show``
        uses, so the page names the command line's flags).

    Raises
    ------
    InputError
        Not a result; MissingDependencyError without matplotlib.
    """
    fg.require_matplotlib()
    kind = _kind(result)
    if distance is not None and not (np.isfinite(distance) and distance > 0):
        raise InputError(f"distance must be a positive number of board units, got {distance!r}")
    words = words or _as_is
    if kind == "single":
        sections = _single(result, distance, words)
    elif kind == "rig":
        sections = _rig(result, distance, words)
    else:
        sections = _twoplane(result, distance, bootstrap_trials, words)
    names = [s.name for s in sections]
    expected = report_sections(kind)
    if names != expected:  # a programming error, not bad input
        raise RuntimeError(f"report sections {names} differ from {expected}")
    heading = title or {"single": "Camera calibration report", "rig": "Rig calibration report",
                        "twoplane": "Two-plane model report"}[kind]
    return _page(kind, heading, sections)


def _page(kind: str, heading: str, sections: list[_Section]) -> str:
    """One self-contained page of ``sections`` (inline style and check script, no network access)."""
    nav = "".join(f'<a href="#{s.name}">{_esc(_TITLES.get(s.name, s.name))}</a>' for s in sections)
    body = []
    for s in sections:
        intro = f'<p class="intro">{_esc(s.intro)}</p>' if s.intro else ""
        body.append(f'<section id="{s.name}" data-section="{s.name}"><h2>{_esc(_TITLES.get(s.name, s.name))}</h2>'
                    f"{intro}{s.body}</section>")
    csp = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'"
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        f'<meta http-equiv="Content-Security-Policy" content="{csp}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{_esc(heading)}</title><style>{_CSS}</style></head>\n"
        f'<body data-report-kind="{kind}" data-sections-expected="{len(sections)}">'
        f"<header><h1>{_esc(heading)}</h1><p>planecal {__version__}; self-contained page (no network access); "
        "how to read each section: docs/report.md</p></header>"
        f"<nav>{nav}</nav><main>{''.join(body)}</main><script>{_SCRIPT}</script></body></html>\n"
    )


def render_diff_page(diff, label_a: str, label_b: str) -> str:
    """A self-contained page of a :class:`~planecal.report.diff.ProjectionDiff`: its numbers, the map of
    the difference and the map of the predicted difference."""
    fg.require_matplotlib()
    size = (int(round(diff.pixels[0, -1, 0] + 1)), int(round(diff.pixels[-1, 0, 1] + 1)))
    body = _table(["", "difference [px]"] + (["predicted [px]"] if diff.predicted is not None else []),
                  diff_rows(diff))
    body += "".join(_note(n) for n in diff.notes)
    secs = [_Section("diff-numbers", body, f"A = {label_a}, B = {label_b}; best-fitting rotation between the camera "
                                          f"frames removed ({diff.rotation_deg:.4g} deg"
                                          f"{', fitted with the uncertainties as weights' if diff.weighted else ''}).")]
    if diff.agree:  # (a map of round-off, magnified 1e14 times, would look like a real difference)
        secs.append(_Section("diff-map", _note(f"No map: the two cameras agree to {AGREE_PX:g} px at every grid point "
                                               f"(max {diff.stats()['max']:.2g} px, round-off).")))
    else:
        secs.append(_Section("diff-map", _fig(fg.vector_field(diff.pixels, diff.difference, size,
                                                              title="projection difference B - A",
                                                              label="|difference| [px]"))))
    if diff.predicted is not None:
        secs.append(_Section("diff-predicted", _fig(fg.scalar_map(diff.pixels, diff.predicted, size,
                                                                  title="difference the two uncertainties predict",
                                                                  label="expected |difference| [px]"))))
    return _page("diff", f"Projection difference: {label_a} vs {label_b}", secs)


def diff_rows(diff) -> list[list[str]]:
    """The rows of the numbers table of a diff (also printed by ``planecal diff``)."""
    rows = []
    c = diff.centre()
    pred = diff.predicted is not None
    rows.append([f"at the image centre ({c['u']:g}, {c['v']:g})", f"{c['difference']:.4g}"]
                + ([f"{c['predicted']:.4g}"] if pred else []))
    for region, label in (("covered", "where both observed"), ("all", "whole image")):
        st = diff.stats(region)
        if "rms" not in st:
            continue
        rows.append([f"RMS, {label} ({st['n']} grid points)", f"{st['rms']:.4g}"]
                    + ([f"{st['predicted_rms']:.4g}"] if pred else []))
        rows.append([f"median, {label}", f"{st['median']:.4g}"] + ([f"{st['predicted_median']:.4g}"] if pred else []))
        rows.append([f"max, {label}", f"{st['max']:.4g}"] + ([""] if pred else []))
    rows.append(["fitted rotation between the camera frames", f"{diff.rotation_deg:.4g} deg"] + ([""] if pred else []))
    return rows


def write_report(result, path: str | os.PathLike, *, force: bool = False, **kw) -> Path:
    """Render the report (:func:`render_report`) and write it atomically to ``path``."""
    text = render_report(result, **kw)
    return atomic_write_text(path, text, force=force)
