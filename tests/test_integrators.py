"""Integrators: derivatives against finite differences, convergence order, input checks."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import random_states

from swingup import CartDoublePendulum, ConfigError, Discretization
from swingup.systems import INTEGRATORS, euler, rk4, semi_implicit_euler

METHODS = {"euler": euler, "semi_implicit_euler": semi_implicit_euler, "rk4": rk4}


def test_registry_lists_the_three_integrators():
    assert INTEGRATORS == METHODS


def _central_difference(f, z, eps=1e-6):
    """Jacobian of f at z by central differences, column by column."""
    z = np.asarray(z, dtype=float)
    columns = []
    for j in range(z.size):
        dz = np.zeros_like(z)
        dz[j] = eps
        columns.append((np.asarray(f(z + dz)) - np.asarray(f(z - dz))) / (2 * eps))
    return np.stack(columns, axis=-1)


STEPS = [
    pytest.param(dict(integrator="euler", substeps=1), id="euler"),
    pytest.param(dict(integrator="semi_implicit_euler", substeps=1), id="semi_implicit_euler"),
    pytest.param(dict(integrator="rk4", substeps=1), id="rk4"),
    pytest.param(dict(integrator="rk4", substeps=4), id="rk4-substeps4"),
    pytest.param(dict(integrator="semi_implicit_euler", substeps=3), id="sie-substeps3"),
]


@pytest.mark.parametrize("config", STEPS)
def test_step_jacobian_matches_central_differences(heavy_model, config, rng):
    disc = Discretization(heavy_model, dt=0.05, **config)
    n = disc.state_dim

    def step_z(z):
        return disc.step(z[:n], z[n:])

    jac = jax.jit(jax.jacfwd(step_z))
    step = jax.jit(step_z)
    for x in random_states(rng, 3):
        z = np.concatenate([x, rng.uniform(-5.0, 5.0, 1)])
        fd = _central_difference(step, z)
        np.testing.assert_allclose(jac(jnp.asarray(z)), fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_bare_integrator_equals_discretization_with_one_substep(default_model, name, rng):
    x = jnp.asarray(random_states(rng, 1)[0])
    u = jnp.array([1.5])
    disc = Discretization(default_model, dt=0.02, integrator=name)
    np.testing.assert_array_equal(disc.step(x, u), METHODS[name](default_model, x, u, 0.02))


def test_substeps_are_repeated_small_steps(default_model, rng):
    x = jnp.asarray(random_states(rng, 1)[0])
    u = jnp.array([-2.0])
    z = x
    for _ in range(5):
        z = rk4(default_model, z, u, 0.01)
    disc = Discretization(default_model, dt=0.05, integrator="rk4", substeps=5)
    np.testing.assert_allclose(disc.step(x, u), z, rtol=1e-14, atol=1e-14)


def test_semi_implicit_euler_updates_velocity_first(default_model, rng):
    x = jnp.asarray(random_states(rng, 1)[0])
    u, dt = jnp.array([3.0]), 0.05
    a = default_model.ode(x, u)
    v_next = x[1::2] + dt * a[1::2]
    expected = np.empty(6)
    expected[1::2] = v_next
    expected[0::2] = x[0::2] + dt * v_next
    np.testing.assert_allclose(semi_implicit_euler(default_model, x, u, dt), expected, rtol=1e-14)


@pytest.mark.parametrize("name", sorted(METHODS))
def test_derivative_barrier_changes_no_value_or_derivative(default_model, name, rng, monkeypatch):
    """The integrators store the ODE's output behind an optimization barrier (a speed
    measure for XLA:CPU): batched steps, Jacobians and Hessians equal those of the plain
    formula."""
    from swingup.systems import integrators

    n = default_model.state_dim
    xs = jnp.asarray(random_states(rng, 16))
    us = jnp.asarray(rng.uniform(-5.0, 5.0, (16, 1)))
    w = jnp.asarray(rng.normal(size=n))

    def results():
        method = INTEGRATORS[name]

        def step_z(z):
            return method(default_model, z[:n], z[n:], 0.05)

        zs = jnp.concatenate([xs, us], axis=1)
        batched = jax.jit(jax.vmap(step_z))(zs)
        jac = jax.jit(jax.vmap(jax.jacfwd(step_z)))(zs)
        hess = jax.jit(jax.vmap(jax.hessian(lambda z: w @ step_z(z))))(zs)
        return batched, jac, hess

    with_barrier = results()
    monkeypatch.setattr(integrators, "derivative", lambda system, x, u: system.ode(x, u))
    for got, plain in zip(with_barrier, results(), strict=True):
        np.testing.assert_allclose(got, plain, rtol=1e-12, atol=1e-12)


def test_rk4_derivatives_through_the_stage_loop_equal_the_formulas(default_model, rng):
    """``rk4`` takes its derivatives from a loop over its four stages: forward and reverse
    Jacobians, second derivatives (forward over forward, forward over reverse) and the
    derivatives in dt and the model's parameters equal those of the written-out formula;
    the loop's step is the formula's up to rounding (XLA contracts multiply-adds its own way)."""
    from swingup.systems.integrators import _rk4_formula, _rk4_stage_loop

    n = default_model.state_dim
    zs = jnp.asarray(np.concatenate([random_states(rng, 8), rng.uniform(-5, 5, (8, 1))], axis=1))
    w = jnp.asarray(rng.normal(size=n))

    def with_m1(m1):
        return dataclasses.replace(default_model, m1=m1)

    def derivatives(method, zs):
        def step_z(z, model=default_model, dt=0.05):
            return method(model, z[:n], z[n:], dt)

        return (
            jax.vmap(jax.jacfwd(step_z))(zs),
            jax.vmap(jax.jacrev(step_z))(zs),
            jax.vmap(jax.jacfwd(jax.jacfwd(step_z)))(zs),
            jax.vmap(jax.hessian(lambda z: w @ step_z(z)))(zs),
            jax.vmap(jax.jacfwd(lambda z: step_z(z, dt=0.04), argnums=0))(zs),
            jax.vmap(jax.grad(lambda z, dt: w @ step_z(z, dt=dt), argnums=1), (0, None))(zs, 0.04),
            jax.vmap(jax.grad(lambda z, m1: w @ step_z(z, model=with_m1(m1)), 1), (0, None))(
                zs, 0.3
            ),
        )

    # compiled as two programs (eagerly, every primitive of the four transformations is a
    # dispatch of its own: 3x as long)
    got = jax.jit(functools.partial(derivatives, rk4))(zs)
    expected = jax.jit(functools.partial(derivatives, _rk4_formula))(zs)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(expected), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11)
    for z in zs:
        x, u = z[:n], z[n:]
        np.testing.assert_allclose(
            jax.jit(_rk4_stage_loop)(default_model, x, u, 0.05),
            jax.jit(rk4)(default_model, x, u, 0.05),
            rtol=1e-14,
            atol=1e-14,
        )


def test_rk4_derivatives_with_mixed_precision_and_a_plain_system(default_model):
    """A float32 state with float64 parameters or dt promotes to float64 as the formula
    does (equal to float32 rounding), and a system that is not a pytree of arrays is
    differentiated through the formula."""
    from swingup.systems.integrators import _rk4_formula

    x32, u32 = jnp.ones(6, jnp.float32), jnp.ones(1, jnp.float32)
    model64 = dataclasses.replace(default_model, m1=jnp.float64(0.1))
    for model, dt in ((model64, 0.05), (default_model, jnp.float64(0.05))):
        got = jax.jacfwd(lambda x, m=model, dt=dt: rk4(m, x, u32, dt))(x32)
        expected = jax.jacfwd(lambda x, m=model, dt=dt: _rk4_formula(m, x, u32, dt))(x32)
        assert got.dtype == expected.dtype == jnp.float64
        # the loop's first stage sees the promoted state, the formula's the float32 one
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)

    class Plain:  # not a pytree: a leaf that is no array
        def ode(self, x, u):
            return -2.0 * x + u[0]

    x = jnp.ones(3)
    jac = jax.jacfwd(lambda x: rk4(Plain(), x, jnp.ones(1), 0.1))(x)
    np.testing.assert_allclose(jac, np.eye(3) * float(rk4(Plain(), x, jnp.zeros(1), 0.1)[0]))


# ---- convergence order ------------------------------------------------------------------

T_FINAL = 0.4
X0_ORDER = jnp.array([0.1, -0.3, 2.8, 0.5, -2.9, -0.4])
U_ORDER = jnp.array([4.0])


def _integrate(method, model, x0, u, dt, steps):
    return jax.lax.fori_loop(0, steps, lambda _, z: method(model, z, u, dt), x0)


_integrate_jit = jax.jit(_integrate, static_argnums=0)


@pytest.mark.parametrize(
    "name, order, step_counts",
    [
        ("euler", 1.0, (40, 80, 160, 320)),
        ("semi_implicit_euler", 1.0, (40, 80, 160, 320)),
        ("rk4", 4.0, (20, 40, 80, 160)),
    ],
)
def test_convergence_order(heavy_model, name, order, step_counts):
    reference = _integrate_jit(rk4, heavy_model, X0_ORDER, U_ORDER, T_FINAL / 4000, 4000)
    dts, errors = [], []
    for steps in step_counts:
        x_end = _integrate_jit(
            METHODS[name], heavy_model, X0_ORDER, U_ORDER, T_FINAL / steps, steps
        )
        dts.append(T_FINAL / steps)
        errors.append(float(jnp.linalg.norm(x_end - reference)))
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert abs(slope - order) < 0.25, (slope, errors)
    assert errors[-1] < errors[0]


# ---- input checks ---------------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_dt_raises(default_model, dt):
    with pytest.raises(ConfigError, match="dt"):
        Discretization(default_model, dt=dt)


@pytest.mark.parametrize("substeps", [0, -3, 2.5, "4"])
def test_bad_substeps_raises(default_model, substeps):
    with pytest.raises(ConfigError, match="substeps"):
        Discretization(default_model, dt=0.05, substeps=substeps)


def test_unknown_integrator_raises_and_lists_choices(default_model):
    with pytest.raises(ConfigError, match="rk4"):
        Discretization(default_model, dt=0.05, integrator="rk5")


def test_dt_and_parameters_are_traced(default_model):
    traces = []

    @jax.jit
    def f(disc, x, u):
        traces.append(1)
        return disc.step(x, u)

    x, u = jnp.array([0.0, 0.0, 0.5, 0.0, -0.5, 0.0]), jnp.zeros(1)
    a = f(Discretization(default_model, dt=0.05), x, u)
    b = f(Discretization(CartDoublePendulum(m2=0.3), dt=0.01), x, u)
    assert len(traces) == 1
    np.testing.assert_allclose(b, rk4(CartDoublePendulum(m2=0.3), x, u, 0.01), rtol=1e-14)
    assert not np.allclose(a, b)
    f(Discretization(default_model, dt=0.05, substeps=2), x, u)  # static: retraces
    assert len(traces) == 2


def test_discretization_exposes_dimensions(default_model):
    disc = Discretization(default_model)
    assert (disc.state_dim, disc.control_dim) == (6, 1)
