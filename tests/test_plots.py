"""The figures: runs that ran away to non-finite states, and every system's panels, labels
and control unit."""

import dataclasses

import matplotlib
import numpy as np
import pytest

from swingup.app import plots
from swingup.systems import SYSTEMS
from swingup.task import Task

matplotlib.use("Agg")


def _runs(n_steps=30, runs=3, runaway=None):
    rng = np.random.default_rng(0)
    states = np.cumsum(rng.normal(0, 0.05, (runs, n_steps + 1, 6)), axis=1)
    controls = rng.normal(0, 1, (runs, n_steps, 1))
    if runaway is not None:
        states[runaway, 20:] = 1e199  # as a diverged MPPI closed loop of the paper preset
        states[runaway, 25:] = np.nan
    return states, controls


def test_finite_runs_drops_runaways_and_remaps_the_bold_run():
    states, controls = _runs(runaway=0)
    kept, note = plots.finite_runs({"MPPI": (states, controls, 2), "DDP": (*_runs(), 1)})
    assert kept["MPPI"][0].shape[0] == 2 and kept["MPPI"][2] == 1  # run 2 is now run 1
    np.testing.assert_array_equal(kept["MPPI"][0], states[1:])
    assert kept["DDP"][2] == 1 and note == "MPPI: 1 of 3 runs ran away (not finite), not drawn"
    kept, note = plots.finite_runs({"MPPI": (states, controls, 0)})  # the bold one ran away
    assert kept["MPPI"][2] == 0 and "bold: run 1 instead of the median run 0" in note
    kept, note = plots.finite_runs({"MPPI": (np.full((2, 5, 6), np.inf), np.zeros((2, 4, 1)), 0)})
    assert kept == {} and "2 of 2" in note


def test_figures_draw_with_a_runaway_run_and_say_so():
    runs = {"MPPI": (*_runs(runaway=1), 0), "DDP": (*_runs(), 1)}
    fig = plots.plot_comparison(runs, 0.05, title="from 180 deg")
    assert "MPPI: 1 of 3 runs ran away" in fig._suptitle.get_text()
    lo, hi = fig.axes[2].get_ylim()
    assert np.isfinite([lo, hi]).all() and hi - lo < 1e3
    phase = plots.plot_phase(runs, title="from 180 deg")
    assert "MPPI: 1 of 3 runs ran away" in phase._suptitle.get_text()


def test_figures_say_so_when_every_run_ran_away():
    runs = {"MPPI": (np.full((2, 31, 6), np.nan), np.zeros((2, 30, 1)), 0)}
    for fig in (plots.plot_comparison(runs, 0.05, title="t"), plots.plot_phase(runs, title="t")):
        assert "MPPI: 2 of 2 runs ran away" in fig._suptitle.get_text()


def test_a_spinning_run_gets_no_flood_of_upright_lines():
    states, controls = _runs()
    states[0, :, 2] = np.linspace(0, 2 * np.pi * 500, states.shape[1])  # 500 turns
    fig = plots.plot_comparison({"DDP": (states, controls, 0)}, 0.05)
    assert len(fig.axes[2].lines) <= 1 + plots.MAX_UPRIGHT_LINES


@dataclasses.dataclass(frozen=True)
class _ThreeStates:
    """A system of one's own: three states, no names, units, angles, base or task."""

    state_dim: int = 3

    def ode(self, x, u):
        return -x + u


def _trajectory(n, steps=20, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, steps + 1)
    return t, np.cumsum(rng.normal(0, 0.1, (steps + 1, n)), axis=0), rng.normal(0, 1, (steps, 1))


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_every_figure_draws_every_named_system(name):
    system = SYSTEMS[name].make()
    n = system.state_dim
    t, states, controls = _trajectory(n)
    unit = "[N]" if system.base == "cart" else "[N m]"
    labels = [axis.label for axis in plots.state_axes(system)]
    fig = plots.plot_states(t, states, controls, system=system)
    assert len(fig.axes) == n + 2
    assert [ax.get_ylabel() for ax in fig.axes[:n]] == labels
    assert fig.axes[n].get_ylabel().endswith(unit) and "goal error" in fig.axes[n + 1].get_ylabel()
    runs = {"DDP": (np.stack([states] * 2), np.stack([controls] * 2), 0)}
    fig = plots.plot_comparison(runs, 0.05, system=system)
    assert len(fig.axes) == n + 2 and fig.axes[n].get_ylabel().endswith(unit)
    assert [ax.get_ylabel() for ax in fig.axes[:n]] == labels
    pairs = plots.phase_pairs(system)
    assert sorted(i for pair in pairs for i in pair) == list(range(n))
    fig = plots.plot_phase(runs, system=system)
    assert len(fig.axes) == len(pairs)
    for (i, _), ax in zip(pairs, fig.axes, strict=True):
        assert plots.state_axes(system)[i].symbol in ax.get_xlabel()
    angle_labels = [labels[i] for i in system.angle_indices]
    assert all("angle" in label and label.endswith("[deg]") for label in angle_labels)


def test_the_cart_double_pendulum_keeps_its_labels_and_is_the_default():
    labels = [axis.label for axis in plots.state_axes()]
    assert labels == [
        "cart position $p$ [m]",
        "cart velocity $\\dot p$ [m/s]",
        "rod 1 angle $\\theta_1$ [deg]",
        "rod 1 rate $\\dot\\theta_1$ [deg/s]",
        "rod 2 angle $\\theta_2$ [deg]",
        "rod 2 rate $\\dot\\theta_2$ [deg/s]",
    ]
    assert plots.control_label() == "force $u$ [N]"
    assert plots.phase_pairs() == ((2, 3), (4, 5), (0, 1))
    fig = plots.plot_states(*_trajectory(6))
    assert len(fig.axes) == 8 and fig._suptitle.get_text() == "Cart double pendulum"


def test_a_system_of_ones_own_draws_with_a_task_or_goal_errors():
    system = _ThreeStates()
    t, states, controls = _trajectory(3)
    assert [axis.label for axis in plots.state_axes(system)] == ["$x_{0}$", "$x_{1}$", "$x_{2}$"]
    assert plots.control_label(system) == "$u$"
    with pytest.raises(ValueError, match="has no task"):
        plots.plot_states(t, states, controls, system=system)
    fig = plots.plot_states(t, states, controls, np.abs(states[:, 0]), system=system)
    assert len(fig.axes) == 5 and fig.axes[3].get_ylabel() == "$u$"
    assert fig._suptitle.get_text() == "Three states"  # the class name in words
    task = Task(goal=(0.0, 0.0, 0.0), weights=(1.0, 0.1, 1.0))
    runs = {"iLQR": (states[None], controls[None], 0)}
    fig = plots.plot_comparison(runs, 0.1, system=system, task=task)
    assert len(fig.axes) == 5
    assert plots.phase_pairs(system) == ((0, 1), (1, 2))
    assert len(plots.plot_phase(runs, system=system).axes) == 2


def test_states_of_the_wrong_size_are_refused():
    t, states, controls = _trajectory(6)
    with pytest.raises(ValueError, match=r"states must have shape \(21, 4\)"):
        plots.plot_states(t, states, controls, system=SYSTEMS["acrobot"].make())
