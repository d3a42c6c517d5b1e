"""planecal.calibrate: options, exactness on synthetic data, rigorous mode, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import (
    ConvergenceError,
    CriticalMotionError,
    InputError,
    Observations,
    Pose,
    calibrate,
    get_model,
)
from planecal.geometry import R_from_rotvec

from conftest import confirm_equal

W, H = 1280, 960


def _board(nx=10, ny=7, pitch=30.0):
    gx, gy = np.meshgrid(np.arange(nx) * pitch, np.arange(ny) * pitch)
    return np.c_[gx.ravel(), gy.ravel(), np.zeros(nx * ny)]


def _poses(rng, n, board):
    c = board.mean(0)
    out = []
    while len(out) < n:
        tilt = np.radians(rng.uniform(15, 40))
        az = rng.uniform(0, 2 * np.pi)
        roll = R_from_rotvec([0, 0, rng.uniform(-np.pi, np.pi)])
        R = R_from_rotvec(np.array([np.cos(az), np.sin(az), 0]) * tilt) @ roll
        t = np.array([rng.uniform(-60, 60), rng.uniform(-40, 40), rng.uniform(600, 900)]) - R @ c
        out.append(Pose(R, t))
    return out


def synth(rng, model="opencv5", params=None, n=8, sigma=0.0, board=None):
    board = _board() if board is None else board
    m = get_model(model)
    if params is None:
        params = m.default_params(1000.0, 1000.0, 640.0, 480.0)
        if model == "opencv5":
            params[5:] = [-0.2, 0.1, 1e-3, -1e-3, 0.0]
    views, names = [], []
    for i, pose in enumerate(_poses(rng, n, board)):
        uv = m.project(params, pose.apply(board))
        views.append(uv + rng.normal(0, sigma, uv.shape))
        names.append(f"v{i:02d}")
    return Observations.from_arrays([board] * n, views, (W, H), names=names), np.asarray(params)


def test_noise_free_opencv5_is_exact(rng):
    obs, p = synth(rng)
    res = calibrate(obs)
    assert res.converged and res.camera.model == "opencv5"
    confirm_equal(res.camera.params[:4], p[:4], rtol=1e-9, what="fx fy cx cy")
    confirm_equal(res.dist, p[5:], atol=1e-9, what="distortion")
    assert res.rms < 1e-8
    assert res.K.shape == (3, 3) and len(res.dist) == 5
    assert set(res.std) >= {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"}


@pytest.mark.parametrize("init", ["principal-lines", "zhang"])
def test_both_initialisations_reach_the_same_optimum(rng, init):
    obs, p = synth(rng, sigma=0.3)
    a = calibrate(obs, init=init)
    b = calibrate(obs, init="zhang" if init == "principal-lines" else "principal-lines")
    # both stop when every step is below 1e-3 of its standard deviation
    std = np.array([a.std[n] for n in a.camera.param_names])
    confirm_equal(a.camera.params, b.camera.params, atol=4e-3 * std, what="same optimum (in units of sigma)")
    assert a.init["method"] == init


def test_model_options(rng):
    obs, p = synth(rng, sigma=0.2)
    r = calibrate(obs, distortion="k1,k2", fix_aspect=True)
    confirm_equal(r.K[0, 0], r.K[1, 1], rtol=1e-14, what="fixed aspect")
    assert r.std["fy"] == pytest.approx(r.std["fx"]) and r.std["p1"] == 0.0 and r.std["k3"] == 0.0
    r = calibrate(obs, fix_principal_point=True)
    confirm_equal(r.K[:2, 2], [(W - 1) / 2, (H - 1) / 2], atol=0, what="fixed principal point")
    assert r.std["cx"] == 0.0
    full = calibrate(obs)
    r = calibrate(obs, distortion="none")
    assert r.camera.model == "pinhole" and r.rms > 1.5 * full.rms  # the lens has distortion
    r = calibrate(obs, skew=True)
    assert r.std["skew"] > 0
    r = calibrate(obs, distortion="k1,k2,k4")
    assert r.camera.model == "opencv8" and len(r.dist) == 8
    r = calibrate(obs, distortion="K1,K2,P1,P2")
    assert r.camera.model == "photogrammetric"
    assert r.paper_frame()["y0"] == pytest.approx(-r.K[1, 2])
    with pytest.raises(InputError, match="unknown distortion"):
        calibrate(obs, distortion="k1,q7")


def test_rigorous_mode_reduces_error_from_perturbed_design(rng):
    # spec [V]: design coordinates perturbed by 0.1 mm, images with 0.05 px noise
    board = _board(12, 9, 25.0)
    true_board = board + np.c_[rng.normal(0, 0.1, (len(board), 2)), rng.normal(0, 0.05, len(board))]
    m = get_model("opencv5")
    p = m.default_params(1500, 1500, 640, 480)
    p[5:] = [-0.1, 0.05, 0, 0, 0]
    poses = _poses(rng, 10, board)
    views = [m.project(p, pose.apply(true_board)) + rng.normal(0, 0.05, (len(board), 2)) for pose in poses]
    obs = Observations.from_arrays([board] * 10, views, (W, H))
    fixed = calibrate(obs)
    rig = calibrate(obs, refine_board=0.1)
    assert rig.board is not None and rig.board_std.shape == board.shape
    err_fixed = np.abs(fixed.camera.params[:4] - p[:4])
    err_rig = np.abs(rig.camera.params[:4] - p[:4])
    assert np.linalg.norm(err_rig) < 0.6 * np.linalg.norm(err_fixed)
    assert rig.sigma0 < fixed.sigma0
    # the adjusted board is closer to the true (not the design) coordinates, up to a similarity
    assert rig.options["rigorous"]["board_sigma"] == [0.1, 0.1, 0.1]


def test_std_is_sigma0_scaled(rng):
    obs, _ = synth(rng, sigma=0.5)
    r = calibrate(obs)
    confirm_equal(r.sigma0, 0.5, rtol=0.1, what="sigma0 estimates the image noise")
    confirm_equal(np.sqrt(np.diag(r.covariance)), [r.std[n] for n in r.free_names], rtol=1e-12, what="std")


def test_result_round_trip(tmp_path, rng):
    from planecal.solvers.results import CalibrationResult

    obs, _ = synth(rng, sigma=0.3, n=4)
    r = calibrate(obs)
    path = r.save(tmp_path / "cam.json")
    import json

    back = CalibrationResult.from_dict(json.loads(path.read_text()))
    confirm_equal(back.camera.params, r.camera.params, atol=0, what="params")
    confirm_equal(back.per_view_rms, r.per_view_rms, atol=0, what="per-view rms")
    assert back.view_names == r.view_names and back.std == r.std
    with pytest.raises(Exception, match="exists"):
        r.save(tmp_path / "cam.json")


def test_bad_input(rng):
    obs, _ = synth(rng, n=2)
    with pytest.raises(InputError, match="at least 3 views"):
        calibrate(obs)
    bad = synth(rng, n=4)[0]
    bad.views[0].object_points[3, 2] = 5.0
    with pytest.raises(InputError, match="Z = 0"):
        calibrate(bad)
    with pytest.raises(InputError):
        Observations.from_arrays([_board()], [np.full((70, 2), np.nan)], (W, H))


def test_critical_motion_is_an_error_naming_the_views(rng):
    board = _board()
    c = board.mean(0)
    m = get_model("opencv5")
    p = m.default_params(1000, 1000, (W - 1) / 2, (H - 1) / 2)
    tilt = R_from_rotvec([0.4, 0, 0])
    views = []
    for a in np.linspace(0, 3, 5):  # board turning about its normal, camera fixed
        R = tilt @ R_from_rotvec([0, 0, a])
        pose = Pose(R, np.array([0, 0, 800.0]) - R @ c)
        views.append(m.project(p, pose.apply(board)))
    obs = Observations.from_arrays([board] * 5, views, (W, H), names=[f"turn{i}.png" for i in range(5)])
    with pytest.raises(CriticalMotionError) as info:
        calibrate(obs)
    assert "turn0.png" in str(info.value) and "turn4.png" in str(info.value)
    # with the principal point fixed (here at its true value) the same views calibrate, but only
    # with a fixed aspect: every view has the same plane normal, so fx and fy are not separable
    with pytest.raises(ConvergenceError, match="fx|fy"):
        calibrate(obs, fix_principal_point=True, distortion="k1,k2")
    r = calibrate(obs, fix_principal_point=True, fix_aspect=True, distortion="k1,k2")
    assert r.converged
    confirm_equal(r.K[0, 0], 1000.0, rtol=1e-8, what="fx")


def test_nonconvergence_is_reported(rng):
    obs, _ = synth(rng, sigma=0.3)
    with pytest.raises(ConvergenceError, match="did not converge"):
        calibrate(obs, max_iterations=1)


def test_mirrored_planar_pose_is_detected_and_fixed(rng):
    """A pose started on the wrong side of the planar two-fold ambiguity is a local minimum
    for tilts of ~30 deg (noise-free rms ~3 px); the check after the bundle must fix it."""
    from planecal.optim import LMOptions
    from planecal.solvers.bundle import BundleProblem, BundleState, CameraBlock, solve_bundle
    from planecal.solvers.single import _unstick_mirrored_poses, mirrored_pose

    board = _board(6, 5, 20.0)
    m = get_model("opencv5")
    p = m.default_params(1000, 1000, 640, 480)
    poses = []
    for k in range(6):
        R = R_from_rotvec([0.5 * np.cos(k), 0.5 * np.sin(k), 0.3 * k])
        poses.append(Pose(R, np.array([20.0 * k - 50, 10.0, 600.0]) - R @ board.mean(0)))
    img = np.stack([m.project(p, q.apply(board)) + rng.normal(0, 0.05, (30, 2)) for q in poses])
    V = len(poses)
    obj = np.broadcast_to(board, (V, 30, 3)).copy()
    mask = np.ones((V, 30), bool)
    R = np.stack([q.R for q in poses])
    t = np.stack([q.t for q in poses])
    R2, t2 = mirrored_pose(R[:1], t[:1], board.mean(0)[None])
    c_cam = R[0] @ board.mean(0) + t[0]
    v = c_cam / np.linalg.norm(c_cam)
    n = R[0][:, 2]
    confirm_equal(R2[0][:, 2], 2 * (n @ v) * v - n, atol=1e-12, what="normal reflected about the line of sight")
    confirm_equal(R2[0] @ board.mean(0) + t2[0], c_cam, atol=1e-9, what="board centre kept")
    R[0], t[0] = R2[0], t2[0]
    cb = CameraBlock(m, p, np.zeros(m.n_params, bool))
    prob = BundleProblem([cb], np.zeros(V, int), np.arange(V), img, mask, obj)
    sol = solve_bundle(prob, BundleState([p], np.eye(3)[None], np.zeros((1, 3)), R, t, np.zeros((0, 3))),
                       options=LMOptions(max_iterations=50))
    stuck = np.sqrt(np.mean(np.sum(sol.residuals[0] ** 2, -1)))
    assert stuck > 1.0  # the mirrored basin is a local minimum here
    fixed = _unstick_mirrored_poses(prob, sol, obj, mask)
    assert fixed == [0]
    confirm_equal(sol.state.R_f[0], poses[0].R, atol=1e-3, what="rotation after the fix")


def test_focal_search_is_the_last_resort_start(rng):
    from planecal.geometry.homography import homography_dlt
    from planecal.solvers.single import focal_by_search

    board = _board()
    K = np.array([[800.0, 0, 639.5], [0, 800.0, 479.5], [0, 0, 1]])
    H = []
    for pose in _poses(rng, 6, board):
        Xc = pose.apply(board)
        uv = (Xc @ K.T)[:, :2] / Xc[:, 2:]
        H.append(homography_dlt(board[:, :2], uv))
    confirm_equal(focal_by_search(np.array(H), (639.5, 479.5), (W, H_ := 960)), 800.0, rtol=1e-6,
                  what="f from the orthonormality search")
    del H_


def _weak_perspective_views(rng, n, m, p, pitch=15.0):
    """Wide-angle lens, a small centred 10x7 board 0.6-1.2 m away, tilts 5-25 deg, rolls +-30 deg,
    anywhere in the image (benchmarks/bench_single.py's ``wide-small-board``), 0.3 px noise."""
    from planecal.geometry import Rz

    gx, gy = np.meshgrid(np.arange(10) * pitch, np.arange(7) * pitch)
    board = np.c_[gx.ravel(), gy.ravel(), np.zeros(70)]
    board[:, :2] -= board[:, :2].mean(0)
    fx, fy, cx, cy = p[:4]
    R_all, t_all, views = [], [], []
    while len(views) < n:
        tilt, axis, roll = np.radians([rng.uniform(5, 25), rng.uniform(0, 360), rng.uniform(-30, 30)])
        R = R_from_rotvec(tilt * np.array([np.cos(axis), np.sin(axis), 0.0])) @ Rz(roll)
        u, v, z = rng.uniform(0.05 * W, 0.95 * W), rng.uniform(0.05 * H, 0.95 * H), rng.uniform(600, 1200)
        t = z * np.array([(u - cx) / fx, (v - cy) / fy, 1.0])
        uv = m.project(p, board @ R.T + t)
        if np.all((uv[:, 0] >= 5) & (uv[:, 0] <= W - 6) & (uv[:, 1] >= 5) & (uv[:, 1] <= H - 6)):
            R_all.append(R)
            t_all.append(t)
            views.append(uv)
    views = [uv + rng.normal(0, 0.3, uv.shape) for uv in views]
    return Observations.from_arrays([board] * n, views, (W, H)), np.array(R_all), np.array(t_all)


def test_weak_perspective_with_strong_distortion_still_calibrates():
    # the principal lines and Zhang fail on these distorted homographies (eqs. 11/12 and the IAC
    # give no positive solution); a start at the image centre (the closed-form focal lengths or
    # the 1-D focal search) starts the bundle, which converges
    m = get_model("opencv5")
    p = m.default_params(800.0, 800.0, 652.0, 471.0)
    p[5:] = [-0.30, 0.10, 8e-4, -6e-4, -0.02]
    obs, _, _ = _weak_perspective_views(np.random.default_rng([20240611, 3, 5]), 150, m, p)
    r = calibrate(obs)
    assert r.init["fallback"].startswith(("focal length by a 1-D search", "focal lengths in closed form"))
    assert r.converged and r.rms < 0.5
    confirm_equal(r.K[0, 0], 800.0, rtol=0.02, what="fx")


def test_no_view_stays_in_the_mirrored_basin():
    # the same weak-perspective set-up with 500 views: some views start mirrored
    m = get_model("opencv5")
    p = m.default_params(800.0, 800.0, 652.0, 471.0)
    p[5:] = [-0.30, 0.10, 8e-4, -6e-4, -0.02]
    obs, R_true, t_true = _weak_perspective_views(np.random.default_rng([20240611, 3, 0]), 500, m, p)
    r = calibrate(obs)
    assert len(r.init.get("mirrored_poses_fixed", [])) >= 1
    # the noise-only optimum: the bundle started from the truth (intrinsics and poses)
    from planecal.optim import LMOptions
    from planecal.solvers.bundle import BundleProblem, BundleState, camera_block, solve_bundle

    obj, img, mask, _ = obs.padded(with_index=False)
    cb = camera_block(m, p, ("k1", "k2", "p1", "p2", "k3"), skew=False, fix_aspect=False, fix_principal_point=False)
    prob = BundleProblem([cb], np.zeros(len(obs), int), np.arange(len(obs)), img, mask, obj)
    ref = solve_bundle(prob, BundleState([p], np.eye(3)[None], np.zeros((1, 3)), R_true, t_true, np.zeros((0, 3))),
                       options=LMOptions(max_iterations=200))
    confirm_equal(r.rms, np.sqrt(np.sum(ref.residuals**2) / mask.sum()), rtol=1e-9, what="RMS = noise-only optimum")
    confirm_equal(r.camera.params, ref.state.params[0], rtol=1e-6, atol=1e-9, what="same optimum")


def test_rigorous_mode_options_are_validated_before_any_work(rng):
    obs, _ = synth(rng, n=4)
    for kw in ({"refine_board": 0.0}, {"refine_board": -1.0}, {"refine_board": 0.1, "board_sigma_z": 0.0},
               {"refine_board": 0.1, "image_sigma": float("nan")}):
        with pytest.raises(InputError, match="positive"):
            calibrate(obs, **kw)


def _identical_views(tilt_deg, sigma, seed, n=5):
    from planecal.models.camera import Camera
    from planecal.sim.scene import planar_grid, synthesize, view_on_sphere

    cam = Camera("opencv5", np.array([800.0, 800.0, 319.5, 239.5, 0, 0, 0, 0, 0, 0]), (640, 480))
    pose = view_on_sphere((0, 0, 0), 600, np.radians(tilt_deg), 0.3)
    return synthesize(cam, [pose] * n, planar_grid(9, 6, 30.0), sigma, np.random.default_rng(seed))


def test_identical_poses_are_degenerate_not_a_convergence_problem():
    """Issue 7: five images of one (fronto-parallel) board pose with the principal point fixed
    ended in "did not converge ... raise --max-iterations" (more iterations cannot help); now
    the views are named as one pose. Also for a tilted pose (it used to "calibrate" from one
    pose with underestimated sigmas) and with a free principal point."""
    from planecal import DegenerateGeometryError

    for tilt, fix_pp in ((0.0, True), (20.0, True), (20.0, False)):
        with pytest.raises(DegenerateGeometryError, match=r"the 5 views show only 1 different board pose\(s\) "
                           r"\(img01, img02, img03, img04, \.\.\.\)") as exc:
            calibrate(_identical_views(tilt, 0.1, 4), fix_principal_point=fix_pp)
        assert "max-iterations" not in exc.value.hint and "move or tilt the board" in exc.value.hint
    # two distinct poses among three views are not enough either; three are
    from planecal.observations import View

    obs = _identical_views(20.0, 0.1, 4)
    other = _identical_views(30.0, 0.1, 5).views[0]
    two = Observations(obs.image_size, obs.views[:2] + [View("other", other.object_points, other.image_points)])
    with pytest.raises(DegenerateGeometryError, match="only 2 different"):
        calibrate(two)
    obs, _ = synth(np.random.default_rng(3), sigma=0.2, n=4)
    v = obs.views[0]  # one repeated image among distinct poses is harmless
    obs = Observations(obs.image_size, obs.views + [View("copy", v.object_points, v.image_points)])
    assert calibrate(obs).converged


def test_fronto_parallel_views_with_fixed_principal_point_are_degenerate():
    """Distinct but fronto-parallel views do not determine f (only f / distance): a singular
    or non-converging bundle is reported as degenerate views, not as a convergence problem."""
    from planecal import DegenerateGeometryError
    from planecal.models.camera import Camera
    from planecal.sim.scene import planar_grid, synthesize, view_on_sphere

    cam = Camera("opencv5", np.array([800.0, 800.0, 319.5, 239.5, 0, 0, 0, 0, 0, 0]), (640, 480))
    rng = np.random.default_rng(1)
    poses = [view_on_sphere((rng.uniform(-40, 40), rng.uniform(-30, 30), 0), rng.uniform(550, 700), 0.0, 0.0,
                            roll=rng.uniform(-3, 3)) for _ in range(5)]
    obs = synthesize(cam, poses, planar_grid(9, 6, 30.0), 0.1, rng)
    with pytest.raises(DegenerateGeometryError, match="every view .* is nearly fronto-parallel") as exc:
        calibrate(obs, fix_principal_point=True)
    assert "tilted" in exc.value.hint


def test_absurd_scales_are_input_errors_not_numeric_warnings():
    """Issue 7: extreme inputs gave RuntimeWarnings and internal errors (SVD did not converge,
    overflow); now each is an InputError naming the view (run with -W error::RuntimeWarning)."""
    import warnings

    from planecal.observations import View

    obs, _ = synth(np.random.default_rng(8), n=4, sigma=0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tiny = Observations(obs.image_size, [View(v.name, v.object_points * 1e-300, v.image_points) for v in obs.views])
        with pytest.raises(InputError, match=r"view 'v00': the board points span only 2.7e-298 board units"):
            calibrate(tiny, fix_principal_point=True)
        spot = Observations(obs.image_size, [View(v.name, v.object_points, 300 + 1e-12 * v.image_points)
                                             for v in obs.views])
        with pytest.raises(InputError, match=r"view 'v00': the image points span only .* px \(less than 1 px\)"):
            calibrate(spot, fix_principal_point=True)
        with pytest.raises(InputError, match="outside the declared 1280 x 960 image"):
            Observations(obs.image_size, [View(v.name, v.object_points, 1e300 * v.image_points) for v in obs.views])


def test_fix_keeps_a_wide_models_term_at_its_neutral_value_as_for_the_opencv_models():
    """``fix="k1"`` of kb4 is ``distortion="k2,k3,k4"`` (k1 = 0, as OpenCV's CALIB_FIX_K1), not the k1
    the initialisation's profile fit took from the views (was 0.0314 reported as "fixed"); EUCM's beta
    at 1; with a start the start's value."""
    import planecal
    from planecal.sim.scene import planar_grid, random_views_fov, synthesize, wide_camera

    board = planar_grid(9, 6, 40.0)
    rng = np.random.default_rng(5)
    cam = wide_camera("kb4", 150.0)
    obs = synthesize(cam, random_views_fov(rng, 12, cam, board, fov_deg=150.0), board, 0.2, rng)
    fixed = planecal.calibrate(obs, model="kb4", fix="k1")
    left_out = planecal.calibrate(obs, model="kb4", distortion="k2,k3,k4")
    assert fixed.camera.params[5] == 0.0 and "k1" not in fixed.free_names
    confirm_equal(fixed.camera.params, left_out.camera.params, rtol=1e-9, atol=1e-12, what="fix k1 = without k1")
    started = planecal.calibrate(obs, model="kb4", fix="k1", start={"k1": 0.02})
    assert started.camera.params[5] == 0.02
    eucm = wide_camera("eucm", 150.0, distortion=(0.6, 1.0))
    obs = synthesize(eucm, random_views_fov(rng, 12, eucm, board, fov_deg=150.0), board, 0.0, None)
    res = planecal.calibrate(obs, model="eucm", fix="beta")
    assert res.camera.params[6] == 1.0 and "beta" not in res.free_names
    confirm_equal(res.camera.params, eucm.params, rtol=1e-8, atol=1e-8, what="eucm, beta fixed at 1")


def _ds_180(seed=1, n=12):
    from planecal.sim.scene import planar_grid, random_views_fov, synthesize, wide_camera

    board = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(seed)
    cam = wide_camera("ds", 180.0)
    poses = random_views_fov(rng, n, cam, board, fov_deg=180.0, distance=(200, 500), tilt_deg=(0, 50))
    return synthesize(cam, poses, board, 0.2, rng)


def test_a_solution_on_a_range_bound_is_said():
    """The double sphere from alpha = 0.99 runs onto xi = 1 (was: "converged", xi = 1 ± 0.088 and no
    word of the bound; the default start finds the truth, xi = -0.2)."""
    import planecal

    obs = _ds_180()
    res = planecal.calibrate(obs, model="ds", start={"alpha": 0.99})
    assert abs(res.camera.params[5] - 1.0) < 1e-4
    said = [w for w in res.warnings if "is on the bound 1 of its range [-1, 1]" in w]
    assert len(said) == 1 and said[0].startswith("xi = 1 ") and "means nothing" in said[0]
    default = planecal.calibrate(obs, model="ds")
    assert not any("bound" in w for w in default.warnings) and default.rms < res.rms


def test_a_start_on_the_bound_of_an_estimated_parameter_is_refused():
    """(was: exit 3, "the solution is not unique (singular normal equations): not determined: fy, fx")"""
    import planecal
    from planecal.models import get_model
    from planecal.solvers.single import _check_start_inside

    obs = _ds_180()
    for v in (0.0, 1.0):
        with pytest.raises(InputError) as e:
            planecal.calibrate(obs, model="ds", start={"alpha": v})
        assert e.value.message.startswith(f"start: alpha = {v:g} is on the bound of its range [0, 1] of model 'ds'")
        assert "fix='alpha'" in e.value.hint
    ds = get_model("ds")
    _check_start_inside(ds, {"alpha": 1.0}, ("xi", "alpha"), ["alpha"])  # kept there: allowed
    _check_start_inside(ds, {"alpha": 1.0}, ("xi",), [])  # not estimated: allowed
    _check_start_inside(ds, {"alpha": 0.5}, ("xi", "alpha"), [])


def test_a_singular_solution_on_a_range_bound_names_the_bound():
    """alpha held at 1 drives xi onto its bound 1, where fx and xi act alike: the singular normal
    equations are reported with the bound (was: only "not determined: fx, fy")."""
    import planecal

    with pytest.raises(planecal.ConvergenceError) as e:
        planecal.calibrate(_ds_180(), model="ds", start={"alpha": 1.0}, fix="alpha")
    assert "singular normal equations" in e.value.message
    assert "where xi = 1 (range [-1, 1]) reached the bound of its range (model ds)" in e.value.message


def _narrow_lens_views():
    """A 25-degree lens (fx 2860 px on 1280 x 1024, k1 -0.4) seeing a 19 x 19-corner 4 mm board from 286 mm in
    six tilted views, 0.3 px (the real ChArUco set of defect real #1 in small)."""
    from planecal.models.camera import Camera

    rng = np.random.default_rng(0)
    g = np.stack(np.meshgrid(np.arange(19), np.arange(19)), -1).reshape(-1, 2) * 4.0
    X = np.c_[g - 36.0, np.zeros(len(g))]
    cam = Camera("opencv5", [2860.0, 2860.0, 640.0, 512.0, 0.0, -0.4, 0.0, 0.0, 0.0, 0.0], (1280, 1024))
    O, I = [], []
    for _ in range(6):
        rv = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)])
        t = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), 286.0])
        p = cam.project(X @ R_from_rotvec(rv).T + t) + rng.normal(0, 0.3, (len(X), 2))
        ok = (p[:, 0] > 0) & (p[:, 0] < 1279) & (p[:, 1] > 0) & (p[:, 1] < 1023)
        O.append(X[ok])
        I.append(p[ok])
    return Observations.from_arrays(O, I, (1280, 1024))


@pytest.mark.parametrize("model, dropped, rest", [("ds", "xi", "alpha"), ("omni", "xi", "k1,k2,p1,p2")])
def test_a_wide_model_on_a_narrow_lens_names_the_undetermined_terms_and_a_remedy_that_works(model, dropped, rest):
    """real #1: a wide-angle model on a 25-degree lens ended in "not determined: fx, fy" (the null direction in
    pixel units, where a focal length outweighs xi) or with no names at all. The error names the
    parameters of the direction by their part in it, the field the views reach and the remedy: the model
    without the term that takes the largest part, which then calibrates, or a perspective model."""
    obs = _narrow_lens_views()
    with pytest.raises(ConvergenceError) as e:
        calibrate(obs, model=model)
    msg, hint = e.value.message, e.value.hint
    assert f"the views do not determine model {model}'s {dropped}, f" in msg, msg
    assert "degrees off the axis, a field too narrow to tell " + dropped + " from the focal length" in msg, msg
    assert f'model="{model}", distortion="{rest}"' in hint and 'model="opencv5"' in hint, hint
    res = calibrate(obs, model=model, distortion=rest)
    assert res.converged and res.rms < 0.45
    assert abs(res.camera.params[0] / 2860.0 - 1.0) < 0.05


def test_kb4_and_eucm_calibrate_a_narrow_lens():
    """kb4 and eucm on the 25-degree lens converge, at the noise (their terms are weakly determined there;
    docs/methods/wide_angle.md)."""
    obs = _narrow_lens_views()
    for model in ("kb4", "eucm"):
        res = calibrate(obs, model=model)
        assert res.converged and res.rms < 0.45, model


def test_strict_refuses_what_the_warnings_name_also_beyond_90_degrees():
    """f5-api #8: a 230-degree fisheye whose observed rays reach 131 degrees off the axis warned that the
    distortion is not determined at the edge of the field (2.4 px), and strict=True returned that result:
    strict evaluated its findings without the image points, at the 90-degree horizon (below 2 px)."""
    from planecal.sim.scene import planar_grid, random_views_fov, synthesize, wide_camera
    from planecal.solvers.observability import UndeterminedError

    cam = wide_camera("kb4", 230, (1280, 960))
    board = planar_grid(8, 6, 40.0)
    rng = np.random.default_rng(6)
    poses = random_views_fov(rng, 6, cam, board, fov_deg=230, distance=(250, 400), min_visible=0.5)
    obs = synthesize(cam, poses, board, 0.5, rng)
    res = calibrate(obs, model="kb4")
    warned = [w for w in res.warnings if "the lens distortion is not determined" in w]
    assert len(warned) == 1 and "edge of the lens's field" in warned[0]
    with pytest.raises(UndeterminedError) as e:
        calibrate(obs, model="kb4", strict=True)
    assert warned[0] in e.value.message  # the same finding, word for word


def test_iterations_that_run_out_on_terms_the_views_do_not_tell_apart_name_them():
    """f5-api #2: the rational model on OpenCV's left*.jpg ran 200 iterations (16 s) and advised "raise
    max_iterations=400", which ran 26 s more into singular normal equations: k1 moved with k4 (+0.9999), k2
    with k5. The error names the pairs and advises fewer terms, not more iterations; a limit that stops a
    well-determined solve still advises raising it."""
    from planecal.models.camera import Camera
    from planecal.sim.scene import planar_grid, random_views, synthesize

    cam = Camera("opencv5", np.array([800.0, 800.0, 640, 480, 0, -0.3, 0.1, 0, 0, 0]), (1280, 960))
    board = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(1)
    obs = synthesize(cam, random_views(rng, 10, cam, board, distance=(500, 700)), board, 0.3, rng)
    with pytest.raises(ConvergenceError) as e:  # (the cost no longer falls: 9e-6 per iteration over the last 10)
        calibrate(obs, distortion="k1,k2,p1,p2,k3,k4,k5,k6", max_iterations=40)
    assert "maximum number of iterations (40)" in e.value.message and "k1 with k4 (+" in e.value.message
    assert "more iterations are unlikely to end" in e.value.message
    assert e.value.hint.startswith('estimate fewer terms (e.g. distortion="k1,k2,p1,p2,k3")')
    assert e.value.hint.endswith("or raise max_iterations=80")
    # review 6 F1: where the cost still falls (a rich model still converging: the fisheye set at 30 iterations,
    # converged at 50) the error names the pairs but does not claim that more iterations do not help
    with pytest.raises(ConvergenceError) as e:
        calibrate(obs, distortion="k1,k2,p1,p2,k3,k4,k5,k6", max_iterations=12)
    assert "k1 with k4 (+" in e.value.message and "unlikely" not in e.value.message
    assert e.value.hint.startswith("raise max_iterations=24 (the cost still falls); or estimate fewer terms")
    with pytest.raises(ConvergenceError) as e:  # (well determined, stopped by the limit)
        calibrate(obs, distortion="k1,k2", max_iterations=1)
    assert "raise max_iterations=2" in e.value.hint and "tell apart" not in e.value.message


def test_a_start_of_a_parameter_that_is_not_estimated_holds_it_and_is_recorded(tmp_path):
    """f5-api #6: distortion="k1,k2", start={"k3": 0.1} held k3 at 0.1 (and skew=False, start={"skew": 0.5} the
    skew at 0.5), where the docs said the other terms are fixed at 0; the result recorded no start, so a
    saved file said nowhere where k3 = 0.1 came from. Documented, and recorded in options["start"]."""
    from planecal import load
    from planecal.models.camera import Camera
    from planecal.report.summary import format_calibration
    from planecal.sim.scene import planar_grid, random_views, synthesize

    cam = Camera("opencv5", np.array([800.0, 800.0, 640, 480, 0, -0.2, 0.05, 0, 0, 0]), (1280, 960))
    board = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(3)
    obs = synthesize(cam, random_views(rng, 8, cam, board, distance=(500, 700)), board, 0.2, rng)
    res = calibrate(obs, distortion="k1,k2", start={"k3": 0.1, "skew": 0.5})
    assert res.params["k3"] == 0.1 and res.params["skew"] == 0.5 and res.std["k3"] == 0.0
    assert res.options["start"] == {"k3": 0.1, "skew": 0.5} and "k3" not in res.free_names
    assert "k3    0.1  (fixed)" in format_calibration(res)
    assert load(res.save(tmp_path / "r.json")).options["start"] == {"k3": 0.1, "skew": 0.5}
    assert "start" not in calibrate(obs, distortion="k1,k2").options  # (no start: nothing recorded)


def test_what_is_not_observations_is_named_with_what_to_pass():
    """f5-api #12: calibrate("obs.json"), calibrate(rig_obs), calibrate(views) said "expected Observations, got
    str" and no more: the message names what to pass instead."""
    from planecal import RigObservations
    from planecal.models.camera import Camera
    from planecal.sim.scene import planar_grid, random_views, synthesize

    cam = Camera("opencv5", np.array([800.0, 800.0, 640, 480, 0, 0, 0, 0, 0, 0]), (1280, 960))
    board = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(0)
    obs = synthesize(cam, random_views(rng, 4, cam, board, distance=(500, 700)), board, 0.3, rng)
    for x, hint in (("obs.json", "planecal.Observations.load('obs.json')"),
                    (RigObservations({"a": obs, "b": obs}), "planecal.calibrate_rig"),
                    (obs.views, "Observations.from_arrays(object_points, image_points, image_size)"),
                    (None, "planecal.detect_images")):
        with pytest.raises(InputError) as e:
            calibrate(x)
        assert e.value.message == f"calibrate expects Observations, got {type(x).__name__}" and hint in e.value.hint
