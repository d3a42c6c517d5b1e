"""The weak-data generator (planecal.sim.weak): what it promises about every data set."""

from __future__ import annotations

import numpy as np

from planecal.sim.weak import BOARD_SHAPES, MIN_CORNERS, WEBCAM_SIZE, weak_dataset


def test_weak_sets_are_small_partial_and_reproducible():
    for seed in range(6):
        ds = weak_dataset(seed)
        obs = ds.observations
        assert obs.image_size == WEBCAM_SIZE and ds.camera.image_size == WEBCAM_SIZE
        assert 12 <= len(ds.board) <= 35 and (len(ds.board) in [a * b for a, b in BOARD_SHAPES])
        assert -0.35 <= ds.camera.params[5] <= 0.2 and ds.camera.model == "opencv5"
        n = np.array([len(v) for v in obs.views])
        assert np.all(n >= MIN_CORNERS) and np.all(n <= len(ds.board))
        assert np.mean(n < len(ds.board)) > 0.2  # partial views are common
        assert 10 <= len(obs) <= 60 and len(ds.poses) == len(obs)
        # the image points are the true projections plus noise of the set's sigma
        res = np.concatenate([ds.camera.project(p.apply(v.object_points)) - v.image_points
                              for p, v in zip(ds.poses, obs.views)])
        assert 0.7 * ds.sigma < np.std(res) < 1.3 * ds.sigma
        # hand-held: the board 0.8-1.5 m away, tilted at most 35 degrees from facing the camera
        depth = np.array([p.t[2] for p in ds.poses])
        assert np.all((depth > 790) & (depth < 1510))
        tilt = np.degrees(np.arccos(np.clip([-p.R[2, 2] for p in ds.poses], -1, 1)))
        assert np.all(tilt <= 35.0 + 1e-6)  # (the roll turns the board in its plane: no tilt)
    a, b = weak_dataset(3), weak_dataset(3)
    assert np.array_equal(a.camera.params, b.camera.params)
    assert all(np.array_equal(u.image_points, v.image_points) for u, v in zip(a.observations.views,
                                                                                b.observations.views))


def test_options_override_the_draw():
    ds = weak_dataset(1, n_views=20, sigma=0.0, k1=-0.3, shape=(4, 3), max_tilt_deg=10.0)
    assert ds.sigma == 0.0 and ds.camera.params[5] == -0.3 and len(ds.board) == 12
    assert len(ds.observations) <= 20  # views where the detector "missed" too many corners are dropped
    np.testing.assert_allclose(np.ptp(ds.board[:, 0]), 3 * 54.0)  # the 4 x 5-square ChArUco, 54 mm
