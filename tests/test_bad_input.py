"""Bad input everywhere a user can give it -- command-line flags, a TOML file, the Python
API -- gets one line naming the problem, a non-zero exit, and no file that looks complete.

One table, one row per (category, surface).  CLI and TOML rows go through ``swingup sweep``
or ``swingup run`` (``tests/test_cli.py`` has further ``run`` flag cases); every error is
raised before anything is compiled.
"""

from __future__ import annotations

import math
import tempfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from typer.testing import CliRunner

from swingup import CartDoublePendulum, ConfigError, Discretization
from swingup.app import build_controller, build_plant, build_problem, get_preset
from swingup.app.cli import app
from swingup.app.config import apply_overrides, load_toml, validate
from swingup.app.planning import plan
from swingup.app.sweep import SweepSpec, run_sweep
from swingup.control import DDPController, KalmanObserved, MPPIController
from swingup.costs import TrackingCost
from swingup.plant import Plant
from swingup.problem import Problem
from swingup.sim import simulate, simulate_many
from swingup.solvers import ddp, mppi

TOML_TEXT = {
    "wrong shape": "[plant]\nmeasurement_noise = [0.1, 0.1]\n",
    "inf dt": "dt = inf\n",
    "nan sigma": "[mppi]\nsigma = nan\n",
    "negative length": "[model]\nL2 = -0.5\n",
    "zero horizon": "horizon = 0\n",
    "zero samples": "[mppi]\nsamples = 0\n",
    "negative sigma": "[mppi]\nsigma = -8.0\n",
    "negative u_max": "[plant]\nu_max = -1.0\n",
    "unknown preset": 'preset = "nope"\n',
    "unknown controller": 'controller = "pid"\n',
    "unknown key": "[plant]\nbogus = 1\n",
    "malformed": "[plant\nu_max = ",
    "string for int": 'steps = "many"\n',
    "observer gain": "observer_gain = 0.0\n",
    "nan angle_cos": "[cost]\nangle_cos = [nan, 0.0]\n",
    "bool for number": "steps = true\n",
    "number for bool": "[model]\ngravity_typo = 5\n",
    "kalman noise": "observer_noise = [0.01, 0.01, 0.0, 0.01, 0.01, 0.01]\n",
}


def _default():
    return get_preset("default")


def _api_simulate(x0, steps=5):
    config = apply_overrides(_default(), {"controller": "ilqr"})
    return simulate(build_controller(config), build_plant(config), x0, steps, jax.random.key(0))


def _api_simulate_many(starts, keys):
    config = apply_overrides(_default(), {"controller": "ilqr"})
    x0s = jnp.zeros((starts, 6))
    key = jax.random.key(0)
    keys = key if keys is None else jax.random.split(key, keys)  # None: one key, not N
    return simulate_many(build_controller(config), build_plant(config), x0s, 5, keys)


def _written(data: bytes) -> str:
    """A temporary file holding ``data`` (its path)."""
    with tempfile.NamedTemporaryFile(suffix=".toml", delete=False) as fh:
        fh.write(data)
    return fh.name


def _problem(cost=None, angle_indices=(2, 4), u_max=None):
    paper = build_problem(get_preset("paper"))
    cost = TrackingCost(jnp.ones(6), 1.0, angle_indices=angle_indices) if cost is None else cost
    return Problem(paper.dynamics, cost, 10, u_max)


def _ddp_controller(**options):
    return DDPController(_problem(), **options)


def _ddp_solve(x0, us, xs=None):
    return ddp.solve(_problem(), x0, us, xs_init=xs)


def _mppi_solve(x0, us):
    return mppi.solve(_problem(), x0, us, jax.random.key(0), mppi.MPPISettings(samples=8))


# (category, surface, input, needle).  CLI input: argv after `swingup`; TOML input: a key
# of TOML_TEXT (run as `swingup sweep --config FILE`); API input: a callable.
CASES = [
    # wrong shapes
    ("shape", "cli", ["sweep", "--set", "cost.Q=1,2"], "cost.Q needs 6"),
    ("shape", "toml", "wrong shape", "plant.measurement_noise needs 6"),
    ("shape", "api", lambda: _api_simulate(jnp.zeros(4)), "x0 must have shape (6,)"),
    ("shape", "api", lambda: apply_overrides(_default(), {"plant.scale": [1, 1]}), "needs 5"),
    ("shape", "api", lambda: _noise_shape(jnp.ones(4)), "measurement_noise must be a scalar"),
    # NaN / inf
    ("nan/inf", "cli", ["sweep", "--noise", "0,nan"], "finite"),
    ("nan/inf", "cli", ["run", "--set", "model.m0=inf"], "model.m0 must be a finite"),
    ("nan/inf", "toml", "inf dt", "dt must be a finite"),
    ("nan/inf", "toml", "nan sigma", "mppi.sigma must be positive"),
    ("nan/inf", "api", lambda: _api_simulate(jnp.array([0, 0, math.inf, 0, 3, 0])), "finite"),
    ("nan/inf", "api", lambda: Plant(None, impulse=math.nan), "impulse must be finite"),
    # non-positive physical and numerical parameters
    ("mass", "cli", ["sweep", "--set", "model.m0=0"], "model.m0 must be positive"),
    ("mass", "api", lambda: CartDoublePendulum(m1=0.0), "m1 must be a positive"),
    ("mass", "api", lambda: build_plant(_scaled(-1.0)), "plant.scale"),
    ("length", "toml", "negative length", "model.L2 must be positive"),
    ("length", "api", lambda: CartDoublePendulum(L1=-0.5), "L1 must be a positive"),
    ("dt", "cli", ["run", "--set", "dt=0"], "dt must be positive"),
    ("dt", "api", lambda: Discretization(CartDoublePendulum(), -0.05), "dt must be a positive"),
    ("horizon", "cli", ["sweep", "--set", "horizon=0"], "horizon must be a positive"),
    ("horizon", "toml", "zero horizon", "horizon must be a positive"),
    ("horizon", "api", lambda: Problem(None, None, 0), "horizon must be a positive"),
    ("samples", "toml", "zero samples", "mppi.samples must be a positive"),
    ("ddp tensor", "cli", ["run", "--set", "ddp.tensor=exact"], "ddp.tensor must be"),
    ("ddp tensor", "api", lambda: ddp.DDPSettings(tensor="exact"), "unknown DDP tensor"),
    ("ddp settings", "api", lambda: ddp.DDPSettings(mu_factor=1.0), "mu_factor must be finite"),
    ("ddp settings", "api", lambda: ddp.DDPSettings(mu_max=math.inf), "mu_max must be finite"),
    ("ddp settings", "api", lambda: ddp.DDPSettings(mu_min=0.0), "mu_min must be finite and > 0"),
    ("ddp settings", "api", lambda: ddp.DDPSettings(mu_min=1.0, mu_max=0.5), "below mu_max"),
    ("ddp settings", "api", lambda: ddp.DDPSettings(max_iterations=0), "max_iterations must be"),
    ("ddp settings", "api", lambda: ddp.DDPSettings(line_search_factor=1.0), "in (0, 1)"),
    ("ddp settings", "api", lambda: _ddp_controller(warm_start="cold"), "unknown DDP warm"),
    ("ddp settings", "api", lambda: _ddp_controller(init_scale=-1.0), "DDP init_scale"),
    ("ddp settings", "cli", ["sweep", "--set", "ddp.tolerance=-1"], "DDP tolerance must"),
    ("shape", "api", lambda: _ddp_solve(jnp.zeros(6), jnp.zeros((5, 2))), "shape (10, 1)"),
    ("shape", "api", lambda: _ddp_solve(jnp.zeros(4), jnp.zeros(10)), "x0 must have shape (6,)"),
    ("shape", "api", lambda: _problem(cost=TrackingCost(jnp.ones(4), 1.0)), "Q must be"),
    ("shape", "api", lambda: _problem(angle_indices=(2, 7)), "do not index a state of 6"),
    ("steps", "api", lambda: _api_simulate(jnp.zeros(6), steps=0), "steps must be a positive"),
    ("u_max", "api", lambda: _problem(u_max=-1.0), "u_max must be positive"),
    ("u_max", "api", lambda: _problem(u_max=math.nan), "u_max must be positive"),
    ("samples", "api", lambda: _mppi(samples=0), "MPPI samples must be a positive integer"),
    ("samples", "api", lambda: _mppi(rollout_chunk=-1), "rollout_chunk must be an integer >= 0"),
    ("samples", "cli", ["run", "--set", "mppi.rollout_chunk=-1"], "mppi.rollout_chunk must be"),
    ("lambda", "cli", ["sweep", "--set", "mppi.temperature=0"], "mppi.temperature must be"),
    ("lambda", "api", lambda: _mppi(temperature=-1.0), "temperature must be finite and positive"),
    ("sigma", "toml", "negative sigma", "mppi.sigma must be positive"),
    ("sigma", "api", lambda: _mppi(sigma=0.0), "sigma must be finite and positive"),
    ("mppi settings", "api", lambda: _mppi(noise_smoothing=1.5), "noise_smoothing must be"),
    ("mppi settings", "api", lambda: _mppi(sigma_decay=0.0), "sigma_decay must be finite"),
    ("mppi settings", "api", lambda: _mppi(control_cost=-1.0), "control_cost must be finite"),
    ("mppi settings", "api", lambda: _mppi(samples=3.5), "MPPI samples must be a positive"),
    # plans and states of the wrong shape are not reshaped into others
    ("shape", "api", lambda: _mppi_solve(jnp.zeros(6), jnp.zeros((5, 2))), "MPPI us must have"),
    ("shape", "api", lambda: _mppi_solve(jnp.zeros((6, 1)), jnp.zeros((10, 1))), "MPPI x0"),
    (
        "shape",
        "api",
        lambda: _ddp_solve(jnp.zeros(6), jnp.zeros((10, 1)), jnp.zeros((5, 6))),
        "DDP xs_init must have shape (11, 6)",
    ),  # fmt: skip
    (
        "shape",
        "api",
        lambda: _ddp_controller().init(jnp.zeros((6, 1)), jax.random.key(0)),
        "init: x0 must have shape (6,)",
    ),  # fmt: skip
    ("shape", "api", lambda: _mppi().init(jnp.zeros(5), jax.random.key(0)), "x0 must have"),
    ("shape", "api", lambda: _problem(u_max=jnp.array([5.0, 3.0])), "u_max must be a scalar"),
    ("plant", "api", lambda: Plant(_problem().dynamics, u_max=jnp.ones(2)), "u_max must be a"),
    ("plant", "api", lambda: Plant(_problem().dynamics, impulse_step=2.5), "whole number"),
    ("plant", "api", lambda: Plant(_problem().dynamics, impulse_step=-1), "whole number"),
    ("u_max", "cli", ["sweep", "--u-max", "30,0"], "u_max must be positive"),
    ("u_max", "cli", ["run", "--u-max", "-1"], "u_max must be positive"),
    ("u_max", "toml", "negative u_max", "plant.u_max must be positive"),
    ("u_max", "api", lambda: Plant(None, u_max=0.0), "u_max must be positive"),
    ("observer", "toml", "observer gain", "observer_gain must be in (0, 1]"),
    ("observer", "toml", "kalman noise", "observer_noise must be > 0 for every state"),
    ("observer", "cli", ["sweep", "--set", "observer_process_noise=1,1"], "needs 6"),
    ("observer", "cli", ["sweep", "--set", "observer_parameters=m0,mass"], "cannot estimate"),
    ("observer", "cli", ["run", "--set", "observer_parameters=L1"], "set observer_noise > 0"),
    ("ddp settings", "cli", ["run", "--set", "ddp.mu_min=0"], "mu_min must be finite and > 0"),
    ("ddp settings", "cli", ["sweep", "--set", "ddp.max_iterations=0"], "max_iterations must"),
    ("cost", "cli", ["sweep", "--set", "cost.target=nan,0,0,0,0,0"], "cost.target must be 6"),
    ("cost", "cli", ["sweep", "--set", "cost.cart_wall=-1e6"], "cost.cart_wall must be finite"),
    ("cost", "cli", ["sweep", "--set", "cost.terminal_scale=inf"], "cost.terminal_scale must"),
    ("cost", "cli", ["run", "--set", "cost.cart_limit=-1"], "cost.cart_limit must be a positive"),
    ("cost", "toml", "nan angle_cos", "cost.angle_cos must be finite"),
    # the base preset is chosen, not set
    ("preset", "cli", ["run", "--set", "preset=paper"], "preset names the base settings"),
    ("preset", "cli", ["sweep", "--vary", "preset=paper,default"], "preset names the base"),
    # an impulse that would never be applied
    (
        "impulse",
        "cli",
        ["sweep", "--impulse-step", "50", "--impulse", "1", "--steps", "10", "--hold-steps", "5"],
        "impulse_step (50) must be below steps (10)",
    ),
    ("seed", "cli", ["run", "--seed", "99999999999999999999"], "seed must fit in 64 bits"),
    ("seed", "cli", ["sweep", "--seed=-1"], "a sweep's seed must be an integer >= 0"),
    ("plan", "api", lambda: plan(_default(), 5, np.zeros((6, 1))), "x0 must be 6 finite"),
    ("settings", "api", lambda: DDPController(_problem(), mppi.MPPISettings()), "needs ddp."),
    ("settings", "api", lambda: MPPIController(_problem(), ddp.DDPSettings()), "needs mppi."),
    ("plan", "api", lambda: plan(_default(), 5, random_seeds=0), "random_seeds must be"),
    ("plan", "api", lambda: plan(_default(), 5, random_scale=-1.0), "random_scale must be"),
    ("shape", "api", lambda: _api_simulate_many(2, None), "got a single key"),
    (
        "kalman",
        "api",
        lambda: KalmanObserved(_ddp_controller(), [0.01] * 5, [0.0] * 6),
        "Kalman measurement_noise needs 6 values",
    ),  # fmt: skip
    (
        "kalman",
        "api",
        lambda: KalmanObserved(_ddp_controller(), [-0.01] * 6, [0.0] * 6),
        "measurement_noise must be > 0",
    ),  # fmt: skip
    ("value type", "toml", "bool for number", "steps must be an integer"),
    ("value type", "toml", "number for bool", "model.gravity_typo must be a bool, got 5"),
    ("controller", "cli", ["reproduce", "--controllers", "ilqr,ilqr"], "'ilqr' is listed more"),
    ("controller", "cli", ["reproduce", "--controllers", ""], "no controllers given"),
    ("guess", "cli", ["plan", "--guesses", ""], "--guesses: no initial guess"),
    ("cost", "cli", ["run", "--set", "cost.R=-1"], "cost.R must be finite and >= 0, got -1.0"),
    ("mppi dtype", "cli", ["run", "--set", "mppi.dtype=float16"], "mppi.dtype must be 'float64'"),
    ("mppi dtype", "api", lambda: mppi.MPPISettings(dtype="f32"), "MPPI dtype must be 'float64'"),
    ("vary", "cli", ["sweep", "--vary", "cost.R=0.1,0.1"], "lists 0.1 more than once"),
    ("animation", "cli", ["run", "--animate", "{tmp}/a-file/run.gif"], "a-file' is not a folder"),
    ("animation", "cli", ["run", "--animate", "{tmp}/folder.gif"], "is a directory"),
    # sweep sizes
    ("episodes", "cli", ["sweep", "--episodes", "0"], "--episodes must be a positive"),
    ("chunk", "cli", ["sweep", "--chunk-size", "-2"], "--chunk-size must be a positive"),
    ("workers", "cli", ["sweep", "--workers", "0"], "--workers must be a positive"),
    ("mismatch", "cli", ["sweep", "--mismatch", "0,1.5"], "mismatch must be a fraction"),
    ("mismatch", "cli", ["sweep", "--vary", "mismatch=0,1.5"], "got 1.5"),
    ("hold", "cli", ["sweep", "--steps", "30"], "--hold-steps (40) is longer than the episode"),
    ("hold", "cli", ["sweep", "--hold-steps", "0"], "--hold-steps must be a positive"),
    # unknown names
    ("preset", "cli", ["sweep", "--preset", "nope"], "unknown preset 'nope'"),
    ("preset", "toml", "unknown preset", "unknown preset 'nope'"),
    ("preset", "api", lambda: get_preset("nope"), "unknown preset 'nope'"),
    ("controller", "cli", ["sweep", "-c", "ddp,pid"], "unknown controller 'pid'"),
    ("controller", "toml", "unknown controller", "unknown controller 'pid'"),
    (
        "controller",
        "api",
        lambda: build_controller(apply_overrides(_default(), {"controller": "pid"})),
        "unknown controller 'pid'",
    ),
    ("key", "cli", ["sweep", "--vary", "mppi.bogus=1,2"], "mppi.bogus"),
    ("key", "cli", ["sweep", "--vary", "horizon"], "KEY=VALUE"),
    ("key", "toml", "unknown key", "plant.bogus"),
    ("key", "api", lambda: apply_overrides(_default(), {"plant.bogus": 1}), "plant.bogus"),
    ("value type", "toml", "string for int", "steps must be an integer"),
    # files
    ("toml", "toml", "malformed", "not valid TOML"),
    ("toml", "api", lambda: load_toml("/nonexistent/x.toml"), "does not exist"),
    ("toml", "cli", ["sweep", "--config", "{tmp}"], "cannot read config file"),
    ("toml", "api", lambda: load_toml("/"), "cannot read config file"),
    ("toml", "api", lambda: load_toml(_written("steps = 5\n".encode("utf-16"))), "not UTF-8"),
    ("shape", "api", lambda: _api_simulate_many(2, 3), "x0s of shape (N, n) and N keys"),
    ("out dir", "cli", ["sweep", "--out", "{tmp}/a-file/sweep"], "a-file' is not a folder"),
    (
        "out dir",
        "api",
        lambda: run_sweep(SweepSpec(_default().to_dict()), "/proc/version/x"),
        "'/proc/version' is not a folder",
    ),
]


def _noise_shape(sigma):
    config = apply_overrides(_default(), {"controller": "ilqr"})
    plant = Plant(build_plant(config).dynamics, measurement_noise=sigma)
    return simulate(build_controller(config), plant, jnp.zeros(6), 5, jax.random.key(0))


def _scaled(factor):
    config = _default()
    config.plant.scale = [factor] * 5
    return validate(config)


def _mppi(**settings):
    problem = build_problem(get_preset("paper"))
    return MPPIController(problem, mppi.MPPISettings(**settings))


def _id(case):
    category, surface, value, _ = case
    text = value if isinstance(value, str) else " ".join(value) if isinstance(value, list) else ""
    return f"{category}-{surface}-{text}"[:60]


@pytest.fixture(autouse=True)
def _no_disk_cache(monkeypatch):
    monkeypatch.setenv("SWINGUP_CACHE_DIR", "")


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_bad_input_gets_one_line_and_no_files(case, tmp_path):
    category, surface, value, needle = case
    out = tmp_path / "out"
    if surface == "api":
        with pytest.raises(ConfigError) as err:
            value()
        message = str(err.value)
        assert "\n" not in message and needle in message, message
        return
    (tmp_path / "a-file").write_text("a regular file")
    (tmp_path / "folder.gif").mkdir()
    if surface == "toml":
        path = tmp_path / "bad.toml"
        path.write_text(TOML_TEXT[value])
        args = ["sweep", "--config", str(path)]
    else:
        args = [a.format(tmp=tmp_path) for a in value]
    if "--out" not in args:
        args += ["--out", str(out)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert needle in lines[0], lines[0]
    assert "Traceback" not in res.output and res.stdout == ""
    assert not out.exists()


def test_ctrl_c_during_a_sweep_exits_130_and_writes_no_summary(tmp_path, monkeypatch):
    """The first chunk finishes, the second is interrupted: its chunk file and every
    file of a complete sweep are absent, the finished chunk is kept for a resume."""
    import swingup.app.sweep.chunks
    from swingup.app.csvfiles import write_csv

    calls = []

    def chunk(task):
        calls.append(task)
        if len(calls) > 1:
            raise KeyboardInterrupt
        write_csv(task.path, [{"cell": 0, "episode": 0}])

    monkeypatch.setattr(swingup.app.sweep.chunks, "run_chunk", chunk)
    out = tmp_path / "sweep"
    res = CliRunner().invoke(app, ["sweep", "--episodes", "4", "--chunk-size", "2", "-o", out])
    assert res.exit_code == 130
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted: 2/4 episodes kept"), res.stderr
    assert sorted(p.name for p in (out / "chunks").iterdir()) == [calls[0].path.split("/")[-1]]
    for name in ("episodes.csv", "summary.json", "summary.md", "success_map.png"):
        assert not (out / name).exists()


def test_a_toml_file_with_a_byte_order_mark_loads():
    assert load_toml(_written("\ufeffsteps = 5\n".encode())) == {"steps": 5}


def test_bench_checks_its_json_path_before_benchmarking(tmp_path):
    (tmp_path / "a-file").write_text("a regular file")
    res = CliRunner().invoke(app, ["bench", "--quick", "--json", str(tmp_path / "a-file/b.json")])
    assert res.exit_code == 2 and "is not a folder" in res.stderr, res.output
    assert "warm MPC step" not in res.stdout  # nothing was benchmarked


def test_a_run_that_diverged_or_fell_back_says_so():
    from swingup.app.cli.run import run_warnings

    calm = {"steps": 100, "fallback_steps": 3, "first_nonfinite_state_step": None}
    assert run_warnings(calm) == []
    bad = {"steps": 100, "fallback_steps": 80, "first_nonfinite_state_step": 14,
           "status_counts": {"DIVERGED": 80, "CONVERGED": 20}}  # fmt: skip
    first, second = run_warnings(bad)
    assert "not finite from step 14" in first
    assert "80 of 100 steps fell back" in second and "DIVERGED 80" in second


def test_a_run_that_ran_away_to_huge_finite_states_says_so():
    from swingup.app.cli.run import run_warnings, summary_rows

    metrics = {"steps": 10, "fallback_steps": 0, "first_nonfinite_state_step": None,
               "max_abs_position_or_rate": 1.5e39, "final_cart_position": -1.5e39}  # fmt: skip
    (warning,) = run_warnings(metrics)
    assert "reached 1.5e+39" in warning and "ran away" in warning
    assert run_warnings({**metrics, "max_abs_position_or_rate": 12.0}) == []
    row = dict(summary_rows(metrics))["final cart position"]
    assert row == "-1.5e+39 m"  # not 40 digits
    assert dict(summary_rows({"final_cart_position": 0.0004}))["final cart position"] == "0.000 m"


def test_jax_copies_of_a_ddp_controller_skip_its_checks():
    """A gradient with respect to the controller (init_scale's derivative may be negative)
    or a mapped copy is not a user's controller: JAX rebuilds it without the checks."""
    controller = _ddp_controller(init_scale=1.0)
    flipped = jax.tree.map(lambda a: -a, controller)
    assert float(flipped.init_scale) == -1.0
    x0 = jnp.zeros(6)

    def first_force(c):
        return jnp.sum(c.init(x0, jax.random.key(3)).us)

    grad = jax.grad(first_force)(controller)
    assert isinstance(grad, DDPController) and jnp.isfinite(grad.init_scale)


def test_an_output_folder_that_cannot_be_looked_at_is_one_line(tmp_path, monkeypatch):
    """Path.exists raises PermissionError under a folder the user cannot enter."""
    import pathlib

    from swingup.app.output import prepare_output_dir

    def denied(self):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(pathlib.Path, "exists", denied)
    with pytest.raises(ConfigError, match="cannot write to output directory .*Permission denied"):
        prepare_output_dir(tmp_path / "locked" / "run")
