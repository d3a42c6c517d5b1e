"""planecal.io.points: the image-points and points3d files written, read back and read by
planecal.load; malformed entries refused with the camera and point named."""

from __future__ import annotations

import json

import numpy as np
import pytest

import planecal
from planecal import FileFormatError, InputError
from planecal.io.points import (
    ImagePoints,
    Points3D,
    read_image_points,
    read_points3d,
    write_image_points,
    write_points3d,
)
from planecal.solvers.measure import intersect_lines


def _pixels():
    rng = np.random.default_rng(7)
    a, b = rng.uniform(0, 640, (5, 2)), rng.uniform(0, 640, (5, 2))
    b[2] = np.nan  # camera 2 does not see point 2
    return [a, b]


def test_image_points_round_trip_through_the_file_and_load(tmp_path):
    path = tmp_path / "pts.json"
    pix = _pixels()
    write_image_points(path, pix, ids=[10, 11, 12, 13, 14])
    d = json.loads(path.read_text())
    assert d["format"] == "planecal-image-points" and d["points"][1][2] is None
    got, ids = read_image_points(path, 2)
    assert ids == [10, 11, 12, 13, 14]
    for g, p in zip(got, pix):
        np.testing.assert_array_equal(g, p)  # NaN where not seen, exact float round trip
    loaded = planecal.load(path)
    assert isinstance(loaded, ImagePoints) and loaded.ids == ids
    np.testing.assert_array_equal(loaded.points[0], pix[0])
    with pytest.raises(Exception, match="exists"):
        write_image_points(path, pix)


@pytest.mark.parametrize(("points", "needle", "error"), [
    ([[[1.0, 2.0]], [[1.0, "3"]]], "camera 2, point 0: expected two finite numbers", FileFormatError),
    ([[[1.0, 2.0]], [[1.0, True]]], "camera 2, point 0: expected two finite numbers", FileFormatError),
    ([[[1.0, 2.0]], [[1.0]]], "camera 2, point 0: expected [u, v] or null", FileFormatError),
    ([[[1.0, 2.0]], [[1.0, 2.0], [3.0, 4.0]]], "different numbers of points (1, 2)", InputError),
    ([[], []], "no image points", InputError),
])
def test_bad_image_points_are_refused_naming_the_entry(tmp_path, points, needle, error):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"format": "planecal-image-points", "version": 1, "points": points}))
    with pytest.raises(error) as e:
        read_image_points(path, 2)
    assert needle in e.value.message


def test_image_points_of_the_wrong_number_of_cameras(tmp_path):
    path = tmp_path / "pts.json"
    write_image_points(path, _pixels())
    with pytest.raises(InputError, match=r"image points of 2 camera\(s\) but 3 cameras were given") as e:
        read_image_points(path, 3)
    assert "one camera per list of points" in e.value.hint
    path.write_text(json.dumps({"format": "planecal-image-points", "version": 2, "points": []}))
    with pytest.raises(FileFormatError, match="unsupported planecal-image-points version 2"):
        read_image_points(path)


def test_points3d_round_trip_through_the_file_and_load(tmp_path):
    # two lines per point that meet at X, and a third point seen by one line only
    X = np.array([[0.0, 0.0, 100.0], [10.0, -5.0, 200.0], [1.0, 1.0, 50.0]])
    o = np.array([[[-50.0, 0, 0]] * 3, [[50.0, 0, 0]] * 3])
    d = X[None] - o
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    valid = np.ones((2, 3), bool)
    valid[1, 2] = False
    m = intersect_lines(o, d, valid, centres=o[:, 0])
    assert m.valid.tolist() == [True, True, False]
    path = tmp_path / "p3.json"
    write_points3d(path, m, ["left.json", "rig.json:right"], ids=["a", "b", "c"])
    raw = json.loads(path.read_text())
    assert raw["format"] == "planecal-points3d" and raw["points"][2] is None and raw["reason"][2]
    back = read_points3d(path)
    assert isinstance(planecal.load(path), Points3D)
    assert back.cameras == ["left.json", "rig.json:right"] and back.ids == ["a", "b", "c"]
    np.testing.assert_allclose(back.measurement.points[:2], X[:2], atol=1e-9)
    assert np.all(np.isnan(back.measurement.points[2]))
    assert back.measurement.valid.tolist() == m.valid.tolist()
    assert back.measurement.n_rays.tolist() == m.n_rays.tolist() and back.measurement.reason == m.reason
    np.testing.assert_array_equal(back.measurement.angle_deg[:2], m.angle_deg[:2])


def test_malformed_points3d_is_a_file_format_error(tmp_path):
    path = tmp_path / "p3.json"
    path.write_text(json.dumps({"format": "planecal-points3d", "version": 1, "valid": [True],
                                "points": [[1, 2, 3]], "distance": [0.1]}))
    with pytest.raises(FileFormatError, match="malformed planecal-points3d file"):
        read_points3d(path)
    path.write_text(json.dumps({"format": "planecal-points3d", "version": 1, "valid": [True, True],
                                "points": [[1, 2, 3]], "distance": [0.1, 0.2], "n_rays": [2, 2]}))
    with pytest.raises(FileFormatError, match="differ in length"):
        read_points3d(path)
