"""A command's config from its inputs: preset < ``--config`` TOML file < ``--set KEY=VALUE``
< dedicated flags (``--controller``, ``--x0``, ...), later winning; then validated, and
checked by building what the command will build.

Comma-separated number lists (``--x0=-0.1,0,3.1,0,3.1,0``, ``--Q``, a sweep's factor values)
are parsed here too; every bad input is a ``ConfigError`` with a one-line message.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from swingup.app.config import Config, apply_overrides, load_toml, parse_assignment
from swingup.app.config import validate as validate_config
from swingup.app.presets import get_preset, system_preset
from swingup.errors import ConfigError
from swingup.systems import named_system


def parse_numbers(
    text: str, name: str, count: int, labels: str = "", allow_inf: bool = False
) -> list[float]:
    """``"a,b,c"`` -> floats, exactly ``count`` finite ones (``allow_inf``: or +inf), else
    ConfigError."""
    items = [s.strip() for s in text.split(",")]
    hint = f" ({labels})" if labels else ""
    try:
        values = [float(s) for s in items]
    except ValueError:
        raise ConfigError(
            f"{name} expects {count} comma-separated numbers{hint}, got {text!r}"
        ) from None
    if len(values) != count:
        raise ConfigError(
            f"{name} expects {count} comma-separated numbers{hint}, got {len(values)}: {text!r}"
        )
    if not all(math.isfinite(v) or (allow_inf and v == math.inf) for v in values):
        kind = "finite numbers or inf" if allow_inf else "finite numbers"
        raise ConfigError(f"{name} values must be {kind}, got {text!r}")
    return values


PRESET_IS_NOT_A_SETTING = (
    "preset names the base settings, it is not one of them: choose it with --preset NAME "
    "(or sweep over presets with one command per preset)"
)
SYSTEM_IS_NOT_A_SETTING = (
    "system comes with the preset, it is not a setting: choose it with --system NAME "
    "(which takes that system's preset; see `swingup systems`)"
)


def resolve_config(
    preset: str | None = None,
    config_file: Path | None = None,
    sets: list[str] | None = None,
    flags: dict[str, Any] | None = None,
    default_preset: str = "default",
    system: str | None = None,
) -> Config:
    """preset < TOML file < ``--set`` < dedicated flags; validated.

    The base preset is ``--preset``, else the TOML file's top-level ``preset = "NAME"``,
    else the recommended preset of ``system`` (``--system``, else the file's ``system =
    "NAME"``), else ``default_preset``.  A file that names another preset than
    ``--preset``, or a preset of another system than ``system``, is an error: its values
    would silently replace the preset's under the preset's name.  ``flags["x0"]`` may be
    the text of ``--x0``, read with the system's number of states.
    """
    data: dict[str, Any] = {}
    if config_file is not None:
        data = dict(load_toml(config_file))
    file_system = data.pop("system", None)
    if file_system is not None and system is not None and file_system != system:
        raise ConfigError(
            f"--system {system} conflicts with system = {file_system!r} in config file "
            f"{str(config_file)!r}: drop --system, or change the file's system line"
        )
    system = system or file_system
    if system is not None:
        named_system(system)  # an unknown name: the list of systems
    file_preset = data.pop("preset", None)
    if file_preset is not None and not isinstance(file_preset, str):
        raise ConfigError(f"config file {str(config_file)!r}: preset must be a string")
    if preset is not None and file_preset is not None and preset != file_preset:
        raise ConfigError(
            f"--preset {preset} conflicts with preset = {file_preset!r} in config file "
            f"{str(config_file)!r}: drop --preset, or change or remove the file's preset line"
        )
    base = preset or file_preset or (system_preset(system) if system else default_preset)
    try:
        config = get_preset(base)
    except ConfigError as err:
        if preset is None and file_preset is not None:
            raise ConfigError(f"config file {str(config_file)!r}: {err}") from None
        raise
    if system is not None and config.system != system:
        raise ConfigError(
            f"preset {base!r} is for the {config.system}, not the {system}: drop --preset "
            f"(--system {system} takes its own preset, {system_preset(system)!r})"
        )
    if data:
        try:
            config = apply_overrides(config, data)
        except ConfigError as err:
            raise ConfigError(f"config file {str(config_file)!r}: {err}") from None
    if sets:
        assignments = dict(parse_assignment(s) for s in sets)
        if "preset" in assignments:
            raise ConfigError(PRESET_IS_NOT_A_SETTING)
        if "system" in assignments:
            raise ConfigError(SYSTEM_IS_NOT_A_SETTING)
        for key, value in assignments.items():
            config = apply_overrides(config, {key: value})
    overrides = {k: v for k, v in (flags or {}).items() if v is not None}
    if isinstance(overrides.get("x0"), str):
        overrides["x0"] = parse_x0(overrides["x0"], config.system)
    if isinstance(overrides.get("cost.Q"), str):
        n = named_system(config.system).make().state_dim
        overrides["cost.Q"] = parse_numbers(overrides["cost.Q"], "--Q", n)
    if overrides:
        config = apply_overrides(config, overrides)
    return validate_config(config)


def state_labels(system: str) -> str:
    """The named system's state names and units, for messages and help."""
    model = named_system(system).make()
    return f"{', '.join(model.state_names)} in {', '.join(dict.fromkeys(model.state_units))}"


def parse_x0(text: str | None, system: str) -> list[float] | None:
    """``--x0``'s text as the named system's initial state."""
    if text is None:
        return None
    n = named_system(system).make().state_dim
    return parse_numbers(text, "--x0", n, state_labels(system))


def run_flags(controller, x0, steps, seed, horizon, u_max, plant) -> dict[str, Any]:
    """The config keys of `run`'s dedicated flags (None where a flag is not given)."""
    return {
        "controller": controller, "x0": x0, "steps": steps, "seed": seed,
        "horizon": horizon, "u_max": u_max, "plant.engine": plant,
    }  # fmt: skip


def checked_config(config: Config, plant: bool = True) -> Config:
    """``config`` once its controller (and ``plant``: its plant) could be built, so the
    solvers' own checks ran, before any output is written."""
    from swingup.app.build import check

    return check(config, plant=plant)
