"""The paper's metrics on hand-made episodes whose answers are known: goal error, steps to
goal, staying there, effort, runaways."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swingup import ConfigError
from swingup.metrics import (
    at_goal,
    episode_metrics,
    episode_outcome,
    goal_error,
    ran_away,
    steps_to_goal,
)


def episode(th1_errors, cart=0.0) -> np.ndarray:
    """States (N+1, 6) whose goal errors are ``th1_errors`` (only th1 is off upright)."""
    states = np.zeros((len(th1_errors), 6))
    states[:, 2] = th1_errors
    states[:, 0] = cart
    return states


def test_goal_error_weighs_angles_and_rates_wraps_and_ignores_the_cart():
    x = np.array([3.0, -2.0, 2 * math.pi - 0.3, 1.0, -0.4, 2.0])
    expected = math.sqrt(0.3**2 + 0.1**2 + 0.4**2 + 0.2**2)  # W = diag(0, 0, 1, .1, 1, .1)
    assert float(goal_error(x)) == pytest.approx(expected, rel=1e-12)
    target = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    assert float(goal_error(np.zeros(6), target)) == pytest.approx(0.1, rel=1e-12)
    np.testing.assert_allclose(goal_error(np.stack([x, np.zeros(6)])), [expected, 0.0])


def test_steps_to_goal_is_the_first_state_below_the_threshold():
    assert steps_to_goal(np.array([0.5, 0.3, 0.19, 0.5, 0.1])) == 2
    assert steps_to_goal(np.array([0.1, 0.5])) == 0
    assert steps_to_goal(np.array([0.5, 0.2, 0.3])) is None  # strictly below
    assert steps_to_goal(np.array([0.5, 0.3]), threshold=0.4) == 1


def test_staying_means_every_state_after_the_first_arrival():
    held = episode_metrics(episode([1.0, 0.5, 0.1, 0.05, 0.0]), np.zeros((4, 1)), 0.05)
    assert held["steps_to_goal"] == 2 and held["goal_reached"] and held["stayed_at_goal"]
    left = episode_metrics(episode([1.0, 0.1, 0.3, 0.1, 0.0]), np.zeros((4, 1)), 0.05)
    assert left["steps_to_goal"] == 1 and not left["stayed_at_goal"]  # ends below, left once
    never = episode_metrics(episode([1.0, 0.5, 0.3]), np.zeros((2, 1)), 0.05)
    assert never["steps_to_goal"] is None and not never["goal_reached"]
    assert not never["stayed_at_goal"]
    blown = episode([1.0, 0.1, 0.05, 0.0])
    blown[-1, 1] = np.nan  # the cart speed (weight 0) runs away after the arrival
    assert not episode_metrics(blown, np.zeros((3, 1)), 0.05)["stayed_at_goal"]


def test_effort_peak_force_and_final_values():
    controls = np.array([[3.0], [-4.0], [1.0]])
    m = episode_metrics(episode([1.0, 0.5, 0.15, 0.12], cart=0.25), controls, 0.05)
    assert m["control_effort"] == pytest.approx((9 + 16 + 1) * 0.05)
    assert m["max_abs_u"] == 4.0
    assert m["final_goal_error"] == pytest.approx(0.12)
    assert m["final_cart_position"] == 0.25


def test_ran_away_flags_non_finite_states_or_controls_per_run():
    states = np.zeros((3, 5, 6))
    controls = np.zeros((3, 4, 1))
    states[1, 3, 2] = np.inf
    controls[2, 0, 0] = np.nan
    np.testing.assert_array_equal(ran_away(states, controls), [False, True, True])


def test_goal_error_refuses_states_of_another_system():
    with pytest.raises(ConfigError, match="6 states of the cart double pendulum"):
        goal_error(np.zeros(4))


@pytest.mark.parametrize(
    "errors, impulse_step, cart, cause, strict",
    [
        ([1.0, 0.5, 0.1, 0.05, 0.01], -1, 0.0, "success", True),
        ([1.0, 0.1, 0.3, 0.05, 0.01], -1, 0.0, "success", False),  # overshoot, then held
        ([0.1, 0.3, 0.5, 0.05, 0.01], -1, 0.0, "success", False),  # started inside, fell out
        ([1.0, 0.5, 0.1, 0.3, 0.01], -1, 0.0, "not_held", False),  # held 1 step < 2
        ([1.0, 0.1, 0.1, 0.1, 0.3], -1, 0.0, "not_held", False),  # left at the end
        ([1.0, 0.5, 0.4, 0.3, 0.3], -1, 0.0, "never_reached", False),
        ([1.0, 0.5, 0.1, 0.05, 0.01], -1, 0.2, "cart_off", False),
        ([1.0, 0.1, 0.9, 0.1, 0.1], 1, 0.0, "success", True),  # knocked out, recovered
        ([1.0, 0.1, 0.9, 0.5, 0.5], 1, 0.0, "never_reached", False),  # not recovered
        ([1.0, 0.5, 0.1, 0.1, 0.1], 1, 0.0, "down_at_impulse", False),
    ],
)
def test_episode_outcome_causes(errors, impulse_step, cart, cause, strict):
    states = np.zeros((len(errors), 6))
    states[-1, 0] = cart
    criteria = dict(hold_steps=2, cart_tolerance=0.1, impulse_step=impulse_step)
    out = episode_outcome(np.array(errors), states, **criteria)
    assert (out["cause"], out["held_from_first_entry"]) == (cause, strict)
    states[2, 3] = np.nan
    assert episode_outcome(np.array(errors), states, **criteria)["cause"] == "nonfinite"


def test_at_goal_is_strictly_below_the_threshold_with_the_cart_within_its_tolerance():
    np.testing.assert_array_equal(at_goal(np.array([0.1, 0.2, np.nan, np.inf])), [1, 0, 0, 0])
    assert at_goal(0.1, 0.05, cart_tolerance=0.1) and not at_goal(0.1, -0.1, cart_tolerance=0.1)
    assert not at_goal(0.1, np.nan, cart_tolerance=np.inf) and at_goal(0.3, threshold=0.4)


def test_staying_at_the_goal_is_the_outcome_held_from_the_first_entry():
    """episode_metrics' stayed_at_goal is episode_outcome's held_from_first_entry with its
    default criteria (hold 1 step, any cart position)."""
    for errors in ([1.0, 0.5, 0.1, 0.05], [1.0, 0.1, 0.3, 0.1], [0.1, 0.1], [1.0, 0.5]):
        states = episode(errors, cart=3.0)
        outcome = episode_outcome(np.asarray(goal_error(states)), states)
        metrics = episode_metrics(states, np.zeros((len(errors) - 1, 1)), 0.05)
        assert metrics["stayed_at_goal"] == outcome["held_from_first_entry"]
        assert metrics["steps_to_goal"] == outcome["steps_to_goal"]
