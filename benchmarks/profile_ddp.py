"""Time the pieces of one DDP/iLQR iteration at the paper preset (H = 10).

    python benchmarks/profile_ddp.py

Each line is the median of 300 calls of a separately jitted piece, after
``block_until_ready``; compare lines within one run only (the machine is shared).
"""

import time

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app import build_problem, get_preset
from swingup.solvers import ddp


def timed(name, fn, *args, calls=300):
    fn = jax.jit(fn)
    out = jax.block_until_ready(fn(*args))
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    print(f"{name:28s} {1e3 * np.median(times):.4f} ms")
    return out


def main():
    problem = build_problem(get_preset("paper"))
    x0 = jnp.array([0.0, 0.0, 0.3, 0.0, 0.3, 0.0])
    us = jnp.zeros((problem.horizon, 1))
    xs = problem.rollout(x0, us)
    reg = ddp.Regularization.init()
    gains = jnp.zeros((problem.horizon, 1, 6))
    timed("no-op call", lambda x: x + 1, x0)
    timed("rollout", lambda p, x, u: p.rollout(x, u), problem, x0, us)
    d1 = timed("linearize (first order)", ddp.linearize, problem, xs, us)
    d2 = timed(
        "linearize (with F_zz)", lambda p, a, b: ddp.linearize(p, a, b, True), problem, xs, us
    )
    timed(
        "backward pass, Gauss-Newton",
        lambda d: ddp.backward_pass(problem, xs, us, d, reg, False),
        d1,
    )
    timed("backward pass, full DDP", lambda d: ddp.backward_pass(problem, xs, us, d, reg, True), d2)
    timed("forward pass", lambda p: ddp.forward_pass(p, x0, xs, us, us, gains, 0.5), problem)
    for second_order in (False, True):
        name = "ddp" if second_order else "ilqr"
        for iterations in (1, 2, 5):
            settings = ddp.DDPSettings(
                max_iterations=iterations, second_order=second_order, tolerance=0.0
            )
            timed(
                f"solve {name}, {iterations} it",
                lambda p, x, u, s=settings: ddp.solve(p, x, u, s),
                problem,
                x0,
                us,
            )


if __name__ == "__main__":
    main()
