"""swingup beside crocoddyl (C++ DDP/FDDP), a hand-written Numba iLQR
(``benchmarks.handwritten``) and pytorch_mppi on the same problems, timed in the same
process (``swingup bench --compare``; needs ``pip install '.[bench]'``).

The pinocchio model
-------------------
A prismatic joint along x (the cart, mass m0) carries a revolute joint about y (rod 1),
which carries a second revolute joint about y at distance L1 (rod 2); each rod is a
uniform rod of mass m_i and length L_i, centre of mass at L_i/2 along the rod, inertia
m_i L_i^2 / 12 about its centre.  The rotation R_y(theta) takes the rod's axis z to
(sin theta, 0, cos theta), so pinocchio's angle is swingup's (from the upward vertical),
except that pinocchio's second angle is *relative*: q = (p, th1, th2 - th1).
``check_dynamics`` compares swingup's accelerations with pinocchio's ABA.

The shared problem
------------------
To give both solvers literally the same optimal control problem, the cost is a weighted
square of the pinocchio coordinates (no angle wrapping), a user-style JAX cost here
(``RelativeStateCost``) and crocoddyl's own residuals there:

    l(x, u) = sum_i w_i z_i^2 + R u^2,   l_N(x) = s sum_i w_i z_i^2,
    z = (p, th1, th2 - th1, p_dot, th1_dot, th2_dot - th1_dot),

with the paper's weights moved onto z, semi-implicit Euler on both sides (crocoddyl's
``IntegratedActionModelEuler`` is the symplectic Euler too; dt = 0.05 s at H = 10, and a
0.5 s horizon at H = 50 too, see ``dt_for``).  crocoddyl solves from each state of
swingup's own closed loop, so both solve the same sequence of problems.  Its actuation is
full (force and two joint torques) with a control weight of 1e14 on each torque: they stay
below 1e-9 N m and the optimum is within 1e-8 (relative) of swingup's.  (Boxing them to
[0, 0] instead makes crocoddyl's box solvers take ~20 iterations per warm step.)  Its own
C++ ``SolverDDP`` and ``SolverFDDP`` solve it.  crocoddyl's activation is 1/2 r^T W r,
hence W = 2 w, and it multiplies a running cost by dt.  ``compare_crocoddyl`` also
checks that both reach the same cost at every step.

pytorch_mppi gets the paper's MPPI problem (tracking cost with wrapped angles) written in
batched torch; its running cost is evaluated at the state *after* each step, so its
terminal cost is (s - 1) times the state cost and the total differs from ours by the
constant cost of x0 only (the same weights).

Timing protocol: every tool solves from the states of swingup's closed loop one after
another in a bare loop, warm-starting from its own previous solution; swingup replays its
loop's solves the same way (``_closed_loop_and_replay``), and its times inside the closed
loop are reported beside them.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.handwritten import handwritten_mpc, handwritten_mppi_mpc, swingup_initial_plan
from benchmarks.problems import (
    MPPI_SIGMA,
    MPPI_TEMPERATURE,
    PAPER_Q,
    PAPER_R,
    TERMINAL_SCALE,
    TORQUE_PENALTY,
    X0,
    dt_for,
    relative_weights,
    shared_problem,
    to_relative,
)
from swingup.systems import CartDoublePendulum, Discretization
from swingup.systems.cart_double_pendulum import solve_sym3


def pinocchio_model(model: CartDoublePendulum | None = None):
    """The cart and two uniform rods as a pinocchio ``Model`` (see the module docstring)."""
    import pinocchio as pin

    model = CartDoublePendulum() if model is None else model
    m0, m1, m2, L1, L2, g = (float(getattr(model, k)) for k in ("m0", "m1", "m2", "L1", "L2", "g"))
    pm = pin.Model()
    pm.gravity.linear = np.array([0.0, 0.0, -g])

    def rod(m, L):
        return pin.Inertia(m, np.array([0.0, 0.0, L / 2]), np.diag([m * L**2 / 12] * 2 + [0.0]))

    cart = pm.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "cart")
    pm.appendBodyToJoint(cart, pin.Inertia(m0, np.zeros(3), np.zeros((3, 3))), pin.SE3.Identity())
    j1 = pm.addJoint(cart, pin.JointModelRY(), pin.SE3.Identity(), "rod1")
    pm.appendBodyToJoint(j1, rod(m1, L1), pin.SE3.Identity())
    j2 = pm.addJoint(j1, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0.0, 0.0, L1])), "rod2")
    pm.appendBodyToJoint(j2, rod(m2, L2), pin.SE3.Identity())
    return pm


def check_dynamics(states: np.ndarray, forces: np.ndarray, model=None):
    """Max |swingup - pinocchio ABA| over the accelerations (p_dd, th1_dd, th2_dd) of
    ``states`` (N, 6) under ``forces`` (N,), and the max |acceleration| for scale."""
    import pinocchio as pin

    model = CartDoublePendulum() if model is None else model
    pm = pinocchio_model(model)
    data = pm.createData()
    ode = jax.jit(jax.vmap(model.ode))
    ours = np.asarray(ode(jnp.asarray(states), jnp.asarray(forces)[:, None]))[:, 1::2]
    z = to_relative(states)
    theirs = []
    for zi, f in zip(z, forces, strict=True):
        a = pin.aba(pm, data, zi[:3], zi[3:], np.array([f, 0.0, 0.0]))
        theirs.append([a[0], a[1], a[1] + a[2]])  # back to the absolute second angle
    theirs = np.array(theirs)
    return float(np.max(np.abs(ours - theirs))), float(np.max(np.abs(theirs)))


def crocoddyl_problem(horizon: int, x0_relative: np.ndarray):
    """crocoddyl ShootingProblem of ``shared_problem(horizon)`` (one thread)."""
    import crocoddyl

    state = crocoddyl.StateMultibody(pinocchio_model())
    actuation = crocoddyl.ActuationModelFull(state)
    W = 2.0 * relative_weights()  # crocoddyl's activation is 1/2 r^T W r
    dt = dt_for(horizon)

    def costs(scale, with_control):
        # the integrated model multiplies a running cost by dt (not the terminal one)
        scale = scale / dt if with_control else scale
        cost = crocoddyl.CostModelSum(state, actuation.nu)
        act = crocoddyl.ActivationModelWeightedQuad(scale * W)
        res = crocoddyl.ResidualModelState(state, np.zeros(6), actuation.nu)
        cost.addCost("state", crocoddyl.CostModelResidual(state, act, res), 1.0)
        if with_control:
            w_u = np.array([2 * PAPER_R, 2 * TORQUE_PENALTY, 2 * TORQUE_PENALTY]) / dt
            act_u = crocoddyl.ActivationModelWeightedQuad(w_u)
            res_u = crocoddyl.ResidualModelControl(state, actuation.nu)
            cost.addCost("control", crocoddyl.CostModelResidual(state, act_u, res_u), 1.0)
        return cost

    def model(cost, dt):
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, cost)
        return crocoddyl.IntegratedActionModelEuler(dam, dt)

    running = model(costs(1.0, True), dt)
    terminal = model(costs(TERMINAL_SCALE, False), 0.0)
    problem = crocoddyl.ShootingProblem(x0_relative, [running] * horizon, terminal)
    problem.nthreads = 1
    return problem


def _plant(horizon: int):
    return Discretization(CartDoublePendulum(), dt_for(horizon), "semi_implicit_euler")


CROCODDYL_TH_STOP = 1e-5


def crocoddyl_mpc(
    states: np.ndarray, horizon: int, solver_name: str = "SolverFDDP", th_stop=CROCODDYL_TH_STOP
) -> dict:
    """crocoddyl solving the shared problem from each of ``states`` (N, 6) in turn -- the
    states of swingup's own closed loop, so both solve the same sequence of problems --
    warm-started by shifting its previous solution; per-solve times, iterations, costs.

    ``th_stop`` 1e-5: from a cold start at H = 10 crocoddyl then ends within 1e-7 of the
    optimum (cost 5600.38), tighter than swingup's stop (predicted decrease below 1e-6 of
    the cost); its default 1e-9 only adds iterations at rounding level."""
    import crocoddyl

    problem = crocoddyl_problem(horizon, to_relative(states[0]))
    solver = getattr(crocoddyl, solver_name)(problem)
    solver.th_stop = th_stop
    rng = np.random.default_rng(0)
    us = [np.array([u, 0.0, 0.0]) for u in rng.uniform(-1.0, 1.0, horizon)]
    xs = list(problem.rollout(us))
    times, iterations, costs = [], [], []
    for x in states:
        problem.x0 = to_relative(x)
        xs[0] = problem.x0
        t0 = time.perf_counter()
        solver.solve(xs, us, 50, False)
        times.append(time.perf_counter() - t0)
        iterations.append(solver.iter)
        costs.append(solver.cost)
        sx, su = [np.array(a) for a in solver.xs], [np.array(a) for a in solver.us]
        xs, us = sx[1:] + sx[-1:], su[1:] + su[-1:]
    return {"times": np.array(times), "iterations": np.array(iterations), "cost": costs}


def _closed_loop_and_replay(controller, horizon: int, steps: int) -> dict:
    """swingup's closed loop on the shared plant (``simulate_timed``), then the same
    controller timed again solving from the loop's states in a bare loop (``replay``), as
    the other tools are.  The dict also carries ``replay``, a function that repeats the
    bare loop (for interleaved rounds, ``interleaved_rounds``), and the ``controller``."""
    from swingup.sim import simulate_timed

    run = simulate_timed(controller, _plant(horizon), jnp.asarray(X0), steps, jax.random.key(0))
    states = np.asarray(run.states[:-1])

    def again() -> np.ndarray:
        times, controls = replay(controller, states)
        out["replay_max_control_gap"] = max(
            out.get("replay_max_control_gap", 0.0),
            float(np.max(np.abs(controls - out["controls"]))),
        )
        return times

    out = {
        "times": np.asarray(run.solve_time),
        "iterations": np.asarray(run.info.iterations),
        "cost": np.asarray(run.info.cost),
        "compile_s": run.compile_time,
        "states": states,
        "controls": np.asarray(run.controls),
        "finite": bool(np.isfinite(np.asarray(run.states)).all()),
        "replay": again,
        "controller": controller,
    }
    out["replay_times"] = again()
    return out


def replay(controller, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-solve times and controls of ``controller`` solving from ``states`` in turn in a
    bare loop: no plant calls between the solves (those evict the solver's code and data
    from the cache and cost swingup 20-60 us per step, benchmarks/RESULTS.md).  Started
    from x0 = ``X0`` and key 0 like the closed loop, it repeats its solves exactly (same
    states, same warm starts and keys); the step program comes from the compile cache."""
    from swingup.control.realtime import compile_step

    step = compile_step(controller, jnp.asarray(X0), jax.random.key(0))
    times, controls = [], []
    for x in states:
        t0 = time.perf_counter()
        controls.append(step(x))
        times.append(time.perf_counter() - t0)
    return np.array(times), np.array(controls)


#: Rounds of the interleaved comparisons (``interleaved_rounds``).
ROUNDS = 3


def interleaved_rounds(timers: dict, rounds: int = ROUNDS) -> dict[str, list[float]]:
    """Warm medians [ms] per round of each timer (a function returning per-solve times,
    the first solve cold), the timers run in turn within each round: a slow phase of this
    shared machine then slows every tool of a round alike, and ratios are taken per round."""
    if rounds < 1:
        raise ValueError(f"interleaved_rounds needs at least one round, got {rounds}")
    out = {name: [] for name in timers}
    for _ in range(rounds):
        for name, timer in timers.items():
            out[name].append(1e3 * float(np.median(timer()[1:])))
    return out


def _timer(fn, *args, finite: list | None = None):
    """A timer for ``interleaved_rounds``: ``fn(*args)``'s per-solve ``times`` (its
    ``finite`` flag appended to ``finite`` when given)."""

    def timer() -> np.ndarray:
        result = fn(*args)
        if finite is not None:
            finite.append(result["finite"])
        return result["times"]

    return timer


def _ratio_summary(theirs: list[float], ours: list[float]) -> dict:
    """Median, min and max over the rounds of the per-round ratio theirs / ours."""
    r = np.asarray(theirs) / np.asarray(ours)
    return {"median": float(np.median(r)), "min": float(r.min()), "max": float(r.max())}


def swingup_mpc(horizon: int, steps: int, second_order: bool) -> dict:
    """swingup's iLQR / DDP on the shared problem (``_closed_loop_and_replay``)."""
    from swingup.control import DDPController
    from swingup.solvers.ddp import DDPSettings

    controller = DDPController(shared_problem(horizon), DDPSettings(50, second_order))
    return _closed_loop_and_replay(controller, horizon, steps)


def _summary(run: dict, rounds_ms: list[float]) -> dict:
    """Warm-step figures of a run: ``warm_median_ms`` is the median over the interleaved
    rounds (``rounds_ms``) of the solver timed in a loop of solves alone (crocoddyl,
    swingup's replay); ``closed_loop_*`` inside swingup's closed loop; the spread and
    iterations are those of the first pass, and ``per_iteration_ms`` is the warm median
    over the median iterations per solve (not the median of per-solve ratios)."""
    bare = run.get("replay_times", run["times"])[1:]
    it = run["iterations"][1:]
    out = {
        "warm_median_ms": float(np.median(rounds_ms)),
        "warm_median_ms_rounds": rounds_ms,
        "warm_p10_ms": 1e3 * float(np.percentile(bare, 10)),
        "warm_p90_ms": 1e3 * float(np.percentile(bare, 90)),
        "iterations_median": float(np.median(it)),
        "per_iteration_ms": float(np.median(rounds_ms)) / max(float(np.median(it)), 1.0),
        "final_step_cost": float(run["cost"][-1]),
    }
    if "replay_times" in run:
        out["closed_loop_warm_median_ms"] = 1e3 * float(np.median(run["times"][1:]))
        out["replay_max_control_gap"] = run["replay_max_control_gap"]
    return out


def _max_rel_gap(ours, theirs) -> float:
    """Largest relative gap of the warm solves' costs (the first, cold solve excluded)."""
    ours, theirs = np.asarray(ours)[1:], np.asarray(theirs)[1:]
    return float(np.max(np.abs(ours - theirs) / np.abs(theirs)))


def compare_crocoddyl(horizons=(10, 50), steps: int = 100, rounds: int = ROUNDS) -> dict:
    """swingup iLQR / DDP vs crocoddyl FDDP / DDP and the hand-written Numba iLQR
    (``benchmarks.handwritten``), warm MPC step, same process, on the states of
    swingup's iLQR closed loop (its DDP runs its own loop from the same x0).  Every tool is
    timed solving from those states in a bare loop (``replay``), in ``rounds`` interleaved
    rounds (``interleaved_rounds``); the ratios are medians of the per-round ratios (their
    range beside them).  The ``closed_loop`` ratios use swingup's times inside its closed
    loop instead.  The Numba loop starts from swingup's initial plan, so it must return
    swingup's iLQR controls (``handwritten_max_control_gap``)."""

    out = {}
    for H in horizons:
        ilqr, ddp = swingup_mpc(H, steps, False), swingup_mpc(H, steps, True)
        states, plan = ilqr["states"], swingup_initial_plan(H)
        # each tool timed with the arguments of its checked run
        fddp_args, ddp_args = (states, H, "SolverFDDP"), (states, H, "SolverDDP")
        fddp, croc_ddp = crocoddyl_mpc(*fddp_args), crocoddyl_mpc(*ddp_args)
        hand = handwritten_mpc(states, H, *plan)
        ms = interleaved_rounds(
            {
                "swingup_ilqr": ilqr["replay"],
                "swingup_ddp": ddp["replay"],
                "crocoddyl_fddp": _timer(crocoddyl_mpc, *fddp_args),
                "crocoddyl_ddp": _timer(crocoddyl_mpc, *ddp_args),
                "handwritten_numba_ilqr": _timer(handwritten_mpc, states, H, *plan),
            },
            rounds,
        )
        row = {
            "rounds": rounds,
            "swingup_ilqr": _summary(ilqr, ms["swingup_ilqr"]),
            "swingup_ddp": _summary(ddp, ms["swingup_ddp"]),
            "crocoddyl_fddp": _summary(fddp, ms["crocoddyl_fddp"]),
            "crocoddyl_ddp": _summary(croc_ddp, ms["crocoddyl_ddp"]),
            "handwritten_numba_ilqr": {
                **_summary(hand, ms["handwritten_numba_ilqr"]),
                "compile_s": hand["compile_s"],
            },
            # same states, same problem: the optimal costs must agree, with both solvers
            "max_rel_cost_gap_ilqr_vs_fddp_warm": _max_rel_gap(ilqr["cost"], fddp["cost"]),
            "max_rel_cost_gap_ilqr_vs_crocoddyl_ddp_warm": _max_rel_gap(
                ilqr["cost"], croc_ddp["cost"]
            ),
            # same algorithm from the same plan: the same controls
            "handwritten_max_control_gap": float(
                np.max(np.abs(hand["controls"] - ilqr["controls"]))
            ),
        }
        best_croc = np.minimum(ms["crocoddyl_fddp"], ms["crocoddyl_ddp"])
        for name in ("ilqr", "ddp"):
            ratio = _ratio_summary(best_croc, ms[f"swingup_{name}"])
            row[f"ratio_crocoddyl_best_over_swingup_{name}"] = ratio["median"]
            row[f"ratio_crocoddyl_best_over_swingup_{name}_range"] = [ratio["min"], ratio["max"]]
            row[f"ratio_crocoddyl_best_over_swingup_{name}_closed_loop"] = float(
                np.median(best_croc) / row[f"swingup_{name}"]["closed_loop_warm_median_ms"]
            )
        ratio = _ratio_summary(ms["handwritten_numba_ilqr"], ms["swingup_ilqr"])
        row["ratio_handwritten_over_swingup_ilqr"] = ratio["median"]
        row["ratio_handwritten_over_swingup_ilqr_range"] = [ratio["min"], ratio["max"]]
        out[f"H{H}"] = row
    return out


# ---- pytorch_mppi ------------------------------------------------------------------------------


def _torch_pendulum(torch, dtype, dt: float):
    """Batched torch versions of the model's semi-implicit Euler step of ``dt`` and the
    paper cost."""
    model = CartDoublePendulum()
    d1, d2, d3, d4, d5, d6, f1, f2 = (float(c) for c in model.coefficients())
    Q = torch.tensor(PAPER_Q, dtype=dtype)

    def step(x, u):
        p, pd, th1, th1d, th2, th2d = x.unbind(-1)
        f = u[:, 0]
        s1, c1, s2, c2 = torch.sin(th1), torch.cos(th1), torch.sin(th2), torch.cos(th2)
        s12, c12 = s1 * c2 - c1 * s2, c1 * c2 + s1 * s2
        w1, w2 = th1d**2, th2d**2
        r0 = f + d2 * s1 * w1 + d3 * s2 * w2
        r1 = f1 * s1 - d5 * s12 * w2
        r2 = f2 * s2 + d5 * s12 * w1
        acc = solve_sym3(d1, d2 * c1, d3 * c2, d4, d5 * c12, d6, r0, r1, r2)  # plain arithmetic
        v = [pd + dt * acc[0], th1d + dt * acc[1], th2d + dt * acc[2]]
        return torch.stack([p + dt * v[0], v[0], th1 + dt * v[1], v[1], th2 + dt * v[2], v[2]], -1)

    def state_cost(x):
        e = x.clone()
        e[..., 2::2] = torch.remainder(e[..., 2::2] + np.pi, 2 * np.pi) - np.pi
        return (Q * e**2).sum(-1)

    def running(x, u):
        return state_cost(x) + PAPER_R * (u**2).sum(-1)

    def terminal(states, actions):
        return (TERMINAL_SCALE - 1.0) * state_cost(states[..., -1, :])

    return step, running, terminal


def pytorch_mppi_controller(samples: int, horizon: int, dtype):
    """pytorch_mppi's ``MPPI`` on the paper's problem at ``dt_for(horizon)``: noise
    covariance sigma^2 (its argument is a covariance), swingup's temperature, zero initial
    controls (its default is a random draw)."""
    import torch
    from pytorch_mppi import MPPI

    step, running, terminal = _torch_pendulum(torch, dtype, dt_for(horizon))
    return MPPI(
        step,
        running,
        6,
        torch.tensor([[MPPI_SIGMA**2]], dtype=dtype),
        num_samples=samples,
        horizon=horizon,
        device="cpu",
        terminal_state_cost=terminal,
        lambda_=MPPI_TEMPERATURE,
        U_init=torch.zeros(horizon, 1, dtype=dtype),
    )


def pytorch_mppi_mpc(
    samples: int, horizon: int, states: np.ndarray, dtype: str, threads: int
) -> dict:
    """pytorch_mppi's ``command`` from each of ``states`` in turn (swingup's closed-loop
    states, as for crocoddyl), its own warm start shifted between the calls."""
    import torch

    torch.set_num_threads(threads)
    tdtype = getattr(torch, dtype)
    ctrl = pytorch_mppi_controller(samples, horizon, tdtype)
    times, finite = [], True
    for x in states:
        state = torch.tensor(x, dtype=tdtype)
        t0 = time.perf_counter()
        u = ctrl.command(state)
        times.append(time.perf_counter() - t0)
        finite = finite and bool(torch.isfinite(u).all())
    return {"times": np.array(times), "finite": finite}


def swingup_mppi_problem(horizon: int):
    """The paper's problem at ``dt_for(horizon)``, as swingup's MPPI solves it."""
    from swingup.app import build_problem, get_preset
    from swingup.app.config import apply_overrides

    return build_problem(apply_overrides(get_preset("paper"), {"dt": dt_for(horizon)}), horizon)


def swingup_mppi_mpc(samples: int, horizon: int, steps: int, dtype: str) -> dict:
    """swingup's MPPI on the paper's problem at ``dt_for(horizon)``
    (``_closed_loop_and_replay``)."""
    from swingup.control import MPPIController
    from swingup.solvers.mppi import MPPISettings

    problem = swingup_mppi_problem(horizon)
    settings = MPPISettings(
        samples=samples, sigma=MPPI_SIGMA, temperature=MPPI_TEMPERATURE, dtype=dtype
    )
    return _closed_loop_and_replay(MPPIController(problem, settings), horizon, steps)


def _threaded_replay(run: dict, threads: int):
    """A timer of ``run``'s controller on ``threads`` host threads replaying ``run``'s
    states (``replay``); ``run["threaded_max_control_gap"]`` keeps the largest difference
    from the closed loop's controls (the threaded step gives the same numbers)."""
    import dataclasses

    controller = dataclasses.replace(run["controller"], threads=threads)

    def again() -> np.ndarray:
        times, controls = replay(controller, run["states"])
        gap = float(np.max(np.abs(controls - run["controls"])))
        run["threaded_max_control_gap"] = max(run.get("threaded_max_control_gap", 0.0), gap)
        return times

    return again


def compare_pytorch_mppi(
    cases=((100, 10), (1024, 50), (4096, 50)), steps: int = 60, rounds: int = ROUNDS
) -> dict:
    """swingup MPPI vs pytorch_mppi at equal K and H (float32 both) and the hand-written
    Numba MPPI (float64, ``benchmarks.handwritten``), warm MPC step: all solve from the
    states of swingup's closed loop in a bare loop (``dt_for(H)``, i.e. the paper's 0.5 s
    horizon, as for crocoddyl: at 50 ms the H = 50 closed loops run away, the cart 136 m
    off within 60 steps, and pytorch_mppi's own closed loop at K = 100 ran to NaN states,
    so its times were of NaN arithmetic).  ``pytorch_mppi_controls_finite`` is False where
    pytorch_mppi returned a NaN control: at σ = 80 N some samples overflow float32 and its
    weights do not exclude their NaN costs (swingup gives them weight 0); it still
    simulates and weighs all K samples, so its time is that of the full solve.

    pytorch_mppi runs with 1 and with 2 torch threads, the Numba loop serial and with its
    samples spread over Numba's threads (on a busy 2-core machine two threads can be far
    slower; the 2-thread runs get 10 states); each ratio, a median of per-round ratios
    over ``rounds`` interleaved rounds (``interleaved_rounds``), uses the faster variant.
    So does swingup's where its samples make more than one block: one thread and two
    (``swingup.control.threaded``; ``ratio_pytorch_mppi_over_swingup_1_thread`` is the
    ratio with one)."""
    from swingup.solvers.mppi import MPPISettings
    from swingup.solvers.mppi_noise import block_shape

    out = {}
    for K, H in cases:
        run = swingup_mppi_mpc(K, H, steps, "float32")
        finite: list[bool] = []
        hand_finite: list[bool] = []
        states = run["states"]
        ours = {"swingup_1_thread": run["replay"]}
        if block_shape(MPPISettings(samples=K))[0] > 1:
            ours["swingup_2_threads"] = _threaded_replay(run, 2)
        ms = interleaved_rounds(
            {
                **ours,
                "pytorch_mppi_1_thread": _timer(
                    pytorch_mppi_mpc, K, H, states, "float32", 1, finite=finite
                ),
                "pytorch_mppi_2_threads": _timer(
                    pytorch_mppi_mpc, K, H, states[:10], "float32", 2, finite=finite
                ),
                "handwritten_numba_serial": _timer(
                    handwritten_mppi_mpc, K, H, states, False, finite=hand_finite
                ),
                "handwritten_numba_parallel": _timer(
                    handwritten_mppi_mpc, K, H, states[:10], True, finite=hand_finite
                ),
            },
            rounds,
        )
        theirs = np.minimum(ms["pytorch_mppi_1_thread"], ms["pytorch_mppi_2_threads"])
        hand = np.minimum(ms["handwritten_numba_serial"], ms["handwritten_numba_parallel"])
        swingup = np.min([ms[name] for name in ours], axis=0)
        ratio = _ratio_summary(theirs, swingup)
        one_thread = _ratio_summary(theirs, ms["swingup_1_thread"])
        hand_ratio = _ratio_summary(hand, swingup)
        medians = {f"{name}_warm_median_ms": float(np.median(v)) for name, v in ms.items()}
        out[f"K{K}-H{H}"] = {
            "dt": dt_for(H),
            "rounds": rounds,
            "swingup_closed_loop_finite": run["finite"],
            "pytorch_mppi_controls_finite": all(finite),
            "handwritten_controls_finite": all(hand_finite),
            **medians,
            "swingup_warm_median_ms": float(np.median(swingup)),
            "swingup_best_warm_median_ms_rounds": swingup.tolist(),
            "swingup_closed_loop_warm_median_ms": 1e3 * float(np.median(run["times"][1:])),
            "pytorch_mppi_best_warm_median_ms_rounds": theirs.tolist(),
            "handwritten_best_warm_median_ms_rounds": hand.tolist(),
            "ratio_pytorch_mppi_over_swingup": ratio["median"],
            "ratio_pytorch_mppi_over_swingup_range": [ratio["min"], ratio["max"]],
            "ratio_pytorch_mppi_over_swingup_1_thread": one_thread["median"],
            "ratio_pytorch_mppi_over_swingup_1_thread_range": [
                one_thread["min"],
                one_thread["max"],
            ],
            "ratio_handwritten_over_swingup": hand_ratio["median"],
            "ratio_handwritten_over_swingup_range": [hand_ratio["min"], hand_ratio["max"]],
            "replay_max_control_gap": run["replay_max_control_gap"],
            "threaded_max_control_gap": run.get("threaded_max_control_gap"),
        }
    return out


def run_comparisons(quick: bool = False) -> dict:
    states = np.random.default_rng(0).uniform(-3, 3, (200, 6))
    forces = np.random.default_rng(1).uniform(-50, 50, 200)
    err, scale = check_dynamics(states, forces)
    if quick:
        croc = compare_crocoddyl(horizons=(10,), steps=30, rounds=2)
        torch_ = compare_pytorch_mppi(cases=((100, 10),), steps=20, rounds=2)
    else:
        croc, torch_ = compare_crocoddyl(), compare_pytorch_mppi()
    return {
        "dynamics_vs_pinocchio_aba": {"max_abs_error": err, "max_abs_acceleration": scale},
        "crocoddyl": croc,
        "pytorch_mppi": torch_,
    }
