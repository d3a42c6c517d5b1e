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


def test_maps_larger_than_the_pixel_limit_are_refused_before_any_allocation(tmp_path, monkeypatch):
    """A camera file with image_size 100000 x 100000 ended in a MemoryError (37 GiB) after the first maps;
    the maps are bounded by the decoder's limit (PLANECAL_MAX_IMAGE_PIXELS), for rectify too."""
    import json

    cam = tmp_path / "big.json"
    cam.write_text(json.dumps({"format": "planecal-intrinsics", "version": 1, "model": "pinhole",
                               "params": [500.0, 500.0, 320.0, 240.0, 0.0], "image_size": [100000, 100000]}))
    cv2.imwrite(str(tmp_path / "a.png"), np.zeros((48, 64), np.uint8))
    out = tmp_path / "und"
    refused("undistort", cam, tmp_path / "a.png", "-o", out,
            needles=(f"error: {cam}: images of 100000 x 100000 px (1e+04 MP) are larger than the limit of 268.4 MP "
                     "(PLANECAL_MAX_IMAGE_PIXELS)",))
    assert not out.exists()
    rig = _stereo_file(tmp_path / "stereo.yml", [100.0, 0.0, 0.0], "mm")
    images = []
    for n in ("left01.png", "right01.png"):
        cv2.imwrite(str(tmp_path / n), np.zeros((48, 64), np.uint8))
        images.append(tmp_path / n)
    monkeypatch.setenv("PLANECAL_MAX_IMAGE_PIXELS", "1000")
    refused("rectify", rig, "--cameras", "left,right", *images, "-o", out,
            needles=("camera left images of 64 x 48 px (0.003072 MP) are larger than the limit of 0.001 MP",))
    assert not out.exists()
