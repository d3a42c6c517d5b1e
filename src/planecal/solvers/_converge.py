"""The one "did not converge" check of the solvers.

A solver whose Levenberg-Marquardt estimate did not meet a convergence test refuses it with a
:class:`~planecal.ConvergenceError` that names the estimation, the optimiser's stop reason (and
the RMS reached, where it says something) and a hint; raising the iteration limit is suggested
only when the iteration limit is what stopped it (otherwise more iterations cannot help).
"""

from __future__ import annotations

from .._errors import ConvergenceError
from ..optim.lm import LMResult, Stop

__all__ = ["require_converged"]


def require_converged(
    lm: LMResult,
    what: str,
    *,
    hint: str,
    max_iterations: int | None = None,
    rms: float | None = None,
) -> None:
    """Raise :class:`~planecal.ConvergenceError` unless ``lm.converged``.

    Parameters
    ----------
    lm
        The optimiser's result.
    what
        The estimation, as the subject of "... did not converge" (e.g. ``"the bundle
        adjustment"``).
    hint
        What to check (without the iteration advice, which is added here).
    max_iterations
        The limit the solver was called with (its API argument ``max_iterations``); when the
        optimiser stopped at it, the hint adds ``or raise max_iterations=<twice it>``.
    rms
        RMS reprojection error reached, pixels (reported when given).
    """
    if lm.converged:
        return
    msg = f"{what} did not converge: {lm.stop_reason}"
    if rms is not None:
        msg += f" (RMS {rms:.3g} px)"
    if max_iterations is not None and lm.stop == Stop.MAX_ITERATIONS:
        hint = f"{hint}, or raise max_iterations={2 * max_iterations}"
    raise ConvergenceError(msg, hint=hint)
