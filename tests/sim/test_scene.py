"""Tests of planecal.sim.scene: grids, look-at poses, random views and synthesis."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import InputError
from planecal.geometry.frames import exterior_from_cam_from_world
from planecal.geometry.pose import Pose
from planecal.models.camera import Camera
from planecal.sim.scene import (
    BOARD_UP,
    PAPER_CENTRES,
    PAPER_ROLLS,
    inside_image,
    look_at,
    paper_board,
    paper_camera,
    paper_poses,
    paper_scene,
    planar_grid,
    project_board,
    random_views,
    synthesize,
    table2_camera,
    view_on_sphere,
    visible_fraction,
)

from conftest import confirm_equal


def test_planar_grid_layout():
    g = planar_grid(4, 3, 10.0, centred=False)
    assert g.shape == (12, 3)
    confirm_equal(g[:4, 0], [0, 10, 20, 30], what="X varies fastest")
    confirm_equal(g[::4, 1], [0, 10, 20], what="Y by rows")
    confirm_equal(g[:, 2], 0.0, what="Z = 0")
    c = planar_grid(4, 3, 10.0)
    confirm_equal(c.mean(0), 0.0, atol=1e-12, what="centred")
    confirm_equal(c - c[0], g - g[0], atol=1e-12, what="same shape")
    b = paper_board()
    assert b.shape == (500, 3)
    confirm_equal(np.ptp(b[:, :2], 0), [432.0, 342.0], atol=1e-12, what="25x20 at 18 mm")
    with pytest.raises(InputError):
        planar_grid(1, 5, 1.0)
    with pytest.raises(InputError):
        planar_grid(3, 3, 0.0)


def test_look_at_geometry():
    C = np.array([300.0, -200.0, 1500.0])
    T = np.array([10.0, 20.0, 0.0])
    pose = look_at(C, T, BOARD_UP, roll=0.0)
    confirm_equal(pose.R @ pose.R.T, np.eye(3), atol=1e-14, what="orthonormal")
    confirm_equal(np.linalg.det(pose.R), 1.0, atol=1e-14, what="proper rotation")
    confirm_equal(pose.centre, C, atol=1e-10, what="camera centre")
    Xt = pose.apply(T)
    confirm_equal(Xt[:2], 0.0, atol=1e-10, what="target on the optical axis")
    assert Xt[2] > 0
    # the up direction (+Y) appears upwards in the image: smaller v, same side in u
    up = pose.apply(T + [0.0, 1.0, 0.0]) - Xt
    assert up[1] < 0 and abs(up[0]) < 1e-12
    # roll rotates the image from the u axis towards the v axis by +roll
    roll = 0.7
    pr = look_at(C, T, BOARD_UP, roll=roll)
    X = np.array([[50.0, 30.0, 0.0], [-20.0, 80.0, 0.0]])
    a = pose.apply(X)
    b = pr.apply(X)
    ang = np.arctan2(b[:, 1], b[:, 0]) - np.arctan2(a[:, 1], a[:, 0])
    confirm_equal(np.angle(np.exp(1j * ang)), roll, atol=1e-12, what="roll angle in the image")
    with pytest.raises(InputError):
        look_at([0, 0, 10], [0, 0, 0], up=(0, 0, 1))
    with pytest.raises(InputError):
        look_at([1, 2, 3], [1, 2, 3])


def test_look_at_roll_is_kappa():
    # with up = +Y the photogrammetric kappa (docs/conventions.md §3.4) equals the roll exactly
    for roll in (0.0, 0.3, -1.2, 2.5, -3.0):
        pose = look_at([200.0, -500.0, 1800.0], [0, 0, 0], BOARD_UP, roll=roll)
        confirm_equal(exterior_from_cam_from_world(pose)["kappa"], roll, atol=1e-12, what="kappa")


def test_look_at_default_up_is_minus_y_of_a_cv_world():
    """One convention for every simulator: world frames are CV frames, so the default up is -Y."""
    confirm_equal(look_at([0.0, 0.0, 0.0], [0.0, 0.0, 5.0]).R, np.eye(3), atol=0, what="looking along +Z is R = I")
    pose = look_at([40.0, -10.0, 0.0], [0.0, 0.0, 500.0])
    down = pose.apply([0.0, 0.0, 500.0] + np.array([0.0, 1.0, 0.0])) - pose.apply([0.0, 0.0, 500.0])
    assert down[1] > 0, "world +Y appears downwards (growing v)"
    # the board views pass BOARD_UP: the same formula with the opposite up
    flipped = look_at([40.0, -10.0, 0.0], [0.0, 0.0, 500.0], up=BOARD_UP)
    confirm_equal(flipped.R, np.diag([-1.0, -1.0, 1.0]) @ pose.R, atol=1e-15, what="up = +Y: rolled by 180 deg")


def test_rig_scene_uses_the_same_grid_and_look_at():
    from planecal.sim import rig_scene

    assert rig_scene.look_at is look_at
    confirm_equal(rig_scene.grid_board(4, 3, 10.0), planar_grid(4, 3, 10.0), atol=0, what="deprecated alias")


def test_view_on_sphere_tilt_and_distance():
    pose = view_on_sphere([5.0, -3.0, 0.0], 2000.0, np.radians(25.0), np.radians(130.0), 0.4)
    z_axis = pose.R[2]  # optical axis in board coordinates
    confirm_equal(np.degrees(np.arccos(-z_axis[2])), 25.0, atol=1e-10, what="tilt")
    confirm_equal(np.linalg.norm(pose.centre - [5.0, -3.0, 0.0]), 2000.0, atol=1e-9, what="distance")
    d = pose.centre[:2] - [5.0, -3.0]
    confirm_equal(np.degrees(np.arctan2(d[1], d[0])), 130.0, atol=1e-10, what="azimuth")


def test_paper_poses():
    cam = paper_camera()
    B = paper_board()
    poses = paper_poses()
    assert len(poses) == 5
    kappas = []
    for pose, C in zip(poses, PAPER_CENTRES):
        confirm_equal(pose.centre, C, atol=1e-9, what="centre")
        confirm_equal(pose.apply(np.zeros(3))[:2], 0.0, atol=1e-9, what="looks at the grid origin")
        tilt = np.degrees(np.arccos(-pose.R[2, 2]))
        assert 15.0 < tilt < 25.0
        kappas.append(exterior_from_cam_from_world(pose)["kappa"])
        assert visible_fraction(cam, pose, B) > 0.95
    confirm_equal(kappas, PAPER_ROLLS, atol=1e-12, what="kappa = roll")
    assert sum(abs(k) > np.pi / 2 for k in kappas) == 2
    confirm_equal(cam.params[:5], [4457.0, 4457.0, 650.0, 515.0, 0.0], what="paper camera")
    assert cam.image_size == (1300, 1030)
    sc = paper_scene()
    assert len(sc.poses) == 5 and sc.board.shape == (500, 3)


def test_inside_image_convention():
    uv = np.array([[-0.5, -0.5], [1299.5, 1029.5], [-0.51, 3.0], [3.0, 1029.6], [np.nan, 1.0]])
    assert inside_image(uv, (1300, 1030)).tolist() == [True, True, False, False, False]


@pytest.mark.parametrize("camera", [paper_camera(), table2_camera()], ids=["paper", "table2"])
def test_synthesize_noise_free_is_the_projection(camera):
    B = paper_board()
    poses = paper_poses()
    obs = synthesize(camera, poses, B, 0.0, None)
    assert len(obs) == 5 and obs.image_size == (1300, 1030)
    for v, pose in zip(obs.views, poses):
        Xc = pose.apply(B[v.ids])
        confirm_equal(v.object_points, B[v.ids], what="object points = board")
        confirm_equal(v.image_points, camera.project(Xc), atol=1e-9, what="image points")
        # independent check of the lens model: correcting the measured points gives the pinhole image
        if camera.model == "photogrammetric":
            ideal = camera.lens.correct(camera.params, v.image_points)
            pin = Xc[:, :2] / Xc[:, 2:] * camera.params[[0, 1]] + camera.params[[2, 3]]
            confirm_equal(ideal, pin, atol=1e-8, what="correction of the synthesised points")
        # exactly the points inside the image are kept
        all_uv = project_board(camera, pose, B)
        assert set(v.ids.tolist()) == set(np.flatnonzero(inside_image(all_uv, obs.image_size)).tolist())
    # the distorted camera moves the corner points by several pixels
    if camera.model == "photogrammetric" and camera.params[5] != 0.0:
        d = obs.views[0].image_points - paper_camera().project(poses[0].apply(B[obs.views[0].ids]))
        assert np.abs(d).max() > 2.0


def test_synthesize_noise_statistics():
    rng = np.random.default_rng(7)
    cam = paper_camera()
    B = paper_board()
    poses = paper_poses()
    clean = synthesize(cam, poses, B, 0.0, None)
    noisy = synthesize(cam, poses, B, 0.3, rng)
    e = np.concatenate([n.image_points - c.image_points for n, c in zip(noisy.views, clean.views)])
    n = e.size
    # sample variance of n i.i.d. N(0, 0.09): relative sd sqrt(2/n) ~ 0.01; 5 sd tolerance
    confirm_equal(np.mean(e**2), 0.09, rtol=5 * np.sqrt(2.0 / n), what="noise variance")
    confirm_equal(np.mean(e), 0.0, atol=5 * 0.3 / np.sqrt(n), what="noise mean")
    assert abs(np.corrcoef(e[:, 0], e[:, 1])[0, 1]) < 5 / np.sqrt(len(e))
    # reproducible
    again = synthesize(cam, poses, B, 0.3, np.random.default_rng(7))
    confirm_equal(again.views[3].image_points, noisy.views[3].image_points, what="same seed")


def test_synthesize_drop_outside_and_design():
    cam = paper_camera()
    B = planar_grid(40, 40, 18.0)  # larger than the field of view
    pose = paper_poses()[0]
    kept = synthesize(cam, [pose], B, 0.0, None).views[0]
    # issue 7: observations hold points inside the declared image only (one rule for every path)
    with pytest.raises(InputError, match="view 'img01': image point .* outside the declared 1300 x 1030 image"):
        synthesize(cam, [pose], B, 0.0, None, drop_outside=False)
    assert len(kept) < 1600
    assert inside_image(kept.image_points, cam.image_size).all()
    design = B + 0.25
    v = synthesize(cam, [pose], B, 0.0, None, design=design).views[0]
    confirm_equal(v.object_points, design[v.ids], what="design coordinates written")
    confirm_equal(v.image_points, kept.image_points, what="images of the true board")
    with pytest.raises(InputError):
        synthesize(cam, [pose], B, 0.5, None)
    with pytest.raises(InputError):
        synthesize(cam, [pose], B[:, :2], 0.0, None)


def test_random_views_follow_the_spec():
    cam = paper_camera()
    B = paper_board()
    poses = random_views(np.random.default_rng(3), 40, cam, B)
    tilts = np.array([np.degrees(np.arccos(-p.R[2, 2])) for p in poses])
    assert tilts.min() >= 15.0 and tilts.max() <= 35.0
    dist = np.array([np.linalg.norm(p.centre) for p in poses])
    assert dist.min() >= 1900.0 and dist.max() <= 2100.0
    assert min(visible_fraction(cam, p, B) for p in poses) >= 0.8
    az = np.degrees(np.arctan2([p.centre[1] for p in poses], [p.centre[0] for p in poses]))
    assert np.ptp(az) > 180.0  # azimuths spread over the circle
    again = random_views(np.random.default_rng(3), 40, cam, B)
    confirm_equal(again[-1].R, poses[-1].R, what="reproducible")
    with pytest.raises(InputError):
        random_views(np.random.default_rng(0), 2, cam, planar_grid(60, 60, 30.0), max_attempts=20)


def test_synthesize_any_model():
    cam = Camera("opencv5", [4457.0, 4457.0, 650.0, 515.0, 0.0, -0.1, 0.0, 0.0, 0.0, 0.0], (1300, 1030))
    obs = synthesize(cam, paper_poses()[:2], paper_board(), 0.0, None)
    v = obs.views[1]
    confirm_equal(v.image_points, cam.project(paper_poses()[1].apply(v.object_points)), atol=1e-9,
                  what="opencv5 projection")


def test_synthesize_drops_points_beyond_the_fold_of_the_distortion():
    """sigma #8: with k1 -0.25, k2 0.08, k3 -0.02 the distorted radius r (1 + k1 r^2 + k2 r^4 + k3 r^6)
    has its maximum at r = 1.4056; full-coverage views kept 25 points of rays beyond it, which the
    polynomial maps back into the image (no lens shows them; calibrations on them failed)."""
    from planecal.sim.scene import FOLD_SAMPLES, inside_fold

    cam = Camera("opencv5", np.array([800, 800.5, 640, 480, 0, -0.25, 0.08, 0, 0, -0.02]), (1280, 960))
    r = np.linspace(0.0, 2.0, 200001)
    r_fold = r[np.argmax(np.diff(r * (1 - 0.25 * r**2 + 0.08 * r**4 - 0.02 * r**6)) < 0)]
    assert abs(r_fold - 1.4056) < 1e-3
    # rays along one diagonal direction at radii across the fold: kept exactly up to it
    d = np.array([0.8, 0.6])
    radii = np.array([0.3, 1.0, 1.3, r_fold - 0.02, r_fold + 0.02, 1.6, 2.5])
    X = np.c_[radii[:, None] * d, np.ones(len(radii))] * 500.0
    np.testing.assert_array_equal(inside_fold(cam, X), radii < r_fold)
    assert (inside_fold(cam, X[None].repeat(2, 0)) == (radii < r_fold)).all()  # leading dimensions
    uv = cam.project(X)
    assert np.all((uv >= 0) & (uv <= [1279, 959]), axis=1)[radii > r_fold].any()  # they do land in the image
    # a plane at 500 mm filling the field: the rays of kept points are inside the fold, and every
    # point inside the fold and the image is kept
    g = planar_grid(60, 45, 25.0)
    pose = Pose(np.eye(3), [0.0, 0.0, 500.0])
    v = synthesize(cam, [pose], g, 0.0, None).views[0]
    Xc = pose.apply(g)
    rr = np.hypot(Xc[:, 0], Xc[:, 1]) / Xc[:, 2]
    assert rr[v.ids].max() < r_fold and (rr > r_fold).sum() > 100
    expect = inside_image(cam.project(Xc), cam.image_size) & (rr < r_fold - 2 * r_fold / FOLD_SAMPLES)
    assert set(np.flatnonzero(expect)) <= set(v.ids)
    # the undistorted camera loses nothing
    flat = Camera("pinhole", np.array([800, 800.5, 640, 480, 0]), (1280, 960))
    assert inside_fold(flat, Xc).all()


def test_bad_arguments_of_the_scene_helpers_are_named():
    """Each was numpy's or Python's error (TypeError, AttributeError, ValueError) or, for 2.5 points, a silent 2."""
    from planecal.sim import scene as s

    cam, P, B = s.paper_camera(), s.paper_poses(), s.paper_board()
    rng = np.random.default_rng(0)
    cases = [
        (lambda: s.planar_grid(2.5, 3, 1.0), "nx must be a whole number of points, got 2.5"),
        (lambda: s.planar_grid(3, 3, "1"), "grid pitch must be a positive number"),
        (lambda: s.synthesize(cam, P, B, "a", rng), "noise sigma must be a number (pixels), got 'a'"),
        (lambda: s.synthesize(cam, P, B, 0.1, 0), "rng must be a numpy random Generator, got int"),
        (lambda: s.random_views(0, 1, cam, B), "rng must be a numpy random Generator"),
        (lambda: s.random_views(rng, -1, cam, B), "n must be at least 0"),
        (lambda: s.random_views(rng, 2, cam, B, tilt_deg=(35, 15)), "tilt_deg = (35, 15) is reversed"),
        (lambda: s.random_views(rng, 2, cam, B, distance=1900.0), "distance must be a (low, high) pair"),
    ]
    for call, message in cases:
        with pytest.raises(InputError) as e:
            call()
        assert message in e.value.message
    assert s.planar_grid(3.0, 2, 1.0).shape == (6, 3)  # a whole float is a count
