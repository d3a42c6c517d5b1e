"""Pose of a plane from its homography with known intrinsics (docs/methods/baselines.md §B2, Sturm-style).

Single plane, optimal rotation: ``M = K^-1 H``; SVD of its first two columns
``M[:, :2] = U S V^T``; ``[r1 r2] = U V^T`` (closest orthonormal pair), ``lambda = (s1+s2)/2``,
``t = M[:, 2]/lambda``; cheirality flips the sign if ``t_z < 0``; ``r3 = r1 x r2``.

Several cameras seeing common planes: ``cam_i_from_cam_1`` by rotation averaging
(``nearest_rotation(sum_j R_ij R_1j^T)``) and the mean translation.
"""

from __future__ import annotations

import numpy as np

from ..geometry.rotation import nearest_rotation

__all__ = ["poses_from_homographies", "relative_pose_average"]


def poses_from_homographies(K, H) -> tuple[np.ndarray, np.ndarray]:
    """``cam_from_board`` of planes ``Z = 0`` from homographies ``(V, 3, 3)`` and ``K (3, 3)``.

    The homographies may carry any scale and sign. Returns R (V, 3, 3), t (V, 3).
    """
    H = np.asarray(H, dtype=np.float64).reshape(-1, 3, 3)
    M = np.linalg.solve(np.asarray(K, dtype=np.float64), H)
    U, s, Vt = np.linalg.svd(M[:, :, :2], full_matrices=False)
    r12 = U @ Vt
    lam = s.mean(1)
    t = M[:, :, 2] / lam[:, None]
    flip = np.where(t[:, 2] < 0, -1.0, 1.0)
    r12 = r12 * flip[:, None, None]
    t = t * flip[:, None]
    r3 = np.cross(r12[:, :, 0], r12[:, :, 1])
    R = np.concatenate([r12, r3[:, :, None]], 2)
    return R, t


def relative_pose_average(R_a, t_a, R_b, t_b) -> tuple[np.ndarray, np.ndarray]:
    """``a_from_b`` averaged over common planes: ``R_a[j] = R R_b[j]``, ``t_a[j] = R t_b[j] + t``.

    ``R_a, t_a`` and ``R_b, t_b`` are ``a_from_plane_j`` and ``b_from_plane_j`` (J, 3, 3)/(J, 3).
    """
    R = nearest_rotation(np.einsum("jik,jlk->il", R_a, R_b))
    t = np.mean(t_a - np.einsum("ik,jk->ji", R, t_b), axis=0)
    return R, t
