"""Finite-horizon discrete-time LQR by the backward Riccati recursion (a reference solver).

Problem, for dynamics and weights that may vary with the knot k (or be constant):

    minimise  J = sum_{k<H} (x_k^T Q_k x_k + u_k^T R_k u_k) + x_H^T Q_N x_H
    s.t.      x_{k+1} = A_k x_k + B_k u_k,

with Q_k, Q_N symmetric positive semi-definite and R_k symmetric positive definite.  The
cost has no factor 1/2, matching ``swingup.costs.TrackingCost`` (``e^T diag(Q) e + R u^2``).

Dynamic programming gives a quadratic cost-to-go ``V_k(x) = x^T P_k x`` with P_H = Q_N and,
for k = H-1 down to 0,

    K_k = (R_k + B_k^T P_{k+1} B_k)^{-1} B_k^T P_{k+1} A_k,
    P_k = Q_k + A_k^T P_{k+1} (A_k - B_k K_k).

The optimal policy is ``u_k = -K_k x_k`` (note the sign: DDP's gains in
``swingup.solvers.ddp`` are ``u = u_bar + K_ddp (x - x_bar)``, so ``K_ddp = -K_lqr``), and the
optimal cost from ``x0`` is ``J* = x0^T P_0 x0``.

Example
-------
>>> import jax.numpy as jnp
>>> A = jnp.array([[1.0, 0.1], [0.0, 1.0]]); B = jnp.array([[0.005], [0.1]])
>>> K, P = lqr_gains(A, B, jnp.eye(2), jnp.eye(1), jnp.eye(2), horizon=20)
>>> K.shape, P.shape
((20, 1, 2), (21, 2, 2))
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from swingup.errors import ConfigError


def _per_knot(name: str, a: jax.Array, horizon: int) -> jax.Array:
    """A constant matrix becomes ``horizon`` copies; a (horizon, r, c) stack is kept."""
    a = jnp.asarray(a, dtype=float)
    if a.ndim == 2:
        return jnp.broadcast_to(a, (horizon, *a.shape))
    if a.ndim == 3 and a.shape[0] == horizon:
        return a
    raise ConfigError(
        f"{name} must be one matrix (r, c) or one per knot ({horizon}, r, c), got {a.shape}"
    )


@partial(jax.jit, static_argnames="horizon")
def lqr_gains(
    A: jax.Array,
    B: jax.Array,
    Q: jax.Array,
    R: jax.Array,
    QN: jax.Array,
    horizon: int,
) -> tuple[jax.Array, jax.Array]:
    """Backward Riccati recursion for the finite-horizon LQR problem above.

    Shapes: ``A`` (n, n) or (H, n, n), ``B`` (n, m) or (H, n, m), ``Q`` (n, n) or
    (H, n, n), ``R`` (m, m) or (H, m, m), ``QN`` (n, n).  Returns ``K`` (H, m, n), the gains
    of the optimal policy ``u_k = -K_k x_k``, and ``P`` (H+1, n, n), the cost-to-go matrices
    with ``P[H] = QN``.  Uses linear solves, never an explicit inverse.  Jitted, with
    ``horizon`` static.
    """
    A = _per_knot("A", A, horizon)
    B = _per_knot("B", B, horizon)
    Q = _per_knot("Q", Q, horizon)
    R = _per_knot("R", R, horizon)
    QN = jnp.asarray(QN, dtype=float)

    def knot(P_next, mats):
        A_k, B_k, Q_k, R_k = mats
        S = R_k + B_k.T @ P_next @ B_k
        K = jnp.linalg.solve(S, B_k.T @ P_next @ A_k)
        P = Q_k + A_k.T @ P_next @ (A_k - B_k @ K)
        P = 0.5 * (P + P.T)
        return P, (K, P)

    _, (K, P) = jax.lax.scan(knot, QN, (A, B, Q, R), reverse=True)
    return K, jnp.concatenate([P, QN[None]])


@jax.jit
def riccati_cost(P: jax.Array, x0: jax.Array) -> jax.Array:
    """Optimal cost ``J* = x0^T P_0 x0`` from the ``P`` (H+1, n, n) of ``lqr_gains``."""
    return x0 @ P[0] @ x0


@jax.jit
def lqr_rollout(A: jax.Array, B: jax.Array, K: jax.Array, x0: jax.Array):
    """States ``xs`` (H+1, n) and controls ``us`` (H, m) of the policy ``u_k = -K_k x_k``."""
    horizon = K.shape[0]
    A = _per_knot("A", A, horizon)
    B = _per_knot("B", B, horizon)

    def step(x, mats):
        A_k, B_k, K_k = mats
        u = -K_k @ x
        return A_k @ x + B_k @ u, (x, u)

    x_last, (xs, us) = jax.lax.scan(step, jnp.asarray(x0, dtype=float), (A, B, K))
    return jnp.concatenate([xs, x_last[None]]), us
