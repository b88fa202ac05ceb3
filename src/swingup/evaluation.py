"""Success rate of a controller from random starts: the library's sweep, for any system.

``evaluate(controller, plant, task, episodes, steps)`` runs one closed-loop episode per
random start (``Task.random_start`` with ``numpy.random.default_rng([seed, i])``, PRNG
key ``jax.random.key(seed * 1000003 + i)``: the starts and keys of ``swingup sweep``),
all in one compiled call (``simulate_many``), scores each with
``swingup.metrics.episode_outcome`` and returns the rows and their summary: the success
rate with its Wilson 95 % score interval,

    centre = (p + z^2/(2n)) / (1 + z^2/n),
    half = z sqrt(p (1 - p)/n + z^2/(4 n^2)) / (1 + z^2/n),   p = k/n, z = 1.96,

the failures by cause, NaN controls and the largest |u|.

    result = swingup.evaluate(controller, plant, system.task, episodes=100, steps=200)
    result.summary["success_rate"], result.summary["interval"]
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swingup.errors import ConfigError
from swingup.metrics import CAUSES, control_metrics, episode_outcome
from swingup.pytree import positive_int
from swingup.sim import ClosedLoop, simulate_many
from swingup.task import Task


class Evaluation(NamedTuple):
    """``evaluate``'s result: one row per episode, their summary and the episodes."""

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    episodes: ClosedLoop  # every field with a leading axis of episodes


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95 % by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    # the interval contains p; clamping keeps rounding (p = 1: centre + half = 1 - 1e-16) from
    # putting it outside
    return (min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half)))


def random_starts(task: Task, episodes: int, seed: int = 0, **ranges) -> np.ndarray:
    """The initial states (episodes, n) of episodes 0.. of ``seed`` (``ranges``:
    ``rate_range``, ``cart_range`` of ``Task.random_start``)."""
    return np.stack(
        [task.random_start(np.random.default_rng([seed, i]), **ranges) for i in range(episodes)]
    )


def evaluate(
    controller: Any,
    plant: Any,
    task: Task,
    episodes: int = 100,
    steps: int = 200,
    seed: int = 0,
    *,
    hold_steps: int = 40,
    cart_tolerance: float = 0.1,
    rate_range: float = 2.0,
    cart_range: float = 0.5,
) -> Evaluation:
    """Run and score ``episodes`` random-start episodes of ``steps`` steps (module
    docstring).  ``plant`` is a ``Plant`` or a discrete system (``Discretization``);
    ``hold_steps`` and ``cart_tolerance`` (ignored without a cart) are the success
    criteria of ``episode_outcome``."""
    episodes, steps = positive_int(episodes, "episodes"), positive_int(steps, "steps")
    if positive_int(hold_steps, "hold_steps") > steps:
        raise ConfigError(f"hold_steps ({hold_steps}) is longer than the episode ({steps})")
    if not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, got {seed!r}")
    x0s = random_starts(task, episodes, seed, rate_range=rate_range, cart_range=cart_range)
    keys = jnp.stack([jax.random.key(seed * 1_000_003 + i) for i in range(episodes)])
    run = jax.jit(simulate_many, static_argnums=(3,))
    out = run(controller, plant, jnp.asarray(x0s), steps, keys)
    states, controls = np.asarray(out.states), np.asarray(out.controls)
    errors = np.asarray(task.goal_error(states))
    dt = float(plant.dt)
    tolerance = cart_tolerance if task.cart_index is not None else math.inf
    rows = []
    for i in range(episodes):
        outcome = episode_outcome(
            errors[i], states[i], hold_steps=hold_steps, cart_tolerance=tolerance, task=task
        )
        row = {"episode": i, "x0": x0s[i].tolist(), **outcome}
        row.update(control_metrics(controls[i], dt))
        row["nan_controls"] = int(np.sum(~np.isfinite(controls[i])))
        rows.append(row)
    return Evaluation(rows, summarize(rows), out)


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Success count and rate with its Wilson interval, failures by cause, NaN controls
    and the largest |u| of ``evaluate``'s rows."""
    n = len(rows)
    wins = sum(r["success"] for r in rows)
    return {
        "episodes": n,
        "successes": wins,
        "success_rate": wins / n if n else math.nan,
        "interval": wilson_interval(wins, n),
        "causes": {c: sum(r["cause"] == c for r in rows) for c in CAUSES if c != "success"},
        "nan_controls": sum(r["nan_controls"] for r in rows),
        "max_abs_u": max((r["max_abs_u"] for r in rows), default=0.0),
    }
