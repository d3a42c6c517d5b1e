"""A calibrated central camera: a registered model, its parameters and the image size."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .._errors import FileFormatError, InputError
from ..geometry.pose import Pose
from .base import CameraModel, get_model
from .convert import to_foreign

__all__ = ["Camera", "LineOfSight", "PosedCamera"]


@dataclass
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

    Construction validates (one rule for files, exports and the API): every parameter finite,
    ``fx, fy > 0``, the image size two positive whole numbers; else :class:`InputError`
    (:class:`FileFormatError` from :meth:`from_dict`).
    """

    model: str
    params: np.ndarray
    image_size: tuple[int, int]

    def __post_init__(self) -> None:
        m = get_model(self.model)
        self.params = m.check_params(self.params).copy()
        bad = ~np.isfinite(self.params)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"camera {m.param_names[i]} is not a finite number ({self.params[i]})")
        for i in (0, 1):
            if not self.params[i] > 0:
                raise InputError(f"camera {m.param_names[i]} must be positive (pixels), got {self.params[i]:g}",
                                 hint="a focal length in pixels is > 0; check the file or the calibration")
        try:
            w, h = self.image_size
            ok = all(isinstance(x, int | np.integer | float | np.floating) and not isinstance(x, bool)
                     and float(x) == int(x) for x in (w, h))
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok or int(w) < 1 or int(h) < 1:
            raise InputError(f"camera image size must be two positive whole numbers of pixels (width, height), "
                             f"got {self.image_size!r}")
        self.image_size = (int(w), int(h))

    @property
    def lens(self) -> CameraModel:
        """The registered :class:`CameraModel`."""
        return get_model(self.model)

    @property
    def param_names(self) -> tuple[str, ...]:
        return self.lens.param_names

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        return CameraModel.K_from_params(self.params)

    @property
    def has_opencv_dist(self) -> bool:
        """True if the model's distortion vector *is* OpenCV's ``distCoeffs`` (no conversion)."""
        return any(f.tool == "opencv" for f in self.lens.foreign)

    @property
    def dist(self) -> np.ndarray:
        """Distortion in OpenCV order (k1 k2 p1 p2 k3 [k4 k5 k6 [s1 s2 s3 s4]]), at least 5 entries.

        The native parameters of the models whose distortion is OpenCV's (:attr:`has_opencv_dist`:
        ``pinhole``, ``opencv5/8/12``). Other models have no such vector: convert explicitly with
        ``planecal.models.to_foreign(camera, "opencv")`` (a re-fit whose RMS it reports). For
        them this property still answers, with that re-fit and a :class:`DeprecationWarning`.
        """
        if self.has_opencv_dist:
            d = np.zeros(max(5, len(self.params) - 5))
            d[: len(self.params) - 5] = self.params[5:]
            return d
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

    def project(self, points, *, jacobians: bool = False):
        """Pixels ``(..., 2)`` of camera-frame points ``(..., 3)`` (see CameraModel.project)."""
        return self.lens.project(self.params, points, jacobians=jacobians)

    def unproject(self, pixels):
        """Rays ``(..., 3)`` (z = 1) and a validity mask for pixels ``(..., 2)``."""
        return self.lens.unproject(self.params, pixels)

    def backproject(self, pixels):
        """Unit ray directions in the camera frame and the validity mask."""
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
        try:
            cam = cls(d["model"], np.asarray(d["params"], dtype=np.float64), tuple(d["image_size"]))
        except KeyError as exc:
            raise FileFormatError(f"camera entry lacks the field {exc}") from None
        except (TypeError, ValueError) as exc:  # InputError is a ValueError
            raise FileFormatError(f"invalid camera: {getattr(exc, 'message', exc)}") from None
        names = d.get("param_names")
        if names is not None and tuple(names) != cam.param_names:
            raise FileFormatError(
                f"camera parameter names {names} do not match model {cam.model!r} "
                f"({list(cam.param_names)})"
            )
        return cam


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

    def rays(self, pixels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lines of sight of pixels ``(..., 2)``: origins ``(..., 3)`` (world), unit directions
        ``(..., 3)`` pointing away from the camera, and ``valid (...)`` (NaN rays where False)."""
        ...

    def project_world(self, points) -> np.ndarray:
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

    def rays(self, pixels):
        """Lines of sight of pixels ``(..., 2)`` in the world frame.

        Returns ``(origins (..., 3), unit directions (..., 3), valid (...))``; the origin is
        the camera centre.
        """
        d_cam, valid = self.camera.backproject(pixels)
        R, t = self.cam_from_world.R, self.cam_from_world.t
        d = d_cam @ R  # R^T d for row vectors
        origin = np.broadcast_to(-R.T @ t, d.shape).copy()
        return origin, d, valid

    def project_world(self, points):
        """Pixels ``(..., 2)`` of world points ``(..., 3)`` (NaN behind the camera)."""
        return self.camera.project(self.cam_from_world.apply(points))
