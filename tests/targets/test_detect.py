"""planecal.targets.detect: detection on real and rendered images, point order, failure modes.

Real data: ``data/opencv_stereo_chessboard`` (13 stereo pairs, 9x6 inner corners, 30 mm) and
``data/boofcv_circle_grids`` (asymmetric 4x5 grid, s = 3 cm; symmetric 10x8 grid, 2.5 cm).
Rendered data: boards drawn by exact supersampling of the board plane through a known
homography (pixel (0, 0) = centre of the top-left pixel), so the true image points are known.
"""

from __future__ import annotations

import re
import shutil
import warnings

import cv2
import numpy as np
import pytest

from planecal import DetectionError, InputError, Observations
from planecal.geometry.homography import apply_homography, estimate_homographies
from planecal.targets import Detection, detect, detect_images, parse_target, scan_images

from conftest import DATA, confirm_equal

STEREO = DATA / "opencv_stereo_chessboard"
ASYM = DATA / "boofcv_circle_grids" / "Sony_DSC-HX5V_CircleAsym"
REGULAR = DATA / "boofcv_circle_grids" / "Sony_DSC-HX5V_CircleRegular"
CHESS = parse_target("chessboard:9x6:30mm")


def _files(folder, pattern="*.jpg"):
    files = sorted(folder.glob(pattern))
    assert files, f"vendored data missing: {folder}"
    return files


def _cross(p: np.ndarray, t) -> np.ndarray:
    """Sign of ex x ey for every grid cell (image u right, v down)."""
    q = p.reshape(t.rows, t.cols, 2)
    ex = q[:-1, 1:] - q[:-1, :-1]
    ey = q[1:, :-1] - q[:-1, :-1]
    return np.sign(ex[..., 0] * ey[..., 1] - ex[..., 1] * ey[..., 0])


def _calibration_rms(target, views, size=(640, 480), flags=0):
    """OpenCV calibration (default: k1, k2, p1, p2, k3) of the views: overall and per-view RMS, K, dist."""
    obj = target.object_points().astype(np.float32)
    img = [v.astype(np.float32).reshape(-1, 1, 2) for v in views]
    rms, K, dist, _, _, _, _, per_view = cv2.calibrateCameraExtended(
        [obj] * len(img), img, size, None, None, flags=flags
    )
    return rms, per_view.ravel(), K, dist.ravel()


# ------------------------------------------------------------------------------------ OpenCV chessboard images
@pytest.fixture(scope="module")
def stereo():
    return scan_images(_files(STEREO), CHESS)


@pytest.fixture(scope="module")
def stereo_classic():
    return scan_images(_files(STEREO), CHESS, detector="classic")


def test_chessboard_found_in_all_26_images(stereo):
    assert len(stereo.detections) == 26 and len(stereo.found) == 26 and not stereo.skipped
    for name, d in stereo.detections.items():
        assert d.points.shape == (54, 2) and d.points.dtype == np.float64, name
        assert d.canonical and not d.mirrored, name
        assert 5 <= d.subpix_window <= 9, name
        assert np.all(_cross(d.points, CHESS) > 0), name  # right-handed board frame
    # the first, fast detector (classic, full size at 640 x 480) finds every board
    assert all(d.method == "findChessboardCorners" for d in stereo.detections.values())
    obs = stereo.observations()
    assert isinstance(obs, Observations) and len(obs) == 26 and obs.image_size == (640, 480)
    assert obs.target == "chessboard:9x6:30mm" and obs.units == "mm" and obs.skipped == []
    assert obs.names == [f.name for f in _files(STEREO)]
    assert all(v.image_points.dtype == np.float64 for v in obs.views)
    confirm_equal(obs.views[0].object_points, CHESS.object_points(), what="object points")


def test_object_point_order_matches_detections(stereo):
    """Calibrating with target.object_points() fits every left image to a fraction of a pixel.

    (A homography alone leaves 0.8 - 2.3 px here: the lens has strong barrel distortion.) A
    wrong order of the object points (column-major) cannot be fitted.
    """
    left = [d.points for n, d in stereo.detections.items() if n.startswith("left")]
    rms, per_view, K, dist = _calibration_rms(CHESS, left)
    # measured: 0.184 px overall, per view 0.16 - 0.24 px; fx 533.0
    assert rms < 0.2 and per_view.max() < 0.3
    assert 520 < K[0, 0] < 545 and dist[0] < -0.2
    wrong = [p.reshape(6, 9, 2).transpose(1, 0, 2).reshape(-1, 2) for p in left]
    assert _calibration_rms(CHESS, wrong)[0] > 10
    fit = estimate_homographies(CHESS.object_points()[None, :, :2].repeat(13, 0), np.stack(left), robust=False)
    assert np.all(fit.rms < 2.5)


def test_left_and_right_agree_on_the_corner_order(stereo):
    for k in ("01", "02", "03", "04", "05", "06", "07", "08", "09", "11", "12", "13", "14"):
        a = stereo.detections[f"left{k}.jpg"].points
        b = stereo.detections[f"right{k}.jpg"].points
        # the same physical corner first: the directions along a row and down a column agree
        for i0, i1 in ((0, 8), (0, 45), (0, 53)):
            u, v = a[i1] - a[i0], b[i1] - b[i0]
            assert u @ v > 0.8 * np.linalg.norm(u) * np.linalg.norm(v), (k, i0, i1)


def test_first_corner_square_is_light(stereo):
    """Independent of the detector's own test: the square inside corner 0 is lighter than its neighbour."""
    for name, d in stereo.detections.items():
        img = cv2.imread(str(STEREO / name), cv2.IMREAD_GRAYSCALE).astype(float)
        q = d.points.reshape(6, 9, 2)
        inside = q[0:2, 0:2].reshape(-1, 2).mean(0)  # square diagonally inside the first corner
        beside = q[0:2, 1:3].reshape(-1, 2).mean(0)  # the next square along the row
        value = [img[int(round(p[1])), int(round(p[0]))] for p in (inside, beside)]
        assert value[0] > value[1] + 60, name


def test_turned_image_gives_the_same_physical_corners(stereo):
    """Detection on the image turned by 180 degrees, mapped back by (u, v) -> (W-1-u, H-1-v).

    The same corners come back in the same order, to 1e-3 px: the order is tied to the board,
    not to the image, and the detector follows the pixel-centre convention (a half-pixel
    offset would show as a 1 px shift here).
    """
    for name in ("left01.jpg", "right03.jpg", "right09.jpg"):
        img = cv2.imread(str(STEREO / name), cv2.IMREAD_GRAYSCALE)
        h, w = img.shape
        d = detect(np.ascontiguousarray(img[::-1, ::-1]), CHESS)
        assert d.canonical
        back = np.array([w - 1.0, h - 1.0]) - d.points
        confirm_equal(back, stereo.detections[name].points, atol=1e-3, what=f"{name} turned")


def test_half_scale_corners_map_back_to_full_scale(stereo):
    """The half-scale attempt maps corners by u = 2 u' + 1/2 (2x2 pixel blocks, pixel centres)."""
    from planecal.targets.detect import _chessboard_attempts, _Levels, _to_level

    name, find, budget, mult = _chessboard_attempts("sb")[1]
    assert name == "findChessboardCornersSB" and mult == 2
    errors = []
    for f in _files(STEREO, "left*.jpg"):
        levels = _Levels(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE))
        assert levels.factor(budget) == 1
        half = find(levels[2], CHESS)
        if half is None:
            continue
        half = _to_level(half, 2, 1)
        confirm_equal(half, 2 * find(levels[2], CHESS) + 0.5, atol=1e-12, what="u = 2 u' + 1/2")
        full = stereo.detections[f.name].points
        if np.linalg.norm(half[0] - full[0]) > np.linalg.norm(half[-1] - full[0]):
            half = half[::-1]
        errors.append(half - full)
    assert len(errors) >= 10
    err = np.concatenate(errors)
    # unrefined half-scale corners are off by up to 2.7 px, but not on average: measured mean
    # (0.03, -0.01) px over the 13 images; mapping by u = 2 u' would put it at (-0.5, -0.5)
    assert np.all(np.abs(err.mean(0)) < 0.1) and np.abs(err).max() < 3.0


def test_sb_and_classic_corners_agree(stereo, stereo_classic):
    assert len(stereo_classic.found) == 26
    sb_raw = scan_images(_files(STEREO, "left*.jpg")[::2], CHESS, detector="sb", refine=False)
    med, top = [], []
    for name, d in stereo.detections.items():
        c = stereo_classic.detections[name]
        assert c.method == "findChessboardCorners" and c.canonical, name
        # classic corners refined the same way converge to the same points
        confirm_equal(c.points, d.points, atol=0.1, what=f"{name}: SB+subpix vs classic+subpix")
        if name in sb_raw.detections and sb_raw.detections[name].subpix_window is None:
            e = np.linalg.norm(sb_raw.detections[name].points - c.points, axis=1)
            med.append(np.median(e))
            top.append(e.max())
    # unrefined SB corners (ACCURACY flag) vs classic + cornerSubPix on 7 left images: measured
    # median 0.12 - 0.18 px per image, max 1.28 px (corners next to the board's edge); on all 13
    # left images median 0.12 - 0.18 px, max 1.44 px
    assert len(med) == 7
    assert max(med) < 0.25 and max(top) < 2.0


def test_classic_orders_are_turned_to_the_canonical_one(stereo_classic):
    flipped = [d.flipped for d in stereo_classic.detections.values()]
    # the classic detector starts at the dark corner on these upright images: every one of the
    # 26 is turned (an empty list would make all() vacuous)
    assert len(flipped) == 26 and all(flipped)
    assert all(d.canonical for d in stereo_classic.detections.values())


# ------------------------------------------------------------------------------------ BoofCV circle grids
@pytest.fixture(scope="module")
def asym():
    return scan_images(_files(ASYM), "acircles:4x5:3cm")


@pytest.fixture(scope="module")
def regular():
    return scan_images(_files(REGULAR), "circles:10x8:2.5cm")


def test_asymmetric_grid_found(asym):
    t = asym.target
    assert len(asym.found) == 9  # OpenCV's defaults find 4 of them; clustering the other 5
    for name, d in asym.detections.items():
        assert d.points.shape == (20, 2) and d.canonical and not d.flipped, name
        assert np.all(_cross(d.points, t) > 0), name
        default = name in ("image02.jpg", "image04.jpg", "image05.jpg", "image08.jpg")
        assert d.method == ("findCirclesGrid" if default else "findCirclesGrid (clustering)"), name
    fit = estimate_homographies(
        t.object_points()[None, :, :2].repeat(9, 0), np.stack([d.points for d in asym.detections.values()]),
        robust=False,
    )
    # measured 0.7 - 1.6 px (k1 = -0.27); the symmetric layout would not fit
    assert np.all(fit.rms < 2.0)
    sym = parse_target("circles:4x5:3cm").object_points()[:, :2]
    assert estimate_homographies(sym, asym.detections["image02.jpg"].points, robust=False).rms > 5


def test_asymmetric_grid_calibrates_like_boofcv(asym):
    """All 9 views fit one camera; it matches BoofCV's calibration of these images (intrinsic.yaml).

    The same model as BoofCV's: radial k1, k2 only (its tangential terms are 0).
    """
    views = [d.points for d in asym.detections.values()]
    flags = cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    rms, per_view, K, dist = _calibration_rms(asym.target, views, flags=flags)
    # measured: RMS 0.19 px, per view 0.14 - 0.24; fx 701.8, fy 703.0, cx 314.4, cy 245.8,
    # k1 -0.274, k2 0.148 (BoofCV: 702.3, 703.3, 314.9, 247.4, -0.273, 0.145)
    assert rms < 0.25 and per_view.max() < 0.3
    confirm_equal([K[0, 0], K[1, 1]], [702.3105920586398, 703.3375263167515], rtol=0.005, what="focal lengths")
    confirm_equal([K[0, 2], K[1, 2]], [314.85220222425215, 247.40680116242027], atol=3.0, what="principal point")
    confirm_equal(dist[:2], [-0.2731712424049108, 0.1454035272510971], atol=0.02, what="k1, k2")


def test_asymmetric_order_survives_a_turn(asym):
    for name in ("image02.jpg", "image06.jpg"):
        img = cv2.imread(str(ASYM / name), cv2.IMREAD_GRAYSCALE)
        h, w = img.shape
        d = detect(np.ascontiguousarray(img[::-1, ::-1]), asym.target)
        confirm_equal(np.array([w - 1.0, h - 1.0]) - d.points, asym.detections[name].points, atol=1e-3,
                      what=f"{name} turned")


def test_symmetric_grid_found(regular):
    t = regular.target
    assert len(regular.found) == 6
    for name, d in regular.detections.items():
        assert d.points.shape == (80, 2) and not d.canonical, name
        assert np.all(_cross(d.points, t) > 0), name
        default = name in ("image00001.jpg", "image00002.jpg", "image00003.jpg", "image00005.jpg")
        assert (d.method == "findCirclesGrid") == default, name
    rms, per_view, K, _ = _calibration_rms(t, [d.points for d in regular.detections.values()])
    assert rms < 0.6 and per_view.max() < 0.7  # measured 0.48 px, per view 0.28 - 0.59


def test_sub_grids_are_rejected():
    """OpenCV finds parts of a larger pattern when the size is too small; detect refuses them."""
    img = cv2.imread(str(REGULAR / "image00002.jpg"), cv2.IMREAD_GRAYSCALE)
    assert cv2.findCirclesGrid(img, (9, 8), flags=cv2.CALIB_CB_SYMMETRIC_GRID)[0]  # OpenCV alone: found
    d = detect(img, "circles:9x8:2.5cm")
    assert not d.found and "larger grid" in d.reason
    img = cv2.imread(str(STEREO / "left02.jpg"), cv2.IMREAD_GRAYSCALE)
    assert cv2.findChessboardCorners(img, (8, 6))[0]  # OpenCV alone: 8 of the 9 corner rows
    d = detect(img, "chessboard:8x6:30mm", detector="classic")
    assert not d.found and "larger board" in d.reason


FISHEYE = DATA / "opencv_fisheye_chessboard"


def _opencv_corners(side: str, k: int) -> np.ndarray:
    """Node ``image_k`` of OpenCV's fisheye test corner file ``side.xml`` (a plain sequence), (48, 2)."""
    txt = (FISHEYE / f"{side}.xml").read_text()
    m = re.search(rf"<image_{k}>(.*?)</image_{k}>", txt, re.S)
    return np.array(m.group(1).split(), float).reshape(-1, 2)


@pytest.mark.parametrize("k", [10, 23])
def test_fisheye_boards_at_the_image_border_are_found(k):
    """Two of the 7 OpenCV fisheye views planecal missed (explore3-real #6), which ``findChessboardCorners``
    finds. 23: every detector's grid was taken for part of a larger board: through the homography of all
    corners the next row landed up to 0.4 of a square off, on the board's outer squares, and the thin margin
    with the dark background beyond looks like corners there. 10: ``CALIB_CB_FAST_CHECK`` rejects the image
    and SB finds nothing; the classic detector without the fast check finds it."""
    gray = cv2.imread(str(FISHEYE / "right" / f"stereo_pair_{k:03d}.jpg"), cv2.IMREAD_GRAYSCALE)
    d = detect(gray, "chessboard:8x6:24.4mm")
    assert d.found, d.reason
    if k == 10:
        assert not cv2.findChessboardCorners(gray, (8, 6), flags=cv2.CALIB_CB_ADAPTIVE_THRESH
                                             | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK)[0]
        assert d.method.startswith("findChessboardCorners (no fast check)")
    ref = _opencv_corners("right", k)
    # 8x6 has no physical order (cols + rows even): compare in whichever of the two orders fits
    err = min((np.linalg.norm(p - ref, axis=1) for p in (d.points, d.points[::-1])), key=np.mean)
    # the file's corners are OpenCV's cornerSubPix, not the truth: OpenCV's own detection with an 11 x 11
    # window is 0.12 px mean, 0.36 px max from them on view 10; planecal's measured 0.17 / 0.48 (10) and
    # 0.11 / 0.21 (23), on the 61 views found before 0.12 / 0.57 at most
    assert err.mean() < 0.2 and err.max() < 0.6, (err.mean(), err.max())


def test_sub_grids_are_rejected_under_strong_distortion(rng):
    """Sub-grids of a larger board near the edge of a fisheye image (kb4, 115 deg across) are still refused:
    the next row is predicted through the local curvature of the grid. Through the homography of all corners
    the central sub-grid (1, 1) was accepted (a silent wrong numbering), and with the squares beyond tested
    there too 3 of these 5."""
    from planecal.models.camera import Camera
    from planecal.sim.render import front_view, render
    from planecal.targets.detect import _check_chessboard

    cam = Camera("kb4", np.array([280.0, 280.0, 319.5, 199.5, 0.0, 0.0, 0.0, 0.0, 0.0]), (640, 400))
    big, small = parse_target("chessboard:10x8:20mm"), parse_target("chessboard:8x6:20mm")
    obj = big.object_points()
    centre = 0.5 * (obj.min(0) + obj.max(0))
    for dx, dist, tilt, az in [(60, 140, 0.4, 3.0)]:
        img = render(big, cam, front_view(big, centre + np.r_[dx, 0, 0], dist, tilt, az), blur=0.8, noise=1.5,
                     rng=rng)
        d = detect(img, big)
        assert d.found, d.reason
        assert _check_chessboard(img, big, d.points, d.subpix_window) is None
        q = d.points.reshape(big.rows, big.cols, 2)
        for i0, j0 in ((0, 0), (1, 1), (2, 2), (0, 2), (2, 0)):
            sub = q[i0 : i0 + small.rows, j0 : j0 + small.cols].reshape(-1, 2)
            why = _check_chessboard(img, small, sub, d.subpix_window)
            assert why is not None and "larger board" in why, (dx, i0, j0, why)


def test_next_row_prediction_follows_perspective_and_curvature():
    """``_beyond``: exact under a homography; a residual field quadratic along the rows is extrapolated exactly."""
    from planecal.targets.detect import _beyond, _ring

    t = parse_target("chessboard:7x5:10mm")
    H = np.array([[40.0, 6.0, 300.0], [-4.0, 35.0, 200.0], [2e-3, -1.5e-3, 1.0]])
    xy = t.object_points()[:, :2]
    ring = _ring(t)
    # a bend of the grid quadratic in board X and Y (as lens distortion is, to second order)
    bend = lambda p: np.stack([3e-3 * p[:, 1] ** 2, 2e-3 * p[:, 0] ** 2 - 1e-3 * p[:, 0] * p[:, 1]], 1)  # noqa: E731
    for field in (lambda p: 0.0 * p, bend):
        at = _beyond(t, apply_homography(H, xy) + field(xy), H)
        for side, pxy in ring.items():
            want = apply_homography(H, pxy) + field(pxy)
            confirm_equal(at(side, 1.0, np.arange(len(pxy))), want, atol=1e-9, what=side)
    # between the corners (the square centres the colour test samples) the residual is interpolated linearly

    def residual(s):
        return at("top", 1.5, s) - apply_homography(H, np.stack([s, np.full(len(s), -1.5)], 1) * t.size)

    j = np.arange(t.cols - 1, dtype=float)
    confirm_equal(residual(j + 0.5), 0.5 * (residual(j) + residual(j + 1)), atol=1e-9, what="residual between corners")


def test_mirrored_orders_are_made_right_handed(stereo, asym, regular):
    from planecal.targets.detect import _right_handed

    for scan in (stereo, asym, regular):
        t = scan.target
        p = next(iter(scan.detections.values())).points
        same, mirrored = _right_handed(p, t)
        assert not mirrored and same is p
        q = p.reshape(t.rows, t.cols, 2)
        mirror = (q[::-1] if t.kind == "acircles" else q[:, ::-1]).reshape(-1, 2)
        assert np.all(_cross(mirror, t) < 0)
        back, mirrored = _right_handed(mirror, t)
        assert mirrored
        confirm_equal(back, p, atol=0, what=f"{t.spec}: mirror undone")


# ------------------------------------------------------------------------------------ rendered boards
def _render(H, size, target, S=5, dark=30.0, light=220.0, ground=110.0, dark_parity=1):
    """Grey image of ``target`` seen through homography ``H`` (board XY -> pixels).

    Every pixel is the mean of S x S samples at ``u - 1/2 + (k + 1/2)/S``: pixel (0, 0) covers
    [-0.5, 0.5]^2. The board sits on a light sheet with a margin of one square (two spacings for
    circle grids) on a mid-grey ground. Chessboard square ``(a, b)`` = floor of (X, Y) / s is dark
    where ``(a + b) mod 2 == dark_parity``; with the default the square diagonally outside corner
    0 (a = b = -1) is light. Circle radius: 0.3 s (symmetric), 0.45 s (asymmetric).
    """
    w, h = size
    Hinv = np.linalg.inv(H)
    s = target.size
    xy = target.object_points()[:, :2]
    lo, hi = xy.min(0) - 2 * s, xy.max(0) + 2 * s
    off = (np.arange(S) + 0.5) / S - 0.5
    uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    acc = np.zeros((h, w))
    for dv in off:
        for du in off:
            X, Y = np.moveaxis(apply_homography(Hinv, np.stack([uu + du, vv + dv], -1)), -1, 0)
            val = np.where((X >= lo[0]) & (X <= hi[0]) & (Y >= lo[1]) & (Y <= hi[1]), light, ground)
            if target.kind == "chessboard":
                a, b = np.floor(X / s), np.floor(Y / s)
                board = (a >= -1) & (a < target.cols) & (b >= -1) & (b < target.rows)
                val = np.where(board & ((a + b) % 2 == dark_parity), dark, val)
            else:
                i = np.clip(np.round(Y / s), 0, target.rows - 1)
                if target.kind == "circles":
                    j = np.clip(np.round(X / s), 0, target.cols - 1)
                    cx, r = j * s, 0.3 * s
                else:
                    j = np.clip(np.round((X / s - i % 2) / 2), 0, target.cols - 1)
                    cx, r = (2 * j + i % 2) * s, 0.45 * s
                val = np.where((X - cx) ** 2 + (Y - i * s) ** 2 < r * r, dark, val)
            acc += val
    return acc / (S * S)


def _view(target, angles, distance, f=420.0, size=(448, 336)):
    """Homography of a camera looking at the board centre from ``distance`` (rotations in rad)."""
    ax, ay, az = angles
    c, s = np.cos, np.sin
    R = (
        np.array([[c(ay), 0, s(ay)], [0, 1, 0], [-s(ay), 0, c(ay)]])
        @ np.array([[1, 0, 0], [0, c(ax), -s(ax)], [0, s(ax), c(ax)]])
        @ np.array([[c(az), -s(az), 0], [s(az), c(az), 0], [0, 0, 1]])
    )
    K = np.array([[f, 0, (size[0] - 1) / 2], [0, f, (size[1] - 1) / 2], [0, 0, 1]])
    t = np.array([0, 0, distance]) - R @ target.object_points().mean(0)
    H = K @ np.c_[R[:, :2], t]
    return H / H[2, 2], size


def _noisy(img, rng, sigma):
    blurred = cv2.GaussianBlur(img, (0, 0), 0.7)  # optics; symmetric, so it moves no corner
    return np.clip(np.round(blurred + rng.normal(0.0, sigma, img.shape)), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("angles", [(0.35, -0.25, 0.3), (-0.3, 0.2, 2.0)])
def test_rendered_chessboard_corner_accuracy(angles, rng):
    t = parse_target("chessboard:9x6:30mm")
    H, size = _view(t, angles, 480.0)
    truth = apply_homography(H, t.object_points()[:, :2])
    img = _noisy(_render(H, size, t), rng, 2.0)
    d = detect(img, t)
    assert d.found and d.canonical and d.method == "findChessboardCorners"
    # the refined corners do not depend on the detector that found the board
    sb = detect(img, t, detector="sb")
    assert sb.method == "findChessboardCornersSB"
    confirm_equal(sb.points, d.points, atol=0.01, what="SB start vs classic start, refined")
    err = d.points - truth
    rms = np.sqrt(np.mean(np.sum(err**2, axis=1)))
    # measured: rms 0.030 - 0.034 px, largest error 0.07 px, mean (bias) below 0.004 px
    # (noise-free: rms 0.026 - 0.028 px); SB's own corners: rms 0.09 - 0.10 px, largest 0.28 px
    assert rms < 0.06 and np.linalg.norm(err, axis=1).max() < 0.15
    assert np.all(np.abs(err.mean(0)) < 0.02)  # no half-pixel convention offset
    raw = detect(img, t, refine=False, detector="sb")
    assert raw.subpix_window is None
    raw_rms = np.sqrt(np.mean(np.sum((raw.points - truth) ** 2, axis=1)))
    assert raw_rms < 0.15 and rms < raw_rms


def test_rendered_chessboard_colour_rule(rng):
    """The order starts at the corner whose outer square is light, whichever way the board is drawn."""
    t = parse_target("chessboard:7x4:40mm")
    for angles in ((0.2, 0.3, -0.4), (0.2, 0.3, 2.8)):
        H, size = _view(t, angles, 520.0)
        truth = apply_homography(H, t.object_points()[:, :2])
        for parity, expect in ((1, truth), (0, truth[::-1])):  # parity 0: corner 0's outer square is dark
            img = _noisy(_render(H, size, t, dark_parity=parity), rng, 1.0)
            for detector in ("sb", "classic"):
                d = detect(img, t, detector=detector)
                assert d.canonical, (angles, parity, detector)
                confirm_equal(d.points, expect, atol=0.2, what=f"{detector}, {angles}, parity {parity}")


@pytest.mark.parametrize("spec", ["circles:7x5:30mm", "acircles:4x7:20mm"])
def test_rendered_circle_grid_centres(spec, rng):
    t = parse_target(spec)
    for angles in ((0.0, 0.0, 0.4), (0.3, -0.25, 2.0)):
        H, size = _view(t, angles, 520.0)
        truth = apply_homography(H, t.object_points()[:, :2])
        d = detect(_noisy(_render(H, size, t), rng, 2.0), t)
        assert d.found and np.all(_cross(d.points, t) > 0)
        e = min(np.abs(d.points - truth).max(), np.abs(d.points[::-1] - truth).max())
        if t.kind == "acircles":
            assert d.canonical
            e = np.abs(d.points - truth).max()
        # blob centres: 0.02 px face-on; tilted 25 deg, the centre of the ellipse is not the image
        # of the circle centre (0.05 - 0.08 px here)
        assert e < (0.05 if angles[0] == 0.0 else 0.15), (spec, angles, e)


def test_large_and_light_circles(rng):
    """Circles beyond OpenCV's default blob area (5000 px) and light circles on a dark ground."""
    t = parse_target("acircles:4x7:20mm")
    H, size = _view(t, (0.15, -0.1, 0.2), 520.0, f=2400.0, size=(960, 800))  # circles 83 px wide
    img = _noisy(_render(H, size, t, S=3), rng, 1.0)
    truth = apply_homography(H, t.object_points()[:, :2])
    grid = cv2.CALIB_CB_ASYMMETRIC_GRID
    assert not cv2.findCirclesGrid(img, t.pattern_size, flags=grid)[0]
    assert not cv2.findCirclesGrid(img, t.pattern_size, flags=grid | cv2.CALIB_CB_CLUSTERING)[0]
    d = detect(img, t)
    assert d.method == "findCirclesGrid (wide blob sizes)" and d.canonical
    assert np.abs(d.points - truth).max() < 0.3  # measured 0.12 px (ellipse-centre bias grows with size)
    small = parse_target("circles:7x5:30mm")
    H, size = _view(small, (0.2, -0.1, 0.3), 520.0)
    d = detect(255 - _noisy(_render(H, size, small), rng, 1.0), small)
    truth = apply_homography(H, small.object_points()[:, :2])
    assert d.method == "findCirclesGrid (inverted image)"
    assert min(np.abs(d.points - truth).max(), np.abs(d.points[::-1] - truth).max()) < 0.1  # measured 0.05


def test_wide_blob_attempt_is_bounded_on_noise():
    """Uniform noise gives the wide blob detector (areas from 9 px) hundreds of specks; findCirclesGrid's
    grid search grows about with their square (3915 specks at 1280 x 960: two CPU-minutes). The specks
    below the default 25 px are then left out, and the attempt never sees more than the budget."""
    from planecal.targets.detect import _blob_budget, _wide_blob_detector

    img = np.random.default_rng(3).integers(0, 256, (480, 640), dtype=np.uint8)
    t = parse_target("acircles:4x11:20mm")
    p = cv2.SimpleBlobDetector_Params()
    p.minArea, p.maxArea = 9.0, img.size / t.n_points
    assert len(cv2.SimpleBlobDetector_create(p).detect(img)) > _blob_budget(t)  # 985 specks: the former attempt
    blob = _wide_blob_detector(img, t)
    assert blob is not None and len(blob.detect(img)) <= _blob_budget(t)
    d = detect(img, t)
    assert not d.found and "findCirclesGrid (wide blob sizes)" in d.reason


# ------------------------------------------------------------------------------------ failure modes
def test_wrong_pattern_size_raises_with_hint():
    files = _files(STEREO)[:1]  # (a failing search is slow: SB tries hard)
    with pytest.raises(DetectionError) as info:
        detect_images(files, "chessboard:10x7:30mm", min_views=1)
    err = info.value
    assert "found in 0 of 1 image(s), at least 1 needed" in err.message
    for f in files:
        assert f"{f.name}: chessboard of 10x7 inner corners not found" in err.message
    assert "chessboard sizes count inner corners: a board of 10x7 squares is 9x6" in err.hint
    assert "chessboard:9x6:30mm is found in left01.jpg" in err.hint


def test_too_few_views_names_the_found_ones():
    files = _files(REGULAR)[:2]
    with pytest.raises(DetectionError) as info:
        detect_images(files, "circles:10x8:2.5cm")
    assert "found in 2 of 2 image(s), at least 3 needed" in info.value.message
    assert "lower the required number" in info.value.hint
    obs = detect_images(files, "circles:10x8:2.5cm", min_views=2)
    assert len(obs) == 2 and obs.units == "cm" and obs.target == "circles:10x8:2.5cm"
    scan = scan_images(files, "circles:10x8:2.5cm")
    with pytest.raises(DetectionError) as info:  # a caller that needs 3 views is not told to ask for 2
        scan.observations(min_views=3, least=3)
    assert "lower the required number" not in info.value.hint


def test_views_found_but_unusable_do_not_make_observations():
    """A ChArUco seen as one row of corners is found but left out: with no usable view, an error, not 0 views."""
    from planecal.targets.detect import ImageScan

    t = parse_target("charuco:6x5:30mm:22mm:DICT_4X4_50")
    row = np.arange(5)  # the first row of inner corners: one line of the board
    scan = ImageScan(t, (640, 480), {"a.png": Detection(np.c_[100.0 + 30 * row, np.full(5, 200.0)], "charuco",
                                                        ids=row)})
    with pytest.raises(DetectionError) as info:
        scan.observations(min_views=1)
    assert "found in 1 of 1 image(s) but usable in 0, at least 1 needed" in info.value.message
    assert "a.png: 5 points" in info.value.message and "at least 6 points" in info.value.hint


def test_boards_too_small_for_a_view_are_refused():
    for spec in ("circles:2x2:20mm", "acircles:2x2:20mm", "charuco:3x3:10mm:7mm:DICT_4X4_50"):
        with pytest.raises(InputError, match="a view needs at least 6"):
            parse_target(spec)
    from planecal.solvers.single import MIN_VIEW_POINTS
    from planecal.targets.target import MIN_BOARD_POINTS

    assert MIN_BOARD_POINTS == MIN_VIEW_POINTS
    assert len(parse_target("charuco:3x4:10mm:7mm:DICT_4X4_50").object_points()) == 6


def test_corrupt_file_is_skipped_with_a_warning(tmp_path, rng):
    good = _files(STEREO)[:3]
    for f in good:
        shutil.copy(f, tmp_path / f.name)
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(rng.integers(0, 256, 5000, dtype=np.uint8).tobytes())
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    paths = [tmp_path / good[0].name, bad, tmp_path / good[1].name, empty, tmp_path / good[2].name]
    messages, calls = [], []
    obs = detect_images(paths, CHESS, warn=messages.append, progress=lambda *a: calls.append(a))
    assert obs.names == [f.name for f in good]
    assert obs.skipped == ["broken.jpg", "empty.png"]
    assert len(messages) == 2 and "broken.jpg" in messages[0] and "empty.png" in messages[1]
    assert "not a readable image" in messages[0] and "skipped" in messages[0]
    assert [(c[0], c[1], c[2], c[3]) for c in calls] == [
        (0, 5, good[0].name, True), (1, 5, "broken.jpg", False), (2, 5, good[1].name, True),
        (3, 5, "empty.png", False), (4, 5, good[2].name, True),
    ]
    # the default warning channel is warnings.warn
    with pytest.warns(UserWarning, match="broken.jpg"):
        scan = scan_images([bad, paths[0]], CHESS)
    assert scan.skipped["broken.jpg"].startswith("unreadable")


def test_images_of_different_sizes(tmp_path):
    a = _files(STEREO)[0]
    shutil.copy(a, tmp_path / a.name)
    small = cv2.resize(cv2.imread(str(a)), (320, 240), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(tmp_path / "small.png"), small)
    with pytest.raises(InputError) as info:
        detect_images([tmp_path / a.name, tmp_path / "small.png"], CHESS, min_views=1)
    assert "small.png is 320x240 pixels" in info.value.message and "640x480" in info.value.message


def test_bad_file_lists(tmp_path):
    with pytest.raises(InputError, match="no image files"):
        detect_images([], CHESS)
    with pytest.raises(InputError, match="does not exist"):
        detect_images([tmp_path / "nothing.jpg"], CHESS)
    with pytest.raises(InputError, match="holds no image files"):  # folders are read, but this one is empty
        detect_images([tmp_path], CHESS)
    (tmp_path / "a").mkdir()
    for d in (tmp_path, tmp_path / "a"):
        shutil.copy(_files(STEREO)[0], d / "x.jpg")
    with pytest.raises(InputError, match="same file name 'x.jpg'"):
        detect_images([tmp_path / "x.jpg", tmp_path / "a" / "x.jpg"], CHESS)
    with pytest.raises(InputError, match="min_views"):
        detect_images([tmp_path / "x.jpg"], CHESS, min_views=0)
    with pytest.raises(InputError, match="detector"):
        detect_images([tmp_path / "x.jpg"], CHESS, detector="fast")
    with pytest.raises(InputError, match="no SIZE"):
        detect_images([tmp_path / "x.jpg"], "chessboard:9x6")
    # a single path is accepted as such
    obs = detect_images(tmp_path / "x.jpg", CHESS, min_views=1)
    assert obs.names == ["x.jpg"]


def test_detect_input_images():
    img = cv2.imread(str(_files(STEREO)[0]), cv2.IMREAD_GRAYSCALE)
    ref = detect(img, CHESS)
    colour = detect(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), CHESS)
    confirm_equal(colour.points, ref.points, atol=0, what="BGR input")
    wide = detect(img.astype(np.uint16) * 257, CHESS)  # rescaled to 8 bits, the same image
    confirm_equal(wide.points, ref.points, atol=0, what="16-bit input")
    blank = detect(np.full((100, 120), 128, np.uint8), CHESS)
    assert isinstance(blank, Detection) and not blank.found and blank.points is None
    assert "not found" in blank.reason
    for bad in (np.zeros((4, 4), np.uint8), np.zeros((10, 10, 2), np.uint8), [[1, 2], [3, 4]],
                np.zeros((20, 20), bool), np.full((20, 20), np.nan)):
        with pytest.raises(InputError):
            detect(bad, CHESS)


def test_observations_file_round_trip(tmp_path, stereo):
    obs = stereo.observations()
    path = obs.save(tmp_path / "obs.json")
    back = Observations.load(path)
    assert back.target == obs.target and back.units == "mm" and back.image_size == (640, 480)
    for a, b in zip(obs.views, back.views):
        assert a.name == b.name
        confirm_equal(b.image_points, a.image_points, atol=0, what=f"{a.name} image points")
        np.testing.assert_array_equal(b.ids, np.arange(54))


def test_no_warnings_on_good_images(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        obs = detect_images(_files(ASYM)[1:4], "acircles:4x5:3cm")
    assert len(obs) == 3


def test_local_reference_is_the_nan_median_of_the_neighbourhood(rng):
    """The X-corner test's local reference: the median of the second harmonics that are not NaN in
    each corner's 5 x 5 grid neighbourhood (NaN where all are), as np.nanmedian gives it."""
    import sys

    local_reference = sys.modules["planecal.targets.detect"]._local_reference
    t = parse_target("chessboard:9x6:30mm")
    for _ in range(50):
        h = rng.random(54)
        h[rng.random(54) < rng.random()] = np.nan
        h[rng.integers(0, 54, 2)] = [np.inf, -np.inf]  # values, as np.nanmedian counts them
        g = np.pad(h.reshape(6, 9), 2, constant_values=np.nan)
        win = np.stack([g[i : i + 6, j : j + 9] for i in range(5) for j in range(5)])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN neighbourhoods
            expected = np.nanmedian(win, axis=0).ravel()
        np.testing.assert_allclose(local_reference(h, t), expected, rtol=1e-15, atol=0, equal_nan=True)
    assert np.isnan(local_reference(np.full(54, np.nan), t)).all()


def test_refine_must_be_a_boolean():
    with pytest.raises(InputError, match="refine must be True or False, got 'no'"):
        detect(np.zeros((100, 100), np.uint8), "chessboard:9x6:30mm", refine="no")
