"""Values a model computes once and stores for several readers, when batched.

XLA:CPU emits a fused stack one component at a time, each component with its own copy of
everything it depends on: the three accelerations of the cart-pole's ``ode`` each
recomputed all four sines and cosines and the terms of the 3x3 solve, three quarters of
the time of MPPI's rollouts (``vmap`` over samples).  ``stored(*values)`` stacks the
values behind an optimization barrier when they are batched, so they get a kernel of
their own whose output the readers load (without the barrier XLA fuses the stack into
its readers again).  MPPI's step at K = 4096, H = 50, float32 took 0.84x the time on the
development CPU (its rollouts 0.74x).  Unbatched, the values pass unchanged.

Under differentiation the values are stored only inside ``batched_derivatives()``, the
context in which ``ddp.linearize`` takes the model's Jacobians at all knots at once
(iLQR): the primal values as above, and their tangents behind a barrier too.  There the
iLQR step took 0.64x the time for the `default` preset and 0.82-0.94x for `paper`
(pinned to one core; unpinned 0.64-0.76x and 0.86x), for 10-20 % longer compiles
(the development CPU).  Elsewhere nothing is stored under differentiation.
Full DDP's batched tensor (``swingup.solvers.derivatives``) ran 0.65-0.76x as long with
it pinned to one core, but 1.12-1.13x as long on both cores, where XLA splits its larger
kernels between them; the in-sweep Hessian (forward over reverse at one knot) took 1.8x
as long with the tangents behind a barrier; and storing the primal values alone, or the
tangents alone, made the batched derivatives slower (the primal values alone
1.3-1.9x).

The values are unchanged up to rounding (multiply-adds contracted differently).
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator

import jax
import jax.numpy as jnp
from jax.custom_batching import custom_vmap

_IN_BATCHED_DERIVATIVES = contextvars.ContextVar("in_batched_derivatives", default=False)


@contextlib.contextmanager
def batched_derivatives() -> Iterator[None]:
    """While tracing inside this context, differentiation stores values and tangents."""
    token = _IN_BATCHED_DERIVATIVES.set(True)
    try:
        yield
    finally:
        _IN_BATCHED_DERIVATIVES.reset(token)


def stored(*values):
    """``values`` (arrays of one shape, each keeping its dtype), computed once and stored
    for several readers when batched (module docstring); unchanged otherwise."""
    return _store(values)


def _behind_barrier(values):
    """``values`` stacked behind an optimization barrier and split again.  The stack
    promotes to one dtype; each value goes back to its own (a float32 state with a float64
    parameter mixes them, and storing must not widen a value)."""
    stacked = jax.lax.optimization_barrier(jnp.stack(values))
    return tuple(stacked[i].astype(jnp.result_type(v)) for i, v in enumerate(values))


@jax.custom_jvp
@custom_vmap
def _store(values):
    return values


@_store.def_vmap
def _store_batched(axis_size, in_batched, values):
    (batched,) = in_batched
    whole = [
        v if b else jnp.broadcast_to(v, (axis_size, *jnp.shape(v)))
        for v, b in zip(values, batched, strict=True)
    ]
    return _behind_barrier(whole), tuple(True for _ in values)


@_store.defjvp
def _store_jvp(primals, tangents):
    (values,), (dvalues,) = primals, tangents
    if not _IN_BATCHED_DERIVATIVES.get():
        return values, dvalues
    # the tangents' barrier is a plain one (``_store``'s batching rule has no transpose)
    return _store(values), _behind_barrier(tuple(dvalues))
