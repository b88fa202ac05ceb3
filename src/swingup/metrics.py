"""Episode metrics, including the paper's goal error (section III).

Goal error of a state: wrap the angle errors to [-pi, pi), weight the error by
W = diag(0, 0, 1, 0.1, 1, 0.1) and take the Euclidean norm, ||W (x - x*)||_2.
An episode *reaches* the goal at the first step whose goal error is below the threshold
(0.2), and *stays* if every later state is below it as well.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from swingup.costs import state_error
from swingup.errors import ConfigError

GOAL_WEIGHTS = (0.0, 0.0, 1.0, 0.1, 1.0, 0.1)
GOAL_THRESHOLD = 0.2


@partial(jax.jit, static_argnames="angle_indices")
def _goal_error(x, target, angle_indices):
    e = jnp.vectorize(lambda s: state_error(s, target, angle_indices), signature="(n)->(n)")(x)
    return jnp.linalg.norm(e * jnp.asarray(GOAL_WEIGHTS), axis=-1)


def goal_error(x: jax.Array, target: jax.Array | None = None, angle_indices=(2, 4)) -> jax.Array:
    """||W e|| for one state (6,) or a batch (..., 6) of the cart double pendulum."""
    x = jnp.asarray(x, dtype=float)
    if x.shape[-1:] != (len(GOAL_WEIGHTS),):
        raise ConfigError(
            f"the paper's goal error weighs the {len(GOAL_WEIGHTS)} states of the cart double "
            f"pendulum, got states of shape {x.shape}"
        )
    target = jnp.zeros(x.shape[-1]) if target is None else jnp.asarray(target, dtype=float)
    return _goal_error(x, target, tuple(angle_indices))


def steps_to_goal(errors: np.ndarray, threshold: float = GOAL_THRESHOLD) -> int | None:
    """Index of the first state with goal error < threshold, or None if never."""
    below = np.flatnonzero(np.asarray(errors) < threshold)
    return int(below[0]) if below.size else None


def ran_away(states, controls) -> np.ndarray:
    """Which runs ``states`` (..., N+1, n), ``controls`` (..., N, m) reached a non-finite
    state or control: a closed loop that ran away (e.g. the paper's MPPI, which has no
    force limit); shape (...)."""
    finite = np.isfinite(states).all(axis=(-2, -1)) & np.isfinite(controls).all(axis=(-2, -1))
    return ~finite


def episode_metrics(
    states: np.ndarray,
    controls: np.ndarray,
    dt: float,
    threshold: float = GOAL_THRESHOLD,
    target: np.ndarray | None = None,
) -> dict:
    """Metrics of one episode: ``states`` (N+1, n), ``controls`` (N, m).

    Keys: steps_to_goal (int or None), goal_reached, stayed_at_goal, final_goal_error,
    final_cart_position, control_effort (sum u^2 dt), max_abs_u.
    """
    states, controls = np.asarray(states), np.asarray(controls)
    errors = np.asarray(goal_error(states, target))
    first = steps_to_goal(errors, threshold)
    finite = bool(np.all(np.isfinite(states)))
    return {
        "steps_to_goal": first,
        "goal_reached": first is not None,
        "stayed_at_goal": bool(first is not None and finite and np.all(errors[first:] < threshold)),
        "final_goal_error": float(errors[-1]),
        "final_cart_position": float(states[-1, 0]),
        "control_effort": float(np.sum(controls**2) * dt),
        "max_abs_u": float(np.max(np.abs(controls))) if controls.size else 0.0,
    }
