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
