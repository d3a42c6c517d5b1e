"""planecal.models.camera.Camera validates what a camera is: one rule for every file and call."""

from __future__ import annotations

import numpy as np
import pytest

from planecal._errors import FileFormatError, InputError
from planecal.io.results import load
from planecal.models.camera import Camera

GOOD = [800.0, 805.0, 320.0, 240.0, 0.0]


@pytest.mark.parametrize("i, value, needle", [
    (0, np.nan, "fx"), (0, 0.0, "fx"), (0, -800.0, "fx"), (1, 0.0, "fy"), (1, np.inf, "fy"),
    (2, np.nan, "cx"), (4, np.inf, "skew"),
])
def test_bad_intrinsics_are_refused(i, value, needle):
    p = list(GOOD)
    p[i] = value
    with pytest.raises(InputError, match=needle):
        Camera("pinhole", p, (640, 480))


@pytest.mark.parametrize("size", [(0, 0), (-640, 480), (640, 0), (640.5, 480)])
def test_bad_image_sizes_are_refused(size):
    with pytest.raises(InputError, match="image size"):
        Camera("pinhole", GOOD, size)


def test_a_bad_camera_file_is_a_file_format_error(tmp_path):
    import json

    from planecal.io.opencv import INTRINSICS_FORMAT

    f = tmp_path / "c.json"
    f.write_text(json.dumps({"format": INTRINSICS_FORMAT, "version": 1, "model": "pinhole",
                             "params": [800, -1, 320, 240, 0], "image_size": [640, 480]}))
    with pytest.raises(FileFormatError, match="fy"):
        load(f)


def test_good_camera():
    cam = Camera("pinhole", GOOD, (640, 480))
    assert cam.image_size == (640, 480) and cam.params[0] == 800.0


def test_line_of_sight_protocol_is_what_the_measuring_cameras_offer():
    from planecal.geometry import Pose
    from planecal.models import Camera, LineOfSight, PosedCamera

    cam = PosedCamera(Camera("pinhole", np.array([500.0, 500.0, 320.0, 240.0, 0.0]), (640, 480)),
                      Pose(np.eye(3), np.array([0.0, 0.0, 5.0])))
    assert isinstance(cam, LineOfSight)
    o, d, ok = cam.rays(np.array([[320.0, 240.0]]))
    np.testing.assert_allclose(o, [[0.0, 0.0, -5.0]])
    np.testing.assert_allclose(d, [[0.0, 0.0, 1.0]])
    assert ok.all() and not isinstance(cam.camera, LineOfSight)  # a camera without a pose has no world rays
