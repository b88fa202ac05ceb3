"""A sweep's work in *chunks*, run here or in worker processes.

``run_chunk(ChunkTask)`` simulates one cell's episodes ``[start, stop)`` in one compiled
call (so memory is bounded by the chunk size): its episodes run ``batch_size`` at a time
side by side under ``vmap``, the batches one after another (``jax.lax.map``), and it
writes ``chunks/cell<c>-<start>-<stop>.csv`` atomically, one row per episode (inputs,
``swingup.metrics.episode_outcome`` with the spec's ``hold_steps`` and
``cart_tolerance``, effort, solver statistics).  A chunk is a pure function of its task
(a plain, picklable record), so chunks can run in any order, in parallel processes
(``map_chunks``, which spawns workers that import ``run_chunk`` from this module), or on
other machines.

Under ``vmap`` each DDP step's iteration loop runs until the slowest episode of the batch
has stopped (the iteration cap bounds it); ``batch_size = 1`` loses nothing to this (each
episode's solver stops when it converges), larger batches amortise the per-step overhead
of fixed-work controllers (MPPI, a capped iLQR).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swingup.app.config import Config, apply_overrides
from swingup.app.csvfiles import write_csv
from swingup.app.model_tables import scaled_names
from swingup.app.sweep.spec import SweepSpec, cell_config, draw_episode
from swingup.metrics import control_metrics, episode_outcome, goal_error
from swingup.status import Status


@dataclass(frozen=True)
class ChunkTask:
    """One chunk: everything ``run_chunk`` needs, as plain data."""

    spec: dict[str, Any]
    cell_index: int
    cell: dict[str, Any]
    start: int
    stop: int
    path: str


def plan_chunks(spec: SweepSpec, out: Path) -> list[ChunkTask]:
    """All chunks of the sweep, cell-major, with their result paths under ``out/chunks``."""
    tasks = []
    width = len(str(spec.episodes))
    for c, cell in enumerate(spec.cells()):
        for start in range(0, spec.episodes, spec.chunk_size):
            stop = min(start + spec.chunk_size, spec.episodes)
            name = f"cell{c:03d}-{start:0{width}d}-{stop:0{width}d}.csv"
            tasks.append(
                ChunkTask(spec.to_dict(), c, cell, start, stop, str(out / "chunks" / name))
            )
    return tasks


def _episodes(controller, plants, x0s, keys, steps, batch_size):
    import jax

    from swingup.sim import simulate

    def episode(args):
        plant, x0, key = args
        return simulate(controller, plant, x0, steps, key)

    return jax.lax.map(episode, (plants, x0s, keys), batch_size=batch_size)


_EPISODES: dict[tuple[int, int], Callable] = {}


def _compiled(steps: int, batch_size: int) -> Callable:
    """One jitted chunk function per episode length and batch size (controller and plant
    are traced arguments, so cells that differ only in values reuse the compiled code)."""
    import jax

    if (steps, batch_size) not in _EPISODES:
        _EPISODES[steps, batch_size] = jax.jit(_episodes, static_argnums=(4, 5))
    return _EPISODES[steps, batch_size]


def run_chunk(task: ChunkTask) -> Path:
    """Simulate episodes ``[start, stop)`` of one cell and write their CSV rows to
    ``task.path`` (atomically); return the path.  Deterministic in ``task``."""
    import jax
    import jax.numpy as jnp

    from swingup.app.build import build_controller, build_plant

    spec = SweepSpec(**task.spec)
    config = cell_config(spec, task.cell)
    delta = float(task.cell.get("mismatch", 0.0))
    # pad to the full chunk size with copies of the last episode (dropped below), so that
    # every chunk has the same batch shape and the compiled batch is reused
    width = min(spec.chunk_size, spec.episodes)
    indices = [*range(task.start, task.stop)]
    indices += [indices[-1]] * (width - len(indices))
    draws = [draw_episode(spec, i, config) for i in indices]
    x0s = np.stack([d[0] for d in draws])
    scales = np.stack([np.asarray(config.plant.scale) * (1.0 + delta * d[1]) for d in draws])
    plants = []
    for scale in scales:
        episode_config = apply_overrides(config, {"plant.scale": [*map(float, scale)]})
        plants.append(build_plant(episode_config))
    plants = jax.tree.map(lambda *leaves: jnp.stack([jnp.asarray(v) for v in leaves]), *plants)
    controller = build_controller(config)
    keys = jnp.stack([jax.random.key(spec.seed * 1_000_003 + i) for i in indices])
    batch = min(spec.batch_size, width)
    run = _compiled(config.steps, batch)
    out = run(controller, plants, jnp.asarray(x0s), keys, config.steps, batch)
    count = task.stop - task.start
    x0s, scales = x0s[:count], scales[:count]
    out = jax.tree.map(lambda a: np.asarray(a)[:count] if np.ndim(a) else a, out)
    rows = episode_rows(config, spec, task, x0s, scales, out)
    write_csv(Path(task.path), rows)
    return Path(task.path)


def episode_rows(config: Config, spec: SweepSpec, task: ChunkTask, x0s, scales, out) -> list[dict]:
    """One row per episode of a chunk: inputs, metrics, solver statistics, cause.
    ``x0s`` (E, n), ``scales`` (E, s) (``scaled_names``), ``out`` the ``ClosedLoop`` of the
    E episodes."""
    states = np.asarray(out.states)
    controls = np.asarray(out.controls)
    status = np.asarray(out.info.status)
    fallback = np.asarray(out.info.fallback)
    iterations = np.asarray(out.info.iterations)
    from swingup.app.build import build_model

    model = build_model(config)
    errors = np.asarray(goal_error(states, np.asarray(config.cost.target), model.task))
    impulse = config.plant.impulse != 0.0
    k_imp = config.plant.impulse_step if impulse else -1
    names = model.state_names
    scale_names = scaled_names(config.model)
    rows = []
    for j, index in enumerate(range(task.start, task.stop)):
        m = episode_outcome(
            errors[j],
            states[j],
            hold_steps=spec.hold_steps,
            cart_tolerance=spec.cart_tolerance,
            impulse_step=k_imp,
            task=model.task,
        )
        u = controls[j]
        row = {"cell": task.cell_index, "episode": index}
        row.update({name: task.cell[name] for name in task.cell})
        row.update({f"x0_{n}": float(v) for n, v in zip(names, x0s[j], strict=True)})
        row.update({f"scale_{n}": float(v) for n, v in zip(scale_names, scales[j], strict=True)})
        row.update(m)
        row.update(control_metrics(u, config.dt))
        row.update(
            u_max=float(config.u_max),
            nan_controls=int(np.sum(~np.isfinite(u))),
            fallback_steps=int(np.sum(fallback[j])),
            diverged_steps=int(np.sum(status[j] == Status.DIVERGED)),
            line_search_failed_steps=int(np.sum(status[j] == Status.LINE_SEARCH_FAILED)),
            backward_pass_failed_steps=int(np.sum(status[j] == Status.BACKWARD_PASS_FAILED)),
            max_iterations_steps=int(np.sum(status[j] == Status.MAX_ITERATIONS)),
            iterations_mean=float(np.mean(iterations[j])),
        )
        rows.append(row)
    return rows


def map_chunks(tasks: list[ChunkTask], workers: int) -> Iterable[ChunkTask]:
    """Run chunks here (workers = 1) or in ``workers`` spawned processes; yield each task
    as it finishes."""
    if workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            run_chunk(task)
            yield task
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    context = multiprocessing.get_context("spawn")  # JAX is not fork-safe
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(run_chunk, task): task for task in tasks}
        try:
            for future in as_completed(futures):
                future.result()
                yield futures[future]
        except BaseException:
            for future in futures:
                future.cancel()
            raise
