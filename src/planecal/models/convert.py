"""Conversion of a calibrated camera between lens models and into other tools' models.

Three operations, each an explicit call (nothing converts behind a property):

* :func:`express_in` re-writes a camera exactly in another model of its chain
  (:func:`~planecal.models.base.chain`: ``pinhole < opencv5 < opencv8 < opencv12``, and the
  correction models whose terms are zero), or of another chain where the two are one camera (the
  unified-sphere models at their perspective limit; never ``kb4``): no fit, an error where it is
  not exact.
* :func:`refit_camera` fits another model to a camera by dense least squares over the image.
  Distortion models of different families (forward/correction, normalised/pixel) are not
  exactly convertible (docs/conventions.md, "Converting between models"); the exact parts
  (frames, signs) are handled by :mod:`planecal.models.photogrammetric`. The re-fit samples a
  grid over the image, computes each pixel's ray with the source model, and fits the target
  model's parameters to reproduce those pixels, minimising the pixel error with analytic
  Jacobians.
* :func:`to_foreign` gives a camera in a model of another tool (OpenCV, ``cv2.fisheye``, Kalibr,
  COLMAP, mrcal, ROS), exactly when the registry has an exact form
  (:func:`~planecal.models.base.exact_form`), else by a re-fit to the form
  :func:`~planecal.models.base.refit_form` chooses (the camera's own terms without the skew, or
  the tool's default form for the camera's family), with the fit RMS; a tool without a model for
  the family is an error. Between wide-angle models the re-fit also fits ``fx, fy`` (their meaning
  differs per model). A unified-sphere camera (``omni``, ``eucm``, ``ds``) is a perspective camera
  at the perspective values of its sphere parameters (:func:`perspective_limit`: ``omni`` at
  ``xi = 0`` is ``opencv5`` with ``k3 = 0``, ``eucm`` at ``alpha = 0`` and ``ds`` at
  ``xi = alpha = 0`` are ``pinhole``), so one whose image stays within 90 degrees of its axis is
  also re-fitted to the tool's perspective form of that camera, and the better fit is used (an
  ``omni`` camera of ``xi = 2.6e-8`` exports to OpenCV, mrcal, ROS and COLMAP as ``opencv5``); for a
  tool without a model of the wide family, also to the richer forms of the perspective chain (an
  ``eucm`` camera of an ordinary lens exports to OpenCV and mrcal as ``opencv8``).

This module builds cameras with ``type(camera)(...)``, so it depends on the registry only and
:mod:`planecal.models.camera` can import it without a cycle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from .._errors import InputError
from .base import (
    INTRINSIC_NAMES,
    CameraModel,
    available_models,
    chain,
    exact_form,
    foreign_models,
    get_model,
    refit_form,
)


class _CameraLike(Protocol):
    """What this module uses of a :class:`~planecal.models.camera.Camera`, which imports this module (so it is
    not imported here: cameras are built as ``type(camera)(model, params, image_size)``)."""

    model: str
    params: np.ndarray
    image_size: tuple[int, int]

    @property
    def lens(self) -> CameraModel: ...

    def unproject(self, pixels: ArrayLike) -> tuple[np.ndarray, np.ndarray]: ...


#: a :class:`~planecal.models.camera.Camera` (the functions return cameras of the type they are given)
Camera = TypeVar("Camera", bound=_CameraLike)

__all__ = ["refit_camera", "express_in", "to_foreign", "ForeignForm", "perspective_limit", "share_beyond_90",
           "unprojectable", "has_foreign_form", "smallest_model"]

#: the unified-sphere models' perspective limit: the values of their sphere parameters at which they
#: are a perspective camera, and that camera's model (its other parameters carry over by name)
_PERSPECTIVE_LIMIT = {"omni": ({"xi": 0.0}, "opencv5"), "eucm": ({"alpha": 0.0}, "pinhole"),
                      "ds": ({"xi": 0.0, "alpha": 0.0}, "pinhole")}


def share_beyond_90(camera, grid: int = 101) -> float:
    """The share of ``camera``'s image (on a ``grid`` x ``grid`` lattice of pixels, corners included)
    whose rays are 90 degrees or more from the optical axis (0 for every perspective camera)."""
    if camera.lens.family != "wide":
        return 0.0
    w, h = camera.image_size
    uu, vv = np.meshgrid(np.linspace(0.0, w - 1.0, grid), np.linspace(0.0, h - 1.0, grid))
    rays, valid = camera.unproject(np.stack([uu.ravel(), vv.ravel()], -1))
    return float(np.mean(valid & (rays[:, 2] <= 0.0)))


def unprojectable(camera, grid: int = 101) -> np.ndarray:
    """The pixels of a ``grid`` x ``grid`` lattice over ``camera``'s image (corners included), ``(M, 2)``,
    that its model maps no ray onto: for a perspective lens, where its fitted distortion folds (the
    polynomial ``r (1 + k1 r^2 + ...)`` turns back before the image border, so no ray reaches there and
    the rays just inside are imaged twice); every pixel of a real perspective lens is the image of a
    ray. Empty for wide-angle models, whose image circle may end inside the image."""
    if camera.lens.family != "perspective":
        return np.zeros((0, 2))
    w, h = camera.image_size
    u, v = np.linspace(0.0, w - 1.0, grid), np.linspace(0.0, h - 1.0, grid)
    # the pixels without a ray lie beyond the fold, outward from the centre, up to the border: a border
    # that is unprojected whole has none inside (the lattice is looked at only when it is not)
    border = np.concatenate([np.c_[u, np.zeros(grid)], np.c_[u, np.full(grid, h - 1.0)],
                             np.c_[np.zeros(grid), v], np.c_[np.full(grid, w - 1.0), v]])
    if camera.unproject(border)[1].all():
        return np.zeros((0, 2))
    uu, vv = np.meshgrid(u, v)
    uv = np.stack([uu.ravel(), vv.ravel()], -1)
    _, valid = camera.unproject(uv)
    return uv[~valid]


def perspective_limit(camera):
    """The perspective camera that a unified-sphere ``camera`` (``omni``, ``eucm``, ``ds``) is at the
    perspective values of its sphere parameters (``xi``, ``alpha`` = 0), with its K and its other
    parameters; None for other models and for a camera whose image reaches 90 degrees from its
    axis (no perspective camera sees there).

    The limit is exact: ``omni`` at ``xi = 0`` projects ``(x/z, y/z)`` through the radial-tangential
    terms ``k1 k2 p1 p2`` as ``opencv5`` does (docs/methods/wide_angle.md); ``eucm`` at
    ``alpha = 0`` and ``ds`` at ``xi = alpha = 0`` divide by ``z`` alone."""
    spec = _PERSPECTIVE_LIMIT.get(camera.model)
    if spec is None or share_beyond_90(camera) > 0.0:
        return None
    m = get_model(spec[1])
    p = m.default_params(*camera.params[:4])
    p[4] = camera.params[4]
    for i, n in enumerate(m.param_names[5:], start=5):
        if n in camera.param_names:
            p[i] = camera.params[camera.param_names.index(n)]
    return type(camera)(spec[1], p, camera.image_size)


def has_foreign_form(camera, tool: str) -> bool:
    """True if :func:`to_foreign` has a form of ``camera`` in ``tool`` (exact or re-fitted), False if
    the tool has no model of the camera's kind."""
    if exact_form(camera.model, camera.params, tool) is not None or refit_form(camera.model, camera.params, tool):
        return True
    persp = perspective_limit(camera)
    if persp is None or not has_foreign_form(persp, tool):
        return False
    try:  # (offered only near its perspective limit: PERSPECTIVE_FIT_LIMIT_PX)
        to_foreign(camera, tool, grid=20)
    except InputError:
        return False
    return True


def express_in(camera: Camera, model: str, *, strict: bool = True) -> Camera:
    """``camera`` written in ``model`` without a fit (same pixels for every ray).

    Exact inside the camera's chain (:func:`~planecal.models.base.chain`), and between the chains
    through the unified-sphere models' perspective limit (:data:`_PERSPECTIVE_LIMIT`, also
    ``radial_decentering`` with zero terms, which is ``pinhole``): an ``omni`` camera of
    ``xi = 0`` is ``opencv5`` with ``k3 = 0``, an ``eucm`` camera of ``alpha = 0`` and a ``ds``
    camera of ``xi = alpha = 0`` are ``pinhole``, and back. Never a ``kb4`` camera: with zero
    coefficients it is the equidistant lens ``r = f theta``, not the pinhole ``r = f tan theta``.

    Parameters
    ----------
    camera
        A :class:`~planecal.models.camera.Camera`.
    model
        Target model name. Parameters of ``model`` that ``camera`` lacks are 0.
    strict
        True: a non-zero parameter of ``camera`` that ``model`` cannot hold, or a model outside
        the camera's chain that is not the same camera (above), is an error. False: such
        distortion terms are dropped (for starting values, e.g. intrinsics of another model as a
        start); ``fx fy cx cy skew`` always carry.

    Returns
    -------
    Camera
        The same camera in ``model`` (``camera`` itself when it is already of that model).

    Raises
    ------
    InputError
        ``strict`` and the conversion is not exact; an unknown model name.
    """
    if model == camera.model:
        return camera
    m = get_model(model)
    if model not in chain(camera.model):
        try:
            bridged = _across_chains(camera, model)
        except InputError:
            if strict:
                raise
            bridged = None
        if bridged is not None:
            return bridged
        if strict:
            raise InputError(
                f"the camera's model {camera.model} is another lens than model {model!r} (not of one chain of "
                "models, and not at a value of its parameters where the two are one camera)",
                hint="use planecal.models.refit_camera for an approximate conversion",
            )
    p = m.default_params(*camera.params[:4])
    p[4] = camera.params[4]
    same_chain = model in chain(camera.model)
    for i, n in enumerate(camera.param_names[5:], start=5):
        if same_chain and n in m.param_names:
            p[m.index(n)] = camera.params[i]
        elif camera.params[i] != 0.0 and strict:
            raise InputError(
                f"the camera's {n} = {camera.params[i]:g} ({camera.model}) cannot be expressed in model {model!r}",
                hint="use planecal.models.refit_camera for an approximate conversion",
            )
    return type(camera)(model, p, camera.image_size)


#: the models outside the perspective chain that are a model of it at some values of their own
#: parameters: those values, that model, and the parameters that mean nothing there (eucm's beta
#: at alpha = 0). The unified-sphere models' perspective limit, and radial_decentering with zero terms
_ONE_CAMERA = {**{k: (v[0], v[1], ("beta",) if k == "eucm" else ()) for k, v in _PERSPECTIVE_LIMIT.items()},
               "radial_decentering": ({"k1p": 0.0, "p1p": 0.0, "p2p": 0.0}, "pinhole", ())}


def _across_chains(camera, model: str):
    """``camera`` in ``model`` of another chain where the two are one camera (:data:`_ONE_CAMERA`),
    None where they are not; an :class:`InputError` where they are but a term has no place."""
    spec = _ONE_CAMERA.get(camera.model)
    if spec is not None:  # the camera is at its values: it is that model's camera
        values, base, idle = spec
        if all(camera.params[camera.param_names.index(n)] == v for n, v in values.items()):
            b = get_model(base)
            p = b.default_params(*camera.params[:4])
            p[4] = camera.params[4]
            for i, n in enumerate(camera.param_names[5:], start=5):
                if n in b.param_names:
                    p[b.index(n)] = camera.params[i]
                elif n not in values and n not in idle and camera.params[i] != 0.0:
                    return None
            base_cam = type(camera)(base, p, camera.image_size)
            try:
                return base_cam if base == model else express_in(base_cam, model)
            except InputError as exc:
                at = ", ".join(f"{n} = {v:g}" for n, v in values.items())
                raise InputError(f"{exc.message} (this {camera.model} camera at {at} is that {base} camera)",
                                 hint=exc.hint) from None
    spec = _ONE_CAMERA.get(model)
    if spec is not None:  # the target at its values is the camera's model
        values, base, _ = spec
        if base != camera.model and base not in chain(camera.model):
            return None
        try:
            src = express_in(camera, base)
        except InputError as exc:  # (named by the model asked for, not by the one it passes through)
            at = ", ".join(f"{n} = {v:g}" for n, v in values.items())
            raise InputError(f"this {camera.model} camera cannot be expressed in model {model!r}: {model} is a "
                             f"{base} camera only at {at}, and {exc.message.replace('the camera', 'this camera', 1)}",
                             hint=exc.hint) from None
        m = get_model(model)
        p = m.default_params(*src.params[:4])
        p[4] = src.params[4]
        for n, v in values.items():
            p[m.index(n)] = v
        for i, n in enumerate(src.param_names[5:], start=5):
            if n in m.param_names:
                p[m.index(n)] = src.params[i]
            elif src.params[i] != 0.0:
                raise InputError(f"the camera's {n} = {src.params[i]:g} ({camera.model}) cannot be expressed in "
                                 f"model {model!r}", hint="use planecal.models.refit_camera for an approximate "
                                 "conversion")
        return type(camera)(model, p, camera.image_size)
    return None


def smallest_model(camera):
    """``camera`` in the smallest model of its chain that holds its parameters (exactly, by
    :func:`express_in`): a ``pinhole`` for an ``opencv5`` or ``opencv8`` camera without distortion,
    ``opencv5`` for an ``opencv8`` camera whose ``k4 k5 k6`` are 0; ``camera`` itself when no smaller
    model holds it. What the importers return for a file that does not record planecal's model (a
    pinhole exported as ROS's ``plumb_bob`` with zeros reads back as a pinhole): the same pixels as the
    form's own model, with no terms that are zero because the format has room for them."""
    nonzero = {n for n, v in zip(camera.param_names, camera.params) if v != 0.0}
    for name in chain(camera.model):
        if name == camera.model:
            break
        if nonzero <= set(get_model(name).param_names):
            return express_in(camera, name)
    return camera


def refit_camera(
    camera: Camera,
    target_model: str,
    *,
    grid: int = 40,
    margin: float = 0.0,
    free_intrinsics: bool = False,
    free: Sequence[str] | None = None,
    drop_skew: bool = False,
    start: ArrayLike | None = None,
) -> tuple[Camera, dict[str, float]]:
    """Re-fit ``camera`` (a :class:`~planecal.models.camera.Camera`) as ``target_model``.

    Parameters
    ----------
    grid
        Samples per image axis.
    margin
        Fraction of the image excluded at each border.
    free_intrinsics
        Also re-fit ``fx fy cx cy skew`` (default: keep them; only the distortion is fitted,
        so K keeps its meaning).
    free
        Names of the target parameters to fit (overrides ``free_intrinsics``); the others keep
        their starting values (the source's ``fx fy cx cy skew``, zero distortion).
    drop_skew
        Start from zero skew (for targets that cannot represent it, e.g. Kalibr's radtan);
        pass ``fx fy cx cy`` in ``free`` to let K absorb it.
    start
        ``(n_params,)`` starting parameters of a perspective target (default: the source's ``fx fy cx cy skew``
        and zero distortion), e.g. the :func:`perspective_limit` of a unified-sphere camera.

    Notes
    -----
    A wide-angle target (``family == "wide"``) does not start from the source's K: its ``fx``
    means something else in every wide model (the double sphere's paraxial focal length is
    ``fx / (1 + xi)``, the unified model's ``fx / (1 + xi)``). It starts from the fit of its
    radial profile to the source's rays (:meth:`~planecal.models.wide.WideModel.fit_profile`),
    K included, and the grid keeps only the rays that start projects.

    Returns
    -------
    camera, stats
        The fitted camera and ``{"rms": px, "max": px}`` of the fit over the grid.
    """
    w, h = camera.image_size
    us = np.linspace(margin * (w - 1), (1 - margin) * (w - 1), grid)
    vs = np.linspace(margin * (h - 1), (1 - margin) * (h - 1), grid)
    uu, vv = np.meshgrid(us, vs)
    pix = np.stack([uu.ravel(), vv.ravel()], -1)
    rays, valid = camera.unproject(pix)
    if valid.sum() < 20:
        raise InputError("refit: the source model is not invertible over the image")
    pix = pix[valid]
    rays = rays[valid]
    tm = get_model(target_model)
    if tm.family == "wide":
        p0 = _profile_start(camera, tm, pix, rays)
        keep = tm.valid(p0, rays)
        if keep.sum() < 20:
            raise InputError(f"refit: model {target_model!r} cannot represent the field of view of this camera")
        pix, rays = pix[keep], rays[keep]
    else:
        # a perspective model images no ray at or beyond 90 degrees: every such grid point cost 1e6 px, the
        # fit wandered off and the result came back with an RMS of NaN and zero distortion, without a word
        behind = ~(rays[:, 2] > 0)
        if behind.any():
            deg = float(np.degrees(np.arctan2(np.hypot(rays[:, 0], rays[:, 1]), rays[:, 2])).max())
            raise InputError(
                f"refit: a perspective model ({target_model!r}) images only rays within 90 degrees of its axis, and "
                f"this {camera.model} camera's image reaches {deg:.1f} degrees ({int(behind.sum())} of the "
                f"{len(rays)} grid points are at or beyond 90)",
                hint="refit it to a wide-angle model (kb4, ds, eucm, omni), or exclude the image's rim with margin=")
        p0 = tm.default_params(*camera.params[:4]) if start is None else np.array(start, dtype=np.float64)
    p0[4] = 0.0 if drop_skew else camera.params[4]
    if free is not None:
        free = np.array([tm.index(n) for n in free], dtype=np.int64)
    else:
        free = np.arange(tm.n_params) if free_intrinsics else np.arange(5, tm.n_params)

    def full(z):
        p = p0.copy()
        p[free] = z
        return p

    def fun(z):
        # a step out of the target's validity region costs 1e6 px per point (MINPACK rejects it)
        return np.nan_to_num((tm.project(full(z), rays) - pix).ravel(), nan=1e6)

    def jac(z):
        _, Jp, _ = tm.project(full(z), rays, jacobians=True)
        return np.nan_to_num(Jp.reshape(-1, tm.n_params)[:, free], nan=0.0)

    if len(free):
        import scipy.optimize  # here, not at import: planecal's start-up stays light

        sol = scipy.optimize.least_squares(fun, p0[free], jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
        p = full(sol.x)
    else:
        p = p0
    res = (tm.project(p, rays) - pix).reshape(-1, 2)
    e = np.linalg.norm(res, axis=1)
    cam = type(camera)(target_model, p, camera.image_size)
    return cam, {"rms": float(np.sqrt(np.mean(e**2))), "max": float(e.max())}


def _profile_start(camera, tm, pix, rays) -> np.ndarray:
    """Start of a wide-angle re-fit: ``tm``'s radial profile fitted to the source's rays.

    The angle of every ray from the optical axis against its pixel's radius from the source's
    principal point (the v offset scaled by ``fx/fy``, skew ignored: a start only).
    """
    fx, fy, cx, cy = camera.params[:4]
    theta = np.arccos(np.clip(rays[:, 2] / np.linalg.norm(rays, axis=1), -1.0, 1.0))
    rho = np.hypot(pix[:, 0] - cx, (pix[:, 1] - cy) * fx / fy)
    p0, rms = tm.fit_profile(theta, rho, cx, cy, aspect=fy / fx)
    if not np.isfinite(rms):
        raise InputError(f"refit: no start of model {tm.name!r} projects the rays of this camera")
    return p0


@dataclass(frozen=True)
class ForeignForm:
    """A camera in another tool's model (see :func:`to_foreign`).

    Attributes
    ----------
    tool, name
        The tool and its model name (:class:`~planecal.models.base.ForeignModel`).
    param_names
        The planecal names of ``values``, in the tool's order.
    values
        The parameters the tool stores.
    camera
        The same camera as a planecal camera of the form's model (the fitted one if re-fitted).
    exact
        True if no fit was needed.
    fit_rms, fit_max
        Pixel RMS and maximum of the re-fit over the image (0 when exact).
    n_intrinsics
        How many leading ``values`` the tool keeps in its intrinsic vector
        (:attr:`~planecal.models.base.ForeignModel.n_intrinsics`).
    """

    tool: str
    name: str
    param_names: tuple[str, ...]
    values: np.ndarray
    camera: object
    exact: bool
    fit_rms: float = 0.0
    fit_max: float = 0.0
    n_intrinsics: int = 4

    def value(self, name: str) -> float:
        """The value of the planecal parameter ``name`` in this form."""
        return float(self.values[self.param_names.index(name)])

    @property
    def intrinsics(self) -> np.ndarray:
        """The tool's intrinsic vector (Kalibr ``intrinsics``: e.g. ``xi alpha fu fv pu pv``)."""
        return self.values[: self.n_intrinsics]

    @property
    def distortion(self) -> np.ndarray:
        """The tool's distortion vector (Kalibr ``distortion_coeffs``; empty for ``ds-none``)."""
        return self.values[self.n_intrinsics :]


def to_foreign(camera: Camera, tool: str, *, ignore: tuple[str, ...] = (), grid: int = 40) -> ForeignForm:

    """``camera`` in a model of ``tool``: exact where the registry has a form, else re-fitted.

    Parameters
    ----------
    camera
        A :class:`~planecal.models.camera.Camera`.
    tool
        ``"opencv"``, ``"opencv-fisheye"``, ``"kalibr"``, ``"colmap"``, ``"mrcal"``, ``"ros"``.
    ignore
        Parameters the caller carries some other way (e.g. ``("skew",)`` for an OpenCV file,
        which stores the skew in K); they neither prevent an exact form nor are fitted away.
    grid
        Samples per image axis of a re-fit.

    Returns
    -------
    ForeignForm

    Raises
    ------
    InputError
        ``tool`` has no model for cameras of this family (e.g. a fisheye camera in OpenCV's
        calib3d model, or a pinhole camera in ``cv2.fisheye``'s).
    """
    hit = exact_form(camera.model, camera.params, tool, ignore=ignore)
    if hit is not None:
        name, f, values = hit
        return ForeignForm(tool, f.name, f.params, np.array(values), express_in(camera, name), True,
                           n_intrinsics=f.n_intrinsics)
    family = camera.lens.family
    target = refit_form(camera.model, camera.params, tool)
    persp = perspective_limit(camera)
    fits = []
    if target is not None:
        fits.append(_refit_form(camera, tool, *target, ignore=ignore, grid=grid))
    far = None
    form = None if persp is None else _perspective_refit(camera, persp, tool, ignore=ignore, grid=grid,
                                                         richer=target is None)
    if form is not None:
        if form.fit_rms <= PERSPECTIVE_FIT_LIMIT_PX or target is not None:
            fits.append(form)
        else:  # (a fisheye far from its perspective limit: no perspective camera of the tool is offered)
            far = form.fit_rms
    if not fits:
        tools = sorted({f.tool for m in available_models(family) for f in get_model(m).foreign if f.default})
        near = ""  # (why no perspective camera of the tool is offered, for a unified-sphere camera)
        if far is not None:
            near = f" (its nearest perspective camera is off by {far:.3g} px RMS: it is no perspective lens)"
        elif camera.model in _PERSPECTIVE_LIMIT and persp is None:
            near = (f" ({100 * share_beyond_90(camera):.3g} % of its image sees 90 degrees or more from the axis, "
                    "where no perspective camera sees)")
        elif camera.model in _PERSPECTIVE_LIMIT:
            near = (f" (no perspective model of {tool} re-fits it one to one over its image: it is no perspective "
                    "lens)")
        raise InputError(
            f"{tool} has no model for a {family} camera like this {camera.model!r} camera{near}",
            hint=f"export it to a format with a model for {family} cameras: {', '.join(tools) or 'none'}",
        )
    return min(fits, key=lambda form: form.fit_rms)


#: A unified-sphere camera (omni, eucm, ds) is offered as a perspective camera of a tool without its
#: model only when that re-fit is within this RMS (pixels): a lens that a perspective model holds (an
#: ordinary lens that ``--model auto`` took for omni at xi ~ 1e-8, re-fitted to ~1e-6 px; an eucm
#: lens as opencv8), not a fisheye, whose perspective re-fits fold or are off by pixels.
PERSPECTIVE_FIT_LIMIT_PX = 1.0


#: A perspective re-fit this close (RMS, pixels) is good enough: richer forms are not tried (the
#: export's default limit, :data:`planecal.io.forms.MAX_REFIT_RMS`)
GOOD_FIT_PX = 0.01

#: the unified-sphere models whose paraxial focal length is ``fx / (1 + xi)`` (the double sphere and
#: the unified model: their denominator is ``(1 + xi) z`` near the axis); eucm's is ``fx``
_PARAXIAL_XI = ("ds", "omni")


def _perspective_refit(camera, persp, tool: str, *, ignore, grid: int, richer: bool) -> ForeignForm | None:
    """``camera`` (a unified-sphere camera) re-fitted as ``tool``'s perspective camera: the tool's
    form of its perspective limit ``persp``, and with ``richer`` (a tool without a model of the
    camera's family) then each richer form of that chain (an ``eucm`` camera of an ordinary lens is
    no ``pinhole``, whose re-fit cannot absorb ``alpha``, but ``opencv8`` holds it to 3e-8 px), up
    to the first within :data:`GOOD_FIT_PX`; the best of them, or None if the tool has no
    perspective form.

    Each starts from the limit's distortion with the camera's paraxial focal length (``fx / (1 + xi)``
    for ``ds`` and ``omni``; at ``xi = 0`` the limit's own), and fits ``fx, fy`` too, the principal
    point kept. A form whose fit folds
    (its projection is not one-to-one over the image: the Jacobian of the pixel by ``x/z, y/z``
    has a non-positive determinant at a grid ray), or has implausible values, is not used: a tool
    would read those pixels as other rays."""
    hit = exact_form(persp.model, persp.params, tool, ignore=ignore)
    first = (hit[0], hit[1]) if hit is not None else refit_form(persp.model, persp.params, tool)
    if first is None:
        return None
    linked = set(chain(first[0]))
    held = set(first[1].params)
    forms = [first] + [(m, f) for m, f in foreign_models(tool)
                       if richer and m in linked and held < set(f.params) and "skew" not in f.params]
    p = persp.params.copy()
    if camera.model in _PARAXIAL_XI:
        p[:2] /= 1.0 + camera.params[camera.param_names.index("xi")]
    start = type(persp)(persp.model, p, persp.image_size)
    rays = _grid_rays(camera, grid)
    best = None
    for model, f in forms:
        try:
            form = _refit_form(camera, tool, model, f, ignore=ignore, grid=grid, free_focal=True,
                               start=_radial_start(camera, express_in(start, model, strict=False), f.params, rays))
        except InputError:  # (a diverged fit: implausible coefficients)
            continue
        if _folds(form.camera, rays):
            continue
        if best is None or form.fit_rms < best.fit_rms:
            best = form
        if best.fit_rms <= GOOD_FIT_PX:
            break
    return best


#: the radial terms of the perspective models: numerator (``k1 k2 k3``) and denominator (``k4 k5 k6``,
#: the rational model) of ``r_d / r = (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)``
_RADIAL = {"k1": (1, 1), "k2": (1, 2), "k3": (1, 3), "k4": (-1, 1), "k5": (-1, 2), "k6": (-1, 3)}


def _radial_start(camera, start, names, rays) -> np.ndarray:
    """The parameters of ``start`` (a perspective camera, the re-fit's start) with the radial terms of
    ``names`` solved linearly from ``camera``'s ``rays`` (``z = 1``) and their pixels under
    ``start``'s K: ``r_d (1 + k4 r^2 + ...) = r (1 + k1 r^2 + ...)`` is linear in the terms.

    Started at zero, a rational fit's columns of ``k1`` and ``k4`` (``k2``, ``k5``; ``k3``, ``k6``) are
    equal up to sign, and the minimum it finds depends on the round-off of the first steps."""
    p = start.params.copy()
    terms = [n for n in names if n in _RADIAL and n in start.param_names]
    if not terms:
        return p
    fx, fy, cx, cy = p[:4]
    uv = camera.project(rays)
    r = np.hypot(rays[:, 0], rays[:, 1])
    rd = np.hypot((uv[:, 0] - cx) / fx, (uv[:, 1] - cy) / fy)
    ok = np.isfinite(rd) & (r > 0)
    r, rd = r[ok], rd[ok]
    A = np.stack([(r if _RADIAL[n][0] > 0 else -rd) * r ** (2 * _RADIAL[n][1]) for n in terms], -1)
    k, *_ = np.linalg.lstsq(A, rd - r, rcond=None)
    if np.all(np.isfinite(k)):
        p[[start.param_names.index(n) for n in terms]] = k
    return p


def _grid_rays(camera, grid: int) -> np.ndarray:
    """The rays of ``camera``'s re-fit grid (:func:`refit_camera`) in front of it, scaled to ``z = 1``."""
    w, h = camera.image_size
    uu, vv = np.meshgrid(np.linspace(0.0, w - 1.0, grid), np.linspace(0.0, h - 1.0, grid))
    rays, valid = camera.unproject(np.stack([uu.ravel(), vv.ravel()], -1))
    rays = rays[valid & (rays[:, 2] > 0)]
    return rays / rays[:, 2:3]


def _folds(camera, rays) -> bool:
    """True if ``camera``'s projection is not one-to-one at ``rays`` (``z = 1``): the determinant of
    ``d pixel / d (x/z, y/z)`` is not positive (or not finite) at one of them."""
    _, _, JX = camera.lens.project(camera.params, rays, jacobians=True)
    det = JX[:, 0, 0] * JX[:, 1, 1] - JX[:, 0, 1] * JX[:, 1, 0]
    return not bool(np.all(np.isfinite(det) & (det > 0.0)))


def _refit_form(camera, tool: str, model: str, f, *, ignore, grid: int, start=None,
                free_focal: bool = False) -> ForeignForm:
    """``camera`` re-fitted as ``tool``'s form ``f`` of the planecal ``model`` (``free_focal``: ``fx, fy``
    fitted too, as for a wide-angle ``model``)."""
    free = [n for n in f.params if n not in INTRINSIC_NAMES]
    if free_focal or get_model(model).family == "wide":
        free = ["fx", "fy"] + free  # fx means something else in every wide model (see refit_camera)
    drop_skew = "skew" not in f.params and "skew" not in ignore and camera.params[4] != 0.0
    if drop_skew:
        free = [n for n in f.params if n != "skew"]  # K absorbs the skew
    cam, stats = refit_camera(camera, model, free=free, drop_skew=drop_skew, grid=grid, start=start)
    values = np.array([cam.params[cam.lens.index(n)] for n in f.params])
    return ForeignForm(tool, f.name, f.params, values, cam, False, stats["rms"], stats["max"],
                       n_intrinsics=f.n_intrinsics)
