"""``swingup.control.threaded``: MPPI's samples on several host threads give the numbers
of the one-program step."""

from __future__ import annotations

import dataclasses
import threading
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from swingup.app import build_controller, build_plant, get_preset
from swingup.app.config import apply_overrides
from swingup.control.realtime import CompiledStep, compile_step
from swingup.control.threaded import ThreadedMPPIStep, parts_of
from swingup.errors import ConfigError
from swingup.sim import simulate, simulate_timed


def _controller(preset: str, **overrides):
    config = apply_overrides(get_preset(preset), {"controller": "mppi", **overrides})
    return config, build_controller(config), build_plant(config)


@pytest.mark.parametrize(
    "preset, overrides",
    [
        # 3 blocks of 256 on 2 threads: parts of 2 blocks, the last one padded
        ("paper", {"mppi.samples": 600, "mppi.threads": 2}),
        # the hand-over, a relative temperature, 3 iterations, the nominal kept, 4 threads
        ("default", {"mppi.samples": 1024, "mppi.threads": 4}),
        # near the top: steps inside the hand-over region, which draw no samples
        ("default", {"mppi.samples": 1024, "mppi.threads": 2, "x0": [0, 0, 0.08, 0, -0.05, 0]}),
    ],
)
def test_threaded_step_gives_the_one_program_steps_numbers(preset, overrides):
    """From the states of a closed loop, the threaded step and ``CompiledStep`` (one
    program) give the same controls, step by step (warm starts, keys and all)."""
    config, ctrl, plant = _controller(preset, **overrides)
    x0, key = jnp.asarray(config.x0), jax.random.key(2)
    states = np.asarray(jax.jit(simulate, static_argnums=3)(ctrl, plant, x0, 15, key).states)
    threaded, one = compile_step(ctrl, x0, key), CompiledStep(ctrl, x0, key)
    assert isinstance(threaded, ThreadedMPPIStep) and len(threaded._program.firsts) > 1
    handed_over = 0
    for x in states[:-1]:
        np.testing.assert_allclose(threaded(x), one(x), rtol=1e-9, atol=1e-9)
        handed_over += bool(np.isnan(one.info.effective_samples))
        for name in ("status", "fallback", "effective_samples", "cost"):
            np.testing.assert_allclose(
                getattr(threaded.info, name), getattr(one.info, name), rtol=1e-9
            )
    np.testing.assert_allclose(threaded.state.us, one.state.us, rtol=1e-9, atol=1e-9)
    assert 0 < handed_over < 15 if "x0" in overrides else handed_over == 0


def test_threaded_controls_are_bit_identical_outside_the_hand_over():
    """Without the hand-over, the parts' programs do the one-program step's arithmetic."""
    config, ctrl, plant = _controller("paper", **{"mppi.samples": 1024, "mppi.threads": 2})
    x0, key = jnp.asarray(config.x0), jax.random.key(1)
    one = simulate_timed(replace(ctrl, threads=1), plant, x0, 20, key)
    two = simulate_timed(ctrl, plant, x0, 20, key)
    np.testing.assert_array_equal(two.controls, one.controls)
    np.testing.assert_array_equal(two.info.effective_samples, one.info.effective_samples)


def test_float32_threads_match_one_thread_in_the_timed_loop():
    config, ctrl, plant = _controller(
        "paper", **{"mppi.samples": 1024, "mppi.horizon": 20, "dt": 0.02}
    )
    ctrl = dataclasses.replace(ctrl, settings=dataclasses.replace(ctrl.settings, dtype="float32"))
    x0, key = jnp.asarray(config.x0), jax.random.key(0)
    one = simulate_timed(ctrl, plant, x0, 8, key)
    threaded = dataclasses.replace(ctrl, threads=2)
    two = simulate_timed(threaded, plant, x0, 8, key)
    np.testing.assert_allclose(two.controls, one.controls, rtol=1e-6, atol=1e-5)


def test_the_parts_run_on_different_threads(monkeypatch):
    config, ctrl, _ = _controller("paper", **{"mppi.samples": 1024, "mppi.threads": 2})
    step = compile_step(ctrl, jnp.asarray(config.x0), jax.random.key(0))
    seen = set()
    part = step._program.part

    def recording(*args):
        seen.add(threading.get_ident())
        return part(*args)

    monkeypatch.setattr(step._program, "part", recording)
    step(np.asarray(config.x0))
    assert len(seen) == 2


def test_one_thread_or_one_block_is_the_one_program_step():
    config, ctrl, _ = _controller("paper", **{"mppi.samples": 1024})
    x0 = jnp.asarray(config.x0)
    assert type(compile_step(ctrl, x0, jax.random.key(0))) is CompiledStep
    _, small, _ = _controller("paper", **{"mppi.threads": 2})  # K = 100: one block
    assert parts_of(small) == (1, 1)
    one_block = compile_step(small, x0, jax.random.key(0))
    assert type(one_block) is CompiledStep
    # the program of the same controller on one thread: compiled once for both
    assert (
        one_block._program
        is compile_step(replace(small, threads=1), x0, jax.random.key(0))._program
    )


def test_bad_thread_counts_are_refused():
    with pytest.raises(ConfigError, match="mppi.threads"):
        _controller("paper", **{"mppi.threads": 0})
    with pytest.raises(ConfigError, match="observer"):
        _controller("paper", **{"mppi.threads": 2, "observer_gain": 0.5})


@pytest.mark.parametrize("failing_part", ["worker", "own"])
def test_a_failed_part_reaches_the_caller_and_leaves_no_stale_result(monkeypatch, failing_part):
    """An error in a part (on a worker, or on the calling thread while the worker runs
    on) is raised by the step, and the next step gets its own results."""
    # a high temperature spreads the weights over all samples, both parts
    overrides = {"mppi.samples": 1024, "mppi.threads": 2, "mppi.temperature": 1e9}
    config, ctrl, _ = _controller("paper", **overrides)
    x = np.asarray(config.x0)
    step = compile_step(ctrl, jnp.asarray(config.x0), jax.random.key(0))
    reference = compile_step(ctrl, jnp.asarray(config.x0), jax.random.key(0))
    part = step._program.part

    def failing(*args):
        if (args[-1] == 0) == (failing_part == "own"):
            raise RuntimeError(f"{failing_part} part failed")
        return part(*args)

    monkeypatch.setattr(step._program, "part", failing)
    with pytest.raises(RuntimeError, match=f"{failing_part} part failed"):
        step(x)
    monkeypatch.setattr(step._program, "part", part)
    # a stale result of the failed call (from x) would be taken for this one's: the
    # effective sample size depends on every sample's cost
    np.testing.assert_array_equal(step(x + 0.2), reference(x + 0.2))
    np.testing.assert_array_equal(step.info.effective_samples, reference.info.effective_samples)
