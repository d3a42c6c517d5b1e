"""The photogrammetric correction model beyond the shared contract (tests/models/test_contract.py)."""

from __future__ import annotations

import numpy as np

from planecal.models import get_model


def test_no_mirrored_pixel_beyond_the_fold_of_a_negative_k1():
    """With K1 < 0 the correction ``m (1 + K1 r^2)`` folds at ``r^2 = -1/(3 K1)`` (913 px for
    K1 = -4e-7 px^-2). A ray whose ideal pixel lies beyond the correction's image was projected to
    the other preimage, a measured pixel on the other side of the centre (r > 1/sqrt(-K1), both
    eigenvalues of I + dD/dm negative, so det > 0 let it through): 9982 of 20000 random rays, valid.
    Now such rays are NaN, pixels beyond the fold unproject to no ray, and the model agrees with
    radial_correction and radial_decentering."""
    m = get_model("photogrammetric")
    K1 = -4e-7
    p = m.default_params(700, 707, 640.3, 400.2)
    p[5] = K1
    rng = np.random.default_rng(7)
    d = rng.normal(size=(20000, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.05
    uv = m.project(p, d)
    ok = np.isfinite(uv).all(1)
    ideal = d[:, :2] / d[:, 2:] * p[:2] + p[2:4]
    assert ok.sum() > 3000
    assert np.all(np.sum((ideal - p[2:4])[ok] * (uv - p[2:4])[ok], 1) > 0), "a mirrored pixel"
    fold = np.sqrt(-1 / (3 * K1))
    assert np.hypot(*(uv[ok] - p[2:4]).T).max() < fold
    # the ideal pixels of the valid rays lie inside the correction's image, those of the NaN ones outside
    r_max = fold * (1 + K1 * fold**2)
    r_ideal = np.hypot(*(ideal - p[2:4]).T)
    assert r_ideal[ok].max() < r_max and r_ideal[~ok].min() > 0.99 * r_max
    # unproject: pixels beyond the fold have no ray, those inside round-trip
    px = p[2:4] + np.c_[np.linspace(0, 1.5 * fold, 301), np.zeros(301)]
    rays, valid = m.unproject(p, px)
    np.testing.assert_array_equal(valid, px[:, 0] - p[2] < fold)
    assert np.isnan(rays[~valid]).all()
    back = m.project(p, rays[valid][:-3])  # (Newton converges slowly at the fold itself)
    np.testing.assert_allclose(back, px[valid][:-3], atol=1e-6)


def test_newton_iterates_only_the_points_not_yet_converged(monkeypatch):
    """photogrammetric projected by iterating every point until all had converged: rays beyond the fold
    (which never converge) kept the others iterating to max_iter (31 evaluations of the correction on
    every point instead of 5). radial_decentering, whose points beyond the fold are NaN from its radial
    start, kept to 6 per point; it now also solves each 2 x 2 step by its explicit inverse (its
    np.linalg.solve of (M, 2, 2) was 30 % of a projection with Jacobians)."""
    import planecal.models.photogrammetric as ph
    import planecal.models.radial_decentering as rd

    for mod, fn, name, q in ((ph, "_correction", "photogrammetric", [-4e-7, 0.0, 1e-7, -2e-7]),
                             (rd, "_terms", "radial_decentering", [-4e-7, 1e-7, -1e-7])):
        seen = []
        real = getattr(mod, fn)

        def counting(p, u, v, *a, real=real, seen=seen):
            seen.append(np.size(u))
            return real(p, u, v, *a)

        monkeypatch.setattr(mod, fn, counting)
        m = get_model(name)
        p = m.default_params(700, 707, 640.3, 400.2)
        p[5:] = q
        rng = np.random.default_rng(3)
        d = rng.normal(size=(20000, 3)) * [0.3, 0.3, 0.0] + [0, 0, 1]
        d[:20, 2] = -1.0  # behind the camera: NaN, and no reason for the others to iterate on
        uv = m.project(p, d)
        ok = np.isfinite(uv).all(1)
        assert 0.5 < ok.mean() < 1.0
        assert sum(seen) < 12 * len(d), f"{name}: {sum(seen) / len(d):.1f} evaluations per point"
        rays, valid = m.unproject(p, uv[ok])
        assert valid.all()
        np.testing.assert_allclose(rays[:, :2], d[ok, :2] / d[ok, 2:], atol=1e-9)
