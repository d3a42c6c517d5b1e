"""The source distribution and the metadata: the docs that planecal's messages name are shipped."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def test_the_sdist_carries_the_docs():
    """g2-inputs: error messages and hints name docs/*.md pages, which were in neither the sdist nor the wheel.
    MANIFEST.in grafts docs/ into the sdist (a build of one, by hand, held every tracked file of docs/). No
    project URL is declared: the project has no published address, and a relative one is not a URL."""
    manifest = (ROOT / "MANIFEST.in").read_text().splitlines()
    assert "graft docs" in [line.strip() for line in manifest]
    assert (ROOT / "docs" / "index.md").is_file()
    assert "urls" not in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_the_ruff_of_the_test_extra_is_pinned():
    """g2-inputs: the style check is part of the suite, and ruff's rules change between minor releases."""
    extra = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["test"]
    ruff = [r for r in extra if re.match(r"ruff\b", r)]
    assert len(ruff) == 1 and re.fullmatch(r"ruff>=[\d.]+,<[\d.]+", ruff[0].replace(" ", "")), ruff
