"""swingup.app.planning: open-loop multi-start iLQR plans.

Short horizons for the fast tests (the paper preset, iLQR as the MPC seed's controller);
the slow test checks the bogdanov N = 80 swing-up against the IPOPT optimum of
benchmarks/plan_vs_ipopt.md.
"""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

from swingup.app.build import build_problem
from swingup.app.config import HANGING, apply_overrides
from swingup.app.planning import PlanResult, plan, save_plan
from swingup.app.presets import get_preset
from swingup.errors import ConfigError
from swingup.status import Status

N = 10
IPOPT_BEST = 272313.6528  # bogdanov, hanging, N = 80 (benchmarks/plan_vs_ipopt.md)


def short_config(**overrides):
    return apply_overrides(get_preset("paper"), {"controller": "ilqr", "horizon": 5, **overrides})


def paper_cost(config, states, controls) -> float:
    """sum e'Qe + R u^2 + terminal_scale e_N'Qe_N, written out independently."""
    c = config.cost
    e = np.array(states, dtype=float) - np.asarray(c.target)
    for i in (2, 4):
        e[:, i] = (e[:, i] + np.pi) % (2 * np.pi) - np.pi
    q = np.asarray(c.Q)
    running = np.sum(e[:-1] ** 2 * q) + c.R * np.sum(np.asarray(controls) ** 2)
    return float(running + c.terminal_scale * np.sum(e[-1] ** 2 * q))


@pytest.fixture(scope="module")
def short_plan() -> PlanResult:
    return plan(short_config(), horizon=N)


def test_short_plan_cost_matches_its_states_and_controls(short_plan):
    config = short_config()
    res = short_plan
    assert res.states.shape == (N + 1, 6) and res.controls.shape == (N, 1)
    assert np.isfinite(res.cost)
    np.testing.assert_allclose(res.states[0], HANGING)
    assert res.cost == pytest.approx(paper_cost(config, res.states, res.controls), rel=1e-10)
    problem = build_problem(config, N)
    rolled = np.asarray(problem.rollout(jnp.asarray(HANGING), jnp.asarray(res.controls)))
    np.testing.assert_allclose(rolled, res.states, rtol=1e-9, atol=1e-9)


def test_short_plan_keeps_the_cheapest_candidate(short_plan):
    res = short_plan
    assert list(res.candidates) == ["zeros", "random0", "random1", "random2", "mpc"]
    assert res.initial_guess in res.candidates
    assert res.cost == pytest.approx(min(res.candidates.values()), rel=1e-9)
    assert res.status in (Status.CONVERGED, Status.MAX_ITERATIONS)
    assert res.iterations >= 1
    # Every guess improves on doing nothing.
    zeros_start = paper_cost(short_config(), np.tile(HANGING, (N + 1, 1)), np.zeros((N, 1)))
    assert res.cost < zeros_start


def test_force_limit_is_respected():
    res = plan(short_config(u_max=5.0), horizon=N)
    assert np.max(np.abs(res.controls)) <= 5.0 + 1e-12


def test_x0_argument_overrides_config():
    x0 = [0.1, 0.0, 3.0, 0.0, 3.0, 0.0]
    res = plan(short_config(), horizon=N, x0=x0)
    np.testing.assert_allclose(res.states[0], x0)
    assert res.config.x0 == x0


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(horizon=0), "horizon"),
        (dict(x0=[0.0, 0.0, 3.1]), "x0"),
        (dict(x0=[0.0, 0.0, float("nan"), 0.0, 0.0, 0.0]), "x0"),
        (dict(guesses=["zeros", "magic"]), "magic"),
        (dict(guesses=[]), "guess"),
    ],
)
def test_bad_arguments_raise_config_error(kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        plan(short_config(), **kwargs)


def test_save_plan_writes_files(short_plan, tmp_path):
    out = save_plan(short_plan, tmp_path / "p")
    names = {p.name for p in out.iterdir()}
    assert {"plan.npz", "plan.json", "plan.png", "config.json"} <= names
    with np.load(out / "plan.npz") as z:
        np.testing.assert_array_equal(z["states"], short_plan.states)
        np.testing.assert_array_equal(z["controls"], short_plan.controls)
        assert float(z["cost"]) == short_plan.cost
    summary = json.loads((out / "plan.json").read_text())
    assert summary["initial_guess"] == short_plan.initial_guess
    assert summary["candidates"] == pytest.approx(short_plan.candidates)


@pytest.mark.slow
def test_bogdanov_swing_up_reaches_the_ipopt_optimum():
    config = get_preset("bogdanov")
    res = plan(config, horizon=80, polish=True)
    assert res.cost == pytest.approx(paper_cost(config, res.states, res.controls), rel=1e-9)
    assert res.cost <= IPOPT_BEST * 1.01
    assert res.cost == pytest.approx(IPOPT_BEST, rel=1e-6)
    assert res.candidates["zeros"] <= IPOPT_BEST * 1.01  # iLQR from zeros already gets there
