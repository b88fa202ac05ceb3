"""The runs of the experiment: every controller from every paper state, and the horizon
study, into the raw arrays (``reproduce``; the package docstring says what is run).

Shapes, with C controllers, S = 3 states, R runs, T timed runs, N steps, G horizons: see
``reproduce``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app.build import build_controller, build_plant, build_problem, ddp_settings
from swingup.app.config import CONTROLLERS, DEFAULT_SYSTEM, Config, apply_overrides, validate
from swingup.app.reproduce.paper import LABELS, PAPER_STATES, paper_states
from swingup.errors import ConfigError
from swingup.metrics import GOAL_THRESHOLD
from swingup.sim import simulate, simulate_timed
from swingup.solvers import ddp

DEFAULT_HORIZONS = (10, 40)

Progress = Callable[[str, int, int], None]


def _batched(controller, plant, x0s, keys, steps):
    return jax.vmap(lambda x0, key: simulate(controller, plant, x0, steps, key))(x0s, keys)


_batched_jit = jax.jit(_batched, static_argnames="steps")


def _open_loop(problem, x0, us, settings):
    sol = jax.vmap(lambda u: ddp.solve(problem, x0, u, settings))(us)
    newton = jnp.nanmean(sol.history.newton, axis=-1)
    mu = jnp.nanmax(jnp.maximum(sol.history.mu1, sol.history.mu2), axis=-1)
    return sol.status, sol.cost, sol.iterations, newton, mu


_open_loop_jit = jax.jit(_open_loop, static_argnames="settings")


def reproduce(
    config: Config,
    runs: int = 10,
    steps: int | None = None,
    timed_runs: int | None = None,
    horizons: tuple[int, ...] = DEFAULT_HORIZONS,
    controllers: tuple[str, ...] = CONTROLLERS,
    batched: bool = False,
    progress: Progress | None = None,
) -> dict[str, np.ndarray]:
    """Run the experiment; return the raw arrays (see the module docstring and ``save``).

    ``steps`` defaults to ``config.steps``; ``config.x0`` and ``config.controller`` are
    replaced by the paper's states and each of ``controllers``.  ``timed_runs`` (only with
    ``batched``, default 1) is the number of runs per state repeated on the timed path;
    without batching every run is timed (T = R).  ``progress(description,
    done, total)`` is called as the work advances.  Shapes, with C controllers, S = 3
    states, R runs, T timed runs, N steps, G horizons: ``states`` (C, S, R, N+1, 6),
    ``controls`` (C, S, R, N, 1), ``iterations``/``status``/``fallback`` (C, S, R, N),
    ``timed_solve_time``/``timed_iterations`` (C, S, T, N), ``timed_compile_time`` (C, S, T)
    [s], with ``batched`` also ``timed_states`` (C, S, T, N+1, 6); ``simulation_time`` (C,)
    [s]; ``horizon_*`` (G, R).
    """
    steps = config.steps if steps is None else steps
    if timed_runs is None:
        timed_runs = 1 if batched else runs
    elif not batched and timed_runs != runs:
        raise ConfigError("without batching every run is timed; timed_runs applies to batched runs")
    for name, value, low in (("runs", runs, 1), ("steps", steps, 1), ("timed_runs", timed_runs, 0)):
        if not isinstance(value, int) or value < low:
            raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    if timed_runs > runs:
        raise ConfigError(f"timed_runs ({timed_runs}) cannot exceed runs ({runs})")
    if not controllers:
        raise ConfigError(f"no controllers given; choose from {', '.join(CONTROLLERS)}")
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ConfigError(f"unknown controller(s) {unknown}; choose from {', '.join(CONTROLLERS)}")
    repeated = [c for i, c in enumerate(controllers) if c in controllers[:i]]
    if repeated:
        raise ConfigError(f"controller {repeated[0]!r} is listed more than once")
    if any(not isinstance(h, int) or h < 1 for h in horizons):
        raise ConfigError(f"horizons must be positive integers, got {horizons}")
    config = validate(apply_overrides(config, {"steps": steps}))
    if config.system != DEFAULT_SYSTEM:
        raise ConfigError(
            f"reproduce runs the paper's experiment, whose initial states are the cart double "
            f"pendulum's; preset {config.preset!r} is the {config.system}'s (measure it with "
            f"swingup sweep --system {config.system})"
        )
    states0 = paper_states()
    S, T, N = len(states0), timed_runs, steps
    seeds = config.seed + np.arange(runs)
    total = len(controllers) * ((1 + S * T * N) if batched else S * runs * N) + len(horizons)
    done = 0

    def report(description: str, advance: int = 0) -> None:
        nonlocal done
        done += advance
        if progress is not None:
            progress(description, done, total)

    t_start = time.perf_counter()
    per_controller = [
        _controller_runs(config, name, states0, seeds, N, T, batched, report)
        for name in controllers
    ]
    raw = {k: np.stack([d[k] for d in per_controller]) for k in per_controller[0]}
    raw.update(_horizon_study(config, horizons, states0[-1], seeds, report))
    raw.update(
        controllers=np.array(controllers),
        state_names=np.array([n for n, _ in PAPER_STATES]),
        x0=states0,
        seeds=seeds,
        horizons=np.array(horizons, dtype=np.int64),
        dt=np.array(config.dt),
        threshold=np.array(GOAL_THRESHOLD),
        wall_time_s=np.array(time.perf_counter() - t_start),
    )
    return raw


def _controller_runs(config, name, states0, seeds, N, T, batched, report):
    """One controller's runs from every state: arrays (S, R, ...).  ``batched``: all runs
    in one vmap-ed call, then the first T runs of each state again through the timed
    path; otherwise every run through the timed path (its trajectory is the one timed)."""
    S, R = len(states0), len(seeds)
    label = LABELS[name]
    cfg = apply_overrides(config, {"controller": name})
    controller, plant = build_controller(cfg), build_plant(cfg)
    t0 = time.perf_counter()
    out: dict[str, np.ndarray] = {}
    if batched:
        report(f"{label}: compiling and simulating {S * R} runs (batched)")
        x0s = jnp.asarray(np.repeat(states0, R, axis=0))
        keys = jax.vmap(jax.random.key)(jnp.asarray(np.tile(seeds, S)))
        batch = jax.block_until_ready(_batched_jit(controller, plant, x0s, keys, N))
        out["states"] = np.asarray(batch.states).reshape(S, R, N + 1, -1)
        out["controls"] = np.asarray(batch.controls).reshape(S, R, N, -1)
        for field in ("iterations", "status", "fallback"):
            out[field] = np.asarray(getattr(batch.info, field)).reshape(S, R, N)
        report(f"{label}: timing", 1)
    timed = T if batched else R
    episodes = [[None] * timed for _ in range(S)]
    for s in range(S):
        for r in range(timed):
            text = f"{label}: {'timing ' if batched else ''}run {r + 1}/{timed} from "
            text += f"{PAPER_STATES[s][1]:g} deg"
            if s == 0 and r == 0:
                text += " (compiling the step first)"
            episodes[s][r] = simulate_timed(
                controller,
                plant,
                states0[s],
                N,
                jax.random.key(int(seeds[r])),
                on_step=lambda k, text=text: report(text, 1),
            )

    def stack(get) -> np.ndarray:
        return np.array([[get(e) for e in row] for row in episodes]).reshape(S, timed, -1)

    out["timed_solve_time"] = stack(lambda e: e.solve_time)
    out["timed_compile_time"] = stack(lambda e: e.compile_time).reshape(S, timed)
    out["timed_iterations"] = stack(lambda e: e.info.iterations)
    states = stack(lambda e: e.states).reshape(S, timed, N + 1, -1)
    if batched:
        out["timed_states"] = states
    else:
        out["states"] = states
        out["controls"] = stack(lambda e: e.controls).reshape(S, R, N, -1)
        for field in ("iterations", "status", "fallback"):
            out[field] = stack(lambda e, f=field: getattr(e.info, f))
    out["simulation_time"] = np.array(time.perf_counter() - t0)
    return out


HORIZON_FIELDS = (
    "horizon_status",
    "horizon_cost",
    "horizon_iterations",
    "horizon_newton_share",
    "horizon_mu_max",
)


def _horizon_study(config, horizons, x0, seeds, report) -> dict[str, np.ndarray]:
    """Open-loop full DDP from ``x0`` at each horizon, one solve per seed from the random
    initial controls of Algorithm 1: arrays (G, R) named ``HORIZON_FIELDS``."""
    cfg = apply_overrides(config, {"controller": "ddp"})
    settings = ddp_settings(cfg, second_order=True)
    study: dict[str, list] = {k: [] for k in HORIZON_FIELDS}
    for H in horizons:
        report(f"horizon study: open-loop DDP at H = {H}")
        problem = build_problem(cfg, H)
        us = (
            jnp.stack(
                [
                    jax.random.uniform(jax.random.key(int(s)), (H, 1), minval=-1.0, maxval=1.0)
                    for s in seeds
                ]
            )
            * cfg.ddp.init_scale
        )
        result = _open_loop_jit(problem, jnp.asarray(x0), problem.clip(us), settings)
        for k, v in zip(HORIZON_FIELDS, result, strict=True):
            study[k].append(np.asarray(v))
        report(f"horizon study: H = {H} done", 1)
    R = len(seeds)
    return {k: np.stack(v) if v else np.zeros((0, R)) for k, v in study.items()}
