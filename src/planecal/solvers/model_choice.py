"""Choosing the lens model: ``calibrate(observations, model="auto")`` (``--model auto``).

docs/methods/wide_angle.md, "Choosing a model". Every candidate -- the perspective family's
default (:data:`~planecal.solvers.single.DEFAULT_DISTORTION`, OpenCV's five terms) and every
registered wide-angle model (:func:`~planecal.models.available_models` ``("wide")``) -- is
calibrated on the training views; each held-out view's pose is then fitted with that
candidate's intrinsics fixed (a start from the rays, :func:`~.wide_init.poses_from_rays`, then
the bundle over the pose alone), and the candidate with the lowest RMS over the held-out points
wins. The held-out views are every fifth view (views 2, 7, 12, ...; one view when there are
fewer than ten), so the choice is reproducible. A candidate within 1 % of the best held-out
RMS with fewer parameters is preferred (the data cannot tell them apart). The winner is then
calibrated on all views; its result records every candidate (``init["model_selection"]``).

The held-out error measures what matters -- how well the model predicts views it was not
fitted to -- where the training RMS always favours the model with more parameters and
``sigma0`` assumes the model is right.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .._errors import InputError, PlanecalError
from ..models.base import available_models, get_model, model_for_terms
from ..models.camera import Camera
from ..observations import Observations
from ..optim.lm import LMOptions
from .bundle import BundleProblem, BundleState, CameraBlock, solve_bundle
from .observability import AUTO_DISTORTION_MODEL
from .wide_init import poses_from_rays

__all__ = ["choose_model", "choose_distortion", "candidate_models", "held_out_rms", "TIE_TOLERANCE",
           "DISTORTION_LADDER", "SIGNIFICANCE"]

#: Relative held-out RMS difference below which the smaller model is preferred.
TIE_TOLERANCE = 0.01
_PERSPECTIVE_TERMS = ("k1", "k2", "p1", "p2", "k3")


def candidate_models() -> list[str]:
    """The models ``model="auto"`` tries: the perspective default, then every wide-angle model."""
    return [model_for_terms(_PERSPECTIVE_TERMS)] + available_models("wide")


def held_out_rms(camera: Camera, obs: Observations) -> tuple[float, np.ndarray]:
    """RMS (px) of views whose poses are fitted with ``camera``'s intrinsics fixed.

    Returns the RMS over all points and the per-view RMS (inf where the pose cannot be found).
    """
    lens = camera.lens
    obj, img, mask, _ = obs.padded(with_index=False)
    rays, ok = camera.unproject(img)
    R, t = poses_from_rays(rays, obj, mask & ok)
    V = len(obs)
    block = CameraBlock(lens, camera.params, np.zeros(lens.n_params, dtype=bool))
    problem = BundleProblem([block], np.zeros(V, dtype=np.int64), np.arange(V), img, mask, obj)
    state = BundleState([camera.params.copy()], np.eye(3)[None], np.zeros((1, 3)), R, t, np.zeros((0, 3)))
    sol = solve_bundle(problem, state, options=LMOptions(max_iterations=50), raise_on_singular=False)
    sq = np.sum(sol.residuals**2, -1) * mask
    per_view = np.sqrt(sq.sum(1) / np.maximum(mask.sum(1), 1))
    per_view = np.where(np.isfinite(per_view), per_view, np.inf)
    return float(np.sqrt(np.sum(sq) / max(int(mask.sum()), 1))), per_view


def _split(n: int) -> np.ndarray:
    """Indices of the held-out views: every fifth from the third, at least one."""
    held = np.arange(2, n, 5) if n >= 10 else np.array([n // 2])
    return held



def _train_test(obs, min_views: int, what: str, alternative: str):
    """The training views, the held-out views (:func:`_split`) and their indices for a choice
    ``what``; an error when fewer than ``min_views`` views remain to calibrate each candidate."""
    held = _split(len(obs))
    train_idx = np.setdiff1d(np.arange(len(obs)), held)
    if len(train_idx) < min_views:
        raise InputError(
            f"{what} holds out {len(held)} of the {len(obs)} views and needs {min_views} others to "
            "calibrate each candidate",
            hint=f"give at least {min_views + 1} views, or {alternative}",
        )
    return obs.subset(train_idx.tolist()), obs.subset(held.tolist()), held

def choose_model(calibrate: Callable, observations: Observations, options: dict):
    """``calibrate(observations, model="auto", **options)``: see the module docstring.

    Parameters
    ----------
    calibrate
        :func:`planecal.solvers.single.calibrate` (passed in, so that this module does not
        import it).
    options
        The other keyword arguments of the call; ``distortion``, ``fix``, ``start`` and
        ``initial_camera`` name terms of one model and cannot be combined with ``"auto"``.

    Returns
    -------
    CalibrationResult
        Of the chosen model on all views, with ``init["model_selection"]``: the candidates
        (model, training RMS, sigma0, held-out RMS, error if it failed), the held-out views,
        the choice and the reason.

    Raises
    ------
    InputError
        An option that cannot go with ``"auto"``, too few views to hold some out, or no
        candidate could be calibrated (the message lists why each failed).
    """
    for name in ("distortion", "fix", "start", "initial_camera"):
        if options.get(name):
            raise InputError(
                f"model='auto' chooses the model and its terms itself; {name}= cannot go with it",
                hint="name a model (e.g. model='kb4') to pass distortion terms, fixed parameters or starts",
            )
    obs = observations
    train, test, held = _train_test(obs, int(options.get("min_views", 3)), "model='auto'", "name the model")
    kw = {k: v for k, v in options.items() if k not in ("distortion", "fix", "start", "initial_camera")}
    rows = []
    for name in candidate_models():
        row: dict = {"model": name, "family": get_model(name).family, "n_params": None}
        try:
            r = calibrate(train, model=name, **kw)
            h, per_view = held_out_rms(r.camera, test)
            row.update(rms=r.rms, sigma0=r.sigma0, held_out_rms=h, n_params=len(r.free_names),
                       held_out_per_view=per_view.tolist())
        except PlanecalError as exc:
            row.update(error=exc.message)
        rows.append(row)
    ok = [r for r in rows if "error" not in r and np.isfinite(r["held_out_rms"])]
    if not ok:
        raise InputError(
            "model='auto': no candidate model could be calibrated ("
            + "; ".join(f"{r['model']}: {r.get('error', 'held-out views not fitted')}" for r in rows) + ")",
            hint="check the target description and the detections, or name a model",
        )
    best = min(ok, key=lambda r: r["held_out_rms"])
    close = [r for r in ok if r["held_out_rms"] <= best["held_out_rms"] * (1.0 + TIE_TOLERANCE)]
    chosen = min(close, key=lambda r: (r["n_params"], r["held_out_rms"]))
    others = ", ".join(f"{r['model']} {r['held_out_rms']:.4g} px" for r in ok if r is not chosen)
    failed = ", ".join(f"{r['model']} failed ({r['error']})" for r in rows if "error" in r)
    reason = f"lowest held-out RMS ({chosen['held_out_rms']:.4g} px on {len(held)} held-out views"
    if chosen is not best:
        reason += (f"; within {TIE_TOLERANCE:.0%} of {best['model']}'s {best['held_out_rms']:.4g} px "
                   "with fewer parameters")
    reason += f"; others: {others or 'none'}" + (f"; {failed}" if failed else "") + ")"
    result = calibrate(obs, model=chosen["model"], **kw)
    result.init = dict(result.init)
    result.init["model_selection"] = {
        "candidates": rows,
        "held_out_views": [obs.names[i] for i in held],
        "chosen": chosen["model"],
        "reason": reason,
    }
    result.options = dict(result.options)
    result.options["model_selection"] = "auto"
    return result


#: The distortion terms ``distortion="auto"`` tries, simplest first (docs/weak_data.md).
DISTORTION_LADDER = ((), ("k1",), ("k1", "k2"), ("k1", "k2", "p1", "p2"), ("k1", "k2", "p1", "p2", "k3"))
#: A term is determined when it lies more than this many standard deviations from zero.
SIGNIFICANCE = 3.0


def choose_distortion(calibrate: Callable, observations: Observations, options: dict):
    """``calibrate(observations, distortion="auto", **options)``: the richest distortion the data determine.

    Each rung of :data:`DISTORTION_LADDER` (``none < k1 < k1,k2 < k1,k2,p1,p2 < k1,k2,p1,p2,k3``) is
    calibrated on the training views (the held-out split of :func:`choose_model`) and its held-out
    views' RMS measured with its intrinsics fixed (:func:`held_out_rms`). Going up the ladder, a
    rung replaces the current choice when every one of its terms lies more than
    :data:`SIGNIFICANCE` standard deviations from zero and its held-out RMS is not worse than the
    current choice's; the choice is then calibrated on all views. The result records every rung
    (``init["distortion_selection"]``: terms, training RMS, held-out RMS, the smallest
    ``|value| / sigma`` of its terms, or why it failed) and the reason of the choice.

    Raises
    ------
    InputError
        ``model`` other than ``opencv5`` (the ladder's terms are opencv5's: ``opencv8`` was calibrated and
        recorded as ``opencv5`` without a word), ``fix`` or ``start`` naming distortion terms, too few views
        to hold some out, or no rung could be calibrated.
    """
    model = options.get("model")
    if model not in (None, AUTO_DISTORTION_MODEL):  # (opencv8 was calibrated and recorded as opencv5 without a word)
        raise InputError(f"distortion='auto' chooses among the terms k1,k2,p1,p2,k3 of the {AUTO_DISTORTION_MODEL} "
                         f"model; model={model!r} cannot go with it",
                         hint=f"drop model, or give model='{AUTO_DISTORTION_MODEL}', or name the distortion terms "
                              f"of model={model!r}")
    for name in ("fix", "start"):
        val = options.get(name) or ()
        names = [s.strip() for s in val.split(",")] if isinstance(val, str) else list(val)
        bad = [n for n in names if n in DISTORTION_LADDER[-1]]
        if bad:
            raise InputError(f"distortion='auto' chooses the distortion terms itself; {name}= names {', '.join(bad)}",
                             hint="name the distortion terms to fix or start them")
    obs = observations
    train, test, held = _train_test(obs, int(options.get("min_views", 3)), "distortion='auto'",
                                    "name the distortion terms")
    kw = {k: v for k, v in options.items() if k not in ("distortion", "model")}
    kw["model"] = AUTO_DISTORTION_MODEL
    rows, chosen = [], None
    for terms in DISTORTION_LADDER:
        row: dict = {"terms": list(terms)}
        try:
            r = calibrate(train, distortion=list(terms) or "none", **kw)
            h, _ = held_out_rms(r.camera, test)
            z = min((abs(r.params[t]) / r.std[t] if r.std[t] > 0 else np.inf for t in terms), default=np.inf)
            row.update(rms=r.rms, held_out_rms=h, min_z=float(z))
        except PlanecalError as exc:
            row.update(error=exc.message)
        rows.append(row)
        if "error" in row or not np.isfinite(row["held_out_rms"]):
            continue
        if chosen is None or (row["min_z"] > SIGNIFICANCE and row["held_out_rms"] <= chosen["held_out_rms"]):
            chosen = row
    if chosen is None:
        raise InputError("distortion='auto': no candidate could be calibrated ("
                         + "; ".join(f"{','.join(r['terms']) or 'none'}: {r.get('error', 'held-out views not fitted')}"
                                     for r in rows) + ")",
                         hint="check the target description and the detections, or name the distortion terms")
    richer = [r for r in rows[rows.index(chosen) + 1:] if "error" not in r]
    why = [f"{','.join(r['terms'])}: " + (f"a term within {SIGNIFICANCE:g} sigma of zero (|value|/sigma "
                                          f"{r['min_z']:.2g})" if r["min_z"] <= SIGNIFICANCE else
                                          f"held-out RMS {r['held_out_rms']:.4g} px not better") for r in richer]
    reason = (f"held-out RMS {chosen['held_out_rms']:.4g} px on {len(held)} held-out views, every term beyond "
              f"{SIGNIFICANCE:g} sigma" + (f"; not richer: {'; '.join(why)}" if why else ""))
    result = calibrate(obs, distortion=chosen["terms"] or "none", **kw)
    result.init = dict(result.init)
    result.init["distortion_selection"] = {"candidates": rows, "held_out_views": [obs.names[i] for i in held],
                                           "chosen": chosen["terms"], "reason": reason}
    result.options = dict(result.options)
    result.options["distortion_selection"] = "auto"
    return result
