"""The named systems on the command line and in the config: ``swingup systems``,
``--system NAME`` (the system's preset), a config sized for its system, and the errors
that say what to change."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from typer.testing import CliRunner

from swingup.app.build import build_model, build_plant, build_problem
from swingup.app.cli import app
from swingup.app.cli.resolve import resolve_config
from swingup.app.config import apply_overrides, blank_config, sizes, validate
from swingup.app.model_tables import scaled_names
from swingup.app.presets import get_preset, system_preset
from swingup.errors import ConfigError
from swingup.systems import SYSTEMS


@pytest.fixture(autouse=True)
def _no_disk_cache(monkeypatch):
    monkeypatch.setenv("SWINGUP_CACHE_DIR", "")


def cli(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def test_systems_lists_every_system_and_describes_one():
    res = cli("systems")
    assert res.exit_code == 0, res.output
    assert [line.split()[0] for line in res.stdout.splitlines()] == list(SYSTEMS)
    res = cli("systems", "acrobot")
    assert res.exit_code == 0, res.output
    assert (
        "th2 [rad]" in res.stdout and "torque" in res.stdout and "preset      acrobot" in res.stdout
    )
    res = cli("systems", "cart-triple-pendulum")
    assert "+-0.8 m" in res.stdout
    res = cli("systems", "double-pendulum")
    assert res.exit_code == 2 and "unknown system 'double-pendulum'" in res.output


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_every_system_has_a_preset_sized_for_it(name):
    config = validate(get_preset(system_preset(name)))
    model = build_model(config)
    assert config.system == name and isinstance(model, SYSTEMS[name].cls)
    for key, size in sizes(config).items():
        value = config
        for part in key.split("."):
            value = getattr(value, part)
        assert len(value) == size, key
    assert config.x0 == list(model.task.hanging)
    assert math.isfinite(config.u_max)  # a realistic actuator limit, not none
    assert len(scaled_names(config.model)) == len(config.plant.scale)
    build_plant(config)


def test_system_takes_its_preset_and_conflicts_are_errors(tmp_path):
    assert resolve_config(system="acrobot").preset == "acrobot"
    assert resolve_config(system="cart-double-pendulum").preset == "default"
    with pytest.raises(ConfigError, match="preset 'default' is for the cart-double-pendulum"):
        resolve_config(preset="default", system="acrobot")
    with pytest.raises(ConfigError, match="system comes with the preset"):
        resolve_config(sets=["system=acrobot"])
    toml = tmp_path / "c.toml"
    toml.write_text('system = "pendulum"\nhorizon = 12\n')
    config = resolve_config(config_file=toml)
    assert (config.system, config.preset, config.horizon) == ("pendulum", "pendulum", 12)
    with pytest.raises(ConfigError, match="conflicts with system = 'pendulum'"):
        resolve_config(config_file=toml, system="acrobot")
    with pytest.raises(ConfigError, match=r"--x0 expects 2 comma-separated numbers \(th, th_dot"):
        resolve_config(system="pendulum", flags={"x0": "0,0,0,0,0,0"})
    with pytest.raises(ConfigError, match="cost.Q needs 4 comma-separated numbers"):
        resolve_config(system="acrobot", sets=["cost.Q=1,2,3,4,5,6"])


def test_switching_system_starts_from_its_blank_config():
    config = apply_overrides(get_preset("default"), {"system": "pendulum"})
    assert config == blank_config("pendulum", preset="default")
    assert len(config.x0) == 2 and dataclasses.asdict(config.model)["m"] == 1.0
    again = apply_overrides(blank_config("acrobot"), get_preset("acrobot").to_dict())
    assert again == get_preset("acrobot")  # what a sweep's spec.json reads back


def test_settings_that_need_a_cart_say_so():
    config = get_preset("acrobot")
    with pytest.raises(ConfigError, match="cost.cart_wall needs a cart"):
        build_problem(apply_overrides(config, {"cost.cart_wall": 1.0}))
    with pytest.raises(ConfigError, match="plant friction is modelled for a cart"):
        build_plant(apply_overrides(config, {"plant.friction_joints": [0.1, 0.0]}))
    with pytest.raises(ConfigError, match="'mujoco-gym' is Gymnasium's cart double pendulum"):
        build_plant(apply_overrides(config, {"plant.engine": "mujoco-gym"}))
    with pytest.raises(ConfigError, match="cannot estimate"):
        validate(apply_overrides(config, {"observer_parameters": "m0"}))


def test_run_with_a_system_writes_its_metrics_and_says_newton_metres(tmp_path):
    out = tmp_path / "run"
    res = cli("run", "--system", "pendulum", "-c", "ilqr", "--steps", 30, "--out", out)
    assert res.exit_code == 0, res.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["system"] == "pendulum" and metrics["max_abs_u"] <= 2.0 + 1e-12
    assert "N m" in res.stdout and "final cart position" not in res.stdout
    config = json.loads((out / "config.json").read_text())
    assert config["system"] == "pendulum" and len(config["x0"]) == 2
