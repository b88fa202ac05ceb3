"""A swing-up task as a Gymnasium environment, one per named system (``ENV_IDS``).

Dynamics are swingup's own JAX plant (``build_plant`` of a preset, by default the
system's preset ``system_preset(system)``: ``default`` for the cart double pendulum, the
system's name otherwise), jit-compiled once; MuJoCo is not needed.  The system is
``build_model(config)``; its state x has ``state_dim`` = n entries (``state_names``,
``state_units``) and its task (``swingup.task.Task``) gives the goal, the goal error, the
hanging and the random starts.

- **Action**: the input u, ``Box(-u_max, u_max, (1,))`` (``u_max`` of the preset): the
  force on the cart in newtons for a system whose ``base`` is ``"cart"`` (30 N for the
  cart double pendulum's ``default``), the torque in newton metres for a ``"pivot"``
  system (2 N m for ``pendulum``); actions outside the box are clipped.
- **Observation**: the state x (the system's units, m, m/s, rad, rad/s; absolute angles
  from upright, hanging = pi, not wrapped: they grow as a rod turns over, like the
  model's), e.g. ``[p, p_dot, th1, th1_dot, th2, th2_dot]`` for the cart double
  pendulum.  With ``sincos=True`` every angle coordinate th (``angle_indices``) is
  replaced in place by the pair ``sin th, cos th``: n + (number of angles) features, for
  the cart double pendulum the 8 ``[p, p_dot, sin th1, cos th1, th1_dot, sin th2, cos th2,
  th2_dot]``.  The state itself is always in ``info["state"]``.
- **Reward** of the step ``x_k -> x_{k+1}`` under input ``u_k``: the task's goal error and
  the effort of that step,

      r_k = -( ||W e(x_{k+1})||_2 + effort_weight * u_k^2 * dt ),

  with ``e`` the state error to the goal with wrapped angles and W the task's weights
  (``Task.goal_error``; the goal is the config's ``cost.target``; for the cart double
  pendulum W = diag(0, 0, 1, 0.1, 1, 0.1), the paper's), so the return is minus the summed
  goal error and ``effort_weight`` times the effort Σ u² dt.
- **terminated** only on real failure: the cart beyond ``track_limit`` (m; by default the
  task's rail ``task.track``, none when it is infinite; ``math.inf``: an unbounded track;
  systems without a cart have none) or a non-finite state.  **truncated** after
  ``time_limit`` seconds.
- ``reset(seed=..., options={"x0": [...]})`` starts from ``x0``; without it from hanging
  (``init="hanging"``, the default: ``task.hanging``) or from a random state
  (``init="random"``: ``task.random_start(np_random)``, angles uniform in [-pi, pi],
  their rates in +-2 rad/s, a cart in +-0.5 m, every other coordinate 0).  The draws come
  in ``random_start``'s order, the cart first: for the cart double pendulum a seed gives
  another start than the former ``CartDoublePendulumEnv``, which drew the cart last.
- ``render_mode="rgb_array"`` returns an (360, 480, 3) uint8 frame drawn by
  ``swingup.app.drawing.render_rgb``; ``"human"`` shows the same drawing in a matplotlib window.
- ``info``: ``state``, ``goal_error`` (of the new state), ``at_goal`` (goal error below the
  task's threshold, 0.2, ``swingup.metrics.at_goal``), the input applied after clipping
  (``force`` [N] for a cart, ``torque`` [N m] for a pivot) and ``time`` (s).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from swingup.app.build import build_model, build_plant
from swingup.app.config import DEFAULT_SYSTEM, Config, validate
from swingup.app.presets import get_preset, system_preset
from swingup.errors import ConfigError
from swingup.metrics import at_goal

INITS = ("hanging", "random")
#: Plant settings that need a random stream per episode, which the environment does not model.
NOISE_SETTINGS = ("measurement_noise", "force_noise", "impulse")
#: Per base: the ``info`` key of the input, its unit and its words in messages.
INPUTS = {
    "cart": ("force", "N", "force in newtons"),
    "pivot": ("torque", "N m", "torque in newton metres"),
}


def _plant_step(plant, x, u):
    return plant.step(x, u)


def _config(system: str | None, preset: str | None, config: Config | None) -> Config:
    """The validated config of the environment: ``config``, else ``get_preset(preset)``,
    else the system's preset; ConfigError when it is for another system than ``system``."""
    if config is None:
        if preset is None:
            preset = system_preset(system or DEFAULT_SYSTEM)
        config = get_preset(preset)
    config = validate(config)
    if system is not None and config.system != system:
        raise ConfigError(
            f"the environment of the {system} needs a config for it; "
            f"preset {config.preset!r} is for the {config.system}"
        )
    return config


class SwingUpEnv(gym.Env):
    """Swing up and balance a named system (see the module docstring).  ``system``: a name
    of ``swingup.systems.SYSTEMS`` (None: the config's or preset's, else the cart double
    pendulum); ``preset`` (None: the system's); ``config`` replaces the preset."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(
        self,
        render_mode: str | None = None,
        system: str | None = None,
        preset: str | None = None,
        config: Config | None = None,
        time_limit: float = 10.0,
        track_limit: float | None = None,
        sincos: bool = False,
        effort_weight: float = 1e-3,
        init: str = "hanging",
    ):
        config = _config(system, preset, config)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"unknown render_mode {render_mode!r}; choose 'rgb_array', 'human' or None"
            )
        self.system = build_model(config)
        self.input_key, unit, self._input_words = INPUTS[self.system.base]
        if not math.isfinite(config.u_max):
            raise ConfigError(f"the environment needs a finite u_max ({unit}); set config.u_max")
        if not (math.isfinite(time_limit) and time_limit > 0):
            raise ConfigError(f"time_limit must be a positive number of seconds, got {time_limit}")
        if track_limit is not None and not track_limit > 0:
            raise ConfigError(
                f"track_limit must be a positive number of metres or None, got {track_limit}"
            )
        task = self.system.task
        if track_limit is None:
            track_limit = task.track
        if task.cart_index is None and math.isfinite(track_limit):
            raise ConfigError(
                f"track_limit needs a cart; the {config.system} has none: leave it None"
            )
        if not (math.isfinite(effort_weight) and effort_weight >= 0):
            raise ConfigError(f"effort_weight must be >= 0, got {effort_weight}")
        if init not in INITS:
            raise ConfigError(f"unknown init {init!r}; choose one of {', '.join(INITS)}")
        self.config = config
        self.render_mode = render_mode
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
        self.track_limit = float(track_limit) if math.isfinite(track_limit) else None
        self.sincos = bool(sincos)
        self.effort_weight = float(effort_weight)
        self.init = init
        #: the system's task with the config's ``cost.target`` as its goal (the reward's)
        self.task = dataclasses.replace(
            task, goal=tuple(float(v) for v in np.asarray(config.cost.target, dtype=float))
        )
        self._step = jax.jit(_plant_step)

        self.action_space = spaces.Box(-self.u_max, self.u_max, shape=(1,), dtype=np.float64)
        n, angles = self.system.state_dim, list(task.angle_indices)
        high = np.full(n + len(angles) if self.sincos else n, np.inf)
        if self.sincos:
            # angle j (index i) becomes features i + j (sin) and i + j + 1 (cos)
            sin = np.asarray(angles, dtype=int) + np.arange(len(angles))
            high[np.concatenate([sin, sin + 1])] = 1.0
        self.observation_space = spaces.Box(-high, high, dtype=np.float64)

        self.state = np.asarray(config.x0, dtype=float)
        self.steps = 0
        self.last_input = 0.0
        self._window = None

    # -- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        x0 = options.pop("x0", None)
        if options:
            raise ConfigError(f"unknown reset option(s) {sorted(options)}; the only one is 'x0'")
        n = self.system.state_dim
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape != (n,) or not np.all(np.isfinite(x0)):
                raise ConfigError(f"options['x0'] must be {n} finite numbers, got {x0.tolist()}")
        elif self.init == "random":
            x0 = self.system.task.random_start(self.np_random)
        else:
            x0 = np.array(self.system.task.hanging, dtype=float)
        self.state, self.steps, self.last_input = x0, 0, 0.0
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._info(self._goal_error())

    def step(self, action):
        u = np.clip(np.asarray(action, dtype=float).reshape(1), -self.u_max, self.u_max)
        if not np.all(np.isfinite(u)):
            raise ValueError(f"action must be a finite {self._input_words}, got {action!r}")
        self.state = np.asarray(self._step(self.plant, jnp.asarray(self.state), jnp.asarray(u)))
        self.steps += 1
        self.last_input = float(u[0])
        error = self._goal_error()
        finite = bool(np.all(np.isfinite(self.state)))
        cart = self.system.task.cart_index
        off_track = self.track_limit is not None and abs(self.state[cart]) > self.track_limit
        terminated = not finite or bool(off_track)
        truncated = self.steps >= self.max_steps and not terminated
        effort = self.effort_weight * self.last_input**2 * self.dt
        reward = -(error + effort) if finite else -1e6
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), terminated, truncated, self._info(error)

    def render(self):
        from swingup.app.drawing import PendulumArtist, render_rgb

        t = self.steps * self.dt
        if self.render_mode == "rgb_array":
            return render_rgb(
                self.system, self.state, self.last_input, t, track_limit=self.track_limit
            )
        if self.render_mode == "human":
            import matplotlib.pyplot as plt

            if self._window is None:
                fig, ax = plt.subplots(figsize=(6.4, 4.8))
                self._window = (fig, PendulumArtist(ax, self.system, track_limit=self.track_limit))
                plt.show(block=False)
            fig, artist = self._window
            artist.update(self.state, self.last_input, t)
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
        return float(self.task.goal_error(self.state))

    def _observation(self) -> np.ndarray:
        """The state (n,), or with ``sincos`` the features (n + number of angles,)."""
        x = self.state
        if not self.sincos:
            return x.copy()
        features = []
        for i, value in enumerate(x):
            if i in self.system.task.angle_indices:
                features += [np.sin(value), np.cos(value)]
            else:
                features.append(value)
        return np.array(features)

    def _info(self, error: float) -> dict[str, Any]:
        return {
            "state": self.state.copy(),
            "goal_error": error,
            "at_goal": bool(at_goal(error, threshold=self.task.threshold)),
            self.input_key: self.last_input,
            "time": self.steps * self.dt,
        }
