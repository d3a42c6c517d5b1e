"""Camera-model contract and registry.

A lens model is a *name* plus a flat parameter vector whose first five entries are always
``fx, fy, cx, cy, skew`` (pixels), followed by the model's distortion coefficients. One
registry knows every model's name, parameter names and capabilities (mrcal / COLMAP style).

Adding a model is a short checklist:

1. subclass :class:`CameraModel`, implement :meth:`project_t` (with analytic Jacobians, NaN where
   the model has no projection), :meth:`unproject` (with a validity mask) and, if the model
   projects more than the half-space ``Z > 0`` (or less), :meth:`valid`;
2. declare what the rest of planecal asks about it (class attributes, see :class:`CameraModel`):
   ``name``, ``param_names``, ``kind`` ("forward" or "correction"), ``family`` ("perspective" or
   "wide"), ``default_terms`` (the distortion estimated when only the model is named),
   ``by_terms`` (whether a ``distortion=`` list may select it), ``extends`` (the smaller model it
   reduces to when its extra terms are zero), ``foreign`` (its exact equivalents in other
   tools, :class:`ForeignModel`) and ``param_ranges`` (the interval of a parameter that is not
   free on the whole real line, e.g. the double sphere's ``xi`` in [-1, 1]);
3. call :func:`register_model` with one instance (in its module) and import the module in
   ``models/__init__.py``;
4. it joins the shared contract tests in ``tests/models/test_contract.py`` automatically
   (round trips, Jacobians against central differences, principal-axis ray, the validity
   region against the projection, rays beyond 90 degrees where the model has them).

Nothing outside ``models/`` tests a model's name: solvers and exporters ask the registry
(:func:`model_for_terms`, :func:`exact_form`, :func:`refit_form`, :func:`foreign_models`), and
importers map another tool's model name back with :func:`form_by_name`.

Frames: points are given in the camera frame (x right, y down, z forward, docs/conventions.md §2);
pixels are ``(u, v)`` with the centre of the top-left pixel at (0, 0).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from .._errors import InputError
from .._util import as_coords, as_real_array, check_bool

__all__ = [
    "CameraModel",
    "ForeignModel",
    "register_model",
    "get_model",
    "available_models",
    "model_for_terms",
    "foreign_models",
    "exact_form",
    "default_form",
    "refit_form",
    "form_by_name",
    "chain",
    "INTRINSIC_NAMES",
    "correction_model_jacobians",
    "unfolded",
]

INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "skew")
#: The model families (:attr:`CameraModel.family`).
FAMILIES = ("perspective", "wide")


@dataclass(frozen=True)
class ForeignModel:
    """A lens model of another tool that is *exactly* a planecal model (same formula).

    Attributes
    ----------
    tool
        The other tool, as planecal's exporters name it: ``"opencv"`` (calib3d's
        ``distCoeffs``), ``"opencv-fisheye"`` (``cv2.fisheye``), ``"kalibr"``, ``"colmap"``,
        ``"mrcal"``, ``"ros"``.
    name
        That tool's name of the model (``"pinhole-radtan"``, ``"OPENCV"``, ``"plumb_bob"``...).
    params
        The planecal parameters the tool stores, in the tool's order. Every other parameter of
        the camera must be zero for the form to be exact (e.g. Kalibr's radtan has no ``k3`` and
        no skew; OpenCV's calib3d functions ignore the skew entry of K, so ``"opencv"`` forms
        leave ``skew`` out).
    default
        This form is what cameras of the declaring model's :attr:`CameraModel.family` are
        re-fitted to when the tool has no exact form for them.
    n_intrinsics
        How many leading entries of ``params`` the tool keeps in its intrinsic vector, the rest
        being its distortion vector: Kalibr's ``intrinsics`` / ``distortion_coeffs`` (4 for
        ``pinhole-*``: ``fu fv pu pv``; 5 for ``omni-radtan``: ``xi fu fv pu pv``; 6 for
        ``ds-none`` and ``eucm-none``); for the tools that store K and a distortion vector
        (OpenCV, ROS) it is 4.
    """

    tool: str
    name: str
    params: tuple[str, ...]
    default: bool = False
    n_intrinsics: int = 4


class CameraModel(ABC):
    """A central camera model: ``pixel = project(params, X_cam)``.

    Attributes
    ----------
    name
        Registry name.
    param_names
        Names of the flat parameter vector; the first five are ``fx fy cx cy skew``.
    kind
        ``"forward"`` if distortion maps ideal to distorted coordinates (OpenCV), or
        ``"correction"`` if it maps measured to ideal coordinates (photogrammetric models);
        the latter project by an iterative inversion.
    family
        ``"perspective"``: a pinhole with distortion, whose views of a plane are homographies
        up to the distortion (initialised from homographies of the raw points); ``"wide"``:
        fisheye and omnidirectional models (rays beyond 90 degrees possible), initialised by a
        wide-angle method.
    default_terms
        Distortion terms estimated when a solver is given this model and no term list.
    by_terms
        True if :func:`model_for_terms` may choose this model for a list of term names (the
        perspective models whose term names are unambiguous); fisheye models, whose ``k1..k4``
        mean something else than OpenCV's, are chosen only by name.
    extends
        Name of the smaller model this one equals when its extra terms are zero (``opencv8``
        extends ``opencv5``, which extends ``pinhole``); models linked this way share the
        meaning of every parameter name (:func:`chain`).
    foreign
        Exact equivalents in other tools (:class:`ForeignModel`).
    neutral_values
        Distortion term -> the value it keeps when it is not estimated (default 0): EUCM's
        ``beta`` is 1 (``--model eucm --distortion alpha`` is the unified camera model).
    param_ranges
        Parameter name -> closed interval ``(lo, hi)`` of the values the model is defined for
        (``inf`` for an open end); parameters not listed are free on the real line. A start
        outside its interval is refused (:meth:`check_ranges`); during an optimisation a step
        that leaves it makes every point invalid, so the step is rejected.
    """

    name: ClassVar[str]
    param_names: ClassVar[tuple[str, ...]]
    kind: ClassVar[str] = "forward"
    family: ClassVar[str] = "perspective"
    default_terms: ClassVar[tuple[str, ...]] = ()
    by_terms: ClassVar[bool] = False
    extends: ClassVar[str | None] = None
    foreign: ClassVar[tuple[ForeignModel, ...]] = ()
    param_ranges: ClassVar[dict[str, tuple[float, float]]] = {}
    neutral_values: ClassVar[dict[str, float]] = {}

    @property
    def n_params(self) -> int:
        """Length of the parameter vector (``len(param_names)``)."""
        return len(self.param_names)

    @property
    def distortion_names(self) -> tuple[str, ...]:
        """The parameter names after ``fx fy cx cy skew``: the model's distortion terms (may be empty)."""
        return self.param_names[len(INTRINSIC_NAMES) :]

    def index(self, name: str) -> int:
        """Position of parameter ``name`` in the flat vector."""
        try:
            return self.param_names.index(name)
        except ValueError:
            raise InputError(
                f"model {self.name!r} has no parameter {name!r}; it has {', '.join(self.param_names)}"
            ) from None

    def default_params(self, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
        """(n_params,) parameter vector with the given pinhole part (pixels), zero skew and zero distortion."""
        p = np.zeros(self.n_params)
        p[:4] = (fx, fy, cx, cy)
        return p

    def check_params(self, params: ArrayLike) -> np.ndarray:
        """``params`` as a float64 vector of the model's length ``(n_params,)`` (real numbers only: no
        booleans, strings or complex numbers), else :class:`InputError`; no copy of a float64 vector."""
        p = as_real_array(params, "params", f"{self.n_params} numbers ({', '.join(self.param_names)})")
        if p.shape != (self.n_params,):
            raise InputError(
                f"model {self.name!r} takes {self.n_params} parameters "
                f"({', '.join(self.param_names)}), got shape {p.shape}"
            )
        return p

    def check_ranges(self, params: ArrayLike | dict[str, float], what: str = "") -> np.ndarray | dict[str, float]:
        """``params`` if each parameter lies in :attr:`param_ranges`.

        ``params`` is a full vector ``(n_params,)`` (validated as :meth:`check_params`) or a dict name -> value
        of some parameters (their names must be the model's, their values finite real numbers: a
        string such as ``"540"`` or a boolean is refused, as by every other option).

        Raises
        ------
        InputError
            A parameter outside its interval; the message names it, its value and the interval
            (``what`` prefixes it, e.g. ``"initial_camera: "``).
        """
        if isinstance(params, dict):
            items = []
            for name, v in params.items():
                self.index(name)
                # a number only: float() took "540" (and True as 1) where every other option refuses strings
                if isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iuf":
                    v = v[()]
                if isinstance(v, bool | np.bool_) or not isinstance(v, int | float | np.integer | np.floating):
                    kind = "a string" if isinstance(v, str) else "a boolean" if isinstance(v, bool | np.bool_) \
                        else f"a {type(v).__name__}"
                    raise InputError(f"{what}{name} = {v!r} is not a number ({kind})",
                                     hint="give the values as numbers (e.g. 540.0, not '540')")
                v = float(v)
                if not np.isfinite(v):
                    raise InputError(f"{what}{name} = {v} is not a finite number")
                items.append((name, v))
            p = dict(items)
        else:
            p = self.check_params(params)
            items = [(name, float(p[self.index(name)])) for name in self.param_ranges]
        for name, v in items:
            lo, hi = self.param_ranges.get(name, (-np.inf, np.inf))
            if not (lo <= v <= hi):
                raise InputError(
                    f"{what}model {self.name!r}: {name} = {v:g} is outside its range [{lo:g}, {hi:g}]",
                    hint=f"give a start with {name} in [{lo:g}, {hi:g}] (docs/methods/wide_angle.md, conventions)",
                )
        return p

    def on_range_bound(self, params: ArrayLike, names: Iterable[str],
                       std: Mapping[str, float] | None = None) -> list[tuple[str, float, float, float, float]]:
        """The parameters among ``names`` whose value in ``params`` (a full vector ``(n_params,)``) lies on a bound of
        :attr:`param_ranges`: ``(name, value, bound, lo, hi)`` each.

        "On" means within ``1e-4`` (relative to ``max(1, |bound|)``) or within 1 % of the
        parameter's standard deviation ``std[name]`` (a dict, optional): where an optimiser whose
        steps beyond the range are rejected stops when the data call for a value outside it.
        """
        p = np.asarray(params, dtype=np.float64)
        out = []
        for name in names:
            if name not in self.param_ranges:
                continue
            lo, hi = self.param_ranges[name]
            v = float(p[self.index(name)])
            s = float((std or {}).get(name, 0.0))
            for b in (lo, hi):
                if np.isfinite(b) and abs(v - b) <= max(1e-4 * max(1.0, abs(b)), 0.01 * s if np.isfinite(s) else 0.0):
                    out.append((name, v, float(b), float(lo), float(hi)))
                    break
        return out

    def in_ranges(self, params: ArrayLike) -> bool:
        """True if every parameter of :attr:`param_ranges` lies in its interval (no error); ``params``
        ``(n_params,)``."""
        p = np.asarray(params, dtype=np.float64)
        return all(lo <= p[self.index(n)] <= hi for n, (lo, hi) in self.param_ranges.items())

    def valid(self, params: ArrayLike, points: ArrayLike) -> np.ndarray:
        """Mask ``(...)`` of the camera-frame points ``(..., 3)`` the model projects.

        ``project`` gives finite pixels exactly where this is True (NaN elsewhere). The
        default evaluates the projection: within ``Z > 0`` for the perspective models (and, for
        the correction models, where their iterative inversion converges). The wide-angle
        models override it with their validity region in closed form (e.g.
        ``theta < theta_max`` for Kannala-Brandt, docs/methods/wide_angle.md).
        """
        X = as_coords(points, 3, "points")
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            return np.isfinite(self.project(params, X)).all(-1)

    @staticmethod
    def K_from_params(params: ArrayLike) -> np.ndarray:
        """(3, 3) intrinsic matrix ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`` (pixels) of a parameter vector
        ``(n_params,)`` (its first 5 entries)."""
        fx, fy, cx, cy, s = np.asarray(params, dtype=np.float64)[:5]
        return np.array([[fx, s, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    def project(self, params: ArrayLike, points: ArrayLike, *,
                jacobians: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project camera-frame points ``(..., 3)`` to pixels ``(..., 2)`` with parameters ``(n_params,)``.

        With ``jacobians=True`` returns ``(pixels, J_params, J_points)`` with shapes
        ``(..., 2, n_params)`` and ``(..., 2, 3)`` (possibly non-contiguous views). Points
        outside the model's validity region (:meth:`valid`; for the perspective models
        ``Z <= 0``) give NaN.
        """
        p = self.check_params(params)
        X = as_coords(points, 3, "points")
        jacobians = check_bool(jacobians, "jacobians")
        lead = X.shape[:-1]
        XT = X.reshape(-1, 3).T
        out = self.project_t(p, XT, jacobians=jacobians)
        if not jacobians:
            return out.T.reshape(lead + (2,))
        uvT, JpT, JXT = out
        n = self.n_params
        return (
            uvT.T.reshape(lead + (2,)),
            JpT.transpose(2, 1, 0).reshape(lead + (2, n)),
            JXT.transpose(2, 1, 0).reshape(lead + (2, 3)),
        )

    @abstractmethod
    def project_t(self, params: np.ndarray, XT: np.ndarray, *,
                  jacobians: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Projection in coordinate-major layout (the hot path of the solvers).

        Parameters
        ----------
        params
            (n_params,) validated parameter vector.
        XT
            (3, M) camera-frame points.

        Returns
        -------
        uvT
            (2, M) pixels; with ``jacobians`` also ``JpT (n_params, 2, M)`` and
            ``JXT (3, 2, M)``: ``JpT[k, i, m] = d uv_i / d params_k`` at point m.
        """

    @staticmethod
    def check_pixels(pixels: ArrayLike) -> np.ndarray:
        """``pixels`` as a float64 array of shape ``(..., 2)``, else :class:`InputError` (the first
        step of every :meth:`unproject`: a transposed ``(2, N)`` array is refused)."""
        return as_coords(pixels, 2, "pixels")

    @abstractmethod
    def unproject(self, params: ArrayLike, pixels: ArrayLike, *, max_iter: int = 50,
                  tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
        """Rays of pixels ``(..., 2)``: returns ``(rays (..., 3), valid (...))``.

        The rays have ``z = 1`` for the perspective family and unit length for the wide family
        (whose rays may point sideways or backwards, ``z <= 0``). ``valid`` is False where an
        iterative inversion did not converge or the model is not invertible there (outside the
        image of its validity region); those rays are NaN. ``pixels`` of another shape (or not
        real numbers) raise :class:`InputError` (:meth:`check_pixels`).
        """

    def __repr__(self) -> str:
        return f"<CameraModel {self.name}: {' '.join(self.param_names)}>"


_REGISTRY: dict[str, CameraModel] = {}


def register_model(model: CameraModel) -> CameraModel:
    """Add a model instance to the registry (its ``name`` must be new).

    The declarations are checked here, so that a mistake shows when the module is imported:
    the parameters start with ``fx fy cx cy skew``; ``default_terms``, ``param_ranges`` and every
    foreign form's ``params`` are parameters of the model (and its ``n_intrinsics`` fits them);
    ``family`` and ``kind`` are known values; an extended model is registered and its parameters
    are a subset of the model's; and a tool has at most one ``default`` form per family.
    """
    if model.name in _REGISTRY:
        raise ValueError(f"camera model {model.name!r} is already registered")
    if tuple(model.param_names[:5]) != INTRINSIC_NAMES:
        raise ValueError("camera model parameters must start with fx, fy, cx, cy, skew")
    if model.kind not in ("forward", "correction"):
        raise ValueError(f"camera model {model.name!r}: kind must be 'forward' or 'correction'")
    if model.family not in FAMILIES:
        raise ValueError(f"camera model {model.name!r}: family must be 'perspective' or 'wide'")
    unknown = [n for n in model.default_terms if n not in model.distortion_names]
    unknown += [n for n in (*model.param_ranges, *model.neutral_values) if n not in model.param_names]
    for f in model.foreign:
        unknown += [n for n in f.params if n not in model.param_names]
    if unknown:
        raise ValueError(f"camera model {model.name!r} declares unknown parameters {unknown}")
    for f in model.foreign:
        if not 0 <= f.n_intrinsics <= len(f.params):
            raise ValueError(f"camera model {model.name!r}: {f.tool} {f.name} has n_intrinsics {f.n_intrinsics} "
                             f"for {len(f.params)} parameters")
    if model.extends is not None:
        base = _REGISTRY.get(model.extends)
        if base is None or not set(base.param_names) <= set(model.param_names):
            raise ValueError(f"camera model {model.name!r} cannot extend {model.extends!r}")
    for f in model.foreign:
        if f.default and default_form(f.tool, model.family) is not None:
            raise ValueError(f"camera model {model.name!r}: {f.tool} already has a default {model.family} form")
    _REGISTRY[model.name] = model
    return model


def get_model(name: str) -> CameraModel:
    """Registered model by name; unknown names raise :class:`InputError` listing the known ones."""
    if not isinstance(name, str):
        raise InputError(f"a camera model is named by a string, got {name!r}",
                         hint=f"known models: {', '.join(sorted(_REGISTRY))}")
    try:
        return _REGISTRY[name]
    except KeyError:
        raise InputError(
            f"unknown camera model {name!r}; known models: {', '.join(sorted(_REGISTRY))}"
        ) from None


def available_models(family: str | None = None) -> list[str]:
    """Names of all registered models (of one ``family``, ``"perspective"`` or ``"wide"``, if given).

    Raises
    ------
    InputError
        ``family`` is not one of the families (an unknown one would list no model, as if it were
        empty).
    """
    if family is not None and family not in FAMILIES:
        raise InputError(f"unknown model family {family!r}; the families are {', '.join(FAMILIES)}")
    return sorted(n for n, m in _REGISTRY.items() if family is None or m.family == family)


def model_for_terms(terms: tuple[str, ...]) -> str:
    """The smallest model that may be chosen by term names (``by_terms``) and has all ``terms``.

    ``()`` gives ``pinhole``; ``("k1", "k2")`` ``opencv5``; ``("k4",)`` ``opencv8``;
    ``("K1", "P1")`` ``photogrammetric``; ``("k1p",)`` ``radial_correction``. Ties in size go to
    the model registered first.

    Raises
    ------
    InputError
        No such model; the message names the unknown terms and the terms each model has.
    """
    fits = [m for m in _REGISTRY.values() if m.by_terms and set(terms) <= set(m.distortion_names)]
    if fits:
        return min(fits, key=lambda m: m.n_params).name
    selectable = [m for m in _REGISTRY.values() if m.by_terms]
    known = {n for m in selectable for n in m.distortion_names}
    unknown = [n for n in terms if n not in known]
    groups = "; ".join(f"{m.name}: {_new_terms(m)}" for m in selectable if m.distortion_names)
    if unknown:
        others = sorted(m.name for m in _REGISTRY.values() if not m.by_terms and set(unknown) & set(m.distortion_names))
        extra = f" (terms of {', '.join(others)}: name the model)" if others else ""
        raise InputError(f"unknown distortion term(s) {', '.join(unknown)}{extra}", hint=f"terms by model: {groups}")
    raise InputError(
        f"no single model has all the terms {', '.join(terms)}",
        hint=f"terms of different models cannot be mixed; terms by model: {groups}",
    )


def _new_terms(m: CameraModel) -> str:
    """``m``'s distortion terms, those of the model it extends left out (``"+ k4, k5, k6"``)."""
    if m.extends is None:
        return ", ".join(m.distortion_names)
    old = set(_REGISTRY[m.extends].distortion_names)
    new = [n for n in m.distortion_names if n not in old]
    return ("+ " if old else "") + ", ".join(new)


def chain(name: str) -> list[str]:
    """Names of the models linked to ``name`` by ``extends`` (both ways), ``name`` included.

    Inside a chain every parameter name means the same term, so a camera converts exactly to
    any model of its chain that has all its non-zero parameters.
    """
    links: dict[str, set[str]] = {n: set() for n in _REGISTRY}
    for n, m in _REGISTRY.items():
        if m.extends is not None:
            links[n].add(m.extends)
            links[m.extends].add(n)
    get_model(name)
    seen, todo = {name}, [name]
    while todo:
        for k in links[todo.pop()]:
            if k not in seen:
                seen.add(k)
                todo.append(k)
    return sorted(seen, key=lambda n: _REGISTRY[n].n_params)


def foreign_models(tool: str) -> list[tuple[str, ForeignModel]]:
    """Every ``(planecal model name, ForeignModel)`` of ``tool``, smallest planecal model first."""
    out = [(m.name, f) for m in _REGISTRY.values() for f in m.foreign if f.tool == tool]
    return sorted(out, key=lambda mf: (len(mf[1].params), _REGISTRY[mf[0]].n_params))


def default_form(tool: str, family: str) -> tuple[str, ForeignModel] | None:
    """The form of ``tool`` that cameras of ``family`` are re-fitted to when none is exact."""
    for m in _REGISTRY.values():
        if m.family == family:
            for f in m.foreign:
                if f.tool == tool and f.default:
                    return m.name, f
    return None


def form_by_name(tool: str, name: str) -> tuple[str, ForeignModel]:
    """The planecal model and form that ``tool`` calls ``name`` (the importers' lookup).

    Parameters
    ----------
    tool
        See :attr:`ForeignModel.tool`.
    name
        The tool's model name as it appears in its files (``"OPENCV"``, ``"plumb_bob"``,
        ``"LENSMODEL_OPENCV8"``, ``"pinhole-radtan"``).

    Returns
    -------
    (planecal model name, ForeignModel)
        If several planecal models declare the name, the smallest.

    Raises
    ------
    InputError
        ``tool`` has no model of that name; the message lists the names planecal knows for it.
    """
    forms = foreign_models(tool)
    for model, f in forms:
        if f.name == name:
            return model, f
    known = sorted({f.name for _, f in forms})
    if not known:
        raise InputError(f"planecal knows no models of the tool {tool!r}",
                         hint=f"tools: {', '.join(sorted({f.tool for m in _REGISTRY.values() for f in m.foreign}))}")
    raise InputError(f"{tool} model {name!r} is not one planecal reads",
                     hint=f"planecal reads these {tool} models: {', '.join(known)}")


def refit_form(model: str, params, tool: str) -> tuple[str, ForeignModel] | None:
    """The form of ``tool`` that a camera without an exact form is re-fitted to.

    The smallest form of the camera's chain (:func:`chain`) that holds every non-zero parameter
    some form of the chain holds, so that only what the tool cannot hold is fitted away: the
    skew (no tool's model has one; K absorbs what it can), Kalibr's missing ``k3``, OpenCV 12's
    thin-prism terms in COLMAP (an ``opencv8`` camera with a skew stays an ``opencv8`` camera).
    When none of the camera's non-zero distortion terms is held (a correction model, whose terms
    mean something else), the tool's :func:`default_form` for the camera's family. None if the
    tool has no model of that family.
    """
    m = get_model(model)
    p = m.check_params(params)
    linked = set(chain(model))
    forms = [mf for mf in foreign_models(tool) if mf[0] in linked]
    holdable = {n for _, f in forms for n in f.params}
    nonzero = {n for n, v in zip(m.param_names, p) if v != 0.0} | {"fx", "fy", "cx", "cy"}
    distortion = nonzero - set(INTRINSIC_NAMES)
    if not distortion or distortion & holdable:
        for name, f in forms:
            if nonzero & holdable <= set(f.params):
                return name, f
    return default_form(tool, m.family)


def exact_form(model: str, params: ArrayLike, tool: str, *,
               ignore: tuple[str, ...] = ()) -> tuple[str, ForeignModel, list[float]] | None:
    """The smallest exact form of a camera in ``tool``'s model set, or None.

    Parameters
    ----------
    model, params
        The camera's model name and parameter vector ``(n_params,)``.

    tool
        See :attr:`ForeignModel.tool`.
    ignore
        Parameters whose value is carried some other way and need not be zero (e.g. the skew,
        which an OpenCV file stores in K although calib3d's functions ignore it).

    Returns
    -------
    (planecal model name, ForeignModel, values) or None
        ``values`` are the camera's parameters in the order of ``ForeignModel.params``.
    """
    m = get_model(model)
    p = m.check_params(params)
    nonzero = {n for n, v in zip(m.param_names, p) if v != 0.0} | {"fx", "fy", "cx", "cy"}
    nonzero -= set(ignore)
    linked = set(chain(model))
    forms = foreign_models(tool)
    # the model's own form first (an opencv8 camera stays 8 coefficients), then the smallest
    forms = [mf for mf in forms if mf[0] == model] + [mf for mf in forms if mf[0] != model]
    for name, f in forms:
        if name in linked and nonzero <= set(f.params):
            values = [float(p[m.index(n)]) if n in m.param_names else 0.0 for n in f.params]
            return name, f, values
    return None


def unfolded(j00, j01, j10, j11) -> np.ndarray:
    """Where a correction model's map ``m -> m + D(m)`` is inside its fold: both eigenvalues of
    ``A = I + dD/dm`` positive (``det A > 0`` and ``trace A > 0``; at the centre ``A = I``), from the
    entries of ``dD/dm``. ``det A > 0`` alone also holds beyond a radial fold where both are negative:
    pixels on the other side of the centre (a mirrored image), not images of the ray."""
    with np.errstate(invalid="ignore"):
        return ((1.0 + j00) * (1.0 + j11) - j01 * j10 > 0.0) & (2.0 + j00 + j11 > 0.0)


def correction_model_jacobians(dF, A00, A01, A10, A11, params, x, y, iz):
    """Jacobians of a correction model's projection by the implicit-function theorem.

    A correction model projects by solving ``F(m, theta) = m + D(m; theta) - ideal(theta) = 0``
    for the measured pixel m, with ``ideal = (fx x + skew y + cx, fy y + cy)`` and
    ``(x, y) = (X/Z, Y/Z)``. Then ``dm/dtheta = -A^-1 dF/dtheta`` and
    ``dm/dX = A^-1 d ideal/dX`` with ``A = I + dD/dm``.

    Parameters
    ----------
    dF
        (n_params, 2, M) ``dF/dtheta`` at the solution.
    A00, A01, A10, A11
        (M,) entries of ``A = I + dD/dm``.
    params
        The parameter vector (``fx fy cx cy skew`` first).
    x, y, iz
        (M,) normalised coordinates and ``1/Z``.

    Returns
    -------
    JpT (n_params, 2, M), JXT (3, 2, M)
    """
    fx, fy, sk = params[0], params[1], params[4]
    det = A00 * A11 - A01 * A10
    i00, i01, i10, i11 = A11 / det, -A01 / det, -A10 / det, A00 / det
    JpT = np.empty_like(dF)
    JpT[:, 0] = -(i00 * dF[:, 0] + i01 * dF[:, 1])
    JpT[:, 1] = -(i10 * dF[:, 0] + i11 * dF[:, 1])
    g00 = fx * iz
    g01 = sk * iz
    g02 = -(fx * x + sk * y) * iz
    g11 = fy * iz
    g12 = -fy * y * iz
    JXT = np.empty((3,) + dF.shape[1:])
    JXT[0, 0] = i00 * g00
    JXT[1, 0] = i00 * g01 + i01 * g11
    JXT[2, 0] = i00 * g02 + i01 * g12
    JXT[0, 1] = i10 * g00
    JXT[1, 1] = i10 * g01 + i11 * g11
    JXT[2, 1] = i10 * g02 + i11 * g12
    return JpT, JXT
