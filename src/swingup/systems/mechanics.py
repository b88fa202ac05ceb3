"""Pieces shared by the rigid-body systems: the check of a physical parameter, a link's
mass properties (``Link``, which a system's ``links()`` lists, e.g. for its MJCF), and the
solve of the equations of motion ``D(q) q_dd = r`` for a small symmetric positive-definite
mass matrix, written in scalars.

``solve_spd`` factors ``D = L L^T`` (Cholesky) and substitutes forward and back, unrolled
for the static size n: about n^3/6 multiply-adds, n square roots and no library call, so
XLA fuses it with the model around it and vectorises it under ``vmap`` (MPPI's samples),
where ``jnp.linalg.solve`` would be a batched LAPACK call per model evaluation.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax.numpy as jnp

from swingup.errors import ConfigError
from swingup.pytree import concrete


class Link(NamedTuple):
    """One rigid link of a chain, hinged at its start: ``mass`` [kg], ``length`` [m] (to the
    next hinge, or to the tip), ``com`` [m] (its centre of mass, from its hinge along the
    link) and ``inertia`` [kg m^2] (about the centre of mass, across the link)."""

    mass: Any
    length: Any
    com: Any
    inertia: Any


def uniform_rod(mass, length) -> Link:
    """A uniform rod: centre of mass at half its length, inertia m L^2 / 12 about it."""
    return Link(mass, length, length / 2, mass * length**2 / 12)


def check_positive(name: str, value) -> None:
    """Raise a ConfigError for a concrete non-positive or non-finite parameter (batched,
    array-valued parameters are checked by whoever built them)."""
    v = concrete(value)
    if v is not None and v.size == 1 and not (math.isfinite(v.item()) and v.item() > 0.0):
        raise ConfigError(f"{name} must be a positive finite number, got {value!r}")


def solve_spd(D, r) -> list:
    """``y`` with ``D y = r``; ``D`` a nested list (n x n) of scalars, symmetric positive
    definite (only its lower triangle is read), ``r`` a list of n scalars."""
    n = len(r)
    L = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1):
            s = D[i][j] - sum(L[i][k] * L[j][k] for k in range(j))
            L[i][j] = jnp.sqrt(s) if i == j else s / L[j][j]
    z = []
    for i in range(n):
        z.append((r[i] - sum(L[i][k] * z[k] for k in range(i))) / L[i][i])
    y = [None] * n
    for i in reversed(range(n)):
        y[i] = (z[i] - sum(L[k][i] * y[k] for k in range(i + 1, n))) / L[i][i]
    return y
