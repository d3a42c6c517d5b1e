"""The option validators of the solvers' entry points: distortion terms, lens model, fixed parameters,
loss and board priors (issue 7 item 6: an option that cannot take effect is an error before any work).

A module of its own, light to import: the command line checks its options with these before it
detects anything, and the solver modules (:mod:`planecal.solvers.single`, which re-exports them,
the rig, ``classic``, ...) load while the detection runs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._errors import InputError
from .._util import check_int
from ..models.base import get_model, model_for_terms
from ..observations import MIN_VIEW_POINTS  # noqa: F401  (re-exported)
from ..optim.loss import make_loss

__all__ = [
    "select_model",
    "parse_terms",
    "check_fix",
    "check_common_options",
    "check_reject_outliers",
    "MIN_REJECT_OUTLIERS",
    "API_NAMES",
    "DEFAULT_DISTORTION",
]

#: Smallest K of ``reject_outliers`` (``--reject-outliers K``), in units of sigma0. The rule
#: (:mod:`planecal.solvers.outliers`) removes a point with a coordinate beyond K sigma0 and
#: re-estimates sigma0 from the points left, so on sound Gaussian residuals it removes per round
#: the share ``1 - (1 - 2 Q(K))^2`` of the points (Q the normal tail) and, repeated, ends where
#: the threshold ``c`` (in sigma) satisfies ``c = K sigma_c``, ``sigma_c`` the standard deviation
#: of the normal truncated at +-c. Share of sound points beyond the threshold in the first round /
#: removed at that end point: K = 4: 0.013 % / 0.013 %; 3.5: 0.093 % / 0.097 %; 3: 0.54 % / 0.63 %;
#: 2.5: 2.5 % / 3.8 %; 2.25: 4.8 % / 9.7 %; 2: 8.9 % / 27 %; below sqrt(3) = 1.73 there is no
#: end point: every point goes (sigma_c -> c / sqrt(3) as c -> 0). Measured on clean synthetic
#: sets (12 views of 70 points, 0.3 px; 6 draws; ``tests/solvers/test_outliers.py``): K = 2.5
#: removes 3.5 % of the points in 5-8 rounds, K = 2 hits the round limit in every draw (10.7 %
#: removed), K = 3 0.5 %, K = 4 0.02 %. Below 2.5 the rule trims a Gaussian sample rather
#: than finding its outliers, so such a K is refused.
MIN_REJECT_OUTLIERS = 2.5

#: A view needs at least :data:`planecal.observations.MIN_VIEW_POINTS` points (defined with the views).

#: sigma0 (px) below which residuals are round-off, not noise: the outlier tests (``reject_outliers``
#: and the report of points above 3 sigma0) use K times at least this. On noise-free data sigma0 is
#: ~1e-13 px and K sigma0 flagged sound points; the best corner detectors reach 0.01 px.
SIGMA0_FLOOR_PX = 1e-6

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
        if not isinstance(distortion, list | tuple):
            raise InputError(f"{n('distortion')} must be a comma list or a list of term names, got "
                             f"{distortion!r}", hint="e.g. 'k1,k2' or ['k1', 'k2']")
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


def fix_items(fix: Sequence[str] | str) -> list:
    """The entries of a ``fix`` option: a comma-separated string split (empty entries dropped), a
    sequence as given (:func:`check_fix` checks them)."""
    return [s.strip() for s in fix.split(",") if s.strip()] if isinstance(fix, str) else list(fix)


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
    ``fy`` under ``fix_aspect`` (tied to ``fx``), and ``fx`` under it too (which would fix both).
    Repeated names count once.
    """
    n = _namer(names)
    if fix is None:
        fix = ()
    if not isinstance(fix, str | list | tuple | set | frozenset):
        raise InputError(f"{n('fix')} must be a comma list or a list of parameter names, got {fix!r}",
                         hint="e.g. 'k3' or ['cx', 'cy']")
    items = fix_items(fix)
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
        if f == "fx" and fix_aspect:  # (was the tie's internal "destination must be fixed, source free")
            raise InputError(f"{n('fix')} fx conflicts with {n('fix_aspect')}: fy is tied to fx, so fixing fx would "
                             "fix both focal lengths",
                             hint=f"to fix both use {n('fix')} fx,fy with start values of both ({n('start')}), "
                                  f"without {n('fix_aspect')}")
        if f not in ("fx", "fy", "cx", "cy") and f not in dist_terms:
            raise InputError(
                f"{n('fix')} {f}: {f} is not estimated ({n('distortion')} {','.join(dist_terms) or 'none'}), "
                "so fixing it has no effect",
                hint=f"drop it from {n('fix')}, or add it to {n('distortion')} to hold it at its initial value",
            )
        out.append(f)
    return tuple(out)


def check_reject_outliers(k, name: str = "reject_outliers") -> float | None:
    """``k`` as a float: None (off) or a finite number of at least :data:`MIN_REJECT_OUTLIERS`;
    else a one-line :class:`InputError` naming ``name`` (the API argument or the CLI flag)."""
    if k is None:
        return None
    if isinstance(k, bool) or not isinstance(k, int | float | np.integer | np.floating):
        raise InputError(f"{name} must be a number (the threshold in sigma0), got {k!r}")
    if not (np.isfinite(k) and k > 0):
        raise InputError(f"{name} must be a positive number (the threshold in units of sigma0), got {k}",
                         hint="e.g. 4; points with a residual above K sigma0 are removed")
    if k < MIN_REJECT_OUTLIERS:
        raise InputError(
            f"{name} must be at least {MIN_REJECT_OUTLIERS:g} (K, in units of sigma0), got {k:g}: below it the "
            "rule removes sound points round after round (at K = 2, 27 % of a Gaussian sample)",
            hint="e.g. 4 (0.013 % of sound points beyond it); 3 removes about 0.6 %")
    return float(k)


def check_common_options(
    *,
    loss: str = "linear",
    loss_scale: float = 1.0,
    refine_board: float | None = None,
    board_sigma_z: float | None = None,
    image_sigma: float | None = None,
    max_iterations: int = 200,
    reject_outliers: float | None = None,
    names: dict[str, str] | None = None,
) -> None:
    """Options shared by the bundle methods: types, ranges and options that need another one
    (``reject_outliers``: :func:`check_reject_outliers`; the command line checks it here with the others)."""
    n = _namer(names)
    check_int(max_iterations, n("max_iterations"), minimum=1)
    if isinstance(loss_scale, bool) or not isinstance(loss_scale, int | float | np.integer | np.floating):
        # (calibrate checked it itself; calibrate_rig reached make_loss's comparison: a TypeError)
        raise InputError(f"{n('loss_scale')} must be a number (pixels), got {loss_scale!r}")
    check_reject_outliers(reject_outliers, n("reject_outliers"))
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
