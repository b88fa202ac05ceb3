"""Angle wrapping and the tracking cost, by hand and as properties."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import PAPER_Q, PAPER_R
from hypothesis import example, given
from hypothesis import strategies as st

from swingup.angles import state_error, wrap_angle
from swingup.costs import TrackingCost

angles = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)


@given(angles)
@example(0.0)
@example(math.pi)
@example(-math.pi)
@example(3 * math.pi)
@example(np.nextafter(math.pi, 0.0))
@example(np.nextafter(math.pi, 4.0))
def test_wrap_angle_range_and_equivalence(a):
    w = float(wrap_angle(jnp.asarray(a)))
    assert -math.pi <= w < math.pi
    turns = (a - w) / (2 * math.pi)
    assert abs(turns - round(turns)) <= 1e-12 * max(1.0, abs(a))


def test_wrap_angle_just_below_minus_pi_stays_in_range():
    """The float just below -pi: a + pi is -4.4e-16 and ``(a + pi) % 2pi`` rounds up to
    exactly 2pi, so ``(a + pi) % 2pi - pi`` returns +pi, outside the documented [-pi, pi)."""
    a = np.nextafter(-math.pi, -4.0)
    w = float(wrap_angle(jnp.asarray(a)))
    assert -math.pi <= w < math.pi


@given(st.floats(min_value=-3.0, max_value=3.0))
def test_wrap_angle_is_identity_inside_the_range(a):
    assert float(wrap_angle(jnp.asarray(a))) == pytest.approx(a, abs=1e-15)


def test_wrap_angle_vectorised():
    a = jnp.array([0.0, 2 * np.pi, -2 * np.pi + 0.1, 7.0, -7.0])
    np.testing.assert_allclose(
        wrap_angle(a), [0.0, 0.0, 0.1, 7.0 - 2 * np.pi, -7.0 + 2 * np.pi], atol=1e-14
    )


def test_wrap_angle_derivatives_are_those_of_the_identity():
    """AD through the floor and the selects gives 1, then 0: what `state_error`'s rule uses."""
    a = jnp.array([-7.0, -np.pi, -0.3, 0.0, 2.0, np.pi, 9.5, 40.0])
    np.testing.assert_array_equal(jax.vmap(jax.grad(wrap_angle))(a), np.ones(a.shape))
    np.testing.assert_array_equal(jax.vmap(jax.hessian(wrap_angle))(a), np.zeros(a.shape))
    a = a[jnp.abs(jnp.abs(a) - np.pi) > 0.1]  # off the wrap's jumps

    def cost(wrap):
        return lambda a: jnp.sum(jnp.cos(a) * wrap(a) ** 2)

    rounded = lambda a: a - 2 * np.pi * jnp.round(a / (2 * np.pi))  # noqa: E731
    np.testing.assert_allclose(
        jax.grad(cost(wrap_angle))(a), jax.grad(cost(rounded))(a), rtol=1e-13, atol=1e-13
    )


def test_state_error_derivatives_are_the_plain_difference():
    """Its custom rule: d e = dx - dtarget, whichever argument moves, in the error's dtype,
    and the cost's gradient through it agrees with central differences."""
    x = jnp.array([0.3, -1.0, 3.5, 0.2, -4.0, 1.0])
    target = jnp.array([0.1, 0.0, 0.2, 0.0, -0.1, 0.0])
    np.testing.assert_array_equal(jax.jacfwd(state_error)(x, target, (2, 4)), np.eye(6))
    np.testing.assert_array_equal(jax.jacrev(state_error, 1)(x, target, (2, 4)), -np.eye(6))
    both = jax.jacfwd(lambda s: state_error(s * x, s * target, (2, 4)))(1.0)
    np.testing.assert_allclose(both, x - target, rtol=1e-15)
    narrow = jax.jacfwd(state_error)(x.astype(jnp.float32), target, (2, 4))
    assert narrow.dtype == state_error(x.astype(jnp.float32), target, (2, 4)).dtype
    cost = TrackingCost(Q=jnp.arange(1.0, 7.0), R=0.1, angle_cos=jnp.array([1.0, 2.0]))
    f = lambda x: cost.stage(x, jnp.array([2.0]))  # noqa: E731
    eps = 1e-6
    central = [(f(x + eps * d) - f(x - eps * d)) / (2 * eps) for d in np.eye(6)]
    np.testing.assert_allclose(jax.grad(f)(x), central, rtol=1e-7, atol=1e-7)


def test_state_error_wraps_only_the_angles():
    x = jnp.array([7.0, 7.0, 7.0, 7.0, -7.0, 7.0])
    e = state_error(x, jnp.zeros(6), (2, 4))
    np.testing.assert_allclose(
        e, [7.0, 7.0, 7.0 - 2 * np.pi, 7.0, -7.0 + 2 * np.pi, 7.0], atol=1e-14
    )
    np.testing.assert_array_equal(state_error(x, jnp.zeros(6), ()), x)


@pytest.fixture
def small_cost():
    return TrackingCost(
        Q=jnp.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        R=jnp.array([0.5]),
        terminal_scale=10.0,
        target=jnp.array([0.5, 0.0, 0.0, 0.0, 0.1, 0.0]),
        angle_cos=jnp.array([2.0, 3.0]),
        cart_wall=7.0,
        cart_limit=1.0,
    )


X_SMALL = jnp.array([2.0, 1.0, 0.5, -1.0, 0.3, 2.0])
U_SMALL = jnp.array([2.0])


def _hand_terms():
    # e = x - target = [1.5, 1, 0.5, -1, 0.2, 2] (angles already inside [-pi, pi))
    state = 1 * 1.5**2 + 2 * 1.0**2 + 3 * 0.5**2 + 4 * 1.0**2 + 5 * 0.2**2 + 6 * 2.0**2
    angle_cos = 2.0 * (1 - math.cos(0.5)) + 3.0 * (1 - math.cos(0.2))
    cart_wall = 7.0 * (1.5 - 1.0) ** 2
    control = 0.5 * 2.0**2
    return state, angle_cos, cart_wall, control


def test_stage_and_terminal_by_hand(small_cost):
    state, angle_cos, cart_wall, control = _hand_terms()
    terms = small_cost.terms(X_SMALL, U_SMALL)
    assert float(terms["state"]) == pytest.approx(state, rel=1e-14)
    assert float(terms["angle_cos"]) == pytest.approx(angle_cos, rel=1e-14)
    assert float(terms["cart_wall"]) == pytest.approx(cart_wall, rel=1e-14)
    assert float(terms["control"]) == pytest.approx(control, rel=1e-14)
    total = state + angle_cos + cart_wall + control
    assert float(small_cost.stage(X_SMALL, U_SMALL)) == pytest.approx(total, rel=1e-14)
    terminal = 10.0 * (state + angle_cos + cart_wall)
    assert float(small_cost.terminal(X_SMALL)) == pytest.approx(terminal, rel=1e-14)


def test_paper_cost_by_hand():
    cost = TrackingCost(Q=jnp.array(PAPER_Q), R=PAPER_R, terminal_scale=10.0)
    x = jnp.array([0.1, 0.2, np.pi, 0.3, -np.pi / 2, 0.4])
    u = jnp.array([5.0])
    e = np.array([0.1, 0.2, -np.pi, 0.3, -np.pi / 2, 0.4])  # pi wraps to -pi
    expected_state = float(np.sum(np.array(PAPER_Q) * e**2))
    assert float(cost.stage(x, u)) == pytest.approx(expected_state + 0.3 * 25.0, rel=1e-13)
    assert float(cost.terminal(x)) == pytest.approx(10.0 * expected_state, rel=1e-13)
    # a scalar control is accepted as well
    assert float(cost.stage(x, 5.0)) == pytest.approx(float(cost.stage(x, u)), rel=1e-15)


def test_cart_wall_is_zero_inside_the_limit(small_cost):
    x = X_SMALL.at[0].set(0.5 + 0.9)  # |p - p*| = 0.9 < cart_limit
    assert float(small_cost.terms(x, U_SMALL)["cart_wall"]) == 0.0
    x = X_SMALL.at[0].set(0.5 - 1.25)  # symmetric: 0.25 beyond the limit on the left
    assert float(small_cost.terms(x, U_SMALL)["cart_wall"]) == pytest.approx(7.0 * 0.25**2)


def test_term_names(small_cost):
    assert set(small_cost.terms(X_SMALL, U_SMALL)) == {"state", "control", "angle_cos", "cart_wall"}
    assert set(small_cost.terms(X_SMALL, None)) == {"state", "angle_cos", "cart_wall"}


@given(
    st.sampled_from([2, 4]),
    st.integers(min_value=-3, max_value=3),
    st.floats(min_value=-4.0, max_value=4.0),
)
def test_cost_invariant_to_full_turns_of_an_angle(small_cost_hyp, index, turns, angle):
    cost = small_cost_hyp
    x = X_SMALL.at[index].set(angle)
    shifted = x.at[index].add(2 * np.pi * turns)
    assert float(cost.stage(shifted, U_SMALL)) == pytest.approx(
        float(cost.stage(x, U_SMALL)), rel=1e-11, abs=1e-11
    )
    assert float(cost.terminal(shifted)) == pytest.approx(
        float(cost.terminal(x)), rel=1e-11, abs=1e-11
    )


@pytest.fixture(scope="module")
def small_cost_hyp():
    """Module-scoped copy for hypothesis (function-scoped fixtures are not reset per example)."""
    return TrackingCost(
        Q=jnp.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        R=jnp.array([0.5]),
        target=jnp.array([0.5, 0.0, 0.0, 0.0, 0.1, 0.0]),
        angle_cos=jnp.array([2.0, 3.0]),
        cart_wall=7.0,
    )


def test_defaults_target_zero_and_no_shaping():
    """Defaults: target 0 (upright, cart at the origin), no angle feature, no wall."""
    cost = TrackingCost(Q=jnp.ones(6), R=1.0)
    assert float(cost.stage(jnp.zeros(6), jnp.zeros(1))) == 0.0
    x = jnp.array([3.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    terms = cost.terms(x, jnp.array([2.0]))
    assert float(terms["angle_cos"]) == 0.0 and float(terms["cart_wall"]) == 0.0
    assert float(terms["state"]) == pytest.approx(9.0 + 0.25)
    assert float(terms["control"]) == pytest.approx(4.0)
    assert float(cost.terminal(x)) == pytest.approx(10.0 * (9.0 + 0.25))  # terminal_scale 10


def test_no_angle_indices_gives_plain_quadratic():
    cost = TrackingCost(Q=jnp.array([1.0, 2.0]), R=jnp.array([3.0]), angle_indices=())
    x = jnp.array([10.0, -7.0])  # would be wrapped if they were angles
    assert float(cost.stage(x, jnp.array([2.0]))) == pytest.approx(100 + 98 + 12)


def test_weights_are_traced_data():
    traces = []

    @jax.jit
    def f(cost, x, u):
        traces.append(1)
        return cost.stage(x, u)

    a = f(TrackingCost(Q=jnp.ones(6), R=1.0), X_SMALL, U_SMALL)
    b = f(TrackingCost(Q=2 * jnp.ones(6), R=0.5, cart_wall=3.0), X_SMALL, U_SMALL)
    assert len(traces) == 1
    assert float(a) != float(b)
