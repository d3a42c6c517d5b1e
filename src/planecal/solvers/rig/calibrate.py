"""Rig calibration: :func:`calibrate_rig` (pipeline in :mod:`planecal.solvers.rig`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..._errors import InputError, PlanecalError
from ..._perf import single_threaded_blas
from ..._util import check_bool
from ...models.base import get_model
from ...observations import RigObservations
from ...optim.lm import LMOptions
from ...optim.loss import make_loss
from ..bundle import BundleProblem, BundleState, solve_bundle
from ..known_intrinsics import KnownIntrinsics, as_known_intrinsics, rescale_sigma0
from ..single import check_common_options, check_fix, select_model
from ..smz import camera_block, smz_initialize
from .data import _MODEL_OPTIONS, _as_rig, _per_camera, _prepare, _resolve_reference
from .initialise import RigInit, _implausible_cameras, _initialize_factorization, _initialize_per_camera
from .refine import _bundle_problem, _known_block, _require_converged
from .results import RigResult, _make_result, _result_unrefined


@single_threaded_blas
def calibrate_rig(
    observations,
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
        the initial values), or ``False``/``"none"`` (return the initial solution).
    refine_board, board_sigma_z, image_sigma
        Rigorous mode: board points as weighted unknowns with a-priori sigma (board units); see
        :func:`~planecal.solvers.single.calibrate`.
    loss, loss_scale
        Robust loss (``linear``, ``huber``, ``cauchy``) and its scale (pixels).
    max_iterations
        Iteration limit of the joint refinement (200: from a poor linear estimate in a
        near-degenerate configuration, e.g. theta = 5 deg, LM may need over 100 iterations).
    refine_mu
        Refine the scale factors by the sigma_2 minimisation (spec §5); False = Appendix B only.
    intrinsics
        Camera name -> intrinsics calibrated beforehand: a :class:`~planecal.models.Camera`, a
        :class:`~planecal.solvers.results.CalibrationResult`, a :class:`RigCamera`, a
        :class:`~planecal.solvers.known_intrinsics.KnownIntrinsics`, or the name of any camera
        file :func:`planecal.load_camera` reads (``camera.json``, an OpenCV YAML/XML,
        ``camchain.yaml:cam0``, ``rig.json:left``, ...). Those cameras keep their model and
        parameters (their model options must not be given per camera); the rig starts from
        per-view PnP poses averaged robustly over the visibility graph (docs/methods/factorization.md,
        "Rigs with known intrinsics"). The image size must be the camera's.
    refine_intrinsics
        Refine the known intrinsics too (needs ``refine="full"``): they are the start and, when
        the source carries a covariance (planecal's results do), a Gaussian prior with that
        covariance, weighted by ``image_sigma`` (default: sigma0 of the solution with the
        intrinsics fixed). Without a covariance fx, fy, cx, cy and the terms that are not at
        their neutral value are refined freely.

    Returns
    -------
    RigResult
        ``options["intrinsics"]`` and :attr:`RigResult.fixed_intrinsics` say which cameras'
        intrinsics were known, fixed or refined, and with which prior.

    Raises
    ------
    InputError
        Invalid option, a camera that never sees the board (no views), too few points; an
        ``intrinsics`` entry for no camera of the rig, of another image size, or that is no camera.
    UnmatchedFramesError
        No frame name is shared between cameras.
    DisconnectedRigError
        The visibility graph is disconnected (lists the camera groups).
    DegenerateGeometryError
        The views do not determine the rig (too few or parallel board poses).
    ConvergenceError
        The joint refinement does not converge or its normal equations are singular.
    """
    if method not in ("factorization", "smz"):
        raise InputError(f"unknown rig method {method!r}; use factorization or smz")
    if refine is True:
        mode = "full" if method == "factorization" else "poses"
    elif refine is False:
        mode = "none"
    elif isinstance(refine, str) and refine in ("full", "poses", "none"):
        mode = refine
    else:
        raise InputError(f"unknown refine mode {refine!r}; use full, poses or none")
    refine_mu = check_bool(refine_mu, "refine_mu")
    if refine_board is not None and mode != "full":
        raise InputError(f"board refinement needs the full joint refinement (refine='full'), not refine={refine!r}")
    check_common_options(loss=loss, loss_scale=loss_scale, refine_board=refine_board, board_sigma_z=board_sigma_z,
                         image_sigma=image_sigma, max_iterations=max_iterations)
    lossf = make_loss(loss, loss_scale)
    rig = _as_rig(observations)
    names = list(rig.cameras)
    if len(names) < 2:
        raise InputError(
            f"a rig needs at least two cameras, got {len(names)} ({', '.join(names)})",
            hint="calibrate a single camera with planecal.calibrate (command line: planecal calibrate)",
        )
    opts = {
        "distortion": _per_camera(distortion, names, "distortion"),
        "model": _per_camera(model, names, "model"),
        "skew": [check_bool(v, f"skew[{n!r}]") for n, v in zip(names, _per_camera(skew, names, "skew"))],
        "fix_aspect": [check_bool(v, f"fix_aspect[{n!r}]")
                       for n, v in zip(names, _per_camera(fix_aspect, names, "fix_aspect"))],
        "fix_principal_point": [check_bool(v, f"fix_principal_point[{n!r}]")
                                for n, v in zip(names, _per_camera(fix_principal_point, names, "fix_principal_point"))],
    }
    models = [select_model(opts["distortion"][c], opts["model"][c]) for c in range(len(names))]
    opts["fix"] = []
    for c, (n, f) in enumerate(zip(names, _per_camera(fix, names, "fix"))):
        try:
            opts["fix"].append(check_fix(get_model(models[c][0]).param_names, models[c][1], f, skew=opts["skew"][c],
                                         fix_aspect=opts["fix_aspect"][c],
                                         fix_principal_point=opts["fix_principal_point"][c]))
        except InputError as exc:
            raise InputError(f"camera {n!r}: {exc.message}", exc.hint) from None
    ref_name = _resolve_reference(names, reference)
    ref = names.index(ref_name)
    refine_intrinsics = check_bool(refine_intrinsics, "refine_intrinsics")
    known = _known_intrinsics(intrinsics, rig, {"distortion": distortion, "model": model, "skew": skew,
                                                "fix_aspect": fix_aspect, "fix": fix,
                                                "fix_principal_point": fix_principal_point})
    if refine_intrinsics and not known:
        raise InputError("refine_intrinsics refines intrinsics given by intrinsics=, but none were given",
                         hint="give intrinsics={camera: file} or drop refine_intrinsics")
    if refine_intrinsics and mode != "full":
        raise InputError(f"refine_intrinsics needs the full joint refinement (refine='full'), not refine={refine!r}")
    for c, n in enumerate(names):
        if n in known:
            models[c] = (known[n].camera.model, ())
    data = _prepare(rig)

    # ---------------------------------------------------------------- initialisation
    if known or any(get_model(m).family == "wide" for m, _ in models):  # no homographies for a fisheye
        init, init_params = _initialize_per_camera(data, ref_name, opts, models, max_iterations, known)
    elif method == "factorization":
        init = _initialize_factorization(data, ref, opts["skew"], refine_mu)
        init_params = {}
        for c, n in enumerate(names):
            lens = get_model(models[c][0])
            K = init.K[n]
            p = lens.default_params(K[0, 0], K[1, 1], K[0, 2], K[1, 2])
            p[4] = K[0, 1]
            init_params[n] = p
    else:
        cam_opts = {
            n: {k: opts[k][c] for k in _MODEL_OPTIONS} for c, n in enumerate(names)
        }
        smz = smz_initialize({n: data.obs[c] for c, n in enumerate(names)}, ref_name,
                             camera_options=cam_opts, max_iterations=max_iterations)
        init = RigInit(
            K={n: smz.calibrations[n].K for n in names},
            params={},
            cam_from_ref=dict(smz.cam_from_ref),
            frames={f: smz.frames[f] for f in data.frames},
            diagnostics={"method": "smz", "tree": [list(e) for e in smz.tree],
                         "per_camera_rms": {n: smz.calibrations[n].rms for n in names}},
            smz=smz,
        )
        init_params = {n: smz.calibrations[n].camera.params.copy() for n in names}
    bad = _implausible_cameras(init_params, data) if not known else []
    if bad:  # never start the bundle from a camera that is none (issue 10: fx = 0, singular equations)
        reason = f"the {method} start gave camera(s) {'; '.join(bad)} no plausible intrinsics"
        try:
            init, init_params = _initialize_per_camera(data, ref_name, opts, models, max_iterations, reason=reason)
        except PlanecalError as exc:
            focal_ok = all(np.all(np.isfinite(init_params[n][:4])) and init_params[n][0] > 0 and init_params[n][1] > 0
                           for n in names)
            if not focal_ok:  # no camera to start from: say which and why the fallback failed too
                raise type(exc)(f"{reason}, and the per-camera start failed: {exc.message}", exc.hint) from None
            init.diagnostics["implausible_start"] = f"{reason}; kept (the per-camera start failed: {exc.message})"
    # model constraints on the initial values
    for c, n in enumerate(names):
        if n in known:
            continue
        p = init_params[n]
        W, Hh = data.obs[c].image_size
        if not opts["skew"][c]:
            p[4] = 0.0
        if opts["fix_principal_point"][c] and method == "factorization":
            p[2], p[3] = (W - 1) / 2.0, (Hh - 1) / 2.0
        if opts["fix_aspect"][c] and method == "factorization" and p[0] != p[1]:
            p[1] = p[0]
    init.params = init_params
    initial = {
        "params": {n: init_params[n].tolist() for n in names},
        "K": {n: np.asarray(init.K[n]).tolist() for n in names},
        "cam_from_ref": {n: init.cam_from_ref[n].to_dict() for n in names},
    }

    # ---------------------------------------------------------------- bundle problem
    blocks = []
    for c, n in enumerate(names):
        lens = get_model(models[c][0])
        if n in known:  # fixed; refined (stage 2 below) only with refine_intrinsics
            blocks.append(camera_block(lens, init_params[n], (), skew=False, fix_aspect=False,
                                       fix_principal_point=False, free_intrinsics=False))
            continue
        blocks.append(camera_block(lens, init_params[n], models[c][1], skew=opts["skew"][c],
                                   fix_aspect=opts["fix_aspect"][c], fix_principal_point=opts["fix_principal_point"][c],
                                   fix=opts["fix"][c], free_intrinsics=mode == "full"))
    vc_list, vf_list, views = [], [], []
    for c in range(len(names)):
        fidx = data.frame_idx(c)
        for k, v in enumerate(data.obs[c].views):
            vc_list.append(c)
            vf_list.append(int(fidx[k]))
            views.append(v)
    V = len(views)
    P = max(len(v) for v in views)
    obj = np.zeros((V, P, 3))
    img = np.zeros((V, P, 2))
    mask = np.zeros((V, P), dtype=bool)
    for i, v in enumerate(views):
        obj[i, : len(v)] = v.object_points
        img[i, : len(v)] = v.image_points
        mask[i, : len(v)] = True
    vc = np.array(vc_list, dtype=np.int64)
    vf = np.array(vf_list, dtype=np.int64)
    camera_free = np.ones(len(names), dtype=bool)
    camera_free[ref] = False
    if mode == "none":
        camera_free[:] = False
    kw: dict = {}
    board = None
    if refine_board is not None:
        board, index = rig.board_index()  # views in the order of vc_list: cameras, then their views
        pidx = np.full(mask.shape, -1, dtype=np.int64)
        for i, ix in enumerate(index):
            pidx[i, : len(ix)] = ix
        kw = dict(point_index=pidx, board=board)
    R_c = np.stack([init.cam_from_ref[n].R for n in names])
    t_c = np.stack([init.cam_from_ref[n].t for n in names])
    R_f = np.stack([init.frames[f].R for f in data.frames])
    t_f = np.stack([init.frames[f].t for f in data.frames])
    params0 = [blocks[c].apply_ties(init_params[n].copy()) for c, n in enumerate(names)]
    state0 = BundleState(params0, R_c, t_c, R_f, t_f, np.zeros((0, 3)) if board is None else board.copy())
    problem = BundleProblem(blocks, vc, vf, img, mask, obj, camera_free=camera_free,
                            frames_free=mode != "none", loss=lossf)
    options = {
        "method": method,
        "reference": ref_name,
        "refine": mode,
        "distortion": {n: list(models[c][1]) for c, n in enumerate(names)},
        "model": {n: models[c][0] for c, n in enumerate(names)},
        "skew": dict(zip(names, opts["skew"])),
        "fix_aspect": dict(zip(names, opts["fix_aspect"])),
        "fix_principal_point": dict(zip(names, opts["fix_principal_point"])),
        "fix": {n: list(f) for n, f in zip(names, opts["fix"])},
        "refine_board": refine_board,
        "board_sigma_z": board_sigma_z,
        "loss": loss,
        "loss_scale": loss_scale,
        "refine_mu": refine_mu,
    }
    if known:
        options["intrinsics"] = {n: {"source": k.source, "fixed": not refine_intrinsics,
                                     "covariance": k.covariance is not None} for n, k in known.items()}
        options["refine_intrinsics"] = refine_intrinsics
        for n in known:  # the model options of a known camera are its own
            c = names.index(n)
            options["distortion"][n] = []
            options["skew"][n] = options["fix_aspect"][n] = options["fix_principal_point"][n] = False
            options["fix"][n] = []
    if mode == "none":
        return _result_unrefined(data, problem, state0, names, ref_name, init, initial, options, method)
    labels = problem.param_labels(names)
    sol = solve_bundle(problem, state0, options=LMOptions(max_iterations=max_iterations), param_labels=labels)
    _require_converged(sol)
    priors: dict = {}
    prior_sigma = 1.0
    if refine_intrinsics:  # stage 2: the known intrinsics free, from the stage-1 solution
        prior_sigma = max(sol.sigma0 if image_sigma is None else image_sigma, 1e-6)
        for n, k in known.items():
            c = names.index(n)
            blocks[c], prior = _known_block(k, sol.state.params[c])
            if prior is not None:
                priors[c] = prior
            options["intrinsics"][n].update(
                refined=[blocks[c].model.param_names[i] for i in blocks[c].free_idx],
                prior=[] if prior is None else [blocks[c].model.param_names[i] for i in prior[0]])
        options["intrinsics_prior_sigma"] = prior_sigma if priors else None
        problem = _bundle_problem(blocks, vc, vf, img, mask, obj, priors, prior_sigma, camera_free=camera_free,
                                  frames_free=True, loss=lossf)
        sol = rescale_sigma0(solve_bundle(problem, sol.state, options=LMOptions(max_iterations=max_iterations),
                                          param_labels=problem.param_labels(names)))
        _require_converged(sol)
    rigorous = None
    if refine_board is not None:
        sz = refine_board if board_sigma_z is None else board_sigma_z
        isig = max(sol.sigma0 if image_sigma is None else image_sigma, 1e-6)
        problem2 = _bundle_problem(blocks, vc, vf, img, mask, obj, priors, prior_sigma, camera_free=camera_free,
                                   loss=lossf, board_sigma=np.array([refine_board, refine_board, sz]),
                                   image_sigma=isig, **kw)
        st = sol.state
        st = BundleState(st.params, st.R_c, st.t_c, st.R_f, st.t_f, board.copy())
        sol = rescale_sigma0(solve_bundle(problem2, st, options=LMOptions(max_iterations=max_iterations),
                                          param_labels=problem2.param_labels(names)))
        _require_converged(sol)
        rigorous = {"board_sigma": [refine_board, refine_board, sz], "image_sigma": isig}
        options["rigorous"] = rigorous
    return _make_result(data, sol, names, ref_name, init, initial, options, method)


def _known_intrinsics(intrinsics, rig: RigObservations, per_camera: dict) -> dict[str, KnownIntrinsics]:
    """The ``intrinsics=`` argument checked: camera name -> :class:`KnownIntrinsics`."""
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
            if isinstance(v, Mapping) and n in v:
                raise InputError(f"option {opt!r} is given for camera {n!r}, whose intrinsics are known "
                                 f"({k.source}): its model and parameters are those of the intrinsics",
                                 hint=f"drop {opt!r} for {n!r}")
        out[n] = k
    return out
