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
from ..geometry.homography import estimate_homographies
from ..geometry.pose import Pose
from ..models.base import get_model
from ..models.camera import Camera
from ..models.opencv import OPENCV_DIST_NAMES
from ..observations import Observations
from ..optim.lm import LMOptions
from ..optim.loss import make_loss
from .bundle import BundleProblem, BundleSolution, BundleState, CameraBlock, solve_bundle
from .plane_pose import poses_from_homographies
from .principal_lines import initialize_principal_lines, principal_lines, principal_point_from_lines
from .results import CalibrationResult
from .zhang_iac import zhang_intrinsics

__all__ = ["calibrate", "select_model", "DEFAULT_DISTORTION", "PHOTOGRAMMETRIC_DIST_NAMES"]

DEFAULT_DISTORTION = ("k1", "k2", "p1", "p2", "k3")
PHOTOGRAMMETRIC_DIST_NAMES = ("K1", "K2", "P1", "P2")


def select_model(distortion: Sequence[str] | str | None, model: str | None = None) -> tuple[str, tuple[str, ...]]:
    """Lens model and estimated distortion terms for a ``--distortion`` list.

    ``distortion`` names OpenCV terms (``k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4``) or the paper's
    photogrammetric terms (``K1 K2 P1 P2``); ``"none"`` or an empty list is a pure pinhole.
    Without an explicit ``model`` the smallest model holding the terms is chosen
    (pinhole, opencv5, opencv8, opencv12, photogrammetric).
    """
    if distortion is None:
        distortion = DEFAULT_DISTORTION
    if isinstance(distortion, str):
        distortion = [] if distortion.strip().lower() in ("", "none") else [
            s.strip() for s in distortion.split(",") if s.strip()
        ]
    names = tuple(distortion)
    if len(set(names)) != len(names):
        raise InputError(f"distortion terms listed twice: {', '.join(names)}")
    if any(n in PHOTOGRAMMETRIC_DIST_NAMES for n in names):
        bad = [n for n in names if n not in PHOTOGRAMMETRIC_DIST_NAMES]
        if bad:
            raise InputError(
                f"cannot mix the photogrammetric terms K1,K2,P1,P2 with OpenCV terms {', '.join(bad)}"
            )
        chosen = model or "photogrammetric"
    else:
        bad = [n for n in names if n not in OPENCV_DIST_NAMES]
        if bad:
            raise InputError(
                f"unknown distortion term(s) {', '.join(bad)}",
                hint="use k1,k2,p1,p2,k3 (OpenCV), k4,k5,k6 (rational), s1,s2,s3,s4 "
                "(thin prism), K1,K2,P1,P2 (photogrammetric) or none",
            )
        if model is None:
            top = max((OPENCV_DIST_NAMES.index(n) for n in names), default=-1)
            chosen = "pinhole" if top < 0 else "opencv5" if top < 5 else "opencv8" if top < 8 else "opencv12"
        else:
            chosen = model
    m = get_model(chosen)
    missing = [n for n in names if n not in m.param_names]
    if missing:
        raise InputError(f"model {chosen!r} has no term(s) {', '.join(missing)}")
    return chosen, names


def _check_planar(obs: Observations) -> None:
    for v in obs.views:
        z = v.object_points[:, 2]
        scale = max(float(np.abs(v.object_points[:, :2]).max(initial=0.0)), 1.0)
        if np.abs(z).max(initial=0.0) > 1e-9 * scale:
            raise InputError(
                f"view {v.name!r}: board points must lie in the plane Z = 0 (max |Z| = {np.abs(z).max():g})",
                hint="express the target in its own plane frame; for planes at known relative "
                "positions use the two-plane or classic calibration",
            )


def _labels(problem: BundleProblem, cam_names: list[str], frame_names: list[str] | None = None) -> list[str]:
    labels: list[str] = []
    for c, cb in enumerate(problem.cameras):
        prefix = f"{cam_names[c]}." if len(problem.cameras) > 1 else ""
        labels += [prefix + cb.model.param_names[i] for i in cb.free_idx]
    for c, cols in enumerate(problem.ext_cols):
        if cols is not None:
            labels += [f"{cam_names[c]}.{n}" for n in ("rx", "ry", "rz", "tx", "ty", "tz")]
    if problem.board_free:
        labels += [f"board[{j}].{a}" for j in range(problem.M) for a in "XYZ"]
    return labels


def calibrate(
    observations: Observations,
    *,
    distortion: Sequence[str] | str | None = DEFAULT_DISTORTION,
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
    max_iterations: int = 100,
    min_views: int = 3,
) -> CalibrationResult:
    """Calibrate one camera from views of a planar target.

    Parameters
    ----------
    observations
        Views of the target (board points in its plane ``Z = 0``; pixels).
    distortion
        Distortion terms to estimate (OpenCV names ``k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4``,
        or the paper's ``K1 K2 P1 P2``); ``"none"`` for a pure pinhole. The other terms of the
        chosen model are fixed at zero.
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
    obs = observations
    if len(obs) < min_views:
        raise InputError(
            f"calibration needs at least {min_views} views of the target, got {len(obs)}",
            hint="add images showing the target in different orientations",
        )
    small = [v.name for v in obs.views if len(v) < 4]
    if small:
        raise InputError(f"views {', '.join(small)} have fewer than 4 points")
    if init not in ("principal-lines", "zhang"):
        raise InputError(f"unknown init {init!r}; use principal-lines or zhang")
    _check_planar(obs)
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
        from .principal_lines import FRONTO_PARALLEL_THRESHOLD, foreshortening

        L = principal_lines(H)
        fs = foreshortening(H, obj, mask)
        L = np.where((fs >= FRONTO_PARALLEL_THRESHOLD)[:, None], L, np.nan)
        principal_point_from_lines(L, names)

    init_rec: dict = {"method": init}
    if initial_camera is not None:
        p0 = lens.default_params(*initial_camera.params[:4])
        p0[4] = initial_camera.params[4]
        common = [n for n in initial_camera.param_names[5:] if n in lens.param_names]
        for n in common:
            p0[lens.index(n)] = initial_camera.params[initial_camera.lens.index(n)]
        K0 = lens.K_from_params(p0)
        R0, t0 = poses_from_homographies(K0, H)
        init_rec["method"] = "given"
    elif init == "principal-lines":
        pl = initialize_principal_lines(H, obj, mask, names, fixed_pp=centre if fix_principal_point else None)
        p0 = lens.default_params(pl.f, pl.f, pl.pp[0], pl.pp[1])
        R0, t0 = pl.R, pl.t
        init_rec.update(
            f=pl.f,
            pp=pl.pp.tolist(),
            s_min=pl.s_min,
            lines_used=[n for n, u in zip(names, pl.used) if u],
        )
    else:
        K0 = zhang_intrinsics(H, obs.image_size, skew=skew, fix_aspect=fix_aspect)
        if fix_principal_point:
            K0[0, 2], K0[1, 2] = centre
        p0 = lens.default_params(K0[0, 0], K0[1, 1], K0[0, 2], K0[1, 2])
        if skew:
            p0[4] = K0[0, 1]
        R0, t0 = poses_from_homographies(lens.K_from_params(p0), H)
        init_rec.update(K=K0.tolist())
    if fix_aspect and initial_camera is None and p0[0] != p0[1]:
        p0[1] = p0[0]
    init_rec["params"] = p0.tolist()

    # free-parameter mask
    free = np.zeros(lens.n_params, dtype=bool)
    free[[0, 1, 2, 3]] = True
    if skew:
        free[4] = True
    for n in dist_terms:
        free[lens.index(n)] = True
    if fix_principal_point:
        free[[2, 3]] = False
    for n in fix:
        free[lens.index(n)] = False
    ties = []
    if fix_aspect:
        free[1] = False
        ties.append((1, 0, p0[1] / p0[0]))

    cb = CameraBlock(lens, p0, free, ties)
    V = len(obs)
    state = BundleState([cb.apply_ties(p0.copy())], np.eye(3)[None], np.zeros((1, 3)), R0, t0, np.zeros((0, 3)))
    problem = BundleProblem([cb], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj, loss=lossf)
    opts = LMOptions(max_iterations=max_iterations)
    sol = solve_bundle(problem, state, options=opts, param_labels=_labels(problem, ["camera"]))
    _require_converged(sol, max_iterations)
    rigorous = None
    if refine_board is not None:
        if not (refine_board > 0):
            raise InputError(f"--refine-board sigma must be positive, got {refine_board}")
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
                           param_labels=_labels(problem2, ["camera"]))
        _require_converged(sol, max_iterations)
        rigorous = {"board_sigma": [refine_board, refine_board, sz], "image_sigma": isig}
    return _make_result(obs, sol, lens, dist_terms, init_rec, rigorous, dict(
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


def _require_converged(sol: BundleSolution, max_iterations: int) -> None:
    if not sol.lm.converged:
        raise ConvergenceError(
            f"the bundle adjustment did not converge: {sol.lm.stop_reason} "
            f"(RMS {np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1)):.3g} px)",
            hint="check the target size and the detections, or raise --max-iterations",
        )


def _make_result(obs, sol: BundleSolution, lens, dist_terms, init_rec, rigorous, options, hfit) -> CalibrationResult:
    st = sol.state
    cam = Camera(lens.name, st.params[0], obs.image_size)
    std_vec = sol.camera_std(0)
    std = {n: float(s) for n, s in zip(lens.param_names, std_vec)}
    cb = sol.problem.cameras[0]
    free_names = [lens.param_names[i] for i in cb.free_idx]
    res = sol.residuals
    mask = sol.problem.mask
    sq = np.sum(res * res, -1)
    n_v = mask.sum(1)
    per_view = np.sqrt(np.sum(sq * mask, 1) / np.maximum(n_v, 1))
    rms = float(np.sqrt(np.sum(sq * mask) / max(mask.sum(), 1)))
    poses = [Pose(st.R_f[i], st.t_f[i]) for i in range(len(obs))]
    if sol.cov_frames is not None:
        pose_std = np.sqrt(np.maximum(np.einsum("eii->ei", sol.cov_frames), 0.0))
    else:
        pose_std = np.zeros((len(obs), 6))
    residuals = [res[i, : n_v[i]] for i in range(len(obs))]
    outliers = []
    thr = 3.0 * sol.sigma0
    if thr > 0:
        big = (np.abs(res).max(-1) > thr) & mask
        for i, k in zip(*np.nonzero(big)):
            outliers.append((obs.names[i], int(k), float(np.sqrt(sq[i, k]))))
    init_rec = dict(init_rec)
    init_rec["homography_rms"] = hfit.rms.tolist()
    result = CalibrationResult(
        camera=cam,
        std=std,
        free_names=free_names,
        covariance=sol.camera_cov(0),
        rms=rms,
        sigma0=sol.sigma0,
        redundancy=int(sol.problem.redundancy),
        view_names=obs.names,
        per_view_rms=per_view,
        poses=poses,
        pose_std=pose_std,
        residuals=residuals,
        iterations=sol.lm.iterations,
        converged=sol.lm.converged,
        stop_reason=sol.lm.stop_reason,
        init=init_rec,
        outliers=outliers,
        options=options,
    )
    if rigorous is not None:
        result.board = st.board.copy()
        result.board_std = sol.board_std()
        result.options["rigorous"] = rigorous
    return result
