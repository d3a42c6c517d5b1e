"""Reproductions of the papers' experiments on synthetic data (one module per paper).

``get_experiment(name)`` returns what ``planecal simulate NAME`` runs: an object with
``run(trials=..., seed=...) -> rows``, ``format_table(rows) -> str`` and
``to_csv(rows, path, force=False)``. ``experiments()`` lists the names with a description.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..._errors import InputError

__all__ = ["Experiment", "get_experiment", "experiments"]


@dataclass(frozen=True)
class Experiment:
    """One ``planecal simulate`` experiment."""

    name: str
    description: str
    run: Callable[..., list]
    format_table: Callable
    to_csv: Callable


def _zhang2003() -> dict[str, Experiment]:
    from . import zhang2003 as z

    def fig2(reading):
        return lambda trials=100, seed=20032: z.fig2(trials, seed, reading=reading)

    table = [
        ("zhang2003-fig1", "E1 (Fig. 1): RMS of f, x0, y0 vs image noise 0.1-1.5 px, 5 views", z.fig1),
        ("zhang2003-fig2", "E2 (Fig. 2): principal point displaced 0-30 px, y0 on image 1's principal line",
         fig2("principal-line")),
        ("zhang2003-fig2-fixed-y0", "E2, the other reading: x0 displaced, y0 = 515 fixed", fig2("fixed-y0")),
        ("zhang2003-table1", "E3 (Table 1): RMS of f, x0, y0 vs the number of images 2-15, 0.5 px", z.table1),
    ]
    return {n: Experiment(n, d, f, z.format_table, z.to_csv) for n, d, f in table}


def _ueshiba2003() -> dict[str, Experiment]:
    from . import ueshiba2003 as u

    return {
        n: Experiment(n, (f.__doc__ or "").strip().split("\n")[0], f, u.format_table, u.to_csv)
        for n, f in u.EXPERIMENTS.items()
    }


def _weima1994() -> dict[str, Experiment]:
    from . import weima1994 as w

    return {n: Experiment(n, e.description, e.run, e.format_table, e.to_csv) for n, e in w.EXPERIMENTS.items()}


_SOURCES = {"zhang2003": _zhang2003, "ueshiba2003": _ueshiba2003, "weima1994": _weima1994}


def experiments() -> dict[str, str]:
    """Every experiment name with its one-line description."""
    out = {}
    for src in _SOURCES.values():
        out.update({n: e.description for n, e in src().items()})
    return out


def get_experiment(name: str) -> Experiment:
    """The experiment called ``name`` (e.g. ``zhang2003-table1``)."""
    paper = name.split("-", 1)[0]
    if paper in _SOURCES:
        exps = _SOURCES[paper]()
        if name in exps:
            return exps[name]
    raise InputError(
        f"unknown experiment {name!r}",
        hint="known experiments: " + ", ".join(sorted(experiments())),
    )
