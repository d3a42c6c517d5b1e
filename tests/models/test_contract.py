"""Contract tests every registered camera model inherits (SymForce CamCalTestMixin style)."""

from __future__ import annotations

import numpy as np
import pytest

from planecal.models import available_models, get_model

from conftest import confirm_equal

# one realistic parameter vector per model (pixels; distortion of a few pixels to ~40 px)
EXAMPLES = {
    "pinhole": [800.0, 810.0, 320.0, 240.0, 0.5],
    "opencv5": [800.0, 810.0, 320.0, 240.0, 0.5, -0.2, 0.05, 1e-3, -2e-3, 0.01],
    "opencv8": [800.0, 810.0, 320.0, 240.0, 0.5, -0.2, 0.05, 1e-3, -2e-3, 0.01, 0.1, -0.02, 0.01],
    "opencv12": [800.0, 810.0, 320.0, 240.0, 0.5, -0.2, 0.05, 1e-3, -2e-3, 0.01, 0.1, -0.02, 0.01,
                 1e-3, -1e-3, 2e-3, 1e-4],
    "photogrammetric": [800.0, 810.0, 320.0, 240.0, 0.5, -7e-7, 4e-13, 6e-6, -6e-6],
    "radial_correction": [800.0, 1000.0, 320.0, 240.0, 0.5, 2e-7],
    "radial_decentering": [800.0, 1000.0, 320.0, 240.0, 0.5, 2e-7, 2e-6, -1.5e-6],
}


def test_every_model_has_an_example():
    assert set(EXAMPLES) == set(available_models())


@pytest.fixture(params=sorted(EXAMPLES))
def model_and_params(request):
    m = get_model(request.param)
    return m, np.array(EXAMPLES[request.param])


def _points(rng, n=60):
    # a grid over the image plus points near the principal axis
    X = np.c_[rng.uniform(-0.35, 0.35, (n, 2)), rng.uniform(1.5, 4.0, n)]
    X[:, :2] *= X[:, 2:]
    X[:4, :2] = [[0, 0], [1e-6, 0], [0, -1e-6], [1e-3, 1e-3]]
    return X


def test_parameter_names_start_with_pinhole(model_and_params):
    m, p = model_and_params
    assert m.param_names[:5] == ("fx", "fy", "cx", "cy", "skew")
    assert m.n_params == len(p)


def test_param_jacobian_matches_central_differences(model_and_params, rng):
    m, p = model_and_params
    X = _points(rng)
    _, Jp, _ = m.project(p, X, jacobians=True)
    for k in range(m.n_params):
        h = 1e-5 / max(np.abs(Jp[:, :, k]).max(), 1e-30)
        dp = np.zeros_like(p)
        dp[k] = h
        num = (m.project(p + dp, X) - m.project(p - dp, X)) / (2 * h)
        confirm_equal(Jp[:, :, k], num, atol=1e-7 * np.abs(num).max() + 1e-12, what=f"{m.name} d/d{m.param_names[k]}")


def test_point_jacobian_matches_central_differences(model_and_params, rng):
    m, p = model_and_params
    X = _points(rng)
    _, _, JX = m.project(p, X, jacobians=True)
    for k in range(3):
        dx = np.zeros(3)
        dx[k] = 1e-6
        num = (m.project(p, X + dx) - m.project(p, X - dx)) / 2e-6
        confirm_equal(JX[:, :, k], num, atol=1e-6 * np.abs(num).max(), what=f"{m.name} d/dX{k}")


def test_unproject_round_trip(model_and_params, rng):
    m, p = model_and_params
    X = _points(rng)
    uv = m.project(p, X)
    rays, valid = m.unproject(p, uv)
    assert valid.all()
    confirm_equal(rays[:, :2], X[:, :2] / X[:, 2:], atol=1e-11, what=f"{m.name} round trip")
    confirm_equal(rays[:, 2], 1.0, atol=0, what="z = 1")


def test_principal_point_ray_is_the_optical_axis(model_and_params):
    m, p = model_and_params
    rays, valid = m.unproject(p, p[2:4])
    assert valid
    confirm_equal(rays, [0.0, 0.0, 1.0], atol=1e-12, what=f"{m.name} ray through (cx, cy)")
    confirm_equal(m.project(p, [0.0, 0.0, 2.5]), p[2:4], atol=1e-12, what="axis projects to (cx, cy)")


def test_points_behind_the_camera_are_nan(model_and_params):
    m, p = model_and_params
    uv = m.project(p, [[0.1, 0.2, -1.0], [0.1, 0.2, 0.0]])
    assert np.isnan(uv).all()


def test_leading_dimensions_are_kept(model_and_params, rng):
    m, p = model_and_params
    X = _points(rng, 24).reshape(2, 3, 4, 3)
    uv, Jp, JX = m.project(p, X, jacobians=True)
    assert uv.shape == (2, 3, 4, 2) and Jp.shape == (2, 3, 4, 2, m.n_params) and JX.shape == (2, 3, 4, 2, 3)
    confirm_equal(uv.reshape(-1, 2), m.project(p, X.reshape(-1, 3)), atol=0, what="batched")


def test_wrong_parameter_count_is_a_clear_error(model_and_params):
    from planecal import InputError

    m, p = model_and_params
    with pytest.raises(InputError, match="takes"):
        m.project(p[:-1], [0.0, 0.0, 1.0])
