"""Observability findings, strict, outlier rejection and distortion='auto' (issue 10 items 2-3)."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import InputError, calibrate
from planecal.models.camera import Camera
from planecal.sim.scene import planar_grid, random_views, random_views_fov, synthesize
from planecal.sim.weak import weak_dataset
from planecal.solvers.observability import CORNER_PX, UndeterminedError, findings

from conftest import confirm_equal


def _good(rng, n=20, dist=(-0.2, 0.05, 0, 0, 0)):
    cam = Camera("opencv5", np.array([1000.0, 1001.0, 645.0, 478.0, 0, *dist]), (1280, 960))
    B = planar_grid(10, 7, 30.0)
    poses = random_views(rng, n, cam, B, distance=(500, 800), tilt_deg=(20, 45), min_visible=1.0)
    return cam, synthesize(cam, poses, B, 0.3, rng)


def test_a_well_determined_calibration_has_no_finding(rng):
    # boards out to the image corners (partial views): the distortion is determined there. (The
    # views of _good reach only about 0.6 of the corner radius: their fitted k2, k3 fold the
    # distortion back before the corner, where the corner test evaluated NaN and passed silently;
    # at the corner's pinhole ray they leave 486 px of standard deviation.)
    cam = Camera("opencv5", np.array([1000.0, 1001.0, 645.0, 478.0, 0, -0.2, 0.05, 0, 0, 0]), (1280, 960))
    B = planar_grid(10, 7, 30.0)
    poses = random_views_fov(rng, 20, cam, B, fov_deg=80, distance=(500, 800), tilt_deg=(20, 45), min_visible=0.6)
    obs = synthesize(cam, poses, B, 0.3, rng)
    r = calibrate(obs, strict=True)  # strict accepts it
    assert r.warnings == [] and r.options["strict"] is True


def test_each_threshold_names_the_parameter_and_the_views_to_add():
    cam = Camera("opencv5", np.array([900.0, 900.0, 640.0, 360.0, 0, -0.1, 0.02, 0, 0, 0]), (1280, 720))
    base = {"fx": 1.0, "fy": 1.0, "cx": 1.0, "cy": 1.0, "k1": 1e-4, "k2": 1e-4, "p1": 0.0, "p2": 0.0, "k3": 0.0}
    assert findings(cam, base) == []
    f = findings(cam, base | {"fx": 60.0})  # 6.7 % of fx
    assert [x.parameter for x in f] == ["fx"] and "tilted 20-45 degrees" in f[0].message
    f = findings(cam, base | {"cx": 40.0})  # 3.1 % of the width
    assert [x.parameter for x in f] == ["cx"] and "vertical image axis" in f[0].message
    f = findings(cam, base | {"cy": 22.0}, board_fraction=0.12)  # 3.1 % of the height, a small board
    assert "horizontal image axis" in f[0].message and "a larger board (the board spans 12%" in f[0].message
    # k1 +- 0.01 moves the ray through the corner (distorted radius r_d = 0.816) by f * 0.01 * r_u^3,
    # r_u its undistorted radius: r_d = r_u (1 - 0.1 r_u^2 + 0.02 r_u^4)
    f = findings(cam, base | {"k1": 0.01})
    assert [x.parameter for x in f] == ["k1,k2"] and "image corners" in f[0].message
    px = float(f[0].message.split("standard deviation ")[1].split(" px")[0])
    r_d = np.hypot(640.5, 360.5) / 900.0
    r_u = r_d
    for _ in range(50):
        r_u = r_d / (1 - 0.1 * r_u**2 + 0.02 * r_u**4)
    confirm_equal(px, 900.0 * 0.01 * r_u**3, atol=0.05, what="sigma of the corner pixel from k1")
    assert findings(cam, base | {"k1": 0.5 * CORNER_PX / (900 * r_u**3)}) == []
    # a correlation near 1 (not fx with fy)
    names = ["fx", "fy", "cx", "k1"]
    C = np.diag([1.0, 1.0, 1.0, 1e-8])
    C[0, 1] = C[1, 0] = 0.9999
    assert findings(cam, base, C, names) == []
    C[0, 2] = C[2, 0] = 0.999
    f = findings(cam, base, C, names)
    assert [x.parameter for x in f] == ["fx,cx"] and "+0.9990" in f[0].message


def test_weak_data_is_flagged_and_strict_refuses_it():
    obs = weak_dataset(0).observations
    r = calibrate(obs)
    assert any("image corners" in w for w in r.warnings) and any(w.startswith("cy ") for w in r.warnings)
    with pytest.raises(UndeterminedError) as e:
        calibrate(obs, strict=True)
    assert e.value.exit_code == 3 and "cy" in e.value.message and "k1" in e.value.message


def test_reject_outliers_removes_the_gross_errors_only(rng):
    cam, obs = _good(rng, n=12)
    clean = calibrate(obs)
    bad = [(2, 5, (12.0, -7.0)), (6, 30, (0.0, 9.0)), (6, 31, (-6.0, 0.0))]
    for v, k, d in bad:
        obs.views[v].image_points[k] += d
    kept = calibrate(obs)
    r = calibrate(obs, reject_outliers=4.0)
    got = {(n, i) for n, i, _, _ in r.removed_points}
    assert got == {(obs.views[v].name, int(obs.views[v].ids[k])) for v, k, _ in bad}
    assert r.options["reject_outliers"]["converged"] and r.options["reject_outliers"]["rounds"] >= 2
    assert r.observations.n_points == obs.n_points - 3
    confirm_equal(r.camera.params[:4], clean.camera.params[:4], atol=0.5 * np.array(
        [clean.std[n] for n in ("fx", "fy", "cx", "cy")]), what="intrinsics as without the outliers")
    assert abs(kept.params["fx"] - clean.params["fx"]) > abs(r.params["fx"] - clean.params["fx"])
    # off by default; the report of points above 3 sigma0 stays
    assert kept.removed_points == [] and kept.outliers


@pytest.mark.parametrize("k", [0, -1.0, float("nan"), "4", True])
def test_reject_outliers_needs_a_positive_number(rng, k):
    _, obs = _good(rng, n=5)
    with pytest.raises(InputError, match="reject_outliers must be a"):
        calibrate(obs, reject_outliers=k)


def test_distortion_auto_picks_what_the_data_determine(rng):
    _, obs = _good(rng, n=25, dist=(-0.3, 0.4, 0, 0, 0))
    r = calibrate(obs, distortion="auto")
    sel = r.init["distortion_selection"]
    assert sel["chosen"] == ["k1", "k2"], sel["reason"]  # p1 p2 k3 are 0: within 3 sigma of zero
    assert r.free_names == ["fx", "fy", "cx", "cy", "k1", "k2"]
    assert [c["terms"] for c in sel["candidates"]][0] == []
    _, obs = _good(rng, n=25, dist=(0, 0, 0, 0, 0))
    assert calibrate(obs, distortion="auto").init["distortion_selection"]["chosen"] == []
    with pytest.raises(InputError, match="cannot go together"):
        calibrate(obs, distortion="auto", model="auto")
    with pytest.raises(InputError, match="names k2"):
        calibrate(obs, distortion="auto", fix="k2")


def _three_views_and_an_edge_on_one(seed: int):
    """3 views tilted 20-40 degrees and one of the board seen 89.9 degrees from face-on (its image a
    line 0.25 px thick across), a 730 px webcam: the new user's probe case."""
    from planecal.geometry.pose import Pose
    from planecal.geometry.rotation import Rx

    cam = Camera("opencv5", np.array([730.0, 730.0, 320.0, 240.0, 0, -0.1, 0.05, 0, 0, 0]), (640, 480))
    B = planar_grid(9, 6, 25.0)
    rng = np.random.default_rng(100 + seed)
    poses = random_views(rng, 3, cam, B, distance=(400, 600), tilt_deg=(20, 40), min_visible=1.0)
    return synthesize(cam, poses + [Pose(Rx(np.deg2rad(89.9)), np.array([0.0, 0.0, 500.0]))], B, 0.25, rng)


@pytest.mark.parametrize("seed", range(8))
def test_three_views_and_an_edge_on_one_are_warned_about_in_every_noise_draw(seed):
    """The corner test fired in 4 of these 8 draws: in the others the fitted k2, k3 fold the distortion back
    before the image corner, the corner could not be unprojected and its NaN standard deviation passed."""
    r = calibrate(_three_views_and_an_edge_on_one(seed))
    edge = [w for w in r.warnings if "edge-on" in w]
    assert len(edge) == 1 and edge[0].startswith("view 'img04' shows the board nearly edge-on (its normal ")
    assert 89.0 < float(edge[0].split("its normal ")[1].split("°")[0]) <= 90.0  # (true 89.9, estimated)
    assert "drop the view, or retake it" in edge[0]
    dist = [w for w in r.warnings if "not determined by the views at the image corners" in w]
    assert len(dist) == 1 and "k3 = " in dist[0]
    with pytest.raises(UndeterminedError):
        calibrate(_three_views_and_an_edge_on_one(seed), strict=True)


def test_a_corner_the_fitted_distortion_cannot_reach_is_evaluated_at_its_pinhole_ray():
    # k1 = -0.5: r (1 - 0.5 r^2) reaches at most 0.544, the corner of this image is at 0.816
    cam = Camera("opencv5", np.array([900.0, 900.0, 640.0, 360.0, 0, -0.5, 0.0, 0, 0, 0]), (1280, 720))
    assert not cam.unproject(np.array([[1279.5, 719.5]]))[1].all()
    base = {"fx": 1.0, "fy": 1.0, "cx": 1.0, "cy": 1.0, "k1": 1e-2, "k2": 0.0, "p1": 0.0, "p2": 0.0, "k3": 0.0}
    f = findings(cam, base)
    # at the pinhole ray r = 0.816: d pixel / d k1 = f r^3 = 489 px, times 1e-2
    assert [x.parameter for x in f] == ["k1"] and "maps no ray onto the corner" in f[0].message
    px = float(f[0].message.split("standard deviation ")[1].split(" px")[0])
    r = np.hypot(640.5, 360.5) / 900.0
    confirm_equal(px, 900.0 * r**3 * 1e-2, rtol=1e-3, what="sigma at the pinhole ray")


def test_views_of_ordinary_tilts_are_not_called_edge_on(rng):
    from planecal.solvers.observability import EDGE_ON_DEG, edge_on_views

    cam, obs = _good(rng, n=20)
    r = calibrate(obs)
    assert not [w for w in r.warnings if "edge-on" in w]
    angle, thick = edge_on_views(np.array([p.R for p in r.poses]), np.array([p.t for p in r.poses]), obs.views)
    assert angle.max() < 60.0 < EDGE_ON_DEG and thick.min() > 20.0


def test_a_rig_camera_that_sees_a_frame_edge_on_is_named_and_the_other_is_not():
    """Frame 'edge' turned 89.9 degrees about the board's y axis from camera cam1's line of sight (its
    image a band 0.13 px thick), which camera cam0, beside it, sees 79.9 degrees from face-on: the rig's
    warnings name cam1's view only, with the angle of the estimated poses."""
    import dataclasses

    from planecal.geometry.pose import Pose
    from planecal.geometry.rotation import Ry
    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.solvers.observability import edge_on_views
    from planecal.solvers.rig import calibrate_rig

    scene = random_rig_scene(2, 6, np.random.default_rng(3), skew=False)
    a = np.deg2rad(89.9)  # the board's centre (120, 75) mm on cam1's optical axis
    edge = scene.cam_from_ref[1].inverse() @ Pose(Ry(a), np.array([-120 * np.cos(a), -75.0, 700 + 120 * np.sin(a)]))
    scene = dataclasses.replace(scene, frames=scene.frames + [edge], frame_names=scene.frame_names + ["edge"],
                                visibility=np.hstack([scene.visibility, np.ones((2, 1), bool)]))
    obs = rig_synthesize(scene, 0.1, np.random.default_rng(4))
    true = {}
    for c, name in enumerate(scene.names):
        p = scene.cam_from_ref[c] @ edge
        true[name] = float(edge_on_views(p.R[None], p.t[None], [obs.cameras[name].views[-1]])[0][0])
    assert true["cam1"] > 89.85 and 75.0 < true["cam0"] < 85.0, true
    r = calibrate_rig(obs)
    edge_on = [w for w in r.warnings if "edge-on" in w]
    assert len(edge_on) == 1, edge_on
    assert edge_on[0].startswith("camera 'cam1': view 'edge' shows the board nearly edge-on")
    assert abs(float(edge_on[0].split("its normal ")[1].split("°")[0]) - true["cam1"]) < 0.15


def test_strict_refuses_a_rig_whose_views_leave_a_cameras_parameter_undetermined():
    """A rig's strict check refuses what its warnings name (each camera's findings, with the
    correlations of its covariance): 8 frames determine k1 of these cameras, not k1..k3; a camera
    whose intrinsics are known has nothing to determine."""
    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.solvers.rig import calibrate_rig

    scene = random_rig_scene(3, 8, np.random.default_rng(3), skew=False, model="opencv5")
    obs = rig_synthesize(scene, 0.2, np.random.default_rng(4))
    loose = calibrate_rig(obs, skew=False, distortion="k1,k2")
    named = sorted({w.split("'")[1] for w in loose.warnings if "not determined" in w})
    assert named == ["cam0", "cam1", "cam2"] and "(e.g. distortion cam0=k1)" in loose.warnings[0], loose.warnings
    with pytest.raises(UndeterminedError) as info:
        calibrate_rig(obs, skew=False, distortion="k1,k2", strict=True)
    assert info.value.message.startswith("strict: the views do not determine cam0.k1,k2, cam1.k1,k2, cam2.k1,k2 ("), \
        info.value.message
    assert info.value.exit_code == 3
    with pytest.raises(UndeterminedError) as info:
        calibrate_rig(obs, skew=False, distortion="k1,k2", strict=True, intrinsics={"cam0": scene.cameras[0]})
    assert "cam0." not in info.value.message and "cam1.k1,k2" in info.value.message
    r = calibrate_rig(obs, skew=False, distortion="k1", strict=True)
    assert r.options["strict"] is True and not [w for w in r.warnings if "not determined" in w]
    with pytest.raises(InputError, match=r"strict needs the joint refinement, but refine='none'"):
        calibrate_rig(obs, refine="none", strict=True)


def test_a_small_radial_correction_term_is_evaluated_at_the_corner():
    """The corner Jacobian of a radial_correction k1p of 2e-8 px^-2: a central difference with a 1e-6
    step crossed the fold (k1p - 1e-6 < 0 maps no ray onto the corner), and every Tsai result was told
    its distortion is not determined ("cannot be evaluated")."""
    cam = Camera("radial_correction", [1000.0, 1010.0, 650.0, 500.0, 0.0, 2e-8], (1300, 1000))
    std = {"fx": 0.5, "fy": 0.5, "cx": 0.5, "cy": 0.5, "skew": 0.0, "k1p": 1e-10}
    assert findings(cam, std) == []
    big = findings(cam, std | {"k1p": 1e-7})  # (0.9^3 1e-7 * 820^3 px at the corner: far above CORNER_PX)
    assert len(big) == 1 and "standard deviation" in big[0].message and "cannot be evaluated" not in big[0].message


def test_the_advice_for_fewer_terms_fits_the_model():
    """distortion='auto' chooses among OpenCV's terms: a wide-angle model's finding (e.g. the eucm
    that model='auto' chose) advised it although it cannot go with that model."""
    base = {"fx": 1.0, "fy": 1.0, "cx": 1.0, "cy": 1.0}
    cam = Camera("opencv5", np.array([900.0, 900.0, 640.0, 360.0, 0, -0.1, 0.02, 0, 0, 0]), (1280, 720))
    f = findings(cam, base | {"k1": 0.01, "k2": 1e-4, "p1": 0.0, "p2": 0.0, "k3": 0.0})
    assert f[0].message.endswith("or estimate fewer terms (distortion auto)")
    wide = Camera("eucm", np.array([500.0, 500.0, 640.0, 360.0, 0, 0.6, 1.1]), (1280, 720))
    f = findings(wide, base | {"alpha": 0.05, "beta": 10.0})
    assert [x.parameter for x in f] == ["alpha,beta"]
    assert f[0].message.endswith('or estimate fewer terms (e.g. model="eucm", distortion="alpha")')
    assert "distortion auto" not in f[0].message


@pytest.mark.parametrize("model, terms", [("kb4", ("k1", "k2", "k3", "k4")), ("opencv8", ("k1", "k4", "k6")),
                                          ("opencv12", ("k1", "s1", "s4"))])
def test_the_advice_for_fewer_terms_is_decided_by_the_model_not_the_term_names(model, terms):
    """docs #5: kb4's k1..k4 and opencv12's terms are OpenCV names, so the advice named distortion='auto',
    which those models refuse; it now names the model and the estimated terms but the last (it named the
    model and its last term to fix, which for opencv8 estimated k1..k5 where k1, k4, k6 were asked for)."""
    from planecal.models.base import get_model

    names = get_model(model).param_names
    p = np.zeros(len(names))
    p[:4] = [500.0, 500.0, 640.0, 360.0]
    cam = Camera(model, p, (1280, 720))
    f = findings(cam, {"fx": 1.0, "fy": 1.0, "cx": 1.0, "cy": 1.0} | {t: 10.0 for t in terms})
    assert len(f) == 1 and "distortion auto" not in f[0].message, f
    assert f[0].message.endswith(f'or estimate fewer terms (e.g. model="{model}", distortion="{",".join(terms[:-1])}")')


@pytest.mark.parametrize("model", ["opencv8", "opencv12", "kb4"])
def test_distortion_auto_refuses_every_model_but_opencv5(rng, model):
    """docs #6: model='opencv8' with distortion='auto' calibrated and recorded opencv5 without a word."""
    _, obs = _good(rng, n=12, dist=(-0.3, 0.4, 0, 0, 0))
    with pytest.raises(InputError, match=f"terms k1,k2,p1,p2,k3 of the opencv5 model; model='{model}' cannot go") as e:
        calibrate(obs, distortion="auto", model=model)
    assert "drop model, or give model='opencv5'" in e.value.hint
    assert calibrate(obs, distortion="auto", model="opencv5").camera.model == "opencv5"


def test_a_fisheye_whose_corners_lie_outside_its_field_is_evaluated_at_the_edge_of_the_field():
    """wide #11: a 190-degree kb4 lens in a 1280 x 960 image: the corners are 118.7 degrees off the axis, the
    lens sees 95; the warning advised views "near the image corners", where no view can put a board. The
    distortion is now evaluated at the edge of the field (the observed rays' largest angle, at least 90
    degrees) and the advice says so; a corner within the field (a 150-degree lens) is still the corner."""
    from planecal.solvers.observability import _corner_jacobian, _off_axis_deg

    p = np.array([373.9, 374.7, 642.7, 477.4, 0.0, 0.02, -0.005, 0.001, -0.0001])
    cam = Camera("kb4", p, (1280, 960))
    corner, _ = cam.unproject(np.array([[-0.5, -0.5]]))
    assert _off_axis_deg(corner)[0] > 118
    theta = np.radians(np.linspace(5, 94, 30))  # observed rays up to 94 degrees, every direction
    phi = np.linspace(0, 2 * np.pi, 30)
    T, P = np.meshgrid(theta, phi)
    rays = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    seen = cam.project(rays)
    _, own, edge = _corner_jacobian(cam, ["k1", "k2", "k3", "k4"], seen)
    assert own and edge == pytest.approx(94.0, abs=1e-6)
    assert _corner_jacobian(cam, ["k1"], None)[2] == pytest.approx(90.0)  # (no points: the horizon)
    std = {"fx": 0.1, "fy": 0.1, "cx": 0.1, "cy": 0.1, "k1": 0.05, "k2": 0.05, "k3": 0.05, "k4": 0.05}
    f = findings(cam, std, points=seen)
    msg = [x.message for x in f if x.parameter == "k1,k2,k3,k4"][0]
    assert "at the edge of the lens's field (94 degrees off the axis; the image corners lie beyond it)" in msg
    assert "near the edge of the lens's field" in msg and "image corners and edges" not in msg
    narrow = Camera("kb4", np.array([600.0, 600.0, 640.0, 480.0, 0.0, 0.02, -0.005, 0.001, -0.0001]), (1280, 960))
    assert _corner_jacobian(narrow, ["k1"], narrow.project(rays[:100]))[2] is None
    assert "image corners and edges" in findings(narrow, std, points=seen)[0].message


def test_the_advice_names_only_what_the_method_accepts():
    """sigma #7: --method tsai was advised --model radial_correction, --fix k1p, which it refuses (and its centre
    search needs k1p); --method classic was advised distortion auto, which it refuses. Each method's advice
    is one it accepts: classic its terms but the last, tsai the classic method on the same planes."""
    base = {"fx": 1.0, "fy": 1.0, "cx": 1.0, "cy": 1.0}
    cam = Camera("radial_correction", np.array([900.0, 900.0, 640.0, 360.0, 0, 5e-8]), (1280, 720))
    (f,) = findings(cam, base | {"k1p": 1e-7}, method="tsai")
    assert f.message.endswith('or calibrate by the classic method (method="classic"), which can estimate fewer '
                              "terms or none (Tsai's method always estimates k1p: its centre search relies on it)")
    assert "fix=" not in f.message and "model=" not in f.message
    (f,) = findings(cam, base | {"k1p": 1e-7}, method="classic")
    assert f.message.endswith('or estimate fewer terms (e.g. model="radial_correction", distortion="none")')
    cv = Camera("opencv5", np.array([900.0, 900.0, 640.0, 360.0, 0, -0.1, 0.02, 0, 0, 0]), (1280, 720))
    std = base | {"k1": 0.01, "k2": 1e-4, "p1": 0.0, "p2": 0.0, "k3": 0.0}
    (f,) = findings(cv, std, method="classic")
    assert f.message.endswith('or estimate fewer terms (e.g. model="opencv5", distortion="k1")')
    (f,) = findings(cv, std)
    assert f.message.endswith("or estimate fewer terms (distortion auto)")


def test_parameters_correlated_together_are_one_finding_and_the_tangential_pair_goes_together():
    """f5-api #3: omni on OpenCV's left*.jpg (a narrow lens: xi moves with the focal length) carried 25 warnings,
    20 of them "X and Y are not determined separately", one per pair of fx, fy, xi, k1, k2, p1, p2; now one
    finding per group of parameters linked by such correlations (a lone pair keeps its words). The advice to
    estimate fewer terms dropped p2 alone (distortion="xi,k1,k2,p1"): the tangential pair goes together."""
    cam = Camera("omni", np.array([3500.0, 3500.0, 640, 480, 0, 5.5, 6.4, -111.0, 0.014, -0.003]), (1280, 960))
    names = ["fx", "fy", "cx", "cy", "xi", "k1", "k2", "p1", "p2"]
    L = np.zeros((9, 11))  # the covariance's factors: C = L L^T
    L[[0, 4, 5], 0] = 1.0  # fx, xi, k1 move together
    L[0, 1], L[4, 2], L[5, 3] = 1e-3, 1e-3, 1e-3
    L[[7, 8], 4] = 1.0  # p1 with p2, apart from the others
    L[7, 5], L[8, 6] = 1e-3, -1e-3
    L[1, 7], L[2, 8], L[3, 9], L[6, 10] = 1.0, 1.0, 1.0, 1.0  # fy, cx, cy, k2 on their own
    C = L @ L.T * 1e-6
    std = dict(zip(names, np.sqrt(np.diag(C)))) | {"skew": 0.0}
    found = [f for f in findings(cam, std, C, names) if "separately" in f.message]
    assert [f.parameter for f in found] == ["fx,xi,k1", "p1,p2"], [f.message for f in found]
    assert found[0].message.startswith("fx, xi and k1 are not determined separately (3 of their pairs correlated "
                                       "beyond ±0.995, up to ")
    assert "add views tilted 20-45 degrees" in found[0].message and "image corners" in found[0].message
    assert found[1].message.startswith("p1 and p2 are not determined separately (correlation +")
    big = {n: 10.0 for n in names} | {"skew": 0.0}
    corner = [f for f in findings(cam, big) if f.parameter == "xi,k1,k2,p1,p2"][0]
    assert corner.message.endswith('(e.g. model="omni", distortion="xi,k1,k2")'), corner.message


#: a 33-degree lens whose fitted k1..k3 fold at a distorted radius of ~0.37 focal lengths (tests/io/test_ros.py)
FOLDED = Camera("opencv5", [600.0, 600.0, 320.0, 240.0, 0.0, -0.177, 3.0, 0.0, 0.0, -35.0], (640, 480))


def test_a_fold_inside_the_image_is_named_with_its_cause():
    """f5-realdata F1: OpenCV's fisheye set calibrated as opencv5 (the default model) gave a camera that maps no
    ray onto 15 % of its image, one of its own corners among them, without a word; undistort and the ROS export
    refused it later, blaming views that had reached the fold."""
    from planecal.models.convert import unprojectable
    from planecal.solvers.observability import fold_warning

    assert fold_warning(Camera("opencv5", [600.0, 600.0, 320.0, 240.0, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0],
                               (640, 480))) is None
    assert fold_warning(Camera("kb4", [300.0, 300.0, 320.0, 240.0, 0.0, 0.3, 0.0, 0.0, 0.0], (640, 480))) is None
    share = len(unprojectable(FOLDED, 41)) / 41**2
    assert 0.3 < share < 0.7
    K = FOLDED.K
    near = K[:2, 2] + 0.1 * K[0, 0] * np.array([[1.0, 0.0], [0.0, 1.0], [-0.7, -0.7]])  # well inside the fold
    short = fold_warning(FOLDED, near, "camera 'c': ")
    assert short.startswith("camera 'c': the fitted distortion of the opencv5 camera folds inside the image: it maps "
                            f"no ray onto {share:.0%} of the image")
    assert "the views end short of it" in short and "add views near the image corners" in short
    far = np.vstack([near, K[:2, 2] + [0.35 * K[0, 0], 0.0]])  # a point at the fold (~0.37)
    reach = fold_warning(FOLDED, far)
    assert "the views reach the fold" in reach and "model='kb4', or model='auto'" in reach
    beyond = np.vstack([near, [630.0, 470.0]])  # an image corner: no ray maps there
    assert "and 1 of the calibration points lies beyond it" in fold_warning(FOLDED, beyond)


def test_the_fisheye_set_as_opencv5_warns_of_its_fold_and_kb4_does_not():
    from conftest import opencv_fisheye_observations

    obs = opencv_fisheye_observations()
    o5 = [w for w in calibrate(obs).warnings if "folds inside the image" in w]
    assert len(o5) == 1 and "the views reach the fold" in o5[0] and "model='kb4'" in o5[0]
    assert not [w for w in calibrate(obs, model="kb4").warnings if "folds inside" in w]
