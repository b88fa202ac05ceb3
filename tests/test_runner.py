"""swingup.app.runner and swingup.app.plots: one timed closed-loop run, its metrics and its files.

Tiny runs (paper preset, 5 steps, horizon 5, iLQR) so the whole file takes seconds; the
compiled controller step is shared with tests/test_cli.py through JAX's in-memory cache.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import numpy as np
import pytest
from matplotlib.figure import Figure

from swingup.app.config import Config, apply_overrides
from swingup.app.presets import get_preset
from swingup.app.runner import (
    RUN_FILES,
    RunResult,
    compute_metrics,
    run,
)
from swingup.errors import ConfigError
from swingup.systems import CartDoublePendulum

METRIC_KEYS = (
    "steps_to_goal",
    "goal_reached",
    "stayed_at_goal",
    "final_goal_error",
    "final_cart_position",
    "control_effort",
    "max_abs_u",
    "solve_time_median_s",
    "solve_time_first5_mean_s",
    "compile_time_s",
    "iterations_median",
    "fallback_steps",
    "controller",
    "preset",
)


def tiny(controller: str = "ilqr", **overrides) -> Config:
    base = {"steps": 5, "horizon": 5, "controller": controller}
    return apply_overrides(get_preset("paper"), {**base, **overrides})


def paper_goal_error(states: np.ndarray) -> np.ndarray:
    """The paper's goal error, written out independently of swingup.metrics."""
    e = np.array(states, dtype=float)
    for i in (2, 4):
        e[:, i] = (e[:, i] + np.pi) % (2 * np.pi) - np.pi
    return np.linalg.norm(e * np.array([0, 0, 1, 0.1, 1, 0.1]), axis=1)


@pytest.fixture(scope="module")
def result() -> RunResult:
    calls = []
    res = run(tiny(), progress=lambda done, total: calls.append((done, total)))
    res.progress_calls = calls
    return res


def test_run_reports_progress_after_every_step(result):
    assert result.progress_calls == [(k, 5) for k in range(1, 6)]


def test_metrics_have_every_key_with_sensible_types(result):
    m = result.metrics
    assert set(METRIC_KEYS) <= set(m)
    assert m["controller"] == "ilqr" and m["preset"] == "paper"
    assert m["steps_to_goal"] is None or isinstance(m["steps_to_goal"], int)
    assert m["compile_time_s"] > 0 and m["solve_time_median_s"] > 0
    assert m["solve_time_first5_mean_s"] == pytest.approx(np.mean(result.trajectory.solve_time))
    assert isinstance(m["iterations_median"], float)
    assert isinstance(m["fallback_steps"], int)


def test_trajectory_shapes(result):
    tr = result.trajectory
    assert tr.states.shape == (6, 6) and tr.controls.shape == (5, 1)
    assert tr.solve_time.shape == (5,) and result.goal_error.shape == (6,)
    np.testing.assert_allclose(tr.states[0], get_preset("paper").x0)


def test_save_writes_all_files_consistent_with_metrics(result, tmp_path):
    out = result.save(tmp_path / "nested" / "run")
    assert sorted(p.name for p in out.iterdir()) == sorted(RUN_FILES)
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(METRIC_KEYS) <= set(metrics)
    with np.load(out / "trajectory.npz") as z:
        assert z["t"].shape == (6,) and z["states"].shape == (6, 6)
        assert z["controls"].shape == (5, 1) and z["goal_error"].shape == (6,)
        assert z["solve_time"].shape == (5,)
        for key in ("iterations", "status", "fallback"):
            assert z[key].shape == (5,)
        states, controls = z["states"], z["controls"]
        errors = paper_goal_error(states)
        np.testing.assert_allclose(z["goal_error"], errors, atol=1e-12)
        np.testing.assert_allclose(np.median(z["solve_time"]), metrics["solve_time_median_s"])
        assert metrics["fallback_steps"] == int(z["fallback"].sum())
    assert metrics["final_goal_error"] == pytest.approx(errors[-1], abs=1e-12)
    below = np.flatnonzero(errors < 0.2)
    assert metrics["steps_to_goal"] == (int(below[0]) if below.size else None)
    assert metrics["final_cart_position"] == pytest.approx(states[-1, 0])
    assert metrics["max_abs_u"] == pytest.approx(np.abs(controls).max())
    assert metrics["control_effort"] == pytest.approx(np.sum(controls**2) * 0.05)
    config = json.loads((out / "config.json").read_text())
    assert apply_overrides(Config(), config) == result.config
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_mppi_has_no_iteration_median(result):
    config = dataclasses.replace(result.config, controller="mppi")
    metrics = compute_metrics(config, result.trajectory)
    assert metrics["iterations_median"] is None and metrics["controller"] == "mppi"
    assert metrics["fallback_steps"] == result.metrics["fallback_steps"]


def test_run_validates_the_config():
    with pytest.raises(ConfigError, match="horizon"):
        run(tiny(horizon=0))


def test_save_into_unwritable_place_is_a_config_error(result, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.raises(ConfigError, match="a-file' is not a folder"):
        result.save(blocker / "run")


def test_to_pandas_one_row_per_state(result):
    pd = pytest.importorskip("pandas")
    frame = result.to_pandas()
    assert isinstance(frame, pd.DataFrame) and len(frame) == 6
    assert list(frame.columns[:7]) == ["t", *CartDoublePendulum.state_names]
    assert {"u", "goal_error", "solve_time", "iterations", "status"} <= set(frame.columns)


def test_to_pandas_holds_the_same_numbers_as_trajectory_npz(result, tmp_path):
    pytest.importorskip("pandas")
    frame = result.to_pandas()
    with np.load(result.save(tmp_path / "run") / "trajectory.npz") as z:
        np.testing.assert_array_equal(
            frame[list(CartDoublePendulum.state_names)].to_numpy(), z["states"]
        )
        np.testing.assert_array_equal(frame["t"], z["t"])
        np.testing.assert_array_equal(frame["u"].to_numpy()[:-1], z["controls"][:, 0])
        np.testing.assert_array_equal(frame["goal_error"], z["goal_error"])
        assert list(frame["fallback"][:-1]) == list(z["fallback"])
    assert frame["u"].isna().iloc[-1] and frame["status"].isna().iloc[-1]


def test_to_pandas_without_pandas_says_what_to_install(result, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match="pip install pandas"):
        result.to_pandas()


def test_state_plot_has_eight_panels_and_no_pyplot_figures(result):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    fig = result.plot()
    assert isinstance(fig, Figure)
    assert plt.get_fignums() == before
    axes = fig.get_axes()
    assert len(axes) == 8
    labels = [ax.get_ylabel() for ax in axes]
    assert "[deg]" in labels[2] and "[deg/s]" in labels[3] and "[m]" in labels[0]
    assert "[N]" in labels[6]
    assert axes[7].get_yscale() == "log"
    assert any(math.isclose(line.get_ydata()[0], 0.2) for line in axes[7].get_lines()[1:])
