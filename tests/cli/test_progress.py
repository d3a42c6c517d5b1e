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


def test_quiet_prints_nothing(capsys):
    bar = Progress("detecting", quiet=True)
    for i in range(3):
        bar(i, 3, "x", True)
    assert capsys.readouterr().err == "" and bar.found == 3


def test_a_bar_on_a_terminal():
    code = ("from planecal.cli.progress import Progress\n"
            "p = Progress('detecting')\n"
            "for i in range(5):\n    p(i, 5, f'img{i}.png', True)\n")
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
    out = b"".join(chunks).decode(errors="replace")
    assert p.returncode == 0
    assert "detecting" in out and "5/5" in out and "\r" in out and "img4.png: found" in out
