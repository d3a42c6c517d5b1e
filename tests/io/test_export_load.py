"""OpenCV YAML export (read back with cv2.FileStorage), intrinsics JSON, planecal.io.load."""

from __future__ import annotations

import cv2
import pytest

from planecal import Camera, FileFormatError, InputError, OutputExistsError
from planecal.io.opencv import write_intrinsics_json, write_opencv_yaml
from planecal.io.readers import load_camera
from planecal.io.results import load
from planecal.models import from_paper_frame

from conftest import confirm_equal


def test_opencv_yaml_round_trip(tmp_path):
    cam = Camera("opencv5", [800.0, 805.0, 320.5, 240.25, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.01], (640, 480))
    path = write_opencv_yaml(tmp_path / "c.yml", cam, extra={"avg_reprojection_error": 0.25})
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    confirm_equal(fs.getNode("camera_matrix").mat(), cam.K, atol=0, what="camera_matrix")
    confirm_equal(fs.getNode("distortion_coefficients").mat().ravel(), cam.dist, atol=0, what="dist")
    assert int(fs.getNode("image_width").real()) == 640 and int(fs.getNode("image_height").real()) == 480
    assert fs.getNode("avg_reprojection_error").real() == 0.25
    fs.release()
    with pytest.raises(OutputExistsError):
        write_opencv_yaml(path, cam)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yml"]  # no temporary left behind


def test_photogrammetric_model_is_refitted_for_opencv(tmp_path):
    # Zhang Y-J Table 2 camera with its principal point (652.12, 514.73) in pixels (the paper's
    # y0 = 514.73 is measured from the bottom edge: docs/conventions.md §3.3), so y0 = -514.73 here.
    # The spec reports the opencv5 re-fit k1 0.14498, p1 3.007e-3, p2 -2.927e-3 at 0.0034 px RMS.
    p = from_paper_frame(4426.135, 4418.137, 652.120, -514.730, -7.416e-9, -4.522e-15, 6.489e-7, 6.684e-7)
    cam = Camera("photogrammetric", p, (1300, 1030))
    path = write_opencv_yaml(tmp_path / "pg.yml", cam)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    d = fs.getNode("distortion_coefficients").mat().ravel()
    rms = fs.getNode("refit_rms_px").real()
    fs.release()
    assert rms < 0.01
    confirm_equal(d[0], 0.14498, rtol=2e-3, what="k1")
    confirm_equal(d[1], 1.81447, rtol=1e-2, what="k2")
    confirm_equal(d[2], 3.007e-3, rtol=2e-3, what="p1")
    confirm_equal(d[3], -2.927e-3, rtol=2e-3, what="p2")


def test_load_dispatches_on_format(tmp_path):
    cam = Camera("pinhole", [500.0, 500.0, 100.0, 80.0, 0.0], (200, 160))
    write_intrinsics_json(tmp_path / "i.json", cam, std={"fx": 1.0})
    back = load(tmp_path / "i.json")
    assert isinstance(back, Camera) and back.model == "pinhole"
    (tmp_path / "x.json").write_text('{"format": "something-else"}')
    with pytest.raises(FileFormatError, match="unknown format"):
        load(tmp_path / "x.json")
    (tmp_path / "y.json").write_text("{not json")
    with pytest.raises(FileFormatError, match="not valid JSON"):
        load(tmp_path / "y.json")
    with pytest.raises(FileFormatError, match="no such file"):
        load(tmp_path / "missing.json")


def test_round_trips_keep_the_camera_and_its_model(tmp_path):
    """COLMAP, ROS and Kalibr read a pinhole back as opencv5 (plumb_bob, pinhole-radtan zeros) and an
    opencv5 with k3 as opencv8 (FULL_OPENCV): the same pixels, but `load(export(cam)) != cam` and three
    zero terms printed. Every importer now gives the smallest model that holds the file's numbers
    (OpenCV's planecal_model, where it is exact, first), so an exact export loads back equal."""
    from planecal.io.writers import export

    cams = [Camera("pinhole", [500.0, 501.0, 319.5, 239.5, 0.0], (640, 480)),
            Camera("opencv5", [800.0, 805.0, 320.25, 240.5, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.0], (640, 480)),
            Camera("opencv5", [800.0, 805.0, 320.25, 240.5, 0.0, -0.2, 0.05, 1e-3, -2e-3, 0.01], (640, 480)),
            Camera("opencv8", [700.0, 702.0, 330.0, 250.0, 0.0, 0.1, -0.02, 1e-3, 2e-3, 0.001, 0.05, 0.001, 1e-4],
                   (640, 480)),
            Camera("opencv12", [700.0, 702.0, 330.0, 250.0, 0.0, 0.1, -0.02, 1e-3, 2e-3, 0.001, 0.05, 0.001, 1e-4,
                                1e-3, -1e-3, 2e-3, 1e-4], (640, 480))]
    names = {"opencv": "c.yml", "colmap": "cameras.txt", "ros": "c.yaml", "mrcal": "c.cameramodel",
             "kalibr": "camchain.yaml"}
    exact = 0
    for i, cam in enumerate(cams):
        for fmt, name in names.items():
            notes = []
            try:
                path = export(cam, fmt, tmp_path / f"{i}_{name}", notes=notes)[0]
            except InputError:  # (no exact form: Kalibr's radtan has no k3, ROS no thin prism)
                continue
            if notes:  # a re-fit: another camera by design
                continue
            back = load_camera(path)
            assert back.model == cam.model and back == cam, (fmt, cam.model, back.model)
            exact += 1
    assert exact == 20  # (pinhole and opencv5 without k3 in all 5, with k3 4, opencv8 4, opencv12 2)
