"""MPPI's perturbations, counter-based, in the block layout the rollouts use.

The K samples (K, H, m) are kept in B blocks of C = min(K, ``rollout_chunk``) samples,
time-major inside a block: (B, H, C, m), sample k = b C + c (``block_shape``,
``to_blocks``, ``to_samples``), the last block padded.  The standard normal number of
sample k at time t, input j is ``threefry.normal_at`` of the counter (t K + k) m + j for
the key, whatever the block size (``_counters``), so that any range of blocks can be
drawn on its own (``block_noise``'s ``first_block``: the threads of
``swingup.control.threaded``) and the block size changes the speed only.  Optionally
the noise is low-pass filtered in time, ``e_t = beta e_(t-1) + sqrt(1 - beta^2) w_t``
(``noise_smoothing`` beta; the same marginal variance).

``settings`` below are ``swingup.solvers.mppi.MPPISettings`` (``samples``,
``rollout_chunk``, ``noise_smoothing``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from swingup.solvers import threefry

#: Samples per block on a CPU: with the whole batch at once the rollout's states (K, n)
#: outgrow the L1 cache at K ~ 1000; blocks of 128-512 were equally fast (``mppi.block_rollouts``).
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


def block_shape(settings) -> tuple[int, int]:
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
    H = 50 float32 0.30 against 0.12 ms."""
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
    settings,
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
    there against 1.8 ns in one flat loop.)"""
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


def sample_noise(key: jax.Array, settings, shape: tuple[int, int, int], sigma):
    """Gaussian perturbations (K, H, m) for ``shape`` = (K, H, m) of standard deviation
    ``sigma`` (anything that broadcasts to the shape): ``block_noise``'s numbers for
    ``key`` in sample layout.  (``mppi.solve`` draws its i-th refinement with the i-th key of
    ``jax.random.split(key, iterations)``, sigma times ``sigma_decay**i``, and with
    ``keep_nominal`` zeroes sample 0.)"""
    K, H, m = shape
    sigma = jnp.asarray(sigma)
    unit = jnp.ones((m,), jnp.result_type(sigma))
    blocks = block_noise(key, replace(settings, samples=K), H, unit)
    return to_samples(blocks, K) * sigma
