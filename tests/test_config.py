"""The config's tables are the library's settings classes: keys, defaults and rules come
from their fields, a value is checked under its config key, and what the build makes of a
table keeps the class's traced and static fields apart."""

from __future__ import annotations

import dataclasses

import jax
import pytest

from swingup.app.build import build_cost, ddp_settings
from swingup.app.config import Config, DDPConfig, ModelConfig, apply_overrides, validate
from swingup.app.schema import check, keys_of, section, values_for
from swingup.control import DDPController
from swingup.errors import ConfigError
from swingup.pytree import check_fields, positive_int
from swingup.solvers.ddp import DDPSettings
from swingup.systems import CartDoublePendulum, Discretization


def _defaults(cls, names):
    return {f.name: f.default for f in dataclasses.fields(cls) if f.name in names}


def test_the_ddp_table_is_the_solver_settings_and_the_controller_warm_start():
    keys = [f.name for f in dataclasses.fields(DDPConfig)]
    solver = [f.name for f in dataclasses.fields(DDPSettings) if f.name != "second_order"]
    assert [k for k in keys if k in solver] == solver
    assert set(keys) - set(solver) == {"warm_start", "init_scale"}
    table = dataclasses.asdict(DDPConfig())
    assert table == {**_defaults(DDPSettings, solver), **_defaults(DDPController, keys)}


def test_the_model_table_is_the_system_and_its_discretisation():
    table = dataclasses.asdict(ModelConfig())
    system = _defaults(CartDoublePendulum, table)
    assert table == {**system, **_defaults(Discretization, ("integrator", "substeps"))}


def test_a_settings_field_with_a_rule_is_a_checked_config_key():
    """What adding a setting to a settings class gives the config: the key, its default,
    and its rule applied under the key's name, by the class and by the config."""

    @dataclasses.dataclass(frozen=True)
    class Settings:
        rounds: int = dataclasses.field(default=3, metadata=dict(check=positive_int))
        gain: float = 0.5

        def __post_init__(self):
            check_fields(self, "Demo")
            if not 0 < self.gain < 1:
                raise ConfigError(f"Demo gain must be in (0, 1), got {self.gain}")

    @section(keys_of(Settings), validated_by=(Settings,))
    class Table:
        """A table made of ``Settings``."""

    assert dataclasses.asdict(Table()) == {"rounds": 3, "gain": 0.5}
    with pytest.raises(ConfigError, match="^demo.rounds must be a positive integer, got 0$"):
        check(Table(rounds=0), "demo.")
    with pytest.raises(ConfigError, match="^Demo rounds must be a positive integer"):
        Settings(rounds=0)
    with pytest.raises(ConfigError, match="^Demo gain must be in"):  # the class's own check
        check(Table(gain=2.0), "demo.")
    assert Settings(**values_for(Table(rounds=5), Settings)) == Settings(rounds=5)


def test_ddp_data_settings_stay_traced_and_counts_static():
    """A sweep over a tolerance or a cost weight reuses the compiled program (same tree
    structure, other leaves); another iteration count is another program."""
    base = Config()
    other = apply_overrides(base, {"ddp.tolerance": 1e-3, "ddp.mu_factor": 3.0})
    a, b = ddp_settings(base, True), ddp_settings(other, True)
    assert jax.tree.structure(a) == jax.tree.structure(b)
    assert jax.tree.leaves(a) == [1e-6, 0.5, 1e-4, 1e-6, 1e10, 2.0]
    assert jax.tree.leaves(b) == [1e-3, 0.5, 1e-4, 1e-6, 1e10, 3.0]
    more = ddp_settings(apply_overrides(base, {"ddp.max_iterations": 7}), True)
    assert jax.tree.structure(more) != jax.tree.structure(a)
    weighted = build_cost(apply_overrides(base, {"cost.R": 0.7, "cost.Q": [1.0] * 6}))
    assert jax.tree.structure(weighted) == jax.tree.structure(build_cost(base))


def test_validate_names_the_config_key_of_a_settings_rule():
    with pytest.raises(ConfigError, match="^ddp.line_search_steps must be a positive integer"):
        validate(apply_overrides(Config(), {"ddp.line_search_steps": 0}))
    with pytest.raises(ConfigError, match="^DDP mu_min \\(1.0\\) must be below mu_max"):
        validate(apply_overrides(Config(), {"ddp.mu_min": 1.0, "ddp.mu_max": 0.5}))
    assert validate(Config()) == Config()
