"""Zhang / Sturm-Maybank closed form (docs/methods/baselines.md §B1) on noise-free data."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import DegenerateGeometryError, InputError
from planecal.geometry import Pose, R_from_rotvec
from planecal.solvers.plane_pose import poses_from_homographies
from planecal.solvers.zhang_iac import zhang_intrinsics

from conftest import confirm_equal

K = np.array([[1250.0, 1.09, 255.0], [0.0, 900.0, 250.0], [0.0, 0.0, 1.0]])


def _H(pose):
    return K @ np.c_[pose.R[:, 0], pose.R[:, 1], pose.t]


def _poses(rng, n):
    return [Pose(R_from_rotvec(rng.normal(0, 0.4, 3)), np.r_[rng.normal(0, 30, 2), 600.0]) for _ in range(n)]


def test_closed_form_recovers_K_with_skew(rng):
    poses = _poses(rng, 4)
    H = np.array([s * _H(p) for s, p in zip([1.0, -2.0, 0.3, 5.0], poses)])
    Ke = zhang_intrinsics(H, (512, 512), skew=True)
    confirm_equal(Ke, K, rtol=1e-9, atol=1e-9, what="K")
    R, t = poses_from_homographies(Ke, H)
    for i, p in enumerate(poses):
        confirm_equal(R[i], p.R, atol=1e-9, what="R")
        confirm_equal(t[i], p.t, rtol=1e-9, what="t")


def test_two_views_suffice_with_zero_skew(rng):
    K0 = K.copy()
    K0[0, 1] = 0.0
    poses = _poses(rng, 2)
    H = np.array([K0 @ np.c_[p.R[:, 0], p.R[:, 1], p.t] for p in poses])
    confirm_equal(zhang_intrinsics(H, (512, 512), skew=False), K0, rtol=1e-9, atol=1e-9, what="K")
    with pytest.raises(InputError, match="at least 3 views"):
        zhang_intrinsics(H, (512, 512), skew=True)


def test_parallel_planes_are_degenerate():
    R = R_from_rotvec([0.3, 0.1, 0.0])
    poses = [Pose(R, np.array([x, 0.0, z])) for x, z in [(0, 600), (40, 700), (-30, 650)]]
    H = np.array([_H(p) for p in poses])
    with pytest.raises(DegenerateGeometryError):
        zhang_intrinsics(H, (512, 512), skew=True)
