"""Tests of 3-D measurement by intersecting lines of sight (planecal.solvers.measure)."""

from __future__ import annotations

import numpy as np
import pytest
from test_twoplane import PAR, PINHOLE, SynthCamera, obs_from_pixels

from planecal._errors import InputError
from planecal.geometry import Pose, R_from_rotvec
from planecal.models import Camera, PosedCamera
from planecal.solvers.measure import intersect_lines, measure
from planecal.solvers.twoplane import calibrate_twoplane

from conftest import confirm_equal

LEFT = dict(fx=929.7, fy=1428.3, u0=261.3, v0=238.8, rpy=(-1.13, 9.79, -0.28), t=(-277.2, -100.8, 70.6))
RIGHT = dict(fx=934.7, fy=1436.4, u0=241.7, v0=225.3, rpy=(-1.06, -7.12, 0.14), t=(-95.8, -100.5, 9.6))


class _Lines:
    """A 'camera' with fixed lines of sight (the rays interface only)."""

    def __init__(self, origins, dirs):
        self.o, self.d = np.asarray(origins, float), np.asarray(dirs, float)

    def rays(self, pixels):
        return self.o, self.d, np.ones(len(self.o), dtype=bool)


def _posed(sc: SynthCamera) -> PosedCamera:
    cam = Camera("pinhole", np.array([sc.fx, sc.fy, sc.u0, sc.v0, sc.skew]), (512, 512))
    return PosedCamera(cam, Pose(sc.R, sc.t))


def _scene_points(rng, n=300):
    """Points 450-650 mm deep seen by both Table II cameras away from the image borders."""
    L, R = SynthCamera(**LEFT, **PINHOLE), SynthCamera(**RIGHT, **PINHOLE)
    c, d = L.ray_world(rng.uniform(30, 480, (3 * n, 2)))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    X = c + d * rng.uniform(450, 650, (3 * n, 1))
    X = X[np.all((R.project_forward(X) > 30) & (R.project_forward(X) < 480), axis=1)]
    assert len(X) >= n
    return X[:n]


def test_common_perpendicular_of_two_hand_made_lines():
    h = 3.0
    a = _Lines([[0, 0, 0], [5, 1, 2]], [[1, 0, 0], [0, 1, 0]])
    b = _Lines([[0, 0, h], [5, 1, 2 + h]], [[0, 2, 0], [1, 0, 0]])
    m = measure([a, b], [np.zeros((2, 2))] * 2)
    assert m.valid.all() and m.n_rays.tolist() == [2, 2]
    confirm_equal(m.points, [[0, 0, h / 2], [5, 1, 2 + h / 2]], atol=1e-14, what="midpoints")
    confirm_equal(m.distance, [h, h], atol=1e-14, what="common perpendicular length")
    # three lines: RMS distance of the point from the lines
    c = _Lines([[0, 0, -h], [5, 1, 2]], [[1, 1, 0], [0, 0, 1]])
    m3 = measure([a, b, c], [np.zeros((2, 2))] * 3)
    X = m3.points[0]
    d = [np.linalg.norm(np.cross(X - o, u / np.linalg.norm(u))) for o, u in
         (([0, 0, 0], [1, 0, 0]), ([0, 0, h], [0, 1, 0]), ([0, 0, -h], [1, 1, 0]))]
    confirm_equal(m3.distance[0], np.sqrt(np.mean(np.square(d))), rtol=1e-12, what="RMS distance")


def test_parallel_rays_are_invalid_not_garbage():
    o1 = [[0, 0, 0], [0, 0, 0]]
    d = [[0, 0, 1], [0, 0, 1]]
    o2 = [[10, 0, 0], [10, 0, 0]]
    d2 = [[0, 0, 1], [1e-3, 0, 1]]
    m = measure([_Lines(o1, d), _Lines(o2, d2)], [np.zeros((2, 2))] * 2, min_angle_deg=0.0)
    assert m.valid.tolist() == [False, True]
    assert np.isnan(m.points[0]).all() and np.isnan(m.distance[0])
    assert "parallel" in m.reason[0] and m.reason[1] == ""
    confirm_equal(m.points[1], [0, 0, -1e4], rtol=1e-9, atol=1e-6, what="nearly parallel but determined")
    # ... but at 0.057 deg it is below the default triangulation angle (1 deg): invalid, with the reason
    m = measure([_Lines(o1, d), _Lines(o2, d2)], [np.zeros((2, 2))] * 2)
    assert m.valid.tolist() == [False, False]
    confirm_equal(m.angle_deg[1], np.degrees(1e-3), rtol=1e-6, what="triangulation angle")
    assert "triangulation angle 0.0573 deg below min_angle_deg = 1" in m.reason[1]
    # a missing observation (NaN pixel / invalid ray) leaves fewer than two rays
    r = intersect_lines(np.array([o1, o2]), np.array([d, d2]), np.array([[True, True], [False, True]]),
                        min_angle_deg=0.0)
    assert r.valid.tolist() == [False, True] and r.n_rays.tolist() == [1, 2]
    assert r.reason[0] == "fewer than two valid lines of sight (1)" and np.isnan(r.angle_deg[0])


def test_same_camera_twice_or_at_one_place_measures_nothing(rng):
    """Issue 7: the same camera twice (different pixels) gave its centre with valid = True and
    distance 0; two cameras at one place give parallel lines of sight. Both have a
    triangulation angle of 0 and are invalid, with the reason."""
    L = _posed(SynthCamera(**LEFT, **PINHOLE))
    X = _scene_points(rng, 50)
    p = L.project_world(X)
    m = measure([L, L], [p, p[::-1]])
    assert not m.valid.any() and np.isnan(m.points).all() and np.isnan(m.distance).all()
    confirm_equal(m.angle_deg, 0.0, atol=1e-6, what="angle at a common centre")
    assert all("triangulation angle" in r for r in m.reason)
    # a second camera at the same centre, turned by 10 degrees: correct correspondences
    turn = Pose(R_from_rotvec([0.0, np.radians(10.0), 0.0]), np.zeros(3)) @ L.cam_from_world
    M = PosedCamera(L.camera, turn)
    q = M.project_world(X)
    seen = np.all((q > 0) & (q < 511), axis=1)
    assert seen.sum() > 10
    m2 = measure([L, M], [p[seen], q[seen]])
    assert not m2.valid.any()
    assert np.nanmax(m2.angle_deg) < 1e-4


def test_triangulation_angle_threshold():
    """Two cameras 1 m from the points; baselines for 0.5 and 2 degrees: the default (1 degree)
    rejects the first; min_angle_deg is an argument; nonsense values are refused."""
    cam = Camera("pinhole", np.array([1000.0, 1000.0, 320.0, 240.0, 0.0]), (640, 480))
    X = np.array([[0.0, 0.0, 1000.0], [20.0, -10.0, 1000.0]])
    for deg, ok in ((0.5, False), (2.0, True)):
        b = 2 * 1000.0 * np.tan(np.radians(deg) / 2)
        A = PosedCamera(cam, Pose(np.eye(3), [b / 2, 0.0, 0.0]))
        B = PosedCamera(cam, Pose(np.eye(3), [-b / 2, 0.0, 0.0]))
        m = measure([A, B], [A.project_world(X), B.project_world(X)])
        confirm_equal(m.angle_deg[0], deg, rtol=1e-9, what="angle on the axis")
        assert m.valid.tolist() == [ok, ok]
        if ok:
            confirm_equal(m.points, X, atol=1e-8, what="triangulated")
        loose = measure([A, B], [A.project_world(X), B.project_world(X)], min_angle_deg=0.25)
        assert loose.valid.all()
    for bad in (-1.0, 90.0, float("nan"), "one", True):
        with pytest.raises(InputError, match="min_angle_deg"):
            measure([A, B], [A.project_world(X), B.project_world(X)], min_angle_deg=bad)


def test_two_pinhole_cameras_triangulate_exactly(rng):
    L, R = SynthCamera(**LEFT, **PINHOLE), SynthCamera(**RIGHT, **PINHOLE)
    X = _scene_points(rng)
    cams = [_posed(L), _posed(R)]
    m = measure(cams, [c.project_world(X) for c in cams])
    assert m.valid.all()
    confirm_equal(m.points, X, atol=1e-9, what="triangulated points")
    confirm_equal(m.distance, 0, atol=1e-9, what="closest approach")


def test_two_twoplane_cameras_triangulate_exactly(rng):
    L, R = SynthCamera(**LEFT), SynthCamera(**RIGHT)
    tps = [calibrate_twoplane(obs_from_pixels(c, PAR, n=14), order=3).camera for c in (L, R)]
    X = _scene_points(rng)
    pix = [c.project_correction(X) for c in (L, R)]
    m = measure(tps, pix)
    assert m.valid.mean() > 0.8  # a few points fall outside a calibrated region
    confirm_equal(m.points[m.valid], X[m.valid], atol=1e-8, what="two-plane triangulation")
    confirm_equal(m.distance[m.valid], 0, atol=1e-8, what="closest approach")
    out = ~np.all([tp.in_region(p) for tp, p in zip(tps, pix)], axis=0)
    assert (out == ~m.valid).all()
    # r7-doccmds: the reason named the count of rays only ("fewer than two valid lines of sight (1)")
    corner = np.array([[1.0, 1.0]])
    assert not tps[0].in_region(corner)[0]
    one = measure(tps, [corner, pix[1][:1]])
    assert not one.valid[0] and one.reason[0].startswith("fewer than two valid lines of sight (1): camera 0 has")
    assert "outside its valid region" in one.reason[0] and "--margin PX" in one.reason[0]
    # mixed: a physical camera (distortion-free twin) and a two-plane camera
    Lp, Rp = SynthCamera(**LEFT, **PINHOLE), SynthCamera(**RIGHT)
    mix = measure([_posed(Lp), tps[1]], [_posed(Lp).project_world(X), Rp.project_correction(X)])
    confirm_equal(mix.points[mix.valid], X[mix.valid], atol=1e-8, what="PosedCamera + TwoPlaneCamera")
    # a wrong correspondence shows in the closest-approach distance
    bad = measure(tps, [pix[0], pix[1][::-1]])
    assert np.nanmedian(bad.distance) > 1.0


def test_noise_gives_the_predicted_error(rng):
    L, R = SynthCamera(**LEFT, **PINHOLE), SynthCamera(**RIGHT, **PINHOLE)
    cams = [_posed(L), _posed(R)]
    X = _scene_points(rng, 4000)
    pix = [c.project_world(X) for c in cams]
    sigma = 0.1
    noisy = [p + sigma * rng.standard_normal(p.shape) for p in pix]
    err2 = np.sum((measure(cams, noisy).points - X) ** 2, axis=1)
    # first-order prediction: sigma^2 |d X / d pixels|_F^2 per point (central differences)
    h = 1e-4
    pred = np.zeros(len(X))
    for k in range(2):
        for j in range(2):
            dp = np.zeros_like(pix[k])
            dp[:, j] = h
            plus = [p + dp if i == k else p for i, p in enumerate(pix)]
            minus = [p - dp if i == k else p for i, p in enumerate(pix)]
            dX = (measure(cams, plus).points - measure(cams, minus).points) / (2 * h)
            pred += sigma**2 * np.sum(dX * dX, axis=1)
    ratio = err2.mean() / pred.mean()
    assert 0.9 < ratio < 1.1, ratio
    assert 0.05 < np.sqrt(pred.mean()) < 5.0  # about a tenth of a mm to a mm at 0.1 px


def test_pixels_outside_the_image_or_infinite_are_refused():
    """Pixels x1e308 overflowed in the undistortion (RuntimeWarning); now refused, naming the
    camera and the point. NaN still marks a point a camera does not see."""
    L = _posed(SynthCamera(**LEFT, **PINHOLE))
    R = _posed(SynthCamera(**RIGHT, **PINHOLE))
    good = np.array([[100.0, 200.0], [300.0, 250.0]])
    for bad in ([-1e308, 1e308], [np.inf, 0.0], [600.0, 100.0]):
        with pytest.raises(InputError, match=r"pixels of camera 1: point 1 \(.*\) lies outside its 512 x 512 image"):
            measure([L, R], [good, np.array([good[0], bad])])
    m = measure([L, R], [good, np.array([good[0], [np.nan, np.nan]])])
    assert m.n_rays.tolist() == [2, 1] and m.reason[1] == "fewer than two valid lines of sight (1)"


def test_bad_input():
    a = _Lines([[0, 0, 0]], [[1, 0, 0]])
    with pytest.raises(InputError, match="at least two cameras"):
        measure([a], [np.zeros((1, 2))])
    with pytest.raises(InputError, match="has no rays"):
        measure([a, object()], [np.zeros((1, 2))] * 2)
    with pytest.raises(InputError, match="2 cameras but 3 pixel arrays"):
        measure([a, a], [np.zeros((1, 2))] * 3)
    with pytest.raises(InputError, match="same shape"):
        measure([a, a], [np.zeros((1, 2)), np.zeros((2, 2))])
    with pytest.raises(InputError, match=r"\(K, N, 3\)"):
        intersect_lines(np.zeros((2, 3)), np.zeros((2, 3)))


def test_measure_refuses_bad_rcond_and_angle():
    """api #7: rcond=nan made every point invalid without a word; min_angle_deg="1" was taken."""
    cam = Camera("pinhole", [900, 900, 640, 480, 0], (1280, 960))
    cams = [PosedCamera(cam, Pose.identity()), PosedCamera(cam, Pose(np.eye(3), [-100.0, 0.0, 0.0]))]
    px = [[[600.0, 400.0]], [[500.0, 400.0]]]
    assert measure(cams, px).valid.all()
    for rcond in (float("nan"), -1.0, 1.0, "1e-12", True):
        with pytest.raises(InputError, match=r"rcond must be a number in \[0, 1\)"):
            measure(cams, px, rcond=rcond)
    for angle in ("1", True, float("nan"), 90.0):
        with pytest.raises(InputError, match=r"min_angle_deg must be a number of degrees in \[0, 90\)"):
            measure(cams, px, min_angle_deg=angle)
    with pytest.raises(InputError, match="pixels of camera 1: .*complex"):
        measure(cams, [px[0], np.array(px[1]) + 1j])
