"""A solve in single precision: every floating leaf of a pytree cast to float32, and the
result back to float64.

Constant leaves stay constants (NumPy arrays): under a trace ``jnp.asarray`` stages the
cast, and a constant setting would become a traced one (e.g. the noise filter's beta in
``swingup.solvers.mppi_noise``, whose branch depends on it being constant).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def cast_floats(tree, dtype, constants: bool = False):
    """Every floating leaf of ``tree`` (Python floats included) as an array of ``dtype``;
    with ``constants`` the leaves that are not traced as NumPy arrays (module docstring)."""

    def cast(a):
        if not jnp.issubdtype(jnp.result_type(a), jnp.floating):
            return a
        if constants and not isinstance(a, jax.core.Tracer):
            return np.asarray(a, dtype)
        return jnp.asarray(a, dtype)

    return jax.tree.map(cast, tree)


def in_dtype(dtype: str, tree):
    """``tree`` in the work precision ``dtype`` ("float64": unchanged; "float32": cast leaf
    by leaf, constant leaves staying constants)."""
    if dtype == "float64":
        return tree
    return cast_floats(tree, jnp.float32, constants=True)


def in_float64(tree):
    """Every floating leaf of ``tree`` in float64 (a float32 solve's result)."""
    return cast_floats(tree, jnp.float64)
