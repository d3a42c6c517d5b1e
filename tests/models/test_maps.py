"""Undistortion and rectification maps (docs/user_guide.md, "Undistort and rectify")."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planecal import Camera, InputError
from planecal.geometry import Pose
from planecal.geometry.rotation import R_from_rotvec
from planecal.models import available_models, from_paper_frame, get_model
from planecal.models.maps import INVALID, camera_map, new_camera_matrix, rectify_pair, undistort_map

from conftest import confirm_equal

OPENCV = [
    Camera("opencv5", [533.7, 533.6, 342.4, 234.0, 0.0, -0.28, 0.07, 1e-3, -2e-4, 0.04], (640, 480)),
    Camera("opencv8", [533.7, 533.6, 342.4, 234.0, 0.0, 0.3, 0.07, 1e-3, -2e-4, 0.04, 0.6, 0.1, 0.01], (640, 480)),
    Camera("opencv12", [533.7, 533.6, 342.4, 234.0, 0.0, -0.28, 0.07, 1e-3, -2e-4, 0.04, 0, 0, 0, 1e-3, -1e-4,
                        2e-3, 1e-4], (640, 480)),
]


@pytest.mark.parametrize("cam", OPENCV, ids=lambda c: c.model)
@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_maps_equal_opencvs_to_a_thousandth_of_a_pixel(cam, alpha):
    R = R_from_rotvec([0.02, -0.03, 0.01])
    K_new = new_camera_matrix(cam, alpha, R=R)
    m = camera_map(cam, K_new, R)
    mx, my = cv2.initUndistortRectifyMap(cam.K, cam.params[5:], R, K_new, cam.image_size, cv2.CV_32FC1)
    seen = m.map_x != INVALID
    confirm_equal(m.map_x[seen], mx[seen], atol=1e-3, what="map_x")
    confirm_equal(m.map_y[seen], my[seen], atol=1e-3, what="map_y")
    assert seen.mean() > 0.99  # every output ray is in front of a perspective camera here
    w, h = cam.image_size
    inside = (mx >= -0.5) & (mx <= w - 0.5) & (my >= -0.5) & (my <= h - 0.5)
    assert (m.valid == (inside & seen)).mean() > 0.9999  # (float32 rounding at the edge)


def test_undistort_defaults_and_alpha():
    cam = OPENCV[0]
    m = undistort_map(cam)
    confirm_equal(m.K, [[533.7, 0, 342.4], [0, 533.6, 234.0], [0, 0, 1]], atol=0, what="default K_new = K")
    mx, my = cv2.initUndistortRectifyMap(cam.K, cam.params[5:], None, cam.K, cam.image_size, cv2.CV_32FC1)
    confirm_equal(m.map_x, mx, atol=1e-3, what="cv2.undistort's map")
    # alpha 0: every output pixel comes from inside the source image; alpha 1: every source pixel is in the output
    m0, m1 = undistort_map(cam, alpha=0), undistort_map(cam, alpha=1)
    w, h = cam.image_size
    assert m0.map_x.min() >= -0.5 and m0.map_x.max() <= w - 0.5 and m0.map_y.min() >= -0.5 and m0.map_y.max() <= h - 0.5
    edge = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1], [w / 2, 0], [0, h / 2]])
    fw = m1.forward(edge)
    assert (fw >= -0.5).all() and (fw[:, 0] <= w - 0.5).all() and (fw[:, 1] <= h - 0.5).all()
    # the same definition as OpenCV's getOptimalNewCameraMatrix (which samples 9 points per side)
    K0, _ = cv2.getOptimalNewCameraMatrix(cam.K, cam.params[5:], cam.image_size, 0)
    confirm_equal(m0.K, K0, rtol=2e-3, what="alpha 0 vs OpenCV")


@pytest.mark.parametrize("model", available_models())
def test_every_model_maps_each_output_pixel_to_its_ray(model):
    """For any model: the source pixel of an output pixel unprojects to the output pixel's ray."""
    m = get_model(model)
    # wide-angle lenses of a moderate field (a map to a pinhole image needs the border in front)
    moderate = {"kb4": [520.0, 521.0, 320.0, 240.0, 0.0, -0.02, 0.004, -1e-3, 2e-4],
                "ds": [520.0, 521.0, 320.0, 240.0, 0.0, -0.1, 0.55],
                "eucm": [520.0, 521.0, 320.0, 240.0, 0.0, 0.5, 1.0],
                "omni": [780.0, 781.0, 320.0, 240.0, 0.0, 0.5, -0.05, 0.01, 1e-3, -1e-3]}
    if model == "photogrammetric":
        p = from_paper_frame(520.0, 521.0, 320.0, -240.0, -2e-7, 1e-13, 3e-7, -2e-7)
    elif m.family == "wide":
        p = np.array(moderate[model])
    else:
        p = m.default_params(520.0, 521.0, 320.0, 240.0)
        for i, n in enumerate(m.distortion_names):
            p[m.index(n)] = {"k1": -0.2, "k2": 0.05, "k1p": -4e-7, "p1p": 1e-7, "p2p": -1e-7}.get(n, 1e-3 * (-1) ** i)
    cam = Camera(model, p, (640, 480))
    um = undistort_map(cam, alpha=0.5)
    vv, uu = np.mgrid[0:480:37, 0:640:41]
    src = np.stack([um.map_x[vv, uu], um.map_y[vv, uu]], -1).astype(np.float64)
    ok = um.map_x[vv, uu] != INVALID  # every ray seen (some outside the source image: alpha 0.5)
    assert ok.all()
    rays, good = cam.unproject(src)
    K = um.K
    uv = (rays @ K.T)[..., :2] / (rays @ K.T)[..., 2:]
    confirm_equal(uv[good], np.stack([uu, vv], -1)[good], atol=2e-3, what=f"{model} map round trip")  # float32 map


def test_bad_arguments():
    cam = OPENCV[0]
    for bad in (2, -0.1, "0.5", True, float("nan")):
        with pytest.raises(InputError, match="alpha must be"):
            undistort_map(cam, alpha=bad)
    with pytest.raises(InputError, match="rotation"):
        camera_map(cam, cam.K, 2 * np.eye(3))
    with pytest.raises(InputError, match="alpha or K_new"):
        undistort_map(cam, alpha=0.5, K_new=cam.K)
    with pytest.raises(InputError, match="the image is 320x240 pixels"):
        undistort_map(cam).apply(np.zeros((240, 320), np.uint8))
    w, h = cam.image_size
    m = undistort_map(cam)
    for img, needle in ((np.zeros((h, w), bool), "array of bool"), (np.zeros((h, w), np.int64), "array of int64"),
                        (np.zeros((h, w, 6), np.uint8), "with 6 channels")):
        with pytest.raises(InputError, match=needle):  # (each was a cv2.error)
            m.apply(img)
    assert m.apply(np.zeros((h, w, 3), np.float32)).shape == (h, w, 3)
    with pytest.raises(InputError, match="10000 megapixels"):  # (was a MemoryError of 37 GiB)
        undistort_map(cam, size=(100000, 100000))
    with pytest.raises(InputError, match="needs a Camera, got str"):
        undistort_map("camera.json")


def test_invalid_rays_are_marked():
    cam = OPENCV[0]
    R = R_from_rotvec([0.0, np.radians(80), 0.0])  # the output camera looks far to the side
    m = camera_map(cam, cam.K, R)
    unseen = m.map_x == INVALID
    assert unseen.any() and not m.valid[unseen].any() and (m.map_y[unseen] == INVALID).all()


@pytest.mark.parametrize("alpha", [1.0, 0.5])
def test_valid_is_false_where_the_source_position_is_off_the_source_image(alpha):
    """(was: valid True on the whole black border of alpha 1, for undistort and rectify maps alike)"""
    cam = OPENCV[0]
    w, h = cam.image_size
    maps = [undistort_map(cam, alpha=alpha), *rectify_pair(*_pair(), alpha=alpha).maps]
    for m in maps:
        w, h = m.camera.image_size
        inside = (m.map_x >= -0.5) & (m.map_x <= w - 0.5) & (m.map_y >= -0.5) & (m.map_y <= h - 0.5)
        np.testing.assert_array_equal(m.valid, inside)
        assert 0.5 < m.valid.mean() < 0.99  # a black border, and most of the image


def _pair():
    a, b = OPENCV[0], OPENCV[1]
    return a, b, Pose(R_from_rotvec([0.01, -0.02, 0.005]), [-100.0, 1.5, 0.8])


def test_rectification_rotations_are_opencvs():
    a, b, rel = _pair()
    rect = rectify_pair(a, b, rel, alpha=0)
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(a.K, a.params[5:], b.K, b.params[5:], a.image_size, rel.R,
                                                 rel.t.reshape(3, 1), alpha=0)
    confirm_equal(rect.R1, R1, atol=1e-12, what="R1")
    confirm_equal(rect.R2, R2, atol=1e-12, what="R2")
    confirm_equal(P2[0, 3] / P2[0, 0], rect.P2[0, 3] / rect.P2[0, 0], rtol=1e-12, what="baseline")
    # one camera matrix for both, as OpenCV's (whose focal length rule is its own)
    confirm_equal(rect.P1[:, :3], rect.P2[:, :3], atol=0, what="K1 = K2")
    confirm_equal(rect.P1[0, 0], P1[0, 0], rtol=2e-3, what="f at alpha 0")
    # the maps equal OpenCV's for these R and P
    for cam, R, m in ((a, rect.R1, rect.maps[0]), (b, rect.R2, rect.maps[1])):
        mx, my = cv2.initUndistortRectifyMap(cam.K, cam.params[5:], R, rect.P1, cam.image_size, cv2.CV_32FC1)
        confirm_equal(m.map_x[m.valid], mx[m.valid], atol=1e-3, what="rectify map_x")
        confirm_equal(m.map_y[m.valid], my[m.valid], atol=1e-3, what="rectify map_y")


@pytest.mark.parametrize("alpha", [None, 0.0, 1.0])
@pytest.mark.parametrize("vertical", [False, True])
def test_rectified_points_share_rows_exactly_without_noise(alpha, vertical, rng):
    a, b, rel = _pair()
    if vertical:
        rel = Pose(rel.R, [1.5, -100.0, 0.8])
    rect = rectify_pair(a, b, rel, alpha=alpha, names=("a", "b"))
    assert rect.vertical == vertical
    X = rng.uniform([-400, -300, 800], [400, 300, 2000], (200, 3))  # in camera a's frame
    ua, ub = a.project(X), b.project(rel.apply(X))
    ra, rb = rect.map("a").forward(ua), rect.map("b").forward(ub)
    i = 0 if vertical else 1
    confirm_equal(ra[:, i], rb[:, i], atol=1e-6, what="rows (columns for a vertical pair)")
    # depth from disparity through Q
    d = ra[:, 1 - i] - rb[:, 1 - i]
    if not vertical:
        H = np.c_[ra, d, np.ones(len(d))] @ rect.Q.T
        Xr = H[:, :3] / H[:, 3:]
        confirm_equal(Xr, X @ rect.R1.T, rtol=1e-6, atol=1e-6, what="Q reprojects to the rectified frame")
    assert rect.baseline == pytest.approx(np.linalg.norm(rel.t), rel=1e-12)


def test_rectify_refuses_a_pair_without_baseline():
    a, b, rel = _pair()
    with pytest.raises(InputError, match="same centre"):
        rectify_pair(a, b, Pose(rel.R, np.zeros(3)))


def test_alpha_above_0_is_refused_for_a_lens_whose_image_reaches_90_degrees():
    """A 150-degree kb4 lens whose image corners see 93 degrees: no pinhole view keeps every source pixel
    (was: alpha 1 gave fx 0.44 px from the rays just below 90 degrees, cut 9 % of the border and was
    95 % black, without a word; alpha 0.5 half-way to it)."""
    from planecal.sim.scene import wide_camera

    cam = wide_camera("kb4", 150.0, (1280, 960))
    m0 = undistort_map(cam, alpha=0)  # no black border: still defined
    w, h = cam.image_size
    assert m0.valid.all() and m0.map_x.min() >= -0.5 and m0.map_x.max() <= w - 0.5
    assert m0.map_y.min() >= -0.5 and m0.map_y.max() <= h - 0.5
    for alpha in (0.5, 1.0, 1e-3):
        with pytest.raises(InputError) as e:
            undistort_map(cam, alpha=alpha)
        assert "reaches 93.3 degrees" in e.value.message and "degrees from the new camera's axis" in e.value.message
        assert "within 90 degrees" in e.value.message and "alpha=0" in e.value.hint
    other = Camera("kb4", cam.params + np.r_[0, 0, 3.0, 0, 0, 0, 0, 0, 0], cam.image_size)
    with pytest.raises(InputError, match="keeps every source pixel"):
        rectify_pair(cam, other, Pose(np.eye(3), np.array([-100.0, 0.0, 0.0])), alpha=1)
    rectify_pair(cam, other, Pose(np.eye(3), np.array([-100.0, 0.0, 0.0])), alpha=0)


def test_alpha_1_keeps_every_pixel_of_a_wide_lens_within_90_degrees():
    from planecal.sim.scene import wide_camera

    cam = wide_camera("kb4", 120.0, (640, 480))
    m1 = undistort_map(cam, alpha=1)
    w, h = cam.image_size
    edge = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1], [w / 2, 0], [0, h / 2]])
    fw = m1.forward(edge)
    assert (fw >= -0.5).all() and (fw[:, 0] <= w - 0.5).all() and (fw[:, 1] <= h - 0.5).all()
    assert m1.K[0, 0] > 0.05 * cam.params[0]


def test_a_lens_with_an_edge_beyond_90_degrees_has_no_alpha_0_view():
    from planecal.sim.scene import wide_camera

    cam = wide_camera("kb4", 190.0, (1280, 960))
    with pytest.raises(InputError) as e:
        undistort_map(cam, alpha=0)
    assert "whole edge of it beyond 90 degrees" in e.value.message and "reaches 118.4 degrees" in e.value.message
    assert "alpha=None" in e.value.hint
    assert undistort_map(cam).valid.mean() > 0.5  # the camera's own focal length works


def test_a_perspective_lens_whose_distortion_folds_inside_the_image_is_refused_by_its_cause():
    """Probe rig #1: a 33-degree lens fitted from central views only (k1..k3 = -0.177, 3.0, -35: the
    polynomial folds at 0.42 of the focal length, the corners need 0.66) had 'no inner rectangle' and
    the hint 'use a larger --alpha' at alpha 1; the cause is the fold, and any alpha fails by it."""
    import pytest

    from planecal import InputError
    from planecal.models import Camera
    from planecal.models.maps import new_camera_matrix

    folded = Camera("opencv5", [600.0, 600.0, 319.5, 239.5, 0.0, -0.177, 3.0, 0.0, 0.0, -35.0], (640, 480))
    for alpha in (0.0, 0.5, 1.0):
        with pytest.raises(InputError, match="maps no ray onto .* points of its image border") as err:
            new_camera_matrix(folded, alpha)
        assert "views near the image corners" in err.value.hint and "larger alpha" not in err.value.hint
    sound = Camera("opencv5", [600.0, 600.0, 319.5, 239.5, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0], (640, 480))
    assert np.isfinite(new_camera_matrix(sound, 1.0)).all()


def test_output_rays_beyond_the_fold_of_an_opencv_lens_are_not_sampled():
    """A k1 = -0.5 camera undistorted at its own K: 18 % of the output pixels have rays beyond the fold
    of r (1 - 0.5 r^2) (r^2 = 2/3), which OpenCV's map (and planecal's, before) samples at pixels that
    rays inside the fold already image: a folded-back copy of the image's rim, all marked valid. Those
    pixels are INVALID now (black, as rays behind the camera); the others equal OpenCV's map."""
    cam = Camera("opencv5", [700.0, 707.0, 640.3, 400.2, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0], (1280, 800))
    m = undistort_map(cam)
    u, v = np.meshgrid(np.arange(1280.0), np.arange(800.0))
    r2 = ((u - 640.3) / 700.0) ** 2 + ((v - 400.2) / 707.0) ** 2
    beyond = r2 >= 2.0 / 3.0
    assert 0.15 < beyond.mean() < 0.2
    assert (m.map_x[beyond] == INVALID).all() and not m.valid[beyond].any()
    mx, my = cv2.initUndistortRectifyMap(cam.K, cam.params[5:], None, cam.K, cam.image_size, cv2.CV_32FC1)
    inside = r2 < 2.0 / 3.0 - 1e-6
    confirm_equal(m.map_x[inside], mx[inside], atol=1e-3, what="map_x inside the fold")
    confirm_equal(m.map_y[inside], my[inside], atol=1e-3, what="map_y inside the fold")
    # every source pixel that the output samples is sampled once: the map inside the fold is one-to-one
    assert m.valid[inside].mean() == 1.0


def test_a_pair_whose_baseline_runs_along_the_view_is_refused_and_a_converging_one_is_not():
    """f6-models L1: a pair with one camera ahead of the other (b_from_a = (I, [0, 0, 0.1])) was rectified
    without a word into a principal point of -6e5 px and two empty maps."""
    from planecal.geometry.pose import Pose
    from planecal.geometry.rotation import R_from_rotvec
    from planecal.models import Camera
    from planecal.models.maps import rectify_pair

    cam = Camera("opencv5", [600.0, 600.0, 320.0, 240.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], (640, 480))
    with pytest.raises(InputError, match="camera a's rectified view sees 0.0% of its image: the baseline runs 0 "
                                         "degrees from camera a's optical axis") as e:
        rectify_pair(cam, cam, Pose(np.eye(3), [0.0, 0.0, 0.1]))
    assert "side by side" in e.value.hint
    for pose in (Pose(np.eye(3), [-0.1, 0.0, 0.0]), Pose(R_from_rotvec(np.radians([0.0, 46.0, 0.0])), [-0.1, 0, 0])):
        r = rectify_pair(cam, cam, pose)  # side by side, and a 46-degree converging pair (a strip of each image)
        assert np.isfinite(r.P1).all() and abs(r.P1[0, 2]) < 2000
