"""The code base is `ruff check` clean (part of the suite so CI enforces it)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_ruff_clean():
    exe = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    if not Path(exe).exists() and shutil.which("ruff") is None:
        pytest.skip("ruff is not installed (pip install -e '.[test]' installs it)")
    out = subprocess.run([exe, "check", "src", "tests", "benchmarks"], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def _sources():
    files = sorted((ROOT / "src").rglob("*.py"))
    assert files, "no sources found"
    return files


def test_no_reference_outside_the_repository():
    """Code cites docs/ (or a paper), never the development spec a user of the repository lacks."""
    import re

    bad = re.compile(r"\.\./shared|shared/spec|CONVENTIONS(\.md)? ?§|\bspec ?§|\bspec ``|spec_notes")
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}" for p in _sources()
            for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if bad.search(line)]
    assert not hits, "cite docs/... sections instead:\n" + "\n".join(hits)


def _numbered_headings(doc: Path) -> set[str]:
    """Section numbers of a docs page: ``## 3. Title`` -> "3", ``### 2.1 Title`` -> "2.1", ``## B4. Title`` -> "B4"."""
    import re

    found, code = set(), False
    for line in doc.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            code = not code
        m = None if code else re.match(r"#{2,4} ([A-Z]?\d+(?:\.\d+)*)\.? ", line)
        if m:
            found.add(m.group(1))
    return found


def test_every_docs_section_citation_resolves():
    """Every ``docs/X.md §N`` (also ``§N-§M``, ``§N, §M``) in src/ names an existing numbered heading."""
    import re

    cite = re.compile(r"docs/([\w/]+\.md)((?:[ ,;+\-–and]*§[A-Z]?\d+(?:\.\d+)*)+)")
    headings: dict[str, set[str]] = {}
    missing, n = [], 0
    for p in _sources():
        text = p.read_text(encoding="utf-8")
        for m in cite.finditer(re.sub(r"\n\s*", " ", text)):
            doc = ROOT / "docs" / m.group(1)
            if not doc.exists():
                missing.append(f"{p.relative_to(ROOT)}: docs/{m.group(1)} does not exist")
                continue
            have = headings.setdefault(m.group(1), _numbered_headings(doc))
            for sec in re.findall(r"§([A-Z]?\d+(?:\.\d+)*)", m.group(2)):
                n += 1
                if sec not in have:
                    missing.append(f"{p.relative_to(ROOT)}: docs/{m.group(1)} has no section §{sec}")
    assert n > 50, f"only {n} section citations found: the pattern no longer matches the code"
    assert not missing, "\n".join(missing)


def test_test_modules_outside_packages_have_unique_names():
    """pytest imports a test module outside a package by its base name: two of one name (tests/io/test_opencv.py and
    tests/models/test_opencv.py) stop the whole collection ('import file mismatch') on a clean clone, while a tree
    that ran one of them before does not show it."""
    from collections import Counter
    from pathlib import Path

    tests = Path(__file__).resolve().parent
    loose = [p for p in tests.rglob("test_*.py") if not (p.parent / "__init__.py").exists()]
    twice = sorted(n for n, k in Counter(p.name for p in loose).items() if k > 1)
    assert not twice, f"test modules of one name outside a package: {twice} (rename one, e.g. test_<area>_<name>.py)"
