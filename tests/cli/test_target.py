"""planecal.cli.target: bad paper sizes and output names, refused in the order a user makes them."""

from __future__ import annotations

import pytest

from .conftest import refused


@pytest.mark.parametrize("paper, words", [
    ("0x0mm", "must be positive numbers of millimetres, got 0 x 0"),
    ("-5x300mm", "must be positive numbers of millimetres, got -5 x 300"),
    ("nanx300mm", "must be positive numbers of millimetres, got nan x 300"),
    ("infxinfmm", "must be positive numbers of millimetres, got inf x inf"),
    ("1e9x1e9mm", "is 1000000000 mm on a side: no printer takes a sheet over 10000 mm (10 m)"),
    ("10000.0001x5mm", "is 10000.0001 mm on a side"),
    ("A9", "unknown paper 'A9'"),
])
def test_a_paper_that_is_no_sheet_is_named_so(tmp_path, paper, words):
    out = tmp_path / "b.svg"
    err = refused("target", "chessboard:9x6:30mm", "-o", out, f"--paper={paper}", needles=(words,))
    assert len(err.strip().splitlines()) == 2 and "--paper" in err  # the error and the hint
    assert not out.exists()


def test_the_output_format_is_checked_before_the_paper_and_the_fit(tmp_path):
    # the board does not fit on A4 either: the suffix, the user's first mistake, is named
    err = refused("target", "chessboard:9x6:300mm", "-o", tmp_path / "board.xyz",
                  needles=("cannot write a printable target as 'board.xyz'", "board.svg or board.pdf"))
    assert "does not fit" not in err
    err = refused("target", "chessboard:9x6:300mm", "-o", tmp_path / "board.xyz", "--paper", "0x0mm",
                  needles=("board.xyz",))
    assert "paper" not in err.splitlines()[0]
    # then the paper, before the target and its fit
    refused("target", "chessboard:9x6:-3mm", "-o", tmp_path / "b.pdf", "--paper", "0x0mm", needles=("--paper '0x0mm'",))
    # a folder as the output is named a folder, with a file of a printable format in the hint
    refused("target", "chessboard:9x6:30mm", "-o", tmp_path, needles=("is a folder", "board.svg"))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("spec, paper, hint", [
    # Kalibr's april_6x6_80x80cm: the hint said "--paper A3, A2", neither of which holds it
    ("aprilgrid:6x6:88mm:0.3", "A4", "--paper A0 or WIDTHxHEIGHTmm of at least 729x751mm"),
    ("aprilgrid:6x6:25mm:0.3", "A4", "--paper tabloid, A3 or WIDTHxHEIGHTmm of at least 219x241mm"),
    ("chessboard:9x6:300mm", "A0", "--paper WIDTHxHEIGHTmm of at least 3016x2138mm"),
])
def test_a_board_that_does_not_fit_is_given_papers_that_hold_it(tmp_path, spec, paper, hint):
    """Fifth round: the hint of a board too large named A3 and A2 whatever the board's size."""
    out = tmp_path / "b.pdf"
    refused("target", spec, "-o", out, "--paper", paper, needles=("does not fit", hint))
    assert not out.exists()
