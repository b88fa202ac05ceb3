"""``import swingup`` leaves JAX as the user set it; ``swingup.configure()`` is the one call
that sets float64 and the XLA options; a solver refuses to run without float64."""

from __future__ import annotations

import subprocess
import sys

import jax
import jax.numpy as jnp
import pytest

import swingup


def _python(code: str) -> subprocess.CompletedProcess:
    env = {"JAX_PLATFORMS": "cpu", "PATH": "", "XLA_FLAGS": ""}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)


def test_import_changes_neither_precision_nor_xla_flags():
    out = _python(
        "import os, swingup, jax; from jax._src import xla_bridge\n"
        "print(jax.config.jax_enable_x64, repr(os.environ['XLA_FLAGS']),"
        " xla_bridge._CPU_ENABLE_ASYNC_DISPATCH.value)"
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "''", "True"]


def test_configure_sets_float64_and_the_xla_options():
    out = _python(
        "import os, swingup, jax; swingup.configure()\n"
        "print(jax.config.jax_enable_x64, 'xla_cpu_small_while_loop' in os.environ['XLA_FLAGS'])"
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "True"]


def test_configure_after_the_backend_started_warns_and_still_sets_float64():
    out = _python(
        "import warnings, jax, jax.numpy as jnp, swingup\n"
        "jnp.ones(3).block_until_ready()\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always'); swingup.configure()\n"
        "print(jax.config.jax_enable_x64, len(w), 'before any' in str(w[0].message))"
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "1", "True"]


def test_a_problem_without_float64_is_refused_with_the_call_that_fixes_it():
    dynamics = swingup.Dynamics(lambda x, u: x + u, 1, 1)
    with jax.enable_x64(False), pytest.raises(swingup.ConfigError, match=r"swingup\.configure"):
        swingup.Problem(dynamics, lambda x, u: x @ x, horizon=5)


def test_plain_function_dynamics_without_dimensions_get_a_clear_error():
    with pytest.raises(swingup.ConfigError, match=r"swingup\.Dynamics\(step, state_dim"):
        swingup.Problem(lambda x, u: x + u, lambda x, u: x @ x, horizon=5)


def test_plain_functions_make_a_problem_ddp_solves_like_the_riccati_recursion():
    """A double integrator x+ = A x + B u with cost x'x + u'u as plain functions: DDP's
    first control equals the finite-horizon LQR's (one Newton step is exact)."""
    A = jnp.array([[1.0, 0.1], [0.0, 1.0]])
    B = jnp.array([[0.0], [0.1]])
    dynamics = swingup.Dynamics(lambda x, u: A @ x + B @ u, 2, 1)
    cost = swingup.Cost(lambda x, u: x @ x + u @ u, lambda x: 10.0 * x @ x)
    problem = swingup.Problem(dynamics, cost, horizon=20)
    x0 = jnp.array([1.0, 0.0])
    sol = swingup.ddp.solve(problem, x0, jnp.zeros((20, 1)), swingup.DDPSettings())
    P, gains = 10.0 * jnp.eye(2), []
    for _ in range(20):
        K = jnp.linalg.solve(jnp.eye(1) + B.T @ P @ B, B.T @ P @ A)
        P = jnp.eye(2) + A.T @ P @ (A - B @ K)
        gains.append(K)
    assert sol.status == swingup.Status.CONVERGED
    assert jnp.allclose(sol.us[0], -gains[-1] @ x0, atol=1e-9)
