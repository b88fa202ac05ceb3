"""The acrobot (Spong 1995): two links on a fixed pivot, the torque at the elbow.

Conventions
-----------
State ``x = (th1, th1_dot, th2, th2_dot)``: th1 [rad] is link 1's angle from the upward
vertical (positive clockwise), th2 [rad] the *relative* elbow angle (link 2's absolute
angle is th1 + th2), with their rates [rad/s].  Input: the elbow torque u [N m].  Goal:
both links upright, ``x = 0``; hanging is ``(pi, 0, 0, 0)``.  Gymnasium's Acrobot-v1
measures th1 from the downward vertical: its (theta1, theta2) is (th1 - pi, th2).

Parameters (pytree leaves; defaults Gymnasium's Acrobot-v1): masses ``m1``, ``m2`` = 1 kg,
length of link 1 ``l1`` = 1 m, centres of mass ``lc1``, ``lc2`` = 0.5 m from each link's
joint, moments of inertia about the centres ``I1``, ``I2`` = 1 kg m^2, ``g`` = 9.8 m/s^2;
the length of link 2, ``l2`` = 1 m, only places its tip in a drawing (``points``).

Equations of motion
-------------------
``M(q) q_dd + c(q, q_dot) + dV/dq = B u`` with

    M11 = m1 lc1^2 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos th2) + I1 + I2,
    M12 = m2 (lc2^2 + l1 lc2 cos th2) + I2,     M22 = m2 lc2^2 + I2,
    c = h (-2 th1_dot th2_dot - th2_dot^2,  th1_dot^2),   h = m2 l1 lc2 sin th2,
    V = g ((m1 lc1 + m2 l1) cos th1 + m2 lc2 cos(th1 + th2)),

and ``B = (0, 1)`` (``actuated = 1``, the acrobot) or ``(1, 0)`` (``actuated = 0``, the
pendubot, ``swingup.systems.pendubot``).  Energy ``E = 1/2 q_dot^T M q_dot + V`` obeys
``dE/dt = u * q_dot[actuated]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import jax
import jax.numpy as jnp

from swingup.errors import ConfigError
from swingup.pytree import checked_dataclass
from swingup.systems.mechanics import Link, check_positive, solve_spd
from swingup.systems.trig import sincos
from swingup.task import Task

PARAMETERS = ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g", "l2")


@checked_dataclass
@dataclass(frozen=True)
class Acrobot:
    """Two links on a fixed pivot with the torque at joint ``actuated`` (module docstring)."""

    m1: float = 1.0
    m2: float = 1.0
    l1: float = 1.0
    lc1: float = 0.5
    lc2: float = 0.5
    I1: float = 1.0
    I2: float = 1.0
    g: float = 9.8
    l2: float = 1.0
    actuated: int = field(default=1, metadata=dict(static=True))

    state_dim: ClassVar[int] = 4
    control_dim: ClassVar[int] = 1
    state_names: ClassVar[tuple[str, ...]] = ("th1", "th1_dot", "th2", "th2_dot")
    state_units: ClassVar[tuple[str, ...]] = ("rad", "rad/s", "rad", "rad/s")
    angle_indices: ClassVar[tuple[int, ...]] = (0, 2)
    position_indices: ClassVar[tuple[int, ...]] = (0, 2)
    velocity_indices: ClassVar[tuple[int, ...]] = (1, 3)
    #: what the chain hangs from (``points``): a fixed pivot at the origin
    base: ClassVar[str] = "pivot"
    #: th2 is measured from link 1 (a hinge's own angle), not from the vertical
    relative_angles: ClassVar[bool] = True

    def __post_init__(self) -> None:
        if self.actuated not in (0, 1):
            raise ConfigError(f"actuated must be 0 (shoulder) or 1 (elbow), got {self.actuated!r}")
        for name in PARAMETERS:
            check_positive(name, getattr(self, name))

    @property
    def task(self) -> Task:
        """Both links upright, goal error weighing th1 and th2 by 1 and their rates by 0.1,
        below 0.2, from hanging ``(pi, 0, 0, 0)`` (th2 is relative: straight)."""
        return Task.for_system(self, hanging=(math.pi, 0.0, 0.0, 0.0))

    def links(self) -> tuple[Link, Link]:
        """Link 1 (pivot to elbow) and link 2 (elbow to tip)."""
        return Link(self.m1, self.l1, self.lc1, self.I1), Link(self.m2, self.l2, self.lc2, self.I2)

    def points(self, x: jax.Array) -> jax.Array:
        """The arm as drawn, (3, 2) of (x, y) [m]: the pivot (0, 0), the elbow
        l1 (sin th1, cos th1) and the tip elbow + l2 (sin(th1 + th2), cos(th1 + th2))."""
        x = jnp.asarray(x)
        th1, th12 = x[0], x[0] + x[2]
        elbow = self.l1 * jnp.stack([jnp.sin(th1), jnp.cos(th1)])
        tip = elbow + self.l2 * jnp.stack([jnp.sin(th12), jnp.cos(th12)])
        return jnp.stack([jnp.zeros(2, dtype=elbow.dtype), elbow, tip])

    def _mass_matrix(self, c2) -> list:
        m2, l1, lc2 = self.m2, self.l1, self.lc2
        M22 = m2 * lc2**2 + self.I2
        M12 = M22 + m2 * l1 * lc2 * c2
        M11 = self.m1 * self.lc1**2 + m2 * l1**2 + self.I1 + M22 + 2 * m2 * l1 * lc2 * c2
        return [[M11, M12], [M12, M22]]

    def mass_matrix(self, x: jax.Array) -> jax.Array:
        """M(q), shape (2, 2), symmetric positive definite."""
        return jnp.array(self._mass_matrix(jnp.cos(jnp.asarray(x)[2])))

    def ode(self, x: jax.Array, u) -> jax.Array:
        """Continuous dynamics x_dot = f(x, u); ``x`` (4,), ``u`` (1,) or scalar -> (4,)."""
        x = jnp.asarray(x)
        torque = jnp.reshape(jnp.asarray(u, dtype=x.dtype), (-1,))[0]
        w1, w2 = x[1], x[3]
        (s1, c1), (s2, c2) = sincos(x[0]), sincos(x[2])
        s12 = s1 * c2 + c1 * s2  # sin(th1 + th2)
        h = self.m2 * self.l1 * self.lc2 * s2
        g2 = self.g * self.m2 * self.lc2 * s12  # -dV/dth2
        g1 = self.g * (self.m1 * self.lc1 + self.m2 * self.l1) * s1 + g2  # -dV/dth1
        r = [h * (2 * w1 * w2 + w2**2) + g1, -h * w1**2 + g2]
        r[self.actuated] = r[self.actuated] + torque
        a1, a2 = solve_spd(self._mass_matrix(c2), r)
        return jnp.stack([w1, a1, w2, a2])

    def energy(self, x: jax.Array) -> jax.Array:
        """E = 1/2 q_dot^T M q_dot + V."""
        x = jnp.asarray(x)
        (M11, M12), (_, M22) = self._mass_matrix(jnp.cos(x[2]))
        w1, w2 = x[1], x[3]
        kinetic = 0.5 * (M11 * w1**2 + 2 * M12 * w1 * w2 + M22 * w2**2)
        arm = (self.m1 * self.lc1 + self.m2 * self.l1) * jnp.cos(x[0])
        return kinetic + self.g * (arm + self.m2 * self.lc2 * jnp.cos(x[0] + x[2]))
