"""Observations, views and their checks (planecal.observations)."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import InputError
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
    bad = BOARD.copy()
    bad[5, 0] += 1.0
    obs = Observations((640, 480), [_view("a"), _view("b", bad)])
    with pytest.raises(InputError, match=r"board point id 5 has object coordinates \[30.0, 60.0, 0.0\] in "
                       r"view 'a' but \[31.0, 60.0, 0.0\] in view 'b' \(1 id\(s\) disagree\)"):
        obs.board_index()
    rig = RigObservations({"left": Observations((640, 480), [_view("01")]),
                           "right": Observations((640, 480), [_view("01", 2 * BOARD)])})
    with pytest.raises(InputError, match=r"board point id 1 .* in camera 'left', view '01' but .* in "
                       r"camera 'right', view '01' \(11 id\(s\) disagree\)"):
        rig.board_index()
