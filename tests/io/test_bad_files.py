"""Files of the wrong kind, truncated or damaged, given to every reader (eighth round, r8-badfiles)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import planecal
from planecal import Camera, Observations, RigObservations
from planecal._errors import FileFormatError, InputError
from planecal._util import read_json
from planecal.io.opencv import read_opencv
from planecal.io.results import read_intrinsics


def _intrinsics(tmp_path, **extra):
    cam = Camera("pinhole", [800.0, 800.0, 320.0, 240.0, 0.0], (640, 480))
    d = {"format": "planecal-intrinsics", "version": 1, **cam.to_dict(), **extra}
    f = tmp_path / "k.json"
    f.write_text(json.dumps(d))
    return f


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_as_input_is_named_a_fifo_and_never_opened(tmp_path):
    """A FIFO (e.g. ``<(cat camera.json)``) was "no such file" to every reader. It is named, and never
    opened (no writer: an open would block the test forever)."""
    fifo = tmp_path / "cam.json"
    os.mkfifo(fifo)
    readers = (read_json, planecal.load, Observations.load, RigObservations.load, read_intrinsics,
               planecal.load_camera, read_opencv)
    for read in readers:
        with pytest.raises(FileFormatError, match=r"cam.json is a FIFO \(named pipe\), not a regular file") as e:
            read(fifo)
        assert "no such file" not in str(e.value), read
    with pytest.raises(FileFormatError, match="no such file"):
        planecal.load(tmp_path / "missing.json")


def test_a_device_as_input_is_named(tmp_path):
    if not os.path.exists("/dev/null"):
        pytest.skip("no /dev/null")
    with pytest.raises(FileFormatError, match="/dev/null is a character device, not a regular file"):
        planecal.load("/dev/null")


@pytest.mark.parametrize("version", [99, "1", None, 2])
def test_an_intrinsics_file_of_another_version_is_refused(tmp_path, version):
    """Every planecal file checks its version; an intrinsics file of version 99 was read (and exported)."""
    f = _intrinsics(tmp_path, version=version)
    for read in (planecal.load, read_intrinsics, planecal.load_camera):
        with pytest.raises(FileFormatError, match=f"unsupported planecal-intrinsics version {version!r}"):
            read(f)
    assert planecal.load(_intrinsics(tmp_path)).params == pytest.approx(np.array([800.0, 800.0, 320.0, 240.0, 0.0]))
    assert issubclass(FileFormatError, InputError)


@pytest.mark.parametrize("text, needle", [
    ("", "k.json is empty"),
    ("  \n", "k.json is empty"),
    ("%YAML:1.0\n---\nK: 1\n", "k.json: not valid JSON: it begins '%YAML:1.0', and planecal's files are JSON objects"),
    ('[[camera]]\nname = "z"\n', "k.json: not valid JSON: it begins '[[camera]]'"),
    ('{"format": "planecal-observations", "views": [{"name": "a"', "the file ends in the middle of the document"),
    ("null", "expected a JSON object at the top level, got null"),
    ("[1, 2]", "expected a JSON object at the top level, got a list of 2 item(s)"),
    ("5", "expected a JSON object at the top level, got a number (5)"),
    ('"camera.json"', "expected a JSON object at the top level, got a string ('camera.json')"),
])
def test_a_file_that_is_no_json_object_says_what_it_is(tmp_path, text, needle):
    """Empty, YAML, TOML, truncated and non-object files said "not valid JSON (line 1: Expecting value)" (or,
    through planecal.load, "not a file planecal reads"): every reader now names what the file is."""
    f = tmp_path / "k.json"
    f.write_text(text)
    for read in (read_json, planecal.load, Observations.load, RigObservations.load):
        if read is planecal.load and text.startswith("%YAML"):
            continue  # (an OpenCV YAML file to planecal.load is read as one)
        with pytest.raises(FileFormatError, match=None) as e:
            read(f)
        assert needle in str(e.value), (read, str(e.value))


def test_a_binary_file_is_not_text(tmp_path):
    f = tmp_path / "img.json"
    f.write_bytes(b"\xff\xd8\xff\xe0" + bytes(range(256)))
    with pytest.raises(FileFormatError, match=r"img.json: not a text file \(byte 0xff at offset 0 is not UTF-8\)"):
        Observations.load(f)


def test_a_file_of_another_planecal_kind_is_named(tmp_path):
    """``calibrate camera.json`` said "format is 'planecal-camera', expected 'planecal-observations'" (no hint)."""
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"format": "planecal-camera", "version": 1}))
    with pytest.raises(FileFormatError) as e:
        Observations.load(f)
    assert str(e.value).startswith(f"{f} is a camera calibration result (planecal-camera), not an observations file "
                                   "of one camera")
    assert "planecal detect" in e.value.hint
    f.write_text(json.dumps({"format": "planecal-observations", "version": 1}))
    with pytest.raises(FileFormatError, match="is an observations file of one camera .planecal-observations., not a "
                                              "rig observations file") as e:
        RigObservations.load(f)
    assert "--camera NAME=IMAGES" in e.value.hint
    f.write_text(json.dumps({"format": "planecal-bogus", "version": 1}))
    with pytest.raises(FileFormatError, match="format is 'planecal-bogus', expected 'planecal-observations'"):
        Observations.load(f)


def test_image_and_3d_points_files_are_named_not_by_their_class(tmp_path):
    """``export pts.json`` / ``undistort pts.json`` / ``measure --camera pts.json`` said "pts.json is a ImagePoints"."""
    from planecal.io.readers import load_camera

    f = tmp_path / "pts.json"
    f.write_text(json.dumps({"format": "planecal-image-points", "version": 1, "points": [[[1.0, 2.0]], [[3.0, 4.0]]]}))
    with pytest.raises(InputError, match="pts.json is an image points file .planecal-image-points") as e:
        load_camera(f)
    assert "ImagePoints" not in str(e.value)


def test_a_key_twice_in_one_object_is_refused(tmp_path):
    """Two "params" in a camera (or two "format"s) were read silently as the last one; another JSON reader may
    take the first. The YAML manifests already refused a key given twice."""
    f = tmp_path / "k.json"
    f.write_text('{"format": "planecal-intrinsics", "version": 1, "model": "pinhole", "image_size": [640, 480], '
                 '"params": [800, 800, 320, 240, 0], "params": [900, 900, 320, 240, 0]}')
    for read in (read_json, planecal.load, read_intrinsics):
        with pytest.raises(FileFormatError, match="k.json: the key 'params' appears twice in one object"):
            read(f)
    f.write_text('{"format": "planecal-observations", "version": 1, "views": [{"name": "a", "name": "b"}]}')
    with pytest.raises(FileFormatError, match="the key 'name' appears twice"):
        Observations.load(f)
    f.write_text('{"a": {"x": 1}, "b": {"x": 2}}')  # the same key in two objects is no duplicate
    assert read_json(f) == {"a": {"x": 1}, "b": {"x": 2}}


def test_load_observations_names_a_file_of_another_kind_without_saying_one_camera(tmp_path):
    """load_observations reads both kinds; a camera result was 'not an observations file of one camera'."""
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"format": "planecal-camera", "version": 1}))
    with pytest.raises(FileFormatError, match=r"c.json is a camera calibration result \(planecal-camera\), not an "
                                              r"observations file \(of one camera or of a rig\)"):
        planecal.load_observations(f)


_OPENCV_HEAD = ("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"
                "   cols: 3\n   dt: d\n   data: [ 800., 0., 320., 0., 800., 240., 0., 0., 1. ]\n")


def test_an_opencv_file_cut_short_is_named_not_an_internal_error(tmp_path):
    """An OpenCV YAML cut after 'distortion_coefficients:' raised cv2.error from the reader's own message code
    (an "internal error", exit 1); one cut inside a matrix raised SystemError in read_rectification
    (``planecal show``)."""
    from planecal.io.results import read_rectification

    f = tmp_path / "cam.yml"
    f.write_text(_OPENCV_HEAD + "distortion_coefficients:")
    with pytest.raises(FileFormatError, match="cam.yml: distortion_coefficients is not a matrix .rows, cols, "
                                              "data.; a file cut short after the key reads so"):
        planecal.load(f)
    assert read_rectification(f) is None
    f.write_text(_OPENCV_HEAD + "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
                 "   data: [ -0.2, 0.08, 0.001")
    assert read_rectification(f) is None  # (was SystemError: <class 'cv2.FileStorage'> returned a result ...)
    with pytest.raises(FileFormatError, match="cam.yml: not a readable OpenCV YAML/XML file"):
        planecal.load(f)
    f.write_text(_OPENCV_HEAD + "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
                 "   data: [ -0.2, 0.08, 0.001, 0.0, 0.3 ]\n")
    assert planecal.load(f).params[5] == pytest.approx(-0.2)


def test_the_result_readers_name_a_file_of_another_kind():
    """r8-badfiles left: TwoPlaneCamera, RigResult and CalibrationResult said 'format is X, expected Y' without
    what either is, nor how to read the file (the two-plane hint named a CalibrationResult.load that does not
    exist)."""
    import planecal
    from planecal.solvers.rig import RigResult
    from planecal.solvers.twoplane import TwoPlaneCamera

    for cls, fmt, want in ((TwoPlaneCamera, "planecal-camera", "x.json: format is 'planecal-camera' (a camera "
                            "calibration result), expected 'planecal-twoplane' (a two-plane camera model)"),
                           (RigResult, "planecal-observations", "x.json: format is 'planecal-observations' (an "
                            "observations file of one camera), expected 'planecal-rig' (a rig calibration result)"),
                           (planecal.CalibrationResult, "planecal-rig", "x.json: format is 'planecal-rig' (a rig "
                            "calibration result), expected 'planecal-camera' (a camera calibration result)")):
        with pytest.raises(planecal.FileFormatError) as info:
            cls.from_dict({"format": fmt, "version": 1}, "x.json")
        assert info.value.message == want and "planecal.load reads every planecal file" in info.value.hint
