"""``swingup.control.realtime``: the compiled real-time step is the controller's step."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from swingup.app import build_controller, build_plant, get_preset
from swingup.app.config import apply_overrides
from swingup.control.mpc import PlanState
from swingup.control.realtime import CompiledStep, Packing, compiler_options, run_once
from swingup.errors import ConfigError
from swingup.sim import simulate


def _paper(controller: str):
    config = apply_overrides(get_preset("paper"), {"controller": controller})
    return config, build_controller(config), build_plant(config)


def test_packing_round_trips_every_carried_dtype():
    tree = {
        "f64": jnp.arange(6.0).reshape(2, 3),
        "f32": jnp.array([1.5, -2.25], dtype=jnp.float32),
        "i32": jnp.array(7, dtype=jnp.int32),
        "i64": jnp.array(2**40, dtype=jnp.int64),
        "flag": jnp.array([True, False]),
        "key": jax.random.key(42),
    }
    packing = Packing(tree)
    vector = packing.pack(tree)
    assert vector.dtype == jnp.float64 and vector.shape == (packing.size,) == (14,)
    back = packing.unpack(vector)
    for name in ("f64", "f32", "i32", "i64", "flag"):
        assert back[name].dtype == tree[name].dtype
        np.testing.assert_array_equal(back[name], tree[name])
    np.testing.assert_array_equal(
        jax.random.key_data(back["key"]), jax.random.key_data(tree["key"])
    )
    host = packing.unpack_host(np.asarray(vector))
    np.testing.assert_array_equal(host["f32"], np.asarray(tree["f32"]))


def test_packing_refuses_what_float64_cannot_carry():
    with pytest.raises(ConfigError, match="complex128"):
        Packing({"z": jnp.ones(2, dtype=jnp.complex128)})


def test_run_once_runs_its_body_exactly_once_inside_a_loop_xla_keeps():
    fn = jax.jit(lambda x, v: run_once(lambda x, v: v * 2.0 + x, x, v))
    np.testing.assert_allclose(fn(1.0, jnp.arange(3.0)), [1.0, 3.0, 5.0])
    text = fn.lower(1.0, jnp.arange(3.0)).compile().as_text()
    assert " while(" in text or "xla_cpu_small_call" in text


@pytest.mark.parametrize("controller", ["ilqr", "ddp", "mppi"])
def test_compiled_step_reproduces_the_scanned_closed_loop(controller):
    config, ctrl, plant = _paper(controller)
    x0, key = jnp.asarray(config.x0), jax.random.key(5)
    scanned = jax.jit(simulate, static_argnums=3)(ctrl, plant, x0, 12, key)
    step = CompiledStep(ctrl, x0, key)
    controls = np.stack([step(x) for x in np.asarray(scanned.states[:-1])])
    np.testing.assert_allclose(controls, scanned.controls, rtol=1e-9, atol=1e-9)
    info = step.info
    assert int(info.iterations) == int(scanned.info.iterations[-1])
    assert int(info.status) == int(scanned.info.status[-1])
    assert isinstance(step.state, PlanState) and step.state.us.shape == (ctrl.problem.horizon, 1)


def test_compiled_step_is_a_couple_of_kernels_so_it_runs_on_the_calling_thread():
    """XLA:CPU runs a program of more than 8 kernels concurrently on its thread pool;
    the paper-size step must stay below that (one kernel plus copies)."""
    config, ctrl, _ = _paper("ilqr")
    step = CompiledStep(ctrl, jnp.asarray(config.x0), jax.random.key(0))
    text = step._program.executable.as_text()
    entry = text[text.index("ENTRY") :].splitlines()[1:]
    skip = ("parameter(", "constant(", "get-tuple-element(", "tuple(", "bitcast(")
    kernels = [line for line in entry if " = " in line and not any(s in line for s in skip)]
    assert len(kernels) <= 8, kernels


def test_each_solver_compiles_without_the_xla_passes_it_names(monkeypatch):
    """DDP/iLQR steps skip ``reshape-mover`` (it only slows their compile); MPPI keeps it
    (without it, the `default` preset's MPPI step ran 25 % slower).  The options reach
    ``jax.jit`` when the step is compiled."""
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    ddp_passes = compiler_options(_paper("ddp")[1])["xla_disable_hlo_passes"].split(",")
    mppi_passes = compiler_options(_paper("mppi")[1])["xla_disable_hlo_passes"].split(",")
    assert "while-loop-invariant-code-motion" in ddp_passes and "reshape-mover" in ddp_passes
    assert mppi_passes == ["while-loop-invariant-code-motion"]

    seen, real_jit = [], jax.jit

    def spy(*args, **kwargs):
        seen.append(kwargs.get("compiler_options"))
        return real_jit(*args, **kwargs)

    monkeypatch.setattr(jax, "jit", spy)
    config, ctrl, _ = _paper("ilqr")
    ctrl = build_controller(apply_overrides(config, {"cost.R": 0.123}))  # not compiled yet
    assert not CompiledStep(ctrl, jnp.asarray(config.x0), jax.random.key(0)).from_cache
    assert seen == [compiler_options(ctrl)]


def test_passes_the_user_disabled_in_xla_flags_stay_disabled(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/tmp/x --xla_disable_hlo_passes=cse,dce")
    passes = compiler_options(_paper("mppi")[1])["xla_disable_hlo_passes"].split(",")
    assert passes == ["while-loop-invariant-code-motion", "cse", "dce"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _CountingController:
    """u = -gain x[0]; counts how often its step is traced (a class-level counter)."""

    gain: jax.Array
    traces: ClassVar[list] = []

    def init(self, x0, key):
        return jnp.zeros(())

    def step(self, x, state):
        self.traces.append(1)
        return -self.gain * x[:1], state + 1.0, jnp.asarray(0.0)


def test_compiled_step_traces_the_controller_step_once():
    _CountingController.traces.clear()
    ctrl = _CountingController(jnp.asarray(2.5))
    step = CompiledStep(ctrl, np.array([1.0, 2.0]), jax.random.key(0))
    assert not step.from_cache and len(_CountingController.traces) == 1
    np.testing.assert_allclose(step(np.array([0.4, 0.0])), [-1.0])
    assert float(step.state) == 1.0 and len(_CountingController.traces) == 1


def test_a_state_of_another_shape_gets_its_own_compiled_step():
    """The program is cached by the state's shape too (a controller without a ``problem``
    takes any state size)."""
    ctrl = _CountingController(jnp.asarray(1.5))
    two = CompiledStep(ctrl, np.array([1.0, 2.0]), jax.random.key(0))
    three = CompiledStep(ctrl, np.array([1.0, 2.0, 3.0]), jax.random.key(0))
    assert not three.from_cache
    np.testing.assert_allclose(two(np.array([2.0, 0.0])), [-3.0])
    np.testing.assert_allclose(three(np.array([2.0, 0.0, 1.0])), [-3.0])


def test_compiled_step_says_what_shape_the_state_must_have():
    config, ctrl, _ = _paper("ilqr")
    step = CompiledStep(ctrl, jnp.asarray(config.x0), jax.random.key(0))
    with pytest.raises(ConfigError, match=r"shape \(6,\)"):
        step(np.zeros(4))
    with pytest.raises(ConfigError, match=r"x0 must have shape \(6,\)"):
        CompiledStep(ctrl, np.zeros(8), jax.random.key(0))


def test_a_second_episode_of_the_same_controller_reuses_the_compiled_step():
    config, ctrl, _ = _paper("ilqr")
    x0 = jnp.asarray(config.x0)
    first = CompiledStep(ctrl, x0, jax.random.key(0))
    again = CompiledStep(ctrl, x0 + 0.1, jax.random.key(1))
    other = CompiledStep(
        build_controller(apply_overrides(config, {"cost.R": 2.0})), x0, jax.random.key(0)
    )
    assert again.from_cache and again._program is first._program
    assert again.compile_time == first.compile_time > 0
    assert not other.from_cache  # other weights are other constants: compiled anew
