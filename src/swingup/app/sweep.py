"""Many closed-loop episodes at once: ``swingup sweep``.

A sweep is a grid of *cells* (the Cartesian product of the listed values of each swept
factor: controller, parameter mismatch, measurement noise, impulse, force limit, force
noise, and any config key) times ``episodes`` random episodes per cell.  Episode ``i``
draws its initial state (angles uniform in [-pi, pi], rates in +-``rate_range``, cart
position in +-``cart_range``, cart speed 0) and its mismatch factors from
``numpy.random.default_rng([seed, i])``, the same in every cell (common random numbers:
cells differ only in the swept factor).  With mismatch delta, every mass and length of the
plant is the model's (times ``plant.scale``) times an independent factor uniform in
[1 - delta, 1 + delta].

The work is split into *chunks*: ``run_chunk(ChunkTask)`` simulates one cell's episodes
``[start, stop)`` in one compiled call (so memory is bounded by the chunk size): its
episodes run ``batch_size`` at a time side by side under ``vmap``, the batches one after
another (``jax.lax.map``), and it writes ``chunks/<cell>-<start>-<stop>.csv`` atomically.
A chunk is a pure function of its task (a plain, picklable dict-like record), so chunks
can run in any order, in parallel processes (``workers``), or on other machines; a sweep that is
interrupted resumes by skipping chunks whose file exists.  When all chunks are there,
``episodes.csv`` (one row per episode), ``summary.json``/``summary.md`` and the plots are
written -- ``summary.json`` last, so its presence marks a complete sweep.

Success of an episode is ``swingup.metrics.episode_outcome`` with the spec's criteria:
the goal error reached and held for at least the last ``hold_steps`` steps (40 = 2 s at
the presets' 50 ms), the final cart position within ``cart_tolerance`` (0.1 m), and with
an impulse, up at the impulse step and recovered after it.  Success rates come with
Wilson 95 % score intervals.  The summary also counts the stricter "held from the first
entry" and the weaker "ended at the goal" (``swingup.metrics.at_goal`` of the final state
with the cart tolerance).

Under ``vmap`` each DDP step's iteration loop runs until the slowest episode of the batch
has stopped (the iteration cap bounds it); ``batch_size = 1`` loses nothing to this (each
episode's solver stops when it converges), larger batches amortise the per-step overhead
of fixed-work controllers (MPPI, a capped iLQR).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import json
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swingup.app.config import Config, apply_overrides, jsonable, validate
from swingup.errors import ConfigError
from swingup.metrics import CAUSES, at_goal, control_metrics, episode_outcome, goal_error
from swingup.status import Status
from swingup.systems.cart_double_pendulum import CartDoublePendulum

#: Dedicated factors and the config keys each one sets (a value applies to all of them).
FACTOR_KEYS = {
    "controller": ("controller",),
    "noise": ("plant.measurement_noise",),
    "impulse": ("plant.impulse",),
    "u_max": ("u_max", "plant.u_max"),
    "force_noise": ("plant.force_noise",),
}
SCALE_NAMES = ("m0", "m1", "m2", "L1", "L2")
SUMMARY_FILE = "summary.json"


@dataclass
class SweepSpec:
    """What to sweep.  ``factors`` maps a factor name (one of ``FACTOR_KEYS``, ``mismatch``
    or any dotted config key) to the list of its values; ``base`` is the resolved config
    every cell starts from (as ``Config.to_dict()``)."""

    base: dict[str, Any]
    factors: dict[str, list[Any]] = field(default_factory=dict)
    episodes: int = 100
    seed: int = 0
    chunk_size: int = 16
    batch_size: int = 1
    rate_range: float = 2.0
    cart_range: float = 0.5
    cart_tolerance: float = 0.1
    hold_steps: int = 40

    def cells(self) -> list[dict[str, Any]]:
        """Every combination of factor values, in a fixed order."""
        names = list(self.factors)
        combos = itertools.product(*self.factors.values())
        return [dict(zip(names, combo, strict=True)) for combo in combos]

    def to_dict(self) -> dict[str, Any]:
        return jsonable(dataclasses.asdict(self))  # an infinite u_max stays "inf"


@dataclass(frozen=True)
class ChunkTask:
    """One chunk: everything ``run_chunk`` needs, as plain data."""

    spec: dict[str, Any]
    cell_index: int
    cell: dict[str, Any]
    start: int
    stop: int
    path: str


def cell_config(spec: SweepSpec, cell: dict[str, Any]) -> Config:
    """The base config with the cell's factor values applied (mismatch excluded)."""
    config = apply_overrides(Config(), spec.base)
    for name, value in cell.items():
        if name == "mismatch":
            continue
        keys = FACTOR_KEYS.get(name, (name,))
        for key in keys:
            v = [float(value)] * 6 if key == "plant.measurement_noise" else value
            config = apply_overrides(config, {key: v})
    return validate(config)


def draw_episode(spec: SweepSpec, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Initial state (6,) and unit mismatch draws in [-1, 1] (5,) of episode ``index``."""
    rng = np.random.default_rng([spec.seed, index])
    x0 = np.zeros(6)
    x0[0] = rng.uniform(-spec.cart_range, spec.cart_range)
    x0[2], x0[4] = rng.uniform(-np.pi, np.pi, 2)
    x0[3], x0[5] = rng.uniform(-spec.rate_range, spec.rate_range, 2)
    return x0, rng.uniform(-1.0, 1.0, 5)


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


# --- one chunk -----------------------------------------------------------------------------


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
    draws = [draw_episode(spec, i) for i in indices]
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
    _write_csv(Path(task.path), rows)
    return Path(task.path)


def episode_rows(config: Config, spec: SweepSpec, task: ChunkTask, x0s, scales, out) -> list[dict]:
    """One row per episode of a chunk: inputs, metrics, solver statistics, cause.
    ``x0s`` (E, 6), ``scales`` (E, 5), ``out`` the ``ClosedLoop`` of the E episodes."""
    states = np.asarray(out.states)
    controls = np.asarray(out.controls)
    status = np.asarray(out.info.status)
    fallback = np.asarray(out.info.fallback)
    iterations = np.asarray(out.info.iterations)
    errors = np.asarray(goal_error(states, np.asarray(config.cost.target)))
    impulse = config.plant.impulse != 0.0
    k_imp = config.plant.impulse_step if impulse else -1
    names = CartDoublePendulum.state_names
    rows = []
    for j, index in enumerate(range(task.start, task.stop)):
        m = episode_outcome(
            errors[j],
            states[j],
            hold_steps=spec.hold_steps,
            cart_tolerance=spec.cart_tolerance,
            impulse_step=k_imp,
        )
        u = controls[j]
        row = {"cell": task.cell_index, "episode": index}
        row.update({name: task.cell[name] for name in task.cell})
        row.update({f"x0_{n}": float(v) for n, v in zip(names, x0s[j], strict=True)})
        row.update({f"scale_{n}": float(v) for n, v in zip(SCALE_NAMES, scales[j], strict=True)})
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


def _write_csv(path: Path, rows: list[dict]) -> None:
    from swingup.app.output import atomic_open

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    with atomic_open(path, "w") as fh:
        fh.write(buf.getvalue())


# --- planning, running and merging -----------------------------------------------------------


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


def check_spec(spec: SweepSpec) -> SweepSpec:
    """Validate the spec (and every cell's config) before any work starts."""
    counts = {"episodes": spec.episodes, "chunk_size": spec.chunk_size}
    counts["batch_size"] = spec.batch_size
    counts["hold_steps"] = spec.hold_steps
    for name, value in counts.items():
        if not isinstance(value, int) or value < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be a positive integer, got {value}")
    if not isinstance(spec.seed, int) or spec.seed < 0:  # NumPy's seed sequence needs it
        raise ConfigError(f"a sweep's seed must be an integer >= 0, got {spec.seed!r}")
    ranges = {"rate_range": spec.rate_range, "cart_range": spec.cart_range}
    ranges["cart_tolerance"] = spec.cart_tolerance
    for name, value in ranges.items():
        if not (math.isfinite(value) and value >= 0):
            raise ConfigError(f"{name} must be a finite number >= 0, got {value}")
    for name, values in spec.factors.items():
        if not values:
            raise ConfigError(f"factor {name!r} has no values")
    for delta in spec.factors.get("mismatch", []):
        if not (isinstance(delta, int | float) and 0 <= delta < 1):
            raise ConfigError(f"mismatch must be a fraction in [0, 1), got {delta!r}")
    from swingup.app.build import check

    for cell in spec.cells():
        config = check(cell_config(spec, cell))  # the solvers' own settings too
        if spec.hold_steps > config.steps:
            raise ConfigError(
                f"--hold-steps ({spec.hold_steps}) is longer than the episode "
                f"({config.steps} steps); lower it or raise --steps"
            )
    return spec


def _check_no_repeats(spec: SweepSpec) -> None:
    """What a sweep started now must not do (a folder started before may, and still
    resumes): list a factor value twice."""
    for name, values in spec.factors.items():
        repeated = [v for i, v in enumerate(values) if v in values[:i]]
        if repeated:
            raise ConfigError(f"factor {name!r} lists {repeated[0]!r} more than once")


def factor_values(base: Config, key: str, values: list[Any]) -> list[Any]:
    """``values`` of config key ``key`` (as ``--vary`` reads them, strings included) in
    the key's own type, JSON-ready (an infinite number as "inf")."""
    typed = []
    for value in values:
        config = apply_overrides(base, {key: value})
        for part in key.split("."):
            config = getattr(config, part)
        typed.append(jsonable(config))
    return typed


#: Settings of the base config that change the speed only (up to rounding), ignored when
#: a sweep folder is resumed: MPPI's block size (its default became 0, "chosen for the
#: backend", in session 12; folders started before hold 256) and its host threads (which
#: a sweep's scanned episodes never use).
SPEED_ONLY = (("mppi", "rollout_chunk"), ("mppi", "threads"))


def _without_speed_settings(spec: dict) -> dict:
    """A spec dict (``SweepSpec.to_dict``), as it reads back from JSON, with every config
    key its base leaves out at its default (a folder started before a key existed ran with
    that default), without the ``SPEED_ONLY`` settings, and with the values of config-key
    factors in the key's type (folders started before session 21 hold ``--vary``'s values
    as strings)."""
    spec = json.loads(json.dumps(spec))
    try:
        base = apply_overrides(Config(), spec.get("base", {}))
        spec["base"] = json.loads(json.dumps(base.to_dict()))
        for name, values in spec.get("factors", {}).items():
            if name not in FACTOR_KEYS and name != "mismatch":
                spec["factors"][name] = factor_values(base, name, values)
    except (ConfigError, AttributeError, TypeError):
        pass  # a spec this version cannot read: compared as it is
    for section, key in SPEED_ONLY:
        spec.get("base", {}).get(section, {}).pop(key, None)
    return spec


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run (or resume) the sweep into ``out``; return the summary.

    ``progress(done, total)`` counts episodes (finished chunks found on disk count as done).
    """
    from swingup.app.output import prepare_output_dir, write_json

    check_spec(spec)
    out = prepare_output_dir(out)
    spec_path = out / "spec.json"
    if spec_path.exists():
        old = json.loads(spec_path.read_text())
        if _without_speed_settings(old) != _without_speed_settings(spec.to_dict()):
            raise ConfigError(
                f"{str(out)!r} holds a different sweep (spec.json differs); "
                "use a new --out folder to start another sweep"
            )
    else:
        _check_no_repeats(spec)
        write_json(spec_path, spec.to_dict())
    (out / "chunks").mkdir(exist_ok=True)
    tasks = plan_chunks(spec, out)
    total = sum(t.stop - t.start for t in tasks)
    pending = [t for t in tasks if not Path(t.path).exists()]
    done = total - sum(t.stop - t.start for t in pending)
    if progress is not None:
        progress(done, total)
    for finished in _map_chunks(pending, workers):
        done += finished.stop - finished.start
        if progress is not None:
            progress(done, total)
    return merge(spec, out, tasks)


def _map_chunks(tasks: list[ChunkTask], workers: int) -> Iterable[ChunkTask]:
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


def read_rows(paths: Iterable[str | os.PathLike]) -> list[dict[str, str]]:
    rows = []
    for path in paths:
        with open(path, newline="") as fh:
            rows.extend(csv.DictReader(fh))
    return rows


def merge(spec: SweepSpec, out: Path, tasks: list[ChunkTask]) -> dict[str, Any]:
    """Concatenate the chunk files into ``episodes.csv``; write summary and plots."""
    from swingup.app.output import atomic_open, write_json

    rows = read_rows(t.path for t in tasks)
    with atomic_open(out / "episodes.csv", "w") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    summary = summarize(spec, rows)
    with atomic_open(out / "summary.md", "w") as fh:
        fh.write(summary_markdown(summary))
    plot_success_vs_factors(summary, out)
    plot_success_map(spec, rows, out)
    write_json(out / SUMMARY_FILE, summary)
    return summary


def _truthy(value: str) -> bool:
    return value == "True"


def summarize(spec: SweepSpec, rows: list[dict[str, str]]) -> dict[str, Any]:
    """Per cell: success rate with its Wilson interval, steps to goal, effort, failures by
    cause, solver-failure counts, NaN controls and the largest |u| against the limit."""
    cells = []
    for c, cell in enumerate(spec.cells()):
        mine = [r for r in rows if int(r["cell"]) == c]
        n = len(mine)
        wins = sum(_truthy(r["success"]) for r in mine)
        lo, hi = wilson_interval(wins, n)
        steps = [int(r["steps_to_goal"]) for r in mine if r["steps_to_goal"] not in ("", "None")]
        effort = [float(r["control_effort"]) for r in mine]
        up = [r for r in mine if r["up_at_impulse"] == "True"]
        ended = sum(_ended_at_goal(r, spec.cart_tolerance) for r in mine)
        strict = sum(_truthy(r["held_from_first_entry"]) for r in mine)
        entry = {
            "cell": c,
            **jsonable(cell),
            "n": n,
            "successes": wins,
            "success_rate": wins / n if n else None,
            "ci95": [lo, hi],
            "held_from_first_entry": strict,
            "held_from_first_entry_ci95": list(wilson_interval(strict, n)),
            "ended_at_goal": ended,
            "ended_at_goal_ci95": list(wilson_interval(ended, n)),
            "steps_to_goal": _quantiles(steps),
            "control_effort": _quantiles(effort),
            "causes": {k: sum(r["cause"] == k for r in mine) for k in CAUSES},
            "nan_controls": sum(int(r["nan_controls"]) for r in mine),
            "max_abs_u": max((float(r["max_abs_u"]) for r in mine), default=0.0),
            "u_max": float(mine[0]["u_max"]) if mine else None,
        }
        for key in (
            "fallback_steps",
            "diverged_steps",
            "line_search_failed_steps",
            "backward_pass_failed_steps",
            "max_iterations_steps",
        ):
            entry[key] = sum(int(r[key]) for r in mine)
        if up:
            rec = sum(_truthy(r["success"]) for r in up)
            entry["recovery"] = {
                "up_at_impulse": len(up),
                "recovered": rec,
                "rate": rec / len(up),
                "ci95": list(wilson_interval(rec, len(up))),
            }
        cells.append(entry)
    return {
        "episodes_per_cell": spec.episodes,
        "factors": jsonable(spec.factors),
        "cells": cells,
        "total_episodes": len(rows),
        "total_nan_controls": sum(e["nan_controls"] for e in cells),
    }


def _ended_at_goal(row: dict[str, str], cart_tolerance: float) -> bool:
    """The weaker outcome: the row's final state is at the goal, the cart within
    ``cart_tolerance``, whether or not the error left the goal region after first
    reaching it."""
    error, cart = float(row["final_goal_error"]), float(row["final_cart_position"])
    return bool(at_goal(error, cart, cart_tolerance=cart_tolerance))


def _quantiles(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    q = np.percentile(values, [10, 50, 90])
    return {"p10": float(q[0]), "median": float(q[1]), "p90": float(q[2])}


def summary_markdown(summary: dict[str, Any]) -> str:
    """The summary as a Markdown table, one line per cell."""
    factors = list(summary["factors"])
    head = [*factors, "n", "success", "95% CI", "held from 1st entry", "steps to goal (median)"]
    head += ["failures by cause"]
    head += ["solver failures (LS/BP/diverged steps)", "NaN u", "max \\|u\\|"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in summary["cells"]:
        causes = ", ".join(f"{k} {v}" for k, v in e["causes"].items() if v and k != "success")
        steps = e["steps_to_goal"]
        rate = f"{e['successes']}/{e['n']} ({100 * e['success_rate']:.1f} %)"
        if "recovery" in e:
            r = e["recovery"]
            rate += f"; recovered {r['recovered']}/{r['up_at_impulse']} up at the impulse"
        cells = [str(e[f]) for f in factors]
        cells += [
            str(e["n"]),
            rate,
            f"{100 * e['ci95'][0]:.1f}-{100 * e['ci95'][1]:.1f} %",
            f"{e['held_from_first_entry']}/{e['n']}",
            "-" if steps is None else f"{steps['median']:g}",
            causes or "-",
            f"{e['line_search_failed_steps']}/{e['backward_pass_failed_steps']}"
            f"/{e['diverged_steps']}",
            str(e["nan_controls"]),
            f"{e['max_abs_u']:.2f} (limit {e['u_max']:g})",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# --- plots ------------------------------------------------------------------------------------


def plot_success_vs_factors(summary: dict[str, Any], out: Path) -> list[Path]:
    """``success_vs_<factor>.png`` for each numeric factor with several values: success
    rate (Wilson 95 % bars) against the factor, one line per value of the other factors."""
    import matplotlib

    from swingup.app.output import write_figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    factors = summary["factors"]
    for name, values in factors.items():
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        if len(values) < 2 or not numeric or not all(math.isfinite(v) for v in values):
            continue  # no axis for names, lists or an unbounded limit
        others = [f for f in factors if f != name]
        groups: dict[tuple, list[dict]] = {}
        for e in summary["cells"]:
            groups.setdefault(tuple(str(e[f]) for f in others), []).append(e)  # lists too
        fig, ax = plt.subplots(figsize=(6, 4))
        for label, entries in groups.items():
            entries = sorted(entries, key=lambda e: e[name])
            x = [e[name] for e in entries]
            y = np.array([e["success_rate"] for e in entries])
            lo = y - np.array([e["ci95"][0] for e in entries])
            hi = np.array([e["ci95"][1] for e in entries]) - y
            text = ", ".join(f"{f}={v}" for f, v in zip(others, label, strict=True)) or None
            ax.errorbar(
                x, 100 * y, yerr=100 * np.stack([lo, hi]), marker="o", capsize=3, label=text
            )
        ax.set_xlabel(name)
        ax.set_ylabel("success [%] (95 % Wilson interval)")
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
        if len(groups) > 1:
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / f"success_vs_{name}.png"
        write_figure(path, fig)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_success_map(spec: SweepSpec, rows: list[dict[str, str]], out: Path) -> Path:
    """``success_map.png``: each episode's initial (th1, th2), green = success, red =
    failure; one panel per cell."""
    import matplotlib

    from swingup.app.output import write_figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = spec.cells()
    cols = min(3, len(cells))
    rws = math.ceil(len(cells) / cols)
    fig, axes = plt.subplots(rws, cols, figsize=(4 * cols, 3.8 * rws), squeeze=False)
    for ax in axes.flat[len(cells) :]:
        ax.set_visible(False)
    for c, (cell, ax) in enumerate(zip(cells, axes.flat, strict=False)):
        mine = [r for r in rows if int(r["cell"]) == c]
        th1 = np.array([float(r["x0_th1"]) for r in mine])
        th2 = np.array([float(r["x0_th2"]) for r in mine])
        ok = np.array([_truthy(r["success"]) for r in mine], dtype=bool)
        ax.scatter(th1[ok], th2[ok], s=10, c="tab:green", label="success")
        ax.scatter(th1[~ok], th2[~ok], s=30, c="tab:red", marker="x", label="failure")
        ax.set_xlim(-np.pi, np.pi)
        ax.set_ylim(-np.pi, np.pi)
        ax.set_xlabel("initial th1 [rad]")
        ax.set_ylabel("initial th2 [rad]")
        title = ", ".join(f"{k}={v}" for k, v in cell.items()) or "all episodes"
        ax.set_title(f"{title}: {int(ok.sum())}/{ok.size}", fontsize=8)
    axes.flat[0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    path = out / "success_map.png"
    write_figure(path, fig)
    plt.close(fig)
    return path
