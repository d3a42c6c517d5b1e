"""planecal.targets.detect on every kind of input: large images (bounded work, full-resolution
accuracy), folders, videos, 16-bit files, unreadable files, and the messages when too few views
are found. Detection runs in the worker pool unless ``jobs=0``."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from planecal import DetectionError
from planecal.geometry.homography import apply_homography
from planecal.targets import detect, detect_images, parse_target, scan_images
from planecal.targets.detect import CIRCLES_PIXELS, CLASSIC_PIXELS, SB_PIXELS, _factor, _Levels, _to_level
from test_sources import huge_png, write_video

from conftest import DATA, confirm_equal

STEREO = DATA / "opencv_stereo_chessboard"
REGULAR = DATA / "boofcv_circle_grids" / "Sony_DSC-HX5V_CircleRegular"
CHESS = parse_target("chessboard:9x6:30mm")
LEFT = sorted(STEREO.glob("left*.jpg"))


@pytest.fixture(scope="module")
def left_scan():
    return scan_images(LEFT, CHESS, jobs=0)


# ------------------------------------------------------------------------------------ reduced images
def test_reduction_factor_and_point_mapping():
    assert _factor((480, 640), CLASSIC_PIXELS) == 1
    assert _factor((960, 1280), CLASSIC_PIXELS) == 1 and _factor((1080, 1920), CLASSIC_PIXELS) == 2
    assert _factor((6000, 8000), CLASSIC_PIXELS) == 7 and _factor((6000, 8000), SB_PIXELS) == 4
    assert _factor((3000, 4000), CIRCLES_PIXELS) == 4
    for shape, budget in (((6000, 8000), 12345), ((7, 10_000), 500), ((1080, 1920), SB_PIXELS)):
        k = _factor(shape, budget)
        assert (shape[0] // k) * (shape[1] // k) <= budget
        assert k == 1 or (shape[0] // (k - 1)) * (shape[1] // (k - 1)) > budget
    # block means: a pixel centre u' of level k is u = k u' + (k - 1)/2; composed levels agree
    rng = np.random.default_rng(3)
    g = rng.integers(0, 256, (120, 160), dtype=np.uint8)
    lv = _Levels(g)
    assert lv[4].shape == (30, 40)
    np.testing.assert_allclose(lv[4][2, 3], g[8:12, 12:16].mean(), atol=0.5)
    assert np.abs(lv[12].astype(int) - _Levels(g)[12].astype(int)).max() <= 1  # via level 4 or directly
    confirm_equal(_to_level(np.array([[3.0, 2.0]]), 4, 1), [[13.5, 9.5]], atol=1e-12, what="u = 4 u' + 3/2")
    confirm_equal(_to_level(np.array([[3.0, 2.0]]), 12, 3), [[13.5, 9.5]], atol=1e-12, what="level 12 -> 3")


def test_every_detector_runs_within_its_pixel_budget(monkeypatch):
    """No OpenCV detector sees more than its budget, whatever the image size (the bound on the work)."""
    seen = []
    for name in ("findChessboardCorners", "findChessboardCornersSB", "findCirclesGrid"):
        real = getattr(cv2, name)

        def spy(img, *a, _real=real, _name=name, **kw):
            seen.append((_name, img.shape[0] * img.shape[1]))
            return _real(img, *a, **kw)

        monkeypatch.setattr(cv2, name, spy)
    big = np.random.default_rng(0).integers(100, 140, (6000, 8000), dtype=np.uint8)  # 48 MP, faint noise
    assert not detect(big, CHESS).found
    assert not detect(big, "circles:4x3:1cm").found
    budget = {"findChessboardCorners": CLASSIC_PIXELS, "findChessboardCornersSB": SB_PIXELS,
              "findCirclesGrid": CIRCLES_PIXELS}
    assert {n for n, _ in seen} == set(budget)
    assert all(px <= budget[n] for n, px in seen), seen


@pytest.mark.parametrize("s", [5, 12.5])
def test_large_image_found_with_full_resolution_accuracy(left_scan, s):
    """left01 scaled up 5x and 12.5x (8000 x 6000): found on a reduced copy, the corners refined on
    the full image agree with those of the original, scaled, to a fraction of a pixel."""
    src = cv2.imread(str(LEFT[0]), cv2.IMREAD_GRAYSCALE)
    big = cv2.resize(src, (round(640 * s), round(480 * s)), interpolation=cv2.INTER_CUBIC)
    d = detect(big, CHESS)
    assert d.found and d.canonical and d.method == f"findChessboardCorners (1/{3 if s == 5 else 7} scale)"
    expect = (left_scan.detections[LEFT[0].name].points + 0.5) * s - 0.5  # pixel-centre scaling
    err = np.linalg.norm(d.points - expect, axis=1)
    # measured: median 0.05 / 0.12 px, largest 0.25 / 0.59 px of the scaled image (0.05 px of the
    # original at most): the edge-model fit runs where the squares are at most 60 px wide, so it
    # sees the same part of a square at any resolution; the residue is the resampling (cubic up,
    # area down) and cornerSubPix's start
    assert np.median(err) < 0.05 * s and err.max() < 0.1 * s
    if s == 5:  # the same corners as a detection at full resolution (SB on the whole image, refined)
        full = _full_resolution_sb(big)
        assert np.abs(d.points - full).max() < 0.05


def _full_resolution_sb(gray):
    from planecal.targets.detect import _dark_first, _right_handed, _sb, _subpix

    pts = _sb(gray, CHESS)
    pts, _, _ = _subpix(gray, pts, CHESS)
    pts, _ = _right_handed(pts, CHESS)
    return pts[::-1].copy() if _dark_first(gray, pts, CHESS) else pts


def test_large_rendered_board_accuracy(rng):
    """A board rendered at 2560 x 1920 with known corners: the coarse-to-fine corners are as accurate
    as on a small image (the rendering test of test_detect.py: RMS 0.03 px)."""
    from test_detect import _noisy, _render, _view

    t = parse_target("chessboard:9x6:30mm")
    H, size = _view(t, (0.3, -0.2, 0.4), 480.0, f=2400.0, size=(2560, 1920))
    truth = apply_homography(H, t.object_points()[:, :2])
    img = _noisy(_render(H, size, t, S=2), rng, 2.0)
    d = detect(img, t)
    assert d.found and d.canonical and "scale" in d.method
    err = np.linalg.norm(d.points - truth, axis=1)
    rms = np.sqrt(np.mean(err**2))
    assert rms < 0.06 and err.max() < 0.15  # measured: RMS 0.02 px, largest 0.05 px


def test_large_circle_grid_centres_refined_on_the_full_image(rng):
    from test_detect import _noisy, _render, _view

    t = parse_target("acircles:4x7:20mm")
    H, size = _view(t, (0.2, -0.15, 0.3), 520.0, f=2000.0, size=(1920, 1440))  # 2.8 MP: found at 1/2 scale
    truth = apply_homography(H, t.object_points()[:, :2])
    img = _noisy(_render(H, size, t, S=2), rng, 1.0)
    d = detect(img, t)
    assert d.found and d.method.endswith("(1/2 scale)")
    err = np.abs(d.points - truth).max()
    assert err < 0.3, err  # measured 0.13 px (the ellipse-centre bias of a tilted circle is ~0.1 px here)


# ------------------------------------------------------------------------------------ inputs
def test_folder_video_and_files_give_the_same_views(tmp_path, left_scan):
    folder = tmp_path / "shots"
    folder.mkdir()
    for f in LEFT[:4]:
        shutil.copy(f, folder / f.name)
    video = write_video(tmp_path / "take.mkv", [cv2.imread(str(f)) for f in LEFT[:4]], "FFV1")  # lossless
    by_folder = detect_images(folder, CHESS, min_views=1, jobs=2)
    assert by_folder.names == [f.name for f in LEFT[:4]]
    scan = scan_images([video], CHESS, jobs=2)
    assert list(scan.detections) == [f"frame{i:06d}" for i in range(4)]
    assert scan.frames == {f"frame{i:06d}": i for i in range(4)} and scan.paths["frame000002"] == video
    for i, f in enumerate(LEFT[:4]):
        ref = left_scan.detections[f.name].points
        confirm_equal(by_folder.views[i].image_points, ref, atol=0, what=f"{f.name} from the folder")
        # FFV1 stores YUV: grey levels can differ by 1 from the JPEG's, the corners by a few 1e-3 px
        confirm_equal(scan.detections[f"frame{i:06d}"].points, ref, atol=0.02, what=f"frame {i}")
    every = scan_images([video], CHESS, every=3, jobs=0)
    assert list(every.detections) == ["frame000000", "frame000003"]


def test_workers_and_in_process_agree(left_scan):
    scan = scan_images(LEFT[:5], CHESS, jobs=2)
    for f in LEFT[:5]:
        a, b = scan.detections[f.name], left_scan.detections[f.name]
        assert a.method == b.method and a.canonical == b.canonical
        confirm_equal(a.points, b.points, atol=0, what=f.name)


def test_progress_in_input_order_with_workers(tmp_path):
    calls = []
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"garbage")
    files = [LEFT[0], bad, LEFT[1], LEFT[2]]
    scan_images(files, CHESS, jobs=3, progress=lambda *a: calls.append(a), warn=lambda m: None)
    assert [c[:3] for c in calls] == [(0, 4, "left01.jpg"), (1, 4, "bad.jpg"), (2, 4, "left02.jpg"),
                                      (3, 4, "left03.jpg")]
    assert [c[3] for c in calls] == [True, False, True, True]


def test_ten_bit_data_in_a_sixteen_bit_png_is_detected(tmp_path, left_scan):
    """Stored in the low 10 bits of 16: OpenCV's 8-bit read keeps 4 grey levels, planecal all of them."""
    src = cv2.imread(str(LEFT[0]), cv2.IMREAD_GRAYSCALE).astype(np.uint16)
    ten = src * 4 + 3  # 3 .. 1023
    path = tmp_path / "ten_bit.png"
    cv2.imwrite(str(path), ten)
    assert len(np.unique(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE))) <= 4
    obs = detect_images([path], CHESS, min_views=1, jobs=0)
    # the same image up to the range scaling: the same corners
    confirm_equal(obs.views[0].image_points, left_scan.detections[LEFT[0].name].points, atol=0.01,
                  what="10-bit PNG vs the 8-bit JPEG")


def test_huge_png_header_is_skipped_with_a_warning(tmp_path):
    huge = tmp_path / "huge.png"
    huge.write_bytes(huge_png())
    messages = []
    obs = detect_images([*LEFT[:3], huge], CHESS, warn=messages.append, jobs=2)
    assert len(obs) == 3 and obs.skipped == ["huge.png"]
    assert len(messages) == 1 and "huge.png claims 60000x60000 pixels" in messages[0] and "skipped" in messages[0]
    with pytest.warns(UserWarning, match="huge.png"):
        scan = scan_images([huge], CHESS, jobs=0)
    assert scan.unreadable == ["huge.png"] and scan.not_found == []


# ------------------------------------------------------------------------------------ messages
def test_all_unreadable_says_so_without_the_pattern_hint(tmp_path):
    files = []
    for i in range(3):
        f = tmp_path / f"img{i}.jpg"
        f.write_bytes(b"\xff\xd8 not really")
        files.append(f)
    with pytest.raises(DetectionError) as info:
        detect_images(files, CHESS, warn=lambda m: None, jobs=0)
    err = info.value
    assert err.message.startswith("none of the 3 image(s) could be read")
    assert "inner corners" not in err.hint and "min_views" not in err.hint
    assert "OpenCV can read" in err.hint


def test_unreadable_and_not_found_are_told_apart(tmp_path):
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"garbage")
    scan = scan_images([LEFT[0], bad, REGULAR / "image00000.jpg"], CHESS, warn=lambda m: None, jobs=0)
    assert scan.unreadable == ["bad.jpg"] and scan.not_found == ["image00000.jpg"]
    with pytest.raises(DetectionError) as info:
        scan.observations(min_views=2)
    hint = info.value.hint
    assert "count inner corners" in hint  # a readable image without the board: the pattern may be wrong
    assert "min_views=1" in hint and "left01.jpg" in hint  # the argument that lowers the requirement


def test_too_few_views_when_every_image_shows_the_board():
    with pytest.raises(DetectionError) as info:
        detect_images(LEFT[:2], CHESS, jobs=0)
    err = info.value
    assert err.message == "target chessboard:9x6:30mm found in 2 of 2 image(s), at least 3 needed"
    assert "inner corners" not in err.hint
    assert "min_views=2" in err.hint and "add images" in err.hint


def test_video_without_the_board(tmp_path):
    grey = [np.full((240, 320, 3), 90 + 10 * i, np.uint8) for i in range(4)]
    video = write_video(tmp_path / "empty.avi", grey)
    with pytest.raises(DetectionError) as info:
        detect_images([video], CHESS, min_views=1, jobs=2)
    assert "found in 0 of 4 image(s)" in info.value.message and "frame000003" in info.value.message


def test_a_detection_of_part_of_the_target_is_a_view_of_its_points(left_scan):
    """The extension point for targets seen in part (point ids): the view holds those points only."""
    import dataclasses

    from planecal.targets import ImageScan

    full = left_scan.detections[LEFT[0].name]
    ids = np.array([0, 1, 9, 10, 20, 33, 52])
    part = dataclasses.replace(full, points=full.points[ids], ids=ids)
    scan = ImageScan(CHESS, (640, 480), {"a": full, "b": part})
    obs = scan.observations(min_views=2)
    np.testing.assert_array_equal(obs.views[1].ids, ids)
    confirm_equal(obs.views[1].object_points, CHESS.object_points()[ids], atol=0, what="object points of the part")
    confirm_equal(obs.views[1].image_points, full.points[ids], atol=0, what="image points of the part")
    assert len(obs.views[0].ids) == 54
