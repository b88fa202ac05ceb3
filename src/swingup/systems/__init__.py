"""Systems (continuous ``ode(x, u)``), the integrators that discretise them, and the named
systems of the command line (``SYSTEMS``).

Every system has ``state_dim``, ``control_dim``, ``ode(x, u)``, ``energy(x)``, its state's
names and units, its angle coordinates, ``points(x)`` (the chain as drawn), ``links()``
(its bodies, for an MJCF) and ``task`` (goal, goal error and random starts,
``swingup.task.Task``).
"""

from __future__ import annotations

from typing import NamedTuple

from swingup.errors import ConfigError
from swingup.systems.acrobot import Acrobot
from swingup.systems.cart_double_pendulum import CartDoublePendulum
from swingup.systems.cart_pendulum import CartPendulum
from swingup.systems.integrators import INTEGRATORS, Discretization, euler, rk4, semi_implicit_euler
from swingup.systems.pendubot import Pendubot
from swingup.systems.pendulum import Pendulum


class NamedSystem(NamedTuple):
    """A system of ``SYSTEMS``: its class, the keyword arguments that make it, one line."""

    cls: type
    parameters: dict
    summary: str

    def make(self, **overrides):
        """The system with its parameters, ``overrides`` replacing some."""
        return self.cls(**{**self.parameters, **overrides})


#: The named systems, by the name the command line knows them by.
SYSTEMS: dict[str, NamedSystem] = {
    "cart-pole": NamedSystem(
        CartPendulum,
        dict(m0=1.0, masses=(0.1,), lengths=(1.0,)),
        "a cart with one uniform rod (1 kg cart, 0.1 kg rod of 1 m, Gymnasium CartPole's)",
    ),
    "cart-double-pendulum": NamedSystem(
        CartDoublePendulum,
        {},
        "the paper's cart with two uniform rods (1 kg cart, two 0.1 kg rods of 0.5 m)",
    ),
    "cart-triple-pendulum": NamedSystem(
        CartPendulum,
        dict(m0=1.0, masses=(0.1, 0.1, 0.1), lengths=(0.5, 0.5, 0.5), track=0.8),
        "a cart with three uniform rods (0.1 kg, 0.5 m each) on a +-0.8 m rail",
    ),
    "acrobot": NamedSystem(
        Acrobot, {}, "two links on a fixed pivot, torque at the elbow (Gymnasium Acrobot-v1's)"
    ),
    "pendubot": NamedSystem(
        Pendubot, {}, "the acrobot's two links with the torque at the shoulder"
    ),
    "pendulum": NamedSystem(
        Pendulum, {}, "one rod on a weak motor, |u| <= 2 N m (Gymnasium Pendulum-v1's)"
    ),
}


def named_system(name: str) -> NamedSystem:
    """``SYSTEMS[name]``, or a ConfigError that lists the names."""
    if name not in SYSTEMS:
        raise ConfigError(f"unknown system {name!r}; choose one of {', '.join(SYSTEMS)}")
    return SYSTEMS[name]


__all__ = [
    "INTEGRATORS",
    "SYSTEMS",
    "Acrobot",
    "CartDoublePendulum",
    "CartPendulum",
    "Discretization",
    "NamedSystem",
    "Pendubot",
    "Pendulum",
    "euler",
    "named_system",
    "rk4",
    "semi_implicit_euler",
]
