"""Error statistics of independent, reproducible trials (estimates against known truths).

A *trial function* ``trial(rng, index) -> Trial`` draws one synthetic data set with the
generator it is given, runs an estimator and returns the estimates, the truths and,
optionally, the Cramér-Rao bound (standard deviations) of that trial's configuration.
:func:`run_trials` runs such trials on the Monte-Carlo harness (:mod:`planecal.sim.harness`:
one independent generator per trial from a single master seed by
``np.random.SeedSequence(seed).spawn``, on any executor) and :func:`summarize` collects their
errors. Trial ``i`` sees the same random numbers whatever the number of trials, the order of
execution, the executor or the other trials' failures.

Statistics over the successful trials, per quantity ``q`` with error ``e_i = est_i - truth_i``:

* ``rms = sqrt(mean e_i^2)``, ``bias = mean e_i``, ``std`` = sample standard deviation;
* ``bound_rms = sqrt(mean crlb_i^2)``: the bound on the RMS of an unbiased estimator over the
  same mixture of configurations (for fixed configurations it is the CRLB itself);
* ``normalized_rms = sqrt(mean (e_i / crlb_i)^2)``: 1 for an efficient estimator; its relative
  sampling error is about ``1 / sqrt(2 n)`` whatever the spread of the configurations;
* ``effective_trials = (sum crlb_i^2)^2 / sum crlb_i^4`` (Satterthwaite): for an efficient
  estimator ``rms^2 / bound_rms^2`` is approximately ``chi^2_nu / nu`` with ``nu`` this number,
  so the relative sampling error of ``rms / bound_rms`` is about ``1 / sqrt(2 nu)``; ``nu = n``
  for a fixed configuration and much less when a few configurations have large bounds.

A trial that raises a :class:`~planecal.PlanecalError` is recorded as a failure with its
exception type and message (never dropped silently); any other exception is a bug and
propagates.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .._errors import InputError
from .harness import Runner, Study, TrialFailure, trial_seeds

__all__ = ["Trial", "TrialFailure", "MonteCarloSummary", "run_trials", "summarize", "trial_seeds"]


@dataclass
class Trial:
    """Outcome of one successful trial.

    Attributes
    ----------
    estimate, truth
        Value of every quantity, by name (same keys).
    bound
        Cramér-Rao bound on the standard deviation of (some of) the quantities for this
        trial's configuration, or None.
    extra
        Anything else worth keeping (e.g. sigma0, iterations).
    """

    estimate: dict[str, float]
    truth: dict[str, float]
    bound: dict[str, float] | None = None
    extra: dict = field(default_factory=dict)


@dataclass
class MonteCarloSummary:
    """Statistics of :func:`run_trials`.

    Attributes
    ----------
    names
        Quantities, in the order of the arrays.
    n_trials
        Trials run (successful + failed).
    errors
        (n_ok, k) ``estimate - truth`` of the successful trials.
    bounds
        (n_ok, k) per-trial CRLB standard deviations (NaN where not given).
    indices
        (n_ok,) trial index of each row.
    failures
        The failed trials, with their messages.
    extras
        ``extra`` dict of every successful trial.
    """

    names: list[str]
    n_trials: int
    errors: np.ndarray
    bounds: np.ndarray
    indices: np.ndarray
    failures: list[TrialFailure]
    extras: list[dict]

    @property
    def n_ok(self) -> int:
        return int(self.errors.shape[0])

    def _col(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            have = ", ".join(self.names) or "none (no trial succeeded, and summarize was given no names)"
            raise InputError(f"no quantity {name!r}; have {have}") from None

    def rms(self, name: str) -> float:
        """RMS of ``estimate - truth`` over the successful trials (NaN if none)."""
        e = self.errors[:, self._col(name)]
        return float(np.sqrt(np.mean(e * e))) if len(e) else float("nan")

    def bias(self, name: str) -> float:
        e = self.errors[:, self._col(name)]
        return float(np.mean(e)) if len(e) else float("nan")

    def std(self, name: str) -> float:
        e = self.errors[:, self._col(name)]
        return float(np.std(e, ddof=1)) if len(e) > 1 else float("nan")

    def bound_rms(self, name: str) -> float:
        """``sqrt(mean crlb_i^2)`` over the successful trials (NaN if no bounds)."""
        b = self.bounds[:, self._col(name)]
        return float(np.sqrt(np.mean(b * b))) if len(b) else float("nan")

    def normalized_rms(self, name: str) -> float:
        """``sqrt(mean (e_i / crlb_i)^2)`` (1 for an efficient unbiased estimator)."""
        k = self._col(name)
        z = self.errors[:, k] / self.bounds[:, k]
        return float(np.sqrt(np.mean(z * z))) if len(z) else float("nan")

    def effective_trials(self, name: str) -> float:
        """Satterthwaite's effective number of trials ``(sum b_i^2)^2 / sum b_i^4`` of the bounds."""
        b2 = self.bounds[:, self._col(name)] ** 2
        return float(np.sum(b2) ** 2 / np.sum(b2 * b2)) if len(b2) else float("nan")

    def quantile_abs(self, name: str, q: float) -> float:
        """Quantile ``q`` of ``|estimate - truth|``."""
        e = np.abs(self.errors[:, self._col(name)])
        return float(np.quantile(e, q)) if len(e) else float("nan")

    def failure_messages(self) -> list[str]:
        return [f"trial {f.index}: {f.error_type}: {f.message}" for f in self.failures]


def summarize(outcomes: Sequence, names: Sequence[str] | None = None) -> MonteCarloSummary:
    """Statistics of the outcomes of one setting (:class:`Trial` or :class:`TrialFailure`, in trial order).

    ``names``: the quantities to collect (default: the keys of the first successful trial's
    estimate).
    """
    rows, brows, idx, extras = [], [], [], []
    failures: list[TrialFailure] = []
    keys = list(names) if names is not None else None
    for i, out in enumerate(outcomes):
        if isinstance(out, TrialFailure):
            failures.append(out)
            continue
        if keys is None:
            keys = list(out.estimate)
        rows.append([out.estimate[k] - out.truth[k] for k in keys])
        b = out.bound or {}
        brows.append([b.get(k, np.nan) for k in keys])
        idx.append(i)
        extras.append(out.extra)
    keys = keys or []
    k = len(keys)
    return MonteCarloSummary(
        keys,
        len(outcomes),
        np.asarray(rows, dtype=np.float64).reshape(len(rows), k),
        np.asarray(brows, dtype=np.float64).reshape(len(rows), k),
        np.asarray(idx, dtype=np.int64),
        failures,
        extras,
    )


def run_trials(
    trial: Callable[[np.random.Generator, int], Trial],
    n_trials: int,
    seed: int | np.random.SeedSequence,
    *,
    names: Sequence[str] | None = None,
    runner: Runner | None = None,
) -> MonteCarloSummary:
    """Run ``n_trials`` independent trials and collect their errors.

    Parameters
    ----------
    trial
        ``trial(rng, index) -> Trial``; may raise :class:`~planecal.PlanecalError` (counted
        as a failure). To run on other processes it must be picklable (a module-level
        function or a ``functools.partial`` of one).
    n_trials
        Number of trials (>= 1).
    seed
        Master seed (int or SeedSequence); trial ``i`` uses ``default_rng(trial_seeds(seed, n)[i])``.
    names
        Quantities to collect (default: the keys of the first successful trial's estimate).
    runner
        Where and how the trials run (:class:`~planecal.sim.harness.Runner`; default in-process).

    Returns
    -------
    MonteCarloSummary
    """
    if isinstance(n_trials, bool) or not isinstance(n_trials, int | np.integer) or int(n_trials) < 1:
        raise InputError(f"n_trials must be >= 1, got {n_trials}")
    outcomes = (runner or Runner()).run(Study(trial, int(n_trials), seed))[0]
    return summarize(outcomes, names)
