"""Faugeras-Toscani M-matrix (docs/methods/baselines.md §B4): exact on distortion-free non-coplanar data,
invariant to the world frame, coplanar points rejected; the dense LM helper."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import InputError
from planecal.geometry import Pose, R_from_rotvec, R_from_rpy, rotation_angle
from planecal.models.radial_correction import RADIAL_CORRECTION, radial_distort
from planecal.observations import Observations, View
from planecal.solvers.mmatrix import estimate_mmatrix, mmatrix

from conftest import confirm_equal

DEG = np.pi / 180.0

# Wei & Ma 1994, Table II, "Classic", left camera (the synthetic replica, docs/experiments/weima1994.md §1)
WEIMA_LEFT = {
    "rpy": (-1.13 * DEG, 9.79 * DEG, -0.28 * DEG),
    "T": (-277.2, -100.8, 70.6),
    "params": (929.7, 1428.3, 261.3, 238.8, 0.0, 1.307e-7),
}
PLANES_CM = (360, 400, 440, 460, 480, 500, 520, 540, 560, 580, 600, 620, 650, 680, 710)


def weima_scene(planes=(360, 710), *, k1p=1.307e-7, centre=None, k=None, noise=0.0, rng=None, step=20.0,
                size=512):
    """Synthetic replica of the Wei-Ma set-up: planes Z = const (mm) seen by the left camera.

    The distortion is the explicit radial correction about ``centre`` (default: the principal
    point) with scale ``k`` (default ``fy/fx``); points imaged outside ``[0, size-1]^2`` are dropped.

    Returns
    -------
    obs, truth
        Observations with ``world_from_board`` per plane; ``truth`` has ``params`` (the
        ``radial_correction`` vector), ``pose`` (cam_from_world), ``centre``, ``k``, ``k1p``.
    """
    R = R_from_rpy(*WEIMA_LEFT["rpy"])
    T = np.array(WEIMA_LEFT["T"])
    p = np.array(WEIMA_LEFT["params"], dtype=np.float64)
    p[5] = k1p
    c = p[2:4].copy() if centre is None else np.asarray(centre, dtype=np.float64)
    kk = p[1] / p[0] if k is None else float(k)
    gx, gy = np.meshgrid(np.arange(-200.0, 600.0 + 1e-9, step), np.arange(-200.0, 400.0 + 1e-9, step))
    board = np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)]
    views = []
    for Z in planes:
        wfb = Pose(np.eye(3), [0.0, 0.0, float(Z)])
        Xc = wfb.apply(board) @ R.T + T
        ideal = Xc[:, :2] / Xc[:, 2:] * p[:2] + p[2:4]
        uv, ok = radial_distort(ideal, c, k1p, kk)
        ok &= np.all((uv >= 0) & (uv <= size - 1), 1)
        m = uv[ok]
        if noise:
            m = m + rng.normal(0.0, noise, m.shape)
        views.append(View(f"Dis{int(Z) // 10}", board[ok], m, world_from_board=wfb))
    truth = {"params": p, "pose": Pose(R, T), "centre": c, "k": kk, "k1p": k1p}
    return Observations((size, size), views, units="mm"), truth


def test_weima_generator_matches_the_camera_model():
    obs, tr = weima_scene((360, 560), k1p=-1.1e-7)
    for v in obs.views:
        uv = RADIAL_CORRECTION.project(tr["params"], tr["pose"].apply(v.world_points))
        confirm_equal(uv, v.image_points, atol=1e-9, what="generator = radial_correction model")
    assert min(len(v) for v in obs.views) > 50


def test_mmatrix_is_exact_on_distortion_free_non_coplanar_data():
    obs, tr = weima_scene((360, 710), k1p=0.0)
    res = mmatrix(obs)
    est = estimate_mmatrix(np.concatenate([v.world_points for v in obs.views]),
                           np.concatenate([v.image_points for v in obs.views]))
    confirm_equal(res.camera.params[:4], tr["params"][:4], rtol=1e-11, what="u0, v0, alpha_u, alpha_v")
    assert rotation_angle(res.cam_from_world.R, tr["pose"].R) < 1e-12
    confirm_equal(res.cam_from_world.t, tr["pose"].t, atol=1e-9, what="t (mm)")
    confirm_equal(est.k, tr["params"][1] / tr["params"][0], rtol=1e-11, what="k = alpha_v/alpha_u")
    assert est.orthogonality < 1e-12
    assert res.rms < 1e-9 and res.method == "mmatrix"
    assert np.isnan(res.std["fx"]) and "NaN" in res.options["std"]
    # poses per view = cam_from_world @ world_from_board
    for pose, v in zip(res.poses, obs.views):
        confirm_equal(pose.t, (tr["pose"] @ v.world_from_board).t, atol=1e-9, what="view pose")


def test_mmatrix_is_invariant_to_the_world_frame_and_sign(rng):
    obs, tr = weima_scene((400, 650), k1p=0.0)
    X = np.concatenate([v.world_points for v in obs.views])
    uv = np.concatenate([v.image_points for v in obs.views]) + rng.normal(0, 0.3, (len(X), 2))
    a = estimate_mmatrix(X, uv)
    # a rigid change of the world frame gives the same intrinsics and the transformed pose
    g = Pose(R_from_rotvec([0.3, -0.2, 0.5]), [100.0, -40.0, 250.0])
    b = estimate_mmatrix(g.apply(X), uv)
    confirm_equal([b.u0, b.v0, b.alpha_u, b.alpha_v], [a.u0, a.v0, a.alpha_u, a.alpha_v], rtol=1e-9,
                  what="intrinsics under a Euclidean world change")
    G = np.eye(4)
    G[:3, :3], G[:3, 3] = g.R, g.t
    confirm_equal(b.M @ G, a.M, atol=1e-9 * np.abs(a.M).max(), what="M under a Euclidean world change")
    # the orthogonalised pose agrees to the order of the orthogonality error (noise)
    confirm_equal((b.cam_from_world @ g).t, a.t, atol=10 * a.orthogonality * np.linalg.norm(g.t), what="pose")
    # the decomposition makes the points lie in front: depth m3.X + m34 > 0
    assert np.all(X @ a.M[2, :3] + a.M[2, 3] > 0)
    confirm_equal(np.linalg.norm(a.M[2, :3]), 1.0, atol=1e-14, what="||m3|| = 1")


def test_mmatrix_is_biased_by_uncorrected_distortion():
    obs, tr = weima_scene((620, 710))
    res = mmatrix(obs)
    assert res.rms > 0.3  # about 8 px of distortion at the corners
    assert abs(res.camera.params[0] - tr["params"][0]) > 1.0


def test_coplanar_points_are_rejected():
    obs, _ = weima_scene((500,), k1p=0.0)
    with pytest.raises(InputError, match="non-coplanar"):
        mmatrix(obs)


def test_unknown_plane_transforms_are_rejected():
    obs, _ = weima_scene((400, 600), k1p=0.0)
    bare = Observations(obs.image_size, [View(v.name, v.object_points, v.image_points) for v in obs.views])
    with pytest.raises(InputError, match="unknown plane transforms"):
        mmatrix(bare)


def test_too_few_points():
    with pytest.raises(InputError, match="at least 6"):
        estimate_mmatrix(np.eye(3) * 100 + 500, np.zeros((3, 2)))


@pytest.mark.parametrize("method", ["mmatrix", "tsai"])
def test_closed_form_results_list_their_outliers_by_the_one_rule(method, rng):
    """Tsai and the M-matrix never filled ``outliers`` (the report said 0 where 2 and 17 points
    qualified): the points with a residual coordinate above 3 sigma0, named by their index as given."""
    from planecal.solvers.tsai import tsai

    obs, _ = weima_scene(noise=0.1, rng=rng, step=40.0)
    for v in obs.views:
        v.image_points[[3, 10]] += [[2.0, -1.5], [-1.8, 2.2]]
    r = (mmatrix if method == "mmatrix" else tsai)(obs)
    thr = 3.0 * r.sigma0
    want = {(n, int(k)) for n, res in zip(r.view_names, r.residuals) for k in np.flatnonzero(np.abs(res).max(1) > thr)}
    assert want and {(n, i) for n, i, _ in r.outliers} == want
    assert r.observations is not obs
