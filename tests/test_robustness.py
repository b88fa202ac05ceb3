"""Plant != model, disturbances, and failure handling inside the compiled control step."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import Recorder, converged_info

from swingup import CartDoublePendulum, ConfigError, Discretization
from swingup.app import build_plant, get_preset
from swingup.app.config import Config, apply_overrides
from swingup.control import DDPController
from swingup.control.mpc import StepInfo
from swingup.costs import TrackingCost
from swingup.plant import Friction, Plant, serial_chain_damping
from swingup.problem import Problem
from swingup.sim import simulate, simulate_timed
from swingup.solvers.ddp import DDPSettings
from swingup.status import Status

DT = 0.1
A_DI = jnp.array([[1.0, DT], [0.0, 1.0]])
B_DI = jnp.array([[0.0], [DT]])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Mass:
    """A 1 kg mass, x = (position, velocity), exact zero-order-hold step of ``DT``."""

    dt: float = DT
    state_dim: int = dataclasses.field(default=2, metadata=dict(static=True))
    control_dim: int = dataclasses.field(default=1, metadata=dict(static=True))

    def step(self, x, u):
        return A_DI @ x + B_DI @ u


def _seen_states(controller, plant, x0, steps, key):
    """States the controller saw, via a scan that keeps the recorder's state."""

    def tick(carry, _):
        x, pstate = carry
        y = plant.observe(x, pstate)
        u, _, _ = controller.step(y, None)
        return (plant.dynamics.step(x, plant.force(u, pstate)), plant.advance(pstate)), y

    _, ys = jax.lax.scan(tick, (x0, plant.init(key)), None, length=steps)
    return ys


def test_noise_free_plant_reproduces_the_bare_discretization_exactly():
    system = Mass()
    ctrl = Recorder(force=0.7)
    x0 = jnp.array([1.0, -0.5])
    key = jax.random.key(4)
    bare = simulate(ctrl, system, x0, 30, key)
    wrapped = simulate(ctrl, Plant(system), x0, 30, key)
    np.testing.assert_array_equal(bare.states, wrapped.states)
    timed = simulate_timed(ctrl, Plant(system), x0, 30, key)
    np.testing.assert_allclose(timed.states, bare.states, rtol=1e-12, atol=1e-12)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Damper:
    """A controller that pushes against what it sees: u = -(y_0 + y_1)."""

    def init(self, x0, key):
        return jnp.zeros(())

    def step(self, y, state):
        return -jnp.sum(y, keepdims=True), state, converged_info()


def test_the_timed_loop_sees_and_suffers_the_disturbances_the_scan_does():
    """``simulate_timed`` runs the plant as its own start and tick programs: the same
    observations (measurement noise), forces (limit, force noise, impulses) and states as
    ``simulate``'s scan, from the same keys."""
    plant = Plant(
        Mass(),
        u_max=0.8,
        measurement_noise=jnp.array([0.05, 0.2]),
        force_noise=0.3,
        impulse=2.0,
        impulse_step=3,
        impulse_period=7,
    )
    x0, key = jnp.array([1.0, -0.5]), jax.random.key(6)
    scanned = jax.jit(simulate, static_argnums=3)(Damper(), plant, x0, 25, key)
    timed = simulate_timed(Damper(), plant, x0, 25, key)
    np.testing.assert_allclose(timed.controls, scanned.controls, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(timed.states, scanned.states, rtol=1e-12, atol=1e-12)
    quiet = simulate(Damper(), Plant(Mass()), x0, 25, key)
    assert not np.allclose(timed.states, quiet.states, atol=1e-3)  # the disturbances acted


def test_measurement_noise_has_the_requested_spread_and_is_reproducible():
    sigma = jnp.array([0.01, 0.5])
    plant = Plant(Mass(), measurement_noise=sigma)
    x0 = jnp.array([1.0, 0.0])  # at rest, no force: the true state stays x0
    ys = _seen_states(Recorder(), plant, x0, 4000, jax.random.key(0))
    np.testing.assert_allclose(np.std(ys - x0, axis=0), sigma, rtol=0.05)
    assert np.all(np.abs(np.mean(ys - x0, axis=0)) < 4 * np.asarray(sigma) / np.sqrt(4000))
    again = _seen_states(Recorder(), plant, x0, 4000, jax.random.key(0))
    np.testing.assert_array_equal(ys, again)
    other = _seen_states(Recorder(), plant, x0, 4000, jax.random.key(1))
    assert not np.allclose(ys, other)


def test_actuator_limit_force_noise_and_impulse_on_a_mass():
    """x = (position, velocity) of a 1 kg mass: velocity changes by f dt per step."""
    mass = Mass()
    # saturation: command 50 N, limit 3 N -> dv = 0.3 m/s per step
    sat = simulate(
        Recorder(force=50.0), Plant(mass, u_max=3.0), jnp.zeros(2), 10, jax.random.key(0)
    )
    np.testing.assert_allclose(np.diff(sat.states[:, 1]), 3.0 * DT, rtol=1e-12)
    assert np.all(np.asarray(sat.controls) == 50.0)  # the command is recorded, not the force
    # a 2 N s impulse at step 4, repeated every 3 steps: dv = 2 m/s at steps 4, 7
    kick = Plant(mass, impulse=2.0, impulse_step=4, impulse_period=3)
    out = simulate(Recorder(), kick, jnp.zeros(2), 9, jax.random.key(0))
    dv = np.diff(np.asarray(out.states[:, 1]))
    np.testing.assert_allclose(dv, [0, 0, 0, 0, 2, 0, 0, 2, 0], atol=1e-12)
    # white force noise: velocity increments have std sigma * dt
    noisy = Plant(mass, force_noise=4.0)
    out = simulate(Recorder(), noisy, jnp.zeros(2), 3000, jax.random.key(1))
    assert np.std(np.diff(np.asarray(out.states[:, 1]))) == pytest.approx(4.0 * DT, rel=0.05)


def test_plant_config_scales_parameters_and_is_recorded():
    config = apply_overrides(
        get_preset("default"),
        {"plant.scale": "1.2,0.8,1.1,0.9,1.05", "plant.measurement_noise": [0.01] * 6},
    )
    plant = build_plant(config)
    system = plant.dynamics.system
    assert (system.m0, system.m1, system.m2) == pytest.approx((1.2, 0.08, 0.11))
    assert (system.L1, system.L2) == pytest.approx((0.45, 0.525))
    assert plant.dynamics.substeps == 10 and plant.dynamics.integrator == "rk4"
    saved = config.to_dict()["plant"]
    assert saved["scale"] == [1.2, 0.8, 1.1, 0.9, 1.05] and saved["measurement_noise"] == [0.01] * 6
    assert apply_overrides(Config(), config.to_dict()).plant == config.plant
    friction = build_plant(apply_overrides(config, {"plant.friction_cart": 0.5}))
    assert isinstance(friction.dynamics.system, Friction)


def test_friction_dissipates_energy_and_vanishes_at_zero():
    model = CartDoublePendulum()
    B = serial_chain_damping(0.5, [0.02, 0.01])
    assert np.all(np.linalg.eigvalsh(np.asarray(B)) >= -1e-15)
    np.testing.assert_allclose(
        B, [[0.5, 0.0, 0.0], [0.0, 0.03, -0.01], [0.0, -0.01, 0.01]], rtol=1e-12
    )
    x = jnp.array([0.1, 0.4, 2.0, -1.5, 2.5, 3.0])
    step = Discretization(Friction(model, B), 0.05, "rk4", 2)

    @jax.jit
    def check(x):
        undamped = Friction(model, jnp.zeros((3, 3))).ode(x, 0.3) - model.ode(x, 0.3)
        power = jax.grad(model.energy)(x) @ Friction(model, B).ode(x, 0.0)  # dE/dt at u = 0
        xs = jax.lax.scan(lambda z, _: (step.step(z, jnp.zeros(1)),) * 2, x, None, length=40)[1]
        return undamped, power, jax.vmap(model.energy)(xs[::10])

    undamped, power, energies = check(x)
    np.testing.assert_allclose(undamped, 0.0, atol=1e-12)
    qd = x[jnp.array([1, 3, 5])]
    assert float(power) == pytest.approx(-float(qd @ B @ qd), rel=1e-9)  # dE/dt = -qd^T B qd
    e = np.asarray(energies)
    assert np.all(np.diff(e) < 0) and e[-1] < 0.9 * float(model.energy(x))


# --- failure handling inside the compiled step -------------------------------------------


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BlowsUp(Mass):
    """The mass, but its step is NaN beyond |position| > 5."""

    def step(self, x, u):
        nxt = A_DI @ x + B_DI @ u
        return jnp.where(jnp.abs(x[0]) > 5.0, jnp.nan, nxt)


def _controller(system, R=0.1, u_max=2.0, **settings):
    cost = TrackingCost(
        Q=jnp.array([1.0, 0.1]), R=R, terminal_scale=10.0, target=jnp.zeros(2), angle_indices=()
    )
    problem = Problem(system, cost, 10, u_max)
    return DDPController(problem, DDPSettings(max_iterations=20, **settings), init_scale=0.5)


STEP = jax.jit(lambda c, x, s: c.step(x, s))


@pytest.mark.parametrize(
    "case, controller, x, status, fallback",
    [
        ("nan rollout", _controller(BlowsUp()), [9.0, 0.0], Status.DIVERGED, True),
        (
            "singular Q_uu",
            _controller(Mass(), R=-5.0, mu_max=1e-3),
            [1.0, 0.0],
            Status.BACKWARD_PASS_FAILED,
            False,
        ),
        (
            "failed line search",
            _controller(Mass(), accept_ratio=1e9, mu_max=1e-3),
            [1.0, 0.0],
            Status.LINE_SEARCH_FAILED,
            False,
        ),
        ("nan measurement", _controller(Mass()), [math.nan, 0.0], None, True),
    ],
)
def test_solver_failures_are_reported_and_answered_safely(case, controller, x, status, fallback):
    x0 = jnp.array([1.0, 0.0])
    state = controller.init(x0, jax.random.key(0))
    u_good, state, info = STEP(controller, x0, state)
    assert not bool(info.fallback)
    previous = state.us
    u, new, info = STEP(controller, jnp.array(x), state)
    if status is not None:
        assert Status(int(info.status)) == status, case
    assert bool(info.fallback) == fallback, case
    assert bool(jnp.all(jnp.isfinite(u))) and float(jnp.max(jnp.abs(u))) <= 2.0
    assert all(bool(jnp.all(jnp.isfinite(a))) for a in (new.us, new.xs, new.K))
    if fallback:  # the last good plan, shifted, is applied
        np.testing.assert_allclose(u, previous[0])


def test_closed_loop_never_feeds_nan_to_the_plant():
    """The plant blows up the model's predictions beyond |p| > 5 -- every solve diverges
    there -- yet every control applied is finite."""
    controller = _controller(BlowsUp())
    out = jax.jit(simulate, static_argnums=3)(
        controller,
        Plant(Mass(), impulse=60.0),
        jnp.array([0.0, 0.0]),
        30,
        jax.random.key(0),
    )
    assert np.all(np.isfinite(np.asarray(out.controls)))
    assert int(np.sum(np.asarray(out.info.status) == Status.DIVERGED)) > 0
    assert int(np.sum(np.asarray(out.info.fallback))) > 0


def test_a_model_that_never_rolls_out_gets_zero_force_not_its_random_first_guess():
    """From |p| > 5 on, the model is NaN: the random first plan never had finite states,
    so it is not a last good plan to fall back on, and the step applies zero force."""
    controller = _controller(BlowsUp())
    x0 = jnp.array([9.0, 0.0])
    state = controller.init(x0, jax.random.key(0))
    assert not bool(jnp.all(jnp.isfinite(state.xs))) and bool(jnp.any(state.us != 0))
    for _ in range(3):
        u, state, info = STEP(controller, x0, state)
        assert float(u[0]) == 0.0 and bool(info.fallback)
        assert Status(int(info.status)) == Status.DIVERGED


def test_a_plain_class_system_gets_a_clear_error_from_the_compiled_step():
    from swingup.control.realtime import CompiledStep

    class Plain:  # not a pytree: an opaque leaf
        state_dim, control_dim = 2, 1

        def step(self, x, u):
            return x + 0.1 * jnp.array([x[1], u[0]])

    controller = _controller(Plain())
    with pytest.raises(ConfigError, match="Plain is a leaf: register the class as a pytree"):
        CompiledStep(controller, jnp.zeros(2), jax.random.key(0))


# --- long horizons ------------------------------------------------------------------------


def _long_horizon_solve(horizon: int, controller: str, iterations: int):
    from swingup.app import build_problem
    from swingup.app.build import ddp_settings
    from swingup.solvers import ddp

    config = apply_overrides(
        get_preset("default"), {"horizon": horizon, "ddp.max_iterations": iterations}
    )
    problem = build_problem(config)
    settings = ddp_settings(config, second_order=controller == "ddp")
    x0 = jnp.array([0.0, 0.0, jnp.pi, 0.0, jnp.pi, 0.0])
    us0 = jax.random.uniform(jax.random.key(0), (horizon, 1), minval=-1.0, maxval=1.0)
    return jax.jit(lambda x, u: ddp.solve(problem, x, u, settings))(x0, us0)


def _assert_healthy(sol):
    cost = np.asarray(sol.history.cost)
    cost = cost[np.isfinite(cost)]
    assert cost.size == int(sol.iterations)
    assert np.all(np.diff(cost) <= 1e-9 * cost[:-1])  # every iteration keeps or lowers J
    assert np.all(np.isfinite(np.asarray(sol.xs))) and np.all(np.isfinite(np.asarray(sol.K)))
    assert float(jnp.max(jnp.abs(sol.us))) <= 30.0 + 1e-9


def test_ilqr_at_horizon_200_runs_without_numerical_failure():
    sol = _long_horizon_solve(200, "ilqr", 40)
    assert Status(int(sol.status)) == Status.MAX_ITERATIONS
    _assert_healthy(sol)
    assert float(sol.history.cost[-1]) < 0.9 * float(sol.history.cost[0])


@pytest.mark.slow
@pytest.mark.parametrize("horizon", [200, 500])
def test_ddp_converges_at_long_horizons(horizon):
    """The paper's backward pass broke down at large horizons; ours converges from the
    hanging state with a random initial plan (measured: H = 200 in 400 iterations, H = 500
    in 277), every state finite, and the plan swings both rods up."""
    sol = _long_horizon_solve(horizon, "ddp", 1000)
    assert Status(int(sol.status)) == Status.CONVERGED
    _assert_healthy(sol)
    top = np.cos(np.asarray(sol.xs[-1])[[2, 4]])
    assert np.all(top > 0.95)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Feedback:
    """u = -k x for the mass (a stable closed loop), same interface as the MPC."""

    k: jax.Array

    def init(self, x0, key):
        return jnp.zeros(())

    def step(self, x, state):
        info = StepInfo(jnp.nan, jnp.asarray(0), jnp.asarray(Status.CONVERGED), False, jnp.nan)
        return -(self.k @ x)[None], state, info


def test_long_run_in_chunks_matches_simulate_and_compiles_once():
    from swingup.sim import simulate_long

    ctrl = Feedback(jnp.array([2.0, 3.0]))
    plant = Plant(Mass(), measurement_noise=jnp.array([0.01, 0.02]), force_noise=0.5)
    x0, key = jnp.array([1.0, 0.0]), jax.random.key(2)
    long = simulate_long(ctrl, plant, x0, 60, key, chunk=20)
    ref = simulate(ctrl, plant, x0, 60, key)
    np.testing.assert_allclose(long.final_state, ref.states[-1], rtol=1e-12, atol=1e-12)
    assert long.traces == 1 and long.steps == 60 and len(long.rss_mb) == 3
    assert long.max_abs_u == pytest.approx(float(jnp.max(jnp.abs(ref.controls))))
    assert long.nonfinite_controls == long.nonfinite_states == long.fallback_steps == 0
    assert int(long.status_counts[Status.CONVERGED]) == 60


@pytest.mark.slow
def test_20000_step_closed_loop_compiles_once_stays_finite_and_does_not_grow():
    """The default preset (iLQR) swings up and holds for 20 000 steps (1000 s) under
    measurement noise 0.01 and 1 N force noise; benchmarks/ROBUSTNESS.md has 100 000."""
    from swingup.app import build_controller
    from swingup.sim import simulate_long

    config = apply_overrides(
        get_preset("default"),
        {"controller": "ilqr", "plant.measurement_noise": [0.01] * 6, "plant.force_noise": 1.0},
    )
    x0 = jnp.array([0.0, 0.0, jnp.pi, 0.0, jnp.pi, 0.0])
    run = simulate_long(
        build_controller(config), build_plant(config), x0, 20_000, jax.random.key(0), chunk=1000
    )
    assert run.traces == 1 and run.steps == 20_000
    assert run.nonfinite_controls == run.nonfinite_states == 0
    assert run.max_abs_u <= 30.0
    assert run.rss_mb[-1] - run.rss_mb[1] < 20.0  # MB, after the first chunk's warm-up
    final = np.asarray(run.final_state)
    assert np.all(np.cos(final[[2, 4]]) > 0.98) and abs(final[0]) < 0.2  # still up


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ModelFeedback(Feedback):
    """``Feedback`` with a model (``problem.dynamics``), as the observer needs."""

    problem: Problem = None


def test_observer_passes_a_perfect_measurement_and_filters_noise():
    from swingup.control import Observed

    ctrl = ModelFeedback(jnp.array([2.0, 3.0]), Problem(Mass(), None, 1))
    x0, key = jnp.array([1.0, 0.0]), jax.random.key(0)
    run = jax.jit(simulate, static_argnums=3)
    clean = run(ctrl, Mass(), x0, 40, key)
    observed = run(Observed(ctrl, 0.3), Mass(), x0, 40, key)  # model = plant, no noise
    np.testing.assert_allclose(observed.states, clean.states, rtol=1e-12, atol=1e-12)
    noisy = Plant(Mass(), measurement_noise=jnp.array([0.05, 0.05]))
    raw = run(ctrl, noisy, x0, 2000, key)
    filtered = run(Observed(ctrl, 0.3), noisy, x0, 2000, key)
    # the force noise drops ~3x (measured 0.195 -> 0.067 N), the velocity jitter ~25 %
    assert float(jnp.std(filtered.controls[100:])) < 0.5 * float(jnp.std(raw.controls[100:]))
    assert float(jnp.std(filtered.states[100:, 1])) < 0.85 * float(jnp.std(raw.states[100:, 1]))
    with pytest.raises(ConfigError, match="observer gain"):
        Observed(ctrl, 0.0)


def test_kalman_observer_is_exact_without_noise_and_reaches_the_riccati_covariance():
    import scipy.linalg

    from swingup.control import KalmanObserved

    ctrl = ModelFeedback(jnp.array([2.0, 3.0]), Problem(Mass(), None, 1))
    x0, key = jnp.array([1.0, 0.0]), jax.random.key(0)
    sigma, process = np.array([0.05, 0.05]), np.array([1e-3, 2e-3])
    kalman = KalmanObserved(ctrl, jnp.asarray(sigma), jnp.asarray(process))
    run = jax.jit(simulate, static_argnums=3)
    clean = run(ctrl, Mass(), x0, 40, key)
    np.testing.assert_allclose(run(kalman, Mass(), x0, 40, key).states, clean.states, atol=1e-12)
    timed = simulate_timed(kalman, Mass(), x0, 40, key)  # jit(...).lower sees placeholders
    np.testing.assert_allclose(timed.states, clean.states, atol=1e-12)
    # the filter's covariance converges to the fixed point of the discrete Riccati equation
    step, state = jax.jit(kalman.step), kalman.init(x0, key)
    for _ in range(400):
        _, state, _ = step(x0, state)
    V, W = np.diag(sigma**2), np.diag(process**2)
    predicted = scipy.linalg.solve_discrete_are(np.asarray(A_DI).T, np.eye(2), W, V)
    posterior = predicted - predicted @ np.linalg.solve(predicted + V, predicted)
    np.testing.assert_allclose(state.covariance, posterior, rtol=1e-8)
    # and it filters: the sensor noise reaching the force drops far more than 2x
    noisy = Plant(Mass(), measurement_noise=jnp.asarray(sigma))
    raw = run(ctrl, noisy, x0, 2000, key)
    filtered = run(kalman, noisy, x0, 2000, key)
    assert float(jnp.std(filtered.controls[100:])) < 0.3 * float(jnp.std(raw.controls[100:]))
    with pytest.raises(ConfigError, match="measurement_noise must be > 0"):
        KalmanObserved(ctrl, jnp.array([0.05, 0.0]), jnp.asarray(process))
    with pytest.raises(ConfigError, match="needs 2 values"):
        KalmanObserved(ctrl, jnp.array([0.05]), jnp.asarray(process))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Exciter:
    """Open-loop excitation u_k = 3 sin(0.7 k) N; carries a model for the observer."""

    problem: Problem

    def init(self, x0, key):
        return jnp.asarray(0)

    def step(self, x, k):
        info = StepInfo(jnp.nan, jnp.asarray(0), jnp.asarray(Status.CONVERGED), False, jnp.nan)
        return 3.0 * jnp.sin(0.7 * k) * jnp.ones(1), k + 1, info


def test_kalman_observer_identifies_mismatched_parameters():
    from swingup.control import KalmanObserved

    model = Discretization(CartDoublePendulum(), 0.05, "rk4", 2)
    plant = Discretization(CartDoublePendulum(m0=1.3, L1=0.6), 0.05, "rk4", 2)
    kalman = KalmanObserved(
        Exciter(Problem(model, None, 1)),
        jnp.full(6, 1e-4),
        jnp.full(6, 1e-4),
        parameters=("m0", "L1"),
    )
    step, plant_step = jax.jit(kalman.step), jax.jit(plant.step)
    x = jnp.array([0.0, 0.0, 2.5, 0.0, 3.0, 0.0])
    state = kalman.init(x, jax.random.key(0))
    for _ in range(150):
        u, state, _ = step(x, state)
        x = plant_step(x, u)
    np.testing.assert_allclose(jnp.exp(state.parameters), [1.3, 1.2], rtol=0.02)
    with pytest.raises(ConfigError, match="cannot estimate parameter 'mass'"):
        KalmanObserved(kalman.controller, jnp.ones(6), jnp.ones(6), parameters=("mass",))
