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
