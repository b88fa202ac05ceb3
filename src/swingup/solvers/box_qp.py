"""Box-constrained quadratic program for DDP's control step (Tassa, Mansard & Todorov 2014).

    minimise 1/2 k^T H k + g^T k   subject to  lo <= k <= hi,   H (m, m) symmetric.

Projected Newton: at each iterate the *clamped* set holds the inputs at a bound whose
gradient pushes further out; a Newton step on the free inputs is followed by a projected
Armijo backtracking.  For one input the answer is exact in closed form.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_NEWTON_STEPS = 20
_ARMIJO_STEPS = 12


def _clamped(k, grad, lo, hi):
    return ((k <= lo) & (grad > 0)) | ((k >= hi) & (grad < 0))


def is_positive_definite(H: jax.Array) -> jax.Array:
    """True when the symmetric matrix H (m, m) is positive definite (and finite)."""
    if H.shape[0] == 1:
        return (H[0, 0] > 0) & jnp.isfinite(H[0, 0])
    return jnp.all(jnp.isfinite(jnp.linalg.cholesky(0.5 * (H + H.T))))


def box_qp(H, g, lo, hi):
    """Return ``(k, free, positive_definite)`` with ``k`` (m,) the minimiser and ``free``
    (m,) the inputs not held at a bound.  ``positive_definite`` is False when H is not
    (then ``k`` is meaningless and the caller must regularise)."""
    m = g.shape[0]
    if m == 1:
        h = H[0, 0]
        k = jnp.clip(-g / h, lo, hi)
        return k, ~_clamped(k, g + h * k, lo, hi), is_positive_definite(H)
    chol = jnp.linalg.cholesky(H)
    pd = jnp.all(jnp.isfinite(chol))
    objective = lambda k: 0.5 * k @ H @ k + g @ k  # noqa: E731
    eye = jnp.eye(m)

    def newton(_, k):
        grad = g + H @ k
        free = ~_clamped(k, grad, lo, hi)
        H_free = jnp.where(free[:, None] & free[None, :], H, eye)
        step = -jnp.linalg.solve(H_free, jnp.where(free, grad, 0.0))
        alphas = 0.5 ** jnp.arange(_ARMIJO_STEPS)
        candidates = jnp.clip(k + alphas[:, None] * step, lo, hi)
        values = jax.vmap(objective)(candidates)
        armijo = values <= objective(k) + 0.1 * (candidates - k) @ grad
        best = jnp.argmax(armijo)  # the largest step that passes
        return jnp.where(armijo[best], candidates[best], k)

    k0 = jnp.clip(-jax.scipy.linalg.cho_solve((chol, True), g), lo, hi)
    k = jax.lax.fori_loop(0, _NEWTON_STEPS, newton, jnp.where(pd, k0, jnp.zeros(m)))
    return k, ~_clamped(k, g + H @ k, lo, hi), pd
