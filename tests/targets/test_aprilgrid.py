"""Kalibr's AprilGrid: Kalibr's numbering and frame, rendered and real views, bad descriptions."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest
from board_scenes import scenes

from planecal._errors import InputError
from planecal.targets import detect, parse_target

from conftest import DATA

SPEC = "aprilgrid:4x3:40mm:0.3"


def test_kalibr_numbering_and_frame():
    """GridCalibrationTargetAprilgrid's createGridPoints and the corner ids of its computeObservation."""
    t = parse_target("aprilgrid:2x2:1m:0.5")
    assert t.spec == "aprilgrid:2x2:1m:0.5" and t.n_points == 16 and (t.cols, t.rows) == (4, 4)
    obj = t.object_points()
    # the 2x2 figure of Kalibr's source: 0-1 2-3 on the bottom row (y = 0), 12-13 14-15 on top
    np.testing.assert_allclose(obj[[0, 1, 2, 3], 0], [0, 1, 1.5, 2.5])
    np.testing.assert_allclose(obj[[0, 4, 8, 12], 1], [0, 1, 1.5, 2.5])
    # tag t: corners (0,0), (s,0), (s,s), (0,s) at ids b, b+1, b+2C+1, b+2C (OpenCV order: (s,0), (0,0), (0,s), (s,s))
    np.testing.assert_array_equal(t.tag_corner_ids(), [[1, 0, 4, 5], [3, 2, 6, 7], [9, 8, 12, 13], [11, 10, 14, 15]])
    org = t.tag_origins()
    np.testing.assert_allclose(obj[t.tag_corner_ids()[:, 1], :2], org)


def test_rendered_views_every_visible_corner_with_its_id(rng):
    t = parse_target(SPEC)
    n_vis = 0
    polarities = set()
    for img, uv, vis, inv in scenes(t, rng, 6):
        d = detect(img, t)
        assert d.found
        err = np.linalg.norm(d.points - uv[d.ids], axis=1)
        assert err.max() < 0.5, f"a corner off by {err.max():.2f} px: a wrong id"
        # whole tags: a tag is visible when its four corners are
        tag_vis = vis[t.tag_corner_ids()].all(1)
        need = t.tag_corner_ids()[tag_vis].ravel()
        missing = sorted(set(need.tolist()) - set(d.ids.tolist()))
        assert not missing, f"corners of visible tags not found: {missing}"
        n_vis += len(need)
        polarities.add(inv)
    assert polarities == {False, True} and n_vis > 100


@pytest.mark.parametrize(
    "spec, words",
    [
        ("aprilgrid:6x6:88mm", "does not follow the syntax"),
        ("aprilgrid:6x6:88mm:zero", "is not a number"),
        ("aprilgrid:6x6:88mm:1.5", "spacing"),
        ("aprilgrid:30x30:88mm:0.3", "36h11 has 587"),
        ("aprilgrid:6x6:-3mm:0.3", "not a length"),
    ],
)
def test_bad_descriptions(spec, words):
    with pytest.raises(InputError) as e:
        parse_target(spec)
    assert words in e.value.message


REAL = Path(DATA) / "yac_aprilgrid_6x6"


def _yac(ts: str) -> np.ndarray:
    with open(REAL / "grid0" / f"{ts}.csv") as f:
        rows = list(csv.DictReader(f))
    return np.array([[float(r["kp_x"]), float(r["kp_y"]), 1000 * float(r["p_x"]), 1000 * float(r["p_y"])]
                     for r in rows])


def test_real_frames_agree_with_the_source():
    """Every point planecal reports has yac's board coordinates at that image point; most of yac's are found."""
    t = parse_target("aprilgrid:6x6:88mm:0.3")
    n_ref = n_match = 0
    dist = []
    for path in sorted((REAL / "cam0").glob("*.jpg")):
        ref = _yac(path.stem)
        d = detect(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), t)
        assert d.found, path.name
        obj = t.object_points()[d.ids, :2]
        dd = np.linalg.norm(d.points[:, None, :] - ref[None, :, :2], axis=2)
        j = dd.argmin(1)
        close = dd[np.arange(len(j)), j] < 2.0
        # where both have a corner, it is the same board point (no wrong id)
        np.testing.assert_allclose(obj[close], ref[j[close], 2:], atol=0.01)
        n_ref += len(ref)
        n_match += int(close.sum())
        dist.append(dd[np.arange(len(j)), j][close])
    assert n_match >= 0.95 * n_ref, (n_match, n_ref)
    assert np.median(np.concatenate(dist)) < 0.2


def test_a_grid_smaller_than_the_board_is_refused():
    """``aprilgrid:4x4`` asked of a 6x6 board: tags 0..15 are decoded, most where a 4x4 grid does not put
    them, and tags 16..35 too. The first row fits both layouts: it was taken alone, without a word (16 of the
    board's 144 corners per view). Now refused with the reason; the right size is found, and so is the
    6x6 board through a strongly distorting lens (whose tags a global homography also misplaces)."""
    from board_scenes import camera

    from planecal.models.camera import Camera
    from planecal.sim.render import front_view, render, truth

    big = parse_target("aprilgrid:6x6:30mm:0.3")
    obj = big.object_points()
    centre = 0.5 * (obj.min(0) + obj.max(0))
    rng = np.random.default_rng(5)
    pose = front_view(big, centre, 1.6 * np.ptp(obj[:, 0]), np.radians(20), 0.3, 0.2)
    img = render(big, camera(-0.1), pose, blur=0.5, noise=1.0, rng=rng)
    d = detect(img, "aprilgrid:4x4:30mm:0.3")
    assert not d.found and "not where a 4x4 grid puts them" in d.reason and "up to id 35" in d.reason, d.reason
    assert detect(img, big).found
    # kb4, 1280 x 800, f = 330 px: 7 of the 35 tags off a global homography by more than a fifth of a tag
    kb4 = Camera("kb4", np.array([330.0, 330.0, 639.5, 399.5, 0.0, 0.02, -0.01, 0.0, 0.0]), (1280, 800))
    pose = front_view(big, centre, 1.0 * np.ptp(obj[:, 0]), np.radians(30), 0.3, 0.2)
    d = detect(render(big, kb4, pose, blur=0.6, noise=1.0, rng=rng), big)
    uv = truth(big, kb4, pose)
    assert d.found and len(d.ids) >= 120 and np.abs(d.points - uv[d.ids]).max() < 0.2
