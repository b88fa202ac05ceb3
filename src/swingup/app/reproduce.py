"""``swingup reproduce``: the paper's section III rerun, table for table and figure for figure.

    from swingup.app import get_preset
    from swingup.app.reproduce import reproduce, save

    raw = reproduce(get_preset("paper"), runs=10)     # dict of numpy arrays
    save("runs/reproduce", raw, get_preset("paper"))  # raw.npz, config.json, tables, figures

The experiment (paper section III): DDP (full second order), iLQR (what the authors' code
ran) and MPPI, from the three initial states of eq. (14) -- both rods at 45, 90 and 180
degrees -- ``runs`` runs each, run r with the PRNG key ``jax.random.key(seed + r)``
(MPPI's noise; DDP's random initial control sequence, the paper's Algorithm 1).  So run r
from a state is exactly ``swingup run --preset P --controller C --x0 ... --seed <seed + r>``
(P the reproduced preset, ``paper`` by default).

- Runs: by default every run goes through ``sim.simulate_timed`` (one compiled controller
  step called from Python, each call timed after ``block_until_ready``, compile time kept
  apart), so trajectories and timings come from the same runs and each controller is
  compiled once.  With ``batched=True`` all runs of a controller are one compiled call,
  ``vmap`` of ``sim.simulate`` over runs and initial states, and only the first
  ``timed_runs`` runs of each state are repeated through the timed path (the report says
  how far they agree).  Under ``vmap`` a solver's while-loop runs until its slowest lane
  stops and the batched program is a second compilation, so on a 2-core CPU batching was
  the slower choice (measured on the shared machine, whole command: paper preset 170 s
  batched vs 137 s timed; default preset 9 min 42 s vs 4 min 31 s, of which DDP 223 s
  batched vs 116 s timed); it pays where many cores or an accelerator run the lanes in
  parallel.
- Horizon study (the paper's claim that long horizons make DDP's backward pass
  ill-conditioned): one open-loop full-DDP solve from hanging per run and horizon in
  ``horizons``, from the random initial controls of Algorithm 1.

Everything written (``tables``, ``verdicts``, the figures) is a function of the raw arrays
that ``save`` stores in ``raw.npz`` and of ``config.json``, so ``swingup plot DIR``
rebuilds all of it without rerunning (``write_outputs``).
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app.build import (
    build_controller,
    build_model,
    build_plant,
    build_problem,
    ddp_settings,
)
from swingup.app.config import CONTROLLERS, Config, apply_overrides, validate
from swingup.app.output import atomic_open, prepare_output_dir, write_figure, write_json, write_npz
from swingup.errors import ConfigError
from swingup.metrics import GOAL_THRESHOLD, episode_metrics, goal_error, ran_away
from swingup.sim import simulate, simulate_timed
from swingup.solvers import ddp
from swingup.status import Status
from swingup.systems.cart_double_pendulum import CartDoublePendulum

#: The initial states of paper eq. (14): (name, both rod angles in degrees).
PAPER_STATES = (("upper_right", 45.0), ("horizontal", 90.0), ("downward", 180.0))
LABELS = {"ddp": "DDP", "ilqr": "iLQR", "mppi": "MPPI"}
#: Table I of the paper [s per MPC step]: (mean over the first 5 steps, mean over all).
#: The authors' "DDP" code ran iLQR, so their DDP row is the reference for both.
PAPER_TIMES = {"ddp": (7.5, 0.58), "ilqr": (7.5, 0.58), "mppi": (0.8, 0.8)}
#: Mean steps to goal error < 0.2 reported in the paper's text.
PAPER_STEPS = {"ddp": 24.2, "ilqr": 24.2, "mppi": 40.3}
DEFAULT_HORIZONS = (10, 40)
#: |final cart position| above this counts as "the cart did not return" [m].
CART_TOLERANCE = 0.05
#: Growth in the share of Gauss-Newton retries (longest vs shortest horizon) that counts
#: as "Q_uu is ill-conditioned more often at long horizons".
GN_SHARE_MARGIN = 0.1
#: Timed and batched runs "agree" while their states differ by less than this.
AGREEMENT = 1e-6
FIGURES = {
    "upper_right": "fig4_upper_right.png",
    "horizontal": "fig3_horizontal.png",
    "downward": "fig2_downward.png",
}

Progress = Callable[[str, int, int], None]


def paper_states() -> np.ndarray:
    """The three initial states of eq. (14), (3, 6)."""
    return np.array(
        [[0.0, 0.0, math.radians(a), 0.0, math.radians(a), 0.0] for _, a in PAPER_STATES]
    )


def _batched(controller, plant, x0s, keys, steps):
    return jax.vmap(lambda x0, key: simulate(controller, plant, x0, steps, key))(x0s, keys)


_batched_jit = jax.jit(_batched, static_argnames="steps")


def _open_loop(problem, x0, us, settings):
    sol = jax.vmap(lambda u: ddp.solve(problem, x0, u, settings))(us)
    newton = jnp.nanmean(sol.history.newton, axis=-1)
    mu = jnp.nanmax(jnp.maximum(sol.history.mu1, sol.history.mu2), axis=-1)
    return sol.status, sol.cost, sol.iterations, newton, mu


_open_loop_jit = jax.jit(_open_loop, static_argnames="settings")


def reproduce(
    config: Config,
    runs: int = 10,
    steps: int | None = None,
    timed_runs: int | None = None,
    horizons: tuple[int, ...] = DEFAULT_HORIZONS,
    controllers: tuple[str, ...] = CONTROLLERS,
    batched: bool = False,
    progress: Progress | None = None,
) -> dict[str, np.ndarray]:
    """Run the experiment; return the raw arrays (see the module docstring and ``save``).

    ``steps`` defaults to ``config.steps``; ``config.x0`` and ``config.controller`` are
    replaced by the paper's states and each of ``controllers``.  ``timed_runs`` (only with
    ``batched``, default 1) is the number of runs per state repeated on the timed path;
    without batching every run is timed (T = R).  ``progress(description,
    done, total)`` is called as the work advances.  Shapes, with C controllers, S = 3
    states, R runs, T timed runs, N steps, G horizons: ``states`` (C, S, R, N+1, 6),
    ``controls`` (C, S, R, N, 1), ``iterations``/``status``/``fallback`` (C, S, R, N),
    ``timed_solve_time``/``timed_iterations`` (C, S, T, N), ``timed_compile_time`` (C, S, T)
    [s], with ``batched`` also ``timed_states`` (C, S, T, N+1, 6); ``simulation_time`` (C,)
    [s]; ``horizon_*`` (G, R).
    """
    steps = config.steps if steps is None else steps
    if timed_runs is None:
        timed_runs = 1 if batched else runs
    elif not batched and timed_runs != runs:
        raise ConfigError("without batching every run is timed; timed_runs applies to batched runs")
    for name, value, low in (("runs", runs, 1), ("steps", steps, 1), ("timed_runs", timed_runs, 0)):
        if not isinstance(value, int) or value < low:
            raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    if timed_runs > runs:
        raise ConfigError(f"timed_runs ({timed_runs}) cannot exceed runs ({runs})")
    if not controllers:
        raise ConfigError(f"no controllers given; choose from {', '.join(CONTROLLERS)}")
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise ConfigError(f"unknown controller(s) {unknown}; choose from {', '.join(CONTROLLERS)}")
    repeated = [c for i, c in enumerate(controllers) if c in controllers[:i]]
    if repeated:
        raise ConfigError(f"controller {repeated[0]!r} is listed more than once")
    if any(not isinstance(h, int) or h < 1 for h in horizons):
        raise ConfigError(f"horizons must be positive integers, got {horizons}")
    config = validate(apply_overrides(config, {"steps": steps}))
    states0 = paper_states()
    S, T, N = len(states0), timed_runs, steps
    seeds = config.seed + np.arange(runs)
    total = len(controllers) * ((1 + S * T * N) if batched else S * runs * N) + len(horizons)
    done = 0

    def report(description: str, advance: int = 0) -> None:
        nonlocal done
        done += advance
        if progress is not None:
            progress(description, done, total)

    t_start = time.perf_counter()
    per_controller = [
        _controller_runs(config, name, states0, seeds, N, T, batched, report)
        for name in controllers
    ]
    raw = {k: np.stack([d[k] for d in per_controller]) for k in per_controller[0]}
    raw.update(_horizon_study(config, horizons, states0[-1], seeds, report))
    raw.update(
        controllers=np.array(controllers),
        state_names=np.array([n for n, _ in PAPER_STATES]),
        x0=states0,
        seeds=seeds,
        horizons=np.array(horizons, dtype=np.int64),
        dt=np.array(config.dt),
        threshold=np.array(GOAL_THRESHOLD),
        wall_time_s=np.array(time.perf_counter() - t_start),
    )
    return raw


def _controller_runs(config, name, states0, seeds, N, T, batched, report):
    """One controller's runs from every state: arrays (S, R, ...).  ``batched``: all runs
    in one vmap-ed call, then the first T runs of each state again through the timed
    path; otherwise every run through the timed path (its trajectory is the one timed)."""
    S, R = len(states0), len(seeds)
    label = LABELS[name]
    cfg = apply_overrides(config, {"controller": name})
    controller, plant = build_controller(cfg), build_plant(cfg)
    t0 = time.perf_counter()
    out: dict[str, np.ndarray] = {}
    if batched:
        report(f"{label}: compiling and simulating {S * R} runs (batched)")
        x0s = jnp.asarray(np.repeat(states0, R, axis=0))
        keys = jax.vmap(jax.random.key)(jnp.asarray(np.tile(seeds, S)))
        batch = jax.block_until_ready(_batched_jit(controller, plant, x0s, keys, N))
        out["states"] = np.asarray(batch.states).reshape(S, R, N + 1, -1)
        out["controls"] = np.asarray(batch.controls).reshape(S, R, N, -1)
        for field in ("iterations", "status", "fallback"):
            out[field] = np.asarray(getattr(batch.info, field)).reshape(S, R, N)
        report(f"{label}: timing", 1)
    timed = T if batched else R
    episodes = [[None] * timed for _ in range(S)]
    for s in range(S):
        for r in range(timed):
            text = f"{label}: {'timing ' if batched else ''}run {r + 1}/{timed} from "
            text += f"{PAPER_STATES[s][1]:g} deg"
            if s == 0 and r == 0:
                text += " (compiling the step first)"
            episodes[s][r] = simulate_timed(
                controller,
                plant,
                states0[s],
                N,
                jax.random.key(int(seeds[r])),
                on_step=lambda k, text=text: report(text, 1),
            )

    def stack(get) -> np.ndarray:
        return np.array([[get(e) for e in row] for row in episodes]).reshape(S, timed, -1)

    out["timed_solve_time"] = stack(lambda e: e.solve_time)
    out["timed_compile_time"] = stack(lambda e: e.compile_time).reshape(S, timed)
    out["timed_iterations"] = stack(lambda e: e.info.iterations)
    states = stack(lambda e: e.states).reshape(S, timed, N + 1, -1)
    if batched:
        out["timed_states"] = states
    else:
        out["states"] = states
        out["controls"] = stack(lambda e: e.controls).reshape(S, R, N, -1)
        for field in ("iterations", "status", "fallback"):
            out[field] = stack(lambda e, f=field: getattr(e.info, f))
    out["simulation_time"] = np.array(time.perf_counter() - t0)
    return out


HORIZON_FIELDS = (
    "horizon_status",
    "horizon_cost",
    "horizon_iterations",
    "horizon_newton_share",
    "horizon_mu_max",
)


def _horizon_study(config, horizons, x0, seeds, report) -> dict[str, np.ndarray]:
    """Open-loop full DDP from ``x0`` at each horizon, one solve per seed from the random
    initial controls of Algorithm 1: arrays (G, R) named ``HORIZON_FIELDS``."""
    cfg = apply_overrides(config, {"controller": "ddp"})
    settings = ddp_settings(cfg, second_order=True)
    study: dict[str, list] = {k: [] for k in HORIZON_FIELDS}
    for H in horizons:
        report(f"horizon study: open-loop DDP at H = {H}")
        problem = build_problem(cfg, H)
        us = (
            jnp.stack(
                [
                    jax.random.uniform(jax.random.key(int(s)), (H, 1), minval=-1.0, maxval=1.0)
                    for s in seeds
                ]
            )
            * cfg.ddp.init_scale
        )
        result = _open_loop_jit(problem, jnp.asarray(x0), problem.clip(us), settings)
        for k, v in zip(HORIZON_FIELDS, result, strict=True):
            study[k].append(np.asarray(v))
        report(f"horizon study: H = {H} done", 1)
    R = len(seeds)
    return {k: np.stack(v) if v else np.zeros((0, R)) for k, v in study.items()}


# --- per-run metrics, tables and verdicts: functions of the raw arrays ---------------------


def _total_variation(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """sum_k |a_{k+1} - a_k| along ``axis``."""
    return np.sum(np.abs(np.diff(a, axis=axis)), axis=axis)


def run_metrics(raw: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-run metrics, arrays (C, S, R): ``steps`` (first step with goal error < threshold,
    NaN if never), ``reached``, ``stayed``, ``final_error``, ``effort`` (sum u^2 dt [N^2 s]),
    ``max_u`` [N], ``final_p`` [m], ``tv_u`` (total variation of u [N]) and ``tv_angles``
    (total variation of th1 plus th2 [deg]); ``ran_away``: the closed loop reached
    non-finite states or controls.  A run that ran away gets +inf final error, cart
    position, effort, largest force and total variations: the worst value in a median,
    left out of the means and standard deviations (``_mean_std``); its steps to the goal
    count if it got there before running away."""
    states, controls = raw["states"], raw["controls"]
    dt, threshold = float(raw["dt"]), float(raw["threshold"])
    C, S, R = states.shape[:3]
    keys = ("steps", "reached", "stayed", "final_error", "effort", "max_u", "final_p")
    m = {k: np.zeros((C, S, R)) for k in keys}
    for idx in np.ndindex(C, S, R):
        e = episode_metrics(states[idx], controls[idx], dt, threshold)
        values = (
            np.nan if e["steps_to_goal"] is None else e["steps_to_goal"],
            e["goal_reached"],
            e["stayed_at_goal"],
            e["final_goal_error"],
            e["control_effort"],
            e["max_abs_u"],
            e["final_cart_position"],
        )
        for k, v in zip(keys, values, strict=True):
            m[k][idx] = v
    m["reached"], m["stayed"] = m["reached"].astype(bool), m["stayed"].astype(bool)
    m["tv_u"] = _total_variation(controls[..., 0])
    angles = states[..., list(CartDoublePendulum.angle_indices)]
    m["tv_angles"] = np.degrees(_total_variation(angles, axis=-2).sum(-1))
    m["goal_error"] = np.asarray(goal_error(states))
    m["ran_away"] = ran_away(states, controls)
    for key in ("final_error", "effort", "final_p", "tv_u", "tv_angles"):
        m[key] = np.where(m["ran_away"], np.inf, m[key])
    m["max_u"] = np.where(np.isnan(m["max_u"]), np.inf, m["max_u"])  # NaN controls
    return m


def _mean_std(values: np.ndarray) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return math.nan, math.nan
    return float(np.mean(v)), float(np.std(v))


def table1(raw: Mapping[str, np.ndarray]) -> list[dict[str, Any]]:
    """Table I: compute time per MPC step from the timed runs, per controller."""
    rows = []
    for c, name in enumerate(raw["controllers"]):
        times = raw["timed_solve_time"][c]  # (S, T, N)
        iters = raw["timed_iterations"][c]
        first5, overall = PAPER_TIMES[str(name)]
        ours5 = float(np.mean(times[..., :5])) if times.size else math.nan
        ours = float(np.mean(times)) if times.size else math.nan
        solver = str(name) != "mppi"
        rows.append(
            {
                "controller": LABELS[str(name)],
                "timed_episodes": int(np.prod(times.shape[:2])),
                "first5_mean_s": ours5,
                "all_mean_s": ours,
                "median_s": float(np.median(times)) if times.size else math.nan,
                "compile_s": float(raw["timed_compile_time"][c].flat[0])
                if times.size
                else math.nan,
                "iterations_first5": float(np.mean(iters[..., :5]))
                if solver and iters.size
                else math.nan,
                "iterations_mean": float(np.mean(iters)) if solver and iters.size else math.nan,
                "paper_first5_s": first5,
                "paper_all_s": overall,
                "speedup_first5": first5 / ours5,
                "speedup_all": overall / ours,
            }
        )
    return rows


def convergence(raw: Mapping[str, np.ndarray], m: Mapping[str, np.ndarray] | None = None):
    """Steps to goal and final-state metrics per controller and initial state, plus an
    "all" row per controller over every run."""
    m = run_metrics(raw) if m is None else m
    rows = []
    names = [f"{a:g} deg" for _, a in PAPER_STATES] + ["all"]
    for c, name in enumerate(raw["controllers"]):
        for s, state in enumerate(names):
            sel = (c, slice(None)) if state == "all" else (c, s)
            steps = m["steps"][sel]
            row = {
                "controller": LABELS[str(name)],
                "initial_state": state,
                "runs": int(steps.size),
                "reached": int(np.sum(m["reached"][sel])),
                "held": int(np.sum(m["stayed"][sel])),
                "ran_away": int(np.sum(m["ran_away"][sel])),
            }
            row["steps_mean"], row["steps_std"] = _mean_std(steps)
            row["paper_steps"] = PAPER_STEPS[str(name)] if state == "all" else math.nan
            for key in ("final_error", "effort", "final_p", "tv_u", "tv_angles"):
                row[f"{key}_mean"], row[f"{key}_std"] = _mean_std(m[key][sel])
            row["max_u"] = float(np.max(m["max_u"][sel]))
            rows.append(row)
    return rows


def _median_inf(steps: np.ndarray) -> float:
    """Median steps to goal, counting runs that never reach it as infinitely slow."""
    return float(np.median(np.where(np.isnan(steps), np.inf, steps)))


def _compare(pairs: list[tuple[float, float]]) -> str:
    """Verdict on "the first value is lower" over (first, second) pairs, ties set aside:
    'holds' if it is lower in every untied pair, 'does not hold' if in none, else
    'depends'; 'undecided' when every pair is tied (e.g. neither reached the goal)."""
    untied = [(a, b) for a, b in pairs if a != b]
    if not untied:
        return "undecided"
    wins = [a < b for a, b in untied]
    if all(wins):
        return "holds"
    return "does not hold" if not any(wins) else "depends"


def _fmt_steps(x: float) -> str:
    return "never" if not math.isfinite(x) else f"{x:g}"


def verdicts(raw: Mapping[str, np.ndarray], m: Mapping[str, np.ndarray] | None = None):
    """The paper's claims, each with a verdict computed from the data and the numbers
    behind it: list of dicts (claim, verdict, evidence)."""
    m = run_metrics(raw) if m is None else m
    names = [str(n) for n in raw["controllers"]]
    out = []
    angles = [f"{a:g}°" for _, a in PAPER_STATES]
    R = m["steps"].shape[2]
    have = "ddp" in names and "mppi" in names
    d, p = (names.index("ddp"), names.index("mppi")) if have else (0, 0)

    if have:
        pairs = [(_median_inf(m["steps"][d, s]), _median_inf(m["steps"][p, s])) for s in range(3)]
        evidence = "; ".join(
            f"{a}: DDP {_fmt_steps(x)} ({int(m['reached'][d, s].sum())}/{R} reached) vs MPPI "
            f"{_fmt_steps(y)} ({int(m['reached'][p, s].sum())}/{R})"
            for s, (a, (x, y)) in enumerate(zip(angles, pairs, strict=True))
        )
        out.append(
            (
                "DDP needs fewer steps to the goal than MPPI "
                f"(paper: {PAPER_STEPS['ddp']:g} vs {PAPER_STEPS['mppi']:g})",
                _compare(pairs),
                f"median steps to goal error < {float(raw['threshold']):g}, "
                f"a run that never gets there counted as infinite: {evidence}",
            )
        )

        pairs = [
            (np.median(m["final_error"][d, s]), np.median(m["final_error"][p, s])) for s in range(3)
        ]
        evidence = "; ".join(
            f"{a}: DDP {x:.3g} vs MPPI {y:.3g}" for a, (x, y) in zip(angles, pairs, strict=True)
        )
        out.append(
            (
                "DDP ends with a lower goal error than MPPI",
                _compare(pairs),
                f"median final goal error: {evidence}",
            )
        )

        pairs_u = [(np.median(m["tv_u"][d, s]), np.median(m["tv_u"][p, s])) for s in range(3)]
        pairs_a = [
            (np.median(m["tv_angles"][d, s]), np.median(m["tv_angles"][p, s])) for s in range(3)
        ]
        both = [_compare(pairs_u), _compare(pairs_a)]
        verdict = both[0] if both[0] == both[1] else "depends"
        evidence = "; ".join(
            f"{a}: TV(u) DDP {xu:.4g} N vs MPPI {yu:.4g} N, "
            f"TV(θ1)+TV(θ2) DDP {xa:.4g}° vs MPPI {ya:.4g}°"
            for a, (xu, yu), (xa, ya) in zip(angles, pairs_u, pairs_a, strict=True)
        )
        out.append(
            (
                "DDP's trajectories are smoother than MPPI's",
                verdict,
                f"median total variation Σ|x_(k+1) − x_k| over the episode: {evidence}",
            )
        )

        t = {row["controller"]: row for row in table1(raw)}
        ddp5, mppi_all = t["DDP"]["first5_mean_s"], t["MPPI"]["all_mean_s"]
        out.append(
            (
                "MPPI is faster per step than DDP's first steps "
                f"(paper: {PAPER_TIMES['mppi'][1]:g} s vs {PAPER_TIMES['ddp'][0]:g} s)",
                "holds" if mppi_all < ddp5 else "does not hold",
                f"MPPI {1e3 * mppi_all:.3g} ms per step (all steps) vs DDP {1e3 * ddp5:.3g} ms "
                f"(first 5 steps), DDP over all steps {1e3 * t['DDP']['all_mean_s']:.3g} ms; "
                f"compile time apart: DDP {t['DDP']['compile_s']:.1f} s, MPPI "
                f"{t['MPPI']['compile_s']:.1f} s",
            )
        )

    far = {n: float(np.median(np.abs(m["final_p"][c]))) for c, n in enumerate(names)}
    lost = [v > CART_TOLERANCE for v in far.values()]
    verdict = "holds" if all(lost) else "does not hold" if not any(lost) else "depends"
    evidence = ", ".join(f"{LABELS[n]} {v:.3g} m" for n, v in far.items())
    out.append(
        (
            "Keeping the cart at its target is hard",
            verdict,
            f"median |final cart position| over all runs (tolerance {CART_TOLERANCE} m): "
            f"{evidence}",
        )
    )

    horizons = [int(h) for h in raw["horizons"]]
    if horizons:
        bad = ~np.isfinite(raw["horizon_cost"]) | np.isin(
            raw["horizon_status"],
            [Status.DIVERGED, Status.BACKWARD_PASS_FAILED, Status.LINE_SEARCH_FAILED],
        )
        failures = bad.sum(axis=1)
        gn = 1.0 - np.nanmean(raw["horizon_newton_share"], axis=1)
        # "holds" if a solve beyond the shortest horizon fails; "depends" if none fails but
        # Q_uu is indefinite markedly more often at the longest horizon than the shortest.
        order = np.argsort(horizons)
        short, longest = order[0], order[-1]
        if len(horizons) < 2:
            verdict = "not tested"
        elif any(failures[i] > failures[short] for i in order[1:]):
            verdict = "holds"
        elif gn[longest] > gn[short] + GN_SHARE_MARGIN:
            verdict = "depends"
        else:
            verdict = "does not hold"
        evidence = "; ".join(
            f"H = {h}: {failures[i]}/{R} failed, {100 * gn[i]:.0f}% of passes needed the "
            f"Gauss-Newton retry (Q_uu indefinite), max μ {np.nanmax(raw['horizon_mu_max'][i]):.3g}"
            for i, h in enumerate(horizons)
        )
        out.append(
            (
                "Long horizons make DDP numerically unstable",
                verdict,
                f"open-loop full DDP from hanging, random initial controls: {evidence}"
                + (
                    "; no solve fails, but the exact Hessian is indefinite more often at "
                    "long horizons and the solver needs its Gauss-Newton fallback"
                    if verdict == "depends"
                    else ""
                ),
            )
        )
    else:
        out.append(
            ("Long horizons make DDP numerically unstable", "not tested", "no horizons were given")
        )
    return [dict(claim=a, verdict=b, evidence=c) for a, b, c in out]


# --- writing ------------------------------------------------------------------------------

RAW_FILE = "raw.npz"
#: Arrays every reproduce folder's ``RAW_FILE`` holds (``run_batch``, ``run_timed``).
#: What ``write_outputs`` reads from raw.npz (``timed_states`` only with ``batched``).
RAW_REQUIRED = (
    "controllers", "states", "controls", "dt", "threshold", "seeds", "horizons",
    "timed_solve_time", "timed_compile_time", "timed_iterations", "simulation_time",
    "wall_time_s", "horizon_status", "horizon_cost", "horizon_newton_share", "horizon_mu_max",
)  # fmt: skip
TABLE1_COLUMNS = (
    ("controller", "controller", "{}"),
    ("timed_episodes", "timed runs", "{}"),
    ("first5_mean_s", "first 5 steps [ms]", "ms"),
    ("all_mean_s", "all steps [ms]", "ms"),
    ("median_s", "median [ms]", "ms"),
    ("compile_s", "compile [s]", "{:.1f}"),
    ("iterations_first5", "iterations, first 5", "{:.1f}"),
    ("iterations_mean", "iterations, all", "{:.2f}"),
    ("paper_first5_s", "paper: first 5 [s]", "{:g}"),
    ("paper_all_s", "paper: all [s]", "{:g}"),
    ("speedup_first5", "paper / ours, first 5", "{:.0f}×"),
    ("speedup_all", "paper / ours, all", "{:.0f}×"),
)


def _md(text: str) -> str:
    """``text`` as a Markdown table cell: its pipes escaped (``|u|`` would split the row)."""
    return str(text).replace("|", "\\|")


def _cell(value, spec: str) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return "–"
    if spec == "ms":
        return f"{1e3 * value:.3g}"
    return spec.format(value)


def table1_markdown(rows) -> str:
    head = "| " + " | ".join(label for _, label, _ in TABLE1_COLUMNS) + " |"
    sep = "|" + "---|" * len(TABLE1_COLUMNS)
    body = ["| " + " | ".join(_cell(r[k], f) for k, _, f in TABLE1_COLUMNS) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def _pm(mean: float, std: float, spec: str = ".3g") -> str:
    if not math.isfinite(mean):
        return "–"
    return f"{mean:{spec}} ± {std:{spec}}"


def convergence_markdown(rows) -> str:
    head = (
        "| controller | start | reached | held | steps to goal | paper | final goal error "
        "| effort Σu²dt [N²s] | max \\|u\\| [N] | final cart p [m] |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        n = r["runs"]
        lines.append(
            f"| {r['controller']} | {r['initial_state']} | {r['reached']}/{n} | {r['held']}/{n} "
            f"| {_pm(r['steps_mean'], r['steps_std'], '.1f')} "
            f"| {'' if not math.isfinite(r['paper_steps']) else r['paper_steps']} "
            f"| {_pm(r['final_error_mean'], r['final_error_std'])} "
            f"| {_pm(r['effort_mean'], r['effort_std'])} | {r['max_u']:.3g} "
            f"| {_pm(r['final_p_mean'], r['final_p_std'])} |"
        )
    away = [f"{r['controller']} {r['initial_state']} {r['ran_away']}/{r['runs']}"
            for r in rows if r["ran_away"] and r["initial_state"] != "all"]  # fmt: skip
    if away:
        note = (
            "Ran away to non-finite states (their final state, effort and total variation "
            "are left out of the means and standard deviations and count as the worst in "
            "the medians of the claims): "
        )
        lines += ["", note + ", ".join(away) + "."]
    return "\n".join(lines)


def _csv(rows) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _write_text(path: Path, text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)


def load(out_dir: str | Path) -> tuple[dict[str, np.ndarray], Config]:
    """The raw arrays and the resolved config of a reproduce folder."""
    out = Path(out_dir)
    try:
        try:
            with np.load(out / RAW_FILE) as data:
                raw = {k: data[k] for k in data.files}
        except (ValueError, EOFError, zipfile.BadZipFile):  # NumPy's text suggests pickles
            raise ConfigError(
                f"{RAW_FILE} in {str(out)!r} is not a NumPy .npz archive (damaged?): rerun "
                "`swingup reproduce --out DIR`"
            ) from None
        missing = [k for k in RAW_REQUIRED if k not in raw]
        if missing:
            raise ConfigError(
                f"{RAW_FILE} in {str(out)!r} lacks {', '.join(missing)} (damaged, or from "
                "another version): rerun `swingup reproduce --out DIR`"
            )
        config = apply_overrides(Config(), json.loads((out / "config.json").read_text()))
    except FileNotFoundError as err:
        raise ConfigError(
            f"{str(out)!r} is not a reproduce folder: {Path(err.filename).name} is missing "
            "(create one with `swingup reproduce --out DIR`)"
        ) from None
    except (OSError, ValueError, KeyError) as err:
        raise ConfigError(f"cannot read the reproduce folder {str(out)!r}: {err}") from None
    return raw, config


def save(out_dir: str | Path, raw: Mapping[str, np.ndarray], config: Config, **kwargs) -> Path:
    """Write ``raw.npz`` and ``config.json``, then everything derived (``write_outputs``)."""
    out = prepare_output_dir(out_dir)
    config = apply_overrides(config, {"steps": int(raw["controls"].shape[3])})
    write_npz(out / RAW_FILE, dict(raw))
    write_json(out / "config.json", config.to_dict())
    return write_outputs(out, raw, config, **kwargs)


def representative_run(steps: np.ndarray, final_error: np.ndarray) -> int:
    """Index of the median run: ranked by steps to goal (never = last), then final error."""
    order = np.lexsort((final_error, np.where(np.isnan(steps), np.inf, steps)))
    return int(order[(len(order) - 1) // 2])


def write_outputs(
    out_dir: str | Path,
    raw: Mapping[str, np.ndarray],
    config: Config,
    animations: bool = True,
    progress: Progress | None = None,
) -> Path:
    """Tables, figures, animations and report.md from the raw arrays (no simulation)."""
    from swingup.app import plots
    from swingup.app.animation import write_animation

    out = Path(out_dir)
    m = run_metrics(raw)
    t1, conv, claims = table1(raw), convergence(raw, m), verdicts(raw, m)
    _write_text(out / "table1.md", table1_markdown(t1) + "\n")
    _write_text(out / "table1.csv", _csv(t1))
    _write_text(out / "convergence.md", convergence_markdown(conv) + "\n")
    _write_text(out / "convergence.csv", _csv(conv))

    names = [str(n) for n in raw["controllers"]]
    shown = [n for n in ("ddp", "mppi") if n in names] or names[:1]
    dt = float(raw["dt"])
    reps = {
        n: [
            representative_run(m["steps"][names.index(n), s], m["final_error"][names.index(n), s])
            for s in range(len(PAPER_STATES))
        ]
        for n in names
    }

    def runs_from(s: int) -> dict:
        """Per shown controller: states, controls and representative run from start s."""
        return {
            LABELS[n]: (
                raw["states"][names.index(n), s],
                raw["controls"][names.index(n), s],
                reps[n][s],
            )
            for n in shown
        }

    figures = []
    for s, (state, angle) in enumerate(PAPER_STATES):
        if progress is not None:
            progress(f"figure from {angle:g} deg", s, 4)
        runs = runs_from(s)
        fig = plots.plot_comparison(
            runs,
            dt,
            float(raw["threshold"]),
            title=f"{config.preset} preset from θ1 = θ2 = {angle:g}°: "
            + " vs ".join(runs)
            + f" ({raw['states'].shape[2]} runs each)",
        )
        write_figure(out / FIGURES[state], fig)
        figures.append((f"from {angle:g}°", FIGURES[state]))
    down = len(PAPER_STATES) - 1
    title = f"{config.preset} preset, phase portraits from hanging"
    fig = plots.plot_phase(runs_from(down), title=title)
    write_figure(out / "fig5_phase.png", fig)
    figures.append(("phase portraits from hanging", "fig5_phase.png"))

    gifs = []
    if animations:
        system = build_model(config)
        for n in shown:
            if progress is not None:
                progress(f"animating {LABELS[n]}", 3, 4)
            c, r = names.index(n), reps[n][down]
            path = out / f"swingup_{n}.gif"
            write_animation(
                path,
                system,
                raw["states"][c, down, r],
                raw["controls"][c, down, r],
                dt,
                title=f"{LABELS[n]}, {config.preset} preset, seed {int(raw['seeds'][r])}",
            )
            gifs.append((LABELS[n], path.name))
    _write_text(out / "report.md", report_markdown(raw, config, t1, conv, claims, figures, gifs))
    return out


def _plural(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def _differences(config: Config, controllers: list[str]) -> list[str]:
    """Where this run's setup differs from the authors' code (PAPER.md), as stated facts
    (a controller's notes only if it ran)."""
    notes = []
    if config.model.gravity_typo:
        notes.append(
            "The model uses the paper's printed gravity term (m1 + m2)/2 · L1 g "
            "(`--typo`), as the authors' code did."
        )
    else:
        notes.append(
            "The model uses the correct gravity term (m1/2 + m2) L1 g; the paper "
            "prints (m1 + m2)/2 · L1 g and the authors' code used it (rerun with "
            "`--typo` to see its effect)."
        )
    if config.ddp.warm_start == "shift" and {"ddp", "ilqr"} & set(controllers):
        notes.append(
            "DDP/iLQR start from random controls (Algorithm 1) only at step 0 and are "
            "warm-started from the shifted plan afterwards; the authors' code restarted "
            "from random controls at every step, which costs up to 50 iterations per "
            "step and explains much of Table I's 7.5 s / 0.58 s."
        )
    if "ddp" in controllers:
        notes.append(
            '"DDP" here is full second-order DDP as the paper\'s text describes; the '
            "authors' code ran iLQR (Gauss-Newton), reported as the iLQR row."
        )
    if "mppi" in controllers and (config.mppi.horizon or config.horizon) != 15:
        notes.append(
            f"MPPI uses horizon {config.mppi.horizon or config.horizon} (the paper's "
            "text says 10; the authors' code used 15)."
        )
    notes.append(
        "Times are for compiled JAX code on this machine (see the wall time above); "
        "the paper's were Python/NumPy, so only ratios between controllers compare."
    )
    return notes


def _agreement(raw) -> str:
    """How far the timed runs follow the batched runs of the same seeds, per controller."""
    if "timed_states" not in raw:
        return "every run went through the timed path, so the trajectories are the timed runs"
    T = raw["timed_states"].shape[2]
    if T == 0:
        return "no timed runs"
    parts = []
    for c, name in enumerate(raw["controllers"]):
        dev = np.max(np.abs(raw["timed_states"][c] - raw["states"][c, :, :T]), axis=(0, 1, 3))
        above = np.flatnonzero(~(dev < AGREEMENT))
        label = LABELS[str(name)]
        if above.size:
            parts.append(
                f"{label} timed and batched runs agree to {AGREEMENT:g} until step {above[0]}, "
                "then drift apart "
                f"(max |Δx| {np.nanmax(dev):.2g}: a chaotic closed loop amplifies the different "
                "rounding of batched and single runs)"
            )
        else:
            parts.append(f"{label} timed and batched runs agree to {np.max(dev):.1g} throughout")
    return "; ".join(parts)


def report_markdown(raw, config: Config, t1, conv, claims, figures, gifs) -> str:
    """report.md: settings, the two tables, figures, animations, verdicts, differences."""
    C, S, R, N1 = raw["states"].shape[:4]
    agreement = _agreement(raw)
    lines = [
        f"# Reproduction of Liu & Zhang, section III ({config.preset} preset)",
        "",
        f"- {_plural(C, 'controller')} × {_plural(S, 'initial state')} × {_plural(R, 'run')}, "
        f"{_plural(N1 - 1, 'step')} of {float(raw['dt']):g} s, "
        f"horizon {config.horizon}, DDP at most {config.ddp.max_iterations} iterations, "
        f"MPPI {config.mppi.samples} samples; gravity term: "
        f"{'paper typo' if config.model.gravity_typo else 'correct'}; seeds "
        f"{int(raw['seeds'][0])}–{int(raw['seeds'][-1])}.",
        f"- Wall time of the experiment: {float(raw['wall_time_s']):.1f} s (compilation included).",
        f"- Trajectories: {agreement}.",
        "- Simulation time per controller (compilation and all runs): "
        + ", ".join(
            f"{LABELS[str(n)]} {t:.1f} s"
            for n, t in zip(raw["controllers"], raw["simulation_time"], strict=True)
        )
        + ".",
        "- Raw arrays: [raw.npz](raw.npz); resolved config: [config.json](config.json); "
        "`swingup plot DIR` rebuilds every table and figure from them.",
        "",
        "## Table I: compute time per MPC step",
        "",
        table1_markdown(t1),
        "",
        f"Means over {t1[0]['timed_episodes']} timed runs per controller; compile time "
        "is the first compilation of the controller step, never part of the per-step figures. "
        "Files: [table1.md](table1.md), [table1.csv](table1.csv).",
        "",
        f"## Steps to goal error < {float(raw['threshold']):g} and final state",
        "",
        convergence_markdown(conv),
        "",
        "Mean ± std over the runs that reached the goal (steps) or over all runs (the rest). "
        "'held' = stayed below the threshold until the end. "
        "Files: [convergence.md](convergence.md), [convergence.csv](convergence.csv).",
        "",
        "## The paper's claims",
        "",
        "| claim | verdict | numbers |",
        "|---|---|---|",
        *[
            f"| {_md(c['claim'])} | **{_md(c['verdict'])}** | {_md(c['evidence'])} |"
            for c in claims
        ],
        "",
        "## Where this setup differs from the paper",
        "",
        *[f"- {note}" for note in _differences(config, [str(c) for c in raw["controllers"]])],
        "",
        "## Figures",
        "",
        *[f"![{label}]({name})\n" for label, name in figures],
    ]
    if gifs:
        lines += ["## Animations from hanging (median run)", ""]
        lines += [f"![{label}]({name})\n" for label, name in gifs]
    return "\n".join(lines) + "\n"
