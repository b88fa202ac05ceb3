"""The ``[model]`` table of each named system, and the sizes a system gives the config.

A config's ``system`` (a name of ``swingup.systems.SYSTEMS``) decides its ``[model]``
table: the system class's parameters (``keys_of(cls)``, tuples as lists of numbers,
positive), with the named system's values as defaults, and the discretisation's
``integrator`` and ``substeps``.  It also decides the length of every per-state list of
the config (``x0``, ``cost.Q``, the noise levels, ...), of ``cost.angle_cos`` (one weight
per angle) and of ``plant.scale``: one factor per *scaled* parameter, every mass and
length of the model (each entry of a list), in the table's order, not gravity.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np

from swingup.app.schema import keys_of, positive, section
from swingup.errors import ConfigError
from swingup.pytree import one_of, positive_int
from swingup.systems import Discretization, named_system
from swingup.systems.integrators import INTEGRATORS

INTEGRATOR = one_of(*INTEGRATORS)
#: fields a named system fixes (the acrobot's and the pendubot's motor joint)
FIXED = ("actuated",)
#: parameters that are not scaled by ``plant.scale`` (nor by a sweep's mismatch)
UNSCALED = ("g", "track")


def _positive_entries(value, name: str):
    """The rule: a positive finite number, or a list of them."""
    for v in np.atleast_1d(np.asarray(value, dtype=float)):
        positive(float(v), name)
    return value


def _track(value, name: str):
    if math.isnan(value) or value <= 0:
        raise ConfigError(f"{name} must be positive (inf: no rail ends), got {value}")
    return value


@functools.cache
def model_table(system: str) -> type:
    """The ``[model]`` table class of the named system ``system``."""
    named = named_system(system)
    fields = {f.name: f for f in dataclasses.fields(named.cls)}
    parameters = [n for n in fields if n not in FIXED]
    defaults = {n: _plain(v) for n, v in named.parameters.items() if n in parameters}
    kinds = {n: type(f.default) for n, f in fields.items()}
    rules = {
        n: _track if n == "track" else _positive_entries for n in parameters if kinds[n] is not bool
    }
    keys = [
        *keys_of(named.cls, only=parameters, defaults=defaults, rules=rules),
        *keys_of(
            Discretization,
            only=("integrator", "substeps"),
            rules={"integrator": INTEGRATOR, "substeps": positive_int},
        ),
    ]
    table = type("ModelConfig", (), {"__doc__": _doc(system), "__module__": __name__})
    return section(keys, validated_by=(named.cls,))(table)


def _plain(value: Any) -> Any:
    return [float(v) for v in value] if isinstance(value, tuple) else value


def _doc(system: str) -> str:
    return f"The controller's internal model of the {system}: parameters and discretisation."


def model_values(table: Any, system: str) -> dict[str, Any]:
    """The system's keyword arguments from a ``[model]`` table (lists as tuples)."""
    cls = named_system(system).cls
    names = {f.name for f in dataclasses.fields(cls)}
    values = {}
    for f in dataclasses.fields(table):
        if f.name in names:
            value = getattr(table, f.name)
            values[f.name] = tuple(value) if isinstance(value, list) else value
    return values


def build_system(table: Any, system: str):
    """The named system with the table's parameters."""
    return named_system(system).cls(**{**named_system(system).parameters,
                                       **model_values(table, system)})  # fmt: skip


def scaled_names(table: Any) -> tuple[str, ...]:
    """The names of the scaled parameters of a ``[model]`` table: each mass and length (a
    list ``masses`` gives ``masses[0]``, ``masses[1]``, ...), not gravity."""
    names = []
    for f in dataclasses.fields(table):
        value = getattr(table, f.name)
        if f.name in UNSCALED or isinstance(value, bool | str) or f.name == "substeps":
            continue
        if isinstance(value, list):
            names += [f"{f.name}[{i}]" for i in range(len(value))]
        else:
            names.append(f.name)
    return tuple(names)


def scaled_values(table: Any, system: str, factors) -> dict[str, Any]:
    """The system's keyword arguments with each scaled parameter times its factor
    (``factors`` in the order of ``scaled_names``)."""
    values = model_values(table, system)
    factors = list(factors)
    for f in dataclasses.fields(table):
        value = values.get(f.name)
        if f.name in UNSCALED or value is None or isinstance(value, bool | str):
            continue
        if isinstance(value, tuple):
            values[f.name] = tuple(v * factors.pop(0) for v in value)
        else:
            values[f.name] = value * factors.pop(0)
    return values
