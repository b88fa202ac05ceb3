"""DDP's model derivatives: lanes of direction pairs and the chain rule through substeps
give jacfwd's numbers, and F_zz agrees with central differences of F_z."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from swingup import CartDoublePendulum, Discretization
from swingup.solvers.derivatives import jacobian_and_hessian, step_derivatives
from swingup.systems import storing
from swingup.systems.linear import LinearSystem
from swingup.systems.storing import batched_derivatives

X = jnp.array([0.1, -0.4, 2.5, 1.3, -2.8, 0.7])
U = jnp.array([3.0])


def _reference(f, z):
    return jax.jacfwd(f)(z), jax.jacfwd(jax.jacfwd(f))(z)


@pytest.mark.parametrize("shape", [(), (3,), (2, 2)], ids=["scalar", "vector", "matrix"])
def test_pairs_give_jacfwd_of_jacfwd(shape):
    """Every output shape, a function whose Hessian has all entries, off-diagonal too."""
    weights = jnp.asarray(np.random.default_rng(0).normal(size=(*shape, 4)))

    def f(z):
        return jnp.sin(weights @ z) * jnp.prod(z) + jnp.exp(0.3 * z[0] * z[3])

    z = jnp.array([0.3, -1.1, 0.8, 0.5])
    value, f_z, f_zz = jax.jit(lambda z: jacobian_and_hessian(f, z))(z)
    ref_z, ref_zz = _reference(f, z)
    assert f_z.shape == (*shape, 4) and f_zz.shape == (*shape, 4, 4)
    np.testing.assert_allclose(value, f(z), rtol=1e-15)
    np.testing.assert_allclose(f_z, ref_z, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(f_zz, ref_zz, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    "integrator, substeps", [("rk4", 1), ("rk4", 3), ("semi_implicit_euler", 2), ("euler", 4)]
)
def test_chain_rule_through_substeps_gives_jacfwd_of_the_step(integrator, substeps):
    dynamics = Discretization(CartDoublePendulum(), 0.05, integrator, substeps)
    xs, us = jnp.stack([X, -0.5 * X, X[::-1]]), jnp.stack([U, -U, 2 * U])  # three knots
    f_z, f_zz = jax.jit(lambda x, u: step_derivatives(dynamics, x, u))(xs, us)
    for k in range(3):
        z = jnp.concatenate([xs[k], us[k]])
        ref_z, ref_zz = _reference(lambda z: dynamics.step(z[:6], z[6:]), z)
        np.testing.assert_allclose(f_z[k], ref_z, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f_zz[k], ref_zz, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(f_zz, jnp.swapaxes(f_zz, 2, 3), rtol=1e-13, atol=1e-13)


def test_tensor_matches_central_differences_of_the_jacobian():
    """An independent check of the second derivatives (not autodiff against autodiff)."""
    dynamics = Discretization(CartDoublePendulum(), 0.05, "rk4", 2)
    jac = jax.jit(jax.jacfwd(lambda z: dynamics.step(z[:6], z[6:])))
    z, eps = np.concatenate([X, U]), 1e-5
    differenced = np.stack(
        [(jac(z + eps * e) - jac(z - eps * e)) / (2 * eps) for e in np.eye(7)], axis=-1
    )
    f_zz = step_derivatives(dynamics, X[None], U[None])[1][0]
    np.testing.assert_allclose(f_zz, differenced, rtol=1e-6, atol=1e-6)


def test_other_dynamics_are_differentiated_as_a_whole():
    rng = np.random.default_rng(1)
    linear = LinearSystem(
        jnp.asarray(rng.normal(size=(3, 3))), jnp.asarray(rng.normal(size=(3, 2)))
    )
    f_z, f_zz = (a[0] for a in step_derivatives(linear, jnp.ones((1, 3)), jnp.ones((1, 2))))
    np.testing.assert_allclose(f_z, jnp.concatenate([linear.A, linear.B], axis=1), atol=1e-15)
    np.testing.assert_array_equal(f_zz, np.zeros((3, 5, 5)))


def test_storing_under_batched_derivatives_changes_no_number():
    """Inside ``batched_derivatives`` the model stores its shared values and their
    tangents (``swingup.systems.storing``): forward and reverse mode give the numbers they
    give outside it, and the context is left on the way out."""
    dynamics = Discretization(CartDoublePendulum(), 0.05, "rk4", 2)
    zs = jnp.asarray(np.random.default_rng(2).normal(size=(5, 7)))

    def derivatives():
        def step(z):  # a new function each time: no trace is reused from a cache
            return dynamics.step(z[:6], z[6:])

        return (
            jax.vmap(jax.jacfwd(step))(zs),
            jax.vmap(jax.grad(lambda z: jnp.sum(step(z) ** 2)))(zs),
            step_derivatives(dynamics, zs[:, :6], zs[:, 6:]),
        )

    def barriers():
        return str(jax.make_jaxpr(lambda: derivatives())()).count("optimization_barrier")

    with batched_derivatives():
        inside, barriers_inside = derivatives(), barriers()
    assert not storing._IN_BATCHED_DERIVATIVES.get()
    outside = derivatives()
    assert barriers_inside > barriers()  # the tangents are stored inside only
    for a, b in zip(jax.tree.leaves(inside), jax.tree.leaves(outside), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
