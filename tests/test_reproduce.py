"""``swingup reproduce`` / ``swingup plot``: every number in the tables comes from the raw
arrays of the runs, ``plot`` rebuilds the same tables without rerunning, and the verdicts
follow the data.

The CLI run is small (paper preset, MPPI only, 2 runs, 20 steps, no horizon study) and is
shared by the tests through a module-scoped fixture; the verdict logic is checked on
synthetic raw arrays, without JAX.  The slow test runs all three controllers batched.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_markdown_tables_are_rectangular
from typer.testing import CliRunner

from swingup.app import reproduce as rep
from swingup.app.cli import app
from swingup.app.reproduce.report import convergence_markdown
from swingup.app.reproduce.verdicts import _compare
from swingup.metrics import goal_error, steps_to_goal
from swingup.status import Status

SMALL = ["--preset", "paper", "--runs", "2", "--steps", "20", "--horizons", ""]


def _invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reproduce") / "mppi"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SWINGUP_CACHE_DIR", "")
        result = _invoke("reproduce", *SMALL, "--controllers", "mppi", "--out", out)
    assert result.exit_code == 0, result.output
    return out


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_writes_every_file(folder):
    names = {p.name for p in folder.iterdir()}
    expected = {
        "raw.npz",
        "config.json",
        "table1.md",
        "table1.csv",
        "convergence.md",
        "convergence.csv",
        "fig2_downward.png",
        "fig3_horizontal.png",
        "fig4_upper_right.png",
        "fig5_phase.png",
        "swingup_mppi.gif",
        "report.md",
    }
    assert expected <= names
    report = (folder / "report.md").read_text()
    for name in expected - {"report.md"}:
        assert f"({name})" in report, name
    assert_markdown_tables_are_rectangular(report)
    assert json.loads((folder / "config.json").read_text())["preset"] == "paper"


def test_table1_is_computed_from_the_timed_runs(folder):
    raw, _ = rep.load(folder)
    (row,) = _rows(folder / "table1.csv")
    times = raw["timed_solve_time"][0]  # (S, T, N) seconds
    assert times.shape == (3, 2, 20) and np.all(times > 0)  # every run is timed
    assert float(row["first5_mean_s"]) == pytest.approx(np.mean(times[..., :5]), rel=1e-12)
    assert float(row["all_mean_s"]) == pytest.approx(np.mean(times), rel=1e-12)
    assert float(row["compile_s"]) == pytest.approx(raw["timed_compile_time"][0, 0, 0])
    # compile time is not inside the per-step figures: each step is far below it
    assert float(row["compile_s"]) > 10 * times.max()
    assert float(row["speedup_all"]) == pytest.approx(0.8 / np.mean(times), rel=1e-12)


def test_convergence_is_computed_from_the_batched_runs(folder):
    raw, _ = rep.load(folder)
    rows = {r["initial_state"]: r for r in _rows(folder / "convergence.csv")}
    states, controls = raw["states"][0], raw["controls"][0]  # (S, R, N+1, 6), (S, R, N, 1)
    assert states.shape == (3, 2, 21, 6)
    np.testing.assert_allclose(states[:, :, 0], np.repeat(rep.paper_states()[:, None], 2, 1))
    for s, name in enumerate(["45 deg", "90 deg", "180 deg"]):
        row = rows[name]
        errors = np.asarray(goal_error(states[s]))
        reached = [steps_to_goal(e) for e in errors]
        assert int(row["reached"]) == sum(r is not None for r in reached)
        assert float(row["final_error_mean"]) == pytest.approx(np.mean(errors[:, -1]))
        assert float(row["final_p_mean"]) == pytest.approx(np.mean(states[s, :, -1, 0]))
        effort = np.sum(controls[s, ..., 0] ** 2, axis=-1) * 0.05
        assert float(row["effort_mean"]) == pytest.approx(np.mean(effort))
        assert float(row["max_u"]) == pytest.approx(np.max(np.abs(controls[s])))
        tv = np.sum(np.abs(np.diff(controls[s, ..., 0], axis=-1)), axis=-1)
        assert float(row["tv_u_mean"]) == pytest.approx(np.mean(tv))
    assert int(rows["all"]["runs"]) == 6 and float(rows["all"]["paper_steps"]) == 40.3


def test_the_trajectories_are_the_timed_runs(folder):
    raw, _ = rep.load(folder)
    assert "timed_states" not in raw  # nothing to cross-check: one set of runs
    assert raw["timed_iterations"].shape == raw["iterations"].shape == (1, 3, 2, 20)
    assert "the trajectories are the timed runs" in (folder / "report.md").read_text()


def test_plot_rebuilds_the_same_tables_without_rerunning(folder, tmp_path):
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in ("raw.npz", "config.json"):
        shutil.copy(folder / name, copy / name)
    result = _invoke("plot", copy, "--no-animations")
    assert result.exit_code == 0, result.output
    for name in ("table1.csv", "table1.md", "convergence.csv", "convergence.md"):
        assert (copy / name).read_text() == (folder / name).read_text(), name
    assert (copy / "fig5_phase.png").stat().st_size > 10_000
    assert not (copy / "swingup_mppi.gif").exists()


def test_run_animate_writes_a_gif(folder, tmp_path):
    """Same controller as the fixture, so the compiled step is reused."""
    from PIL import Image

    path = tmp_path / "anim" / "mppi.gif"
    result = _invoke("run", "--preset", "paper", "--controller", "mppi", "--steps", "8",
                     "--out", tmp_path / "run", "--animate", path)  # fmt: skip
    assert result.exit_code == 0, result.output
    with Image.open(path) as gif:
        assert gif.n_frames == 5 and gif.size == (360, 270)  # states 0, 2, 4, 6, 8


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["reproduce", "--runs", "0"], "runs must be an integer >= 1"),
        (["reproduce", "--controllers", "ddp,foo"], "unknown controller"),
        (["reproduce", "--horizons", "10,x"], "--horizons expects comma-separated integers"),
        (["reproduce", "--batched", "--timed-runs", "3", "--runs", "2"], "cannot exceed runs"),
        (["reproduce", "--timed-runs", "1"], "timed_runs applies to batched runs"),
        (["run", "--animate", "movie.avi"], "must end in .gif or .mp4"),
    ],
)
def test_bad_input_is_one_line_before_any_work(args, message, tmp_path):
    result = _invoke(*args, "--out", tmp_path / "out")
    assert result.exit_code == 2
    (line,) = [x for x in result.output.splitlines() if x.strip()]
    assert line.startswith("error: ") and message in line
    assert not (tmp_path / "out").exists()


def test_plot_of_a_folder_without_raw_data_fails_cleanly(tmp_path):
    result = _invoke("plot", tmp_path)
    assert result.exit_code == 2 and "raw.npz is missing" in result.output


@pytest.mark.parametrize("damage", ["not an archive", "controls", "timed_solve_time"])
def test_plot_of_a_damaged_folder_says_so_in_one_line(damage, folder, tmp_path):
    shutil.copy(folder / "config.json", tmp_path / "config.json")
    if damage == "not an archive":
        (tmp_path / "raw.npz").write_text("not an npz")
        needle = "is not a NumPy .npz archive"
    else:  # an array missing
        raw, _ = rep.load(folder)
        np.savez(tmp_path / "raw.npz", **{k: v for k, v in raw.items() if k != damage})
        needle = f"lacks {damage}"
    result = _invoke("plot", tmp_path)
    (line,) = [x for x in result.output.splitlines() if x.strip()]
    assert result.exit_code == 2 and line.startswith("error: ") and needle in line, line
    assert "allow_pickle" not in line


# --- the verdicts follow the data (synthetic raw arrays) ----------------------------------


def _synthetic(fast: str, steps: int = 40, runs: int = 3) -> dict[str, np.ndarray]:
    """DDP and MPPI episodes whose angles decay from each paper state at two rates; the
    controller ``fast`` decays faster and smoothly; the other one's angles and force jitter."""
    t = np.arange(steps + 1)
    states = np.zeros((2, 3, runs, steps + 1, 6))
    controls = np.zeros((2, 3, runs, steps, 1))
    for c, name in enumerate(("ddp", "mppi")):
        rate = 0.3 if name == fast else 0.08
        for s, x0 in enumerate(rep.paper_states()):
            wobble = 0.0 if name == fast else 0.1 * (-1.0) ** t
            states[c, s, :, :, 2] = x0[2] * np.exp(-rate * t) + wobble
            states[c, s, :, :, 4] = x0[4] * np.exp(-rate * t) + wobble
            jitter = 0.0 if name == fast else 5.0 * (-1.0) ** np.arange(steps)
            controls[c, s, :, :, 0] = np.exp(-rate * t[:-1]) + jitter
    states[:, :, :, -1, 0] = 0.3  # the cart ends 0.3 m away in every run
    timed = np.full((2, 3, 1, steps), 1e-3)
    timed[0, ..., :5] = 5e-3  # DDP's first steps are slower
    return dict(
        controllers=np.array(["ddp", "mppi"]), states=states, controls=controls,
        timed_solve_time=timed, timed_compile_time=np.full((2, 3, 1), 2.0),
        timed_iterations=np.ones((2, 3, 1, steps)), dt=np.array(0.05),
        threshold=np.array(0.2), horizons=np.array([10, 40]),
        horizon_status=np.array([[Status.CONVERGED] * runs, [Status.CONVERGED, Status.DIVERGED,
                                                              Status.CONVERGED]]),
        horizon_cost=np.array([[1.0] * runs, [1.0, math.nan, 1.0]]),
        horizon_newton_share=np.full((2, runs), 0.5), horizon_mu_max=np.zeros((2, runs)),
    )  # fmt: skip


def _verdicts(raw) -> dict[str, str]:
    return {v["claim"].split(" (")[0]: v["verdict"] for v in rep.verdicts(raw)}


def test_verdicts_follow_the_data():
    ddp_wins = _verdicts(_synthetic(fast="ddp"))
    assert ddp_wins == {
        "DDP needs fewer steps to the goal than MPPI": "holds",
        "DDP ends with a lower goal error than MPPI": "holds",
        "DDP's trajectories are smoother than MPPI's": "holds",
        "MPPI is faster per step than DDP's first steps": "holds",
        "Keeping the cart at its target is hard": "holds",
        "Long horizons make DDP numerically unstable": "holds",
    }
    mppi_wins = _verdicts(_synthetic(fast="mppi"))
    for claim in ("DDP needs fewer steps to the goal than MPPI",
                  "DDP ends with a lower goal error than MPPI",
                  "DDP's trajectories are smoother than MPPI's"):  # fmt: skip
        assert mppi_wins[claim] == "does not hold", claim


def test_verdict_numbers_are_the_data():
    raw = _synthetic(fast="ddp")
    m = rep.run_metrics(raw)
    (steps,) = [v for v in rep.verdicts(raw, m) if v["claim"].startswith("DDP needs fewer")]
    median = np.median(m["steps"][0, 2])
    assert f"180°: DDP {median:g} (3/3 reached)" in steps["evidence"]


def test_a_run_that_ran_away_is_the_worst_and_is_named():
    """The paper's MPPI can run away to inf/NaN states (no force limit): such a run is
    counted worst in the claims' medians, left out of the means and named under the table;
    the figures leave it out (tests/test_plots.py)."""
    raw = _synthetic(fast="ddp")
    raw["states"][1, 2, 0, 20:] = np.nan  # MPPI from 180 deg, run 0
    m = rep.run_metrics(raw)
    assert m["ran_away"].sum() == 1 and m["ran_away"][1, 2, 0]
    assert np.isinf(m["final_error"][1, 2, 0]) and np.isfinite(m["final_error"][1, 2, 1:]).all()
    assert _verdicts(raw)["DDP ends with a lower goal error than MPPI"] == "holds"
    rows = rep.convergence(raw, m)
    (row,) = [r for r in rows if r["controller"] == "MPPI" and r["initial_state"] == "180 deg"]
    assert row["ran_away"] == 1 and np.isfinite(row["final_error_mean"])
    assert "Ran away to non-finite states" in convergence_markdown(rows)
    assert "MPPI 180 deg 1/3" in convergence_markdown(rows)
    assert "Ran away" not in convergence_markdown(rep.convergence(_synthetic(fast="ddp")))


def test_a_tie_is_not_a_win():
    assert _compare([(math.inf, math.inf)]) == "undecided"
    assert _compare([(math.inf, math.inf), (3, 5)]) == "holds"
    assert _compare([(3, 5), (6, 5)]) == "depends"


@pytest.mark.slow
def test_batched_runs_all_three_controllers_and_the_horizon_study(tmp_path, monkeypatch):
    """vmap-ed trajectories; the timed run of each state follows the batched one."""
    monkeypatch.setenv("SWINGUP_CACHE_DIR", "")
    out = tmp_path / "all"
    result = _invoke("reproduce", "--preset", "paper", "--runs", "2", "--steps", "20",
                     "--horizons", "10,20", "--batched", "--out", out)  # fmt: skip
    assert result.exit_code == 0, result.output
    raw, _ = rep.load(out)
    assert list(raw["controllers"]) == ["ddp", "ilqr", "mppi"]
    assert raw["horizon_status"].shape == (2, 2)
    np.testing.assert_allclose(raw["timed_states"], raw["states"][:, :, :1], atol=1e-8)
    claims = rep.verdicts(raw)
    assert len(claims) == 6
    assert all(c["verdict"] in ("holds", "does not hold", "depends", "undecided") for c in claims)
    report = (out / "report.md").read_text()
    for c in claims:
        assert f"**{c['verdict']}**" in report
