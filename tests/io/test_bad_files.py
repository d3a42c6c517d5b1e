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
