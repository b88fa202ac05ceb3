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
- A value function ``V(x) = dx^T P dx`` (``value_matrix`` P; ``dx`` = error to the cost's
  target with angles wrapped, clipped to ``+-error_limit`` if given), e.g. the Riccati
  value of the LQR at the target from ``swingup.solvers.lqr_terminal``.  MPPI's terminal
  cost is ``cost_terminal_weight * l_N(x_H) + value_weight * V(x_H)``.
- ``handover``: wherever ``V(x) < handover_level`` the linear feedback ``u = clip(-K dx)``
  (``lqr_gain`` K) acts instead of the sampled control -- at the current state (then the
  solve draws no samples, returns that policy's rollout as the plan, and reports ESS NaN)
  and inside every sampled rollout (so the samples are scored by what the hybrid
  controller would really do once it enters the region).  The plan keeps the applied
  controls, so it warm-starts MPPI when the state leaves the region.
- ``energy_shaping``: running cost ``+ energy_weight (E(x) - E(x*))^2`` with the model's
  ``energy`` (``problem.dynamics.system.energy``): guidance towards the target's energy
  for horizons too short to see the top from the bottom (zero to 4th order at the target).

Layout: ``solve`` keeps the K samples in blocks of C = min(K, ``rollout_chunk``) (0, the
default: 256 on a CPU, all K on a GPU), time-major inside a block, (B, H, C, m) with
sample k = b C + c (``block_noise``, ``block_rollouts``, ``block_update``);
``sample_noise``, ``rollouts`` and ``update`` take and give the sample layout (K, H, m)
(``to_samples``, ``to_blocks``).

Every weight, sigma, lambda and matrix is traced data (changing them never recompiles);
only the sample count, the number of iterations and the boolean switches are static.

Example
-------
>>> settings = MPPISettings(samples=256, sigma=8.0, temperature=0.1)  # doctest: +SKIP
>>> res = solve(problem, x0, jnp.zeros((H, 1)), jax.random.key(0), settings)  # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from swingup.errors import ConfigError
from swingup.problem import Problem
from swingup.pytree import checked_dataclass, concrete, positive_int
from swingup.solvers import threefry
from swingup.solvers.lqr_terminal import error_of, target_of
from swingup.status import Status


@checked_dataclass
@dataclass(frozen=True)
class MPPISettings:
    """Sampling settings; shapes and switches static, everything else traced data.

    ``value_matrix`` (n, n) and ``lqr_gain`` (m, n) are optional arrays (None: unused);
    ``handover`` needs both.  The samples are rolled out in blocks of ``rollout_chunk``
    (``block_shape``), one block after another; the block size changes the speed only,
    and 0 picks it for the backend (``CPU_BLOCK`` samples on a CPU, all K on a GPU).
    """

    samples: int = field(default=100, metadata=dict(static=True))
    iterations: int = field(default=1, metadata=dict(static=True))
    keep_nominal: bool = field(default=False, metadata=dict(static=True))
    relative_temperature: bool = field(default=False, metadata=dict(static=True))
    handover: bool = field(default=False, metadata=dict(static=True))
    energy_shaping: bool = field(default=False, metadata=dict(static=True))
    dtype: str = field(default="float64", metadata=dict(static=True))
    rollout_chunk: int = field(default=0, metadata=dict(static=True))
    sigma: float = 80.0
    temperature: float = 0.1
    noise_smoothing: float = 0.0
    sigma_decay: float = 1.0
    control_cost: float = 1.0
    cost_terminal_weight: float = 1.0
    value_weight: float = 0.0
    handover_level: float = 0.0
    energy_weight: float = 0.0
    value_matrix: jax.Array | None = None
    lqr_gain: jax.Array | None = None
    error_limit: jax.Array | None = None
    region_limit: jax.Array | None = None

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
        }
        for name in ("control_cost", "cost_terminal_weight", "value_weight"):
            rules[name] = (lambda v: v >= 0, ">= 0")
        rules["handover_level"] = rules["energy_weight"] = rules["control_cost"]
        for name, (ok, rule) in rules.items():
            value = concrete(getattr(self, name))
            if value is not None and not np.all(np.isfinite(value) & ok(value)):
                raise ConfigError(f"MPPI {name} must be finite and {rule}, got {value.tolist()}")


class MPPIResult(NamedTuple):
    """One MPPI solve: the updated nominal plan and diagnostics."""

    xs: jax.Array  # (H+1, n) rollout of the updated nominal
    us: jax.Array  # (H, m) updated nominal controls
    cost: jax.Array  # () cost of the updated nominal (MPPI's terminal cost)
    #: () ESS of the last iteration: in [1, K]; 0 when no sample was finite; NaN: no sampling
    effective_samples: jax.Array
    min_sample_cost: jax.Array  # () lowest sampled cost S_k of the last iteration
    status: jax.Array  # () Status.CONVERGED when finite, Status.DIVERGED otherwise
    handover: jax.Array  # () True when the LQR hand-over produced the plan


class Update(NamedTuple):
    """One MPPI update, for inspection and tests (``update``; ``block_update`` gives the
    per-sample fields in block layout: weights and costs (B, C), eps (B, H, C, m))."""

    us: jax.Array  # (H, m) updated nominal
    weights: jax.Array  # (K,) normalised weights, zero for non-finite samples
    costs: jax.Array  # (K,) S_k including the control term (+inf if not finite)
    eps: jax.Array  # (K, H, m) effective (clipped) perturbations
    temperature: jax.Array  # () the lambda actually used
    effective_samples: jax.Array  # () 1 / sum w^2 (0 when no sample is finite)


#: Samples per block on a CPU: with the whole batch at once the rollout's states (K, n)
#: outgrow the L1 cache at K ~ 1000; blocks of 128-512 were equally fast (``block_rollouts``).
CPU_BLOCK = 256


def _blocks(samples: int, chunk: int) -> tuple[int, int]:
    """(B, C): K = ``samples`` as B blocks of C = min(K, ``chunk``), the last one padded;
    ``chunk`` 0 is ``CPU_BLOCK`` when JAX's default backend (``jax.default_backend()``
    when the solver is traced, not the device a ``jax.default_device`` context picks) is
    the CPU, and K elsewhere (on a GPU the samples are the parallelism, and blocks would
    run one after another)."""
    if chunk == 0:
        chunk = CPU_BLOCK if jax.default_backend() == "cpu" else samples
    C = min(samples, chunk)
    return -(-samples // C), C


def block_shape(settings: MPPISettings) -> tuple[int, int]:
    """(B, C): the settings' K samples rolled out as B blocks of C = min(K,
    ``rollout_chunk``) samples (``_blocks``: 0 picks the size for the backend), the last
    block padded."""
    return _blocks(settings.samples, settings.rollout_chunk)


def to_samples(blocks: jax.Array, samples: int) -> jax.Array:
    """Block layout (B, H, C, m) -> sample layout (K, H, m); sample k = b C + c."""
    B, H, C, m = blocks.shape
    return jnp.swapaxes(blocks, 1, 2).reshape(B * C, H, m)[:samples]


def to_blocks(per_sample: jax.Array, chunk: int) -> jax.Array:
    """Sample layout (K, H, m) -> block layout (B, H, C, m) with C = min(K, chunk), the
    padding zeros."""
    K, H, m = per_sample.shape
    B, C = _blocks(K, chunk)
    padded = jnp.concatenate([per_sample, jnp.zeros((B * C - K, H, m), per_sample.dtype)])
    return jnp.swapaxes(padded.reshape(B, C, H, m), 1, 2)


def _counters(samples: int, shape: tuple[int, int, int, int], first_block=0) -> jax.Array:
    """uint32 counters (B, H, C, m) of the time-major sample order for the blocks
    ``first_block`` .. ``first_block + B - 1``: the number for sample k = b C + c at time
    t, input j is counter (t K + k) m + j, whatever the block size (the padding samples,
    k >= K, reuse other samples' counters; they weigh nothing)."""
    b, t, c, j = (lax.broadcasted_iota(jnp.uint32, shape, d) for d in range(4))
    if not (isinstance(first_block, int) and first_block == 0):
        b = b + jnp.asarray(first_block, jnp.uint32)
    k = b * np.uint32(shape[2]) + c
    return (t * np.uint32(samples) + k) * np.uint32(shape[3]) + j


def _smoothed_normal(
    key: jax.Array, samples: int, shape: tuple[int, int, int, int], dtype, beta, first_block=0
):
    """Standard normal (B, H, C, m) for ``key`` (``threefry.normal_at`` of ``_counters``
    from ``first_block`` on),
    low-pass filtered in time (axis 1) by ``beta``:
    e_0 = w_0, e_t = beta e_(t-1) + sqrt(1 - beta^2) w_t.  The filter runs only where
    ``beta != 0`` (its scan over time cost 0.6 ms of an MPPI step at K = 4096, H = 50):
    in Python for a constant beta of 0 (a compiled controller's settings are constants),
    else in a branch of the program.  A constant nonzero beta passes an optimization
    barrier first, so that the branch stays in the program: its operand, the white noise,
    is then stored once.  Folded away, the branch left the draw fused into the scan, which
    drew again at every time step: the `default` preset's draw (K = 256, H = 15, float64)
    took 0.105 instead of 0.032 ms.  For beta = 0 the branch would cost instead: K = 1024,
    H = 50 float32 0.30 against 0.12 ms (session 13)."""
    counters = _counters(samples, shape, first_block)
    white = threefry.normal_at(threefry.key_words(key), counters, dtype)

    def filtered(white):
        def filt(prev, w):
            e = beta * prev + jnp.sqrt(1.0 - beta**2) * w
            return e, e

        by_time = jnp.moveaxis(white, 1, 0)
        _, smooth = jax.lax.scan(filt, by_time[0], by_time[1:])
        return jnp.moveaxis(jnp.concatenate([by_time[:1], smooth]), 0, 1)

    if not isinstance(beta, jax.core.Tracer):
        if float(beta) == 0.0:
            return white
        beta = jax.lax.optimization_barrier(jnp.asarray(beta))
    return jax.lax.cond(beta == 0.0, lambda w: w, filtered, white)


def block_noise(
    key: jax.Array,
    settings: MPPISettings,
    horizon: int,
    sigma,
    first_block=0,
    block_count: int | None = None,
) -> jax.Array:
    """Gaussian perturbations in block layout (B, H, C, m) (``block_shape``) of standard
    deviation ``sigma`` (m,) (float32 or float64), low-pass filtered in time by
    ``noise_smoothing`` (``_smoothed_normal``).  The numbers depend on the key and K, not
    on the block size (``_counters``); the padding samples of the last block get numbers
    too (their weight is zero).  ``first_block`` (an int or a traced integer) and
    ``block_count`` (default: all B) draw only those blocks of the B, the same numbers
    as in the whole draw.

    The draw is one vectorised loop: the written-out hash needs no temporaries.  (Drawn
    in chunks inside ``lax.map``, the loop writes each chunk into the result in place, and
    XLA:CPU does not vectorise such in-place loops: ``lax.erf_inv`` cost 6 ns per number
    there against 1.8 ns in session 7, benchmarks/RESULTS.md.)"""
    sigma = jnp.asarray(sigma)
    if sigma.ndim != 1:
        raise ValueError(f"block_noise: sigma must have shape (m,), got {sigma.shape}")
    B, C = block_shape(settings)
    whole = (B, horizon, C, sigma.shape[0])  # the draw these blocks are part of
    if math.prod(whole) > 2**32:
        raise ValueError(f"MPPI draws at most 2**32 numbers per key, not {math.prod(whole)}")
    shape = whole if block_count is None else (block_count, *whole[1:])
    dtype = jnp.result_type(sigma)
    beta = settings.noise_smoothing
    return _smoothed_normal(key, settings.samples, shape, dtype, beta, first_block) * sigma


def sample_noise(key: jax.Array, settings: MPPISettings, shape: tuple[int, int, int], sigma):
    """Gaussian perturbations (K, H, m) for ``shape`` = (K, H, m) of standard deviation
    ``sigma`` (anything that broadcasts to the shape): ``block_noise``'s numbers for
    ``key`` in sample layout.  (``solve`` draws its i-th refinement with the i-th key of
    ``jax.random.split(key, iterations)``, sigma times ``sigma_decay**i``, and with
    ``keep_nominal`` zeroes sample 0.)"""
    K, H, m = shape
    sigma = jnp.asarray(sigma)
    unit = jnp.ones((m,), jnp.result_type(sigma))
    blocks = block_noise(key, replace(settings, samples=K), H, unit)
    return to_samples(blocks, K) * sigma


def error(problem: Problem, settings: MPPISettings, x: jax.Array) -> jax.Array:
    """The error ``dx`` seen by the value and the LQR: ``x - x*`` (angles wrapped), clipped
    to ``+-error_limit`` (n,) when given (e.g. a far-away cart counts as ``error_limit``
    away, so the LQR pulls it back at a bounded rate)."""
    dx = error_of(problem, x)
    if settings.error_limit is not None:
        dx = jnp.clip(dx, -settings.error_limit, settings.error_limit)
    return dx


def value(problem: Problem, settings: MPPISettings, x: jax.Array) -> jax.Array:
    """``V(x) = dx^T P dx`` with the settings' ``value_matrix`` P."""
    dx = error(problem, settings, x)
    return dx @ settings.value_matrix @ dx


def terminal_cost(problem: Problem, settings: MPPISettings, x: jax.Array) -> jax.Array:
    """MPPI's terminal cost: weighted problem terminal cost plus weighted value V(x)."""
    cost = settings.cost_terminal_weight * problem.cost.terminal(x)
    if settings.value_matrix is not None:
        cost = cost + settings.value_weight * value(problem, settings, x)
    return cost


def plan_cost(problem: Problem, settings: MPPISettings, xs: jax.Array, us: jax.Array):
    """Cost of one plan ``xs`` (H+1, n), ``us`` (H, m) with MPPI's terminal cost."""
    running = jax.vmap(lambda x, u: stage_cost(problem, settings, x, u))(xs[:-1], us)
    return jnp.sum(running) + terminal_cost(problem, settings, xs[-1])


def in_region(problem: Problem, settings: MPPISettings, x: jax.Array) -> jax.Array:
    """True where the hand-over LQR acts: ``V(x) < handover_level``, with the error further
    clipped to ``+-region_limit`` (n,) when given (directions in which the LQR tolerates
    large errors, e.g. a displaced or moving cart, then do not keep it from acting)."""
    dx = error(problem, settings, x)
    if settings.region_limit is not None:
        dx = jnp.clip(dx, -settings.region_limit, settings.region_limit)
    return dx @ settings.value_matrix @ dx < settings.handover_level


def _policy(problem: Problem, settings: MPPISettings, x: jax.Array, v: jax.Array) -> jax.Array:
    """The control a rollout applies: ``v``, or with ``handover`` the LQR feedback
    ``clip(-K dx)`` wherever ``in_region(x)``."""
    if not settings.handover:
        return v
    u_lqr = problem.clip(-settings.lqr_gain @ error(problem, settings, x))
    return jnp.where(in_region(problem, settings, x), u_lqr, v)


def _energy_error(problem: Problem, x: jax.Array) -> jax.Array:
    """``E(x) - E(x*)`` with the model's ``energy`` (``problem.dynamics.system.energy``)."""
    energy = problem.dynamics.system.energy
    return energy(x) - energy(target_of(problem, x.dtype))


def stage_cost(problem: Problem, settings: MPPISettings, x: jax.Array, u: jax.Array):
    """MPPI's running cost: the problem's ``l(x, u)``, plus with ``energy_shaping`` the term
    ``energy_weight * (E(x) - E(x*))^2`` (zero to fourth order at the target)."""
    cost = problem.cost.stage(x, u)
    if settings.energy_shaping:
        cost = cost + settings.energy_weight * _energy_error(problem, x) ** 2
    return cost


def rollout_costs(
    problem: Problem,
    settings: MPPISettings,
    x0: jax.Array,
    us: jax.Array,
    eps: jax.Array,
    control_weights: jax.Array,
):
    """Rollouts of the C samples ``v = clip(us + eps)`` from ``x0``, with ``us`` (H, m) and
    time-major ``eps`` (H, C, m): the state costs (C,), the sums
    ``sum_t control_weights_t . (v_t - us_t)`` (C,) with ``control_weights`` (H, m), and
    with ``handover`` the applied controls (H, C, m), which differ from ``v`` where the
    hand-over policy acted (None without: they are ``v``).  One fused scan over time with
    the samples side by side (states not stored), the states state-major (n, C): each
    state component is a contiguous row of samples.  Sample-major (C, n), XLA:CPU
    gathered the components with permutes wherever the model builds a state from its
    components (RK4's stages, the LQR hand-over, the value): the `default` preset's MPPI
    spent ~20 % of its step in such loops, and its swing-up steps took 0.81x the time
    state-major (the `paper` preset's semi-implicit Euler steps had no permutes and are
    unchanged, session 13).

    The samples are formed inside the scan: XLA:CPU fuses cheap producers into each of
    their consumers, and noise read outside a loop would be drawn again, hash and all, for
    every use.  The control term as a separate contraction cost a transpose of all K x H
    controls."""
    C = eps.shape[1]
    policy = jax.vmap(lambda x, v: _policy(problem, settings, x, v), in_axes=(1, 0))
    step = jax.vmap(problem.dynamics.step, in_axes=(1, 0), out_axes=1)
    stage = jax.vmap(lambda x, u: stage_cost(problem, settings, x, u), in_axes=(1, 0))

    def tick(carry, inputs):
        x, total, control = carry
        u, e, weight = inputs
        v = policy(x, problem.clip(u + e)).astype(x.dtype)  # a float64 constant must not widen
        control = control + ((v - u) @ weight).astype(control.dtype)
        new = (step(x, v).astype(x.dtype), total + stage(x, v).astype(total.dtype), control)
        return new, (v if settings.handover else None)

    x = jnp.broadcast_to(x0[:, None], (x0.shape[0], C))
    zero = jnp.zeros(C, dtype=x0.dtype)
    inputs = (us[:, None, :], eps, control_weights)
    (x, total, control), applied = jax.lax.scan(tick, (x, zero, zero), inputs)
    costs = total + jax.vmap(lambda z: terminal_cost(problem, settings, z), in_axes=1)(x)
    return costs, control, applied


def block_rollouts(
    problem: Problem,
    settings: MPPISettings,
    x0: jax.Array,
    us: jax.Array,
    eps: jax.Array,
    control_weights: jax.Array,
):
    """``rollout_costs`` of the blocks ``eps`` (B, H, C, m) around ``us`` (H, m), one block
    after another: state costs (B, C), control sums (B, C) and with ``handover`` the
    applied controls (B, H, C, m) (None without).

    Blocks of C samples on a CPU: with the whole batch at once the rollout's states (K, n)
    outgrow the L1 cache at K ~ 1000, and chunks of 128-512 made MPPI K = 1024 and 4096
    (H = 50, float32) twice as fast on the development CPU.  Time-major blocks: each step of the
    scan reads a contiguous row of noise, where the sample layout (K, H, m) needed a
    transpose of every block, in and out (benchmarks/RESULTS.md)."""

    def block(e):
        return rollout_costs(problem, settings, x0, us, e, control_weights)

    if eps.shape[0] == 1:
        return jax.tree.map(lambda a: a[None], block(eps[0]))
    return jax.lax.map(block, eps)


def rollouts(problem: Problem, settings: MPPISettings, x0: jax.Array, vs: jax.Array):
    """Costs (K,) and applied controls (K, H, m) of the sequences ``vs`` (K, H, m),
    projected onto the box, from ``x0``: ``block_rollouts`` in blocks of
    ``settings.rollout_chunk`` samples."""
    K, H, m = vs.shape
    blocks = to_blocks(vs, settings.rollout_chunk)
    zeros = jnp.zeros((H, m), vs.dtype)
    costs, _, applied = block_rollouts(problem, settings, x0, zeros, blocks, zeros)
    applied = problem.clip(blocks) if applied is None else applied
    return costs.reshape(-1)[:K], to_samples(applied, K)


class Rollouts(NamedTuple):
    """Some blocks of one MPPI update's samples, rolled out (``sample_blocks``), in block
    layout: the raw perturbations (b, H, C, m), the state costs and control sums (b, C)
    (``rollout_costs``), and with ``handover`` the applied controls (b, H, C, m) (else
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
) -> Update:
    """One MPPI update of the nominal ``us`` (H, m) with raw perturbations ``eps`` in block
    layout (B, H, C, m) (the first ``samples`` of them count, the padding gets weight 0)
    of standard deviation ``sigma`` (m,).  ``weights``, ``costs`` (B, C) and ``eps`` of
    the result are in block layout too."""
    rolled = block_rollouts(problem, settings, x0, us, eps, us / sigma**2)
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

    # block by block, from the noise again: the applied controls (without hand-over the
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
    problem: Problem, x0: jax.Array, us: jax.Array, eps: jax.Array, sigma, settings: MPPISettings
) -> Update:
    """One MPPI update of the nominal ``us`` (H, m) with raw perturbations ``eps`` (K, H, m)
    of standard deviation ``sigma`` (m,): ``block_update`` in sample layout."""
    K = eps.shape[0]
    upd = block_update(problem, x0, us, to_blocks(eps, settings.rollout_chunk), sigma, settings, K)
    return upd._replace(
        weights=upd.weights.reshape(-1)[:K],
        costs=upd.costs.reshape(-1)[:K],
        eps=to_samples(upd.eps, K),
    )


def plan_rollout(problem: Problem, settings: MPPISettings, x0: jax.Array, us: jax.Array):
    """States (H+1, n) and applied controls (H, m) of the plan ``us`` from ``x0`` (with
    ``handover``, the LQR feedback replaces ``us`` wherever ``V(x) < handover_level``)."""

    def tick(x, u):
        u = _policy(problem, settings, x, u).astype(x.dtype)
        x_next = problem.dynamics.step(x, u).astype(x.dtype)
        return x_next, (x_next, u)

    _, (xs, us) = jax.lax.scan(tick, x0, us)
    return jnp.concatenate([x0[None], xs]), us


def _cast_floats(tree, dtype, constants: bool = False):
    """Every floating leaf of ``tree`` (Python floats included) as an array of ``dtype``.
    With ``constants`` the leaves that are not traced become NumPy arrays: under a trace
    ``jnp.asarray`` stages the cast, and a constant setting would become a traced one
    (e.g. beta in ``_smoothed_normal``, whose branch depends on it being constant)."""

    def cast(a):
        if not jnp.issubdtype(jnp.result_type(a), jnp.floating):
            return a
        if constants and not isinstance(a, jax.core.Tracer):
            return np.asarray(a, dtype)
        return jnp.asarray(a, dtype)

    return jax.tree.map(cast, tree)


def in_work_precision(problem: Problem, settings: MPPISettings, x0: jax.Array, us: jax.Array):
    """``(problem, settings, x0, us)`` in ``settings.dtype``: unchanged for float64, cast
    leaf by leaf for float32 (constant leaves stay constants, ``_cast_floats``)."""
    if settings.dtype == "float64":
        return problem, settings, x0, us
    work = jnp.float32
    return (
        _cast_floats(problem, work, constants=True),
        _cast_floats(settings, work, constants=True),
        jnp.asarray(x0, work),
        jnp.asarray(us, work),
    )


def solve(
    problem: Problem, x0: jax.Array, us: jax.Array, key: jax.Array, settings: MPPISettings
) -> MPPIResult:
    """Refine the nominal ``us`` (H, m) by ``settings.iterations`` MPPI updates from ``x0``
    (or, with ``handover``, return the LQR plan when ``x0`` is in its region).

    With ``settings.dtype = "float32"`` the sampling, rollouts and weights run in single
    precision (problem and settings cast leaf by leaf); the result is returned in float64.
    """
    x0, us = problem.checked_plan(x0, us, "MPPI")
    if settings.dtype == "float64":
        return _solve(problem, x0, us, key, settings)
    problem, work_settings, x0, us = in_work_precision(problem, settings, x0, us)
    return in_float64(_solve(problem, x0, us, key, work_settings))


def in_float64(tree):
    """Every floating leaf of ``tree`` in float64 (a float32 solve's result)."""
    return _cast_floats(tree, jnp.float64)


def _solve(
    problem: Problem, x0: jax.Array, us: jax.Array, key: jax.Array, settings: MPPISettings
) -> MPPIResult:
    s = settings
    x0, us, sigma = prepare(problem, x0, us, s)

    def sampled(us):
        def one(carry, inputs):
            us, _, _ = carry
            key, i = inputs
            sigma_i = sigma * s.sigma_decay**i
            new = combine(problem, s, us, [sample_blocks(problem, s, x0, us, key, sigma_i)])
            return jax.tree.map(lambda a, b: a.astype(b.dtype), new, carry), None

        keys = jax.random.split(key, s.iterations)
        init = (us, jnp.asarray(s.samples, x0.dtype), jnp.asarray(jnp.inf, x0.dtype))
        return jax.lax.scan(one, init, (keys, jnp.arange(s.iterations)))[0]

    if s.handover:

        def handed_over(us):
            nan = jnp.asarray(jnp.nan, x0.dtype)
            return us, nan, nan

        inside = in_region(problem, s, x0)
        us, ess, best = jax.lax.cond(inside, handed_over, sampled, us)
    else:
        inside = jnp.asarray(False)
        us, ess, best = sampled(us)
    return finish(problem, s, x0, us, ess, best, inside)


# The phases of ``solve`` (``_solve``), for a step that runs them as separate programs
# (``swingup.control.threaded``: the blocks of samples on several host threads).


def prepare(problem: Problem, x0: jax.Array, us: jax.Array, settings: MPPISettings):
    """``(x0, us, sigma)`` in ``settings.dtype`` as ``solve`` starts from them: ``us``
    (H, m) with non-finite entries zeroed and projected onto the box, ``sigma`` (m,).
    Checks the hand-over's arrays."""
    s = settings
    if s.handover and (s.value_matrix is None or s.lqr_gain is None):
        raise ConfigError("MPPI handover needs value_matrix and lqr_gain (see lqr_terminal)")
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
) -> Rollouts:
    """The draw (``block_noise``, standard deviation ``sigma`` (m,)) and the rollouts
    around ``us`` of ``block_count`` blocks (default: all) from ``first_block`` (an int or
    a traced integer) of one update; with ``keep_nominal`` sample 0 has no noise."""
    eps = block_noise(key, settings, problem.horizon, sigma, first_block, block_count)
    if settings.keep_nominal:
        if isinstance(first_block, int):  # a constant: no select in the program
            eps = eps.at[0, :, 0].set(0.0) if first_block == 0 else eps
        else:
            eps = eps.at[0, :, 0].set(jnp.where(first_block == 0, 0.0, eps[0, :, 0]))
    return Rollouts(eps, *block_rollouts(problem, settings, x0, us, eps, us / sigma**2))


def combine(problem: Problem, settings: MPPISettings, us: jax.Array, parts):
    """(updated ``us``, its ESS, the lowest sample cost) from all blocks of one update,
    rolled out as ``parts`` (``weigh``); a non-finite update keeps ``us``."""
    upd = weigh(problem, us, settings, settings.samples, parts)
    new_us = jnp.where(jnp.all(jnp.isfinite(upd.us)), upd.us, us)
    return new_us, upd.effective_samples, jnp.min(upd.costs)


def finish(
    problem: Problem, settings: MPPISettings, x0, us, effective_samples, best, handover
) -> MPPIResult:
    """The result of a solve that ends with the plan ``us``: its rollout (with the
    hand-over policy), cost and status."""
    xs, us = plan_rollout(problem, settings, x0, us)
    cost = plan_cost(problem, settings, xs, us)
    status = jnp.where(jnp.isfinite(cost), Status.CONVERGED, Status.DIVERGED).astype(jnp.int32)
    return MPPIResult(xs, us, cost, effective_samples, best, status, handover)
