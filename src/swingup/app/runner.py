"""One closed-loop run from a ``Config``: build, simulate (timed), measure, save.

    from swingup.app.presets import get_preset
    from swingup.app.runner import run

    result = run(get_preset("paper"))
    result.metrics["steps_to_goal"], result.metrics["solve_time_median_s"]
    result.save("runs/paper-ddp")          # metrics.json, trajectory.npz, config.json, states.png

The run uses ``simulate_timed``: the controller step is compiled (and timed) once, then
each step is timed after ``block_until_ready``, so ``solve_time`` holds per-step compute
times and ``compile_time_s`` the start-up cost apart.

``RunResult.save`` writes each file atomically (``swingup.app.output``), so an interrupted
save never leaves a truncated file under a final name; ``metrics.json`` is written last,
so its presence marks a complete run folder.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app.build import build_controller, build_model, build_plant
from swingup.app.config import Config
from swingup.app.output import prepare_output_dir, write_figure, write_json, write_npz, writing
from swingup.metrics import episode_metrics, goal_error
from swingup.sim import ClosedLoop, simulate_timed
from swingup.status import Status

#: Files of a complete run folder, in the order they are written (metrics.json last).
RUN_FILES = ("trajectory.npz", "config.json", "states.png", "metrics.json")

Progress = Callable[[int, int], None]


@dataclass
class RunResult:
    """The outcome of ``run``: resolved config, trajectory (``ClosedLoop``) and metrics."""

    config: Config
    trajectory: ClosedLoop
    metrics: dict[str, Any]
    goal_error: np.ndarray = field(repr=False)  # (N+1,) goal error of each state (the task's)

    def to_pandas(self):
        """One row per state (N+1 rows): t, the states, and the step's u, goal_error,
        solve_time, iterations, status and fallback (the last row, the final state, has no step:
        NaN / missing there).  Needs pandas (the ``swingup[pandas]`` extra)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "RunResult.to_pandas needs pandas; run `pip install 'swingup[pandas]'` "
                "(or pip install pandas)"
            ) from None
        tr = self.trajectory

        def per_step(values, fill=np.nan):
            values = np.asarray(values, dtype=float)
            return np.concatenate([values, [fill]])

        data: dict[str, Any] = {"t": np.asarray(tr.t)}
        states = np.asarray(tr.states)
        for i, name in enumerate(build_model(self.config).state_names):
            data[name] = states[:, i]
        data["u"] = per_step(np.asarray(tr.controls)[:, 0])
        data["goal_error"] = self.goal_error
        data["solve_time"] = per_step(tr.solve_time)
        data["iterations"] = pd.array([*map(int, np.asarray(tr.info.iterations)), None], "Int64")
        names = [Status(int(s)).name for s in np.asarray(tr.info.status)]
        data["status"] = pd.Series([*names, None], dtype="object")
        data["fallback"] = pd.array([*map(bool, np.asarray(tr.info.fallback)), None], "boolean")
        return pd.DataFrame(data)

    def plot(self, title: str | None = None):
        """The state figure (``swingup.app.plots.plot_states``)."""
        from swingup.app.plots import plot_states

        tr = self.trajectory
        if title is None:
            title = _title(self.config, self.metrics)
        return plot_states(
            tr.t,
            tr.states,
            tr.controls,
            self.goal_error,
            title=title,
            u_max=self.config.u_max,
            system=build_model(self.config),
        )

    def save(self, out_dir: str | os.PathLike) -> Path:
        """Write ``RUN_FILES`` into ``out_dir`` (created if needed); return its path."""
        out = prepare_output_dir(out_dir)
        tr = self.trajectory
        arrays = {
            "t": np.asarray(tr.t, dtype=float),
            "states": np.asarray(tr.states, dtype=float),
            "controls": np.asarray(tr.controls, dtype=float),
            "goal_error": np.asarray(self.goal_error, dtype=float),
            "solve_time": np.asarray(tr.solve_time, dtype=float),
            "iterations": np.asarray(tr.info.iterations, dtype=np.int64),
            "status": np.asarray(tr.info.status, dtype=np.int64),
            "fallback": np.asarray(tr.info.fallback, dtype=bool),
            "plan_cost": np.asarray(tr.info.cost, dtype=float),
            "effective_samples": np.asarray(tr.info.effective_samples, dtype=float),
        }
        with writing(out):
            write_npz(out / "trajectory.npz", arrays)
            write_json(out / "config.json", self.config.to_dict())
            write_figure(out / "states.png", self.plot())
            write_json(out / "metrics.json", self.metrics)
        return out


def run(config: Config, progress: Progress | None = None) -> RunResult:
    """Simulate ``config.steps`` closed-loop steps of ``config.controller`` from ``config.x0``.

    ``progress(done, total)`` is called after each step (``done`` = 1..total).  The PRNG
    key is ``jax.random.key(config.seed)``.  Raises ``ConfigError`` for invalid settings.
    """
    controller = build_controller(config)  # validates the config first
    plant = build_plant(config)
    x0 = jnp.asarray(config.x0, dtype=float)
    on_step = None
    if progress is not None:
        total = config.steps

        def on_step(k: int) -> None:
            progress(k + 1, total)

    trajectory = simulate_timed(
        controller, plant, x0, config.steps, jax.random.key(config.seed), on_step=on_step
    )
    task = build_model(config).task
    errors = np.asarray(goal_error(trajectory.states, np.asarray(config.cost.target), task))
    metrics = compute_metrics(config, trajectory)
    return RunResult(config, trajectory, metrics, errors)


def compute_metrics(config: Config, trajectory: ClosedLoop) -> dict[str, Any]:
    """``episode_metrics`` plus timings, iterations and fallbacks of a timed run."""
    tr = trajectory
    model = build_model(config)
    metrics = episode_metrics(
        tr.states, tr.controls, config.dt, target=np.asarray(config.cost.target), task=model.task
    )
    times = np.asarray(tr.solve_time, dtype=float)
    iterations = np.asarray(tr.info.iterations)
    states = np.asarray(tr.states, dtype=float)
    bad = np.flatnonzero(~np.all(np.isfinite(states), axis=1))
    # the cart and the rates: the angles are not wrapped, a spinning pendulum grows them
    moving = states[:, [i for i in range(model.state_dim) if i not in model.angle_indices]]
    moving = np.abs(moving[np.isfinite(moving)])
    statuses = [Status(int(s)).name for s in np.asarray(tr.info.status)]
    metrics.update(
        solve_time_median_s=_float(np.median(times)) if times.size else None,
        solve_time_first5_mean_s=_float(np.mean(times[:5])) if times.size else None,
        solve_time_max_s=_float(np.max(times)) if times.size else None,
        compile_time_s=_float(tr.compile_time),
        iterations_median=(
            None
            if config.controller == "mppi" or not iterations.size
            else _float(np.median(iterations))
        ),
        fallback_steps=int(np.sum(np.asarray(tr.info.fallback))),
        first_nonfinite_state_step=int(bad[0]) if bad.size else None,
        max_abs_position_or_rate=float(moving.max()) if moving.size else None,
        status_counts={name: statuses.count(name) for name in dict.fromkeys(statuses)},
        controller=config.controller,
        preset=config.preset,
        system=config.system,
        steps=int(config.steps),
        dt=float(config.dt),
    )
    return metrics


def _float(value) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _title(config: Config, metrics: dict[str, Any]) -> str:
    x0 = ", ".join(f"{v:.3g}" for v in config.x0)
    reached = metrics.get("steps_to_goal")
    outcome = f"goal at step {reached}" if reached is not None else "goal not reached"
    return f"{config.preset} / {config.controller} from x0 = [{x0}]: {outcome}"
