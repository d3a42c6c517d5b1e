"""The renderer: truth in the pixel convention, any camera model, the knobs."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from planecal._errors import InputError
from planecal.geometry.pose import Pose
from planecal.geometry.rotation import R_from_rotvec
from planecal.models.camera import Camera
from planecal.sim.render import Occluder, _backproject_lattice, front_view, render, truth
from planecal.sim.scene import wide_camera
from planecal.targets import parse_target
from planecal.targets.layout import target_pattern

CAM = Camera("opencv5", np.array([700.0, 690.0, 320.3, 241.1, 0.0, -0.3, 0.08, 0.001, -0.002, 0.0]), (640, 480))


def test_backprojection_is_exact():
    lat = np.stack(np.meshgrid(np.arange(0, 640, 3.5), np.arange(0, 480, 2.5)), -1)
    x = _backproject_lattice(CAM, lat)
    uv = CAM.project(x)
    assert np.nanmax(np.abs(uv - lat)) < 1e-4 and np.isfinite(x).mean() > 0.99


WIDE = [("kb4", 190), ("ds", 180), ("eucm", 180), ("omni", 195)]


@pytest.mark.parametrize("model,fov", WIDE)
def test_backprojection_is_exact_through_wide_models(model, fov):
    """Every pixel the wide model sees gets its ray (the lattice took (x, y) of unit rays as if z = 1
    and drew ~1 % of the image), rays beyond 90 degrees from the axis included."""
    cam = wide_camera(model, fov, (320, 240))
    lat = np.stack(np.meshgrid(np.arange(0, 320, 1.5) - 0.5, np.arange(0, 240, 1.5) - 0.5), -1)
    x = _backproject_lattice(cam, lat)
    _, ok = cam.unproject(lat)
    np.testing.assert_array_equal(np.isfinite(x).all(-1), ok)
    assert ok.mean() > 0.99
    assert np.max(np.abs(cam.project(x[ok]) - lat[ok])) < 1e-4
    np.testing.assert_allclose(np.linalg.norm(x[ok], axis=-1), 1.0, rtol=1e-12)
    if fov > 180:
        assert (x[ok][:, 2] < -0.1).any()  # the image corners see behind the image plane


@pytest.mark.parametrize("model,fov,off", [*((m, f, 55.0) for m, f in WIDE), ("kb4", 190, 80.0), ("omni", 195, 80.0)])
def test_wide_render_is_detected_where_the_truth_says(model, fov, off):
    """A board rendered through each wide model, ``off`` degrees from the optical axis (at 80 degrees
    part of it lies beyond 90 degrees, behind the image plane): OpenCV finds it, and its corners lie
    on the projection of the board's points."""
    t = parse_target("chessboard:7x5:30mm")
    cam = wide_camera(model, fov, (640, 480))
    p0 = front_view(t, (90.0, 60.0, 0.0), 200.0, np.radians(20), 0.5, 0.3)
    axis = np.array([-0.6, 0.8, 0.0]) if off > 60 else np.array([0.0, 1.0, 0.0])  # towards the image corner
    turn = R_from_rotvec(axis * np.radians(off))
    pose = Pose(turn @ p0.R, turn @ p0.t)
    X = pose.apply(np.asarray(t.object_points()))
    if off > 60:
        assert (X[:, 2] < 0).sum() >= 5
    img = render(t, cam, pose, supersample=4)
    uv = truth(t, cam, pose)
    e = _corner_errors(img, uv)
    assert np.median(e) < 0.1 and e.max() < 0.3


def _corner_errors(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """OpenCV's refined corners of the 7 x 5 board in ``img``: each one's distance to the nearest truth."""
    ok, c = cv2.findChessboardCorners(img, (7, 5))
    assert ok
    c = cv2.cornerSubPix(img, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4))
    return np.min(np.linalg.norm(c.reshape(-1, 2)[:, None] - uv[None], axis=2), axis=1)


def test_chessboard_corners_where_the_truth_says(rng):
    """A sharp render: cornerSubPix on the image lands on the projected truth (pixel-centre convention)."""
    t = parse_target("chessboard:7x5:30mm")
    pose = front_view(t, (90.0, 60.0, 0.0), 600.0, np.radians(25), 0.5, 0.3)
    img = render(t, CAM, pose, supersample=6)
    uv = truth(t, CAM, pose)
    e = _corner_errors(img, uv)
    assert np.median(e) < 0.05


def test_pattern_sampling_and_options(rng):
    t = parse_target("charuco:4x4:20mm:14mm:DICT_4X4_50")
    cam = Camera("opencv5", np.array([350.0, 345.0, 160.2, 120.6, 0.0, -0.3, 0.08, 0.001, -0.002, 0.0]), (320, 240))
    pose = front_view(t, (40.0, 40.0, 0.0), 250.0, 0.2, 0.0, 0.0)
    a = render(t, cam, pose, dtype=np.float64)
    b = render(t, cam, pose, dtype=np.float64, invert=True)
    pure = (a == 30.0) | (a == 220.0)  # pixels wholly on a dark or a light part
    assert pure.mean() > 0.3
    np.testing.assert_allclose(b[pure], 250.0 - a[pure])  # inverted print: dark <-> light
    occ = render(t, cam, pose, occluders=(Occluder(160, 120, 15, 90.0),))
    assert (occ[115:125, 155:165] == 90).all()
    v = render(t, cam, pose, vignetting=0.5, dtype=np.float64)
    assert v[5, 5] < a[5, 5]
    n = render(t, cam, pose, noise=3.0, rng=rng, dtype=np.float64)
    assert 2.5 < np.std(n - a) < 3.5
    with pytest.raises(InputError):
        render(t, cam, pose, noise=1.0)


def test_pattern_of_every_kind():
    for spec in ("chessboard:3x3:1mm", "circles:3x3:1mm", "acircles:3x5:1mm", "aprilgrid:2x2:1mm:0.3",
                 "charuco:3x4:1mm:0.7mm:DICT_4X4_50"):
        p = target_pattern(parse_target(spec))
        assert p.dark(np.array([[1e6, 1e6]]))[0] == False  # noqa: E712
        assert p.rectangles().shape[1] == 4
    cb = target_pattern(parse_target("chessboard:3x3:1mm"))
    # square (-1, -1) (diagonally outside corner 0) light, square (0, -1) dark; 4 x 4 squares
    assert not cb.dark(np.array([[-0.5, -0.5]]))[0] and cb.dark(np.array([[0.5, -0.5]]))[0]
    assert cb.extent == (-1.0, -1.0, 3.0, 3.0)


def test_integer_images_are_rounded_and_clipped_to_their_type():
    """dtype=np.uint16 with noise wrapped the negative grey values to 65535 (astype without a clip)."""
    t = parse_target("chessboard:9x6:30mm")
    cam = Camera("pinhole", [400.0, 400.0, 159.5, 119.5, 0.0], (320, 240))
    pose = front_view(t, (120.0, 75.0, 0.0), 600.0, 0.3, 0.5)
    ref = render(t, cam, pose, noise=20.0, rng=np.random.default_rng(1), dark=5.0, dtype=np.float64)
    assert ref.min() < -20  # the noise takes the dark squares below 0
    for dt in (np.uint16, np.int16, np.uint8):
        im = render(t, cam, pose, noise=20.0, rng=np.random.default_rng(1), dark=5.0, dtype=dt)
        info = np.iinfo(dt)
        assert im.dtype == dt
        np.testing.assert_array_equal(im, np.clip(np.round(ref), info.min, info.max))
    with pytest.raises(InputError, match="dtype must be an integer or float type"):
        render(t, cam, pose, dtype=bool)
