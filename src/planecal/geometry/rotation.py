"""Rotation parametrisations (docs/conventions.md §3.4, §3.5, §4).

All functions are vectorised over leading dimensions: a rotation vector has shape ``(..., 3)``,
a matrix ``(..., 3, 3)``, an angle ``(...)``. Angles are in radians.

* Elementary rotations are right-handed and active: ``Rx(a) @ (0, 1, 0) = (0, cos a, sin a)``.
* Rodrigues vector ``theta = angle * axis``; ``R = exp([theta]_x)``.
* phi-omega-kappa, Y primary (Wang Zhizhuo), as used by Zhang Yong-jun et al. 2003:
  ``R_pg = R_phi R_omega R_kappa = Ry(-phi) Rx(omega) Rz(kappa)``; its columns are the
  photogrammetric image-space axes in world coordinates (docs/conventions.md §3.1).
* Roll-pitch-yaw (Wei & Ma 1994 Table II, Tsai's code): ``R = Rz(yaw) Ry(pitch) Rx(roll)``,
  world-to-camera.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "Rx",
    "Ry",
    "Rz",
    "hat",
    "skew",
    "nearest_rotation",
    "R_from_rotvec",
    "rotvec_from_R",
    "left_jacobian_inverse",
    "R_from_opk",
    "opk_from_R",
    "R_from_rpy",
    "rpy_from_R",
    "R_from_azimuth_tilt_swing",
    "rotation_angle",
]


def _rot(a, i: int, j: int) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    k = 3 - i - j
    R[..., k, k] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def Rx(a: ArrayLike) -> np.ndarray:
    """Right-handed rotation about x by ``a`` (rad, ``(...)``): ``[[1,0,0],[0,c,-s],[0,s,c]]``, ``(..., 3, 3)``."""
    return _rot(a, 1, 2)


def Ry(a: ArrayLike) -> np.ndarray:
    """Right-handed rotation about y by ``a`` (rad, ``(...)``): ``[[c,0,s],[0,1,0],[-s,0,c]]``, ``(..., 3, 3)``."""
    return _rot(a, 2, 0)


def Rz(a: ArrayLike) -> np.ndarray:
    """Right-handed rotation about z by ``a`` (rad, ``(...)``): ``[[c,-s,0],[s,c,0],[0,0,1]]``, ``(..., 3, 3)``."""
    return _rot(a, 0, 1)


def hat(v: ArrayLike) -> np.ndarray:
    """Cross-product matrix ``[v]_x`` with ``[v]_x w = v x w``; ``(..., 3) -> (..., 3, 3)``.

    The skew-symmetric "hat" map of ``so(3)``; not to be confused with the camera's ``skew``
    intrinsic parameter.
    """
    v = np.asarray(v, dtype=np.float64)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1] = -v[..., 2]
    S[..., 0, 2] = v[..., 1]
    S[..., 1, 0] = v[..., 2]
    S[..., 1, 2] = -v[..., 0]
    S[..., 2, 0] = -v[..., 1]
    S[..., 2, 1] = v[..., 0]
    return S


def skew(v: ArrayLike) -> np.ndarray:
    """Deprecated alias of :func:`hat` (the name collided with the skew intrinsic); ``(..., 3) -> (..., 3, 3)``."""
    warnings.warn("planecal.geometry.skew is deprecated; use planecal.geometry.hat",
                  DeprecationWarning, stacklevel=2)
    return hat(v)


def nearest_rotation(M: ArrayLike) -> np.ndarray:
    """Closest rotation in the Frobenius norm: ``U diag(1, 1, det(U V^T)) V^T`` (docs/conventions.md §4.2);
    ``(..., 3, 3) -> (..., 3, 3)``."""
    M = np.asarray(M, dtype=np.float64)
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def R_from_rotvec(r: ArrayLike) -> np.ndarray:
    """Rodrigues formula ``R = I + sin|r| [n]_x + (1 - cos|r|) [n]_x^2``; ``(..., 3) -> (..., 3, 3)``, ``|r|`` in rad.

    Uses the Taylor series below 1e-6 rad so that the result is smooth at 0.
    """
    r = np.asarray(r, dtype=np.float64)
    th2 = np.sum(r * r, axis=-1)
    th = np.sqrt(th2)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ths)) / (ths * ths))
    K = hat(r)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a[..., None, None] * K + b[..., None, None] * (K @ K)


def rotvec_from_R(R: ArrayLike) -> np.ndarray:
    """Log map of SO(3): the Rodrigues vector of ``R`` (angle in [0, pi] rad); ``(..., 3, 3) -> (..., 3)``.

    Within 0.01 rad of ``pi`` the axis is the largest column of ``(R + R^T)/2 - cos(angle) I``
    (docs/conventions.md §4.3); ~1e-15 rad at every angle.
    """
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R, axis1=-2, axis2=-1)
    w = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1
    )
    # atan2 of (sin, cos) is accurate at every angle (arccos loses half the digits near 0 and pi)
    ang = np.arctan2(0.5 * np.linalg.norm(w, axis=-1), (tr - 1.0) / 2.0)
    sin = np.sin(ang)
    small = ang < 1e-6
    # regular branch
    fac = np.where(small, 0.5 + ang**2 / 12.0, ang / (2.0 * np.where(small, 1.0, sin)))
    out = fac[..., None] * w
    near_pi = ang > np.pi - 1e-2  # (the axis from w loses digits as sin a: 2.7e-12 rad at pi - 1e-4)
    if np.any(near_pi):
        Rn = R[near_pi]
        # symmetric part only: (R + R^T)/2 = cos a I + (1 - cos a) n n^T, so B = n n^T (1 - cos a) / 2;
        # (R + R^T)/4 + I/2 kept (1 + cos a)/2 I, a bias of (pi - a)^2 / 4 in the axis: 2.5e-9 rad just
        # inside the branch, a rotation 1e-8 off
        c = ((tr[near_pi] - 1.0) / 2.0)[:, None, None]
        B = ((Rn + np.swapaxes(Rn, -1, -2)) / 2.0 - c * np.eye(3)) / 2.0
        col = np.argmax(np.linalg.norm(B, axis=-2), axis=-1)
        n = np.take_along_axis(B, col[:, None, None], axis=-1)[..., 0]
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        # choose the sign consistent with the antisymmetric part (if any)
        s = np.sign(np.sum(n * w[near_pi], axis=-1))
        s = np.where(s == 0, 1.0, s)
        out[near_pi] = (n * s[:, None]) * ang[near_pi][:, None]
    return out


def left_jacobian_inverse(r: ArrayLike) -> np.ndarray:
    """Inverse left Jacobian of SO(3) at rotation vector ``r``; ``(..., 3) -> (..., 3, 3)``.

    For a left perturbation ``R' = exp([d]_x) R`` with ``R = exp([r]_x)``,
    ``d rotvec(R') / d d = J_l(r)^-1`` at ``d = 0``. Used to express a covariance of the local
    rotation increment in Rodrigues-vector coordinates.
    """
    r = np.asarray(r, dtype=np.float64)
    th2 = np.sum(r * r, axis=-1)
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    c = np.where(
        small,
        1.0 / 12.0 + th2 / 720.0,
        (1.0 / ths**2) - (1.0 + np.cos(ths)) / (2.0 * ths * np.sin(ths)),
    )
    K = hat(r)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye - 0.5 * K + c[..., None, None] * (K @ K)


def R_from_opk(phi: ArrayLike, omega: ArrayLike, kappa: ArrayLike) -> np.ndarray:
    """Photogrammetric rotation ``R = R_phi R_omega R_kappa`` (Y primary, docs/conventions.md §3.4).

    Angles in rad, each ``(...)`` (broadcast together); returns ``(..., 3, 3)``.

    ``R_phi = Ry(-phi)``, ``R_omega = Rx(omega)``, ``R_kappa = Rz(kappa)``. The rows of R are the
    world axes in image-space coordinates; ``a3 = -sin(phi) cos(omega)``, ``b3 = -sin(omega)``.
    """
    return Ry(-np.asarray(phi, dtype=np.float64)) @ Rx(omega) @ Rz(kappa)


def opk_from_R(R: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Angles (phi, omega, kappa) (rad, each ``(...)``) of a photogrammetric rotation ``(..., 3, 3)``
    (inverse of :func:`R_from_opk`).

    ``phi = atan2(-a3, c3)`` (the paper prints ``a3/c3``; that returns ``-phi``),
    ``omega = asin(-b3)`` in [-pi/2, pi/2], ``kappa = atan2(b1, b2)``. Singular at
    ``|omega| = pi/2``.
    """
    R = np.asarray(R, dtype=np.float64)
    phi = np.arctan2(-R[..., 0, 2], R[..., 2, 2])
    omega = np.arcsin(np.clip(-R[..., 1, 2], -1.0, 1.0))
    kappa = np.arctan2(R[..., 1, 0], R[..., 1, 1])
    return phi, omega, kappa


def R_from_rpy(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> np.ndarray:
    """Wei-Ma / Tsai roll-pitch-yaw: ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (world to camera).

    Angles in rad, each ``(...)`` (broadcast together); returns ``(..., 3, 3)``.
    """
    return Rz(yaw) @ Ry(pitch) @ Rx(roll)


def rpy_from_R(R: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(roll, pitch, yaw) (rad, each ``(...)``) of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` ``(..., 3, 3)``;
    pitch in [-pi/2, pi/2]."""
    R = np.asarray(R, dtype=np.float64)
    pitch = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return roll, pitch, yaw


def R_from_azimuth_tilt_swing(azimuth: ArrayLike, tilt: ArrayLike, swing: ArrayLike) -> np.ndarray:
    """Z-primary photogrammetric system of Zhang Y-J App. A: ``R = Rz(A) Rx(alpha) Rz(kappa_v)``.

    Angles in rad, each ``(...)`` (broadcast together); returns ``(..., 3, 3)``.
    """
    return Rz(azimuth) @ Rx(tilt) @ Rz(swing)


def rotation_angle(Ra: ArrayLike, Rb: ArrayLike) -> np.ndarray:
    """Angle (rad, ``(...)``) of the relative rotation ``Ra Rb^T`` of rotations ``(..., 3, 3)``: the
    orientation error of Ueshiba §4.1."""
    Ra = np.asarray(Ra, dtype=np.float64)
    Rb = np.asarray(Rb, dtype=np.float64)
    M = Ra @ np.swapaxes(Rb, -1, -2)
    return np.linalg.norm(rotvec_from_R(M), axis=-1)
