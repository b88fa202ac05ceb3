"""Episode metrics, including the paper's goal error (section III), and the one test of
success.

Goal error of a state: wrap the angle errors to [-pi, pi), weight the error by
W = diag(0, 0, 1, 0.1, 1, 0.1) and take the Euclidean norm, ||W (x - x*)||_2.  A state is
*at the goal* when its goal error is below the threshold (0.2), and the cart within a
tolerance where one is asked for (``at_goal``).  An episode *reaches* the goal at the
first step whose state is at the goal, and *stays* if every later state is at it as well.

Success of an episode (``episode_outcome``), with the criteria as parameters: threshold,
``hold_steps``, ``cart_tolerance`` and, for an episode with an impulse, ``impulse_step``.
The episode succeeds when its states are finite, the goal error is below the threshold
from some step on to the end for at least the last ``hold_steps`` steps (reached and
held), and the final cart position is within ``cart_tolerance``.  With an impulse at step
k_imp the state must be at the goal at k_imp and reach and hold it again after it
("recovered").  Failure causes (``CAUSES``): ``nonfinite`` (a state became NaN/inf),
``down_at_impulse``, ``never_reached``, ``not_held`` (reached, but not held over the last
``hold_steps``), ``cart_off``.  The stricter "held from the first entry" is a success
whose error never rose above the threshold again after it first dropped below it: with
``hold_steps = 1`` and an unbounded cart tolerance, the episode stayed at the goal.
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from swingup.angles import state_error
from swingup.errors import ConfigError
from swingup.systems.cart_double_pendulum import CartDoublePendulum

GOAL_WEIGHTS = (0.0, 0.0, 1.0, 0.1, 1.0, 0.1)
GOAL_THRESHOLD = 0.2
#: Outcomes of ``episode_outcome``: success, then the failure causes in the order tested.
CAUSES = ("success", "nonfinite", "down_at_impulse", "never_reached", "not_held", "cart_off")


@partial(jax.jit, static_argnames="angle_indices")
def _goal_error(x, target, angle_indices):
    e = jnp.vectorize(lambda s: state_error(s, target, angle_indices), signature="(n)->(n)")(x)
    return jnp.linalg.norm(e * jnp.asarray(GOAL_WEIGHTS), axis=-1)


def goal_error(
    x: jax.Array,
    target: jax.Array | None = None,
    angle_indices=CartDoublePendulum.angle_indices,
) -> jax.Array:
    """||W e|| for one state (6,) or a batch (..., 6) of the cart double pendulum."""
    x = jnp.asarray(x, dtype=float)
    if x.shape[-1:] != (len(GOAL_WEIGHTS),):
        raise ConfigError(
            f"the paper's goal error weighs the {len(GOAL_WEIGHTS)} states of the cart double "
            f"pendulum, got states of shape {x.shape}"
        )
    target = jnp.zeros(x.shape[-1]) if target is None else jnp.asarray(target, dtype=float)
    return _goal_error(x, target, tuple(angle_indices))


def at_goal(
    errors,
    cart_position=0.0,
    threshold: float = GOAL_THRESHOLD,
    cart_tolerance: float = math.inf,
) -> np.ndarray:
    """Whether goal errors ``errors`` (...) are below ``threshold`` with the cart positions
    ``cart_position`` (broadcast with ``errors``) within ``cart_tolerance`` of 0 (NaN and
    inf are never at the goal); shape of the broadcast."""
    return (np.asarray(errors) < threshold) & (np.abs(cart_position) < cart_tolerance)


def steps_to_goal(errors: np.ndarray, threshold: float = GOAL_THRESHOLD) -> int | None:
    """Index of the first state with goal error < threshold, or None if never."""
    below = np.flatnonzero(at_goal(errors, threshold=threshold))
    return int(below[0]) if below.size else None


def ran_away(states, controls) -> np.ndarray:
    """Which runs ``states`` (..., N+1, n), ``controls`` (..., N, m) reached a non-finite
    state or control: a closed loop that ran away (e.g. the paper's MPPI, which has no
    force limit); shape (...)."""
    finite = np.isfinite(states).all(axis=(-2, -1)) & np.isfinite(controls).all(axis=(-2, -1))
    return ~finite


def episode_outcome(
    errors: np.ndarray,
    states: np.ndarray,
    *,
    threshold: float = GOAL_THRESHOLD,
    hold_steps: int = 1,
    cart_tolerance: float = math.inf,
    impulse_step: int = -1,
) -> dict:
    """Success and failure cause of one episode (see the module docstring): goal errors
    ``errors`` (N+1,) of the states ``states`` (N+1, n); ``impulse_step`` -1: no impulse.

    Keys: success, cause (one of ``CAUSES``), held_from_first_entry, steps_to_goal (first
    step at the goal, int or None), steps_to_hold (where the final stay at the goal began),
    steps_to_recover (the same counted from the impulse), up_at_impulse (None without an
    impulse), final_goal_error, final_cart_position.
    """
    finite = bool(np.all(np.isfinite(states)))
    below = at_goal(errors, threshold=threshold)
    up_at_impulse = bool(below[impulse_step]) if impulse_step >= 0 else None
    settle = below[impulse_step + 1 :] if impulse_step >= 0 else below
    hits = np.flatnonzero(settle)
    reached = hits.size > 0
    misses = np.flatnonzero(~settle)
    entry = int(misses[-1]) + 1 if misses.size else 0  # where the final stay below began
    held = bool(reached and settle[-1] and settle.size - entry >= hold_steps)
    strict = bool(held and entry <= hits[0])
    final_cart = float(states[-1, 0])
    if not finite:
        cause = "nonfinite"
    elif up_at_impulse is False:
        cause = "down_at_impulse"
    elif not reached:
        cause = "never_reached"
    elif not held:
        cause = "not_held"
    elif not abs(final_cart) < cart_tolerance:
        cause = "cart_off"
    else:
        cause = "success"
    return {
        "success": cause == "success",
        "cause": cause,
        "held_from_first_entry": cause == "success" and strict,
        "steps_to_goal": steps_to_goal(errors, threshold),
        "steps_to_hold": entry + impulse_step + 1 if held else None,
        "steps_to_recover": entry + 1 if impulse_step >= 0 and held else None,
        "up_at_impulse": up_at_impulse,
        "final_goal_error": float(errors[-1]),
        "final_cart_position": final_cart,
    }


def control_metrics(controls: np.ndarray, dt: float) -> dict:
    """``control_effort`` (sum u^2 dt) and ``max_abs_u`` (0 without controls) of the
    controls (N, m) of one episode."""
    return {
        "control_effort": float(np.sum(controls**2) * dt),
        "max_abs_u": float(np.max(np.abs(controls))) if controls.size else 0.0,
    }


def episode_metrics(
    states: np.ndarray,
    controls: np.ndarray,
    dt: float,
    threshold: float = GOAL_THRESHOLD,
    target: np.ndarray | None = None,
) -> dict:
    """Metrics of one episode: ``states`` (N+1, n), ``controls`` (N, m).

    Keys: steps_to_goal (int or None), goal_reached, stayed_at_goal (held from the first
    entry, ``episode_outcome``), final_goal_error, final_cart_position, control_effort
    (sum u^2 dt), max_abs_u.
    """
    states, controls = np.asarray(states), np.asarray(controls)
    errors = np.asarray(goal_error(states, target))
    outcome = episode_outcome(errors, states, threshold=threshold)
    return {
        "steps_to_goal": outcome["steps_to_goal"],
        "goal_reached": outcome["steps_to_goal"] is not None,
        "stayed_at_goal": outcome["held_from_first_entry"],
        "final_goal_error": outcome["final_goal_error"],
        "final_cart_position": outcome["final_cart_position"],
        **control_metrics(controls, dt),
    }
