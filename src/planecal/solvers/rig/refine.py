"""The joint bundle of a rig (step 4 of :mod:`planecal.solvers.rig`): the camera blocks, the start
state, stage 1 (the bundle), stage 2 (known intrinsics refined under their priors), stage 3 (the
board points as weighted unknowns), the convergence check.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from ..._errors import InputError
from ...models.base import get_model
from ...models.camera import Camera
from ...optim.lm import LMOptions
from .._converge import require_converged
from ..bundle import BundleProblem, BundleSolution, BundleState, CameraBlock, refine_board_points, solve_bundle
from ..known_intrinsics import KnownIntrinsics, PriorBundleProblem, rescale_sigma0
from ..options import select_model
from ..smz import camera_block
from .data import _RigData
from .initialise import RigInit


def camera_blocks(names: list[str], models: list, opts: dict, known: dict, init_params: dict,
                  mode: str) -> list[CameraBlock]:
    """Each camera's bundle block: its model options; a known camera fixed (stage 2 frees it)."""
    blocks = []
    for c, n in enumerate(names):
        lens = get_model(models[c][0])
        if n in known:  # fixed; refined (stage 2) only with refine_intrinsics
            blocks.append(camera_block(lens, init_params[n], (), skew=False, fix_aspect=False,
                                       fix_principal_point=False, free_intrinsics=False))
            continue
        blocks.append(camera_block(lens, init_params[n], models[c][1], skew=opts["skew"][c],
                                   fix_aspect=opts["fix_aspect"][c], fix_principal_point=opts["fix_principal_point"][c],
                                   fix=opts["fix"][c], free_intrinsics=mode == "full"))
    return blocks


def initial_state(data: _RigData, init: RigInit, blocks: list[CameraBlock]) -> BundleState:
    """The bundle's start: the initial parameters (model ties applied), camera and board poses."""
    names = data.names
    R_c = np.stack([init.cam_from_ref[n].R for n in names])
    t_c = np.stack([init.cam_from_ref[n].t for n in names])
    R_f = np.stack([init.frames[f].R for f in data.frames])
    t_f = np.stack([init.frames[f].t for f in data.frames])
    params0 = [blocks[c].apply_ties(init.params[n].copy()) for c, n in enumerate(names)]
    return BundleState(params0, R_c, t_c, R_f, t_f, np.zeros((0, 3)))


def solve_rig_bundle(problem: BundleProblem, state: BundleState, names: list[str],
                     max_iterations: int) -> BundleSolution:
    """Stage 1: the joint bundle, required to converge."""
    labels = problem.param_labels(names)
    sol = solve_bundle(problem, state, options=LMOptions(max_iterations=max_iterations), param_labels=labels)
    _require_converged(sol)
    return sol


def refine_known_intrinsics(sol: BundleSolution, blocks: list[CameraBlock], known: dict[str, KnownIntrinsics],
                            names: list[str], options: dict, image_sigma: float | None, max_iterations: int,
                            opts: dict | None = None, **kw) -> tuple[BundleSolution, dict, float]:
    """Stage 2: the known intrinsics free (under their covariance priors), from the stage-1 solution.

    Replaces the known cameras' entries of ``blocks`` and records in ``options`` what was refined
    and with which prior. ``opts``: the per-camera model options (lists in camera order, as
    :func:`camera_blocks` takes them, with ``distortion`` as given: None keeps the source's terms);
    those that hold parameters (``skew`` False, ``fix_aspect``, ``fix_principal_point``, ``fix``,
    fewer ``distortion`` terms) apply to the known cameras too (:func:`_known_block`), and
    ``options`` records them as applied. ``kw``: the problem's ``camera_free`` and ``loss``.

    Returns
    -------
    sol, priors, prior_sigma
        The solution; camera index -> prior ``(positions, mean, L)``; the priors' image sigma [px].
    """
    priors: dict = {}
    prior_sigma = max(sol.sigma0 if image_sigma is None else image_sigma, 1e-6)
    params = [p.copy() for p in sol.state.params]
    for n, k in known.items():
        c = names.index(n)
        held = {} if opts is None else {o: opts[o][c] for o in ("skew", "fix_aspect", "fix_principal_point", "fix",
                                                                 "distortion")}
        blocks[c], prior, record = _known_block(k, sol.state.params[c], where=f"camera {n!r}: ", **held)
        params[c] = blocks[c].params.copy()  # (the values the options hold: skew 0, the image centre, ...)
        if prior is not None:
            priors[c] = prior
        pnames = [] if prior is None else [blocks[c].model.param_names[i] for i in prior[0]]
        options["intrinsics"][n].update(
            refined=[blocks[c].model.param_names[i] for i in blocks[c].free_idx], prior=pnames,
            # the prior itself (mean, covariance of its parameters), so that the saved result's bundle
            # can be rebuilt with it (solvers.reconstruct; without it the rebuilt covariance was the
            # one without the prior)
            prior_mean=[] if prior is None else prior[1].tolist(),
            prior_covariance=[] if prior is None else record.pop("prior_covariance"),
            held_by_options=record["held"])
        for o in ("skew", "fix_aspect", "fix_principal_point", "distortion", "fix"):  # (what was applied)
            options[o][n] = record[o]
    options["intrinsics_prior_sigma"] = prior_sigma if priors else None
    p = sol.problem
    problem = _bundle_problem(blocks, p.vc, p.vf, p.img, p.mask, p.obj, priors, prior_sigma, frames_free=True, **kw)
    start = BundleState(params, sol.state.R_c, sol.state.t_c, sol.state.R_f, sol.state.t_f, sol.state.board)
    sol = rescale_sigma0(solve_bundle(problem, start, options=LMOptions(max_iterations=max_iterations),
                                      param_labels=problem.param_labels(names)))
    _require_converged(sol)
    return sol, priors, prior_sigma


def refine_rig_board(sol: BundleSolution, board: tuple[np.ndarray, np.ndarray], blocks: list[CameraBlock],
                     priors: dict, prior_sigma: float, names: list[str], refine_board: float,
                     board_sigma_z: float | None, image_sigma: float | None, max_iterations: int,
                     **kw) -> tuple[BundleSolution, dict]:
    """Stage 3 (rigorous mode): the board points as weighted unknowns, from the previous solution
    (:func:`~planecal.solvers.bundle.refine_board_points`).

    ``board``: (board points, point index) of :func:`~.data.bundle_views`. ``kw``: the problem's
    ``camera_free`` and ``loss``. Returns the solution and the record of the a-priori sigmas
    (``options["rigorous"]``).
    """
    p = sol.problem

    def with_board(**board_kw) -> BundleProblem:
        return _bundle_problem(blocks, p.vc, p.vf, p.img, p.mask, p.obj, priors, prior_sigma, **board_kw, **kw)

    sol, record = refine_board_points(with_board, sol, *board, sigma=refine_board, sigma_z=board_sigma_z,
                                      image_sigma=image_sigma, max_iterations=max_iterations, names=names)
    sol = rescale_sigma0(sol)
    _require_converged(sol)
    return sol, record


def _known_block(known: KnownIntrinsics, p0: np.ndarray, *, skew: bool = True, fix_aspect: bool = False,
                 fix_principal_point: bool = False, fix=(), distortion=None, where: str = ""):
    """Bundle block of a known camera whose intrinsics are refined, its prior (or None) and the record.

    Free: the parameters of the covariance when there is one (what its calibration estimated),
    else fx, fy, cx, cy and every term away from the model's neutral value; then the model
    options hold parameters as they do for any camera of the rig: ``skew=False`` holds the skew
    at 0, ``fix_principal_point`` (cx, cy) at the image centre, ``fix_aspect`` ties fy = fx, ``fix``
    holds the named parameters at the given values, ``distortion`` (terms of the camera's own model;
    None: the source's) estimates those terms only and holds the others at 0 (the model's neutral
    value). A term ``distortion`` names that the source did not estimate is free without a prior.

    The prior is the source's Gaussian (its values, its covariance) conditioned on what the options
    hold (the held parameters at their values, fy - fx = 0), on the parameters left free: with
    ``C p = d`` the held values, mean ``mu + S C^T (C S C^T)^-1 (d - C mu)``, covariance
    ``S - S C^T (C S C^T)^-1 C S`` (without options: the source's values and the marginal of its
    covariance).

    Raises
    ------
    InputError
        ``distortion`` or ``fix`` names a parameter the camera's model does not have.
    """
    lens = known.camera.lens
    names = lens.param_names
    free = np.zeros(lens.n_params, dtype=bool)
    if known.covariance is not None:
        free[[names.index(n) for n in known.cov_names]] = True
    else:
        neutral = lens.default_params(*known.camera.params[:4])
        free[:4] = True
        free[4:] = known.camera.params[4:] != neutral[4:]
    value = np.asarray(p0, dtype=np.float64).copy()
    neutral = lens.default_params(*value[:4])
    if distortion is not None:
        try:
            _, terms = select_model(distortion, lens.name)
        except InputError as exc:
            raise InputError(f"{where}distortion applies to this camera of known intrinsics ({known.source}), whose "
                             f"intrinsics are refined: {exc.message}",
                             hint=f"{exc.hint or 'name terms of its model'}; or give distortion per camera "
                                  "(distortion={camera: terms})") from None
        for i, q in enumerate(names):
            if q in lens.distortion_names:
                free[i] = q in terms
                if q not in terms:
                    value[i] = neutral[i]
    unknown = [q for q in fix if q not in names]
    if unknown:
        raise InputError(f"{where}fix names {', '.join(unknown)}, which the model {lens.name!r} of its known "
                         f"intrinsics ({known.source}) does not have", hint=f"its parameters are {', '.join(names)}")
    if not skew:
        free[4], value[4] = False, 0.0
    if fix_principal_point:
        W, H = known.camera.image_size
        free[2:4], value[2:4] = False, ((W - 1) / 2.0, (H - 1) / 2.0)
    for q in fix:
        free[names.index(q)] = False
    ties = []
    if fix_aspect:
        free[1], value[1] = False, value[0]
        ties = [(1, 0, 1.0)]
    block = CameraBlock(lens, value, free, ties)
    held = {q: float(value[i]) for i, q in enumerate(names)  # (fy tied to fx is not held at a value)
            if not free[i] and not (fix_aspect and i == 1)
            and (value[i] != p0[i] or (known.covariance is not None and q in known.cov_names))}
    record = {"skew": bool(free[4]), "fix_aspect": bool(fix_aspect), "fix_principal_point": bool(fix_principal_point),
              "distortion": [q for i, q in enumerate(names) if q in lens.distortion_names and free[i]],
              "fix": [q for q in fix], "held": held}
    if known.covariance is None:
        return block, None, record
    _check_held_against_prior(known, value, free, fix_aspect, where,
                              {"skew=False": not skew, "fix_principal_point": fix_principal_point,
                               "fix_aspect": fix_aspect})
    cond = _conditioned(known, value, free, fix_aspect)
    pr = cond.prior([names[i] for i in np.flatnonzero(free)])
    if pr is None:
        return block, None, record
    keep, L = pr
    pos = np.array([names.index(n) for n in keep], dtype=np.int64)
    idx = [cond.cov_names.index(q) for q in keep]
    record["prior_covariance"] = cond.covariance[np.ix_(idx, idx)].tolist()
    return block, (pos, cond.camera.params[pos].copy(), L), record


#: A value the options hold is refused when the given intrinsics put it more than this many standard
#: deviations away (their Gaussian's marginal). Holding a parameter against the data is a modelling
#: choice (the principal point at the image centre 20 sigma from the calibrated one is a common one, and
#: conditioning moves the correlated parameters with it); far beyond, it is a wrong option: fy/fx = 0.72
#: tied to 1 (130 sigma) did not converge.
HELD_PRIOR_Z = 50.0


def _check_held_against_prior(known: KnownIntrinsics, value: np.ndarray, free: np.ndarray, tie: bool, where: str,
                              options: dict[str, bool]) -> None:
    """Refuse model options that hold a known camera's parameters far from its given intrinsics.

    For every parameter of the covariance the options hold at a value (``skew`` 0, the image centre, the
    neutral value of a term ``distortion`` leaves out), and for ``fy - fx = 0`` under ``fix_aspect``, the
    distance from the given mean in standard deviations of its marginal; above :data:`HELD_PRIOR_Z` the
    rig would not converge or the other parameters would be biased (the reviewer's case: fy/fx = 0.72
    tied to 1 ended in "did not converge" with a hint about the target size)."""
    names = list(known.camera.param_names)
    cn = list(known.cov_names)
    mu = known.camera.params
    S = known.covariance
    worst = []
    for k, q in enumerate(cn):
        i = names.index(q)
        if not free[i] and not (tie and i == 1) and value[i] != mu[i] and S[k, k] > 0:
            worst.append((abs(value[i] - mu[i]) / np.sqrt(S[k, k]), f"{q} = {value[i]:.6g}", mu[i], np.sqrt(S[k, k])))
    if tie and "fx" in cn and "fy" in cn:
        a, b = cn.index("fx"), cn.index("fy")
        var = S[a, a] + S[b, b] - 2 * S[a, b]
        d = mu[names.index("fy")] - mu[names.index("fx")]
        if var > 0:
            worst.append((abs(d) / np.sqrt(var), "fy = fx", d, np.sqrt(var)))
    far = [w for w in worst if w[0] > HELD_PRIOR_Z]
    if far:
        z, what, m, sd = max(far)
        opts = ", ".join(o for o, on in options.items() if on) or "distortion"
        given = f"fy - fx = {m:.4g} ± {sd:.2g}" if what == "fy = fx" else f"{what.split(' =')[0]} = {m:.6g} ± {sd:.2g}"
        raise InputError(f"{where}the options ({opts}) hold {what}, which its known intrinsics ({known.source}) put "
                         f"{z:.0f} standard deviations away ({given}): the rig would bend its other parameters to it",
                         hint="drop that option for this camera (in Python options can be given per camera), or give "
                              "intrinsics calibrated with it")


def _conditioned(known: KnownIntrinsics, value: np.ndarray, free: np.ndarray, tie: bool) -> KnownIntrinsics:
    """``known`` with its Gaussian conditioned on the parameters of its covariance that are held
    (``free`` False) at ``value``, and on ``fy = fx`` when ``tie`` (:func:`_known_block`); the
    camera carries the conditional mean. ``known`` itself when nothing of its covariance is held."""
    names = known.camera.param_names
    cn = list(known.cov_names)
    rows, d = [], []
    for k, q in enumerate(cn):
        i = names.index(q)
        if not free[i] and not (tie and i == 1):
            rows.append(np.eye(len(cn))[k])
            d.append(value[i])
    if tie and "fx" in cn and "fy" in cn:
        rows.append(np.eye(len(cn))[cn.index("fy")] - np.eye(len(cn))[cn.index("fx")])
        d.append(0.0)
    if not rows:
        return known
    S = known.covariance
    C = np.array(rows)
    mu = known.camera.params[[names.index(q) for q in cn]]
    G = S @ C.T
    M = C @ G
    mu = mu + G @ np.linalg.solve(M, np.asarray(d) - C @ mu)
    S = S - G @ np.linalg.solve(M, G.T)
    params = known.camera.params.copy()
    params[[names.index(q) for q in cn]] = mu
    return KnownIntrinsics(Camera(known.camera.model, params, known.camera.image_size), S, cn, known.source)


def _bundle_problem(blocks, vc, vf, img, mask, obj, priors, prior_sigma, **kw) -> BundleProblem:
    """The rig's bundle problem, with the known intrinsics' priors when there are any."""
    if priors:
        return PriorBundleProblem(blocks, vc, vf, img, mask, obj, priors=priors, prior_sigma=prior_sigma, **kw)
    return BundleProblem(blocks, vc, vf, img, mask, obj, **kw)


def _require_converged(sol: BundleSolution) -> None:
    require_converged(sol.lm, "the rig bundle adjustment",
                      hint="check the target size, the frame matching between cameras and the detections",
                      rms=float(np.sqrt(np.sum(sol.residuals**2) / max(sol.problem.n_obs, 1))))


def held_block(lens, params: np.ndarray, cov_names: list[str], covariance: np.ndarray | None,
               fix_aspect: bool = False) -> tuple[CameraBlock, np.ndarray] | None:
    """A held camera's block with the parameters ``cov_names`` of its covariance free, and that
    covariance in the block's column order (for :func:`propagate_held_intrinsics`); ``fix_aspect``
    ties fy to fx at their ratio when fy has no row of its own. None without a covariance."""
    if covariance is None or not len(cov_names) or not np.all(np.isfinite(covariance)):
        return None
    free = np.isin(lens.param_names, cov_names)
    ties = [(1, 0, float(params[1] / params[0]))] if fix_aspect and free[0] and not free[1] else []
    block = CameraBlock(lens, params, free, ties)
    idx = [list(cov_names).index(lens.param_names[i]) for i in block.free_idx]
    return block, np.asarray(covariance, dtype=np.float64)[np.ix_(idx, idx)]


def propagate_held_intrinsics(sol: BundleSolution, held: dict[int, tuple[CameraBlock, np.ndarray]]) -> BundleSolution:
    """The solution's covariance with the uncertainty of the intrinsics it held fixed added.

    The bundle ``sol`` held the intrinsics ``k`` of the cameras in ``held`` at an estimate of
    covariance ``Sigma_k`` (given with them, or of their calibration alone). Its own covariance of
    the other parameters ``theta`` (camera poses, board poses, the intrinsics it estimated) is the
    conditional one, ``sigma0^2 H_tt^-1``, exact ``k`` assumed. To first order the optimum moves with
    ``k`` as ``d theta = G d k``, ``G = -H_tt^-1 H_tk`` (:func:`held_sensitivity`), so the covariance of
    ``theta`` is ``sigma0^2 H_tt^-1 + G Sigma_k G^T`` (docs/methods/factorization.md, "Rigs with known
    intrinsics": the estimate of ``k`` taken as independent of the rig's views).

    Parameters
    ----------
    sol
        The solution of the bundle whose cameras ``held`` have no free intrinsics.
    held
        Camera index -> (its block with ``k`` free, ``Sigma_k`` (n_free, n_free) in the block's
        column order, units of the parameters squared), as :func:`held_block` gives them.

    Returns
    -------
    BundleSolution
        ``sol`` with ``cov_r`` and ``cov_frames`` including the propagated term (``sol`` itself when
        ``held`` is empty or its normal equations are singular).
    """
    if not held or not sol.rank_ok:
        return sol
    X_r, X_e, Sig = held_sensitivity(sol.problem, sol.state, held)
    cov_r = sol.cov_r + X_r @ Sig @ X_r.T
    cov_frames = sol.cov_frames
    if X_e is not None and cov_frames is not None:
        cov_frames = cov_frames + np.einsum("fak,kl,fbl->fab", X_e, Sig, X_e)
    return dataclasses.replace(sol, cov_r=cov_r, cov_frames=cov_frames)


def held_sensitivity(problem: BundleProblem, state: BundleState, held: dict[int, tuple[CameraBlock, np.ndarray]]):
    """``X = H_tt^-1 H_tk`` (so ``G = -X``): how the bundle's optimum moves with held intrinsics ``k``.

    ``H`` is the normal matrix of ``problem`` with the held cameras' blocks replaced by those of
    ``held`` (their ``k`` free), linearised at ``state``; ``t`` are the parameters of ``problem``
    itself. Solved through the Schur complement over the board poses: one linearisation and small
    solves.

    Returns
    -------
    X_r, X_e, Sigma
        (n_r, n_k) rows of ``problem``'s reduced parameters, (F, 6, n_k) rows of its board poses
        (None without free board poses), and the (n_k, n_k) block-diagonal ``Sigma_k``; the columns
        are the held cameras' free parameters, cameras in increasing index.
    """
    p = problem
    blocks = [held[c][0] if c in held else cb for c, cb in enumerate(p.cameras)]
    ext = copy.copy(p)  # (the same problem with the held intrinsics free: only the column layout changes)
    ext.cameras = blocks
    off, ext.cam_cols = 0, []
    for cb in blocks:
        ext.cam_cols.append(np.arange(off, off + cb.n_free))
        off += cb.n_free
    shift = off - sum(cb.n_free for cb in p.cameras)
    ext.ext_cols = [None if cols is None else cols + shift for cols in p.ext_cols]
    if p.board_free:
        ext.board_off = p.board_off + shift
    ext.n_r = p.n_r + shift
    sys = ext.linearize(state)
    kc = np.concatenate([ext.cam_cols[c] for c in sorted(held)])
    oc = np.setdiff1d(np.arange(ext.n_r), kc)  # (the columns of problem, in its order)
    Sig = np.zeros((len(kc), len(kc)))
    at = 0
    for c in sorted(held):
        n = held[c][0].n_free
        Sig[at:at + n, at:at + n] = held[c][1]
        at += n
    H_ok = sys.H_rr[np.ix_(oc, kc)]
    S = sys.H_rr[np.ix_(oc, oc)]
    X_e = None
    if p.n_e:
        B = sys.H_re[oc]  # (n_o, F, 6)
        Dinv = np.linalg.inv(sys.H_ee)  # (F, 6, 6)
        Y = np.einsum("fab,kfb->fak", Dinv, sys.H_re[kc])  # D^-1 H_ek
        H_ok = H_ok - np.einsum("ofa,fak->ok", B, Y)
        S = S - np.einsum("ofa,fab,qfb->oq", B, Dinv, B)
    if len(oc):
        d = np.sqrt(np.maximum(np.diag(S), 1e-300))
        X_r = np.linalg.solve(S / np.outer(d, d), H_ok / d[:, None]) / d[:, None]
    else:
        X_r = np.zeros((0, len(kc)))
    if p.n_e:
        X_e = Y - np.einsum("fab,ofb,ok->fak", Dinv, B, X_r)
    return X_r, X_e, Sig


def held_from_record(record, names: list[str], problem: BundleProblem, state: BundleState) -> dict:
    """The ``held`` argument of :func:`held_sensitivity` from a rig result's ``options["held_covariance"]``
    (camera -> ``names``, ``covariance``, ``fix_aspect``, as :func:`~planecal.solvers.rig.calibrate_rig`
    records the intrinsics it held and propagated), for the rebuilt bundle ``problem`` at ``state``.

    Raises
    ------
    InputError
        The record is malformed (names no camera, or parameters its model does not have).
    """
    if not isinstance(record, dict):
        return {}
    out = {}
    for n, rec in record.items():
        try:
            c = names.index(n)
            lens = problem.cameras[c].model
            cov = np.asarray(rec["covariance"], dtype=np.float64)
            if cov.shape != (len(rec["names"]),) * 2:
                raise ValueError(f"covariance of shape {cov.shape} for {len(rec['names'])} parameters")
            hb = held_block(lens, state.params[c], list(rec["names"]), cov, fix_aspect=bool(rec.get("fix_aspect")))
        except (ValueError, KeyError, TypeError, IndexError) as exc:
            raise InputError(f"options.held_covariance.{n} is malformed ({exc})",
                             hint="calibrate the rig again with this planecal") from None
        if hb is not None:
            out[c] = hb
    return out
