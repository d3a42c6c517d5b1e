"""planecal._util: atomic output (regular files only, symlinks written through), JSON reading,
argument validators."""

from __future__ import annotations

import json
import os
import socket
import stat

import numpy as np
import pytest

from planecal._errors import FileFormatError, InputError, OutputError, OutputExistsError
from planecal._util import (
    atomic_write_text,
    check_bool,
    check_finite,
    check_int,
    check_output_path,
    json_text,
    read_json,
    write_json,
)


# ----------------------------------------------------------------------------- atomic output
def test_new_and_existing_regular_files(tmp_path):
    p = tmp_path / "a.json"
    write_json(p, {"x": 1})
    assert json.loads(p.read_text()) == {"x": 1}
    with pytest.raises(OutputExistsError, match="exists"):
        write_json(p, {"x": 2})
    os.chmod(p, 0o640)
    write_json(p, {"x": 2}, force=True)
    assert json.loads(p.read_text()) == {"x": 2}
    assert stat.S_IMODE(p.stat().st_mode) == 0o640  # a replaced file keeps its permissions
    assert sorted(q.name for q in tmp_path.iterdir()) == ["a.json"]


def test_symlink_output_is_written_through_to_its_target(tmp_path):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "camera.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    with pytest.raises(OutputExistsError):
        atomic_write_text(link, "new")
    atomic_write_text(link, "new", force=True)
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new"
    # the temporary file lived in the target's folder and is gone
    assert sorted(q.name for q in tmp_path.iterdir()) == ["link.json", "real"]
    assert sorted(q.name for q in (tmp_path / "real").iterdir()) == ["camera.json"]


def test_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "link.json"
    link.symlink_to(tmp_path / "new.json")
    atomic_write_text(link, "hello")
    assert link.is_symlink() and (tmp_path / "new.json").read_text() == "hello"


def test_symlink_loop_is_refused(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.symlink_to(b)
    b.symlink_to(a)
    with pytest.raises(OutputError, match="symbolic link"):
        atomic_write_text(a, "x", force=True)


def test_fifo_and_socket_are_never_replaced(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="FIFO"):
        atomic_write_text(fifo, "x", force=True)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    sock_path = tmp_path / "sock"
    s = socket.socket(socket.AF_UNIX)
    try:
        s.bind(str(sock_path))
        with pytest.raises(OutputError, match="socket"):
            atomic_write_text(sock_path, "x", force=True)
        assert stat.S_ISSOCK(os.lstat(sock_path).st_mode)
    finally:
        s.close()


def test_device_is_never_replaced(tmp_path):
    with pytest.raises(OutputError, match="device"):
        atomic_write_text("/dev/null", "x", force=True)
    assert stat.S_ISCHR(os.lstat("/dev/null").st_mode)
    # a symlink to a device is refused the same way
    link = tmp_path / "null.json"
    link.symlink_to("/dev/null")
    with pytest.raises(OutputError, match="device"):
        check_output_path(link, force=True)
    assert link.is_symlink()


def test_folder_empty_path_and_missing_folder(tmp_path):
    with pytest.raises(OutputError, match="is a folder") as e:
        check_output_path(tmp_path, force=True)
    assert "--force" not in str(e.value)
    with pytest.raises(OutputError, match="is a folder"):
        check_output_path(tmp_path, force=False)  # not "exists, pass --force"
    with pytest.raises(OutputError, match="empty"):
        check_output_path("", force=True)
    with pytest.raises(OutputError, match="does not exist"):
        check_output_path(tmp_path / "nope" / "x.json", force=False)
    with pytest.raises(OutputError, match="folder"):
        check_output_path(str(tmp_path / "newdir") + "/", force=False)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        check_output_path(tmp_path / "file" / "x.json", force=False)


def test_unwritable_folder_is_found_before_any_work(tmp_path):
    with pytest.raises(OutputError, match="cannot create"):
        check_output_path("/proc/planecal-x.json", force=False)
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        if os.access(ro, os.W_OK):  # root ignores the mode bits
            pytest.skip("running as root: a read-only mode bit does not stop writes")
        with pytest.raises(OutputError, match="cannot create"):
            check_output_path(ro / "x.json", force=False)
    finally:
        os.chmod(ro, 0o755)


def test_write_error_is_an_output_error_and_leaves_nothing(tmp_path, monkeypatch):
    p = tmp_path / "x.json"

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OutputError, match="No space left"):
        atomic_write_text(p, "text")
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- reading JSON
def test_read_json_deeply_nested_is_a_file_format_error(tmp_path):
    p = tmp_path / "deep.json"
    p.write_text('{"a": ' + "[" * 200000 + "]" * 200000 + "}")
    with pytest.raises(FileFormatError, match="nested"):
        read_json(p)


def test_read_json_refuses_overlong_numbers_and_reads_a_byte_order_mark(tmp_path):
    p = tmp_path / "long.json"
    p.write_text('{"a": 1' + "0" * 5000 + "}")
    with pytest.raises(FileFormatError, match="too long"):
        read_json(p)
    q = tmp_path / "bom.json"
    q.write_bytes(b"\xef\xbb\xbf" + b'{"a": 1}')
    assert read_json(q) == {"a": 1}


def test_read_json_keeps_infinity_apart_from_nan(tmp_path):
    p = tmp_path / "c.json"
    p.write_text('{"a": [1, Infinity, -Infinity, NaN]}')
    a = np.asarray(read_json(p)["a"], dtype=float)
    assert a[1] == np.inf and a[2] == -np.inf and np.isnan(a[3])


def test_check_finite_names_the_kind_of_value():
    with pytest.raises(InputError, match=r"\(Infinity\) at index \(1,\)"):
        check_finite(np.array([1.0, np.inf]), "x")
    with pytest.raises(InputError, match=r"\(-Infinity\)"):
        check_finite(np.array([-np.inf]), "x")
    with pytest.raises(InputError, match=r"\(NaN\)"):
        check_finite(np.array([np.nan]), "x")


# ----------------------------------------------------------------------------- validators
def test_check_bool():
    assert check_bool(True, "skew") is True and check_bool(np.bool_(False), "skew") is False
    for bad in ("no", "yes", 1, 0, None, 1.0):
        with pytest.raises(InputError, match="skew must be True or False"):
            check_bool(bad, "skew")


def test_check_int():
    assert check_int(5, "max_iterations", minimum=1) == 5
    assert check_int(np.int64(3), "n", minimum=1) == 3
    for bad in (0, -1):
        with pytest.raises(InputError, match="max_iterations must be at least 1"):
            check_int(bad, "max_iterations", minimum=1)
    for bad in (True, 2.5, "3", None):
        with pytest.raises(InputError, match="must be an integer"):
            check_int(bad, "max_iterations", minimum=1)


def test_force_must_be_a_boolean(tmp_path):
    p = tmp_path / "a.json"
    p.write_text("keep")
    with pytest.raises(InputError, match="force must be True or False"):
        write_json(p, {}, force="no")
    assert p.read_text() == "keep"


def test_json_text_keeps_numbers_together_and_parses_back(rng):
    """Lists of scalars on one line, lists of them one item per line (also with text holding
    '], ['), everything else one entry per line; the text parses back to the same values, numpy
    values converted, NaN refused as json.dumps(allow_nan=False) refuses it."""
    pts = rng.normal(size=(50, 2))
    d = {"points": pts, "ids": np.arange(50), "R": np.eye(3), "names": ["a], [b", "c"],
         "mixed": [["x], [y", 1.5], [2, None]], "nested": [{"k": [1, [2, 3]]}, []], "empty": {}, 7: True,
         "views": [{"p": [[1, 2]]}, {"p": [[3, 4]]}]}
    text = json_text(d)
    back = json.loads(text)
    assert back["points"] == pts.tolist() and back["ids"] == list(range(50)) and back["R"] == np.eye(3).tolist()
    assert back["names"] == ["a], [b", "c"] and back["mixed"] == [["x], [y", 1.5], [2, None]]
    assert back["nested"] == [{"k": [1, [2, 3]]}, []] and back["empty"] == {} and back["7"] is True
    lines = text.splitlines()
    assert ' "ids": ' + json.dumps(list(range(50))) + "," in lines  # a list of numbers: one line
    assert sum(line.startswith("  [") for line in lines) >= 50 + 3  # a point, a matrix row: a line each
    assert json.loads(json_text(d, one_line_keys=("views",))) == back
    assert '  {"p": [[1, 2]]},' in json_text(d, one_line_keys=("views",)).splitlines()
    with pytest.raises(ValueError):
        json_text({"x": [1.0, float("nan")]})


def test_shared_checkers_of_reals_paths_and_coordinates():
    """The third round's API checks share these (no ad-hoc code per function)."""
    from pathlib import Path

    from planecal._util import as_coords, check_path, check_real

    assert check_real(np.float32(1.5), "x") == 1.5 and check_real(3, "x", positive=True) == 3.0
    for bad in (True, "1", 1 + 0j, None, float("nan"), float("inf")):
        with pytest.raises(InputError, match="x must be a number"):
            check_real(bad, "x")
    with pytest.raises(InputError, match="x must be a positive number .pixels., got 0"):
        check_real(0, "x", positive=True, unit="pixels")
    with pytest.raises(InputError, match="x must be at least 0 mm, got -1"):
        check_real(-1, "x", minimum=0.0, unit="mm")
    assert check_path("a.json") == "a.json" and check_path(Path("a")) == Path("a")
    for bad in (None, 3, b"a.json"):
        with pytest.raises(InputError, match="p must be a file path"):
            check_path(bad, "p")
    a = np.zeros((2, 4, 3))
    assert as_coords(a, 3, "pts") is a and as_coords([[1, 2]], 2, "pix").dtype == np.float64
    with pytest.raises(InputError, match=r"pix must have shape \(\.\.\., 2\), got \(2, 4, 3\)"):
        as_coords(a, 2, "pix")
    with pytest.raises(InputError, match="pix: expected .*, got None"):
        as_coords(None, 2, "pix")


def test_confirm_equal_fails_on_a_nan_where_a_number_was_expected():
    import pytest

    from conftest import confirm_equal

    confirm_equal([1.0, np.nan, np.inf], [1.0 + 1e-12, np.nan, np.inf], atol=1e-9)
    for got, ref in (([np.nan], [1.0]), ([1.0], [np.nan]), ([np.inf], [1.0]), ([-np.inf], [np.inf])):
        with pytest.raises(AssertionError):
            confirm_equal(got, ref, atol=1.0, what="x")


def test_read_json_of_a_folder_says_it_is_a_folder(tmp_path):
    """f5-api: Observations.load(folder) said 'no such file' of a folder that is there."""
    from planecal import Observations
    from planecal._errors import FileFormatError
    from planecal._util import read_json

    (tmp_path / "obs.json").write_text("{}")
    with pytest.raises(FileFormatError, match="is a folder, not a file") as e:
        read_json(tmp_path)
    assert e.value.hint == "name a file inside it, e.g. obs.json"
    with pytest.raises(FileFormatError, match="is a folder, not a file"):
        Observations.load(tmp_path)
