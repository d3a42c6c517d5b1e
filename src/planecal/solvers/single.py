"""Single-camera calibration from views of a planar target (Zhang Yong-jun et al. 2003).

Pipeline: per-view 2D-DLT homographies (normalised DLT + robust LM) -> initialisation by
principal lines (default; docs/methods/planar_dlt_bundle.md §1) or by Zhang's IAC closed form
(docs/methods/baselines.md §B1) -> bundle adjustment of the intrinsics, distortion and every board pose
(Schur complement over the poses) -> optionally the rigorous bundle with the board points as
weighted unknowns (paper §3.2) -> standard deviations from the sigma0^2-scaled covariance.
A wide-angle model (``family == "wide"``) replaces the homographies and the closed forms by its
own initialisation (:mod:`planecal.solvers.wide_init`, docs/methods/wide_angle.md).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Sequence

import numpy as np

from .._errors import ConvergenceError, CriticalMotionError, DegenerateGeometryError, InputError, PlanecalError
from .._perf import single_threaded_blas
from .._util import check_bool
from ..geometry.homography import estimate_homographies
from ..geometry.pose import Pose
from ..models.base import get_model
from ..models.camera import Camera
from ..models.convert import express_in
from ..observations import Observations, pad_views, view_problem, view_problems  # noqa: F401  (re-exported)
from ..optim.lm import LMOptions, Stop
from ..optim.loss import make_loss
from ._converge import require_converged
from .aspect import fixed_aspect_warnings, fixed_centre_warnings, resolve_with
from .bundle import (
    BundleProblem,
    BundleSolution,
    BundleState,
    CameraBlock,
    camera_block,
    null_participation,
    refine_board_points,
    solve_bundle,
)
from .model_choice import auto_fewer, choose_distortion, choose_model
from .multistart import SAME_COST, Start, best_start, closed_form_starts, firm_solution, focal_by_search
from .observability import (
    _ADVICE,
    AUTO_FEWER,
    CORRELATION_LIMIT,
    FOCAL_REL_STD,
    PP_REL_STD,
    board_fraction,
    check_strict,
    edge_on_warnings,
    findings,
)
from .options import (  # the validators live there, light to import for the command line
    API_NAMES,
    DEFAULT_DISTORTION,
    MIN_REJECT_OUTLIERS,
    MIN_VIEW_POINTS,  # noqa: F401  (re-exported)
    check_common_options,
    check_fix,
    check_reject_outliers,
    parse_terms,
    select_model,
)
from .outliers import reject_outliers as reject_outliers_loop
from .plane_pose import poses_from_homographies
from .pnp import pnp_poses
from .principal_lines import (
    FRONTO_PARALLEL_THRESHOLD,
    foreshortening,
    principal_lines,
    principal_point_from_lines,
)
from .results import CalibrationResult, result_from_bundle
from .wide_init import initialize_wide_camera

__all__ = [
    "calibrate",
    "select_model",
    "parse_terms",
    "check_fix",
    "check_common_options",
    "check_reject_outliers",
    "MIN_REJECT_OUTLIERS",
    "API_NAMES",
    "DEFAULT_DISTORTION",
]

#: Relative standard deviation of fx above which a solution from views that are all nearly
#: fronto-parallel is refused as degenerate (:func:`_fronto_parallel_error`).
FRONTO_PARALLEL_MAX_F_STD = 0.1

MIN_BOARD_EXTENT = 1e-9
"""Smallest accepted extent of a view's board points (board units): smaller is a unit error
(and the normalisation of the homographies, ``1/extent``, overflows near 1e-300)."""




def check_views(obs: Observations, where: str = "") -> tuple[Observations, dict[str, str]]:
    """The views usable for a planar calibration, and the reason for each view left out.

    A view with too few points or collinear board points (:func:`view_problem`) is dropped,
    not fatal: the run goes on with the others. Errors: a board not in the plane Z = 0, a kept
    view whose board points span less than :data:`MIN_BOARD_EXTENT` board units (a unit error)
    or whose image points span less than 1 px. ``where`` prefixes the messages (e.g.
    ``"camera 'left': "`` for a rig). The checks are per-view reductions of the concatenated points.

    Returns
    -------
    observations
        ``obs`` without the dropped views (the same object if none is dropped); the dropped
        names are appended to its ``skipped`` with their reasons in ``skipped_reasons``.
    dropped
        View name -> reason.
    """
    if not obs.views:
        return obs, {}
    sizes = [len(v) for v in obs.views]
    if min(sizes) == 0:
        raise InputError(f"{where}view {obs.views[sizes.index(0)].name!r} has no points")
    starts = np.cumsum([0] + sizes[:-1])
    obj = np.concatenate([v.object_points for v in obs.views])
    img = np.concatenate([v.image_points for v in obs.views])

    def span(a):  # (V,) largest per-view extent of the columns of a
        return (np.maximum.reduceat(a, starts) - np.minimum.reduceat(a, starts)).max(1)

    absz = np.maximum.reduceat(np.abs(obj[:, 2]), starts)
    scale = np.maximum(np.maximum.reduceat(np.abs(obj[:, :2]), starts).max(1), 1.0)
    for i in np.flatnonzero(absz > 1e-9 * scale)[:1]:
        raise InputError(
            f"{where}view {obs.views[i].name!r}: board points must lie in the plane Z = 0 (max |Z| = {absz[i]:g})",
            hint="express the target in its own plane frame; for planes at known relative "
            "positions use the two-plane or classic calibration",
        )
    problems = view_problems(obj[:, :2], np.array(sizes))
    dropped = {v.name: p for v, p in zip(obs.views, problems) if p is not None}
    keep = np.array([v.name not in dropped for v in obs.views])
    extent = span(obj[:, :2])
    for i in np.flatnonzero(keep & (extent > 0) & (extent < MIN_BOARD_EXTENT))[:1]:
        raise InputError(
            f"{where}view {obs.views[i].name!r}: the board points span only {extent[i]:.3g} board units "
            f"(less than {MIN_BOARD_EXTENT:g})",
            hint="give the board coordinates in its length unit (e.g. mm)",
        )
    pix = span(img)
    for i in np.flatnonzero(keep & (pix < 1.0))[:1]:
        raise InputError(f"{where}view {obs.views[i].name!r}: the image points span only {pix[i]:.3g} px "
                         "(less than 1 px)", hint="check that the image points are pixels")
    if not dropped:
        return obs, {}
    out = obs.subset(list(np.flatnonzero(keep)))
    out.skipped = list(obs.skipped) + [n for n in dropped if n not in obs.skipped]
    out.skipped_reasons = {**obs.skipped_reasons, **dropped}
    return out, dropped


@single_threaded_blas
def calibrate(
    observations: Observations,
    *,
    distortion: Sequence[str] | str | None = None,
    model: str | None = None,
    skew: bool = False,
    fix_aspect: bool = False,
    fix_principal_point: bool = False,
    fix: Sequence[str] | str = (),
    init: str = "principal-lines",
    initial_camera: Camera | None = None,
    start: dict[str, float] | None = None,
    refine_board: float | None = None,
    board_sigma_z: float | None = None,
    image_sigma: float | None = None,
    loss: str = "linear",
    loss_scale: float = 1.0,
    max_iterations: int = 200,
    min_views: int = 3,
    strict: bool = False,
    reject_outliers: float | None = None,
) -> CalibrationResult:
    """Calibrate one camera from views of a planar target.

    Parameters
    ----------
    observations
        Views of the target (board points in its plane ``Z = 0``; pixels).
    distortion
        Distortion terms to estimate (OpenCV names ``k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4``,
        the paper's ``K1 K2 P1 P2``, Wei & Ma's ``k1p``; a wide-angle model's own terms);
        ``"none"`` for a pure pinhole; None (default): the model's default terms, or
        ``k1 k2 p1 p2 k3`` without a model. The other terms of the chosen model are fixed at
        zero (at :attr:`~planecal.models.CameraModel.neutral_values`: EUCM's ``beta`` at 1), or at
        their ``start`` value where one is given.
    model
        Force a lens model (default: chosen from ``distortion``, see :func:`select_model`);
        ``"auto"`` calibrates the candidates of the perspective and the wide-angle families
        and keeps the one with the lowest held-out-view RMS
        (:func:`~planecal.solvers.model_choice.choose_model`).
    skew
        Estimate the skew (default fixed at 0).
    fix_aspect
        Keep ``fy/fx`` fixed (``fy`` tied to ``fx``) at the ratio the caller gives: ``initial_camera``'s,
        or ``start``'s when it gives both ``fx`` and ``fy``; else 1 (square pixels), as OpenCV's
        ``CALIB_FIX_ASPECT_RATIO`` keeps the ratio of the camera matrix it is given. The closed-form
        starts' own estimate of the ratio is not used. A result whose views contradict the ratio warns
        (:func:`~planecal.solvers.aspect.fixed_aspect_warnings`).
    fix_principal_point
        Keep ``(cx, cy)`` at the image centre ``((W-1)/2, (H-1)/2)`` (or ``initial_camera``'s). A result
        whose views reject that centre at 5 sigma (one more solve with it free, a likelihood-ratio test)
        warns (:func:`~planecal.solvers.aspect.fixed_centre_warnings`).
    fix
        Further parameter names to keep at their initial values (a sequence or a
        comma-separated string): a distortion term at its ``start`` value, else ``initial_camera``'s,
        else its neutral value (0, EUCM's ``beta`` 1), for every model (as OpenCV's
        ``CALIB_FIX_K1``...; for a wide-angle model fixing a term is then the same as leaving it out
        of ``distortion``); an intrinsic (``fx``, ``cx``, ...) at its ``start`` value, else the
        initialisation's. Each must be estimated otherwise: fixing a term that is not
        in ``distortion``, the skew, ``cx``/``cy`` under ``fix_principal_point`` or ``fy``
        under ``fix_aspect`` is an :class:`InputError` (:func:`check_fix`).
    init
        ``"principal-lines"`` (the paper's method) or ``"zhang"`` (IAC closed form); a wide-angle
        model always uses :func:`~planecal.solvers.wide_init.initialize_wide`.
    initial_camera
        Start from these intrinsics instead of the closed-form initialisation (the poses are
        still computed from the homographies, or for a wide-angle model from the rays).
    start
        Start values of some parameters by name (e.g. ``{"xi": 1.0}``); the initialisation
        fits the others around them. With ``fix`` naming them they keep these values, and so does a
        parameter that is not estimated (a distortion term not in ``distortion``, the skew without
        ``skew=True``): ``distortion="k1,k2", start={"k3": 0.1}`` holds k3 at 0.1. The result records
        them (``options["start"]``).
    refine_board
        A-priori sigma (board units, e.g. mm) of the board's design X, Y coordinates: runs
        the rigorous bundle with the board points as weighted unknowns.
    board_sigma_z
        A-priori sigma of the board's flatness (default: ``refine_board``; needs ``refine_board``).
    image_sigma
        A-priori sigma of the image points (pixels) that weights the board priors (needs
        ``refine_board``); default: estimated with the board, sigma0 of the refined solution
        iterated to its fixed point (:func:`~planecal.solvers.bundle.refine_board_points`).
    loss, loss_scale
        Robust loss (``linear``, ``huber``, ``cauchy``) and its scale in pixels (a scale other
        than 1 needs a robust loss).
    max_iterations
        Iteration limit of the bundle adjustment (an integer >= 1).
    min_views
        Minimum number of views (3 by default; 2 is accepted for experiments).
    strict
        Refuse a result in which the views do not determine a parameter (its standard deviation
        large against its plausible range, or a correlation near +-1; the result's warnings
        name them otherwise): :class:`~planecal.solvers.observability.UndeterminedError`
        (docs/weak_data.md).
    reject_outliers
        K >= :data:`~planecal.solvers.options.MIN_REJECT_OUTLIERS` (2.5; a smaller K is refused:
        it trims sound points round after round): remove the points with a residual above K sigma0
        and solve again until none is left (:func:`~planecal.solvers.outliers.reject_outliers`);
        the result lists them in
        ``removed_points``. Default None: every point is kept (and the ones above 3 sigma0 are
        reported in ``outliers``).

    Returns
    -------
    CalibrationResult

    Raises
    ------
    InputError
        Too few views or points, non-planar board, invalid option.
    CriticalMotionError
        The views form a critical motion sequence: their principal lines are parallel, and the bundle does not
        determine fx, fy, cx, cy either (all boards parallel, or tilted about one axis to two angles only).
    DegenerateGeometryError
        The initialisation fails on degenerate views.
    ConvergenceError
        Singular normal equations or no convergence.
    UndeterminedError
        ``strict`` and a parameter the views do not determine.
    """
    if not isinstance(observations, Observations):
        raise InputError(f"calibrate expects Observations, got {type(observations).__name__}",
                         hint=_observations_hint(observations))
    if start is not None and not isinstance(start, dict):
        raise InputError(f"start must be a dict of parameter name -> value, got {start!r}",
                         hint="e.g. start={'fx': 800.0, 'k1': -0.2}")
    if isinstance(min_views, bool) or not isinstance(min_views, int | np.integer) or min_views < 2:
        raise InputError(f"min_views must be an integer of at least 2, got {min_views!r}")
    if initial_camera is not None and not isinstance(initial_camera, Camera):
        raise InputError(f"initial_camera must be a Camera, got {type(initial_camera).__name__}",
                         hint="e.g. planecal.load('camera.json').camera")
    if not isinstance(loss_scale, int | float | np.integer | np.floating) or isinstance(loss_scale, bool):
        raise InputError(f"loss_scale must be a number (pixels), got {loss_scale!r}")
    args = dict(distortion=distortion, model=model, skew=skew, fix_aspect=fix_aspect,
                fix_principal_point=fix_principal_point, fix=fix, init=init, initial_camera=initial_camera,
                start=start, refine_board=refine_board, board_sigma_z=board_sigma_z, image_sigma=image_sigma,
                loss=loss, loss_scale=loss_scale, max_iterations=max_iterations, min_views=min_views)
    strict = check_bool(strict, "strict")
    k_out = check_reject_outliers(reject_outliers)
    if k_out is not None or strict:
        return _strict_or_without_outliers(observations, args, k_out, strict)
    if isinstance(distortion, str) and distortion.strip().lower() == "auto":
        if model == "auto":
            raise InputError("distortion='auto' and model='auto' cannot go together",
                             hint="choose the model first (model='auto'), then its terms with distortion='auto'")
        return choose_distortion(calibrate, observations, _without(args, "distortion") | dict(
            strict=strict, reject_outliers=reject_outliers))
    if model == "auto":
        return choose_model(calibrate, observations, _without(args, "model"))
    skew = check_bool(skew, "skew")
    fix_aspect = check_bool(fix_aspect, "fix_aspect")
    fix_principal_point = check_bool(fix_principal_point, "fix_principal_point")
    if init not in ("principal-lines", "zhang"):
        raise InputError(f"unknown init {init!r}; use principal-lines or zhang")
    check_common_options(loss=loss, loss_scale=loss_scale, refine_board=refine_board, board_sigma_z=board_sigma_z,
                         image_sigma=image_sigma, max_iterations=max_iterations)
    model_name, dist_terms = select_model(distortion, model)
    lens = get_model(model_name)
    fix = check_fix(lens.param_names, dist_terms, fix, skew=skew, fix_aspect=fix_aspect,
                    fix_principal_point=fix_principal_point)
    start = lens.check_ranges(dict(start or {}), "start: ")
    _check_start_inside(lens, start, dist_terms, fix)
    for n in ("fx", "fy"):
        if n in start and not start[n] > 0:
            raise InputError(f"start: {n} = {start[n]:g} is not a focal length (it must be positive, in pixels)")
    if fix_principal_point and {"cx", "cy"} & set(start):
        raise InputError("start: cx, cy have no effect with fix_principal_point=True (the principal point is held "
                         "at the image centre)", hint="drop fix_principal_point to start and fix it elsewhere: "
                         "start={'cx': ..., 'cy': ...} with fix='cx,cy'")
    obs, dropped = _usable_views(observations, min_views)
    lossf = make_loss(loss, loss_scale)
    names = obs.names
    W, Hh = obs.image_size
    centre = np.array([(W - 1) / 2.0, (Hh - 1) / 2.0])

    obj, img, mask, _ = obs.padded(with_index=False)
    # a wide-angle lens does not map the board by a homography: its own initialisation
    wide = lens.family == "wide"
    # a few robust LM iterations suffice for initial values (the bundle does the rest)
    hfit = None if wide else estimate_homographies(obj[..., :2], img, mask, max_iter=3, names=names)
    H = None if wide else hfit.H
    # (the fronto-parallel diagnosis and the critical-motion test need the foreshortening)
    fs_all = None if wide else foreshortening(H, obj, mask)
    # views whose principal lines are parallel (the paper's test of a critical motion): an error unless the
    # bundle determines the focal lengths and the principal point all the same (_critical_unless_determined)
    critical = None if wide else _check_view_geometry(H, hfit, fs_all, obj, mask, names, min_views,
                                                      fix_principal_point)
    # a failure on such views is said as the critical motion, unless the principal point is held (the failure is
    # then the focal lengths', as the bundle names them, and the critical motion's remedy is taken already)
    failing = None if fix_principal_point or {"cx", "cy"} <= set(fix) else critical

    init_rec: dict = {"method": init}
    if dropped:
        init_rec["skipped_views"] = dict(dropped)
    if wide:
        starts = _wide_start(lens, obj, img, mask, obs.image_size, centre, dist_terms, fix_aspect,
                             fix_principal_point, initial_camera, start, init_rec, fix)
    else:
        with _critical_if_failing(failing, "the initialisation"):
            starts = _starts(init, lens, H, obj, mask, names, obs.image_size, centre, skew, fix_aspect,
                             fix_principal_point, initial_camera, start, fix, init_rec, obs)

    cb = camera_block(lens, starts[0].p0, dist_terms, skew=skew, fix_aspect=fix_aspect,
                      fix_principal_point=fix_principal_point, fix=fix)
    V = len(obs)
    problem = BundleProblem([cb], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj, loss=lossf)
    # the staged fallback of a start whose full bundle fails: first the focal lengths, the first
    # distortion term and the poses (principal point and the other terms held), then everything
    # (built when a start needs it: good data never does)
    staged = None
    if not wide and dist_terms:
        def staged() -> BundleProblem:
            cb0 = camera_block(lens, starts[0].p0, dist_terms[:1], skew=False, fix_aspect=fix_aspect,
                               fix_principal_point=True, fix=[n for n in fix if n == dist_terms[0]])
            return BundleProblem([cb0], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj, loss=lossf)

    with _critical_if_failing(failing):
        sol, won, rows, mirrored = _solve_from_starts(problem, staged, cb, starts, lens, H, obs.image_size,
                                                      centre, names, obj, mask, fs_all, max_iterations,
                                                      grid=not wide and initial_camera is None,
                                                      held={n: v for n, v in start.items()
                                                            if n not in _INTRINSIC_NAMES or n in fix})
        _check_focal_determined(sol, fs_all, names)
    if critical is not None:
        init_rec["principal_lines_parallel"] = _critical_unless_determined(critical, sol, lens, obs.image_size)
    aspect = fixed_aspect_warnings(sol, remedy="drop fix_aspect, or give the pixels' ratio (start fx and fy)") \
        if fix_aspect else []
    if fix_principal_point:
        aspect += fixed_centre_warnings(sol, remedy="drop fix_principal_point (the views determine the centre), or "
                                        'hold the centre you know (start cx and cy, with fix="cx,cy")')
    init_rec.update(won.rec)
    init_rec["params"] = won.p0.tolist()
    if len(starts) > 1 or not wide:
        init_rec["start"] = won.label
        init_rec["starts"] = rows
    if mirrored:
        init_rec["mirrored_poses_fixed"] = mirrored
    rigorous = None
    if refine_board is not None:
        sol, rigorous = _refine_board(obs, sol, cb, img, mask, obj, lossf, refine_board, board_sigma_z, image_sigma,
                                      max_iterations)
    result = _make_result(obs, sol, init_rec, rigorous, dict(
        model=model_name,
        distortion=list(dist_terms),
        skew=skew,
        fix_aspect=fix_aspect,
        fix_principal_point=fix_principal_point,
        fix=list(fix),
        init=init,
        refine_board=refine_board,
        board_sigma_z=board_sigma_z,
        loss=loss,
        loss_scale=loss_scale,
        # (the values a start holds: a parameter that is not estimated keeps its start value, and the file
        # said nowhere where e.g. k3 = 0.1 of distortion k1,k2 came from)
        **({"start": {k: float(v) for k, v in start.items()}} if start else {}),
    ), hfit)
    rests = init_rec.get("principal_lines_parallel", {}).get("warning")  # (first: the result rests on a hold)
    result.warnings = ([rests] if rests else []) + result.warnings + aspect + range_bound_warnings(
        lens, result.camera.params, result.free_names, result.std)
    return result


def _on_bound_error(problem, state, opts, lens, cb, exc: ConvergenceError) -> ConvergenceError:
    """``exc`` (singular normal equations) with the free parameters that ran onto a bound of their
    range named: the Jacobian of a model often degenerates there (the double sphere's ``xi = 1`` with
    ``alpha = 1`` ties ``fx`` to ``xi``), and the bound, not the views, is then what to change."""
    sol = solve_bundle(problem, state, options=opts, raise_on_singular=False)
    free = [n for n, f in zip(lens.param_names, cb.free) if f]
    hit = lens.on_range_bound(sol.state.params[0], free)
    if not hit:
        return _narrow_field_error(sol, lens, cb, exc) if lens.family == "wide" else exc
    where = ", ".join(f"{n} = {b:g} (range [{lo:g}, {hi:g}])" for n, _, b, lo, hi in hit)
    return ConvergenceError(
        f"{exc.message}, at a solution where {where} reached the bound of its range (model {lens.name})",
        hint="calibrate from another start (or from the default one) or with another model; if that bound is what "
             "the lens is, fix the parameter there")


#: A lens whose views reach at most this far off the axis [deg] is advised a perspective model too, when
#: the terms of a wide-angle model are not determined (a 25-degree lens: 12 degrees).
NARROW_FIELD_DEG = 45.0


def _narrow_field_error(sol: BundleSolution, lens, cb: CameraBlock, exc: ConvergenceError) -> ConvergenceError:
    """``exc`` (a wide-angle model's singular normal equations) with the parameters of the undetermined
    direction named (by their part in it, :func:`~planecal.solvers.bundle.null_participation`), the field
    the views reach and the remedy: the model's estimated terms but the one that takes the largest part,
    or a perspective model for a narrow field. A lens of 12 degrees' half field gives the double sphere's
    ``xi`` no curvature to measure against the focal length; that direction read "not determined: fx, fy"
    (the direction in pixel units). ``exc`` itself when the solution has no null direction or no
    distortion term takes part in it."""
    w = null_participation(sol.null_vector, sol.lm.system)
    cols = sol.problem.cam_cols[0]
    if w is None or len(w) < len(cols):
        return exc
    names = [lens.param_names[i] for i in cb.free_idx]
    part = np.abs(w[cols])
    order = [int(k) for k in np.argsort(-part) if part[k] > 0.1]
    terms = [n for n in names if n in lens.distortion_names]
    in_null = [names[k] for k in order if names[k] in terms]
    if not in_null:
        return exc
    rest = [n for n in terms if n != in_null[0]]
    p = sol.problem
    with np.errstate(all="ignore"):
        rays, valid = lens.unproject(sol.state.params[0], p.img[p.mask])
        rays = rays[valid]
        off = np.degrees(np.arccos(np.clip(rays[:, 2] / np.linalg.norm(rays, axis=1), -1.0, 1.0)))
    field = float(np.nanmax(off)) if np.any(np.isfinite(off)) else float("nan")
    seen = f"; the views reach {field:.0f} degrees off the axis" if np.isfinite(field) else ""
    narrow = np.isfinite(field) and field < NARROW_FIELD_DEG
    why = (f", a field too narrow to tell {in_null[0]} from the focal length" if narrow else "")
    fewer = f'model="{lens.name}", distortion="{",".join(rest) or "none"}"'
    return ConvergenceError(
        f"the solution is not unique (singular normal equations): the views do not determine model {lens.name}'s "
        f"{', '.join(names[k] for k in order)} apart (they move the image together){seen}{why}",
        hint=f"estimate fewer terms (e.g. {fewer})"
             + (', or use a perspective model for a lens of this field (e.g. model="opencv5")' if narrow else
                ", or add views with the board near the edge of the lens's field"))


def _observations_hint(x) -> str:
    """What to pass :func:`calibrate` instead of ``x`` (not an :class:`Observations`)."""
    from ..observations import RigObservations

    if isinstance(x, RigObservations):
        return "these are a rig's views (several cameras): planecal.calibrate_rig(rig_observations)"
    if isinstance(x, str | os.PathLike):
        return f"read the file first: planecal.calibrate(planecal.Observations.load({str(x)!r}))"
    return ("build them with planecal.Observations.from_arrays(object_points, image_points, image_size) (per view "
            "an (N, 3) and an (N, 2) array, as cv2.calibrateCamera takes them), or planecal.detect_images(images, "
            "target)")


def _check_start_inside(lens, start: dict[str, float], dist_terms, fix) -> None:
    """Refuse a ``start`` value on a bound of its parameter's range for a parameter that is estimated:
    the optimiser cannot step beyond the bound, so it either stays there (a standard deviation without
    meaning) or its normal equations are singular, which would be reported as other parameters
    (fx, fy) not being determined. A parameter that is fixed (or not estimated) may sit on its bound."""
    for name, v in start.items():
        if name in fix or name not in lens.param_ranges or (name in lens.distortion_names and name not in dist_terms):
            continue
        lo, hi = lens.param_ranges[name]
        if v in (lo, hi):
            inside = lo + 0.01 * (hi - lo) if v == lo else hi - 0.01 * (hi - lo)
            example = f"{inside:g}" if np.isfinite(inside) else ("a larger value" if v == lo else "a smaller value")
            raise InputError(
                f"start: {name} = {v:g} is on the bound of its range [{lo:g}, {hi:g}] of model {lens.name!r}, and "
                f"{name} is estimated: the optimiser cannot step beyond the bound, so it would stay there or fail",
                hint=f"start {name} inside its range (e.g. {name}={example}), or keep it at {v:g}: "
                     f"fix={name!r} with that start")


def range_bound_warnings(lens, params, free_names, std: dict[str, float]) -> list[str]:
    """Warnings for the estimated parameters that ended on a bound of their range
    (:meth:`~planecal.models.base.CameraModel.on_range_bound`): the optimiser stopped there (steps
    beyond are rejected), so the result is not a minimum of the reprojection error and its standard
    deviation means nothing."""
    out = []
    for name, v, b, lo, hi in lens.on_range_bound(params, free_names, std):
        sd = std.get(name)
        out.append(f"{name} = {v:.6g} is on the bound {b:g} of its range [{lo:g}, {hi:g}] (model {lens.name}): the "
                   "optimiser stopped there, as steps beyond the range are rejected, so this is not a minimum of the "
                   "reprojection error" + (f" and the standard deviation of {name} (± {sd:.2g}) means nothing"
                                           if sd is not None and np.isfinite(sd) else "")
                   + ": calibrate from another start (or from the default one) or with another model; if "
                   f"{name} = {b:g} is what the lens is, fix it there")
    return out


def _without(args: dict, *keys: str) -> dict:
    return {k: v for k, v in args.items() if k not in keys}


def _strict_or_without_outliers(observations: Observations, args: dict, k_out: float | None,
                                strict: bool) -> CalibrationResult:
    """:func:`calibrate` with outlier rejection (``k_out``) and/or the ``strict`` check of the result."""
    def once(o):
        return calibrate(o, **args)

    result = once(observations) if k_out is None else reject_outliers_loop(once, observations, k_out)
    if strict:  # (the findings of the result's warnings: the same points, method and advice)
        rests = result.init.get("principal_lines_parallel", {})
        if rests.get("rests_on"):
            raise CriticalMotionError(f"strict: {rests['warning']}", rests["views"],
                                      "add views tilted about another axis, or drop strict to accept the result on "
                                      "the held values")
        obs = result.observations
        chosen = result.init.get("distortion_selection", {}).get("chosen")
        points = np.concatenate([v.image_points for v in obs.views])
        check_strict(findings(result.camera, result.std, result.covariance, result.free_names,
                              board_fraction=board_fraction(obs), points=points, method=result.method,
                              fewer=AUTO_FEWER if chosen is None else auto_fewer(chosen)), True)
    result.options = dict(result.options) | {"strict": strict}
    return result


def _usable_views(observations: Observations, min_views: int) -> tuple[Observations, dict[str, str]]:
    """The views :func:`check_views` keeps, at least ``min_views`` of them."""
    obs, dropped = check_views(observations)
    if len(obs) < min_views:
        left_out = f" ({len(dropped)} left out: " + "; ".join(f"{n}: {r}" for n, r in dropped.items()) + ")" \
            if dropped else ""
        raise InputError(
            f"calibration needs at least {min_views} views of the target, got {len(obs)}{left_out}",
            hint="add images showing the target in different orientations",
        )
    return obs, dropped


def _check_view_geometry(H, hfit, fs, obj, mask, names, min_views: int,
                         fix_principal_point: bool) -> CriticalMotionError | None:
    """Distinct board poses, and (principal point free) the critical-motion test of the principal
    lines (``fs``: the views' :func:`~planecal.solvers.principal_lines.foreshortening`).

    Returns the test's :class:`CriticalMotionError` (None where the lines intersect), not raised: parallel
    principal lines defeat the paper's closed form, not necessarily the camera model. Boards tilted about
    one axis parallel to the image plane by three or more different angles give parallel lines, yet
    determine the principal point (Sturm & Maybank 1999: only two plane orientations about the axis are
    critical; OpenCV recovers it exactly from such noise-free views). The caller raises it where the bundle
    does not determine the focal lengths and the principal point (:func:`_critical_unless_determined`).
    """
    check_distinct_poses(H, obj, mask, hfit.rms, names, min_views)
    # critical-motion test (independent of the initialisation method; also where the principal point is held:
    # the views then determine the focal lengths only through the held centre, which the result says)
    L = principal_lines(H)
    L = np.where((fs >= FRONTO_PARALLEL_THRESHOLD)[:, None], L, np.nan)
    try:
        principal_point_from_lines(L, names)
    except CriticalMotionError as exc:
        return exc
    return None


@contextlib.contextmanager
def _critical_if_failing(critical: CriticalMotionError | None, what: str = "the bundle adjustment"):
    """Raise ``critical`` (the principal-line test's error) where ``what`` (the initialisation or the bundle) fails
    on its views: the critical motion, not the failure it causes, is what to report."""
    try:
        yield
    except (ConvergenceError, DegenerateGeometryError) as exc:
        if critical is None or isinstance(exc, CriticalMotionError):
            raise
        raise CriticalMotionError(f"{critical.message}; {what} fails on them too ({exc.message})",
                                  critical.views, critical.hint) from exc


def _critical_unless_determined(critical: CriticalMotionError, sol: BundleSolution, lens,
                                image_size) -> dict:
    """``critical`` raised, unless the bundle ``sol`` determines the focal lengths and the principal point by the
    thresholds of the observability warnings (:data:`~planecal.solvers.observability.FOCAL_REL_STD` of the
    value, :data:`~planecal.solvers.observability.PP_REL_STD` of the image side): the record of the result's
    ``init["principal_lines_parallel"]`` then (the views, the test's message and those standard deviations).

    All boards parallel (one plane orientation) or tilted about one axis to only two orientations leave a
    direction of (fx, fy, cx, cy) undetermined, which shows in the bundle's standard deviations (fx 13 % for
    two orientations +-30 degrees about the image y axis, cy 10 % for six parallel boards tilted 45 degrees).
    """
    p = sol.state.params[0]
    std = sol.camera_std(0)
    free = set(lens.param_names[i] for i in sol.problem.cameras[0].free_idx) | {"fy"}  # (fy may be tied to fx)
    shown = {n: float(std[k]) for k, n in enumerate(_PINHOLE) if n in free}
    bad = [f"{_PINHOLE[k]} = {p[k]:.5g} +- {std[k]:.3g} px" for k in _undetermined_pinhole(p, std, image_size)
           if _PINHOLE[k] in free]
    if bad:
        raise CriticalMotionError(f"{critical.message}; nor does the bundle adjustment determine the camera from them: "
                                  f"{', '.join(bad)} (the views leave a direction of the focal lengths and the "
                                  "principal point free, as boards that are all parallel, or tilted about one axis "
                                  "to only two orientations, do)", critical.views, critical.hint)
    rec = {"views": list(critical.views), "test": critical.message, "std": shown,
           "note": "the principal lines of these views are parallel, so the paper's closed form cannot locate the "
                   "principal point, but the bundle adjustment determines it (and the focal lengths) from them"}
    held = _held_intrinsics(sol.problem.cameras[0])
    if held:
        # determined with some of fx, fy, cx, cy (or fy/fx) held: by the views, or only by the held values? The
        # holds' own checks (fixed_aspect_warnings, fixed_centre_warnings) free them and see no contradiction
        # where the freed problem is singular, so a wrong held value went unseen into the focal lengths (fy/fx
        # held at 1 for a true 1.005: fx 2 % off at 25 sigma; cx held 14 px off: fx 64 % off)
        try:
            free_fit = _released(sol)
        except (PlanecalError, np.linalg.LinAlgError):  # (a diagnostic: no failure of it fails the calibration)
            free_fit = None
        loose = []
        if free_fit is not None:
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                sd = np.asarray(free_fit.camera_std(0), dtype=np.float64)
            loose = [f"{_PINHOLE[k]} +- {sd[k]:.3g} px"
                     for k in _undetermined_pinhole(free_fit.state.params[0], sd, image_size)]
        if free_fit is None or loose:
            names = ", ".join(held)
            rec["rests_on"] = held
            rec["warning"] = (
                f"{critical.message.split(':')[0]}: the principal lines of views {', '.join(critical.views[:6])}"
                f"{', ...' if len(critical.views) > 6 else ''} are parallel, and without the held {names} these views "
                "do not determine the focal lengths and the principal point"
                + (f" (with them free: {', '.join(loose)})" if loose else "")
                + f": the result rests on the held {names}, which the views cannot check, and an error in them goes "
                "into the focal lengths with no sign in the residuals or the standard deviations; add views tilted "
                "about another axis (docs/methods/planar_dlt_bundle.md, 1.3)")
    return rec


_PINHOLE = ("fx", "fy", "cx", "cy")


def _undetermined_pinhole(p: np.ndarray, std: np.ndarray, image_size) -> list[int]:
    """Which of ``fx, fy, cx, cy`` (indices 0-3 of ``p``, ``std``) exceed the observability warnings'
    thresholds: :data:`~planecal.solvers.observability.FOCAL_REL_STD` of the focal length,
    :data:`~planecal.solvers.observability.PP_REL_STD` of the image side (a NaN std counts)."""
    limits = (FOCAL_REL_STD * abs(p[0]), FOCAL_REL_STD * abs(p[1]), PP_REL_STD * image_size[0],
              PP_REL_STD * image_size[1])
    return [k for k in range(4) if not std[k] <= limits[k]]


def _held_intrinsics(cb: CameraBlock) -> list[str]:
    """Which of ``fx, fy, cx, cy`` the camera block ``cb`` holds (``fy/fx`` for a fixed aspect ratio)."""
    tied = {dst for dst, _, _ in cb.ties}
    held = [n for i, n in enumerate(_PINHOLE) if not cb.free[i] and i not in tied]
    return held + (["fy/fx"] if 1 in tied else [])


def _released(sol: BundleSolution, max_iterations: int = 50) -> BundleSolution | None:
    """``sol``'s bundle solved once more with ``fx, fy, cx, cy`` all free (from its state; None if that has no
    redundancy)."""
    cb = sol.problem.cameras[0]
    free = cb.free.copy()
    free[:4] = True
    block = CameraBlock(cb.model, sol.state.params[0].copy(), free, [t for t in cb.ties if t[0] > 3])
    return resolve_with(sol, [block], max_iterations)


def _wide_start(lens, obj, img, mask, image_size, centre, dist_terms, fix_aspect, fix_principal_point,
                initial_camera, start, init_rec, fix=()) -> list[Start]:
    """The one start of a wide-angle model (its own initialisation, docs/methods/wide_angle.md)."""
    # terms not estimated, and terms named in fix, keep their neutral value (0; EUCM's beta 1) unless
    # started: one meaning of fix across models (the OpenCV models' closed forms start every term at
    # 0, as cv2's CALIB_FIX_K*), not the value the initialisation's profile fit took from the views
    held = {n: lens.neutral_values.get(n, 0.0) for n in lens.distortion_names if n not in dist_terms or n in fix}
    p0, R0, t0 = initialize_wide_camera(lens, obj, img, mask, image_size, centre if fix_principal_point
                                        else None, initial_camera, held | start, init_rec)
    starts = [Start(init_rec["method"], p0, R0, t0, {})]
    if fix_aspect and initial_camera is None and p0[0] != p0[1]:
        p0[1] = p0[0]
    for n, v in start.items():
        p0[lens.index(n)] = v
    return starts


def _solve_from_starts(problem, staged, cb, starts, lens, H, image_size, centre, names, obj, mask, fs_all,
                       max_iterations: int, *, grid: bool, held: dict[str, float] | None = None):
    """The best bundle solution over the starts (:func:`~planecal.solvers.multistart.best_start`).

    Each start is solved with the staged fallback (the problem ``staged()`` builds; None: no
    fallback) and mirrored poses unstuck; when
    none converges and ``grid``, a grid of focal lengths at the image centre is tried (with the
    values ``held``: the ``start`` values every start takes, those of fixed parameters among
    them); when that fails too, the first start's error is raised as one bundle reports it.

    Returns
    -------
    sol, won, rows, mirrored
        The solution, its start, the table of starts, the names of the views whose mirrored pose
        was fixed.
    """
    opts = LMOptions(max_iterations=max_iterations)
    labels = problem.param_labels(["camera"])
    built: dict[str, BundleProblem] = {}  # the staged problem, once a start needed it

    def state_of(x):
        if isinstance(x, BundleSolution):
            return x.state
        return BundleState([cb.apply_ties(x.p0.copy())], np.eye(3)[None], np.zeros((1, 3)), x.R0.copy(),
                           x.t0.copy(), np.zeros((0, 3)))

    def staged_solve(x, opts_x):
        """The staged route from start ``x`` (the problem ``staged()`` builds, then everything), or None
        where it does not converge."""
        if "problem0" not in built:
            built["problem0"] = staged()
        pre = solve_bundle(built["problem0"], state_of(x), options=opts_x, raise_on_singular=False)
        if pre.rank_ok and np.isfinite(problem.cost(pre.state)):
            again = solve_bundle(problem, pre.state, options=opts_x, raise_on_singular=False, param_labels=labels)
            if again.lm.converged and again.rank_ok:
                return again
        return None

    def solve(x, iterations):
        # (near the minimum a step is evaluated by its linearisation: LMOptions.linearize_steps)
        opts_x = LMOptions(max_iterations=iterations or max_iterations, linearize_steps=True)
        try:
            sol = solve_bundle(problem, state_of(x), options=opts_x, raise_on_singular=False, param_labels=labels)
        except (PlanecalError, np.linalg.LinAlgError):  # (diverged to inf/NaN)
            if iterations is not None or staged is None or isinstance(x, BundleSolution):
                raise
            sol = None
        if iterations is None and staged is not None and not isinstance(x, BundleSolution) \
                and (sol is None or not (sol.lm.converged and sol.rank_ok)):
            again = staged_solve(x, opts_x)
            if again is not None:
                x.rec["staged"] = True
                return again
        if sol is None:
            raise ConvergenceError("the bundle adjustment diverged from this start")
        return sol

    flips: dict[int, list[str]] = {}

    def finish(sol):
        fixed_views: list[str] = []
        for _round in range(3):  # a fixed pose changes the intrinsics, which may free further views
            if not (sol.lm.converged and sol.rank_ok):
                break
            flipped = _unstick_mirrored_poses(problem, sol, obj, mask)
            if not flipped:
                break
            fixed_views += [names[i] for i in flipped]
            sol = solve(sol, None)
        flips[id(sol)] = fixed_views
        return sol

    sol, won, rows = best_start(starts, solve, finish, lambda x: problem.cost(x.state), image_size)
    if sol is not None and staged is not None and (not firm_solution(sol) or flips.get(id(sol))):
        # (weak data, or views that had stuck in their mirrored poses: the signs of a rugged cost)
        sol, won = _continuation(sol, won, rows, problem, staged_solve, finish,
                                 LMOptions(max_iterations=max_iterations, linearize_steps=True))
    if sol is None and grid:
        # no closed-form start converged (weak data, strong distortion): focal lengths from 0.4 to
        # 2.5 image widths at the image centre, each with the staged fallback
        def grid_params(f):
            p = lens.default_params(f, f, centre[0], centre[1])
            for n, v in (held or {}).items():
                p[lens.index(n)] = v
            return p

        grid_starts = [Start(f"focal length {f:.0f} px (grid), principal point at the image centre", p,
                             *poses_from_homographies(lens.K_from_params(p), H), {"f": f})
                       for f in float(max(image_size)) * np.geomspace(0.4, 2.5, 6)
                       for p in [grid_params(f)]]
        sol, won_g, rows_g = best_start(grid_starts, solve, finish, lambda x: problem.cost(x.state), image_size)
        rows = rows + rows_g
        if sol is not None:
            won = won_g
    if sol is None:  # no start gave a usable solution: the first one's error, as one bundle reports it
        try:
            sol = solve_bundle(problem, state_of(starts[0].ready()), options=opts, param_labels=labels)
        except ConvergenceError as exc:  # singular normal equations: degenerate views? a parameter on its bound?
            raise _fronto_parallel_error(fs_all, names, exc.message) or _on_bound_error(
                problem, state_of(starts[0].ready()), opts, lens, cb, exc) from None
        _require_converged(sol, max_iterations, fs_all=fs_all, names=names)
        sol = finish(sol)
        _require_converged(sol, max_iterations)
        won = starts[0]
    return sol, won, rows, flips.get(id(sol))


def _continuation(sol, won, rows, problem, staged_solve, finish, opts):
    """On weak data (``sol`` not well determined, or views of it had stuck in their mirrored poses), the
    winning start once more by continuation: its
    first distortion term alone first (principal point held: the staged problem), then everything.

    The full bundle from a closed form can stop in a local minimum of the distortion terms that the
    lower-order model avoids: weak set 126 (51 views of 6-23 corners, k1 = -0.29) ended at RMS
    0.327 px from every start, where ``cv2.calibrateCamera`` and the bundle from the true camera
    reach 0.2885 px; the continuation reaches it too. The lower cost wins (by more than
    :data:`~planecal.solvers.multistart.SAME_COST`), recorded as a row of ``init["starts"]``.
    """
    cont = Start(f"{won.label}, with its first distortion term alone first", won.p0.copy(), won.R0, won.t0,
                 {"staged": True})
    row = {"start": cont.label, "intrinsics": [float(v) for v in cont.p0[:4]]}
    rows.append(row)
    try:
        alt = staged_solve(cont, opts)
        if alt is not None and alt.state.params[0][0] > 0 and alt.state.params[0][1] > 0:
            alt = finish(alt)
        else:
            alt = None
    except (PlanecalError, np.linalg.LinAlgError):
        alt = None
    if alt is None or not np.isfinite(problem.cost(alt.state)):
        row["status"] = "failed: the staged bundle did not converge"
        return sol, won
    c_alt, c_sol = problem.cost(alt.state), problem.cost(sol.state)
    row.update(cost=float(c_alt), rms=float(np.sqrt(np.sum(alt.residuals**2) / max(alt.problem.n_obs, 1))))
    if c_alt < c_sol * (1.0 - SAME_COST):
        for r in rows:
            if r.get("status") == "won":
                r["status"] = "refined"
        row["status"] = "won"
        return alt, cont
    row["status"] = "refined"
    return sol, won


def _check_focal_determined(sol: BundleSolution, fs_all, names) -> None:
    """Refuse a bundle that converged although every view is nearly fronto-parallel: the focal
    length is then only determined by the noise (e.g. fx = 13600 +- 6500 px for a true 800)."""
    f_std = sol.camera_std(0)[0] / abs(sol.state.params[0][0])
    if not f_std <= FRONTO_PARALLEL_MAX_F_STD:
        err = _fronto_parallel_error(fs_all, names, f"the focal length is not determined (fx = "
                                     f"{sol.state.params[0][0]:.4g} px, {100 * f_std:.0f} % standard deviation)")
        if err is not None:
            raise err


def _refine_board(obs: Observations, sol: BundleSolution, cb: CameraBlock, img, mask, obj, lossf, refine_board: float,
                  board_sigma_z: float | None, image_sigma: float | None, max_iterations: int):
    """The rigorous bundle (:func:`~planecal.solvers.bundle.refine_board_points`) from the solution ``sol``."""
    board, index = obs.board_index()
    p_fixed = sol.state.params[0]
    V = len(obs)

    def with_board(**board_kw) -> BundleProblem:
        return BundleProblem([CameraBlock(cb.model, p_fixed, cb.free, cb.ties)], np.zeros(V, dtype=np.int64),
                             np.arange(V), img, mask, obj, loss=lossf, **board_kw)

    sol, rigorous = refine_board_points(with_board, sol, board, pad_views(obs.views, index)[3], sigma=refine_board,
                                        sigma_z=board_sigma_z, image_sigma=image_sigma,
                                        max_iterations=max_iterations, names=["camera"])
    _require_converged(sol, max_iterations)
    return sol, rigorous


#: Parameters a ``start`` value turns into a start of its own (the poses follow from them).
_INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "skew")


def _starts(init, lens, H, obj, mask, names, image_size, centre, skew, fix_aspect, fix_pp, initial_camera,
            start, fix, rec, obs) -> list[Start]:
    """The starts of the bundle in order of preference (:mod:`planecal.solvers.multistart`).

    The user's first: ``initial_camera`` (``"given"``, its poses by planar PnP with its own model:
    :func:`_given_poses`), or the values of ``start``
    that name intrinsics (``"start"``, the other values from the first closed form); then every closed form
    that succeeds. ``start`` values of distortion terms, and of intrinsics named in ``fix``, are
    set in every start. When ``init``'s own closed form fails, ``rec["fallback"]`` names the first
    that succeeded and ``rec["fallback_reason"]`` why the others failed; when none succeeds and
    the user gave no start, :class:`DegenerateGeometryError` (the :class:`CriticalMotionError` of parallel
    principal lines where the principal-line test found them: :func:`_critical_if_failing`).
    """
    from .._errors import DegenerateGeometryError

    closed, errors = closed_form_starts(init, lens, H, obj, mask, names, image_size, centre, skew=skew,
                                        fix_aspect=fix_aspect, fix_pp=fix_pp)
    everywhere = {n: v for n, v in start.items() if n not in _INTRINSIC_NAMES or n in fix}
    own = {n: v for n, v in start.items() if n not in everywhere}
    def fixup(p0):
        p0 = p0.copy()
        for n, v in everywhere.items():
            p0[lens.index(n)] = v
        if fix_aspect:
            p0[1] = p0[0]
        return p0

    for s in closed:
        s.adjust(fixup)
    user = []
    if initial_camera is not None:
        p0 = express_in(initial_camera, lens.name, strict=False).params.copy()
        p0[[lens.index(n) for n in start]] = list(start.values())
        user.append(Start("given", p0, *_given_poses(lens, p0, H, obs)))
        rec["method"] = "given"
    elif own:
        if not closed:
            p0 = lens.default_params(1.0, 1.0, centre[0], centre[1])
            p0[:2] = own.get("fx", own.get("fy", focal_by_search(H, centre, image_size)))
        else:
            p0 = closed[0].ready().p0.copy()
        p0[[lens.index(n) for n in own]] = list(own.values())
        if fix_aspect and not {"fx", "fy"} <= set(own):  # the ratio is the start's only when it gives both
            p0[0] = p0[1] = own.get("fx", own.get("fy", p0[0]))
        user.append(Start("start", p0, *poses_from_homographies(lens.K_from_params(p0), H)))
    if not closed and not user:
        raise DegenerateGeometryError(
            "no closed-form initialisation succeeded (" + "; ".join(errors) + ")",
            hint="use views with more perspective (tilt the board 20-45 degrees in varied directions)",
        )
    if closed and closed[0].label != init:
        rec["fallback"] = closed[0].label
        rec["fallback_reason"] = "; ".join(errors)
    return user + closed


def _given_poses(lens, p0, H, obs: Observations) -> tuple[np.ndarray, np.ndarray]:
    """Poses ``R (V, 3, 3), t (V, 3)`` of the views ``obs`` for the camera the user gives (``p0``).

    Planar PnP with the camera's own model (:func:`~planecal.solvers.pnp.pnp_poses`). The poses of
    the homographies ``H`` of the detected points absorb the lens distortion: on a small board under
    k1 = -0.2 they were 5-25 degrees (up to 67) off with the exact intrinsics, and the bundle from
    the true camera did not converge (``sim.weak.weak_dataset(10)``). A view PnP cannot pose (or
    whose points this camera cannot unproject) keeps the pose of its homography; the others are PnP's.
    """
    R, t = poses_from_homographies(lens.K_from_params(p0), H)
    poses, _ = pnp_poses(Camera(lens.name, p0, obs.image_size), obs, strict=False)
    for i, pose in enumerate(poses):
        if pose is not None:
            R[i], t[i] = pose.R, pose.t
    return R, t


def mirrored_pose(R: np.ndarray, t: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The other planar pose of the two-fold ambiguity: the board normal reflected about the
    line of sight through the board centre, the centre itself kept in place.

    R, t: (V, 3, 3), (V, 3) ``cam_from_board``; centre: (V, 3) board centres (board frame).
    """
    c_cam = np.einsum("vij,vj->vi", R, centre) + t
    v = c_cam / np.linalg.norm(c_cam, axis=1, keepdims=True)
    # the rotation by pi about the line of sight, Q = 2 v v^T - I, maps the normal n to the
    # reflected 2 (n.v) v - n; it also turns the board in its plane by pi, which the
    # diag(-1, -1, 1) on the board side undoes (the corners keep their image positions)
    Q = 2.0 * v[:, :, None] * v[:, None, :] - np.eye(3)
    R2 = Q @ R @ np.diag([-1.0, -1.0, 1.0])
    t2 = c_cam - np.einsum("vij,vj->vi", R2, centre)
    return R2, t2


#: A view's mirrored pose is tried when, with the current intrinsics, it starts at most this factor
#: times the view's RMS (docs/weak_data.md). The mirrored start of a sound view of good data is
#: mostly 3x or more (of the 500-view benchmark set one view is within 2x, at 1.85x), of a view of
#: few points stuck in its mirrored minimum 0.5-2x: on the 200 weak sets of
#: ``benchmarks/bench_weak_data.py`` the trial moved 233 of 3200 candidate views, started at
#: 0.50-1.97x (seven at 1.6-1.97x), so a tighter factor would leave stuck views behind.
MIRROR_START_FACTOR = 2.0


def _unstick_mirrored_poses(problem: BundleProblem, sol: BundleSolution, obj, mask) -> list[int]:
    """Move views out of the mirrored planar solution.

    A pose started on the wrong side of the two-fold planar ambiguity is a local minimum
    that the bundle cannot leave (its residual may be only 1.5-3x the others'). Every view's
    mirrored pose is evaluated once with the current intrinsics; where it starts no worse than
    :data:`MIRROR_START_FACTOR` times the view's current RMS (or the view is far above the
    median), it is optimised with
    the intrinsics fixed and kept if it fits better. Returns the indices of the views changed.
    """
    st = sol.state
    n = np.maximum(mask.sum(1), 1)

    def view_rms(res):
        return np.sqrt(np.sum(np.sum(res * res, -1) * mask, 1) / n)

    rms = view_rms(sol.residuals)
    w = mask.astype(np.float64)
    centre = (obj * w[..., None]).sum(1) / np.maximum(w.sum(1), 1)[:, None]
    R2, t2 = mirrored_pose(st.R_f, st.t_f, centre)
    start = view_rms(problem.residuals(BundleState(st.params, st.R_c, st.t_c, R2, t2, st.board)))
    with np.errstate(invalid="ignore"):
        cand = np.flatnonzero((start < MIRROR_START_FACTOR * rms) | (rms > 3.0 * max(float(np.median(rms)), 1e-12)))
    if not len(cand):
        return []
    cb = problem.cameras[0]
    fixed = CameraBlock(cb.model, st.params[0], np.zeros(cb.model.n_params, dtype=bool))
    sub = BundleProblem([fixed], np.zeros(len(cand), dtype=np.int64), np.arange(len(cand)),
                        problem.img[cand], mask[cand], obj[cand])
    trial = solve_bundle(sub, BundleState(st.params, st.R_c, st.t_c, R2[cand], t2[cand], st.board),
                         options=LMOptions(max_iterations=50, linearize_steps=True), raise_on_singular=False)
    rms2 = np.sqrt(np.sum(np.sum(trial.residuals**2, -1) * mask[cand], 1) / n[cand])
    better = np.isfinite(rms2) & (rms2 < rms[cand] * (1.0 - 1e-6))
    if not better.any():
        return []
    idx = cand[better]
    st.R_f[idx] = trial.state.R_f[better]
    st.t_f[idx] = trial.state.t_f[better]
    return idx.tolist()


def check_distinct_poses(H, obj, mask, rms, names: Sequence[str], min_views: int) -> None:
    """At least ``min_views`` different board poses among the views.

    Two views show the same pose when their homographies map the board points of one of them
    to the same pixels within the noise: a homography fitted to N points with noise sigma
    predicts them with an RMS error of ``sigma sqrt(8/N)`` (8 parameters, 2N coordinates), so
    two fits of one pose differ by about ``sigma sqrt(16/N)``; views closer than 3 times that
    (sigma: the larger homography-fit RMS), or than 0.01 px (noise-free data), are one pose. Repeated images (or a board
    that did not move) add no information, and a calibration from fewer poses than
    ``min_views`` is degenerate (with the principal point fixed, e.g., the focal length of a
    fronto-parallel pose is undetermined, and the bundle would only fail to converge).
    At most ``min_views - 1`` passes, each vectorised over the views (on up to 16 of the
    reference view's points).

    Raises
    ------
    DegenerateGeometryError
        Naming the views that show the same pose.
    """
    from .._errors import DegenerateGeometryError

    H = np.asarray(H, dtype=np.float64)
    rms = np.asarray(rms, dtype=np.float64)
    remaining = np.arange(len(H))
    groups = []
    while len(remaining) and len(groups) < min_views - 1:  # views left after min_views - 1 groups: enough
        r = int(remaining[0])
        x = np.c_[obj[r][mask[r], :2], np.ones(int(mask[r].sum()))]
        n_pts = len(x)
        x = x[np.linspace(0, n_pts - 1, min(n_pts, 16)).astype(int)]  # the RMS over <= 16 of them estimates it
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            p = np.matmul(H[remaining], x.T).transpose(0, 2, 1)  # (views, points, 3); matmul, not einsum (30x)
            p = p[..., :2] / p[..., 2:]
            d = np.sqrt(np.mean(np.sum((p - p[0]) ** 2, -1), 1))
        tol = np.maximum(3.0 * np.maximum(rms[remaining], rms[r]) * np.sqrt(16.0 / max(n_pts, 1)), 0.01)
        same = d <= tol  # NaN (a degenerate homography): not the same
        same[0] = True
        groups.append(remaining[same])
        remaining = remaining[~same]
    if len(remaining) == 0 and len(groups) < min_views:
        desc = "; ".join(", ".join(names[i] for i in g[:4]) + (", ..." if len(g) > 4 else "") for g in groups)
        noise = f" (within the noise of their homography fits, RMS up to {np.max(rms):.3g} px)" \
            if np.max(rms) > 0.1 else ""
        raise DegenerateGeometryError(
            f"the {len(H)} views show only {len(groups)} different board pose(s) ({desc}){noise}: views of the "
            f"same pose count as one, and calibration needs at least {min_views} different poses",
            hint="move or tilt the board between images (in varied directions); do not repeat an image",
        )


def _fronto_parallel_error(fs_all, names, what: str):
    """A :class:`DegenerateGeometryError` explaining a failed bundle (``what``) when every view is
    nearly fronto-parallel (foreshortening ``fs_all`` below the principal-lines threshold), which
    more iterations cannot fix; None otherwise."""
    from .._errors import DegenerateGeometryError

    if fs_all is None:
        return None
    fs_all = np.asarray(fs_all, dtype=np.float64)
    if fs_all.size == 0 or not np.all(fs_all < FRONTO_PARALLEL_THRESHOLD):
        return None
    names = list(names)
    return DegenerateGeometryError(
        f"{what}: the views are degenerate: every view ({', '.join(names[:4])}{', ...' if len(names) > 4 else ''}) "
        f"is nearly fronto-parallel (perspective foreshortening at most {np.max(fs_all):.3g}, need "
        f"{FRONTO_PARALLEL_THRESHOLD}), so the focal length and the board distance are not determined separately",
        hint="add views with the board tilted by 20-45 degrees in varied directions",
    )


def _require_converged(sol: BundleSolution, max_iterations: int, *, fs_all=None, names=()) -> None:
    """Raise :class:`ConvergenceError` if the bundle did not converge, or
    :class:`DegenerateGeometryError` if that is because every view is nearly fronto-parallel."""
    if not sol.lm.converged and fs_all is not None:
        err = _fronto_parallel_error(fs_all, names, "the bundle adjustment did not converge")
        if err is not None:
            raise err
    if not sol.lm.converged:
        err = _drift_error(sol, max_iterations)
        if err is not None:
            raise err
    require_converged(sol.lm, "the bundle adjustment", hint="check the target size and the detections",
                      max_iterations=max_iterations,
                      rms=float(np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1))))


#: The cost "no longer falls" (:func:`_drift_error`) when its mean relative drop per iteration over the last
#: iterations is below this: the rational model on a synthetic 10-view set fell by 1.9e-5 per iteration at 12
#: and at 40 iterations (and ended in singular normal equations at 200), the rational model on OpenCV's fisheye
#: set by 7.5e-5 at 30 iterations, and converged at 50.
DRIFT_DROP = 3e-5


def _drift_error(sol: BundleSolution, max_iterations: int | None = None) -> ConvergenceError | None:
    """The bundle ran out of iterations while parameters the views do not tell apart (correlation above
    :data:`~planecal.solvers.observability.CORRELATION_LIMIT`, fx with fy aside) moved together. Names them;
    where the cost no longer falls (:data:`DRIFT_DROP` over the last iterations) it walks along the valley of
    the cost they leave, and the advice is fewer terms first (the rational model on OpenCV's left*.jpg: 200
    iterations in 16 s, then 400 in 26 s ending in singular normal equations; k1 with k4 at +0.99993), else
    more iterations first (a rich model that is still converging: the rational model on OpenCV's fisheye set
    stops at 30 iterations and converges at 50). None where the limit stopped it without such a pair (or the
    normal equations are singular)."""
    if sol.lm.stop != Stop.MAX_ITERATIONS or not sol.rank_ok:
        return None
    cb = sol.problem.cameras[0]
    free = [cb.model.param_names[i] for i in cb.free_idx]
    C = np.asarray(sol.camera_cov(0), dtype=np.float64)
    d = np.sqrt(np.maximum(np.diag(C), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        R = C / np.outer(d, d)
    pairs = [(free[i], free[j], float(R[i, j])) for i, j in zip(*np.triu_indices(len(free), 1))
             if {free[i], free[j]} != {"fx", "fy"} and np.isfinite(R[i, j]) and abs(R[i, j]) > CORRELATION_LIMIT]
    if not pairs:
        return None
    pairs.sort(key=lambda p: -abs(p[2]))
    rms = float(np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1)))
    lens = cb.model
    terms = [n for n in lens.distortion_names if n in free]
    strongest = next(((a, b) for a, b, _ in pairs if a in terms and b in terms), None)
    advice = []
    if strongest is not None:  # the estimated terms before the later one of the most correlated pair of terms
        later = max(strongest, key=lens.index)
        kept = [n for n in terms if lens.index(n) < lens.index(later)]
        if ("p1" in kept) != ("p2" in kept):
            kept = [n for n in kept if n not in ("p1", "p2")]
        model = f'model="{lens.name}", ' if lens.family == "wide" else ""  # (OpenCV's terms choose their model)
        advice.append(f'estimate fewer terms (e.g. {model}distortion="{",".join(kept) or "none"}")')
    kinds = {"distortion" if a in terms and b in terms else "cx" if "cx" in (a, b) else "cy" if "cy" in (a, b)
             else "focal" for a, b, _ in pairs}
    advice += [_ADVICE[k] for k in ("focal", "cx", "cy", "distortion") if k in kinds]
    shown = ", ".join(f"{a} with {b} ({r:+.5f})" for a, b, r in pairs[:4]) + (
        f" and {len(pairs) - 4} more pairs" if len(pairs) > 4 else "")
    h = np.asarray(sol.lm.history, dtype=np.float64)
    k = min(10, len(h) - 1)
    drop = float((h[-k - 1] - h[-1]) / (k * h[-1])) if k > 0 and h[-1] > 0 else float("nan")
    more = f"raise max_iterations={2 * max_iterations}" if max_iterations else "raise max_iterations"
    fell = f"the cost fell by {drop:.1e} per iteration over the last {k}" if np.isfinite(drop) else ""
    if np.isfinite(drop) and drop < DRIFT_DROP:
        return ConvergenceError(
            f"the bundle adjustment did not converge: {sol.lm.stop_reason} (RMS {rms:.3g} px), while parameters the "
            f"views do not tell apart moved together (correlation {shown}): it walks along the valley of the cost "
            f"they leave ({fell}), which more iterations are unlikely to end",
            hint="; or ".join(advice + [more]))
    return ConvergenceError(
        f"the bundle adjustment did not converge: {sol.lm.stop_reason} (RMS {rms:.3g} px; {fell or 'still falling'}"
        f"), with parameters the views do not tell apart (correlation {shown})",
        hint="; or ".join([more + " (the cost still falls)"] + advice))


def _make_result(obs, sol: BundleSolution, init_rec, rigorous, options, hfit) -> CalibrationResult:
    st = sol.state
    poses = [Pose(st.R_f[i], st.t_f[i]) for i in range(len(obs))]
    if sol.cov_frames is not None:
        pose_std = np.sqrt(np.maximum(np.einsum("eii->ei", sol.cov_frames), 0.0))
    else:
        pose_std = np.zeros((len(obs), 6))
    init_rec = dict(init_rec)
    if hfit is not None:
        init_rec["homography_rms"] = hfit.rms.tolist()
    result = result_from_bundle(obs, sol, poses=poses, pose_std=pose_std, init=init_rec, options=options)
    result.warnings = list(result.warnings) + edge_on_warnings(st.R_f, st.t_f, obs.views)
    if rigorous is not None:
        result.board = st.board.copy()
        result.board_std = sol.board_std()
        result.options["rigorous"] = rigorous
    return result
