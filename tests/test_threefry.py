"""The written-out Threefry hash and the Gaussian draws built on it."""

import jax
import jax.extend as jex
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from swingup.solvers import threefry
from swingup.solvers.erf_inv import erf_inv


def test_hash_equals_jax_threefry_word_for_word():
    rng = np.random.default_rng(0)
    edges = np.array([0, 1, 2**31, 2**32 - 1], dtype=np.uint32)
    for key in [
        *rng.integers(0, 2**32, (3, 2), dtype=np.uint32),
        np.array([2**32 - 1, 0], np.uint32),
    ]:
        x = np.concatenate([edges, rng.integers(0, 2**32, 1000, dtype=np.uint32)])
        y = rng.permutation(x)
        ours = jax.jit(threefry.threefry2x32)(jnp.asarray(key), x, y)
        theirs = jex.random.threefry_2x32(jnp.asarray(key), jnp.concatenate([x, y]))
        np.testing.assert_array_equal(jnp.concatenate(ours), theirs)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_draws_are_standard_normal(dtype):
    words = threefry.key_words(jax.random.key(11))
    z = np.asarray(
        jax.jit(threefry.standard_normal, static_argnums=(1, 2))(words, (401, 250), dtype)
    )
    assert z.shape == (401, 250) and z.dtype == dtype and np.all(np.isfinite(z))
    assert stats.kstest(z.ravel(), "norm").pvalue > 1e-3
    assert abs(z.mean()) < 5 / np.sqrt(z.size) and abs(z.std() - 1) < 5 / np.sqrt(2 * z.size)
    # neighbours in the output (both words of a hash, consecutive counters) are uncorrelated
    flat = z.ravel()
    for lag in (1, z.size // 2):
        assert abs(np.corrcoef(flat[:-lag], flat[lag:])[0, 1]) < 5 / np.sqrt(z.size - lag)


def test_keys_give_reproducible_independent_draws():
    words = threefry.key_words(jax.random.key(3))
    draw = jax.jit(threefry.standard_normal, static_argnums=(1, 2))
    a = np.asarray(draw(words, (50_000,), jnp.float32))
    np.testing.assert_array_equal(a, draw(words, (50_000,), jnp.float32))
    for other in (jax.random.key(4), jax.random.split(jax.random.key(3))[0]):
        b = np.asarray(draw(threefry.key_words(other), (50_000,), jnp.float32))
        assert np.mean(a == b) < 1e-3
        assert abs(np.corrcoef(a, b)[0, 1]) < 0.02
    # the hash key is drawn from the JAX key, not the words jax.random hashes with
    assert np.all(np.asarray(words) != np.asarray(jax.random.key_data(jax.random.key(3))))
    # any key implementation gives hash words
    rbg = threefry.key_words(jax.random.key(3, impl="rbg"))
    assert rbg.shape == (2,) and rbg.dtype == jnp.uint32


def test_rejects_what_it_cannot_draw():
    words = jnp.zeros(2, jnp.uint32)
    with pytest.raises(TypeError, match="float32 or float64"):
        threefry.standard_normal(words, (3,), jnp.float16)
    with pytest.raises(ValueError, match="at most 2\\*\\*32"):  # the counter would wrap
        jax.eval_shape(lambda w: threefry.standard_normal(w, (2**16, 2**16 + 1)), words)
    with jax.enable_x64(False), pytest.raises(TypeError, match="jax_enable_x64"):
        threefry.standard_normal(words, (3,), jnp.float64)


@pytest.mark.parametrize("dtype, rtol", [(np.float32, 4e-7), (np.float64, 2e-15)])
def test_erf_inv_matches_scipy_to_rounding(dtype, rtol):
    from scipy.special import erfinv

    rng = np.random.default_rng(0)
    word = np.uint32 if dtype == np.float32 else np.uint64
    tiny, one = (np.array(t, dtype).view(word) for t in (1e-30, 1.0))
    x = rng.integers(tiny, one, 200_000, dtype=word).view(dtype)  # every magnitude
    below_one = np.nextafter(dtype(1), dtype(0)) - np.finfo(dtype).epsneg * np.arange(500)
    x = np.concatenate([x, -x, below_one, rng.uniform(-1, 1, 100_000), [0.0]]).astype(dtype)
    ours = np.asarray(jax.jit(erf_inv)(x), np.float64)
    np.testing.assert_allclose(ours, erfinv(x.astype(np.float64)), rtol=rtol, atol=0)
    # every polynomial is used: w >= 5 (float32), >= 6.25 and >= 16 (float64)
    w = -np.log1p(-(x.astype(np.float64) ** 2))
    assert np.any(w < 5) and np.any(w > (5 if dtype == np.float32 else 16))
    assert np.any((w > 6.25) & (w < 16))
    edges = np.asarray(jax.jit(erf_inv)(jnp.array([1, -1, 1.5, -2, np.nan], dtype)))
    np.testing.assert_array_equal(edges[:2], [np.inf, -np.inf])
    assert np.all(np.isnan(edges[2:]))
    with pytest.raises(TypeError, match="float32 or float64"):
        erf_inv(jnp.zeros(3, jnp.float16))
    # the derivative is erfinv's, sqrt(pi)/2 exp(erfinv(x)^2), under vmap too
    points = np.array([-0.999, -0.5, 0.0, 0.3, 0.9999], dtype)
    slopes = jax.vmap(jax.grad(erf_inv))(jnp.asarray(points))
    exact = np.sqrt(np.pi) / 2 * np.exp(erfinv(points.astype(np.float64)) ** 2)
    np.testing.assert_allclose(slopes, exact, rtol=20 * rtol)
