"""The bundle problem of a saved result, rebuilt at its solution (docs/report.md, "Recomputable results").

A ``planecal-camera`` or ``planecal-rig`` file holds the solution (intrinsics, camera and board
poses, refined board points), the options of the call and, since the report was added, the
observations it was computed from. That is everything the bundle adjustment of
:mod:`planecal.solvers.bundle` consumed, so the very problem can be built again and linearised
at the saved solution: its normal equations give the full joint covariance of the intrinsics
and all poses (which the file does not store; for 500 views it would be a 3000 x 3000 matrix),
and its residuals reproduce the saved ones, which is checked (:func:`rebuild_bundle`).

Handled: single-camera results of the bundle method (board poses free, optionally the board
points refined) and of the classic method (planes at known poses, the camera pose free), and rig
results with a joint refinement (``refine`` ``full`` or ``poses``). Other methods (Tsai,
M-matrix) have no bundle to rebuild.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._errors import InputError
from ..models.base import get_model
from ..models.camera import Camera
from ..observations import Observations, View
from ..optim.loss import make_loss
from .bundle import BundleProblem, BundleState, CameraBlock
from .known_intrinsics import KnownIntrinsics, PriorBundleProblem

__all__ = ["RebuiltBundle", "rebuild_bundle", "NoObservationsError", "RESIDUAL_CHECK_PX"]

#: The saved residuals are rounded to 1e-6 px; the rebuilt ones must agree to this (pixels).
RESIDUAL_CHECK_PX = 1e-4

_BUNDLE_METHODS = ("bundle", "classic")


class NoObservationsError(InputError):
    """A result file written before results carried their observations."""


@dataclass
class RebuiltBundle:
    """A result's bundle problem and its solution.

    Attributes
    ----------
    problem
        The :class:`~planecal.solvers.bundle.BundleProblem` the solver minimised.
    state
        The saved solution as a :class:`~planecal.solvers.bundle.BundleState`.
    camera_names
        Camera of each problem camera index (``["camera"]`` for a single camera).
    frame_names
        Name of each frame (board pose) index; for a single camera the view names.
    sigma0
        The saved a-posteriori standard deviation of unit weight (pixels).
    residuals
        (V, P, 2) residuals of the rebuilt problem at the saved solution (``project - measured``).
    """

    problem: BundleProblem
    state: BundleState
    camera_names: list[str]
    frame_names: list[str]
    sigma0: float
    residuals: np.ndarray
    _make: object = None

    def camera_index(self, name: str | None) -> int:
        """Problem index of camera ``name`` (None: the only camera)."""
        if name is None:
            if len(self.camera_names) == 1:
                return 0
            raise InputError(f"the rig has several cameras ({', '.join(self.camera_names)}): name one",
                             hint="pass camera=NAME")
        if name not in self.camera_names:
            raise InputError(f"no camera named {name!r} in the result (cameras: {', '.join(self.camera_names)})")
        return self.camera_names.index(name)

    def with_image_points(self, image_points: np.ndarray) -> BundleProblem:
        """The same problem with other measured pixels (V, P, 2), e.g. re-noised ones."""
        return self._make(np.asarray(image_points, dtype=np.float64))


def _block(lens_name: str, params, free_names, fix_aspect: bool) -> CameraBlock:
    lens = get_model(lens_name)
    free = np.array([n in free_names for n in lens.param_names], dtype=bool)
    ties = [(1, 0, float(params[1] / params[0]))] if fix_aspect and not free[1] and free[0] else []
    return CameraBlock(lens, params, free, ties)


def _loss(options: dict):
    kind = options.get("loss") or "linear"
    scale = options.get("loss_scale")
    return make_loss(kind, 1.0 if scale is None else float(scale))


def _board_kw(obs_views: list[View], image_size, mask_shape, options: dict, board: np.ndarray | None) -> dict:
    """The board-refinement arguments of BundleProblem (rigorous mode), as the solvers build them."""
    rig = options.get("rigorous")
    if not rig:
        return {}
    if board is None:
        raise InputError("the result was computed with the board refined but holds no refined board points")
    design, index = Observations(image_size, obs_views).board_index()
    pidx = np.full(mask_shape, -1, dtype=np.int64)
    for i, ix in enumerate(index):
        pidx[i, : len(ix)] = ix
    sig = np.asarray(rig["board_sigma"], dtype=np.float64)
    return dict(point_index=pidx, board=design, board_sigma=sig, image_sigma=float(rig["image_sigma"]))


def _padded(views: list[View]):
    V = len(views)
    P = max(len(v) for v in views)
    obj = np.zeros((V, P, 3))
    img = np.zeros((V, P, 2))
    mask = np.zeros((V, P), dtype=bool)
    for i, v in enumerate(views):
        obj[i, : len(v)] = v.object_points
        img[i, : len(v)] = v.image_points
        mask[i, : len(v)] = True
    return obj, img, mask


def _need_observations(obs, what: str) -> None:
    if obs is None:
        raise NoObservationsError(
            f"this {what} holds no observations (it was written by a planecal that did not save them), so its "
            "joint covariance and residual positions cannot be recomputed",
            hint="calibrate again with this planecal to get a result file with its observations",
        )


def _single(result):
    if result.method not in _BUNDLE_METHODS:  # (before the observations: calibrating again would not help)
        raise InputError(f"a {result.method!r} result has no bundle adjustment whose covariance could be recomputed",
                         hint="use a result of the bundle adjustment (calibrate, the default) or of classic")
    _need_observations(result.observations, "camera result")
    obs = result.observations
    opts = result.options if isinstance(result.options, dict) else {}
    cam = result.camera
    cb = _block(cam.model, cam.params, result.free_names, bool(opts.get("fix_aspect")))
    obj, img, mask = _padded(obs.views)
    V = len(obs)
    if result.method == "classic":
        def make(im):
            return BundleProblem([cb], np.zeros(V, dtype=np.int64), np.arange(V), im, mask, obj,
                                 camera_free=np.array([True]), frames_free=False)
        R_f = np.stack([v.world_from_board.R for v in obs.views])
        t_f = np.stack([v.world_from_board.t for v in obs.views])
        cw = result.cam_from_world
        state = BundleState([cam.params.copy()], cw.R[None].copy(), cw.t[None].copy(), R_f, t_f, np.zeros((0, 3)))
    else:
        kw = _board_kw(obs.views, obs.image_size, mask.shape, opts, result.board)
        loss = _loss(opts)

        def make(im):
            return BundleProblem([cb], np.zeros(V, dtype=np.int64), np.arange(V), im, mask, obj, loss=loss, **kw)
        R_f = np.stack([p.R for p in result.poses])
        t_f = np.stack([p.t for p in result.poses])
        board = result.board.copy() if kw else np.zeros((0, 3))
        state = BundleState([cam.params.copy()], np.eye(3)[None], np.zeros((1, 3)), R_f, t_f, board)
    return make, img, state, ["camera"], list(obs.names)


def _rig(result):
    _need_observations(result.observations, "rig result")
    opts = result.options if isinstance(result.options, dict) else {}
    mode = opts.get("refine", "full")
    if mode == "none" or not np.isfinite(result.sigma0):
        raise InputError("the rig result is the linear start without a joint refinement: it has no covariance",
                         hint='calibrate the rig with refine="full" or refine="poses"')
    names = list(result.cameras)
    frames = list(result.frames)
    fidx = {f: j for j, f in enumerate(frames)}
    rig_obs = result.observations
    missing = [n for n in names if n not in rig_obs.cameras]
    if missing:
        raise InputError(f"the saved observations lack camera(s) {', '.join(missing)}")
    fix_aspect = opts.get("fix_aspect", {})
    blocks, vc, vf, views = [], [], [], []
    for c, n in enumerate(names):
        rc = result.cameras[n]
        fa = bool(fix_aspect.get(n)) if isinstance(fix_aspect, dict) else bool(fix_aspect)
        blocks.append(_block(rc.camera.model, rc.camera.params, rc.free_names, fa))
        for v in rig_obs.cameras[n].views:
            if v.name not in fidx:
                raise InputError(f"camera {n!r} observed frame {v.name!r}, which the rig result does not hold")
            vc.append(c)
            vf.append(fidx[v.name])
            views.append(v)
    obj, img, mask = _padded(views)
    ref = names.index(result.reference)
    camera_free = np.ones(len(names), dtype=bool)
    camera_free[ref] = False
    tagged = [View(f"{c}/{v.name}", v.object_points, v.image_points, v.ids) for c, v in zip(vc, views)]
    kw = _board_kw(tagged, rig_obs.cameras[names[0]].image_size, mask.shape, opts, result.board)
    loss = _loss(opts)
    vc_a, vf_a = np.array(vc, dtype=np.int64), np.array(vf, dtype=np.int64)

    priors, prior_sigma = _rig_priors(opts, names, {n: result.cameras[n].camera for n in names})

    def make(im):
        if priors:
            return PriorBundleProblem(blocks, vc_a, vf_a, im, mask, obj, camera_free=camera_free, loss=loss,
                                      priors=priors, prior_sigma=prior_sigma, **kw)
        return BundleProblem(blocks, vc_a, vf_a, im, mask, obj, camera_free=camera_free, loss=loss, **kw)
    R_c = np.stack([result.cam_from_ref[n].R for n in names])
    t_c = np.stack([result.cam_from_ref[n].t for n in names])
    R_f = np.stack([result.frames[f].R for f in frames])
    t_f = np.stack([result.frames[f].t for f in frames])
    board = result.board.copy() if kw else np.zeros((0, 3))
    state = BundleState([result.cameras[n].camera.params.copy() for n in names], R_c, t_c, R_f, t_f, board)
    return make, img, state, names, frames


def _rig_priors(opts: dict, names: list[str], cameras: dict[str, Camera]) -> tuple[dict, float]:
    """The Gaussian priors on the known intrinsics of a rig calibrated with ``refine_intrinsics``
    (camera index -> ``(positions, mean, L)`` of :class:`~planecal.solvers.known_intrinsics.PriorBundleProblem`)
    and their image sigma, as the solver recorded them (``options["intrinsics"][name]``: ``prior``,
    ``prior_mean``, ``prior_covariance``; ``options["intrinsics_prior_sigma"]``). ``({}, 1.0)`` without any."""
    info = opts.get("intrinsics")
    sigma = opts.get("intrinsics_prior_sigma")
    if not isinstance(info, dict) or sigma is None:
        return {}, 1.0
    priors = {}
    for c, n in enumerate(names):
        rec = info.get(n)
        if not isinstance(rec, dict) or not rec.get("prior"):
            continue
        pnames = list(rec["prior"])
        if "prior_covariance" not in rec or "prior_mean" not in rec:
            raise InputError(f"camera {n!r} was refined under a prior on its intrinsics that the file does not hold "
                             "(written by an older planecal), so its covariance cannot be recomputed",
                             hint="calibrate the rig again with this planecal")
        cam = cameras[n]
        try:  # (the marginal's factor as the solver formed it: KnownIntrinsics.prior)
            pr = KnownIntrinsics(cam, np.asarray(rec["prior_covariance"], dtype=np.float64), pnames,
                                 f"options.intrinsics.{n}").prior(pnames)
        except (TypeError, ValueError) as exc:
            raise InputError(f"options.intrinsics.{n}: the prior is malformed ({exc})") from None
        if pr is None:
            raise InputError(f"options.intrinsics.{n}.prior_covariance is not a covariance (not positive definite)")
        pos = np.array([cam.param_names.index(q) for q in pr[0]], dtype=np.int64)
        priors[c] = (pos, np.asarray(rec["prior_mean"], dtype=np.float64), pr[1])
    return priors, float(sigma)


def _saved_residuals(result, problem: BundleProblem, names: list[str]) -> np.ndarray:
    """The residuals stored in the result, in the problem's (V, P, 2) layout."""
    out = np.zeros_like(problem.img)
    if hasattr(result, "cameras"):
        per_view = [r for n in names for r in result.cameras[n].residuals]
    else:
        per_view = list(result.residuals)
    for i, r in enumerate(per_view):
        out[i, : len(r)] = r
    return out


def rebuild_bundle(result) -> RebuiltBundle:
    """The bundle problem of a saved result and its solution, checked against the saved residuals.

    Parameters
    ----------
    result
        A :class:`~planecal.CalibrationResult` (methods ``bundle`` and ``classic``) or a
        :class:`~planecal.RigResult` with a joint refinement, holding its observations.

    Returns
    -------
    RebuiltBundle

    Raises
    ------
    NoObservationsError
        The result holds no observations (a file of an older planecal).
    InputError
        A method without a bundle adjustment, a rig without a refinement, or observations that
        do not reproduce the saved residuals (to :data:`RESIDUAL_CHECK_PX`): the file was edited.
    """
    if hasattr(result, "cameras") and hasattr(result, "cam_from_ref"):
        make, img, state, names, frames = _rig(result)
    elif hasattr(result, "camera") and hasattr(result, "poses"):
        make, img, state, names, frames = _single(result)
    elif hasattr(result, "Bbar") or hasattr(getattr(result, "camera", None), "Bbar"):  # (a two-plane model)
        raise InputError("a two-plane model is not a bundle-adjusted calibration result: its mappings have no "
                         "covariance to propagate",
                         hint="its uncertainty is a bootstrap of re-fits: planecal report MODEL.json, or "
                              "planecal.report.twoplane.twoplane_diagnostics(model)")
    else:
        raise InputError(f"a {type(result).__name__} is not a bundle-adjusted calibration result",
                         hint="pass a camera result (planecal-camera) or a rig result (planecal-rig)")
    problem = make(img)
    res = problem.residuals(state)
    saved = _saved_residuals(result, problem, names)
    if saved.shape == res.shape:
        err = float(np.max(np.abs(np.where(problem.mask[..., None], res - saved, 0.0)), initial=0.0))
    else:
        err = np.inf
    if not err <= RESIDUAL_CHECK_PX:
        raise InputError(
            f"the observations saved in the result do not reproduce its residuals (largest difference {err:.3g} px): "
            "the file was edited or mixes two calibrations",
            hint="calibrate again to get a consistent result file",
        )
    return RebuiltBundle(problem, state, names, frames, float(result.sigma0), res, make)
