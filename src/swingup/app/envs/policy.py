"""A swingup controller as a stateful policy for an observation loop: ``u = policy(obs)``.

    policy = ControllerPolicy(build_controller(get_preset("default")), seed=0)
    # or, the controller of the environment's own config (any system):
    policy = ControllerPolicy.for_env(env, seed=0)
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break

The first call after construction or ``reset()`` initialises the controller at that
observation (``controller.init(x, key)``); every call runs one receding-horizon step
(``controller.step``, compiled once by ``swingup.control.realtime.compile_step``) and keeps
the controller state (the warm-started plan) for the next.  ``info`` holds the last step's
diagnostics (``swingup.control.StepInfo``), ``state`` the controller state.
The observation must be the state (the environment's default, or ``info["state"]``)
of the controller's system.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from swingup.app.build import build_controller
from swingup.control.realtime import CompiledStep, compile_step
from swingup.errors import ConfigError


class ControllerPolicy:
    """Wraps ``controller`` (``init(x0, key)``, ``step(x, cstate)``) as ``u = policy(x)``."""

    def __init__(self, controller: Any, seed: int = 0):
        self.controller = controller
        self.seed = int(seed)
        self.reset()

    @classmethod
    def for_env(cls, env: Any, seed: int = 0) -> ControllerPolicy:
        """The policy of ``build_controller(env.config)`` for a ``SwingUpEnv`` (or a
        wrapper of one) whose observation is the state (``sincos=False``)."""
        env = getattr(env, "unwrapped", env)
        if env.sincos:
            raise ConfigError("ControllerPolicy needs the state as observation; use sincos=False")
        return cls(build_controller(env.config), seed=seed)

    def reset(self, seed: int | None = None) -> None:
        """Forget the plan; the next call starts afresh (with a new ``seed`` if given)."""
        if seed is not None:
            self.seed = int(seed)
        self._step: CompiledStep | None = None

    @property
    def info(self):
        return None if self._step is None else self._step.info

    @property
    def state(self):
        return None if self._step is None else self._step.state

    def __call__(self, observation) -> np.ndarray:
        x = np.asarray(observation, dtype=float)
        if self._step is None:
            self._step = compile_step(self.controller, x, jax.random.key(self.seed))
        return self._step(x)
