"""Choosing the lens model (``model="auto"``, ``--model auto``) and the distortion terms
(``distortion="auto"``, ``--distortion auto``) from held-out views.

docs/methods/wide_angle.md, "Choosing a model", and docs/weak_data.md, "--distortion auto". The
held-out views are every fifth view (views 2, 7, 12, ...; one view when there are fewer than ten),
so the choice is reproducible. Every candidate is calibrated on the other views; each held-out
view's pose is then fitted with that candidate's intrinsics fixed (a start from the rays,
:func:`~.wide_init.poses_from_rays`, then the bundle over the pose alone), and the squared
residuals over the held-out points measure how well the candidate predicts views it was not fitted
to -- where the training RMS always favours the model with more parameters and ``sigma0`` assumes
the model is right. Two candidates are compared on the same held-out points (a paired test,
:func:`held_out_worse`): one is worse only when its held-out RMS is more than :data:`TIE_TOLERANCE`
higher **and** the paired difference exceeds :data:`SIGNIFICANCE` standard errors; anything less is
the comparison's own noise.

``model="auto"``: every candidate -- the perspective family's default
(:data:`~planecal.solvers.single.DEFAULT_DISTORTION`, OpenCV's five terms) and every registered
wide-angle model (:func:`~planecal.models.available_models` ``("wide")``) -- that is not worse than
the one of lowest held-out RMS is in the running; of these, a candidate whose fit the views
determine (no observability finding, no parameter on a bound of its range: what its warnings would
name) wins over one they do not; of those within :data:`TIE_TOLERANCE` of the lowest of them the
perspective default (the families describe an ordinary lens alike, and the wide models have fewer
parameters), then the one with fewer parameters, then the lower held-out RMS.
The winner is calibrated on all views; its result records every candidate
(``init["model_selection"]``).

``distortion="auto"``: :func:`choose_distortion`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .._errors import CriticalMotionError, DegenerateGeometryError, InputError, PlanecalError
from ..models.base import available_models, get_model, model_for_terms
from ..models.camera import Camera
from ..observations import Observations
from ..optim.lm import LMOptions
from .bundle import BundleProblem, BundleState, CameraBlock, solve_bundle
from .observability import AUTO_DISTORTION_MODEL, AUTO_FEWER, findings
from .wide_init import poses_from_rays

__all__ = ["choose_model", "choose_distortion", "candidate_models", "held_out_rms", "held_out_residuals",
           "held_out_worse", "TIE_TOLERANCE", "DISTORTION_CANDIDATES", "SIGNIFICANCE", "PAIR_CHI2"]

#: Relative held-out RMS difference within which two candidates are not told apart.
TIE_TOLERANCE = 0.01
#: A term is determined when it lies more than this many standard deviations from zero; a held-out
#: RMS difference counts when the paired difference is more than this many standard errors.
SIGNIFICANCE = 3.0
#: The tangential pair (p1, p2) is determined when ``p^T C^-1 p`` (C its 2 x 2 covariance) exceeds this:
#: the chi-square quantile of 2 degrees of freedom with the false-alarm rate of :data:`SIGNIFICANCE`
#: (two-sided, 0.27 %); for 2 degrees of freedom the survival function is ``exp(-x / 2)``.
PAIR_CHI2 = -2.0 * math.log(math.erfc(SIGNIFICANCE / math.sqrt(2.0)))
_PERSPECTIVE_TERMS = ("k1", "k2", "p1", "p2", "k3")


def candidate_models() -> list[str]:
    """The models ``model="auto"`` tries: the perspective default, then every wide-angle model."""
    return [model_for_terms(_PERSPECTIVE_TERMS)] + available_models("wide")


def held_out_residuals(camera: Camera, obs: Observations) -> tuple[np.ndarray, np.ndarray]:
    """Squared residual norms (px^2) of views whose poses are fitted with ``camera``'s intrinsics fixed.

    Returns ``(sq, mask)``, both (V, N_max) over the padded points of ``obs``: ``sq`` is
    ``|projected - measured|^2`` (0 where ``mask`` is False; inf in a view whose pose cannot be found).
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
    sq = np.where(mask, np.sum(sol.residuals**2, -1), 0.0)
    lost = ~np.all(np.isfinite(sq), axis=1)
    sq[lost] = np.where(mask[lost], np.inf, 0.0)
    return sq, mask


def held_out_rms(camera: Camera, obs: Observations) -> tuple[float, np.ndarray]:
    """RMS (px) of views whose poses are fitted with ``camera``'s intrinsics fixed.

    Returns the RMS over all points and the per-view RMS (inf where the pose cannot be found).
    """
    return _rms(*held_out_residuals(camera, obs))


def _rms(sq: np.ndarray, mask: np.ndarray) -> tuple[float, np.ndarray]:
    """RMS over all points and per view of :func:`held_out_residuals`' ``(sq, mask)``."""
    per_view = np.sqrt(sq.sum(1) / np.maximum(mask.sum(1), 1))
    return float(np.sqrt(np.sum(sq) / max(int(mask.sum()), 1))), per_view


def held_out_worse(sq_a: np.ndarray, sq_b: np.ndarray, mask: np.ndarray) -> tuple[bool, float, float]:
    """Whether candidate ``a`` predicts the held-out points worse than ``b`` beyond the comparison's noise.

    Both candidates are measured on the same held-out points (:func:`held_out_residuals`), so the test is
    paired: over the points, ``d = |r_a|^2 - |r_b|^2`` has mean ``m`` and standard error
    ``s = std(d) / sqrt(n)``, and ``z = m / s``. ``a`` is worse when its held-out RMS exceeds ``b``'s by
    more than :data:`TIE_TOLERANCE` **and** ``z`` exceeds :data:`SIGNIFICANCE`: a difference within
    either is noise (10 held-out views of 15 points differ by 1 % between two fits of the same data) and
    cannot veto a term, or make a model win, that the data otherwise determine. The points of one view
    share its fitted pose, so ``s`` is if anything too small, and the test errs towards "worse".

    Returns ``(worse, relative RMS difference (rms_a / rms_b - 1), z)``.
    """
    d = (sq_a - sq_b)[mask]
    ra, rb = np.sqrt(np.mean(sq_a[mask])), np.sqrt(np.mean(sq_b[mask]))
    rel = float(ra / rb - 1.0) if rb > 0 else (0.0 if ra == 0 else np.inf)
    if not np.all(np.isfinite(d)):
        return bool(rel > 0), rel, float(np.inf if rel > 0 else -np.inf)
    se = float(np.std(d, ddof=1) / np.sqrt(d.size)) if d.size > 1 else 0.0
    m = float(np.mean(d)) if d.size else 0.0
    z = m / se if se > 0 else (np.inf if m > 0 else (-np.inf if m < 0 else 0.0))
    return bool(rel > TIE_TOLERANCE and z > SIGNIFICANCE), rel, float(z)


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


def _degenerate_training(errors: list[PlanecalError], what: str, held: list[str], alternative: str):
    """The error to raise where every candidate failed on the training views because they are degenerate (the
    same geometry error for each, e.g. a critical motion that the held-out views would have broken), or None.

    The candidates' list repeated one message per candidate, under "no candidate could be calibrated" and a
    hint to check the target and the detections, though the views together calibrate."""
    if not errors or not all(isinstance(e, DegenerateGeometryError) for e in errors):
        return None
    first = errors[0]
    msg = (f"{what} calibrates its candidates on the views without the held-out ones ({', '.join(held)}), and "
           f"those views alone are degenerate for every candidate: {first.message}")
    hint = (f"{alternative} (the calibration then uses every view), or add views like the held-out ones so that "
            "the others determine the camera without them")
    if isinstance(first, CriticalMotionError):
        return CriticalMotionError(msg, first.views, hint)
    return DegenerateGeometryError(msg, hint)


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
        (model, training RMS, sigma0, held-out RMS, the parameters its fit does not determine,
        its held-out comparison with the best, error if it failed), the held-out views, the
        choice and the reason.

    Raises
    ------
    InputError
        An option that cannot go with ``"auto"``, too few views to hold some out, or no
        candidate could be calibrated (the message lists why each failed).
    DegenerateGeometryError
        (:class:`CriticalMotionError` among them) every candidate failed because the training views (without the
        held-out ones) are degenerate: :func:`_degenerate_training`.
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
    points = np.concatenate([v.image_points for v in train.views])
    rows, sqs, mask, errors = [], {}, None, []
    for name in candidate_models():
        row: dict = {"model": name, "family": get_model(name).family, "n_params": None}
        try:
            r = calibrate(train, model=name, **kw)
            sqs[name], mask = held_out_residuals(r.camera, test)
            h, per_view = _rms(sqs[name], mask)
            row.update(rms=r.rms, sigma0=r.sigma0, held_out_rms=h, n_params=len(r.free_names),
                       held_out_per_view=per_view.tolist(), undetermined=_undetermined(r, points))
        except PlanecalError as exc:
            row.update(error=exc.message)
            errors.append(exc)
        rows.append(row)
    ok = [r for r in rows if "error" not in r and np.isfinite(r["held_out_rms"])]
    if not ok:
        if len(errors) == len(rows):
            exc = _degenerate_training(errors, "model='auto'", [obs.names[i] for i in held], "name a model")
            if exc is not None:
                raise exc
        raise InputError(
            "model='auto': no candidate model could be calibrated ("
            + "; ".join(f"{r['model']}: {r.get('error', 'held-out views not fitted')}" for r in rows) + ")",
            hint="check the target description and the detections, or name a model",
        )
    best = min(ok, key=lambda r: r["held_out_rms"])
    for r in ok:
        worse, rel, z = held_out_worse(sqs[r["model"]], sqs[best["model"]], mask)
        r.update(worse_than_best=worse, vs_best={"relative": rel, "z": z})
    close = [r for r in ok if not r["worse_than_best"]]  # the held-out views cannot tell these from the best
    level = min(_undetermined_level(r["undetermined"]) for r in close)
    sound = [r for r in close if _undetermined_level(r["undetermined"]) == level]  # the best determined of these
    ref = min(sound, key=lambda r: r["held_out_rms"])
    # a tie (within 1 % of the lowest of the best determined): the perspective default first, then fewer
    # parameters. The wide models have fewer (eucm 6, kb4 8 against opencv5's 9), so an ordinary lens, which
    # every family describes alike, went to a wide model that OpenCV's pinhole formats do not hold
    tie = [r for r in sound if r["held_out_rms"] <= ref["held_out_rms"] * (1.0 + TIE_TOLERANCE)]
    chosen = min(tie, key=lambda r: (r["family"] != "perspective", r["n_params"], r["held_out_rms"]))

    def said(r):
        names = undetermined_names(r["undetermined"])
        return f"{r['model']} {r['held_out_rms']:.4g} px" + (f" (undetermined: {', '.join(names)})" if names else "")

    others = ", ".join(said(r) for r in ok if r is not chosen)
    failed = ", ".join(f"{r['model']} failed ({r['error']})" for r in rows if "error" in r)
    reason = ("lowest held-out RMS (" if chosen is best else "held-out RMS within the noise of the lowest (") + \
        f"{chosen['held_out_rms']:.4g} px on {len(held)} held-out views"
    if ref is not best:
        less = " or ".join(r["model"] for r in close if r not in sound)
        reason += (f"; the lowest, {best['model']}'s {best['held_out_rms']:.4g} px: {ref['vs_best']['relative']:+.1%} "
                   f"for {ref['model']}, paired difference {ref['vs_best']['z']:.2g} sigma, where worse means beyond "
                   f"{TIE_TOLERANCE:.0%} and {SIGNIFICANCE:g} sigma; "
                   + (f"the views determine its fit, not {less}'s" if level == 0 else
                      f"its fit is better determined than {less}'s"))
    if chosen is not ref:
        reason += (f"; within {TIE_TOLERANCE:.0%} of {ref['model']}'s {ref['held_out_rms']:.4g} px"
                   + (", the perspective model in a tie with wide-angle ones" if chosen["family"] == "perspective"
                      and ref["family"] != "perspective" else " with fewer parameters"))
    reason += f"; others: {others or 'none'}" + (f"; {failed}" if failed else "") + ")"
    result = calibrate(obs, model=chosen["model"], **kw)
    result.warnings = list(result.warnings) + _family_tie_warnings(chosen, close, sound)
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


def _family_tie_warnings(chosen: dict, close: list[dict], sound: list[dict]) -> list[str]:
    """A warning when ``model="auto"`` chose a wide-angle model although the held-out views do not tell a
    perspective candidate from it (one in ``close``): the choice was then made by how well the views
    determine the fits, or by a held-out RMS within the comparison's noise, and the wide model does not go to
    OpenCV's pinhole formats."""
    if chosen["family"] == "perspective":
        return []
    out = []
    for r in close:
        if r["family"] != "perspective":
            continue
        why = (f"the views determine {chosen['model']}'s fit better (not {r['model']}'s: "
               f"{', '.join(r['undetermined'])})" if r not in sound else
               "its held-out RMS is the lower, within the comparison's noise")
        out.append(f"model='auto' chose {chosen['model']} (held-out RMS {chosen['held_out_rms']:.4g} px) over "
                   f"{r['model']} ({r['held_out_rms']:.4g} px, {r['vs_best']['relative']:+.1%} of the lowest, paired "
                   f"difference {r['vs_best']['z']:.2g} sigma), which the held-out views do not tell apart from it, "
                   f"because {why}; {chosen['model']} is a wide-angle model, which OpenCV's pinhole formats "
                   f"(export --format opencv) do not hold: calibrate with the {r['model']} model where those are "
                   "needed")
    return out


def _undetermined(result, points: np.ndarray) -> list[str]:
    """What a candidate's fit leaves undetermined: the parameters of its observability findings
    (:func:`~planecal.solvers.observability.findings`, given the training views' image ``points``) and
    those that ended on a bound of their range (the fit is then no minimum), as its warnings name them."""
    found = [f.parameter for f in findings(result.camera, result.std, result.covariance, result.free_names,
                                           points=points)]
    bound = [f"{n} on its bound" for n, *_ in result.camera.lens.on_range_bound(
        result.camera.params, result.free_names, result.std)]
    return list(dict.fromkeys(found)) + bound


#: The parameters a calibration is for: a fit that leaves one of these undetermined ranks below one that
#: leaves only distortion or wide-angle shape parameters undetermined (:func:`_undetermined_level`).
_CORE = frozenset(("fx", "fy", "cx", "cy", "skew"))


def undetermined_names(undetermined: list[str]) -> list[str]:
    """The parameters of :func:`_undetermined`'s findings, each once and in order: the findings name single
    parameters and correlated groups (``"xi,k1,k2"``), which share parameters (omni on a narrow lens listed
    ``fx, fy, xi,k1,k2,p1,p2, fx,fy,xi,k1``)."""
    return list(dict.fromkeys(n.strip() for u in undetermined for n in u.split(",")))


def _undetermined_level(undetermined: list[str]) -> int:
    """How undetermined a candidate's fit is (:func:`_undetermined`), for ``model="auto"``: 0 determined;
    1 only distortion or shape parameters undetermined (e.g. the distortion at the image corners); 2 a
    focal length, principal point or skew among them (also in a correlated pair); 3 a parameter on a bound
    of its range (the fit is no minimum of the reprojection error)."""
    if any(u.endswith(" on its bound") for u in undetermined):
        return 3
    if any(_CORE & set(u.split(",")) for u in undetermined):
        return 2
    return int(bool(undetermined))


#: The distortion terms ``distortion="auto"`` tries, fewest first (docs/weak_data.md): the radial ladder
#: ``k1 < k1,k2 < k1,k2,k3``, each rung with and without the tangential pair ``p1,p2``, and none.
DISTORTION_CANDIDATES = ((), ("k1",), ("k1", "k2"), ("k1", "p1", "p2"), ("k1", "k2", "k3"), ("k1", "k2", "p1", "p2"),
                         ("k1", "k2", "p1", "p2", "k3"))
_TANGENTIAL = ("p1", "p2")


def _terms_test(r, terms) -> tuple[dict, float | None, list[str]]:
    """Whether a candidate's fit ``r`` determines its ``terms``: each radial term more than
    :data:`SIGNIFICANCE` sigma from zero, the tangential pair jointly (``p^T C^-1 p`` >
    :data:`PAIR_CHI2`). Returns ``|value| / sigma`` of every term, the pair's chi-square (None
    without the pair) and the failures in words (empty when every term is determined).

    The standard deviations are the reported ones times the fit's ``scatter_factors`` where the
    views scatter more than they allow (:mod:`~planecal.solvers.view_scatter`; correlated corner
    errors of real detectors make the formal ones 2-7x small, and a term "determined" at 10 formal
    sigma may then be noise)."""
    f = {t: max(1.0, float(r.scatter_factors.get(t, 1.0))) for t in terms}
    z = {t: float(abs(r.params[t]) / (r.std[t] * f[t])) if r.std[t] > 0 else float("inf") for t in terms}
    fails = [f"{t} within {SIGNIFICANCE:g} sigma of zero (|{t}|/sigma {z[t]:.2g})"
             for t in terms if t not in _TANGENTIAL and not z[t] > SIGNIFICANCE]
    chi2 = None
    if _TANGENTIAL[0] in terms:
        ix = [r.free_names.index(t) for t in _TANGENTIAL]
        scale = np.array([f[t] for t in _TANGENTIAL])
        C = np.asarray(r.covariance)[np.ix_(ix, ix)] * np.outer(scale, scale)
        p = np.array([r.params[t] for t in _TANGENTIAL])
        try:
            chi2 = float(p @ np.linalg.solve(C, p))
        except np.linalg.LinAlgError:
            chi2 = float("nan")
        if not chi2 > PAIR_CHI2:  # (NaN: not determined)
            fails.append(f"p1,p2 jointly within {SIGNIFICANCE:g} sigma of zero (chi-square {chi2:.3g} <= "
                         f"{PAIR_CHI2:.3g}, 2 degrees of freedom; |p1|/sigma {z['p1']:.2g}, |p2|/sigma {z['p2']:.2g})")
    return z, chi2, fails


def _name(terms) -> str:
    return ",".join(terms) or "none"


def auto_fewer(terms) -> str:
    """The advice to estimate fewer terms than ``distortion="auto"`` chose (``terms``): the chosen terms but
    the last, ``p1, p2`` dropped as a pair (``e.g. distortion="k1"`` after ``k1,k2``; ``"none"`` after one term).
    The advice of other results, ``distortion auto``, would name the option that chose them."""
    fewer = list(terms)[:-1]
    if ("p1" in fewer) != ("p2" in fewer):
        fewer = [t for t in fewer if t not in _TANGENTIAL]
    return f'e.g. distortion="{_name(fewer)}"'


def choose_distortion(calibrate: Callable, observations: Observations, options: dict):
    """``calibrate(observations, distortion="auto", **options)``: the richest distortion the data determine.

    The candidates are :data:`DISTORTION_CANDIDATES`: ``none``, the radial terms ``k1 < k1,k2 <
    k1,k2,k3`` and each of these with the tangential pair ``p1,p2``. Every candidate is calibrated on the
    training views (the held-out split of :func:`choose_model`) and its held-out views' squared residuals
    measured with its intrinsics fixed (:func:`held_out_residuals`). A candidate passes when

    * the data determine each of its terms: each radial term lies more than :data:`SIGNIFICANCE`
      standard deviations from zero, and the tangential pair jointly (its chi-square ``p^T C^-1 p`` above
      :data:`PAIR_CHI2`, the same false-alarm rate). The pair is one effect -- a decentred lens element,
      whose direction in the image is arbitrary -- so p1 at 6 sigma is not dropped because the decentring
      happens to lie along an axis and p2 is near zero; and
    * its held-out RMS is not worse (:func:`held_out_worse`: beyond :data:`TIE_TOLERANCE` and
      :data:`SIGNIFICANCE` standard errors of the paired difference) than that of any passing candidate
      with fewer terms: a held-out difference within its own noise does not veto terms determined at
      many sigma.

    The choice is the passing candidate with the most terms (of two with as many, the lower held-out
    RMS), calibrated on all views. The result records every candidate (``init["distortion_selection"]``:
    terms, training RMS, held-out RMS, ``|value| / sigma`` of each term, the pair's chi-square, and why it
    was rejected or ``"chosen"``) and the reason of the choice, which names every candidate rejected and
    why.

    Raises
    ------
    InputError
        ``model`` other than ``opencv5`` (the candidates' terms are opencv5's: ``opencv8`` was calibrated and
        recorded as ``opencv5`` without a word), ``fix`` or ``start`` naming distortion terms, too few views
        to hold some out, or no candidate could be calibrated.
    DegenerateGeometryError
        (:class:`CriticalMotionError` among them) every candidate failed because the training views (without the
        held-out ones) are degenerate: :func:`_degenerate_training`.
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
        bad = [n for n in names if n in _PERSPECTIVE_TERMS]
        if bad:
            raise InputError(f"distortion='auto' chooses the distortion terms itself; {name}= names {', '.join(bad)}",
                             hint="name the distortion terms to fix or start them")
    obs = observations
    train, test, held = _train_test(obs, int(options.get("min_views", 3)), "distortion='auto'",
                                    "name the distortion terms")
    kw = {k: v for k, v in options.items() if k not in ("distortion", "model")}
    kw["model"] = AUTO_DISTORTION_MODEL
    rows, sqs, mask, passed, errors = [], [], None, [], []
    for terms in DISTORTION_CANDIDATES:  # fewest terms first: each is compared with the passing simpler ones
        row: dict = {"terms": list(terms)}
        rows.append(row)
        sqs.append(None)
        try:
            r = calibrate(train, distortion=list(terms) or "none", **kw)
            sqs[-1], mask = held_out_residuals(r.camera, test)
            z, chi2, fails = _terms_test(r, terms)
            row.update(rms=r.rms, held_out_rms=_rms(sqs[-1], mask)[0], z=z, pair_chi2=chi2,
                       scatter_factors={t: r.scatter_factors[t] for t in terms if t in r.scatter_factors})
        except PlanecalError as exc:
            row.update(error=exc.message, rejected=f"failed ({exc.message})")
            errors.append(exc)
            continue
        if not np.isfinite(row["held_out_rms"]):
            row["rejected"] = "the held-out views could not be fitted"
        elif fails:
            row["rejected"] = "; ".join(fails)
        else:
            for i in passed:
                if len(rows[i]["terms"]) < len(terms):
                    worse, rel, zd = held_out_worse(sqs[-1], sqs[i], mask)
                    if worse:
                        row["rejected"] = (f"held-out RMS {row['held_out_rms']:.4g} px worse than "
                                           f"{_name(rows[i]['terms'])}'s {rows[i]['held_out_rms']:.4g} px ({rel:+.1%}, "
                                           f"paired difference {zd:.2g} sigma)")
                        break
        if "rejected" not in row:
            passed.append(len(rows) - 1)
    if not passed and len(errors) == len(rows):
        exc = _degenerate_training(errors, "distortion='auto'", [obs.names[i] for i in held],
                                   "name the distortion terms (e.g. distortion='k1,k2')")
        if exc is not None:
            raise exc
    if not passed:
        raise InputError("distortion='auto': no candidate could be calibrated ("
                         + "; ".join(f"{_name(r['terms'])}: {r['rejected']}" for r in rows) + ")",
                         hint="check the target description and the detections, or name the distortion terms")
    chosen = max((rows[i] for i in passed), key=lambda r: (len(r["terms"]), -r["held_out_rms"]))
    for i in passed:
        r = rows[i]
        r["rejected"] = ("chosen" if r is chosen else "fewer terms" if len(r["terms"]) < len(chosen["terms"])
                         else f"as many terms, held-out RMS {r['held_out_rms']:.4g} px not lower")
    determined = ", ".join(f"|{t}|/sigma {chosen['z'][t]:.3g}" for t in chosen["terms"] if t not in _TANGENTIAL)
    if chosen["pair_chi2"] is not None:
        determined += f", p1,p2 chi-square {chosen['pair_chi2']:.3g}"
    if chosen.get("scatter_factors"):  # its tests used sigmas scaled by the scatter over views
        determined += (" (sigma times the scatter over views, which exceeds it: "
                       + ", ".join(f"{t} {f:.2g}x" for t, f in chosen["scatter_factors"].items()) + ")")
    simpler = [_name(r["terms"]) for r in rows if r["rejected"] == "fewer terms"]
    rejected = [f"{_name(r['terms'])}: {r['rejected']}" for r in rows if r["rejected"] not in ("chosen", "fewer terms")]
    reason = (f"held-out RMS {chosen['held_out_rms']:.4g} px on {len(held)} held-out views"
              + (f"; determined: {determined}" if determined else "")
              + f"; the richest of the {len(rows)} candidates that pass"
              + (f"; passing with fewer terms: {', '.join(simpler)}" if simpler else "")
              + (f"; rejected: {'; '.join(rejected)}" if rejected else "")
              + ("; sigmas times the scatter over views where the views scatter more than they allow"
                 if any(r.get("scatter_factors") for r in rows) else ""))
    result = calibrate(obs, distortion=chosen["terms"] or "none", **kw)
    # (the advice of an undetermined distortion named distortion auto, the option that chose these terms)
    fewer = f"or estimate fewer terms ({auto_fewer(chosen['terms'])})"
    result.warnings = [w.replace(f"or estimate fewer terms ({AUTO_FEWER})", fewer) for w in result.warnings]
    result.init = dict(result.init)
    result.init["distortion_selection"] = {"candidates": rows, "held_out_views": [obs.names[i] for i in held],
                                           "chosen": chosen["terms"], "reason": reason}
    result.options = dict(result.options)
    result.options["distortion_selection"] = "auto"
    return result
