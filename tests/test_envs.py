"""The Gymnasium environment: API conformance (check_env), reward and termination rules,
rendering, and a swingup controller swinging it up through the observation loop."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from swingup import ConfigError  # noqa: E402
from swingup.app import build_controller, get_preset  # noqa: E402
from swingup.app.config import apply_overrides  # noqa: E402
from swingup.app.envs import ENV_ID, CartDoublePendulumEnv, ControllerPolicy  # noqa: E402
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
    env = CartDoublePendulumEnv()
    obs, info = env.reset(seed=1)
    np.testing.assert_array_equal(obs, HANGING)
    assert info["goal_error"] == pytest.approx(np.sqrt(2) * np.pi) and not info["at_goal"]
    x0 = [0.1, 0.0, 0.05, 0.0, -0.05, 0.0]
    np.testing.assert_array_equal(env.reset(options={"x0": x0})[0], x0)
    random = CartDoublePendulumEnv(init="random", sincos=True)
    first, second = random.reset(seed=3)[0], random.reset(seed=3)[0]
    np.testing.assert_array_equal(first, second)
    assert not np.array_equal(first, random.reset(seed=4)[0])
    assert first.shape == (8,) and np.hypot(first[2], first[3]) == pytest.approx(1.0)


def test_bad_reset_options_and_settings_get_one_line_errors():
    env = CartDoublePendulumEnv()
    with pytest.raises(ConfigError, match="6 finite numbers"):
        env.reset(options={"x0": [0.0, np.nan, 0, 0, 0, 0]})
    with pytest.raises(ConfigError, match="only one is 'x0'"):
        env.reset(options={"state": HANGING})
    with pytest.raises(ConfigError, match="finite u_max"):
        CartDoublePendulumEnv(config=get_preset("paper"))
    with pytest.raises(ConfigError, match="unknown init"):
        CartDoublePendulumEnv(init="upright")
    with pytest.raises(ConfigError, match="render_mode"):
        CartDoublePendulumEnv(render_mode="ansi")


def test_random_episode_rewards_goal_error_and_effort_and_truncates_at_the_time_limit():
    env = CartDoublePendulumEnv(time_limit=1.0, effort_weight=0.01)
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
    env = CartDoublePendulumEnv()
    env.reset(seed=0)
    info = env.step(np.array([1e4]))[4]
    assert info["force"] == env.u_max == 30.0


def test_leaving_the_track_terminates():
    env = CartDoublePendulumEnv(track_limit=0.05)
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
    human = CartDoublePendulumEnv(render_mode="human")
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
