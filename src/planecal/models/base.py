"""Camera-model contract and registry.

A lens model is a *name* plus a flat parameter vector whose first five entries are always
``fx, fy, cx, cy, skew`` (pixels), followed by the model's distortion coefficients. One
registry knows every model's name, parameter names and capabilities (mrcal / COLMAP style).

Adding a model is a short checklist:

1. subclass :class:`CameraModel`, implement :meth:`project` (with analytic Jacobians) and
   :meth:`unproject` (with a validity mask);
2. give it ``name``, ``param_names``, ``kind`` ("forward" or "correction");
3. call :func:`register_model` with one instance;
4. it joins the shared contract tests in ``tests/models/test_contract.py`` automatically
   (round trips, Jacobians against central differences, principal-axis ray).

Frames: points are given in the camera frame (x right, y down, z forward, CONVENTIONS §2);
pixels are ``(u, v)`` with the centre of the top-left pixel at (0, 0).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from .._errors import InputError

__all__ = [
    "CameraModel",
    "register_model",
    "get_model",
    "available_models",
    "INTRINSIC_NAMES",
    "correction_model_jacobians",
]

INTRINSIC_NAMES = ("fx", "fy", "cx", "cy", "skew")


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
    """

    name: ClassVar[str]
    param_names: ClassVar[tuple[str, ...]]
    kind: ClassVar[str] = "forward"

    @property
    def n_params(self) -> int:
        return len(self.param_names)

    @property
    def distortion_names(self) -> tuple[str, ...]:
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
        """Parameter vector with the given pinhole part, zero skew and zero distortion."""
        p = np.zeros(self.n_params)
        p[:4] = (fx, fy, cx, cy)
        return p

    def check_params(self, params) -> np.ndarray:
        p = np.asarray(params, dtype=np.float64)
        if p.shape != (self.n_params,):
            raise InputError(
                f"model {self.name!r} takes {self.n_params} parameters "
                f"({', '.join(self.param_names)}), got shape {p.shape}"
            )
        return p

    @staticmethod
    def K_from_params(params) -> np.ndarray:
        """3x3 intrinsic matrix ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]``."""
        fx, fy, cx, cy, s = np.asarray(params, dtype=np.float64)[:5]
        return np.array([[fx, s, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    def project(self, params, points, *, jacobians: bool = False):
        """Project camera-frame points ``(..., 3)`` to pixels ``(..., 2)``.

        With ``jacobians=True`` returns ``(pixels, J_params, J_points)`` with shapes
        ``(..., 2, n_params)`` and ``(..., 2, 3)`` (possibly non-contiguous views). Points
        with ``Z <= 0`` give NaN.
        """
        p = self.check_params(params)
        X = np.asarray(points, dtype=np.float64)
        if X.shape[-1] != 3:
            raise InputError(f"points must have shape (..., 3), got {X.shape}")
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
    def project_t(self, params: np.ndarray, XT: np.ndarray, *, jacobians: bool = False):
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

    @abstractmethod
    def unproject(self, params, pixels, *, max_iter: int = 50, tol: float = 1e-12):
        """Rays of pixels ``(..., 2)``: returns ``(rays (..., 3) with z = 1, valid (...))``.

        ``valid`` is False where an iterative inversion did not converge or the model is not
        invertible there; those rays are NaN.
        """

    def __repr__(self) -> str:
        return f"<CameraModel {self.name}: {' '.join(self.param_names)}>"


_REGISTRY: dict[str, CameraModel] = {}


def register_model(model: CameraModel) -> CameraModel:
    """Add a model instance to the registry (its ``name`` must be new)."""
    if model.name in _REGISTRY:
        raise ValueError(f"camera model {model.name!r} is already registered")
    if tuple(model.param_names[:5]) != INTRINSIC_NAMES:
        raise ValueError("camera model parameters must start with fx, fy, cx, cy, skew")
    _REGISTRY[model.name] = model
    return model


def get_model(name: str) -> CameraModel:
    """Registered model by name; unknown names raise :class:`InputError` listing the known ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise InputError(
            f"unknown camera model {name!r}; known models: {', '.join(sorted(_REGISTRY))}"
        ) from None


def available_models() -> list[str]:
    """Names of all registered models."""
    return sorted(_REGISTRY)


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
