"""Per-run metrics and the tables of the experiment, functions of the raw arrays:
Table I (compute time per MPC step) and the convergence table (steps to the goal, final
state, effort, total variation).

Total variation of a sequence a_0..a_K: TV(a) = sum_k |a_(k+1) - a_k|.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from swingup.app.reproduce.paper import LABELS, PAPER_STATES, PAPER_STEPS, PAPER_TIMES
from swingup.metrics import episode_metrics, goal_error, ran_away
from swingup.systems.cart_double_pendulum import CartDoublePendulum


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
    m["tv_angles"] = np.degrees(
        _total_variation(states[..., list(CartDoublePendulum.angle_indices)], axis=-2).sum(-1)
    )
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
