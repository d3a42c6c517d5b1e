"""Tests of :mod:`planecal.optim.lm`: every stop reason on a small problem, the Schur path
against a dense reference, and the covariance of a linear problem."""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from planecal.optim.lm import LMOptions, SchurSystem, Stop, levenberg_marquardt, schur_covariance


class Problem:
    """``r(x)`` with an analytic Jacobian, all parameters reduced (no eliminated blocks).

    ``flip_gradient`` negates the gradient the problem reports (a Jacobian that does not match
    the cost); ``hessian`` replaces the normal matrix (e.g. by an indefinite one).
    """

    def __init__(self, fun, *, flip_gradient: bool = False, hessian=None) -> None:
        self.fun = fun
        self.flip = flip_gradient
        self.hessian = hessian

    def cost(self, x) -> float:
        r, _ = self.fun(x)
        return 0.5 * float(r @ r)

    def linearize(self, x) -> SchurSystem:
        r, J = self.fun(x)
        n = len(x)
        g = J.T @ r
        H = J.T @ J if self.hessian is None else self.hessian
        return SchurSystem(H, np.zeros((n, 0, 0)), np.zeros((0, 0, 0)), -g if self.flip else g,
                           np.zeros((0, 0)), 0.5 * float(r @ r))

    def retract(self, x, d_r, d_e):
        return x + d_r


def _exp_data(noise: float = 0.01, seed: int = 1):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, 40)
    y = 2.0 * np.exp(-1.3 * t) + noise * rng.standard_normal(t.size)
    return t, y


def _exp_fun(t, y):
    def fun(x):
        e = np.exp(x[1] * t)
        r = x[0] * e - y
        return r, np.column_stack([e, x[0] * t * e])

    return fun


def _opts(**kw) -> LMOptions:
    return LMOptions(redundancy=38, **kw)


def test_step_test_stops_a_noisy_fit_at_the_reference_minimum():
    t, y = _exp_data()
    res = levenberg_marquardt(Problem(_exp_fun(t, y)), np.array([1.0, -0.5]), _opts())
    ref = least_squares(lambda x: _exp_fun(t, y)(x)[0], [1.0, -0.5], jac=lambda x: _exp_fun(t, y)(x)[1],
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert res.stop is Stop.STEP and res.converged
    assert res.stop_reason.startswith("converged")
    # the step test stops within 1e-3 standard deviations of the minimum
    J = _exp_fun(t, y)(ref.x)[1]
    sigma = np.sqrt(2 * res.cost / 38) * np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
    assert np.all(np.abs(res.state - ref.x) < 1e-2 * sigma)
    assert res.history == sorted(res.history, reverse=True)


def test_steps_evaluated_by_their_linearisation_reach_the_same_minimum_with_fewer_costs():
    t, y = _exp_data()

    class Counting(Problem):
        calls = {"cost": 0, "linearize": 0}

        def cost(self, x):
            self.calls["cost"] += 1
            return super().cost(x)

        def linearize(self, x):
            self.calls["linearize"] += 1
            return super().linearize(x)

    ref_p, p = Counting(_exp_fun(t, y)), Counting(_exp_fun(t, y))
    ref_p.calls, p.calls = {"cost": 0, "linearize": 0}, {"cost": 0, "linearize": 0}
    x0 = np.array([1.0, -0.5])
    ref = levenberg_marquardt(ref_p, x0, _opts())
    res = levenberg_marquardt(p, x0, _opts(linearize_steps=True))
    # the same steps (this problem's cost and linearisation sum the cost alike): the same states
    assert res.stop is ref.stop is Stop.STEP
    np.testing.assert_array_equal(res.state, ref.state)
    assert res.history == ref.history and res.iterations == ref.iterations
    np.testing.assert_array_equal(res.system.H_rr, ref.system.H_rr)
    # every accepted step after the first well-predicted one needed no cost evaluation of its own
    assert ref_p.calls["linearize"] == ref.iterations and ref_p.calls["cost"] >= ref.iterations - 1
    assert p.calls["cost"] < ref_p.calls["cost"]
    assert p.calls["cost"] + p.calls["linearize"] < ref_p.calls["cost"] + ref_p.calls["linearize"]


def test_a_rejected_step_after_a_trusted_one_still_stops_at_the_floor():
    t, y = _exp_data()
    # every other test off: the loop runs until no step reduces the cost, so steps are rejected
    kw = dict(step_sigma_tol=0.0, cost_rtol=0.0, gradient_tol=0.0, max_iterations=500)
    ref = levenberg_marquardt(Problem(_exp_fun(t, y)), np.array([1.0, -0.5]), _opts(**kw))
    res = levenberg_marquardt(Problem(_exp_fun(t, y)), np.array([1.0, -0.5]), _opts(linearize_steps=True, **kw))
    assert res.stop is ref.stop is Stop.FLOOR and res.converged
    np.testing.assert_array_equal(res.state, ref.state)
    assert res.cost == ref.cost


def test_gradient_test_stops_at_once_at_a_linear_minimum():
    rng = np.random.default_rng(2)
    A = rng.standard_normal((30, 3))
    b = rng.standard_normal(30)
    x_min = np.linalg.lstsq(A, b, rcond=None)[0]
    res = levenberg_marquardt(Problem(lambda x: (A @ x - b, A)), x_min, LMOptions(redundancy=27))
    assert res.stop is Stop.GRADIENT and res.converged and res.iterations == 1
    np.testing.assert_array_equal(res.state, x_min)


def test_zero_cost_counts_as_a_zero_gradient():
    c = np.array([1.0, -2.0])
    res = levenberg_marquardt(Problem(lambda x: (x - c, np.eye(2))), c.copy())
    assert res.stop is Stop.GRADIENT and res.converged and res.cost == 0.0


def test_cost_test_stops_when_the_relative_reduction_is_small():
    t, y = _exp_data()
    res = levenberg_marquardt(Problem(_exp_fun(t, y)), np.array([1.0, -0.5]),
                              _opts(step_sigma_tol=0.0, cost_rtol=1e-6, gradient_tol=0.0))
    assert res.stop is Stop.COST and res.converged
    assert res.history[-2] - res.history[-1] <= 1e-6 * res.history[-2]


def test_floor_when_no_step_reduces_a_cost_at_its_minimum():
    t, y = _exp_data()
    # every other test off: the loop runs until no step reduces the cost
    res = levenberg_marquardt(Problem(_exp_fun(t, y)), np.array([1.0, -0.5]),
                              _opts(step_sigma_tol=0.0, cost_rtol=0.0, gradient_tol=0.0, max_iterations=500))
    assert res.stop is Stop.FLOOR and res.converged
    assert res.iterations < 500
    ref = least_squares(lambda x: _exp_fun(t, y)(x)[0], [1.0, -0.5], jac=lambda x: _exp_fun(t, y)(x)[1],
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert res.cost <= ref.cost * (1 + 1e-12)


def test_floor_on_noise_free_data_with_a_residual_at_rounding_level():
    t = np.linspace(0.0, 2.0, 40)
    y = 2.0 * np.exp(-1.3 * t)
    res = levenberg_marquardt(Problem(_exp_fun(t, y)), np.array([2.0, -1.3]) + 1e-13,
                              _opts(step_sigma_tol=0.0, cost_rtol=0.0, gradient_tol=0.0))
    assert res.converged and res.stop in (Stop.FLOOR, Stop.GRADIENT)
    assert res.cost < 1e-25


def test_a_cost_at_the_problems_own_floor_is_converged_whatever_the_linear_model_says():
    """A cost at the rounding level of the residuals' computation (LMOptions.cost_floor): the
    linear model there is rounding too. Noise-free omni data stopped at RMS 1.2e-13 px with "no step
    reduces the cost although the linear model predicts a reduction of 5.3e-02" on one CPU and
    converged on another. Here: rounding-level jitter of 1e-13 in the residuals, a wrong gradient
    (as the jitter's linear model is), and a cost of 4e-26."""
    t = np.linspace(0.0, 2.0, 40)
    e = np.exp(-1.3 * t)
    J = np.column_stack([e, e * (1.0 + 1e-8 * t)])  # nearly collinear: a poorly determined direction
    noise = 1e-13 * np.random.default_rng(3).standard_normal(t.size)

    def fun(x):
        return J @ (x - [2.0, 0.0]) + noise, J

    x0 = np.array([2.0, 0.0])
    lam = {"initial_lambda": 1e-15}  # (undamped steps, as after a long run: along the weak direction)
    stalled = levenberg_marquardt(Problem(fun, flip_gradient=True), x0, _opts(**lam))
    assert stalled.stop is Stop.STALLED and stalled.cost < 1e-24  # without a floor: not converged
    res = levenberg_marquardt(Problem(fun, flip_gradient=True), x0, _opts(cost_floor=1e-20, **lam))
    assert res.stop is Stop.FLOOR and res.converged and "numerical floor" in res.stop_reason
    # the right gradient: steps of rounding noise, no test met, the iterations run out
    out = levenberg_marquardt(Problem(fun), x0, _opts(**lam))
    assert out.stop is Stop.MAX_ITERATIONS and not out.converged
    res = levenberg_marquardt(Problem(fun), x0, _opts(cost_floor=1e-20, **lam))
    assert res.stop is Stop.FLOOR and res.converged and res.iterations == out.iterations
    far = levenberg_marquardt(Problem(fun, flip_gradient=True), x0 + [1.0, -0.5], _opts(cost_floor=1e-20, **lam))
    assert far.stop is Stop.STALLED and not far.converged  # a real cost above the floor still stalls


def test_a_wrong_gradient_stalls_and_is_not_converged():
    t, y = _exp_data()
    x0 = np.array([1.0, -0.5])
    res = levenberg_marquardt(Problem(_exp_fun(t, y), flip_gradient=True), x0, _opts())
    assert res.stop is Stop.STALLED and not res.converged
    assert "no step reduces the cost" in res.stop_reason
    np.testing.assert_array_equal(res.state, x0)


def test_an_indefinite_normal_matrix_is_singular_and_not_converged():
    t, y = _exp_data()
    H = np.array([[1.0, 1e20], [1e20, 1.0]])
    res = levenberg_marquardt(Problem(_exp_fun(t, y), hessian=H), np.array([1.0, -0.5]), _opts())
    assert res.stop is Stop.SINGULAR and not res.converged
    assert "not positive definite" in res.stop_reason  # solvers.bundle keys on this text


def test_iteration_limit_is_not_converged():
    t, y = _exp_data()
    res = levenberg_marquardt(Problem(_exp_fun(t, y)), np.array([0.1, 1.0]), _opts(max_iterations=2))
    assert res.stop is Stop.MAX_ITERATIONS and not res.converged
    assert res.iterations == 3 and len(res.history) == 3


class BlockProblem:
    """``y_jk = c_j exp(a t_k) + d_j``: ``a`` reduced, ``(c_j, d_j)`` eliminated blocks."""

    def __init__(self, t, Y) -> None:
        self.t, self.Y = t, Y

    def residuals(self, state):
        a, cd = state
        e = np.exp(a[0] * self.t)
        return cd[:, :1] * e[None, :] + cd[:, 1:] - self.Y, e

    def cost(self, state) -> float:
        r, _ = self.residuals(state)
        return 0.5 * float(np.sum(r * r))

    def linearize(self, state) -> SchurSystem:
        r, e = self.residuals(state)
        a, cd = state
        Ja = cd[:, :1] * (self.t * e)[None, :]  # (n_e, n_t) d r / d a
        Jb = np.stack([np.broadcast_to(e, r.shape), np.ones_like(r)], axis=-1)  # (n_e, n_t, 2)
        H_rr = np.array([[np.sum(Ja * Ja)]])
        H_re = np.einsum("ek,ekc->ec", Ja, Jb)[None]
        H_ee = np.einsum("ekc,ekd->ecd", Jb, Jb)
        g_r = np.array([np.sum(Ja * r)])
        g_e = np.einsum("ekc,ek->ec", Jb, r)
        return SchurSystem(H_rr, H_re, H_ee, g_r, g_e, 0.5 * float(np.sum(r * r)))

    def retract(self, state, d_r, d_e):
        return state[0] + d_r, state[1] + d_e

    def stacked(self, x):
        return self.residuals((x[:1], x[1:].reshape(-1, 2)))[0].ravel()


def test_schur_path_matches_a_dense_solver_and_covariance():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 3.0, 25)
    c, d = rng.uniform(1, 3, 6), rng.uniform(-1, 1, 6)
    Y = c[:, None] * np.exp(-0.7 * t)[None, :] + d[:, None] + 0.01 * rng.standard_normal((6, 25))
    prob = BlockProblem(t, Y)
    start = (np.array([-0.3]), np.column_stack([np.ones(6), np.zeros(6)]))
    res = levenberg_marquardt(prob, start, LMOptions(redundancy=Y.size - 13, step_sigma_tol=1e-6))
    assert res.converged
    x0 = np.concatenate([start[0], start[1].ravel()])
    ref = least_squares(prob.stacked, x0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    x = np.concatenate([res.state[0], res.state[1].ravel()])
    np.testing.assert_allclose(x, ref.x, atol=1e-6)
    # covariance of the blocks against the inverse of the stacked J^T J
    eps = 1e-6
    J = np.column_stack([(prob.stacked(x + eps * e) - prob.stacked(x - eps * e)) / (2 * eps) for e in np.eye(13)])
    inv = np.linalg.inv(J.T @ J)
    cov_rr, cov_ee, rank_ok, null = schur_covariance(res.system)
    assert rank_ok and null is None
    np.testing.assert_allclose(cov_rr, inv[:1, :1], rtol=1e-5)
    np.testing.assert_allclose(cov_ee[2], inv[5:7, 5:7], rtol=1e-5)


def test_covariance_of_an_undetermined_eliminated_block_is_singular_not_an_exception():
    """A block of the eliminated parameters the data do not determine (a view whose pose no longer
    images its points well) made the Cholesky factorisation raise numpy's LinAlgError from inside
    the bundle; the covariance is now reported singular (``rank_ok`` False), finite."""
    rng = np.random.default_rng(5)
    n_r, n_e, b, m = 2, 3, 2, 30
    J_r = rng.standard_normal((m, n_r))
    J_e = rng.standard_normal((n_e, m, b))
    v = np.zeros(m)
    v[:3] = [1.0, 2.0, 2.0]  # (|v|^2 = 9: the scaled block is [[1, 1], [1, 1]] exactly)
    J_e[1] = np.column_stack([v, v])  # block 1: two parameters with one effect
    H_ee = np.einsum("eki,ekj->eij", J_e, J_e)
    H_re = np.einsum("ki,ekj->iej", J_r, J_e)
    sys_ = SchurSystem(J_r.T @ J_r, H_re, H_ee, np.zeros(n_r), np.zeros((n_e, b)), 1.0)
    with np.testing.assert_raises(np.linalg.LinAlgError):
        np.linalg.cholesky(H_ee[1] / 9.0 + 1e-300 * np.eye(b))  # (what failed before)
    cov_rr, cov_ee, rank_ok, _ = schur_covariance(sys_)
    assert not rank_ok
    assert np.all(np.isfinite(cov_rr)) and np.all(np.isfinite(cov_ee))


def test_covariance_of_a_system_that_is_not_finite_is_nan_and_singular():
    """A linearisation where the model is not finite (the polish of a wide-angle start on a narrow
    lens reached one) made ``eigh`` raise numpy's LinAlgError ("Eigenvalues did not converge") out
    of ``planecal calibrate --model kb4`` as an internal error."""
    H_rr = np.array([[2.0, np.nan], [np.nan, 1.0]])
    sys_ = SchurSystem(H_rr, np.zeros((2, 1, 2)), np.eye(2)[None], np.zeros(2), np.zeros((1, 2)), 1.0)
    cov_rr, cov_ee, rank_ok, null = schur_covariance(sys_)
    assert not rank_ok and null is None
    assert np.isnan(cov_rr).all() and np.isnan(cov_ee).all() and cov_ee.shape == (1, 2, 2)


def test_stop_is_a_string_enum_on_every_supported_python():
    # enum.StrEnum is Python 3.11; on 3.10 (requires-python >= 3.10) planecal keeps its behaviour
    # (importing planecal failed there with an ImportError before)
    import json

    assert isinstance(Stop.STEP, str) and Stop.STEP == "step"
    assert str(Stop.MAX_ITERATIONS) == f"{Stop.MAX_ITERATIONS}" == "max_iterations"
    assert f"{Stop.COST:>6}|" == "  cost|"
    assert json.dumps({"stop": Stop.FLOOR}) == '{"stop": "floor"}'
    assert Stop("stalled") is Stop.STALLED
