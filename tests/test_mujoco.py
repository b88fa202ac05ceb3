"""The MuJoCo plant: the generated MJCF is swingup's mechanism, and MuJoCo's integrator
agrees with swingup's to integrator accuracy.

Cross-check figure: both sides run the same integrator (classical RK4, or semi-implicit
Euler) at 5 ms on the same equations, so over 3 s (60 control steps of 50 ms, random
forces of 5 N standard deviation) from four states (hanging, near upright, two fast
tumbling states) the states agree to 1e-8 (measured: about 1e-11 for RK4 and 5e-11 for
semi-implicit Euler; the chaotic tumbling states amplify round-off the most).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from conftest import HEAVY_PARAMS, Recorder, random_states  # noqa: E402

from swingup import CartDoublePendulum, ConfigError, Discretization  # noqa: E402
from swingup.mujoco import (  # noqa: E402
    MuJoCoPlant,
    chain_mjcf,
    from_mujoco,
    to_mujoco,
)
from swingup.systems.acrobot import Acrobot  # noqa: E402
from swingup.systems.cart_pendulum import CartPendulum  # noqa: E402
from swingup.systems.pendubot import Pendubot  # noqa: E402
from swingup.systems.pendulum import Pendulum  # noqa: E402

CROSS_CHECK_TOLERANCE = 1e-8
STARTS = np.array(
    [
        [0.0, 0.0, np.pi, 0.0, np.pi, 0.0],
        [0.1, 0.0, 0.05, 0.0, -0.03, 0.0],
        [0.3, -1.0, 2.0, 6.0, -1.0, -7.0],
        [-0.5, 2.0, -2.5, -4.0, 1.5, 8.0],
    ]
)


@pytest.fixture(scope="module", params=["paper", "heavy"])
def system(request) -> CartDoublePendulum:
    return CartDoublePendulum() if request.param == "paper" else CartDoublePendulum(**HEAVY_PARAMS)


def test_mjcf_has_uniform_rods_with_explicit_inertia_and_no_contacts(system):
    model = mujoco.MjModel.from_xml_string(chain_mjcf(system, 0.002))
    cart, rod1, rod2 = (model.body(name).id for name in ("cart", "rod1", "rod2"))
    masses = model.body_mass[[cart, rod1, rod2]]
    np.testing.assert_allclose(masses, [system.m0, system.m1, system.m2])
    for body, m, L in ((rod1, system.m1, system.L1), (rod2, system.m2, system.L2)):
        np.testing.assert_allclose(model.body_ipos[body], [0, 0, L / 2])
        np.testing.assert_allclose(model.body_inertia[body][:2], m * L**2 / 12)
    np.testing.assert_allclose(model.body_pos[rod2], [0, 0, system.L1])
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert not model.jnt_limited.any() and not model.dof_damping.any()
    assert model.opt.timestep == 0.002 and model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4


def test_state_conversion_round_trips_and_makes_the_second_hinge_relative(rng):
    x = random_states(rng, 1)[0]
    qpos, qvel = to_mujoco(CartDoublePendulum(), x)
    assert qpos[2] == pytest.approx(x[4] - x[2]) and qvel[2] == pytest.approx(x[5] - x[3])
    np.testing.assert_allclose(from_mujoco(CartDoublePendulum(), qpos, qvel), x, rtol=0, atol=1e-15)


def test_mujoco_accelerations_equal_the_model_ode(system, rng):
    plant = MuJoCoPlant.from_system(system, dt=0.05, substeps=10)
    for x in random_states(rng, 20):
        u = rng.normal(0.0, 10.0)
        plant.data.qpos[:], plant.data.qvel[:] = to_mujoco(system, x)
        plant.data.ctrl[0] = u
        mujoco.mj_forward(plant.model, plant.data)
        f = np.asarray(system.ode(jnp.asarray(x), u))
        expected = [f[1], f[3], f[5] - f[3]]  # MuJoCo's third acceleration is relative
        np.testing.assert_allclose(plant.data.qacc, expected, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("integrator", ["rk4", "semi_implicit_euler"])
def test_mujoco_and_swingup_trajectories_agree_to_integrator_accuracy(system, integrator):
    """3 s of random forces from four states, 5 ms steps on both sides: RK4, and
    semi-implicit Euler (MuJoCo's "Euler")."""
    plant = MuJoCoPlant.from_system(system, dt=0.05, substeps=10, integrator=integrator)
    ours = jax.jit(Discretization(system, 0.05, integrator, 10).step)
    forces = np.random.default_rng(7).normal(0.0, 5.0, (len(STARTS), 60, 1))
    worst = 0.0
    for x0, us in zip(STARTS, forces, strict=True):
        a, b = x0.copy(), jnp.asarray(x0)
        for u in us:
            a, b = plant.step_numpy(a, u), ours(b, jnp.asarray(u))
            worst = max(worst, float(np.max(np.abs(a - np.asarray(b)))))
    assert worst < CROSS_CHECK_TOLERANCE, f"largest state difference {worst:.2e}"


OTHER_SYSTEMS = {
    "cart-pole": CartPendulum(masses=(0.2,), lengths=(0.6,)),
    "cart triple pendulum": CartPendulum(masses=(0.1, 0.1, 0.1), lengths=(0.4, 0.4, 0.4)),
    "acrobot": Acrobot(),
    "pendubot": Pendubot(),
    "pendulum": Pendulum(),
}


@pytest.mark.parametrize("name", OTHER_SYSTEMS)
def test_every_systems_mujoco_plant_agrees_with_its_model(name):
    """Each system's generated MJCF under 3 s of random inputs, from hanging and from a
    tumbling state, RK4 at 5 ms on both sides: the states agree to 1e-8."""
    system = OTHER_SYSTEMS[name]
    plant = MuJoCoPlant.from_system(system, dt=0.05, substeps=10)
    assert plant.state_dim == system.state_dim
    ours = jax.jit(Discretization(system, 0.05, "rk4", 10).step)
    rng = np.random.default_rng(8)
    hanging = np.zeros(system.state_dim)
    hanging[list(system.angle_indices)[:1]] = np.pi
    tumbling = rng.normal(0.0, 2.0, system.state_dim)
    worst = 0.0
    for x0 in (hanging, tumbling):
        a, b = x0.copy(), jnp.asarray(x0)
        for u in rng.normal(0.0, 2.0, (60, 1)):
            a, b = plant.step_numpy(a, u), ours(b, jnp.asarray(u))
            worst = max(worst, float(np.max(np.abs(a - np.asarray(b)))))
    assert worst < CROSS_CHECK_TOLERANCE, f"largest state difference {worst:.2e}"


@pytest.mark.parametrize("name", OTHER_SYSTEMS)
def test_state_conversion_round_trips_for_every_system(name):
    system = OTHER_SYSTEMS[name]
    x = np.random.default_rng(9).normal(size=system.state_dim)
    np.testing.assert_allclose(from_mujoco(system, *to_mujoco(system, x)), x, atol=1e-15)


def test_plant_step_works_under_jit_and_matches_the_host_step(system):
    plant = MuJoCoPlant.from_system(system, dt=0.05, substeps=10)
    x, u = jnp.asarray(STARTS[2]), jnp.array([3.0])
    jitted = jax.jit(lambda p, x, u: p.step(x, u))(plant, x, u)
    np.testing.assert_array_equal(np.asarray(jitted), plant.step_numpy(np.asarray(x), [3.0]))


def test_the_timed_loop_steps_the_simulator_once_per_control_step():
    """``simulate_timed`` compiles the plant's programs ahead, beside the controller's,
    but never runs them: MuJoCo (called back from the jitted tick) takes exactly one step
    per control step, each under the controller's command."""
    from swingup.plant import Plant
    from swingup.sim import simulate_timed

    simulator = MuJoCoPlant.gymnasium(0.05)
    commands = []
    host_step = simulator.step_numpy

    def counted(x, u):
        commands.append(float(np.reshape(u, -1)[0]))
        return host_step(x, u)

    object.__setattr__(simulator, "step_numpy", counted)
    simulate_timed(
        Recorder(force=3.0),
        Plant(simulator),
        jnp.array([0.0, 0.1, 0.0, 0, 0, 0]),
        3,
        jax.random.key(0),
    )
    assert commands == [3.0, 3.0, 3.0]


def test_gravity_typo_and_inexact_substeps_are_refused(system):
    with pytest.raises(ConfigError, match="gravity_typo"):
        MuJoCoPlant.from_system(CartDoublePendulum(gravity_typo=True))
    with pytest.raises(ConfigError, match="whole multiple"):
        MuJoCoPlant(chain_mjcf(system, 0.003), dt=0.05)


def test_gymnasium_double_pendulum_is_identified_from_its_file():
    pytest.importorskip("gymnasium")
    plant = MuJoCoPlant.gymnasium(dt=0.05)
    assert plant.substeps == 5 and plant.force_range == (-500.0, 500.0)
    model = plant.identified_system()
    capsule = np.pi * 0.045**2 * 0.6 + 4 / 3 * np.pi * 0.045**3  # m^3, density 1000 kg/m^3
    assert model.m1 == pytest.approx(1000 * capsule) and model.m2 == pytest.approx(model.m1)
    assert (model.L1, model.L2, model.g) == pytest.approx((0.6, 0.6, 9.81))
    # the actuator saturates at 500 N: a 10 kN command moves the cart as 500 N does
    x = np.array([0.0, 0.0, np.pi, 0.0, np.pi, 0.0])
    np.testing.assert_array_equal(plant.step_numpy(x, [1e4]), plant.step_numpy(x, [500.0]))


def test_mujoco_joint_damping_matches_swingup_friction():
    from swingup.plant import Friction, serial_chain_damping

    system = CartDoublePendulum()
    damping = (0.3, 0.02, 0.01)
    plant = MuJoCoPlant.from_system(system, 0.05, 10, damping=damping)
    ours = Discretization(
        Friction(system, serial_chain_damping(0.3, [0.02, 0.01])), 0.05, "rk4", 10
    )
    step = jax.jit(ours.step)
    a, b = STARTS[2].copy(), jnp.asarray(STARTS[2])
    for _ in range(20):
        a, b = plant.step_numpy(a, [2.0]), step(b, jnp.array([2.0]))
    np.testing.assert_allclose(a, np.asarray(b), rtol=0, atol=CROSS_CHECK_TOLERANCE)


def test_plant_engine_mujoco_runs_the_same_closed_loop_as_swingup():
    """``run`` (as ``swingup run --plant mujoco``): the paper preset, 15 steps, an RK4 plant
    of 10 substeps on both engines."""
    from swingup.app import get_preset
    from swingup.app.config import apply_overrides
    from swingup.app.runner import run

    base = apply_overrides(
        get_preset("paper"), {"steps": 15, "plant.integrator": "rk4", "plant.substeps": 10}
    )
    ours = run(base)
    theirs = run(apply_overrides(base, {"plant.engine": "mujoco"}))
    assert theirs.config.to_dict()["plant"]["engine"] == "mujoco"
    np.testing.assert_allclose(theirs.trajectory.states, ours.trajectory.states, rtol=0, atol=1e-7)


def test_engine_settings_that_cannot_apply_are_refused(monkeypatch):
    from swingup.app import build_plant, get_preset
    from swingup.app.config import apply_overrides, validate

    config = get_preset("default")
    with pytest.raises(ConfigError, match="unknown plant.engine 'bullet'"):
        validate(apply_overrides(config, {"plant.engine": "bullet"}))
    with pytest.raises(ConfigError, match="no 'euler' integrator"):
        build_plant(
            apply_overrides(config, {"plant.engine": "mujoco", "plant.integrator": "euler"})
        )
    pytest.importorskip("gymnasium")
    gym_scaled = {"plant.engine": "mujoco-gym", "plant.scale": "1.2,1,1,1,1"}
    with pytest.raises(ConfigError, match="plant.scale does not apply"):
        build_plant(apply_overrides(config, gym_scaled))
    monkeypatch.setitem(__import__("sys").modules, "mujoco", None)
    with pytest.raises(ConfigError, match=r"pip install 'swingup\[mujoco\]'"):
        build_plant(apply_overrides(config, {"plant.engine": "mujoco"}))


def test_gymnasium_preset_model_is_the_one_identified_from_the_file():
    pytest.importorskip("gymnasium")
    from swingup.app import build_model, build_plant, get_preset

    config = get_preset("gymnasium")
    identified = MuJoCoPlant.gymnasium().identified_system()
    for name in ("m0", "m1", "m2", "L1", "L2", "g"):
        assert getattr(build_model(config), name) == pytest.approx(getattr(identified, name))
    assert build_plant(config).dynamics.name == "mujoco-gym"


@pytest.mark.slow
def test_ilqr_with_the_identified_model_swings_up_gymnasiums_double_pendulum():
    """The figure quoted in the README: goal from hanging by step ~70, held, cart near 0."""
    pytest.importorskip("gymnasium")
    from swingup.app import get_preset
    from swingup.app.runner import run

    m = run(get_preset("gymnasium")).metrics
    assert m["stayed_at_goal"] and m["steps_to_goal"] < 100, m
    assert abs(m["final_cart_position"]) < 0.1 and m["max_abs_u"] <= 500.0


def test_cli_run_plant_flag_records_the_engine(tmp_path, monkeypatch):
    import json

    from typer.testing import CliRunner

    from swingup.app.cli import app

    monkeypatch.setenv("SWINGUP_CACHE_DIR", "")  # no persistent cache for the later tests
    out = tmp_path / "run"
    args = ["run", "--preset", "paper", "--steps", "3", "--plant", "mujoco", "--out", str(out)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert json.loads((out / "config.json").read_text())["plant"]["engine"] == "mujoco"
    res = CliRunner().invoke(app, ["run", "--plant", "bullet", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "unknown plant.engine 'bullet'" in res.output
