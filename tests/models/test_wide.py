"""The wide-angle models (models/wide.py): kb4 against cv2.fisheye, validity regions, profile fits,
their exact forms in other tools and the re-fits between them. The shared contract tests
(Jacobians, round trips, rays beyond 90 degrees) are in test_contract.py."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planecal import InputError
from planecal.models import Camera, exact_form, get_model, refit_camera, to_foreign
from planecal.models.wide import fold_cosine

from conftest import confirm_equal

KB4 = [350.0, 352.0, 640.0, 400.0, 0.0, -0.02, 0.004, -0.001, 2e-4]


def _cv2_K(p):
    return np.array([[p[0], p[4], p[2]], [0.0, p[1], p[3]], [0.0, 0.0, 1.0]])


def _field(rng, n, max_deg=89.5):
    """Points in directions uniform over the cone of half-angle ``max_deg``, at 0.1-10 units."""
    cos_t = rng.uniform(np.cos(np.radians(max_deg)), 1.0, n)
    az = rng.uniform(0, 2 * np.pi, n)
    s = np.sqrt(1 - cos_t**2)
    d = np.stack([s * np.cos(az), s * np.sin(az), cos_t], 1)
    return d * rng.uniform(0.1, 10.0, (n, 1))


@pytest.mark.parametrize("skew", [0.0, 0.7])
def test_kb4_is_cv2_fisheye_projectPoints(rng, skew):
    """Golden values: cv2.fisheye.projectPoints(X, 0, 0, K, D, alpha = skew / fx), OpenCV 5.1."""
    p = np.array(KB4)
    p[4] = skew
    m = get_model("kb4")
    X = _field(rng, 20000)
    X[:3] = [[0.0, 0.0, 1.0], [1e-9, 0.0, 2.0], [0.0, -1e-7, 0.5]]  # on and next to the axis
    ref, _ = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), _cv2_K(p), p[5:],
                                       alpha=skew / p[0])
    confirm_equal(m.project(p, X), ref.reshape(-1, 2), atol=1e-10, what="kb4 vs cv2.fisheye.projectPoints")


def test_kb4_unproject_is_cv2_fisheye_undistortPoints(rng):
    """cv2.fisheye.undistortPoints ignores the skew of K, so the camera has none here."""
    p = np.array(KB4)
    m = get_model("kb4")
    X = _field(rng, 5000, 85.0)
    uv = m.project(p, X)
    ref = cv2.fisheye.undistortPoints(uv.reshape(-1, 1, 2), _cv2_K(p), p[5:],
                                      criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-15))
    rays, valid = m.unproject(p, uv)
    assert valid.all()
    confirm_equal(rays[:, :2] / rays[:, 2:], ref.reshape(-1, 2), rtol=1e-11, atol=1e-12,
                  what="kb4 vs cv2.fisheye.undistortPoints")
    # and in pixels: re-projecting OpenCV's undistorted points gives the same pixels
    back = m.project(p, np.c_[ref.reshape(-1, 2), np.ones(len(ref))])
    confirm_equal(back, uv, atol=1e-10, what="pixels of cv2's undistorted points")


def test_kb4_validity_ends_where_theta_d_turns():
    """theta_d = theta (1 + k1 theta^2): d theta_d / d theta = 1 + 3 k1 theta^2 = 0 at theta = 1/sqrt(-3 k1)."""
    m = get_model("kb4")
    p = np.array([300.0, 300.0, 640.0, 400.0, 0.0, -0.2, 0.0, 0.0, 0.0])
    tmax = 1.0 / np.sqrt(0.6)
    assert m.theta_max(p[5:]) == pytest.approx(tmax, rel=1e-12)
    th = np.array([tmax - 1e-6, tmax + 1e-6, np.pi - 1e-3])
    X = np.stack([np.sin(th), 0 * th, np.cos(th)], 1)
    assert m.valid(p, X).tolist() == [True, False, False]
    uv_max = m.project(p, X[:1])
    _, ok = m.unproject(p, uv_max + [[1.0, 0.0]])  # beyond the image of theta_max
    assert not ok.any()
    # monotonic everywhere: valid up to (not including) pi
    assert m.theta_max([0.0, 0.0, 0.0, 0.0]) == np.pi
    near_pi = np.array([[np.sin(np.pi - 1e-4), 0.0, np.cos(np.pi - 1e-4)]])
    rays, ok = m.unproject(p * [1, 1, 1, 1, 1, 0, 0, 0, 0], m.project(p * [1, 1, 1, 1, 1, 0, 0, 0, 0], near_pi))
    assert ok.all()
    confirm_equal(rays, near_pi, atol=1e-10, what="ray 1e-4 rad from straight behind")


@pytest.mark.parametrize("model, q", [("ds", (-0.2, 0.6)), ("ds", (0.3, 0.4)), ("eucm", (0.6, 1.1)),
                                      ("eucm", (0.4, 0.8)), ("omni", (1.3, 0, 0, 0, 0)), ("omni", (0.7, 0, 0, 0, 0))])
def test_unified_models_are_valid_up_to_the_fold(model, q):
    """The border of the validity region: the projection folds over (its radius stops growing with
    theta) for alpha > 1/2 or xi > 1, or its denominator vanishes below that (Usenko et al. 2018,
    eq. 45; Khomutenko et al. 2016)."""
    m = get_model(model)
    p = np.r_[300.0, 300.0, 640.0, 400.0, 0.0, q]
    th = np.linspace(0.0, np.pi, 200001)[1:-1]
    X = np.stack([np.sin(th), 0 * th, np.cos(th)], 1)
    valid = m.valid(p, X)
    assert valid[0] and not valid[-1]
    edge = th[np.flatnonzero(~valid)[0]]
    r = m.project(p, X[valid])[:, 0] - 640.0
    assert np.all(np.diff(r) > 0), "the projection must grow with theta inside the region"
    if model == "omni":
        xi = q[0]
        expect = np.arccos(-min(xi, 1 / xi))
    elif model == "ds":
        xi, al = q
        w1 = fold_cosine(al)
        # (not the paper's eq. 45, (w1 + xi) / sqrt(2 w1 xi + xi^2 + 1): exact only at xi = 0; see below)
        expect = np.arccos(-xi * (1 - w1 * w1) - w1 * np.sqrt(1 - xi * xi * (1 - w1 * w1)))
    else:
        al, be = q
        w = fold_cosine(al)
        # z / sqrt(beta sin^2 + cos^2) = -w  <=>  cos^2 (1 - w^2) = w^2 beta sin^2
        expect = np.pi - np.arctan(np.sqrt(1 - w * w) / (w * np.sqrt(be)))
    assert edge == pytest.approx(expect, abs=2e-5)


@pytest.mark.parametrize("xi, al", [(-0.9, 1.0), (-0.5, 0.9), (-0.3, 0.6), (-0.9, 0.2), (-0.99, 0.0), (0.5, 0.0),
                                    (0.5, 0.3), (0.5, 0.6), (0.9, 0.8), (0.0, 0.7), (1.0, 0.5)])
def test_the_double_sphere_is_valid_exactly_up_to_its_fold_or_its_pole(xi, al):
    """The double sphere's validity bound was the paper's eq. 45, w2 = (w1 + xi)/sqrt(2 w1 xi + xi^2 + 1)
    (Basalt's too), exact only at xi = 0. For xi < 0 it admitted rays beyond the fold,
    imaged onto pixels of rays inside it (xi = -0.5, alpha = 0.9: unproject returned another ray, 0.065
    off, as valid; xi = -0.9, alpha = 1: 48 degrees instead of 25.8), or beyond the zero of the
    denominator (valid True where project was NaN, xi = -0.9, alpha = 0.2); for xi > 0 it cut valid
    rays (116.6 instead of 120 degrees at xi = 0.5, alpha = 0). The region now ends where the radius
    of the model's formula stops growing with theta or its denominator reaches 0, and every valid ray
    round-trips."""
    m = get_model("ds")
    p = np.r_[300.0, 300.0, 640.0, 400.0, 0.0, xi, al]
    th = np.linspace(0.0, np.pi, 400001)[1:-1]
    s, c = np.sin(th), np.cos(th)
    zx = xi + c
    den = al * np.sqrt(s * s + zx * zx) + (1 - al) * zx
    r = s / den
    grows = (den[1:] > 0) & (np.diff(r) > 0)
    true_edge = th[np.flatnonzero(~grows)[0]] if not grows.all() else np.pi
    X = np.stack([s, 0 * th, c], 1)
    valid = m.valid(p, X)
    edge = th[np.flatnonzero(~valid)[0]] if not valid.all() else np.pi
    assert edge == pytest.approx(true_edge, abs=2e-5)
    with np.errstate(all="ignore"):
        uv = m.project(p, X)
    np.testing.assert_array_equal(np.isfinite(uv).all(1), valid)
    rays, ok = m.unproject(p, uv[valid])
    assert ok.all()
    confirm_equal(rays, X[valid], atol=1e-9, what="round trip of every valid ray")


@pytest.mark.parametrize("model", ["kb4", "ds", "eucm", "omni"])
def test_profile_fit_recovers_the_lens(model):
    from planecal.sim.scene import wide_camera

    q = (1.3, -0.05, 0.01, 0.0, 0.0) if model == "omni" else None  # a radial profile: no tangential terms
    cam = wide_camera(model, 190.0, aspect=1.0, distortion=q)
    m = cam.lens
    th = np.linspace(0.0, np.radians(95.0), 80)[1:]
    rho = m.project(cam.params, np.stack([np.sin(th), 0 * th, np.cos(th)], 1))[:, 0] - cam.params[2]
    p, rms = m.fit_profile(th, rho, cam.params[2], cam.params[3])
    assert rms < 1e-6
    names = ("fx",) + m.radial_terms
    confirm_equal([p[m.index(n)] for n in names], [cam.params[m.index(n)] for n in names], rtol=1e-6, atol=1e-7,
                  what=f"{model} profile fit")
    fixed = {m.radial_terms[0]: cam.params[m.index(m.radial_terms[0])]}
    p2, rms2 = m.fit_profile(th, rho, cam.params[2], cam.params[3], fixed=fixed)
    assert rms2 < 1e-6 and p2[m.index(m.radial_terms[0])] == fixed[m.radial_terms[0]]


def test_double_sphere_profile_has_two_minima():
    """The double sphere reproduces a 180 degree lens with xi < 0 and, less well, with xi > 0."""
    from planecal.sim.scene import wide_camera

    cam = wide_camera("ds", 180.0, aspect=1.0)
    m = cam.lens
    th = np.linspace(0.0, np.pi / 2, 65)[1:]
    rho = m.project(cam.params, np.stack([np.sin(th), 0 * th, np.cos(th)], 1))[:, 0] - cam.params[2]
    minima = m.profile_minima(th, rho, cam.params[2], cam.params[3])
    assert len(minima) >= 2
    (p0, r0), (p1, r1) = minima[:2]
    assert r0 < 1e-6 < r1 < 1.0
    assert p0[5] == pytest.approx(-0.2, abs=1e-6) and p1[5] > 0.2


def test_exact_forms_in_other_tools():
    kb4 = Camera("kb4", KB4, (1280, 800))
    for tool, name in [("opencv-fisheye", "fisheye"), ("kalibr", "pinhole-equidistant"), ("colmap", "OPENCV_FISHEYE"),
                       ("ros", "equidistant")]:
        f = to_foreign(kb4, tool)
        assert f.exact and f.name == name
        confirm_equal(f.values, np.r_[KB4[:4], KB4[5:]], atol=0, what=f"{tool} values")
    ds = Camera("ds", [300.0, 301.0, 640.0, 400.0, 0.0, -0.2, 0.6], (1280, 800))
    f = to_foreign(ds, "kalibr")
    assert f.exact and f.name == "ds-none"
    confirm_equal(f.intrinsics, [-0.2, 0.6, 300.0, 301.0, 640.0, 400.0], atol=0, what="Kalibr ds intrinsics")
    assert f.distortion.size == 0
    eucm = Camera("eucm", [400.0, 401.0, 640.0, 400.0, 0.0, 0.6, 1.1], (1280, 800))
    f = to_foreign(eucm, "kalibr")
    confirm_equal(f.intrinsics, [0.6, 1.1, 400.0, 401.0, 640.0, 400.0], atol=0, what="Kalibr eucm intrinsics")
    omni = Camera("omni", [700.0, 702.0, 640.0, 400.0, 0.0, 1.2, -0.1, 0.02, 1e-3, -1e-3], (1280, 800))
    f = to_foreign(omni, "kalibr")
    assert f.exact and f.name == "omni-radtan"
    confirm_equal(f.intrinsics, [1.2, 700.0, 702.0, 640.0, 400.0], atol=0, what="Kalibr omni intrinsics")
    confirm_equal(f.distortion, [-0.1, 0.02, 1e-3, -1e-3], atol=0, what="Kalibr omni distortion")
    # a skew is not in any of these forms: not exact
    assert exact_form("kb4", np.r_[KB4[:4], 0.5, KB4[5:]], "kalibr") is None


def test_tools_without_a_model_for_the_family_refuse():
    kb4 = Camera("kb4", KB4, (1280, 800))
    with pytest.raises(InputError, match="opencv has no model for a wide camera") as e:
        to_foreign(kb4, "opencv")
    assert "opencv-fisheye" in e.value.hint and "kalibr" in e.value.hint
    with pytest.raises(InputError, match="opencv-fisheye has no model for a perspective camera") as e:
        to_foreign(Camera("opencv5", [800, 800, 320, 240, 0, -0.1, 0, 0, 0, 0], (640, 480)), "opencv-fisheye")
    assert "opencv" in e.value.hint
    with pytest.raises(InputError, match="mrcal has no model for a wide camera"):
        to_foreign(kb4, "mrcal")


def test_refit_between_wide_models_reports_its_rms():
    """A double-sphere lens in cv2.fisheye's model (re-fitted over the image, fx and fy free)."""
    ds = Camera("ds", [300.0, 301.0, 640.0, 400.0, 0.0, -0.2, 0.6], (1280, 800))
    f = to_foreign(ds, "opencv-fisheye")
    assert not f.exact and f.name == "fisheye" and 0 < f.fit_rms < 0.01 and f.fit_max < 0.05
    # the fitted kb4 camera reproduces the double sphere's pixels over the image
    X = _field(np.random.default_rng(0), 2000, 80.0)
    confirm_equal(f.camera.project(X), ds.project(X), atol=0.05, what="kb4 re-fit of ds")
    # and back, with every intrinsic free
    back, stats = refit_camera(f.camera, "ds", free_intrinsics=True)
    assert stats["rms"] < 0.01
    confirm_equal(back.params[[0, 5, 6]], [300.0, -0.2, 0.6], rtol=2e-3, atol=2e-3, what="ds again")


def test_kb4_camera_has_no_opencv_distortion_vector():
    cam = Camera("kb4", KB4, (1280, 800))
    assert not cam.has_opencv_dist
    with pytest.raises(InputError, match="has no dist"):
        cam.dist  # noqa: B018


def test_start_outside_the_range_is_refused():
    ds = get_model("ds")
    with pytest.raises(InputError, match=r"start: model 'ds': xi = 1.5 is outside its range \[-1, 1\]"):
        ds.check_ranges({"xi": 1.5}, "start: ")
    with pytest.raises(InputError, match="has no parameter 'zeta'"):
        ds.check_ranges({"zeta": 0.1})
    with pytest.raises(InputError, match="not a finite number"):
        ds.check_ranges({"xi": float("nan")})
    assert ds.check_ranges({"xi": 0.5, "fx": 300.0}) == {"xi": 0.5, "fx": 300.0}
