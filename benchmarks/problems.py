"""The problems that swingup and the compared tools solve (``benchmarks.compare``,
``benchmarks.handwritten``): the paper's weights, the horizons' step lengths, the start
state, and the shared DDP problem on the pinocchio coordinates (see ``benchmarks.compare``'s
docstring for why those coordinates).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from swingup.problem import Problem
from swingup.systems import CartDoublePendulum, Discretization

PAPER_Q = (50.0, 200.0, 1000.0, 130.0, 1000.0, 130.0)  # on (p, p_dot, th1, th1_dot, th2, th2_dot)
PAPER_R = 0.3
TERMINAL_SCALE = 10.0
DT = 0.05  # H = 10: the paper's 0.5 s horizon


def dt_for(horizon: int) -> float:
    """Step length: H = 10 at the paper's 50 ms; longer horizons keep the 0.5 s horizon
    with finer steps (semi-implicit Euler at 50 ms blows up over a 2.5 s fall)."""
    return DT * 10 / horizon if horizon > 10 else DT


X0 = (0.0, 0.0, 0.3, 0.0, 0.3, 0.0)
MPPI_SIGMA, MPPI_TEMPERATURE = 80.0, 0.1  # the paper's MPPI: sigma [N], lambda
FORCE_LIMIT = None  # the paper has no force limit
TORQUE_PENALTY = 1e14  # crocoddyl: weight on the two joint torques (exactly zero in swingup)


def to_relative(x):
    """swingup state (p, pd, th1, th1d, th2, th2d) -> pinocchio (q, v) with q2 relative."""
    p, pd, th1, th1d, th2, th2d = (x[..., i] for i in range(6))
    return np.stack([p, th1, th2 - th1, pd, th1d, th2d - th1d], axis=-1)


def from_relative(z):
    """Inverse of ``to_relative``."""
    p, q1, q2, v, w1, w2 = (z[..., i] for i in range(6))
    return np.stack([p, v, q1, w1, q1 + q2, w1 + w2], axis=-1)


def relative_weights() -> np.ndarray:
    """The paper's Q moved onto the pinocchio ordering (p, th1, q2, p_dot, th1_dot, w2)."""
    q = PAPER_Q
    return np.array([q[0], q[2], q[4], q[1], q[3], q[5]])


# ---- the shared DDP problem -------------------------------------------------------------------


class RelativeStateCost:
    """``sum_i w_i z_i^2 + R u^2`` with z the pinocchio coordinates (module docstring)."""

    def __init__(self, w, R, terminal_scale):
        self.w, self.R, self.terminal_scale = w, R, terminal_scale

    def _state(self, x):
        z = jnp.stack([x[0], x[2], x[4] - x[2], x[1], x[3], x[5] - x[3]])
        return jnp.sum(self.w * z**2)

    def stage(self, x, u):
        return self._state(x) + self.R * jnp.sum(u**2)

    def terminal(self, x):
        return self.terminal_scale * self._state(x)


jax.tree_util.register_dataclass(
    RelativeStateCost, data_fields=["w", "R", "terminal_scale"], meta_fields=[]
)


def shared_problem(horizon: int) -> Problem:
    dynamics = Discretization(CartDoublePendulum(), dt_for(horizon), "semi_implicit_euler")
    cost = RelativeStateCost(jnp.asarray(relative_weights()), PAPER_R, TERMINAL_SCALE)
    return Problem(dynamics, cost, horizon, FORCE_LIMIT)
