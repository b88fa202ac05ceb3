"""The torque-limited pendulum: one uniform rod on a motorised pivot (Gymnasium's
Pendulum-v1), whose motor is too weak to lift it straight up: a swing-up takes several
pumping swings.

Conventions
-----------
State ``x = (th, th_dot)``: the angle th [rad] from the upward vertical (positive
clockwise, as Gymnasium's) and its rate [rad/s].  Input: the pivot torque u [N m];
Gymnasium limits it to |u| <= 2 N m, less than the m g l / 2 = 5 N m that holding the
rod horizontal needs.  Goal: upright, ``x = 0``; hanging is ``(pi, 0)``.

Parameters (pytree leaves; defaults Gymnasium's): mass ``m`` = 1 kg, length ``l`` = 1 m,
gravity ``g`` = 10 m/s^2.  With the rod's inertia m l^2 / 3 about the pivot,

    th_dd = 3 g / (2 l) sin th + 3 u / (m l^2),

and the energy ``E = m l^2 th_dot^2 / 6 + m g l cos(th) / 2`` obeys ``dE/dt = u th_dot``.
(Gymnasium also clips th_dot to +-8 rad/s each step; that clip is not part of the model.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp

from swingup.pytree import checked_dataclass
from swingup.systems.mechanics import Link, check_positive, uniform_rod
from swingup.systems.trig import sincos
from swingup.task import Task


@checked_dataclass
@dataclass(frozen=True)
class Pendulum:
    """A uniform rod on a motorised pivot (module docstring)."""

    m: float = 1.0
    l: float = 1.0  # noqa: E741 (the rod's length, as in Gymnasium)
    g: float = 10.0

    state_dim: ClassVar[int] = 2
    control_dim: ClassVar[int] = 1
    state_names: ClassVar[tuple[str, ...]] = ("th", "th_dot")
    state_units: ClassVar[tuple[str, ...]] = ("rad", "rad/s")
    angle_indices: ClassVar[tuple[int, ...]] = (0,)
    position_indices: ClassVar[tuple[int, ...]] = (0,)
    velocity_indices: ClassVar[tuple[int, ...]] = (1,)
    #: what the rod hangs from (``points``): a fixed pivot at the origin
    base: ClassVar[str] = "pivot"
    #: the joint the torque drives
    actuated: ClassVar[int] = 0

    def __post_init__(self) -> None:
        for name in ("m", "l", "g"):
            check_positive(name, getattr(self, name))

    @property
    def task(self) -> Task:
        """Upright, goal error sqrt(th^2 + (0.1 th_dot)^2) below 0.2, from hanging (pi, 0)."""
        return Task.for_system(self)

    def links(self) -> tuple[Link]:
        """The one uniform rod."""
        return (uniform_rod(self.m, self.l),)

    def points(self, x: jax.Array) -> jax.Array:
        """The rod as drawn, (2, 2) of (x, y) [m]: the pivot (0, 0), the tip l (sin th, cos th)."""
        th = jnp.asarray(x)[0]
        return jnp.stack(
            [jnp.zeros(2, dtype=th.dtype), self.l * jnp.stack([jnp.sin(th), jnp.cos(th)])]
        )

    def ode(self, x: jax.Array, u) -> jax.Array:
        """Continuous dynamics x_dot = f(x, u); ``x`` (2,), ``u`` (1,) or scalar -> (2,)."""
        x = jnp.asarray(x)
        torque = jnp.reshape(jnp.asarray(u, dtype=x.dtype), (-1,))[0]
        s, _ = sincos(x[0])
        th_dd = 1.5 * self.g / self.l * s + 3.0 * torque / (self.m * self.l**2)
        return jnp.stack([x[1], th_dd])

    def energy(self, x: jax.Array) -> jax.Array:
        """E = m l^2 th_dot^2 / 6 + m g l cos(th) / 2."""
        x = jnp.asarray(x)
        return self.m * self.l * (self.l * x[1] ** 2 / 6 + self.g * jnp.cos(x[0]) / 2)
