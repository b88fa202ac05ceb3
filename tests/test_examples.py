"""Every script in examples/ runs, in quick mode (SWINGUP_EXAMPLE_QUICK=1: a few steps,
short horizons), in this process: the examples share compiled solver steps where their
shapes agree (quickstart's DDP and the DDP of ddp_vs_mppi), which keeps the module fast."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture
def run_example(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    monkeypatch.setenv("SWINGUP_EXAMPLE_QUICK", "1")
    monkeypatch.chdir(tmp_path)

    def run(name: str) -> dict:
        try:
            return runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name="__main__")
        finally:
            plt.close("all")

    return run


def test_every_example_is_tested():
    tested = {"quickstart", "ddp_vs_mppi", "bring_your_own_system", "plan_then_track"}
    tested |= {"batched_runs", "own_system", "systems"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_quickstart_writes_figure_gif_table_and_run_folder(run_example, tmp_path):
    pytest.importorskip("pandas")
    ns = run_example("quickstart")
    for name in ("quickstart_states.png", "quickstart.gif", "quickstart_run/metrics.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert len(ns["frame"]) == ns["config"].steps + 1


def test_ddp_vs_mppi_runs_all_three_controllers(run_example, tmp_path):
    ns = run_example("ddp_vs_mppi")
    assert set(ns["results"]) == {"ddp", "ilqr", "mppi"}
    assert (tmp_path / "ddp_vs_mppi.png").stat().st_size > 0


def test_bring_your_own_system_runs_ddp_and_mppi_on_a_cart_pole(run_example):
    ns = run_example("bring_your_own_system")
    assert ns["episode"].states.shape == (ns["steps"] + 1, 4)
    assert np.all(np.isfinite(np.asarray(ns["episode"].states)))


def test_plan_then_track_feedback_follows_the_plan_better_than_open_loop(run_example):
    ns = run_example("plan_then_track")
    xs = ns["xs"]
    open_loop, tracked = ns["replay"](False), ns["replay"](True)
    assert np.max(np.abs(tracked - xs)) < 0.1 * np.max(np.abs(open_loop - xs))


def test_batched_runs_map_states_and_masses_in_one_call(run_example):
    ns = run_example("batched_runs")
    assert ns["episodes"].states.shape == (len(ns["x0s"]), ns["steps"] + 1, 6)


def test_own_system_pumps_the_torque_limited_pendulum_up_and_holds_it(run_example):
    """The README's example: plain functions, |u| <= 2 N m, several swings to the top."""
    ns = run_example("own_system")
    cos = np.cos(np.asarray(ns["run"].states[:, 0]))
    assert np.all(np.abs(np.asarray(ns["run"].controls)) <= 2.0 + 1e-9)
    assert np.min(cos[:40]) < -0.9  # it starts hanging and cannot go straight up
    assert np.all(cos[120:] > 0.999)


def test_systems_runs_every_named_system_with_its_preset(run_example, tmp_path):
    from swingup.systems import SYSTEMS

    ns = run_example("systems")
    assert set(ns["results"]) == set(SYSTEMS)
    for name, result in ns["results"].items():
        assert result.trajectory.states.shape[1] == SYSTEMS[name].make().state_dim
        assert (tmp_path / f"{name}.gif").stat().st_size > 0, name
        assert (tmp_path / f"{name}_states.png").stat().st_size > 0, name


def test_the_readme_shows_the_own_system_example_as_it_is_tested():
    readme = (EXAMPLES.parent / "README.md").read_text()
    assert (EXAMPLES / "own_system.py").read_text() in readme
