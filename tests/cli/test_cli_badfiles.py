"""Every file-reading command given files of the wrong kind, truncated or damaged (eighth round, r8-badfiles).

Each refusal: exit 2, one ``error:`` line naming the file and the problem, no traceback, nothing written.
"""

from __future__ import annotations

import json
import os

import pytest

from .conftest import refused


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_as_input_is_named_by_every_command_and_nothing_blocks(tmp_path):
    """``show <(cat camera.json)`` (a pipe) and a FIFO said "no such file"; nothing opens it (it would block)."""
    fifo = tmp_path / "in.json"
    os.mkfifo(fifo)
    out = tmp_path / "o.json"
    for args in (("show", fifo), ("calibrate", fifo, "-o", out), ("calibrate-rig", fifo, "-o", out),
                 ("export", fifo, "--format", "opencv", "-o", tmp_path / "o.yml"), ("diff", fifo, fifo),
                 ("batch", fifo, "-o", tmp_path / "b")):
        err = refused(*args, needles=("in.json is a FIFO (named pipe), not a regular file",))
        assert "no such file" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.json"]


def test_an_intrinsics_file_of_another_version_is_not_exported(tmp_path):
    k = tmp_path / "k.json"
    k.write_text(json.dumps({"format": "planecal-intrinsics", "version": 99, "model": "pinhole",
                             "params": [800.0, 800.0, 320.0, 240.0, 0.0], "image_size": [640, 480]}))
    for args in (("show", k), ("export", k, "--format", "opencv", "-o", tmp_path / "k.yml")):
        refused(*args, needles=("k.json: unsupported planecal-intrinsics version 99 (this planecal reads 1)",))
    assert not (tmp_path / "k.yml").exists()


def test_files_of_the_wrong_kind_are_named_by_every_command(tmp_path):
    """A planecal file of another kind, a TOML manifest, an empty and a truncated file to the commands that read
    one JSON kind: each says what the file is (they said "format is ..., expected ..." or "not valid JSON (line 1:
    Expecting value)"), and ``export`` / ``measure`` of a points file no longer name a Python class."""
    cam = tmp_path / "camera.json"
    cam.write_text(json.dumps({"format": "planecal-camera", "version": 1}))
    toml = tmp_path / "m.toml"
    toml.write_text('[[camera]]\nname = "z"\ninputs = ["obs.json"]\n')
    empty = tmp_path / "e.json"
    empty.write_text("")
    pts = tmp_path / "pts.json"
    pts.write_text(json.dumps({"format": "planecal-image-points", "version": 1,
                               "points": [[[1.0, 2.0]], [[3.0, 4.0]]]}))
    out = tmp_path / "o.json"
    refused("calibrate", cam, "-o", out, needles=("camera.json is a camera calibration result (planecal-camera), "
                                                  "not an observations file of one camera", "hint: "))
    refused("calibrate-rig", toml, "-o", out, needles=("m.toml: not valid JSON: it begins '[[camera]]'",))
    for args in (("calibrate-twoplane", empty, "-o", out), ("show", empty),
                 ("export", empty, "--format", "json", "-o", out)):
        refused(*args, needles=("e.json is empty",))
    refused("export", pts, "--format", "json", "-o", out, needles=("pts.json is an image points file",))
    err = refused("measure", "--camera", pts, "--camera", pts, pts, needles=("pts.json is not a camera that can "
                                                                            "measure (it holds image points",))
    assert "ImagePoints" not in err
    assert not out.exists()


def test_a_toml_manifest_with_a_byte_order_mark_is_read(tmp_path):
    """Notepad's UTF-8 writes a BOM: the manifest was "not valid TOML (Invalid statement (at line 1, column 1))"
    (the JSON readers and the YAML manifests took it). Read without calibrating: the entry's input is missing."""
    from planecal.cli.batch import read_manifest

    m = tmp_path / "m.toml"
    m.write_bytes(b'\xef\xbb\xbf[[camera]]\r\nname = "z"\r\ninputs = ["obs.json"]\r\n')
    (entry,) = read_manifest(m)
    assert entry.name == "z"


def test_hints_quote_a_path_with_spaces_so_that_the_command_runs(tmp_path):
    """``export 'my obs/a b.json'`` hinted ``planecal calibrate my obs/a b.json -o camera.json`` (three words)."""
    folder = tmp_path / "my obs é"
    folder.mkdir()
    obs = folder / "a b.json"
    obs.write_text(json.dumps({"format": "planecal-observations", "version": 1, "image_size": [640, 480],
                               "views": []}))
    video = folder / "take 1.mp4"
    video.write_bytes(b"")
    cam = tmp_path / "k.json"
    cam.write_text(json.dumps({"format": "planecal-intrinsics", "version": 1, "model": "pinhole",
                               "params": [800.0, 800.0, 320.0, 240.0, 0.0], "image_size": [640, 480]}))
    err = refused("export", obs, "--format", "json", "-o", tmp_path / "o.json")
    assert f"hint: calibrate it first: planecal calibrate '{obs}' -o camera.json" in err, err
    err = refused("undistort", cam, video, "-o", tmp_path / "u")
    assert f"ffmpeg -i '{video}' frames/%06d.png" in err, err


def test_show_and_export_of_an_opencv_file_cut_short(tmp_path):
    """``show``/``export`` of a cut OpenCV YAML or XML was "internal error: ... cv2.FileStorage ..." (exit 1)."""
    head = ("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"
            "   cols: 3\n   dt: d\n   data: [ 800., 0., 320., 0., 800., 240., 0., 0., 1. ]\n")
    a = tmp_path / "a.yml"
    a.write_text(head + "distortion_coefficients:")
    b = tmp_path / "b.yml"
    b.write_text(head + "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.2,")
    c = tmp_path / "c.xml"
    c.write_text('<?xml version="1.0"?>\n<opencv_storage>\n<image_width>640</image_width>\n<camera_matrix type_id="op')
    for f, needle in ((a, "a.yml: distortion_coefficients is not a matrix"), (b, "b.yml: not a readable OpenCV"),
                      (c, "c.xml: not a readable OpenCV")):
        refused("show", f, needles=(needle,))
        refused("export", f, "--format", "json", "-o", tmp_path / "o.json", needles=(needle,))
    assert not (tmp_path / "o.json").exists()
