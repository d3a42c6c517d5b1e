"""Levenberg-Marquardt on a small dense problem: the normal equations of ``(r, J)`` as a
:class:`~planecal.optim.lm.SchurSystem` with no eliminated blocks, and :func:`dense_lm`.

Used by the solvers whose unknowns are a handful of parameters without per-view blocks (Tsai,
the M-matrix and radial-invariant baselines, the two-plane mappings): one LM for the project
(:func:`planecal.optim.levenberg_marquardt`), one place that turns a dense Jacobian into the
system it solves.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .lm import LMOptions, SchurSystem, levenberg_marquardt, schur_covariance

__all__ = ["DenseFit", "DenseProblem", "dense_lm", "dense_system"]


def dense_system(r: np.ndarray, J: np.ndarray) -> SchurSystem:
    """Gauss-Newton normal equations ``J^T J``, ``J^T r`` of residuals ``r`` (m,) and ``J`` (m, n),
    all parameters reduced (no eliminated blocks); ``cost = 0.5 |r|^2``."""
    n = J.shape[1]
    return SchurSystem(J.T @ J, np.zeros((n, 0, 0)), np.zeros((0, 0, 0)), J.T @ r, np.zeros((0, 0)),
                       0.5 * float(r @ r))


class DenseProblem:
    """A dense least-squares problem in the form :func:`~planecal.optim.levenberg_marquardt` expects.

    ``fun(x, jac)`` returns the residuals (m,) if not ``jac``, else ``(r, J)`` with ``J`` (m, n)
    analytic; the state is the vector ``x`` (n,) and a step is added to it.
    """

    def __init__(self, fun: Callable, n: int) -> None:
        self.fun = fun
        self.n = n

    def cost(self, x) -> float:
        r = self.fun(x, False)
        c = 0.5 * float(r @ r)
        return c if np.isfinite(c) else np.inf

    def linearize(self, x) -> SchurSystem:
        r, J = self.fun(x, True)
        return dense_system(r, J)

    def retract(self, x, d_r, d_e):
        return x + d_r


@dataclass
class DenseFit:
    """Outcome of :func:`dense_lm`.

    Attributes
    ----------
    x
        (n,) solution.
    residuals
        (m,) residuals at the solution.
    jacobian
        (m, n) Jacobian at the solution.
    covariance
        (n, n) ``sigma0^2 (J^T J)^-1`` (pseudo-inverse restricted to the observable subspace if
        singular; then ``rank_ok`` is False).
    sigma0
        ``sqrt(r^T r / (m - n))``.
    condition
        Condition number of ``J^T J`` after Jacobi scaling (unit diagonal).
    rank_ok, iterations, converged, stop_reason
        Optimiser record.
    """

    x: np.ndarray
    residuals: np.ndarray
    jacobian: np.ndarray
    covariance: np.ndarray
    sigma0: float
    condition: float
    rank_ok: bool
    iterations: int
    converged: bool
    stop_reason: str

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.residuals**2))) if self.residuals.size else 0.0


def dense_lm(fun: Callable, x0, *, max_iterations: int = 100) -> DenseFit:
    """Levenberg-Marquardt (:func:`planecal.optim.levenberg_marquardt`) on a small dense problem.

    Parameters
    ----------
    fun
        ``fun(x, jac) -> r`` (m,) if not ``jac``, else ``(r, J)`` with ``J`` (m, n) analytic.
    x0
        (n,) start.
    max_iterations
        LM iteration limit.
    """
    x0 = np.asarray(x0, dtype=np.float64)
    prob = DenseProblem(fun, len(x0))
    r0 = fun(x0, False)
    redundancy = max(len(r0) - len(x0), 1)
    lm = levenberg_marquardt(prob, x0, LMOptions(max_iterations=max_iterations, redundancy=redundancy))
    r, J = fun(lm.state, True)
    sigma0 = float(np.sqrt(r @ r / redundancy))
    cov, _, rank_ok, _ = schur_covariance(lm.system, eliminated=False)
    H = J.T @ J
    d = np.sqrt(np.maximum(np.diag(H), 1e-300))
    ev = np.linalg.eigvalsh(H / np.outer(d, d))
    cond = float(ev[-1] / ev[0]) if ev[0] > 0 else np.inf
    return DenseFit(lm.state, r, J, cov * sigma0**2, sigma0, cond, rank_ok, lm.iterations, lm.converged, lm.stop_reason)
