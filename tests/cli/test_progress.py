"""Progress on stderr (src/planecal/cli/progress.py): a tqdm bar on a terminal, one line in a log, silent with -q."""

from __future__ import annotations

import os
import subprocess
import sys

from planecal.cli.main import ProgressBar
from planecal.cli.progress import Progress


def test_no_bar_when_stderr_is_not_a_terminal(capsys):
    bar = ProgressBar("detecting")
    for i in range(4):
        bar(i, 4, f"img{i}.png", i != 2)
    err = capsys.readouterr().err
    assert err.startswith("detecting: 4 done in ") and err.count("\n") == 1 and "\r" not in err
    assert bar.found == 3


def test_a_count_gives_one_closing_line_in_a_log(capsys):
    """simulate and batch count trials of chunks (several at once): in a log one line with the unit,
    as detection (their own bar wrote a line per tenth into logs)."""
    bar = Progress("zhang2003-table1", unit="trials")
    for done in (3, 7, 20, 41, 42):
        bar.count(done, 42)
    err = capsys.readouterr().err
    assert err.startswith("zhang2003-table1: 42 trials done in ") and err.count("\n") == 1
    Progress("weima1994-pairs", unit="trials").count(1, 1)  # (was "1 trials")
    Progress("batch", unit="entries").count(1, 1)
    assert capsys.readouterr().err.splitlines()[0].startswith("weima1994-pairs: 1 trial done in ")


def test_quiet_prints_nothing(capsys):
    bar = Progress("detecting", quiet=True)
    for i in range(3):
        bar(i, 3, "x", True)
    assert capsys.readouterr().err == "" and bar.found == 3


def _on_a_terminal(code: str) -> str:
    """What the Python ``code`` writes to stderr when stderr is a terminal (a pseudo-terminal)."""
    master, slave = os.openpty()
    try:
        p = subprocess.run([sys.executable, "-c", code], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                           stderr=slave, env={**os.environ, "COLUMNS": "100"}, timeout=60)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(master)
    assert p.returncode == 0
    return b"".join(chunks).decode(errors="replace")


def test_a_bar_on_a_terminal():
    out = _on_a_terminal("from planecal.cli.progress import Progress\n"
                         "p = Progress('detecting')\n"
                         "for i in range(5):\n    p(i, 5, f'img{i}.png', True)\n")
    assert "detecting" in out and "5/5" in out and "\r" in out and "img4.png: found" in out


def test_a_count_draws_the_tqdm_bar_on_a_terminal():
    out = _on_a_terminal("from planecal.cli.progress import Progress\n"
                         "p = Progress('zhang2003-fig1', unit='trials')\n"
                         "for k in (4, 12, 30):\n    p.count(k, 30)\n")
    assert "zhang2003-fig1: 100%" in out and "30/30" in out and "trials/s" in out and "\r" in out
