"""Closed-loop simulation: a controller acting on a plant.

Two paths over the same controller step:

- ``simulate``: the whole episode as one ``lax.scan`` with carry (plant state, controller
  state) -- jit-able and ``vmap``-able over initial states, seeds, even parameters.  Use
  it for trajectories and statistics (under ``vmap`` a solver's while-loop runs until
  every lane has stopped, so its wall time says nothing about one episode).
  ``simulate_many`` runs it from many initial states in one compiled call, one after
  another by default (on the CPU as fast as ``vmap`` or faster).
- ``simulate_timed``: a Python loop over the *compiled* controller step, timing each call
  after ``block_until_ready``; compilation is done and timed before the loop.  Use it for
  per-step compute times, and for plants that are not JAX code.

The plant (``swingup.plant``) can differ from the controller's model: other parameters,
friction, measurement noise, actuator limit, force noise and impulses.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swingup.control.mpc import StepInfo
from swingup.control.realtime import ARRAY_LIKE, compile_step
from swingup.errors import ConfigError
from swingup.plant import Plant
from swingup.problem import check_state
from swingup.pytree import positive_int


class ClosedLoop(NamedTuple):
    """An episode: ``states`` (N+1, n), ``controls`` (N, m), ``info`` fields (N,) each."""

    t: jax.Array  # (N+1,) seconds
    states: jax.Array
    controls: jax.Array
    info: StepInfo
    solve_time: jax.Array  # (N,) seconds per controller step; NaN from ``simulate``
    compile_time: float  # seconds to trace and compile the controller step; NaN from ``simulate``


#: ``fold_in`` tag that derives the plant's key from an episode's key; the controller gets
#: the episode key itself, so a noise-free ``Plant`` reproduces a bare-``Discretization`` run.
PLANT_KEY_TAG = 0x706C616E


def as_plant(plant: Any) -> Plant:
    """``plant`` itself if it is a ``Plant``, else a disturbance-free ``Plant`` around it."""
    return plant if isinstance(plant, Plant) else Plant(plant)


def plant_key(key: jax.Array) -> jax.Array:
    """The plant's PRNG key of an episode whose key is ``key``."""
    return jax.random.fold_in(key, PLANT_KEY_TAG)


def simulate(
    controller: Any, plant: Any, x0: jax.Array, steps: int, key: jax.Array | None = None
) -> ClosedLoop:
    """Run ``steps`` control steps from ``x0`` as one ``lax.scan`` (``steps`` is static).

    Each step: the controller sees ``plant.observe(x)`` (the true state plus measurement
    noise), commands ``u`` (what ``controls`` records), and the plant moves under
    ``plant.force(u)`` (saturated, disturbed); ``states`` are the true states.  ``plant``
    is a ``Plant`` or a discrete system with ``step(x, u)``, ``dt``, ``state_dim`` and
    ``control_dim`` (a ``Discretization``; no disturbances).  The controller's
    key is ``key`` (default ``jax.random.key(0)``); the plant's is ``plant_key(key)``.
    """
    key = jax.random.key(0) if key is None else key
    plant = as_plant(plant)
    x0 = check_state(x0, plant.state_dim)
    steps = positive_int(steps, "steps")

    def tick(carry, _):
        x, cstate, pstate = carry
        u, cstate, info = controller.step(plant.observe(x, pstate), cstate)
        x_next = plant.dynamics.step(x, plant.force(u, pstate))
        return (x_next, cstate, plant.advance(pstate)), (x, u, info)

    init = (x0, controller.init(x0, key), plant.init(plant_key(key)))
    (x_last, _, _), (xs, us, info) = jax.lax.scan(tick, init, None, length=steps)
    states = jnp.concatenate([xs, x_last[None]])
    t = jnp.arange(steps + 1) * plant.dt
    nan = jnp.full(steps, jnp.nan)
    return ClosedLoop(t, states, us, info, nan, float("nan"))


def simulate_many(
    controller: Any,
    plant: Any,
    x0s: jax.Array,
    steps: int,
    keys: jax.Array,
    batch_size: int = 1,
) -> ClosedLoop:
    """``simulate`` from each of ``x0s`` (N, n) with its key of ``keys`` (N,), as one
    ``lax.map`` (jit it): ``batch_size`` episodes side by side under ``vmap``, the batches
    one after another.  Every field of the result gains a leading axis N.

    On the CPU the default 1 is the fast choice: under ``vmap`` a solver's iteration loop
    runs until the slowest episode of the batch has stopped, and 64 episodes of 100 steps
    ran 1.8-2.5x faster one after another than all under ``vmap`` with iLQR (278-364
    against 141-155 episodes/s) and 1.0-1.4x with MPPI K = 100 float32 (743-788 against
    547-712; ``swingup bench``'s batched rows).
    A large ``batch_size`` is for wide hardware (a GPU) and fixed-work controllers."""

    x0s = jnp.asarray(x0s)
    if jnp.ndim(keys) == 0:
        raise ConfigError(
            "simulate_many needs one key per episode, got a single key: pass "
            "jax.random.split(key, N)"
        )
    if x0s.ndim != 2 or len(keys) != len(x0s):
        raise ConfigError(
            f"simulate_many needs x0s of shape (N, n) and N keys, got x0s {x0s.shape} and "
            f"{len(keys)} keys"
        )

    def episode(args):
        return simulate(controller, plant, args[0], steps, args[1])

    closed = jax.lax.map(episode, (x0s, keys), batch_size=batch_size)
    return closed._replace(compile_time=float("nan"))


def _plant_start(plant: Plant, x: jax.Array, key: jax.Array):
    """(the first observation, the plant's state) of an episode whose key is ``key``."""
    pstate = plant.init(plant_key(key))
    return plant.observe(x, pstate), pstate


def _plant_tick(plant: Plant, x: jax.Array, u: jax.Array, pstate):
    """One plant step under the command ``u``, as in ``simulate``: (next state, next plant
    state, the controller's next observation)."""
    x_next = plant.dynamics.step(x, plant.force(u, pstate))
    pstate = plant.advance(pstate)
    return x_next, pstate, plant.observe(x_next, pstate)


def _lower_plant(start, tick, plant: Plant, x: jax.Array, key: jax.Array) -> list:
    """The jitted ``start`` and ``tick`` lowered for an episode from ``x`` (the tick for a
    float64 command of the dynamics' ``control_dim``, if it has one), to be compiled
    without being run: a plant may call out to a simulator, which must not take a step
    of its own."""
    lowered = [start.lower(plant, x, key)]
    m = getattr(plant.dynamics, "control_dim", None)
    if m is not None:
        _, pstate = lowered[0].out_info
        lowered.append(tick.lower(plant, x, jax.ShapeDtypeStruct((m,), x.dtype), pstate))
    return lowered


def is_jax_pytree(obj: Any) -> bool:
    """True when every leaf of ``obj`` is an array or a number, so ``jax.jit`` can take it
    as an argument (a wrapped non-JAX simulator is one opaque, non-array leaf)."""
    return all(isinstance(leaf, ARRAY_LIKE) for leaf in jax.tree.leaves(obj))


def simulate_timed(
    controller: Any,
    plant: Any,
    x0: jax.Array,
    steps: int,
    key: jax.Array,
    on_step: Callable[[int], None] | None = None,
) -> ClosedLoop:
    """Run the episode step by step from Python, timing each call of the controller step
    compiled for real-time use (``swingup.control.realtime.compile_step``: the call from
    the state in to the control out, as a control loop would see it).

    Same closed loop as ``simulate`` (same keys, so the same trajectory for a JAX plant).
    The plant's dynamics may be a non-JAX simulator (``step(x, u)`` on arrays, e.g. MuJoCo):
    it is then called directly instead of through ``jax.jit``.

    A JAX plant runs as two compiled programs, its start (first observation, plant state)
    and its tick (force, dynamics, disturbance state, next observation), traced first and
    then compiled, not run, on a second thread while the controller's step compiles: XLA
    releases the GIL while it compiles, and the plant's programs (about 0.6 s for the
    ``default`` preset's RK4 x 10 plant with its noise draws) no longer wait behind the
    step's compile.  On the 2-core development machine the first tick came 0.4-0.6 s
    sooner after the step's compile; the step's compile may take longer when the other
    core is busy.  A controller whose control is not a
    float64 vector of the dynamics' ``control_dim`` has the tick compiled again at its
    first call.
    """
    plant = as_plant(plant)
    x = check_state(x0, plant.state_dim)
    steps = positive_int(steps, "steps")
    # An opaque simulator's (tiny) disturbance ops run eagerly, its dynamics as given.
    start, tick = _plant_start, _plant_tick
    with ThreadPoolExecutor(max_workers=1) as pool:
        if is_jax_pytree(plant):
            start, tick = jax.jit(start), jax.jit(tick)
            # traced and lowered here, compiled beside the step (not competing with its
            # tracing for the GIL); the calls below find them compiled.  Should the
            # compile fail, the same calls compile again here and raise what it raised.
            for program in _lower_plant(start, tick, plant, x, key):
                pool.submit(program.compile)
        step = compile_step(controller, x, key)
    y, pstate = start(plant, x, key)
    states, controls, infos, times = [np.asarray(x)], [], [], []
    for k in range(steps):
        t0 = time.perf_counter()
        u = step(y)
        times.append(time.perf_counter() - t0)
        infos.append(step.info)
        x, pstate, y = tick(plant, x, u, pstate)
        x = jnp.asarray(x, dtype=float)
        states.append(np.asarray(x))
        controls.append(np.asarray(u))
        if on_step is not None:
            on_step(k)
    info = jax.tree.map(lambda *leaves: np.stack(leaves), *infos)
    t = np.arange(steps + 1) * float(plant.dt)
    return ClosedLoop(
        t, np.stack(states), np.stack(controls), info, np.array(times), step.compile_time
    )


class LongRun(NamedTuple):
    """Summary of ``simulate_long``: nothing per step is kept."""

    final_state: np.ndarray
    steps: int
    max_abs_u: float
    nonfinite_controls: int
    nonfinite_states: int
    fallback_steps: int
    status_counts: np.ndarray  # (number of Status values,) steps per status
    traces: int  # times the chunk function was traced (1 = compiled once)
    rss_mb: list[float]  # resident memory after each chunk (Linux; empty elsewhere)


def simulate_long(
    controller: Any, plant: Any, x0: jax.Array, steps: int, key: jax.Array, chunk: int = 1000
) -> LongRun:
    """A very long closed loop (same step as ``simulate``) in compiled chunks of ``chunk``
    steps that carry (state, controller state, plant state) from one to the next and
    return only running statistics, so memory stays constant however long it runs.
    Runs ``ceil(steps / chunk)`` whole chunks; ``LongRun.steps`` says how many steps."""
    from swingup.status import Status

    plant = as_plant(plant)
    x0 = check_state(x0, plant.state_dim)
    steps, chunk = positive_int(steps, "steps"), positive_int(chunk, "chunk")
    traces = []
    n_status = len(Status)

    def run_chunk(controller, plant, carry):
        traces.append(1)

        def tick(c, _):
            x, cstate, pstate = c
            u, cstate, info = controller.step(plant.observe(x, pstate), cstate)
            x_next = plant.dynamics.step(x, plant.force(u, pstate))
            stats = (
                jnp.max(jnp.abs(u)),
                jnp.sum(~jnp.isfinite(u)),
                jnp.sum(~jnp.isfinite(x_next)),
                jnp.asarray(info.fallback).astype(int),
                jax.nn.one_hot(info.status, n_status, dtype=int),
            )
            return (x_next, cstate, plant.advance(pstate)), stats

        carry, (umax, bad_u, bad_x, fallback, status) = jax.lax.scan(
            tick, carry, None, length=chunk
        )
        return carry, (
            jnp.max(umax),
            jnp.sum(bad_u),
            jnp.sum(bad_x),
            jnp.sum(fallback),
            jnp.sum(status, axis=0),
        )

    compiled = jax.jit(run_chunk)
    carry = (x0, controller.init(x0, key), plant.init(plant_key(key)))
    totals = [0.0, 0, 0, 0, np.zeros(n_status, dtype=int)]
    rss = []
    for _ in range(-(-steps // chunk)):
        carry, stats = compiled(controller, plant, carry)
        umax, bad_u, bad_x, fallback, status = jax.device_get(stats)
        totals = [
            max(totals[0], float(umax)),
            totals[1] + int(bad_u),
            totals[2] + int(bad_x),
            totals[3] + int(fallback),
            totals[4] + status,
        ]
        rss.append(_rss_mb())
    rss = [r for r in rss if r is not None]
    return LongRun(np.asarray(carry[0]), -(-steps // chunk) * chunk, *totals, len(traces), rss)


def _rss_mb() -> float | None:
    """Resident set size of this process in MB (Linux /proc), else None."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
    except (OSError, ValueError, IndexError):
        return None
    import os

    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6
