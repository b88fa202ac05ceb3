"""The hand-written Numba iLQR of the comparison (``benchmarks.handwritten``): its model
step, analytic Jacobians and cost equal swingup's, and in MPC it returns swingup's iLQR
controls and iteration counts from the same states and initial plan."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("numba", reason="needs Numba (the [test] or [bench] extra)")

from benchmarks import compare as bc  # noqa: E402
from benchmarks import handwritten as hw  # noqa: E402
from swingup.control import DDPController  # noqa: E402
from swingup.solvers.ddp import DDPSettings  # noqa: E402


@pytest.mark.parametrize("horizon", [10, 50])  # dt 0.05 and 0.01
def test_step_and_jacobians_match_jax(horizon):
    problem = bc.shared_problem(horizon)
    step = hw.kernels().step
    c = hw.model_coefficients()

    def step_z(z):
        return problem.dynamics.step(z[:6], z[6:])

    jacobian = jax.jit(jax.jacfwd(step_z))
    rng = np.random.default_rng(horizon)
    for _ in range(25):
        z = np.concatenate([rng.uniform(-3.0, 3.0, 6), rng.uniform(-40.0, 40.0, 1)])
        out, jac, fx, fu = np.zeros(6), np.zeros((3, 7)), np.zeros((6, 6)), np.zeros(6)
        step(z[:6], z[6], c, bc.dt_for(horizon), out, jac, fx, fu)
        J = np.asarray(jacobian(jnp.asarray(z)))
        np.testing.assert_allclose(out, np.asarray(step_z(jnp.asarray(z))), rtol=0, atol=1e-13)
        np.testing.assert_allclose(fx, J[:, :6], rtol=0, atol=1e-12)
        np.testing.assert_allclose(fu, J[:, 6], rtol=0, atol=1e-12)


def test_state_weight_matrix_is_the_shared_cost():
    cost = bc.shared_problem(10).cost
    P = hw.state_weight_matrix()
    x, u = np.random.default_rng(0).uniform(-2.0, 2.0, 6), 3.0
    ours = x @ P @ x + bc.PAPER_R * u**2
    assert ours == pytest.approx(float(cost.stage(jnp.asarray(x), jnp.asarray([u]))), rel=1e-13)
    assert bc.TERMINAL_SCALE * x @ P @ x == pytest.approx(float(cost.terminal(jnp.asarray(x))))


HANGING = (0.0, 0.0, np.pi, 0.0, np.pi, 0.0)


@pytest.mark.parametrize("horizon, x0", [(10, bc.X0), (50, bc.X0), (10, HANGING)])
def test_mpc_returns_swingups_ilqr_controls(horizon, x0):
    """Same algorithm, same states, same initial plan: the same controls, iterations and
    costs as swingup's iLQR in its closed loop, step after step (from hanging the cold
    solve takes 25 iterations, with a backtracked step and a rejected one that raises the
    regularisation carried to the next step)."""
    from swingup.sim import simulate_timed

    controller = DDPController(bc.shared_problem(horizon), DDPSettings(50, False))
    key = jax.random.key(0)
    run = simulate_timed(controller, bc._plant(horizon), jnp.asarray(x0), 25, key)
    plan = controller.init(jnp.asarray(x0), key)
    states = np.asarray(run.states[:-1])
    theirs = hw.handwritten_mpc(states, horizon, np.asarray(plan.us)[:, 0], np.asarray(plan.xs))
    assert theirs["compile_s"] > 0 and np.all(theirs["times"] > 0)
    np.testing.assert_allclose(theirs["controls"], np.asarray(run.controls), rtol=0, atol=1e-8)
    np.testing.assert_array_equal(theirs["iterations"], np.asarray(run.info.iterations))
    np.testing.assert_allclose(theirs["cost"], np.asarray(run.info.cost), rtol=1e-10)
    if x0 == HANGING:
        assert np.max(np.asarray(run.info.iterations)) >= 20


def test_mppi_update_matches_swingups_for_the_same_noise():
    """Given the same perturbations, the Numba MPPI step makes swingup's update
    (``mppi.update``, float64) and returns its first control, the plan shifted.  (A
    temperature far above the paper's 0.1 spreads the weight over many samples.)"""
    from swingup.app import build_problem, get_preset
    from swingup.app.config import apply_overrides
    from swingup.solvers import mppi

    K, H = 200, 50
    problem = build_problem(apply_overrides(get_preset("paper"), {"dt": bc.dt_for(H)}), H)
    lam = 1e6
    settings = mppi.MPPISettings(samples=K, sigma=bc.MPPI_SIGMA, temperature=lam)
    rng = np.random.default_rng(0)
    x0, us = np.asarray(bc.X0), rng.uniform(-5.0, 5.0, H)
    eps = rng.normal(0.0, bc.MPPI_SIGMA, (K, H))
    eps[3, 10] = 1e200  # a sample that runs away gets no weight on either side
    sigma = jnp.asarray([bc.MPPI_SIGMA])
    ours = mppi.update(
        problem,
        jnp.asarray(x0),
        jnp.asarray(us)[:, None],
        jnp.asarray(eps)[..., None],
        sigma,
        settings,
    )
    assert float(ours.weights[3]) == 0.0 and float(ours.effective_samples) > 5.0
    plan, weights = us.copy(), np.zeros(K)
    u = hw.kernels().mppi_step(
        x0,
        plan,
        eps,
        weights,
        np.zeros((K, 2, 6)),
        False,
        hw.model_coefficients(),
        bc.dt_for(H),
        np.asarray(bc.PAPER_Q),
        bc.PAPER_R,
        bc.TERMINAL_SCALE,
        lam,
        bc.MPPI_SIGMA,
    )
    new = np.asarray(ours.us)[:, 0]
    assert u == pytest.approx(new[0], rel=1e-10)
    np.testing.assert_allclose(plan[:-1], new[1:], rtol=1e-10)
    np.testing.assert_allclose(weights / weights.sum(), np.asarray(ours.weights), atol=1e-12)


def test_mppi_step_draws_its_noise_at_sigma_and_updates_with_it():
    """The path every timed run takes (``draw``): the noise written to ``eps`` has the
    standard deviation sigma, and the same step given that noise makes the same update."""
    K, H = 2000, 50
    args = (hw.model_coefficients(), bc.dt_for(H), np.asarray(bc.PAPER_Q), bc.PAPER_R)
    args += (bc.TERMINAL_SCALE, 1e6, bc.MPPI_SIGMA)
    x0, step = np.asarray(bc.X0), hw.kernels().mppi_step
    eps, plan = np.zeros((K, H)), np.zeros(H)
    drawn = step(x0, plan, eps, np.zeros(K), np.zeros((K, 2, 6)), True, *args)
    assert np.std(eps) == pytest.approx(bc.MPPI_SIGMA, rel=0.02) and abs(np.mean(eps)) < 1.0
    again = step(x0, np.zeros(H), eps, np.zeros(K), np.zeros((K, 2, 6)), False, *args)
    assert again == drawn


@pytest.mark.parametrize("parallel", [False, True])
def test_mppi_mpc_runs_on_swingups_states(parallel):
    states = np.tile(np.asarray(bc.X0), (4, 1))
    run = hw.handwritten_mppi_mpc(64, 10, states, parallel)
    assert run["finite"] and np.all(run["times"] > 0) and run["controls"].shape == (4,)
    assert run["threads"] >= 1
