"""``swingup presets`` (list the presets, or print one) and ``swingup show-config`` (the
resolved and checked config of ``swingup run``'s options), as TOML or JSON."""

from __future__ import annotations

import json
from typing import Annotated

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
    user_errors,
)
from swingup.app.cli.resolve import checked_config, resolve_config, run_flags
from swingup.app.config import Config
from swingup.app.presets import PRESETS, get_preset
from swingup.app.toml_out import config_to_toml
from swingup.errors import ConfigError

PRESET_SUMMARIES = {
    "default": "our recommendation: 2 s horizon, 30 N limit, cos-angle cost, accurate plant",
    "paper": "the paper authors' pendulum and settings exactly (semi-implicit Euler, H = 10)",
    "bogdanov": "the heavier Bogdanov (2004) pendulum, RK4, otherwise as 'paper'",
    "gymnasium": "Gymnasium's MuJoCo double pendulum as the plant, our model identified to it",
    "cart-pole": "the cart-pole's (--system cart-pole)",
    "cart-triple-pendulum": "the cart triple pendulum's on a +-0.8 m rail (--system ...)",
    "acrobot": "the acrobot's: |u| <= 8 N m at the elbow, 2 s horizon (--system acrobot)",
    "pendubot": "the pendubot's: |u| <= 10 N m at the shoulder (--system pendubot)",
    "pendulum": "Gymnasium's pendulum, |u| <= 2 N m, pumping swings (--system pendulum)",
}


FormatOpt = Annotated[str, typer.Option("--format", "-f", help="toml or json.")]


def _dump(config: Config, fmt: str) -> str:
    if fmt == "json":
        return json.dumps(config.to_dict(), indent=2)
    if fmt == "toml":
        return config_to_toml(config)
    raise ConfigError(f"unknown format {fmt!r}; choose toml or json")


@app.command(cls=Command)
def presets(
    name: Annotated[str | None, typer.Argument(help="Print this preset's full config.")] = None,
    fmt: FormatOpt = "toml",
) -> None:
    """List the presets, or print one as a config file to copy and edit."""
    with user_errors():
        if name is None:
            width = max(map(len, PRESETS))
            for key, factory in PRESETS.items():
                doc = (factory.__doc__ or "").strip().splitlines()
                summary = PRESET_SUMMARIES.get(key) or (doc[0] if doc else "")
                typer.echo(f"{key:<{width}}  {summary}")
            return
        typer.echo(_dump(get_preset(name), fmt))


@app.command("show-config", cls=Command)
def show_config(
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
    fmt: FormatOpt = "toml",
) -> None:
    """Print the resolved and checked config (the options of `run`) as TOML or JSON."""
    with user_errors():
        flags = run_flags(controller, x0, steps, seed, horizon, u_max, plant)
        cfg = resolve_config(preset, config, set_, flags, system=system)
        # a MuJoCo plant needs its extra; what it is given is checked by validate
        typer.echo(_dump(checked_config(cfg, plant=cfg.plant.engine == "swingup"), fmt))
