"""Named, weighted cost terms for tracking an upright target.

Error ``e = x - x_target`` with the angle entries wrapped to [-pi, pi).  Terms:

- ``state``:     e^T diag(Q) e                     (the paper's quadratic tracking term)
- ``control``:   R u^2  (sum over inputs)          (effort)
- ``angle_cos``: sum_i w_i (1 - cos(th_i - th_i*))  (a smooth, 2-pi periodic angle
                  feature: unlike the wrapped square it has no kink at the hanging
                  state, which helps sampling and Newton methods swing up)
- ``cart_wall``: w max(0, |p - p*| - p_limit)^2  (penalty beyond a soft track limit,
                  zero inside it)

Running cost ``stage(x, u) = state + control + angle_cos + cart_wall``; terminal cost
``terminal(x) = terminal_scale * (state + angle_cos + cart_wall)``.  Every weight is traced
data, so a weight sweep never recompiles -- except that ``angle_cos=None`` (no angle
feature, what ``build_cost`` makes of all-zero weights) and an array are two structures.
``terms(x, u)`` returns each named term, for logging and plots.

Terms that wrap any cost (``stage(x, u)``, ``terminal(x)``; the wrapped cost's ``target``
x* and ``angle_indices`` pass through, ``target_of``, ``error_of``):

- ``EnergyShaped``: running cost ``stage(x, u) + weight (E(x) - E(x*))^2`` with a model's
  ``energy`` E: guidance towards the target's energy for horizons too short to see the
  top from the bottom (zero to 4th order at the target).
- ``ValueTerminal``: terminal cost ``terminal_weight terminal(x) + value_weight V(x)``,
  ``V(x) = dx^T P dx`` (``value_matrix`` P; ``dx`` the error to x*, clipped to
  ``+-error_limit`` if given), e.g. the Riccati value of the LQR at the target from
  ``swingup.solvers.lqr_terminal``; without P only the scaled terminal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from swingup.angles import state_error
from swingup.errors import ConfigError
from swingup.pytree import checked_dataclass, concrete
from swingup.systems.trig import sincos


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class TrackingCost:
    """Quadratic tracking cost with wrapped angle errors plus optional shaping terms.

    Shapes: ``Q`` (n,), ``R`` (m,) or scalar, ``target`` (n,) (None: zero), ``angle_cos``
    (len(angle_indices),) or scalar (None: no angle feature).
    """

    Q: jax.Array
    R: jax.Array | float
    terminal_scale: float = 10.0
    target: jax.Array | None = None
    angle_cos: jax.Array | None = None
    cart_wall: float = 0.0
    cart_limit: float = 1.0
    angle_indices: tuple[int, ...] = field(default=(2, 4), metadata=dict(static=True))

    def check_dimensions(self, n: int, m: int) -> None:
        """ConfigError unless the cost fits states of ``n`` and controls of ``m`` entries
        (``Problem`` calls it): out-of-range angle indices would be clamped by JAX."""
        if not all(0 <= i < n for i in self.angle_indices):
            raise ConfigError(
                f"TrackingCost angle_indices {self.angle_indices} do not index a state of {n} "
                "entries (the default (2, 4) is the cart double pendulum's: pass your system's)"
            )
        sizes = {"Q": n, "target": n, "R": m, "angle_cos": len(self.angle_indices)}
        for name, size in sizes.items():
            value = getattr(self, name)
            if value is not None and np.shape(value) not in ((), (size,)):
                raise ConfigError(
                    f"TrackingCost {name} must be a scalar or have shape ({size},), "
                    f"got {np.shape(value)}"
                )

    def terms(self, x: jax.Array, u: jax.Array | None) -> dict[str, jax.Array]:
        """Each named term of the running cost (``u=None``: terminal, no control term)."""
        target = jnp.zeros_like(x) if self.target is None else jnp.asarray(self.target)
        e = state_error(x, target, self.angle_indices)
        angles = jnp.stack([e[i] for i in self.angle_indices]) if self.angle_indices else e[:0]
        if self.angle_cos is None:  # no cosines to evaluate (0 * cos would still cost them)
            angle_cos = jnp.zeros((), e.dtype)
        else:
            angle_cos = jnp.sum(jnp.asarray(self.angle_cos) * (1.0 - sincos(angles)[1]))
        overshoot = jnp.abs(x[0] - target[0]) - self.cart_limit
        terms = {
            "state": jnp.sum(jnp.asarray(self.Q) * e**2),
            "angle_cos": angle_cos,
            "cart_wall": self.cart_wall * jax.nn.relu(overshoot) ** 2,
        }
        if u is not None:
            terms["control"] = jnp.sum(jnp.asarray(self.R) * jnp.reshape(u, (-1,)) ** 2)
        return terms

    def stage(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """Running cost l(x, u)."""
        return sum(self.terms(x, u).values())

    def terminal(self, x: jax.Array) -> jax.Array:
        """Terminal cost l_N(x) = terminal_scale * (all terms but the control term)."""
        return self.terminal_scale * sum(self.terms(x, None).values())


def target_of(cost, n: int, dtype=float) -> jax.Array:
    """The target state (n,) of ``cost`` (zeros of ``dtype`` when it has none).  A floating
    target keeps its dtype: a float32 solve's problem is cast, and a float64 target
    would widen every sample's error to float64."""
    target = getattr(cost, "target", None)
    if target is None:
        return jnp.zeros(n, dtype)
    target = jnp.asarray(target)
    return target if jnp.issubdtype(target.dtype, jnp.floating) else target.astype(dtype)


def error_of(cost, x: jax.Array, limit: jax.Array | None = None) -> jax.Array:
    """``x - x*`` (n,) with the cost's angle entries wrapped to [-pi, pi) (plain difference
    if the cost declares no angles), clipped to ``+-limit`` (n,) when given (e.g. a
    far-away cart counts as ``limit`` away)."""
    angles = tuple(getattr(cost, "angle_indices", ()))
    dx = state_error(x, target_of(cost, x.shape[0], x.dtype), angles)
    return dx if limit is None else jnp.clip(dx, -limit, limit)


def check_nonnegative(owner: str, **weights) -> None:
    """ConfigError unless every concrete weight is finite and >= 0."""
    for name, weight in weights.items():
        value = concrete(weight)
        if value is not None and not np.all(np.isfinite(value) & (value >= 0)):
            raise ConfigError(f"{owner} {name} must be finite and >= 0, got {value.tolist()}")


@dataclass(frozen=True)
class _Wrapping:
    """A cost around ``cost``: the target, angles and dimension check are the wrapped
    cost's."""

    cost: Any

    @property
    def target(self) -> jax.Array | None:
        return getattr(self.cost, "target", None)

    @property
    def angle_indices(self) -> tuple[int, ...]:
        return tuple(getattr(self.cost, "angle_indices", ()))

    def check_dimensions(self, n: int, m: int) -> None:
        check = getattr(self.cost, "check_dimensions", None)
        if check is not None:
            check(n, m)


@checked_dataclass
@dataclass(frozen=True)
class EnergyShaped(_Wrapping):
    """``cost`` with the running term ``weight (E(x) - E(x*))^2``; ``model`` has
    ``energy(x) -> ()`` (e.g. the problem's ``dynamics.system``)."""

    model: Any
    weight: float = 1.0

    def __post_init__(self) -> None:
        if not hasattr(self.model, "energy"):
            raise ConfigError("energy shaping needs a model with an energy(x) method")
        check_nonnegative("energy shaping", weight=self.weight)

    def energy_error(self, x: jax.Array) -> jax.Array:
        """``E(x) - E(x*)`` for a state ``x`` (n,)."""
        energy = self.model.energy
        return energy(x) - energy(target_of(self.cost, x.shape[0], x.dtype))

    def stage(self, x: jax.Array, u: jax.Array) -> jax.Array:
        return self.cost.stage(x, u) + self.weight * self.energy_error(x) ** 2

    def terminal(self, x: jax.Array) -> jax.Array:
        return self.cost.terminal(x)


@checked_dataclass
@dataclass(frozen=True)
class ValueTerminal(_Wrapping):
    """``cost`` with the terminal cost ``terminal_weight l_N(x) + value_weight dx^T P dx``:
    ``value_matrix`` P (n, n) (None: no value term), ``error_limit`` (n,) or None."""

    value_matrix: jax.Array | None = None
    value_weight: float = 1.0
    terminal_weight: float = 1.0
    error_limit: jax.Array | None = None

    def __post_init__(self) -> None:
        weights = dict(terminal_weight=self.terminal_weight, value_weight=self.value_weight)
        check_nonnegative("value terminal", **weights)

    def value(self, x: jax.Array) -> jax.Array:
        """``V(x) = dx^T P dx`` with ``dx`` the error to the target, clipped to
        ``+-error_limit``."""
        dx = error_of(self.cost, x, self.error_limit)
        return dx @ self.value_matrix @ dx

    def stage(self, x: jax.Array, u: jax.Array) -> jax.Array:
        return self.cost.stage(x, u)

    def terminal(self, x: jax.Array) -> jax.Array:
        cost = self.terminal_weight * self.cost.terminal(x)
        if self.value_matrix is not None:
            cost = cost + self.value_weight * self.value(x)
        return cost
