"""The IPOPT (CasADi) reference planner: model, dynamics consistency, optimality, options."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import HANGING

pytest.importorskip("casadi")

from benchmarks.ipopt_reference import (  # noqa: E402
    BOGDANOV,
    best_ipopt_plan,
    interpolated_states,
    ipopt_plan,
    ode,
    rk4_step,
    rollout,
    trajectory_cost,
)

PHYS = {k: BOGDANOV[k] for k in ("m0", "m1", "m2", "L1", "L2", "g")}
STEP = dict(PHYS, dt=BOGDANOV["dt"])
COST = {k: BOGDANOV[k] for k in ("Q", "R", "terminal_scale")}
X_SMALL = np.array([0.1, 0.0, 0.25, -0.3, -0.15, 0.2])  # small angles, both rods
N_SHORT = 20


@pytest.fixture(scope="module")
def short_plan():
    return ipopt_plan(X_SMALL, N_SHORT, **BOGDANOV)


def test_model_golden_value():
    """PAPER.md: x = 0, u = 1 gives x_dot = [0, 0.607142857143, 0, -1.5, 0, 0.285714285714]."""
    expected = [0.0, 0.607142857143, 0.0, -1.5, 0.0, 0.285714285714]
    np.testing.assert_allclose(ode(np.zeros(6), 1.0, **PHYS), expected, atol=1e-11)


def test_model_matches_swingup_model(rng):
    """The reference's own model equals swingup's (correct gravity term), and so does RK4."""
    from swingup import CartDoublePendulum
    from swingup.systems import rk4

    model = CartDoublePendulum(**PHYS)
    for _ in range(20):
        x = rng.uniform([-2, -3, -np.pi, -8, -np.pi, -8], [2, 3, np.pi, 8, np.pi, 8])
        u = rng.uniform(-50, 50)
        np.testing.assert_allclose(
            ode(x, u, **PHYS), np.asarray(model.ode(x, u)), rtol=1e-12, atol=1e-10
        )
        np.testing.assert_allclose(
            rk4_step(x, u, **STEP), np.asarray(rk4(model, x, u, STEP["dt"])), atol=1e-11
        )


def test_cost_wraps_angles():
    xs = np.zeros((3, 6))
    xs[1, 2] = 2 * np.pi + 0.1  # same as 0.1
    xs[2, 4] = -2 * np.pi - 0.2  # same as -0.2, terminal
    cost = trajectory_cost(xs, np.array([1.0, -2.0]), **COST)
    expected = 1000 * 0.1**2 + 0.3 * 5.0 + 10 * 1000 * 0.2**2
    assert cost == pytest.approx(expected, rel=1e-12)


def test_solution_satisfies_dynamics(short_plan):
    res = short_plan
    assert res["success"], res["status"]
    assert res["states"].shape == (N_SHORT + 1, 6)
    assert res["controls"].shape == (N_SHORT, 1)
    # IPOPT's own (multiple-shooting) states are the roll-out of its own controls ...
    xs_ms, us_ms = res["states_multiple_shooting"], res["controls_multiple_shooting"]
    np.testing.assert_allclose(rollout(X_SMALL, us_ms, **STEP), xs_ms, atol=1e-6, rtol=0)
    np.testing.assert_array_equal(xs_ms[0], X_SMALL)
    # ... the returned pair is an exact roll-out, and the costs agree
    np.testing.assert_array_equal(rollout(X_SMALL, res["controls"], **STEP), res["states"])
    assert res["max_deviation"] < 1e-6
    assert res["cost"] == pytest.approx(res["cost_multiple_shooting"], rel=1e-9)
    assert res["cost"] == pytest.approx(
        trajectory_cost(res["states"], res["controls"], **COST), rel=1e-12
    )


def test_cost_beats_hand_made_controls(short_plan):
    t = np.arange(N_SHORT) * BOGDANOV["dt"]
    hand_made = {
        "zeros": np.zeros(N_SHORT),
        "push +": np.full(N_SHORT, 5.0),
        "push -": np.full(N_SHORT, -5.0),
        "sine": 10.0 * np.sin(2 * np.pi * t),
        "random": np.random.default_rng(0).uniform(-10, 10, N_SHORT),
    }
    for name, us in hand_made.items():
        cost = trajectory_cost(rollout(X_SMALL, us, **STEP), us, **COST)
        assert short_plan["cost"] <= cost, name


def test_solution_is_a_local_minimum(short_plan):
    """Small perturbations of the controls (single shooting) never lower the cost."""
    us = short_plan["controls"][:, 0]
    base = short_plan["cost"]
    rng = np.random.default_rng(1)
    for _ in range(10):
        d = rng.standard_normal(N_SHORT)
        for eps in (1e-3, -1e-3):
            v = us + eps * d
            assert trajectory_cost(rollout(X_SMALL, v, **STEP), v, **COST) >= base * (1 - 1e-12)


def test_control_bound_is_respected():
    u_max = 2.0
    res = ipopt_plan(X_SMALL, N_SHORT, **BOGDANOV, u_max=u_max)
    assert res["success"], res["status"]
    assert np.max(np.abs(res["controls"])) <= u_max + 1e-7
    free = ipopt_plan(X_SMALL, N_SHORT, **BOGDANOV)
    assert np.max(np.abs(free["controls"])) > u_max  # the bound is active
    assert res["cost"] >= free["cost"]


def test_general_parameters_and_target():
    """Other physics and a shifted target: the plan ends near the target."""
    params = dict(BOGDANOV, m0=1.0, m1=0.1, m2=0.1, L1=0.5, L2=0.5)
    params.update(Q=np.diag([1000.0, 10, 100, 1, 100, 1]), target=[0.5, 0, 0, 0, 0, 0])
    res = ipopt_plan(np.zeros(6), 40, **params)
    assert res["success"], res["status"]
    assert abs(res["states"][-1, 0] - 0.5) < 0.05
    phys = {k: params[k] for k in ("m0", "m1", "m2", "L1", "L2", "g", "dt")}
    np.testing.assert_array_equal(rollout(np.zeros(6), res["controls"], **phys), res["states"])


def test_best_plan_picks_lowest_cost():
    best = best_ipopt_plan(X_SMALL, N_SHORT, **BOGDANOV, n_random=2, use_mpc_seed=False)
    costs = [r["cost"] for r in best["runs"] if r["success"]]
    assert best["cost"] == pytest.approx(min(costs), rel=1e-9)
    assert best["seed"] in {r["seed"] for r in best["runs"]}
    assert {r["seed"] for r in best["runs"]} == {
        "zeros",
        "random0",
        "random1",
        "interpolated",
        "homotopy",
    }


def test_bad_initial_guesses_raise():
    with pytest.raises(ValueError):
        ipopt_plan(X_SMALL, N_SHORT, **BOGDANOV, us_init=np.zeros(N_SHORT + 1))
    with pytest.raises(ValueError):
        ipopt_plan(X_SMALL, N_SHORT, **BOGDANOV, xs_init=np.zeros((N_SHORT, 6)))


def test_interpolated_states_guess():
    xs = interpolated_states(np.array(HANGING), 10, ramp_steps=5)
    assert xs.shape == (11, 6)
    np.testing.assert_allclose(xs[0], HANGING)
    np.testing.assert_allclose(xs[5:], 0.0)
    assert xs[2, 2] == pytest.approx(np.pi * 0.6)


def test_missing_casadi_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)  # makes `import casadi` fail
    from benchmarks import ipopt_reference as ipopt

    monkeypatch.setattr(ipopt, "_SOLVER_CACHE", {})
    with pytest.raises(ImportError, match=r"pip install 'swingup\[test\]' for casadi"):
        ipopt.ipopt_plan(X_SMALL, 5, **BOGDANOV)


# Best known optimum of the N = 80 hanging swing-up (benchmarks/plan_vs_ipopt.md).
BEST_HANGING_COST = 272313.6528


@pytest.mark.slow
def test_hanging_swing_up_reaches_best_known_optimum():
    best = best_ipopt_plan(np.array(HANGING), 80, **BOGDANOV)
    assert best["success"]
    assert best["cost"] == pytest.approx(BEST_HANGING_COST, rel=1e-6)
    assert best["cost"] == pytest.approx(best["cost_multiple_shooting"], rel=1e-9)
    by_seed = {r["seed"]: r["cost"] for r in best["runs"]}
    # the closed-loop MPC seed finds it; zero controls stay in a much worse stationary point
    assert by_seed["mpc"] == pytest.approx(BEST_HANGING_COST, rel=1e-6)
    assert by_seed["zeros"] > 2 * BEST_HANGING_COST
    # the swing-up ends balanced near the target
    final_angles = (best["states"][-1, [2, 4]] + np.pi) % (2 * np.pi) - np.pi
    assert np.max(np.abs(final_angles)) < 0.05
