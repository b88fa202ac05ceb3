"""MPPI: weights and effective sample size, seeds, control limits, descent and convergence on
a convex problem, the information-theoretic control term, NaN samples, traced settings, the
LQR terminal value and hand-over, and (slow) the default preset's swing-up.

Compiles dominate: the jitted ``solve``/``update`` below are shared, and tests that use the
same problem structure and the same static settings (samples, iterations, switches) reuse
one compile; sigma, lambda, weights and matrices are traced data.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HANGING, PAPER_Q, PAPER_R

from swingup import CartDoublePendulum, Discretization
from swingup.app.build import build_controller, build_plant
from swingup.app.config import apply_overrides
from swingup.app.presets import get_preset
from swingup.control import LQRHandover
from swingup.costs import EnergyShaped, TrackingCost, ValueTerminal, error_of
from swingup.metrics import goal_error
from swingup.problem import Problem
from swingup.sim import simulate
from swingup.solvers import mppi, mppi_noise, threefry
from swingup.solvers.lqr import lqr_gains, lqr_rollout
from swingup.solvers.lqr_terminal import dare, lqr_at_target, region_level
from swingup.status import Status
from swingup.systems.linear import LinearSystem

solve = jax.jit(mppi.solve)
update = jax.jit(mppi.update)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class FragileSystem:
    """A scalar integrator whose step is NaN whenever u > 1 (a model that blows up)."""

    state_dim = 1
    control_dim = 1

    def step(self, x, u):
        return x + u + jnp.sqrt(1.0 - u)


DT = 0.1
A_DI = jnp.array([[1.0, DT], [0.0, 1.0]])
B_DI = jnp.array([[0.5 * DT**2], [DT]])
Q_DI = jnp.array([1.0, 0.1])
R_DI = 0.01
H_DI = 10


def double_integrator(u_max=None, R=R_DI, terminal_scale=10.0) -> Problem:
    cost = TrackingCost(
        Q=Q_DI, R=R, terminal_scale=terminal_scale, target=jnp.zeros(2), angle_indices=()
    )
    return Problem(LinearSystem(A_DI, B_DI), cost, H_DI, u_max)


def lqr_reference(x0, R=R_DI):
    """Optimal controls and cost of the double-integrator problem (Riccati recursion)."""
    K, P = lqr_gains(A_DI, B_DI, jnp.diag(Q_DI), jnp.array([[R]]), 10.0 * jnp.diag(Q_DI), H_DI)
    xs, us = lqr_rollout(A_DI, B_DI, K, x0)
    return us, float(x0 @ P[0] @ x0)


@pytest.fixture(scope="module")
def pendulum_problem() -> Problem:
    """The paper's setting: semi-implicit Euler at 50 ms, its cost, horizon 10."""
    dyn = Discretization(CartDoublePendulum(), 0.05, "semi_implicit_euler")
    return Problem(dyn, TrackingCost(Q=jnp.array(PAPER_Q), R=PAPER_R), 10, None)


def paper_noise(key, problem, samples=64, sigma=80.0):
    return mppi_noise.sample_noise(
        key, mppi.MPPISettings(), (samples, problem.horizon, problem.control_dim), sigma
    )


# ---- weights, effective sample size, seeds -------------------------------------------------


@pytest.mark.parametrize("relative", [False, True], ids=["absolute", "relative"])
@pytest.mark.parametrize("temperature", [0.1, 1e3, 1e8])
def test_weights_sum_to_one_and_ess_in_range(pendulum_problem, temperature, relative):
    x0 = jnp.array([0.0, 0.0, 0.5, 0.0, -0.3, 0.0])
    us = jnp.ones((10, 1))
    eps = paper_noise(jax.random.key(0), pendulum_problem)
    s = mppi.MPPISettings(sigma=80.0, temperature=temperature, relative_temperature=relative)
    upd = update(pendulum_problem, x0, us, eps, jnp.array([80.0]), s)
    w = np.asarray(upd.weights)
    assert np.all(w >= 0.0)
    assert w.sum() == pytest.approx(1.0, abs=1e-12)
    assert 1.0 - 1e-9 <= float(upd.effective_samples) <= 64 + 1e-9
    assert float(upd.effective_samples) == pytest.approx(1.0 / np.sum(w**2))
    # the lowest-cost sample carries the largest weight
    assert np.argmax(w) == np.argmin(np.asarray(upd.costs))


def test_huge_temperature_gives_uniform_weights():
    """lambda -> inf: w_k -> exp(-U^T Sigma^-1 eps_k) / eta, uniform for U = 0."""
    problem = double_integrator()
    s = mppi.MPPISettings(samples=64, sigma=1.0, temperature=1e15)
    eps = mppi_noise.sample_noise(jax.random.key(0), s, (64, H_DI, 1), 1.0)
    upd = update(problem, jnp.array([1.0, 0.0]), jnp.zeros((H_DI, 1)), eps, jnp.ones(1), s)
    np.testing.assert_allclose(upd.weights, 1.0 / 64, rtol=1e-9)
    assert float(upd.effective_samples) == pytest.approx(64.0, rel=1e-9)


def test_update_is_the_weighted_average_of_perturbations(pendulum_problem):
    x0 = jnp.array(HANGING)
    us = jnp.zeros((10, 1))
    eps = paper_noise(jax.random.key(3), pendulum_problem)
    s = mppi.MPPISettings(temperature=5e3)
    upd = update(pendulum_problem, x0, us, eps, jnp.array([80.0]), s)
    w = np.asarray(upd.weights)
    costs = np.asarray(upd.costs)
    expected = np.exp(-(costs - costs.min()) / 5e3)
    np.testing.assert_allclose(w, expected / expected.sum(), rtol=1e-12)
    np.testing.assert_allclose(upd.us, np.einsum("k,khm->hm", w, np.asarray(eps)), atol=1e-12)


def test_deterministic_for_a_seed_and_different_for_another(pendulum_problem):
    x0 = jnp.array(HANGING)
    us = jnp.zeros((10, 1))
    s = mppi.MPPISettings(samples=64, sigma=80.0, temperature=1e3)
    a = solve(pendulum_problem, x0, us, jax.random.key(7), s)
    b = solve(pendulum_problem, x0, us, jax.random.key(7), s)
    c = solve(pendulum_problem, x0, us, jax.random.key(8), s)
    np.testing.assert_array_equal(a.us, b.us)
    assert float(a.cost) == float(b.cost)
    assert not np.allclose(a.us, c.us)


def test_closed_loop_reproducible_and_reports_ess(pendulum_problem):
    from swingup.control import MPPIController

    s = mppi.MPPISettings(samples=64, sigma=80.0, temperature=1e3)
    ctrl = MPPIController(pendulum_problem, s)
    plant = pendulum_problem.dynamics
    run = jax.jit(lambda key: simulate(ctrl, plant, jnp.array(HANGING), 5, key))
    a, b, c = run(jax.random.key(1)), run(jax.random.key(1)), run(jax.random.key(2))
    np.testing.assert_array_equal(a.controls, b.controls)
    assert not np.allclose(a.controls, c.controls)
    ess = np.asarray(a.info.effective_samples)
    assert np.all((ess >= 1.0 - 1e-9) & (ess <= 64 + 1e-9))


# ---- control limits ------------------------------------------------------------------------


def test_every_sample_and_the_nominal_respect_the_limits(pendulum_problem):
    u_max = 5.0
    problem = replace(pendulum_problem, u_max=u_max)
    x0 = jnp.array([0.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    us = jnp.full((10, 1), 100.0)  # infeasible initial guess: clipped first
    s = mppi.MPPISettings(samples=64, sigma=80.0, temperature=1e3)
    clipped = problem.clip(us)
    eps = paper_noise(jax.random.key(5), problem)
    upd = update(problem, x0, clipped, eps, jnp.array([80.0]), s)
    sampled = np.asarray(clipped[None] + upd.eps)
    assert np.all(np.abs(sampled) <= u_max + 1e-12)
    assert np.all(np.abs(np.asarray(upd.us)) <= u_max + 1e-12)
    res = solve(problem, x0, us, jax.random.key(5), s)
    assert np.all(np.abs(np.asarray(res.us)) <= u_max + 1e-12)


def test_the_rollouts_apply_the_samples_clipped_to_the_limit(pendulum_problem):
    """Each sample is rolled out as clip(u + e): its cost is that of the clipped noise,
    not of the raw one (which the weights would otherwise score)."""
    problem = replace(pendulum_problem, u_max=5.0)
    x0 = jnp.array([0.0, 0.0, 1.0, 0.0, 1.0, 0.0])
    us = jnp.full((10, 1), 2.0)
    eps = 80.0 * jax.random.normal(jax.random.key(4), (10, 32, 1))  # time-major (H, C, m)
    inside = problem.clip(us[:, None] + eps) - us[:, None]
    weights = jnp.zeros((10, 1))
    raw = mppi.rollout_costs(problem, x0, us, eps, weights)[0]
    clipped = mppi.rollout_costs(problem, x0, us, inside, weights)[0]
    np.testing.assert_allclose(raw, clipped, rtol=1e-12)
    unlimited = mppi.rollout_costs(pendulum_problem, x0, us, eps, weights)[0]
    assert not np.allclose(unlimited, clipped)  # the limit is active


def test_the_hand_over_policy_respects_the_limit_and_sees_wrapped_angles(pendulum_problem):
    problem = replace(pendulum_problem, u_max=1.0)
    lqr = LQRHandover(gain=jnp.full((1, 6), 100.0), value_matrix=jnp.eye(6), level=1.0)
    near = jnp.array([0.0, 0.0, 0.1, 0.0, -0.05, 0.0])  # V = 0.0125: the LQR acts
    assert float(lqr.policy(problem, near, jnp.array([0.3]))[0]) == -1.0  # clipped -5
    wrapped = near.at[2].add(2 * jnp.pi)  # the same pose, one turn on
    np.testing.assert_allclose(lqr.error(problem, wrapped), lqr.error(problem, near))
    assert bool(lqr.takes_over(problem, wrapped))
    far = near.at[2].set(2.0)  # V = 4: outside, the sample's own control
    assert float(lqr.policy(problem, far, jnp.array([0.3]))[0]) == 0.3


# ---- a convex problem: descent and convergence to the LQR optimum --------------------------


def test_tiny_noise_update_is_a_descent_step():
    problem = double_integrator()
    x0 = jnp.array([1.0, 0.0])
    us = jnp.zeros((H_DI, 1))
    sigma = 1e-4
    s = mppi.MPPISettings(samples=256, sigma=sigma, temperature=sigma**2, keep_nominal=True)
    eps = mppi_noise.sample_noise(jax.random.key(0), s, (256, H_DI, 1), jnp.array([sigma]))
    eps = eps.at[0].set(0.0)
    upd = update(problem, x0, us, eps, jnp.array([sigma]), s)
    J = jax.jit(lambda u: problem.total_cost(problem.rollout(x0, u), u))
    grad = jax.jit(jax.grad(J))(us)
    step = upd.us - us
    cosine = float(jnp.sum(step * grad) / (jnp.linalg.norm(step) * jnp.linalg.norm(grad)))
    assert cosine < -0.5
    assert float(J(upd.us)) < float(J(us))


def test_converges_to_the_lqr_optimum_on_a_linear_quadratic_problem():
    problem = double_integrator()
    x0 = jnp.array([1.0, 0.0])
    us_opt, J_opt = lqr_reference(x0)
    s = mppi.MPPISettings(
        samples=256,
        iterations=60,
        sigma=1.0,
        temperature=0.1,
        relative_temperature=True,
        sigma_decay=0.9,
        keep_nominal=True,
        control_cost=0.0,
    )
    res = solve(problem, x0, jnp.zeros((H_DI, 1)), jax.random.key(0), s)
    assert (float(res.cost) - J_opt) / J_opt < 1e-6
    np.testing.assert_allclose(res.us, us_opt, atol=5e-3)


def test_control_term_shifts_the_fixed_point_to_R_plus_lambda_over_two_sigma_squared():
    """The information-theoretic term is the gradient of (lambda/2) u^T Sigma^-1 u: with it,
    the MPPI fixed point is the LQR optimum for R + lambda / (2 sigma^2)."""
    problem = double_integrator()
    x0 = jnp.array([1.0, 0.0])
    sigma, lam = 0.5, 0.02
    us_opt, _ = lqr_reference(x0, R=R_DI + lam / (2 * sigma**2))
    us_plain, _ = lqr_reference(x0)
    s = mppi.MPPISettings(samples=256, iterations=60, sigma=sigma, temperature=lam)
    us = jnp.zeros((H_DI, 1))
    key = jax.random.key(1)
    for _ in range(3):
        key, sub = jax.random.split(key)
        us = solve(problem, x0, us, sub, s).us
    err = float(jnp.abs(us - us_opt).max())
    assert err < 0.5 * float(jnp.abs(us_plain - us_opt).max())


# ---- the cost S_k ---------------------------------------------------------------------------


def test_sample_costs_include_the_control_term_by_hand():
    problem = double_integrator(terminal_scale=3.0)
    problem = replace(problem, horizon=2)
    x0 = jnp.array([1.0, -0.5])
    us = jnp.array([[0.3], [-0.2]])
    eps = jnp.array([[[0.1], [0.2]], [[-0.4], [0.0]], [[0.0], [0.0]]])
    sigma, lam, gamma = 0.7, 0.5, 0.3
    s = mppi.MPPISettings(samples=3, sigma=sigma, temperature=lam, control_cost=gamma)
    upd = update(problem, x0, us, eps, jnp.array([sigma]), s)
    A, B, Q, R = np.asarray(A_DI), np.asarray(B_DI), np.asarray(Q_DI), R_DI
    expected = []
    for k in range(3):
        v = np.asarray(us + eps[k])
        x, S = np.asarray(x0), 0.0
        for t in range(2):
            S += x @ (Q * x) + R * v[t, 0] ** 2
            x = A @ x + B @ v[t]
        S += 3.0 * x @ (Q * x)
        S += gamma * lam * np.sum(np.asarray(us) * np.asarray(eps[k]) / sigma**2)
        expected.append(S)
    np.testing.assert_allclose(upd.costs, expected, rtol=1e-13)


# ---- NaN-producing samples ------------------------------------------------------------------


def fragile_problem(horizon=3) -> Problem:
    cost = TrackingCost(Q=jnp.array([1.0]), R=0.1, target=jnp.zeros(1), angle_indices=())
    return Problem(FragileSystem(), cost, horizon, None)


def test_nan_samples_get_zero_weight_and_never_nan_controls():
    problem = fragile_problem()
    x0 = jnp.array([0.5])
    us = jnp.zeros((3, 1))
    eps = jnp.stack([jnp.full((3, 1), v) for v in (0.0, 0.5, -0.5, 2.0, 3.0)])
    s = mppi.MPPISettings(samples=5, sigma=1.0, temperature=1.0)
    upd = update(problem, x0, us, eps, jnp.array([1.0]), s)
    w = np.asarray(upd.weights)
    assert np.all(np.isinf(np.asarray(upd.costs)[3:]))
    np.testing.assert_array_equal(w[3:], 0.0)
    assert w.sum() == pytest.approx(1.0)
    assert np.all(np.isfinite(np.asarray(upd.us)))
    res = solve(problem, x0, us, jax.random.key(0), replace(s, sigma=5.0))
    assert np.all(np.isfinite(np.asarray(res.us)))


def test_all_samples_nan_keeps_the_nominal_and_reports_divergence():
    problem = fragile_problem()
    us = jnp.full((3, 1), 2.0)  # the nominal itself is NaN, and so is every sample near it
    s = mppi.MPPISettings(samples=5, sigma=1e-3, temperature=1.0)
    res = solve(problem, jnp.array([0.5]), us, jax.random.key(0), s)
    np.testing.assert_array_equal(res.us, us)
    assert int(res.status) == Status.DIVERGED
    assert float(res.effective_samples) == 0.0
    res = solve(problem, jnp.array([0.5]), jnp.full((3, 1), jnp.nan), jax.random.key(0), s)
    assert np.all(np.isfinite(np.asarray(res.us)))


# ---- traced settings: no recompilation -------------------------------------------------------


def test_no_recompilation_when_sigma_or_lambda_change(pendulum_problem):
    traces = []

    @jax.jit
    def counted(problem, x0, us, key, settings):
        traces.append(1)
        return mppi.solve(problem, x0, us, key, settings)

    x0 = jnp.array(HANGING)
    us = jnp.zeros((10, 1))
    base = mppi.MPPISettings(samples=32)
    for sigma, lam in [(80.0, 0.1), (8.0, 2.0), (1.0, 1e-3)]:
        s = replace(base, sigma=sigma, temperature=lam, sigma_decay=0.7, control_cost=0.5)
        counted(pendulum_problem, x0, us, jax.random.key(0), s).us.block_until_ready()
    assert len(traces) == 1


# ---- LQR at the target: Riccati value, terminal cost, hand-over ------------------------------


def test_dare_matches_a_long_finite_horizon_riccati_recursion():
    Qm, Rm = jnp.diag(Q_DI), jnp.array([[R_DI]])
    K, P, residual = jax.jit(dare)(A_DI, B_DI, Qm, Rm)
    K_fh, P_fh = lqr_gains(A_DI, B_DI, Qm, Rm, Qm, horizon=2000)
    np.testing.assert_allclose(P, P_fh[0], rtol=1e-9)
    np.testing.assert_allclose(K, K_fh[0], rtol=1e-9)
    assert float(residual) < 1e-10


def test_lqr_at_target_uses_autodiff_of_the_problem():
    lqr = lqr_at_target(double_integrator())
    np.testing.assert_allclose(lqr.A, A_DI, atol=1e-14)
    np.testing.assert_allclose(lqr.B, B_DI, atol=1e-14)
    np.testing.assert_allclose(lqr.Q, jnp.diag(Q_DI), atol=1e-14)
    np.testing.assert_allclose(lqr.R, [[R_DI]], atol=1e-14)


def test_pendulum_lqr_stabilises_the_upright_model():
    dyn = Discretization(CartDoublePendulum(), 0.05, "rk4")
    problem = Problem(dyn, TrackingCost(Q=jnp.array(PAPER_Q), R=PAPER_R), 10, None)
    lqr = lqr_at_target(problem)
    assert np.max(np.abs(np.linalg.eigvals(lqr.A))) > 1.2  # upright is unstable
    assert np.max(np.abs(np.linalg.eigvals(lqr.A - lqr.B @ lqr.K))) < 1.0


def test_value_terminal_cost_replaces_or_adds_to_the_cost_terminal():
    problem = double_integrator()
    P = jnp.array([[2.0, 0.5], [0.5, 1.0]])
    x = jnp.array([0.3, -0.7])
    cost = ValueTerminal(problem.cost, value_matrix=P, value_weight=2.0, terminal_weight=0.0)
    assert float(cost.terminal(x)) == pytest.approx(2.0 * float(x @ P @ x))
    cost = replace(cost, terminal_weight=1.0)
    expected = 2.0 * float(x @ P @ x) + float(problem.cost.terminal(x))
    assert float(cost.terminal(x)) == pytest.approx(expected)


def test_handover_inside_the_region_returns_the_lqr_plan():
    problem = double_integrator(u_max=50.0)
    lqr = lqr_at_target(problem)
    s = mppi.MPPISettings(samples=64, sigma=1.0, temperature=0.1)
    handover = LQRHandover(gain=lqr.K, value_matrix=lqr.P, level=1.0)
    x_in = jnp.array([0.01, 0.0])
    res = solve(problem, x_in, jnp.zeros((H_DI, 1)), jax.random.key(0), s, handover)
    assert bool(res.handover) and np.isnan(float(res.effective_samples))
    np.testing.assert_allclose(res.us[0], -lqr.K @ x_in, rtol=1e-12)
    x_out = jnp.array([5.0, 0.0])
    res = solve(problem, x_out, jnp.zeros((H_DI, 1)), jax.random.key(0), s, handover)
    assert not bool(res.handover) and 1.0 <= float(res.effective_samples) <= 64


def test_error_limit_clips_the_error_seen_by_value_and_lqr():
    problem = double_integrator(u_max=1e3)
    lqr = lqr_at_target(problem)
    limit = jnp.array([0.5, jnp.inf])
    handover = LQRHandover(gain=lqr.K, value_matrix=lqr.P, level=1.0, error_limit=limit)
    cost = ValueTerminal(problem.cost, value_matrix=lqr.P, error_limit=limit)
    far, edge = jnp.array([40.0, 0.3]), jnp.array([0.5, 0.3])
    np.testing.assert_array_equal(handover.error(problem, far), edge)
    np.testing.assert_array_equal(error_of(cost, far, limit), edge)
    assert float(cost.value(far)) == pytest.approx(float(edge @ lqr.P @ edge))


def test_region_level_matches_the_known_region_of_a_scalar_unstable_system():
    """x+ = 1.2 x + u with |u| <= 1: the clipped LQR brings x back iff |x| < 1 / 0.2 = 5,
    i.e. V = P x^2 < 25 P.  Without the limit every level converges (top of the range)."""
    cost = TrackingCost(Q=jnp.array([1.0]), R=0.1, target=jnp.zeros(1), angle_indices=())
    problem = Problem(LinearSystem(jnp.array([[1.2]]), jnp.array([[1.0]])), cost, 5, 1.0)
    lqr = lqr_at_target(problem)
    level = jax.jit(region_level, static_argnames=("samples", "steps", "bisections"))
    c = float(level(problem, lqr, jax.random.key(0), samples=8))
    exact = 25.0 * float(lqr.P[0, 0])
    assert 0.9 * exact < c <= exact * (1 + 1e-9)
    free = replace(problem, u_max=None)
    top = float(level(free, lqr, jax.random.key(0), samples=8, level_range=(1e-3, 1e3)))
    assert top == pytest.approx(1e3, rel=1e-6)


def test_energy_shaping_adds_the_squared_energy_error(pendulum_problem):
    x = jnp.array([0.1, 0.5, 2.0, -1.0, 2.5, 0.3])
    u = jnp.array([1.5])
    model = pendulum_problem.dynamics.system
    cost = EnergyShaped(pendulum_problem.cost, model, weight=7.0)
    E_err = float(model.energy(x) - model.energy(jnp.zeros(6)))
    expected = float(pendulum_problem.cost.stage(x, u)) + 7.0 * E_err**2
    assert float(cost.stage(x, u)) == pytest.approx(expected)
    assert E_err < 0.0  # below the upright energy


def test_paper_preset_mppi_is_the_papers():
    config = apply_overrides(get_preset("paper"), {"controller": "mppi"})
    ctrl = build_controller(config)
    s = ctrl.settings
    assert (s.samples, s.iterations, ctrl.problem.horizon) == (100, 1, 10)
    assert (s.sigma, s.temperature, s.control_cost) == (80.0, 0.1, 1.0)
    assert not (s.keep_nominal or s.relative_temperature or ctrl.feedback)
    assert type(ctrl.problem.cost) is TrackingCost  # no energy shaping, no value term
    assert s.noise_smoothing == 0.0 and s.sigma_decay == 1.0
    assert np.isinf(float(ctrl.problem.bound[0]))


def test_default_preset_builds_the_lqr_assisted_mppi():
    config = apply_overrides(get_preset("default"), {"controller": "mppi"})
    ctrl = build_controller(config)
    s, handover, cost = ctrl.settings, ctrl.feedback, ctrl.problem.cost
    assert isinstance(handover, LQRHandover) and isinstance(cost, EnergyShaped) and s.keep_nominal
    assert handover.value_matrix.shape == (6, 6) and handover.gain.shape == (1, 6)
    assert np.all(np.linalg.eigvalsh(np.asarray(handover.value_matrix)) > 0)
    assert cost.cost.value_matrix is handover.value_matrix  # the value term's
    assert ctrl.problem.horizon == config.mppi.horizon
    assert ctrl.problem.dynamics.substeps == 1 and handover.error_limit is None
    np.testing.assert_array_equal(handover.region_limit[:2], [0.2, 0.3])
    substeps = apply_overrides(config, {"mppi.model_substeps": 3})
    assert build_controller(substeps).problem.dynamics.substeps == 3


def test_estimated_parameters_reach_the_energy_shaping_model():
    """A Kalman filter's parameter estimates scale the model wherever the controller's
    problem holds it: the dynamics and the energy shaping's model."""
    from swingup.control.estimation import with_parameters

    ctrl = build_controller(apply_overrides(get_preset("default"), {"controller": "mppi"}))
    scaled = with_parameters(ctrl, ("m0", "L1"), jnp.log(jnp.array([2.0, 0.5])))
    for model in (scaled.problem.dynamics.system, scaled.problem.cost.model):
        assert float(model.m0) == pytest.approx(2.0 * ctrl.problem.dynamics.system.m0)
        assert float(model.L1) == pytest.approx(0.5 * ctrl.problem.dynamics.system.L1)
    assert scaled.feedback is ctrl.feedback


@pytest.mark.parametrize(
    "override",
    [
        {"mppi.energy_weight": -1.0},
        {"mppi.handover_level": -1.0},
        {"mppi.sigma_decay": 0.0},
        {"mppi.region_limit": "0,1,1,1,1,1"},
        {"mppi.error_limit": "1,1,-1,1,1,1"},
        {"mppi.model_substeps": -1},
    ],
)
def test_bad_mppi_settings_are_config_errors(override):
    from swingup import ConfigError

    config = apply_overrides(get_preset("default"), {"controller": "mppi", **override})
    with pytest.raises(ConfigError):
        build_controller(config)


# ---- slow: the default preset swings up and holds ------------------------------------------


@pytest.mark.slow
def test_default_preset_mppi_swings_up_from_hanging_and_holds():
    config = apply_overrides(get_preset("default"), {"controller": "mppi"})
    ctrl, plant = build_controller(config), build_plant(config)
    out = jax.jit(lambda key: simulate(ctrl, plant, jnp.array(HANGING), 200, key))(
        jax.random.key(0)
    )
    states = np.asarray(out.states)
    err = np.asarray(goal_error(states))
    assert np.all(np.isfinite(states))
    assert np.all(np.abs(np.asarray(out.controls)) <= config.u_max + 1e-9)
    first = int(np.flatnonzero(err < 0.2)[0])
    assert np.all(err[first:] < 0.2), "reached the goal but did not hold it"
    assert abs(states[-1, 0]) < 0.05
    assert err[-1] < 0.01


@pytest.mark.parametrize("samples", [300, 256])
def test_chunked_rollouts_equal_the_whole_batch(pendulum_problem, samples):
    """Rolling out in blocks (the last one padded) changes only the speed; the control sums
    are sum_t w_t . (v_t - u_t) of the projected samples v = clip(u + eps)."""
    x0 = jnp.array([0.0, 0.0, 2.0, 0.5, 2.5, -0.5])
    eps = paper_noise(jax.random.key(3), pendulum_problem, samples=samples)
    us = jnp.linspace(-20.0, 20.0, 10)[:, None]
    weights = jnp.linspace(1.0, 2.0, 10)[:, None]
    s = mppi.MPPISettings()
    costs, sums, applied = mppi.rollout_costs(pendulum_problem, x0, us, eps.swapaxes(0, 1), weights)
    assert applied is None  # without hand-over the applied controls are the samples
    vs = pendulum_problem.clip(us[None] + eps)
    np.testing.assert_allclose(sums, jnp.einsum("hm,khm->k", weights, vs - us[None]), rtol=1e-12)
    # equal up to rounding: XLA contracts multiply-adds differently for another block
    # size, and these rollouts (sigma = 80 N) are chaotic, costs up to 1e21
    chunked = mppi.rollouts(pendulum_problem, replace(s, rollout_chunk=128), x0, vs)
    for a, b in zip(chunked, (costs, vs), strict=True):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-9)
    blocks = mppi_noise.to_blocks(eps, 128)
    b_costs, b_sums, _ = mppi.block_rollouts(pendulum_problem, x0, us, blocks, weights)
    np.testing.assert_allclose(b_costs.reshape(-1)[:samples], costs, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(b_sums.reshape(-1)[:samples], sums, rtol=1e-12, atol=1e-9)


def test_block_layout_round_trip():
    """Sample k is block k // C, column k % C; the padding of the last block is zeros."""
    a = jnp.arange(7 * 3 * 2.0).reshape(7, 3, 2)
    blocks = mppi_noise.to_blocks(a, 3)
    assert blocks.shape == (3, 3, 3, 2)
    np.testing.assert_array_equal(blocks[1, :, 2], a[5])
    np.testing.assert_array_equal(blocks[2, :, 1:], 0.0)
    np.testing.assert_array_equal(mppi_noise.to_samples(blocks, 7), a)
    assert mppi_noise.block_shape(mppi.MPPISettings(samples=7, rollout_chunk=3)) == (3, 3)
    assert mppi_noise.block_shape(mppi.MPPISettings(samples=7, rollout_chunk=256)) == (1, 7)


def test_automatic_block_size_follows_the_backend(monkeypatch):
    """``rollout_chunk`` 0 (the default): blocks of ``CPU_BLOCK`` samples on a CPU, one
    block of all K samples on another backend."""
    s = mppi.MPPISettings(samples=1000)
    assert s.rollout_chunk == 0
    assert mppi_noise.block_shape(s) == (4, mppi_noise.CPU_BLOCK)
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert mppi_noise.block_shape(s) == (1, 1000)
    assert mppi_noise.block_shape(replace(s, rollout_chunk=300)) == (4, 300)


def test_block_size_changes_only_the_speed(pendulum_problem):
    """The noise of sample k at time t is counter (t K + k) m + j whatever the blocks, so
    the same key gives the same solve for every ``rollout_chunk``."""
    x0 = jnp.array([0.0, 0.0, 2.5, 0.0, 2.8, 0.0])
    s = mppi.MPPISettings(samples=300, temperature=10.0, noise_smoothing=0.5)
    one = mppi_noise.sample_noise(jax.random.key(2), s, (300, 10, 1), 1.0)
    for chunk in (128, 77):
        np.testing.assert_array_equal(
            mppi_noise.sample_noise(
                jax.random.key(2), replace(s, rollout_chunk=chunk), (300, 10, 1), 1.0
            ),
            one,
        )
    results = [
        solve(
            pendulum_problem, x0, jnp.zeros((10, 1)), jax.random.key(2), replace(s, rollout_chunk=c)
        )
        for c in (128, 512)
    ]
    np.testing.assert_allclose(results[0].us, results[1].us, rtol=1e-10, atol=1e-10)


def test_padded_blocks_get_no_weight(pendulum_problem):
    """K = 300 in blocks of 128: the 84 padding samples neither weigh nor count."""
    x0 = jnp.array([0.0, 0.0, 0.5, 0.0, -0.3, 0.0])
    s = mppi.MPPISettings(samples=300, rollout_chunk=128, temperature=1e3)
    eps = mppi_noise.sample_noise(jax.random.key(1), s, (300, 10, 1), 80.0)
    upd = update(pendulum_problem, x0, jnp.zeros((10, 1)), eps, jnp.array([80.0]), s)
    whole = update(
        pendulum_problem,
        x0,
        jnp.zeros((10, 1)),
        eps,
        jnp.array([80.0]),
        replace(s, rollout_chunk=512),
    )
    assert upd.weights.shape == (300,)
    np.testing.assert_allclose(upd.weights, whole.weights, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(upd.us, whole.us, rtol=1e-9, atol=1e-12)
    blocked = mppi.block_update(
        pendulum_problem,
        x0,
        jnp.zeros((10, 1)),
        mppi_noise.to_blocks(eps, 128),
        jnp.array([80.0]),
        s,
        300,
    )
    assert blocked.weights.shape == (3, 128)
    np.testing.assert_array_equal(blocked.weights[2, 300 - 256 :], 0.0)
    assert np.isinf(np.asarray(blocked.costs[2, 300 - 256 :])).all()


def test_noise_filter_branches_on_a_constant_or_traced_beta():
    """A constant beta = 0 leaves no branch in the program, a constant nonzero beta keeps
    the branch (which stores the white noise once for the filter's scan, instead of the
    scan drawing it again at every step), and a traced beta gives the same numbers."""
    key, sigma = jax.random.key(3), jnp.ones(1)
    for beta in (0.0, 0.8):
        s = mppi.MPPISettings(samples=64, noise_smoothing=beta)
        draw = jax.jit(lambda k, s=s: mppi_noise.block_noise(k, s, 12, sigma))
        hlo = draw.lower(key).compile().as_text()
        assert ("conditional(" in hlo) == (beta != 0.0)
        traced = jax.jit(
            lambda k, b, s=s: mppi_noise.block_noise(k, replace(s, noise_smoothing=b), 12, sigma)
        )
        np.testing.assert_allclose(draw(key), traced(key, beta), rtol=1e-15, atol=1e-15)
    # in a compiled controller's step too, also in float32, whose settings solve casts
    config = apply_overrides(get_preset("paper"), {"controller": "mppi", "mppi.samples": 64})
    controller = build_controller(config)
    x0 = jnp.asarray(HANGING)
    for dtype in ("float64", "float32"):
        for beta in (0.0, 0.8):
            s = replace(controller.settings, dtype=dtype, noise_smoothing=beta)
            c = type(controller)(controller.problem, s)
            state = c.init(x0, key)
            hlo = jax.jit(lambda x, st, c=c: c.step(x, st)).lower(x0, state).compile().as_text()
            assert ("conditional(" in hlo) == (beta != 0.0), (dtype, beta)  # no hand-over


def test_noise_is_standard_normal_scaled_and_filtered():
    key = jax.random.key(7)
    s = mppi.MPPISettings()
    flat = mppi_noise.sample_noise(key, s, (100, 10, 1), 2.0)
    words = threefry.key_words(key)
    blocks = 2.0 * threefry.standard_normal(words, (1, 10, 100, 1), "float64")  # time-major
    np.testing.assert_array_equal(flat, mppi_noise.to_samples(blocks, 100))
    noise = np.asarray(mppi_noise.sample_noise(key, s, (1000, 50, 2), jnp.float32(1.0)))
    assert noise.shape == (1000, 50, 2) and noise.dtype == np.float32
    n = noise.size  # 1e5: thresholds at 5 standard errors
    assert abs(noise.mean()) < 5 / np.sqrt(n) and abs(noise.std() - 1.0) < 5 / np.sqrt(2 * n)
    corr = np.corrcoef(noise[:500].ravel(), noise[500:].ravel())[0, 1]  # samples differ
    assert abs(corr) < 5 / np.sqrt(n / 2)
    smooth = mppi.MPPISettings(noise_smoothing=0.9)
    eps = np.asarray(mppi_noise.sample_noise(key, smooth, (4000, 50, 1), 1.0))
    # AR(1) with rho = 0.9: the lag-1 estimate's standard error is ~0.01 here
    lag1 = np.mean(eps[:, 1:, 0] * eps[:, :-1, 0])
    assert lag1 == pytest.approx(0.9, abs=0.03) and eps.std() == pytest.approx(1.0, abs=0.03)


def test_blocks_drawn_and_weighed_in_parts_are_the_whole_update(pendulum_problem):
    """``sample_blocks`` of block ranges (the first one traced, as on the threads of
    ``swingup.control.threaded``) draws the same numbers as the whole draw, with
    ``keep_nominal`` only in block 0, and ``weigh`` of the parts is ``block_update``."""
    s = mppi.MPPISettings(samples=600, rollout_chunk=128, keep_nominal=True, sigma=8.0)
    x0, us, key = jnp.asarray(HANGING), jnp.full((10, 1), 5.0), jax.random.key(4)
    sigma = jnp.array([8.0])
    whole = jax.jit(lambda: mppi.sample_blocks(pendulum_problem, s, x0, us, key, sigma))()
    assert whole.eps.shape == (5, 10, 128, 1)
    part = jax.jit(
        lambda first: mppi.sample_blocks(pendulum_problem, s, x0, us, key, sigma, first, 3)
    )
    parts = [part(np.uint32(0)), part(np.uint32(3))]  # the second one: a padding block
    drawn = jnp.concatenate([p.eps for p in parts])
    np.testing.assert_allclose(drawn[:5], whole.eps, rtol=1e-14, atol=1e-13)
    np.testing.assert_array_equal(whole.eps[0, :, 0], 0.0)
    assert np.all(np.asarray(parts[1].eps[0, :, 0]) != 0.0)
    np.testing.assert_array_equal(
        jnp.concatenate([p.state_costs for p in parts])[:5], whole.state_costs
    )
    reference = mppi.block_update(pendulum_problem, x0, us, whole.eps, sigma, s, 600)
    split = mppi.weigh(pendulum_problem, us, s, 600, parts)
    np.testing.assert_allclose(split.us, reference.us, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(split.weights[:5], reference.weights, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(split.weights[5:], 0.0)


def _equations(jaxpr):
    """Every equation of ``jaxpr`` and of the jaxprs inside its loops and branches."""
    for eqn in jaxpr.eqns:
        yield eqn
        for param in eqn.params.values():
            for sub in param if isinstance(param, tuple | list) else (param,):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    yield from _equations(inner)


def test_a_float32_solve_computes_nothing_per_sample_in_float64():
    """The `default` preset's MPPI (hand-over LQR, energy shaping, value terminal) in
    float32: no per-sample array is float64 (a float64 target widened every sample's error,
    value and region test once)."""
    config = apply_overrides(get_preset("default"), {"controller": "mppi", "mppi.dtype": "float32"})
    c = build_controller(config)  # the config key reaches the settings
    assert c.settings.dtype == "float32"
    x0 = jnp.asarray(HANGING)
    jaxpr = jax.make_jaxpr(c.step)(x0, c.init(x0, jax.random.key(0))).jaxpr
    samples = c.settings.samples
    wide = [
        str(eqn.primitive)
        for eqn in _equations(jaxpr)
        for out in eqn.outvars
        if out.aval.dtype == jnp.float64 and samples in getattr(out.aval, "shape", ())
    ]
    assert not wide, wide
