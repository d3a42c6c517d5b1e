"""The public API reads well in ``help()`` and an IDE: every public callable has type hints on every
parameter and its return, and a docstring; a docstring of a function taking or giving arrays names
their shapes.

"Public" is ``planecal.__all__``, the ``__all__`` of every subpackage that has one, and the functions of
the subpackages without one (solvers, sim, report) that the docs name for users. Classes count with
their public methods and properties (inherited docstrings count: ``help()`` shows them).
"""

from __future__ import annotations

import importlib
import inspect
import re

import pytest

import planecal

_SUBPACKAGES = ("models", "geometry", "targets", "io")
#: docs-named callables of the subpackages without ``__all__`` (docs/user_guide.md, docs/report.md, ...)
_NAMED = {
    "solvers": ("observability.UndeterminedError", "measure.measure", "single.check_views",
                "results.CalibrationResult"),
    "sim": ("scene.synthesize", "scene.inside_fold", "scene.wide_camera", "weak.weak_dataset", "render.render",
            "rig_scene.rig_crlb", "ring.ring_rig"),
    "report": ("summary.format_calibration", "uncertainty.projection_uncertainty", "html.render_report"),
}
#: a shape in a docstring: ``(N, 2)``, ``(..., 3)``, ``(V, 3, 3)``, ``4x4``, ``3 x 3``, or the word
_SHAPE = re.compile(r"\d+\s*x\s*\d+|\(\s*(?:\.\.\.|[A-Z]\w{0,2}|n_\w+|\d+)\s*[,)]|shape")

#: known gaps in files outside the eighth round's docstring pass (observations.py, io/, _errors.py): the
#: lead's list of what is left; each must still be a gap (remove it from here when it is fixed)
_PENDING: dict[str, str] = {}


def _public() -> dict[str, object]:
    items = {f"planecal.{n}": getattr(planecal, n) for n in planecal.__all__ if n != "__version__"}
    for pkg in _SUBPACKAGES:
        mod = importlib.import_module(f"planecal.{pkg}")
        items.update({f"{pkg}.{n}": getattr(mod, n) for n in mod.__all__})
    for pkg, names in _NAMED.items():
        for dotted in names:
            module, name = dotted.rsplit(".", 1)
            items[f"{pkg}.{dotted}"] = getattr(importlib.import_module(f"planecal.{pkg}.{module}"), name)
    return items


def _arrays(annotation: object) -> bool:
    text = annotation if isinstance(annotation, str) else repr(annotation)
    return any(w in text for w in ("ndarray", "ArrayLike", "NDArray"))


def _function_gaps(f, *, method: bool, init: bool = False) -> list[str]:
    try:
        sig = inspect.signature(f)
    except (TypeError, ValueError):  # a builtin
        return []
    gaps = []
    skip = ("self", "cls") if method else ()
    unhinted = [n for n, p in sig.parameters.items() if p.annotation is inspect.Parameter.empty and n not in skip]
    if unhinted:
        gaps.append(f"no hint: {', '.join(unhinted)}")
    if sig.return_annotation is inspect.Signature.empty and not init:
        gaps.append("no return hint")
    doc = inspect.getdoc(f)
    if not init and not doc:
        gaps.append("no docstring")
    arrays = [p.annotation for p in sig.parameters.values()] + [sig.return_annotation]
    if doc and any(_arrays(a) for a in arrays) and not _SHAPE.search(doc):
        gaps.append("no shape in docstring")
    return gaps


def _gaps() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for qual, obj in _public().items():
        if inspect.isclass(obj):
            if not inspect.getdoc(obj) or (obj.__doc__ or "").startswith(obj.__name__ + "("):  # (a dataclass's own)
                out.setdefault(qual, []).append("no docstring")
            for name, raw in vars(obj).items():
                if name.startswith("_") and name != "__init__":
                    continue
                if name == "__init__" and (hasattr(obj, "__dataclass_fields__") or getattr(obj, "_is_protocol", False)):
                    continue  # (generated)
                if isinstance(raw, property):
                    gaps = []
                    if not inspect.getdoc(raw):
                        gaps.append("no docstring")
                    if inspect.signature(raw.fget).return_annotation is inspect.Signature.empty:
                        gaps.append("no return hint")
                elif isinstance(raw, staticmethod | classmethod) or inspect.isfunction(raw):
                    # through the class: an override without a docstring shows its base's in help()
                    gaps = _function_gaps(getattr(obj, name), method=not isinstance(raw, staticmethod),
                                          init=name == "__init__")
                else:
                    continue
                if gaps:
                    out.setdefault(f"{qual}.{name}", []).extend(gaps)
        elif callable(obj):
            gaps = _function_gaps(obj, method=False)
            if gaps:
                out.setdefault(qual, []).extend(gaps)
    return out


def test_every_public_callable_is_hinted_and_documented():
    gaps = {k: v for k, v in _gaps().items() if k not in _PENDING}
    assert not gaps, "public callables without hints or docstrings:\n" + "\n".join(
        f"  {k}: {'; '.join(v)}" for k, v in sorted(gaps.items()))


def test_the_pending_gaps_are_still_gaps():
    """Each entry of ``_PENDING`` names a real gap; a fixed one must leave the list (so that it cannot come
    back unnoticed)."""
    gaps = _gaps()
    fixed = sorted(k for k in _PENDING if k not in gaps)
    assert not fixed, f"fixed, remove from _PENDING: {fixed}"


def test_the_check_finds_a_function_that_loses_its_hints():
    def documented(points: object) -> object:
        """Pixels ``(..., 2)`` of points ``(..., 3)``."""

    def bare(points, n=3):
        return points

    def shapeless(points: ArrayLike) -> ArrayLike:  # noqa: F821 (a string annotation, never evaluated)
        """Pixels of points."""

    assert _function_gaps(documented, method=False) == []
    assert _function_gaps(bare, method=False) == ["no hint: points, n", "no return hint", "no docstring"]
    assert _function_gaps(shapeless, method=False) == ["no shape in docstring"]


@pytest.mark.parametrize("name", ["calibrate", "calibrate_rig", "calibrate_twoplane", "measure", "detect_images",
                                  "projection_uncertainty", "undistort_map"])
def test_the_main_entry_points_say_what_they_raise(name):
    """``help(planecal.calibrate)`` etc. list the exceptions (numpydoc ``Raises``)."""
    doc = inspect.getdoc(getattr(planecal, name))
    assert re.search(r"^Raises\n-+\n", doc, re.M), name
