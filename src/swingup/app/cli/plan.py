"""``swingup plan``: an open-loop swing-up plan (multi-start iLQR) and its files."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from swingup.app.cli.common import (
    Command,
    ConfigOpt,
    PresetOpt,
    SetOpt,
    SystemOpt,
    UMaxOpt,
    X0Opt,
    app,
    enable_compilation_cache,
    flag,
    user_errors,
)
from swingup.app.cli.console import print_table, spinner
from swingup.app.cli.resolve import resolve_config
from swingup.app.output import default_dir, output_dir
from swingup.errors import ConfigError


@app.command(cls=Command)
def plan(
    system: SystemOpt = None,
    preset: PresetOpt = None,
    x0: X0Opt = None,
    horizon: Annotated[
        int | None,
        typer.Option(
            "--horizon",
            "-H",
            help="Planning horizon N (steps); the MPC seed keeps the config's own horizon.",
            show_default="the config's horizon",
        ),
    ] = None,
    q: Annotated[
        str | None, typer.Option("--Q", help="State weights q1,...,q6 (diagonal of Q).")
    ] = None,
    r: Annotated[float | None, typer.Option("--R", help="Control weight R.")] = None,
    terminal_scale: Annotated[
        float | None, typer.Option("--terminal-scale", help="Terminal cost = scale * e^T Q e.")
    ] = None,
    u_max: UMaxOpt = None,
    guesses: Annotated[
        str,
        typer.Option("--guesses", help="Initial guesses to try: any of zeros,random,mpc."),
    ] = "zeros,random,mpc",
    polish: Annotated[
        bool, flag("--polish/--no-polish", help="Refine the best plan with full DDP.")
    ] = False,
    max_iterations: Annotated[
        int, typer.Option("--max-iterations", help="iLQR iteration cap per guess.")
    ] = 500,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Output folder.", show_default="runs/plan-PRESET-TIME"),
    ] = None,
) -> None:
    """Optimise an open-loop swing-up plan (multi-start iLQR).

    Tries each initial guess, keeps the cheapest plan and writes plan.npz, plan.json,
    config.json and plan.png.  The cost is the config's: sum e'Qe + R u^2 over N steps plus
    terminal_scale * e'Qe at the end.
    """
    with user_errors():
        flags = {"cost.Q": q, "cost.R": r, "cost.terminal_scale": terminal_scale}
        flags.update(x0=x0, u_max=u_max)
        cfg = resolve_config(preset, config, set_, flags, system=system)
        from swingup.app.planning import GUESSES

        names = [g.strip() for g in guesses.split(",") if g.strip()]
        unknown = [g for g in names if g not in GUESSES]
        if unknown or not names:
            what = f"unknown initial guess {unknown[0]!r}" if unknown else "no initial guess"
            raise ConfigError(f"--guesses: {what}; choose from {','.join(GUESSES)}")
        if horizon is not None and horizon < 1:
            raise ConfigError(f"--horizon must be a positive integer, got {horizon}")
        if max_iterations < 1:
            raise ConfigError(f"--max-iterations must be a positive integer, got {max_iterations}")
        default = default_dir(f"plan-{cfg.preset}")
        with output_dir(out, default) as out_dir:
            enable_compilation_cache()
            from swingup.app.planning import plan as plan_config
            from swingup.app.planning import save_plan

            t0 = time.perf_counter()
            with spinner("planning (the first call compiles the solvers)"):
                result = plan_config(
                    cfg,
                    horizon=horizon,
                    guesses=names,
                    polish=polish,
                    max_iterations=max_iterations,
                )
            wall = time.perf_counter() - t0
            result.details["wall_time_s"] = wall
            save_plan(result, out_dir)
        rows = [
            (f"{name}{'  <- best' if name == result.initial_guess else ''}", f"{cost:.4f}")
            for name, cost in result.candidates.items()
        ]
        print_table(f"iLQR cost from each initial guess, N = {result.horizon}:", rows)
        polished = ", polished with DDP" if result.polished else ""
        typer.echo(
            f"cost J = {result.cost:.4f} (initial guess: {result.initial_guess}{polished}; "
            f"{result.iterations} iterations; {result.status.name}; {wall:.1f} s)"
        )
        summary = json.loads((out_dir / "plan.json").read_text())
        if not summary["ends_at_goal"]:
            typer.echo(
                f"WARNING: the plan ends away from the goal (goal error "
                f"{summary['final_goal_error']:.3g}): {result.status.name} means a stationary "
                "point of the cost, not a swing-up (try other --guesses, a longer --horizon or "
                "a larger --u-max)",
                err=True,
            )
        typer.echo(f"results: {out_dir}")
