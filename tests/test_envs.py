"""The Gymnasium environments: API conformance (check_env) of every registered id, reward
and termination rules, rendering, and swingup controllers swinging the cart double
pendulum and the pendulum up through the observation loop."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from swingup import ConfigError  # noqa: E402
from swingup.app import build_controller, get_preset  # noqa: E402
from swingup.app.config import apply_overrides  # noqa: E402
from swingup.app.envs import ENV_ID, ENV_IDS, ControllerPolicy, SwingUpEnv  # noqa: E402
from swingup.app.presets import system_preset  # noqa: E402
from swingup.metrics import goal_error  # noqa: E402

HANGING = np.array([0.0, 0.0, np.pi, 0.0, np.pi, 0.0])
pytestmark = pytest.mark.filterwarnings(
    "ignore:.*(symmetric and normalized|infinity|non-interactive).*:UserWarning"
)


@pytest.fixture(scope="module")
def env():
    return gym.make(ENV_ID, render_mode="rgb_array")


@pytest.mark.parametrize("kwargs", [{}, {"sincos": True, "init": "random", "track_limit": 2.0}])
def test_check_env_passes(kwargs):
    check_env(gym.make(ENV_ID, render_mode="rgb_array", **kwargs).unwrapped)


def test_reset_starts_hanging_or_at_x0_and_seeds_random_starts():
    env = SwingUpEnv()
    obs, info = env.reset(seed=1)
    np.testing.assert_array_equal(obs, HANGING)
    assert info["goal_error"] == pytest.approx(np.sqrt(2) * np.pi) and not info["at_goal"]
    x0 = [0.1, 0.0, 0.05, 0.0, -0.05, 0.0]
    np.testing.assert_array_equal(env.reset(options={"x0": x0})[0], x0)
    random = SwingUpEnv(init="random", sincos=True)
    first, second = random.reset(seed=3)[0], random.reset(seed=3)[0]
    np.testing.assert_array_equal(first, second)
    assert not np.array_equal(first, random.reset(seed=4)[0])
    assert first.shape == (8,) and np.hypot(first[2], first[3]) == pytest.approx(1.0)


def test_bad_reset_options_and_settings_get_one_line_errors():
    env = SwingUpEnv()
    with pytest.raises(ConfigError, match="6 finite numbers"):
        env.reset(options={"x0": [0.0, np.nan, 0, 0, 0, 0]})
    with pytest.raises(ConfigError, match="only one is 'x0'"):
        env.reset(options={"state": HANGING})
    with pytest.raises(ConfigError, match="finite u_max"):
        SwingUpEnv(config=get_preset("paper"))
    with pytest.raises(ConfigError, match="unknown init"):
        SwingUpEnv(init="upright")
    with pytest.raises(ConfigError, match="render_mode"):
        SwingUpEnv(render_mode="ansi")


def test_random_episode_rewards_goal_error_and_effort_and_truncates_at_the_time_limit():
    env = SwingUpEnv(time_limit=1.0, effort_weight=0.01)
    env.reset(seed=0)
    env.action_space.seed(0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        action = env.action_space.sample()
        obs, reward, terminated, truncated, info = env.step(action)
        expected = goal_error(obs) + 0.01 * float(action[0]) ** 2 * env.dt
        assert reward == pytest.approx(-float(expected), rel=1e-12)
        assert info["force"] == pytest.approx(float(action[0]))
        steps += 1
    assert truncated and not terminated and steps == 20 and info["time"] == pytest.approx(1.0)


def test_actions_are_clipped_to_the_force_limit():
    env = SwingUpEnv()
    env.reset(seed=0)
    info = env.step(np.array([1e4]))[4]
    assert info["force"] == env.u_max == 30.0


def test_leaving_the_track_terminates():
    env = SwingUpEnv(track_limit=0.05)
    env.reset(seed=0)
    for _ in range(20):
        obs, _, terminated, truncated, _ = env.step(np.array([30.0]))
        if terminated:
            break
    assert terminated and not truncated and obs[0] > 0.05


def test_rgb_array_and_human_rendering(env, monkeypatch):
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (360, 480, 3) and frame.dtype == np.uint8 and frame.std() > 0
    import matplotlib.pyplot as plt

    monkeypatch.setattr(plt, "pause", lambda interval: None)
    human = SwingUpEnv(render_mode="human")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        human.reset(seed=0)
        assert human.step(np.array([1.0]))[0].shape == (6,)
    human.close()


def test_a_swingup_controller_swings_the_environment_up():
    """The ten-line loop of the README: default iLQR (1.5 s horizon), 3 s from hanging."""
    config = apply_overrides(get_preset("default"), {"controller": "ilqr", "horizon": 30})
    env = gym.make(ENV_ID, config=config, time_limit=3.0)
    policy = ControllerPolicy(build_controller(config), seed=0)
    obs, info = env.reset(seed=0)
    errors = []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        errors.append(info["goal_error"])
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert info["at_goal"] and max(errors[-10:]) < 0.2, f"goal errors at the end {errors[-10:]}"


# -- every registered id --------------------------------------------------------------------
@pytest.fixture(scope="module", params=list(ENV_IDS))
def any_env(request):
    """(id, the environment made from it with rgb_array rendering, its system)."""
    env = gym.make(request.param, render_mode="rgb_array").unwrapped
    return request.param, env, env.system


def test_the_ids_cover_every_named_system_with_its_preset():
    from swingup.systems import SYSTEMS

    assert sorted(ENV_IDS.values()) == sorted(SYSTEMS) and ENV_IDS[ENV_ID] == "cart-double-pendulum"
    for env_id, system in ENV_IDS.items():
        env = gym.make(env_id).unwrapped
        assert env.config.system == system and env.config.preset == system_preset(system)


def test_every_id_passes_check_env(any_env):
    env_id, env, _ = any_env
    check_env(env)
    check_env(gym.make(env_id, render_mode="rgb_array", sincos=True, init="random").unwrapped)


def test_every_id_has_the_systems_shapes_hanging_start_and_input(any_env):
    env_id, env, system = any_env
    n, angles = system.state_dim, len(system.angle_indices)
    obs, info = env.reset(seed=0)
    assert obs.shape == (n,) == env.observation_space.shape
    np.testing.assert_array_equal(obs, system.task.hanging)
    assert env.action_space.shape == (1,) and env.action_space.high[0] == env.config.u_max
    key = "force" if system.base == "cart" else "torque"
    obs, reward, terminated, truncated, info = env.step(np.array([1e4]))
    assert obs.shape == (n,) and info[key] == env.u_max and not (terminated or truncated)
    assert ("torque" if key == "force" else "force") not in info
    features = gym.make(env_id, sincos=True).unwrapped
    obs = features.reset(seed=0)[0]
    assert obs.shape == (n + angles,) == features.observation_space.shape
    assert features.step(np.array([0.0]))[0].shape == (n + angles,)
    sin = np.asarray(system.angle_indices) + np.arange(angles)
    np.testing.assert_allclose(np.hypot(obs[sin], obs[sin + 1]), 1.0)


def test_every_id_starts_randomly_within_the_tasks_ranges(any_env):
    env_id, _, system = any_env
    task = system.task
    env = gym.make(env_id, init="random").unwrapped
    for seed in range(5):
        x = env.reset(seed=seed)[0]
        np.testing.assert_array_equal(x, task.random_start(np.random.default_rng(seed)))
        angles, rates = list(task.angle_indices), list(task.rate_indices)
        assert np.all(np.abs(x[angles]) <= np.pi) and np.all(np.abs(x[rates]) <= 2.0)
        others = [i for i in range(system.state_dim) if i not in angles + rates]
        if task.cart_index is not None:
            assert abs(x[task.cart_index]) <= 0.5
            others.remove(task.cart_index)
        np.testing.assert_array_equal(x[others], 0.0)


def test_every_id_rewards_minus_goal_error_and_effort_and_renders(any_env):
    _, env, system = any_env
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(3):
        action = env.action_space.sample()
        obs, reward, _, _, info = env.step(action)
        error = float(system.task.goal_error(obs))
        effort = env.effort_weight * float(action[0]) ** 2 * env.dt
        assert info["goal_error"] == pytest.approx(error, rel=1e-12)
        assert reward == pytest.approx(-(error + effort), rel=1e-12)
    frame = env.render()
    assert frame.shape == (360, 480, 3) and frame.dtype == np.uint8 and frame.std() > 0


def test_the_rail_and_the_settings_follow_the_system():
    assert gym.make("swingup/CartTriplePendulum-v0").unwrapped.track_limit == 0.8
    assert (
        gym.make("swingup/CartTriplePendulum-v0", track_limit=np.inf).unwrapped.track_limit is None
    )
    assert gym.make("swingup/Pendulum-v0").unwrapped.track_limit is None
    with pytest.raises(ConfigError, match="track_limit needs a cart"):
        gym.make("swingup/Pendulum-v0", track_limit=1.0)
    with pytest.raises(ConfigError, match="needs a config for it"):
        gym.make("swingup/Pendulum-v0", preset="default")
    with pytest.raises(ConfigError, match="2 finite numbers"):
        SwingUpEnv(system="pendulum").reset(options={"x0": HANGING})
    assert SwingUpEnv(config=get_preset("acrobot")).config.system == "acrobot"


def test_a_controller_policy_swings_the_pendulum_up():
    """The pendulum preset's iLQR, built from the environment's config, over 10 s."""
    config = apply_overrides(get_preset("pendulum"), {"controller": "ilqr"})
    env = gym.make("swingup/Pendulum-v0", config=config)
    policy = ControllerPolicy.for_env(env, seed=0)
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    assert truncated and not terminated and info["time"] == pytest.approx(10.0)
    assert info["goal_error"] < env.unwrapped.task.threshold and info["at_goal"]
    with pytest.raises(ConfigError, match="sincos=False"):
        ControllerPolicy.for_env(gym.make("swingup/Pendulum-v0", sincos=True))
