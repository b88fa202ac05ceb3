"""Integrators that turn a continuous system into a discrete step ``x_next = F(x, u)``.

Every integrator has the signature ``integrator(system, x, u, dt) -> x_next`` and works for
any system object with an ``ode(x, u)`` method (semi-implicit Euler also needs
``position_indices`` and ``velocity_indices``, with ``x_dot[position] = x[velocity]``).

``Discretization`` bundles a system, a step length and an integrator name into one pytree:
the system's parameters and ``dt`` are traced data, the integrator and the number of
substeps are static.  The same class serves as a controller's coarse internal model
(one RK4 step of 50 ms) and as an accurate plant (many substeps per control interval).

RK4 is evaluated as written, four model evaluations in a row, but differentiated through
a loop over its four stages (a custom JVP, ``_rk4_stage_loop``): XLA then compiles the
model's derivative code once instead of four times, in every Jacobian, Hessian and tensor
of a solver.  The ``default`` preset (RK4 x 2) compiled its iLQR step in 2.7-2.9 instead
of 4.1-4.3 s and its DDP step in 3.5-4.2 instead of 5.3-6.4 s.  The price is in the
steps: a loop is one kernel on one core and a few of XLA's optimisations stop at its
boundary.  iLQR's Jacobians with two substeps took 1.23x as long (1.01x with one), its
step 1.14x pinned to one core; DDP's step 0.91x pinned but 1.14-1.3x on both cores, where
XLA had split the straight-line tensor code between them (the development CPU).  Primal
steps (rollouts, MPPI, the plant) are unchanged: a loop there made iLQR's step 1.2x as
long.  The values are the formula's up to rounding.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero
from jax.extend.core import valid_jaxtype

from swingup.errors import ConfigError
from swingup.pytree import checked_dataclass, concrete, positive_int


def derivative(system, x, u):
    """``system.ode(x, u)``, computed once per evaluation (behind an optimization barrier).

    An ODE returns its components as one stacked vector.  XLA:CPU fuses the integrator's
    arithmetic with the ODE and emits a fused stack element by element, each element with
    its own copy of everything it depends on: the six components of the cart-pole's step
    each re-evaluated the sines, cosines and the 3x3 solve.  The barrier makes XLA store
    the derivative first.  The values are unchanged up to rounding (XLA may contract
    multiply-adds differently around the barrier); the model step under ``vmap`` took
    12.0 -> 6.6 ns per sample in float32 on the development CPU.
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
    """Classical fourth-order Runge-Kutta with u held constant (zero-order hold).

    Evaluated as written, differentiated through a loop over its stages (module
    docstring); a system that is not a pytree of arrays is differentiated through the
    written-out formula."""
    leaves, treedef = jax.tree.flatten(system)
    if not all(valid_jaxtype(leaf) for leaf in leaves):
        return _rk4_formula(system, x, u, dt)
    return _rk4_flat(treedef, leaves, x, u, dt)


def _rk4_formula(system, x, u, dt):
    k1 = derivative(system, x, u)
    k2 = derivative(system, x + 0.5 * dt * k1, u)
    k3 = derivative(system, x + 0.5 * dt * k2, u)
    k4 = derivative(system, x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _rk4_stage_loop(system, x, u, dt):
    """``rk4`` as a loop over its four stages, the same arithmetic in the same order.

    The loop carries k and the weighted sum k1 + 2 k2 + 2 k3 + k4 stacked in one array:
    as two arrays, XLA gave them different layouts and computed k twice per stage.  The
    carry has the dtype the formula's stages have (a float32 state with float64
    parameters or dt promotes, as in the formula)."""
    dtype = jnp.result_type(x, dt, jax.eval_shape(system.ode, x, u).dtype)
    nodes = jnp.array([0.0, 0.5, 0.5, 1.0], dtype=dtype)
    weights = jnp.array([1.0, 2.0, 2.0, 1.0], dtype=dtype)

    def stage(i, carry):
        k = derivative(system, x + nodes[i] * dt * carry[0], u)
        return jnp.stack([k, carry[1] + weights[i] * k])

    # zeros that carry x's batching and tangent (a select XLA folds away): JAX's loop
    # transformations then find the carry's type in one pass over the body, not two
    zeros = jnp.where(False, jnp.stack([x, x]), 0.0).astype(dtype)
    carry = jax.lax.fori_loop(0, 4, stage, zeros)
    return x + dt / 6.0 * carry[1]


# The system goes in as its leaves: a tangent system (zero masses) would fail its checks.
@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _rk4_flat(treedef, leaves, x, u, dt):
    return _rk4_formula(treedef.unflatten(leaves), x, u, dt)


@functools.partial(_rk4_flat.defjvp, symbolic_zeros=True)
def _rk4_flat_jvp(treedef, primals, tangents):
    """The stage loop's JVP along the perturbed inputs only: a zero tangent (the model's
    parameters, dt) would otherwise be carried through every operation."""
    flat, structure = jax.tree.flatten(primals)
    flat_tangents = jax.tree.leaves(tangents, is_leaf=_is_zero)
    moved = [i for i, t in enumerate(flat_tangents) if not _is_zero(t)]

    def loop(*perturbed):
        values = list(flat)
        for i, value in zip(moved, perturbed, strict=True):
            values[i] = value
        leaves, x, u, dt = structure.unflatten(values)
        return _rk4_stage_loop(treedef.unflatten(leaves), x, u, dt)

    return jax.jvp(loop, [flat[i] for i in moved], [flat_tangents[i] for i in moved])


def _is_zero(tangent) -> bool:
    return isinstance(tangent, SymbolicZero)


INTEGRATORS = {"euler": euler, "semi_implicit_euler": semi_implicit_euler, "rk4": rk4}


@checked_dataclass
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
        object.__setattr__(self, "substeps", positive_int(self.substeps, "substeps"))
        dt = concrete(self.dt)
        if dt is not None and dt.size == 1 and not (math.isfinite(dt.item()) and dt.item() > 0):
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
