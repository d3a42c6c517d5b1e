"""Tests of :mod:`planecal.optim.loss`: the IRLS weight is the derivative of the loss, every loss
is quadratic near zero and grows slower beyond ``scale``, and bad arguments are refused."""

from __future__ import annotations

import numpy as np
import pytest

from planecal._errors import InputError
from planecal.optim.loss import make_loss

S = np.concatenate([np.linspace(1e-3, 0.99, 50), np.linspace(1.01, 100.0, 50)])  # avoid Huber's kink


@pytest.mark.parametrize("kind", ["linear", "huber", "cauchy"])
def test_weight_is_the_derivative_of_rho(kind):
    loss = make_loss(kind)
    h = 1e-6 * np.maximum(S, 1.0)
    numeric = (loss.rho(S + h) - loss.rho(S - h)) / (2 * h)
    # central difference: truncation ~h^2 rho''' and rounding ~eps |rho| / h, both below 1e-8 here
    np.testing.assert_allclose(loss.weight(S), numeric, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("kind", ["huber", "cauchy"])
def test_robust_losses_are_quadratic_near_zero_and_sublinear_far(kind):
    loss = make_loss(kind, 2.0)
    s = np.array([1e-8, 1e-6])
    np.testing.assert_allclose(loss.rho(s), s, rtol=1e-5)  # rho(s) = s + O(s^2)
    far = np.array([10.0, 1e3, 1e6])
    assert np.all(loss.rho(far) < far) and np.all(np.diff(loss.weight(far)) < 0)
    assert np.all(loss.weight(far) > 0)


def test_huber_is_continuous_at_its_knee_with_weight_one():
    loss = make_loss("huber")
    np.testing.assert_allclose(loss.rho(np.array([1.0 - 1e-12, 1.0 + 1e-12])), 1.0, atol=1e-11)
    np.testing.assert_array_equal(loss.weight(np.array([0.0, 0.5, 1.0])), 1.0)


@pytest.mark.parametrize(("kind", "scale", "needle"), [
    ("tukey", 1.0, "unknown loss 'tukey'"),
    ("huber", 0.0, "loss scale must be a positive number"),
    ("cauchy", float("nan"), "loss scale must be a positive number"),
])
def test_bad_arguments_are_refused(kind, scale, needle):
    with pytest.raises(InputError, match=needle):
        make_loss(kind, scale)
