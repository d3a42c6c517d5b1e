"""Progress of long commands on stderr, drawn by tqdm.

One rule for every command (detection, simulate, batch): a bar on a terminal, nothing with
``-q``, and no bar when stderr is not a terminal (a log or a pipe gets one closing line
instead: the count and the time, so that a log still says the work was done).

:class:`Progress` takes the call interface of the detection loop, ``progress(i, n, name, found)``
after item ``i`` (0-based) of ``n``; ``planecal.cli.main.ProgressBar`` is this class.
"""

from __future__ import annotations

import os
import sys
import time

__all__ = ["Progress"]


def _size() -> dict:
    """tqdm's size arguments: follow the terminal, or 80 x 24 where it reports no size (tqdm then draws nothing)."""
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
        if size.columns > 0 and size.lines > 0:
            return {"dynamic_ncols": True}
    except (OSError, ValueError):
        pass
    return {"ncols": 80, "nrows": 24}


class Progress:
    """A progress bar on stderr: ``Progress(label, quiet)(i, n, name, found)`` after each item.

    Parameters
    ----------
    label
        What is being done (``"detecting"``, ``"left: detecting"``, ``"trials"``).
    quiet
        Print nothing.

    Attributes
    ----------
    found
        How many calls had ``found`` true (images with the target, trials that succeeded).
    """

    def __init__(self, label: str, quiet: bool = False) -> None:
        self.label = label
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.found = 0
        self._bar = None
        self._start = time.monotonic()

    def __call__(self, i: int, n: int, name: str = "", found: bool = True) -> None:
        self.found += bool(found)
        if self.quiet:
            return
        if self.tty:
            if self._bar is None:
                from tqdm import tqdm  # here: the import costs ~30 ms, paid only with a bar to draw

                self._bar = tqdm(total=n, desc=self.label, file=sys.stderr, unit="", leave=True, **_size())
            self._bar.set_postfix_str(f"{name}: {'found' if found else 'not found'}" if name else "", refresh=False)
            self._bar.update(i + 1 - self._bar.n)
            if i + 1 >= n:
                self.close()
        elif i + 1 >= n:
            sys.stderr.write(f"{self.label}: {n} done in {time.monotonic() - self._start:.1f} s\n")
            sys.stderr.flush()

    def close(self) -> None:
        """End the bar (called by the last item; safe to call again)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
