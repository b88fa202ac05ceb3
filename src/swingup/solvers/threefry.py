"""Gaussian draws from the Threefry-2x32 hash, written out round by round.

``jax.random`` hashes counters with Threefry-2x32 (Salmon et al., "Parallel random
numbers: as easy as 1, 2, 3", SC 2011): 20 rounds of add, rotate and xor on two 32-bit
words, with the key injected every 4 rounds.  On the CPU, JAX lowers the hash as a loop
of 5 steps (to keep compile times down): every step reads and writes the whole draw, and
the rotations are loop data.  Written out, XLA fuses hash, uniform and erfinv into one
vectorised loop without temporaries.  On the development CPU a draw of 204 800 float32
numbers took ~2.9 ns per number against 8-9 ns with ``jax.random.normal`` (both with
``lax.erf_inv``).  ``threefry2x32`` gives the same words as
``jax.extend.random.threefry_2x32`` (a test checks it); only the lowering differs.

``standard_normal`` keys the hash with two words (``key_words``, drawn from any JAX key)
and hashes the counters (index, 0); ``normal_at`` takes the counters themselves.  The map
from uniform to normal is ``jax.random.normal``'s, sqrt(2) erfinv(u) with u uniform on
(-1, 1), with erfinv from ``swingup.solvers.erf_inv`` (``lax.erf_inv``'s polynomials
without XLA:CPU's slow ``log1p``: 204 800 float32 numbers in 0.29 instead of 0.44 ms
over both cores, 1.4 instead of 2.1 ns per number).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from swingup.solvers.erf_inv import erf_inv

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = 0x1BD11BDA  # Threefry's key-schedule constant


def _rotate_left(v: jax.Array, r: int) -> jax.Array:
    return (v << np.uint32(r)) | (v >> np.uint32(32 - r))


def threefry2x32(key: jax.Array, x0: jax.Array, x1: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Threefry-2x32 (20 rounds) of the counter words ``x0``, ``x1`` (uint32, broadcast
    together) under ``key`` (2,) uint32: the two output words."""
    k0, k1 = key[0], key[1]
    schedule = (k0, k1, k0 ^ k1 ^ np.uint32(_PARITY))
    x0, x1 = x0 + schedule[0], x1 + schedule[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x0 = x0 + x1
            x1 = _rotate_left(x1, r) ^ x0
        x0 = x0 + schedule[(i + 1) % 3]
        x1 = x1 + schedule[(i + 2) % 3] + np.uint32(i + 1)
    return x0, x1


def _uniform_open(bits: jax.Array, dtype) -> jax.Array:
    """Floats in (-1, 1) from random ``bits`` of the float's width: the mantissa filled
    with the top bits gives [1, 2), mapped to [lo, 1) with lo the float after -1."""
    info = jnp.finfo(dtype)
    width = info.bits
    one = np.array(1.0, dtype).view(f"uint{width}")
    floats = lax.bitcast_convert_type((bits >> (width - info.nmant)) | one, dtype) - 1
    lo = np.nextafter(np.array(-1.0, dtype), np.array(0.0, dtype))
    return jnp.maximum(lo, floats * (1 - lo) + lo)


def key_words(key: jax.Array) -> jax.Array:
    """The hash key (2,) uint32 for a JAX key of any implementation: two words drawn
    from it, so the hash never sees counters that ``jax.random`` used with ``key``."""
    return jax.random.bits(key, (2,), jnp.uint32)


def normal_at(words: jax.Array, counter: jax.Array, dtype=jnp.float32) -> jax.Array:
    """Standard normal numbers (float32 or float64) for the hash key ``words``
    (``key_words``) at the uint32 ``counter`` values, one number per counter (any shape).

    One hash per number, counter (index, 0): float64 joins its two output words,
    float32 takes the first.  Using both words of a hash for two float32 numbers would
    need a concatenation, and XLA:CPU fuses a concatenation by computing every output
    element's operand on its own (here: the whole hash twice, then a select)."""
    dtype = jnp.dtype(dtype)
    if dtype not in (jnp.float32, jnp.float64):
        raise TypeError(f"standard_normal draws float32 or float64, not {dtype}")
    if jax.dtypes.canonicalize_dtype(dtype) != dtype:
        raise TypeError(
            "standard_normal: float64 needs jax_enable_x64 (swingup.configure() sets it)"
        )
    y0, y1 = threefry2x32(words, counter, np.uint32(0))
    if dtype == jnp.float32:
        bits = y0
    else:
        bits = (y0.astype(jnp.uint64) << np.uint64(32)) | y1.astype(jnp.uint64)
    return np.array(np.sqrt(2.0), dtype) * erf_inv(_uniform_open(bits, dtype))


def standard_normal(words: jax.Array, shape: tuple[int, ...], dtype=jnp.float32) -> jax.Array:
    """Standard normal numbers of ``shape`` (float32 or float64) for the hash key
    ``words`` (``key_words``): ``normal_at`` the counters 0, 1, ... in row-major order."""
    n = math.prod(shape)
    if n > 2**32:
        raise ValueError(f"standard_normal draws at most 2**32 numbers per key, not {n}")
    return normal_at(words, lax.iota(jnp.uint32, n), dtype).reshape(shape)
