"""planecal.io.maps: the files of maps and rectifications."""

from __future__ import annotations

import cv2
import numpy as np

from planecal import Camera
from planecal.geometry import Pose
from planecal.io import CameraRig, rectify
from planecal.io.maps import write_rectification


def test_rectification_yml_records_the_unit_of_its_baseline(tmp_path):
    """P2[0, 3] and Q are in the rig's unit (mm from rig.json, m from a camchain); the file said neither."""
    cam = Camera("opencv5", [600.0, 601.0, 320.0, 240.0, 0.0, -0.1, 0.01, 0.0, 0.0, 0.0], (640, 480))
    for units, t in (("mm", -100.0), ("m", -0.1)):
        rig = CameraRig({"a": cam, "b": cam}, {"a": Pose.identity(), "b": Pose(np.eye(3), np.array([t, 0.0, 0.0]))},
                        "a", units)
        (tmp_path / units).mkdir()
        path = write_rectification(tmp_path / units, rectify(rig, "a", "b"), units=units)
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        assert fs.getNode("units").string() == units
        assert abs(fs.getNode("P2").mat()[0, 3] / fs.getNode("P2").mat()[0, 0] - t) < 1e-9 * abs(t)
        fs.release()
    rect = rectify(CameraRig(rig.cameras, rig.cam_from_ref, "a", None), "a", "b")
    fs = cv2.FileStorage(str(write_rectification(tmp_path, rect)), cv2.FILE_STORAGE_READ)
    assert fs.getNode("units").empty()  # a rig of no recorded unit: nothing claimed
    fs.release()
