"""Sparse Levenberg-Marquardt with a Schur complement over block-diagonal parameter blocks.

The state is split into a *reduced* part ``x_r`` (dense; e.g. intrinsics, rig extrinsics,
board points) and ``n_e`` *eliminated* blocks ``x_e`` of equal size ``b`` (e.g. one 6-dof
board pose per frame) whose mutual normal-matrix blocks are zero. The problem supplies the
Gauss-Newton normal equations in that block form (:class:`SchurSystem`); this module damps,
solves and iterates, and computes covariances. The cost of one iteration is
``O(n_e b^3 + n_r^2 n_e b + n_r^3)``: linear in the number of eliminated blocks.

Normal equations (``J`` = Jacobian of the weighted residuals, cost = ``0.5 |r|^2``)::

    [ H_rr  H_re ] [d_r]     [g_r]
    [ H_er  H_ee ] [d_e] = - [g_e],     H = J^T J,  g = J^T r

Scaling: the system is Jacobi-scaled to unit diagonal before damping (Marquardt), so the
parameters need no manual scaling. Damping follows Nielsen's rule.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

import numpy as np

try:
    from enum import StrEnum
except ImportError:  # Python 3.10 (requires-python >= 3.10): the 3.11 class's behaviour, as far as Stop uses it

    class StrEnum(str, Enum):  # type: ignore[no-redef]
        """``enum.StrEnum`` of Python 3.11: members are strings, and ``str``/``format`` give the value."""

        def __str__(self) -> str:
            return str.__str__(self)

        def __format__(self, spec: str) -> str:
            return str.__format__(str(self), spec)


_DEBUG = bool(os.environ.get("PLANECAL_DEBUG_LM"))

__all__ = [
    "Stop",
    "SchurSystem",
    "LMOptions",
    "LMResult",
    "LeastSquaresProblem",
    "levenberg_marquardt",
    "schur_covariance",
]


class Stop(StrEnum):
    """Why :func:`levenberg_marquardt` stopped (``LMResult.stop``).

    The first four are convergence (``LMResult.converged`` is True), the others are not.
    """

    GRADIENT = "gradient"
    """The scaled gradient is zero to working precision (or the cost is zero)."""
    STEP = "step"
    """The largest accepted step is below ``step_sigma_tol`` of its standard deviation."""
    COST = "cost"
    """An accepted step reduced the cost by less than ``cost_rtol`` (relative)."""
    FLOOR = "floor"
    """No step reduces the cost, and the least-damped step tried predicts no reduction above
    the rounding level of the cost or moves the weighted residuals by less than 1e-10, or the
    cost is at most ``cost_floor`` (also when the iterations ran out there): the cost is at its
    numerical floor."""
    STALLED = "stalled"
    """No step reduces the cost although the least-damped step tried predicts a reduction
    above the rounding level and moves the residuals measurably: the Jacobian does not match
    the cost, or the cost is not smooth there."""
    SINGULAR = "singular"
    """The damped normal equations could not be factorised even with the largest damping
    (non-finite or not positive definite)."""
    MAX_ITERATIONS = "max_iterations"
    """``max_iterations`` linearisations without meeting a convergence test."""


_CONVERGED = frozenset({Stop.GRADIENT, Stop.STEP, Stop.COST, Stop.FLOOR})

# largest damping (relative to the unit diagonal of the scaled system) before giving up
_MAX_LAMBDA = 1e16
# a predicted reduction below this fraction of the cost is lost in the rounding of the cost
# (a sum of n squares carries a relative rounding error up to ~n * eps; 1e-10 covers n ~ 1e6)
_FLOOR_RTOL = 1e-10
# a step whose scaled components are below this moves the weighted residuals by less than it
# (the scaled step of parameter k is its change times the norm of its Jacobian column): far
# below the resolution of any measurement (pixels for image residuals), e.g. on noise-free data
_FLOOR_STEP = 1e-10


@dataclass
class SchurSystem:
    """Gauss-Newton normal equations in reduced/eliminated block form.

    Attributes
    ----------
    H_rr
        (n_r, n_r) reduced-reduced block.
    H_re
        (n_r, n_e, b) reduced-eliminated coupling.
    H_ee
        (n_e, b, b) block-diagonal eliminated part.
    g_r, g_e
        (n_r,), (n_e, b) gradient ``J^T r``.
    cost
        ``0.5 * sum(weighted r^2)`` at the linearisation point.
    """

    H_rr: np.ndarray
    H_re: np.ndarray
    H_ee: np.ndarray
    g_r: np.ndarray
    g_e: np.ndarray
    cost: float


class LeastSquaresProblem(Protocol):
    """What :func:`levenberg_marquardt` needs from a problem."""

    def cost(self, state) -> float: ...

    def linearize(self, state) -> SchurSystem: ...

    def retract(self, state, d_r: np.ndarray, d_e: np.ndarray): ...


@dataclass
class LMOptions:
    """Options of :func:`levenberg_marquardt`.

    Attributes
    ----------
    max_iterations
        Maximum number of accepted-or-rejected iterations (paper: 50).
    step_sigma_tol
        Stop when every scaled parameter step is below this fraction of the residual
        standard deviation, i.e. ``|dx_k| < tol * sigma0 / sqrt(H_kk) <= tol * sigma_k``
        (Zhang Y-J: 1e-3 of the standard deviation).
    cost_rtol
        Stop when an accepted step reduces the cost by less than this relative amount.
    gradient_tol
        Stop when the scaled gradient's infinity norm is below this times sqrt(2 cost).
    initial_lambda
        Initial damping relative to the unit diagonal of the scaled system.
    redundancy
        Degrees of freedom of the residual (n_residuals - n_parameters), for sigma0.
    cost_floor
        A cost at or below which the residuals are at the rounding level of their own
        computation (the problem's to say: e.g. pixels computed to ~1e-13 of their size): when
        no step reduces such a cost, or the iterations run out at it, the optimiser stops at
        its floor (converged) whatever the linear model predicts, which is rounding there too
        (the other tests are not changed: a cost reaching it still iterates to them).
        0: no such level.
    linearize_steps
        Evaluate a step by linearising the problem at it (the linearisation gives the cost too)
        instead of computing its cost alone, while the previous step was accepted with a
        reduction of at least half the predicted one: near a minimum every step is accepted, and
        each then costs one evaluation of the residuals instead of two. A step rejected then
        costs a linearisation instead of a cost. The states, and so the minimum, are those of
        the default, up to the rounding of the cost (the problem's ``linearize`` and ``cost``
        may sum it in another order).
    """

    max_iterations: int = 100
    step_sigma_tol: float = 1e-3
    cost_rtol: float = 1e-14
    gradient_tol: float = 1e-12
    initial_lambda: float = 1e-4
    redundancy: int = 1
    cost_floor: float = 0.0
    linearize_steps: bool = False


@dataclass
class LMResult:
    """Outcome of :func:`levenberg_marquardt`.

    Attributes
    ----------
    state
        Final state.
    cost
        Final cost ``0.5 * sum(r^2)``.
    iterations
        Number of linearisations at accepted states (the start and every accepted step).
    converged
        True if a convergence criterion was met (``stop`` is one of ``Stop.GRADIENT``,
        ``Stop.STEP``, ``Stop.COST``, ``Stop.FLOOR``).
    stop_reason
        Human-readable reason for stopping.
    system
        Undamped normal equations at the final state (for covariances).
    history
        Cost after every accepted step.
    """

    state: object
    cost: float
    iterations: int
    converged: bool
    stop_reason: str
    system: SchurSystem
    history: list[float] = field(default_factory=list)
    stop: Stop = Stop.MAX_ITERATIONS
    """Machine-readable reason for stopping (:class:`Stop`)."""


def _scales(sys: SchurSystem) -> tuple[np.ndarray, np.ndarray]:
    dr = np.sqrt(np.maximum(np.diag(sys.H_rr), 0.0))
    de = np.sqrt(np.maximum(np.einsum("eii->ei", sys.H_ee), 0.0)) if sys.H_ee.size else np.zeros(sys.g_e.shape)
    tiny_r = dr <= 1e-150
    dr = np.where(tiny_r, 1.0, dr)
    de = np.where(de <= 1e-150, 1.0, de)
    return dr, de


def _scaled(sys: SchurSystem, dr: np.ndarray, de: np.ndarray):
    Hrr = sys.H_rr / np.outer(dr, dr)
    Hre = sys.H_re / (dr[:, None, None] * de[None, :, :]) if sys.H_re.size else sys.H_re
    Hee = sys.H_ee / (de[:, :, None] * de[:, None, :]) if sys.H_ee.size else sys.H_ee
    gr = sys.g_r / dr
    ge = sys.g_e / de if sys.g_e.size else sys.g_e
    return Hrr, Hre, Hee, gr, ge


def _schur_solve(Hrr, Hre, Hee, gr, ge, lam: float, want_var: bool = False):
    """Solve the damped scaled system.

    Returns ``(d_r, d_e, var_r, var_e)`` or None if the system is not positive definite.
    With ``want_var`` (and a small reduced part), ``var_r`` and ``var_e`` are the diagonals
    of the inverse damped system (marginal variances in scaled units, for the step test);
    otherwise the lower bounds ``1/diag`` are returned.
    """
    nr = Hrr.shape[0]
    ne, b = Hee.shape[:2] if Hee.size else (0, 0)
    A = None
    if ne:
        Hd = Hee + lam * np.eye(b)
        try:
            L = np.linalg.cholesky(Hd)
        except np.linalg.LinAlgError:
            return None
        Linv = np.linalg.inv(L)  # (ne, b, b), lower triangular inverse
        if nr:
            # A_e = H_re[:, e] L_e^-T  -> (nr, ne*b)
            A = np.matmul(Hre.transpose(1, 0, 2), np.swapaxes(Linv, 1, 2)).transpose(1, 0, 2).reshape(nr, ne * b)
            y = np.matmul(Linv, ge[:, :, None])[..., 0]  # L^-1 g_e
            S = Hrr + lam * np.eye(nr) - A @ A.T
            rhs = -gr + A @ y.reshape(-1)
        else:
            S = Hrr
            rhs = gr
    else:
        S = Hrr + lam * np.eye(nr)
        rhs = -gr
    Sinv = None
    if nr:
        # numpy's Cholesky (not scipy.linalg's cho_factor: importing scipy.linalg costs ~0.15 s of
        # start-up); the two triangular solves go through LU of the factor, backward stable
        try:
            LS = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(LS)):
            return None
        d_r = np.linalg.solve(LS.T, np.linalg.solve(LS, rhs))
        if not np.all(np.isfinite(d_r)):
            return None
        LS_inv = None
        if want_var and nr <= 200:
            LS_inv = np.linalg.inv(LS)
            Sinv = LS_inv.T @ LS_inv
            var_r = np.diag(Sinv).copy()
        else:
            var_r = 1.0 / (np.diag(Hrr) + lam)
    else:
        d_r = np.zeros(0)
        var_r = np.zeros(0)
    if ne:
        t = -ge - np.einsum("rec,r->ec", Hre, d_r) if nr else -ge
        d_e = np.matmul(np.swapaxes(Linv, 1, 2), np.matmul(Linv, t[:, :, None]))[..., 0]
        var_e = np.einsum("edc,edc->ec", Linv, Linv)  # diag(L^-T L^-1)
        if Sinv is not None and A is not None:
            # marginal: + diag(B S^-1 B^T) with B = L^-T A^T (ne, b, nr); with S = L_S L_S^T this is
            # the squared column norms of L_S^-1 B^T (one triangular solve instead of B S^-1 B^T)
            Bm = np.matmul(np.swapaxes(Linv, 1, 2), A.reshape(nr, ne, b).transpose(1, 2, 0))
            # (an explicit inverse of the small factor: OpenBLAS' threaded trsm with thousands of
            # right-hand sides is ~600x slower than this matmul on 2 cores)
            LS_inv = np.linalg.inv(LS) if LS_inv is None else LS_inv
            Z = LS_inv @ Bm.reshape(-1, nr).T
            var_e = var_e + np.sum(Z * Z, axis=0).reshape(ne, b)
    else:
        d_e = np.zeros_like(ge)
        var_e = np.zeros_like(ge)
    return d_r, d_e, var_r, var_e


def levenberg_marquardt(problem: LeastSquaresProblem, state, options: LMOptions | None = None) -> LMResult:
    """Minimise ``problem.cost`` from ``state`` by damped Gauss-Newton with a Schur complement.

    The problem linearises at the current state and the step is applied through
    ``problem.retract`` (so rotations can be updated on the manifold). The loop stops when
    a convergence test of :class:`LMOptions` passes, when no step reduces the cost (the
    damping passes 1e16), when the damped system cannot be factorised, or after
    ``max_iterations``; ``LMResult.stop`` (a :class:`Stop`) and ``LMResult.stop_reason`` say
    which. When no step reduces the cost, the result counts as converged only if the
    undamped quadratic model predicts no reduction above the rounding level of the cost
    (``Stop.FLOOR``); otherwise the cost is not at a minimum and the stop is
    ``Stop.STALLED`` (not converged).
    """
    opt = options or LMOptions()
    sys = problem.linearize(state)
    cost = sys.cost
    history = [cost]
    lam = opt.initial_lambda
    nu = 2.0
    it = 1
    stop = Stop.MAX_ITERATIONS
    reason = f"maximum number of iterations ({opt.max_iterations}) reached without convergence"
    # predicted reduction and largest scaled component of the least-damped step rejected
    # since the last accepted one
    pred_rejected = step_rejected = None
    trusted = False  # the last step was accepted with rho > 1/2 (LMOptions.linearize_steps)
    while it <= opt.max_iterations:
        dr, de = _scales(sys)
        Hrr, Hre, Hee, gr, ge = _scaled(sys, dr, de)
        gmax = max(np.max(np.abs(gr), initial=0.0), np.max(np.abs(ge), initial=0.0))
        if gmax <= opt.gradient_tol * np.sqrt(max(2.0 * cost, 1e-300)) or cost <= 1e-300:
            stop, reason = Stop.GRADIENT, "converged: gradient is zero to working precision"
            break
        sol = _schur_solve(Hrr, Hre, Hee, gr, ge, lam, want_var=True)
        if sol is None:
            lam = max(lam * nu, 1e-12)
            nu *= 2.0
            if lam > _MAX_LAMBDA:
                stop, reason = Stop.SINGULAR, "normal equations are not positive definite (singular problem)"
                break
            continue
        d_r_s, d_e_s, var_r, var_e = sol
        d_r = d_r_s / dr
        d_e = d_e_s / de if d_e_s.size else d_e_s
        new_state = problem.retract(state, d_r, d_e)
        new_sys = problem.linearize(new_state) if trusted else None
        new_cost = problem.cost(new_state) if new_sys is None else new_sys.cost
        # predicted reduction of the scaled quadratic model
        pred = -(gr @ d_r_s + np.sum(ge * d_e_s)) - 0.5 * (
            d_r_s @ (Hrr @ d_r_s)
            + np.einsum("ec,ecd,ed->", d_e_s, Hee, d_e_s)
            + 2.0 * np.einsum("r,rec,ec->", d_r_s, Hre, d_e_s)
        )
        actual = cost - new_cost
        if np.isfinite(new_cost) and actual > 0:
            rho = actual / pred if pred > 0 else 1.0
            state = new_state
            old_cost = cost
            sys = problem.linearize(state) if new_sys is None else new_sys
            trusted = opt.linearize_steps and rho > 0.5
            cost = sys.cost
            history.append(cost)
            it += 1
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            lam = max(lam, 1e-15)
            nu = 2.0
            pred_rejected = step_rejected = None
            # largest step in units of its (marginal) standard deviation
            sigma0 = np.sqrt(2.0 * cost / max(opt.redundancy, 1))
            step = max(
                np.max(np.abs(d_r_s) / np.sqrt(np.maximum(var_r, 1e-300)), initial=0.0),
                np.max(np.abs(d_e_s) / np.sqrt(np.maximum(var_e, 1e-300)), initial=0.0),
            )
            if _DEBUG:
                print(f"lm: iteration {it} cost {cost:.9e} step/sigma {step / max(sigma0, 1e-300):.3e} lam {lam:.1e}")
            if step < opt.step_sigma_tol * sigma0:
                stop = Stop.STEP
                reason = f"converged: largest step below {opt.step_sigma_tol:g} of its standard deviation"
                break
            if (old_cost - cost) <= opt.cost_rtol * old_cost:
                stop, reason = Stop.COST, "converged: relative cost reduction below tolerance"
                break
        else:
            trusted = False
            if pred_rejected is None:
                pred_rejected = float(pred)
                step_rejected = max(np.max(np.abs(d_r_s), initial=0.0), np.max(np.abs(d_e_s), initial=0.0))
            lam *= nu
            nu *= 2.0
            if lam > _MAX_LAMBDA:
                if (cost <= 1e-20 * max(history[0], 1e-300) or not pred_rejected > _FLOOR_RTOL * cost
                        or step_rejected <= _FLOOR_STEP or cost <= opt.cost_floor):
                    stop = Stop.FLOOR
                    reason = "converged: cost at its numerical floor (no further decrease possible)"
                else:
                    stop = Stop.STALLED
                    reason = (
                        "stopped: no step reduces the cost although the linear model predicts a "
                        f"reduction of {pred_rejected / cost:.1e} of it (the Jacobian does not match "
                        "the cost, or the cost is not smooth here)"
                    )
                break
    if stop is Stop.MAX_ITERATIONS and cost <= opt.cost_floor:  # (steps of rounding noise meet no test)
        stop, reason = Stop.FLOOR, "converged: cost at its numerical floor (no further decrease possible)"
    return LMResult(state, cost, it, stop in _CONVERGED, reason, sys, history, stop)


def schur_covariance(sys: SchurSystem, *, eliminated: bool = True):
    """Inverse of the normal matrix ``J^T J`` in block form (unscaled; multiply by sigma0^2).

    Returns
    -------
    cov_rr
        (n_r, n_r) marginal covariance of the reduced parameters (``S^-1``).
    cov_ee
        (n_e, b, b) marginal covariance blocks of the eliminated parameters (None if not
        requested).
    rank_ok
        False if the reduced Schur complement is singular (then the covariances are pseudo-
        inverses restricted to the observable subspace and must not be trusted).
    null_vector
        Scaled null direction of ``S`` when singular (for a diagnostic message), else None.
    """
    dr, de = _scales(sys)
    Hrr, Hre, Hee, gr, ge = _scaled(sys, dr, de)
    nr = Hrr.shape[0]
    ne = Hee.shape[0] if Hee.size else 0
    if not (np.all(np.isfinite(Hrr)) and np.all(np.isfinite(Hre)) and np.all(np.isfinite(Hee))):
        # (linearised where the model is not finite: no covariance, and the system is not of full rank)
        return (np.full((nr, nr), np.nan), np.full(Hee.shape, np.nan) if eliminated and ne else None, False, None)
    singular_e = False
    if ne:
        b = Hee.shape[1]
        try:
            L = np.linalg.cholesky(Hee + 1e-300 * np.eye(b))
        except np.linalg.LinAlgError:
            # a block the data do not determine (a view whose points no longer image, a diverged
            # pose): regularised so that the rest can be inverted, and the whole marked singular
            w = np.linalg.eigvalsh(Hee)
            top = np.maximum(w[:, -1], 1.0)
            bad = w[:, 0] <= 1e-12 * top
            Hee = Hee.copy()
            Hee[bad] += (1e-9 * top[bad])[:, None, None] * np.eye(b)
            L = np.linalg.cholesky(Hee)
            singular_e = True
        Linv = np.linalg.inv(L)
        A = np.einsum("rec,edc->red", Hre, Linv)
        S = Hrr - A.reshape(nr, ne * b) @ A.reshape(nr, ne * b).T
    else:
        S = Hrr
        A = None
    rank_ok = not singular_e
    null_vec = None
    if nr:
        w, Q = np.linalg.eigh(S)
        if w[0] <= 1e-12 * max(w[-1], 1e-300):
            rank_ok = False
            null_vec = Q[:, 0] / dr
            null_vec /= np.linalg.norm(null_vec)
            winv = np.where(w > 1e-12 * max(w[-1], 1e-300), 1.0 / np.where(w > 0, w, 1.0), 0.0)
            Sinv = (Q * winv) @ Q.T
        else:
            Sinv = (Q / w) @ Q.T
        cov_rr = Sinv / np.outer(dr, dr)
    else:
        Sinv = np.zeros((0, 0))
        cov_rr = Sinv
    cov_ee = None
    if eliminated and ne:
        Hee_inv = np.einsum("edc,edf->ecf", Linv, Linv)  # L^-T L^-1
        if nr:
            # V^-1 W^T = L^-T A^T, so cov_ee_e = V_e^-1 + L_e^-T A_e^T S^-1 A_e L_e^-1
            B = np.einsum("edc,red->ecr", Linv, A)  # (ne, b, nr)
            cov_ee = Hee_inv + np.matmul(B @ Sinv, np.swapaxes(B, 1, 2))
        else:
            cov_ee = Hee_inv
        cov_ee = cov_ee / (de[:, :, None] * de[:, None, :])
    return cov_rr, cov_ee, rank_ok, null_vec
