"""Open a report in headless Chromium (Debian's ``chromium``): its DOM after the scripts ran, its console
errors and a screenshot. Used by the browser test of the report and by the script that makes the
screenshots of docs/report.md (``benchmarks/report_figures.py``).

Chromium runs with a fresh profile and everything that would reach the network switched off; where
the system allows it (root, ``unshare -n``), in a network namespace without any network, so a page
that needed one would fail visibly.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .._errors import PlanecalError

__all__ = ["BrowserRun", "chromium", "open_in_chromium", "network_isolation"]

_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
          "--disable-component-update", "--disable-sync", "--no-first-run", "--enable-logging=stderr", "--v=0"]


@dataclass
class BrowserRun:
    """What Chromium made of a page: the serialised DOM, its console messages, whether the network was cut.

    ``console`` holds every message the page wrote to the console (Chromium logs them all at one
    level, so errors, CSP violations and plain logs are not told apart: a report writes none);
    messages of Chromium's own ``chrome://`` pages are left out.
    """

    dom: str
    console: list[str]
    offline: bool

    def body_attributes(self) -> dict[str, str]:
        """The attributes of ``<body>`` (the report's check script writes its verdict there)."""
        m = re.search(r"<body([^>]*)>", self.dom)
        return dict(re.findall(r'([\w-]+)="([^"]*)"', m.group(1))) if m else {}

    def sections(self) -> dict[str, str]:
        """``data-section`` -> ``data-rendered`` of every section."""
        out = {}
        for tag in re.findall(r"<section[^>]*>", self.dom):
            name = re.search(r'data-section="([^"]*)"', tag)
            rendered = re.search(r'data-rendered="([^"]*)"', tag)
            if name:
                out[name.group(1)] = rendered.group(1) if rendered else ""
        return out


def chromium() -> str | None:
    """Path of the Chromium executable, or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def network_isolation() -> list[str]:
    """``["unshare", "-n"]`` where a process may be put in a network namespace of its own, else ``[]``."""
    un = shutil.which("unshare")
    if not un:
        return []
    try:
        ok = subprocess.run([un, "-n", "true"], capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.SubprocessError):
        ok = False
    return [un, "-n"] if ok else []


def open_in_chromium(page: str | os.PathLike, *, screenshot: str | os.PathLike | None = None,
                     window: tuple[int, int] = (1400, 3000), timeout: float = 180.0) -> BrowserRun:
    """Load ``page`` (a local HTML file) in headless Chromium and return its DOM and console messages;
    with ``screenshot``, also save a PNG of the first ``window`` pixels.

    Raises
    ------
    PlanecalError
        No Chromium, or Chromium failed or timed out.
    """
    exe = chromium()
    if exe is None:
        raise PlanecalError("no chromium executable found", hint="apt-get install -y chromium")
    url = Path(page).resolve().as_uri()
    prefix = network_isolation()
    with tempfile.TemporaryDirectory(prefix="planecal-chromium-") as profile:
        base = [*prefix, exe, *_FLAGS, f"--user-data-dir={profile}", f"--window-size={window[0]},{window[1]}"]
        try:
            p = subprocess.run([*base, "--dump-dom", url], capture_output=True, text=True, timeout=timeout)
            if screenshot is not None:
                s = subprocess.run([*base, f"--screenshot={Path(screenshot).resolve()}", url], capture_output=True,
                                   text=True, timeout=timeout)
                if s.returncode != 0 or not Path(screenshot).is_file():
                    raise PlanecalError(f"chromium could not take a screenshot of {page}: {s.stderr.strip()[-200:]}")
        except subprocess.TimeoutExpired:
            raise PlanecalError(f"chromium did not finish loading {page} in {timeout:g} s") from None
    if p.returncode != 0 or "<body" not in p.stdout:
        raise PlanecalError(f"chromium could not load {page}: {p.stderr.strip()[-200:]}")
    # the page's messages; Chromium's own pages (chrome://...) log a few of their own
    console = [line for line in p.stderr.splitlines() if "CONSOLE" in line and "source: chrome://" not in line]
    return BrowserRun(p.stdout, console, bool(prefix))
