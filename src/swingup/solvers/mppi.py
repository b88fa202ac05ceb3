"""Model predictive path integral control (Williams et al. 2017, information-theoretic form).

Notation: nominal controls ``U`` (H, m), K samples, noise covariance
``Sigma = diag(sigma^2)`` (per input), temperature ``lambda``.

One MPPI update (paper section II.B):

1. Draw perturbations ``eps_k`` (H, m), k = 0..K-1, Gaussian with standard deviation sigma,
   optionally low-pass filtered in time with coefficient ``noise_smoothing`` = beta:
   ``eps_t = beta eps_{t-1} + sqrt(1 - beta^2) w_t`` (same marginal variance sigma^2).
2. Project every sample onto the box ``|u| <= u_max``: ``v_k = clip(U + eps_k)``; the
   effective perturbation is ``eps_k = v_k - U``.  So every rolled-out sample is feasible.
3. Roll each sample out on the model from ``x0`` and score it,

       S_k = sum_t l(x_t, v_t) + l_N(x_H)  +  lambda sum_t U_t^T Sigma^-1 eps_t,

   the last sum being the control-cost term of the information-theoretic derivation
   (it amounts to a quadratic control cost (lambda/2) u^T Sigma^-1 u).  ``control_cost``
   (default 1, the paper's form) scales it: ``gamma = control_cost * lambda`` replaces
   lambda there, as the ``gamma = lambda (1 - alpha)`` of Williams et al. (2018).
   A sample whose cost is not finite (NaN/inf state) gets S_k = +inf, i.e. zero weight.
4. Subtract the baseline ``rho = min_k S_k`` before the exponent (no overflow):
   ``w_k = exp(-(S_k - rho) / lambda) / eta``, ``eta = sum_k exp(-(S_k - rho) / lambda)``.
5. ``U <- U + sum_k w_k eps_k``: a convex combination of feasible sequences, so U stays
   inside the box.  The effective sample size ``ESS = 1 / sum_k w_k^2`` (in [1, K]) says
   how many samples carried the update (1: one sample took all the weight).

Options beyond the paper, all off by default (the ``paper`` preset is the paper's MPPI):

- ``keep_nominal``: sample 0 has zero noise, so the current nominal is always a candidate.
- ``iterations`` > 1 refinements per call, sigma multiplied by ``sigma_decay`` each time.
- ``relative_temperature``: ``lambda_eff = lambda * (mean_k C_k - min_k C_k)`` from the
  spread of the sample costs C_k (before the control term), which makes lambda scale-free.
- ``control_cost`` < 1 weakens the control term (with a relative temperature lambda_eff
  is large, and the term's implied penalty lambda_eff / (2 sigma^2) u^2 would dominate).

A ``feedback`` (optional, any pytree) joins the solve: its ``policy(problem, x, v)``
replaces the sampled control ``v`` at state ``x`` in every rollout, the samples' and
the plan's, so the samples are scored by the controls really applied, and the update
averages those (``eps_k`` = applied - U); where ``takes_over(problem, x0)`` is true at
the current state, the solve draws no samples and returns the plan rolled out under the
policy (ESS NaN).  The plan keeps the applied controls, so it warm-starts MPPI once
the feedback lets go.  ``swingup.control.handover.LQRHandover`` is one: the LQR near the
target.  The cost is the problem's, whatever it is composed of (``swingup.costs``'
``EnergyShaped`` and ``ValueTerminal`` add energy shaping and an LQR value).

Layout: ``solve`` keeps the K samples in blocks of C = min(K, ``rollout_chunk``) (0, the
default: 256 on a CPU, all K on a GPU), time-major inside a block, (B, H, C, m) with
sample k = b C + c (``swingup.solvers.mppi_noise``; ``block_rollouts``,
``block_update``); ``rollouts`` and ``update`` take and give the sample layout
(K, H, m).  ``prepare``, ``sample_blocks``, ``combine`` and ``finish`` are the phases of
a solve, for a step that runs a range of blocks per program
(``swingup.control.threaded``).  ``dtype`` "float32" solves in single precision
(``swingup.solvers.precision``).

Every sigma and lambda is traced data (changing them never recompiles); only the sample
count, the number of iterations and the boolean switches are static.

Example
-------
>>> settings = MPPISettings(samples=256, sigma=8.0, temperature=0.1)  # doctest: +SKIP
>>> res = solve(problem, x0, jnp.zeros((H, 1)), jax.random.key(0), settings)  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swingup.errors import ConfigError
from swingup.problem import Problem
from swingup.pytree import checked_dataclass, concrete, positive_int
from swingup.solvers.mppi_noise import block_noise, to_blocks, to_samples
from swingup.solvers.precision import in_dtype, in_float64
from swingup.status import Status


@checked_dataclass
@dataclass(frozen=True)
class MPPISettings:
    """The algorithm's settings (module docstring); shapes and switches static, everything
    else traced data.

    The fields are in the order of the ``[mppi]`` config table, which they define
    (``swingup.app.config``).  The samples are rolled out in blocks of ``rollout_chunk``
    (``mppi_noise.block_shape``), one block after another; the block size changes the speed
    only, and 0 picks it for the backend (``mppi_noise.CPU_BLOCK`` samples on a CPU, all K
    on a GPU).
    """

    samples: int = field(default=100, metadata=dict(static=True))
    sigma: float = 80.0
    temperature: float = 0.1
    iterations: int = field(default=1, metadata=dict(static=True))
    keep_nominal: bool = field(default=False, metadata=dict(static=True))
    relative_temperature: bool = field(default=False, metadata=dict(static=True))
    noise_smoothing: float = 0.0
    sigma_decay: float = 1.0
    control_cost: float = 1.0
    rollout_chunk: int = field(default=0, metadata=dict(static=True))
    dtype: str = field(default="float64", metadata=dict(static=True))

    def __post_init__(self) -> None:
        for name in ("samples", "iterations"):
            object.__setattr__(self, name, positive_int(getattr(self, name), f"MPPI {name}"))
        if self.dtype not in ("float64", "float32"):
            raise ConfigError(f"MPPI dtype must be 'float64' or 'float32', got {self.dtype!r}")
        chunk = self.rollout_chunk
        if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 0:
            raise ConfigError(
                f"MPPI rollout_chunk must be an integer >= 0 (0: chosen for the backend), "
                f"got {chunk!r}"
            )
        rules = {
            "sigma": (lambda v: v > 0, "positive"),
            "temperature": (lambda v: v > 0, "positive"),
            "sigma_decay": (lambda v: v > 0, "positive"),
            "noise_smoothing": (lambda v: (v >= 0) & (v < 1), "in [0, 1)"),
            "control_cost": (lambda v: v >= 0, ">= 0"),
        }
        for name, (ok, rule) in rules.items():
            value = concrete(getattr(self, name))
            if value is not None and not np.all(np.isfinite(value) & ok(value)):
                raise ConfigError(f"MPPI {name} must be finite and {rule}, got {value.tolist()}")


class MPPIResult(NamedTuple):
    """One MPPI solve: the updated nominal plan and diagnostics."""

    xs: jax.Array  # (H+1, n) rollout of the updated nominal
    us: jax.Array  # (H, m) updated nominal controls
    cost: jax.Array  # () cost of the updated nominal (the problem's, under the feedback)
    #: () ESS of the last iteration: in [1, K]; 0 when no sample was finite; NaN: no sampling
    effective_samples: jax.Array
    min_sample_cost: jax.Array  # () lowest sampled cost S_k of the last iteration
    status: jax.Array  # () Status.CONVERGED when finite, Status.DIVERGED otherwise
    handover: jax.Array  # () True when the feedback took over at x0 (no samples drawn)


class Update(NamedTuple):
    """One MPPI update, for inspection and tests (``update``; ``block_update`` gives the
    per-sample fields in block layout: weights and costs (B, C), eps (B, H, C, m))."""

    us: jax.Array  # (H, m) updated nominal
    weights: jax.Array  # (K,) normalised weights, zero for non-finite samples
    costs: jax.Array  # (K,) S_k including the control term (+inf if not finite)
    eps: jax.Array  # (K, H, m) effective (clipped) perturbations
    temperature: jax.Array  # () the lambda actually used
    effective_samples: jax.Array  # () 1 / sum w^2 (0 when no sample is finite)


def _applied(problem: Problem, feedback, x: jax.Array, v: jax.Array) -> jax.Array:
    """The control a rollout applies at ``x`` for the sampled ``v``: ``v``, or the
    ``feedback``'s ``policy(problem, x, v)``."""
    return v if feedback is None else feedback.policy(problem, x, v)


def rollout_costs(
    problem: Problem,
    x0: jax.Array,
    us: jax.Array,
    eps: jax.Array,
    control_weights: jax.Array,
    feedback=None,
):
    """Rollouts of the C samples ``v = clip(us + eps)`` from ``x0``, with ``us`` (H, m) and
    time-major ``eps`` (H, C, m): the state costs (C,), the sums
    ``sum_t control_weights_t . (a_t - us_t)`` (C,) of the applied controls ``a`` with
    ``control_weights`` (H, m), and with a ``feedback`` the applied controls (H, C, m),
    which differ from ``v`` where its policy acted (None without: they are ``v``).  One fused
    scan over time with the samples side by side (states not stored), the states state-major
    (n, C): each state component is a contiguous row of samples.  Sample-major (C, n),
    XLA:CPU gathered the components with permutes wherever the model builds a state from its
    components (RK4's stages, an LQR feedback, a value term): the `default` preset's MPPI
    spent ~20 % of its step in such loops, and its swing-up steps took 0.81x the time
    state-major (the `paper` preset's semi-implicit Euler steps had no permutes and are
    unchanged).

    The samples are formed inside the scan: XLA:CPU fuses cheap producers into each of
    their consumers, and noise read outside a loop would be drawn again, hash and all, for
    every use.  The control term as a separate contraction cost a transpose of all K x H
    controls."""
    C = eps.shape[1]
    policy = jax.vmap(lambda x, v: _applied(problem, feedback, x, v), in_axes=(1, 0))
    step = jax.vmap(problem.dynamics.step, in_axes=(1, 0), out_axes=1)
    stage = jax.vmap(problem.cost.stage, in_axes=(1, 0))

    def tick(carry, inputs):
        x, total, control = carry
        u, e, weight = inputs
        v = policy(x, problem.clip(u + e)).astype(x.dtype)  # a float64 constant must not widen
        control = control + ((v - u) @ weight).astype(control.dtype)
        new = (step(x, v).astype(x.dtype), total + stage(x, v).astype(total.dtype), control)
        return new, (None if feedback is None else v)

    x = jnp.broadcast_to(x0[:, None], (x0.shape[0], C))
    zero = jnp.zeros(C, dtype=x0.dtype)
    inputs = (us[:, None, :], eps, control_weights)
    (x, total, control), applied = jax.lax.scan(tick, (x, zero, zero), inputs)
    costs = total + jax.vmap(problem.cost.terminal, in_axes=1)(x)
    return costs, control, applied


def block_rollouts(
    problem: Problem,
    x0: jax.Array,
    us: jax.Array,
    eps: jax.Array,
    control_weights: jax.Array,
    feedback=None,
):
    """``rollout_costs`` of the blocks ``eps`` (B, H, C, m) around ``us`` (H, m), one block
    after another: state costs (B, C), control sums (B, C) and with a ``feedback`` the
    applied controls (B, H, C, m) (None without).

    Blocks of C samples on a CPU: with the whole batch at once the rollout's states (K, n)
    outgrow the L1 cache at K ~ 1000, and chunks of 128-512 made MPPI K = 1024 and 4096
    (H = 50, float32) twice as fast on the development CPU.  Time-major blocks: each step of the
    scan reads a contiguous row of noise, where the sample layout (K, H, m) needed a
    transpose of every block, in and out."""

    def block(e):
        return rollout_costs(problem, x0, us, e, control_weights, feedback)

    if eps.shape[0] == 1:
        return jax.tree.map(lambda a: a[None], block(eps[0]))
    return jax.lax.map(block, eps)


def rollouts(problem: Problem, settings: MPPISettings, x0: jax.Array, vs: jax.Array, feedback=None):
    """Costs (K,) and applied controls (K, H, m) of the sequences ``vs`` (K, H, m),
    projected onto the box, from ``x0`` (under the ``feedback``, if any):
    ``block_rollouts`` in blocks of ``settings.rollout_chunk`` samples."""
    K, H, m = vs.shape
    blocks = to_blocks(vs, settings.rollout_chunk)
    zeros = jnp.zeros((H, m), vs.dtype)
    costs, _, applied = block_rollouts(problem, x0, zeros, blocks, zeros, feedback)
    applied = problem.clip(blocks) if applied is None else applied
    return costs.reshape(-1)[:K], to_samples(applied, K)


class Rollouts(NamedTuple):
    """Some blocks of one MPPI update's samples, rolled out (``sample_blocks``), in block
    layout: the raw perturbations (b, H, C, m), the state costs and control sums (b, C)
    (``rollout_costs``), and with a feedback the applied controls (b, H, C, m) (else
    None)."""

    eps: jax.Array
    state_costs: jax.Array
    control_sums: jax.Array
    applied: jax.Array | None


def block_update(
    problem: Problem,
    x0: jax.Array,
    us: jax.Array,
    eps: jax.Array,
    sigma,
    settings: MPPISettings,
    samples: int,
    feedback=None,
) -> Update:
    """One MPPI update of the nominal ``us`` (H, m) with raw perturbations ``eps`` in block
    layout (B, H, C, m) (the first ``samples`` of them count, the padding gets weight 0)
    of standard deviation ``sigma`` (m,), under the ``feedback`` if any.  ``weights``,
    ``costs`` (B, C) and ``eps`` of the result are in block layout too."""
    rolled = block_rollouts(problem, x0, us, eps, us / sigma**2, feedback)
    return weigh(problem, us, settings, samples, [Rollouts(eps, *rolled)])


def weigh(problem: Problem, us: jax.Array, settings: MPPISettings, samples: int, parts) -> Update:
    """The MPPI update of ``us`` (H, m) from the rolled-out blocks ``parts`` (a sequence
    of ``Rollouts``, in order: together the B blocks of the draw, of which the first
    ``samples`` samples count).  One part gives ``block_update``; several (from
    ``sample_blocks`` of block ranges, e.g. on several threads) give the same numbers."""
    state_costs = jnp.concatenate([p.state_costs for p in parts])
    control_sums = jnp.concatenate([p.control_sums for p in parts])
    finite = jnp.isfinite(state_costs)
    B, C = state_costs.shape
    if B * C > samples:
        finite = finite & (jnp.arange(B * C).reshape(B, C) < samples)
    state_costs = jnp.where(finite, state_costs, jnp.inf)
    if settings.relative_temperature:
        best = jnp.min(state_costs)
        spread = jnp.sum(jnp.where(finite, state_costs - best, 0.0)) / jnp.maximum(
            jnp.sum(finite), 1
        )
        lam = settings.temperature * jnp.maximum(spread, 1e-12)
    else:
        lam = jnp.asarray(settings.temperature, dtype=state_costs.dtype)
    control_term = settings.control_cost * lam * control_sums
    costs = jnp.where(finite, state_costs + control_term, jnp.inf)
    baseline = jnp.min(costs)
    any_finite = jnp.isfinite(baseline)
    w = jnp.where(finite, jnp.exp(-(costs - jnp.where(any_finite, baseline, 0.0)) / lam), 0.0)
    w = jnp.where(any_finite, w / jnp.sum(w), 0.0)
    ess = jnp.where(any_finite, 1.0 / jnp.sum(w**2), 0.0)

    def weighted_sum(block):
        """sum_c w_c eps_c over the finite samples of one block, (H, m): a product with
        the weights, which XLA:CPU computes twice as fast as the sum of the weighted
        perturbations (K = 4096, H = 50, float32: 0.056 against 0.108 ms)."""
        e, a, wb, fb = block
        shift = (problem.clip(us[:, None] + e) if a is None else a) - us[:, None]
        return jnp.einsum("hcm,c->hm", jnp.where(fb[None, :, None], shift, 0.0), wb)

    # block by block, from the noise again: the applied controls (without a feedback the
    # sampled ones) are never stored, and a loop reads the noise XLA stored for the
    # rollouts instead of drawing it again
    nominal = us[None, :, None]
    sums, effective, first = [], [], 0
    for p in parts:
        rows = slice(first, first + p.state_costs.shape[0])
        first = rows.stop
        sums.append(jax.lax.map(weighted_sum, (p.eps, p.applied, w[rows], finite[rows])))
        effective.append(problem.clip(nominal + p.eps) if p.applied is None else p.applied)
    new_us = us + jnp.sum(jnp.concatenate(sums), axis=0)
    eps = jnp.concatenate(effective) - nominal
    return Update(new_us, w, costs, eps, lam, ess)


def update(
    problem: Problem,
    x0: jax.Array,
    us: jax.Array,
    eps: jax.Array,
    sigma,
    settings: MPPISettings,
    feedback=None,
) -> Update:
    """One MPPI update of the nominal ``us`` (H, m) with raw perturbations ``eps`` (K, H, m)
    of standard deviation ``sigma`` (m,): ``block_update`` in sample layout."""
    K = eps.shape[0]
    blocks = to_blocks(eps, settings.rollout_chunk)
    upd = block_update(problem, x0, us, blocks, sigma, settings, K, feedback)
    return upd._replace(
        weights=upd.weights.reshape(-1)[:K],
        costs=upd.costs.reshape(-1)[:K],
        eps=to_samples(upd.eps, K),
    )


def plan_rollout(problem: Problem, x0: jax.Array, us: jax.Array, feedback=None):
    """States (H+1, n) and applied controls (H, m) of the plan ``us`` from ``x0`` (the
    ``feedback``'s policy, if any, applied to each control)."""

    def tick(x, u):
        u = _applied(problem, feedback, x, u).astype(x.dtype)
        x_next = problem.dynamics.step(x, u).astype(x.dtype)
        return x_next, (x_next, u)

    _, (xs, us) = jax.lax.scan(tick, x0, us)
    return jnp.concatenate([x0[None], xs]), us


def in_work_precision(problem: Problem, settings: MPPISettings, x0: jax.Array, us: jax.Array):
    """``(problem, settings, x0, us)`` in ``settings.dtype`` (``precision.in_dtype``)."""
    if settings.dtype == "float64":
        return problem, settings, x0, us
    work = jnp.float32
    return (
        in_dtype(settings.dtype, problem),
        in_dtype(settings.dtype, settings),
        jnp.asarray(x0, work),
        jnp.asarray(us, work),
    )


def solve(
    problem: Problem,
    x0: jax.Array,
    us: jax.Array,
    key: jax.Array,
    settings: MPPISettings,
    feedback=None,
) -> MPPIResult:
    """Refine the nominal ``us`` (H, m) by ``settings.iterations`` MPPI updates from ``x0``
    under the ``feedback``, if any (or return the plan under its policy when it takes
    over at ``x0``; module docstring).

    With ``settings.dtype = "float32"`` the sampling, rollouts and weights run in single
    precision (problem, settings and feedback cast leaf by leaf); the result is returned
    in float64.
    """
    x0, us = problem.checked_plan(x0, us, "MPPI")
    if settings.dtype == "float64":
        return _solve(problem, x0, us, key, settings, feedback)
    problem, work_settings, x0, us = in_work_precision(problem, settings, x0, us)
    feedback = in_dtype(settings.dtype, feedback)
    return in_float64(_solve(problem, x0, us, key, work_settings, feedback))


def _solve(
    problem: Problem, x0: jax.Array, us: jax.Array, key: jax.Array, settings: MPPISettings, feedback
) -> MPPIResult:
    s = settings
    x0, us, sigma = prepare(problem, x0, us, s)

    def sampled(us):
        def one(carry, inputs):
            us, _, _ = carry
            key, i = inputs
            sigma_i = sigma * s.sigma_decay**i
            rolled = sample_blocks(problem, s, x0, us, key, sigma_i, feedback=feedback)
            new = combine(problem, s, us, [rolled])
            return jax.tree.map(lambda a, b: a.astype(b.dtype), new, carry), None

        keys = jax.random.split(key, s.iterations)
        init = (us, jnp.asarray(s.samples, x0.dtype), jnp.asarray(jnp.inf, x0.dtype))
        return jax.lax.scan(one, init, (keys, jnp.arange(s.iterations)))[0]

    if feedback is not None:

        def handed_over(us):
            nan = jnp.asarray(jnp.nan, x0.dtype)
            return us, nan, nan

        inside = feedback.takes_over(problem, x0)
        us, ess, best = jax.lax.cond(inside, handed_over, sampled, us)
    else:
        inside = jnp.asarray(False)
        us, ess, best = sampled(us)
    return finish(problem, x0, us, ess, best, inside, feedback)


# The phases of ``solve`` (``_solve``), for a step that runs them as separate programs
# (``swingup.control.threaded``: the blocks of samples on several host threads).


def prepare(problem: Problem, x0: jax.Array, us: jax.Array, settings: MPPISettings):
    """``(x0, us, sigma)`` in ``settings.dtype`` as ``solve`` starts from them: ``us``
    (H, m) with non-finite entries zeroed and projected onto the box, ``sigma`` (m,)."""
    s = settings
    H, m = problem.horizon, problem.control_dim
    ft = jnp.dtype(s.dtype)
    sigma = jnp.broadcast_to(jnp.asarray(s.sigma, dtype=ft), (m,))
    us = jnp.asarray(us, dtype=ft).reshape(H, m)
    us = problem.clip(jnp.where(jnp.isfinite(us), us, 0.0))
    return jnp.asarray(x0, dtype=ft), us, sigma


def sample_blocks(
    problem: Problem,
    settings: MPPISettings,
    x0: jax.Array,
    us: jax.Array,
    key: jax.Array,
    sigma: jax.Array,
    first_block=0,
    block_count: int | None = None,
    feedback=None,
) -> Rollouts:
    """The draw (``block_noise``, standard deviation ``sigma`` (m,)) and the rollouts
    around ``us`` (under the ``feedback``, if any) of ``block_count`` blocks (default: all)
    from ``first_block`` (an int or a traced integer) of one update; with
    ``keep_nominal`` sample 0 has no noise."""
    eps = block_noise(key, settings, problem.horizon, sigma, first_block, block_count)
    if settings.keep_nominal:
        if isinstance(first_block, int):  # a constant: no select in the program
            eps = eps.at[0, :, 0].set(0.0) if first_block == 0 else eps
        else:
            eps = eps.at[0, :, 0].set(jnp.where(first_block == 0, 0.0, eps[0, :, 0]))
    return Rollouts(eps, *block_rollouts(problem, x0, us, eps, us / sigma**2, feedback))


def combine(problem: Problem, settings: MPPISettings, us: jax.Array, parts):
    """(updated ``us``, its ESS, the lowest sample cost) from all blocks of one update,
    rolled out as ``parts`` (``weigh``); a non-finite update keeps ``us``."""
    upd = weigh(problem, us, settings, settings.samples, parts)
    new_us = jnp.where(jnp.all(jnp.isfinite(upd.us)), upd.us, us)
    return new_us, upd.effective_samples, jnp.min(upd.costs)


def finish(
    problem: Problem, x0, us, effective_samples, best, handover, feedback=None
) -> MPPIResult:
    """The result of a solve that ends with the plan ``us``: its rollout (under the
    ``feedback``, if any), cost and status."""
    xs, us = plan_rollout(problem, x0, us, feedback)
    cost = problem.total_cost(xs, us)
    status = jnp.where(jnp.isfinite(cost), Status.CONVERGED, Status.DIVERGED).astype(jnp.int32)
    return MPPIResult(xs, us, cost, effective_samples, best, status, handover)
