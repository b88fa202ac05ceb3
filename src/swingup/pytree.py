"""Frozen dataclasses as JAX pytrees whose copies made by JAX skip their checks.

``jax.tree_util.register_dataclass`` rebuilds a node by calling its class, so the checks
in ``__post_init__`` also run on every tangent, cotangent and batched copy that JAX
makes.  The gradient of a cost with respect to a model is such a copy: its "masses" are
derivatives, negative or zero, and rebuilding it as a model raised "m1 must be a positive
finite number".  ``checked_dataclass`` registers the class so that JAX rebuilds it field
by field instead: what a user constructs (and ``dataclasses.replace``) is checked, what
JAX derives from it is not.  Fields marked ``metadata=dict(static=True)`` are auxiliary
data (hashed, part of a compiled function's key), the others are leaves.

A field may also declare its rule, ``metadata=dict(check=RULE)``: a function
``RULE(value, name) -> value`` that returns the value (converted, e.g. to a plain ``int``)
or raises a ConfigError naming ``name``.  ``check_fields`` applies them in a class's
``__post_init__`` (``name`` = the class's label and the field), ``swingup.app``'s config
loader applies the same rules to its keys (``name`` = the config key).
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from swingup.errors import ConfigError


def checked_dataclass(cls: type) -> type:
    """Register the frozen dataclass ``cls`` as a pytree (as ``register_dataclass`` does,
    static fields from their metadata) whose unflattening bypasses ``__init__``."""
    fields = dataclasses.fields(cls)
    data = tuple(f.name for f in fields if not f.metadata.get("static", False))
    meta = tuple(f.name for f in fields if f.metadata.get("static", False))
    keys = tuple(jax.tree_util.GetAttrKey(name) for name in data)

    def flatten(obj):
        return [getattr(obj, n) for n in data], tuple(getattr(obj, n) for n in meta)

    def flatten_with_keys(obj):
        children, aux = flatten(obj)
        return list(zip(keys, children, strict=True)), aux

    def unflatten(aux, children):
        obj = object.__new__(cls)
        for name, value in (*zip(meta, aux, strict=True), *zip(data, children, strict=True)):
            object.__setattr__(obj, name, value)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    return cls


def concrete(value) -> np.ndarray | None:
    """``value`` as a float array when it is concrete data; None for a tracer or a
    placeholder (``jit(...).lower``'s argument specs), which checks must let through."""
    if isinstance(value, jax.core.Tracer):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None


def check_fields(obj, label: str) -> None:
    """Apply the rule each field of the frozen dataclass ``obj`` declares
    (``metadata=dict(check=RULE)``), naming a field ``f"{label} {field}"``, and store the
    value it returns."""
    for f in dataclasses.fields(obj):
        rule = f.metadata.get("check")
        if rule is not None:
            object.__setattr__(obj, f.name, rule(getattr(obj, f.name), f"{label} {f.name}"))


def one_of(*choices: str):
    """The rule: ``value`` is one of ``choices``."""
    names = [repr(c) for c in choices]
    alternatives = " or ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else names)

    def rule(value, name: str):
        if value not in choices:
            raise ConfigError(f"unknown {name} {value!r}; {name} must be {alternatives}")
        return value

    return rule


def positive_int(value, name: str) -> int:
    """``value`` as a plain ``int`` (a static field must hash as one) if it is an integer
    >= 1, NumPy's included; else a ConfigError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ConfigError(f"{name} must be a positive integer, got {value!r}")
    return int(value)
