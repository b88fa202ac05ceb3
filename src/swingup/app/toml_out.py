"""A ``Config`` as a TOML document, the inverse of ``swingup.app.config.load_toml``: what
``swingup presets NAME`` and ``swingup show-config`` print, and ``--config FILE`` reads back
to the same config.

Top-level keys first, then one ``[section]`` table per nested settings group; floats keep
all their digits (``repr``), and the non-finite ones are TOML's ``nan``, ``inf``, ``-inf``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from swingup.app.config import Config


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")  # pragma: no cover


def config_to_toml(config: Config) -> str:
    """The config as a TOML document that ``--config`` reads back to the same config."""
    data = dataclasses.asdict(config)
    lines = [
        f"# swingup config (preset {config.preset!r}); use it with: swingup run --config FILE",
    ]
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    for key, value in data.items():
        if key not in tables:
            lines.append(f"{key} = {_toml_value(value)}")
    for section, values in tables.items():
        lines.append("")
        lines.append(f"[{section}]")
        for key, value in values.items():
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"
