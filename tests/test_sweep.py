"""``swingup.app.sweep``: rows per episode, summary, resumability, determinism of chunks."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest
from conftest import assert_markdown_tables_are_rectangular
from typer.testing import CliRunner

from swingup.app import get_preset
from swingup.app.build import build_model
from swingup.app.cli import app
from swingup.app.config import apply_overrides
from swingup.app.sweep import SweepSpec, run_sweep
from swingup.app.sweep.chunks import plan_chunks
from swingup.app.sweep.spec import draw_episode
from swingup.evaluation import wilson_interval

TINY = {"controller": "ilqr", "steps": 6, "horizon": 5, "ddp.max_iterations": 3}


def _spec(**kw) -> SweepSpec:
    base = apply_overrides(get_preset("paper"), TINY).to_dict()
    kw.setdefault("factors", {"mismatch": [0.0, 0.2]})
    kw.setdefault("episodes", 3)
    kw.setdefault("chunk_size", 2)
    kw.setdefault("hold_steps", 3)
    return SweepSpec(base=base, **kw)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_wilson_interval_matches_known_values():
    lo, hi = wilson_interval(99, 100)
    assert (lo, hi) == pytest.approx((0.94551, 0.99823), abs=1e-5)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    assert wilson_interval(10, 10)[0] == pytest.approx(0.72246, abs=1e-5)
    for n in range(1, 120):  # the interval always contains the rate (rounding at k = n)
        for k in range(n + 1):
            lo, hi = wilson_interval(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0


def test_episode_draws_are_in_range_and_common_to_all_cells():
    spec = _spec()
    x = np.array([draw_episode(spec, i)[0] for i in range(500)])
    assert np.all(np.abs(x[:, [2, 4]]) <= np.pi) and np.all(np.abs(x[:, [3, 5]]) <= 2.0)
    assert np.all(np.abs(x[:, 0]) <= 0.5) and np.all(x[:, 1] == 0.0)
    assert np.ptp(x[:, 2]) > 6.0  # the whole circle
    np.testing.assert_array_equal(draw_episode(spec, 7)[0], draw_episode(_spec(), 7)[0])


def test_the_cart_double_pendulums_draws_are_those_of_its_published_sweeps():
    spec = _spec()
    for i in range(20):  # the order of draws that benchmarks/robustness/ was made with
        rng = np.random.default_rng([spec.seed, i])
        x0 = np.zeros(6)
        x0[0] = rng.uniform(-spec.cart_range, spec.cart_range)
        x0[2], x0[4] = rng.uniform(-np.pi, np.pi, 2)
        x0[3], x0[5] = rng.uniform(-spec.rate_range, spec.rate_range, 2)
        drawn, mismatch = draw_episode(spec, i)
        np.testing.assert_array_equal(drawn, x0)
        np.testing.assert_array_equal(mismatch, rng.uniform(-1.0, 1.0, 5))


@pytest.mark.parametrize("system", ["cart-pole", "acrobot", "pendulum", "cart-triple-pendulum"])
def test_every_system_draws_its_own_random_starts(system):
    base = get_preset(system)
    spec = SweepSpec(base=base.to_dict(), episodes=4, seed=3)
    task = build_model(base).task
    x0, mismatch = draw_episode(spec, 2)
    assert x0.shape == (task.state_dim,) and len(mismatch) == len(base.plant.scale)
    assert np.all(np.abs(x0[list(task.angle_indices)]) <= np.pi)
    assert np.all(np.abs(x0[list(task.rate_indices)]) <= spec.rate_range)
    if task.cart_index is not None:
        assert abs(x0[task.cart_index]) <= spec.cart_range


def test_sweep_writes_rows_summary_plots_and_resumes(tmp_path):
    spec = _spec()
    out = tmp_path / "sweep"
    seen = []
    summary = run_sweep(spec, out, progress=lambda d, t: seen.append((d, t)))
    assert seen[0] == (0, 6) and seen[-1] == (6, 6)
    rows = _rows(out / "episodes.csv")
    assert len(rows) == 6 and {r["cause"] for r in rows} <= {"success", "never_reached"}
    for name in ("summary.md", "success_map.png", "success_vs_mismatch.png"):
        assert (out / name).stat().st_size > 0
    assert_markdown_tables_are_rectangular((out / "summary.md").read_text())
    saved = json.loads((out / "summary.json").read_text())
    assert [c["successes"] for c in saved["cells"]] == [c["successes"] for c in summary["cells"]]
    assert summary["total_nan_controls"] == 0
    for cell in summary["cells"]:
        mine = [r for r in rows if int(r["cell"]) == cell["cell"]]
        assert cell["n"] == 3 and cell["successes"] == sum(r["success"] == "True" for r in mine)
        assert sum(cell["causes"].values()) == 3
        assert cell["max_abs_u"] == max(float(r["max_abs_u"]) for r in mine)
    # mismatch draws differ between cells, initial states do not
    nominal = [r for r in rows if r["mismatch"] == "0.0"]
    mismatched = [r for r in rows if r["mismatch"] == "0.2"]
    assert all(float(r["scale_m1"]) == 1.0 for r in nominal)
    assert all(0.8 <= float(r["scale_m1"]) <= 1.2 for r in mismatched)
    assert [r["x0_th1"] for r in nominal] == [r["x0_th1"] for r in mismatched]
    # resume: remove one chunk and the results; only that chunk is run again, identically
    tasks = plan_chunks(spec, out)
    victim = tasks[2].path  # cell 1, episodes 0-1
    before = open(victim).read()
    for name in (victim, out / "episodes.csv", out / "summary.json"):
        os.remove(name)
    seen.clear()
    run_sweep(spec, out, progress=lambda d, t: seen.append((d, t)))
    assert seen == [(4, 6), (6, 6)]
    assert open(victim).read() == before
    assert len(_rows(out / "episodes.csv")) == 6


def test_a_different_sweep_in_the_same_folder_is_refused(tmp_path):
    from swingup import ConfigError

    out = tmp_path / "s"
    out.mkdir()
    (out / "spec.json").write_text(json.dumps(_spec(seed=1).to_dict()))
    with pytest.raises(ConfigError, match="holds a different sweep"):
        run_sweep(_spec(), out)


def test_a_folder_differing_in_a_speed_only_setting_resumes(tmp_path):
    """Folders started before MPPI's block size became automatic hold rollout_chunk 256;
    the block size changes the speed only, so they resume."""
    spec = _spec(factors={"mismatch": [0.0]}, episodes=1, chunk_size=1)
    old = spec.to_dict()
    old["base"]["mppi"]["rollout_chunk"] = 256
    out = tmp_path / "s"
    out.mkdir()
    (out / "spec.json").write_text(json.dumps(old))
    summary = run_sweep(spec, out)
    assert json.loads((out / "spec.json").read_text()) == old  # kept as it was
    assert len(_rows(out / "episodes.csv")) == 1 and summary


def test_cli_sweep_prints_the_summary_table(tmp_path, monkeypatch):
    monkeypatch.setenv("SWINGUP_CACHE_DIR", "")
    args = ["sweep", "--preset", "paper", "-c", "ilqr", "--episodes", "2", "--chunk-size", "2"]
    args += ["--steps", "6", "--hold-steps", "2", "--set", "horizon=5"]
    args += ["--set", "ddp.max_iterations=3"]
    args += ["--impulse", "0,1", "--impulse-step", "3", "--out", str(tmp_path / "s")]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "| controller | impulse | n | success |" in res.stdout
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert [c["impulse"] for c in summary["cells"]] == [0.0, 1.0]
    config = json.loads((tmp_path / "s" / "spec.json").read_text())["base"]
    assert config["plant"]["impulse_step"] == 3


def test_cli_vary_takes_one_list_value_or_several_separated_by_semicolons(tmp_path, monkeypatch):
    monkeypatch.setenv("SWINGUP_CACHE_DIR", "")
    args = ["sweep", "--preset", "paper", "-c", "ilqr", "--episodes", "1", "--steps", "3"]
    args += ["--hold-steps", "1"]
    args += ["--set", "horizon=5", "--set", "ddp.max_iterations=2"]
    for values, cells in (("1,1,1,1,1,1", 1), ("1,1,1,1,1,1;2,2,2,2,2,2", 2)):
        out = tmp_path / str(cells)
        res = CliRunner().invoke(app, [*args, "--vary", f"cost.Q={values}", "--out", str(out)])
        assert res.exit_code == 0, res.output
        summary = json.loads((out / "summary.json").read_text())
        lists = [[float(q) for q in v.split(",")] for v in values.split(";")]
        assert [c["cost.Q"] for c in summary["cells"]] == lists  # numbers, as the key takes
    # a numeric key's values are numbers: its plot is drawn
    out = tmp_path / "R"
    res = CliRunner().invoke(app, [*args, "--vary", "cost.R=0.1,0.3", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert json.loads((out / "summary.json").read_text())["factors"]["cost.R"] == [0.1, 0.3]
    assert (out / "success_vs_cost.R.png").stat().st_size > 0
    for vary, needle in (("cost.R=0.1,0.1", "lists 0.1 more than once"), ("cost.R=x", "cost.R")):
        res = CliRunner().invoke(app, [*args, "--vary", vary, "--out", str(tmp_path / "bad")])
        assert res.exit_code == 2 and needle in res.stderr, res.output
    assert not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_workers_give_the_same_rows_as_one_process(tmp_path):
    spec = _spec(factors={"mismatch": [0.0, 0.2]})
    run_sweep(spec, tmp_path / "one")
    run_sweep(spec, tmp_path / "two", workers=2)
    assert _rows(tmp_path / "one" / "episodes.csv") == _rows(tmp_path / "two" / "episodes.csv")


def test_batch_size_changes_speed_not_results(tmp_path):
    """A chunk's episodes one by one (lax.map) or side by side (vmap): same outcomes."""
    spec = _spec(factors={"mismatch": [0.2]}, episodes=4, chunk_size=4)
    run_sweep(spec, tmp_path / "one")
    one = _rows(tmp_path / "one" / "episodes.csv")
    spec.batch_size = 3  # one vmap-ed batch of 3, then the remainder
    run_sweep(spec, tmp_path / "three")
    three = _rows(tmp_path / "three" / "episodes.csv")
    assert [r["cause"] for r in one] == [r["cause"] for r in three]
    for a, b in zip(one, three, strict=True):
        for key in ("final_goal_error", "control_effort", "iterations_mean"):
            assert float(a[key]) == pytest.approx(float(b[key]), rel=1e-6, abs=1e-9)


def test_success_plot_groups_by_list_valued_factors(tmp_path):
    from swingup.app.sweep.figures import plot_success_vs_factors

    cells = [
        {"noise": n, "cost.Q": q, "success_rate": 0.5, "ci95": [0.2, 0.8]}
        for q in ([1.0, 2.0], [3.0, 4.0])
        for n in (0.0, 0.01)
    ]
    summary = {"factors": {"noise": [0.0, 0.01], "cost.Q": [[1.0, 2.0], [3.0, 4.0]]}}
    paths = plot_success_vs_factors({**summary, "cells": cells}, tmp_path)
    assert [p.name for p in paths] == ["success_vs_noise.png"]


def test_an_unbounded_force_limit_survives_the_spec_file(tmp_path):
    """u_max = inf is a factor value like any other: spec.json keeps it ("inf", not null),
    so a resumed sweep matches its folder, and its cells run without a limit."""
    from swingup.app.output import write_json
    from swingup.app.sweep.spec import cell_config, without_speed_settings

    spec = _spec(factors={"u_max": [float("inf"), 30.0]})
    write_json(tmp_path / "spec.json", spec.to_dict())  # strict JSON: inf would be null
    saved = json.loads((tmp_path / "spec.json").read_text())
    assert saved["factors"]["u_max"] == ["inf", 30.0]
    again = SweepSpec(**saved)
    limits = [cell_config(again, cell).u_max for cell in again.cells()]
    assert limits == [float("inf"), 30.0]
    assert without_speed_settings(saved) == without_speed_settings(spec.to_dict())


def test_a_folder_that_stored_vary_values_as_strings_still_resumes():
    """Older folders hold `--vary`'s values as strings: the same sweep now."""
    from swingup.app.sweep.spec import without_speed_settings

    spec = _spec(factors={"ddp.max_iterations": [3, 5], "cost.Q": [[1.0] * 6]})
    old = spec.to_dict()
    old["factors"] = {"ddp.max_iterations": ["3", "5"], "cost.Q": ["1,1,1,1,1,1"]}
    assert without_speed_settings(old) == without_speed_settings(spec.to_dict())
    old["factors"]["ddp.max_iterations"] = ["3", "6"]
    assert without_speed_settings(old) != without_speed_settings(spec.to_dict())


def test_a_folder_started_before_a_config_key_existed_still_resumes():
    """A spec.json written before a key existed (an older nominal sweep has no
    mppi.dtype) ran with the key's default: the same sweep.  A base that names another
    value is another sweep."""
    from swingup.app.sweep.spec import without_speed_settings

    spec = _spec(factors={"mismatch": [0.0]})
    old = spec.to_dict()
    del old["base"]["mppi"]["dtype"], old["base"]["mppi"]["threads"]
    assert without_speed_settings(old) == without_speed_settings(spec.to_dict())
    old["base"]["mppi"]["dtype"] = "float32"
    assert without_speed_settings(old) != without_speed_settings(spec.to_dict())
