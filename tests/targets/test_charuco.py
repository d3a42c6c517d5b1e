"""ChArUco boards: OpenCV's ids and frame, rendered and real views, bad descriptions."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from board_scenes import scenes

from planecal._errors import InputError
from planecal.targets import detect, parse_target
from planecal.targets.layout import target_pattern

from conftest import DATA

SPEC = "charuco:6x8:30mm:22mm:DICT_5X5_100"


def test_spec_round_trip_and_opencv_frame():
    t = parse_target(SPEC)
    assert t.spec == SPEC and parse_target(t.spec) == t
    assert t.n_points == 5 * 7
    board = cv2.aruco.CharucoBoard((6, 8), 30.0, 22.0, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100))
    np.testing.assert_array_equal(t.object_points(), np.asarray(board.getChessboardCorners()).reshape(-1, 3))
    k = np.arange(t.n_points)
    np.testing.assert_allclose(t.object_points()[:, 0], (k % 5 + 1) * 30.0)
    np.testing.assert_allclose(t.object_points()[:, 1], (k // 5 + 1) * 30.0)
    assert parse_target("charuco:6x8:30mm:2.2cm:5x5_100") == t  # units converted, DICT_ prefix optional
    assert parse_target(SPEC + ":legacy").legacy


@pytest.mark.parametrize("legacy", [False, True])
def test_pattern_is_opencvs_board_image(legacy):
    """The printed pattern sampled at pixel centres equals CharucoBoard.generateImage, cell for cell."""
    t = parse_target("charuco:5x4:10mm:6mm:DICT_4X4_50" + (":legacy" if legacy else ""))
    px = 20  # pixels per square: squares and marker cells (1 mm = 2 px) land on whole pixels
    img = t.board.generateImage((5 * px, 4 * px), marginSize=0, borderBits=1)
    v, u = np.mgrid[0 : 4 * px, 0 : 5 * px]
    xy = np.stack([(u + 0.5) * 10.0 / px, (v + 0.5) * 10.0 / px], -1)
    dark = target_pattern(t).dark(xy)
    agree = dark == (img < 128)
    assert agree.mean() > 0.999


def test_rendered_views_every_visible_corner_with_its_id(rng):
    t = parse_target(SPEC)
    n_vis = n_found = 0
    polarities = set()
    for img, uv, vis, inv in scenes(t, rng, 6):
        d = detect(img, t)
        assert d.found
        err = np.linalg.norm(d.points - uv[d.ids], axis=1)
        assert err.max() < 0.5, f"a corner off by {err.max():.2f} px: a wrong id"
        missing = sorted(set(np.flatnonzero(vis)) - set(d.ids.tolist()))
        assert not missing, f"visible corners not found: {missing}"
        n_vis += int(vis.sum())
        n_found += len(d.ids)
        polarities.add(inv)
    assert polarities == {False, True} and n_found >= n_vis > 60


def test_rendered_corner_accuracy_beats_opencv(rng):
    """planecal's refined corners vs CharucoDetector's on the same rendered views (blur 0.4 - 1 px)."""
    t = parse_target(SPEC)
    det = cv2.aruco.CharucoDetector(t.board)
    e_pc, e_cv = [], []
    for img, uv, _vis, inv in scenes(t, rng, 3):
        d = detect(img, t)
        cc, ci, _, _ = det.detectBoard(255 - img if inv else img)
        ci = ci.ravel()
        common = np.intersect1d(ci, d.ids)
        e_pc.append(np.linalg.norm(d.points[np.searchsorted(d.ids, common)] - uv[common], axis=1))
        cvp = cc.reshape(-1, 2)[np.argsort(ci)][np.searchsorted(np.sort(ci), common)]
        e_cv.append(np.linalg.norm(cvp - uv[common], axis=1))
    rms = [float(np.sqrt(np.mean(np.concatenate(e) ** 2))) for e in (e_pc, e_cv)]
    assert rms[0] <= 0.5 * rms[1], rms


@pytest.mark.parametrize(
    "spec, words",
    [
        ("charuco:5x7:30mm:22mm:DICT_9X9_50", "unknown ArUco dictionary"),
        ("charuco:5x7:30mm:30mm:DICT_4X4_50", "must be smaller than the square"),
        ("charuco:5x7:30mm:40mm:DICT_4X4_50", "must be smaller than the square"),
        ("charuco:20x20:4mm:3mm:DICT_4X4_50", "needs 200 markers"),
        ("charuco:5x7:30mm:DICT_4X4_50", "does not follow the syntax"),
        ("charuco:5by7:30mm:22mm:DICT_4X4_50", "bad board size"),
        ("charuco:5x7:30mm:22parsec:DICT_4X4_50", "unknown unit"),
    ],
)
def test_bad_descriptions(spec, words):
    with pytest.raises(InputError) as e:
        parse_target(spec)
    assert words in e.value.message and "\n" not in e.value.message


REAL = Path(DATA) / "pycamset_charuco_20x20"
OPENCV_COUNTS = {"cal1.jpg": 81, "cal14.jpg": 37, "cal21.jpg": 119}


@pytest.fixture(scope="module")
def real():
    t = parse_target("charuco:20x20:4mm:3.2mm:DICT_4X4_1000")
    out = {}
    for name in OPENCV_COUNTS:
        g = cv2.imread(str(REAL / name), cv2.IMREAD_GRAYSCALE)
        out[name] = (g, detect(g, t))
    return t, out


def test_real_photos_at_least_opencvs_corners_same_ids(real):
    t, found = real
    det = cv2.aruco.CharucoDetector(t.board)
    for name, (g, d) in found.items():
        cc, ci, _, _ = det.detectBoard(g)
        assert len(ci) == OPENCV_COUNTS[name]
        assert len(d.ids) >= len(ci), name
        ci = ci.ravel()
        common, a, b = np.intersect1d(d.ids, ci, return_indices=True)
        assert len(common) >= 0.95 * len(ci)
        diff = np.linalg.norm(d.points[a] - cc.reshape(-1, 2)[b], axis=1)
        assert np.median(diff) < 0.5 and diff.max() < 3.0, name  # the same corners (refined differently)


def test_real_photos_calibration_agrees_with_opencv(real):
    from planecal.observations import Observations, View
    from planecal.solvers.single import calibrate

    t, found = real
    views = [View(n, t.object_points()[d.ids], d.points, d.ids) for n, (_g, d) in found.items()]
    obs = Observations((1280, 1024), views, target=t.spec, units="mm")
    res = calibrate(obs, distortion="k1,k2,p1,p2")
    rms, K, _dist, _r, _t = cv2.calibrateCamera(
        [v.object_points.astype(np.float32) for v in views], [v.image_points.astype(np.float32) for v in views],
        (1280, 1024), None, None, flags=cv2.CALIB_FIX_K3)
    Kp = res.camera.K
    for i, j in ((0, 0), (1, 1), (0, 2), (1, 2)):
        assert abs(Kp[i, j] - K[i, j]) <= 3e-3 * K[0, 0], (i, j, Kp[i, j], K[i, j])


@pytest.mark.parametrize("cut", [5, 10])
def test_a_view_of_one_row_of_corners_is_not_found_not_an_error(cut):
    """A board masked down to its first row of corners: OpenCV finds collinear corners, whose local
    homographies are degenerate (the board axes parallel or not finite); the view is reported as
    not found, not a LinAlgError or numpy's 'Maximum allowed size exceeded' from the fit."""
    from planecal.models.camera import Camera
    from planecal.sim.render import front_view, render, truth

    t = parse_target("charuco:6x5:30mm:22mm:DICT_4X4_50")
    cam = Camera("pinhole", [600.0, 600.0, 320.0, 240.0, 0.0], (640, 480))
    pose = front_view(t, t.object_points().mean(0), 400.0, 0.0, 0.0)
    img = render(t, cam, pose)
    uv = truth(t, cam, pose)
    row, below = uv[:5, 1], uv[5, 1]
    if below > row.max():
        img[int(below - cut):], img[: int(row.min() - 45)] = 110, 110
    else:
        img[: int(below + cut)], img[int(row.max() + 45):] = 110, 110
    d = detect(img, t)
    assert not d.found and "lie on one line of the board" in d.reason


def test_refusals_name_two_copies_and_another_layout():
    """CharucoDetector finds no corner when every marker is seen twice (two copies of the board) or when the
    markers are in another layout (``7x5`` printed, ``5x7`` asked); the reason says which. A board it misses
    for blur alone (motion blur of 11 px) gets neither claim."""
    from board_scenes import camera

    from planecal.sim.render import front_view, render

    def view(spec, roll, seed, az=0.3):
        t = parse_target(spec)
        obj = t.object_points()
        pose = front_view(t, 0.5 * (obj.min(0) + obj.max(0)), 1.6 * np.ptp(obj[:, :2], axis=0).max(),
                          np.radians(20), az, roll)
        return render(t, camera(-0.1), pose, blur=0.5, noise=1.0, rng=np.random.default_rng(seed))

    spec = "charuco:5x7:30mm:22mm:DICT_5X5_100"
    one = view(spec, 0.2, 0)
    assert detect(one, spec).found
    d = detect(np.hstack([one, view(spec, 1.0, 1)]), spec)
    assert not d.found and "decoded more than once" in d.reason and "several copies of the board" in d.reason
    d = detect(view("charuco:7x5:30mm:22mm:DICT_5X5_100", 0.2, 2), spec)
    assert not d.found and "are not where the board puts them" in d.reason and "another size" in d.reason
    k = np.zeros((11, 11), np.float32)
    k[5] = 1.0 / 11
    k = cv2.warpAffine(k, cv2.getRotationMatrix2D((5.0, 5.0), 70, 1.0), (11, 11))
    d = detect(cv2.filter2D(one, -1, k / k.sum()), spec)
    assert not d.found and "not where" not in d.reason and "more than once" not in d.reason, d.reason
    # an even SY printed with OpenCV's layout before 4.6 and asked without :legacy (and the other way round)
    for printed, asked in (("charuco:5x6:30mm:22mm:DICT_5X5_100:legacy", "charuco:5x6:30mm:22mm:DICT_5X5_100"),
                           ("charuco:5x6:30mm:22mm:DICT_5X5_100", "charuco:5x6:30mm:22mm:DICT_5X5_100:legacy")):
        d = detect(view(printed, 0.2, 3), asked)
        assert not d.found and d.reason.endswith(f"give {printed}"), d.reason
