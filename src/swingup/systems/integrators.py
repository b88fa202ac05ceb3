"""Integrators that turn a continuous system into a discrete step ``x_next = F(x, u)``.

Every integrator has the signature ``integrator(system, x, u, dt) -> x_next`` and works for
any system object with an ``ode(x, u)`` method (semi-implicit Euler also needs
``position_indices`` and ``velocity_indices``, with ``x_dot[position] = x[velocity]``).

``Discretization`` bundles a system, a step length and an integrator name into one pytree:
the system's parameters and ``dt`` are traced data, the integrator and the number of
substeps are static.  The same class serves as a controller's coarse internal model
(one RK4 step of 50 ms) and as an accurate plant (many substeps per control interval).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp

from swingup.errors import ConfigError


def derivative(system, x, u):
    """``system.ode(x, u)``, computed once per evaluation (behind an optimization barrier).

    An ODE returns its components as one stacked vector.  XLA:CPU fuses the integrator's
    arithmetic with the ODE and emits a fused stack element by element, each element with
    its own copy of everything it depends on: the six components of the cart-pole's step
    each re-evaluated the sines, cosines and the 3x3 solve.  The barrier makes XLA store
    the derivative first.  The values are unchanged up to rounding (XLA may contract
    multiply-adds differently around the barrier); the model step under ``vmap`` took
    12.0 -> 6.6 ns per sample in float32 on the development CPU (benchmarks/RESULTS.md).
    Differentiation and ``vmap`` keep the barrier.
    """
    return jax.lax.optimization_barrier(system.ode(x, u))


def euler(system, x, u, dt):
    """Explicit Euler: x + dt f(x, u)."""
    return x + dt * derivative(system, x, u)


def semi_implicit_euler(system, x, u, dt):
    """Symplectic (semi-implicit) Euler, as in the paper authors' code.

    Velocities first, v+ = v + dt a(x, u); then positions with the new velocity,
    q+ = q + dt v+.  Assembled entry by entry from the static index lists (no
    gather/scatter, which XLA cannot fuse).
    """
    x_dot = derivative(system, x, u)
    out = [x[i] for i in range(x.shape[0])]
    for p, v in zip(system.position_indices, system.velocity_indices, strict=True):
        out[v] = x[v] + dt * x_dot[v]
        out[p] = x[p] + dt * out[v]
    return jnp.stack(out)


def rk4(system, x, u, dt):
    """Classical fourth-order Runge-Kutta with u held constant (zero-order hold)."""
    k1 = derivative(system, x, u)
    k2 = derivative(system, x + 0.5 * dt * k1, u)
    k3 = derivative(system, x + 0.5 * dt * k2, u)
    k4 = derivative(system, x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


INTEGRATORS = {"euler": euler, "semi_implicit_euler": semi_implicit_euler, "rk4": rk4}


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Discretization:
    """Discrete-time dynamics: ``substeps`` integrator steps of ``dt / substeps``.

    ``step(x, u)`` advances one control interval ``dt`` with ``u`` held constant.
    """

    system: Any
    dt: float = 0.05
    integrator: str = field(default="rk4", metadata=dict(static=True))
    substeps: int = field(default=1, metadata=dict(static=True))

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise ConfigError(
                f"unknown integrator {self.integrator!r}; choose one of {sorted(INTEGRATORS)}"
            )
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ConfigError(f"substeps must be a positive integer, got {self.substeps!r}")
        if not isinstance(self.dt, jax.core.Tracer):
            try:
                dt = float(self.dt)
            except (TypeError, ValueError):
                return
            if not math.isfinite(dt) or dt <= 0.0:
                raise ConfigError(f"dt must be a positive number of seconds, got {self.dt!r}")

    @property
    def state_dim(self) -> int:
        return self.system.state_dim

    @property
    def control_dim(self) -> int:
        return self.system.control_dim

    def substep(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """One integrator step of ``dt / substeps``; ``step`` is ``substeps`` of them."""
        return INTEGRATORS[self.integrator](self.system, x, u, self.dt / self.substeps)

    def step(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """x_{k+1} = F(x_k, u_k); ``x`` (n,), ``u`` (m,) -> (n,)."""
        if self.substeps == 1:
            return self.substep(x, u)
        return jax.lax.fori_loop(0, self.substeps, lambda _, z: self.substep(z, u), x)
