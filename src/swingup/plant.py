"""The simulated plant, which may differ from the controller's model.

A closed loop (``swingup.sim``) lets a controller act on a *plant*: anything with
``step(x, u) -> x_next``, ``dt``, ``state_dim`` and ``control_dim``.  A ``Discretization``
of the model is the simplest plant (plant = model).  ``Plant`` wraps such a discrete
system -- which may be a different system, with other masses and lengths, friction, its
own integrator and substeps, or a non-JAX simulator -- and adds what a real rig adds
around it:

- measurement noise: the controller sees ``y_k = x_k + sigma * n_k``, ``n_k ~ N(0, I)``,
  with a per-state ``measurement_noise`` sigma (n,);
- an actuator limit: the motor delivers ``sat(u) = clip(u, -u_max, u_max)``;
- input disturbances added to the cart force after the actuator: white force noise
  ``force_noise * w_k`` (N) and a scheduled impulse ``J`` (N s), spread over one control
  interval as the force ``J / dt`` at step ``impulse_step`` and every ``impulse_period``
  steps after it (0: once).

So the force on the plant is ``f_k = sat(u_k) + force_noise w_k + (J / dt) [k scheduled]``
and ``x_{k+1} = dynamics.step(x_k, f_k)``.

Every random draw is a pure function of the plant's key and the step index
(``fold_in(fold_in(key, k), stream)``), so an episode is reproducible from its key and
``vmap`` over keys gives independent episodes.

``Friction`` wraps a continuous system (``ode``, ``mass_matrix``, ``velocity_indices``)
with viscous generalised damping ``tau = -B q_dot``; its accelerations change by
``D(q)^-1 tau``.  ``serial_chain_damping`` builds B for a cart with a chain of rods in
absolute angles (cart friction b0; joint i between rod i-1 and rod i, or cart and rod 1,
with torque ``-b_i (th_i_dot - th_{i-1}_dot)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swingup.errors import ConfigError
from swingup.pytree import checked_dataclass, concrete

MEASUREMENT_STREAM = 1
FORCE_STREAM = 2


class PlantState(NamedTuple):
    """What the plant carries between steps: its PRNG key (fixed) and the step index."""

    key: jax.Array
    step: jax.Array  # () int


@checked_dataclass
@dataclass(frozen=True)
class Plant:
    """A discrete plant ``dynamics`` (``step(x, u)``, ``dt``, ``state_dim``,
    ``control_dim``) with measurement noise, actuator limit and input disturbances.

    All disturbance parameters are traced pytree leaves (changing them never recompiles;
    they can be ``vmap``-ed over).  ``measurement_noise`` is a scalar or (n,) standard
    deviation in state units; ``force_noise`` a standard deviation in N; ``impulse`` in
    N s at step ``impulse_step`` (and every ``impulse_period`` steps after, if > 0);
    ``u_max`` the actuator limit in N (inf: none).
    """

    dynamics: Any
    u_max: Any = jnp.inf
    measurement_noise: Any = 0.0
    force_noise: Any = 0.0
    impulse: Any = 0.0
    impulse_step: Any = 0
    impulse_period: Any = 0

    def __post_init__(self) -> None:
        checks = (
            ("u_max", lambda v: v > 0, "must be positive (inf: no limit)"),
            ("measurement_noise", lambda v: np.isfinite(v) & (v >= 0), "must be finite and >= 0"),
            ("force_noise", lambda v: np.isfinite(v) & (v >= 0), "must be finite and >= 0"),
            ("impulse", np.isfinite, "must be finite"),
        )
        whole = lambda v: np.isfinite(v) & (v >= 0) & (v == np.round(v))  # noqa: E731
        checks += (
            ("impulse_step", whole, "must be a whole number of steps >= 0"),
            ("impulse_period", whole, "must be a whole number of steps >= 0 (0: once)"),
        )
        for name, ok, rule in checks:
            value = concrete(getattr(self, name))
            if value is not None and not np.all(ok(value)):
                raise ConfigError(f"Plant {name} {rule}, got {value.tolist()}")
        m = self.control_dim
        if jnp.shape(self.u_max) not in ((), (m,)):
            raise ConfigError(
                f"Plant u_max must be a scalar or of shape ({m},), got shape "
                f"{jnp.shape(self.u_max)}"
            )

    @property
    def dt(self):
        return self.dynamics.dt

    @property
    def state_dim(self) -> int:
        return self.dynamics.state_dim

    @property
    def control_dim(self) -> int:
        return self.dynamics.control_dim

    def init(self, key: jax.Array) -> PlantState:
        """The plant's state at step 0; checks that the noise matches the state's shape."""
        shape = jnp.shape(self.measurement_noise)
        if shape not in ((), (self.state_dim,)):
            raise ConfigError(
                f"Plant measurement_noise must be a scalar or have shape ({self.state_dim},), "
                f"got {shape}"
            )
        return PlantState(key, jnp.asarray(0, dtype=jnp.int32))

    def _normal(self, state: PlantState, stream: int, shape) -> jax.Array:
        key = jax.random.fold_in(jax.random.fold_in(state.key, state.step), stream)
        return jax.random.normal(key, shape)

    def observe(self, x: jax.Array, state: PlantState) -> jax.Array:
        """The state the controller sees: ``x + measurement_noise * n``."""
        sigma = jnp.broadcast_to(jnp.asarray(self.measurement_noise, dtype=x.dtype), x.shape)
        return x + sigma * self._normal(state, MEASUREMENT_STREAM, x.shape)

    def saturate(self, u: jax.Array) -> jax.Array:
        """What the actuator delivers for the command ``u``: ``clip(u, -u_max, u_max)``."""
        u_max = jnp.asarray(self.u_max, dtype=jnp.result_type(u, float))
        return jnp.clip(u, -u_max, u_max)

    def force(self, u: jax.Array, state: PlantState) -> jax.Array:
        """The force acting on the plant at this step: saturated command, force noise and
        the scheduled impulse as ``J / dt`` over the interval."""
        u = self.saturate(jnp.asarray(u, dtype=float))
        noise = jnp.asarray(self.force_noise, dtype=u.dtype) * self._normal(
            state, FORCE_STREAM, u.shape
        )
        k, k0, period = state.step, self.impulse_step, self.impulse_period
        since = k - k0
        due = (since == 0) | ((period > 0) & (since > 0) & (since % jnp.maximum(period, 1) == 0))
        return u + noise + jnp.where(due, self.impulse / self.dt, 0.0)

    def advance(self, state: PlantState) -> PlantState:
        return PlantState(state.key, state.step + 1)

    def step(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """The noise-free transition ``dynamics.step(x, sat(u))`` (the ``step`` interface)."""
        return self.dynamics.step(x, self.saturate(u))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Friction:
    """``system`` with viscous damping: ``D(q) q_dd = ... - B q_dot`` (B (nq, nq)).

    Needs ``system.mass_matrix(x)`` (nq, nq) and ``system.velocity_indices``; the extra
    accelerations are ``D^-1 (-B q_dot)``, added to ``system.ode``.
    """

    system: Any
    damping: jax.Array

    @property
    def state_dim(self) -> int:
        return self.system.state_dim

    @property
    def control_dim(self) -> int:
        return self.system.control_dim

    @property
    def position_indices(self) -> tuple[int, ...]:
        return self.system.position_indices

    @property
    def velocity_indices(self) -> tuple[int, ...]:
        return self.system.velocity_indices

    def ode(self, x: jax.Array, u) -> jax.Array:
        vel = jnp.array(self.system.velocity_indices)
        tau = -self.damping @ x[vel]
        qdd = jnp.linalg.solve(self.system.mass_matrix(x), tau)
        return self.system.ode(x, u).at[vel].add(qdd)


def serial_chain_damping(cart: float, joints) -> jax.Array:
    """B for q = (p, th_1..th_r) in absolute angles: cart friction ``cart`` (N s/m) and
    joint frictions ``joints`` (N m s/rad), joint i acting on the relative rate
    th_i_dot - th_{i-1}_dot (th_0_dot = 0: the cart does not rotate).

    The dissipated power is ``q_dot^T B q_dot = cart p_dot^2 + sum_i b_i (th_i_dot -
    th_{i-1}_dot)^2 >= 0``, i.e. B = diag(cart, 0..) + sum_i b_i d_i d_i^T with
    d_i = e_{th_i} - e_{th_{i-1}}."""
    joints = jnp.asarray(joints, dtype=float)
    r = joints.shape[0]
    B = jnp.zeros((r + 1, r + 1)).at[0, 0].set(cart)
    for i in range(r):
        d = jnp.zeros(r + 1).at[i + 1].set(1.0)
        if i > 0:
            d = d.at[i].set(-1.0)
        B = B + joints[i] * jnp.outer(d, d)
    return B
