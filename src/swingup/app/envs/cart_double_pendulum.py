"""The swing-up task as a Gymnasium environment: ``swingup/CartDoublePendulum-v0``.

Dynamics are swingup's own JAX plant (``build_plant`` of a preset, by default the
``default`` preset: the paper's pendulum, RK4 with 10 substeps per 50 ms step), jit-
compiled once; MuJoCo is not needed.

- **Action**: the force on the cart, ``Box(-u_max, u_max, (1,))`` in newtons (``u_max`` of
  the preset, 30 N for ``default``); actions outside the box are clipped.
- **Observation**: the state ``[p, p_dot, th1, th1_dot, th2, th2_dot]``
  (``CartDoublePendulum.state_names``; m, m/s, rad, rad/s; absolute angles from upright,
  hanging = pi, not wrapped: they grow as a rod turns over, like the model's).  With
  ``sincos=True`` it is the 8 features
  ``[p, p_dot, sin th1, cos th1, th1_dot, sin th2, cos th2, th2_dot]``.  The state itself
  is always in ``info["state"]``.
- **Reward** of the step ``x_k -> x_{k+1}`` under force ``u_k``: the paper's goal error and
  the effort of that step,

      r_k = -( ||W e(x_{k+1})||_2 + effort_weight * u_k^2 * dt ),  W = diag(0, 0, 1, 0.1, 1, 0.1),

  with ``e`` the state error to upright with wrapped angles (``swingup.metrics``), so the
  return is minus the summed goal error and ``effort_weight`` times the effort Σ u² dt.
- **terminated** only on real failure: the cart beyond ``track_limit`` (m; ``None``: an
  unbounded track) or a non-finite state.  **truncated** after ``time_limit`` seconds.
- ``reset(seed=..., options={"x0": [...]})`` starts from ``x0``; without it from hanging
  (``init="hanging"``, the default) or from a random state (``init="random"``: angles
  uniform in [-pi, pi], rates in +-2 rad/s, cart in +-0.5 m, velocity 0).
- ``render_mode="rgb_array"`` returns an (360, 480, 3) uint8 frame drawn by
  ``swingup.app.drawing.render_rgb``; ``"human"`` shows the same drawing in a matplotlib window.
- ``info``: ``state``, ``goal_error`` (of the new state), ``at_goal`` (goal error < 0.2,
  ``swingup.metrics.at_goal``),
  ``force`` (the force applied, after clipping) and ``time`` (s).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from swingup.app.build import build_model, build_plant
from swingup.app.config import Config, validate
from swingup.app.presets import get_preset
from swingup.errors import ConfigError
from swingup.metrics import at_goal, goal_error

INITS = ("hanging", "random")
#: Plant settings that need a random stream per episode, which the environment does not model.
NOISE_SETTINGS = ("measurement_noise", "force_noise", "impulse")


def _plant_step(plant, x, u):
    return plant.step(x, u)


class CartDoublePendulumEnv(gym.Env):
    """Swing up and balance the cart double pendulum (see the module docstring)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(
        self,
        render_mode: str | None = None,
        preset: str = "default",
        config: Config | None = None,
        time_limit: float = 10.0,
        track_limit: float | None = None,
        sincos: bool = False,
        effort_weight: float = 1e-3,
        init: str = "hanging",
    ):
        config = validate(config if config is not None else get_preset(preset))
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"unknown render_mode {render_mode!r}; choose 'rgb_array', 'human' or None"
            )
        if not math.isfinite(config.u_max):
            raise ConfigError("the environment needs a finite u_max (N); set config.u_max")
        if not (math.isfinite(time_limit) and time_limit > 0):
            raise ConfigError(f"time_limit must be a positive number of seconds, got {time_limit}")
        if track_limit is not None and not (math.isfinite(track_limit) and track_limit > 0):
            raise ConfigError(
                f"track_limit must be a positive number of metres or None, got {track_limit}"
            )
        if not (math.isfinite(effort_weight) and effort_weight >= 0):
            raise ConfigError(f"effort_weight must be >= 0, got {effort_weight}")
        if init not in INITS:
            raise ConfigError(f"unknown init {init!r}; choose one of {', '.join(INITS)}")
        self.config = config
        self.render_mode = render_mode
        self.system = build_model(config)
        self.plant = build_plant(config)
        noisy = [n for n in NOISE_SETTINGS if np.any(np.asarray(getattr(self.plant, n, 0.0)))]
        if noisy:
            raise ConfigError(
                f"the environment simulates no noise or disturbances; set plant.{noisy[0]} = 0 "
                "(add noise with a Gymnasium wrapper instead)"
            )
        self.dt = float(config.dt)
        self.u_max = float(config.u_max)
        self.max_steps = max(1, round(time_limit / self.dt))
        self.track_limit = track_limit
        self.sincos = bool(sincos)
        self.effort_weight = float(effort_weight)
        self.init = init
        self._target = np.asarray(config.cost.target, dtype=float)
        self._step = jax.jit(_plant_step)

        self.action_space = spaces.Box(-self.u_max, self.u_max, shape=(1,), dtype=np.float64)
        high = np.full(8 if self.sincos else 6, np.inf)
        if self.sincos:
            high[[2, 3, 5, 6]] = 1.0
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)

        self.state = np.asarray(config.x0, dtype=float)
        self.steps = 0
        self.last_force = 0.0
        self._window = None

    # -- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        x0 = options.pop("x0", None)
        if options:
            raise ConfigError(f"unknown reset option(s) {sorted(options)}; the only one is 'x0'")
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape != (6,) or not np.all(np.isfinite(x0)):
                raise ConfigError(f"options['x0'] must be 6 finite numbers, got {x0.tolist()}")
        elif self.init == "random":
            r = self.np_random
            angles = r.uniform(-np.pi, np.pi, 2)
            rates = r.uniform(-2.0, 2.0, 2)
            x0 = np.array([r.uniform(-0.5, 0.5), 0.0, angles[0], rates[0], angles[1], rates[1]])
        else:
            x0 = np.array([0.0, 0.0, np.pi, 0.0, np.pi, 0.0])
        self.state, self.steps, self.last_force = x0, 0, 0.0
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info(self._goal_error())

    def step(self, action):
        u = np.clip(np.asarray(action, dtype=float).reshape(1), -self.u_max, self.u_max)
        if not np.all(np.isfinite(u)):
            raise ValueError(f"action must be a finite force in newtons, got {action!r}")
        self.state = np.asarray(self._step(self.plant, jnp.asarray(self.state), jnp.asarray(u)))
        self.steps += 1
        self.last_force = float(u[0])
        error = self._goal_error()
        finite = bool(np.all(np.isfinite(self.state)))
        off_track = self.track_limit is not None and abs(self.state[0]) > self.track_limit
        terminated = not finite or bool(off_track)
        truncated = self.steps >= self.max_steps and not terminated
        effort = self.effort_weight * self.last_force**2 * self.dt
        reward = -(error + effort) if finite else -1e6
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), terminated, truncated, self._info(error)

    def render(self):
        from swingup.app.drawing import PendulumArtist, render_rgb

        t = self.steps * self.dt
        if self.render_mode == "rgb_array":
            return render_rgb(
                self.system, self.state, self.last_force, t, track_limit=self.track_limit
            )
        if self.render_mode == "human":
            import matplotlib.pyplot as plt

            if self._window is None:
                fig, ax = plt.subplots(figsize=(6.4, 4.8))
                self._window = (fig, PendulumArtist(ax, self.system, track_limit=self.track_limit))
                plt.show(block=False)
            fig, artist = self._window
            artist.update(self.state, self.last_force, t)
            fig.canvas.draw_idle()
            plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self):
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None

    # -- helpers ---------------------------------------------------------------------------
    def _goal_error(self) -> float:
        if not np.all(np.isfinite(self.state)):
            return math.inf
        return float(goal_error(self.state, self._target))

    def _observation(self) -> np.ndarray:
        x = self.state
        if not self.sincos:
            return x.copy()
        th1, th2 = x[2], x[4]
        return np.array(
            [x[0], x[1], np.sin(th1), np.cos(th1), x[3], np.sin(th2), np.cos(th2), x[5]]
        )

    def _info(self, error: float) -> dict[str, Any]:
        return {
            "state": self.state.copy(),
            "goal_error": error,
            "at_goal": bool(at_goal(error)),
            "force": self.last_force,
            "time": self.steps * self.dt,
        }
