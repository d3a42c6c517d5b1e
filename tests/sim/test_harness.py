"""The one Monte-Carlo harness: seeds, chunking, failures, the CSV writer, the experiment type."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import DegenerateGeometryError, InputError, OutputExistsError
from planecal.sim.executor import CHUNKS_PER_WORKER, Executor, InProcessExecutor
from planecal.sim.harness import (
    Experiment,
    Runner,
    Study,
    TrialFailure,
    _guided_chunks,
    _spread_order,
    format_cell,
    run_study,
    trial_seeds,
    write_csv,
)


def _draw(setting, rng, index):
    # two numbers and the setting: enough to see which stream a trial got
    return (setting, index, rng.standard_normal(), rng.integers(1 << 62))


def _plain(rng, index):
    return (index, rng.standard_normal())


def _sometimes_fails(setting, rng, index):
    if (setting + index) % 3 == 0:
        raise DegenerateGeometryError(f"degenerate {setting}/{index}", hint="ignored")
    return rng.standard_normal()


def _buggy(rng, index):
    raise ZeroDivisionError("a bug")


class _Reversed(Executor):
    """Runs every item, then hands the results back last first (a cluster finishing out of order)."""

    workers = 3

    def as_completed(self, fn, items):
        res = [fn(it) for it in items]
        yield from reversed(list(enumerate(res)))


def test_streams_are_numpy_spawn_children():
    """Sweep: trial i of setting s draws from SeedSequence(seed).spawn(S)[s].spawn(n)[i]."""
    out = run_study(Study(_draw, 4, 123, settings=["a", "b", "c"]))
    kids = np.random.SeedSequence(123).spawn(3)
    for s, per_setting in enumerate(out):
        grand = kids[s].spawn(4)
        for i, (name, idx, x, k) in enumerate(per_setting):
            rng = np.random.default_rng(grand[i])
            assert (name, idx) == ("abc"[s], i)
            assert x == rng.standard_normal() and k == rng.integers(1 << 62)
    # plain trials: trial i draws from child i of the master seed
    plain = run_study(Study(_plain, 5, 9))[0]
    for i, (idx, x) in enumerate(plain):
        assert idx == i and x == np.random.default_rng(np.random.SeedSequence(9).spawn(5)[i]).standard_normal()
    assert [s.spawn_key for s in trial_seeds(9, 3)] == [(0,), (1,), (2,)]


@pytest.mark.parametrize("chunk", [1, 2, 5, 7, 100])
def test_results_do_not_depend_on_the_chunking_or_the_order(chunk):
    study = Study(_draw, 6, 2024, settings=list(range(4)))
    ref = run_study(study, chunk_size=1)
    assert run_study(study, chunk_size=chunk) == ref
    assert run_study(study, _Reversed(), chunk_size=chunk) == ref
    # more trials: the first ones are unchanged
    more = run_study(Study(_draw, 9, 2024, settings=list(range(4))), chunk_size=chunk)
    assert [m[:6] for m in more] == ref


def test_strided_chunks_cover_every_trial_once():
    seen = []

    class Spy(InProcessExecutor):
        def as_completed(self, fn, items):
            for c in items:
                seen.append(list(c.tasks))
            yield from super().as_completed(fn, items)

    run_study(Study(_draw, 5, 1, settings=[0, 1, 2]), Spy(), chunk_size=4)
    assert len(seen) == 4 and sorted(t for c in seen for t in c) == [(s, i) for s in range(3) for i in range(5)]
    assert seen[0] == [(0, 0), (0, 4), (1, 3), (2, 2)], "every n-th trial: chunks of similar cost"


def test_guided_chunks_shrink_cover_every_trial_once_and_change_no_result():
    """The default chunking of a cluster: long chunks first, short ones last, each spread over the sweep."""
    study = Study(_draw, 50, 77, settings=list(range(6)))  # 300 trials
    ex = _Reversed()  # 3 workers
    sizes = ex.chunk_sizes(300)
    assert sum(sizes) == 300 and sizes == sorted(sizes, reverse=True)
    assert sizes[0] == -(-300 // (CHUNKS_PER_WORKER // 2 * 3)) and sizes[0] > 2 * sizes[-2]
    seen = []

    class Spy(_Reversed):
        def as_completed(self, fn, items):
            seen.extend(list(c.tasks) for c in items)
            yield from super().as_completed(fn, items)

    out = run_study(study, Spy())
    assert out == run_study(study, chunk_size=1)
    assert [len(c) for c in seen] == sizes
    assert sorted(t for c in seen for t in c) == study.tasks()
    for c in seen:  # a chunk of 12 or more trials reaches every setting, not one part of the sweep
        if len(c) >= 12:
            assert {s for s, _ in c} == set(range(6)), c
    assert any(len(c) >= 12 for c in seen)
    assert _spread_order(8).tolist() == [0, 4, 2, 6, 1, 5, 3, 7]
    for n in (1, 2, 5, 1000):
        assert sorted(_spread_order(n).tolist()) == list(range(n))


@pytest.mark.parametrize("workers", [1, 2, 3, 100])
@pytest.mark.parametrize("n", [1, 2, 3, 7, 100, 1400, 15000])
def test_chunk_sizes_shrink_to_a_floor_and_sum_to_the_trials(n, workers):
    class Fake(Executor):
        pass

    ex = Fake()
    ex.workers = workers
    sizes = ex.chunk_sizes(n)
    floor = max(1, -(-ex.chunk_size(n) // 4))
    assert sum(sizes) == n and min(sizes) >= 1 and sizes == sorted(sizes, reverse=True)
    assert min(sizes[:-1], default=floor) >= floor, "only the last chunk may be below the floor"
    assert sizes[0] == max(floor, min(n, -(-n // (CHUNKS_PER_WORKER // 2 * workers))))
    chunks = _guided_chunks(n, sizes)
    assert sorted(t for c in chunks for t in c) == list(range(n))
    with pytest.raises(ValueError):
        _guided_chunks(n + 1, sizes)


def test_in_process_runs_trials_one_by_one_in_order():
    seen = []

    class Spy(InProcessExecutor):
        def as_completed(self, fn, items):
            seen.extend(list(c.tasks) for c in items)
            yield from super().as_completed(fn, items)

    run_study(Study(_draw, 2, 1, settings=[0, 1]), Spy())
    assert seen == [[(0, 0)], [(0, 1)], [(1, 0)], [(1, 1)]]


def test_failures_become_trial_failures_and_bugs_propagate():
    out = run_study(Study(_sometimes_fails, 4, 5, settings=[0, 1]), chunk_size=3)
    for s in range(2):
        for i in range(4):
            o = out[s][i]
            if (s + i) % 3 == 0:
                assert isinstance(o, TrialFailure) and o.index == i and o.error_type == "DegenerateGeometryError"
                assert str(o) == f"trial {i}: DegenerateGeometryError: degenerate {s}/{i}"
            else:
                assert isinstance(o, float)
    with pytest.raises(ZeroDivisionError):
        run_study(Study(_buggy, 2, 0))


def test_progress_counts_trials():
    calls = []
    run_study(Study(_draw, 3, 0, settings=[0, 1]), chunk_size=2, progress=lambda d, n: calls.append((d, n)))
    assert calls == [(2, 6), (4, 6), (6, 6)]
    calls.clear()
    Runner(progress=lambda d, n: calls.append((d, n))).run(Study(_plain, 3, 0))
    assert calls == [(1, 3), (2, 3), (3, 3)], "in-process: one trial per task"


def test_bad_studies():
    for trials in (0, -1, 2.5, True):
        with pytest.raises(InputError, match="trials"):
            Study(_plain, trials, 0)
    for seed in (-1, 1.5, "7"):
        with pytest.raises(InputError, match="seed"):
            Study(_plain, 2, seed)
    with pytest.raises(InputError, match="setting"):
        Study(_draw, 2, 0, settings=[])
    with pytest.raises(InputError, match="chunk size"):
        run_study(Study(_plain, 2, 0), chunk_size=0)


def test_format_cell_and_write_csv(tmp_path):
    assert [format_cell(v) for v in (None, "TP2", 3, np.int64(4), 0.0, 100.0, 1.0 / 3, 1234567.0, 2.5e-13)] == [
        "", "TP2", "3", "4", "0", "100", "0.333333", "1.23457e+06", "2.5e-13"]
    assert [format_cell(v) for v in (float("nan"), float("inf"), np.float64(-np.inf))] == ["", "", ""]
    p = tmp_path / "t.csv"
    text = write_csv(["a", "b"], [[1, 0.5], ["x", None]], p)
    assert text == "a,b\n1,0.5\nx,\n" and p.read_text() == text
    with pytest.raises(OutputExistsError):
        write_csv(["a"], [[1]], p)
    write_csv(["a"], [[2]], p, force=True)
    assert p.read_text() == "a\n2\n"
    with pytest.raises(InputError):
        write_csv(["a"], [], tmp_path / "empty.csv")
    with pytest.raises(ValueError, match="cells"):
        write_csv(["a", "b"], [[1]])


def test_experiment_type():
    def run(trials=2, seed=0, runner=None):
        out = (runner or Runner()).run(Study(_plain, trials, seed))[0]
        return [{"i": i, "x": x} for i, x in out]

    exp = Experiment("demo", "a demo", run, lambda rows: "table", lambda rows: (["i", "x"], [[r["i"], r["x"]]
                                                                                           for r in rows]))
    rows = exp.run(trials=3, seed=1, runner=Runner(_Reversed(), chunk_size=2))
    assert exp.to_csv(rows) == exp.to_csv(exp.run(trials=3, seed=1))
    assert exp.to_csv(rows).splitlines()[0] == "i,x"


def test_every_registered_experiment_is_the_one_type():
    from planecal.sim.experiments import experiments, get_experiment

    names = experiments()
    assert len(names) == 16
    for n in names:
        e = get_experiment(n)
        assert isinstance(e, Experiment) and e.name == n and e.description
    with pytest.raises(InputError, match="unknown experiment"):
        get_experiment("zhang2003-fig9")


@pytest.mark.parametrize("name,trials", [("zhang2003-fig1", 1), ("ueshiba2003-fig7", 1), ("weima1994-explicit", 1)])
def test_paper_experiments_are_the_same_on_any_executor(name, trials):
    """A real experiment per paper: the same CSV for one trial per task, and for big chunks handed back in reverse."""
    from planecal.sim.experiments import get_experiment

    exp = get_experiment(name)
    ref = exp.to_csv(exp.run(trials=trials, seed=11))
    assert exp.to_csv(exp.run(trials=trials, seed=11, runner=Runner(_Reversed(), chunk_size=3))) == ref
    assert exp.to_csv(exp.run(trials=trials, seed=11, runner=Runner(_Reversed(), chunk_size=1))) == ref


def test_bad_study_arguments_are_input_errors():
    """Each was a bare KeyError / TypeError / AttributeError, or (10**9 trials) a hang building the task list."""
    with pytest.raises(InputError, match="more than 10,000,000 trials"):
        Study(_plain, 10**9, 0)
    for settings in ({"a": 1}, {1, 2}, 5, "abc"):
        with pytest.raises(InputError, match="settings must be a sequence"):
            Study(_draw, 2, 0, settings=settings)
    with pytest.raises(InputError, match="must be callable"):
        Study(None, 2, 0)
    assert len(run_study(Study(_draw, 2, 0, settings=np.linspace(0.1, 1.0, 3)))) == 3  # arrays and ranges are sweeps
    assert len(run_study(Study(_draw, 2, 0, settings=range(4)))) == 4
    with pytest.raises(InputError, match="executor must be"):
        run_study(Study(_plain, 2, 0), "dask")
    for size in ("a", 1.7, True):
        with pytest.raises(InputError, match="chunk size must be an integer"):
            run_study(Study(_plain, 2, 0), chunk_size=size)
