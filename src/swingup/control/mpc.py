"""Receding-horizon controllers (paper section II.D): solve over H steps, apply the first
input, observe, shift the plan, repeat.

A controller is a pytree with two pure methods:

    cstate = controller.init(x0, key)
    u, cstate, info = controller.step(x, cstate)

so a whole closed loop can run inside ``lax.scan`` and be ``vmap``-ed, and optionally
``compile_step(x0, key)``, its own step for a real-time loop (``swingup.control.realtime``;
MPPI's runs its samples on several threads).  The plan is warm-
started by shifting it one step (``warm_start="shift"``, the default), or — as the paper
authors' code did — replaced by a fresh random sequence uniform in [-init_scale,
init_scale] at every step (``warm_start="random"``).  Step 0 always starts from such a
random sequence (the paper's Algorithm 1) unless ``init_scale == 0``.

Safety, all inside the compiled step: a solve whose status is ``DIVERGED`` (NaN/inf
rollout or cost) or whose plan (controls, states, gains) has any non-finite entry is
discarded; the controller answers with the previous plan shifted one step (its last good
plan), and with zero force if even that is not finite; the ``fallback`` flag in the step
info says so.  No NaN control ever leaves ``step``.  A DDP solve that ends with a singular
Q_uu (``BACKWARD_PASS_FAILED``: indefinite up to mu_max) or a failed line search
(``LINE_SEARCH_FAILED``) keeps the best plan it accepted, which is the warm start -- the
last good plan, shifted and re-rolled through its feedback gains -- when no iteration was
accepted; ``status`` in the step info reports it, and ``swingup sweep`` counts such steps.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swingup.control.realtime import CompiledStep
from swingup.control.threaded import ThreadedMPPIStep, parts_of
from swingup.errors import ConfigError
from swingup.problem import Problem
from swingup.pytree import checked_dataclass, concrete
from swingup.solvers import ddp, mppi
from swingup.status import Status


class StepInfo(NamedTuple):
    """Diagnostics of one control step, the same fields for every controller."""

    cost: jax.Array  # () predicted cost of the plan over the horizon
    iterations: jax.Array  # () solver iterations this step
    status: jax.Array  # () a Status value
    fallback: jax.Array  # () True when the solve failed and a safe control was used
    effective_samples: jax.Array  # () MPPI's effective sample size (NaN for DDP)


class PlanState(NamedTuple):
    """What a receding-horizon controller carries from one step to the next, aligned so
    that index 0 is the current time."""

    us: jax.Array  # (H, m) current plan
    xs: jax.Array  # (H+1, n) its predicted states (DDP: reference of the feedback policy)
    K: jax.Array  # (H, m, n) its feedback gains (zero for MPPI)
    key: jax.Array  # PRNG key
    regularization: ddp.Regularization  # DDP's mu1/mu2 (unused by MPPI)


#: How ``DDPController`` warm-starts each solve (module docstring).
WARM_STARTS = ("shift", "random")


def shift(a: jax.Array) -> jax.Array:
    """Drop the first entry along axis 0 and repeat the last one (same shape)."""
    return jnp.concatenate([a[1:], a[-1:]], axis=0)


def _initial_state(problem: Problem, us: jax.Array, x0: jax.Array, key) -> PlanState:
    H, n, m = problem.horizon, problem.state_dim, problem.control_dim
    x0, us = problem.checked_plan(x0, us, "the controller's init:")
    xs = problem.rollout(x0, us)
    return PlanState(us, xs, jnp.zeros((H, m, n)), key, ddp.Regularization.init())


def _random_plan(key, problem: Problem, scale) -> jax.Array:
    shape = (problem.horizon, problem.control_dim)
    return problem.clip(jax.random.uniform(key, shape, minval=-1.0, maxval=1.0) * scale)


def _next_state(
    state: PlanState, ok, us, xs, K, key, reg
) -> tuple[jax.Array, PlanState, jax.Array]:
    """Pick the solved plan if ``ok`` and entirely finite, else the previous one (already
    aligned to now); return its first control (zero if not finite, or if the previous
    plan's states are not), the shifted plan and the fallback flag."""
    finite_plan = jnp.all(jnp.isfinite(us)) & jnp.all(jnp.isfinite(xs)) & jnp.all(jnp.isfinite(K))
    ok = ok & finite_plan
    keep = lambda new, old: jnp.where(ok, new, old)  # noqa: E731
    # a previous plan whose own states are not finite was never a good one (the random
    # first guess of a model that never rolled out): zero force rather than its controls
    usable = ok | jnp.all(jnp.isfinite(state.xs))
    us, xs, K = keep(us, state.us), keep(xs, state.xs), keep(K, state.K)
    u = us[0]
    finite = jnp.all(jnp.isfinite(u)) & usable
    new = PlanState(
        shift(us), shift(xs), shift(K), key, jax.tree.map(keep, reg, state.regularization)
    )
    return jnp.where(finite, u, 0.0), new, ~ok | ~finite


@checked_dataclass  # JAX's copies (gradients, batches) skip __post_init__'s checks
@dataclass(frozen=True)
class DDPController:
    """DDP (``settings.second_order=True``) or iLQR inside receding-horizon MPC."""

    problem: Problem
    settings: ddp.DDPSettings = ddp.DDPSettings()
    init_scale: float = 1.0
    warm_start: str = field(default="shift", metadata=dict(static=True))
    #: XLA passes its compiled step skips (``swingup.control.realtime.CompiledStep``).
    xla_disabled_passes: ClassVar[tuple[str, ...]] = ddp.XLA_DISABLED_PASSES

    def __post_init__(self) -> None:
        if not isinstance(self.settings, ddp.DDPSettings):
            raise ConfigError(
                f"DDPController needs ddp.DDPSettings, got {type(self.settings).__name__}"
            )
        if self.warm_start not in WARM_STARTS:
            raise ConfigError(
                f"unknown DDP warm start {self.warm_start!r}; choose one of {WARM_STARTS}"
            )
        scale = concrete(self.init_scale)
        if scale is not None and not np.all(np.isfinite(scale) & (scale >= 0)):
            raise ConfigError(
                f"DDP init_scale (the random initial plan's force, N) must be finite and "
                f">= 0, got {scale.tolist()}"
            )

    def init(self, x0: jax.Array, key: jax.Array) -> PlanState:
        key, sub = jax.random.split(key)
        return _initial_state(
            self.problem, _random_plan(sub, self.problem, self.init_scale), x0, key
        )

    def step(self, x: jax.Array, state: PlanState):
        key = state.key  # a shifted warm start draws nothing: no split to compute
        if self.warm_start == "random":
            key, sub = jax.random.split(key)
            guess = (_random_plan(sub, self.problem, self.init_scale), None, None)
        else:
            guess = (state.us, state.xs, state.K)
        us, xs, K = guess
        sol = ddp.solve(self.problem, x, us, self.settings, state.regularization, xs, K)
        ok = sol.status != Status.DIVERGED
        u, new, fallback = _next_state(state, ok, sol.us, sol.xs, sol.K, key, sol.regularization)
        info = StepInfo(sol.cost, sol.iterations, sol.status, fallback, jnp.asarray(jnp.nan))
        return u, new, info


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class MPPIController:
    """MPPI inside receding-horizon MPC, nominal plan shifted between steps.

    ``feedback`` (optional) joins every solve (``mppi.solve``): e.g. the LQR hand-over
    near the target, ``swingup.control.handover.LQRHandover``.  ``threads`` > 1 spreads
    the blocks of samples over that many host threads in the real-time step
    (``compile_step``, ``swingup.control.threaded``); the numbers are the same as with
    one.  ``step`` itself is one program, as in ``simulate``.
    """

    problem: Problem
    settings: mppi.MPPISettings = mppi.MPPISettings()
    threads: int = field(default=1, metadata=dict(static=True))
    feedback: Any = None

    def __post_init__(self) -> None:
        if not (isinstance(self.threads, int) and self.threads >= 1):
            raise ConfigError(f"MPPI threads must be an integer >= 1, got {self.threads!r}")
        if not isinstance(self.settings, mppi.MPPISettings):
            raise ConfigError(
                f"MPPIController needs mppi.MPPISettings, got {type(self.settings).__name__}"
            )

    def init(self, x0: jax.Array, key: jax.Array) -> PlanState:
        us = jnp.zeros((self.problem.horizon, self.problem.control_dim))
        return _initial_state(self.problem, us, x0, key)

    def step(self, x: jax.Array, state: PlanState):
        key, sub = jax.random.split(state.key)
        res = mppi.solve(self.problem, x, state.us, sub, self.settings, self.feedback)
        return self.conclude(state, key, res)

    def conclude(self, state: PlanState, key: jax.Array, res: mppi.MPPIResult):
        """``(u, next state, info)`` of the step whose solve gave ``res`` (float64), ``key``
        the state's next PRNG key."""
        ok = res.status != Status.DIVERGED
        u, new, fallback = _next_state(
            state, ok, res.us, res.xs, state.K, key, state.regularization
        )
        iterations = jnp.asarray(self.settings.iterations)
        info = StepInfo(res.cost, iterations, res.status, fallback, res.effective_samples)
        return u, new, info

    def compile_step(self, x0: jax.Array, key: jax.Array):
        """The step for a real-time loop (``swingup.control.realtime.compile_step``): a
        ``ThreadedMPPIStep`` where ``threads`` > 1 and the samples make more than one
        block, else the ``CompiledStep`` of the one-thread controller (one program)."""
        if parts_of(self)[0] > 1:
            return ThreadedMPPIStep(self, x0, key)
        return CompiledStep(dataclasses.replace(self, threads=1), x0, key)
