"""State estimation in front of a controller: it acts on an estimate, not the raw sensor.

Both observers wrap any controller (``init``/``step``) and use the controller's own model
``x_{k+1} = F(x_k, u_k)`` to predict the state; the measurement is ``y_k = x_k + v_k``.

- ``Observed``: a fixed-gain predictor-corrector, ``x_hat = x_pred + g (y - x_pred)``.
  Its error obeys ``e_{k+1} = (1 - g) A e_k``, so it is only stable when ``(1 - g)`` times
  the largest eigenvalue of the model's Jacobian A is below one: at the top of the paper's
  pendulum (fast pole ~10 rad/s, dt 0.05 s, |eig| ~1.65) that needs ``g > 0.4``.
- ``KalmanObserved``: an extended Kalman filter, which chooses the gain from the
  linearisation at every step and has no such limit.  Optionally it also estimates
  physical parameters of the model (``parameters``, e.g. ``("m0", "L1")``) as log-scale
  factors on the controller's nominal values, and the controller then plans with the
  estimated model (adaptive MPC).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, is_dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swingup.errors import ConfigError
from swingup.problem import Problem


class ObserverState(NamedTuple):
    """The wrapped controller's state, the current estimate and the last control;
    ``covariance`` is the estimate's error covariance (a Kalman filter's, else unused),
    ``parameters`` the estimated log-scale factors (p,) (empty unless estimated)."""

    inner: object
    x_hat: jax.Array  # (n,)
    u_prev: jax.Array  # (m,)
    fresh: jax.Array  # () True until the first measurement has arrived
    covariance: jax.Array  # (n + p, n + p)
    parameters: jax.Array  # (p,)


def _observer_init(controller, x0: jax.Array, key: jax.Array, covariance) -> ObserverState:
    m = controller.problem.control_dim
    x0 = jnp.asarray(x0, dtype=float)
    p = covariance.shape[0] - x0.shape[0]
    return ObserverState(
        controller.init(x0, key), x0, jnp.zeros(m), jnp.array(True), covariance, jnp.zeros(p)
    )


def _act(controller, y, state: ObserverState, x_hat, covariance, parameters=None):
    """Fall back to the measurement (and the previous parameters) at the first step or
    when the estimate is not finite, then let the controller act on the estimate."""
    parameters = state.parameters if parameters is None else parameters
    finite = jnp.all(jnp.isfinite(x_hat)) & jnp.all(jnp.isfinite(covariance))
    bad = state.fresh | ~(finite & jnp.all(jnp.isfinite(parameters)))
    x_hat = jnp.where(bad, y, x_hat)
    covariance = jnp.where(bad, state.covariance, covariance)
    parameters = jnp.where(bad, state.parameters, parameters)
    u, inner, info = controller.step(x_hat, state.inner)
    return u, ObserverState(inner, x_hat, u, jnp.array(False), covariance, parameters), info


def _concrete(value) -> bool:
    """A concrete array (not a tracer, not ``jit(...).lower``'s placeholder)."""
    return isinstance(value, np.ndarray | jax.Array) and not isinstance(value, jax.core.Tracer)


def with_parameters(controller, names: tuple[str, ...], log_scales: jax.Array):
    """``controller`` whose model (``controller.problem.dynamics.system``) has each named
    parameter multiplied by ``exp(log_scale)``, wherever its problem holds the model (the
    dynamics, a cost term such as ``swingup.costs.EnergyShaped``)."""
    if not names:
        return controller
    model = type(controller.problem.dynamics.system)

    def scaled(node):
        if not isinstance(node, model):
            return node
        factors = zip(names, log_scales, strict=True)
        return dataclasses.replace(node, **{n: getattr(node, n) * jnp.exp(s) for n, s in factors})

    problem = jax.tree.map(scaled, controller.problem, is_leaf=lambda n: isinstance(n, model))
    return dataclasses.replace(controller, problem=problem)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Observed:
    """``controller`` acting on a fixed-gain predictor-corrector estimate:

        x_pred = F(x_hat_{k-1}, u_{k-1})            (the controller's model)
        x_hat_k = x_pred + gain (y_k - x_pred)      (y_k: the measurement)

    and ``x_hat_0 = y_0``.  ``gain`` 1 passes the measurement through; smaller gains trust
    the model more.  For white measurement noise of std sigma on a well-predicted state the
    estimate's error has std ``sigma sqrt(gain / (2 - gain))`` (0.42 sigma at gain 0.3),
    but see the module docstring for when it is unstable.
    """

    controller: object
    gain: float = 1.0

    def __post_init__(self) -> None:
        g = self.gain
        if isinstance(g, int | float) and not 0.0 < g <= 1.0:
            raise ConfigError(f"observer gain must be in (0, 1], got {g}")

    @property
    def problem(self) -> Problem:
        return self.controller.problem

    def init(self, x0: jax.Array, key: jax.Array) -> ObserverState:
        n = self.problem.state_dim
        return _observer_init(self.controller, x0, key, jnp.zeros((n, n)))

    def step(self, y: jax.Array, state: ObserverState):
        predicted = self.problem.dynamics.step(state.x_hat, state.u_prev)
        x_hat = predicted + self.gain * (y - predicted)
        return _act(self.controller, y, state, x_hat, state.covariance)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class KalmanObserved:
    """``controller`` acting on an extended-Kalman-filter estimate.

    With ``V = diag(measurement_noise^2)`` (the sensor's noise, per state) and
    ``W = diag(process_noise^2)`` (what the model gets wrong per step: mismatch, force
    disturbances), at every step, on the state z (x, and the log-scale factors theta of the
    estimated ``parameters`` when there are any, modelled as a random walk of std
    ``parameter_noise`` per step, started at 0 with std ``parameter_prior``):

        z_pred = F(z, u_prev),  A = dF/dz (z, u_prev),  H = [I 0]   (x is measured)
        P_pred = A P A^T + W
        K = P_pred H^T (H P_pred H^T + V)^-1
        z = z_pred + K (y - H z_pred)
        P = (I - K H) P_pred (I - K H)^T + K V K^T      (Joseph form: stays symmetric PSD)

    starting from ``x_hat_0 = y_0``, ``P_0 = diag(V, parameter_prior^2)``; theta is kept
    within ``+-parameter_limit``.  The controller acts on ``x_hat`` with its model's
    parameters scaled by ``exp(theta)`` (``with_parameters``).  Angles are absolute (not
    wrapped), so the innovation ``y - x_pred`` needs no wrapping.
    """

    controller: object
    measurement_noise: jax.Array  # (n,) std of the sensor noise, > 0
    process_noise: jax.Array  # (n,) std of the per-step model error, >= 0
    parameters: tuple[str, ...] = field(default=(), metadata=dict(static=True))
    parameter_prior: float = 0.2
    parameter_noise: float = 1e-3
    parameter_limit: float = 0.7

    def __post_init__(self) -> None:
        n = self.problem.state_dim
        for name in ("measurement_noise", "process_noise"):
            value = getattr(self, name)
            if isinstance(value, int | float | list | tuple):  # a user's numbers: as an array
                value = jnp.asarray(value, dtype=float)
                object.__setattr__(self, name, value)
            if not _concrete(value):  # traced, or a placeholder while lowering
                continue
            if value.shape != (n,):
                raise ConfigError(f"Kalman {name} needs {n} values, got shape {value.shape}")
            if not bool(jnp.all(jnp.isfinite(value))):
                raise ConfigError(f"Kalman {name} must be finite")
        if _concrete(self.measurement_noise) and not bool(jnp.all(self.measurement_noise > 0)):
            raise ConfigError("Kalman measurement_noise must be > 0 for every state")
        system = getattr(self.problem.dynamics, "system", None)
        fields = {f.name for f in dataclasses.fields(system)} if is_dataclass(system) else ()
        for name in self.parameters:
            if name not in fields:
                raise ConfigError(
                    f"cannot estimate parameter {name!r}: the model has no such field"
                )

    @property
    def problem(self) -> Problem:
        return self.controller.problem

    def init(self, x0: jax.Array, key: jax.Array) -> ObserverState:
        p = len(self.parameters)
        variances = jnp.concatenate(
            [self.measurement_noise**2, jnp.full(p, jnp.asarray(self.parameter_prior) ** 2)]
        )
        return _observer_init(self.controller, x0, key, jnp.diag(variances))

    def _model(self, z: jax.Array, u: jax.Array) -> jax.Array:
        n = self.problem.state_dim
        x, theta = z[:n], z[n:]
        controller = with_parameters(self.controller, self.parameters, theta)
        return jnp.concatenate([controller.problem.dynamics.step(x, u), theta])

    def step(self, y: jax.Array, state: ObserverState):
        n, p = self.problem.state_dim, len(self.parameters)
        z = jnp.concatenate([state.x_hat, state.parameters])
        predicted = self._model(z, state.u_prev)
        A = jax.jacfwd(self._model)(z, state.u_prev)
        V = jnp.diag(self.measurement_noise**2)
        W = jnp.diag(jnp.concatenate([self.process_noise**2, jnp.full(p, self.parameter_noise**2)]))
        P_pred = A @ state.covariance @ A.T + W
        # K = P_pred H^T S^-1 with S = H P_pred H^T + V symmetric
        gain = jnp.linalg.solve(P_pred[:n, :n] + V, P_pred[:, :n].T).T
        z = predicted + gain @ (y - predicted[:n])
        I_KH = jnp.eye(n + p) - gain @ jnp.eye(n, n + p)
        covariance = I_KH @ P_pred @ I_KH.T + gain @ V @ gain.T
        theta = jnp.clip(z[n:], -self.parameter_limit, self.parameter_limit)
        controller = with_parameters(self.controller, self.parameters, theta)
        return _act(controller, y, state, z[:n], covariance, theta)
