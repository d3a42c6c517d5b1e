"""A calibrated central camera: a registered model, its parameters and the image size."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from .._errors import FileFormatError, InputError
from .._util import MAX_IMAGE_SIDE, json_kind
from ..geometry.pose import Pose
from .base import CameraModel, get_model
from .convert import to_foreign

__all__ = ["Camera", "LineOfSight", "PosedCamera", "PARAM_LIMIT", "NoOpenCVDistortion"]


class NoOpenCVDistortion(InputError, AttributeError):
    """:attr:`Camera.dist` of a wide-angle camera: an :class:`InputError` (planecal's one rule for bad
    requests) that is also an :class:`AttributeError`, so that ``hasattr`` and ``getattr(..., default)``
    work."""

#: Largest magnitude a camera parameter may have. Deliberately generous, a bound of plausibility,
#: not of physics: the longest real focal lengths (a 2000 mm lens on 1 um pixels) are ~2e6 px,
#: sensors are < 1e6 px wide and distortion coefficients are O(1) (the pixel-unit correction
#: models' are tiny), so 1e12 refuses no camera, only values nobody measured (``fx = 1e300`` from
#: an edited file), whose squares and products would overflow in the projections and their
#: Jacobians.
PARAM_LIMIT = 1e12


@dataclass(eq=False)
class Camera:
    """Intrinsic calibration of one central camera.

    Attributes
    ----------
    model
        Registry name of the lens model (:func:`~planecal.models.available_models`).
    params
        Flat parameter vector ``fx fy cx cy skew ...`` (pixels; see the model).
    image_size
        ``(width, height)`` in pixels.

    Construction validates (one rule for files, exports and the API): every parameter finite and
    of magnitude below :data:`PARAM_LIMIT`, ``fx, fy > 0``, each parameter with a hard range in
    that range (:attr:`~planecal.models.base.CameraModel.param_ranges`: the double sphere's
    ``xi`` in [-1, 1] and ``alpha`` in [0, 1], EUCM's ``alpha`` in [0, 1] and ``beta >= 0``, the
    unified model's ``xi >= 0``; outside them every projection is NaN), the image size two
    positive whole numbers; else :class:`InputError` (:class:`FileFormatError` from
    :meth:`from_dict`). The solvers keep the ranges (a start outside them is refused, a step
    that leaves them is rejected), so their cameras always pass.
    """

    model: str
    params: np.ndarray
    image_size: tuple[int, int]

    def __eq__(self, other: object) -> bool:
        """Value equality: the same model, image size and parameter values (``np.array_equal``).

        ``==``, ``!=``, ``in`` and ``list.index`` work (the generated comparison of the parameter
        arrays was ambiguous). A camera is mutable, so it is not hashable.
        """
        if not isinstance(other, Camera):
            return NotImplemented
        return (self.model == other.model and self.image_size == other.image_size
                and np.array_equal(self.params, other.params))

    __hash__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        m = get_model(self.model)
        self.params = m.check_params(self.params).copy()
        bad = ~np.isfinite(self.params)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"camera {m.param_names[i]} is not a finite number ({self.params[i]})")
        big = np.abs(self.params) >= PARAM_LIMIT
        if big.any():
            i = int(np.flatnonzero(big)[0])
            raise InputError(f"camera {m.param_names[i]} = {self.params[i]:g} is not a plausible value "
                             f"(|{m.param_names[i]}| must be below {PARAM_LIMIT:g})",
                             hint="check the file or the calibration: no real camera has such a parameter")
        for i in (0, 1):
            if not self.params[i] > 0:
                raise InputError(f"camera {m.param_names[i]} must be positive (pixels), got {self.params[i]:g}",
                                 hint="a focal length in pixels is > 0; check the file or the calibration")
        for name, (lo, hi) in m.param_ranges.items():
            v = float(self.params[m.index(name)])
            if not lo <= v <= hi:
                raise InputError(f"camera model {m.name!r}: {name} = {v:g} is outside its range [{lo:g}, {hi:g}] "
                                 "(every projection would be NaN)",
                                 hint=f"give {name} in [{lo:g}, {hi:g}] (docs/methods/wide_angle.md)")
        try:
            w, h = self.image_size
            ok = all(isinstance(x, int | np.integer | float | np.floating) and not isinstance(x, bool)
                     and float(x) == int(x) for x in (w, h))
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok or int(w) < 1 or int(h) < 1:
            raise InputError(f"camera image size must be two positive whole numbers of pixels (width, height), "
                             f"got {_shown(self.image_size)}")
        if max(int(w), int(h)) > MAX_IMAGE_SIDE:
            raise InputError(f"camera image size {int(w)} x {int(h)} is larger than {MAX_IMAGE_SIDE} pixels on a side",
                             hint="give the image size in pixels (width, height); check the file")
        self.image_size = (int(w), int(h))

    @property
    def lens(self) -> CameraModel:
        """The registered :class:`CameraModel`."""
        return get_model(self.model)

    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of :attr:`params`, in order (``fx fy cx cy skew`` then the model's distortion terms)."""
        return self.lens.param_names

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`` (pixels)."""
        return CameraModel.K_from_params(self.params)

    @property
    def has_opencv_dist(self) -> bool:
        """True if the model's distortion vector *is* OpenCV's ``distCoeffs`` (no conversion)."""
        return any(f.tool == "opencv" for f in self.lens.foreign)

    @property
    def dist(self) -> np.ndarray:
        """Distortion in OpenCV order (k1 k2 p1 p2 k3 [k4 k5 k6 [s1 s2 s3 s4]]), at least 5 entries.

        The native parameters of the models whose distortion is OpenCV's (:attr:`has_opencv_dist`:
        ``pinhole``, ``opencv5/8/12``). The other perspective models (``photogrammetric``,
        ``radial_correction``, ...) have no such vector: convert explicitly with
        ``planecal.models.to_foreign(camera, "opencv")`` (a re-fit whose RMS it reports); for them
        this property still answers, with that re-fit and a :class:`DeprecationWarning`.

        The wide-angle models (``kb4``, ``ds``, ``eucm``, ``omni``) have none at all: OpenCV's
        perspective distortion cannot represent a fisheye lens. For them the property does not exist:
        it raises an :class:`InputError` that is also an :class:`AttributeError`, so
        ``hasattr(camera, "dist")`` is False and ``getattr(camera, "dist", None)`` is None; their
        distortion is ``params[5:]`` (for ``kb4`` ``cv2.fisheye``'s ``D``).
        """
        if self.has_opencv_dist:
            d = np.zeros(max(5, len(self.params) - 5))
            d[: len(self.params) - 5] = self.params[5:]
            return d
        if self.lens.family == "wide":
            names = " ".join(self.param_names[5:])
            raise NoOpenCVDistortion(
                f"a {self.model!r} camera has no dist (OpenCV's perspective distortion cannot represent a wide-angle "
                f"lens); its distortion is params[5:] ({names})",
                hint="use camera.params[5:]" + (", which is cv2.fisheye's D" if self.model == "kb4" else "")
                + ", or planecal.models.to_foreign(camera, 'opencv-fisheye') for cv2.fisheye's K and D")
        warnings.warn(
            f"Camera.dist of a {self.model!r} camera re-fits an OpenCV model; call "
            "planecal.models.to_foreign(camera, 'opencv') instead",
            DeprecationWarning,
            stacklevel=2,
        )
        return to_foreign(self, "opencv", ignore=("skew",)).camera.params[5:].copy()

    @property
    def opencv_refit_rms(self) -> float:
        """Deprecated: ``planecal.models.to_foreign(camera, "opencv").fit_rms``."""
        warnings.warn("Camera.opencv_refit_rms is deprecated; use planecal.models.to_foreign(camera, 'opencv')"
                      ".fit_rms", DeprecationWarning, stacklevel=2)
        return to_foreign(self, "opencv", ignore=("skew",)).fit_rms

    def opencv_equivalent(self) -> Camera:
        """Deprecated: ``planecal.models.to_foreign(camera, "opencv").camera``."""
        warnings.warn("Camera.opencv_equivalent is deprecated; use planecal.models.to_foreign(camera, 'opencv')"
                      ".camera", DeprecationWarning, stacklevel=2)
        return to_foreign(self, "opencv", ignore=("skew",)).camera

    def project(self, points: ArrayLike, *,
                jacobians: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels ``(..., 2)`` of camera-frame points ``(..., 3)`` (the board's or world's length unit;
        only directions matter), NaN outside the model's validity region (for the perspective models
        ``Z <= 0``).

        With ``jacobians=True`` returns ``(pixels, J_params, J_points)`` with shapes
        ``(..., 2, n_params)`` (the order of :attr:`params`) and ``(..., 2, 3)``
        (:meth:`CameraModel.project`). Points of another shape (a (3, N) array: transpose it), not
        real numbers, or a ``jacobians`` other than True/False raise :class:`InputError`.
        """
        return self.lens.project(self.params, points, jacobians=jacobians)

    def unproject(self, pixels: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Rays ``(..., 3)`` in the camera frame and a validity mask ``(...)`` for pixels ``(..., 2)``.

        The rays' length depends on the model's family (:meth:`CameraModel.unproject`): ``z = 1``
        for the perspective models, unit length for the wide-angle models (``kb4``, ``ds``, ``eucm``,
        ``omni``), whose rays beyond 90 degrees from the optical axis have ``z <= 0``; so take
        ``x / z`` only of a perspective camera. :meth:`backproject` gives unit rays for every model.
        Invalid pixels (outside the image of the model's validity region, or an inversion that did
        not converge) have NaN rays. Pixels of another shape (a (2, N) array) or not real numbers
        raise :class:`InputError`.
        """
        return self.lens.unproject(self.params, pixels)

    def backproject(self, pixels: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Unit ray directions ``(..., 3)`` in the camera frame (any direction, ``z <= 0`` beyond 90
        degrees for the wide-angle models) and the validity mask ``(...)`` of pixels ``(..., 2)``
        (NaN rays where False; :class:`InputError` as :meth:`unproject`)."""
        rays, valid = self.unproject(pixels)
        return rays / np.linalg.norm(rays, axis=-1, keepdims=True), valid

    def to_dict(self) -> dict:
        """``{"model", "param_names", "params", "image_size"}`` (the camera entry of every result file)."""
        return {
            "model": self.model,
            "param_names": list(self.param_names),
            "params": self.params.tolist(),
            "image_size": list(self.image_size),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        """The camera of a file's camera entry (``{"model", "params", "image_size"}``, see :meth:`to_dict`).

        Raises
        ------
        FileFormatError
            A missing field, a field of the wrong JSON type or length, or values that make no
            valid camera; the message names the field and what it must be.
        """
        if not isinstance(d, dict):
            raise FileFormatError(f"the camera entry must be an object with model, params and image_size, "
                                  f"got {json_kind(d)}")
        try:
            model, params, size = d["model"], d["params"], d["image_size"]
        except KeyError as exc:
            raise FileFormatError(f"camera entry lacks the field {exc}") from None
        try:
            m = get_model(model) if isinstance(model, str) else None
        except InputError as exc:
            raise FileFormatError(exc.message, hint=exc.hint) from None
        if m is None:
            raise FileFormatError(f"camera model must be a model name (a text), got {_shown(model)}")
        n = m.n_params
        if not (isinstance(params, list) and len(params) == n
                and all(isinstance(x, int | float) and not isinstance(x, bool) for x in params)):
            got = f"{len(params)} entries" if isinstance(params, list) and len(params) != n else _shown(params)
            raise FileFormatError(f"camera params must be a list of {n} numbers ({', '.join(m.param_names)}) for "
                                  f"model {m.name!r}, got {got}")
        if not (isinstance(size, list | tuple) and len(size) == 2):
            raise FileFormatError(f"camera image_size must be a list of two positive integers [width, height], "
                                  f"got {_shown(size)}")
        try:
            cam = cls(m.name, np.asarray(params, dtype=np.float64), tuple(size))
        except (TypeError, ValueError, OverflowError) as exc:  # InputError is a ValueError
            raise FileFormatError(getattr(exc, "message", f"camera: {exc}"), hint=getattr(exc, "hint", None)) from None
        names = d.get("param_names")
        if names is not None and (not isinstance(names, list) or tuple(names) != cam.param_names):
            raise FileFormatError(
                f"camera parameter names {_shown(names)} do not match model {cam.model!r} "
                f"({list(cam.param_names)})"
            )
        return cam


def _shown(v, limit: int = 60) -> str:
    """``v`` in a message: its repr (numpy scalars as plain numbers, not ``np.float64(640.7)``), cut to
    ``limit`` characters (a long list is not echoed whole)."""
    def plain(x):
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, tuple | list):
            return type(x)(plain(y) for y in x)
        return x

    text = repr(plain(v))
    return text if len(text) <= limit else text[: limit - 3] + "..."


@runtime_checkable
class LineOfSight(Protocol):
    """A camera that can measure in 3-D: lines of sight and projection in a world frame.

    Implemented by :class:`PosedCamera` (a physical model with a pose),
    :class:`~planecal.solvers.twoplane.TwoPlaneCamera` (the implicit two-plane model of Wei &
    Ma 1994) and :class:`~planecal.solvers.radial_invariants.CorrectedPosedCamera` (a pinhole
    camera on radially corrected pixels); :func:`planecal.measure` takes any of them. A camera
    may also offer ``centre`` ((3,) perspective centre, world) or ``cam_from_world``, which
    :func:`planecal.measure` uses for the triangulation angle.
    """

    def rays(self, pixels: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lines of sight of pixels ``(..., 2)``: origins ``(..., 3)`` (world), unit directions
        ``(..., 3)`` pointing away from the camera, and ``valid (...)`` (NaN rays where False)."""
        ...

    def project_world(self, points: ArrayLike) -> np.ndarray:
        """Pixels ``(..., 2)`` of world points ``(..., 3)``, NaN where a point does not image."""
        ...


@dataclass
class PosedCamera:
    """A central camera with a pose: the physical-model side of :class:`LineOfSight`.

    Attributes
    ----------
    camera
        Intrinsics.
    cam_from_world
        Pose of the world frame in the camera frame (``X_cam = R X_world + t``).
    """

    camera: Camera
    cam_from_world: Pose

    def rays(self, pixels: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lines of sight of pixels ``(..., 2)`` in the world frame.

        Returns ``(origins (..., 3), unit directions (..., 3), valid (...))``; the origin is
        the camera centre (world frame, the pose's length unit); NaN directions where ``valid`` is False.
        """
        d_cam, valid = self.camera.backproject(pixels)
        R, t = self.cam_from_world.R, self.cam_from_world.t
        d = d_cam @ R  # R^T d for row vectors
        origin = np.broadcast_to(-R.T @ t, d.shape).copy()
        return origin, d, valid

    def project_world(self, points: ArrayLike) -> np.ndarray:
        """Pixels ``(..., 2)`` of world points ``(..., 3)`` (NaN behind the camera)."""
        return self.camera.project(self.cam_from_world.apply(points))
