"""planecal.cli.images: rectify refuses a rig file whose two cameras stand in one place."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from .conftest import refused


def _stereo_file(path, T, units):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("camera1", "left")
    fs.write("camera2", "right")
    K = np.array([[60.0, 0.0, 32.0], [0.0, 60.0, 24.0], [0.0, 0.0, 1.0]])
    for i in (1, 2):
        fs.write(f"image_width{i}", 64)
        fs.write(f"image_height{i}", 48)
        fs.write(f"K{i}", K)
        fs.write(f"D{i}", np.zeros((1, 5)))
    fs.write("R", np.eye(3))
    fs.write("T", np.asarray(T, dtype=np.float64).reshape(3, 1))
    if units:
        fs.write("units", units)
    fs.release()
    return path


@pytest.mark.parametrize("T, units, words", [
    ([1e-9, 0.0, 0.0], "mm", "are 1e-09 mm apart, less than the 0.1 mm a stereo pair needs: the direction of their "
                             "baseline is undetermined and Q's 1/baseline entry would be 1e+09"),
    ([0.0, 0.0, 0.0], None, "are 0 apart, less than the 0.0001 a stereo pair needs"),  # no unit: taken as metres
    ([5e-5, 0.0, 0.0], "m", "are 5e-05 m apart, less than the 0.0001 m"),
])
def test_rectify_refuses_a_baseline_of_about_zero_and_writes_nothing(tmp_path, T, units, words):
    rig = _stereo_file(tmp_path / "stereo.yml", T, units)
    images = []
    for n in ("left01.png", "right01.png"):
        cv2.imwrite(str(tmp_path / n), np.zeros((48, 64), np.uint8))
        images.append(tmp_path / n)
    out = tmp_path / "rect"
    err = refused("rectify", rig, "--cameras", "left,right", *images, "-o", out,
                  needles=(f"error: cameras left and right of {rig} {words}", "hint: check the rig's translation (T)"))
    assert len(err.strip().splitlines()) == 2 and not out.exists()
    # the ROS stereo export rectifies the pair too
    refused("export", rig, "--format", "ros", "--units", units or "mm", "-o", tmp_path / "ros",
            needles=("cameras left and right of", "apart, less than"))
    assert not (tmp_path / "ros").exists()
