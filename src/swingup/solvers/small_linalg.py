"""Matrix products and solves for the tiny matrices of a DDP knot (n, m of order 10).

On XLA:CPU each ``dot`` is a separate library call (about a microsecond each, far more
than the arithmetic of a 6x6 product) and it breaks the fusion of the elementwise work
around it.  Written as a broadcast multiply followed by a sum,

    (A B)_ik = sum_j A_ij B_jk,

the product becomes an ordinary reduction that XLA fuses with its neighbours.  Above
``SMALL`` entries per dimension the library ``matmul`` is used, so large problems keep
their BLAS speed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

SMALL = 16


def _is_small(*arrays: jax.Array) -> bool:
    return all(max(a.shape, default=1) <= SMALL for a in arrays)


def mm(a: jax.Array, b: jax.Array) -> jax.Array:
    """``a @ b`` for vectors and matrices (1-D or 2-D operands, numpy semantics)."""
    if not _is_small(a, b) or a.ndim > 2 or b.ndim > 2:
        return a @ b
    if a.ndim == 1 and b.ndim == 1:
        return jnp.sum(a * b)
    if a.ndim == 1:
        return jnp.sum(a[:, None] * b, axis=0)
    if b.ndim == 1:
        return jnp.sum(a * b[None, :], axis=1)
    return jnp.sum(a[:, :, None] * b[None, :, :], axis=1)


def solve(a: jax.Array, b: jax.Array) -> jax.Array:
    """``jnp.linalg.solve(a, b)``; a 1x1 system is a division (no LU call)."""
    if a.shape == (1, 1):
        return b / a[0, 0]
    return jnp.linalg.solve(a, b)
