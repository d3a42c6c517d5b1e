"""Progress of long commands on stderr, drawn by tqdm.

One rule for every command (detection, simulate, batch): a bar on a terminal, nothing with
``-q``, and no bar when stderr is not a terminal (a log or a pipe gets one closing line
instead: the count and the time, so that a log still says the work was done).

:class:`Progress` takes the call interface of the detection loop, ``progress(i, n, name, found)``
after item ``i`` (0-based) of ``n``, and that of the executors' loops, ``progress.count(done, n)``
after ``done`` of ``n`` items (trials of the chunks that came back, entries of a batch);
``planecal.cli.main.ProgressBar`` is this class.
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


#: the units whose closing line reads "1 trial", "1 entry" for one item
_SINGULAR = {"trials": "trial", "entries": "entry"}


class Progress:
    """A progress bar on stderr: ``Progress(label, quiet)(i, n, name, found)`` after each item, or
    ``.count(done, n)`` after a count of items.

    Parameters
    ----------
    label
        What is being done (``"detecting"``, ``"left: detecting"``, ``"zhang2003-table1"``).
    quiet
        Print nothing.
    unit
        What is counted (``"trials"``, ``"entries"``; default none): the bar's unit and the
        closing line's word, ``zhang2003-table1: 42 trials done in 3.1 s``.

    Attributes
    ----------
    found
        How many calls had ``found`` true (images with the target).
    """

    def __init__(self, label: str, quiet: bool = False, unit: str = "") -> None:
        self.label = label
        self.quiet = quiet
        self.unit = unit
        self.tty = sys.stderr.isatty()
        self.found = 0
        self._bar = None
        self._start = time.monotonic()

    def __call__(self, i: int, n: int, name: str = "", found: bool = True) -> None:
        """After item ``i`` (0-based) of ``n``, named ``name``, in which the target was ``found`` or not."""
        self.found += bool(found)
        self.count(i + 1, n, f"{name}: {'found' if found else 'not found'}" if name else "")

    def count(self, done: int, n: int, note: str = "") -> None:
        """After ``done`` of ``n`` items (a count: several may come at once); ``note`` beside the bar."""
        if self.quiet:
            return
        if self.tty:
            if self._bar is None:
                from tqdm import tqdm  # here: the import costs ~30 ms, paid only with a bar to draw

                self._bar = tqdm(total=n, desc=self.label, file=sys.stderr, unit=f" {self.unit}" if self.unit else "",
                                 leave=True, **_size())
            self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(done - self._bar.n)
            if done >= n:
                self.close()
        elif done >= n:
            unit = _SINGULAR.get(self.unit, self.unit) if n == 1 else self.unit
            what = f"{n} {unit}" if unit else str(n)
            sys.stderr.write(f"{self.label}: {what} done in {time.monotonic() - self._start:.1f} s\n")
            sys.stderr.flush()

    def close(self) -> None:
        """End the bar (called by the last item; safe to call again)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
