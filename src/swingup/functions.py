"""Plain functions as a system, as discrete dynamics, as a cost.

swingup's solvers need a ``step(x, u)`` with ``state_dim`` and ``control_dim`` and a cost
with ``stage(x, u)`` and ``terminal(x)``.  These wrappers give a plain ``jax.numpy``
function those names; the function is static data of the pytree (numbers it closes over
are compile-time constants: to sweep a parameter without recompiling, write the model as
a dataclass whose parameters are leaves, as ``swingup.systems.CartDoublePendulum`` does).

    pendulum = System(lambda x, u: jnp.array([x[1], 10 * jnp.sin(x[0]) + u[0]]), 2, 1)
    dynamics = Discretization(pendulum, dt=0.05)          # x_next = F(x, u), RK4
    cost = Cost(lambda x, u: 1 - jnp.cos(x[0]) + 0.01 * u[0] ** 2)
    problem = Problem(dynamics, cost, horizon=40, u_max=2.0)

``Problem`` wraps a bare cost function ``l(x, u)`` in ``Cost`` itself (no terminal term).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp

from swingup.errors import ConfigError
from swingup.pytree import positive_int
from swingup.task import Task

_static = dict(static=True)


def _zero(x: jax.Array) -> jax.Array:
    return jnp.zeros((), dtype=x.dtype)


class _Sized:
    """Checks the ``state_dim`` and ``control_dim`` fields of a function wrapper."""

    def __post_init__(self) -> None:
        if hasattr(self, "angle_indices"):
            object.__setattr__(self, "angle_indices", tuple(self.angle_indices))
        object.__setattr__(self, "state_dim", positive_int(self.state_dim, "state_dim"))
        object.__setattr__(self, "control_dim", positive_int(self.control_dim, "control_dim"))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class System(_Sized):
    """A continuous system ``x_dot = ode(x, u)``, ``x`` (state_dim,), ``u`` (control_dim,):
    what ``Discretization`` integrates.

    Optional, for metrics, figures and animations: ``angle_indices`` (the coordinates
    that are angles, wrapped in errors; the task's goal error weighs each by 1 and its
    next coordinate, its rate, by 0.1: ``Task.for_system``), ``points_fn(x) -> (k, 2)``
    (the chain as drawn, from its base to its tip, in m), ``base`` ("pivot": a fixed
    base and a torque, "cart": the first point moves along x and the input is a force)
    and ``state_names``."""

    ode_fn: Callable = field(metadata=_static)
    state_dim: int = field(metadata=_static)
    control_dim: int = field(metadata=_static)
    angle_indices: tuple[int, ...] = field(default=(), metadata=_static)
    points_fn: Callable | None = field(default=None, metadata=_static)
    base: str = field(default="pivot", metadata=_static)
    state_names: tuple[str, ...] | None = field(default=None, metadata=_static)

    def ode(self, x: jax.Array, u: jax.Array) -> jax.Array:
        return self.ode_fn(x, u)

    def points(self, x: jax.Array) -> jax.Array:
        """The chain as drawn, ``points_fn(x)``."""
        if self.points_fn is None:
            raise ConfigError("drawing this System needs points_fn=f(x) -> (k, 2) points in m")
        return jnp.asarray(self.points_fn(x))

    @property
    def task(self) -> Task:
        """``Task.for_system(self)``: upright (0) goal, every angle hanging at pi."""
        return Task.for_system(self)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Dynamics(_Sized):
    """Discrete dynamics ``x_next = step(x, u)`` with their dimensions."""

    step_fn: Callable = field(metadata=_static)
    state_dim: int = field(metadata=_static)
    control_dim: int = field(metadata=_static)

    def step(self, x: jax.Array, u: jax.Array) -> jax.Array:
        return self.step_fn(x, u)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Cost:
    """The cost ``sum_k stage(x_k, u_k) + terminal(x_H)``; no ``terminal``: zero."""

    stage_fn: Callable = field(metadata=_static)
    terminal_fn: Callable | None = field(default=None, metadata=_static)

    def stage(self, x: jax.Array, u: jax.Array) -> jax.Array:
        return self.stage_fn(x, u)

    def terminal(self, x: jax.Array) -> jax.Array:
        return (self.terminal_fn or _zero)(x)
