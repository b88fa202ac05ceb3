"""Receding-horizon controllers (paper section II.D): solve over H steps, apply the first
input, observe, shift the plan, repeat.

A controller is a pytree with two pure methods:

    cstate = controller.init(x0, key)
    u, cstate, info = controller.step(x, cstate)

so a whole closed loop can run inside ``lax.scan`` and be ``vmap``-ed.  The plan is warm-
started by shifting it one step (``warm_start="shift"``, the default), or — as the paper
authors' code did — replaced by a fresh random sequence uniform in [-init_scale,
init_scale] at every step (``warm_start="random"``).  Step 0 always starts from such a
random sequence (the paper's Algorithm 1) unless ``init_scale == 0``.

Safety: if a solve is not finite, the controller answers with the previous plan shifted
one step (its last good plan), and with zero force if even that is not finite; the
``fallback`` flag in the step info says so.  No NaN control ever leaves ``step``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from swingup.problem import Problem
from swingup.solvers import ddp, mppi
from swingup.status import Status

WARM_STARTS = ("shift", "random")


class StepInfo(NamedTuple):
    """Diagnostics of one control step, the same fields for every controller."""

    cost: jax.Array  # () predicted cost of the plan over the horizon
    iterations: jax.Array  # () solver iterations this step
    status: jax.Array  # () a Status value
    fallback: jax.Array  # () True when the solve failed and a safe control was used
    effective_samples: jax.Array  # () MPPI's effective sample size (NaN for DDP)


class PlanState(NamedTuple):
    """What a receding-horizon controller carries from one step to the next."""

    us: jax.Array  # (H, m) current plan
    key: jax.Array  # PRNG key
    regularization: ddp.Regularization  # DDP's mu1/mu2 (unused by MPPI)


def shift(us: jax.Array) -> jax.Array:
    """Drop the applied control and repeat the last one: (H, m) -> (H, m)."""
    return jnp.concatenate([us[1:], us[-1:]], axis=0)


def _random_plan(key, problem: Problem, scale):
    shape = (problem.horizon, problem.control_dim)
    return problem.clip(jax.random.uniform(key, shape, minval=-1.0, maxval=1.0) * scale)


def _safe_first(us_solved, ok, us_prev):
    """First control of the solved plan, else of the previous plan (already shifted to
    start now), else zero; also returns the plan used and whether a fallback happened."""
    plan = jnp.where(ok, us_solved, us_prev)
    u = plan[0]
    finite = jnp.all(jnp.isfinite(u))
    return jnp.where(finite, u, 0.0), plan, ~ok | ~finite


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class DDPController:
    """DDP (``settings.second_order=True``) or iLQR inside receding-horizon MPC."""

    problem: Problem
    settings: ddp.DDPSettings = ddp.DDPSettings()
    init_scale: float = 1.0
    warm_start: str = field(default="shift", metadata=dict(static=True))

    def init(self, x0: jax.Array, key: jax.Array) -> PlanState:
        key, sub = jax.random.split(key)
        return PlanState(
            _random_plan(sub, self.problem, self.init_scale), key, ddp.Regularization.init()
        )

    def step(self, x: jax.Array, state: PlanState):
        key, sub = jax.random.split(state.key)
        if self.warm_start == "random":
            guess = _random_plan(sub, self.problem, self.init_scale)
        else:
            guess = state.us
        sol = ddp.solve(self.problem, x, guess, self.settings, state.regularization)
        ok = sol.status != Status.DIVERGED
        u, plan, fallback = _safe_first(sol.us, ok, state.us)
        reg = jax.tree.map(lambda a, b: jnp.where(ok, a, b), sol.regularization, state.regularization)
        info = StepInfo(sol.cost, sol.iterations, sol.status, fallback, jnp.asarray(jnp.nan))
        return u, PlanState(shift(plan), key, reg), info


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class MPPIController:
    """MPPI inside receding-horizon MPC, nominal plan shifted between steps."""

    problem: Problem
    settings: mppi.MPPISettings = mppi.MPPISettings()

    def init(self, x0: jax.Array, key: jax.Array) -> PlanState:
        shape = (self.problem.horizon, self.problem.control_dim)
        return PlanState(jnp.zeros(shape), key, ddp.Regularization.init())

    def step(self, x: jax.Array, state: PlanState):
        key, sub = jax.random.split(state.key)
        res = mppi.solve(self.problem, x, state.us, sub, self.settings)
        ok = res.status != Status.DIVERGED
        u, plan, fallback = _safe_first(res.us, ok, state.us)
        iterations = jnp.asarray(self.settings.iterations)
        info = StepInfo(res.cost, iterations, res.status, fallback, res.effective_samples)
        return u, PlanState(shift(plan), key, state.regularization), info
