"""Config tables whose keys, defaults and rules are the fields of settings dataclasses.

A table (``[ddp]``, ``[model]``, ...) is a plain dataclass whose fields are config keys.
``section`` makes one from the fields of the library's own settings classes
(``keys_of(DDPSettings)``: every field's name, default and rule), so that a setting is
written once, in the class that uses it.  A rule is a function ``RULE(value, name)``
that raises a ConfigError naming ``name`` (``swingup.pytree``): a class declares it in
a field's metadata (``check``); where a class has none, the table supplies it
(``keys_of(..., rules=...)``, or a ``key_rules`` dict on a hand-written table).
``check`` applies every key's rule under its config key (``ddp.max_iterations``), then
constructs each class the table names as ``validated_by`` from the table's values, so
that its ``__post_init__`` checks (ranges, relations between fields) run too, with its
own messages.  ``values_for(table, cls)`` is the table's part that is ``cls``'s keyword
arguments: what the build passes to ``cls``.

The app's own tables (``PlantConfig``, the top-level ``Config``) are hand-written
dataclasses whose fields carry their rules the same way (``setting(default, rule)``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from swingup.errors import ConfigError

Rule = Callable[[Any, str], Any]
Key = tuple[str, type, dataclasses.Field]


def setting(default: Any, rule: Rule | None = None) -> Any:
    """A dataclass field holding ``default`` (a list is copied for each instance) whose
    values ``rule`` checks."""
    metadata = {} if rule is None else {"check": rule}
    if isinstance(default, list):
        return dataclasses.field(
            default_factory=functools.partial(list, default), metadata=metadata
        )
    return dataclasses.field(default=default, metadata=metadata)


def key(name: str, default: Any, rule: Rule | None = None) -> Key:
    """One config key that no settings class holds (one only the app knows)."""
    return (name, type(default), setting(default, rule))


def keys_of(
    cls: type,
    only: Sequence[str] | None = None,
    exclude: Iterable[str] = (),
    defaults: dict[str, Any] | None = None,
    rules: dict[str, Rule] | None = None,
) -> list[Key]:
    """The fields of the dataclass ``cls`` as config keys (``only`` these, in this order,
    else all but ``exclude``): each with its default or ``defaults[name]``, and its rule,
    ``rules[name]`` or else the ``check`` of the field's metadata."""
    by_name = {f.name: f for f in dataclasses.fields(cls)}
    names = list(only) if only is not None else [n for n in by_name if n not in set(exclude)]
    keys = []
    for name in names:
        f = by_name[name]
        default = (defaults or {}).get(name, f.default)
        if default is dataclasses.MISSING:
            default = f.default_factory()  # MISSING too: a required field needs defaults[name]
        keys.append(key(name, default, (rules or {}).get(name, f.metadata.get("check"))))
    return keys


def placed(keys: list[Key], extra: list[Key], before: str) -> list[Key]:
    """``keys`` with ``extra`` inserted in front of the key named ``before``."""
    at = [name for name, _, _ in keys].index(before)
    return [*keys[:at], *extra, *keys[at:]]


def section(keys: list[Key], validated_by: tuple[type, ...] = ()):
    """Class decorator: the class, with ``keys`` as its fields, as a dataclass that
    ``check`` validates (rules, then the ``validated_by`` classes built from it)."""

    def make(cls: type) -> type:
        cls.__annotations__ = {name: kind for name, kind, _ in keys}
        for name, _, spec in keys:
            setattr(cls, name, spec)
        cls.validated_by = validated_by
        return dataclasses.dataclass(cls)

    return make


def values_for(table: Any, cls: type) -> dict[str, Any]:
    """The keys of ``table`` that are fields of ``cls``, as keyword arguments."""
    names = {f.name for f in dataclasses.fields(table)}
    return {f.name: getattr(table, f.name) for f in dataclasses.fields(cls) if f.name in names}


def check(table: Any, prefix: str = "") -> None:
    """Apply the rule of every key of ``table`` and of its sub-tables, naming each by its
    dotted key; then build the classes each table is ``validated_by`` from its values."""
    rules = getattr(type(table), "key_rules", {})
    for f in dataclasses.fields(table):
        value = getattr(table, f.name)
        rule = f.metadata.get("check", rules.get(f.name))
        if dataclasses.is_dataclass(value):
            check(value, f"{prefix}{f.name}.")
        elif rule is not None:
            rule(value, prefix + f.name)
    for cls in getattr(type(table), "validated_by", ()):
        cls(**values_for(table, cls))


def require(ok: Callable[[np.ndarray], Any], phrase: str) -> Rule:
    """The rule: ``ok`` holds for every entry of the value; else "NAME PHRASE, got V"."""

    def rule(value, name: str):
        if not np.all(ok(np.asarray(value, dtype=float))):
            raise ConfigError(f"{name} {phrase}, got {value}")
        return value

    return rule


def positive(value, name: str):
    """The rule: a positive finite number."""
    if math.isnan(value) or value <= 0:
        raise ConfigError(f"{name} must be positive, got {value}")
    if math.isinf(value):
        raise ConfigError(f"{name} must be a finite number, got {value}")
    return value


non_negative = require(lambda v: np.isfinite(v) & (v >= 0), "must be finite and >= 0")


def coerce(name: str, current: Any, value: Any) -> Any:
    """Convert ``value`` (from TOML, JSON or a CLI string) to the type of ``current``."""
    try:
        if isinstance(value, bool) and not isinstance(current, bool):
            raise ValueError  # TOML's true is not the number 1
        if isinstance(current, bool):
            if isinstance(value, str):
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                return value.lower() in ("true", "1")
            if isinstance(value, bool | np.bool_) or (
                isinstance(value, int | np.integer) and value in (0, 1)
            ):
                return bool(value)
            raise ValueError  # 5 is not a bool
        if isinstance(current, int):
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if isinstance(current, float):
            return float(value)
        if isinstance(current, list):
            items = value.split(",") if isinstance(value, str) else list(value)
            if any(isinstance(v, bool) for v in items):
                raise ValueError
            items = [float(v) for v in items]
            if len(items) != len(current):
                raise ConfigError(
                    f"{name} needs {len(current)} comma-separated numbers, got {len(items)}"
                )
            return items
        if isinstance(current, str):
            if isinstance(value, list) and all(isinstance(v, str) for v in value):
                return ",".join(value)  # a TOML list of names, e.g. observer_parameters
            return str(value)
    except ConfigError:
        raise
    except (TypeError, ValueError):
        kind = {"bool": "a bool", "int": "an integer", "float": "a number", "str": "a string"}
        kind = kind.get(type(current).__name__, "a list of numbers")
        raise ConfigError(f"{name} must be {kind}, got {value!r}") from None
    raise ConfigError(f"{name} cannot be set")  # pragma: no cover - sections handled above
