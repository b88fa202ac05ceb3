"""The ``swingup`` command line: files written, config precedence, one-line errors.

Runs are tiny (paper preset, 5 steps, horizon 5, iLQR) and share compiled code with
tests/test_runner.py; input errors never reach the solver.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from swingup.app.cli import app
from swingup.app.config import Config, apply_overrides
from swingup.app.presets import PRESETS, get_preset
from swingup.app.runner import RUN_FILES

TINY = ["--preset", "paper", "--controller", "ilqr", "--steps", "5", "--horizon", "5"]


@pytest.fixture(autouse=True)
def _no_disk_cache(monkeypatch):
    """Keep the tests off the user's compilation cache."""
    monkeypatch.setenv("SWINGUP_CACHE_DIR", "")


@pytest.fixture
def cli():
    runner = CliRunner()

    def invoke(*args):
        return runner.invoke(app, [str(a) for a in args])

    return invoke


def test_python_dash_m_help():
    proc = subprocess.run(
        [sys.executable, "-m", "swingup", "--help"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    for command in ("run", "plan", "presets", "show-config"):
        assert command in proc.stdout


def test_run_writes_all_files(cli, tmp_path):
    out = tmp_path / "run"
    res = cli("run", *TINY, "--x0=-0.1,0,3.1,0,3.1,0", "--seed", 3, "--out", out)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == sorted(RUN_FILES)
    assert f"results: {out}" in res.stdout
    assert "median solve time" in res.stdout and "fallback steps" in res.stdout
    config = json.loads((out / "config.json").read_text())
    assert config["x0"] == [-0.1, 0.0, 3.1, 0.0, 3.1, 0.0]
    assert (config["preset"], config["controller"], config["seed"]) == ("paper", "ilqr", 3)
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("steps_to_goal", "stayed_at_goal", "solve_time_median_s", "compile_time_s"):
        assert key in metrics
    with np.load(out / "trajectory.npz") as z:
        assert z["states"].shape == (6, 6) and z["controls"].shape == (5, 1)
        np.testing.assert_allclose(z["states"][0], [-0.1, 0, 3.1, 0, 3.1, 0])


def test_run_default_output_folder_is_named_after_preset_and_controller(cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = cli("run", *TINY)
    assert res.exit_code == 0, res.output
    (folder,) = (tmp_path / "runs").iterdir()
    assert folder.name.startswith("paper-ilqr-")
    assert (folder / "metrics.json").exists()


def _show(cli, *args) -> dict:
    res = cli("show-config", "--format", "json", *args)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_precedence_preset_toml_set_flags(cli, tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text(
        'preset = "bogdanov"\nsteps = 11\nhorizon = 12\n'
        "[ddp]\nmax_iterations = 7\n[cost]\nR = 0.5\n"
    )
    config = _show(cli, "--config", toml)
    assert config["preset"] == "bogdanov" and config["model"]["m2"] == 0.75  # file's preset
    assert (config["steps"], config["horizon"], config["ddp"]["max_iterations"]) == (11, 12, 7)
    config = _show(cli, "--config", toml, "--set", "steps=21", "--set", "ddp.max_iterations=8")
    assert (config["steps"], config["ddp"]["max_iterations"], config["horizon"]) == (21, 8, 12)
    config = _show(cli, "--config", toml, "--set", "steps=21", "--steps", "31")
    assert config["steps"] == 31 and config["cost"]["R"] == 0.5
    config = _show(cli, "--preset", "bogdanov", "--config", toml)
    assert config["preset"] == "bogdanov" and config["horizon"] == 12
    # another --preset than the file's: its values would pass under the wrong name
    res = cli("show-config", "--preset", "paper", "--config", toml)
    assert res.exit_code == 2 and "conflicts with preset = 'bogdanov'" in res.stderr
    toml.write_text('preset = "nope"\n')
    res = cli("show-config", "--config", toml)
    assert res.exit_code == 2 and f"config file {str(toml)!r}: unknown preset 'nope'" in res.stderr


def test_reproduce_puts_a_partial_config_file_on_the_paper_preset(cli, tmp_path, monkeypatch):
    from swingup.app import reproduce as rep

    seen = {}

    def fake_reproduce(cfg, **kwargs):
        seen["cfg"] = cfg
        raise KeyboardInterrupt  # stop before anything runs

    monkeypatch.setattr(rep, "reproduce", fake_reproduce)
    toml = tmp_path / "h15.toml"
    toml.write_text("horizon = 15\n")
    res = cli("reproduce", "--config", toml, "--out", tmp_path / "r")
    assert res.exit_code == 130, res.output
    assert seen["cfg"].preset == "paper" and seen["cfg"].horizon == 15
    assert seen["cfg"].model == get_preset("paper").model


def test_toml_override_reaches_the_run(cli, tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text("u_max = 2.0\n[cost]\nR = 0.5\n")
    out = tmp_path / "run"
    res = cli("run", *TINY, "--config", toml, "--out", out)
    assert res.exit_code == 0, res.output
    config = json.loads((out / "config.json").read_text())
    assert (config["u_max"], config["cost"]["R"]) == (2.0, 0.5)
    with np.load(out / "trajectory.npz") as z:
        assert np.abs(z["controls"]).max() <= 2.0 + 1e-12


def test_presets_list_and_round_trip(cli):
    res = cli("presets")
    assert res.exit_code == 0
    lines = res.stdout.strip().splitlines()
    assert [line.split()[0] for line in lines] == list(PRESETS)
    for name in PRESETS:
        res = cli("presets", name)
        assert res.exit_code == 0, res.output
        data = tomllib.loads(res.stdout)
        assert apply_overrides(Config(), data) == get_preset(name)
        res = cli("presets", name, "--format", "json")
        assert apply_overrides(Config(), json.loads(res.stdout)) == get_preset(name)


def test_plan_writes_plan_files(cli, tmp_path):
    out = tmp_path / "plan"
    # The same shapes as tests/test_planning.py (N = 10, MPC seed by iLQR with H = 5).
    shapes = ["--horizon", 10, "--set", "controller=ilqr", "--set", "horizon=5"]
    weights = ["--R", "0.5", "--Q", "50,20,200,5,200,5"]
    res = cli("plan", "--preset", "paper", *shapes, *weights, "--out", out)
    assert res.exit_code == 0, res.output
    assert "cost J = " in res.stdout
    assert {"plan.npz", "plan.json", "plan.png", "config.json"} <= {p.name for p in out.iterdir()}
    summary = json.loads((out / "plan.json").read_text())
    assert summary["initial_guess"] in summary["candidates"]
    assert f"initial guess: {summary['initial_guess']}" in res.stdout
    config = json.loads((out / "config.json").read_text())
    assert config["cost"]["R"] == 0.5 and config["cost"]["Q"][1] == 20.0
    with np.load(out / "plan.npz") as z:
        assert z["states"].shape == (11, 6) and z["controls"].shape == (10, 1)
        assert float(z["cost"]) == pytest.approx(summary["cost"])


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


BAD_INPUTS = {
    "x0 too short": (["--x0", "0,0,3.1"], "--x0"),
    "x0 NaN": (["--x0", "0,0,nan,0,3.1,0"], "finite"),
    "x0 not numbers": (["--x0", "a,b,c,d,e,f"], "--x0"),
    "unknown preset": (["--preset", "nope"], "unknown preset 'nope'"),
    "unknown controller": (["--controller", "pid"], "unknown controller 'pid'"),
    "unknown --set key": (["--set", "ddp.bogus=1"], "ddp.bogus"),
    "--set without =": (["--set", "steps"], "KEY=VALUE"),
    "--set bad value": (["--set", "steps=many"], "steps"),
    "horizon 0": (["--horizon", "0"], "horizon"),
    "u_max -1": (["--u-max", "-1"], "u_max"),
    "mppi.samples 0": (["--set", "mppi.samples=0"], "mppi.samples"),
    "negative mass": (["--set", "model.m1=-0.1"], "model.m1"),
    "solver setting": (["--set", "ddp.tolerance=-1"], "DDP tolerance"),
    "ddp.init_scale NaN": (["--set", "ddp.init_scale=nan"], "DDP init_scale"),
    "steps not an int": (["--steps", "abc"], "--steps"),
    "unknown option": (["--bogus"], "--bogus"),
    "missing TOML": (["--config", "{tmp}/missing.toml"], "does not exist"),
    "malformed TOML": (["--config", "{tmp}/bad.toml"], "not valid TOML"),
    "unknown TOML key": (["--config", "{tmp}/unknown.toml"], "nonsense"),
    "out dir under a file": (["--out", "{tmp}/a-file/run"], "a-file' is not a folder"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_is_one_line_and_exit_2(cli, tmp_path, case):
    _write(tmp_path / "bad.toml", "[ddp\nmax_iterations = ")
    _write(tmp_path / "unknown.toml", "[ddp]\nnonsense = 1\n")
    _write(tmp_path / "a-file", "a regular file")
    args, needle = BAD_INPUTS[case]
    args = [a.format(tmp=tmp_path) for a in args]
    out = tmp_path / "out"
    if "--out" not in args:
        args += ["--out", str(out)]
    res = cli("run", *args)
    assert res.exit_code == 2, res.output
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ") and needle in lines[0]
    assert "Traceback" not in res.output
    assert not out.exists()


def test_a_failed_run_leaves_no_folders_behind(cli, tmp_path, monkeypatch):
    import swingup.app.runner

    def fail(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(swingup.app.runner, "run", fail)
    res = cli("run", *TINY, "--out", tmp_path / "new" / "deeper" / "run")
    assert res.exit_code == 130, res.output
    assert list(tmp_path.iterdir()) == []
    res = cli("run", *TINY, "--steps", "0", "--animate", tmp_path / "movies" / "a.gif")
    assert res.exit_code == 2 and list(tmp_path.iterdir()) == []
    # the animation's folder is made before the run (checked writable): removed too
    movie = tmp_path / "movies" / "deep" / "a.gif"
    res = cli("run", *TINY, "--animate", movie, "--out", tmp_path / "run")
    assert res.exit_code == 130, res.output
    assert list(tmp_path.iterdir()) == []


def test_show_config_does_not_build_a_mujoco_plant(cli, monkeypatch):
    """Printing the gymnasium preset needs no MuJoCo extra: its plant is not built."""
    import swingup.app.build

    def no_plant(config):
        raise AssertionError("show-config built the plant")

    monkeypatch.setattr(swingup.app.build, "build_plant", no_plant)
    assert _show(cli, "--preset", "gymnasium")["plant"]["engine"] == "mujoco-gym"


@pytest.mark.parametrize(
    "args, needle",
    [
        (["plan", "--horizon", "0"], "horizon"),
        (["plan", "--Q", "1,2,3"], "--Q"),
        (["plan", "--guesses", "zeros,magic"], "magic"),
        (["plan", "--max-iterations", "0"], "--max-iterations"),
        (["plan", "--terminal-scale", "-3"], "terminal_scale"),
        (["presets", "nope"], "unknown preset"),
        (["presets", "paper", "--format", "yaml"], "format"),
        (["show-config", "--set", "nope=1"], "nope"),
        (["show-config", "--set", "ddp.tolerance=-1"], "DDP tolerance"),
        (["show-config", "--plant", "bullet"], "plant.engine"),
    ],
)
def test_other_commands_report_bad_input_in_one_line(cli, tmp_path, args, needle):
    res = cli(*args, *(["--out", tmp_path / "o"] if args[0] == "plan" else []))
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0]
    assert not (tmp_path / "o").exists()


def test_ctrl_c_exits_130_without_results(cli, tmp_path, monkeypatch):
    import swingup.app.runner

    def interrupted(config, progress=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(swingup.app.runner, "run", interrupted)
    out = tmp_path / "run"
    res = cli("run", *TINY, "--out", out)
    assert res.exit_code == 130
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0]
    assert not out.exists()


def test_the_console_entry_point_ends_at_once_after_ctrl_c(tmp_path, monkeypatch):
    """`swingup` (the entry point, not CliRunner's `main`) leaves by os._exit(130) after
    Ctrl-C: the interpreter's and XLA's teardown could crash after an interrupted compile."""
    import os

    import swingup.app.runner
    from swingup.app.cli import app

    def interrupted(config, progress=None):
        raise KeyboardInterrupt

    class Exited(Exception):
        pass

    codes = []

    def fake_exit(code):
        codes.append(code)
        raise Exited

    monkeypatch.setattr(swingup.app.runner, "run", interrupted)
    monkeypatch.setattr(os, "_exit", fake_exit)
    with pytest.raises(Exited):
        app(["run", *TINY, "--out", str(tmp_path / "run")], prog_name="swingup")
    assert codes == [130]
    with pytest.raises(SystemExit) as usage:  # other exits are ordinary
        app(["run", "--steps", "abc"], prog_name="swingup")
    assert usage.value.code == 2 and codes == [130]


def test_tables_print_brackets_literally(capsys):
    """Table cells are plain text: units in brackets are not taken for rich markup."""
    from swingup.app.cli.console import print_table

    print_table("title [x]", [("pieces [ms]", "sampling [ms] 0.1")])
    out = capsys.readouterr().out
    assert "title [x]" in out and "pieces [ms]" in out and "sampling [ms] 0.1" in out


def test_bench_compare_prints_ratios_with_their_rounds(capsys):
    """`swingup bench --compare` prints tables, here from the committed run's figures."""
    import json
    from pathlib import Path

    from swingup.app.cli.bench import comparison_rows, print_comparison

    bench = Path(__file__).resolve().parents[1] / "benchmarks" / "bench.json"
    compare = json.loads(bench.read_text())["compare"]
    croc, torch = comparison_rows(compare)
    row = compare["crocoddyl"]["H10"]
    lo, hi = row["ratio_crocoddyl_best_over_swingup_ilqr_range"]
    value = row["ratio_crocoddyl_best_over_swingup_ilqr"]
    assert (
        croc[0][0] == "H10" and f"crocoddyl / iLQR {value:.2f}x ({lo:.2f}-{hi:.2f})" in croc[0][1]
    )
    hand = row["ratio_handwritten_over_swingup_ilqr"]
    assert f"/ swingup iLQR {hand:.2f}x" in croc[0][1]
    assert [label for label, _ in torch] == list(compare["pytorch_mppi"])
    mppi_row = compare["pytorch_mppi"]["K1024-H50"]
    hand = mppi_row["ratio_handwritten_over_swingup"]
    assert "hand-written Numba MPPI (float64)" in torch[1][1] and f"{hand:.2f}x" in torch[1][1]
    for label, text in torch:  # pytorch_mppi's NaN controls are flagged
        assert ("NaN controls" in text) != compare["pytorch_mppi"][label][
            "pytorch_mppi_controls_finite"
        ]
    print_comparison(compare)
    out = capsys.readouterr().out
    assert "pinocchio's ABA" in out and "K4096-H50" in out


@pytest.mark.parametrize(
    "command", [[], ["run"], ["reproduce"], ["sweep"], ["plan"], ["presets"], ["show-config"]]
)
def test_help_lists_flags_without_a_bool_placeholder(command):
    """On/off flags (--help, --quick, --animations/--no-animations ...) take no value, so
    the help shows none; options that do take one keep theirs."""
    res = CliRunner().invoke(app, [*command, "--help"])
    assert res.exit_code == 0, res.output
    assert "<bool>" not in res.output
    assert "--help" in res.output
    if command == ["run"]:
        assert "<int>" in res.output  # --steps
