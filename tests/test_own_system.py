"""A system written by a user, as the README shows it, gets the task, metrics, a sweep of
random starts, figures and an animation from swingup without writing any of them."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import swingup
from swingup.app.animation import write_animation
from swingup.app.plots import plot_phase, plot_states


def pendulum(x, u):  # a torque-limited pendulum, theta from upright, |torque| <= 2 N m
    return jnp.array([x[1], 15.0 * jnp.sin(x[0]) + 3.0 * u[0]])


def rod(x):  # the drawing: the pivot and the rod's tip, 1 m away
    return jnp.array([[0.0, 0.0], [jnp.sin(x[0]), jnp.cos(x[0])]])


def cost(x, u):
    return 10 * (1 - jnp.cos(x[0])) + 0.1 * x[1] ** 2 + 0.01 * u[0] ** 2


@pytest.fixture(scope="module")
def own():
    system = swingup.System(pendulum, 2, 1, angle_indices=(0,), points_fn=rod)
    model = swingup.Discretization(system, dt=0.05)
    problem = swingup.Problem(model, cost, horizon=40, u_max=2.0)
    settings = swingup.DDPSettings(second_order=False, max_iterations=20)
    return system, model, swingup.DDPController(problem, settings, init_scale=0.5)


def test_its_task_is_upright_from_hanging(own):
    system, _, _ = own
    task = system.task
    assert task.goal == (0.0, 0.0) and task.hanging == (np.pi, 0.0)
    assert task.weights == (1.0, 0.1) and task.cart_index is None
    assert float(task.goal_error(jnp.array([2 * np.pi + 0.1, 0.0]))) == pytest.approx(0.1)


def test_a_sweep_metrics_figures_and_an_animation_come_for_free(own, tmp_path):
    system, model, controller = own
    result = swingup.evaluate(controller, model, system.task, episodes=6, steps=160, seed=2)
    assert result.summary["successes"] == 6, result.summary
    assert result.summary["max_abs_u"] <= 2.0 + 1e-12 and result.summary["nan_controls"] == 0
    lo, hi = result.summary["interval"]
    assert lo < 1.0 == hi
    states, controls = result.episodes.states[0], result.episodes.controls[0]
    metrics = swingup.episode_metrics(states, controls, 0.05, task=system.task)
    assert metrics["goal_reached"] and metrics["stayed_at_goal"]
    t = np.arange(states.shape[0]) * 0.05
    fig = plot_states(t, states, controls, system=system, task=system.task)
    assert len([ax for ax in fig.axes if ax.get_visible()]) == 4  # 2 states, u, goal error
    runs = {"ilqr": (result.episodes.states, result.episodes.controls, 0)}
    assert plot_phase(runs, system=system).axes
    gif = write_animation(tmp_path / "own.gif", system, states, controls, 0.05, stride=20)
    assert gif.stat().st_size > 1000
