"""Closed-loop behaviour: the controllers actually swing the pendulum up and hold it."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from swingup.app import build_controller, build_plant, get_preset
from swingup.app.config import apply_overrides
from swingup.metrics import episode_metrics, episode_outcome, goal_error
from swingup.sim import simulate, simulate_timed

PAPER_STATES = jnp.array([[0, 0, np.deg2rad(d), 0, np.deg2rad(d), 0] for d in (45, 90, 180)])


def run_batch(preset: str, x0s, seeds=(0,), **overrides):
    """Episodes from every x0 for every seed (batched); returns a list of metrics dicts
    plus the stacked trajectories."""
    config = apply_overrides(get_preset(preset), overrides)
    controller, plant = build_controller(config), build_plant(config)
    episode = jax.jit(jax.vmap(lambda x0, key: simulate(controller, plant, x0, config.steps, key)))
    results = []
    for seed in seeds:
        keys = jax.random.split(jax.random.key(seed), len(x0s))
        tr = episode(jnp.asarray(x0s), keys)
        for i in range(len(x0s)):
            m = episode_metrics(tr.states[i], tr.controls[i], config.dt)
            m["fallbacks"] = int(np.sum(tr.info.fallback[i]))
            m["max_error_after_goal"] = (
                float(np.max(np.asarray(goal_error(tr.states[i]))[m["steps_to_goal"] :]))
                if m["goal_reached"]
                else None
            )
            results.append(m)
    return results, tr


@pytest.mark.parametrize("controller", ["ilqr", "ddp"])
def test_paper_preset_reaches_goal_from_all_paper_states(controller):
    """Paper settings kept exactly (H = 10, semi-implicit Euler, the authors' weights).

    Every start reaches goal error < 0.2 and ends settled (< 0.05).  Holding it from the
    first touch on is *not* guaranteed with these settings: from 45 deg the rods pass the
    goal mid-swing, then lean back to 0.2-0.3 while braking a cart that runs at 4.5 m/s
    (documented in the README); from 90 deg it always holds.
    """
    results, _ = run_batch("paper", PAPER_STATES, seeds=(0, 1), controller=controller)
    for m in results:
        assert m["goal_reached"] and m["final_goal_error"] < 0.05 and m["fallbacks"] == 0
        assert m["steps_to_goal"] <= 35
    assert all(m["stayed_at_goal"] for m in results[1::3])  # 90 deg, every seed
    # The paper's observation: with a 0.5 s horizon the cart is not brought back.
    assert max(abs(m["final_cart_position"]) for m in results) > 1.0


@pytest.mark.parametrize("controller", ["ilqr", "ddp"])
def test_paper_preset_with_horizon_15_holds_from_all_paper_states(controller):
    """The smallest change that makes the paper's DDP hold the goal: horizon 10 -> 15."""
    results, _ = run_batch("paper", PAPER_STATES, seeds=(0, 1), controller=controller, horizon=15)
    for m in results:
        assert m["stayed_at_goal"], m


def test_default_preset_ilqr_swings_up_holds_and_returns_the_cart():
    results, tr = run_batch("default", PAPER_STATES, controller="ilqr")
    for m in results:
        assert m["stayed_at_goal"] and abs(m["final_cart_position"]) < 0.05, m
    assert float(jnp.max(jnp.abs(tr.controls))) <= 30.0 + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["ilqr", "ddp"])
def test_default_preset_swings_up_from_random_states(controller):
    """Success as in ``swingup sweep``: the goal held over (at least) the last 40 steps
    and the cart back within 5 cm.  Not "held from the first entry": a swing can pass
    through the goal region on its way and come back, and which starts do so moves with
    rounding (2 of these 12 DDP episodes once moved with a change to the model's
    rounding, both ending at the goal; a 200-start sweep gave 199/200 before and after)."""
    rng = np.random.default_rng(7)
    n = 12
    x0s = np.column_stack(
        [
            rng.uniform(-0.5, 0.5, n),
            np.zeros(n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-2, 2, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-2, 2, n),
        ]
    )
    results, tr = run_batch("default", x0s, controller=controller)
    states = np.asarray(tr.states)
    errors = np.asarray(goal_error(states))
    criteria = dict(cart_tolerance=0.05, hold_steps=40)
    ok = [episode_outcome(errors[i], states[i], **criteria)["success"] for i in range(n)]
    assert sum(ok) >= n - 1, results
    assert float(jnp.max(jnp.abs(tr.controls))) <= 30.0 + 1e-9


def _paper_controller(**overrides):
    config = apply_overrides(get_preset("paper"), {"controller": "ilqr", **overrides})
    return config, build_controller(config), build_plant(config)


def test_no_recompilation_within_an_episode_or_when_weights_change():
    traces = []

    def episode(controller, plant, x0, key):
        traces.append(1)
        return simulate(controller, plant, x0, 20, key)

    episode = jax.jit(episode)
    _, c1, plant = _paper_controller()
    _, c2, _ = _paper_controller(**{"cost.Q": "10,10,500,10,500,10", "cost.R": 1.0})
    config = apply_overrides(get_preset("paper"), {"controller": "ilqr", "model.m1": 0.3})
    c3, plant3 = build_controller(config), build_plant(config)
    a = episode(c1, plant, PAPER_STATES[1], jax.random.key(0))
    b = episode(c2, plant, PAPER_STATES[1], jax.random.key(0))
    c = episode(c3, plant3, PAPER_STATES[1], jax.random.key(0))
    assert len(traces) == 1
    assert not np.allclose(a.controls, b.controls) and not np.allclose(a.controls, c.controls)


def test_timed_loop_matches_the_scan_and_times_every_step():
    config, controller, plant = _paper_controller(steps=15)
    key = jax.random.key(3)
    timed = simulate_timed(controller, plant, PAPER_STATES[2], 15, key)
    scanned = jax.jit(simulate, static_argnums=3)(controller, plant, PAPER_STATES[2], 15, key)
    np.testing.assert_allclose(timed.states, scanned.states, rtol=1e-8, atol=1e-8)
    assert timed.solve_time.shape == (15,) and np.all(timed.solve_time > 0)
    assert timed.compile_time > 0


@pytest.mark.parametrize("controller", ["ilqr", "mppi"])
def test_nan_state_never_produces_a_nan_control(controller):
    _, ctrl, _ = _paper_controller(controller=controller)
    step = jax.jit(lambda c, x, s: c.step(x, s))
    x = PAPER_STATES[1]
    state = ctrl.init(x, jax.random.key(0))
    u, state, info = step(ctrl, x, state)
    assert not bool(info.fallback)
    bad = x.at[2].set(jnp.nan)
    u, state, info = step(ctrl, bad, state)
    assert bool(jnp.all(jnp.isfinite(u))) and bool(info.fallback)
    assert bool(jnp.all(jnp.isfinite(state.us)))


def test_force_limit_is_never_exceeded_in_closed_loop():
    results, tr = run_batch("paper", PAPER_STATES[2:], controller="ddp", u_max=25.0, steps=60)
    assert float(jnp.max(jnp.abs(tr.controls))) <= 25.0 + 1e-9
    assert results[0]["max_abs_u"] > 20.0  # the limit is active


def test_default_preset_mppi_swings_up_holds_and_returns_the_cart():
    results, tr = run_batch("default", PAPER_STATES, controller="mppi")
    for m in results:
        assert m["stayed_at_goal"] and abs(m["final_cart_position"]) < 0.05, m
    assert float(jnp.max(jnp.abs(tr.controls))) <= 30.0 + 1e-9


def test_paper_preset_mppi_fails_as_reported():
    """The paper's own MPPI settings (sigma = 80 N, no force limit, no control cost,
    H = 10) never hold the goal on its pendulum; forces reach hundreds of newtons."""
    results, _ = run_batch("paper", PAPER_STATES, seeds=(0, 1), controller="mppi")
    assert not any(m["stayed_at_goal"] for m in results)
    assert min(m["max_abs_u"] for m in results) > 100.0


def _success_script() -> dict:
    """benchmarks/swingup_success.py's functions (the RESULTS success table)."""
    import runpy
    from pathlib import Path

    return runpy.run_path(
        str(Path(__file__).resolve().parents[1] / "benchmarks" / "swingup_success.py")
    )


def test_success_table_starts_are_the_paper_states_and_sweep_seed_1():
    from swingup.app.sweep.spec import SweepSpec, draw_episode

    x0s = _success_script()["starts"]()
    assert x0s.shape == (32, 6)
    np.testing.assert_allclose(x0s[:3], PAPER_STATES)
    np.testing.assert_array_equal(x0s[3 + 16], draw_episode(SweepSpec(base={}, seed=1), 16)[0])


@pytest.mark.slow
def test_success_table_script_runs_a_row():
    script = _success_script()
    row = script["success_row"]("ilqr", script["starts"]()[:2])
    assert row["success"] == "2 / 2" and row["misses"] == [] and row["max_abs_u"] <= 30.0 + 1e-9
