"""Observations, views and their checks (planecal.observations)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from planecal import FileFormatError, InputError
from planecal.observations import Observations, RigObservations, View, index_board

from conftest import confirm_equal

BOARD = np.c_[np.mgrid[0:4, 0:3].reshape(2, -1).T * 30.0, np.zeros(12)]


def _view(name, obj=BOARD, ids=True, shift=0.0):
    img = 100.0 + 2.0 * obj[:, :2] + shift
    return View(name, obj, img, np.arange(len(obj)) if ids else None)


def test_index_board_by_ids_and_by_coordinates():
    views = [_view("a"), _view("b", BOARD[::-1].copy(), ids=False)]
    board, index = index_board(views, ["view 'a'", "view 'b'"])
    confirm_equal(board[index[1]], BOARD[::-1], atol=0, what="coordinates identify the points")
    views[1].ids = np.arange(12)[::-1].copy()
    board, index = index_board(views, ["view 'a'", "view 'b'"])
    assert index[1].tolist() == list(range(12))[::-1]
    confirm_equal(board, BOARD, atol=0, what="board by ids")


def test_same_id_with_different_coordinates_names_the_views():
    """Refused when the observations are made (was: only when a solver indexed the board, i.e. with
    refine_board; docs/file_formats.md states the rule without condition)."""
    bad = BOARD.copy()
    bad[5, 0] += 1.0
    with pytest.raises(InputError, match=r"board point id 5 has object coordinates \[30.0, 60.0, 0.0\] in "
                       r"view 'a' but \[31.0, 60.0, 0.0\] in view 'b' \(1 id\(s\) disagree\)"):
        Observations((640, 480), [_view("a"), _view("b", bad)])
    with pytest.raises(InputError, match=r"board point id 5 .* in view 'view000' but .* in view 'view001'"):
        Observations.from_arrays([BOARD, bad], [100.0 + 2 * BOARD[:, :2]] * 2, (640, 480),
                                 ids=[np.arange(12)] * 2)
    swapped = np.arange(12)
    swapped[[0, 1]] = [1, 0]
    with pytest.raises(InputError, match=r"board point id 1 .* \(2 id\(s\) disagree\)"):
        Observations((640, 480), [_view("a"), View("b", BOARD, 100.0 + 2 * BOARD[:, :2], swapped)])
    with pytest.raises(InputError, match=r"board point id 1 .* in camera 'left', view '01' but .* in "
                       r"camera 'right', view '01' \(11 id\(s\) disagree\)"):
        RigObservations({"left": Observations((640, 480), [_view("01")]),
                         "right": Observations((640, 480), [_view("01", 2 * BOARD)])})


def test_ids_are_checked_among_the_views_that_have_them_and_to_rounding_only():
    """A view without ids is identified by coordinates (not checked against ids); a difference at
    the rounding level (1e-12 relative) is one point, 1e-6 of the extent is two."""
    moved = BOARD[::-1].copy()
    Observations((640, 480), [_view("a"), _view("b", moved, ids=False), _view("c", BOARD * (1 + 1e-12))])
    with pytest.raises(InputError, match=r"id 1 .* in view 'a' but .* in view 'c' \(11 id\(s\)"):
        Observations((640, 480), [_view("a"), _view("b", moved, ids=False), _view("c", BOARD * (1 + 1e-6))])
    big = _view("b")
    big.ids = big.ids + 10**15  # (large ids: sorted, not a lookup table)
    moved_big = _view("c", BOARD + 1.0)
    moved_big.ids = big.ids
    with pytest.raises(InputError, match=rf"id {10**15} .* in view 'b' but .* in view 'c'"):
        Observations((640, 480), [_view("a"), big, moved_big])


def test_a_file_that_contradicts_its_ids_is_refused_naming_the_file(tmp_path):
    d = Observations((640, 480), [_view("a"), _view("b")]).to_dict()
    d["views"][1]["ids"][:2] = [1, 0]
    path = tmp_path / "obs.json"
    path.write_text(json.dumps(d))
    with pytest.raises(FileFormatError,
                       match=rf"^{re.escape(str(path))}: board point id 1 .* in view 'a' but .* in view 'b'"):
        Observations.load(path)
    cam = Observations((640, 480), [_view("01")]).to_dict(header=False)
    other = Observations((640, 480), [_view("01", BOARD + 5.0)]).to_dict(header=False)
    rig = {"format": "planecal-rig-observations", "version": 1, "cameras": {"left": cam, "right": other}}
    path.write_text(json.dumps(rig))
    with pytest.raises(FileFormatError, match=rf"^{re.escape(str(path))}: board point id 0 .* in camera 'left', "
                       r"view '01' but .* in camera 'right', view '01'"):
        RigObservations.load(path)


# ------------------------------------------------------------------ numbers only (issue 7)
@pytest.mark.parametrize("bad, what", [
    (True, r"True \(a boolean\)"), ("310.5", r"'310.5' \(a string\)"), (None, r"None \(null\)"),
    ({"u": 1}, r"\{'u': 1\} \(a dict\)"),
])
def test_a_coordinate_that_is_not_a_number_is_refused(bad, what):
    """JSON true/false or "310.5" were coerced to numbers (one such point moved fx from 533 to 389)."""
    img = (100.0 + 2.0 * BOARD[:, :2]).tolist()
    img[3][1] = bad
    with pytest.raises(InputError, match=rf"view 'a': image_points: expected .*, got {what} at index \(3, 1\)"):
        View("a", BOARD, img)
    obj = BOARD.tolist()
    obj[7][0] = bad
    with pytest.raises(InputError, match=rf"view 'a': object_points: .*got {what} at index \(7, 0\)"):
        View("a", obj, img[:3] + img[4:] + [[0.0, 0.0]])


def test_arrays_of_booleans_or_strings_are_refused_and_numbers_pass_unchanged():
    with pytest.raises(InputError, match="image_points: .*got an array of booleans"):
        View("a", BOARD, np.ones((12, 2), dtype=bool))
    with pytest.raises(InputError, match="object_points: .*got an array of strings"):
        View("a", BOARD.astype(str), BOARD[:, :2])
    with pytest.raises(InputError, match="ids: .*True"):
        View("a", BOARD, BOARD[:, :2], [True] + list(range(1, 12)))
    ints = View("a", BOARD.astype(int).tolist(), np.int32(BOARD[:, :2]))
    confirm_equal(ints.object_points, BOARD, atol=0, what="integers are numbers")
    assert ints.image_points.dtype == np.float64
    rows = View("a", list(BOARD), [np.float32(r) for r in BOARD[:, :2]])  # a list of arrays
    confirm_equal(rows.image_points, BOARD[:, :2], atol=0, what="list of rows")


def test_file_with_a_boolean_coordinate_names_view_and_index(tmp_path):
    obs = Observations((640, 480), [_view("a"), _view("b")])
    d = obs.to_dict()
    d["views"][1]["image_points"][3] = [True, False]
    path = tmp_path / "obs.json"
    path.write_text(json.dumps(d))
    with pytest.raises(FileFormatError, match=r"view 1: view .b.: image_points: .*True \(a boolean\) at index \(3, 0"):
        Observations.load(path)
    d["views"][1]["image_points"][3] = [1.0, 2.0]
    d["views"][0]["world_from_board"] = {"R": [[1, 0, 0], [0, 1, 0], [0, 0, True]], "t": [0, 0, 0]}
    path.write_text(json.dumps(d))
    with pytest.raises(FileFormatError, match=r"world_from_board.R: .*True \(a boolean\) at index \(2, 2\)"):
        Observations.load(path)
    d["views"][0]["world_from_board"] = {"R": (2 * np.eye(3)).tolist(), "t": [0, 0, 0]}
    path.write_text(json.dumps(d))
    with pytest.raises(FileFormatError, match=r"view 0: world_from_board: a pose's R must be a rotation matrix"):
        Observations.load(path)


@pytest.mark.parametrize("size", [None, (640,), (640, 480, 3), ("640", 480), (True, 480), (640.5, 480), (0, 480),
                                  (640, float("nan")), "640x480", (1e300, 480)])
def test_image_size_must_be_two_positive_integers(size):
    with pytest.raises(InputError, match="image_size"):
        Observations(size, [_view("a")])
    with pytest.raises(InputError, match="image_size"):  # used to be a TypeError for None
        Observations.from_arrays([BOARD], [100.0 + 2.0 * BOARD[:, :2]], size)
    assert Observations((640.0, np.int64(480)), [_view("a")]).image_size == (640, 480)


# ------------------------------------------------------------------ points inside the image (issue 7)
def test_points_outside_the_declared_image_are_refused_naming_the_view():
    """A 64 x 48 image with points up to x = 640 gave cx = 339; now refused. The margin is
    0.5 px + 10 % of the size around the image area [-0.5, W - 0.5] x [-0.5, H - 0.5]."""
    with pytest.raises(InputError, match=r"view 'b': image point 0 \(100, 100\) lies outside the declared 64 x 48 "
                       r"image \(12 of its 12 points do\)") as exc:
        Observations((64, 48), [View("a", BOARD, 10 + 0.1 * BOARD[:, :2]), _view("b")])
    assert "image_size" in exc.value.hint
    W, H = 640, 480
    edge = np.array([[-1.0 - 0.1 * W, -1.0 - 0.1 * H], [W + 0.1 * W, H + 0.1 * H]])
    Observations((W, H), [View("a", BOARD[:2], edge)])  # on the margin: accepted
    for k, j, step in ((0, 0, -1e-6), (0, 1, -1e-6), (1, 0, 1e-6), (1, 1, 1e-6)):
        e = edge.copy()
        e[k, j] += step  # just beyond the margin on each side
        with pytest.raises(InputError, match=f"image point {k} .* outside the declared 640 x 480"):
            Observations((W, H), [View("a", BOARD[:2], e)])
    rig = {"left": Observations((1280, 960), [_view("01")])}
    with pytest.raises(InputError, match="view '01'.*outside the declared 64 x 48"):
        RigObservations(rig | {"right": Observations.from_arrays([BOARD], [100.0 + 2.0 * BOARD[:, :2]], (64, 48),
                                                                  names=["01"])})


def test_absurd_board_coordinates_are_refused():
    """Coordinates x1e300 overflowed in the solvers (RuntimeWarning, then an internal error)."""
    with pytest.raises(InputError, match=r"view 'a': object_points: value 3e\+301 at index \(1, 1\) is beyond 1e\+12"):
        View("a", BOARD * 1e300, BOARD[:, :2])
    View("a", BOARD * 1e9, BOARD[:, :2])  # a km-sized board in mm is odd but fine


def test_a_rig_refuses_a_frame_given_twice_in_one_camera():
    """A view renamed after its Observations were built (names are checked there) ended the rig in
    'did not converge' with a hint about the target size; now it is named."""
    import pytest

    from planecal import InputError, Observations, RigObservations
    from planecal.sim.scene import planar_grid

    obj = planar_grid(4, 3, 10.0)
    img = obj[:, :2] * 5 + 100
    o = Observations.from_arrays([obj, obj], [img, img + 1], (640, 480), names=["1", "2"])
    o.views[1].name = "1"
    with pytest.raises(InputError, match="camera 'left': duplicate view names: \\['1'\\]"):
        RigObservations({"left": o, "right": Observations.from_arrays([obj], [img], (640, 480), names=["1"])})
