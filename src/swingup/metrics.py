"""Episode metrics, including the paper's goal error (section III), and the one test of
success, for any system that describes its task (``swingup.task.Task``).

Goal error of a state: wrap the angle errors to [-pi, pi), weight the error by the task's
W and take the Euclidean norm, ||W (x - x*)||_2; for the cart double pendulum (the
default task here) W = diag(0, 0, 1, 0.1, 1, 0.1).  A state is *at the goal* when its
goal error is below the threshold (0.2), and the cart within a tolerance where one is
asked for (``at_goal``).  An episode *reaches* the goal at the first step whose state is
at the goal, and *stays* if every later state is at it as well.

Success of an episode (``episode_outcome``), with the criteria as parameters: threshold,
``hold_steps``, ``cart_tolerance`` and, for an episode with an impulse, ``impulse_step``.
The episode succeeds when its states are finite, the goal error is below the threshold
from some step on to the end for at least the last ``hold_steps`` steps (reached and
held), the final cart position is within ``cart_tolerance`` and the cart never left the
task's rail (``Task.track``).  With an impulse at step k_imp the state must be at the
goal at k_imp and reach and hold it again after it ("recovered").  Failure causes
(``CAUSES``): ``nonfinite`` (a state became NaN/inf), ``down_at_impulse``,
``never_reached``, ``not_held`` (reached, but not held over the last ``hold_steps``),
``cart_off``, ``off_track``.  The stricter "held from the first entry" is a success
whose error never rose above the threshold again after it first dropped below it: with
``hold_steps = 1`` and an unbounded cart tolerance, the episode stayed at the goal.
A system without a cart (``Task.cart_index`` None) has its cart at 0.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np

from swingup.errors import ConfigError
from swingup.systems.cart_double_pendulum import CartDoublePendulum
from swingup.task import GOAL_THRESHOLD, Task

#: The paper's task: the cart double pendulum's (its goal-error weights W).
PAPER_TASK = CartDoublePendulum().task
GOAL_WEIGHTS = PAPER_TASK.weights
#: Outcomes of ``episode_outcome``: success, then the failure causes in the order tested.
CAUSES = (
    "success", "nonfinite", "down_at_impulse", "never_reached", "not_held", "cart_off",
    "off_track",
)  # fmt: skip


def goal_error(
    x: jax.Array, target: jax.Array | None = None, task: Task | None = None
) -> jax.Array:
    """||W e|| for one state (n,) or a batch (..., n) under ``task`` (default: the cart
    double pendulum's), with ``target`` (n,) replacing the task's goal if given."""
    task = PAPER_TASK if task is None else task
    if target is not None:
        goal = tuple(float(v) for v in np.asarray(target, dtype=float))
        if len(goal) != task.state_dim:
            raise ConfigError(
                f"the goal error's target needs {task.state_dim} entries, got {len(goal)}"
            )
        task = dataclasses.replace(task, goal=goal)
    if np.shape(x)[-1:] != (task.state_dim,) and task is PAPER_TASK:
        raise ConfigError(
            f"the paper's goal error weighs the 6 states of the cart double pendulum, got "
            f"states of shape {np.shape(x)}: pass your system's task (task=system.task, "
            "or a swingup.Task)"
        )
    return task.goal_error(x)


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
    threshold: float | None = None,
    hold_steps: int = 1,
    cart_tolerance: float = math.inf,
    impulse_step: int = -1,
    task: Task | None = None,
) -> dict:
    """Success and failure cause of one episode (see the module docstring): goal errors
    ``errors`` (N+1,) of the states ``states`` (N+1, n); ``impulse_step`` -1: no impulse.

    Keys: success, cause (one of ``CAUSES``), held_from_first_entry, steps_to_goal (first
    step at the goal, int or None), steps_to_hold (where the final stay at the goal began),
    steps_to_recover (the same counted from the impulse), up_at_impulse (None without an
    impulse), final_goal_error, final_cart_position, max_abs_cart_position.  ``task``
    (default: the cart double pendulum's) says where the cart is and its rail.
    """
    task = PAPER_TASK if task is None else task
    threshold = task.threshold if threshold is None else threshold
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
    cart = np.abs(task.cart_position(states))
    final_cart = float(task.cart_position(states)[-1])
    max_cart = float(np.max(cart)) if finite else math.nan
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
    elif not max_cart <= task.track:
        cause = "off_track"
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
        "max_abs_cart_position": max_cart,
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
    threshold: float | None = None,
    target: np.ndarray | None = None,
    task: Task | None = None,
) -> dict:
    """Metrics of one episode: ``states`` (N+1, n), ``controls`` (N, m), scored by
    ``task`` (default: the cart double pendulum's; ``threshold`` None: the task's).

    Keys: steps_to_goal (int or None), goal_reached, stayed_at_goal (held from the first
    entry, ``episode_outcome``), final_goal_error, final_cart_position, control_effort
    (sum u^2 dt), max_abs_u.
    """
    states, controls = np.asarray(states), np.asarray(controls)
    errors = np.asarray(goal_error(states, target, task))
    outcome = episode_outcome(errors, states, threshold=threshold, task=task)
    return {
        "steps_to_goal": outcome["steps_to_goal"],
        "goal_reached": outcome["steps_to_goal"] is not None,
        "stayed_at_goal": outcome["held_from_first_entry"],
        "final_goal_error": outcome["final_goal_error"],
        "final_cart_position": outcome["final_cart_position"],
        **control_metrics(controls, dt),
    }
