"""The report's figures (src/planecal/report/figures.py): user names are drawn as written."""

from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from planecal.report import figures as fg  # noqa: E402

#: names a user may give (file names of images, rig camera names): all hold mathtext syntax
NAMES = ["take$1_$2.jpg", "$x^2$_y.jpg", "img_$\\foo$.jpg", "cam$a_$"]


def _texts(svg: str) -> list[str]:
    import html

    return [html.unescape(t) for t in re.findall(r"<text[^>]*>([^<]*)</text>", svg)]


def test_names_with_dollars_are_drawn_literally():
    # (before: 'take$1_$2.jpg' and 'img_$\foo$.jpg' raised ValueError in mathtext, '$x^2$_y.jpg' became glyphs)
    texts = _texts(fg.bars(NAMES, [1.0, 2.0, 3.0, 4.0], ylabel="RMS [px]", title=NAMES[0]))
    for n in NAMES:
        assert n in texts, n
    texts = _texts(fg.matrix(np.ones((2, 2)), NAMES[:2], NAMES[2:], title=NAMES[3], label="RMS [px]"))
    assert set(NAMES) <= set(texts)
    cams = [(NAMES[3], np.eye(3), np.zeros(3)), (NAMES[1], np.eye(3), np.array([-100.0, 0, 0]))]
    svg = fg.scene_3d([np.array([[0.0, 0, 500], [30, 0, 500], [30, 30, 500]])], cams, title=NAMES[0], unit="mm")
    assert {" " + NAMES[3], " " + NAMES[1], NAMES[0]} <= set(_texts(svg))
    svg = fg.rig_top_view([NAMES[3], NAMES[2]], [np.zeros(3), np.array([100.0, 0, 0])], [np.eye(3)] * 2,
                          unit="mm", title=NAMES[1])
    assert " " + NAMES[2] in _texts(svg)


def test_log_colour_bar_labels_are_plain_numbers():
    # (mathtext is off, so the default log labels '$\mathdefault{10^{-1}}$' would be drawn as that code)
    g = np.stack(np.meshgrid(np.arange(0, 640, 20.0), np.arange(0, 480, 20.0)), -1)
    v = 0.05 + np.hypot(g[..., 0] - 320, g[..., 1] - 240) / 100
    svg = fg.scalar_map(g, v, (640, 480), title=NAMES[0], label="projection sigma [px]")
    texts = _texts(svg)
    assert "mathdefault" not in svg and "$\\" not in svg
    assert NAMES[0] in texts and "0.1" in texts and "1" in texts


def test_scene_3d_draws_board_outlines_of_different_lengths():
    # partial views give outlines of different vertex counts; matplotlib 3.9-3.10 (the newest on Python 3.10)
    # autoscaled a 3-D collection through np.array of its segments and raised "inhomogeneous shape" on them
    boards = [np.array([[0.0, 0, 500], [30, 0, 500], [30, 30, 500]]),
              np.array([[0.0, 0, 600], [40, 0, 600], [40, 40, 600], [0, 40, 600], [-5, 20, 600]])]
    svg = fg.scene_3d(boards, [("cam0", np.eye(3), np.zeros(3))], title="two boards", unit="mm")
    assert svg.lstrip().startswith("<svg") and "two boards" in _texts(svg)
