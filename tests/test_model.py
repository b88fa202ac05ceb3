"""CartDoublePendulum against an independent Lagrangian derivation and physical invariants."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import DEFAULT_PARAMS, HEAVY_PARAMS, random_states

from swingup import CartDoublePendulum, ConfigError
from swingup.systems import rk4

# ---------------------------------------------------------------------------------------
# Independent reference: Lagrangian of a cart and two uniform rods, equations by autodiff.
# Rod i has mass m_i, length L_i, its centre of mass at L_i/2 and inertia m_i L_i^2 / 12
# about that centre.  Angles are absolute, from the upward vertical, positive towards +p.
# ---------------------------------------------------------------------------------------


def _kinetic(params, q, qd):
    m0, m1, m2, L1, L2 = (params[k] for k in ("m0", "m1", "m2", "L1", "L2"))
    _, th1, th2 = q
    pd, th1d, th2d = qd
    # Centre-of-mass velocities (x horizontal, y up).
    v1x = pd + 0.5 * L1 * jnp.cos(th1) * th1d
    v1y = -0.5 * L1 * jnp.sin(th1) * th1d
    v2x = pd + L1 * jnp.cos(th1) * th1d + 0.5 * L2 * jnp.cos(th2) * th2d
    v2y = -L1 * jnp.sin(th1) * th1d - 0.5 * L2 * jnp.sin(th2) * th2d
    I1, I2 = m1 * L1**2 / 12.0, m2 * L2**2 / 12.0
    return 0.5 * (
        m0 * pd**2 + m1 * (v1x**2 + v1y**2) + I1 * th1d**2 + m2 * (v2x**2 + v2y**2) + I2 * th2d**2
    )


def _potential(params, q):
    m1, m2, L1, L2, g = (params[k] for k in ("m1", "m2", "L1", "L2", "g"))
    _, th1, th2 = q
    y1 = 0.5 * L1 * jnp.cos(th1)
    y2 = L1 * jnp.cos(th1) + 0.5 * L2 * jnp.cos(th2)
    return g * (m1 * y1 + m2 * y2)


def lagrangian_ode(params, x, u):
    """x_dot from d/dt dL/dq_d - dL/dq = [u, 0, 0], with L = T - V."""
    q, qd = x[jnp.array([0, 2, 4])], x[jnp.array([1, 3, 5])]

    def lag(q, qd):
        return _kinetic(params, q, qd) - _potential(params, q)

    M = jax.hessian(lag, argnums=1)(q, qd)  # d2L / dqd2 = mass matrix
    mixed = jax.jacfwd(jax.grad(lag, argnums=1), argnums=0)(q, qd)  # d2L / dqd dq
    dL_dq = jax.grad(lag, argnums=0)(q, qd)
    tau = jnp.array([u, 0.0, 0.0])
    qdd = jnp.linalg.solve(M, tau + dL_dq - mixed @ qd)
    return jnp.stack([qd[0], qdd[0], qd[1], qdd[1], qd[2], qdd[2]])


def lagrangian_energy(params, x):
    q, qd = x[jnp.array([0, 2, 4])], x[jnp.array([1, 3, 5])]
    return _kinetic(params, q, qd) + _potential(params, q)


# Batched and jitted once: eager vmap of hessians dispatches (and compiles) op by op.
# ``params`` and the model are traced arguments, so every parameter set reuses one compile.
reference_ode = jax.jit(jax.vmap(lagrangian_ode, in_axes=(None, 0, 0)))
reference_energy = jax.jit(jax.vmap(lagrangian_energy, in_axes=(None, 0)))
model_ode = jax.jit(jax.vmap(lambda m, x, u: m.ode(x, u), in_axes=(None, 0, 0)))
model_energy = jax.jit(jax.vmap(lambda m, x: m.energy(x), in_axes=(None, 0)))


def _power(model, x, u):
    return jax.grad(model.energy)(x) @ model.ode(x, u)


model_power = jax.jit(jax.vmap(_power, in_axes=(None, 0, 0)))


PARAM_SETS = pytest.mark.parametrize(
    "params", [DEFAULT_PARAMS, HEAVY_PARAMS], ids=["default", "heavy"]
)


@PARAM_SETS
def test_ode_matches_independent_lagrangian(params, rng):
    model = CartDoublePendulum(**params)
    xs = jnp.asarray(random_states(rng, 200))
    us = jnp.asarray(rng.uniform(-50.0, 50.0, 200))
    np.testing.assert_allclose(
        model_ode(model, xs, us), reference_ode(params, xs, us), rtol=1e-10, atol=1e-10
    )


@PARAM_SETS
def test_energy_matches_lagrangian_energy(params, rng):
    model = CartDoublePendulum(**params)
    xs = jnp.asarray(random_states(rng, 100))
    np.testing.assert_allclose(
        model_energy(model, xs),
        reference_energy(params, xs),
        rtol=1e-12,
        atol=1e-12,
    )


def test_mass_matrix_symmetric_positive_definite(model, rng):
    for D in np.asarray(jax.jit(jax.vmap(model.mass_matrix))(random_states(rng, 50))):
        np.testing.assert_allclose(D, D.T, atol=0)
        assert np.linalg.eigvalsh(D).min() > 0


def test_golden_value_heavy_parameters(heavy_model):
    """PAPER.md: heavy parameters, x = 0, u = 1."""
    x_dot = heavy_model.ode(jnp.zeros(6), 1.0)
    expected = [0.0, 0.607142857143, 0.0, -1.5, 0.0, 0.285714285714]
    np.testing.assert_allclose(x_dot, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["upright", "hanging"])
def test_equilibria(model, name):
    angle = 0.0 if name == "upright" else np.pi
    x = jnp.array([0.3, 0.0, angle, 0.0, angle, 0.0])
    np.testing.assert_allclose(model.ode(x, 0.0), np.zeros(6), atol=1e-14)


def test_energy_conserved_without_force_rk4(model):
    x0 = jnp.array([0.1, 0.5, 2.5, -1.0, -2.0, 3.0])
    dt, steps = 1e-3, 2000  # 2 s

    @jax.jit
    def simulate(x0):
        def body(x, _):
            x = rk4(model, x, jnp.zeros(1), dt)
            return x, (x, model.energy(x))

        return jax.lax.scan(body, x0, None, length=steps)[1]

    xs, energies = simulate(x0)
    e0 = model.energy(x0)
    # scale |E0| + kinetic energy, so the bound stays relative even if E0 is near zero
    scale = abs(float(e0)) + float(0.5 * x0[1::2] @ model.mass_matrix(x0) @ x0[1::2])
    drift = float(jnp.max(jnp.abs(energies - e0))) / scale
    assert drift < 1e-6
    # the motion is far from trivial: both rods swing through more than a radian
    assert float(jnp.ptp(xs[:, 2])) > 1.0 and float(jnp.ptp(xs[:, 4])) > 1.0


def test_power_balance_dE_dt_equals_u_times_cart_velocity(model, rng):
    """dE/dt = grad E(x) . f(x, u) = u p_dot."""
    xs = jnp.asarray(random_states(rng, 100))
    us = jnp.asarray(rng.uniform(-30.0, 30.0, 100))

    np.testing.assert_allclose(model_power(model, xs, us), us * xs[:, 1], rtol=1e-9, atol=1e-9)


def test_gravity_typo_is_off_by_default():
    assert CartDoublePendulum().gravity_typo is False
    assert CartDoublePendulum(**HEAVY_PARAMS).gravity_typo is False


@pytest.mark.parametrize("params", [DEFAULT_PARAMS, HEAVY_PARAMS], ids=["default", "heavy"])
def test_gravity_typo_changes_dynamics_and_breaks_physics(params, rng):
    correct = CartDoublePendulum(**params)
    typo = CartDoublePendulum(**params, gravity_typo=True)
    xs = jnp.asarray(random_states(rng, 50))
    us = jnp.asarray(rng.uniform(-10.0, 10.0, 50))
    f_typo = model_ode(typo, xs, us)
    f_lagrange = reference_ode(params, xs, us)
    # the typo model disagrees with the Lagrangian derivation by much more than round-off
    assert float(jnp.max(jnp.abs(f_typo - f_lagrange))) > 1e-2
    # and it does not conserve the physical energy (power balance fails for u = 0)
    physical_power = jax.jit(jax.vmap(lambda x: jax.grad(correct.energy)(x) @ typo.ode(x, 0.0)))(xs)
    assert float(jnp.max(jnp.abs(physical_power))) > 1e-2


def test_scalar_and_vector_control_agree(model, rng):
    for x in random_states(rng, 10):
        x = jnp.asarray(x)
        np.testing.assert_array_equal(model.ode(x, 2.5), model.ode(x, jnp.array([2.5])))
        np.testing.assert_array_equal(model.ode(x, 2.5), model.ode(x, jnp.asarray(2.5)))


def test_batched_ode_stores_shared_terms_and_agrees(model, rng):
    """Under ``vmap`` the ODE stores its sines, cosines and solve terms once (an
    optimization barrier in the program); unbatched or differentiated it does not; values,
    Jacobians and Hessians agree with the unbatched evaluation to rounding."""
    xs = jnp.asarray(random_states(rng, 8))
    us = jnp.linspace(-5.0, 5.0, 8)
    batched = jax.vmap(model.ode)
    assert "optimization_barrier" in str(jax.make_jaxpr(batched)(xs, us))
    assert "optimization_barrier" not in str(jax.make_jaxpr(model.ode)(xs[0], us[0]))
    differentiated = jax.make_jaxpr(jax.vmap(jax.jacfwd(model.ode)))(xs, us)
    assert "optimization_barrier" not in str(differentiated)
    one = [model.ode(x, u) for x, u in zip(xs, us, strict=True)]
    np.testing.assert_allclose(batched(xs, us), jnp.stack(one), rtol=1e-13, atol=1e-12)
    jac = jax.vmap(jax.jacfwd(model.ode))(xs, us)
    for x, u, j in zip(xs, us, jac, strict=True):
        np.testing.assert_allclose(j, jax.jacrev(model.ode)(x, u), rtol=1e-12, atol=1e-11)
    hess = jax.vmap(jax.hessian(lambda x, u: model.ode(x, u)[3]))(xs, us)
    np.testing.assert_allclose(
        hess[2], jax.hessian(lambda x: model.ode(x, us[2])[3])(xs[2]), rtol=1e-11, atol=1e-10
    )


def test_batched_ode_with_mixed_dtypes_keeps_each_dtype():
    """A float32 state with one float64 parameter: the stored terms keep their dtypes, so
    the batched Jacobian works and matches the unbatched one."""
    model = CartDoublePendulum(L1=jnp.float64(0.5))
    xs, us = jnp.full((2, 6), 0.3, jnp.float32), jnp.ones(2, jnp.float32)
    jac = jax.vmap(jax.jacfwd(model.ode))(xs, us)
    one = jax.jacfwd(model.ode)(xs[0], us[0])
    assert jac.dtype == one.dtype
    np.testing.assert_allclose(jac[0], one, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("name", ["m0", "m1", "m2", "L1", "L2", "g"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_invalid_parameter_raises_config_error_naming_it(name, bad):
    with pytest.raises(ConfigError, match=name):
        CartDoublePendulum(**{name: bad})


def test_changing_a_mass_does_not_recompile(rng):
    traces = []

    @jax.jit
    def f(model, x, u):
        traces.append(1)  # Python side effect: runs once per trace
        return model.ode(x, u)

    x = jnp.asarray(random_states(rng, 1)[0])
    a = f(CartDoublePendulum(m1=0.1), x, jnp.ones(1))
    b = f(CartDoublePendulum(m1=0.2), x, jnp.ones(1))
    c = f(CartDoublePendulum(m0=2.0, L2=0.7, g=9.0), x, jnp.ones(1))
    assert len(traces) == 1
    assert not np.allclose(a, b) and not np.allclose(a, c)
    np.testing.assert_allclose(b, CartDoublePendulum(m1=0.2).ode(x, 1.0), rtol=1e-12, atol=1e-14)
    # the static flag does retrace (it selects different code)
    f(CartDoublePendulum(m1=0.1, gravity_typo=True), x, jnp.ones(1))
    assert len(traces) == 2


def test_vmap_over_batch_of_models(rng):
    batch = 5
    params = {
        "m0": rng.uniform(0.5, 2.0, batch),
        "m1": rng.uniform(0.05, 1.0, batch),
        "m2": rng.uniform(0.05, 1.0, batch),
        "L1": rng.uniform(0.2, 1.0, batch),
        "L2": rng.uniform(0.2, 1.0, batch),
        "g": rng.uniform(9.0, 10.0, batch),
    }
    models = CartDoublePendulum(**{k: jnp.asarray(v) for k, v in params.items()})
    xs = jnp.asarray(random_states(rng, batch))
    us = jnp.asarray(rng.uniform(-5.0, 5.0, batch))
    batched = jax.jit(jax.vmap(lambda m, x, u: m.ode(x, u)))(models, xs, us)
    energies = jax.jit(jax.vmap(lambda m, x: m.energy(x)))(models, xs)
    assert batched.shape == (batch, 6)
    for i in range(batch):
        single = {k: float(v[i]) for k, v in params.items()}
        np.testing.assert_allclose(
            batched[i],
            reference_ode(single, xs[i : i + 1], us[i : i + 1])[0],
            rtol=1e-10,
            atol=1e-10,
        )
        np.testing.assert_allclose(
            energies[i], model_energy(CartDoublePendulum(**single), xs[i : i + 1])[0], rtol=1e-13
        )


def test_gradient_with_respect_to_the_model_is_a_model_of_derivatives():
    """The parameters are pytree leaves: ``jax.grad`` of a function of the model returns
    a ``CartDoublePendulum`` of partial derivatives, which may be negative or zero (JAX
    rebuilds it without the constructor's checks), equal to central differences."""
    x = jnp.array([0.1, 0.3, 0.2, -0.4, 0.5, 0.1])

    def rate(model):
        return model.ode(x, 1.0)[3]

    grad = jax.grad(rate)(CartDoublePendulum())
    names = ("m0", "m1", "m2", "L1", "L2", "g")
    assert isinstance(grad, CartDoublePendulum)
    negative = [n for n in names if float(getattr(grad, n)) < 0]
    assert negative  # what the constructor would reject
    for name in names:
        h = 1e-6
        up, down = (
            CartDoublePendulum(**{name: getattr(CartDoublePendulum(), name) + s}) for s in (h, -h)
        )
        expected = (rate(up) - rate(down)) / (2 * h)
        np.testing.assert_allclose(getattr(grad, name), expected, rtol=1e-6, atol=1e-8)
    with pytest.raises(ConfigError, match=f"{negative[0]} must be a positive"):
        CartDoublePendulum(
            **{negative[0]: float(getattr(grad, negative[0]))}
        )  # a user's model is still checked
