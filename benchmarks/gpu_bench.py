"""GPU benchmark: MPPI at K = 16384, H = 100 (float32) and batched iLQR/DDP over many
initial states, on whatever device JAX picks (a GPU when one is there).

    python benchmarks/gpu_bench.py [--small] [--json FILE]

``--small`` runs the same code at toy sizes (K = 256, H = 20, 8 initial states), so it is
exercised on a CPU too (tests/test_bench.py).  Each figure is the median of repeated
calls after ``block_until_ready``, compilation timed apart; the device is recorded.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app import build_controller, build_problem, get_preset
from swingup.app.bench import median_ms
from swingup.app.config import apply_overrides
from swingup.solvers import ddp, mppi_noise

FULL = dict(samples=16384, horizon=100, episodes=4096, ddp_horizon=50, calls=50)
SMALL = dict(samples=256, horizon=20, episodes=8, ddp_horizon=10, calls=5)


#: Control interval of the MPPI case: 10 ms, as ``swingup bench``'s H = 50 cases.  At the
#: paper's 50 ms, 100 steps (5 s) of rollouts under sigma = 80 N noise leave the state
#: space: every sample's cost was infinite, and the step timed an update that is thrown
#: away.
MPPI_DT = 0.01


def mppi_step(samples: int, horizon: int, calls: int) -> dict:
    """Warm MPC step of the paper's MPPI at K samples and horizon H (steps of ``MPPI_DT``),
    float32.  The block size is MPPI's automatic one: off the CPU all K samples are rolled
    out as one block (blocks of 256 keep a CPU core's states in its cache, while on a GPU
    the samples are the parallelism; the block size does not change the draws).  The
    report says whether the steps' costs were finite: a timing of diverged rollouts is
    not one of MPPI."""
    config = apply_overrides(
        get_preset("paper"),
        {"controller": "mppi", "mppi.samples": samples, "mppi.horizon": horizon, "dt": MPPI_DT},
    )
    controller = build_controller(config)
    controller = dataclasses.replace(
        controller, settings=dataclasses.replace(controller.settings, dtype="float32")
    )
    chunk = mppi_noise.block_shape(controller.settings)[1]
    x = jnp.asarray([0.0, 0.0, 0.3, 0.0, 0.3, 0.0])
    state = controller.init(x, jax.random.key(0))
    t0 = time.perf_counter()
    step = jax.jit(lambda x, s: controller.step(x, s)).lower(x, state).compile()
    compile_s = time.perf_counter() - t0
    costs = []
    for _ in range(3):
        _, state, info = step(x, state)
        costs.append(float(info.cost))
    ms = median_ms(step, x, state, calls=calls)
    return {
        "samples": samples,
        "horizon": horizon,
        "dt": MPPI_DT,
        "finite_costs": bool(np.all(np.isfinite(costs))),
        "rollout_chunk": chunk,
        "compile_s": compile_s,
        "warm_step_ms": ms,
        "sample_steps_per_s": samples * horizon / (ms / 1e3),
    }


def batched_ddp(episodes: int, horizon: int, calls: int, second_order: bool) -> dict:
    """One DDP/iLQR solve (<= 50 iterations, from zero controls) for many initial states at
    once under ``vmap``: solves per second."""
    problem = build_problem(get_preset("paper"), horizon)
    rng = np.random.default_rng(0)
    x0s = np.zeros((episodes, 6))
    x0s[:, 2] = rng.uniform(-0.5, 0.5, episodes)
    x0s[:, 4] = rng.uniform(-0.5, 0.5, episodes)
    x0s = jnp.asarray(x0s)
    settings = ddp.DDPSettings(max_iterations=50, second_order=second_order)
    us = jnp.zeros((horizon, 1))
    solve = jax.jit(jax.vmap(lambda x0: ddp.solve(problem, x0, us, settings).cost))
    t0 = time.perf_counter()
    jax.block_until_ready(solve(x0s))
    compile_s = time.perf_counter() - t0
    ms = median_ms(solve, x0s, calls=calls)
    return {
        "episodes": episodes,
        "horizon": horizon,
        "second_order": second_order,
        "compile_and_first_s": compile_s,
        "batch_ms": ms,
        "solves_per_s": episodes / (ms / 1e3),
    }


def run(small: bool = False) -> dict:
    p = SMALL if small else FULL
    device = jax.devices()[0]
    return {
        "device": f"{device.platform}: {device.device_kind}",
        "jax": jax.__version__,
        "mppi": mppi_step(p["samples"], p["horizon"], p["calls"]),
        "batched_ilqr": batched_ddp(p["episodes"], p["ddp_horizon"], p["calls"], False),
        "batched_ddp": batched_ddp(p["episodes"], p["ddp_horizon"], p["calls"], True),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", action="store_true", help="toy sizes (CPU check)")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    report = run(small=args.small)
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
