"""Zhang Y-J 2003 initialisation on noise-free data: principal lines (eq. 13), focal length
(eqs. 11-12), exterior orientation (eqs. 14-16 with the cheirality rule), critical motions."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import CriticalMotionError
from planecal.geometry import Pose, R_from_rotvec, exterior_from_cam_from_world
from planecal.geometry.homography import homography_dlt
from planecal.solvers.principal_lines import (
    exterior_from_homographies,
    focal_from_homographies,
    initialize_principal_lines,
    principal_lines,
    principal_point_from_lines,
)

from conftest import confirm_equal

F, U0, V0 = 4457.0, 650.0, 515.0
K = np.array([[F, 0, U0], [0, F, V0], [0, 0, 1.0]])
CENTRES = [(600, 300, 1900), (-700, 200, 1850), (100, -800, 1800), (-300, -500, 1950), (500, -400, 1900)]
ROLLS = [0.2, -0.4, 1.0, 2.3, -2.0]  # 2.3 and -2.0 rad: the grid appears rotated by more than 90 deg


def look_at(C, roll):
    C = np.asarray(C, float)
    z = -C / np.linalg.norm(C)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = R_from_rotvec([0, 0, roll]) @ np.stack([x, y, z])
    return Pose(R, -R @ C)


def grid():
    gx, gy = np.meshgrid(np.arange(25) * 18.0 - 216, np.arange(20) * 18.0 - 171)
    return np.c_[gx.ravel(), gy.ravel(), np.zeros(500)]


def views(poses):
    X = grid()
    H = []
    for pose in poses:
        Xc = pose.apply(X)
        uv = (Xc @ K.T)[:, :2] / Xc[:, 2:]
        H.append(homography_dlt(X[:, :2], uv))
    return np.array(H), X


def test_true_principal_point_lies_on_every_principal_line():
    H, _ = views([look_at(c, r) for c, r in zip(CENTRES, ROLLS)])
    L = principal_lines(H)
    dist = L[:, 0] * U0 + L[:, 1] * V0 - L[:, 2]
    confirm_equal(dist, 0.0, atol=1e-8, what="distance of (u0, v0) from the principal lines (px)")


def test_principal_line_is_homogeneous_in_H():
    """Up to rounding: -3.7 H / ||3.7 H|| differs from H / ||H|| by about an ulp per entry, and
    Lc = N / (h7^2 + h8^2) amplifies relative errors by its condition number (a sum of products of
    mixed signs, ~10 here) over some ten rounding steps. The old absolute 1e-12 on Lc = 655 px was
    4.5 eps relative and failed with OpenBLAS' Sandybridge kernel (measured 18 eps); we allow
    1000 eps relative to each entry (2e-13 relative, 1.5e-10 px on Lc)."""
    H, _ = views([look_at(CENTRES[0], ROLLS[0])])
    L = principal_lines(H)
    confirm_equal(principal_lines(-3.7 * H), L, rtol=1e3 * np.finfo(float).eps, what="scale invariance")


def test_principal_point_focal_and_exterior_are_exact():
    poses = [look_at(c, r) for c, r in zip(CENTRES, ROLLS)]
    H, X = views(poses)
    pp, s_min = principal_point_from_lines(principal_lines(H))
    confirm_equal(pp, [U0, V0], atol=1e-7, what="principal point")
    assert s_min > 0.5
    f = focal_from_homographies(H, pp)
    confirm_equal(f, F, rtol=1e-10, what="eq. 11/12 focal length")
    obj = np.broadcast_to(X, (5, 500, 3))
    R, t, ang, S = exterior_from_homographies(H, F, (U0, V0), obj, np.ones((5, 500), bool))
    for i, pose in enumerate(poses):
        confirm_equal(R[i], pose.R, atol=1e-10, what=f"R view {i}")
        confirm_equal(t[i], pose.t, atol=1e-7, what=f"t view {i}")
        ext = exterior_from_cam_from_world(pose)
        confirm_equal(ang[i], [ext["phi"], ext["omega"], ext["kappa"]], atol=1e-10, what=f"phi omega kappa {i}")
        confirm_equal(S[i], pose.centre, atol=1e-7, what=f"projection centre {i}")
        assert S[i][2] > 0  # in front of the grid (the paper's kappa rule fails for |kappa| > 90 deg)


def test_initialisation_names_the_views_of_a_turntable_sequence():
    # camera fixed, board turning about its own normal: all principal lines coincide
    base = look_at(CENTRES[0], 0.0)
    poses = [base @ Pose(R_from_rotvec([0, 0, a]), np.zeros(3)) for a in np.linspace(0, 2.5, 5)]
    H, X = views(poses)
    names = [f"img{i}.png" for i in range(5)]
    with pytest.raises(CriticalMotionError) as info:
        initialize_principal_lines(H, np.broadcast_to(X, (5, 500, 3)), np.ones((5, 500), bool), names)
    assert info.value.views == names
    assert "img0.png" in str(info.value) and "tilt" in info.value.hint


def test_fronto_parallel_views_do_not_give_a_line():
    front = Pose(np.eye(3), np.array([0.0, 0.0, 1900.0]))
    poses = [front, look_at(CENTRES[0], 0.1)]
    H, X = views(poses)
    with pytest.raises(CriticalMotionError, match="only 1 view"):
        initialize_principal_lines(H, np.broadcast_to(X, (2, 500, 3)), np.ones((2, 500), bool), ["a", "b"])
