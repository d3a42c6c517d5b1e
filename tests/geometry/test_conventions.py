"""Every statement of docs/conventions.md, tested once."""

from __future__ import annotations

import numpy as np
import pytest

from planecal.geometry import (
    H_pg_from_H_pix,
    Pose,
    R_cv_from_R_pg,
    R_from_opk,
    R_from_rotvec,
    R_from_rpy,
    R_pg_from_R_cv,
    Rx,
    Ry,
    Rz,
    cam_from_world_from_exterior,
    exterior_from_cam_from_world,
    hat,
    left_jacobian_inverse,
    nearest_rotation,
    opk_from_R,
    rotation_angle,
    rotvec_from_R,
    rpy_from_R,
)
from planecal.models import from_paper_frame, get_model, to_paper_frame

from conftest import confirm_equal


def _random_rotations(rng, n=50):
    return R_from_rotvec(rng.normal(0, 1.2, (n, 3)))


def test_elementary_rotations_are_right_handed_and_active():
    confirm_equal(Rx(np.pi / 2) @ [0, 1, 0], [0, 0, 1], atol=1e-15, what="Rx")
    confirm_equal(Ry(np.pi / 2) @ [0, 0, 1], [1, 0, 0], atol=1e-15, what="Ry")
    confirm_equal(Rz(np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15, what="Rz")


def test_pose_composition_reads_like_the_names(rng):
    a_from_b = Pose(R_from_rotvec(rng.normal(size=3)), rng.normal(size=3))
    b_from_c = Pose(R_from_rotvec(rng.normal(size=3)), rng.normal(size=3))
    X = rng.normal(size=(5, 3))
    confirm_equal((a_from_b @ b_from_c).apply(X), a_from_b.apply(b_from_c.apply(X)), atol=1e-14, what="compose")
    confirm_equal((a_from_b @ a_from_b.inverse()).matrix(), np.eye(4), atol=1e-14, what="inverse")
    # camera centre of cam_from_world: C = -R^T t maps to the camera origin
    confirm_equal(a_from_b.apply(a_from_b.centre), 0.0, atol=1e-14, what="centre")


def test_rodrigues_round_trip_including_near_pi(rng):
    r = rng.normal(0, 1.0, (200, 3))
    r[:3] = [[np.pi - 1e-9, 0, 0], [0, np.pi, 0], [1e-12, 0, 0]]
    R = R_from_rotvec(r)
    confirm_equal(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14, what="orthonormal")
    back = rotvec_from_R(R)
    confirm_equal(R_from_rotvec(back), R, atol=1e-9, what="exp(log(R)) = R")
    # Rodrigues formula vs matrix exponential
    from scipy.linalg import expm

    confirm_equal(R[10], expm(hat(r[10])), atol=1e-14, what="Rodrigues = expm([r]_x)")


def test_rotvec_is_exact_just_below_pi(rng):
    """Near pi the log map took the axis from a column of (R + R^T)/4 + I/2, which keeps
    (1 + cos a)/2 I: a bias of (pi - a)^2 / 4, so at pi - 9.9e-5 (just inside that branch) the
    Rodrigues vector was 1e-8 rad off (cv2.Rodrigues: 7e-12); and just outside it the axis from
    the antisymmetric part lost digits as sin a (2.7e-12 rad at pi - 1e-4). Now ~1e-15 rad."""
    n = rng.normal(size=(400, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    gap = np.concatenate([10.0 ** rng.uniform(-8, -0.5, 396), [9.9e-5, 1.01e-4, 0.99e-2, 1.01e-2]])
    r = n * (np.pi - gap)[:, None]
    back = rotvec_from_R(R_from_rotvec(r))
    confirm_equal(back, r, atol=2e-14, what="log(exp(r)) just below pi")


def test_left_jacobian_inverse_matches_differences(rng):
    r = rng.normal(0, 0.8, 3)
    R = R_from_rotvec(r)
    J = np.zeros((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = 1e-7
        J[:, k] = (rotvec_from_R(R_from_rotvec(d) @ R) - rotvec_from_R(R_from_rotvec(-d) @ R)) / 2e-7
    confirm_equal(left_jacobian_inverse(r), J, atol=1e-7, what="d rotvec / d left increment")


def test_phi_omega_kappa_matches_the_written_elements(rng):
    phi, om, ka = 0.3, -0.2, 2.5
    R = R_from_opk(phi, om, ka)
    c, s = np.cos, np.sin
    expected = [
        [c(phi) * c(ka) - s(phi) * s(om) * s(ka), -c(phi) * s(ka) - s(phi) * s(om) * c(ka), -s(phi) * c(om)],
        [c(om) * s(ka), c(om) * c(ka), -s(om)],
        [s(phi) * c(ka) + c(phi) * s(om) * s(ka), -s(phi) * s(ka) + c(phi) * s(om) * c(ka), c(phi) * c(om)],
    ]
    confirm_equal(R, expected, atol=1e-15, what="docs/conventions.md §3.4 element table")
    confirm_equal(opk_from_R(R), [phi, om, ka], atol=1e-14, what="extraction")
    # the paper's printed tan(phi) = a3/c3 returns -phi
    confirm_equal(np.arctan(R[0, 2] / R[2, 2]), -phi, atol=1e-14, what="printed formula gives -phi")
    R2 = _random_rotations(rng)
    confirm_equal(R_from_opk(*opk_from_R(R2)), R2, atol=1e-12, what="round trip")


def test_roll_pitch_yaw_convention(rng):
    R = _random_rotations(rng)
    roll, pitch, yaw = rpy_from_R(R)
    confirm_equal(R_from_rpy(roll, pitch, yaw), R, atol=1e-12, what="rpy round trip")
    Rt = R_from_rpy(0.1, 0.2, 0.3)
    r789 = [-np.sin(0.2), np.cos(0.2) * np.sin(0.1), np.cos(0.2) * np.cos(0.1)]
    confirm_equal(Rt[2], r789, atol=1e-15, what="r7..r9 as in Tsai's code")


def test_nearest_rotation_and_angle(rng):
    R = _random_rotations(rng, 1)[0]
    M = R + rng.normal(0, 1e-3, (3, 3))
    Q = nearest_rotation(M)
    confirm_equal(Q @ Q.T, np.eye(3), atol=1e-14, what="orthonormal")
    assert np.linalg.det(Q) > 0
    confirm_equal(rotation_angle(R_from_rotvec([0, 0.3, 0]) @ R, R), 0.3, atol=1e-12, what="angle")


def test_photogrammetric_and_cv_cameras_project_to_the_same_pixel(rng):
    # docs/conventions.md §3.3: x = u, y = -v, R_cv = D R_pg^T, t = -R_cv S, Zc = -Zbar
    f, x0, y0 = 4457.0, 650.0, -515.0
    phi, om, ka = 0.2, -0.3, 2.1
    S = np.array([600.0, 300.0, 1900.0])
    R_pg = R_from_opk(phi, om, ka)
    X = np.c_[rng.uniform(-200, 200, (20, 2)), np.zeros(20)]
    d = (X - S) @ R_pg  # (Xbar, Ybar, Zbar) = R^T (X - S)
    x = x0 - f * d[:, 0] / d[:, 2]
    y = y0 - f * d[:, 1] / d[:, 2]
    pose = cam_from_world_from_exterior(phi, om, ka, S)
    cam = get_model("pinhole")
    uv = cam.project([f, f, x0, -y0, 0.0], pose.apply(X))
    confirm_equal(uv, np.c_[x, -y], atol=1e-9, what="same pixel")
    assert np.all(d[:, 2] < 0) and np.all(pose.apply(X)[:, 2] > 0)  # Zbar < 0 <=> Zc > 0
    confirm_equal(R_cv_from_R_pg(R_pg), pose.R, atol=1e-15, what="R_cv")
    confirm_equal(R_pg_from_R_cv(pose.R), R_pg, atol=1e-15, what="R_pg")
    ext = exterior_from_cam_from_world(pose)
    confirm_equal([ext["phi"], ext["omega"], ext["kappa"]], [phi, om, ka], atol=1e-13, what="angles back")
    confirm_equal(ext["S"], S, atol=1e-10, what="S back")


def test_dlt_matrices_relate_by_the_y_flip(rng):
    H_pix = rng.normal(size=(3, 3))
    X = rng.normal(size=(10, 2))
    p = np.c_[X, np.ones(10)] @ H_pix.T
    uv = p[:, :2] / p[:, 2:]
    q = np.c_[X, np.ones(10)] @ H_pg_from_H_pix(H_pix).T
    confirm_equal(q[:, :2] / q[:, 2:], uv * [1, -1], atol=1e-12, what="H_pg = diag(1,-1,1) H_pix")


def test_photogrammetric_model_paper_frame_is_exact():
    p = from_paper_frame(4426.135, 4418.137, 652.120, 514.730, -7.416e-9, -4.522e-15, 6.489e-7, 6.684e-7)
    d = to_paper_frame(p)
    assert d["y0"] == 514.730 and d["P2"] == 6.684e-7 and p[3] == -514.730 and p[8] == -6.684e-7
    # the pixel-frame model equals the paper's eq. 17 evaluated with (x, y) = (u, -v)
    m = get_model("photogrammetric")
    uv = np.array([[100.0, 900.0], [1200.0, 50.0]])
    corrected = m.correct(p, uv)
    x, y = uv[:, 0], -uv[:, 1]
    xb, yb = x - d["x0"], y - d["y0"]
    r2 = xb**2 + yb**2
    Dx = xb * (d["K1"] * r2 + d["K2"] * r2**2) + d["P1"] * (r2 + 2 * xb**2) + 2 * d["P2"] * xb * yb
    Dy = yb * (d["K1"] * r2 + d["K2"] * r2**2) + d["P2"] * (r2 + 2 * yb**2) + 2 * d["P1"] * xb * yb
    confirm_equal(corrected, np.c_[x + Dx, -(y + Dy)], atol=1e-9, what="eq. 17 in the pixel frame")


def test_pixel_centre_convention():
    # (0, 0) is the centre of the top-left pixel: the geometric image centre is ((W-1)/2, (H-1)/2)
    from planecal.solvers.single import calibrate  # noqa: F401  (documented in calibrate's fix_principal_point)

    cam = get_model("pinhole")
    W, H = 640, 480
    p = [500.0, 500.0, (W - 1) / 2, (H - 1) / 2, 0.0]
    confirm_equal(cam.project(p, [0, 0, 1.0]), [319.5, 239.5], atol=0, what="axis hits the image centre")


@pytest.mark.parametrize("angle", [0.0, 1e-8, 0.5, np.pi - 1e-6])
def test_rotvec_angle(angle):
    r = np.array([angle, 0, 0])
    confirm_equal(np.linalg.norm(rotvec_from_R(R_from_rotvec(r))), angle, atol=1e-9, what="angle")
