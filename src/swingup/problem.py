"""A finite-horizon optimal control problem: discrete dynamics + cost + horizon + bounds.

    minimise  J(x0, u_0..u_{H-1}) = sum_{k<H} l(x_k, u_k) + l_N(x_H)
    s.t.      x_{k+1} = F(x_k, u_k),   |u_k| <= u_max  (elementwise).

Dynamics and cost parameters and ``u_max`` are traced data; only ``horizon`` is static.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from swingup.errors import ConfigError
from swingup.functions import Cost
from swingup.pytree import checked_dataclass, concrete, positive_int
from swingup.runtime import require_x64


@checked_dataclass
@dataclass(frozen=True)
class Problem:
    """``dynamics`` has ``step(x, u)``, ``state_dim``, ``control_dim`` (a plain function:
    ``swingup.functions.Dynamics``); ``cost`` has ``stage(x, u)`` and ``terminal(x)``, or is
    a plain function ``l(x, u)`` (then the terminal cost is zero); ``u_max`` scalar or
    (m,), ``None``/``inf`` for no limit.  Needs float64 (``swingup.configure()``)."""

    dynamics: Any
    cost: Any
    horizon: int = field(metadata=dict(static=True))
    u_max: jax.Array | None = None

    def __post_init__(self) -> None:
        require_x64("a swingup Problem")
        object.__setattr__(self, "horizon", positive_int(self.horizon, "horizon"))
        if not hasattr(self.dynamics, "step"):
            raise ConfigError(
                "dynamics needs step(x, u), state_dim and control_dim: wrap a plain function "
                "as swingup.Dynamics(step, state_dim, control_dim), or a continuous one as "
                "swingup.Discretization(swingup.System(ode, state_dim, control_dim), dt)"
            )
        if callable(self.cost) and not hasattr(self.cost, "stage"):
            object.__setattr__(self, "cost", Cost(self.cost))
        m = self.control_dim
        if self.u_max is not None and jnp.shape(self.u_max) not in ((), (m,)):
            raise ConfigError(
                f"u_max must be a scalar or of shape ({m},) (one limit per input), got shape "
                f"{jnp.shape(self.u_max)}"
            )
        u_max = None if self.u_max is None else concrete(self.u_max)
        if u_max is not None and not np.all(u_max > 0):  # NaN fails too
            raise ConfigError(
                f"u_max must be positive (inf or None: no limit), got {u_max.tolist()}"
            )
        check = getattr(self.cost, "check_dimensions", None)
        if check is not None:
            check(self.state_dim, self.control_dim)

    @property
    def bound(self) -> jax.Array:
        """u_max broadcast to (m,); inf where unbounded."""
        u_max = jnp.inf if self.u_max is None else jnp.asarray(self.u_max)
        return jnp.broadcast_to(u_max, (self.control_dim,))

    @property
    def state_dim(self) -> int:
        return self.dynamics.state_dim

    @property
    def control_dim(self) -> int:
        return self.dynamics.control_dim

    def checked_plan(self, x0, us, who: str, us_name: str = "us") -> tuple[jax.Array, jax.Array]:
        """``x0`` as a float (n,) and ``us`` as a float (H, m) (``us`` may be (H,) when m
        = 1); a ConfigError naming ``who`` (the solver) on any other shape: a plan of the
        right size in the wrong shape is not reshaped into another plan."""
        H, n, m = self.horizon, self.state_dim, self.control_dim
        x0, us = jnp.asarray(x0, dtype=float), jnp.asarray(us, dtype=float)
        if x0.shape != (n,):
            raise ConfigError(f"{who} x0 must have shape ({n},), got {x0.shape}")
        if us.shape != (H, m) and not (m == 1 and us.shape == (H,)):
            raise ConfigError(f"{who} {us_name} must have shape ({H}, {m}), got {us.shape}")
        return x0, us.reshape(H, m)

    def clip(self, us: jax.Array) -> jax.Array:
        """Project controls onto the box |u| <= u_max."""
        return jnp.clip(us, -self.bound, self.bound)

    def rollout(self, x0: jax.Array, us: jax.Array) -> jax.Array:
        """States ``xs`` (H+1, n) from ``x0`` (n,) under controls ``us`` (H, m)."""

        def step(x, u):
            x_next = self.dynamics.step(x, u)
            return x_next, x_next

        _, xs = jax.lax.scan(step, x0, us)
        return jnp.concatenate([x0[None], xs])

    def total_cost(self, xs: jax.Array, us: jax.Array) -> jax.Array:
        """J = sum_k l(x_k, u_k) + l_N(x_H) for ``xs`` (H+1, n), ``us`` (H, m)."""
        running = jax.vmap(self.cost.stage)(xs[:-1], us)
        return jnp.sum(running) + self.cost.terminal(xs[-1])


def check_state(x, n: int, name: str = "x0") -> jax.Array:
    """``x`` as a float array of shape (n,); ConfigError on a wrong shape, or on NaN/inf
    when the value is concrete (outside jit)."""
    x = jnp.asarray(x, dtype=float)
    if x.shape != (n,):
        raise ConfigError(f"{name} must have shape ({n},), got {x.shape}")
    if not isinstance(x, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(x))):
        raise ConfigError(f"{name} must be finite, got {np.asarray(x).tolist()}")
    return x
