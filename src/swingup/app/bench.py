"""Speed benchmark of the solvers and the closed-loop controller step (``swingup bench``).

What is measured, per case (a controller at given settings):

- ``compile_s``: tracing, lowering and XLA compilation of the controller step (``simulate_timed``);
- ``first_step_ms``: step 0, the cold solve from the random initial plan;
- ``warm_median_ms`` and ``warm_p10_ms`` / ``warm_p90_ms``: steps 1.. of a closed-loop
  episode from the preset's initial state, each call timed after ``block_until_ready``;
- DDP/iLQR: ``iterations_median`` per step and ``per_iteration_ms`` (step time / iterations);
- MPPI: ``sample_steps_per_s`` = K H iterations / warm median (model steps simulated per s);
- ``breakdown_ms``: the pieces of one solver iteration, each jitted and timed on its own at
  a warm point of the episode (median of many calls; each includes one dispatch, about
  ``noop_call_ms``): DDP -- derivatives as ``solve`` computes them (cost expansions; the
  dynamics Jacobians, except for second order by default, whose sweep makes them with the
  tensor term; the tensor F_zz with ``tensor="batched"``), backward pass, one forward
  rollout (one line-search
  trial); MPPI -- sampling the noise, the K rollouts with their costs, the whole update.

``batched`` runs closed-loop episodes for many initial states at once under ``vmap``
(``simulate``) and reports episodes per second after compilation.  ``cache`` starts
``swingup run`` twice in fresh processes with an empty persistent compilation cache and
reports both wall times.  ``load`` records the machine's load average and the cost of a
no-op jitted call, so runs on a busy machine can be judged; compare figures within one
run.  ``compare`` (``--compare``, needs ``pip install '.[bench]'``) times crocoddyl,
pytorch_mppi and hand-written Numba loops on the same problems in the same process
(``benchmarks.compare``, ``benchmarks.handwritten``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app import build_controller, build_plant, get_preset
from swingup.app.config import apply_overrides
from swingup.app.system_presets import SYSTEM_PRESETS
from swingup.errors import ConfigError
from swingup.sim import simulate, simulate_many, simulate_timed
from swingup.solvers import ddp, mppi, mppi_noise

F32 = {"mppi.dtype": "float32"}
CASES = {
    # name: (preset, overrides)
    "ilqr-paper-H10": ("paper", {"controller": "ilqr"}),
    "ddp-paper-H10": ("paper", {"controller": "ddp"}),
    "mppi-paper-K100-H10": ("paper", {"controller": "mppi"}),
    "mppi-paper-K100-H10-f32": ("paper", {"controller": "mppi", **F32}),
    "ilqr-H50": ("paper", {"controller": "ilqr", "horizon": 50}),
    # what `swingup run` runs: H = 40, RK4 x 2, |u| <= 30 N, full DDP's batched tensor
    "ddp-default": ("default", {"controller": "ddp"}),
    "ilqr-default": ("default", {"controller": "ilqr"}),
    "ddp-H50": ("paper", {"controller": "ddp", "horizon": 50}),
    # H = 50 MPPI at 10 ms steps, the paper's 0.5 s horizon: at 50 ms its closed loop from
    # hanging runs away to NaN states (step 94), and the timings would be of NaN arithmetic.
    "mppi-K1024-H50-f32": (
        "paper",
        {"controller": "mppi", "mppi.samples": 1024, "mppi.horizon": 50, "dt": 0.01, **F32},
    ),
    "mppi-K4096-H50-f32": (
        "paper",
        {"controller": "mppi", "mppi.samples": 4096, "mppi.horizon": 50, "dt": 0.01, **F32},
    ),
    # the same with the samples on two host threads (swingup.control.threaded)
    "mppi-K1024-H50-f32-2threads": (
        "paper",
        {
            "controller": "mppi",
            "mppi.samples": 1024,
            "mppi.horizon": 50,
            "dt": 0.01,
            "mppi.threads": 2,
            **F32,
        },
    ),
    "mppi-K4096-H50-f32-2threads": (
        "paper",
        {
            "controller": "mppi",
            "mppi.samples": 4096,
            "mppi.horizon": 50,
            "dt": 0.01,
            "mppi.threads": 2,
            **F32,
        },
    ),
}
#: the warm step of iLQR, DDP and MPPI at each other system's preset (``--systems``)
SYSTEM_CASES = {
    f"{controller}-{system}": (system, {"controller": controller})
    for system in SYSTEM_PRESETS
    for controller in ("ilqr", "ddp", "mppi")
}
QUICK = ("ilqr-paper-H10", "ddp-paper-H10", "mppi-paper-K100-H10", "mppi-K1024-H50-f32")
BATCHED = ("ilqr-paper-H10", "mppi-paper-K100-H10-f32")


def _config(name: str, steps: int):
    preset, overrides = {**CASES, **SYSTEM_CASES}[name]
    return apply_overrides(get_preset(preset), {**overrides, "steps": steps})


def case_controller(name: str, steps: int = 200):
    """(config, controller, plant) of a case."""
    config = _config(name, steps)
    return config, build_controller(config), build_plant(config)


def median_ms(fn, *args, calls: int = 200) -> float:
    """Median wall time of ``fn(*args)`` after ``block_until_ready``, in ms (first call
    excluded: it compiles)."""
    jax.block_until_ready(fn(*args))
    times = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times[i] = time.perf_counter() - t0
    return 1e3 * float(np.median(times))


def _ddp_breakdown(problem, settings, x0, plan, calls) -> dict:
    """Each piece of one DDP/iLQR iteration at the warm plan ``plan`` (xs, us, K)."""
    xs, us, K = plan
    second = settings.second_order
    reg = ddp.Regularization.init()
    lin = jax.jit(lambda p, a, b: ddp.linearize_for(p, a, b, settings))
    d = lin(problem, xs, us)
    back = jax.jit(lambda p, d: ddp.backward_pass(p, xs, us, d, reg, second))
    bp = back(problem, d)
    fwd = jax.jit(lambda p: ddp.forward_pass(p, x0, xs, us, bp.k, bp.K, 1.0))
    one = dataclasses.replace(settings, max_iterations=1)
    solve1 = jax.jit(lambda p: ddp.solve(p, x0, us, one, None, xs, K))
    return {
        "derivatives": median_ms(lin, problem, xs, us, calls=calls),
        "backward_pass": median_ms(back, problem, d, calls=calls),
        "forward_rollout": median_ms(fwd, problem, calls=calls),
        "solve_1_iteration": median_ms(solve1, problem, calls=calls),
    }


def _mppi_breakdown(problem, settings, x0, us, calls) -> dict:
    """Sampling, rollouts + costs and the whole update of one MPPI iteration."""
    problem, s, x0, us = mppi.in_work_precision(problem, settings, x0, us)
    H, m = us.shape
    sigma = jnp.broadcast_to(jnp.asarray(s.sigma, x0.dtype), (m,))
    key = jax.random.key(1)
    noise = jax.jit(lambda k, sig: mppi_noise.block_noise(k, s, H, sig))
    eps = noise(key, sigma)
    roll = jax.jit(lambda p, e: mppi.block_rollouts(p, x0, us, e, us / sigma**2))
    upd = jax.jit(lambda p, e: mppi.block_update(p, x0, us, e, sigma, s, s.samples))
    return {
        "sampling": median_ms(noise, key, sigma, calls=calls),
        "rollouts_and_costs": median_ms(roll, problem, eps, calls=calls),
        "update_total": median_ms(upd, problem, eps, calls=calls),
    }


def step_figures(solve_time: np.ndarray, iterations: np.ndarray) -> dict:
    """The per-step figures of an episode's solve times [s] and iterations: step 0 (cold)
    apart, the warm steps' median and 10th/90th percentiles [ms], their median iterations
    and median time per iteration [ms] (a step of 0 iterations counts as one)."""
    warm, warm_iterations = solve_time[1:], iterations[1:]
    return {
        "first_step_ms": 1e3 * float(solve_time[0]),
        "warm_median_ms": 1e3 * float(np.median(warm)),
        "warm_p10_ms": 1e3 * float(np.percentile(warm, 10)),
        "warm_p90_ms": 1e3 * float(np.percentile(warm, 90)),
        "iterations_median": float(np.median(warm_iterations)),
        "per_iteration_ms": 1e3 * float(np.median(warm / np.maximum(warm_iterations, 1))),
    }


def bench_case(name: str, steps: int = 200, calls: int = 200) -> dict:
    """Time one closed-loop episode of case ``name``; warm figures exclude step 0."""
    config, controller, plant = case_controller(name, steps)
    x0 = jnp.asarray(config.x0)
    t0 = time.perf_counter()
    run = simulate_timed(controller, plant, x0, steps, jax.random.key(0))
    wall = time.perf_counter() - t0
    out = {
        "preset": config.preset,
        "controller": config.controller,
        "horizon": controller.problem.horizon,
        "compile_s": run.compile_time,
        **step_figures(np.asarray(run.solve_time), np.asarray(run.info.iterations)),
        "episode_wall_s": wall,
        "closed_loop_finite": bool(np.isfinite(np.asarray(run.states)).all()),
    }
    warm_ms = out["warm_median_ms"]
    # A warm point: the state and plan halfway through the episode.
    k = steps // 2
    xk = jnp.asarray(run.states[k])
    cstate = controller.init(xk, jax.random.key(0))
    step = jax.jit(lambda c, x, s: c.step(x, s))
    for _ in range(3):  # let the plan settle at xk
        _, cstate, _ = step(controller, xk, cstate)
    problem = controller.problem
    if config.controller == "mppi":
        s = controller.settings
        out["samples"] = s.samples
        out["dtype"] = s.dtype
        out["threads"] = controller.threads
        out["sample_steps_per_s"] = s.samples * problem.horizon * s.iterations / (warm_ms / 1e3)
        out["breakdown_ms"] = _mppi_breakdown(problem, s, xk, cstate.us, calls)
    else:
        plan = (cstate.xs, cstate.us, cstate.K)
        out["breakdown_ms"] = _ddp_breakdown(problem, controller.settings, xk, plan, calls)
    return out


def _episodes_per_s(run, x0s, keys) -> tuple[float, float]:
    """(compile + first call [s], episodes per second of the second call) of ``run``."""
    t0 = time.perf_counter()
    jax.block_until_ready(run(x0s, keys))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(run(x0s, keys))
    return first, len(x0s) / (time.perf_counter() - t0)


def bench_batched(name: str, episodes: int, steps: int) -> dict:
    """Closed-loop episodes per second with ``episodes`` initial states under ``vmap``,
    and (``sequential_*``) the same episodes one after another inside one compiled call
    (``simulate_many``): under ``vmap`` a solver's iteration loop runs until the slowest
    episode of the batch has stopped, which can cost more than the batching saves."""
    config, controller, plant = case_controller(name, steps)
    rng = np.random.default_rng(0)
    x0s = np.tile(np.asarray(config.x0), (episodes, 1))
    x0s[:, 2] += rng.uniform(-0.3, 0.3, episodes)
    x0s[:, 4] += rng.uniform(-0.3, 0.3, episodes)
    x0s, keys = jnp.asarray(x0s), jax.random.split(jax.random.key(0), episodes)

    def episode(x0, key):
        return simulate(controller, plant, x0, steps, key).states[-1]

    first, rate = _episodes_per_s(jax.jit(jax.vmap(episode)), x0s, keys)
    one_by_one = jax.jit(lambda x0s, keys: simulate_many(controller, plant, x0s, steps, keys))
    seq_first, seq_rate = _episodes_per_s(one_by_one, x0s, keys)
    return {
        "episodes": episodes,
        "steps": steps,
        "compile_and_first_run_s": first,
        "wall_s": episodes / rate,
        "episodes_per_s": rate,
        "controller_steps_per_s": rate * steps,
        "sequential_compile_and_first_run_s": seq_first,
        "sequential_episodes_per_s": seq_rate,
    }


def cache_startup(steps: int = 5) -> dict:
    """Wall time of two fresh ``swingup run`` processes sharing an empty persistent
    compilation cache: the second one should load the compiled step from disk."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "SWINGUP_CACHE_DIR": str(Path(tmp) / "cache")}
        for label in ("first_process", "second_process"):
            run_dir = Path(tmp) / label
            cmd = [sys.executable, "-m", "swingup", "run", "--preset", "paper"]
            cmd += ["--controller", "ilqr", "--steps", str(steps), "--out", str(run_dir)]
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, check=True, capture_output=True)
            wall = time.perf_counter() - t0
            metrics = json.loads((run_dir / "metrics.json").read_text())
            out[label] = {"wall_s": wall, "compile_time_s": metrics["compile_time_s"]}
    return out


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, where ``platform.processor()`` is
    empty; else ``platform.processor()``), so that figures name the hardware they came
    from."""
    fields = {}
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                key, _, value = line.partition(":")
                if not key.strip():
                    break  # the first CPU's block ends here
                fields.setdefault(key.strip(), value.strip())
    except OSError:
        return platform.processor()
    name = fields.get("model name", platform.processor())
    if "cpu family" in fields and "model" in fields:  # a VM may hide the full name
        name += f" (family {fields['cpu family']}, model {fields['model']})"
    return name


def machine_load() -> dict:
    noop = jax.jit(lambda x: x + 1)
    return {
        "loadavg_1min": os.getloadavg()[0],
        "noop_call_ms": median_ms(noop, jnp.zeros(6), calls=2000),
    }


def comparison_harnesses():
    """The module ``benchmarks.compare`` of a swingup source tree (the harnesses for
    crocoddyl, pytorch_mppi and the hand-written Numba loop are not part of the installed
    package): from the current folder, else from the tree this package was installed from
    in editable mode.  A ConfigError says where to run from when neither has it."""
    import importlib

    here = Path(__file__).resolve().parents[3]  # src/swingup/app/bench.py -> the tree
    for root in (Path.cwd(), here):
        if (root / "benchmarks" / "compare.py").is_file():
            if str(root) not in sys.path:
                sys.path.insert(0, str(root))
            return importlib.import_module("benchmarks.compare")
    raise ConfigError(
        "--compare runs the harnesses in the repository's benchmarks/ folder: run it from "
        "a clone of swingup (the folder is not part of the installed package)"
    )


def run_bench(
    quick: bool = False,
    steps: int = 200,
    compare: bool = False,
    cases: tuple[str, ...] | None = None,
    systems: bool = False,
) -> dict:
    """All figures as one dict (``swingup bench --json`` writes it); ``systems``: only the
    ``SYSTEM_CASES`` (no batched episodes, no cache figures, no comparison)."""
    names = cases or (QUICK if quick else tuple(CASES))
    calls = 50 if quick else 200
    report = {
        "machine": {
            "platform": platform.platform(),
            "processor": cpu_model(),
            "cpus": os.cpu_count(),
            "jax": jax.__version__,
            "backend": jax.default_backend(),
        },
        "load_start": machine_load(),
    }
    if systems:
        report["results"] = {n: bench_case(n, steps=steps, calls=calls) for n in SYSTEM_CASES}
        report["load_end"] = machine_load()
        return report
    report["results"] = {name: bench_case(name, steps=steps, calls=calls) for name in names}
    episodes, batch_steps = (8, 40) if quick else (64, 100)
    report["batched"] = {name: bench_batched(name, episodes, batch_steps) for name in BATCHED}
    if not quick:
        report["cache"] = cache_startup()
    if compare:
        report["compare"] = comparison_harnesses().run_comparisons(quick=quick)
    report["load_end"] = machine_load()
    return report
