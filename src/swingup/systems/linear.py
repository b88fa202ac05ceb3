"""A discrete linear system x_{k+1} = A x_k + B u_k, usable directly as ``Problem`` dynamics.

With a quadratic cost this is the linear-quadratic problem whose exact answer is the
finite-horizon Riccati solution (``swingup.solvers.lqr``): the reference the DDP and MPPI
tests check against.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class LinearSystem:
    """``A`` (n, n), ``B`` (n, m); ``step(x, u) = A x + B u``."""

    A: jax.Array
    B: jax.Array

    @property
    def state_dim(self) -> int:
        return self.A.shape[0]

    @property
    def control_dim(self) -> int:
        return self.B.shape[1]

    def step(self, x: jax.Array, u: jax.Array) -> jax.Array:
        return self.A @ x + self.B @ u
