"""The LQR hand-over near the target: a feedback that takes over from MPPI's samples.

With the infinite-horizon LQR at the target (``swingup.solvers.lqr_terminal``: gain K,
value matrix P) and the error to the cost's target ``dx = x - x*`` (angles wrapped,
clipped to ``+-error_limit`` if given), the LQR acts wherever

    V_r(x) = dr^T P dr < level,     dr = dx clipped to +-region_limit (if given),

and applies ``u = clip(-K dx)`` there.  ``region_limit`` bounds directions in which the
LQR tolerates large errors (a displaced or moving cart), so that they do not keep it
from acting; ``error_limit`` makes a far-away cart count as ``error_limit`` away, so that
the LQR pulls it back at a bounded rate.

``LQRHandover`` is an MPPI feedback (``swingup.solvers.mppi``, module docstring):
``MPPIController(problem, settings, feedback=LQRHandover(...))``.  At a current state
inside the region the LQR acts and no samples are drawn; outside, MPPI samples, and
the LQR also acts inside every sampled rollout once it enters the region, so that the
samples are scored by what the hybrid controller would really do.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from swingup.costs import check_nonnegative, error_of
from swingup.problem import Problem
from swingup.pytree import checked_dataclass


@checked_dataclass
@dataclass(frozen=True)
class LQRHandover:
    """The LQR ``u = clip(-K dx)`` inside ``V_r(x) < level`` (module docstring).

    Shapes: ``gain`` K (m, n), ``value_matrix`` P (n, n), ``error_limit`` and
    ``region_limit`` (n,) or None; ``level`` a scalar.  Traced data, all of it.
    """

    gain: jax.Array
    value_matrix: jax.Array
    level: float
    error_limit: jax.Array | None = None
    region_limit: jax.Array | None = None

    def __post_init__(self) -> None:
        check_nonnegative("hand-over", level=self.level)

    def error(self, problem: Problem, x: jax.Array) -> jax.Array:
        """``dx`` (n,): the error to the problem's target, clipped to ``+-error_limit``."""
        return error_of(problem.cost, x, self.error_limit)

    def takes_over(self, problem: Problem, x: jax.Array) -> jax.Array:
        """True where the LQR acts: ``V_r(x) < level``."""
        dx = self.error(problem, x)
        if self.region_limit is not None:
            dx = jnp.clip(dx, -self.region_limit, self.region_limit)
        return dx @ self.value_matrix @ dx < self.level

    def policy(self, problem: Problem, x: jax.Array, v: jax.Array) -> jax.Array:
        """The control (m,) applied at ``x``: ``clip(-K dx)`` inside the region, else the
        sampled ``v``."""
        u_lqr = problem.clip(-self.gain @ self.error(problem, x))
        return jnp.where(self.takes_over(problem, x), u_lqr, v)
