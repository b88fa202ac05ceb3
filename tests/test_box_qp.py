"""Box-constrained QP (DDP's control step) against exhaustive active-set enumeration."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize

from swingup.solvers.box_qp import box_qp

# Every call goes through one jitted, vmapped solver with a fixed batch size, so each m
# compiles once (a compile costs ~1.5 s; the solves themselves take microseconds).
BATCH = 150
batched_box_qp = jax.jit(jax.vmap(box_qp))


def solve_one(H, g, lo, hi):
    """box_qp for a single problem, through the shared batched compile."""
    tiled = (
        jnp.broadcast_to(jnp.asarray(a, float), (BATCH, *jnp.shape(a))) for a in (H, g, lo, hi)
    )
    return tuple(out[0] for out in batched_box_qp(*tiled))


def brute_force(H, g, lo, hi):
    """Exact minimiser of 1/2 k^T H k + g^T k on [lo, hi] for PD H: try every assignment of
    each input to {lower bound, upper bound, free}, solve for the free ones, keep the best
    feasible point."""
    m = g.size
    best, best_val, best_free = None, np.inf, None
    for pattern in itertools.product((0, 1, 2), repeat=m):  # 0: lo, 1: hi, 2: free
        k = np.where(np.array(pattern) == 0, lo, hi).astype(float)
        free = np.array(pattern) == 2
        if free.any():
            c = ~free
            rhs = -(g[free] + H[np.ix_(free, c)] @ k[c])
            k[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
            if np.any(k[free] < lo[free]) or np.any(k[free] > hi[free]):
                continue
        val = 0.5 * k @ H @ k + g @ k
        if val < best_val:
            best, best_val, best_free = k, val, free
    return best, best_val, best_free


def random_problems(rng, count, m, box_contains_zero=True):
    A = rng.standard_normal((count, m, m))
    H = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(m)
    g = 3.0 * rng.standard_normal((count, m))
    if box_contains_zero:  # the DDP case: lo = -u_max - u <= 0 <= hi = u_max - u
        lo = -rng.uniform(0.05, 2.0, (count, m))
        hi = rng.uniform(0.05, 2.0, (count, m))
    else:
        centre = rng.uniform(-2.0, 2.0, (count, m))
        width = rng.uniform(0.05, 1.0, (count, m))
        lo, hi = centre - width, centre + width
    return H, g, lo, hi


@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("box_contains_zero", [True, False], ids=["zero-in-box", "any-box"])
def test_matches_brute_force(m, box_contains_zero, rng):
    count = BATCH
    H, g, lo, hi = random_problems(rng, count, m, box_contains_zero)
    k, free, pd = (np.asarray(a) for a in batched_box_qp(H, g, lo, hi))
    assert k.shape == (count, m) and free.shape == (count, m) and pd.shape == (count,)
    assert pd.all()
    n_active = 0
    for i in range(count):
        k_ref, val_ref, free_ref = brute_force(H[i], g[i], lo[i], hi[i])
        val = 0.5 * k[i] @ H[i] @ k[i] + g[i] @ k[i]
        assert np.all(k[i] >= lo[i]) and np.all(k[i] <= hi[i])
        np.testing.assert_allclose(k[i], k_ref, rtol=1e-9, atol=1e-9, err_msg=f"problem {i}")
        assert val <= val_ref + 1e-10 * max(1.0, abs(val_ref))
        np.testing.assert_array_equal(free[i], free_ref, err_msg=f"problem {i}")
        n_active += int((~free_ref).any())
    # the comparison exercised the bounds (and, for boxes around 0, interior optima too)
    assert n_active > count // 5
    if box_contains_zero:
        assert n_active < count


def test_matches_scipy_bounded_minimiser(rng):
    H, g, lo, hi = random_problems(rng, BATCH, 3)
    k, _, _ = batched_box_qp(H, g, lo, hi)
    for i in range(20):
        res = minimize(
            lambda z, i=i: 0.5 * z @ H[i] @ z + g[i] @ z,
            x0=np.zeros(3),
            jac=lambda z, i=i: H[i] @ z + g[i],
            bounds=list(zip(lo[i], hi[i], strict=True)),
            method="L-BFGS-B",
            options=dict(ftol=1e-15, gtol=1e-12, maxiter=1000),
        )
        np.testing.assert_allclose(np.asarray(k[i]), res.x, atol=1e-6)


@pytest.mark.parametrize("m", [1, 2, 3])
def test_unconstrained_solution_when_bounds_are_infinite(m, rng):
    H, g, _, _ = random_problems(rng, BATCH, m)
    inf = np.full((BATCH, m), np.inf)
    k, free, pd = batched_box_qp(H, g, -inf, inf)
    np.testing.assert_allclose(k, -np.linalg.solve(H, g[..., None])[..., 0], rtol=1e-10, atol=1e-12)
    assert np.asarray(free).all() and np.asarray(pd).all()


def test_one_input_closed_form():
    H = jnp.array([[2.0]])
    for g, expected, is_free in [(-1.0, 0.5, True), (-10.0, 1.0, False), (10.0, -2.0, False)]:
        k, free, pd = solve_one(H, jnp.array([g]), jnp.array([-2.0]), jnp.array([1.0]))
        assert float(k[0]) == pytest.approx(expected)
        assert bool(free[0]) is is_free and bool(pd)


def test_input_on_a_bound_with_zero_gradient_counts_as_free():
    """Clamped means: at a bound *and* the gradient pushes further out.  Here the
    unconstrained optimum (1, -0.5) lies exactly on hi[0] = 1, so its gradient is zero."""
    k, free, _ = solve_one(jnp.eye(2), jnp.array([-1.0, 0.5]), -jnp.ones(2), jnp.ones(2))
    np.testing.assert_allclose(k, [1.0, -0.5], atol=1e-14)
    assert bool(free[0]) and bool(free[1])
    # push the optimum beyond the bound: now the first input is clamped
    k, free, _ = solve_one(jnp.eye(2), jnp.array([-3.0, 0.5]), -jnp.ones(2), jnp.ones(2))
    np.testing.assert_allclose(k, [1.0, -0.5], atol=1e-14)
    assert not bool(free[0]) and bool(free[1])


@pytest.mark.parametrize("m", [1, 2, 3])
def test_indefinite_hessian_is_reported(m):
    H = -jnp.eye(m) if m == 1 else jnp.diag(jnp.array([1.0, -1.0, 2.0][:m]))
    _, _, pd = solve_one(H, jnp.ones(m), -jnp.ones(m), jnp.ones(m))
    assert not bool(pd)
