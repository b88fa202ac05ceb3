"""``swingup run``: one closed-loop swing-up, its files and its summary table.

The summary flags what must not pass quietly (``run_warnings``): a state that stopped being
finite, a cart position or rate beyond ``RUNAWAY_STATE`` (the loop ran away), and a
controller that fell back to its previous plan on more than half of the steps.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from swingup.app.cli.common import (
    Command,
    ConfigOpt,
    ControllerOpt,
    HorizonOpt,
    PlantOpt,
    PresetOpt,
    SeedOpt,
    SetOpt,
    StepsOpt,
    SystemOpt,
    UMaxOpt,
    X0Opt,
    app,
    enable_compilation_cache,
    user_errors,
)
from swingup.app.cli.console import print_table, spinner, step_progress
from swingup.app.cli.resolve import checked_config, resolve_config, run_flags
from swingup.app.config import DEFAULT_SYSTEM, Config
from swingup.app.output import (
    check_output_file,
    default_dir,
    output_dir,
    prepare_output_dir,
    removed_if_failed,
)
from swingup.systems import named_system


def _fmt(value: Any, spec: str = ".3g", unit: str = "", scale: float = 1.0) -> str:
    """``value * scale`` in format ``spec``; "-" if missing or not finite; a fixed-point
    spec falls back to 3 significant digits for |value| >= 1e6 (no 40-digit numbers)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    value = value * scale
    if spec.endswith("f") and abs(value) >= 1e6:
        spec = ".3g"
    return f"{value:{spec}}{unit}"


#: A cart position, velocity or angular rate beyond this (m, m/s, rad/s) means the closed
#: loop ran away.
RUNAWAY_STATE = 1e3


def summary_rows(metrics: dict[str, Any]) -> list[tuple[str, str]]:
    """(label, value) rows of the run summary table."""
    m = metrics
    dt = m.get("dt")
    reached = m.get("steps_to_goal")
    if reached is None:
        goal = "not reached"
    else:
        goal = f"{reached}" + (f" ({reached * dt:.2f} s)" if dt else "")
    cart = named_system(m.get("system", DEFAULT_SYSTEM)).make().base == "cart"
    unit = "N" if cart else "N m"
    rows = [
        ("steps to goal (error < 0.2)", goal),
        ("stayed at goal", "yes" if m.get("stayed_at_goal") else "no"),
        ("final goal error", _fmt(m.get("final_goal_error"), ".3g")),
        ("final cart position", _fmt(m.get("final_cart_position"), ".3f", " m")),
        ("max |u|", _fmt(m.get("max_abs_u"), ".1f", f" {unit}")),
        ("control effort (sum u^2 dt)", _fmt(m.get("control_effort"), ".1f", f" {unit}^2 s")),
        ("median solve time", _fmt(m.get("solve_time_median_s"), ".3f", " ms", 1e3)),
        ("first-5 mean solve time", _fmt(m.get("solve_time_first5_mean_s"), ".3f", " ms", 1e3)),
        ("compile time", _fmt(m.get("compile_time_s"), ".2f", " s")),
        ("median iterations", _fmt(m.get("iterations_median"), "g")),
        ("fallback steps", str(m.get("fallback_steps", "-"))),
    ]
    return rows if cart else [row for row in rows if row[0] != "final cart position"]


def run_warnings(metrics: dict[str, Any]) -> list[str]:
    """What a run's summary must not let pass quietly: states that stopped being finite or
    ran away, and a controller that fell back on most steps."""
    warnings = []
    bad, steps = metrics.get("first_nonfinite_state_step"), metrics.get("steps") or 0
    largest = metrics.get("max_abs_position_or_rate")
    if bad is not None:
        warnings.append(
            f"WARNING: the state is not finite from step {bad} on: the closed loop diverged "
            "(check dt, the cost weights and the model)"
        )
    elif largest is not None and largest > RUNAWAY_STATE:
        warnings.append(
            f"WARNING: the cart's position or a velocity reached {largest:.3g} (m, m/s or "
            "rad/s): the closed loop ran away (check dt, the cost weights and the model)"
        )
    fallback = metrics.get("fallback_steps") or 0
    if steps and fallback > steps / 2:
        counts = ", ".join(f"{k} {v}" for k, v in (metrics.get("status_counts") or {}).items())
        warnings.append(
            f"WARNING: {fallback} of {steps} steps fell back to the previous plan ({counts})"
        )
    return warnings


@app.command(cls=Command)
def run(
    system: SystemOpt = None,
    preset: PresetOpt = None,
    controller: ControllerOpt = None,
    x0: X0Opt = None,
    steps: StepsOpt = None,
    seed: SeedOpt = None,
    horizon: HorizonOpt = None,
    u_max: UMaxOpt = None,
    plant: PlantOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Output folder.", show_default="runs/PRESET-CONTROLLER-TIME"
        ),
    ] = None,
    animate: Annotated[
        Path | None,
        typer.Option("--animate", help="Also write an animation of the run: FILE.gif or FILE.mp4."),
    ] = None,
) -> None:
    """Simulate a closed-loop swing-up and save its results.

    Writes metrics.json, trajectory.npz, config.json and states.png into the output folder
    and prints a summary.  Config precedence: preset < --config < --set < flags.
    """
    with user_errors():
        flags = run_flags(controller, x0, steps, seed, horizon, u_max, plant)
        cfg = checked_config(resolve_config(preset, config, set_, flags, system=system))
        default = default_dir(f"{cfg.preset}-{cfg.controller}")
        with removed_if_failed(*([] if animate is None else [animate.parent])):
            if animate is not None:
                from swingup.app.animation import check_animation_path

                check_output_file(check_animation_path(animate), "animation file")
            with output_dir(out, default) as out_dir:
                enable_compilation_cache()
                from swingup.app.runner import run as run_config

                t0 = time.perf_counter()
                with step_progress(cfg.steps) as progress:
                    result = run_config(cfg, progress)
                wall = time.perf_counter() - t0
                result.metrics["wall_time_s"] = wall
                result.save(out_dir)
            if animate is not None:
                _write_run_animation(animate, cfg, result)
        steps_text = f"{cfg.steps} step{'' if cfg.steps == 1 else 's'}"
        title = f"{cfg.preset} / {cfg.controller}: {steps_text} of {cfg.dt:g} s"
        print_table(title, summary_rows(result.metrics) + [("wall time", f"{wall:.1f} s")])
        for warning in run_warnings(result.metrics):
            typer.echo(warning, err=True)
        typer.echo(f"results: {out_dir}")


def _write_run_animation(path: Path, cfg: Config, result) -> None:
    from swingup.app.animation import write_animation
    from swingup.app.build import build_model

    prepare_output_dir(path.parent if str(path.parent) else Path("."))
    tr = result.trajectory
    with spinner(f"writing {path}"):
        write_animation(
            path, build_model(cfg), tr.states, tr.controls, cfg.dt,
            title=f"{cfg.preset} / {cfg.controller}",
        )  # fmt: skip
    typer.echo(f"animation: {path}")
