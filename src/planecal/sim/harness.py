"""The one Monte-Carlo harness of the experiments: settings x trials, mapped over an executor.

An experiment declares its trials as a :class:`Study`:

* a *trial function*, module level so that it can be sent to other processes: ``trial(setting,
  rng, index) -> outcome`` for a sweep over ``settings`` (one per swept value: any picklable
  object holding what a trial needs), or ``trial(rng, index) -> outcome`` for plain repeated
  trials (``settings=None``). The outcome is any picklable value;
* the number of trials (per setting) and the master seed.

:func:`run_study` turns it into ``settings x trials`` tasks, sends them to an
:class:`~planecal.sim.executor.Executor` in chunks, and returns, per setting, the outcomes
in trial order once every chunk has come back; the experiment then reduces them to its rows.
A trial that raises a :class:`~planecal.PlanecalError` becomes a :class:`TrialFailure` (its
type and message are kept, never dropped); any other exception is a bug and propagates.

**Random streams.** Trial ``i`` of setting ``s`` draws from
``default_rng(SeedSequence(entropy, spawn_key=key + (s, i)))`` (sweeps) or ``key + (i,)``
(plain trials), where ``entropy`` and ``key`` are those of the master seed: exactly the
children of ``SeedSequence(seed).spawn`` (:func:`trial_seeds`). A trial's numbers therefore
depend only on the master seed and its own indices, not on the number of trials, the chunking,
the number of workers, the order of execution or the other trials' failures; each chunk runs
with one BLAS thread (:func:`planecal._perf.blas_threads`), as Dask workers do, so that the
floating-point results are the same bits in-process and on a cluster.

**Tables.** Every experiment writes its rows with :func:`write_csv` (one cell format,
:func:`format_cell`), and is registered as one :class:`Experiment`.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._errors import InputError, PlanecalError
from .._perf import blas_threads
from .._util import atomic_write_text
from .executor import Executor, InProcessExecutor

__all__ = [
    "TrialFailure",
    "Study",
    "Runner",
    "run_study",
    "trial_seeds",
    "master_seed",
    "format_cell",
    "csv_text",
    "write_csv",
    "Experiment",
]


@dataclass
class TrialFailure:
    """A trial whose estimator raised a planecal error: its index, the error's type and message."""

    index: int
    error_type: str
    message: str

    def __str__(self) -> str:
        return f"trial {self.index}: {self.error_type}: {self.message}"


def master_seed(seed: int | np.random.SeedSequence) -> np.random.SeedSequence:
    """The master :class:`numpy.random.SeedSequence` of an int seed (>= 0) or a SeedSequence."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or int(seed) < 0:
        raise InputError(f"the seed must be a non-negative integer, got {seed!r}")
    return np.random.SeedSequence(int(seed))


def trial_seeds(seed: int | np.random.SeedSequence, n: int) -> list[np.random.SeedSequence]:
    """``n`` independent child seeds of a master seed (the children of ``SeedSequence.spawn``).

    A :class:`numpy.random.SeedSequence` may be passed (e.g. one child per swept value of an
    experiment); it is not modified (the children are derived from its entropy and spawn
    key, not by advancing its spawn counter).
    """
    base = master_seed(seed)
    return [np.random.SeedSequence(base.entropy, spawn_key=tuple(base.spawn_key) + (i,)) for i in range(n)]


@dataclass(frozen=True)
class Study:
    """What an experiment declares: the trial function, the settings, the trials, the seed.

    Attributes
    ----------
    trial
        Module-level function (or ``functools.partial`` of one with picklable arguments):
        ``trial(setting, rng, index)`` for a sweep, ``trial(rng, index)`` without settings.
    trials
        Trials per setting (>= 1).
    seed
        Master seed (int >= 0 or SeedSequence).
    settings
        One picklable object per swept value (setting ``s`` draws from child ``s`` of the
        master seed, its trial ``i`` from that child's child ``i``), or None for plain trials
        (trial ``i`` draws from child ``i`` of the master seed).
    """

    trial: Callable[..., Any]
    trials: int
    seed: int | np.random.SeedSequence
    settings: Sequence | None = None

    def __post_init__(self) -> None:
        if not callable(self.trial):
            raise InputError(f"the trial function must be callable, got {self.trial!r}")
        if isinstance(self.trials, bool) or not isinstance(self.trials, int | np.integer) or int(self.trials) < 1:
            raise InputError(f"the number of trials must be an integer >= 1, got {self.trials!r}")
        master_seed(self.seed)
        if self.settings is not None:
            array = isinstance(self.settings, np.ndarray) and self.settings.ndim >= 1
            if isinstance(self.settings, str | bytes | dict) or not (array or isinstance(self.settings, Sequence)):
                raise InputError(f"settings must be a sequence (a list or tuple, one entry per swept value), got "
                                 f"{type(self.settings).__name__}", hint="e.g. settings=list(values)")
            if len(self.settings) == 0:
                raise InputError("a sweep needs at least one setting")
        if self.n_settings * int(self.trials) > MAX_TASKS:
            raise InputError(f"{self.n_settings} setting(s) x {int(self.trials)} trials is more than {MAX_TASKS:,} "
                             "trials in one study", hint="run the study in parts (the seeds of trial i do not depend "
                             "on the number of trials, so parts with the same seed add up)")

    @property
    def n_settings(self) -> int:
        return 1 if self.settings is None else len(self.settings)

    def tasks(self) -> list[tuple[int, int]]:
        """``(setting, trial)`` of every trial, setting-major."""
        return [(s, i) for s in range(self.n_settings) for i in range(int(self.trials))]


#: Trials one study may hold (its task list is built in memory): 10 million trials of 1 ms are
#: almost 3 hours of one core.
MAX_TASKS = 10_000_000


@dataclass
class _Chunk:
    """The work of one task: some trials of a study (picklable)."""

    trial: Callable[..., Any]
    entropy: Any
    spawn_key: tuple
    settings: dict[int, Any] | None
    tasks: list[tuple[int, int]]


def _run_chunk(chunk: _Chunk) -> list:
    """Outcomes of the chunk's trials (a :class:`TrialFailure` where a trial raised a planecal error)."""
    out = []
    with blas_threads(1):
        for s, i in chunk.tasks:
            key = chunk.spawn_key + ((i,) if chunk.settings is None else (s, i))
            rng = np.random.default_rng(np.random.SeedSequence(chunk.entropy, spawn_key=key))
            try:
                res = chunk.trial(rng, i) if chunk.settings is None else chunk.trial(chunk.settings[s], rng, i)
            except PlanecalError as exc:
                res = TrialFailure(i, type(exc).__name__, exc.message)
            out.append(res)
    return out


@dataclass(frozen=True)
class Runner:
    """How to run a study: the executor, the chunk size and a progress callback.

    Attributes
    ----------
    executor
        Where the trials run (default: in this process).
    chunk_size
        At most this many trials per task, the chunks of (nearly) one size; by default the executor's
        :meth:`~planecal.sim.executor.Executor.chunk_sizes`, chunks that shrink towards the end
        of the sweep. Either way a chunk takes trials spread over the whole sweep (every n-th,
        or a run of the bit-reversed order), so that chunks of a sweep whose trials grow in
        cost along the settings are as heavy per trial.
    progress
        ``progress(trials_done, trials_total)``, called in this process as chunks come back.
    """

    executor: Executor | None = None
    chunk_size: int | None = None
    progress: Callable[[int, int], None] | None = None

    def run(self, study: Study) -> list[list]:
        """See :func:`run_study`."""
        return run_study(study, self.executor, chunk_size=self.chunk_size, progress=self.progress)


def _spread_order(n: int) -> np.ndarray:
    """``0 .. n-1`` in bit-reversed order: any run of consecutive entries is spread evenly over
    the range (for ``n`` a power of two ``2^b``, the first ``2^k`` entries are every
    ``2^(b-k)``-th index; nearly so for other ``n``, whose order is that of ``2^b > n`` with the
    indices ``>= n`` left out), so that a chunk cut from it holds trials of every part of a
    sweep whatever its size."""
    bits = max(1, (n - 1).bit_length())
    idx = np.arange(1 << bits, dtype=np.int64)
    rev = np.zeros_like(idx)
    for b in range(bits):  # over the bits of an index, not over the trials
        rev |= ((idx >> b) & 1) << (bits - 1 - b)
    return rev[rev < n]


def _guided_chunks(n: int, sizes: Sequence[int]) -> list:
    """The trials (task positions) of chunks of the given sizes, in the order they are sent.

    Chunks of one trial keep the natural order (in-process); larger chunks are consecutive runs
    of :func:`_spread_order`, so that each of them is as heavy per trial as the whole sweep
    whose trials grow in cost along the settings."""
    sizes = [int(k) for k in sizes]
    if sum(sizes) != n or min(sizes, default=1) < 1:
        raise ValueError(f"chunk sizes {sizes} do not cut {n} tasks")  # an executor's bug
    if max(sizes, default=1) == 1:
        return [range(t, t + 1) for t in range(n)]
    order = _spread_order(n).tolist()
    ends = np.cumsum(sizes).tolist()
    return [order[a:b] for a, b in zip([0] + ends[:-1], ends)]


def run_study(
    study: Study,
    executor: Executor | None = None,
    *,
    chunk_size: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[list]:
    """Run every trial of a study; return ``outcomes[setting][trial]``.

    Each outcome is the trial function's return value or a :class:`TrialFailure`. The result
    is the same, bit for bit, for every executor and chunk size (see the module docstring);
    it is returned only when every chunk has come back.

    Parameters
    ----------
    study
        The trials.
    executor
        Default :class:`~planecal.sim.executor.InProcessExecutor`.
    chunk_size
        At most this many trials per task (>= 1), chunks of (nearly) one size, each of every
        ``n``-th trial; default the executor's
        :meth:`~planecal.sim.executor.Executor.chunk_sizes`, chunks that shrink towards the end.
    progress
        ``progress(trials_done, trials_total)``.
    """
    ex = InProcessExecutor() if executor is None else executor
    if not isinstance(ex, Executor):
        raise InputError(f"executor must be a planecal.sim.executor.Executor, got {ex!r}",
                         hint="open one with planecal.sim.executor.open_executor(workers=N)")
    if chunk_size is not None and (isinstance(chunk_size, bool) or not isinstance(chunk_size, int | np.integer)):
        raise InputError(f"the chunk size must be an integer >= 1, got {chunk_size!r}")
    tasks = study.tasks()
    if chunk_size is None:
        pieces = _guided_chunks(len(tasks), ex.chunk_sizes(len(tasks)))
    else:
        size = int(chunk_size)
        if size < 1:
            raise InputError(f"the chunk size must be at least 1, got {chunk_size}")
        n_chunks = -(-len(tasks) // size)
        pieces = [range(c, len(tasks), n_chunks) for c in range(n_chunks)]
    base = master_seed(study.seed)
    chunks = []
    for piece in pieces:
        mine = [tasks[t] for t in piece]
        settings = None if study.settings is None else {s: study.settings[s] for s in sorted({s for s, _ in mine})}
        chunks.append(_Chunk(study.trial, base.entropy, tuple(base.spawn_key), settings, mine))
    out: list[list] = [[None] * int(study.trials) for _ in range(study.n_settings)]
    done = 0
    for c, results in ex.as_completed(_run_chunk, chunks):
        for (s, i), res in zip(chunks[c].tasks, results):
            out[s][i] = res
        done += len(chunks[c].tasks)
        if progress is not None:
            progress(done, len(tasks))
    return out


# ---------------------------------------------------------------------- tables
def format_cell(v) -> str:
    """One CSV cell: text as is, integers exactly, floats with 6 significant digits, missing empty.

    ``None``, NaN and infinities (a statistic over no successful trial) are empty cells.
    """
    if v is None:
        return ""
    if isinstance(v, str):
        return v
    if isinstance(v, bool | np.bool_):
        return str(int(v))
    if isinstance(v, int | np.integer):
        return str(int(v))
    v = float(v)
    if not np.isfinite(v):
        return ""
    return f"{v:.6g}"


def csv_text(header: Sequence[str], records: Sequence[Sequence]) -> str:
    """CSV text (``\\n`` line ends) of a header and records of cells (:func:`format_cell`)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(header))
    for r in records:
        if len(r) != len(header):
            raise ValueError(f"a record has {len(r)} cells for {len(header)} columns")
        w.writerow([format_cell(v) for v in r])
    return buf.getvalue()


def write_csv(header: Sequence[str], records: Sequence[Sequence], path: str | os.PathLike | None = None, *,
              force: bool = False) -> str:
    """The CSV text of a table, also written atomically to ``path`` if given.

    An existing file is replaced only with ``force`` (:class:`~planecal.OutputExistsError`
    otherwise). Returns the text.
    """
    if not records:
        raise InputError("no rows to write")
    text = csv_text(header, records)
    if path is not None:
        atomic_write_text(path, text, force=force)
    return text


@dataclass(frozen=True)
class Experiment:
    """One experiment of ``planecal simulate NAME``.

    Attributes
    ----------
    name, description
        CLI name (``zhang2003-table1``) and one line saying what it reproduces.
    run
        ``run(trials=..., seed=..., runner=None) -> rows``; ``trials`` and ``seed`` may be
        left out for the experiment's defaults; ``runner`` (:class:`Runner`) says where the
        trials run.
    format_table
        ``format_table(rows) -> str``: the text table printed by ``planecal simulate``.
    csv_table
        ``csv_table(rows) -> (header, records)``: the CSV columns of the rows.
    """

    name: str
    description: str
    run: Callable[..., list]
    format_table: Callable[[Sequence], str]
    csv_table: Callable[[Sequence], tuple[list[str], list[list]]]

    def to_csv(self, rows: Sequence, path: str | os.PathLike | None = None, *, force: bool = False) -> str:
        """CSV text of the rows (:func:`write_csv`), written atomically to ``path`` if given."""
        if not rows:
            raise InputError("no rows to write")
        header, records = self.csv_table(rows)
        return write_csv(header, records, path, force=force)
