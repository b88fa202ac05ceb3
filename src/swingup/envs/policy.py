"""A swingup controller as a stateful policy for an observation loop: ``u = policy(obs)``.

    policy = ControllerPolicy(build_controller(get_preset("default")), seed=0)
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break

The first call after construction or ``reset()`` initialises the controller at that
observation (``controller.init(x, key)``); every call runs one jit-compiled receding-horizon
step (``controller.step``) and keeps the controller state (the warm-started plan) for the
next.  ``info`` holds the last step's diagnostics (``swingup.control.StepInfo``).
The observation must be the state (the environment's default, or ``info["state"]``).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


@jax.jit
def _step(controller, x, cstate):
    return controller.step(x, cstate)


@jax.jit
def _init(controller, x, key):
    return controller.init(x, key)


class ControllerPolicy:
    """Wraps ``controller`` (``init(x0, key)``, ``step(x, cstate)``) as ``u = policy(x)``."""

    def __init__(self, controller: Any, seed: int = 0):
        self.controller = controller
        self.seed = int(seed)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Forget the plan; the next call starts afresh (with a new ``seed`` if given)."""
        if seed is not None:
            self.seed = int(seed)
        self.state = None
        self.info = None

    def __call__(self, observation) -> np.ndarray:
        x = jnp.asarray(observation, dtype=float)
        if self.state is None:
            self.state = _init(self.controller, x, jax.random.key(self.seed))
        u, self.state, self.info = _step(self.controller, x, self.state)
        return np.asarray(u, dtype=float)
