"""The `default` preset's swing-up success table of benchmarks/RESULTS.md.

    python benchmarks/swingup_success.py [ilqr ddp mppi]

Starts: the three paper states (``swingup.app.reproduce.paper_states``) and the first 29
random starts of ``swingup sweep --seed 1`` (``swingup.app.sweep.spec.draw_episode``: cart
±0.5 m, angles uniform in [-pi, pi], rates ±2 rad/s, cart at rest); one episode each, 200
steps, PRNG key split from ``jax.random.key(0)``, all episodes of a controller batched
under ``vmap``.  Success: ``swingup.metrics.episode_outcome``'s "held from the first
entry" with a cart tolerance of 0.05 m -- the goal error (< 0.2) is reached and held to
the end and the cart ends with |p| < 0.05 m.
"""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app import build_controller, build_plant, get_preset
from swingup.app.config import apply_overrides
from swingup.app.reproduce.paper import paper_states
from swingup.app.sweep.spec import SweepSpec, draw_episode
from swingup.metrics import episode_metrics, episode_outcome, goal_error
from swingup.sim import simulate

#: |final cart position| below this [m] is part of success.
CART_TOLERANCE = 0.05


def starts(random: int = 29) -> np.ndarray:
    spec = SweepSpec(base={}, seed=1)
    return np.vstack([paper_states(), [draw_episode(spec, i)[0] for i in range(random)]])


def success_row(controller: str, x0s: np.ndarray) -> dict:
    config = apply_overrides(get_preset("default"), {"controller": controller})
    ctrl, plant = build_controller(config), build_plant(config)
    episodes = jax.jit(jax.vmap(lambda x0, key: simulate(ctrl, plant, x0, config.steps, key)))
    tr = episodes(jnp.asarray(x0s), jax.random.split(jax.random.key(0), len(x0s)))
    metrics = [episode_metrics(tr.states[i], tr.controls[i], config.dt) for i in range(len(x0s))]
    states = np.asarray(tr.states)
    outcomes = [
        episode_outcome(np.asarray(goal_error(x)), x, cart_tolerance=CART_TOLERANCE) for x in states
    ]
    ok = [o["held_from_first_entry"] for o in outcomes]
    return {
        "controller": controller,
        "success": f"{sum(ok)} / {len(ok)}",
        "held": sum(m["stayed_at_goal"] for m in metrics),
        "median_steps_to_goal": float(
            np.median([m["steps_to_goal"] for m in metrics if m["goal_reached"]])
        ),
        "max_abs_rate": float(np.max(np.abs(states[..., [3, 5]]))),
        "fallback_steps": int(np.sum(tr.info.fallback)),
        "max_abs_u": float(jnp.max(jnp.abs(tr.controls))),
        "misses": [
            (i, round(m["final_cart_position"], 3), m["stayed_at_goal"])
            for i, m in enumerate(metrics)
            if not ok[i]
        ],
    }


if __name__ == "__main__":
    for name in sys.argv[1:] or ["ilqr", "ddp", "mppi"]:
        print(success_row(name, starts()), flush=True)
