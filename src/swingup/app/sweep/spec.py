"""What a sweep is: its spec (``spec.json``), grid of cells, episode draws and checks.

A sweep is a grid of *cells* (the Cartesian product of the listed values of each swept
factor: controller, parameter mismatch, measurement noise, impulse, force limit, force
noise, and any config key) times ``episodes`` random episodes per cell.  Episode ``i``
draws its initial state (the system's ``Task.random_start``: angles uniform in [-pi,
pi], their rates in +-``rate_range``, a cart's position in +-``cart_range``, its speed
0) and its mismatch factors from
``numpy.random.default_rng([seed, i])``, the same in every cell (common random numbers:
cells differ only in the swept factor).  With mismatch delta, every mass and length of the
plant is the model's (times ``plant.scale``) times an independent factor uniform in
[1 - delta, 1 + delta].

A folder's ``spec.json`` is ``SweepSpec.to_dict()``; a sweep resumes in a folder whose
spec equals its own up to ``without_speed_settings``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swingup.app.build import build_model
from swingup.app.config import Config, apply_overrides, jsonable, validate
from swingup.app.model_tables import scaled_names
from swingup.errors import ConfigError

#: Dedicated factors and the config keys each one sets (a value applies to all of them).
FACTOR_KEYS = {
    "controller": ("controller",),
    "noise": ("plant.measurement_noise",),
    "impulse": ("plant.impulse",),
    "u_max": ("u_max", "plant.u_max"),
    "force_noise": ("plant.force_noise",),
}


@dataclass
class SweepSpec:
    """What to sweep.  ``factors`` maps a factor name (one of ``FACTOR_KEYS``, ``mismatch``
    or any dotted config key) to the list of its values; ``base`` is the resolved config
    every cell starts from (as ``Config.to_dict()``).  ``cart_tolerance`` [m] and
    ``hold_steps`` are the success criteria of ``swingup.metrics.episode_outcome``."""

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


def cell_config(spec: SweepSpec, cell: dict[str, Any]) -> Config:
    """The base config with the cell's factor values applied (mismatch excluded)."""
    config = apply_overrides(Config(), spec.base)
    for name, value in cell.items():
        if name == "mismatch":
            continue
        keys = FACTOR_KEYS.get(name, (name,))
        for key in keys:
            n = len(config.plant.measurement_noise)
            v = [float(value)] * n if key == "plant.measurement_noise" else value
            config = apply_overrides(config, {key: v})
    return validate(config)


def draw_episode(
    spec: SweepSpec, index: int, base: Config | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Initial state (n,) (the system's ``Task.random_start``) and unit mismatch draws in
    [-1, 1], one per scaled parameter (``scaled_names``), of episode ``index``; ``base``
    is the spec's base config (given: saves reading it again)."""
    base = apply_overrides(Config(), spec.base) if base is None else base
    rng = np.random.default_rng([spec.seed, index])
    x0 = build_model(base).task.random_start(rng, spec.rate_range, spec.cart_range)
    return x0, rng.uniform(-1.0, 1.0, len(scaled_names(base.model)))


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


def check_no_repeats(spec: SweepSpec) -> None:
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
#: backend"; older folders hold 256) and its host threads (which a sweep's scanned
#: episodes never use).
SPEED_ONLY = (("mppi", "rollout_chunk"), ("mppi", "threads"))


def without_speed_settings(spec: dict) -> dict:
    """A spec dict (``SweepSpec.to_dict``), as it reads back from JSON, with every config
    key its base leaves out at its default (a folder started before a key existed ran with
    that default), without the ``SPEED_ONLY`` settings, and with the values of config-key
    factors in the key's type (older folders hold ``--vary``'s values as strings)."""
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
