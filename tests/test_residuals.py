"""Residual cost terms: by hand, against TrackingCost and EnergyShaped, derivatives, the LQR
at the target, an acrobot swing-up, and the errors for a wrong term."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HANGING, PAPER_Q, PAPER_R, random_states

import swingup
from swingup import (
    ResidualCost,
    ResidualTerm,
    control_residual,
    energy_residual,
    link_cosine_residual,
    state_residual,
    tip_height_residual,
    wall_residual,
)
from swingup.costs import EnergyShaped, TrackingCost, ValueTerminal, error_of, target_of
from swingup.errors import ConfigError
from swingup.solvers.lqr_terminal import configured_lqr, lqr_at_target
from swingup.systems import SYSTEMS, Acrobot, CartDoublePendulum, Discretization

Q = jnp.array(PAPER_Q)
HANGING_ACROBOT = jnp.array([math.pi, 0.0, 0.0, 0.0])


def _paper_costs(model):
    """TrackingCost(Q, R) and the ResidualCost of the same weights."""
    tracking = TrackingCost(Q=Q, R=PAPER_R, terminal_scale=10.0)
    residual = ResidualCost.for_system(
        model,
        [state_residual(model, Q), control_residual(PAPER_R)],
        [state_residual(model, 10.0 * Q)],
    )
    return tracking, residual


def _random_controls(rng, count):
    return rng.uniform(-20.0, 20.0, (count, 1))


def test_state_and_control_residuals_are_the_tracking_cost(rng):
    model = CartDoublePendulum()
    tracking, residual = _paper_costs(model)
    xs = jnp.asarray(random_states(rng, 200))
    xs = xs.at[:10, 2].add(6 * np.pi)  # angles beyond a turn wrap as the tracking cost's do
    us = jnp.asarray(_random_controls(rng, 200))
    np.testing.assert_allclose(
        jax.vmap(residual.stage)(xs, us), jax.vmap(tracking.stage)(xs, us), rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(
        jax.vmap(residual.terminal)(xs), jax.vmap(tracking.terminal)(xs), rtol=1e-12, atol=1e-12
    )
    terms, expected = residual.terms(xs[0], us[0]), tracking.terms(xs[0], us[0])
    assert list(terms) == ["state", "control"]
    for name in terms:
        assert float(terms[name]) == pytest.approx(float(expected[name]), rel=1e-12)
    assert list(residual.terms(xs[0], None)) == ["state"]
    assert residual.angle_indices == (2, 4)
    np.testing.assert_array_equal(target_of(residual, 6), np.zeros(6))
    np.testing.assert_array_equal(error_of(residual, xs[0]), error_of(tracking, xs[0]))


def test_link_cosine_and_wall_residuals_are_the_tracking_shaping_terms(rng):
    """For the cart systems' absolute angles: ``angle_cos`` is the link-cosine residual of
    each rod, ``cart_wall`` the wall residual on the cart."""
    model = CartDoublePendulum()
    tracking = TrackingCost(
        Q=Q, R=PAPER_R, angle_cos=jnp.array([2.0, 3.0]), cart_wall=7.0, cart_limit=0.4
    )
    residual = ResidualCost.for_system(
        model,
        [
            state_residual(model, Q),
            link_cosine_residual(model, 0, 2.0),
            link_cosine_residual(model, 1, 3.0),
            wall_residual(model, 0, 0.4, 7.0, name="cart_wall"),
            control_residual(PAPER_R),
        ],
    )
    xs = jnp.asarray(random_states(rng, 100))
    us = jnp.asarray(_random_controls(rng, 100))
    np.testing.assert_allclose(
        jax.vmap(residual.stage)(xs, us), jax.vmap(tracking.stage)(xs, us), rtol=1e-12
    )
    terms = jax.vmap(residual.terms)(xs, us)
    expected = jax.vmap(tracking.terms)(xs, us)
    np.testing.assert_allclose(terms["cart_wall"], expected["cart_wall"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(
        terms["link0_cosine"] + terms["link1_cosine"], expected["angle_cos"], rtol=1e-12
    )
    assert float(jnp.max(terms["cart_wall"])) > 0  # the random carts reach beyond the wall


def test_energy_residual_is_energy_shaping(rng):
    model = CartDoublePendulum()
    tracking, residual = _paper_costs(model)
    shaped = EnergyShaped(tracking, model, weight=0.5)
    terms = (*residual.stage_terms, energy_residual(model, 0.5))
    with_energy = dataclasses.replace(residual, stage_terms=terms)
    xs = jnp.asarray(random_states(rng, 100))
    us = jnp.asarray(_random_controls(rng, 100))
    np.testing.assert_allclose(
        jax.vmap(with_energy.stage)(xs, us), jax.vmap(shaped.stage)(xs, us), rtol=1e-12
    )
    wrapped = EnergyShaped(residual, model, weight=0.5)  # and a ResidualCost can be wrapped
    np.testing.assert_allclose(
        jax.vmap(wrapped.stage)(xs, us), jax.vmap(shaped.stage)(xs, us), rtol=1e-12
    )


def test_residuals_by_hand():
    """The acrobot with link 1 horizontal and link 2 upright: elbow (1, 0), tip (1, 1)."""
    acrobot = Acrobot()
    x = jnp.array([math.pi / 2, 0.0, -math.pi / 2, 0.0])
    np.testing.assert_allclose(acrobot.points(x)[-1], [1.0, 1.0], atol=1e-15)
    tip = tip_height_residual(acrobot, 3.0)
    np.testing.assert_allclose(tip.evaluate(x), [1.0], atol=1e-15)  # top: height 2
    assert float(tip.cost(x)) == pytest.approx(3.0, rel=1e-14)
    assert float(link_cosine_residual(acrobot, 1, 5.0).cost(x)) == pytest.approx(0.0, abs=1e-30)
    link0 = link_cosine_residual(acrobot, 0, 5.0)  # horizontal: 5 (1 - cos(pi / 2))
    assert float(link0.cost(x)) == pytest.approx(5.0, rel=1e-14)
    hanging = jnp.array([math.pi, 0.0, 0.0, 0.0])
    assert float(link0.cost(hanging)) == pytest.approx(10.0, rel=1e-14)
    assert float(tip.cost(hanging)) == pytest.approx(3.0 * 4.0**2, rel=1e-14)
    wall = wall_residual(acrobot, 1, 2.0, 4.0, target=jnp.array([0.0, 1.0, 0.0, 0.0]))
    assert float(wall.cost(x.at[1].set(4.5))) == pytest.approx(4.0 * 1.5**2, rel=1e-14)
    assert float(wall.cost(x.at[1].set(-0.5))) == 0.0
    assert float(wall.cost(x.at[1].set(-1.5))) == pytest.approx(4.0 * 0.5**2, rel=1e-14)
    energy = energy_residual(acrobot)
    np.testing.assert_allclose(
        energy.evaluate(hanging), [acrobot.energy(hanging) - acrobot.energy(jnp.zeros(4))]
    )


def test_pseudo_huber_norm():
    """r^2 near zero (the same Hessian as the quadratic norm), 2 delta |r| - 2 delta^2 far."""
    term = ResidualTerm("r", lambda x: x, jnp.array([1.0, 2.0]), norm="pseudo_huber", delta=0.5)
    quadratic = ResidualTerm("r", lambda x: x, jnp.array([1.0, 2.0]))
    x = jnp.array([0.3, -40.0])
    expected = 2 * 0.25 * (math.sqrt(1 + 0.6**2) - 1) + 2 * 2 * 0.25 * (math.sqrt(1 + 80**2) - 1)
    assert float(term.cost(x)) == pytest.approx(expected, rel=1e-14)
    far = term.cost(jnp.array([0.0, 1e6]))
    assert float(far) == pytest.approx(2.0 * (2 * 0.5 * 1e6 - 2 * 0.25), rel=1e-9)
    np.testing.assert_allclose(
        jax.hessian(term.cost)(jnp.zeros(2)), jax.hessian(quadratic.cost)(jnp.zeros(2)), rtol=1e-15
    )


def _every_residual(system):
    n = system.state_dim
    links = system.points(jnp.zeros(n)).shape[0] - 1
    state_only = [
        state_residual(system, 1.0),
        tip_height_residual(system, 2.0),
        *(link_cosine_residual(system, j, 3.0) for j in range(links)),
        wall_residual(system, 0, 0.5, 4.0),
        energy_residual(system, 0.1, norm="pseudo_huber", delta=2.0),
    ]
    return ResidualCost.for_system(system, [*state_only, control_residual(0.1)], state_only)


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_derivatives_are_finite_at_hanging_and_upright(name):
    system = SYSTEMS[name].make()
    cost = _every_residual(system)
    problem = swingup.Problem(Discretization(system, dt=0.05), cost, horizon=5)  # checks shapes
    n, m = problem.state_dim, problem.control_dim
    u = jnp.full(m, 0.3)
    for x in (jnp.asarray(system.task.hanging), jnp.zeros(n)):
        for value in (
            jax.grad(cost.stage, argnums=(0, 1))(x, u),
            jax.hessian(cost.stage, argnums=(0, 1))(x, u),
            jax.grad(cost.terminal)(x),
            jax.hessian(cost.terminal)(x),
        ):
            assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree.leaves(value))
    assert float(cost.stage(jnp.zeros(n), jnp.zeros(m))) == 0.0
    assert float(cost.terminal(jnp.zeros(n))) == 0.0
    assert float(cost.terminal(jnp.asarray(system.task.hanging))) > 0.0


def test_lqr_at_target_matches_the_tracking_cost():
    model = CartDoublePendulum()
    dynamics = Discretization(model, dt=0.02)
    tracking, residual = _paper_costs(model)
    expected = lqr_at_target(swingup.Problem(dynamics, tracking, horizon=10))
    problem = swingup.Problem(dynamics, residual, horizon=10)
    lqr = lqr_at_target(problem)
    assert float(lqr.residual) < 1e-8
    np.testing.assert_allclose(lqr.Q, np.diag(PAPER_Q), rtol=1e-12)
    for name in ("K", "P", "R"):
        np.testing.assert_allclose(getattr(lqr, name), getattr(expected, name), rtol=1e-10)
    np.testing.assert_allclose(configured_lqr(problem).K, expected.K, rtol=1e-10)
    value = ValueTerminal(residual, lqr.P)
    x = jnp.array([0.1, 0.0, 0.2, 0.0, -0.1, 0.0])
    dx = error_of(residual, x)
    assert float(value.terminal(x)) == pytest.approx(
        float(residual.terminal(x) + dx @ lqr.P @ dx), rel=1e-12
    )


def test_a_weight_sweep_does_not_recompile():
    model = CartDoublePendulum()
    _, cost = _paper_costs(model)
    traces = []

    @jax.jit
    def stage(cost, x, u):
        traces.append(None)
        return cost.stage(x, u)

    x, u = jnp.asarray(HANGING), jnp.ones(1)
    values = []
    for scale in (1.0, 2.0, 3.0):
        terms = tuple(dataclasses.replace(t, weight=scale * t.weight) for t in cost.stage_terms)
        values.append(float(stage(dataclasses.replace(cost, stage_terms=terms), x, u)))
    assert len(traces) == 1
    np.testing.assert_allclose(values, [values[0], 2 * values[0], 3 * values[0]], rtol=1e-14)
    weights = jnp.array([1.0, 2.0, 3.0])
    batched = jax.vmap(lambda w: jax.tree.map(lambda leaf: w * leaf, cost).stage(x, u))(weights)
    np.testing.assert_allclose(batched, values, rtol=1e-14)


@pytest.mark.slow
def test_acrobot_swings_up_on_tip_height_and_link_cosine():
    """iLQR MPC on the tip's height, link 2's absolute angle (th1 + th2; the state's th2 is
    relative) and the torque swings the acrobot up from hanging within 5 N m and holds it."""
    acrobot = Acrobot()
    stage = [
        tip_height_residual(acrobot, 10.0),
        link_cosine_residual(acrobot, 1, 10.0),
        control_residual(0.01),
    ]
    terminal = [tip_height_residual(acrobot, 100.0), link_cosine_residual(acrobot, 1, 100.0)]
    cost = ResidualCost.for_system(acrobot, stage, terminal)
    model = Discretization(acrobot, dt=0.05, integrator="rk4")
    problem = swingup.Problem(model, cost, horizon=60, u_max=5.0)
    settings = swingup.DDPSettings(second_order=False, max_iterations=20)
    run = swingup.simulate(swingup.DDPController(problem, settings), model, HANGING_ACROBOT, 200)
    error = np.asarray(acrobot.task.goal_error(run.states))
    assert error[0] > 3.0
    assert np.all(error[-40:] < acrobot.task.threshold), error[-40:].max()
    assert np.max(np.abs(np.asarray(run.controls))) <= 5.0 + 1e-12


def _problem(cost):
    return swingup.Problem(Discretization(CartDoublePendulum(), dt=0.02), cost, horizon=5)


def test_a_wrong_weight_shape_names_the_term():
    model = CartDoublePendulum()
    cost = ResidualCost.for_system(model, [state_residual(model, jnp.ones(3), name="tracking")])
    with pytest.raises(ConfigError, match=r"'tracking'.*weight.*\(6,\).*\(3,\)"):
        _problem(cost)
    cost = ResidualCost.for_system(model, [control_residual(jnp.ones(2), name="effort")])
    with pytest.raises(ConfigError, match=r"'effort'.*weight.*\(1,\).*\(2,\)"):
        _problem(cost)
    tip = tip_height_residual(model, norm="pseudo_huber", delta=jnp.ones(4), name="tip")
    with pytest.raises(ConfigError, match=r"'tip'.*delta.*\(1,\)"):
        _problem(ResidualCost.for_system(model, [tip], [tip]))
    with pytest.raises(ConfigError, match=r"'flat'.*weight must be a scalar or a vector"):
        state_residual(model, jnp.ones((6, 6)), name="flat")
    with pytest.raises(ConfigError, match=r"'negative'.*finite and >= 0"):
        state_residual(model, -1.0, name="negative")
    with pytest.raises(ConfigError, match=r"'soft'.*delta must be finite and > 0"):
        control_residual(name="soft", norm="pseudo_huber", delta=0.0)


def test_a_wrong_residual_names_the_term():
    with pytest.raises(ConfigError, match=r"'height'.*must be a function"):
        ResidualTerm("height", 3.0)
    with pytest.raises(ConfigError, match=r"'height'.*unknown norm 'l1'"):
        ResidualTerm("height", lambda x: x, norm="l1")
    model = CartDoublePendulum()
    matrix = ResidualTerm("matrix", lambda x: jnp.outer(x, x))
    with pytest.raises(ConfigError, match=r"'matrix'.*\(\) or \(k,\), got \(6, 6\)"):
        _problem(ResidualCost([matrix]))
    product = ResidualTerm("product", lambda x: x @ jnp.ones(3))
    with pytest.raises(ConfigError, match=r"'product'.*fails on a state of 6"):
        _problem(ResidualCost([product]))
    with pytest.raises(ConfigError, match=r"'control' uses the control"):
        ResidualCost([], [control_residual()])
    with pytest.raises(ConfigError, match=r"repeat the names \['state'\]"):
        ResidualCost([state_residual(model), state_residual(model)])
    with pytest.raises(ConfigError, match="must be ResidualTerms, got function"):
        ResidualCost([lambda x: x])
    with pytest.raises(ConfigError, match="angle_indices"):
        _problem(ResidualCost([], angle_indices=(7,)))
    with pytest.raises(ConfigError, match="link 2 is not one of the 2 links"):
        link_cosine_residual(model, 2)
    with pytest.raises(ConfigError, match="index 6 does not index"):
        wall_residual(model, 6, 1.0)
