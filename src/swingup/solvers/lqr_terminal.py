"""Infinite-horizon LQR at a target equilibrium, by JAX autodiff and a Riccati iteration.

For a discrete problem ``x+ = F(x, u)`` with running cost ``l(x, u)`` and an equilibrium
``(x*, u*)`` (``F(x*, u*) = x*``), the local linear-quadratic model is

    dx+ = A dx + B du,      A = dF/dx (x*, u*),  B = dF/du (x*, u*)   (``jax.jacfwd``)
    l   ~ dx^T Q dx + du^T R du,   Q = 1/2 d2l/dx2,  R = 1/2 d2l/du2    (``jax.hessian``)

(no factor 1/2 in the cost, the convention of ``swingup.costs`` and ``swingup.solvers.lqr``).
The discrete algebraic Riccati equation

    P = Q + A^T P A - A^T P B (R + B^T P B)^{-1} B^T P A

is solved by the value iteration ``P <- Q + A^T P (A - B K(P))`` from ``P = Q`` until the
relative change is below ``tol``; ``K = (R + B^T P B)^{-1} B^T P A``.  ``V(x) = dx^T P dx``
is the optimal infinite-horizon cost of the linearised problem and ``u = u* - K dx`` its
optimal policy.  Nothing here knows the system: derivatives come from autodiff of the
problem's own ``dynamics.step`` and ``cost.stage``.

Example
-------
>>> lqr = lqr_at_target(problem)  # doctest: +SKIP
>>> u = u_ref - lqr.K @ error_of(problem.cost, x)  # doctest: +SKIP
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from swingup.costs import error_of, target_of
from swingup.errors import ConfigError


class TargetLQR(NamedTuple):
    """Infinite-horizon LQR of the linearisation at the target."""

    K: jax.Array  # (m, n) gain, u = u* - K dx
    P: jax.Array  # (n, n) value matrix, V = dx^T P dx
    A: jax.Array  # (n, n)
    B: jax.Array  # (n, m)
    Q: jax.Array  # (n, n)
    R: jax.Array  # (m, m)
    residual: jax.Array  # () relative Riccati residual at the returned P


def linearize(problem, x_ref: jax.Array, u_ref: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``A = dF/dx``, ``B = dF/du`` of ``problem.dynamics.step`` at ``(x_ref, u_ref)``."""
    return jax.jacfwd(problem.dynamics.step, argnums=(0, 1))(x_ref, u_ref)


def quadratize(problem, x_ref: jax.Array, u_ref: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``Q = 1/2 d2l/dx2``, ``R = 1/2 d2l/du2`` of ``problem.cost.stage`` at the reference."""
    (lxx, _), (_, luu) = jax.hessian(problem.cost.stage, argnums=(0, 1))(x_ref, u_ref)
    return 0.25 * (lxx + lxx.T), 0.25 * (luu + luu.T)


def dare(A, B, Q, R, tol: float = 1e-12, max_iterations: int = 100_000):
    """Solve the discrete algebraic Riccati equation by value iteration.

    Returns ``(K, P, residual)`` with ``residual = |P_new - P| / |P|`` (Frobenius) of the last
    iteration; a (stabilisable, detectable) problem converges geometrically at the rate of
    the closed-loop spectral radius squared.
    """
    A, B, Q, R = (jnp.asarray(a, dtype=float) for a in (A, B, Q, R))

    def gain(P):
        return jnp.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)

    def update(P):
        P_new = Q + A.T @ P @ (A - B @ gain(P))
        return 0.5 * (P_new + P_new.T)

    def cond(carry):
        i, _, change = carry
        return (i < max_iterations) & (change > tol)

    def body(carry):
        i, P, _ = carry
        P_new = update(P)
        change = jnp.linalg.norm(P_new - P) / jnp.maximum(jnp.linalg.norm(P_new), 1e-300)
        return i + 1, P_new, change

    _, P, change = jax.lax.while_loop(cond, body, (0, Q, jnp.asarray(jnp.inf)))
    return gain(P), P, change


@jax.jit
def lqr_at_target(problem, u_ref: jax.Array | None = None, Q=None, R=None) -> TargetLQR:
    """Infinite-horizon LQR of ``problem`` linearised at its cost's target.

    ``u_ref`` (m,) is the equilibrium input (default zero).  ``Q`` (n,)/(n, n) and ``R``
    (m,)/(m, m), if given, replace the cost's Hessians (e.g. a gentler gain for a force
    limit).  The target must be an equilibrium of the discrete dynamics at ``u_ref``.
    Jitted (the problem's data are traced).
    """
    x_ref = target_of(problem.cost, problem.state_dim)
    m = problem.control_dim
    u_ref = jnp.zeros(m) if u_ref is None else jnp.asarray(u_ref, dtype=float)
    A, B = linearize(problem, x_ref, u_ref)
    Qh, Rh = quadratize(problem, x_ref, u_ref)
    Q = Qh if Q is None else _as_matrix(Q)
    R = Rh if R is None else _as_matrix(R)
    K, P, residual = dare(A, B, Q, R)
    return TargetLQR(K, P, A, B, Q, R, residual)


def region_level(
    problem,
    lqr: TargetLQR,
    key: jax.Array,
    samples: int = 256,
    steps: int = 200,
    bisections: int = 30,
    level_range: tuple[float, float] = (1e-6, 1e12),
    error_limit: jax.Array | None = None,
) -> jax.Array:
    """Estimate the largest level c such that the clipped LQR ``u = clip(-K dx)`` brings
    the *model* back to the target from every sampled state on the ellipsoid
    ``dx^T P dx = c`` (``samples`` directions, ``steps`` steps, success when
    ``V < 0.01 c`` at the end).  Geometric bisection over ``level_range``.  A sampled
    estimate of the region of attraction, not a certificate: use a safety factor.
    ``error_limit`` (n,), if given, clips the error seen by the feedback and the final
    test (as ``swingup.control.handover`` does); the starting states still lie on the ellipsoid
    of the unclipped error, so states beyond the limits are not sampled."""
    n = problem.state_dim
    L = jnp.linalg.cholesky(lqr.P)
    z = jax.random.normal(key, (samples, n))
    z = z / jnp.linalg.norm(z, axis=1, keepdims=True)
    directions = jax.scipy.linalg.solve_triangular(L.T, z.T, lower=False).T  # dx^T P dx = 1
    x_ref = target_of(problem.cost, n)

    def err(x):
        return error_of(problem.cost, x, error_limit)

    def converges(c):
        def run(d):
            def tick(x, _):
                u = problem.clip(-lqr.K @ err(x))
                return problem.dynamics.step(x, u), None

            x, _ = jax.lax.scan(tick, x_ref + jnp.sqrt(c) * d, None, length=steps)
            dx = err(x)
            v = dx @ lqr.P @ dx
            return jnp.isfinite(v) & (v < 0.01 * c)

        return jnp.all(jax.vmap(run)(directions))

    def bisect(_, bounds):
        lo, hi = bounds
        mid = jnp.sqrt(lo * hi)
        ok = converges(mid)
        return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)

    lo, hi = jnp.log(jnp.asarray(level_range, dtype=float))
    lo, hi = jax.lax.fori_loop(0, bisections, bisect, (jnp.exp(lo), jnp.exp(hi)))
    return lo


def configured_lqr(problem, lqr_Q=None, lqr_R: float = 0.0) -> TargetLQR:
    """``lqr_at_target`` with config-style weights: ``lqr_Q`` the diagonal (n,) (None or all
    zero: the cost's Hessian), ``lqr_R`` one weight for every input (0: the cost's Hessian).
    Raises a ConfigError when the Riccati iteration does not converge."""
    Q = None if lqr_Q is None or not any(lqr_Q) else jnp.asarray(lqr_Q, dtype=float)
    R = None if not lqr_R else jnp.full((problem.control_dim,), float(lqr_R))
    if Q is not None and Q.shape != (problem.state_dim,):
        raise ConfigError(f"mppi.lqr_Q needs {problem.state_dim} numbers, got {Q.shape[0]}")
    if (Q is not None and bool(jnp.any(Q < 0))) or (R is not None and float(lqr_R) < 0):
        raise ConfigError("mppi.lqr_Q and mppi.lqr_R must be non-negative")
    lqr = lqr_at_target(problem, Q=Q, R=R)
    if not float(lqr.residual) < 1e-8:
        raise ConfigError(
            "the LQR at the cost's target did not converge (is the target an equilibrium of "
            "the model, its linearisation stabilisable, R > 0?); check mppi.lqr_Q, mppi.lqr_R"
        )
    return lqr


def _as_matrix(a) -> jax.Array:
    a = jnp.asarray(a, dtype=float)
    return jnp.diag(a) if a.ndim == 1 else jnp.atleast_2d(a)
