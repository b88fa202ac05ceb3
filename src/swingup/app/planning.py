"""Open-loop trajectory optimisation: one swing-up plan over N steps from x0.

The problem is the config's model and cost over N steps (``Problem`` in
``swingup.problem``):

    minimise  J = sum_{k<N} ( e_k^T Q e_k + R u_k^2 ) + terminal_scale * e_N^T Q e_N
    s.t.      x_{k+1} = F(x_k, u_k),  x_0 given,  |u_k| <= u_max,

with e = x - x* (angle errors wrapped to [-pi, pi)) plus the config's optional shaping
terms (``angle_cos``, ``cart_wall``; zero in the ``paper`` and ``bogdanov`` presets).

The swing-up cost has many local minima (``benchmarks/plan_vs_ipopt.md``: from hanging,
costs from 272 k to 2.2 M), so ``plan`` is a small multi-start:

1. **Initial guesses** (``guesses``, tried in this order):

   - ``"zeros"``: zero force.
   - ``"random"``: ``random_seeds`` sequences uniform in [-random_scale, random_scale] N
     (default 3 of +-10 N) from ``numpy.random.default_rng(config.seed)``.
   - ``"mpc"``: the forces of a closed-loop MPC run of the config's DDP/iLQR controller
     (iLQR when the config names MPPI; its horizon is ``config.horizon``) over the same N
     steps, simulated on the model itself with key ``jax.random.key(config.seed)``.  It
     runs through ``swingup.sim.simulate_timed``, a Python loop over the compiled
     controller step, so it shares that compiled step with ``swingup.app.runner.run`` of the
     same config instead of compiling a whole ``simulate`` scan.  With an MPC horizon that
     sees the swing-up (>= ~25 steps at dt = 0.05 for the heavy pendulum) this seed
     reaches the best known optimum in a few dozen iterations; with the paper's horizon
     of 10 the closed loop does not swing up and the seed is poor.

2. **Globalisation**: iLQR (``second_order=False``; its Gauss-Newton Hessian is positive
   semi-definite, so it descends reliably from far away) from every guess, all guesses in
   one ``jax.vmap``-ed call, ``max_iterations`` (500) and relative ``tolerance`` (1e-10).
3. Keep the lowest final cost; ties within 1e-9 relative (the same optimum) go to the
   earliest guess.  Optionally (``polish=True``) refine it with full DDP
   (``second_order=True``) started from the iLQR plan and its feedback gains
   (``xs_init``/``K_init``); the polished plan is kept only if it is cheaper.

Measured on the ``bogdanov`` preset from hanging with N = 80 (2-core CPU): zeros and all
three random guesses reach J = 272 313.65297 in 240-262 iLQR iterations (6e-10 above the
IPOPT optimum 272 313.6528); the MPC seed with the preset's horizon 10 ends at 600 913
(its batched rollouts round as ``systems.trig``'s polynomials do).
The DDP polish reaches 272 313.652808 (the IPOPT optimum) in 2 iterations but costs a
second compilation (~15 s), hence off by default.

    from swingup.app.presets import get_preset
    from swingup.app.planning import plan, save_plan

    result = plan(get_preset("bogdanov"), horizon=80)
    result.cost, result.initial_guess, result.candidates
    save_plan(result, "runs/plan-bogdanov")      # plan.npz, plan.json, plan.png
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app.build import build_controller, build_model, build_problem, ddp_settings
from swingup.app.config import Config, validate
from swingup.errors import ConfigError
from swingup.metrics import goal_error
from swingup.sim import simulate_timed
from swingup.solvers import ddp
from swingup.status import Status
from swingup.task import GOAL_THRESHOLD

GUESSES = ("zeros", "random", "mpc")


@dataclass(frozen=True)
class PlanResult:
    """An open-loop plan: ``states`` (N+1, 6), ``controls`` (N, 1) and its cost J.

    ``iterations`` counts iLQR plus polishing iterations of the returned plan;
    ``initial_guess`` names the guess it came from (``zeros``, ``random0``.., ``mpc``);
    ``candidates`` maps every guess to its final iLQR cost (NaN if its rollout diverged).
    """

    states: np.ndarray
    controls: np.ndarray
    cost: float
    iterations: int
    status: Status
    initial_guess: str
    candidates: dict[str, float]
    polished: bool = False
    config: Config | None = field(default=None, repr=False)
    details: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def horizon(self) -> int:
        return len(self.controls)

    @property
    def t(self) -> np.ndarray:
        dt = self.config.dt if self.config is not None else 1.0
        return np.arange(self.horizon + 1) * dt


def _solve(problem, x0, us, settings):
    return ddp.solve(problem, x0, us, settings)


def _solve_from(problem, x0, us, xs, K, settings):
    return ddp.solve(problem, x0, us, settings, None, xs, K)


def _total_cost(problem, xs, us):
    return problem.total_cost(xs, us)


# Module-level compiled functions, so repeated plans of the same shapes never recompile
# (and no small op runs eagerly: each eager op would be compiled on its own).
_solve_batch = jax.jit(jax.vmap(_solve, in_axes=(None, None, 0, None)))
_polish = jax.jit(_solve_from)
_cost = jax.jit(_total_cost)


def plan(
    config: Config,
    horizon: int | None = None,
    x0: Sequence[float] | None = None,
    *,
    guesses: Sequence[str] = GUESSES,
    random_seeds: int = 3,
    random_scale: float = 10.0,
    max_iterations: int = 500,
    tolerance: float = 1e-10,
    polish: bool = False,
) -> PlanResult:
    """Best open-loop plan over ``horizon`` steps (default ``config.horizon``) from ``x0``
    (default ``config.x0``); see the module docstring for the multi-start strategy.

    Raises ``ConfigError`` for an invalid config, horizon, x0 or guess name.
    """
    N = config.horizon if horizon is None else horizon
    if isinstance(N, bool) or not isinstance(N, int | np.integer) or N < 1:
        raise ConfigError(f"horizon must be a positive integer, got {N!r}")
    N = int(N)
    given = config.x0 if x0 is None else x0
    n = len(config.x0)
    try:
        x0 = np.asarray(given, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"x0 must be {n} finite numbers, got {given!r}") from None
    if x0.shape != (n,) or not np.all(np.isfinite(x0)):
        raise ConfigError(f"x0 must be {n} finite numbers (shape ({n},)), got {x0.tolist()}")
    config = validate(dataclasses.replace(config, x0=[float(v) for v in x0]))
    unknown = [g for g in guesses if g not in GUESSES]
    if unknown or not guesses:
        raise ConfigError(
            f"unknown initial guess {unknown[0] if unknown else '(none)'!r}; "
            f"choose from {', '.join(GUESSES)}"
        )
    if max_iterations < 1:
        raise ConfigError(f"max_iterations must be a positive integer, got {max_iterations}")
    if "random" in guesses and not (isinstance(random_seeds, int) and random_seeds >= 1):
        raise ConfigError(f"random_seeds must be an integer >= 1, got {random_seeds!r}")
    if "random" in guesses and not (math.isfinite(random_scale) and random_scale > 0):
        raise ConfigError(f"random_scale must be a positive force in N, got {random_scale!r}")

    problem = build_problem(config, N)
    x = jnp.asarray(config.x0, dtype=float)
    m = problem.control_dim
    names: list[str] = []
    starts: list[np.ndarray] = []
    details: dict[str, Any] = {"horizon": N, "timings_s": {}}
    timings = details["timings_s"]

    if "zeros" in guesses:
        names.append("zeros")
        starts.append(np.zeros((N, m)))
    if "random" in guesses:
        rng = np.random.default_rng(config.seed)
        for i in range(random_seeds):
            names.append(f"random{i}")
            us = rng.uniform(-random_scale, random_scale, (N, m))
            starts.append(np.clip(us, -config.u_max, config.u_max))
    if "mpc" in guesses:
        t0 = time.perf_counter()
        controller_name = config.controller if config.controller in ("ddp", "ilqr") else "ilqr"
        mpc_config = dataclasses.replace(config, controller=controller_name)
        controller = build_controller(mpc_config)
        key = jax.random.key(config.seed)
        loop = simulate_timed(controller, problem.dynamics, x, N, key)
        us = np.asarray(loop.controls)
        timings["mpc"] = time.perf_counter() - t0
        details["mpc_controller"] = controller_name
        details["mpc_horizon"] = mpc_config.horizon
        details["mpc_closed_loop_cost"] = float(_cost(problem, loop.states, loop.controls))
        names.append("mpc")
        starts.append(np.where(np.isfinite(us), us, 0.0))

    settings = dataclasses.replace(
        ddp_settings(config, second_order=False),
        max_iterations=int(max_iterations),
        tolerance=float(tolerance),
    )
    t0 = time.perf_counter()
    sols = jax.block_until_ready(_solve_batch(problem, x, np.stack(starts), settings))
    timings["ilqr"] = time.perf_counter() - t0

    costs = np.asarray(sols.cost, dtype=float)
    iterations = np.asarray(sols.iterations)
    statuses = np.asarray(sols.status)
    candidates = {name: float(c) for name, c in zip(names, costs, strict=True)}
    details["candidate_iterations"] = dict(zip(names, map(int, iterations), strict=True))
    details["candidate_status"] = {
        n: Status(int(s)).name for n, s in zip(names, statuses, strict=True)
    }
    finite = np.isfinite(costs)
    best = 0
    if finite.any():
        # Ties (within 1e-9 relative: the same optimum) go to the earliest guess.
        lowest = np.min(costs[finite])
        best = int(np.flatnonzero(finite & (costs <= lowest + 1e-9 * abs(lowest)))[0])
    states, controls = sols.xs[best], sols.us[best]
    cost, status, its = costs[best], Status(int(statuses[best])), int(iterations[best])
    polished = False

    if polish and finite.any():
        t0 = time.perf_counter()
        s2 = dataclasses.replace(settings, second_order=True)
        sol2 = jax.block_until_ready(_polish(problem, x, controls, states, sols.K[best], s2))
        timings["polish"] = time.perf_counter() - t0
        details["polish_cost"] = float(sol2.cost)
        details["polish_status"] = Status(int(sol2.status)).name
        if np.isfinite(float(sol2.cost)) and float(sol2.cost) < cost:
            states, controls, cost = sol2.xs, sol2.us, float(sol2.cost)
            status, its = Status(int(sol2.status)), its + int(sol2.iterations)
            polished = True

    if not finite.any():
        status = Status.DIVERGED
    return PlanResult(
        states=np.asarray(states),
        controls=np.asarray(controls),
        cost=float(cost),
        iterations=its,
        status=status,
        initial_guess=names[best],
        candidates=candidates,
        polished=polished,
        config=config,
        details=details,
    )


def save_plan(result: PlanResult, out_dir: str | os.PathLike) -> Path:
    """Write ``plan.npz`` (t, states, controls, cost, ...), ``plan.json`` (summary),
    ``config.json`` (when the result carries its config) and ``plan.png``; return the folder.

    Files are written atomically; ``plan.json`` is written last.
    """
    from swingup.app.output import (
        prepare_output_dir,
        write_figure,
        write_json,
        write_npz,
        writing,
    )
    from swingup.app.plots import plot_states

    out = prepare_output_dir(out_dir)
    names = list(result.candidates)
    t = result.t
    model = None if result.config is None else build_model(result.config)
    task = None if model is None else model.task
    target = None if result.config is None else np.asarray(result.config.cost.target)
    errors = np.asarray(goal_error(result.states, target, task))
    threshold = GOAL_THRESHOLD if task is None else task.threshold
    summary = {
        "cost": result.cost,
        "horizon": result.horizon,
        "iterations": result.iterations,
        "status": result.status.name,
        "initial_guess": result.initial_guess,
        "polished": result.polished,
        "candidates": result.candidates,
        "final_goal_error": float(errors[-1]),
        "ends_at_goal": bool(errors[-1] < threshold),
        "max_abs_u": float(np.max(np.abs(result.controls))),
        **result.details,
    }
    with writing(out):
        write_npz(
            out / "plan.npz",
            {
                "t": t,
                "states": result.states,
                "controls": result.controls,
                "cost": np.asarray(result.cost),
                "goal_error": errors,
                "candidate_names": np.asarray(names),
                "candidate_costs": np.asarray([result.candidates[n] for n in names]),
            },
        )
        if result.config is not None:
            write_json(out / "config.json", result.config.to_dict())
        title = (
            f"Open-loop plan, N = {result.horizon}: J = {result.cost:.9g} "
            f"(from {result.initial_guess})"
        )
        u_max = None if result.config is None else result.config.u_max
        fig = plot_states(
            t, result.states, result.controls, errors, title=title, u_max=u_max, system=model
        )
        write_figure(out / "plan.png", fig)
        write_json(out / "plan.json", summary)
    return out
