"""The speed benchmark (``swingup bench``) and its comparisons: every figure is produced, the
float32 MPPI path agrees with float64, the GPU script runs at toy sizes, and -- with the
``[bench]`` extra installed -- our dynamics match pinocchio's ABA, crocoddyl solves the very
same problem, and the torch port of the model used for pytorch_mppi matches ours."""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from swingup.app import bench, build_controller, get_preset
from swingup.app.config import apply_overrides
from swingup.solvers import ddp, mppi, mppi_noise, precision

ROOT = Path(__file__).resolve().parents[1]


def test_bench_case_reports_every_figure():
    r = bench.bench_case("ilqr-paper-H10", steps=6, calls=3)
    for key in ("compile_s", "first_step_ms", "warm_median_ms", "warm_p10_ms", "warm_p90_ms"):
        assert np.isfinite(r[key]) and r[key] > 0, key
    assert r["warm_p10_ms"] <= r["warm_median_ms"] <= r["warm_p90_ms"]
    assert r["iterations_median"] >= 1 and r["horizon"] == 10
    assert r["closed_loop_finite"] is True
    assert set(r["breakdown_ms"]) == {
        "derivatives",
        "backward_pass",
        "forward_rollout",
        "solve_1_iteration",
    }
    assert all(v > 0 for v in r["breakdown_ms"].values())


def test_step_figures_keep_the_cold_step_apart_and_divide_by_iterations():
    times = np.array([0.5, 0.002, 0.004, 0.006, 0.003, 0.001])  # s; step 0 cold
    iterations = np.array([20, 2, 4, 3, 3, 0])
    f = bench.step_figures(times, iterations)
    assert f["first_step_ms"] == pytest.approx(500.0)
    assert f["warm_median_ms"] == pytest.approx(3.0)  # of 2, 4, 6, 3, 1 ms
    assert f["iterations_median"] == 3.0
    assert f["per_iteration_ms"] == pytest.approx(1.0)  # 1, 1, 2, 1, 1 ms per iteration
    assert f["warm_p10_ms"] == pytest.approx(1.4) and f["warm_p90_ms"] == pytest.approx(5.2)


def test_mppi_float32_update_matches_float64():
    """The same perturbations give the same update in single and double precision."""
    controller = build_controller(apply_overrides(get_preset("paper"), {"controller": "mppi"}))
    problem, s64 = controller.problem, controller.settings
    x0 = jnp.array([0.0, 0.0, 0.3, 0.0, 0.3, 0.0])
    us = jnp.zeros((problem.horizon, 1))
    eps = mppi_noise.sample_noise(jax.random.key(3), s64, (s64.samples, problem.horizon, 1), 2.0)
    s32 = dataclasses.replace(s64, temperature=1e4)
    s64 = dataclasses.replace(s64, temperature=1e4)  # smooth weights: rounding-insensitive
    sigma = jnp.array([2.0])
    update = jax.jit(mppi.update, static_argnums=())
    ref = update(problem, x0, us, eps, sigma, s64)
    f32 = precision.cast_floats
    low = update(
        f32(problem, jnp.float32),
        x0.astype(jnp.float32),
        us.astype(jnp.float32),
        eps.astype(jnp.float32),
        sigma.astype(jnp.float32),
        f32(s32, jnp.float32),
    )
    assert low.us.dtype == jnp.float32
    np.testing.assert_allclose(low.us, ref.us, rtol=1e-3, atol=1e-4)
    # solve() with dtype float32 answers in float64, finite
    res = jax.jit(mppi.solve)(
        problem,
        x0,
        us,
        jax.random.key(0),
        dataclasses.replace(controller.settings, dtype="float32"),
    )
    assert res.us.dtype == jnp.float64 and np.all(np.isfinite(res.us))


def test_gpu_script_runs_small():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import gpu_bench
    finally:
        sys.path.pop(0)
    m = gpu_bench.mppi_step(samples=64, horizon=10, calls=2)
    b = gpu_bench.batched_ddp(episodes=2, horizon=5, calls=1, second_order=False)
    assert m["warm_step_ms"] > 0 and m["sample_steps_per_s"] > 0
    assert m["finite_costs"]  # MPPI that works, not diverged rollouts
    assert gpu_bench.mppi_step(samples=64, horizon=100, calls=1)["finite_costs"]  # full H
    assert b["solves_per_s"] > 0


@pytest.mark.slow
def test_ab_trees_null_test_runs():
    """The two-tree A/B script on the same tree twice: both workers answer every block."""
    script = ROOT / "benchmarks" / "ab_trees.py"
    command = [sys.executable, str(script), str(ROOT / "src"), str(ROOT / "src")]
    options = ["--cases", "mppi-paper-K100-H10-f32", "--rounds", "2", "--calls", "20", "--core", ""]
    out = subprocess.run([*command, *options], capture_output=True, text=True, check=True)
    assert "mppi-paper-K100-H10-f32: A " in out.stdout and "B / A" in out.stdout


def test_bench_batched_reports_vmap_and_one_after_another():
    b = bench.bench_batched("mppi-paper-K100-H10-f32", episodes=2, steps=3)
    assert b["episodes_per_s"] > 0 and b["sequential_episodes_per_s"] > 0
    assert b["controller_steps_per_s"] == pytest.approx(3 * b["episodes_per_s"])


needs_pinocchio = pytest.mark.skipif(
    importlib.util.find_spec("pinocchio") is None, reason="needs the [bench] extra (pin)"
)
needs_crocoddyl = pytest.mark.skipif(
    importlib.util.find_spec("crocoddyl") is None, reason="needs the [bench] extra (crocoddyl)"
)
needs_torch = pytest.mark.skipif(
    importlib.util.find_spec("torch") is None or importlib.util.find_spec("pytorch_mppi") is None,
    reason="needs the [bench] extra (torch, pytorch-mppi)",
)


@needs_pinocchio
def test_accelerations_match_pinocchio_aba():
    from benchmarks.compare import check_dynamics
    from swingup.systems import CartDoublePendulum

    rng = np.random.default_rng(0)
    states = rng.uniform(-3.0, 3.0, (100, 6))
    forces = rng.uniform(-50.0, 50.0, 100)
    for model in (CartDoublePendulum(), CartDoublePendulum(m0=1.5, m1=0.5, m2=0.75, L2=0.75)):
        err, scale = check_dynamics(states, forces, model)
        assert err <= 1e-12 * scale, (err, scale)


@needs_crocoddyl
def test_crocoddyl_solves_the_same_problem():
    """Cold solves from the same state reach the same optimal cost, and the comparison
    (both on swingup's closed-loop states) runs and agrees step by step."""
    import crocoddyl

    from benchmarks import compare as bc

    x0 = np.asarray(bc.X0)
    problem = bc.crocoddyl_problem(10, bc.to_relative(x0))
    solver = crocoddyl.SolverFDDP(problem)
    solver.th_stop = 1e-12
    solver.solve([], [], 100, False)
    ours = jax.jit(ddp.solve)(
        bc.shared_problem(10),
        jnp.asarray(x0),
        jnp.zeros((10, 1)),
        ddp.DDPSettings(100, False, tolerance=1e-12),
    )
    assert float(ours.cost) == pytest.approx(solver.cost, rel=1e-7)
    assert np.max(np.abs(np.array(solver.us)[:, 1:])) < 1e-6  # torques: penalised to ~0
    row = bc.compare_crocoddyl(horizons=(10,), steps=5)["H10"]
    assert row["max_rel_cost_gap_ilqr_vs_fddp_warm"] < 1e-3
    assert row["max_rel_cost_gap_ilqr_vs_crocoddyl_ddp_warm"] < 1e-3  # its DDP is timed too
    assert row["ratio_crocoddyl_best_over_swingup_ilqr"] > 0
    # interleaved rounds: every tool timed once per round, the ratio from the rounds
    assert len(row["swingup_ilqr"]["warm_median_ms_rounds"]) == row["rounds"] == bc.ROUNDS
    rounds = np.minimum(
        row["crocoddyl_fddp"]["warm_median_ms_rounds"],
        row["crocoddyl_ddp"]["warm_median_ms_rounds"],
    ) / np.array(row["swingup_ilqr"]["warm_median_ms_rounds"])
    assert row["ratio_crocoddyl_best_over_swingup_ilqr"] == pytest.approx(np.median(rounds))
    with pytest.raises(ValueError, match="at least one round"):
        bc.interleaved_rounds({}, rounds=0)
    # the bare-loop replay repeats the closed loop's solves exactly
    assert row["swingup_ilqr"]["replay_max_control_gap"] < 1e-9
    # the hand-written Numba iLQR, timed in the same rounds, returns swingup's controls
    assert row["handwritten_max_control_gap"] < 1e-8
    hand = np.array(row["handwritten_numba_ilqr"]["warm_median_ms_rounds"])
    assert row["ratio_handwritten_over_swingup_ilqr"] == pytest.approx(
        np.median(hand / np.array(row["swingup_ilqr"]["warm_median_ms_rounds"]))
    )


@needs_torch
def test_torch_model_matches_ours_and_pytorch_mppi_runs():
    import torch

    from benchmarks import compare as bc

    rng = np.random.default_rng(1)
    x = rng.uniform(-2.0, 2.0, (50, 6))
    u = rng.uniform(-20.0, 20.0, (50, 1))
    for horizon in (10, 50):  # dt 0.05 and 0.01
        step, running, terminal = bc._torch_pendulum(torch, torch.float64, bc.dt_for(horizon))
        ours = jax.vmap(bc._plant(horizon).step)(jnp.asarray(x), jnp.asarray(u))
        theirs = step(torch.tensor(x), torch.tensor(u)).numpy()
        np.testing.assert_allclose(theirs, ours, rtol=1e-12, atol=1e-12)
    # ... and its cost is the one swingup's MPPI minimises (angles wrapped: some of these
    # states are a turn or more away), with the noise covariance sigma^2
    x[:, 2::2] = rng.uniform(-8.0, 8.0, (50, 2))
    step, running, terminal = bc._torch_pendulum(torch, torch.float64, bc.dt_for(10))
    problem = bc.swingup_mppi_problem(10)
    stage = jax.vmap(problem.cost.stage)(jnp.asarray(x), jnp.asarray(u))
    np.testing.assert_allclose(running(torch.tensor(x), torch.tensor(u)).numpy(), stage, rtol=1e-12)
    last = torch.tensor(x)[:, None, :]  # pytorch_mppi adds the running state cost at the end
    final = running(last[:, 0], torch.zeros(50, 1)) + terminal(last, None)
    np.testing.assert_allclose(final.numpy(), jax.vmap(problem.cost.terminal)(jnp.asarray(x)))
    ctrl = bc.pytorch_mppi_controller(8, 10, torch.float64)
    np.testing.assert_allclose(ctrl.noise_sigma.numpy(), [[bc.MPPI_SIGMA**2]])
    states = np.tile(np.asarray(bc.X0), (3, 1))
    run = bc.pytorch_mppi_mpc(samples=32, horizon=5, states=states, dtype="float32", threads=1)
    assert np.all(run["times"] > 0) and run["finite"]
    ours = bc.swingup_mppi_mpc(samples=32, horizon=5, steps=4, dtype="float32")
    assert ours["finite"] and ours["replay_max_control_gap"] < 1e-6  # the same solves again
    ours["replay"]()  # a replay in a later round repeats the same solves too
    assert ours["replay_max_control_gap"] < 1e-6
    # the whole comparison at toy size, the hand-written Numba MPPI included
    # (K = 300: two blocks of samples, so swingup runs on one thread and on two)
    rows = bc.compare_pytorch_mppi(cases=((32, 5), (300, 5)), steps=4, rounds=2)
    row = rows["K32-H5"]
    assert "swingup_2_threads_warm_median_ms" not in row
    assert rows["K300-H5"]["swingup_2_threads_warm_median_ms"] > 0
    assert rows["K300-H5"]["threaded_max_control_gap"] < 1e-6  # the same solves
    assert row["handwritten_controls_finite"] and row["swingup_closed_loop_finite"]
    for name in (
        "swingup",
        "swingup_1_thread",
        "pytorch_mppi_1_thread",
        "handwritten_numba_parallel",
    ):
        assert row[f"{name}_warm_median_ms"] > 0, name
    hand = np.array(row["handwritten_best_warm_median_ms_rounds"])
    assert row["ratio_handwritten_over_swingup"] == pytest.approx(
        np.median(hand / np.array(row["swingup_best_warm_median_ms_rounds"]))
    )
