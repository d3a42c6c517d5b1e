"""The structured bundle problem: analytic normal equations against numerical Jacobians,
exact recovery on noise-free data, covariance = (J^T J)^-1 sigma0^2."""

from __future__ import annotations

import numpy as np
import pytest

from planecal.geometry import R_from_rotvec
from planecal.models import get_model
from planecal.optim import LMOptions, make_loss, schur_covariance
from planecal.solvers.bundle import BundleProblem, BundleState, CameraBlock, solve_bundle

from conftest import confirm_equal


def _scene(rng, n_cams=1, n_frames=4, model="opencv5", P=12):
    m = get_model(model)
    params = []
    for c in range(n_cams):
        p = m.default_params(800 + 10 * c, 790 + 5 * c, 320 + c, 240 - c)
        p[4] = 0.3
        if model == "opencv5":
            p[5:] = [-0.1, 0.02, 1e-3, -5e-4, 0.001]
        elif model == "photogrammetric":
            p[5:] = [-3e-7, 2e-13, 2e-6, -1e-6]
        params.append(p)
    gx, gy = np.meshgrid(np.arange(4) * 30.0, np.arange(3) * 30.0)
    board = np.c_[gx.ravel() - 45, gy.ravel() - 30, np.zeros(P)]
    R_c = np.stack([np.eye(3)] + [R_from_rotvec(rng.normal(0, 0.05, 3)) for _ in range(n_cams - 1)])
    t_c = np.concatenate([np.zeros((1, 3)), rng.normal(0, 50, (n_cams - 1, 3))])
    R_f = np.stack([R_from_rotvec(rng.normal(0, 0.3, 3)) for _ in range(n_frames)])
    t_f = np.c_[rng.normal(0, 20, (n_frames, 2)), rng.uniform(500, 700, n_frames)]
    vc, vf = np.meshgrid(np.arange(n_cams), np.arange(n_frames), indexing="ij")
    vc, vf = vc.ravel(), vf.ravel()
    V = len(vc)
    img = np.zeros((V, P, 2))
    for v in range(V):
        Xc = (board @ R_f[vf[v]].T + t_f[vf[v]]) @ R_c[vc[v]].T + t_c[vc[v]]
        img[v] = m.project(params[vc[v]], Xc)
    obj = np.broadcast_to(board, (V, P, 3)).copy()
    pidx = np.broadcast_to(np.arange(P), (V, P)).copy()
    truth = BundleState(params, R_c, t_c, R_f, t_f, board.copy())
    return m, truth, vc, vf, img, obj, pidx, board


def _numeric_system(problem, state, steps):
    """J (weighted residuals incl. priors) by central differences through retract, the step of
    each parameter ``steps[k]`` (reduced parameters, then the eliminated ones)."""
    n_r, n_e = problem.n_r, problem.n_e

    def rvec(s):
        r = problem.residuals(s)[problem.mask].ravel()
        if problem.board_free:
            r = np.concatenate([r, problem._prior(s).ravel()])
        return r

    r0 = rvec(state)
    cols = []
    for k in range(n_r + 6 * n_e):
        d_r = np.zeros(n_r)
        d_e = np.zeros((n_e, 6))
        h = steps[k]
        if k < n_r:
            d_r[k] = h
        else:
            d_e.reshape(-1)[k - n_r] = h
        rp = rvec(problem.retract(state, d_r, d_e))
        rm = rvec(problem.retract(state, -d_r, -d_e))
        cols.append((rp - rm) / (2 * h))
    return np.array(cols).T, r0


@pytest.mark.parametrize(
    "model,n_cams,camera_free,board_sigma,frames_free",
    [
        ("opencv5", 1, False, None, True),
        ("photogrammetric", 1, False, None, True),
        ("opencv5", 1, False, 0.5, True),
        ("opencv5", 3, True, None, True),
        ("opencv5", 2, True, 0.5, True),
        ("opencv5", 2, True, None, False),
    ],
)
def test_normal_equations_match_numerical_jacobian(rng, model, n_cams, camera_free, board_sigma, frames_free):
    m, truth, vc, vf, img, obj, pidx, board = _scene(rng, n_cams=n_cams, model=model)
    img = img + rng.normal(0, 0.5, img.shape)
    free = np.ones(m.n_params, dtype=bool)
    cams = [CameraBlock(m, p, free) for p in truth.params]
    cf = np.array([False] + [camera_free] * (n_cams - 1))
    if not frames_free:
        cf[:] = True  # known frames: every camera pose is estimated
    prob = BundleProblem(
        cams, vc, vf, img, np.ones(img.shape[:2], bool), obj,
        point_index=pidx, board=board, camera_free=cf, frames_free=frames_free,
        board_sigma=None if board_sigma is None else np.full(3, board_sigma),
        image_sigma=0.5,
    )
    # evaluate away from the truth so that every term is exercised
    state = prob.retract(truth, rng.normal(0, 1e-4, prob.n_r) * 0, np.zeros((prob.n_e, 6)))
    sys = prob.linearize(state)
    # each step moves the residuals by about 1e-4 (their column norm from the analytic system): one
    # step for all, 1e-6, made K2 = 2e-13 of the photogrammetric model -1e-6, whose correction then
    # dwarfed the pixels: NaN columns, a NaN tolerance, and every comparison passed
    diag = np.concatenate([np.diag(sys.H_rr), np.einsum("eii->ei", sys.H_ee).reshape(-1)])
    assert np.all(diag > 0)
    J, r = _numeric_system(prob, state, 1e-4 / np.sqrt(diag))
    assert np.all(np.isfinite(J))
    H = J.T @ J
    g = J.T @ r
    nr = prob.n_r
    scale = np.abs(H).max()
    confirm_equal(sys.H_rr, H[:nr, :nr], atol=1e-6 * scale, what="H_rr")
    confirm_equal(sys.g_r, g[:nr], atol=1e-6 * np.abs(g).max(), what="g_r")
    if prob.n_e:
        He = H[nr:, nr:].reshape(prob.n_e, 6, prob.n_e, 6)
        confirm_equal(sys.H_ee, np.einsum("eaeb->eab", He), atol=1e-6 * scale, what="H_ee")
        confirm_equal(sys.H_re, H[:nr, nr:].reshape(nr, prob.n_e, 6), atol=1e-6 * scale, what="H_re")
        confirm_equal(sys.g_e, g[nr:].reshape(prob.n_e, 6), atol=1e-6 * np.abs(g).max(), what="g_e")
    confirm_equal(sys.cost, 0.5 * r @ r, rtol=1e-12, what="cost")


def test_robust_loss_weights_enter_normal_equations(rng):
    m, truth, vc, vf, img, obj, _, _ = _scene(rng, n_frames=3)
    img = img + rng.normal(0, 0.5, img.shape)
    img[0, 3] += 20.0  # an outlier
    cams = [CameraBlock(m, truth.params[0], np.ones(m.n_params, bool))]
    loss = make_loss("huber", 1.0)
    prob = BundleProblem(cams, vc, vf, img, np.ones(img.shape[:2], bool), obj, loss=loss)
    sys = prob.linearize(truth)
    r = prob.residuals(truth)
    s = np.sum(r * r, -1)
    expected = 0.5 * np.sum(np.where(s <= 1, s, 2 * np.sqrt(s) - 1))
    confirm_equal(sys.cost, expected, rtol=1e-12, what="huber cost")
    confirm_equal(prob.cost(truth), expected, rtol=1e-12, what="cost()")


def test_noise_free_bundle_converges_to_truth(rng):
    m, truth, vc, vf, img, obj, _, _ = _scene(rng, n_cams=1, n_frames=5)
    free = np.ones(m.n_params, dtype=bool)
    p0 = truth.params[0] * (1 + np.r_[0.01, -0.01, 0.005, 0.005, 0.0, 0.0, 0.0, 0, 0, 0])
    p0[5:] = 0
    cams = [CameraBlock(m, p0, free)]
    prob = BundleProblem(cams, vc, vf, img, np.ones(img.shape[:2], bool), obj)
    start = BundleState([p0], truth.R_c, truth.t_c, R_from_rotvec(rng.normal(0, 0.01, (5, 3))) @ truth.R_f,
                        truth.t_f + rng.normal(0, 1, truth.t_f.shape), truth.board)
    sol = solve_bundle(prob, start, options=LMOptions(max_iterations=200))
    assert sol.lm.converged
    confirm_equal(sol.state.params[0][:5], truth.params[0][:5], rtol=1e-8, atol=1e-8, what="intrinsics")
    confirm_equal(sol.state.params[0][5:], truth.params[0][5:], atol=1e-9, what="distortion")
    confirm_equal(sol.state.R_f, truth.R_f, atol=1e-10, what="rotations")
    confirm_equal(sol.state.t_f, truth.t_f, rtol=1e-9, atol=1e-8, what="translations")


def _dense(sys):
    nr, ne = sys.H_rr.shape[0], sys.H_ee.shape[0]
    H = np.zeros((nr + 6 * ne, nr + 6 * ne))
    H[:nr, :nr] = sys.H_rr
    H[:nr, nr:] = sys.H_re.reshape(nr, -1)
    H[nr:, :nr] = H[:nr, nr:].T
    for e in range(ne):
        H[nr + 6 * e : nr + 6 * e + 6, nr + 6 * e : nr + 6 * e + 6] = sys.H_ee[e]
    return H


def test_covariance_is_inverse_normal_matrix_times_sigma0_squared(rng):
    m, truth, vc, vf, img, obj, _, _ = _scene(rng, n_frames=6)
    img = img + rng.normal(0, 0.3, img.shape)
    cams = [CameraBlock(m, truth.params[0], np.ones(m.n_params, bool))]
    prob = BundleProblem(cams, vc, vf, img, np.ones(img.shape[:2], bool), obj)
    sol = solve_bundle(prob, truth)
    r = prob.residuals(sol.state)
    confirm_equal(sol.sigma0**2, np.sum(r * r) / prob.redundancy, rtol=1e-12, what="sigma0^2")
    cov = np.linalg.inv(_dense(sol.lm.system)) * sol.sigma0**2
    nr = prob.n_r
    d = np.sqrt(np.diag(cov))
    corr = lambda C, dd: C / np.outer(dd, dd)  # noqa: E731
    confirm_equal(np.sqrt(np.diag(sol.cov_r)), d[:nr], rtol=1e-7, what="reduced std")
    confirm_equal(corr(sol.cov_r, d[:nr]), corr(cov[:nr, :nr], d[:nr]), atol=1e-7, what="reduced correlation")
    blocks = np.stack([cov[nr + 6 * e : nr + 6 * e + 6, nr + 6 * e : nr + 6 * e + 6] for e in range(prob.n_e)])
    confirm_equal(sol.cov_frames, blocks, rtol=1e-6, atol=1e-6 * np.abs(blocks).max(), what="frame covariance blocks")
    _, _, ok, _ = schur_covariance(sol.lm.system)
    assert ok


def test_singular_problem_is_reported(rng):
    from planecal import ConvergenceError

    m, truth, vc, vf, img, obj, _, _ = _scene(rng, n_frames=1, model="pinhole")
    # one view (8 homography dof) cannot determine 5 intrinsics and a 6-dof pose
    cams = [CameraBlock(m, truth.params[0], np.ones(m.n_params, bool))]
    img = img + rng.normal(0, 0.1, img.shape)
    prob = BundleProblem(cams, vc, vf, img, np.ones(img.shape[:2], bool), obj)
    with pytest.raises(ConvergenceError, match="singular|not unique|too few"):
        solve_bundle(prob, truth, param_labels=list(m.param_names))


def test_a_non_positive_focal_length_is_degenerate_not_a_camera():
    from planecal import DegenerateGeometryError
    from planecal.solvers.bundle import BundleState, _check_focal_lengths

    st = BundleState([np.array([-800.0, 800.0, 320.0, 240.0, 0.0])], np.eye(3)[None], np.zeros((1, 3)),
                     np.eye(3)[None], np.zeros((1, 3)), np.zeros((0, 3)))
    with pytest.raises(DegenerateGeometryError, match="non-positive focal length .*fx = -800"):
        _check_focal_lengths(st, None)
    st.params[0][0] = 800.0
    _check_focal_lengths(st, None)


def test_refine_board_estimates_the_image_sigma_with_the_board():
    """refine_board without image_sigma: the image sigma is the fixed point sigma0(image_sigma) of the refined
    solution, not sigma0 of the fixed-board one (0.5 mm board errors made that 0.7 px for a true 0.3 px,
    the priors too tight and the board points' std 1.6 times too small). Six seeded draws of a board from
    the prior itself: the estimate is within 5 % of the truth (its own relative std is 1/sqrt(2 r) < 2 %)
    and the pooled rms of (board - truth) / std is 1 within what 6 correlated draws allow (it was 1.56)."""
    from planecal import calibrate
    from planecal.models.camera import Camera
    from planecal.sim.scene import Scene, planar_grid, random_views

    cam = Camera("opencv5", [800.0, 800.0, 640.0, 480.0, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0], (1280, 960))
    design = planar_grid(8, 6, 40.0)
    s, z2 = 0.5, []
    for i in range(6):
        rng = np.random.default_rng([11, i])
        true_board = design + rng.normal(0.0, s, design.shape)
        obs = Scene(cam, random_views(rng, 15, cam, design, distance=(450.0, 700.0)), true_board,
                    design=design).observe(0.3, rng)
        fixed = calibrate(obs)
        res = calibrate(obs, refine_board=s)
        rec = res.options["rigorous"]
        assert fixed.sigma0 > 0.5 and abs(rec["image_sigma"] / 0.3 - 1.0) < 0.05, (i, fixed.sigma0, rec)
        assert 2 <= rec["image_sigma_rounds"] <= 5 and abs(res.sigma0 / rec["image_sigma"] - 1.0) < 0.01
        z2.append(((res.board - true_board) / res.board_std) ** 2)
        # (a given image sigma is used as given, in one solve)
        if i == 0:
            given = calibrate(obs, refine_board=s, image_sigma=0.3).options["rigorous"]
            assert given["image_sigma"] == 0.3 and "image_sigma_rounds" not in given
    rms = np.sqrt(np.mean(z2))
    assert 0.8 < rms < 1.2, rms


@pytest.mark.parametrize("loss", ["linear", "huber"])
def test_a_padding_point_where_the_model_is_not_finite_adds_nothing(rng, loss):
    """A padding slot (mask False) whose point lies where the model is not finite (here in the camera's
    plane, z = 0): its Jacobian is NaN, and 0 * NaN made the whole normal matrix NaN ("singular"; kb4 on
    the real ChArUco set, whose padding points lay beyond the fitted polynomial's fold). The system equals
    that of the same problem with the slot at a harmless point."""
    m, truth, vc, vf, img, obj, _, _ = _scene(rng)
    img = img + rng.normal(0, 0.5, img.shape)
    mask = np.ones(img.shape[:2], bool)
    mask[0, 5] = False
    cams = [CameraBlock(m, truth.params[0], np.ones(m.n_params, bool))]
    benign = BundleProblem(cams, vc, vf, img, mask, obj, loss=make_loss(loss, 1.0))
    bad_obj = obj.copy()
    bad_obj[0, 5] = truth.R_f[vf[0]].T @ -truth.t_f[vf[0]]  # (the camera's centre: z = 0 in its frame)
    bad = BundleProblem(cams, vc, vf, img, mask, bad_obj, loss=make_loss(loss, 1.0))
    assert not np.all(np.isfinite(m.project(truth.params[0], np.zeros((1, 3)), jacobians=True)[1]))
    a, b = benign.linearize(truth), bad.linearize(truth)
    for name in ("H_rr", "H_re", "H_ee", "g_r", "g_e"):
        assert np.all(np.isfinite(getattr(b, name))), name  # (confirm_equal lets NaN through)
        confirm_equal(getattr(b, name), getattr(a, name), atol=1e-9 * np.abs(getattr(a, name)).max(), what=name)
    confirm_equal(b.cost, a.cost, rtol=1e-12, what="cost")
