"""``swingup.systems.trig``: the polynomial's accuracy against NumPy and special values;
``sincos`` picks it under ``vmap`` only, and differentiates as sin and cos."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from swingup.systems.trig import polynomial_sincos, sincos


@pytest.mark.parametrize(
    "dtype, limit, tol",
    [
        (np.float64, np.pi, 2.3e-16),
        (np.float64, 1e3, 2.3e-16),
        (np.float64, 1e6, 2.3e-16),
        (np.float32, np.pi, 1.2e-7),
        (np.float32, 8e3, 1.2e-7),
    ],
)
def test_matches_numpy(dtype, limit, tol):
    x = np.random.default_rng(0).uniform(-limit, limit, 100_000).astype(dtype)
    exact = x.astype(np.float64)
    s, c = polynomial_sincos(jnp.asarray(x))
    assert s.dtype == c.dtype == dtype
    assert np.max(np.abs(np.asarray(s, np.float64) - np.sin(exact))) <= tol
    assert np.max(np.abs(np.asarray(c, np.float64) - np.cos(exact))) <= tol


def test_quadrant_boundaries_and_special_values():
    k = np.arange(-8, 9)
    x = np.concatenate([k * np.pi / 4, k * np.pi / 2 + 1e-9, [0.0, 1e-300]])
    s, c = polynomial_sincos(jnp.asarray(x))
    np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=3e-16)
    np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=3e-16)
    s, c = polynomial_sincos(jnp.array([np.inf, -np.inf, np.nan]))
    assert np.all(np.isnan(s)) and np.all(np.isnan(c))


def test_bounded_far_outside_the_accurate_range():
    x = jnp.asarray(np.logspace(7, 300, 200) * np.tile([1.0, -1.0], 100))
    for dtype in (jnp.float64, jnp.float32):
        s, c = polynomial_sincos(x.astype(dtype))
        finite = np.isfinite(np.asarray(x.astype(dtype)))
        assert np.all(np.abs(np.asarray(s)[finite]) <= 1.0)
        assert np.all(np.abs(np.asarray(c)[finite]) <= 1.0)


def test_derivatives_are_those_of_sin_and_cos():
    x = jnp.linspace(-7.0, 7.0, 41)
    d_sin = jax.vmap(jax.grad(lambda t: sincos(t)[0]))(x)
    d_cos = jax.vmap(jax.grad(lambda t: sincos(t)[1]))(x)
    dd_sin = jax.vmap(jax.hessian(lambda t: sincos(t)[0]))(x)
    np.testing.assert_allclose(d_sin, np.cos(x), rtol=0, atol=1e-15)
    np.testing.assert_allclose(d_cos, -np.sin(x), rtol=0, atol=1e-15)
    np.testing.assert_allclose(dd_sin, -np.sin(x), rtol=0, atol=1e-15)
    # reverse and forward mode agree with finite differences of the primal itself
    h = 1e-6
    fd = (sincos(x + h)[0] - sincos(x - h)[0]) / (2 * h)
    np.testing.assert_allclose(d_sin, fd, rtol=0, atol=1e-9)


def test_polynomial_under_vmap_library_otherwise():
    x = jnp.asarray(np.random.default_rng(1).uniform(-20.0, 20.0, 257))
    batched = jax.jit(jax.vmap(sincos))(x)
    poly = jax.jit(polynomial_sincos)(x)
    single = jax.jit(lambda x: [sincos(v) for v in x[:5]])(x)
    for b, p in zip(batched, poly, strict=True):
        np.testing.assert_array_equal(b, p)
    for i, (s, c) in enumerate(single):
        assert float(s) == float(jnp.sin(x[i])) and float(c) == float(jnp.cos(x[i]))
