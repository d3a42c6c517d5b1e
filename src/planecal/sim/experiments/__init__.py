"""Reproductions of the papers' experiments on synthetic data (one module per paper).

``get_experiment(name)`` returns what ``planecal simulate NAME`` runs: an
:class:`~planecal.sim.harness.Experiment` with ``run(trials=..., seed=..., runner=...) -> rows``,
``format_table(rows) -> str`` and ``to_csv(rows, path=None, force=False) -> str``.
``experiments()`` lists the names with a description. Left out, ``trials`` and ``seed`` are the
experiment's own: its seed is that of its committed table in docs/data, so
``planecal simulate NAME --trials T`` with the benchmark's ``T`` reproduces that table byte for
byte (docs/experiments/*.md list the commands). Every experiment declares its trials
as a :class:`~planecal.sim.harness.Study` and runs them on the one Monte-Carlo harness
(:mod:`planecal.sim.harness`), in-process or on Dask.
"""

from __future__ import annotations

from ..._errors import InputError
from ..harness import Experiment

__all__ = ["Experiment", "get_experiment", "experiments"]


def _zhang2003() -> dict[str, Experiment]:
    from . import zhang2003 as z

    def fig2(reading):
        return lambda trials=100, seed=None, runner=None: z.fig2(trials, seed, reading=reading, runner=runner)

    table = [
        ("zhang2003-fig1", "E1 (Fig. 1): RMS of f, x0, y0 vs image noise 0.1-1.5 px, 5 views", z.fig1),
        ("zhang2003-fig2", "E2 (Fig. 2): principal point displaced 0-30 px, y0 on image 1's principal line",
         fig2("principal-line")),
        ("zhang2003-fig2-fixed-y0", "E2, the other reading: x0 displaced, y0 = 515 fixed", fig2("fixed-y0")),
        ("zhang2003-table1", "E3 (Table 1): RMS of f, x0, y0 vs the number of images 2-15, 0.5 px", z.table1),
    ]
    return {n: Experiment(n, d, f, z.format_table, z.csv_table) for n, d, f in table}


def _ueshiba2003() -> dict[str, Experiment]:
    from . import ueshiba2003 as u

    return {
        n: Experiment(n, (f.__doc__ or "").strip().split("\n")[0], f, u.format_table, u.csv_table)
        for n, f in u.EXPERIMENTS.items()
    }


def _weima1994() -> dict[str, Experiment]:
    from . import weima1994 as w

    return dict(w.EXPERIMENTS)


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
