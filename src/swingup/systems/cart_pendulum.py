"""A cart on a rail carrying a chain of N uniform rods: the cart-pole (N = 1), the cart
double pendulum (N = 2, the model of ``cart_double_pendulum``) and the cart triple
pendulum (N = 3), from one Lagrangian.

Conventions
-----------
State ``x = (p, p_dot, th_1, th_1_dot, ..., th_N, th_N_dot)``: the cart's position p [m]
(positive to the right) and each rod's *absolute* angle th_i [rad] from the upward
vertical, positive clockwise (the rod's tip moves to +p), with its rate.  Input: the
force u [N] on the cart.  Goal: upright, ``x = 0``; hanging is every th_i = pi.

Parameters (pytree leaves, traced: changing one never recompiles): cart mass ``m0`` [kg],
rod masses ``masses`` (N,) [kg], rod lengths ``lengths`` (N,) [m], gravity ``g`` [m/s^2].
Rod i is uniform (centre of mass at L_i / 2, inertia m_i L_i^2 / 12 about it) and hinged
at the tip of rod i - 1 (rod 1 at the cart).

Equations of motion
-------------------
With ``M_i = sum_{k > i} m_k`` the mass carried beyond rod i's tip,

    a_i = (m_i / 2 + M_i) L_i            (cart-rod coupling, and gravity: g a_i),
    d_ii = (m_i / 3 + M_i) L_i^2,        b_ij = L_i a_j  for i < j,

the mass matrix of q = (p, th_1..th_N) is

    D = [[m0 + sum m,  a_j cos th_j],
         [a_i cos th_i,  d_ii on the diagonal, b_ij cos(th_i - th_j) off it]],

and ``D q_dd = r`` with

    r_p  = u + sum_j a_j sin th_j th_j_dot^2,
    r_i  = g a_i sin th_i - sum_{j != i} b_ij sin(th_i - th_j) th_j_dot^2.

Energy ``E = 1/2 q_dot^T D q_dot + g sum_i a_i cos th_i`` is conserved for u = 0 and obeys
``dE/dt = u p_dot``.  For N = 2, a_1 = d2, a_2 = d3, d_11 = d4, b_12 = d5, d_22 = d6 and
g a_i = f_i of ``cart_double_pendulum``'s eq. (2).  The equations are solved by an
unrolled Cholesky factorisation (``mechanics.solve_spd``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import jax
import jax.numpy as jnp

from swingup.errors import ConfigError
from swingup.pytree import checked_dataclass
from swingup.systems.mechanics import Link, check_positive, solve_spd, uniform_rod
from swingup.systems.trig import sincos
from swingup.task import Task


@checked_dataclass
@dataclass(frozen=True)
class CartPendulum:
    """A cart with ``len(masses)`` uniform rods in series (module docstring).  Defaults: the
    cart double pendulum of the paper's authors (m0 = 1 kg, two rods of 0.1 kg, 0.5 m).

    >>> CartPendulum(m0=1.0, masses=(0.1,), lengths=(0.5,))  # the cart-pole  # doctest: +SKIP
    """

    m0: float = 1.0
    masses: tuple = (0.1, 0.1)
    lengths: tuple = (0.5, 0.5)
    g: float = 9.81
    #: half-length [m] of the rail the cart runs on (inf: unbounded); a cart beyond it has
    #: left the rig (``Task.track``)
    track: float = field(default=math.inf, metadata=dict(static=True))
    control_dim: ClassVar[int] = 1
    #: what the chain hangs from (``points``): a cart that moves along x (state 0)
    base: ClassVar[str] = "cart"

    def __post_init__(self) -> None:
        masses, lengths = tuple(self.masses), tuple(self.lengths)
        if not masses or len(masses) != len(lengths):
            raise ConfigError(
                f"a cart pendulum needs as many rod lengths as rod masses (at least one), got "
                f"{len(masses)} masses and {len(lengths)} lengths"
            )
        object.__setattr__(self, "masses", masses)
        object.__setattr__(self, "lengths", lengths)
        check_positive("m0", self.m0)
        check_positive("g", self.g)
        if not self.track > 0:
            raise ConfigError(f"track must be positive (inf: no rail ends), got {self.track!r}")
        for i, (m, L) in enumerate(zip(masses, lengths, strict=True), start=1):
            check_positive(f"rod {i}'s mass", m)
            check_positive(f"rod {i}'s length", L)

    @property
    def rods(self) -> int:
        return len(self.masses)

    @property
    def state_dim(self) -> int:
        return 2 * (self.rods + 1)

    @property
    def state_names(self) -> tuple[str, ...]:
        rods = [(f"th{i}", f"th{i}_dot") for i in range(1, self.rods + 1)]
        return ("p", "p_dot", *(name for pair in rods for name in pair))

    @property
    def state_units(self) -> tuple[str, ...]:
        return ("m", "m/s", *(("rad", "rad/s") * self.rods))

    @property
    def angle_indices(self) -> tuple[int, ...]:
        return tuple(range(2, self.state_dim, 2))

    @property
    def position_indices(self) -> tuple[int, ...]:
        return tuple(range(0, self.state_dim, 2))

    @property
    def velocity_indices(self) -> tuple[int, ...]:
        return tuple(range(1, self.state_dim, 2))

    @property
    def task(self) -> Task:
        """Upright, goal error weighing each angle by 1 and its rate by 0.1, below 0.2,
        from hanging (every th_i = pi); the cart is state 0, on a rail of half-length
        ``track``."""
        return Task.for_system(self, cart_index=0, track=self.track)

    def links(self) -> tuple[Link, ...]:
        """The N uniform rods, from the cart out."""
        return tuple(uniform_rod(m, L) for m, L in zip(self.masses, self.lengths, strict=True))

    def points(self, x: jax.Array) -> jax.Array:
        """The chain as drawn, (N + 1, 2) of (x, y) [m]: the pivot on the cart (p, 0), then
        each rod's tip, the previous point + L_i (sin th_i, cos th_i)."""
        x = jnp.asarray(x)
        points = [jnp.stack([x[0], jnp.zeros_like(x[0])])]
        for i, L in enumerate(self.lengths):
            th = x[2 + 2 * i]
            points.append(points[-1] + L * jnp.stack([jnp.sin(th), jnp.cos(th)]))
        return jnp.stack(points)

    def coefficients(self) -> tuple[list, list, dict]:
        """(a_i, d_ii, b_ij for i < j) of the module docstring."""
        m, L, N = self.masses, self.lengths, self.rods
        beyond = [sum(m[i + 1 :], 0.0) for i in range(N)]
        a = [(m[i] / 2 + beyond[i]) * L[i] for i in range(N)]
        d = [(m[i] / 3 + beyond[i]) * L[i] ** 2 for i in range(N)]
        b = {(i, j): L[i] * a[j] for i in range(N) for j in range(i + 1, N)}
        return a, d, b

    def _terms(self, x: jax.Array):
        """(sin th_i, cos th_i) and, for i < j, (sin, cos)(th_i - th_j) from the
        difference formulas."""
        sc = [sincos(x[2 + 2 * i]) for i in range(self.rods)]
        diff = {
            (i, j): (
                sc[i][0] * sc[j][1] - sc[i][1] * sc[j][0],
                sc[i][1] * sc[j][1] + sc[i][0] * sc[j][0],
            )
            for i in range(self.rods)
            for j in range(i + 1, self.rods)
        }
        return sc, diff

    def _mass_matrix(self, sc, diff) -> list:
        a, d, b = self.coefficients()
        N = self.rods
        D = [[None] * (N + 1) for _ in range(N + 1)]
        D[0][0] = self.m0 + sum(self.masses, 0.0)
        for i in range(N):
            D[i + 1][0] = D[0][i + 1] = a[i] * sc[i][1]
            D[i + 1][i + 1] = d[i]
            for j in range(i + 1, N):
                D[i + 1][j + 1] = D[j + 1][i + 1] = b[i, j] * diff[i, j][1]
        return D

    def mass_matrix(self, x: jax.Array) -> jax.Array:
        """D(q), shape (N + 1, N + 1), symmetric positive definite."""
        return jnp.array(self._mass_matrix(*self._terms(jnp.asarray(x))))

    def ode(self, x: jax.Array, u) -> jax.Array:
        """Continuous dynamics x_dot = f(x, u); ``x`` (2N + 2,), ``u`` (1,) or scalar."""
        x = jnp.asarray(x)
        force = jnp.reshape(jnp.asarray(u, dtype=x.dtype), (-1,))[0]
        a, _, b = self.coefficients()
        N = self.rods
        sc, diff = self._terms(x)
        w = [x[3 + 2 * i] ** 2 for i in range(N)]
        r = [force + sum(a[j] * sc[j][0] * w[j] for j in range(N))]
        for i in range(N):
            coupling = sum(
                (b[i, j] * diff[i, j][0] if i < j else -b[j, i] * diff[j, i][0]) * w[j]
                for j in range(N)
                if j != i
            )
            r.append(self.g * a[i] * sc[i][0] - coupling)
        q_dd = solve_spd(self._mass_matrix(sc, diff), r)
        return jnp.stack([v for i in range(N + 1) for v in (x[1 + 2 * i], q_dd[i])])

    def energy(self, x: jax.Array) -> jax.Array:
        """E = 1/2 q_dot^T D q_dot + g sum_i a_i cos th_i."""
        x = jnp.asarray(x)
        sc, diff = self._terms(x)
        D = self._mass_matrix(sc, diff)
        q_dot = [x[1 + 2 * i] for i in range(self.rods + 1)]
        n = self.rods + 1
        kinetic = 0.5 * sum(D[i][j] * q_dot[i] * q_dot[j] for i in range(n) for j in range(n))
        a, _, _ = self.coefficients()
        return kinetic + self.g * sum(a[i] * sc[i][1] for i in range(self.rods))
