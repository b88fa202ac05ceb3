"""Model predictive path integral control (Williams et al. 2017, information-theoretic form).

Around the nominal controls ``U`` (H, m), draw K perturbations ``eps_k`` (H, m) with
per-input standard deviation sigma (optionally low-pass filtered in time, coefficient
``noise_smoothing`` = beta: eps_t = beta eps_{t-1} + sqrt(1 - beta^2) w_t, which keeps the
marginal variance sigma^2).  Every sample is projected onto the box |u| <= u_max,
``v_k = clip(U + eps_k)``, and the effective perturbation is ``eps_k = v_k - U``.
Sample cost (paper section II.B):

    S_k = sum_t [ l(x_t, v_t) + lambda U_t^T Sigma^-1 eps_t ] + l_N(x_H)

Weights with the baseline rho = min_k S_k subtracted before the exponent (numerically
safe): w_k = exp(-(S_k - rho) / lambda) / eta.  Update ``U <- U + sum_k w_k eps_k``, a
convex combination of feasible sequences, so U respects the limits too.  The effective
sample size ``1 / sum w_k^2`` (between 1 and K) tells how many samples carried the update.

Options beyond the paper (all off in the ``paper`` preset): sample 0 with zero noise (so
the nominal is always a candidate), several refinement iterations per call with sigma
multiplied by ``sigma_decay`` each time, and a temperature relative to the spread of the
sample costs (lambda_eff = lambda * (mean S - min S)), which makes lambda scale-free.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp

from swingup.problem import Problem
from swingup.status import Status


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class MPPISettings:
    """Sampling settings; shapes and flags static, everything else traced data."""

    samples: int = field(default=100, metadata=dict(static=True))
    iterations: int = field(default=1, metadata=dict(static=True))
    keep_nominal: bool = field(default=False, metadata=dict(static=True))
    relative_temperature: bool = field(default=False, metadata=dict(static=True))
    sigma: float = 80.0
    temperature: float = 0.1
    noise_smoothing: float = 0.0
    sigma_decay: float = 1.0


class MPPIResult(NamedTuple):
    """One MPPI solve: the updated nominal plan and diagnostics."""

    xs: jax.Array  # (H+1, n) rollout of the updated nominal
    us: jax.Array  # (H, m) updated nominal controls
    cost: jax.Array  # () cost of the updated nominal
    effective_samples: jax.Array  # () ESS of the last iteration, in [1, K]
    min_sample_cost: jax.Array  # () lowest sampled cost of the last iteration
    status: jax.Array  # () Status.CONVERGED when finite, Status.DIVERGED otherwise


def sample_noise(key: jax.Array, settings: MPPISettings, shape: tuple[int, int, int], sigma):
    """Gaussian perturbations (K, H, m), low-pass filtered in time by ``noise_smoothing``."""
    white = jax.random.normal(key, shape)
    beta = settings.noise_smoothing

    def filt(prev, w):
        e = beta * prev + jnp.sqrt(1.0 - beta**2) * w
        return e, e

    _, smooth = jax.lax.scan(filt, white[:, 0], jnp.swapaxes(white, 0, 1)[1:])
    eps = jnp.concatenate([white[:, :1], jnp.swapaxes(smooth, 0, 1)], axis=1)
    return eps * sigma


def _sample_costs(problem: Problem, x0, us, vs, eps, sigma, temperature):
    """S_k for controls ``vs`` (K, H, m) with effective perturbations ``eps``."""

    def one(v, e):
        xs = problem.rollout(x0, v)
        control_term = temperature * jnp.sum(us * e / sigma**2)
        return problem.total_cost(xs, v) + control_term

    return jax.vmap(one)(vs, eps)


def solve(
    problem: Problem, x0: jax.Array, us: jax.Array, key: jax.Array, settings: MPPISettings
) -> MPPIResult:
    """Refine the nominal ``us`` (H, m) by ``settings.iterations`` MPPI updates."""
    s = settings
    H, m = problem.horizon, problem.control_dim
    sigma = jnp.broadcast_to(jnp.asarray(s.sigma, dtype=float), (m,))
    us = problem.clip(jnp.asarray(us, dtype=float).reshape(H, m))

    def update(carry, inputs):
        us, _, _ = carry
        key, i = inputs
        sigma_i = sigma * s.sigma_decay**i
        eps = sample_noise(key, s, (s.samples, H, m), sigma_i)
        if s.keep_nominal:
            eps = eps.at[0].set(0.0)
        vs = problem.clip(us[None] + eps)
        eps = vs - us[None]
        costs = _sample_costs(problem, x0, us, vs, eps, sigma_i, s.temperature)
        costs = jnp.where(jnp.isfinite(costs), costs, jnp.inf)
        baseline = jnp.min(costs)
        if s.relative_temperature:
            finite_mean = jnp.mean(jnp.where(jnp.isfinite(costs), costs, baseline))
            lam = s.temperature * jnp.maximum(finite_mean - baseline, 1e-12)
        else:
            lam = s.temperature
        w = jnp.exp(-(costs - baseline) / lam)
        w = w / jnp.sum(w)
        new_us = us + jnp.einsum("k,khm->hm", w, eps)
        ok = jnp.all(jnp.isfinite(new_us))
        new_us = jnp.where(ok, new_us, us)
        return (new_us, 1.0 / jnp.sum(w**2), baseline), None

    keys = jax.random.split(key, s.iterations)
    init = (us, jnp.asarray(float(s.samples)), jnp.asarray(jnp.inf))
    (us, ess, best), _ = jax.lax.scan(update, init, (keys, jnp.arange(s.iterations)))
    xs = problem.rollout(x0, us)
    cost = problem.total_cost(xs, us)
    status = jnp.where(jnp.isfinite(cost), Status.CONVERGED, Status.DIVERGED).astype(jnp.int32)
    return MPPIResult(xs, us, cost, ess, best, status)
