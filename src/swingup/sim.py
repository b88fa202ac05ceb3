"""Closed-loop simulation: a controller acting on a plant.

Two paths over the same controller step:

- ``simulate``: the whole episode as one ``lax.scan`` with carry (plant state, controller
  state) -- jit-able and ``vmap``-able over initial states, seeds, even parameters.  Use
  it for trajectories and statistics (under ``vmap`` a solver's while-loop runs until
  every lane has stopped, so its wall time says nothing about one episode).
- ``simulate_timed``: a Python loop over the *compiled* controller step, timing each call
  after ``block_until_ready``; compilation is done and timed before the loop.  Use it for
  per-step compute times.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swingup.control.mpc import StepInfo
from swingup.problem import check_state


class ClosedLoop(NamedTuple):
    """An episode: ``states`` (N+1, n), ``controls`` (N, m), ``info`` fields (N,) each."""

    t: jax.Array  # (N+1,) seconds
    states: jax.Array
    controls: jax.Array
    info: StepInfo
    solve_time: jax.Array  # (N,) seconds per controller step; NaN from ``simulate``
    compile_time: float  # seconds to compile the controller step; NaN from ``simulate``


def simulate(controller: Any, plant: Any, x0: jax.Array, steps: int, key: jax.Array) -> ClosedLoop:
    """Run ``steps`` control steps from ``x0`` as one ``lax.scan`` (``steps`` is static)."""
    x0 = check_state(x0, plant.state_dim)

    def tick(carry, _):
        x, cstate = carry
        u, cstate, info = controller.step(x, cstate)
        return (plant.step(x, u), cstate), (x, u, info)

    (x_last, _), (xs, us, info) = jax.lax.scan(
        tick, (x0, controller.init(x0, key)), None, length=steps
    )
    states = jnp.concatenate([xs, x_last[None]])
    t = jnp.arange(steps + 1) * plant.dt
    nan = jnp.full(steps, jnp.nan)
    return ClosedLoop(t, states, us, info, nan, float("nan"))


def _controller_step(controller, x, cstate):
    return controller.step(x, cstate)


def _plant_step(plant, x, u):
    return plant.step(x, u)


def _init(controller, x0, key):
    return controller.init(x0, key)


def simulate_timed(
    controller: Any,
    plant: Any,
    x0: jax.Array,
    steps: int,
    key: jax.Array,
    on_step: Callable[[int], None] | None = None,
) -> ClosedLoop:
    """Run the episode step by step from Python, timing each compiled controller call."""
    x = check_state(x0, plant.state_dim)
    cstate = jax.jit(_init)(controller, x, key)
    t0 = time.perf_counter()
    step = jax.jit(_controller_step).lower(controller, x, cstate).compile()
    compile_time = time.perf_counter() - t0
    advance = jax.jit(_plant_step)
    states, controls, infos, times = [np.asarray(x)], [], [], []
    for k in range(steps):
        t0 = time.perf_counter()
        u, cstate, info = jax.block_until_ready(step(controller, x, cstate))
        times.append(time.perf_counter() - t0)
        x = advance(plant, x, u)
        states.append(np.asarray(x))
        controls.append(np.asarray(u))
        infos.append(info)
        if on_step is not None:
            on_step(k)
    info = jax.tree.map(lambda *leaves: np.stack(leaves), *infos)
    t = np.arange(steps + 1) * float(plant.dt)
    return ClosedLoop(t, np.stack(states), np.stack(controls), info, np.array(times), compile_time)
