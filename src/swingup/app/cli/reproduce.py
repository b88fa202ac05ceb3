"""``swingup reproduce`` (rerun the paper's section III) and ``swingup plot`` (rebuild a
reproduce folder's tables, figures and report from its raw.npz and config.json)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from swingup.app.cli.common import (
    Command,
    ConfigOpt,
    SeedOpt,
    SetOpt,
    StepsOpt,
    app,
    enable_compilation_cache,
    flag,
    user_errors,
)
from swingup.app.cli.console import print_table, spinner, step_progress
from swingup.app.cli.resolve import resolve_config
from swingup.app.config import CONTROLLERS
from swingup.app.output import default_dir, output_dir
from swingup.app.presets import PRESETS
from swingup.errors import ConfigError


def _int_list(text: str, name: str) -> tuple[int, ...]:
    """``"10,40"`` -> (10, 40); ``""`` -> ()."""
    if not text.strip():
        return ()
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(
            f"{name} expects comma-separated integers, e.g. 10,40, got {text!r}"
        ) from None


@app.command(cls=Command)
def reproduce(
    preset: Annotated[
        str | None,
        typer.Option("--preset", "-p", help=f"One of {', '.join(PRESETS)}.", show_default="paper"),
    ] = None,
    runs: Annotated[int, typer.Option("--runs", "-r", help="Runs per controller and start.")] = 10,
    steps: StepsOpt = None,
    typo: Annotated[
        bool, flag("--typo", help="Use the paper's printed (wrong) gravity term.")
    ] = False,
    controllers: Annotated[
        str, typer.Option("--controllers", help=f"Comma-separated, from {','.join(CONTROLLERS)}.")
    ] = ",".join(CONTROLLERS),
    batched: Annotated[
        bool,
        flag(
            "--batched",
            help="Simulate all runs of a controller in one vmap-ed call (pays off on many "
            "cores or an accelerator; on a 2-core CPU the default, every run timed, is faster).",
        ),
    ] = False,
    timed_runs: Annotated[
        int | None,
        typer.Option("--timed-runs", help="With --batched: runs per start also timed."),
    ] = None,
    horizons: Annotated[
        str | None,
        typer.Option(
            "--horizons",
            help="Horizons of the DDP stability study ('' to skip).",
            show_default="10,40",
        ),
    ] = None,
    seed: SeedOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    animations: Annotated[
        bool, flag("--animations/--no-animations", help="Write the GIFs.")
    ] = True,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Output folder.", show_default="runs/reproduce-PRESET-TIME"
        ),
    ] = None,
) -> None:
    """Rerun the paper's section III: Table I, convergence, figures 2-5, GIFs, report.md.

    DDP, iLQR and MPPI from the three initial states of eq. (14), --runs seeds each.
    Writes raw.npz and config.json too; `swingup plot DIR` rebuilds the rest from them.
    """
    with user_errors():
        flags = dict(seed=seed, steps=steps)
        if typo:
            flags["model.gravity_typo"] = True
        cfg = resolve_config(preset, config, set_, flags, default_preset="paper")
        names = tuple(c.strip() for c in controllers.split(",") if c.strip())
        study = None if horizons is None else _int_list(horizons, "--horizons")
        default = default_dir(f"reproduce-{cfg.preset}{'-typo' if typo else ''}")
        with output_dir(out, default) as out_dir:
            enable_compilation_cache()
            from swingup.app import reproduce as rep

            t0 = time.perf_counter()
            with step_progress(1) as progress:

                def report(text: str, done: int, total: int) -> None:
                    progress(done, total, text)

                raw = rep.reproduce(
                    cfg, runs=runs, timed_runs=timed_runs, controllers=names, batched=batched,
                    progress=report,
                    **({} if study is None else {"horizons": study}),
                )  # fmt: skip
                rep.save(out_dir, raw, cfg, animations=animations, progress=report)
            wall = time.perf_counter() - t0
        _print_reproduce_summary(out_dir, raw)
        typer.echo(f"wall time: {wall:.1f} s (experiment {float(raw['wall_time_s']):.1f} s)")
        typer.echo(f"report: {out_dir / 'report.md'}")


def _print_reproduce_summary(out_dir: Path, raw) -> None:
    from swingup.app import reproduce as rep

    rows = [(row["controller"], f"{1e3 * row['first5_mean_s']:.3g} ms / "
             f"{1e3 * row['all_mean_s']:.3g} ms (compile {row['compile_s']:.1f} s)")
            for row in rep.table1(raw)]  # fmt: skip
    print_table("Table I: time per MPC step, first 5 / all steps", rows)
    claims = [(c["claim"], c["verdict"]) for c in rep.verdicts(raw)]
    print_table("The paper's claims", claims)


@app.command(cls=Command)
def plot(
    folder: Annotated[Path, typer.Argument(help="A folder written by `swingup reproduce`.")],
    animations: Annotated[
        bool, flag("--animations/--no-animations", help="Write the GIFs.")
    ] = True,
) -> None:
    """Rebuild a reproduce folder's tables, figures, GIFs and report.md.

    From its raw.npz and config.json alone, without rerunning anything."""
    with user_errors():
        from swingup.app import reproduce as rep

        raw, cfg = rep.load(folder)
        with spinner("plotting"):
            rep.write_outputs(folder, raw, cfg, animations=animations)
        _print_reproduce_summary(folder, raw)
        typer.echo(f"report: {folder / 'report.md'}")
