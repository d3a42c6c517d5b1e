"""Single-camera calibration from views of a planar target (Zhang Yong-jun et al. 2003).

Pipeline: per-view 2D-DLT homographies (normalised DLT + robust LM) -> initialisation by
principal lines (default; spec ``planar_dlt_bundle.md`` §3) or by Zhang's IAC closed form
(baselines.md B1) -> bundle adjustment of the intrinsics, distortion and every board pose
(Schur complement over the poses) -> optionally the rigorous bundle with the board points as
weighted unknowns (paper §3.2) -> standard deviations from the sigma0^2-scaled covariance.
A wide-angle model (``family == "wide"``) replaces the homographies and the closed forms by its
own initialisation (:mod:`planecal.solvers.wide_init`, docs/methods/wide_angle.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._errors import ConvergenceError, InputError
from .._perf import single_threaded_blas
from .._util import check_bool, check_int
from ..geometry.homography import estimate_homographies
from ..geometry.pose import Pose
from ..models.base import get_model, model_for_terms
from ..models.camera import Camera
from ..models.convert import express_in
from ..observations import Observations
from ..optim.lm import LMOptions
from ..optim.loss import make_loss
from .bundle import BundleProblem, BundleSolution, BundleState, CameraBlock, camera_block, solve_bundle
from .model_choice import choose_model
from .plane_pose import poses_from_homographies
from .principal_lines import (
    FRONTO_PARALLEL_THRESHOLD,
    foreshortening,
    initialize_principal_lines,
    principal_lines,
    principal_point_from_lines,
)
from .results import CalibrationResult, result_from_bundle
from .wide_init import initialize_wide_camera
from .zhang_iac import zhang_intrinsics

__all__ = [
    "calibrate",
    "select_model",
    "parse_terms",
    "check_fix",
    "check_common_options",
    "API_NAMES",
    "DEFAULT_DISTORTION",
]

#: The distortion terms estimated when neither terms nor a model are given (OpenCV's default).
DEFAULT_DISTORTION = ("k1", "k2", "p1", "p2", "k3")


# How the option validators name the options in their messages: the API spelling by default;
# the CLI passes its flag names (planecal.cli.main.FLAG_NAMES).
API_NAMES = {
    "skew": "skew=True",
    "no_skew": "skew=False",
    "fix_aspect": "fix_aspect=True",
    "fix_principal_point": "fix_principal_point=True",
}


def _namer(names: dict[str, str] | None):
    words = API_NAMES | dict(names or {})
    return lambda key: words.get(key, key)


def parse_terms(
    distortion: Sequence[str] | str | None, *, names: dict[str, str] | None = None
) -> tuple[str, ...] | None:
    """Distortion term names from a sequence or a comma-separated string; None stays None.

    ``"none"`` (alone) or an empty sequence is the empty list, a pure pinhole; an empty string is
    an error (a typo, not a choice), and so is ``none`` combined with terms. ``names`` spells the
    options in the messages (see :data:`API_NAMES`).
    """
    n = _namer(names)
    if distortion is None:
        return None
    if isinstance(distortion, str):
        terms = [s.strip() for s in distortion.split(",") if s.strip()]
        if not terms:
            raise InputError(f"{n('distortion')} is empty",
                             hint="name the terms to estimate, e.g. k1,k2, or 'none' for a pure pinhole")
    else:
        terms = list(distortion)
        bad = [t for t in terms if not isinstance(t, str)]
        if bad:
            raise InputError(f"{n('distortion')} must name terms (strings), got {bad[0]!r}")
    if any(t.lower() == "none" for t in terms):
        if len(terms) > 1:
            raise InputError(
                f"{n('distortion')}: 'none' cannot be combined with other terms ({', '.join(terms)})",
                hint="give either 'none' (a pure pinhole) or the terms to estimate",
            )
        return ()
    out = tuple(terms)
    if len(set(out)) != len(out):
        raise InputError(f"distortion terms listed twice: {', '.join(out)}")
    return out


def select_model(
    distortion: Sequence[str] | str | None,
    model: str | None = None,
    *,
    names: dict[str, str] | None = None,
) -> tuple[str, tuple[str, ...]]:
    """Lens model and estimated distortion terms for a ``distortion`` list and an optional model.

    ``distortion`` names terms of a registered model (OpenCV's ``k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3
    s4``, the paper's photogrammetric ``K1 K2 P1 P2``, Wei & Ma's ``k1p``, ...) as a sequence or a
    comma-separated string (:func:`parse_terms`); None means the model's default terms
    (:attr:`~planecal.models.CameraModel.default_terms`), and without a model
    :data:`DEFAULT_DISTORTION`. Without an explicit ``model`` the registry chooses the smallest
    model holding the terms (:func:`~planecal.models.base.model_for_terms`).

    Raises
    ------
    InputError
        An empty or malformed list, a term listed twice, unknown, of another model than
        ``model``, or terms of several models.
    """
    terms = parse_terms(distortion, names=names)
    if model is None:
        terms = DEFAULT_DISTORTION if terms is None else terms
        return model_for_terms(terms), terms
    m = get_model(model)
    terms = m.default_terms if terms is None else terms
    missing = [t for t in terms if t not in m.distortion_names]
    if missing:
        raise InputError(
            f"model {model!r} has no term(s) {', '.join(missing)}",
            hint=f"its terms are {', '.join(m.distortion_names) or 'none'}",
        )
    return model, terms


def check_fix(
    param_names: Sequence[str],
    dist_terms: Sequence[str],
    fix: Sequence[str] | str,
    *,
    skew: bool,
    fix_aspect: bool,
    fix_principal_point: bool,
    names: dict[str, str] | None = None,
) -> tuple[str, ...]:
    """The names of ``fix`` (a sequence or a comma-separated string), checked against what is estimated.

    Fixing a parameter that is not estimated has no effect, so it is an error naming the
    option that already holds it: a distortion term not in ``distortion``, the skew without
    ``skew=True`` (and with it: a contradiction), ``cx``/``cy`` under ``fix_principal_point``,
    ``fy`` under ``fix_aspect`` (tied to ``fx``). Repeated names count once.
    """
    n = _namer(names)
    items = [s.strip() for s in fix.split(",") if s.strip()] if isinstance(fix, str) else list(fix)
    out: list[str] = []
    for f in items:
        if not isinstance(f, str):
            raise InputError(f"{n('fix')} must name parameters (strings), got {f!r}")
        if f in out:
            continue
        if f not in param_names:
            raise InputError(f"{n('fix')} {f}: the model has no parameter {f!r} (it has {', '.join(param_names)})")
        if f == "skew":
            if skew:
                raise InputError(f"{n('fix')} skew conflicts with {n('skew')}: the skew cannot be estimated and fixed",
                                 hint=f"to keep the skew at 0 use {n('no_skew')}, to estimate it drop {n('fix')} skew")
            raise InputError(f"{n('fix')} skew: the skew is not estimated (it is fixed at 0 without {n('skew')})",
                             hint=f"drop {n('fix')} skew")
        if f in ("cx", "cy") and fix_principal_point:
            raise InputError(f"{n('fix')} {f}: {f} is already fixed by {n('fix_principal_point')}",
                             hint=f"drop {n('fix')} {f}")
        if f == "fy" and fix_aspect:
            raise InputError(f"{n('fix')} fy conflicts with {n('fix_aspect')}: fy is tied to fx",
                             hint=f"to fix both focal lengths use {n('fix')} fx,fy without {n('fix_aspect')}")
        if f not in ("fx", "fy", "cx", "cy") and f not in dist_terms:
            raise InputError(
                f"{n('fix')} {f}: {f} is not estimated ({n('distortion')} {','.join(dist_terms) or 'none'}), "
                "so fixing it has no effect",
                hint=f"drop it from {n('fix')}, or add it to {n('distortion')} to hold it at its initial value",
            )
        out.append(f)
    return tuple(out)


def check_common_options(
    *,
    loss: str = "linear",
    loss_scale: float = 1.0,
    refine_board: float | None = None,
    board_sigma_z: float | None = None,
    image_sigma: float | None = None,
    max_iterations: int = 200,
    names: dict[str, str] | None = None,
) -> None:
    """Options shared by the bundle methods: types, ranges and options that need another one."""
    n = _namer(names)
    check_int(max_iterations, n("max_iterations"), minimum=1)
    for key, val in (("refine_board", refine_board), ("board_sigma_z", board_sigma_z),
                     ("image_sigma", image_sigma)):
        if val is None:
            continue
        if isinstance(val, bool) or not isinstance(val, int | float | np.integer | np.floating):
            raise InputError(f"{n(key)} must be a number, got {val!r}")
        if not (np.isfinite(val) and val > 0):
            raise InputError(f"{n(key)} must be a positive number, got {val}")
        if key != "refine_board" and refine_board is None:
            raise InputError(f"{n(key)} needs {n('refine_board')}: it weights the board priors of the rigorous bundle",
                             hint=f"add {n('refine_board')} SIGMA, or drop {n(key)}")
    if loss == "linear" and loss_scale != 1.0:
        raise InputError(f"{n('loss_scale')} needs a robust {n('loss')} (huber or cauchy): "
                         "the linear loss has no scale",
                         hint=f"add {n('loss')} huber, or drop {n('loss_scale')}")
    make_loss(loss, loss_scale)


MIN_BOARD_EXTENT = 1e-9
"""Smallest accepted extent of a view's board points (board units): smaller is a unit error
(and the normalisation of the homographies, ``1/extent``, overflows near 1e-300)."""


#: A view needs at least this many points (a homography has 8 degrees of freedom; 6 points leave
#: a little redundancy against a wrong corner).
MIN_VIEW_POINTS = 6


def view_problem(view) -> str | None:
    """Why a view cannot enter a planar calibration (None if it can).

    Fewer than :data:`MIN_VIEW_POINTS` points, or board points that span less than two
    directions (one row of a partly seen board: the homography, hence the pose, is then
    undetermined). The board points are exact design coordinates, so the test is strict: the
    second singular value of the centred board XY below 1e-6 of the first.
    """
    n = len(view)
    if n < MIN_VIEW_POINTS:
        return f"{n} points, at least {MIN_VIEW_POINTS} needed"
    xy = view.object_points[:, :2] - view.object_points[:, :2].mean(0)
    sv = np.linalg.svd(xy, compute_uv=False)
    if not sv[1] > 1e-6 * sv[0]:
        return "the points lie on one line of the board"
    return None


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
    dropped = {v.name: p for v in obs.views if (p := view_problem(v)) is not None}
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
        zero (at :attr:`~planecal.models.CameraModel.neutral_values`: EUCM's ``beta`` at 1).
    model
        Force a lens model (default: chosen from ``distortion``, see :func:`select_model`);
        ``"auto"`` calibrates the candidates of the perspective and the wide-angle families
        and keeps the one with the lowest held-out-view RMS
        (:func:`~planecal.solvers.model_choice.choose_model`).
    skew
        Estimate the skew (default fixed at 0).
    fix_aspect
        Keep ``fy/fx`` at its initial value (1 unless ``initial_camera`` says otherwise).
    fix_principal_point
        Keep ``(cx, cy)`` at the image centre ``((W-1)/2, (H-1)/2)`` (or ``initial_camera``'s).
    fix
        Further parameter names to keep at their initial values (a sequence or a
        comma-separated string). Each must be estimated otherwise: fixing a term that is not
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
        fits the others around them. With ``fix`` naming them they keep these values.
    refine_board
        A-priori sigma (board units, e.g. mm) of the board's design X, Y coordinates: runs
        the rigorous bundle with the board points as weighted unknowns.
    board_sigma_z
        A-priori sigma of the board's flatness (default: ``refine_board``; needs ``refine_board``).
    image_sigma
        A-priori sigma of the image points (pixels) that weights the board priors; default:
        sigma0 of the fixed-board solution (needs ``refine_board``).
    loss, loss_scale
        Robust loss (``linear``, ``huber``, ``cauchy``) and its scale in pixels (a scale other
        than 1 needs a robust loss).
    max_iterations
        Iteration limit of the bundle adjustment (an integer >= 1).
    min_views
        Minimum number of views (3 by default; 2 is accepted for experiments).

    Returns
    -------
    CalibrationResult

    Raises
    ------
    InputError
        Too few views or points, non-planar board, invalid option.
    CriticalMotionError
        The views form a critical motion sequence (principal point not observable).
    DegenerateGeometryError
        The initialisation fails on degenerate views.
    ConvergenceError
        Singular normal equations or no convergence.
    """
    if not isinstance(observations, Observations):
        raise InputError(f"expected Observations, got {type(observations).__name__}")
    if model == "auto":
        return choose_model(calibrate, observations, dict(
            distortion=distortion, skew=skew, fix_aspect=fix_aspect, fix_principal_point=fix_principal_point,
            fix=fix, init=init, initial_camera=initial_camera, start=start, refine_board=refine_board,
            board_sigma_z=board_sigma_z, image_sigma=image_sigma, loss=loss, loss_scale=loss_scale,
            max_iterations=max_iterations, min_views=min_views))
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
    obs, dropped = check_views(observations)
    if len(obs) < min_views:
        left_out = f" ({len(dropped)} left out: " + "; ".join(f"{n}: {r}" for n, r in dropped.items()) + ")" \
            if dropped else ""
        raise InputError(
            f"calibration needs at least {min_views} views of the target, got {len(obs)}{left_out}",
            hint="add images showing the target in different orientations",
        )
    lossf = make_loss(loss, loss_scale)
    names = obs.names
    W, Hh = obs.image_size
    centre = np.array([(W - 1) / 2.0, (Hh - 1) / 2.0])

    obj, img, mask, _ = obs.padded(with_index=False)
    # a wide-angle lens does not map the board by a homography: its own initialisation
    wide = lens.family == "wide"
    # a few robust LM iterations suffice for initial values (the bundle does the rest)
    hfit = None if wide else estimate_homographies(obj[..., :2], img, mask, max_iter=3)
    H = None if wide else hfit.H

    if not wide:  # (the wide-angle initialisation refuses its own degenerate view sets)
        check_distinct_poses(H, obj, mask, hfit.rms, names, min_views)
    # critical-motion test (independent of the initialisation method)
    if not fix_principal_point and not wide:
        L = principal_lines(H)
        fs = foreshortening(H, obj, mask)
        L = np.where((fs >= FRONTO_PARALLEL_THRESHOLD)[:, None], L, np.nan)
        principal_point_from_lines(L, names)

    init_rec: dict = {"method": init}
    if dropped:
        init_rec["skipped_views"] = dict(dropped)
    if wide:  # terms not estimated keep their neutral value (0; EUCM's beta 1) unless started
        held = {n: lens.neutral_values.get(n, 0.0) for n in lens.distortion_names if n not in dist_terms}
        p0, R0, t0 = initialize_wide_camera(lens, obj, img, mask, obs.image_size, centre if fix_principal_point
                                            else None, initial_camera, held | start, init_rec)
    elif initial_camera is not None:
        p0 = express_in(initial_camera, model_name, strict=False).params.copy()
        K0 = lens.K_from_params(p0)
        R0, t0 = poses_from_homographies(K0, H)
        init_rec["method"] = "given"
    else:
        p0, R0, t0 = _initialise(init, lens, H, obj, mask, names, obs.image_size, centre, skew, fix_aspect,
                                 fix_principal_point, init_rec)
    if fix_aspect and initial_camera is None and p0[0] != p0[1]:
        p0[1] = p0[0]
    for n, v in start.items():
        p0[lens.index(n)] = v
    init_rec["params"] = p0.tolist()

    cb = camera_block(lens, p0, dist_terms, skew=skew, fix_aspect=fix_aspect,
                      fix_principal_point=fix_principal_point, fix=fix)
    free, ties = cb.free, cb.ties
    V = len(obs)
    state = BundleState([cb.apply_ties(p0.copy())], np.eye(3)[None], np.zeros((1, 3)), R0, t0, np.zeros((0, 3)))
    problem = BundleProblem([cb], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj, loss=lossf)
    opts = LMOptions(max_iterations=max_iterations)
    fs_all = None if wide else foreshortening(H, obj, mask)  # (the fronto-parallel diagnosis needs homographies)
    try:
        sol = solve_bundle(problem, state, options=opts, param_labels=problem.param_labels(["camera"]))
    except ConvergenceError as exc:  # singular normal equations: degenerate views?
        raise _fronto_parallel_error(fs_all, names, exc.message) or exc from None
    _require_converged(sol, max_iterations, fs_all=fs_all, names=names)
    fixed_views: list[str] = []
    for _round in range(3):  # a fixed pose changes the intrinsics, which may free further views
        flipped = _unstick_mirrored_poses(problem, sol, obj, mask)
        if not flipped:
            break
        fixed_views += [names[i] for i in flipped]
        sol = solve_bundle(problem, sol.state, options=opts, param_labels=problem.param_labels(["camera"]))
        _require_converged(sol, max_iterations)
    if fixed_views:
        init_rec["mirrored_poses_fixed"] = fixed_views
    rigorous = None
    if refine_board is not None:
        sz = refine_board if board_sigma_z is None else board_sigma_z
        isig = sol.sigma0 if image_sigma is None else image_sigma
        isig = max(isig, 1e-6)
        board, index = obs.board_index()
        pidx = np.full(mask.shape, -1, dtype=np.int64)
        for i, ix in enumerate(index):
            pidx[i, : len(ix)] = ix
        cb2 = CameraBlock(lens, sol.state.params[0], free, ties)
        problem2 = BundleProblem(
            [cb2],
            np.zeros(V, dtype=np.int64),
            np.arange(V),
            img,
            mask,
            obj,
            point_index=pidx,
            board=board,
            board_sigma=np.array([refine_board, refine_board, sz]),
            image_sigma=isig,
            loss=lossf,
        )
        st = sol.state
        st = BundleState(st.params, st.R_c, st.t_c, st.R_f, st.t_f, board.copy())
        sol = solve_bundle(problem2, st, options=LMOptions(max_iterations=max_iterations),
                           param_labels=problem2.param_labels(["camera"]))
        _require_converged(sol, max_iterations)
        rigorous = {"board_sigma": [refine_board, refine_board, sz], "image_sigma": isig}
    return _make_result(obs, sol, init_rec, rigorous, dict(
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
    ), hfit)


def _plausible(f: float, pp, image_size) -> bool:
    """Initial values worth starting from: f > 0 and the principal point within the image +/- 50 %."""
    W, H = image_size
    return bool(f > 0 and -0.5 * W <= pp[0] <= 1.5 * W and -0.5 * H <= pp[1] <= 1.5 * H)


def focal_by_search(H, pp, image_size) -> float:
    """Focal length (px) minimising the non-orthonormality of ``K^-1 H`` over all views.

    The last-resort start for weak perspective and strong distortion, where the closed forms
    (eqs. 11/12, Zhang's IAC) have no positive solution: for ``K = [[f, 0, u0], [0, f, v0]]``
    the first two columns of ``K^-1 H`` must be orthogonal and of equal length; the mean of
    ``cos^2`` of their angle plus their squared relative length difference is minimised over a
    geometric grid of f from 0.2 to 5 image widths, then refined by golden-section search.
    """
    H = np.asarray(H, dtype=np.float64)
    W, Hh = image_size

    def score(f):
        Kinv = np.array([[1.0 / f, 0.0, -pp[0] / f], [0.0, 1.0 / f, -pp[1] / f], [0.0, 0.0, 1.0]])
        M = Kinv @ H
        a, b = M[:, :, 0], M[:, :, 1]
        na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        cos = np.sum(a * b, 1) / (na * nb)
        rel = (na - nb) / (na + nb)
        return float(np.mean(cos * cos + rel * rel))

    base = float(max(W, Hh))
    grid = base * np.geomspace(0.2, 5.0, 61)
    vals = [score(f) for f in grid]
    k = int(np.argmin(vals))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = np.log(lo), np.log(hi)
    for _ in range(40):  # golden section in log f
        c, d = b - g * (b - a), a + g * (b - a)
        if score(np.exp(c)) < score(np.exp(d)):
            b = d
        else:
            a = c
    return float(np.exp(0.5 * (a + b)))


def _initialise(init, lens, H, obj, mask, names, image_size, centre, skew, fix_aspect, fix_pp, rec):
    """Closed-form initial intrinsics and poses, with a fallback chain.

    ``principal-lines`` (the paper) -> the same with the principal point at the image centre
    (eq. 11/12 only; the choice OpenCV always makes) -> Zhang's IAC -> a 1-D search for f at the
    centre (:func:`focal_by_search`); ``zhang`` -> principal lines -> centre -> search. Weak
    perspective (nearly fronto-parallel views) and strong distortion can make one closed form
    fail or give implausible values; a fallback is recorded in ``rec["fallback"]``. Critical
    motion sequences are detected before and are not "fallen back" from.
    """
    from .._errors import DegenerateGeometryError

    def by_lines(fixed):
        pl = initialize_principal_lines(H, obj, mask, names, fixed_pp=fixed)
        if not _plausible(pl.f, pl.pp, image_size):
            raise DegenerateGeometryError(
                f"principal lines give implausible initial values (f = {pl.f:.1f}, pp = {pl.pp.round(1).tolist()})"
            )
        p0 = lens.default_params(pl.f, pl.f, pl.pp[0], pl.pp[1])
        rec.update(f=pl.f, pp=pl.pp.tolist(), s_min=pl.s_min, lines_used=[n for n, u in zip(names, pl.used) if u])
        return p0, pl.R, pl.t

    def by_zhang():
        K0 = zhang_intrinsics(H, image_size, skew=skew, fix_aspect=fix_aspect)
        if fix_pp:
            K0[0, 2], K0[1, 2] = centre
        if not _plausible(min(K0[0, 0], K0[1, 1]), K0[:2, 2], image_size):
            raise DegenerateGeometryError(f"Zhang's closed form gives implausible intrinsics {K0.round(1).tolist()}")
        p0 = lens.default_params(K0[0, 0], K0[1, 1], K0[0, 2], K0[1, 2])
        if skew:
            p0[4] = K0[0, 1]
        R0, t0 = poses_from_homographies(lens.K_from_params(p0), H)
        rec.update(K=K0.tolist())
        return p0, R0, t0

    def by_search():
        f = focal_by_search(H, centre, image_size)
        p0 = lens.default_params(f, f, centre[0], centre[1])
        R0, t0 = poses_from_homographies(lens.K_from_params(p0), H)
        rec.update(f=f, pp=list(centre))
        return p0, R0, t0

    search = ("focal length by a 1-D search, principal point at the image centre", by_search)
    steps = {
        "principal-lines": [("principal-lines", lambda: by_lines(centre if fix_pp else None)),
                            ("principal point at the image centre", lambda: by_lines(centre)),
                            ("zhang", by_zhang), search],
        "zhang": [("zhang", by_zhang),
                  ("principal-lines", lambda: by_lines(centre if fix_pp else None)),
                  ("principal point at the image centre", lambda: by_lines(centre)), search],
    }[init]
    errors = []
    for label, fn in steps:
        try:
            out = fn()
        except DegenerateGeometryError as exc:
            errors.append(f"{label}: {exc.message}")
            continue
        if errors:
            rec["fallback"] = label
            rec["fallback_reason"] = "; ".join(errors)
        return out
    raise DegenerateGeometryError(
        "no closed-form initialisation succeeded (" + "; ".join(errors) + ")",
        hint="use views with more perspective (tilt the board 20-45 degrees in varied directions)",
    )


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


def _unstick_mirrored_poses(problem: BundleProblem, sol: BundleSolution, obj, mask) -> list[int]:
    """Move views out of the mirrored planar solution.

    A pose started on the wrong side of the two-fold planar ambiguity is a local minimum
    that the bundle cannot leave (its residual may be only 1.5-3x the others'). Every view's
    mirrored pose is evaluated once with the current intrinsics; where it starts no worse than
    1.1x the view's current RMS (or the view is far above the median), it is optimised with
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
        cand = np.flatnonzero((start < 1.1 * rms) | (rms > 3.0 * max(float(np.median(rms)), 1e-12)))
    if not len(cand):
        return []
    cb = problem.cameras[0]
    fixed = CameraBlock(cb.model, st.params[0], np.zeros(cb.model.n_params, dtype=bool))
    sub = BundleProblem([fixed], np.zeros(len(cand), dtype=np.int64), np.arange(len(cand)),
                        problem.img[cand], mask[cand], obj[cand])
    trial = solve_bundle(sub, BundleState(st.params, st.R_c, st.t_c, R2[cand], t2[cand], st.board),
                         options=LMOptions(max_iterations=50), raise_on_singular=False)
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
        raise ConvergenceError(
            f"the bundle adjustment did not converge: {sol.lm.stop_reason} "
            f"(RMS {np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1)):.3g} px)",
            hint="check the target size and the detections, or raise --max-iterations",
        )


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
    if rigorous is not None:
        result.board = st.board.copy()
        result.board_std = sol.board_std()
        result.options["rigorous"] = rigorous
    return result
