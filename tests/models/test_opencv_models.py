"""The OpenCV models' own behaviour beyond the shared contract (tests/models/test_contract.py)."""

from __future__ import annotations

import numpy as np

from planecal.models import Camera, get_model
from planecal.models.convert import unprojectable

from conftest import confirm_equal


def _grid(w, h, step):
    u, v = np.meshgrid(np.arange(-0.5, w, step), np.arange(-0.5, h, step))
    return np.stack([u, v], -1).reshape(-1, 2)


def test_unproject_gives_no_ray_from_beyond_the_fold_of_the_radial_profile():
    """Beyond the fold of ``r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` Newton sometimes landed on the second
    preimage of a pixel: a ray on the other side of the centre, where the radial factor is negative
    (a top-left pixel "seen" by a ray pointing right and down), returned as valid (3 pixels of an
    8 px lattice of a 1280 x 800 opencv5 camera, 23 of an opencv12 one); those pixels now have no
    ray, as the other pixels beyond the fold already had none, and the border's unprojection says
    so to unprojectable (the fold warning) and the new-camera-matrix functions."""
    pts = _grid(1280, 800, 8.0)
    for name, q in (("opencv5", [-0.3, 0.1, 0.001, -0.002, -0.02]),
                    ("opencv12", [-0.3, 0.1, 0.001, -0.002, -0.02, 0, 0, 0, 0.001, -0.001, 0.002, 0.0005])):
        m = get_model(name)
        p = m.default_params(700, 707, 640.3, 400.2)
        p[5:] = q
        rays, ok = m.unproject(p, pts)
        xd = (pts - p[2:4]) / p[:2]
        assert not np.any(ok & (np.sum(rays[:, :2] * xd, 1) <= 0)), "a ray on the other side of the centre"
        r2 = np.sum(rays[ok, :2] ** 2, 1)
        k1, k2, k3 = q[0], q[1], q[4]
        assert np.all(1 + k1 * r2 + k2 * r2**2 + k3 * r2**3 > 0)
        fold = m.fold_radius2(p)
        assert np.all(r2 < fold)
        # the first stationary point of r_d(r), here of 1 - 0.9 t + 0.5 t^2 - 0.14 t^3 (t = r^2)
        confirm_equal(1 - 0.9 * fold + 0.5 * fold**2 - 0.14 * fold**3, 0.0, atol=1e-12, what="fold")
        back = m.project(p, rays[ok])
        confirm_equal(back, pts[ok], atol=1e-9, what="round trip of the valid pixels")
        assert len(unprojectable(Camera(name, p, (1280, 800)), 41))


def test_the_fold_radius_of_each_profile():
    """``fold_radius2``: inf for a monotone profile, ``1 / (3 |k1|)`` for ``k1 < 0`` alone, the pole of a
    rational denominator where it comes first."""
    m = get_model("opencv8")
    p = m.default_params(500, 500, 320, 240)
    assert m.fold_radius2(p) == np.inf
    p[5] = 0.2
    assert m.fold_radius2(p) == np.inf
    p[5] = -0.25
    confirm_equal(m.fold_radius2(p), 1 / 0.75, rtol=1e-12, what="k1 < 0 alone")
    p[5] = 0.0
    p[10] = -0.5  # k4: a pole at t = 2 of 1 / (1 - 0.5 t), whose r / (1 - 0.5 t) rises to it
    confirm_equal(m.fold_radius2(p), 2.0, rtol=1e-12, what="the pole")


def test_newton_iterates_only_the_points_not_yet_converged(monkeypatch):
    """The inversion iterated every point until the last one converged: a full image of a camera whose
    distortion folds inside it (its pixels beyond the fold never converge) cost 51 evaluations of the
    distortion on all 1e6 pixels, 13 s (cv2.undistortPoints at 50 iterations: 1.4 s). The converged
    points now leave the loop: here 7 % of the pixels stay to the end."""
    import planecal.models.opencv as oc

    seen = []
    real = oc._distort

    def counting(c, n, x, y, *a):
        seen.append(x.size)
        return real(c, n, x, y, *a)

    monkeypatch.setattr(oc, "_distort", counting)
    m = get_model("opencv5")
    p = m.default_params(700, 707, 640.3, 400.2)
    p[5:] = [-0.3, 0.1, 0.001, -0.002, -0.02]
    pts = _grid(1280, 800, 4.0)
    rays, ok = m.unproject(p, pts)
    assert 0.85 < ok.mean() < 0.95
    assert sum(seen) < 12 * len(pts), f"{sum(seen) / len(pts):.1f} evaluations per pixel"
    back = m.project(p, rays[ok])
    confirm_equal(back, pts[ok], atol=1e-9, what="round trip of the valid pixels")
