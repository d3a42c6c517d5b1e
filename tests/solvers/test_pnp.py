"""Planar PnP of every view of a camera with known intrinsics, any lens (planecal.solvers.pnp)."""

from __future__ import annotations

import numpy as np

from planecal.geometry import rotation_angle
from planecal.observations import Observations, View
from planecal.sim.rig_scene import random_rig_scene
from planecal.sim.scene import inside_image, planar_grid, random_views_fov, wide_camera
from planecal.solvers.pnp import pnp_poses

from conftest import confirm_equal


def test_pnp_poses_are_exact_for_a_distorted_lens():
    rng = np.random.default_rng(1)
    sc = random_rig_scene(1, 6, rng, model="opencv5", skew=False)
    cam = sc.cameras[0]
    views = [View(f"{j}", sc.board, sc.project(0, j)) for j in range(6)]
    poses, rms = pnp_poses(cam, Observations(cam.image_size, views))
    assert rms.max() < 1e-8
    for p, t in zip(poses, sc.frames):
        assert rotation_angle(p.R, t.R) < 1e-9
        confirm_equal(p.t, t.t, atol=1e-6, what="t")


def test_pnp_poses_are_exact_for_a_fisheye_board_beyond_90_degrees():
    """Views of a 190-degree kb4 lens with board points behind the image plane (were: no pose, the rays
    divided by their z mirrored and every pose with a point at z <= 0 rejected)."""
    cam = wide_camera("kb4", 190.0, (640, 480))
    board = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(4)
    views, truth = [], []
    while len(views) < 4:
        p = random_views_fov(rng, 1, cam, board, fov_deg=190.0, distance=(250.0, 500.0), min_visible=0.5)[0]
        X = p.apply(board)
        uv = cam.project(X)
        seen = inside_image(uv, cam.image_size)
        if (X[seen, 2] < 0).sum() >= 3 and seen.sum() >= 10:
            views.append(View(f"v{len(views)}", board[seen], uv[seen]))
            truth.append(p)
    poses, rms = pnp_poses(cam, Observations(cam.image_size, views))
    assert rms.max() < 1e-8
    for p, t in zip(poses, truth):
        assert rotation_angle(p.R, t.R) < 1e-9
        confirm_equal(p.t, t.t, atol=1e-6, what="t")


def test_a_view_the_camera_cannot_unproject_raises_or_is_left_without_a_pose():
    """strict=False (the single camera's start from a given camera): that view has no pose and the
    others keep theirs (were: every view fell back to its homography's pose). A lens whose
    distortion folds 250 px from the centre cannot unproject the points of the image corners."""
    import pytest

    from planecal import DegenerateGeometryError
    from planecal.geometry import Pose
    from planecal.models import Camera

    cam = Camera("opencv5", [500.0, 500.0, 320.0, 240.0, 0.0, -0.6, 0.0, 0.0, 0.0, 0.0], (640, 480))
    board = planar_grid(4, 3, 10.0)
    truth = [Pose.from_rotvec([0.1, -0.2, 0.05], [-15.0, -10.0, 300.0]),
             Pose.from_rotvec([-0.2, 0.1, 0.3], [-10.0, -5.0, 350.0])]
    views = [View("0", board, cam.project(truth[0].apply(board))),
             View("1", board, 600.0 + np.mgrid[0:4, 0:3].T.reshape(-1, 2) * [8.0, 8.0] - [0.0, 150.0]),
             View("2", board, cam.project(truth[1].apply(board)))]
    obs = Observations(cam.image_size, views)
    assert int(np.count_nonzero(cam.unproject(views[1].image_points)[1])) < 4
    with pytest.raises(DegenerateGeometryError, match="view '1'.*cannot unproject"):
        pnp_poses(cam, obs)
    poses, rms = pnp_poses(cam, obs, strict=False)
    assert poses[1] is None and rms[1] == np.inf
    for j, t in ((0, truth[0]), (2, truth[1])):
        assert rotation_angle(poses[j].R, t.R) < 1e-7 and rms[j] < 1e-8
