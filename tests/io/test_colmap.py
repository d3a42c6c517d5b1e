"""COLMAP cameras.txt: every COLMAP model of the registry round-trips; COLMAP's half-pixel convention."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import Camera, FileFormatError, InputError
from planecal.io import CameraRig, load, load_camera
from planecal.io.colmap import PIXEL_OFFSET, read_colmap_cameras, write_colmap_cameras
from planecal.models import foreign_models, get_model

from conftest import confirm_equal


def _camera_of_form(model, form, seed):
    m = get_model(model)
    p = m.default_params(500.0 + seed, 501.0, 319.5, 239.5)
    for j, n in enumerate(form.params):
        if n not in ("fx", "fy", "cx", "cy"):
            p[m.index(n)] = 1e-3 * (j + 1) * (-1) ** j
    return Camera(model, p, (640, 480))


def test_every_colmap_model_of_the_registry_round_trips(tmp_path):
    """PINHOLE, OPENCV, FULL_OPENCV, and whatever other models register (OPENCV_FISHEYE ...)."""
    forms = foreign_models("colmap")
    assert {"PINHOLE", "OPENCV", "FULL_OPENCV"} <= {f.name for _, f in forms}
    cams = {f.name: _camera_of_form(m, f, i) for i, (m, f) in enumerate(forms)}
    path = write_colmap_cameras(tmp_path / "cameras.txt", cams)
    lines = [ln.split() for ln in path.read_text().splitlines() if not ln.startswith("#")]
    assert [ln[1] for ln in lines] == list(cams)
    back = read_colmap_cameras(path)
    assert isinstance(back, CameraRig) and back.cam_from_ref is None
    for i, (name, cam) in enumerate(cams.items(), start=1):
        got = back.camera(str(i))
        assert got.model == cam.model, name
        confirm_equal(got.params, cam.params, atol=1e-12, what=name)
        # COLMAP's principal point is planecal's + 0.5 (its (0, 0) is the image corner)
        assert float(lines[i - 1][6]) == pytest.approx(cam.params[2] + PIXEL_OFFSET, abs=1e-12)
    assert isinstance(load(path), CameraRig)
    k = list(cams).index("OPENCV") + 1  # COLMAP camera ids count from 1
    confirm_equal(load_camera(f"{path}:{k}").params, cams["OPENCV"].params, atol=1e-12, what=f"cameras.txt:{k}")


def test_opencv5_with_k3_goes_to_full_opencv(tmp_path):
    cam = Camera("opencv5", [500, 500, 320, 240, 0, -0.1, 0.01, 1e-3, 1e-3, 0.02], (640, 480))
    path = write_colmap_cameras(tmp_path / "cameras.txt", {"c": cam})
    assert " FULL_OPENCV 640 480 " in path.read_text()
    back = load_camera(path)
    confirm_equal(back.project(np.array([0.4, 0.3, 1.0])), cam.project(np.array([0.4, 0.3, 1.0])), atol=1e-9,
                  what="projection")


def test_a_colmap_file_is_read(tmp_path):
    f = tmp_path / "cameras.txt"
    f.write_text("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                 "1 PINHOLE 3072 2304 2559.81 2559.81 1536 1152\n")
    cam = load_camera(f)
    assert cam.model == "pinhole" and cam.image_size == (3072, 2304)
    confirm_equal(cam.params[:4], [2559.81, 2559.81, 1535.5, 1151.5], atol=1e-12, what="params")


def test_refusals(tmp_path):
    f = tmp_path / "cameras.txt"
    f.write_text("1 SIMPLE_RADIAL 640 480 500 320 240 0.1\n")
    with pytest.raises(FileFormatError, match="colmap model 'SIMPLE_RADIAL' is not one planecal reads") as e:
        read_colmap_cameras(f)
    assert "OPENCV" in e.value.hint
    f.write_text("1 OPENCV 640 480 500 500 320 240 0.1\n")
    with pytest.raises(FileFormatError, match="line 1: COLMAP's OPENCV has 8 parameters"):
        read_colmap_cameras(f)
    skewed = Camera("pinhole", [500.0, 500.0, 320.0, 240.0, 0.6], (640, 480))
    with pytest.raises(InputError, match="colmap has no exact form.*skew 0.6"):
        write_colmap_cameras(tmp_path / "s.txt", {"s": skewed})
    assert not (tmp_path / "s.txt").exists()


def test_a_width_that_is_no_whole_number_is_named_by_its_line(tmp_path):
    """It was 'not a file planecal reads': the sniffing took only whole numbers as a COLMAP width."""
    import planecal

    f = tmp_path / "cameras.txt"
    f.write_text("# Camera list\n1 PINHOLE 640.5 480 500 500 320 240\n")
    with pytest.raises(FileFormatError) as e:
        planecal.load(f)
    assert e.value.message == f"{f}, line 2: WIDTH and HEIGHT must be whole numbers of pixels, got 640.5 480"


def test_numpy_numbers_in_a_camera_message_are_plain():
    with pytest.raises(InputError) as e:
        Camera("pinhole", [500.0, 500.0, 320.0, 240.0, 0.0], (np.float64(640.7), np.float64(480.0)))
    assert "got (640.7, 480.0)" in e.value.message and "np.float64" not in e.value.message
