"""Single-camera calibration from views of a planar target (Zhang Yong-jun et al. 2003).

Pipeline: per-view 2D-DLT homographies (normalised DLT + robust LM) -> initialisation by
principal lines (default; spec ``planar_dlt_bundle.md`` §3) or by Zhang's IAC closed form
(baselines.md B1) -> bundle adjustment of the intrinsics, distortion and every board pose
(Schur complement over the poses) -> optionally the rigorous bundle with the board points as
weighted unknowns (paper §3.2) -> standard deviations from the sigma0^2-scaled covariance.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._errors import ConvergenceError, InputError
from .._perf import single_threaded_blas
from ..geometry.homography import estimate_homographies
from ..geometry.pose import Pose
from ..models.base import get_model, model_for_terms
from ..models.camera import Camera
from ..models.convert import express_in
from ..observations import Observations
from ..optim.lm import LMOptions
from ..optim.loss import make_loss
from .bundle import BundleProblem, BundleSolution, BundleState, CameraBlock, camera_block, solve_bundle
from .plane_pose import poses_from_homographies
from .principal_lines import (
    FRONTO_PARALLEL_THRESHOLD,
    foreshortening,
    initialize_principal_lines,
    principal_lines,
    principal_point_from_lines,
)
from .results import CalibrationResult, result_from_bundle
from .zhang_iac import zhang_intrinsics

__all__ = ["calibrate", "select_model", "parse_terms", "DEFAULT_DISTORTION"]

#: The distortion terms estimated when neither terms nor a model are given (OpenCV's default).
DEFAULT_DISTORTION = ("k1", "k2", "p1", "p2", "k3")


def parse_terms(distortion: Sequence[str] | str | None) -> tuple[str, ...] | None:
    """Distortion term names from a list or a comma-separated string; None stays None.

    ``"none"`` (alone) is the empty list: a pure pinhole.
    """
    if distortion is None:
        return None
    if isinstance(distortion, str):
        if distortion.strip().lower() in ("", "none"):
            return ()
        return tuple(s.strip() for s in distortion.split(",") if s.strip())
    names = tuple(distortion)
    if not all(isinstance(n, str) for n in names):
        raise InputError(f"distortion terms must be names (strings), got {list(names)!r}")
    return names


def select_model(distortion: Sequence[str] | str | None, model: str | None = None) -> tuple[str, tuple[str, ...]]:
    """Lens model and estimated distortion terms for a ``distortion`` list and an optional model.

    ``distortion`` names terms of a registered model (OpenCV's ``k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3
    s4``, the paper's photogrammetric ``K1 K2 P1 P2``, Wei & Ma's ``k1p``, ...); ``"none"`` or an
    empty list is a pure pinhole; None means the model's default terms
    (:attr:`~planecal.models.CameraModel.default_terms`), and without a model
    :data:`DEFAULT_DISTORTION`. Without an explicit ``model`` the registry chooses the smallest
    model holding the terms (:func:`~planecal.models.base.model_for_terms`).

    Raises
    ------
    InputError
        A term listed twice, unknown, of another model than ``model``, or terms of several models.
    """
    names = parse_terms(distortion)
    if model is None:
        names = DEFAULT_DISTORTION if names is None else names
        _check_unique(names)
        return model_for_terms(names), names
    m = get_model(model)
    names = m.default_terms if names is None else names
    _check_unique(names)
    missing = [n for n in names if n not in m.distortion_names]
    if missing:
        raise InputError(
            f"model {model!r} has no term(s) {', '.join(missing)}",
            hint=f"its terms are {', '.join(m.distortion_names) or 'none'}",
        )
    return model, names


def _check_unique(names: tuple[str, ...]) -> None:
    if len(set(names)) != len(names):
        raise InputError(f"distortion terms listed twice: {', '.join(names)}")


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
    not fatal: the run goes on with the others. A board not in the plane Z = 0 is an error.
    ``where`` prefixes the messages (e.g. ``"camera 'left': "`` for a rig).

    Returns
    -------
    observations
        ``obs`` without the dropped views (the same object if none is dropped); the dropped
        names are appended to its ``skipped`` with their reasons in ``skipped_reasons``.
    dropped
        View name -> reason.
    """
    for v in obs.views:
        z = v.object_points[:, 2]
        scale = max(float(np.abs(v.object_points[:, :2]).max(initial=0.0)), 1.0)
        if np.abs(z).max(initial=0.0) > 1e-9 * scale:
            raise InputError(
                f"{where}view {v.name!r}: board points must lie in the plane Z = 0 (max |Z| = {np.abs(z).max():g})",
                hint="express the target in its own plane frame; for planes at known relative "
                "positions use the two-plane or classic calibration",
            )
    dropped = {v.name: p for v in obs.views if (p := view_problem(v)) is not None}
    if not dropped:
        return obs, {}
    keep = [i for i, v in enumerate(obs.views) if v.name not in dropped]
    out = obs.subset(keep)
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
    fix: Sequence[str] = (),
    init: str = "principal-lines",
    initial_camera: Camera | None = None,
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
        the paper's ``K1 K2 P1 P2``, Wei & Ma's ``k1p``); ``"none"`` for a pure pinhole; None
        (default): the model's default terms, or ``k1 k2 p1 p2 k3`` without a model. The other
        terms of the chosen model are fixed at zero.
    model
        Force a lens model (default: chosen from ``distortion``, see :func:`select_model`).
    skew
        Estimate the skew (default fixed at 0).
    fix_aspect
        Keep ``fy/fx`` at its initial value (1 unless ``initial_camera`` says otherwise).
    fix_principal_point
        Keep ``(cx, cy)`` at the image centre ``((W-1)/2, (H-1)/2)`` (or ``initial_camera``'s).
    fix
        Further parameter names to keep at their initial values.
    init
        ``"principal-lines"`` (the paper's method) or ``"zhang"`` (IAC closed form).
    initial_camera
        Start from these intrinsics instead of the closed-form initialisation (the poses are
        still computed from the homographies).
    refine_board
        A-priori sigma (board units, e.g. mm) of the board's design X, Y coordinates: runs
        the rigorous bundle with the board points as weighted unknowns.
    board_sigma_z
        A-priori sigma of the board's flatness (default: ``refine_board``).
    image_sigma
        A-priori sigma of the image points (pixels) that weights the board priors; default:
        sigma0 of the fixed-board solution.
    loss, loss_scale
        Robust loss (``linear``, ``huber``, ``cauchy``) and its scale in pixels.
    max_iterations
        Iteration limit of the bundle adjustment.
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
    obs, dropped = check_views(observations)
    if len(obs) < min_views:
        left_out = f" ({len(dropped)} left out: " + "; ".join(f"{n}: {r}" for n, r in dropped.items()) + ")" \
            if dropped else ""
        raise InputError(
            f"calibration needs at least {min_views} views of the target, got {len(obs)}{left_out}",
            hint="add images showing the target in different orientations",
        )
    if init not in ("principal-lines", "zhang"):
        raise InputError(f"unknown init {init!r}; use principal-lines or zhang")
    for name, val in (("--refine-board sigma", refine_board), ("--board-sigma-z", board_sigma_z),
                      ("--image-sigma", image_sigma)):
        if val is not None and not (np.isfinite(val) and val > 0):
            raise InputError(f"{name} must be a positive number, got {val}")
    model_name, dist_terms = select_model(distortion, model)
    lens = get_model(model_name)
    lossf = make_loss(loss, loss_scale)
    names = obs.names
    W, Hh = obs.image_size
    centre = np.array([(W - 1) / 2.0, (Hh - 1) / 2.0])

    obj, img, mask, _ = obs.padded(with_index=False)
    # a few robust LM iterations suffice for initial values (the bundle does the rest)
    hfit = estimate_homographies(obj[..., :2], img, mask, max_iter=3)
    H = hfit.H

    # critical-motion test (independent of the initialisation method)
    if not fix_principal_point:
        L = principal_lines(H)
        fs = foreshortening(H, obj, mask)
        L = np.where((fs >= FRONTO_PARALLEL_THRESHOLD)[:, None], L, np.nan)
        principal_point_from_lines(L, names)

    init_rec: dict = {"method": init}
    if dropped:
        init_rec["skipped_views"] = dict(dropped)
    if initial_camera is not None:
        p0 = express_in(initial_camera, model_name, strict=False).params.copy()
        K0 = lens.K_from_params(p0)
        R0, t0 = poses_from_homographies(K0, H)
        init_rec["method"] = "given"
    else:
        p0, R0, t0 = _initialise(init, lens, H, obj, mask, names, obs.image_size, centre, skew, fix_aspect,
                                 fix_principal_point, init_rec)
    if fix_aspect and initial_camera is None and p0[0] != p0[1]:
        p0[1] = p0[0]
    init_rec["params"] = p0.tolist()

    cb = camera_block(lens, p0, dist_terms, skew=skew, fix_aspect=fix_aspect,
                      fix_principal_point=fix_principal_point, fix=fix)
    free, ties = cb.free, cb.ties
    V = len(obs)
    state = BundleState([cb.apply_ties(p0.copy())], np.eye(3)[None], np.zeros((1, 3)), R0, t0, np.zeros((0, 3)))
    problem = BundleProblem([cb], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj, loss=lossf)
    opts = LMOptions(max_iterations=max_iterations)
    sol = solve_bundle(problem, state, options=opts, param_labels=problem.param_labels(["camera"]))
    _require_converged(sol, max_iterations)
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


def _require_converged(sol: BundleSolution, max_iterations: int) -> None:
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
    init_rec["homography_rms"] = hfit.rms.tolist()
    result = result_from_bundle(obs, sol, poses=poses, pose_std=pose_std, init=init_rec, options=options)
    if rigorous is not None:
        result.board = st.board.copy()
        result.board_std = sol.board_std()
        result.options["rigorous"] = rigorous
    return result
