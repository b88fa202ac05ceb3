"""State estimation in front of a controller: it acts on an estimate, not the raw sensor.

Both observers wrap any controller (``init``/``step``) and use the controller's own model
``x_{k+1} = F(x_k, u_k)`` to predict the state; the measurement is ``y_k = x_k + v_k``.

- ``Observed``: a fixed-gain predictor-corrector, ``x_hat = x_pred + g (y - x_pred)``.
  Its error obeys ``e_{k+1} = (1 - g) A e_k``, so it is only stable when ``(1 - g)`` times
  the largest eigenvalue of the model's Jacobian A is below one: at the top of the paper's
  pendulum (fast pole ~10 rad/s, dt 0.05 s, |eig| ~1.65) that needs ``g > 0.4``.
- ``KalmanObserved``: an extended Kalman filter, which chooses the gain from the
  linearisation at every step and has no such limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from swingup.errors import ConfigError
from swingup.problem import Problem


class ObserverState(NamedTuple):
    """The wrapped controller's state, the current estimate and the last control;
    ``covariance`` is the estimate's error covariance (a Kalman filter's, else unused)."""

    inner: object
    x_hat: jax.Array  # (n,)
    u_prev: jax.Array  # (m,)
    fresh: jax.Array  # () True until the first measurement has arrived
    covariance: jax.Array  # (n, n)


def _observer_init(controller, x0: jax.Array, key: jax.Array, covariance) -> ObserverState:
    m = controller.problem.control_dim
    x0 = jnp.asarray(x0, dtype=float)
    return ObserverState(controller.init(x0, key), x0, jnp.zeros(m), jnp.array(True), covariance)


def _act(controller, y, state: ObserverState, x_hat, covariance):
    """Fall back to the measurement at the first step or when the estimate is not
    finite, then let the controller act on the estimate."""
    bad = state.fresh | ~jnp.all(jnp.isfinite(x_hat)) | ~jnp.all(jnp.isfinite(covariance))
    x_hat = jnp.where(bad, y, x_hat)
    covariance = jnp.where(bad, state.covariance, covariance)
    u, inner, info = controller.step(x_hat, state.inner)
    return u, ObserverState(inner, x_hat, u, jnp.array(False), covariance), info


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
    disturbances), at every step

        x_pred = F(x_hat, u_prev),  A = dF/dx (x_hat, u_prev)
        P_pred = A P A^T + W
        K = P_pred (P_pred + V)^-1
        x_hat = x_pred + K (y - x_pred)
        P = (I - K) P_pred (I - K)^T + K V K^T          (Joseph form: stays symmetric PSD)

    starting from ``x_hat_0 = y_0``, ``P_0 = V``.  Angles are absolute (not wrapped), so the
    innovation ``y - x_pred`` needs no wrapping.
    """

    controller: object
    measurement_noise: jax.Array  # (n,) std of the sensor noise, > 0
    process_noise: jax.Array  # (n,) std of the per-step model error, >= 0

    def __post_init__(self) -> None:
        for name in ("measurement_noise", "process_noise"):
            value = getattr(self, name)
            if isinstance(value, jax.core.Tracer) or not hasattr(value, "shape"):
                continue
            n = self.problem.state_dim
            if value.shape != (n,):
                raise ConfigError(f"Kalman {name} needs {n} values, got shape {value.shape}")
            if not bool(jnp.all(jnp.isfinite(value))):
                raise ConfigError(f"Kalman {name} must be finite")
        if hasattr(self.measurement_noise, "shape") and not isinstance(
            self.measurement_noise, jax.core.Tracer
        ):
            if not bool(jnp.all(self.measurement_noise > 0)):
                raise ConfigError("Kalman measurement_noise must be > 0 for every state")

    @property
    def problem(self) -> Problem:
        return self.controller.problem

    def init(self, x0: jax.Array, key: jax.Array) -> ObserverState:
        return _observer_init(self.controller, x0, key, jnp.diag(self.measurement_noise**2))

    def step(self, y: jax.Array, state: ObserverState):
        step = self.problem.dynamics.step
        n = self.problem.state_dim
        predicted = step(state.x_hat, state.u_prev)
        A = jax.jacfwd(step)(state.x_hat, state.u_prev)
        V = jnp.diag(self.measurement_noise**2)
        P_pred = A @ state.covariance @ A.T + jnp.diag(self.process_noise**2)
        gain = jnp.linalg.solve(P_pred + V, P_pred).T  # P_pred (P_pred + V)^-1, both symmetric
        x_hat = predicted + gain @ (y - predicted)
        I_K = jnp.eye(n) - gain
        covariance = I_K @ P_pred @ I_K.T + gain @ V @ gain.T
        return _act(self.controller, y, state, x_hat, covariance)
