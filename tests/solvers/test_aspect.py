"""fix_aspect (solvers/aspect.py, docs/weak_data.md "A fixed aspect ratio"): fy/fx held at the ratio the caller
gives, else 1, for a single camera and every camera of a rig; a ratio the views contradict is named."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import calibrate
from planecal.models.camera import Camera
from planecal.sim.rig_scene import random_rig_scene
from planecal.sim.rig_scene import synthesize as rig_synthesize
from planecal.sim.scene import planar_grid, random_views, synthesize
from planecal.solvers.rig import calibrate_rig

WARNING = "the views contradict the fixed aspect ratio"
BOARD = planar_grid(9, 6, 30.0)


def _views(aspect: float, sigma: float, seed: int):
    rng = np.random.default_rng(seed)
    cam = Camera("opencv5", [800.0, 800.0 * aspect, 330.0, 235.0, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0], (640, 480))
    return synthesize(cam, random_views(rng, 12, cam, BOARD, distance=(500.0, 800.0)), BOARD, sigma,
                      rng if sigma else None)


@pytest.mark.parametrize("sigma", [0.0, 0.1, 0.5])
def test_a_wrong_fixed_aspect_is_named(sigma):
    """A true ratio of 1.0125 held at 1: the fit converged at 0.25 px RMS on exact data, without a word."""
    res = calibrate(_views(1.0125, sigma, 3), fix_aspect=True)
    assert res.camera.params[1] == res.camera.params[0]
    (w,) = [w for w in res.warnings if WARNING in w]
    assert "fy/fx = 1 " in w and "with fy free it is 1.01" in w and "start fx and fy" in w, w


def test_a_right_fixed_aspect_is_not_named():
    """True square pixels: no warning in 30 noisy trials (z is |N(0, 1)| there; the threshold is 5)."""
    for seed in range(10):
        for sigma in (0.1, 0.3, 0.5):
            res = calibrate(_views(1.0, sigma, seed), fix_aspect=True)
            assert not [w for w in res.warnings if WARNING in w], (seed, sigma)


def test_the_ratio_is_the_start_s_when_it_gives_fx_and_fy_else_one():
    obs = _views(1.0125, 0.1, 4)
    both = calibrate(obs, fix_aspect=True, start={"fx": 790.0, "fy": 790.0 * 1.0125})
    assert both.camera.params[1] / both.camera.params[0] == pytest.approx(1.0125, rel=1e-12)
    assert not [w for w in both.warnings if WARNING in w]
    assert abs(both.camera.params[2] - 330.0) < 3 * both.std["cx"]
    # (only fy given: it set the ratio fy / closed-form fx, neither the user's nor 1)
    only_fy = calibrate(obs, fix_aspect=True, start={"fy": 790.0})
    assert only_fy.camera.params[1] == pytest.approx(only_fy.camera.params[0], rel=1e-12)


def test_a_rig_names_the_cameras_whose_fixed_aspect_is_wrong():
    """A rig holds fy = fx under fix_aspect; of three cameras (the first square, the others 1.03 and 0.975),
    the two others are named and the square one is not."""
    rng = np.random.default_rng(2)
    scene = random_rig_scene(3, 10, rng, model="opencv5")
    for cam, aspect in zip(scene.cameras, (1.0, 1.03, 0.975)):
        cam.params[1] = cam.params[0] * aspect
    res = calibrate_rig(rig_synthesize(scene, 0.3, rng), fix_aspect=True)
    for c in res.cameras.values():
        assert c.camera.params[1] == c.camera.params[0]
    named = [w.split("'")[1] for w in res.warnings if WARNING in w]
    assert named == [scene.names[1], scene.names[2]], res.warnings


CENTRE_WARNING = "the views reject the principal point held at"


def _centred_views(dx: float, dy: float, sigma: float, seed: int):
    """The camera of :func:`_views` (square pixels) with its principal point at the image centre + (dx, dy)."""
    rng = np.random.default_rng(seed)
    cam = Camera("opencv5", [800.0, 800.0, 319.5 + dx, 239.5 + dy, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0], (640, 480))
    return synthesize(cam, random_views(rng, 12, cam, BOARD, distance=(500.0, 800.0)), BOARD, sigma,
                      rng if sigma else None)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_wrong_held_principal_point_is_named(seed):
    """A principal point 20, 15 px off the centre held there (fix_principal_point): the free centre, its
    std and the likelihood ratio are named (it was silent, with p2 20 sigma off and sigma0 20 % high)."""
    res = calibrate(_centred_views(20.0, -15.0, 0.3, seed), fix_principal_point=True)
    assert (res.camera.params[2], res.camera.params[3]) == (319.5, 239.5)
    (w,) = [w for w in res.warnings if CENTRE_WARNING in w]
    assert "(319.5, 239.5) px" in w and "with cx, cy free it is (33" in w and "likelihood ratio" in w, w
    cx = float(w.split("free it is (")[1].split(" ")[0])
    assert abs(cx - 339.5) < 5.0, w  # (the free centre's std here is 2-3 px)
    assert "drop fix_principal_point" in w and 'start cx and cy, with fix="cx,cy"' in w


def test_a_right_held_principal_point_is_not_named():
    """The true centre held: no warning in 30 noisy trials (D is chi-square(2); the threshold is its 5-sigma
    tail, so a false alarm in 30 trials has a chance of 2e-5)."""
    for seed in range(10):
        for sigma in (0.1, 0.3, 0.5):
            res = calibrate(_centred_views(0.0, 0.0, sigma, seed), fix_principal_point=True)
            assert not [w for w in res.warnings if CENTRE_WARNING in w], (seed, sigma)


def test_the_centre_check_runs_only_under_fix_principal_point():
    """A free principal point, and one held by fix='cx,cy' at the user's value, are not tested (the default
    path costs nothing)."""
    obs = _centred_views(20.0, -15.0, 0.3, 0)
    assert not [w for w in calibrate(obs).warnings if CENTRE_WARNING in w]
    held = calibrate(obs, start={"cx": 339.5, "cy": 224.5}, fix="cx,cy")
    assert not [w for w in held.warnings if CENTRE_WARNING in w]


def test_a_rig_tests_the_centre_of_each_camera_held_by_fix_principal_point():
    """calibrate_rig(fix_principal_point=...) held the centres without testing them: the camera whose
    centre is 20 px off the image centre is named, the one whose centre is at it is not."""
    from planecal import calibrate_rig
    from planecal.models import Camera
    from planecal.observations import Observations, View
    from planecal.sim.rig_scene import random_rig_scene

    sc = random_rig_scene(2, 12, np.random.default_rng(3), model="opencv5", skew=False)
    W, H = sc.cameras[0].image_size
    p = sc.cameras[1].params.copy()
    p[2:4] = [(W - 1) / 2 + 20.0, (H - 1) / 2 - 15.0]
    q = sc.cameras[0].params.copy()
    q[2:4] = [(W - 1) / 2, (H - 1) / 2]
    cams = [Camera("opencv5", q, (W, H)), Camera("opencv5", p, (W, H))]
    rng = np.random.default_rng(4)
    per = {}
    for c, name in enumerate(sc.names):
        views = []
        for j, f in enumerate(sc.frame_names):
            X = sc.cam_from_ref[c].apply(sc.frames[j].apply(sc.board))
            views.append(View(f, sc.board, cams[c].project(X) + rng.normal(0.0, 0.3, (len(sc.board), 2))))
        per[name] = Observations((W, H), views)
    r = calibrate_rig(per, distortion="k1,k2", fix_principal_point=True)
    named = [w for w in r.warnings if CENTRE_WARNING in w]
    assert len(named) == 1 and named[0].startswith(f"camera {sc.names[1]!r}"), r.warnings
    r = calibrate_rig(per, distortion="k1,k2", fix_principal_point={sc.names[0]: True})
    assert not [w for w in r.warnings if CENTRE_WARNING in w]
