"""``swingup sweep``: many closed-loop episodes over random initial states and a grid of
factors, resumable in its output folder.

Each factor is a comma list (``--mismatch 0,0.1``) or, for any config key, ``--vary
KEY=V1,V2``; a list-valued key separates its values with ``;`` (``--vary
'cost.Q=1,1,1,1,1,1;10,1,10,1,10,1'``).  The grid is their Cartesian product.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swingup.app.cli.common import (
    EXIT_INTERRUPTED,
    Command,
    ConfigOpt,
    PresetOpt,
    SeedOpt,
    SetOpt,
    StepsOpt,
    SystemOpt,
    app,
    enable_compilation_cache,
    user_errors,
)
from swingup.app.cli.console import step_progress
from swingup.app.cli.resolve import PRESET_IS_NOT_A_SETTING, parse_numbers, resolve_config
from swingup.app.config import CONTROLLERS, parse_assignment
from swingup.app.output import default_dir, output_dir
from swingup.errors import ConfigError


def _number_list(text: str | None, name: str, allow_inf: bool = False) -> list[float] | None:
    if text is None:
        return None
    return parse_numbers(text, name, len(text.split(",")), allow_inf=allow_inf)


def _dotted(tree: dict, key: str):
    """The value at dotted ``key`` of a nested dict, or None where there is none."""
    for part in key.split("."):
        if not isinstance(tree, dict) or part not in tree:
            return None
        tree = tree[part]
    return tree


@app.command(cls=Command)
def sweep(
    system: SystemOpt = None,
    preset: PresetOpt = None,
    controller: Annotated[
        str | None,
        typer.Option("--controller", "-c", help=f"Comma list of {', '.join(CONTROLLERS)}."),
    ] = None,
    episodes: Annotated[int, typer.Option("--episodes", "-e", help="Episodes per cell.")] = 100,
    steps: StepsOpt = None,
    seed: SeedOpt = None,
    mismatch: Annotated[
        str | None,
        typer.Option(
            "--mismatch", help="Comma list of delta: each plant mass/length x U(1-delta, 1+delta)."
        ),
    ] = None,
    noise: Annotated[
        str | None, typer.Option("--noise", help="Comma list of measurement noise sigma (SI).")
    ] = None,
    impulse: Annotated[
        str | None, typer.Option("--impulse", help="Comma list of cart impulses [N s].")
    ] = None,
    impulse_step: Annotated[
        int | None, typer.Option("--impulse-step", help="Control step of the impulse.")
    ] = None,
    u_max: Annotated[
        str | None,
        typer.Option("--u-max", help="Comma list of force limits [N] (controller and actuator)."),
    ] = None,
    force_noise: Annotated[
        str | None, typer.Option("--force-noise", help="Comma list of force noise sigma [N].")
    ] = None,
    vary: Annotated[
        list[str] | None,
        typer.Option(
            "--vary",
            help="Sweep any config key: KEY=V1,V2,... or, for a list-valued key, "
            "KEY='A1,A2;B1,B2' (repeatable).",
        ),
    ] = None,
    hold_steps: Annotated[
        int,
        typer.Option(
            "--hold-steps",
            help="Success: goal error < 0.2 held over at least the last this many steps.",
        ),
    ] = 40,
    chunk_size: Annotated[
        int, typer.Option("--chunk-size", help="Episodes per compiled chunk (bounds memory).")
    ] = 16,
    batch_size: Annotated[
        int,
        typer.Option(
            "--batch-size",
            help="Episodes of a chunk run side by side under vmap (1: one by one, best for "
            "DDP/iLQR, whose iteration loop would wait for the slowest episode).",
        ),
    ] = 1,
    workers: Annotated[
        int, typer.Option("--workers", "-j", help="Chunks run in this many processes.")
    ] = 1,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Output folder; an interrupted sweep resumes when rerun with the same one.",
            show_default="runs/sweep-PRESET-TIME",
        ),
    ] = None,
) -> None:
    """Run many closed-loop episodes over random initial states and a grid of factors.

    Writes episodes.csv (one row per episode), summary.json/summary.md (success rates with
    95 % intervals, failures by cause), success_vs_FACTOR.png and success_map.png.
    """
    with user_errors():
        flags = dict(steps=steps, seed=seed)
        if impulse_step is not None:
            flags["plant.impulse_step"] = impulse_step
        cfg = resolve_config(preset, config, set_, flags, system=system)
        from swingup.app.sweep import SweepSpec, factor_values, run_sweep

        if workers < 1:
            raise ConfigError(f"--workers must be a positive integer, got {workers}")
        factors: dict[str, list] = {}
        if controller is not None:
            factors["controller"] = [c.strip() for c in controller.split(",")]
        numbers = {
            "mismatch": mismatch,
            "noise": noise,
            "impulse": impulse,
            "u_max": u_max,
            "force_noise": force_noise,
        }
        for name, text in numbers.items():
            values = _number_list(text, "--" + name.replace("_", "-"), name == "u_max")
            if values is not None:
                factors[name] = values
        base = cfg.to_dict()
        for item in vary or []:
            key, value = parse_assignment(item, "--vary")
            if key == "preset":
                raise ConfigError(PRESET_IS_NOT_A_SETTING)
            if key in numbers:  # a named factor, as its own flag would give it
                factors[key] = _number_list(value, f"--vary {key}", key == "u_max")
                continue
            list_valued = isinstance(_dotted(base, key), list)
            separator = ";" if list_valued or ";" in value else ","  # ';' between list values
            items = [v.strip() for v in value.split(separator) if v.strip()]
            factors[key] = factor_values(cfg, key, items)  # numbers for a numeric key
        spec = SweepSpec(
            base=base,
            factors=factors,
            episodes=episodes,
            seed=cfg.seed,
            chunk_size=chunk_size,
            batch_size=batch_size,
            hold_steps=hold_steps,
        )
        default = default_dir(f"sweep-{cfg.preset}")
        with output_dir(out, default) as out_dir:
            enable_compilation_cache()
            done = [0, 0]

            def progress(d: int, t: int) -> None:
                done[:] = [d, t]
                update(d, t)

            try:
                with step_progress(episodes) as update:
                    summary = run_sweep(spec, out_dir, workers=workers, progress=progress)
            except KeyboardInterrupt:
                typer.echo(
                    f"interrupted: {done[0]}/{done[1]} episodes kept in {out_dir}/chunks; "
                    "rerun the same command to resume (no summary was written)",
                    err=True,
                )
                raise typer.Exit(EXIT_INTERRUPTED) from None
        from swingup.app.sweep import summary_markdown

        typer.echo(summary_markdown(summary), nl=False)
        typer.echo(f"results: {out_dir}")
