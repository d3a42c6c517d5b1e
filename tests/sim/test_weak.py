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


def test_weak_dataset_checks_its_arguments():
    """api #6: weak_dataset(-1) and sigma=-1 raised numpy's ValueError; a string sigma or a float seed
    went through float() / int()."""
    import pytest

    from planecal import InputError

    for kw, needle in ((dict(seed=-1), "seed must be at least 0"), (dict(seed=1.5), "seed must be an integer"),
                       (dict(seed=1, sigma=-1), "sigma must be at least 0"),
                       (dict(seed=1, sigma="a"), "sigma must be a number"),
                       (dict(seed=1, n_views=0), "n_views must be at least 1"),
                       (dict(seed=1, n_views=2.0), "n_views must be an integer"),
                       (dict(seed=1, k1=True), "k1 must be a number"),
                       (dict(seed=1, max_tilt_deg=90), r"max_tilt_deg must be in \(0, 90\)")):
        with pytest.raises(InputError, match=needle):
            weak_dataset(**kw)


def test_weak_dataset_says_which_views_it_dropped():
    """api #7: n_views=20 gave 17-20 views without a word. The frames whose simulated missed
    detections leave too few corners are listed as skipped, with the reason."""
    counts = []
    for seed in range(6):
        obs = weak_dataset(seed, n_views=20).observations
        assert len(obs) + len(obs.skipped) == 20
        assert set(obs.skipped) == set(obs.skipped_reasons) and not set(obs.skipped) & set(obs.names)
        assert all("missed detections" in r for r in obs.skipped_reasons.values())
        counts.append(len(obs.skipped))
    assert max(counts) > 0  # seed 0 drops one
