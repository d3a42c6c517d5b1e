"""Exact mapping between the photogrammetric frame of Zhang Yong-jun et al. and the CV frame.

docs/conventions.md §3.3, with ``D = diag(1, -1, -1)``:

* image coordinates ``x = u``, ``y = -v``; principal point ``(x0, y0) = (u0, -v0)``;
* ``R_cv = D R_pg^T``, ``R_pg = R_cv^T D``;
* ``t = -R_cv S``, ``S = -R_cv^T t`` (S = projection centre in world coordinates);
* ``Z_c = -Zbar``; the DLT matrices satisfy ``H_pg = diag(1, -1, 1) H_pix``.

The photogrammetric image-space frame is x right, y up, z backwards (the camera looks along -z).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .pose import Pose
from .rotation import R_from_opk, opk_from_R

__all__ = [
    "D_FLIP",
    "R_cv_from_R_pg",
    "R_pg_from_R_cv",
    "pg_from_pixel",
    "pixel_from_pg",
    "H_pg_from_H_pix",
    "exterior_from_cam_from_world",
    "cam_from_world_from_exterior",
]

D_FLIP = np.diag([1.0, -1.0, -1.0])


def R_cv_from_R_pg(R_pg: ArrayLike) -> np.ndarray:
    """``R_cv = D R_pg^T`` (world-to-camera rotation of the CV convention); ``(..., 3, 3) -> (..., 3, 3)``."""
    return D_FLIP @ np.swapaxes(np.asarray(R_pg, dtype=np.float64), -1, -2)


def R_pg_from_R_cv(R_cv: ArrayLike) -> np.ndarray:
    """``R_pg = R_cv^T D`` (columns: photogrammetric image-space axes in world coordinates);
    ``(..., 3, 3) -> (..., 3, 3)``."""
    return np.swapaxes(np.asarray(R_cv, dtype=np.float64), -1, -2) @ D_FLIP


def pg_from_pixel(uv: ArrayLike) -> np.ndarray:
    """Photogrammetric image coordinates ``(x, y) = (u, -v)`` (px); ``(..., 2) -> (..., 2)``."""
    uv = np.asarray(uv, dtype=np.float64)
    return uv * np.array([1.0, -1.0])


def pixel_from_pg(xy: ArrayLike) -> np.ndarray:
    """Inverse of :func:`pg_from_pixel`: ``(u, v) = (x, -y)`` (px); ``(..., 2) -> (..., 2)``."""
    return pg_from_pixel(xy)


def H_pg_from_H_pix(H_pix: ArrayLike) -> np.ndarray:
    """``H_pg = diag(1, -1, 1) H_pix`` (plane (X, Y, 1) to photogrammetric (x, y, 1));
    ``(..., 3, 3) -> (..., 3, 3)``."""
    return np.diag([1.0, -1.0, 1.0]) @ np.asarray(H_pix, dtype=np.float64)


def exterior_from_cam_from_world(pose: Pose) -> dict:
    """Photogrammetric exterior orientation of a CV pose ``cam_from_world``.

    Returns a dict with ``phi, omega, kappa`` (float, rad, Y primary) and ``S = (Xs, Ys, Zs)``
    ((3,), the projection centre in world coordinates, the world's length unit).
    """
    R_pg = R_pg_from_R_cv(pose.R)
    phi, omega, kappa = opk_from_R(R_pg)
    return {"phi": float(phi), "omega": float(omega), "kappa": float(kappa), "S": pose.centre}


def cam_from_world_from_exterior(phi: float, omega: float, kappa: float, S: ArrayLike) -> Pose:
    """CV pose ``cam_from_world`` of a photogrammetric exterior orientation (inverse of above):
    angles in rad, ``S`` (3,) the projection centre in world coordinates."""
    R_cv = R_cv_from_R_pg(R_from_opk(phi, omega, kappa))
    S = np.asarray(S, dtype=np.float64)
    return Pose(R_cv, -R_cv @ S)
