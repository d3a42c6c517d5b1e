"""Tests of planecal.sim.montecarlo: reproducible independent trials, statistics, failures."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import DegenerateGeometryError, InputError
from planecal.sim.montecarlo import Trial, run_trials, trial_seeds

from conftest import confirm_equal


def _gauss_trial(rng, i):
    # estimate = truth + N(0.5, 2^2) for "a", N(0, 1) for "b"; bound 2 and 1
    return Trial({"a": 10.0 + 0.5 + 2.0 * rng.standard_normal(), "b": rng.standard_normal()},
                 {"a": 10.0, "b": 0.0}, {"a": 2.0, "b": 1.0}, {"i": i})


def test_statistics_match_direct_computation():
    s = run_trials(_gauss_trial, 50, 123)
    assert s.names == ["a", "b"] and s.n_trials == s.n_ok == 50 and not s.failures
    # recompute the same draws from the documented seed derivation
    ea, eb = [], []
    for ss in trial_seeds(123, 50):
        r = np.random.default_rng(ss)
        ea.append(0.5 + 2.0 * r.standard_normal())
        eb.append(r.standard_normal())
    ea, eb = np.array(ea), np.array(eb)
    confirm_equal(s.errors[:, 0], ea, atol=1e-12, what="errors")
    confirm_equal(s.rms("a"), np.sqrt(np.mean(ea**2)), rtol=1e-14, what="rms")
    confirm_equal(s.bias("a"), ea.mean(), rtol=1e-14, what="bias")
    confirm_equal(s.std("b"), eb.std(ddof=1), rtol=1e-14, what="std")
    confirm_equal(s.bound_rms("a"), 2.0, rtol=1e-14, what="bound rms")
    confirm_equal(s.normalized_rms("a"), np.sqrt(np.mean((ea / 2.0) ** 2)), rtol=1e-14, what="normalised rms")
    confirm_equal(s.effective_trials("a"), 50.0, rtol=1e-12, what="equal bounds: n_eff = n")
    confirm_equal(s.quantile_abs("b", 0.5), np.median(np.abs(eb)), rtol=1e-14, what="median |e|")
    assert [e["i"] for e in s.extras] == list(range(50))
    with pytest.raises(InputError):
        s.rms("c")


def test_trials_are_reproducible_and_independent_of_the_count():
    a = run_trials(_gauss_trial, 10, 99)
    b = run_trials(_gauss_trial, 25, 99)
    confirm_equal(b.errors[:10], a.errors, what="first trials unchanged by the number of trials")
    c = run_trials(_gauss_trial, 10, 100)
    assert not np.allclose(a.errors, c.errors)
    # all trials draw different streams
    assert len(np.unique(b.errors[:, 1])) == 25
    # a SeedSequence master: children depend on it and it is not consumed
    ss = np.random.SeedSequence(5)
    k1, k2 = trial_seeds(ss, 2)
    d1 = run_trials(_gauss_trial, 5, k1)
    d1b = run_trials(_gauss_trial, 5, trial_seeds(ss, 2)[0])
    d2 = run_trials(_gauss_trial, 5, k2)
    confirm_equal(d1.errors, d1b.errors, what="same child seed")
    assert not np.allclose(d1.errors, d2.errors)
    assert ss.n_children_spawned == 0
    # sample correlation between trials i and i+1 over many trials is consistent with 0
    many = run_trials(_gauss_trial, 2000, 1)
    e = many.errors[:, 1]
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 5 / np.sqrt(len(e))
    assert abs(many.bias("b")) < 5 / np.sqrt(len(e))


def test_failures_are_counted_with_messages():
    def trial(rng, i):
        if i % 3 == 1:
            raise DegenerateGeometryError(f"degenerate trial {i}", hint="ignored")
        return _gauss_trial(rng, i)

    s = run_trials(trial, 9, 4)
    assert s.n_ok == 6 and len(s.failures) == 3
    assert [f.index for f in s.failures] == [1, 4, 7]
    assert s.failures[0].error_type == "DegenerateGeometryError"
    assert s.failure_messages()[1] == "trial 4: DegenerateGeometryError: degenerate trial 4"
    confirm_equal(s.indices, [0, 2, 3, 5, 6, 8], what="indices of the successful trials")
    # the successful trials are the same as without failures (seeds do not shift)
    ref = run_trials(_gauss_trial, 9, 4)
    confirm_equal(s.errors, ref.errors[[0, 2, 3, 5, 6, 8]], what="seeds do not shift after a failure")

    def buggy(rng, i):
        raise ZeroDivisionError("a bug")

    with pytest.raises(ZeroDivisionError):
        run_trials(buggy, 2, 0)


def test_all_failed_and_bad_arguments():
    def trial(rng, i):
        raise DegenerateGeometryError("no")

    s = run_trials(trial, 3, 0, names=("f",))
    assert s.n_ok == 0 and np.isnan(s.rms("f")) and len(s.failures) == 3
    with pytest.raises(InputError):
        run_trials(_gauss_trial, 0, 0)


def test_effective_trials_for_mixed_bounds():
    bounds = np.r_[np.ones(90), 10.0 * np.ones(10)]

    def trial(rng, i):
        return Trial({"a": bounds[i] * rng.standard_normal()}, {"a": 0.0}, {"a": bounds[i]})

    s = run_trials(trial, 100, 8)
    w = bounds**2
    confirm_equal(s.effective_trials("a"), w.sum() ** 2 / np.sum(w**2), rtol=1e-12, what="n_eff")
    assert s.effective_trials("a") < 15
