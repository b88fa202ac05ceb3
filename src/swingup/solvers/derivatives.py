"""Second derivatives of the model step for full DDP's batched tensor: forward mode by
pairs of directions, and the chain rule through the integrator's substeps.

``jax.jacfwd(jax.jacfwd(step))`` was slow for a model with substeps (the ``default``
preset: RK4, 2 substeps, H = 40):

- *Tracing*: the substeps are a ``fori_loop``, and differentiating and batching a loop
  re-traces its body at every level of transformation (forward-over-forward, then
  ``vmap`` over the knots): 2.5 of the 3.25 s of the DDP step's trace under cProfile.
  ``step_derivatives`` differentiates one substep G, which has no loop over substeps
  inside (RK4's derivatives go through its own, short loop over four stages,
  ``swingup.systems.integrators``), and carries the derivatives through the substeps
  itself, in a loop that is not transformed.  With w = (x, u) and
  W = dw/dz = [[dx/dz], [0 I]] (z = (x0, u)):

      dx'/dz = G_w W,      d2x'/dz2 = G_ww[W, W] + G_x d2x/dz2.

- *Kernels*: ``jacfwd`` of ``jacfwd`` pushes the primal values, n tangents and n^2
  second-order tangents through as arrays of three shapes, and XLA:CPU does not fuse a
  costly value into a consumer that reads each element many times (a broadcast from the
  primal to the tangents): every such intermediate becomes a kernel of its own.
  ``jacobian_and_hessian`` takes one *lane* per pair of directions i <= j instead, a
  ``jvp`` along e_j of a ``jvp`` along e_i (F_zz is symmetric in its last two indices),
  so all second-order tangents have one shape; and with the chain rule every substep
  starts from the unit directions, constants XLA folds into the arithmetic.

The lanes also give the substep's value (the primal values their JVPs carry anyway), and
the next substep starts from it: evaluating the substep apart as well compiled eight more
kernels (its four model evaluations, batched); without them the ``default`` DDP step
compiles in 2.9-3.1 instead of 3.7-4.2 s (the step's time unchanged).

The ``default`` preset's DDP step: 315 -> 218 kernels, tracing 1.45 -> 1.15 s, XLA's
compile unchanged (fewer but larger kernels), and 0.72-0.74x the time per warm step
pinned to one core, 0.85x on both (the development CPU).  The numbers are
``jacfwd``'s up to rounding (``tests/test_derivatives.py``).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from swingup.systems.integrators import Discretization


def jacobian_and_hessian(
    f: Callable[[jax.Array], jax.Array], z: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(F (*out), F_z (*out, n), F_zz (*out, n, n)) of ``f`` at the vector ``z`` (n,).

    Lane (i, j), i <= j, is ``jvp`` along e_j of ``jvp`` along e_i: it gives F_z e_i and
    e_i^T F_zz e_j.  The diagonal lanes give F_z's columns, so the Jacobian comes free, and
    so does the value, which is the same in every lane.
    """
    n = z.shape[0]
    rows, cols = np.triu_indices(n)
    eye = np.eye(n)

    def lane(a, b):
        (value, along_a), (_, second) = jax.jvp(lambda z: jax.jvp(f, (z,), (a,)), (z,), (b,))
        return value, along_a, second

    # the value as a batched output, first lane taken: a model whose custom batching rule
    # marks its outputs batched would fail ``out_axes=None``; XLA folds the copies away
    values, along, second = jax.vmap(lane)(
        jnp.asarray(eye[rows], z.dtype), jnp.asarray(eye[cols], z.dtype)
    )
    value = values[0]
    pair = np.zeros((n, n), dtype=int)
    pair[rows, cols] = pair[cols, rows] = np.arange(rows.size)
    f_z = jnp.moveaxis(along[np.diag(pair)], 0, -1)
    f_zz = jnp.moveaxis(second[pair.ravel()].reshape(n, n, *second.shape[1:]), (0, 1), (-2, -1))
    return value, f_z, f_zz


def step_derivatives(dynamics, xs: jax.Array, us: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(F_z (B, n, n+m), F_zz (B, n, n+m, n+m)) of ``dynamics.step`` at B knots
    ``xs`` (B, n), ``us`` (B, m), z = (x, u).

    A ``Discretization`` with substeps goes through them by the chain rule (module
    docstring), each substep's derivatives by ``jacobian_and_hessian``; any other dynamics
    is differentiated as a whole.  The substeps are a loop over all knots at once, with
    ``vmap`` inside it: ``vmap`` of the loop would batch its (long) body once more at
    every round of the loop's fixpoint on which values are batched."""
    n, m = xs.shape[-1], us.shape[-1]
    if not (isinstance(dynamics, Discretization) and dynamics.substeps > 1):
        whole = lambda z: jacobian_and_hessian(lambda z: dynamics.step(z[:n], z[n:]), z)[1:]  # noqa: E731
        return jax.vmap(whole)(jnp.concatenate([xs, us], axis=-1))

    def substep_derivatives(x, u):
        return jacobian_and_hessian(
            lambda w: dynamics.substep(w[:n], w[n:]), jnp.concatenate([x, u])
        )

    B = xs.shape[0]
    control_rows = jnp.broadcast_to(jnp.eye(m, n + m, k=n, dtype=xs.dtype), (B, m, n + m))

    def substep(_, carry):
        x, x_z, x_zz = carry
        x_next, g_w, g_ww = jax.vmap(substep_derivatives)(x, us)
        w_z = jnp.concatenate([x_z, control_rows], axis=1)  # dw/dz for w = (x, u)
        x_zz = jnp.einsum("baij,bip,bjq->bapq", g_ww, w_z, w_z) + jnp.einsum(
            "bai,bipq->bapq", g_w[:, :, :n], x_zz
        )
        return x_next, jnp.einsum("baj,bjq->baq", g_w, w_z), x_zz

    start = (
        xs,
        jnp.broadcast_to(jnp.eye(n, n + m, dtype=xs.dtype), (B, n, n + m)),
        jnp.zeros((B, n, n + m, n + m), xs.dtype),
    )
    _, f_z, f_zz = jax.lax.fori_loop(0, dynamics.substeps, substep, start)
    return f_z, f_zz
