"""Tests of geometry.normalise: the one conditioning normaliser."""

import numpy as np
import pytest

from planecal.geometry.normalise import apply_similarity, image_normaliser, similarity_normaliser


def _points(shape, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=shape) * 37.0 + 120.0


@pytest.mark.parametrize("D", [2, 3])
def test_mean_spread_is_hartleys(D):
    p = _points((200, D))
    q = apply_similarity(similarity_normaliser(p), p)
    np.testing.assert_allclose(q.mean(0), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.mean(np.linalg.norm(q, axis=1)), np.sqrt(2.0), rtol=1e-12)


@pytest.mark.parametrize("D", [2, 3])
def test_rms_spread_is_one(D):
    p = _points((150, D), seed=1)
    T = similarity_normaliser(p, spread="rms")
    assert T.shape == (D + 1, D + 1)
    q = (np.c_[p, np.ones(len(p))] @ T.T)[:, :D]
    np.testing.assert_allclose(q.mean(0), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.sqrt(np.mean(np.sum(q * q, 1))), 1.0, rtol=1e-12)


def test_masked_batch_equals_each_view_alone():
    p = _points((4, 30, 2), seed=2)
    mask = np.random.default_rng(3).random((4, 30)) > 0.3
    p[~mask] = 1e6  # padding must not count
    for spread in ("mean", "rms"):
        T = similarity_normaliser(p, mask, spread=spread)
        for v in range(4):
            np.testing.assert_allclose(T[v], similarity_normaliser(p[v][mask[v]], spread=spread), rtol=1e-12)


def test_pure_scale_and_given_scale():
    p = _points((50, 3), seed=4)
    T = similarity_normaliser(p, spread="rms", centre=False)
    np.testing.assert_array_equal(T[:3, 3], 0.0)
    np.testing.assert_allclose(T[0, 0], 1.0 / np.sqrt(np.mean(np.sum(p * p, 1))), rtol=1e-14)
    T = similarity_normaliser(p[:, :2], scale=0.25)
    np.testing.assert_allclose(T[:2, 2], -0.25 * p[:, :2].mean(0), rtol=1e-14)
    assert T[0, 0] == T[1, 1] == 0.25


def test_coincident_points_get_the_target_scale():
    T = similarity_normaliser(np.ones((5, 2)))
    assert T[0, 0] == pytest.approx(np.sqrt(2.0))
    with pytest.raises(ValueError, match="spread"):
        similarity_normaliser(np.ones((5, 2)), spread="max")


def test_image_normaliser_maps_the_image_to_unit_square():
    T = image_normaliser((640, 480))
    corners = np.array([[0.0, 0.0], [639.0, 479.0]])
    q = apply_similarity(T, corners)
    np.testing.assert_allclose(q[1], -q[0], atol=1e-15)
    np.testing.assert_allclose(q[1, 0] - q[0, 0], 2.0 * 639.0 / 640.0, rtol=1e-15)
