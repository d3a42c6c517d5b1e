"""Explicit radial correction by projective invariants (docs/methods/radial_invariants.md, Wei & Ma 1994 §IV):
the cross ratio vanishes at the true centre, the solver converges to it from the frame centre,
k1' and k are recovered, analytic Jacobians, the C'M-matrix, the correction file, bad input,
and the OpenCV left*.jpg chessboard images against the single-camera bundle."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from test_mmatrix import weima_scene

from planecal import FileFormatError, InputError, OutputExistsError, calibrate
from planecal.geometry import rotation_angle
from planecal.observations import Observations, View
from planecal.solvers.radial_invariants import (
    RadialCorrection,
    _alpha_beta_residuals,
    _joint_fun,
    cm_matrix,
    collinearity_residuals,
    cross_ratio_residuals,
    estimate_distortion_centre,
    estimate_radial_correction,
    grid_lines,
    line_bending,
    quadruples,
    triplets,
)
from planecal.solvers.radial_invariants.centre import residual_point_gradient
from planecal.solvers.radial_invariants.coefficients import collinearity_point_gradient

from conftest import DATA, confirm_equal

# a distortion centre away from the principal point (261.3, 238.8): the method must not care
CENTRE = np.array([258.0, 236.0])
K_SCALE = 1.536
K1P = 1.33e-7
PLANES = (500, 560, 620, 680, 710)


@pytest.fixture(scope="module")
def scene():
    return weima_scene(PLANES, k1p=K1P, centre=CENTRE, k=K_SCALE)


def test_grid_lines_rows_and_columns(scene):
    obs, _ = scene
    lines = grid_lines(obs, min_points=3)
    v = obs.views[0]
    n_rows = len(np.unique(v.object_points[:, 1]))
    n_cols = len(np.unique(v.object_points[:, 0]))
    mine = [ln for ln in lines if ln.view == v.name]
    assert len(mine) <= n_rows + n_cols and len(mine) > 0.8 * (n_rows + n_cols)
    for ln in mine:
        P = v.object_points[ln.index]
        same = 1 if ln.kind == "row" else 0
        assert np.ptp(P[:, same]) == 0 and np.all(np.diff(ln.t) > 0)


def test_cross_ratio_vanishes_at_the_true_centre_only(scene):
    obs, _ = scene
    P, c, _ = quadruples(grid_lines(obs), "spread")
    assert len(c) > 100
    for residual in ("paper", "conic"):
        r_true = cross_ratio_residuals(P, c, CENTRE, residual=residual)
        r_off = cross_ratio_residuals(P, c, CENTRE + [6.0, -4.0], residual=residual)
        scale = np.abs(r_off).max()
        confirm_equal(r_true, np.zeros_like(r_true), atol=1e-10 * scale, what=f"{residual} residual at the centre")
        assert np.sqrt(np.mean(r_off**2)) > 1e-3 * scale


def test_centre_solver_converges_from_the_frame_centre(scene):
    obs, _ = scene
    P, c, _ = quadruples(grid_lines(obs), "spread")
    for residual in ("sampson", "paper"):
        fit = estimate_distortion_centre(P, c, [255.5, 255.5], residual=residual)
        confirm_equal(fit.centre, CENTRE, rtol=1e-9, what=f"{residual} centre")
        assert fit.determined and fit.std.max() < 1e-6 and fit.condition < 1e3


def test_k1_and_k_are_recovered_both_parametrisations(scene):
    obs, _ = scene
    for kw in ({}, {"parametrisation": "alpha-beta"}, {"centre_residual": "paper"}, {"refine": True},
               {"quadruple_mode": "strided", "triplet_mode": "middle"}):
        rc = estimate_radial_correction(obs, **kw)
        confirm_equal(rc.centre, CENTRE, rtol=1e-9, what=f"centre {kw}")
        confirm_equal(rc.k1p, K1P, rtol=1e-9, what=f"k1' {kw}")
        confirm_equal(rc.k, K_SCALE, rtol=1e-9, what=f"k {kw}")
        d = rc.diagnostics
        assert d.centre_determined and d.distortion_detected and d.k_determined
        assert d.collinearity_rms_before > 0.3 and d.collinearity_rms_after < 1e-9
        assert d.refined == bool(kw.get("refine"))


def test_special_first_step_eq_47(scene):
    # at k1' = 0 the derivative of the collinearity residual w.r.t. k vanishes identically
    obs, _ = scene
    T, _ = triplets(grid_lines(obs))
    _, J = collinearity_residuals(T, CENTRE, 0.0, 1.0, jacobian=True)
    assert np.all(J[:, 3] == 0.0) and np.abs(J[:, 2]).max() > 0


def test_analytic_jacobians_against_central_differences(scene):
    obs, _ = scene
    lines = grid_lines(obs)
    P, c, _ = quadruples(lines, "spread")
    T, _ = triplets(lines)
    o = CENTRE + [3.0, -2.0]
    w = 1.0 / np.linspace(1, 2, len(c))
    for residual, kw in (("paper", {}), ("conic", {"weights": w})):
        _, J = cross_ratio_residuals(P, c, o, residual=residual, jacobian=True, **kw)
        for k in range(2):
            d = np.zeros(2)
            d[k] = 1e-4
            num = (cross_ratio_residuals(P, c, o + d, residual=residual, **kw)
                   - cross_ratio_residuals(P, c, o - d, residual=residual, **kw)) / 2e-4
            confirm_equal(J[:, k], num, atol=1e-7 * np.abs(num).max(), what=f"{residual} d/dcentre{k}")
    x = np.r_[o, 1.2e-7, 1.4]
    _, J = collinearity_residuals(T, x[:2], x[2], x[3], jacobian=True)
    steps = (1e-4, 1e-4, 1e-13, 1e-6)
    for k in range(4):
        d = np.zeros(4)
        d[k] = steps[k]
        num = (collinearity_residuals(T, (x + d)[:2], (x + d)[2], (x + d)[3])
               - collinearity_residuals(T, (x - d)[:2], (x - d)[2], (x - d)[3])) / (2 * steps[k])
        confirm_equal(J[:, k], num, atol=1e-6 * np.abs(num).max(), what=f"collinearity d/dx{k}")
    # the alpha-beta parametrisation and the joint (centre, k1', k) refinement
    ab = np.array([1.2e-7 * 1.4**2, 1.2e-7])
    _, J = _alpha_beta_residuals(T, o, ab, True)
    for k in range(2):
        d = np.zeros(2)
        d[k] = 1e-13
        num = (_alpha_beta_residuals(T, o, ab + d, False) - _alpha_beta_residuals(T, o, ab - d, False)) / 2e-13
        confirm_equal(J[:, k], num, atol=1e-6 * np.abs(num).max(), what=f"alpha-beta d/dx{k}")
    fun = _joint_fun(P, c, w, T)
    _, J = fun(x, True)
    for k in range(4):
        d = np.zeros(4)
        d[k] = steps[k]
        num = (fun(x + d, False) - fun(x - d, False)) / (2 * steps[k])
        confirm_equal(J[:, k], num, atol=1e-6 * np.abs(num).max(), what=f"joint d/dx{k}")


def test_correction_straightens_lines_and_file_round_trip(scene, tmp_path):
    obs, tr = scene
    rc = estimate_radial_correction(obs)
    for ln in grid_lines(obs):
        q = rc.correct(ln.image_points)
        _, s, _ = np.linalg.svd(q - q.mean(0))
        assert s[-1] < 1e-8
    m = obs.views[0].image_points
    back, ok = rc.distort(rc.correct(m))
    assert ok.all()
    confirm_equal(back, m, atol=1e-9, what="distort(correct(m))")
    path = rc.save(tmp_path / "corr.json")
    with pytest.raises(OutputExistsError):
        rc.save(path)
    rc.save(path, force=True)
    rc2 = RadialCorrection.load(path)
    confirm_equal(rc2.centre, rc.centre, atol=0, what="centre round trip")
    assert rc2.k1p == rc.k1p and rc2.k == rc.k and rc2.image_size == (512, 512)
    assert rc2.diagnostics.line_rms_after == pytest.approx(rc.diagnostics.line_rms_after)
    d = rc.to_dict()
    with pytest.raises(FileFormatError, match="format"):
        RadialCorrection.from_dict({**d, "format": "planecal-camera"})
    with pytest.raises(FileFormatError, match="version"):
        RadialCorrection.from_dict({**d, "version": 7})
    bad = {k: v for k, v in d.items() if k != "centre"} | {"center": [1, 2]}
    with pytest.raises(FileFormatError, match="'center' is called 'centre'"):
        RadialCorrection.from_dict(bad)


def test_cm_matrix_is_exact_with_the_true_correction():
    obs, tr = weima_scene((360, 710), k1p=K1P, centre=CENTRE, k=K_SCALE)
    rc = estimate_radial_correction(obs)
    cm = cm_matrix(obs, rc)
    res = cm.result
    confirm_equal(res.camera.params[:4], tr["params"][:4], rtol=1e-9, what="C'M intrinsics")
    assert rotation_angle(res.cam_from_world.R, tr["pose"].R) < 1e-11
    confirm_equal(res.cam_from_world.t, tr["pose"].t, atol=1e-7, what="C'M T")
    assert res.rms < 1e-7 and res.method == "cm-matrix"
    assert res.options["radial_correction"]["k1p"] == rc.k1p
    # the line-of-sight interface: rays through the measured pixels meet the world points
    cam = cm.posed_camera()
    v = obs.views[1]
    o, d, ok = cam.rays(v.image_points)
    assert ok.all()
    X = v.world_points
    dist = np.linalg.norm(np.cross(X - o, d), axis=1)
    confirm_equal(dist, np.zeros_like(dist), atol=1e-6, what="ray to point distance (mm)")
    confirm_equal(cam.project_world(X), v.image_points, atol=1e-7, what="project_world")


def test_noisy_estimate_is_within_its_implied_std(rng):
    obs, _ = weima_scene(PLANES, k1p=K1P, centre=CENTRE, k=K_SCALE, noise=0.05, rng=rng)
    rc = estimate_radial_correction(obs)
    d = rc.diagnostics
    assert np.all(np.abs(rc.centre - CENTRE) < 4 * np.array(d.centre_std) + 0.5)
    assert abs(rc.k1p - K1P) < 4 * d.k_std[0] and abs(rc.k - K_SCALE) < 4 * d.k_std[1]
    assert d.collinearity_rms_after == pytest.approx(0.05 * np.sqrt(2 / 3), rel=0.3)  # noise only


# ------------------------------------------------------------------------------------ bad input
def test_no_distortion_centre_is_reported_undetermined(rng):
    for noise in (0.0, 0.05):
        obs, _ = weima_scene(PLANES, k1p=0.0, noise=noise, rng=rng)
        rc = estimate_radial_correction(obs)
        d = rc.diagnostics
        assert not d.centre_determined and not d.distortion_detected and not d.k_determined
        confirm_equal(rc.centre, [255.5, 255.5], atol=0, what="centre left at the frame centre")
        assert np.isinf(d.centre_std).all() and any("undetermined" in m for m in d.messages)
        m = obs.views[0].image_points
        assert np.abs(rc.displacement(m)).max() < 0.05  # the correction is (near) the identity
        assert RadialCorrection.from_dict(rc.to_dict()).diagnostics.centre_std == [np.inf, np.inf]


def test_no_measurable_distortion_is_said_only_of_straight_lines(scene, rng):
    """Issue 7: an undetermined centre was always explained as "the lines are straight to the
    noise level (no measurable radial distortion)", also for lines that bend 0.74 px. The
    straightness is now tested against the lines' own noise (line_bending)."""
    obs0, _ = weima_scene(PLANES, k1p=0.0, noise=0.05, rng=rng)
    d0 = estimate_radial_correction(obs0).diagnostics
    assert not d0.lines_bent and any("no measurable radial distortion" in m for m in d0.messages)
    confirm_equal(d0.line_noise_rms, 0.05, rtol=0.15, what="noise of the straight lines")
    obs, _ = scene  # distorted: the lines bend
    # a centre declared undetermined (here by an impossible std limit) must not claim "no distortion"
    d = estimate_radial_correction(obs, max_centre_std=1e-9).diagnostics
    assert not d.centre_determined and d.lines_bent and d.line_bend_rms > 0.5
    assert not any("no measurable" in m for m in d.messages)
    assert any("IS measurable" in m and "undetermined" in m for m in d.messages)


def test_line_bending_against_the_noise():
    rng = np.random.default_rng(11)
    t = np.linspace(-100, 100, 15)
    false_alarms = 0
    for _trial in range(200):
        sets = []
        for _ in range(10):
            P = np.c_[t, 0.3 * t + 5] + rng.normal(0, 0.1, (15, 2))
            sets.append(type("S", (), {"image_points": P})())
        false_alarms += line_bending(sets)[2]
    assert false_alarms <= 3  # p = 1e-3 per test: 0.2 expected in 200
    bow = [type("S", (), {"image_points": np.c_[t, 2e-5 * t**2 + rng.normal(0, 0.1, 15)]})() for _ in range(10)]
    bend, noise, bent = line_bending(bow)
    assert bent and 0.07 < noise < 0.13 and bend > noise


def test_a_centre_start_far_outside_the_image_is_refused(scene):
    """Issue 7: correct-radial --centre 1e9,1e9 "found no measurable radial distortion"."""
    obs, _ = scene
    for c0 in ((1e9, 1e9), (-300.0, 200.0), (float("nan"), 0.0)):
        with pytest.raises(InputError, match="centre0 .* lies far outside the 512 x 512 image"):
            estimate_radial_correction(obs, centre0=c0)
    rc = estimate_radial_correction(obs, centre0=(100.0, 400.0))  # inside: accepted, converges
    assert np.all(np.abs(rc.centre - CENTRE) < 1e-6)


def test_too_few_lines_and_collinear_only_data(scene):
    obs, _ = scene
    v = obs.views[0]
    row = v.object_points[:, 1] == v.object_points[0, 1]
    one_line = Observations(obs.image_size, [View("row", v.object_points[row], v.image_points[row])])
    with pytest.raises(InputError, match="at least 2 collinear sets"):
        estimate_radial_correction(one_line)
    three = Observations(obs.image_size, [View("tiny", v.object_points[:2], v.image_points[:2])])
    with pytest.raises(InputError, match="no collinear sets"):
        estimate_radial_correction(three)
    with pytest.raises(InputError, match="not collinear"):
        estimate_radial_correction(obs, lines=[(0, [0, 1, 40]), (0, [0, 2, 3, 4])])


def test_explicit_lines(scene):
    obs, _ = scene
    sets = [ln for ln in grid_lines(obs) if len(ln) >= 5][:40]
    pairs = [(ln.view, ln.index) for ln in sets]
    rc = estimate_radial_correction(obs, lines=pairs)
    confirm_equal(rc.centre, CENTRE, rtol=1e-9, what="centre from explicit lines")
    assert rc.diagnostics.n_lines == 40


def test_cm_matrix_needs_known_non_coplanar_planes(scene):
    obs, _ = scene
    rc = estimate_radial_correction(obs)
    bare = Observations(obs.image_size, [View(v.name, v.object_points, v.image_points) for v in obs.views])
    with pytest.raises(InputError, match="unknown plane transforms"):
        cm_matrix(bare, rc)
    with pytest.raises(InputError, match="non-coplanar"):
        cm_matrix(obs.subset([2]), rc)


# ------------------------------------------------------------------------------------ real images
def _chessboard_dir() -> Path | None:
    for root in (os.environ.get("PLANECAL_DATA"), DATA):
        if root and (Path(root) / "opencv_stereo_chessboard" / "left01.jpg").is_file():
            return Path(root) / "opencv_stereo_chessboard"
    return None


@pytest.fixture(scope="module")
def left_images():
    folder = _chessboard_dir()
    if folder is None:
        pytest.skip("data/opencv_stereo_chessboard not present (set PLANECAL_DATA to its parent folder)")
    cv2 = pytest.importorskip("cv2")
    obj = np.zeros((54, 3))
    obj[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 30.0
    imgs, names = [], []
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    for f in sorted(folder.glob("left*.jpg")):
        im = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCorners(im, (9, 6))
        assert ok, f
        # a 15 x 15 refinement window: among winSize 3..11, 7 and 8 give the smallest bundle RMS
        # and the straightest lines on these images (docs/methods/radial_invariants.md)
        c = cv2.cornerSubPix(im, c, (7, 7), (-1, -1), crit)
        imgs.append(c.reshape(-1, 2).astype(np.float64))
        names.append(f.name)
    obs = Observations.from_arrays(obj, imgs, (640, 480), names=names, units="mm")
    bundles = {d: calibrate(obs, distortion=d) for d in ("k1", "k1,k2")}
    return obs, bundles


def _known(obs, result):
    """The views placed in the bundle's camera frame (the poses used as known plane transforms)."""
    return Observations(obs.image_size, [View(v.name, v.object_points, v.image_points, world_from_board=p)
                                         for v, p in zip(obs.views, result.poses)])


def test_real_images_rows_and_columns_straight(left_images):
    obs, _ = left_images
    rc = estimate_radial_correction(obs)
    d = rc.diagnostics
    assert d.n_lines == 13 * 15 and d.centre_determined and d.k_determined
    kinds = np.array([lab.split(":")[1] for lab in d.line_labels])
    after = np.array(d.line_rms_after)
    rows = float(np.sqrt(np.mean(after[kinds == "row"] ** 2)))
    cols = float(np.sqrt(np.mean(after[kinds == "column"] ** 2)))
    # measured: 0.65 px before, rows 0.093, columns 0.093 after (k1' = 1.21e-6 px^-2, k = 0.984)
    assert d.collinearity_rms_before > 0.5
    assert rows < 0.1 and cols < 0.1
    assert after.max() < 0.3
    assert 0.95 < rc.k < 1.02  # square pixels


def test_real_images_consistent_with_the_bundle(left_images):
    obs, bundles = left_images
    rc = estimate_radial_correction(obs)
    m = np.concatenate([v.image_points for v in obs.views])
    de = rc.displacement(m)
    for name, res in bundles.items():
        cam = res.camera
        rays, ok = cam.unproject(m)
        db = rays[:, :2] * cam.params[:2] + cam.params[2:4] - m
        diff = np.hypot(*(de - db).T)
        mag = np.hypot(*db.T).max()
        # measured (k1,k2): displacement up to 25.6 px, difference rms 0.62 px, max 2.0 px
        assert np.sqrt(np.mean(diff**2)) < 1.0 and diff.max() < 0.12 * mag, name
    # the centre: (343.2, 241.7) +- (1.5, 2.1) px against the bundle's principal point
    # (342.3, 233.3) +- (0.45, 0.49) px: u agrees, v differs by 8.4 px (3.8 combined sigma;
    # on synthetic data from the bundle's own camera the same estimator is unbiased, so this is
    # a property of the real lens/corners: the distortion centre is not the principal point)
    res = bundles["k1,k2"]
    s = np.hypot(np.array(rc.diagnostics.centre_std), [res.std["cx"], res.std["cy"]])
    dc = np.abs(rc.centre - res.camera.params[2:4])
    assert dc[0] < 2 * s[0] and dc[1] < 4 * s[1]


def test_real_images_cm_matrix_rms_close_to_the_bundle(left_images):
    obs, bundles = left_images
    rc = estimate_radial_correction(obs)
    rc_joint = estimate_radial_correction(obs, refine=True)
    ratios = {}
    for name, res in bundles.items():
        ratios[name] = cm_matrix(_known(obs, res), rc).result.rms / res.rms
        ratios[name + " joint"] = cm_matrix(_known(obs, res), rc_joint).result.rms / res.rms
    # measured: k1 1.146 (joint 1.110), k1,k2 1.203 (joint 1.166)
    assert ratios["k1"] < 1.2 and ratios["k1 joint"] < 1.2 and ratios["k1,k2 joint"] < 1.2
    assert ratios["k1,k2"] < 1.25


@pytest.mark.parametrize("refine", [False, True])
def test_std_follows_the_scatter(refine):
    """20 draws of 0.05 px on the replica: the RMS of error/std of (u0~, v0~, k1', k) is 1 within the trial
    count (1/sqrt(40) = 0.16 each). Linearised at the measured points, as if the residuals were independent,
    it was (1.2, 1.0, 2.4, 2.9) for steps A-B and (7.9, 2.1, 2.5, 2.9) after the joint refinement."""
    z = []
    for seed in range(20):
        obs, _ = weima_scene(PLANES, k1p=K1P, centre=CENTRE, k=K_SCALE, noise=0.05, rng=np.random.default_rng(seed))
        rc = estimate_radial_correction(obs, refine=refine)
        d = rc.diagnostics
        std = d.joint_std if refine else [*d.centre_std, *d.k_std]
        z.append((np.r_[rc.centre, rc.k1p, rc.k] - np.r_[CENTRE, K1P, K_SCALE]) / np.array(std))
        assert not any("poorly determined" in m for m in d.messages)
    rms = np.sqrt(np.mean(np.square(z), 0))
    assert np.all((rms > 0.6) & (rms < 1.6)), rms


def test_a_poorly_determined_centre_says_so(rng):
    """Less distortion, more noise: the centre's std (about 9 px in u) exceeds 1 % of the image, where step A's
    estimate stops following its first-order std: a message says so and names the remedies (no message at
    0.05 px and k1' = 1.33e-7: test_std_follows_the_scatter)."""
    obs, _ = weima_scene(PLANES, k1p=4e-8, centre=CENTRE, k=K_SCALE, noise=0.1, rng=rng)
    d = estimate_radial_correction(obs).diagnostics
    assert d.centre_determined and max(d.centre_std) > 0.01 * 512
    msg = [m for m in d.messages if "poorly determined" in m]
    assert len(msg) == 1 and "refine=True" in msg[0] and "border" in msg[0], d.messages


def test_point_gradients_of_the_residuals(scene):
    """residual_point_gradient (both residuals) and collinearity_point_gradient against central differences."""
    obs, _ = scene
    sets = grid_lines(obs, min_points=3)
    P, c, _ = quadruples(sets)
    T, _ = triplets(sets)
    o = CENTRE + [3.0, -2.0]
    h = 1e-5
    for kw in ({"residual": "paper"}, {"residual": "conic", "weights": np.full(len(c), 0.01)}):
        g = residual_point_gradient(P, c, o, **kw)
        for i, j in ((0, 0), (1, 1), (2, 0), (3, 1)):
            Pp, Pm = P.copy(), P.copy()
            Pp[:, i, j] += h
            Pm[:, i, j] -= h
            num = (cross_ratio_residuals(Pp, c, o, **kw) - cross_ratio_residuals(Pm, c, o, **kw)) / (2 * h)
            confirm_equal(g[:, i, j], num, rtol=1e-5, atol=1e-9 * np.abs(num).max(), what=f"d{kw['residual']}/dp")
    g = collinearity_point_gradient(T, o, K1P, K_SCALE)
    for i, j in ((0, 1), (1, 0), (2, 1)):
        Tp, Tm = T.copy(), T.copy()
        Tp[:, i, j] += h
        Tm[:, i, j] -= h
        num = (collinearity_residuals(Tp, o, K1P, K_SCALE) - collinearity_residuals(Tm, o, K1P, K_SCALE)) / (2 * h)
        confirm_equal(g[:, i, j], num, rtol=1e-6, atol=1e-8, what="d collinearity / dp")  # (rounding: 1e-16 px / h)
