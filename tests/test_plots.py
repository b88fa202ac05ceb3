"""The comparison and phase figures with runs that ran away to non-finite states."""

import matplotlib
import numpy as np

from swingup.app import plots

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
