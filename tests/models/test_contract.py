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
    # wide-angle models: parameters of ~180-230 degree lenses (validity regions beyond 90 degrees)
    "kb4": [350.0, 352.0, 640.0, 400.0, 0.3, -0.02, 0.004, -0.001, 2e-4],
    "ds": [300.0, 301.0, 640.0, 400.0, 0.2, -0.2, 0.6],
    "eucm": [400.0, 401.0, 640.0, 400.0, 0.2, 0.6, 1.1],
    "omni": [700.0, 702.0, 640.0, 400.0, 0.2, 1.2, -0.1, 0.02, 1e-3, -1e-3],
}


def test_every_model_has_an_example():
    assert set(EXAMPLES) == set(available_models())


@pytest.fixture(params=sorted(EXAMPLES))
def model_and_params(request):
    m = get_model(request.param)
    return m, np.array(EXAMPLES[request.param])


def _points(rng, n=60, model=None, params=None):
    """A field of view of +-19 degrees plus points near the principal axis; for a wide-angle
    model also directions over its whole validity region (rays beyond 90 degrees included),
    kept 1e-4 inside its border so that central differences stay valid."""
    X = np.c_[rng.uniform(-0.35, 0.35, (n, 2)), rng.uniform(1.5, 4.0, n)]
    X[:, :2] *= X[:, 2:]
    X[:4, :2] = [[0, 0], [1e-6, 0], [0, -1e-6], [1e-3, 1e-3]]
    if model is not None and model.family == "wide":
        X = np.r_[X, _sphere(rng, model, params, 4 * n)]
    return X


def _sphere(rng, model, params, n, margin=1e-4):
    """Up to ``n`` valid points in directions uniform on the sphere, ``margin`` inside the border."""
    d = rng.normal(size=(n, 3))
    X = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.5, 3.0, (n, 1))
    ok = model.valid(params, X)
    for k in range(3):
        for s in (-1.0, 1.0):
            ok &= model.valid(params, X + s * margin * np.linalg.norm(X, axis=1, keepdims=True) * np.eye(3)[k])
    return X[ok]


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_parameter_names_start_with_pinhole(model_and_params):
    m, p = model_and_params
    assert m.param_names[:5] == ("fx", "fy", "cx", "cy", "skew")
    assert m.n_params == len(p)


def test_param_jacobian_matches_central_differences(model_and_params, rng):
    m, p = model_and_params
    X = _points(rng, model=m, params=p)
    _, Jp, _ = m.project(p, X, jacobians=True)
    for k in range(m.n_params):
        h = 1e-5 / max(np.abs(Jp[:, :, k]).max(), 1e-30)
        dp = np.zeros_like(p)
        dp[k] = h
        num = (m.project(p + dp, X) - m.project(p - dp, X)) / (2 * h)
        confirm_equal(Jp[:, :, k], num, atol=1e-7 * np.abs(num).max() + 1e-12, what=f"{m.name} d/d{m.param_names[k]}")


def test_point_jacobian_matches_central_differences(model_and_params, rng):
    m, p = model_and_params
    X = _points(rng, model=m, params=p)
    _, _, JX = m.project(p, X, jacobians=True)
    for k in range(3):
        dx = np.zeros(3)
        dx[k] = 1e-6
        num = (m.project(p, X + dx) - m.project(p, X - dx)) / 2e-6
        confirm_equal(JX[:, :, k], num, atol=1e-6 * np.abs(num).max(), what=f"{m.name} d/dX{k}")


def test_unproject_round_trip(model_and_params, rng):
    m, p = model_and_params
    X = _points(rng, model=m, params=p)
    uv = m.project(p, X)
    rays, valid = m.unproject(p, uv)
    assert valid.all()
    confirm_equal(_unit(rays), _unit(X), atol=1e-11, what=f"{m.name} round trip")
    if m.family == "perspective":
        confirm_equal(rays[:, 2], 1.0, atol=0, what="z = 1")
    else:
        confirm_equal(np.linalg.norm(rays, axis=1), 1.0, atol=1e-15, what="unit rays")


def test_validity_region_is_where_the_projection_is_finite(model_and_params, rng):
    m, p = model_and_params
    d = rng.normal(size=(4000, 3))
    X = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0.1, 10.0, (4000, 1))
    X = np.r_[X, [[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 2.0]]]
    valid = m.valid(p, X)
    uv = m.project(p, X)
    assert np.array_equal(valid, np.isfinite(uv).all(-1)), f"{m.name}: valid() disagrees with project()"
    assert valid[-1] and not valid[-2] and not valid[-3]
    _, Jp, JX = m.project(p, X[valid], jacobians=True)
    assert np.isfinite(Jp).all() and np.isfinite(JX).all()


def test_rays_beyond_90_degrees(model_and_params, rng):
    """Wide-angle models project (and unproject) rays behind the image plane where their
    validity region reaches past 90 degrees; perspective models never do."""
    m, p = model_and_params
    X = _sphere(rng, m, p, 4000)
    back = X[X[:, 2] < -1e-3]
    if m.family == "perspective":
        assert len(back) == 0
        return
    assert len(back) > 50, f"{m.name}: the example should see beyond 90 degrees"
    rays, valid = m.unproject(p, m.project(p, back))
    assert valid.all()
    confirm_equal(rays, _unit(back), atol=1e-10, what=f"{m.name} rays beyond 90 degrees")
    assert (rays[:, 2] < 0).all()


def test_parameters_outside_their_range(model_and_params):
    from planecal import InputError

    m, p = model_and_params
    assert m.in_ranges(p)
    m.check_ranges(p)
    for name, (lo, hi) in m.param_ranges.items():
        for bad in (lo - 0.1, hi + 0.1):
            if not np.isfinite(bad):
                continue
            q = p.copy()
            q[m.index(name)] = bad
            assert not m.valid(q, [[0.0, 0.0, 1.0]]).any()
            assert np.isnan(m.project(q, [[0.1, 0.0, 1.0]])).all()
            with pytest.raises(InputError, match=f"{name} = .* outside its range"):
                m.check_ranges(q, "start: ")


def test_principal_point_ray_is_the_optical_axis(model_and_params):
    m, p = model_and_params
    rays, valid = m.unproject(p, p[2:4])
    assert valid
    confirm_equal(rays, [0.0, 0.0, 1.0], atol=1e-12, what=f"{m.name} ray through (cx, cy)")
    assert m.valid(p, [0.0, 0.0, 2.5])
    confirm_equal(m.project(p, [0.0, 0.0, 2.5]), p[2:4], atol=1e-12, what="axis projects to (cx, cy)")


def test_points_behind_the_camera_are_nan(model_and_params):
    m, p = model_and_params
    uv = m.project(p, [[0.0, 0.0, -1.0], [0.0, 0.0, 0.0]])  # straight behind: no model sees it
    assert np.isnan(uv).all()
    if m.family == "perspective":
        assert np.isnan(m.project(p, [[0.1, 0.2, -1.0], [0.1, 0.2, 0.0]])).all()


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
