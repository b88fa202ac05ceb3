"""DDP / iLQR: the Riccati reference, monotone descent, limits, statuses, jit/vmap.

Compiles dominate the run time (a cart-pendulum DDP solve compiles in seconds and runs in
milliseconds), so the tests share a few compiled solvers: ``solve`` below is jitted once
and every call with the same problem structure and the same static settings
(``max_iterations``, ``second_order``, ``line_search_steps``) reuses its compile.  Weights,
``u_max``, ``tolerance`` and the initial state are traced data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HANGING, PAPER_Q, PAPER_R

from swingup import CartDoublePendulum, ConfigError, Discretization
from swingup.control import DDPController
from swingup.costs import TrackingCost
from swingup.problem import Problem
from swingup.solvers import ddp
from swingup.solvers.lqr import lqr_gains, lqr_rollout, riccati_cost
from swingup.systems.linear import LinearSystem

Status = ddp.Status
solve = jax.jit(ddp.solve)
# Problem.rollout / total_cost run a scan: called eagerly they compile on every call.
rollout = jax.jit(lambda problem, x0, us: problem.rollout(x0, us))
total_cost = jax.jit(lambda problem, xs, us: problem.total_cost(xs, us))

ILQR = ddp.DDPSettings(max_iterations=50, second_order=False)
DDP = ddp.DDPSettings(max_iterations=50, second_order=True)
ORDERS = pytest.mark.parametrize("second_order", [False, True], ids=["ilqr", "ddp"])


def settings_for(second_order: bool, **data) -> ddp.DDPSettings:
    """Settings with the shared static fields (so the compile is reused) and traced data."""
    return ddp.DDPSettings(max_iterations=50, second_order=second_order, **data)


def assert_consistent(problem: Problem, x0, sol: ddp.Solution) -> None:
    """A returned plan is finite, feasible and self-consistent unless the solve DIVERGED."""
    assert int(sol.status) != Status.RUNNING
    if int(sol.status) == Status.DIVERGED:
        return
    for name in ("xs", "us", "k", "K", "cost"):
        assert np.all(np.isfinite(np.asarray(getattr(sol, name)))), name
    np.testing.assert_allclose(sol.xs, rollout(problem, x0, sol.us), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sol.cost, total_cost(problem, sol.xs, sol.us), rtol=1e-12)
    np.testing.assert_array_equal(problem.clip(sol.us), sol.us)  # inside the box
    iterations = int(sol.iterations)
    history = np.asarray(sol.history.cost)
    assert np.all(np.isfinite(history[:iterations])) and np.all(np.isnan(history[iterations:]))
    if iterations:
        assert history[iterations - 1] == pytest.approx(float(sol.cost), rel=1e-14)


# ---- a linear system with a quadratic cost: the LQR reference ------------------------------


N_LIN, M_LIN, H_LIN = 4, 2, 15


def linear_case(seed: int):
    """A random, mildly unstable system and diagonal weights; the cost is
    sum x^T Q x + u^T R u + terminal_scale x_H^T Q x_H, exactly what TrackingCost computes."""
    rng = np.random.default_rng(seed)
    A = np.eye(N_LIN) + 0.1 * rng.standard_normal((N_LIN, N_LIN))
    B = rng.standard_normal((N_LIN, M_LIN))
    Q = rng.uniform(0.5, 2.0, N_LIN)
    R = rng.uniform(0.5, 2.0, M_LIN)
    terminal_scale = 3.0
    x0 = jnp.asarray(rng.standard_normal(N_LIN))
    cost = TrackingCost(Q=Q, R=R, terminal_scale=terminal_scale, angle_indices=())
    problem = Problem(LinearSystem(jnp.asarray(A), jnp.asarray(B)), cost, H_LIN)
    K, P = lqr_gains(A, B, np.diag(Q), np.diag(R), terminal_scale * np.diag(Q), H_LIN)
    return problem, x0, K, P


def batch_least_squares(A, B, Q, R, QN, x0):
    """Optimal controls by stacking the whole horizon into one unconstrained QP:
    x = S_x x0 + S_u U,  J = x^T Qbar x + U^T Rbar U,  U* = -(S_u^T Qbar S_u + Rbar)^-1
    S_u^T Qbar S_x x0.  ``A``, ``B``, ``Q``, ``R`` are stacks of one matrix per knot."""
    H, n, m = B.shape
    S_x = np.zeros(((H + 1) * n, n))
    S_u = np.zeros(((H + 1) * n, H * m))
    S_x[:n] = np.eye(n)
    for k in range(H):
        rows, prev = slice((k + 1) * n, (k + 2) * n), slice(k * n, (k + 1) * n)
        S_x[rows] = A[k] @ S_x[prev]
        S_u[rows] = A[k] @ S_u[prev]
        S_u[rows, k * m : (k + 1) * m] = B[k]
    Q_bar = np.zeros(((H + 1) * n, (H + 1) * n))
    for k in range(H):
        Q_bar[k * n : (k + 1) * n, k * n : (k + 1) * n] = Q[k]
    Q_bar[H * n :, H * n :] = QN
    R_bar = np.zeros((H * m, H * m))
    for k in range(H):
        R_bar[k * m : (k + 1) * m, k * m : (k + 1) * m] = R[k]
    U = -np.linalg.solve(S_u.T @ Q_bar @ S_u + R_bar, S_u.T @ Q_bar @ S_x @ x0)
    xs = (S_x @ x0 + S_u @ U).reshape(H + 1, n)
    cost = xs.ravel() @ Q_bar @ xs.ravel() + U @ R_bar @ U
    return U.reshape(H, m), cost


def test_lqr_shapes_and_terminal_condition():
    K, P = lqr_gains(np.eye(3), np.ones((3, 1)), np.eye(3), np.eye(1), 5 * np.eye(3), horizon=7)
    assert K.shape == (7, 1, 3) and P.shape == (8, 3, 3)
    np.testing.assert_array_equal(P[-1], 5 * np.eye(3))
    for P_k in np.asarray(P):
        np.testing.assert_allclose(P_k, P_k.T, atol=1e-14)
        assert np.linalg.eigvalsh(P_k).min() > 0


@pytest.mark.parametrize("time_varying", [False, True], ids=["constant", "time-varying"])
def test_lqr_matches_batch_least_squares(time_varying, rng):
    n, m, H = 3, 2, 12
    if time_varying:
        A = np.eye(n) + 0.2 * rng.standard_normal((H, n, n))
        B = rng.standard_normal((H, n, m))
        Q = np.stack([np.diag(rng.uniform(0.1, 2.0, n)) for _ in range(H)])
        R = np.stack([np.diag(rng.uniform(0.1, 2.0, m)) for _ in range(H)])
    else:
        A1 = np.eye(n) + 0.2 * rng.standard_normal((n, n))
        B1 = rng.standard_normal((n, m))
        L = rng.standard_normal((n, n))
        Q1, R1 = L @ L.T + 0.1 * np.eye(n), np.array([[1.0, 0.3], [0.3, 0.5]])  # full matrices
        A, B, Q, R = (np.broadcast_to(a, (H, *a.shape)) for a in (A1, B1, Q1, R1))
    QN = 4.0 * np.eye(n)
    x0 = rng.standard_normal(n)
    args = (A, B, Q, R) if time_varying else (A[0], B[0], Q[0], R[0])
    K, P = lqr_gains(*args, QN, horizon=H)
    xs, us = lqr_rollout(args[0], args[1], K, x0)
    U_ref, cost_ref = batch_least_squares(A, B, Q, R, QN, x0)
    np.testing.assert_allclose(us, U_ref, rtol=1e-9, atol=1e-10)
    assert float(riccati_cost(P, jnp.asarray(x0))) == pytest.approx(cost_ref, rel=1e-10)
    # the cost-to-go is the cost of the rollout it predicts
    rollout_cost = sum(xs[k] @ Q[k] @ xs[k] + us[k] @ R[k] @ us[k] for k in range(H))
    rollout_cost += xs[H] @ QN @ xs[H]
    assert float(rollout_cost) == pytest.approx(cost_ref, rel=1e-10)


def test_lqr_rejects_bad_shapes():
    with pytest.raises(ConfigError, match="A"):
        lqr_gains(np.ones((5, 2, 2)), np.ones((2, 1)), np.eye(2), np.eye(1), np.eye(2), horizon=4)


def test_lqr_reference_agrees_with_tracking_cost():
    problem, x0, K, P = linear_case(0)
    xs, us = lqr_rollout(problem.dynamics.A, problem.dynamics.B, K, x0)
    assert float(total_cost(problem, xs, us)) == pytest.approx(
        float(riccati_cost(P, x0)), rel=1e-12
    )


@ORDERS
@pytest.mark.parametrize("seed", [0, 1])
def test_ddp_on_linear_quadratic_problem_is_riccati(seed, second_order):
    """One Newton step solves an LQ problem exactly; the second iteration only confirms."""
    problem, x0, K, P = linear_case(seed)
    xs_ref, us_ref = lqr_rollout(problem.dynamics.A, problem.dynamics.B, K, x0)
    sol = solve(problem, x0, jnp.zeros((H_LIN, M_LIN)), settings_for(second_order))
    assert_consistent(problem, x0, sol)
    optimum = float(riccati_cost(P, x0))
    assert float(sol.history.cost[0]) == pytest.approx(optimum, rel=1e-12)  # after iteration 1
    assert float(sol.history.step_size[0]) == 1.0
    np.testing.assert_allclose(sol.us, us_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(sol.xs, xs_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(sol.K, -K, rtol=0, atol=1e-8)  # u = u_bar + K_ddp (x - x_bar)
    assert int(sol.status) == Status.CONVERGED
    assert int(sol.iterations) == 2


@ORDERS
def test_linear_problem_already_at_optimum_reports_converged(second_order):
    """x0 = 0, u = 0 is the exact optimum: the expected and actual decreases are both 0.

    The solver must say CONVERGED (and keep the unregularised Riccati gains), not reject
    the zero step ten times while mu climbs to mu_max and then report LINE_SEARCH_FAILED."""
    problem, _, K, _ = linear_case(0)
    x0 = jnp.zeros(N_LIN)
    sol = solve(problem, x0, jnp.zeros((H_LIN, M_LIN)), settings_for(second_order))
    assert_consistent(problem, x0, sol)
    assert Status(int(sol.status)) == Status.CONVERGED
    assert int(sol.iterations) == 1
    np.testing.assert_allclose(sol.K, -K, rtol=0, atol=1e-8)


# ---- the cart double pendulum with the paper's settings ------------------------------------


def cart_problem(
    integrator="semi_implicit_euler", horizon=10, u_max=float("inf"), Q=PAPER_Q, substeps=1
):
    """The paper's problem.  ``u_max`` defaults to inf rather than None: None is a different
    pytree structure (one more compile); the None path is exercised where a compile is
    paid anyway (``test_status_max_iterations_when_capped_at_one``)."""
    dynamics = Discretization(CartDoublePendulum(), 0.05, integrator, substeps)
    cost = TrackingCost(Q=jnp.asarray(Q), R=PAPER_R, terminal_scale=10.0)
    return Problem(dynamics, cost, horizon, u_max)


def random_guess(horizon: int, seed: int = 0) -> jax.Array:
    """The authors' initial controls: uniform in [-1, 1]."""
    return jnp.asarray(np.random.default_rng(seed).uniform(-1.0, 1.0, (horizon, 1)))


X_HANG = jnp.asarray(HANGING)


@pytest.mark.parametrize(
    "integrator, horizon, second_order",
    [
        ("semi_implicit_euler", 10, False),
        ("semi_implicit_euler", 10, True),
        ("rk4", 40, False),
        pytest.param("rk4", 40, True, marks=pytest.mark.slow),
    ],
    ids=["sie-h10-ilqr", "sie-h10-ddp", "rk4-h40-ilqr", "rk4-h40-ddp"],
)
def test_cost_never_increases_on_swing_up(integrator, horizon, second_order):
    problem = cart_problem(integrator, horizon)
    us0 = random_guess(horizon)
    initial = float(total_cost(problem, rollout(problem, X_HANG, us0), us0))
    sol = solve(problem, X_HANG, us0, settings_for(second_order))
    assert_consistent(problem, X_HANG, sol)
    history = np.asarray(sol.history.cost)[: int(sol.iterations)]
    assert int(sol.iterations) >= 3
    assert history[0] <= initial
    assert np.all(np.diff(history) <= 0.0), history
    accepted = np.asarray(sol.history.step_size)[: int(sol.iterations)] > 0
    assert np.all(np.diff(history)[accepted[1:]] < 0)  # an accepted step strictly decreases
    assert float(sol.cost) < 0.9 * initial


def test_ddp_reaches_at_least_the_ilqr_cost_from_the_same_guess():
    problem = cart_problem()
    us0 = random_guess(10)
    ilqr = solve(problem, X_HANG, us0, ILQR)
    full = solve(problem, X_HANG, us0, DDP)
    for sol in (ilqr, full):
        assert_consistent(problem, X_HANG, sol)
    assert float(full.cost) <= float(ilqr.cost) * (1.0 + 1e-9)


def test_ddp_converges_faster_than_ilqr_near_the_optimum():
    """Near a minimum DDP is Newton's method (quadratic convergence); iLQR is Gauss-Newton
    (linear convergence on a problem whose residuals are not small)."""
    problem = cart_problem()
    tight = dict(tolerance=1e-14)
    near = solve(problem, X_HANG, random_guess(10), settings_for(False, **tight))
    near = solve(problem, X_HANG, near.us, settings_for(False, **tight))  # 100 iLQR iterations
    start = near.us + 0.5 * jnp.asarray(np.random.default_rng(1).standard_normal((10, 1)))
    ilqr = solve(problem, X_HANG, start, settings_for(False, tolerance=1e-12))
    full = solve(problem, X_HANG, start, settings_for(True, tolerance=1e-12))
    for sol in (ilqr, full):
        assert_consistent(problem, X_HANG, sol)
    assert Status(int(full.status)) == Status.CONVERGED
    assert int(full.iterations) <= 10
    assert int(full.iterations) <= int(ilqr.iterations)
    assert float(full.cost) <= float(ilqr.cost) + 1e-9 * abs(float(ilqr.cost))
    assert float(full.cost) <= float(near.cost) + 1e-9 * abs(float(near.cost))


@ORDERS
@pytest.mark.parametrize("u_max", [3.0, 10.0, 30.0])
def test_control_limits_are_respected_and_beat_clipping(u_max, second_order):
    free = cart_problem()
    limited = cart_problem(u_max=u_max)
    us0 = random_guess(10)
    unconstrained = solve(free, X_HANG, us0, settings_for(second_order))
    assert float(jnp.max(jnp.abs(unconstrained.us))) > u_max  # the limit matters
    # start outside the box on purpose: the initial guess is projected onto it
    sol = solve(limited, X_HANG, 100.0 * us0, settings_for(second_order))
    assert_consistent(limited, X_HANG, sol)
    assert np.all(np.abs(np.asarray(sol.us)) <= u_max)
    assert np.any(np.abs(np.asarray(sol.us)) == u_max)  # and it is active
    clipped = limited.clip(unconstrained.us)
    clipped_cost = float(total_cost(limited, rollout(limited, X_HANG, clipped), clipped))
    assert float(sol.cost) <= clipped_cost


def test_status_converged_on_an_easy_problem():
    problem, x0, _, _ = linear_case(0)
    sol = solve(problem, x0, jnp.zeros((H_LIN, M_LIN)), ILQR)
    assert Status(int(sol.status)) == Status.CONVERGED
    assert Status(int(sol.status)).message.startswith("converged")


def test_status_max_iterations_when_capped_at_one():
    problem = cart_problem(u_max=None)  # also covers the "no limit" default
    one = ddp.DDPSettings(max_iterations=1, second_order=False)
    sol = solve(problem, X_HANG, random_guess(10), one)
    assert Status(int(sol.status)) == Status.MAX_ITERATIONS
    assert int(sol.iterations) == 1
    assert sol.history.cost.shape == (1,)
    assert_consistent(problem, X_HANG, sol)


@pytest.mark.parametrize("where", ["x0", "us_init"])
def test_status_diverged_when_the_initial_rollout_is_nan(where):
    problem = cart_problem()
    x0, us0 = X_HANG, random_guess(10)
    if where == "x0":
        x0 = x0.at[2].set(jnp.nan)
    else:
        us0 = us0.at[3, 0].set(jnp.nan)
    sol = solve(problem, x0, us0, ILQR)
    assert Status(int(sol.status)) == Status.DIVERGED
    assert int(sol.iterations) == 0
    assert np.all(np.isnan(np.asarray(sol.history.cost)))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class NormDrag:
    """x = (p, v), v' = u - |v| with ``jnp.linalg.norm``, whose derivative at v = 0 is NaN
    (a user's model with a non-differentiable point)."""

    state_dim: ClassVar[int] = 2
    control_dim: ClassVar[int] = 1

    def step(self, x, u):
        return x + 0.1 * jnp.stack([x[1], u[0] - jnp.linalg.norm(x[1:2])])


def norm_drag_problem() -> Problem:
    return Problem(NormDrag(), TrackingCost(jnp.ones(2), 1.0, angle_indices=()), 10)


@ORDERS
def test_nan_derivatives_end_the_solve_as_a_failed_backward_pass(second_order):
    """At rest the drag's Jacobian is NaN at every knot: no regularisation can make the
    pass succeed, the solve stops (it looped for ever with an unbounded mu_max, which the
    settings now reject) and keeps its plan."""
    sol = solve(
        norm_drag_problem(), jnp.array([1.0, 0.0]), jnp.zeros((10, 1)), settings_for(second_order)
    )
    assert Status(int(sol.status)) == Status.BACKWARD_PASS_FAILED
    assert "derivatives are finite" in Status.BACKWARD_PASS_FAILED.message
    np.testing.assert_array_equal(sol.us, 0.0)


def test_traced_settings_that_never_raise_mu_still_end_each_iteration():
    """Traced settings are not checked: with mu_factor = 1 mu never reaches mu_max, and
    the cap on backward passes (``MAX_BACKWARD_TRIES``) ends every iteration."""

    @jax.jit
    def capped(factor):
        settings = ddp.DDPSettings(max_iterations=3, second_order=False, mu_factor=factor)
        return ddp.solve(norm_drag_problem(), jnp.array([1.0, 0.0]), jnp.zeros((10, 1)), settings)

    sol = capped(1.0)
    assert Status(int(sol.status)) == Status.MAX_ITERATIONS
    assert int(sol.iterations) == 3


def test_a_float32_or_integer_state_is_solved_in_float64():
    problem, x0, _, _ = linear_case(0)
    us0 = jnp.zeros((H_LIN, M_LIN))
    single = x0.astype(jnp.float32)
    reference = solve(problem, single.astype(jnp.float64), us0, ILQR)
    np.testing.assert_array_equal(solve(problem, single, us0, ILQR).us, reference.us)
    np.testing.assert_array_equal(
        solve(problem, jnp.round(x0).astype(int), us0, ILQR).us,
        solve(problem, jnp.round(x0), us0, ILQR).us,
    )
    controller = DDPController(problem, ILQR)
    u, _, info = jax.jit(controller.step)(single, controller.init(x0, jax.random.key(0)))
    assert u.dtype == jnp.float64 and Status(int(info.status)) == Status.CONVERGED


@pytest.mark.parametrize("K_init", [None, 0.1], ids=["no-gains", "gains"])
def test_nan_in_the_warm_start_states_leaves_the_replay_intact(K_init):
    """A warm start whose states hold a NaN: the open-loop replay of its controls never
    reads them, so the solve goes on from the replay (the feedback rollout is NaN)."""
    problem, x0, _, _ = linear_case(0)
    us0 = jnp.zeros((H_LIN, M_LIN))
    xs_init = problem.rollout(x0, us0).at[5, 0].set(jnp.nan)
    K0 = None if K_init is None else jnp.full((H_LIN, M_LIN, N_LIN), K_init)
    sol = solve(problem, x0, us0, ILQR, xs_init=xs_init, K_init=K0)
    reference = solve(problem, x0, us0, ILQR)
    assert Status(int(sol.status)) == Status.CONVERGED
    assert_consistent(problem, x0, sol)
    np.testing.assert_allclose(sol.cost, reference.cost, rtol=1e-12)


def test_cart_at_upright_equilibrium_reports_converged():
    """Balancing at the target with zero controls is already optimal (an MPC warm start
    at the goal): the solver must not end in LINE_SEARCH_FAILED with mu at its maximum."""
    problem = cart_problem()
    x0 = jnp.zeros(6)
    sol = solve(problem, x0, jnp.zeros((10, 1)), ILQR)
    assert_consistent(problem, x0, sol)
    assert Status(int(sol.status)) == Status.CONVERGED
    assert float(sol.cost) == 0.0
    assert float(sol.regularization.mu1) <= ILQR.mu_max


@pytest.fixture(scope="module")
def batched_solver():
    """jit(vmap over x0) of an iLQR solve, with a trace counter."""
    traces = []

    @jax.jit
    def batched(problem, x0s, us0):
        traces.append(1)
        return jax.vmap(lambda x0: ddp.solve(problem, x0, us0, ILQR))(x0s)

    return batched, traces


X0_BATCH = jnp.array(
    [HANGING, [0, 0, np.pi / 2, 0, np.pi / 2, 0], [0, 0, np.pi / 4, 0, np.pi / 4, 0]], dtype=float
)


def test_jit_vmap_over_initial_states(batched_solver):
    batched, _ = batched_solver
    problem = cart_problem()
    us0 = random_guess(10)
    out = batched(problem, X0_BATCH, us0)
    assert out.us.shape == (3, 10, 1) and out.K.shape == (3, 10, 1, 6)
    for i, x0 in enumerate(X0_BATCH):
        single = solve(problem, x0, us0, ILQR)
        assert int(out.status[i]) == int(single.status)
        assert int(out.iterations[i]) == int(single.iterations)
        np.testing.assert_allclose(out.us[i], single.us, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(out.cost[i], single.cost, rtol=1e-12)


def test_new_cost_weights_do_not_recompile(batched_solver):
    batched, traces = batched_solver
    us0 = random_guess(10)
    first = batched(cart_problem(), X0_BATCH, us0)
    count = len(traces)
    heavier = cart_problem(Q=tuple(2.0 * q for q in PAPER_Q))
    second = batched(heavier, X0_BATCH, us0)
    assert len(traces) == count
    assert not np.allclose(first.cost, second.cost)


def test_changing_the_control_limit_does_not_recompile(batched_solver):
    """``u_max`` is traced data: switching between no limit (inf) and finite limits shares
    one compile."""
    batched, traces = batched_solver
    us0 = random_guess(10)
    first = batched(cart_problem(u_max=float("inf")), X0_BATCH, us0)
    count = len(traces)
    for u_max in (20.0, 5.0):
        limited = batched(cart_problem(u_max=u_max), X0_BATCH, us0)
        assert np.all(np.abs(np.asarray(limited.us)) <= u_max)
        assert not np.allclose(first.cost, limited.cost)
    assert len(traces) == count


def test_regularization_schedule():
    s = ddp.DDPSettings()
    reg = ddp.Regularization.init()
    up = reg.increase(s)
    assert float(up.mu1) == s.mu_min and float(up.mu2) == s.mu_min
    up2 = up.increase(s)
    assert float(up2.mu1) > float(up.mu1) and float(up2.delta) > float(up.delta)
    down = up2.decrease(s)
    assert float(down.mu1) < float(up2.mu1) and float(down.delta) < 1.0
    assert float(ddp.Regularization.init(1e-7, 1e-7).decrease(s).mu1) == 0.0  # below mu_min
    assert not bool(up2.exhausted(s))
    assert bool(ddp.Regularization.init(2e10, 0.0).exhausted(s))


def _one_knot_gains(mu1, mu2, u, u_max):
    """(k, K) of ``backward_pass`` at the one knot of an H = 1 linear problem (n = 2,
    m = 1) linearised at control ``u``, and the hand-derived unconstrained Q terms."""
    A = jnp.array([[1.0, 0.1], [0.0, 1.0]])
    B = jnp.array([[0.05], [0.1]])
    cost = TrackingCost(jnp.array([1.0, 0.5]), 0.2, terminal_scale=3.0, angle_indices=())
    problem = Problem(LinearSystem(A, B), cost, 1, u_max)
    x0, us = jnp.array([1.0, -0.5]), jnp.full((1, 1), u)
    xs = problem.rollout(x0, us)
    d = ddp.linearize(problem, xs, us)
    reg = ddp.Regularization(jnp.asarray(mu1), jnp.asarray(mu2), jnp.asarray(1.0))
    bp = ddp.backward_pass(problem, xs, us, d, reg, second_order=False)
    P, p = d.lN_xx, d.lN_x  # V' at the last knot is the terminal cost's expansion
    Q_u = d.l_u[0] + B.T @ p
    Q_uu = d.l_uu[0] + B.T @ P @ B + mu1 * B.T @ B + mu2 * jnp.eye(1)
    Q_ux = d.l_ux[0] + B.T @ P @ A + mu1 * B.T @ A
    return bp, Q_u, Q_uu, Q_ux


@pytest.mark.parametrize("mu1, mu2", [(0.0, 0.0), (0.7, 0.0), (0.0, 0.3), (0.5, 2.0)])
def test_the_regularisation_enters_the_gains_as_in_tassa_2012(mu1, mu2):
    """mu1 on V'_xx in Q_uu and Q_ux, mu2 on Q_uu: k = -Q_uu^-1 Q_u, K = -Q_uu^-1 Q_ux."""
    bp, Q_u, Q_uu, Q_ux = _one_knot_gains(mu1, mu2, 0.0, None)
    np.testing.assert_allclose(bp.k[0], -jnp.linalg.solve(Q_uu, Q_u), rtol=1e-12)
    np.testing.assert_allclose(bp.K[0], -jnp.linalg.solve(Q_uu, Q_ux), rtol=1e-12)


@pytest.mark.parametrize("u", [-0.3, 0.0, 0.3])
def test_the_box_of_the_step_is_the_limit_less_the_current_control(u):
    """|u + k| <= u_max: the bounds of k are -u_max - u and u_max - u, and a clamped input
    gets no feedback."""
    u_max = 0.2  # the free optimum u + k is -0.30 N, from any u
    free, *_ = _one_knot_gains(0.0, 0.0, u, None)
    bp, *_ = _one_knot_gains(0.0, 0.0, u, u_max)
    assert float(free.k[0, 0]) < -u_max - u  # the lower limit binds
    np.testing.assert_allclose(bp.k[0, 0], -u_max - u, rtol=1e-12)
    np.testing.assert_array_equal(bp.K[0], 0.0)


def test_an_indefinite_exact_hessian_gets_a_gauss_newton_pass_before_mu_grows():
    """From hanging over 40 RK4 steps the exact Q_uu is indefinite at most iterations;
    each is retried at the same mu without the tensor terms (``history.newton`` 0), so mu
    never has to grow and the cost still falls at every iteration."""
    sol = solve(cart_problem("rk4", 40), X_HANG, random_guess(40), DDP)
    n = int(sol.iterations)
    newton, mu1 = np.asarray(sol.history.newton[:n]), np.asarray(sol.history.mu1[:n])
    assert np.sum(newton == 0) > n // 2 and np.all(mu1 == 0.0)
    assert np.all(np.diff(np.asarray(sol.history.cost[:n])) <= 0)


def test_the_warm_start_takes_the_feedback_rollout_where_the_replay_drifts_away():
    """An unstable linear system, the previous plan's LQR gains, a start 0.5 off the
    previous one: the open-loop replay drifts (cost ~1e4), the feedback rollout does not.
    With no step accepted (accept_ratio 1e9), the solve returns the rollout it started
    from: the feedback one, u_t = u_bar_t + K_t (x_t - x_bar_t)."""
    A, B = jnp.array([[1.3, 0.1], [0.0, 1.2]]), jnp.array([[0.0], [0.1]])
    cost = TrackingCost(jnp.ones(2), 0.1, terminal_scale=1.0, angle_indices=())
    H = 30
    problem = Problem(LinearSystem(A, B), cost, H)
    K, _ = lqr_gains(A, B, jnp.eye(2), 0.1 * jnp.eye(1), jnp.eye(2), horizon=H)
    us_bar = jnp.zeros((H, 1))
    xs_bar = problem.rollout(jnp.zeros(2), us_bar)
    x0 = jnp.array([0.5, 0.0])
    stuck = ddp.DDPSettings(max_iterations=1, second_order=False, accept_ratio=1e9)
    sol = solve(problem, x0, us_bar, stuck, None, xs_bar, -K)
    x, expected = x0, []
    for t in range(H):
        u = us_bar[t] - K[t] @ (x - xs_bar[t])
        expected.append(u)
        x = A @ x + B @ u
    np.testing.assert_allclose(sol.us, jnp.stack(expected), rtol=1e-10, atol=1e-12)
    assert float(problem.total_cost(problem.rollout(x0, us_bar), us_bar)) > 100 * float(sol.cost)


def test_the_random_warm_start_draws_a_new_guess_at_every_step():
    """``warm_start="random"`` (the paper authors' code): each step solves from a fresh
    uniform guess drawn from the state's key, which then advances; "shift" draws nothing."""
    from swingup.control.mpc import _random_plan

    problem = cart_problem()
    one = ddp.DDPSettings(max_iterations=1, second_order=False)
    random, shifted = (DDPController(problem, one, warm_start=w) for w in ("random", "shift"))
    state = random.init(X_HANG, jax.random.key(2))
    key, sub = jax.random.split(state.key)
    u, new, _ = jax.jit(random.step)(X_HANG, state)
    guess = _random_plan(sub, problem, random.init_scale)
    reference = solve(problem, X_HANG, guess, one, state.regularization)
    np.testing.assert_allclose(u, reference.us[0], rtol=1e-12)
    np.testing.assert_array_equal(jax.random.key_data(new.key), jax.random.key_data(key))
    u_shift, new_shift, _ = jax.jit(shifted.step)(X_HANG, state)
    np.testing.assert_array_equal(
        jax.random.key_data(new_shift.key), jax.random.key_data(state.key)
    )
    assert float(jnp.abs(u_shift - u)[0]) > 1e-6


def test_every_status_has_a_message():
    for status in Status:
        assert isinstance(status.message, str) and status.message


@pytest.mark.parametrize(
    "integrator, substeps", [("semi_implicit_euler", 1), ("rk4", 1), ("rk4", 2)]
)
def test_both_tensor_methods_give_the_same_second_order_pass(integrator, substeps):
    """The in-sweep Hessian of z -> V'_x . F(z) equals the batched F_zz contracted with
    V'_x: the same gains, expected decrease and positive-definiteness verdict, whether the
    sweep takes the Jacobians from ``linearize`` or from its own pass (what ``solve``
    does) -- for Gauss-Newton too.  With substeps the batched F_zz goes through them by
    the chain rule (``swingup.solvers.derivatives``)."""
    problem = cart_problem(integrator, substeps=substeps)
    x0 = jnp.array([0.1, 0.2, 2.5, -0.3, 2.8, 0.4])
    us = 3.0 * jnp.sin(jnp.arange(10.0))[:, None]
    xs = rollout(problem, x0, us)
    reg = ddp.Regularization.init(1e-3, 1e-3)

    def sweep(second_order, tensor=False, jacobians=True):
        d = ddp.linearize(problem, xs, us, tensor, jacobians)
        return ddp.backward_pass(problem, xs, us, d, reg, second_order)

    batched, in_sweep, own_jacobians = sweep(True, True), sweep(True), sweep(True, False, False)
    gauss_newton, gauss_newton_own = sweep(False), sweep(False, False, False)
    for a in ("k", "K", "dV1", "dV2"):
        for other in (in_sweep, own_jacobians):
            np.testing.assert_allclose(getattr(other, a), getattr(batched, a), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(
            getattr(gauss_newton_own, a), getattr(gauss_newton, a), rtol=1e-9, atol=1e-9
        )
    assert bool(in_sweep.ok) == bool(batched.ok) == bool(own_jacobians.ok)
    assert not np.allclose(in_sweep.k, gauss_newton.k)  # the tensor term is really there
    # the batched pass takes its Jacobians from the primal of F_zz's pass: the same ones
    with_tensor, plain = ddp.linearize(problem, xs, us, True), ddp.linearize(problem, xs, us)
    np.testing.assert_allclose(with_tensor.f_x, plain.f_x, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(with_tensor.f_u, plain.f_u, rtol=1e-13, atol=1e-13)
