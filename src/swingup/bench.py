"""Speed benchmark of the closed-loop controller step (``swingup bench``).

For each controller the episode is run through ``simulate_timed``: the controller step is
compiled once (timed apart as ``compile_s``), then called from Python once per control
step with ``block_until_ready``; the per-step wall times give the median and spread.
The paper authors' code takes about a second per step on this kind of CPU (PAPER.md).
"""

from __future__ import annotations

import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

from swingup.config import apply_overrides
from swingup.experiments import build_controller, build_plant, get_preset
from swingup.sim import simulate_timed

CASES = {
    # name: (preset, overrides)
    "ilqr-paper-H10": ("paper", {"controller": "ilqr"}),
    "ddp-paper-H10": ("paper", {"controller": "ddp"}),
    "mppi-paper-K100-H10": ("paper", {"controller": "mppi"}),
    "ilqr-default-H40": ("default", {"controller": "ilqr"}),
    "ddp-default-H40": ("default", {"controller": "ddp"}),
    "mppi-default": ("default", {"controller": "mppi"}),
}
QUICK = ("ilqr-paper-H10", "ddp-paper-H10", "mppi-paper-K100-H10")


def bench_case(preset: str, overrides: dict, steps: int = 200) -> dict:
    """Time one closed-loop episode from hanging; medians exclude step 0 (the cold solve)."""
    config = apply_overrides(get_preset(preset), {**overrides, "steps": steps})
    controller, plant = build_controller(config), build_plant(config)
    t0 = time.perf_counter()
    run = simulate_timed(controller, plant, jnp.asarray(config.x0), steps, jax.random.key(0))
    wall = time.perf_counter() - t0
    warm = np.asarray(run.solve_time[1:])
    iterations = np.asarray(run.info.iterations)
    return {
        "preset": preset,
        "controller": config.controller,
        "horizon": controller.problem.horizon,
        "compile_s": run.compile_time,
        "first_step_ms": 1e3 * float(run.solve_time[0]),
        "warm_median_ms": 1e3 * float(np.median(warm)),
        "warm_p10_ms": 1e3 * float(np.percentile(warm, 10)),
        "warm_p90_ms": 1e3 * float(np.percentile(warm, 90)),
        "iterations_median": float(np.median(iterations)),
        "per_iteration_ms": 1e3 * float(np.median(warm / np.maximum(iterations[1:], 1))),
        "episode_wall_s": wall,
    }


def run_bench(quick: bool = False, steps: int = 200) -> dict:
    names = QUICK if quick else tuple(CASES)
    results = {name: bench_case(*CASES[name], steps=steps) for name in names}
    return {
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "jax": jax.__version__,
            "backend": jax.default_backend(),
        },
        "results": results,
    }
