"""Angle coordinates: wrapping to [-pi, pi) and the error of a state whose angle entries
are wrapped, ``x - x*`` with ``e_i = wrap(x_i - x*_i)`` for i in ``angle_indices``
(the costs, the goal error and the LQR's error all use it).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero


def wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap angles to [-pi, pi): a - 2 pi floor((a + pi) / 2 pi).

    By ``floor`` rather than ``%``: XLA:CPU's floating remainder is a scalar library call
    per element (about 50x slower here), and MPPI wraps two angles per sample and step."""
    w = a - 2.0 * jnp.pi * jnp.floor((a + jnp.pi) / (2.0 * jnp.pi))
    w = jnp.where(w >= jnp.pi, w - 2.0 * jnp.pi, w)  # the quotient may round across an integer
    return jnp.where(w < -jnp.pi, w + 2.0 * jnp.pi, w)


@functools.partial(jax.custom_jvp, nondiff_argnums=(2,))
def state_error(x: jax.Array, target: jax.Array, angle_indices: tuple[int, ...]) -> jax.Array:
    """x - target with the angle entries wrapped to [-pi, pi).

    Evaluated entry by entry from the static indices (no gather/scatter, which XLA cannot
    fuse: MPPI evaluates it per sample and step), but differentiated as what it is, the
    tangent dx - dtarget (``_state_error_jvp``; the wrap subtracts a piecewise-constant
    multiple of 2 pi).  Through the entries, every cost gradient and Hessian of a solver
    carried the wraps' floors and selects and a slice, a stack and their transposes per
    entry: the ``default`` iLQR step's one kernel took 1.39 instead of 1.00 s to compile
    (the development CPU)."""
    e = x - target
    if not angle_indices:
        return e
    return jnp.stack([wrap_angle(e[i]) if i in angle_indices else e[i] for i in range(e.shape[0])])


@functools.partial(state_error.defjvp, symbolic_zeros=True)
def _state_error_jvp(angle_indices, primals, tangents):
    (x, target), (dx, dtarget) = primals, tangents
    value = state_error(x, target, angle_indices)
    if isinstance(dtarget, SymbolicZero):
        tangent = dx
    elif isinstance(dx, SymbolicZero):
        tangent = -dtarget
    else:
        tangent = dx - dtarget
    return value, jnp.broadcast_to(tangent, value.shape).astype(value.dtype)
