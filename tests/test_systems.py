"""The systems of ``swingup.systems``: the cart with N rods, the acrobot, the pendubot and
the torque-limited pendulum.  Each one's energy balance holds exactly (dE/dt = u times the
actuated rate) and its energy is conserved with u = 0; the goal is an equilibrium; the
derivatives agree with finite differences; the cart with two rods is the paper's model,
and the acrobot and the pendulum are Gymnasium's."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from swingup import CartDoublePendulum, ConfigError, Discretization
from swingup.systems.acrobot import Acrobot
from swingup.systems.cart_pendulum import CartPendulum
from swingup.systems.pendubot import Pendubot
from swingup.systems.pendulum import Pendulum

SYSTEMS = {
    "cart-pole": CartPendulum(m0=1.0, masses=(0.2,), lengths=(0.6,)),
    "cart double pendulum": CartPendulum(),
    "cart triple pendulum": CartPendulum(masses=(0.1, 0.1, 0.1), lengths=(0.4, 0.4, 0.4)),
    "acrobot": Acrobot(),
    "pendubot": Pendubot(),
    "pendulum": Pendulum(),
}


def _actuated_rate(system, x):
    if isinstance(system, Acrobot):
        return x[2 * system.actuated + 1]
    return x[1]  # the cart's speed, or the pendulum's rate


def _states(system, count, seed=0, scale=2.0):
    rng = np.random.default_rng(seed)
    return jnp.asarray(rng.normal(size=(count, system.state_dim)) * scale)


@pytest.mark.parametrize("name", SYSTEMS)
def test_power_balance_dE_dt_is_u_times_the_actuated_rate(name):
    system = SYSTEMS[name]
    for x, u in zip(_states(system, 20), np.linspace(-3, 3, 20), strict=True):
        u = jnp.array([u])
        dE = jax.jvp(system.energy, (x,), (system.ode(x, u),))[1]
        scale = 1.0 + abs(float(system.energy(x)))
        assert abs(float(dE - u[0] * _actuated_rate(system, x))) < 1e-12 * scale


@pytest.mark.parametrize("name", SYSTEMS)
def test_energy_is_conserved_without_input_over_ten_seconds(name):
    system = SYSTEMS[name]
    """From a swing around hanging (angles pi + N(0, 0.7^2), rates N(0, 0.7^2)), RK4 at 1 ms."""
    step = Discretization(system, dt=1e-3, integrator="rk4").step
    x0 = _states(system, 1, seed=3, scale=0.7)[0]
    x0 = x0.at[np.asarray(system.angle_indices)].add(np.pi)
    zero = jnp.zeros(1)
    final = jax.jit(lambda x: jax.lax.fori_loop(0, 10_000, lambda _, z: step(z, zero), x))(x0)
    E0, E1 = float(system.energy(x0)), float(system.energy(final))
    assert abs(E1 - E0) < 1e-9 * max(abs(E0), 1.0)


@pytest.mark.parametrize("name", SYSTEMS)
def test_upright_is_an_equilibrium_and_positions_move_with_their_rates(name):
    system = SYSTEMS[name]
    assert np.allclose(system.ode(jnp.zeros(system.state_dim), jnp.zeros(1)), 0.0, atol=1e-15)
    x = _states(system, 1, seed=4)[0]
    f = system.ode(x, jnp.array([1.0]))
    pos, vel = np.asarray(system.position_indices), np.asarray(system.velocity_indices)
    assert np.array_equal(f[pos], x[vel])
    assert len(system.state_names) == len(system.state_units) == system.state_dim


@pytest.mark.parametrize("name", SYSTEMS)
def test_jacobians_match_central_differences(name):
    system = SYSTEMS[name]
    x, u = _states(system, 1, seed=5)[0], jnp.array([0.7])
    jx, ju = jax.jacfwd(system.ode, argnums=(0, 1))(x, u)
    h = 1e-6
    eye = jnp.eye(system.state_dim)
    fd_x = jnp.stack(
        [(system.ode(x + h * e, u) - system.ode(x - h * e, u)) / (2 * h) for e in eye], axis=1
    )
    fd_u = (system.ode(x, u + h) - system.ode(x, u - h))[:, None] / (2 * h)
    assert np.allclose(jx, fd_x, rtol=1e-6, atol=1e-6)
    assert np.allclose(ju, fd_u, rtol=1e-6, atol=1e-6)


def test_two_rods_are_the_papers_cart_double_pendulum():
    for params in (dict(), dict(m0=1.5, m1=0.5, m2=0.75, L1=0.5, L2=0.75)):
        ref = CartDoublePendulum(**params)
        chain = CartPendulum(m0=ref.m0, masses=(ref.m1, ref.m2), lengths=(ref.L1, ref.L2), g=ref.g)
        for x in _states(chain, 30, scale=3.0):
            u = jnp.array([float(x[0]) * 10])
            assert np.allclose(chain.ode(x, u), ref.ode(x, u), rtol=1e-12, atol=1e-12)
            assert np.allclose(chain.energy(x), ref.energy(x), rtol=1e-12, atol=1e-12)
            assert np.allclose(chain.mass_matrix(x), ref.mass_matrix(x), rtol=1e-14)


def test_one_rod_is_the_textbook_cart_pole():
    """(mc + mp) p_dd + a cos th th_dd - a sin th th_dot^2 = u, a cos th p_dd + b th_dd =
    a g sin th, with a = mp l / 2 and b = mp l^2 / 3."""
    mc, mp, l, g = 1.0, 0.2, 0.6, 9.81
    pole = CartPendulum(m0=mc, masses=(mp,), lengths=(l,), g=g)
    a, b = mp * l / 2, mp * l**2 / 3
    for x in _states(pole, 10):
        D = np.array([[mc + mp, a * np.cos(x[2])], [a * np.cos(x[2]), b]])
        rhs = np.array([2.0 + a * np.sin(x[2]) * x[3] ** 2, a * g * np.sin(x[2])])
        p_dd, th_dd = np.linalg.solve(D, rhs)
        assert np.allclose(pole.ode(x, jnp.array([2.0])), [x[1], p_dd, x[3], th_dd], atol=1e-12)


def test_the_acrobot_is_gymnasiums_acrobot():
    gym = pytest.importorskip("gymnasium")
    env = gym.make("Acrobot-v1").unwrapped
    acrobot = Acrobot()
    rng = np.random.default_rng(6)
    for _ in range(10):
        (th1, th2, w1, w2), u = rng.normal(size=4), float(rng.choice([-1.0, 0.0, 1.0]))
        theirs = env._dsdt(np.array([th1, th2, w1, w2, u]))[:4]  # theta1 from hanging
        ours = acrobot.ode(jnp.array([th1 + np.pi, w1, th2, w2]), jnp.array([u]))
        assert np.allclose(ours, [theirs[0], theirs[2], theirs[1], theirs[3]], atol=1e-12)


def test_the_pendulum_steps_as_gymnasiums_pendulum():
    """Gymnasium's Pendulum-v1 is semi-implicit Euler at dt = 0.05 (and clips the rate to
    +-8 rad/s, not reached here)."""
    gym = pytest.importorskip("gymnasium")
    env = gym.make("Pendulum-v1").unwrapped
    step = Discretization(Pendulum(), dt=env.dt, integrator="semi_implicit_euler").step
    env.reset(seed=0)
    x = jnp.asarray(env.state)
    for u in (2.0, -1.0, 0.5, 0.0, -2.0):
        env.step(np.array([u]))
        x = step(x, jnp.array([u]))
        assert np.allclose(x, env.state, atol=1e-12)


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: CartPendulum(masses=(0.1, 0.1), lengths=(0.5,)), "as many rod lengths"),
        (lambda: CartPendulum(masses=(), lengths=()), "at least one"),
        (lambda: CartPendulum(masses=(0.1, -0.1), lengths=(0.5, 0.5)), "rod 2's mass"),
        (lambda: Acrobot(lc2=0.0), "lc2 must be a positive"),
        (lambda: Acrobot(actuated=2), "actuated must be 0"),
        (lambda: Pendulum(g=float("nan")), "g must be a positive"),
    ],
)
def test_bad_parameters_are_refused_with_the_name_to_fix(build, match):
    with pytest.raises(ConfigError, match=match):
        build()
