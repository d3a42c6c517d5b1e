"""Rig calibration: :func:`calibrate_rig` (pipeline in :mod:`planecal.solvers.rig`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..._errors import InputError, PlanecalError
from ..._perf import single_threaded_blas
from ..._util import check_bool
from ...models.base import get_model
from ...observations import Observations, RigObservations, check_camera_name
from ...optim.lm import schur_covariance
from ...optim.loss import make_loss
from ..aspect import fixed_aspect_warnings, fixed_centre_warnings
from ..bundle import BundleProblem, BundleState, camera_block
from ..known_intrinsics import KnownIntrinsics, as_known_intrinsics, check_intrinsics_fit
from ..observability import Finding, check_strict, findings
from ..options import check_reject_outliers, fix_items
from ..outliers import reject_outliers as reject_outliers_loop
from ..plane_pose import relative_pose_average
from ..results import scatter_check
from ..single import calibrate, check_common_options, check_fix, select_model
from .data import _as_rig, _per_camera, _prepare, _resolve_reference, bundle_views
from .initialise import initial_solution
from .pairing import PAIRING_FACTOR, PAIRING_FLOOR_PX
from .refine import (
    _known_block,
    camera_blocks,
    held_block,
    initial_state,
    propagate_held_intrinsics,
    refine_known_intrinsics,
    refine_rig_board,
    solve_rig_bundle,
)
from .results import RigResult, _make_result, _result_unrefined, rig_findings_args


def refuse_single_camera_choices(distortion, model) -> None:
    """``distortion='auto'`` and ``model='auto'`` (also for one camera of a mapping) choose the
    terms or the model of a single camera by held-out views (:mod:`planecal.solvers.model_choice`);
    a rig has no such choice: an :class:`InputError` saying what to give instead."""
    for arg, value, what, instead in (("distortion", distortion, "terms", "distortion='k1,k2'"),
                                      ("model", model, "model", "model='kb4'")):
        values = list(value.values()) if isinstance(value, Mapping) else [value]
        if any(isinstance(v, str) and v.strip().lower() == "auto" for v in values):
            raise InputError(f"{arg}='auto' is for a single camera (calibrate chooses its {what} from held-out "
                             f"views); a rig needs the {what} named",
                             hint=f"name {'them' if what == 'terms' else 'it'}, e.g. {instead}, or calibrate each "
                                  f"camera alone with {arg}='auto' and give the rig the {what} it chose")


@single_threaded_blas
def calibrate_rig(
    observations: RigObservations | Mapping[str, Observations],
    *,
    reference: str | None = None,
    method: str = "factorization",
    distortion: Sequence[str] | str | None | Mapping = None,
    model: str | None | Mapping = None,
    skew: bool | Mapping[str, bool] = True,
    fix_aspect: bool | Mapping[str, bool] = False,
    fix_principal_point: bool | Mapping[str, bool] = False,
    fix: Sequence[str] | Mapping = (),
    refine: bool | str = True,
    refine_board: float | None = None,
    board_sigma_z: float | None = None,
    image_sigma: float | None = None,
    loss: str = "linear",
    loss_scale: float = 1.0,
    max_iterations: int = 200,
    refine_mu: bool = True,
    intrinsics: Mapping[str, Any] | None = None,
    refine_intrinsics: bool = False,
    strict: bool = False,
    reject_outliers: float | None = None,
) -> RigResult:
    """Calibrate a multi-camera rig from views of a planar target (Ueshiba & Tomita 2003).

    Parameters
    ----------
    observations
        :class:`~planecal.observations.RigObservations`, or a dict camera name ->
        :class:`~planecal.observations.Observations` whose view names are frame ids (views
        with the same name are the same board pose). At least two cameras (one camera is
        :func:`planecal.calibrate`); each may see only some frames, as long as the
        camera-frame graph is connected.
    reference
        Camera whose frame is the rig frame (default: the first camera).
    method
        ``"factorization"`` (linear factorisation + growth, the paper's proposal) or ``"smz"``
        (per-camera Zhang + Sturm relative poses, the paper's baseline).
    distortion, model, skew, fix_aspect, fix_principal_point, fix
        Camera model options, as for :func:`planecal.solvers.single.calibrate`, for all
        cameras or as a dict camera name -> value (booleans must be ``bool``; ``fix`` is
        checked per camera by :func:`~planecal.solvers.single.check_fix`). Unlike the
        single-camera default, the skew is free by default (as in the paper).
    refine
        ``True`` (the method's default: ``"full"`` for the factorisation, ``"poses"`` for SMZ),
        ``"full"`` (all intrinsics, camera and board poses), ``"poses"`` (intrinsics fixed at
        the initial values; with SMZ each camera's calibration alone, whose covariance is
        propagated into the poses'), or ``False``/``"none"`` (return the initial solution).
    refine_board, board_sigma_z, image_sigma
        Rigorous mode: board points as weighted unknowns with a-priori sigma (board units); see
        :func:`~planecal.solvers.single.calibrate`.
    loss, loss_scale
        Robust loss (``linear``, ``huber``, ``cauchy``) and its scale (pixels).
    max_iterations
        Iteration limit of the joint refinement (200: from a poor linear estimate in a
        near-degenerate configuration, e.g. theta = 5 deg, LM may need over 100 iterations).
    refine_mu
        Refine the scale factors by the sigma_2 minimisation (docs/methods/factorization.md §4);
        False = Appendix B only.
    intrinsics
        Camera name -> intrinsics calibrated beforehand: a :class:`~planecal.models.Camera`, a
        :class:`~planecal.solvers.results.CalibrationResult`, a :class:`RigCamera`, a
        :class:`~planecal.solvers.known_intrinsics.KnownIntrinsics`, or the name of any camera
        file :func:`planecal.load_camera` reads (``camera.json``, an OpenCV YAML/XML,
        ``camchain.yaml:cam0``, ``rig.json:left``, ...). Those cameras keep their model and
        parameters (their model options must not be given per camera); the rig starts from
        per-view PnP poses averaged robustly over the visibility graph (docs/methods/factorization.md,
        "Rigs with known intrinsics"). The image size must be the camera's. Kept fixed, their
        covariance (when the source has one) is propagated into the poses' covariance
        (``options["held_covariance"]``; without one a warning says they are taken as exact).
    refine_intrinsics
        Refine the known intrinsics too (needs ``refine="full"``): they are the start and, when
        the source carries a covariance (planecal's results do), a Gaussian prior with that
        covariance, weighted by ``image_sigma`` (default: sigma0 of the solution with the
        intrinsics fixed). Without a covariance fx, fy, cx, cy and the terms that are not at
        their neutral value are refined freely.
    strict
        Refuse (:class:`~planecal.solvers.observability.UndeterminedError`) a result in which the
        views do not determine a parameter of a camera whose intrinsics are estimated (the
        findings the warnings name otherwise, docs/weak_data.md); needs a refinement.
    reject_outliers
        K >= 2.5 (in units of sigma0): remove, in every camera's views, the worst point with a
        residual coordinate above K sigma0 and solve again until none is left
        (:func:`~planecal.solvers.outliers.reject_outliers`); the result lists the points in
        ``removed_points``. Off (None) by default; needs a refinement.

    Returns
    -------
    RigResult
        ``options["intrinsics"]`` and :attr:`RigResult.fixed_intrinsics` say which cameras'
        intrinsics were known, fixed or refined, and with which prior.

    Raises
    ------
    InputError
        Invalid option, a camera that never sees the board (no views), too few points; an
        ``intrinsics`` entry for no camera of the rig, of another image size, that is no camera,
        or whose focal length is more than 3x off the one its views imply
        (:func:`~planecal.solvers.known_intrinsics.check_intrinsics_fit`).
    UnmatchedFramesError
        No frame name is shared between cameras.
    DisconnectedRigError
        The visibility graph is disconnected (lists the camera groups).
    DegenerateGeometryError
        The views do not determine the rig (too few or parallel board poses).
    ConvergenceError
        The joint refinement does not converge or its normal equations are singular.
    """
    args = dict(reference=reference, method=method, distortion=distortion, model=model, skew=skew,
                fix_aspect=fix_aspect, fix_principal_point=fix_principal_point, fix=fix, refine=refine,
                refine_board=refine_board, board_sigma_z=board_sigma_z, image_sigma=image_sigma, loss=loss,
                loss_scale=loss_scale, max_iterations=max_iterations, refine_mu=refine_mu, intrinsics=intrinsics,
                refine_intrinsics=refine_intrinsics)
    refuse_single_camera_choices(distortion, model)
    mode = _refine_mode(method, refine)
    strict = check_bool(strict, "strict")
    k_out = check_reject_outliers(reject_outliers)
    if k_out is not None or strict:
        return _strict_or_without_outliers(observations, args, k_out, strict, mode, refine)
    refine_mu = check_bool(refine_mu, "refine_mu")
    if refine_board is not None and mode != "full":
        raise InputError(f"board refinement needs the full joint refinement (refine='full'), not refine={refine!r}")
    check_common_options(loss=loss, loss_scale=loss_scale, refine_board=refine_board, board_sigma_z=board_sigma_z,
                         image_sigma=image_sigma, max_iterations=max_iterations)
    lossf = make_loss(loss, loss_scale)
    rig = _as_rig(observations)
    names = _camera_names(rig)
    _distinct_cameras(rig)
    ref_name = _resolve_reference(names, reference)
    ref = names.index(ref_name)
    refine_intrinsics = check_bool(refine_intrinsics, "refine_intrinsics")
    known = _known_intrinsics(intrinsics, rig, {"distortion": distortion, "model": model, "skew": skew,
                                                "fix_aspect": fix_aspect, "fix": fix,
                                                "fix_principal_point": fix_principal_point}, refine_intrinsics)
    opts, models = _camera_options(names, distortion, model, skew, fix_aspect, fix_principal_point, fix, known)
    _check_refine_intrinsics(refine_intrinsics, known, mode, refine)
    for n, k in known.items():  # (before any start: far-off intrinsics ended in singular normal equations)
        check_intrinsics_fit(k, rig.cameras[n], n)
    data = _prepare(rig)

    init, init_params = initial_solution(data, ref, method, opts, models, known, max_iterations, refine_mu)
    initial = _initial_record(init, names)

    blocks = camera_blocks(names, models, opts, known, init_params, mode)
    vc, vf, img, mask, obj, board = bundle_views(data, with_board=refine_board is not None)
    camera_free = np.ones(len(names), dtype=bool)
    camera_free[ref] = False
    if mode == "none":
        camera_free[:] = False
    state0 = initial_state(data, init, blocks)
    problem = BundleProblem(blocks, vc, vf, img, mask, obj, camera_free=camera_free,
                            frames_free=mode != "none", loss=lossf)
    options = _options_record(names, models, opts, known, method=method, reference=ref_name, refine=mode,
                              refine_board=refine_board, board_sigma_z=board_sigma_z, loss=loss,
                              loss_scale=loss_scale, refine_mu=refine_mu, refine_intrinsics=refine_intrinsics)
    if mode == "none":
        return _noted(_result_unrefined(data, problem, state0, names, ref_name, init, initial, options, method), data)

    sol = solve_rig_bundle(problem, state0, names, max_iterations)
    alone = _restart_misfit_cameras(sol, data, names, models, opts, known, init, ref, max_iterations) \
        if mode == "full" and method == "factorization" else {}
    sol = alone.pop(None, sol)
    # (a rig's fixed aspect is fy = fx: the linear start's ratio is not kept, and a rig has no start)
    aspect = fixed_aspect_warnings(sol, names, remedy="drop fix_aspect for that camera") \
        if any(opts["fix_aspect"]) and mode == "full" else []
    centred = [c for c, on in enumerate(opts["fix_principal_point"]) if on and names[c] not in known]
    if centred and mode == "full":  # (the test of a single camera's held centre, per camera)
        aspect += fixed_centre_warnings(sol, names, cameras=centred, remedy="drop fix_principal_point for that "
                                        "camera (the views determine its centre)")
    priors, prior_sigma = {}, 1.0
    if refine_intrinsics:  # stage 2: the known intrinsics free, from the stage-1 solution
        sol, priors, prior_sigma = refine_known_intrinsics(sol, blocks, known, names, options, image_sigma,
                                                           max_iterations, opts=opts, camera_free=camera_free,
                                                           loss=lossf)
    if refine_board is not None:  # stage 3: the board points as weighted unknowns
        sol, options["rigorous"] = refine_rig_board(sol, board, blocks, priors, prior_sigma, names, refine_board,
                                                    board_sigma_z, image_sigma, max_iterations,
                                                    camera_free=camera_free, loss=lossf)
    held_cov = _held_covariances(names, known, init, sol, mode, opts, refine_intrinsics)
    # the scatter over frames against the data's own covariance: not where the covariance carries more
    # than the views (held intrinsics' covariance, priors of known intrinsics, a refined board)
    scatter = ([], {}) if held_cov or priors or refine_board is not None else scatter_check(
        sol, sol.problem.param_labels(names)[: sol.problem.n_r], np.arange(sol.problem.n_r), names,
        held_cameras=[n for n in names if n in known and not refine_intrinsics])
    if held_cov:  # (the held intrinsics' own uncertainty in the poses' covariance)
        sol = propagate_held_intrinsics(sol, {c: hb for c, hb in held_cov.items()})
        options["held_covariance"] = {names[c]: {"names": [blk.model.param_names[i] for i in blk.free_idx],
                                                 "covariance": S.tolist(), "fix_aspect": bool(blk.ties)}
                                      for c, (blk, S) in held_cov.items()}
        for c in held_cov:
            if names[c] in known:
                options["intrinsics"][names[c]]["propagated"] = True
    held = _held_intrinsics(names, models, opts, known, sol, mode, method, refine_intrinsics)
    result = _noted(_make_result(data, sol, names, ref_name, init, initial, options, method, held=held,
                                 alone=alone), data)
    result.warnings += aspect + scatter[0]
    result.scatter_factors = scatter[1]
    if mode == "poses":
        _poses_mode_findings(result, data, names, models, opts, known, sol, method, lossf, held_cov)
    if not refine_intrinsics:
        result.warnings += _exact_intrinsics_warnings(names, known, held_cov)
    return result


def _held_covariances(names, known, init, sol, mode: str, opts: dict, refine_intrinsics: bool) -> dict:
    """Camera index -> (block with the held intrinsics free, their covariance) for every camera whose
    intrinsics the bundle held at an estimate with a covariance: given by ``intrinsics=`` and not
    refined (the source's covariance), or, with ``refine='poses'``, calibrated alone for the start
    (SMZ, the per-camera start: that calibration's covariance). The factorisation's linear start has
    none."""
    out = {}
    for c, n in enumerate(names):
        lens = sol.problem.cameras[c].model
        params = sol.state.params[c]
        if n in known:
            hb = None if refine_intrinsics else held_block(lens, params, known[n].cov_names, known[n].covariance)
        elif mode == "poses" and n in init.intrinsics_cov:
            cov_names, cov = init.intrinsics_cov[n]
            hb = held_block(lens, params, cov_names, cov, fix_aspect=opts["fix_aspect"][c])
        else:
            hb = None
        if hb is not None:
            out[c] = hb
    return out


def _exact_intrinsics_warnings(names, known, held_cov: dict) -> list[str]:
    """A warning for the cameras whose intrinsics were given without a covariance and kept fixed:
    the poses' standard deviations take them as exact."""
    bare = [n for c, n in enumerate(names) if n in known and c not in held_cov]
    if not bare:
        return []
    which = ", ".join(f"{n!r} ({known[n].source})" for n in bare)
    return [f"the intrinsics given for camera(s) {which} carry no covariance (standard deviations alone, without "
            "their correlations, cannot be propagated): the standard deviations of the camera and board poses, and "
            "the projection uncertainty, hold them exact and leave out their uncertainty, which can make them far too "
            "small; refine them with the rig's views (refine_intrinsics=True; command line --refine-intrinsics), "
            "or give intrinsics with a covariance (a planecal calibration result)"]


def _restart_misfit_cameras(sol, data, names, models, opts, known, init, ref: int, max_iterations: int) -> dict:
    """Cameras the bundle left in a wrong local minimum, restarted from their calibration alone.

    A camera grown from few frames (:func:`~planecal.solvers.rig.initialise._grow`: 3 frames, the
    closed form at 5 px RMS) can lead the bundle into a minimum where its intrinsics are wrong
    (cx 62 px for 660, its pose 270 mm off, at 0.92 px against the others' 0.28 px) while its views
    alone calibrate at 0.27 px. A camera (not the reference, not of known intrinsics) whose RMS in
    the rig exceeds :data:`~planecal.solvers.rig.pairing.PAIRING_FACTOR` times the median of the
    others' plus :data:`~planecal.solvers.rig.pairing.PAIRING_FLOOR_PX` is calibrated alone
    (:func:`~planecal.solvers.single.calibrate`, its model options); when its rig RMS exceeds the same
    factor times that RMS plus the floor, the bundle is solved again from the solution with that
    camera's intrinsics replaced by its calibration alone and its pose by the average over its
    views of the solved frames (the B2 average), and the lower cost wins. Recorded in
    ``init["how"]["cameras"]`` and ``init["restarts"]``.

    Returns
    -------
    dict
        Camera name -> its RMS alone (for :func:`~planecal.solvers.rig.pairing.pairing_warnings`),
        and under the key None the solution to keep when a restart won.
    """
    cam_rms = _camera_rms(sol, len(names))
    out: dict = {}
    restarts = {}
    for c, n in enumerate(names):
        others = np.delete(cam_rms, c)
        if c == ref or n in known or not cam_rms[c] > PAIRING_FACTOR * float(np.median(others)) + PAIRING_FLOOR_PX:
            continue
        model, terms = models[c]
        try:
            cal = calibrate(data.obs[c], model=model, distortion=list(terms), skew=opts["skew"][c],
                            fix_aspect=opts["fix_aspect"][c], fix_principal_point=opts["fix_principal_point"][c],
                            fix=opts["fix"][c], max_iterations=max_iterations)
        except PlanecalError:
            continue
        out[n] = cal.rms
        if not cam_rms[c] > PAIRING_FACTOR * cal.rms + PAIRING_FLOOR_PX:
            continue
        st = sol.state
        poses = dict(zip(cal.view_names, cal.poses))
        frames = [j for j, f in enumerate(data.frames) if f in poses]
        R, t = relative_pose_average(np.stack([poses[data.frames[j]].R for j in frames]),
                                     np.stack([poses[data.frames[j]].t for j in frames]),
                                     st.R_f[frames], st.t_f[frames])
        params = [p.copy() for p in st.params]
        params[c] = sol.problem.cameras[c].apply_ties(cal.camera.params.copy())
        R_c, t_c = st.R_c.copy(), st.t_c.copy()
        R_c[c], t_c[c] = R, t
        start = BundleState(params, R_c, t_c, st.R_f, st.t_f, st.board)
        before = float(sol.lm.cost)
        try:
            again = solve_rig_bundle(sol.problem, start, names, max_iterations)
        except PlanecalError as exc:
            restarts[n] = {"alone_rms": cal.rms, "rig_rms": float(cam_rms[c]), "kept": False, "why": exc.message}
            continue
        won = float(again.lm.cost) < before
        restarts[n] = {"alone_rms": cal.rms, "rig_rms": float(cam_rms[c]), "kept": won,
                       "rig_rms_restarted": float(_camera_rms(again, len(names))[c])}
        how = init.diagnostics.setdefault("how", {}).setdefault("cameras", {})
        how[n] = (how.get(n, "") + f"; restarted from its calibration alone ({cal.rms:.3g} px): rig RMS of the camera "
                  f"{cam_rms[c]:.3g} -> {restarts[n]['rig_rms_restarted']:.3g} px, "
                  + ("kept (lower rig cost)" if won else "not kept (higher rig cost)")).lstrip("; ")
        if won:
            sol = again
            cam_rms = _camera_rms(sol, len(names))
            out[None] = sol
    if restarts:
        init.diagnostics["restarts"] = restarts
    return out


def _camera_rms(sol, n_cameras: int) -> np.ndarray:
    """Each camera's reprojection RMS (px) in the bundle solution ``sol``."""
    p = sol.problem
    sq = np.sum(sol.residuals**2, -1) * p.mask
    return np.array([np.sqrt(sq[p.vc == c].sum() / max(int(p.mask[p.vc == c].sum()), 1)) for c in range(n_cameras)])


def _held_intrinsics(names, models, opts, known, sol, mode: str, method: str,
                     refine_intrinsics: bool) -> dict[str, tuple[np.ndarray, tuple[str, str]]]:
    """The cameras whose intrinsics the rig's bundle held fixed, for
    :func:`~planecal.solvers.rig.pairing.intrinsics_fit_warnings`: name -> (the parameters a refit
    frees, (where the intrinsics came from, what to do))."""
    out = {}
    for c, n in enumerate(names):
        params = sol.state.params[c]
        if n in known and not refine_intrinsics:
            free = _known_block(known[n], params)[0].free  # (what --refine-intrinsics would free)
            out[n] = (free, (f"the given intrinsics of camera {n!r} ({known[n].source}) do not fit its views",
                             "check that they belong to this camera, at this resolution, or refine them with the "
                             "rig's views (refine_intrinsics=True; command line --refine-intrinsics)"))
        elif n not in known and mode == "poses":
            lens = get_model(models[c][0])
            free = camera_block(lens, params, models[c][1], skew=opts["skew"][c], fix_aspect=False,
                                fix_principal_point=opts["fix_principal_point"][c], fix=opts["fix"][c]).free
            start = ("the linear start's values, without lens distortion" if method == "factorization"
                     else "its calibration alone")
            out[n] = (free, (f"the intrinsics of camera {n!r}, held at {start} (refine='poses'), do not fit its views",
                             "estimate them with the rig (refine='full'; command line --refine full)"))
    return out


def _poses_mode_findings(result: RigResult, data, names, models, opts, known, sol, method: str, lossf,
                         held_cov: dict | None = None) -> None:
    """``refine='poses'``: what the views say about the intrinsics the rig held, in place.

    With SMZ the intrinsics of the cameras not given by ``intrinsics=`` were estimated from these
    views (each camera calibrated alone) and held: their standard deviations are those of the bundle
    with them free, linearised at the solution (the normal equations of the full refinement, scaled
    by sigma0). Their findings (:func:`~planecal.solvers.observability.findings`) join the warnings
    and are recorded in ``init["held_intrinsics"]`` (camera -> ``std``, ``findings`` [[parameter,
    message]]), which ``strict`` refuses. (The factorisation's linear start estimates no distortion:
    :func:`~planecal.solvers.rig.pairing.intrinsics_fit_warnings` names a camera it does not fit.)
    The poses' covariance includes the uncertainty of the intrinsics held at a calibration with a
    covariance (``held_cov``, :func:`~planecal.solvers.rig.refine.propagate_held_intrinsics`); for the
    others (the factorisation's linear start has no covariance) a note says that the poses'
    standard deviations hold them exact.
    """
    estimated = [n for n in names if n not in known]
    if not estimated:
        return
    if method == "smz":
        _held_findings(result, data, names, models, opts, known, sol, lossf)
    exact = [n for n in estimated if names.index(n) not in (held_cov or {})]
    if not exact:
        return
    start = "its linear start, which has no covariance" if method == "factorization" else "a start without a covariance"
    result.warnings.append(
        "the standard deviations of the camera and board poses hold the intrinsics of "
        + ("every camera" if len(exact) == len(names) else "camera(s) " + ", ".join(exact))
        + f" exact at {start} (refine='poses'): they leave out the intrinsics' own uncertainty and can be far too "
        "small, however well the views determine the intrinsics; estimate both (refine='full')")


def _held_findings(result: RigResult, data, names, models, opts, known, sol, lossf) -> None:
    """The findings of the intrinsics SMZ estimated and the rig held (:func:`_poses_mode_findings`)."""
    p = sol.problem
    params = {n: sol.state.params[c] for c, n in enumerate(names)}
    blocks = camera_blocks(names, models, opts, known, params, "full")
    full = BundleProblem(blocks, p.vc, p.vf, p.img, p.mask, p.obj, camera_free=p.camera_free, frames_free=True,
                         loss=lossf)
    cov, _, ok, _ = schur_covariance(full.linearize(sol.state), eliminated=False)
    record = {}
    for c, n in enumerate(names):
        if n in known:
            continue
        cb = full.cameras[c]
        cols = full.cam_cols[c]
        std = np.zeros(cb.model.n_params)
        std[cb.free_idx] = sol.sigma0 * np.sqrt(np.maximum(np.diag(cov)[cols], 0.0)) if ok else np.nan
        std_d = dict(zip(cb.model.param_names, std.tolist()))
        where = f"camera {n!r} (its intrinsics estimated from its views, held in the rig): "
        free_names = [cb.model.param_names[i] for i in cb.free_idx]
        args = rig_findings_args(result.cameras[n], data.obs[c], estimated=free_names)
        args.update(covariance=cov[np.ix_(cols, cols)] * sol.sigma0**2, free_names=free_names)
        found = findings(result.cameras[n].camera, std_d, where=where, **args)
        record[n] = {"std": std_d, "findings": [[f.parameter, f.message] for f in found]}
        result.warnings += [f.message for f in found]
    result.init = dict(result.init) | {"held_intrinsics": record}


def _noted(result: RigResult, data) -> RigResult:
    """The board unit of the observations in ``options["units"]`` (the exports' translations need
    it), the views of a symmetric board whose point order was turned to agree with the other
    cameras (:mod:`planecal.solvers.rig.orient`) in the initialisation record (camera -> frames), and
    the cameras whose order one shared frame could not test (``orders_untested``: camera -> that frame)."""
    units = next((o.units for o in data.obs if o.units), None)  # (RigObservations refuses two units)
    if units is not None:
        result.options = dict(result.options)
        result.options.setdefault("units", units)
    if data.turned:
        result.init = dict(result.init) | {"turned_views": {n: list(f) for n, f in data.turned.items()}}
    if data.undecided:  # (their order could not be tested: one shared frame fits both)
        result.init = dict(result.init) | {"orders_untested": {n: list(f) for n, f in data.undecided.items()}}
    return result


def _strict_or_without_outliers(observations, args: dict, k_out: float | None, strict: bool, mode: str,
                                refine) -> RigResult:
    """:func:`calibrate_rig` with outlier rejection (``k_out``) and/or the ``strict`` check of the
    result: every camera's findings (:func:`~planecal.solvers.observability.findings`, named by
    camera; a camera whose intrinsics are fixed has none)."""
    if mode == "none":
        used = " and ".join(n for n, on in (("strict", strict), ("reject_outliers", k_out is not None)) if on)
        raise InputError(f"{used} needs the joint refinement, but refine={refine!r} returns the linear start "
                         "(it has no sigma0 and no covariance)", hint="use refine='full' or 'poses'")
    rig = _as_rig(observations)

    turned: dict = {}  # the first solve's turned views (later rounds start from them, already turned)

    def once(o):
        res = calibrate_rig(o, **args)
        if not turned and res.init.get("turned_views"):
            turned.update(res.init["turned_views"])
        return res

    result = once(rig) if k_out is None else reject_outliers_loop(once, rig, k_out)
    if turned:
        result.init = dict(result.init) | {"turned_views": dict(turned)}
    if strict:
        found = []
        for n, c in result.cameras.items():  # (the findings the result's warnings name)
            found += [Finding(f"{n}.{f.parameter}", f.message) for f in findings(
                c.camera, c.std, where=f"camera {n!r}: ", **rig_findings_args(c, result.observations.cameras[n]))]
        for n, rec in result.init.get("held_intrinsics", {}).items():  # (refine='poses': estimated, then held)
            found += [Finding(f"{n}.{q}", m) for q, m in rec["findings"]]
        check_strict(found, True)
    result.options = dict(result.options) | {"strict": strict}
    return result


def _refine_mode(method: str, refine: bool | str) -> str:
    """The refinement mode (``full``, ``poses``, ``none``) of the arguments ``method`` and ``refine``."""
    if method not in ("factorization", "smz"):
        raise InputError(f"unknown rig method {method!r}; use factorization or smz")
    if refine is True:
        return "full" if method == "factorization" else "poses"
    if refine is False:
        return "none"
    if isinstance(refine, str) and refine in ("full", "poses", "none"):
        return refine
    raise InputError(f"unknown refine mode {refine!r}; use full, poses or none")


def _camera_names(rig: RigObservations) -> list[str]:
    """The rig's camera names, at least two, each one a result can be addressed by
    (:func:`~planecal.observations.check_camera_name`)."""
    names = [check_camera_name(n) for n in rig.cameras]
    if len(names) < 2:
        raise InputError(
            f"a rig needs at least two cameras, got {len(names)} ({', '.join(names)})",
            hint="calibrate a single camera with planecal.calibrate (command line: planecal calibrate)",
        )
    return names


def _distinct_cameras(rig: RigObservations) -> None:
    """Two cameras whose shared views are all the same points, pixel for pixel, are the same
    images given twice (two real cameras never measure a view identically): an error, not a rig
    with a zero baseline."""
    names = list(rig.cameras)
    views = {n: {v.name: v for v in rig.cameras[n].views} for n in names}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            shared = sorted(views[a].keys() & views[b].keys())
            if shared and all(views[a][f].image_points.shape == views[b][f].image_points.shape
                              and np.array_equal(views[a][f].image_points, views[b][f].image_points)
                              for f in shared):
                raise InputError(
                    f"cameras {a!r} and {b!r} have the same image points in all {len(shared)} frame(s) they share: "
                    "they are one camera's images given twice, not two cameras",
                    hint="give each camera its own images")


def _camera_options(names, distortion, model, skew, fix_aspect, fix_principal_point, fix, known=None):
    """The model options checked per camera, and per camera the model (name, distortion terms).

    A camera of ``known`` intrinsics has its own model: ``fix`` is checked against it (given once for
    all cameras, only the names its model has apply to it), and a ``distortion`` given once for all
    cameras (``--distortion TERMS`` on the command line) applies to it only when it selects the known camera's
    model (``k1,k2`` of an opencv5 camera: the same terms); for another model (a pinhole or kb4 camera,
    whose ``k3`` is another term) it keeps its terms, unless a distortion is given for it by name."""
    known = known or {}
    given = _per_camera(distortion, names, "distortion")
    model_of = _per_camera(model, names, "model")
    for c, n in enumerate(names):  # a distortion for all cameras: for a known one only if it is of their model
        if n in known and not (isinstance(distortion, Mapping) and n in distortion) and given[c] is not None:
            if select_model(given[c], model_of[c])[0] != known[n].camera.model:
                given[c] = None
    opts = {
        "distortion": given,
        "model": model_of,
        "skew": [check_bool(v, f"skew[{n!r}]") for n, v in zip(names, _per_camera(skew, names, "skew"))],
        "fix_aspect": [check_bool(v, f"fix_aspect[{n!r}]")
                       for n, v in zip(names, _per_camera(fix_aspect, names, "fix_aspect"))],
        "fix_principal_point": [check_bool(v, f"fix_principal_point[{n!r}]")
                                for n, v in zip(names, _per_camera(fix_principal_point, names, "fix_principal_point"))],
    }
    models = [(known[n].camera.model, ()) if n in known else select_model(opts["distortion"][c], opts["model"][c])
              for c, n in enumerate(names)]
    opts["fix"] = []
    for c, (n, f) in enumerate(zip(names, _per_camera(fix, names, "fix"))):
        if n in known and not (isinstance(fix, Mapping) and n in fix) and f:  # (given for all: what its model has)
            f = [q for q in fix_items(f) if q in known[n].camera.param_names]
        try:
            opts["fix"].append(check_fix(get_model(models[c][0]).param_names,
                                         known[n].camera.lens.distortion_names if n in known else models[c][1], f,
                                         skew=opts["skew"][c],
                                         fix_aspect=opts["fix_aspect"][c],
                                         fix_principal_point=opts["fix_principal_point"][c]))
        except InputError as exc:
            raise InputError(f"camera {n!r}: {exc.message}", exc.hint) from None
    return opts, models


def _check_refine_intrinsics(refine_intrinsics: bool, known: dict, mode: str, refine) -> None:
    if refine_intrinsics and not known:
        raise InputError("refine_intrinsics refines intrinsics given by intrinsics=, but none were given",
                         hint="give intrinsics={camera: file} or drop refine_intrinsics")
    if refine_intrinsics and mode != "full":
        raise InputError(f"refine_intrinsics needs the full joint refinement (refine='full'), not refine={refine!r}")


def _initial_record(init, names: list[str]) -> dict:
    """The initial solution as recorded in :attr:`RigResult.initial`."""
    return {
        "params": {n: init.params[n].tolist() for n in names},
        "K": {n: np.asarray(init.K[n]).tolist() for n in names},
        "cam_from_ref": {n: init.cam_from_ref[n].to_dict() for n in names},
    }


def _options_record(names, models, opts, known, *, refine_intrinsics: bool, **scalars) -> dict:
    """The options as recorded in :attr:`RigResult.options` (a known camera's model options are its own)."""
    options = {
        "method": scalars["method"],
        "reference": scalars["reference"],
        "refine": scalars["refine"],
        "distortion": {n: list(models[c][1]) for c, n in enumerate(names)},
        "model": {n: models[c][0] for c, n in enumerate(names)},
        "skew": dict(zip(names, opts["skew"])),
        "fix_aspect": dict(zip(names, opts["fix_aspect"])),
        "fix_principal_point": dict(zip(names, opts["fix_principal_point"])),
        "fix": {n: list(f) for n, f in zip(names, opts["fix"])},
        "refine_board": scalars["refine_board"],
        "board_sigma_z": scalars["board_sigma_z"],
        "loss": scalars["loss"],
        "loss_scale": scalars["loss_scale"],
        "refine_mu": scalars["refine_mu"],
    }
    if known:
        options["intrinsics"] = {n: {"source": k.source, "fixed": not refine_intrinsics,
                                     "covariance": k.covariance is not None} for n, k in known.items()}
        options["refine_intrinsics"] = refine_intrinsics
        for n in known:  # the model options of a known camera are its own (refined: those applied, stage 2)
            options["distortion"][n] = []
            options["skew"][n] = options["fix_aspect"][n] = options["fix_principal_point"][n] = False
            options["fix"][n] = []
    return options


def _known_intrinsics(intrinsics, rig: RigObservations, per_camera: dict,
                      refined: bool = False) -> dict[str, KnownIntrinsics]:
    """The ``intrinsics=`` argument checked: camera name -> :class:`KnownIntrinsics`. A model option
    given for one known camera is refused (its model is its own), except, when its intrinsics are
    ``refined``, those that hold parameters (they apply:
    :func:`~planecal.solvers.rig.refine.refine_known_intrinsics`)."""
    if intrinsics is None:
        return {}
    if not isinstance(intrinsics, Mapping):
        raise InputError(f"intrinsics must be a dict camera name -> camera or file, got {type(intrinsics).__name__}",
                         hint="e.g. intrinsics={'cam0': 'cam0.yml'}")
    names = list(rig.cameras)
    out = {}
    for n, value in intrinsics.items():
        if n not in rig.cameras:
            raise InputError(f"intrinsics given for {n!r}, which is not a camera of the rig "
                             f"(cameras: {', '.join(names)})", hint="name the cameras as in the observations")
        k = as_known_intrinsics(value, f"intrinsics[{n!r}]")
        size = tuple(rig.cameras[n].image_size)
        if tuple(k.camera.image_size) != size:
            raise InputError(
                f"the intrinsics of camera {n!r} ({k.source}) are for images of {k.camera.image_size[0]}x"
                f"{k.camera.image_size[1]} px, but its observations are {size[0]}x{size[1]} px",
                hint="give the intrinsics calibrated at this camera's resolution")
        for opt, v in per_camera.items():
            if isinstance(v, Mapping) and n in v and (opt == "model" or not refined):
                raise InputError(f"option {opt!r} is given for camera {n!r}, whose intrinsics are known "
                                 f"({k.source}): its model and parameters are those of the intrinsics",
                                 hint=f"drop {opt!r} for {n!r}")
        out[n] = _in_the_terms_model(k, n, per_camera.get("distortion")) if refined else k
    return out


def _in_the_terms_model(k: KnownIntrinsics, name: str, distortion) -> KnownIntrinsics:
    """A known camera whose intrinsics are refined, in the model of the ``distortion`` terms given for
    it by name where its own model lacks them and it is that model's camera exactly
    (:func:`~planecal.models.convert.express_in`): a file of zero distortion reads as a pinhole camera
    (:func:`~planecal.models.convert.smallest_model`), and ``{name: "k1,k2"}`` are then to be estimated
    as an opencv5 camera's. Else as given: the terms are checked against its model, and a distortion
    given for all cameras applies to it only in its own model (:func:`_camera_options`)."""
    terms = distortion.get(name) if isinstance(distortion, Mapping) else None
    if terms is None:
        return k
    try:
        target, _ = select_model(terms)
        if target == k.camera.model or set(fix_items(terms)) <= set(k.camera.lens.distortion_names):
            return k
        from ...models.convert import express_in

        return replace(k, camera=express_in(k.camera, target, strict=True))
    except InputError:
        return k
