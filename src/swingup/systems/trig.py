"""Sine and cosine together, vectorised when batched.

XLA:CPU has no vector sine: ``jnp.sin`` becomes one call of the C library's ``sin`` or
``sinf`` per element, even inside a loop that LLVM vectorises otherwise.  In MPPI's
rollouts -- four of them per sample and step of the cart-pole model -- those calls were
most of the step, and the float64 routine slows down 10x for arguments beyond ~1e10
(its exact large-argument reduction), which diverging samples (sigma = 80 N, the
``paper`` preset) reach within a few steps.

``sincos(x)`` returns ``(sin x, cos x)``:

- under ``jax.vmap`` (MPPI's K samples, batched closed loops) from one branch-free
  polynomial evaluation, ``polynomial_sincos``, with multiplies, adds and selects only
  (fdlibm's algorithm)::

      k = round(2 x / pi),   r = x - k pi/2   (pi/2 split in three parts, Cody-Waite),
      sin r ~ r + r^3 P(r^2),   cos r ~ 1 - r^2/2 + r^4 Q(r^2)   on |r| <= pi/4,

  with fdlibm's (float64) and Cephes' (float32) minimax coefficients, then the quadrant
  ``k mod 4`` picks (+-sin r, +-cos r).  The error is within 1 ulp of 1 (2.2e-16 in
  float64 for |x| up to 1e6, 1.2e-7 in float32 up to 8e3; ``tests/test_trig.py`` checks it
  against NumPy); beyond that the reduction loses digits progressively, and far beyond the
  results are only bounded in [-1, 1], which is all a diverging rollout needs.  NaN and
  +-inf give NaN;
- unbatched (a single rollout, DDP's forward passes, the plant) and differentiated
  (every Jacobian and Hessian: d sin = cos dx, d cos = -sin dx), from ``jnp.sin`` and
  ``jnp.cos``.  There the calls are few and cheaper than the polynomials, and a solver's
  rollout is the same to the last bit as any other unbatched rollout of the model.

The two agree to an ulp, so a batched and an unbatched rollout of the same controls can
differ at rounding level (which a chaotic swing-up amplifies over many steps).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_batching import custom_vmap

# pi/2 = P1 + P2 + P3: P1 and P2 have 33 significant bits (k * P1, k * P2 exact for
# |k| < 2**20), P3 the rest (fdlibm's pio2_1, pio2_2, pio2_2t).
_PIO2_64 = (1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624879595063154e-21)
# float32 (Cephes' DP1-DP3, doubled): 8, 11 and 24 bits (exact for |k| < 2**13).
_PIO2_32 = (1.5703125, 4.837512969970703125e-04, 7.54978995489188216e-08)
# Minimax coefficients on [-pi/4, pi/4]: fdlibm's __kernel_sin/__kernel_cos (float64) and
# Cephes' sinf/cosf (float32).
_SIN_32 = (-1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4)
_COS_32 = (4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5)
_SIN = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_COS = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)


def _horner(z, coefficients):
    acc = coefficients[-1]
    for c in coefficients[-2::-1]:
        acc = c + z * acc
    return acc


def polynomial_sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sin x, cos x)`` elementwise by the branch-free polynomials (module docstring)."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    single = x.dtype.itemsize <= 4
    p1, p2, p3 = (np.asarray(p, x.dtype) for p in (_PIO2_32 if single else _PIO2_64))
    k = jnp.floor(x * np.asarray(2.0 / np.pi, x.dtype) + 0.5)
    r = jnp.clip(((x - k * p1) - k * p2) - k * p3, -1.0, 1.0)  # |r| <= pi/4 where exact
    z = r * r
    s = r + r * z * _horner(z, _SIN_32 if single else _SIN)
    c = 1.0 - 0.5 * z + z * z * _horner(z, _COS_32 if single else _COS)
    quadrant = k - 4.0 * jnp.floor(k * 0.25)  # k mod 4, in {0, 1, 2, 3}
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    a, b = jnp.where(odd, c, s), jnp.where(odd, s, c)
    sin = jnp.where(quadrant >= 2.0, -a, a)
    cos = jnp.where((quadrant == 1.0) | (quadrant == 2.0), -b, b)
    return sin, cos


def _library_sincos(x):
    return jnp.sin(x), jnp.cos(x)


@jax.custom_jvp
@custom_vmap
def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sin x, cos x)`` elementwise: the polynomials under ``vmap``, else the library."""
    return _library_sincos(x)


@sincos.def_vmap
def _sincos_batched(axis_size, in_batched, x):
    (batched,) = in_batched
    return (polynomial_sincos if batched else _library_sincos)(x), (batched, batched)


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    sin, cos = _library_sincos(x)
    return (sin, cos), (cos * dx, -sin * dx)
