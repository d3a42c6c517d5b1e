"""The package root: every public name resolves (imported on first use), nothing heavy at import."""

from __future__ import annotations

import subprocess
import sys

import pytest


def test_import_planecal_loads_no_heavy_module():
    code = ("import sys, planecal; "
            "print(sorted(k for k in sys.modules if k.split('.')[0] in ('numpy', 'scipy', 'cv2') "
            "or k.count('.') and k.startswith('planecal.') and not k.startswith(('planecal._',))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_every_public_name_resolves():
    import planecal

    for name in planecal.__all__:
        assert getattr(planecal, name) is not None, name
        assert name in dir(planecal)
    # completion offers the API and the subpackages, not the module's own imports
    assert not {"importlib", "TYPE_CHECKING", "annotations"} & set(dir(planecal))
    assert {"models", "sim", "io", "__version__"} <= set(dir(planecal))
    from planecal import Observations, calibrate, detect_images  # the from-import form too
    from planecal.observations import Observations as O2
    from planecal.solvers.single import calibrate as c2
    from planecal.targets import detect_images as d2

    assert Observations is O2 and calibrate is c2 and detect_images is d2
    assert issubclass(planecal.InputError, planecal.PlanecalError)
    with pytest.raises(AttributeError, match="no attribute 'nothing_here'"):
        planecal.nothing_here  # noqa: B018


def test_the_subpackages_are_attributes_of_a_fresh_import():
    """``planecal.models.available_models()`` right after ``import planecal`` (the user guide's forms),
    in a fresh interpreter: a subpackage was an attribute only once something had imported it."""
    code = ("import planecal; print(planecal.models.available_models()[0], planecal.io.load_rig.__name__, "
            "planecal.geometry.Pose.__name__, planecal.sim.__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ds", "load_rig", "Pose", "planecal.sim"]
    code = "import planecal; planecal.nothing"
    err = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stderr
    assert "module 'planecal' has no attribute 'nothing'" in err


def test_no_public_name_is_shadowed_by_a_submodule_of_the_same_name():
    """Importing a submodule sets it as an attribute of its package, over a function of that name:
    ``planecal.io.export`` was the module ``planecal/io/export.py`` once anything had imported it, so
    ``from planecal.io import export`` gave a module (now ``planecal.io.writers``). Every package's
    public names are checked after importing every module of the package."""
    code = r"""
import importlib, pkgutil, types, planecal
bad = []
pkgs = [planecal] + [importlib.import_module(m.name) for m in pkgutil.walk_packages(planecal.__path__, 'planecal.')
                     if m.ispkg]
for pkg in pkgs:
    for m in pkgutil.iter_modules(pkg.__path__, pkg.__name__ + '.'):
        if not m.name.endswith('__main__'):
            importlib.import_module(m.name)
for pkg in pkgs:
    for name in getattr(pkg, '__all__', ()):
        v = getattr(pkg, name)
        sub = pkg.__name__ + '.' + name
        if isinstance(v, types.ModuleType) and v.__name__ == sub and name not in ('models', 'sim', 'io', 'geometry'):
            bad.append(sub)
print(bad)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"


def test_every_public_name_is_documented():
    """F7 (fourth docs round): the docstring says every name of ``__all__`` is documented in docs/, but
    PlanecalError, FileFormatError, OutputExistsError, DetectionError, get_model and __version__ were named
    on no page. Each must occur in code (backticks) in README.md or docs/."""
    import re
    from pathlib import Path

    import planecal

    root = Path(__file__).resolve().parents[1]
    pages = [root / "README.md", *sorted((root / "docs").rglob("*.md"))]
    text = "\n".join(f.read_text(encoding="utf-8") for f in pages)
    spans = " ".join(re.findall(r"`([^`\n]+)`", text) + re.findall(r"```.*?```", text, re.S))
    missing = [n for n in planecal.__all__ if not re.search(rf"(?<![\w]){re.escape(n)}(?![\w])", spans)]
    assert not missing, f"public names no page of docs/ names: {missing}"
