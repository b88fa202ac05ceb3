"""What "swung up" means for a system: its goal, its goal error and its random starts.

A ``Task`` holds the goal state x*, which coordinates are angles (wrapped to [-pi, pi)
in every error), the weights W of the goal error ``||W (x - x*)||_2``, the threshold
below which a state is *at the goal*, the default start (``hanging``), the coordinate
of a cart on a rail (``cart_index``, None for a fixed base) and the half-length of that
rail (``track``: a cart beyond it has left the rig).  Every system of
``swingup.systems`` has one (``system.task``); for a system of your own, build one::

    Task(goal=(0.0, 0.0), weights=(1.0, 0.1), angle_indices=(0,), hanging=(math.pi, 0.0))

or ``Task.for_system(system)``, which weighs each angle by 1 and each angle's rate by
0.1 (the paper's choice for the cart double pendulum, W = diag(0, 0, 1, 0.1, 1, 0.1)).

Random starts (``random_start``) draw, from one NumPy generator and in this order: each
cart position uniform in +-``cart_range``, each angle uniform in [-pi, pi], each angle's
rate uniform in +-``rate_range``; every other coordinate starts at the goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from swingup.angles import state_error
from swingup.errors import ConfigError

#: The paper's goal threshold: a state is at the goal when its goal error is below it.
GOAL_THRESHOLD = 0.2


@dataclass(frozen=True)
class Task:
    """Goal, goal error and random starts of a swing-up (module docstring).  Shapes: the
    tuples ``goal``, ``weights`` and ``hanging`` have one entry per state."""

    goal: tuple[float, ...]
    weights: tuple[float, ...]
    angle_indices: tuple[int, ...] = ()
    threshold: float = GOAL_THRESHOLD
    hanging: tuple[float, ...] | None = None
    cart_index: int | None = None
    track: float = math.inf
    #: the rates drawn in +-rate_range by ``random_start`` (default: each angle's next entry)
    rate_indices: tuple[int, ...] | None = field(default=None)

    def __post_init__(self) -> None:
        n = len(self.goal)
        for name in ("goal", "weights", "hanging", "angle_indices", "rate_indices"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(value))
        if len(self.weights) != n or (self.hanging is not None and len(self.hanging) != n):
            raise ConfigError(
                f"a task's goal, weights and hanging state need one entry per state: got "
                f"{n}, {len(self.weights)} and {len(self.hanging or self.goal)}"
            )
        if not all(np.isfinite(self.goal)) or not all(
            math.isfinite(w) and w >= 0 for w in self.weights
        ):
            raise ConfigError("a task's goal must be finite and its weights finite and >= 0")
        indices = [*self.angle_indices, *(self.rate_indices or ())]
        if self.cart_index is not None:
            indices.append(self.cart_index)
        if not all(0 <= i < n for i in indices):
            raise ConfigError(f"a task's indices {indices} must index a state of {n} entries")
        if not (math.isfinite(self.threshold) and self.threshold > 0):
            raise ConfigError(f"a task's threshold must be positive, got {self.threshold}")
        if not self.track > 0:
            raise ConfigError(f"a task's track must be positive (inf: none), got {self.track}")
        if self.rate_indices is None:
            object.__setattr__(self, "rate_indices", tuple(i + 1 for i in self.angle_indices))

    @classmethod
    def for_system(cls, system, **overrides) -> Task:
        """The task of a system that has ``state_dim`` and ``angle_indices``: goal 0,
        weight 1 per angle and 0.1 per angle's rate, hanging = every angle at pi; a system
        whose ``base`` is "cart" has its cart at coordinate 0."""
        n, angles = system.state_dim, tuple(getattr(system, "angle_indices", ()))
        weights = [0.0] * n
        hanging = [0.0] * n
        for i in angles:
            weights[i], hanging[i] = 1.0, math.pi
            if i + 1 < n and i + 1 not in angles:
                weights[i + 1] = 0.1
        cart = 0 if getattr(system, "base", None) == "cart" else None
        return cls(**{"goal": (0.0,) * n, "weights": tuple(weights), "angle_indices": angles,
                      "hanging": tuple(hanging), "cart_index": cart, **overrides})  # fmt: skip

    @property
    def state_dim(self) -> int:
        return len(self.goal)

    def goal_error(self, x: jax.Array) -> jax.Array:
        """||W e|| of one state (n,) or a batch (..., n), e = x - x* with the angle
        entries wrapped; ConfigError on states of another size."""
        x = jnp.asarray(x, dtype=float)
        if x.shape[-1:] != (self.state_dim,):
            raise ConfigError(
                f"this task's goal error weighs states of {self.state_dim} entries, got "
                f"states of shape {x.shape}"
            )
        goal = jnp.asarray(self.goal, dtype=float)
        return _goal_error(x, goal, jnp.asarray(self.weights, dtype=float), self.angle_indices)

    def cart_position(self, states: np.ndarray) -> np.ndarray:
        """The cart's position in ``states`` (..., n) (0 for a fixed base), shape (...)."""
        states = np.asarray(states)
        if self.cart_index is None:
            return np.zeros(states.shape[:-1])
        return states[..., self.cart_index]

    def random_start(
        self, rng: np.random.Generator, rate_range: float = 2.0, cart_range: float = 0.5
    ) -> np.ndarray:
        """One random initial state (n,) drawn from ``rng`` (module docstring)."""
        x0 = np.asarray(self.goal, dtype=float).copy()
        if self.cart_index is not None:
            x0[self.cart_index] += rng.uniform(-cart_range, cart_range)
        angles, rates = list(self.angle_indices), list(self.rate_indices)
        x0[angles] = rng.uniform(-np.pi, np.pi, len(angles))
        x0[rates] = rng.uniform(-rate_range, rate_range, len(rates))
        return x0


@partial(jax.jit, static_argnames="angle_indices")
def _goal_error(x, goal, weights, angle_indices):
    e = jnp.vectorize(lambda s: state_error(s, goal, angle_indices), signature="(n)->(n)")(x)
    return jnp.linalg.norm(e * weights, axis=-1)
