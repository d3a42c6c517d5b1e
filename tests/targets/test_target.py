"""planecal.targets.target: target descriptions, board coordinates, collinear lines."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from planecal import InputError
from planecal.targets import Target, parse_target

from conftest import confirm_equal


# ------------------------------------------------------------------------------------ parsing
@pytest.mark.parametrize(
    "spec, kind, cols, rows, size, unit",
    [
        ("chessboard:9x6:30mm", "chessboard", 9, 6, 30.0, "mm"),
        ("acircles:4x5:3cm", "acircles", 4, 5, 3.0, "cm"),
        ("circles:10x8:2.5cm", "circles", 10, 8, 2.5, "cm"),
        ("chessboard:7x5:0.025m", "chessboard", 7, 5, 0.025, "m"),
        ("chessboard:8x6:1.5in", "chessboard", 8, 6, 1.5, "in"),
        ("chessboard:9x6:1", "chessboard", 9, 6, 1.0, None),
        ("Chessboard : 9X6 : 30 MM", "chessboard", 9, 6, 30.0, "mm"),
        ("acircles:4x11:2e1mm", "acircles", 4, 11, 20.0, "mm"),
        ("circles:3x3:.5", "circles", 3, 3, 0.5, None),
    ],
)
def test_parse_good(spec, kind, cols, rows, size, unit):
    t = parse_target(spec)
    assert (t.kind, t.cols, t.rows, t.size, t.unit) == (kind, cols, rows, size, unit)
    assert isinstance(t.cols, int) and isinstance(t.size, float)
    assert parse_target(t.spec) == t  # canonical text round trip
    assert parse_target(t) is t


def test_canonical_spec_text():
    assert parse_target("Chessboard : 9X6 : 30.0 MM").spec == "chessboard:9x6:30mm"
    assert parse_target("acircles:4x5:0.888889in").spec == "acircles:4x5:0.888889in"
    assert parse_target("circles:4x5:1").spec == "circles:4x5:1"
    assert str(parse_target("chessboard:9x6:30mm")) == "chessboard:9x6:30mm"


@pytest.mark.parametrize(
    "spec, fragment",
    [
        ("chessboard:9x6", "no SIZE"),
        ("chessboard:9-6:30mm", "bad grid size"),
        ("chessboard:9x:30mm", "bad grid size"),
        ("checkerboard:9x6:30mm", "unknown kind 'checkerboard'"),
        ("chessboard:9x6:30km", "unknown unit 'km'"),
        ("chessboard:9x6:-30mm", "negative SIZE"),
        ("chessboard:9x6:0mm", "positive"),
        ("chessboard:2x6:30mm", "at least 3 inner corners"),
        ("circles:1x6:30mm", "at least 2 circles"),
        ("", "does not follow"),
        ("chessboard", "does not follow"),
        ("chessboard:9x6:30mm:extra", "does not follow"),
    ],
)
def test_parse_bad(spec, fragment):
    with pytest.raises(InputError) as info:
        parse_target(spec)
    err = info.value
    assert fragment in err.message
    text = str(err)
    # every message shows the syntax or an example
    assert "KIND:COLSxROWS:SIZE" in text or "e.g. chessboard:9x6:30mm" in text


def test_parse_rejects_non_text():
    with pytest.raises(InputError, match="must be a string"):
        parse_target(96)


def test_target_validation():
    with pytest.raises(InputError, match="unknown target kind"):
        Target("grid", 3, 3, 1.0)
    with pytest.raises(InputError, match="integer"):
        Target("circles", 3.5, 3, 1.0)
    with pytest.raises(InputError, match="integer"):
        Target("circles", True, 3, 1.0)
    with pytest.raises(InputError, match="positive and finite"):
        Target("circles", 3, 3, float("nan"))
    with pytest.raises(InputError, match="number"):
        Target("circles", 3, 3, "big")
    with pytest.raises(InputError, match="unknown target unit"):
        Target("circles", 3, 3, 1.0, "ft")
    with pytest.raises(InputError, match="inner corners: a board of 10x7 squares is 9x6"):
        Target("chessboard", 9, 2, 1.0)
    t = Target("circles", np.int64(4), 3, 2)
    assert t.cols == 4 and type(t.cols) is int and t.size == 2.0


# ------------------------------------------------------------------------------------ board coordinates
def test_object_points_layout():
    t = parse_target("chessboard:4x3:30mm")
    obj = t.object_points()
    assert obj.shape == (12, 3) and obj.dtype == np.float64 and t.n_points == 12
    assert t.pattern_size == (4, 3)
    # row by row, X along a row: k = i * cols + j
    i, j = np.divmod(np.arange(12), 4)
    confirm_equal(obj, np.c_[30.0 * j, 30.0 * i, np.zeros(12)], what="chessboard object points")
    confirm_equal(parse_target("circles:4x3:2.5cm").object_points(), np.c_[2.5 * j, 2.5 * i, np.zeros(12)],
                  what="circle grid object points")


def test_asymmetric_object_points_follow_opencv():
    t = parse_target("acircles:4x5:3cm")
    obj = t.object_points()
    # OpenCV's sample: ((2 j + i % 2) s, i s, 0)
    expect = [((2 * j + i % 2) * 3.0, i * 3.0, 0.0) for i in range(5) for j in range(4)]
    confirm_equal(obj, expect, what="acircles object points")
    d = np.linalg.norm(obj[:, None, :] - obj[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    # nearest neighbours are diagonal, s sqrt 2 apart; circles of one row are 2 s apart
    confirm_equal(d.min(axis=1), np.full(20, 3.0 * np.sqrt(2)), rtol=1e-12, what="nearest-neighbour distance")
    confirm_equal(np.diff(obj[:4, 0]), np.full(3, 6.0), what="spacing within a row")


def test_unique_order_rules():
    assert parse_target("chessboard:9x6:1").has_unique_order  # 10 x 7 squares
    assert parse_target("chessboard:6x9:1").has_unique_order
    assert not parse_target("chessboard:8x6:1").has_unique_order  # 9 x 7 squares: 180-degree symmetric
    assert not parse_target("chessboard:7x7:1").has_unique_order
    assert not parse_target("circles:10x8:1").has_unique_order
    assert parse_target("acircles:4x11:1").has_unique_order
    assert not parse_target("acircles:4x10:1").has_unique_order


@pytest.mark.parametrize("spec", ["chessboard:4x4:1", "chessboard:9x6:1", "acircles:4x5:1", "acircles:3x6:1"])
def test_unique_order_matches_pattern_symmetry(spec):
    """has_unique_order is True exactly when no turn by 180 degrees maps the pattern onto itself.

    The pattern is the set of points, and for chessboards also the colour of every square; the
    turn is about the centre of the bounding box, as any symmetry must be.
    """
    t = parse_target(spec)
    xy = t.object_points()[:, :2]
    centre = 0.5 * (xy.min(0) + xy.max(0))
    turned = 2 * centre - xy
    same_points = {tuple(p) for p in np.round(turned, 9)} == {tuple(p) for p in np.round(xy, 9)}
    symmetric = same_points
    if t.kind == "chessboard":
        # square with top-left corner (X, Y) has colour parity (X + Y) / s mod 2; turned, its
        # top-left corner is the turn of its bottom-right corner
        sq = np.array([(a, b) for a in range(-1, t.cols) for b in range(-1, t.rows)], dtype=float) * t.size
        turned_sq = 2 * centre - (sq + t.size)
        colour = ((sq.sum(1) / t.size) % 2).astype(int)
        colour_turned = ((turned_sq.sum(1) / t.size) % 2).astype(int)
        symmetric = same_points and np.array_equal(colour, colour_turned)
    assert t.has_unique_order == (not symmetric)


# ------------------------------------------------------------------------------------ collinear sets
def _collinear(points: np.ndarray) -> bool:
    c = points - points.mean(0)
    return np.linalg.svd(c, compute_uv=False)[1] < 1e-9 * max(1.0, np.abs(points).max())


@pytest.mark.parametrize("spec", ["chessboard:9x6:30mm", "circles:10x8:2.5cm"])
def test_rows_and_columns_of_square_grids(spec):
    t = parse_target(spec)
    obj = t.object_points()
    lines = t.rows_and_columns()
    assert len(lines) == t.rows + t.cols
    assert [len(line) for line in lines] == [t.cols] * t.rows + [t.rows] * t.cols
    for line in lines:
        assert line.dtype == np.int64
        assert _collinear(obj[line])
        step = np.diff(obj[line, :2], axis=0)  # sorted along the line, equal steps of s
        confirm_equal(np.linalg.norm(step, axis=1), np.full(len(line) - 1, t.size), rtol=1e-12, what="step")
        assert np.all(step.sum(axis=1) > 0)
    # every point is on exactly one row and one column
    counts = np.bincount(np.concatenate(lines), minlength=t.n_points)
    assert np.all(counts == 2)
    # maximal: no point off a line is collinear with it
    for line in lines:
        others = np.setdiff1d(np.arange(t.n_points), line)
        assert not any(_collinear(obj[np.r_[line, k]]) for k in others)


def test_rows_and_columns_of_asymmetric_grid():
    t = parse_target("acircles:4x5:3cm")
    obj = t.object_points()
    lines = t.rows_and_columns()
    # 5 rows of 4; vertical lines at X = m s hold every other row: 3 points (m even) or 2 (m odd, dropped)
    assert [len(line) for line in lines] == [4] * 5 + [3] * 4
    for line in lines:
        assert _collinear(obj[line])
        assert np.all(np.diff(obj[line, :2], axis=0).sum(axis=1) > 0)
    confirm_equal(obj[lines[5], 0], np.zeros(3), what="first vertical line at X = 0")
    # a fixed OpenCV column index j zig-zags: it is not a line
    assert not _collinear(obj[0::4])
    two = t.rows_and_columns(min_points=2)
    assert [len(line) for line in two] == [4] * 5 + [3, 2] * 4
    with pytest.raises(InputError, match="min_points"):
        t.rows_and_columns(min_points=1)


def test_target_is_hashable_and_frozen():
    t = parse_target("chessboard:9x6:30mm")
    assert {t: 1}[parse_target("chessboard:9x6:30.0mm")] == 1
    with pytest.raises(AttributeError):
        t.cols = 3


@pytest.mark.parametrize("spec", ["chessboard:9x6:1e308m", "chessboard:9x6:1e308", "circles:4x11:1e-300mm",
                                  "chessboard:9x6:500m", "chessboard:99999x6:1mm", "chessboard:9x6:1e7",
                                  "acircles:4x100001:1mm"])
def test_absurd_sizes_are_input_errors(spec):
    with pytest.raises(InputError, match="target"):
        parse_target(spec)


def test_large_but_sensible_targets_are_accepted():
    assert parse_target("chessboard:9x6:1m").size == 1.0
    assert parse_target("chessboard:40x30:0.5mm").n_points == 1200
    assert parse_target("circles:4x11:25").unit is None


def test_a_chessboard_needs_no_aruco_board_module_and_board_targets_pass_through():
    """parse_target imports the ChArUco and AprilGrid modules (OpenCV's ArUco boards) only for their
    descriptions; a target object of any kind is returned as it is."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from planecal.targets import parse_target\n"
            "t = parse_target('chessboard:9x6:30mm')\n"
            "print(sorted(m for m in ('planecal.targets.charuco', 'planecal.targets.aprilgrid', "
            "'planecal.targets.boards') if m in sys.modules))\n"
            "for spec in ('charuco:5x7:40mm:30mm:DICT_4X4_50', 'aprilgrid:6x6:88mm:0.3'):\n"
            "    b = parse_target(spec)\n"
            "    print(type(b).__name__, parse_target(b) is b)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    assert out == ["[]", "CharucoTarget True", "AprilGridTarget True"]


def test_a_board_module_being_imported_does_not_break_other_targets(monkeypatch):
    """While another thread imports the ChArUco module (in sys.modules, its classes not defined yet),
    a chessboard description still parses."""
    import types

    monkeypatch.setitem(sys.modules, "planecal.targets.charuco", types.ModuleType("planecal.targets.charuco"))
    assert parse_target("chessboard:9x6:30mm").kind == "chessboard"


@pytest.mark.parametrize(
    "spec, hint",
    [
        ("checkerboard:9x6:30mm", "did you mean chessboard:9x6:30mm?"),  # Kalibr's word
        ("circlegrid:4x11:20mm", "did you mean circles:4x11:20mm?"),
        ("april:6x6:88mm:0.3", "did you mean aprilgrid:...? the syntax is aprilgrid:COLSxROWS:TAGSIZE:SPACING"),
        ("charcuo:5x7:30mm:22mm:DICT_4X4_50", "did you mean charuco:...? the syntax is charuco:SXxSY"),
    ],
)
def test_an_unknown_kind_names_every_kind_and_the_nearest(spec, hint):
    """Fifth round: an unknown kind was answered with 'KIND in chessboard, circles, acircles' (ChArUco,
    AprilGrid and target files unnamed; april:... 'does not follow the syntax')."""
    with pytest.raises(InputError) as e:
        parse_target(spec)
    msg = e.value.message
    assert f"unknown kind {spec.split(':')[0]!r}" in msg
    for kind in ("chessboard", "acircles", "charuco:SXxSY", "aprilgrid:COLSxROWS", "Kalibr target YAML", ".json"):
        assert kind in msg
    assert hint in e.value.hint


def test_a_file_without_a_target_file_suffix_and_a_grid_without_kind(tmp_path):
    p = tmp_path / "april.txt"
    p.write_text("target_type: aprilgrid\n")
    with pytest.raises(InputError, match=r"is a file, but a target file is a Kalibr target YAML \(\.yaml, \.yml\) "
                                         r"or a planecal target JSON \(\.json\)"):
        parse_target(str(p))
    with pytest.raises(InputError, match="has no KIND"):  # (was: 'has no SIZE')
        parse_target("9x6:30mm")
