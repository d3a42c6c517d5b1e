"""Tsai's RAC method (docs/methods/baselines.md §B3): Lenz-Tsai centre, 3-D and 2-D RAC exact in the linear
stage, (f, T_z, kappa1) exact after the nonlinear stage; Jacobian of the centre search."""

from __future__ import annotations

import numpy as np
import pytest
from test_mmatrix import weima_scene

from planecal import InputError
from planecal.geometry import Pose, rotation_angle
from planecal.observations import Observations, View
from planecal.solvers.tsai import kappa_stage_residuals, rac_residuals, rac_solve, stage_jacobian, tsai

from conftest import confirm_equal


def _linear_stage_checks(res, tr, work_from_world):
    rac = res.init["rac"]
    p = tr["params"]
    confirm_equal(rac["centre"], p[2:4], atol=1e-8, what="Lenz-Tsai centre (px)")
    # R, T_x, T_y of the RAC stage are in the working frame: compare with the true pose there
    true_work = tr["pose"] @ work_from_world.inverse()
    assert rotation_angle(np.array(rac["R"]), true_work.R) < 1e-12
    confirm_equal([rac["Tx"], rac["Ty"]], true_work.t[:2], rtol=1e-10, what="T_x, T_y")
    return rac, true_work


def test_3d_rac_linear_stage_exact_and_nonlinear_stage_exact():
    obs, tr = weima_scene((360, 710))
    p = tr["params"]
    res = tsai(obs)
    wfw = Pose.from_dict(res.init["rac"]["work_from_world"])
    rac, true_work = _linear_stage_checks(res, tr, wfw)
    confirm_equal(rac["sx"], p[0] / p[1], rtol=1e-12, what="s_x = f_x/f_y")
    # the linear f ignores the distortion (1430.3 against 1428 for the replica's point set)
    assert abs(rac["f_linear"] - p[1]) > 1.0
    confirm_equal(res.camera.params, p, rtol=1e-10, atol=1e-20, what="f, kappa1, centre after the nonlinear stage")
    confirm_equal(res.init["nonlinear"]["Tz"], true_work.t[2], rtol=1e-10, what="T_z")
    assert rotation_angle(res.cam_from_world.R, tr["pose"].R) < 1e-12
    confirm_equal(res.cam_from_world.t, tr["pose"].t, atol=1e-8, what="T (mm)")
    assert res.rms < 1e-9 and res.method == "tsai" and res.camera.model == "radial_correction"
    assert np.all(np.isnan(res.pose_std))


def test_2d_rac_single_plane_with_known_sx():
    obs, tr = weima_scene((560,))
    p = tr["params"]
    res = tsai(obs, sx=p[0] / p[1])
    wfw = Pose.from_dict(res.init["rac"]["work_from_world"])
    _linear_stage_checks(res, tr, wfw)
    confirm_equal(res.camera.params, p, rtol=1e-9, atol=1e-19, what="2-D RAC + nonlinear stage")
    assert rotation_angle(res.cam_from_world.R, tr["pose"].R) < 1e-11
    confirm_equal(res.cam_from_world.t, tr["pose"].t, atol=1e-7, what="T (mm)")


def test_full_optimisation_with_noise_is_within_its_std(rng):
    obs, tr = weima_scene((360, 540, 710), noise=0.05, rng=rng)
    res = tsai(obs, full=True)
    p = tr["params"]
    std = np.array([res.std[n] for n in res.camera.param_names])
    err = res.camera.params - p
    assert np.all(np.abs(err)[[0, 1, 2, 3, 5]] < 5 * std[[0, 1, 2, 3, 5]])
    assert res.sigma0 == pytest.approx(0.05, rel=0.15)
    # the fixed-centre variant is worse than the searched one when the centre is off
    off = tsai(obs, centre=(256.0, 256.0))
    assert off.rms > res.rms


def test_rac_residual_vanishes_at_the_true_centre_and_its_jacobian():
    obs, tr = weima_scene((400, 650))
    X = np.concatenate([v.world_points for v in obs.views])
    uv = np.concatenate([v.image_points for v in obs.views])
    X = X - X[0]  # keep T_y away from 0
    e0 = rac_residuals(tr["params"][2:4], X, uv, mode="3d")
    confirm_equal(e0, 0.0, atol=1e-9, what="RAC residual at the true centre (px)")
    for mode, sx, Xm, uvm in (("3d", None, X, uv), ("2d", tr["params"][0] / tr["params"][1], None, None)):
        if mode == "2d":
            v = obs.views[0]
            Xm = v.object_points - v.object_points[0]
            uvm = v.image_points
        c = np.array([250.0, 245.0])
        e, J = rac_residuals(c, Xm, uvm, mode=mode, sx=sx, jacobian=True)
        assert np.abs(e).max() > 1e-3
        for k in range(2):
            d = np.zeros(2)
            d[k] = 1e-3  # the residual carries lstsq rounding of ~1e-13: do not go smaller
            plus = rac_residuals(c + d, Xm, uvm, mode=mode, sx=sx)
            num = (plus - rac_residuals(c - d, Xm, uvm, mode=mode, sx=sx)) / 2e-3
            confirm_equal(J[:, k], num, atol=1e-7 * np.abs(num).max(), what=f"{mode} RAC d e/d C{k}")


def test_bad_input():
    obs, tr = weima_scene((400, 650))
    bare = Observations(obs.image_size, [View(v.name, v.object_points, v.image_points) for v in obs.views])
    with pytest.raises(InputError, match="unknown plane transforms"):
        tsai(bare)
    with pytest.raises(InputError, match="do not pass sx"):
        tsai(obs, sx=0.65)
    single = obs.subset([0])
    with pytest.raises(InputError, match="needs the scale factor s_x"):
        tsai(single)
    few = Observations(obs.image_size, [View("v", obs.views[0].object_points[:5], obs.views[0].image_points[:5],
                                             world_from_board=obs.views[0].world_from_board)])
    with pytest.raises(InputError, match="at least 9 points"):
        tsai(few, sx=1.0)
    with pytest.raises(InputError, match="unknown centre option"):
        tsai(obs, centre="middle")


def test_kappa_stage_jacobian():
    obs, tr = weima_scene((400, 650))
    X = np.concatenate([v.world_points for v in obs.views])
    uv = np.concatenate([v.image_points for v in obs.views])
    X = X - X[0]
    rac = rac_solve(X, uv, tr["params"][2:4], mode="3d")
    x = np.array([rac.f * 1.01, rac.Tz * 0.98, 0.9e-7])
    _, J = kappa_stage_residuals(x, X, uv, rac, jacobian=True)
    for k, h in enumerate((1e-3, 1e-3, 1e-13)):
        d = np.zeros(3)
        d[k] = h
        num = (kappa_stage_residuals(x + d, X, uv, rac) - kappa_stage_residuals(x - d, X, uv, rac)) / (2 * h)
        confirm_equal(J[:, k], num, atol=1e-6 * np.abs(num).max(), what=f"(f, Tz, kappa1) stage d/dx{k}")


def test_centre_of_a_distortion_free_lens_is_flagged_not_determined():
    """Without distortion the RAC holds at every centre: the search stops anywhere (here 140 px off on exact
    data) and its LM std was a few pixels; the result now says the centre is not determined and how to fix
    it, and full=True finds the exact centre."""
    obs, tr = weima_scene((360, 710), k1p=0.0)
    res = tsai(obs)
    centre = [w for w in res.warnings if "image centre" in w]
    assert len(centre) == 1 and "not determined" in centre[0] and "full=True" in centre[0], res.warnings
    assert "centre=(cx, cy)" in centre[0] and "more distortion" in centre[0]
    assert not any("views tilted about" in w for w in res.warnings)  # (the bundle's advice is not Tsai's remedy)
    full = tsai(obs, full=True)
    confirm_equal(full.camera.params[2:4], tr["params"][2:4], atol=1e-6, what="full=True centre (px)")
    assert not any("image centre" in w for w in full.warnings)


@pytest.mark.parametrize("k1p, warned", [(1.307e-7, 0), (3e-8, None), (0.0, 20)])
def test_centre_std_follows_the_scatter_of_the_centre(k1p, warned):
    """20 noise draws (0.1 px): the reported cx, cy std is the scatter of the centre (the LM's own std, made
    of the noise, stayed near 2 px while the centre scattered by 8-80 px); no draw's error exceeds 4 sigma
    unless its result warns; the Wei-Ma lens (k1' = 1.3e-7) gives no centre warning, a lens without
    distortion one in every draw."""
    err, std, flagged = [], [], 0
    for seed in range(20):
        obs, tr = weima_scene((360, 710), k1p=k1p, noise=0.1, rng=np.random.default_rng(seed))
        res = tsai(obs)
        e = res.camera.params[2:4] - tr["params"][2:4]
        s = np.array([res.std["cx"], res.std["cy"]])
        warn = any("image centre" in w for w in res.warnings)
        flagged += warn
        assert warn or np.all(np.abs(e) < 4 * s), (seed, e, s)
        err.append(e)
        std.append(s)
    if warned is not None:
        assert flagged == warned
    if k1p > 0:  # (rms of the errors against rms of the std: 0.99/1.08, 1.07/1.02 px; 7.7/9.0, 5.6/8.4 px)
        ratio = np.sqrt(np.mean(np.square(err), 0) / np.mean(np.square(std), 0))
        assert np.all((ratio > 0.5) & (ratio < 1.6)), ratio


def test_tsai_options_name_the_stage_of_each_estimated_parameter():
    obs, tr = weima_scene((360, 710))
    res = tsai(obs)
    assert res.free_names == ["fy", "k1p"]  # (the final LM's; its covariance)
    assert res.options["estimated_by"] == {"fx": "RAC s_x times f", "cx": "centre search", "cy": "centre search"}
    given = tsai(obs, centre=tuple(tr["params"][2:4]))
    assert "cx" not in given.options["estimated_by"] and given.std["cx"] == 0.0


@pytest.mark.parametrize("k1p", [1.307e-7, 5e-8])
def test_std_of_every_stage_follows_the_scatter(k1p):
    """30 noise draws (0.1 px): the error/std of fx, fy, cx, cy and k1p has an RMS of 1 (within the
    trial count's 3-4 sigma, 1/sqrt(2*30) = 0.13 each). The final LM's own std, conditional on the centre
    and the RAC stage, gave 2.9 (fx), 2.7 (fy) and 1.7 (k1p) at k1' = 5e-8 (6-9 on a tilted camera)."""
    z = []
    for seed in range(30):
        obs, tr = weima_scene((360, 710), k1p=k1p, noise=0.1, rng=np.random.default_rng(seed))
        res = tsai(obs)
        e = res.camera.params[[0, 1, 2, 3, 5]] - tr["params"][[0, 1, 2, 3, 5]]
        z.append(e / np.array([res.std[n] for n in ("fx", "fy", "cx", "cy", "k1p")]))
    rms = np.sqrt(np.mean(np.square(z), 0))
    assert np.all((rms > 0.5) & (rms < 1.5)), rms


def test_stage_jacobian_is_the_derivative_of_the_whole_method():
    """stage_jacobian (the three stages chained) against central differences of tsai() itself, at the
    fitted model's image points, along random directions of the points."""
    obs, _ = weima_scene((360, 710), noise=0.1, rng=np.random.default_rng(3))
    res = tsai(obs)
    world = [v.world_points for v in obs.views]
    model = [res.camera.project(res.cam_from_world.apply(X)) for X in world]

    def run(d):
        views, k = [], 0
        for v, m in zip(obs.views, model):
            views.append(View(v.name, v.object_points, m + d[k:k + len(m)], world_from_board=v.world_from_board))
            k += len(m)
        return tsai(Observations(obs.image_size, views), max_iterations=500)

    n = sum(len(m) for m in model)
    r0 = run(np.zeros((n, 2)))
    Xk = Pose.from_dict(r0.init["rac"]["work_from_world"]).apply(np.concatenate(world))
    nl = r0.init["nonlinear"]
    D = stage_jacobian(np.array(r0.init["rac"]["centre"]), Xk, np.concatenate(model),
                       np.array([nl["f"], nl["Tz"], nl["kappa1"]]), mode="3d")
    rng = np.random.default_rng(1)
    for _ in range(2):
        d = rng.normal(size=(n, 2))
        t = 1e-4
        num = (run(t * d).camera.params - run(-t * d).camera.params)[[0, 1, 2, 3, 5]] / (2 * t)
        confirm_equal(np.einsum("pnk,nk->p", D, d), num, rtol=1e-4, what="d(fx, fy, cx, cy, k1p)/d(points)")


def test_the_undetermined_distortion_advice_is_one_tsai_accepts():
    """sigma #7: a lens of little distortion (k1p 5e-8, 3.7 px at the corners) on two planes 80 mm apart: the
    undetermined-distortion warning advised model="radial_correction", fix="k1p", which --method tsai
    refuses; it names the classic method, which takes the same planes and then determines k1p."""
    from planecal.geometry.rotation import R_from_rotvec
    from planecal.models.camera import Camera
    from planecal.sim.scene import planar_grid
    from planecal.solvers.classic import classic

    cam = Camera("radial_correction", np.array([1500.0, 1502.0, 652.0, 471.0, 0.0, 5e-8]), (1280, 960))
    board = planar_grid(17, 13, 20.0)
    cfw = Pose(R_from_rotvec(np.radians([28.0, -12.0, 5.0])), np.array([10.0, -20.0, 900.0]))
    rng = np.random.default_rng([9, 0])
    views = []
    for name, z in (("z0", 0.0), ("z80", 80.0)):
        wfb = Pose(np.eye(3), [0.0, 0.0, z])
        uv = cam.project((cfw @ wfb).apply(board))
        views.append(View(name, board, uv + rng.normal(0, 0.2, uv.shape), np.arange(len(board)), world_from_board=wfb))
    obs = Observations((1280, 960), views, units="mm")
    (w,) = [w for w in tsai(obs).warnings if "the lens distortion is not determined" in w]
    assert "fix=" not in w and 'model="' not in w and '(method="classic")' in w, w
    assert not [w for w in classic(obs).warnings if "the lens distortion is not determined" in w]
