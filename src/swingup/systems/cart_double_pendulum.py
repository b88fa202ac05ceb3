"""The double inverted pendulum on a cart (Liu & Zhang, eqs. 1-2).

Notation
--------
State ``x = [p, p_dot, th1, th1_dot, th2, th2_dot]`` (paper eq. 1): cart position and
absolute rod angles measured from the upward vertical (upright = 0, hanging = pi), each
followed by its rate.  Input ``u``: horizontal force on the cart, shape ``(1,)``.

With ``q = [p, th1, th2]`` the equations of motion are (paper eq. 2)

    D(q) q_dd + C(q, q_d) q_d + G(q) = H u,

    d1 = m0 + m1 + m2,   d2 = (m1/2 + m2) L1,   d3 = m2 L2 / 2,
    d4 = (m1/3 + m2) L1^2,   d5 = m2 L1 L2 / 2,   d6 = m2 L2^2 / 3,
    f1 = (m1/2 + m2) L1 g,   f2 = m2 L2 g / 2,

    D = [[d1, d2 c1, d3 c2], [d2 c1, d4, d5 c12], [d3 c2, d5 c12, d6]],
    C q_d = [-d2 s1 th1_d^2 - d3 s2 th2_d^2,  d5 s12 th2_d^2,  -d5 s12 th1_d^2],
    G = [0, -f1 s1, -f2 s2],   H = [1, 0, 0],

with c1 = cos th1, s12 = sin(th1 - th2) and so on.  The paper prints the gravity term of
rod 1 as ``(m1 + m2)/2 L1 g``; the Lagrangian of uniform rods gives ``(m1/2 + m2) L1 g``
(matching d2).  ``gravity_typo=True`` reproduces the printed, non-physical term that the
authors' code used; it is off by default.

Total energy ``E = 1/2 q_d^T D q_d + f1 cos th1 + f2 cos th2`` is conserved for u = 0 and
obeys ``dE/dt = u p_dot`` otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import jax
import jax.numpy as jnp

from swingup.pytree import checked_dataclass
from swingup.systems.mechanics import Link, check_positive, uniform_rod
from swingup.systems.storing import stored
from swingup.systems.trig import sincos
from swingup.task import Task

PHYSICAL_PARAMETERS = ("m0", "m1", "m2", "L1", "L2", "g")


def solve_sym3(a, b, c, d, e, f, r0, r1, r2):
    """Solve D y = r for the symmetric 3x3 D = [[a, b, c], [b, d, e], [c, e, f]] by its
    cofactors, y = adj(D) r / det(D).  Scalars in, scalars out: one division and a few
    dozen multiply-adds that XLA fuses, no library call and no intermediate 3x3 array
    (D is SPD and well conditioned here; the residual is at rounding level)."""
    A00, A01, A02 = d * f - e * e, c * e - b * f, b * e - c * d
    A11, A12, A22 = a * f - c * c, b * c - a * e, a * d - b * b
    inv_det = 1.0 / (a * A00 + b * A01 + c * A02)
    y0 = (A00 * r0 + A01 * r1 + A02 * r2) * inv_det
    y1 = (A01 * r0 + A11 * r1 + A12 * r2) * inv_det
    y2 = (A02 * r0 + A12 * r1 + A22 * r2) * inv_det
    return y0, y1, y2


@checked_dataclass
@dataclass(frozen=True)
class CartDoublePendulum:
    """Cart carrying two uniform rods in series; physical parameters are traced data.

    Defaults are the paper authors' parameters (m0 = 1 kg, m1 = m2 = 0.1 kg,
    L1 = L2 = 0.5 m, g = 9.81 m/s^2).  Because the parameters are pytree leaves, a jitted
    function that takes the model as an argument does not recompile when a mass changes,
    and a model with array-valued parameters can be ``vmap``-ed over.

    Example
    -------
    >>> model = CartDoublePendulum(m0=1.5, m1=0.5, m2=0.75, L1=0.5, L2=0.75)
    >>> model.ode(jnp.zeros(6), 1.0)  # doctest: +SKIP
    """

    m0: float = 1.0
    m1: float = 0.1
    m2: float = 0.1
    L1: float = 0.5
    L2: float = 0.5
    g: float = 9.81
    gravity_typo: bool = field(default=False, metadata=dict(static=True))

    state_dim: ClassVar[int] = 6
    control_dim: ClassVar[int] = 1
    state_names: ClassVar[tuple[str, ...]] = ("p", "p_dot", "th1", "th1_dot", "th2", "th2_dot")
    state_units: ClassVar[tuple[str, ...]] = ("m", "m/s", "rad", "rad/s", "rad", "rad/s")
    angle_indices: ClassVar[tuple[int, ...]] = (2, 4)
    position_indices: ClassVar[tuple[int, ...]] = (0, 2, 4)
    velocity_indices: ClassVar[tuple[int, ...]] = (1, 3, 5)
    #: what the chain hangs from (``points``): a cart that moves along x (state 0)
    base: ClassVar[str] = "cart"

    def __post_init__(self) -> None:
        for name in PHYSICAL_PARAMETERS:
            check_positive(name, getattr(self, name))

    # -- terms of eq. (2) ---------------------------------------------------------------
    def coefficients(self):
        """The constants (d1, ..., d6, f1, f2) of eq. (2) (module docstring: D and G)."""
        m0, m1, m2, L1, L2, g = (self.m0, self.m1, self.m2, self.L1, self.L2, self.g)
        d1 = m0 + m1 + m2
        d2 = (m1 / 2 + m2) * L1
        d3 = m2 * L2 / 2
        d4 = (m1 / 3 + m2) * L1**2
        d5 = m2 * L1 * L2 / 2
        d6 = m2 * L2**2 / 3
        f1 = ((m1 + m2) / 2 if self.gravity_typo else (m1 / 2 + m2)) * L1 * g
        f2 = m2 * L2 * g / 2
        return d1, d2, d3, d4, d5, d6, f1, f2

    @staticmethod
    def _trig(x: jax.Array, store: bool = False):
        """(sin, cos) of th1, th2 and th1 - th2, the last from the difference formulas
        (with ``store``, those of th1 and th2 computed once and stored,
        ``swingup.systems.storing``)."""
        s1, c1, s2, c2 = (*sincos(x[2]), *sincos(x[4]))
        if store:
            s1, c1, s2, c2 = stored(s1, c1, s2, c2)
        return (s1, c1), (s2, c2), (s1 * c2 - c1 * s2, c1 * c2 + s1 * s2)

    @property
    def task(self) -> Task:
        """The paper's: upright, goal error with W = diag(0, 0, 1, 0.1, 1, 0.1) below 0.2,
        from hanging ``(0, 0, pi, 0, pi, 0)``; the cart is state 0."""
        return Task.for_system(self, cart_index=0)

    def links(self) -> tuple[Link, Link]:
        """The two uniform rods, from the cart out."""
        return uniform_rod(self.m1, self.L1), uniform_rod(self.m2, self.L2)

    def points(self, x: jax.Array) -> jax.Array:
        """The chain as drawn, (3, 2) of (x, y) [m]: the pivot on the cart (p, 0), the joint
        pivot + L1 (sin th1, cos th1), the tip joint + L2 (sin th2, cos th2)."""
        x = jnp.asarray(x)
        p, th1, th2 = x[0], x[2], x[4]
        joint = jnp.stack([p + self.L1 * jnp.sin(th1), self.L1 * jnp.cos(th1)])
        tip = joint + jnp.stack([self.L2 * jnp.sin(th2), self.L2 * jnp.cos(th2)])
        return jnp.stack([jnp.stack([p, jnp.zeros_like(p)]), joint, tip])

    def mass_matrix(self, x: jax.Array) -> jax.Array:
        """D(q) of eq. (2), shape (3, 3), symmetric positive definite."""
        d1, d2, d3, d4, d5, d6, _, _ = self.coefficients()
        (_, c1), (_, c2), (_, c12) = self._trig(jnp.asarray(x))
        return jnp.array([[d1, d2 * c1, d3 * c2], [d2 * c1, d4, d5 * c12], [d3 * c2, d5 * c12, d6]])

    def ode(self, x: jax.Array, u) -> jax.Array:
        """Continuous dynamics x_dot = f(x, u); ``x`` (6,), ``u`` (1,) or scalar -> (6,).

        Solves D q_dd = H u - C q_d - G in closed form (``solve_sym3``), never an explicit
        inverse.  Written in scalars with cos(th1 - th2), sin(th1 - th2) from the angle
        difference formulas: four transcendentals per call (``sincos``, vectorised under
        ``vmap``).  Under ``vmap`` the sines and cosines, then D's off-diagonal entries and
        the right-hand side, are computed once and stored (``swingup.systems.storing``),
        and the three accelerations read them.
        """
        x = jnp.asarray(x)
        force = jnp.reshape(jnp.asarray(u, dtype=x.dtype), (-1,))[0]
        d1, d2, d3, d4, d5, d6, f1, f2 = self.coefficients()
        th1_d, th2_d = x[3], x[5]
        (s1, c1), (s2, c2), (s12, c12) = self._trig(x, store=True)
        w1, w2 = th1_d**2, th2_d**2
        r0 = force + d2 * s1 * w1 + d3 * s2 * w2  # H u - C q_d - G, row by row
        r1 = f1 * s1 - d5 * s12 * w2
        r2 = f2 * s2 + d5 * s12 * w1
        b, c, e, r0, r1, r2 = stored(d2 * c1, d3 * c2, d5 * c12, r0, r1, r2)
        p_dd, th1_dd, th2_dd = solve_sym3(d1, b, c, d4, e, d6, r0, r1, r2)
        return jnp.stack([x[1], p_dd, th1_d, th1_dd, th2_d, th2_dd])

    def energy(self, x: jax.Array) -> jax.Array:
        """Total mechanical energy E = 1/2 q_d^T D q_d + f1 cos th1 + f2 cos th2, in scalars
        (MPPI's energy shaping evaluates it per sample and step)."""
        x = jnp.asarray(x)
        d1, d2, d3, d4, d5, d6, f1, f2 = self.coefficients()
        (_, c1), (_, c2), (_, c12) = self._trig(x)
        p_d, w1, w2 = x[1], x[3], x[5]
        kinetic = 0.5 * (d1 * p_d**2 + d4 * w1**2 + d6 * w2**2) + (
            d2 * c1 * p_d * w1 + d3 * c2 * p_d * w2 + d5 * c12 * w1 * w2
        )
        return kinetic + f1 * c1 + f2 * c2
