"""Statistics of a sweep's episode rows per cell, and the Markdown table of them.

Success rates come with Wilson 95 % score intervals (``swingup.evaluation.wilson_interval``).

Beside the success counts of ``swingup.metrics.episode_outcome`` (success, held from the
first entry, recovered after an impulse) the summary counts the weaker "ended at the
goal": the final state is at the goal (``swingup.metrics.at_goal`` with the sweep's cart
tolerance), whether or not the error left the goal region after first reaching it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swingup.app.config import jsonable
from swingup.app.sweep.spec import SweepSpec
from swingup.evaluation import wilson_interval
from swingup.metrics import CAUSES, at_goal


def truthy(value: str) -> bool:
    """A boolean read back from a CSV row."""
    return value == "True"


def summarize(spec: SweepSpec, rows: list[dict[str, str]]) -> dict[str, Any]:
    """Per cell: success rate with its Wilson interval, steps to goal, effort, failures by
    cause, solver-failure counts, NaN controls and the largest |u| against the limit."""
    cells = []
    for c, cell in enumerate(spec.cells()):
        mine = [r for r in rows if int(r["cell"]) == c]
        n = len(mine)
        wins = sum(truthy(r["success"]) for r in mine)
        lo, hi = wilson_interval(wins, n)
        steps = [int(r["steps_to_goal"]) for r in mine if r["steps_to_goal"] not in ("", "None")]
        effort = [float(r["control_effort"]) for r in mine]
        up = [r for r in mine if r["up_at_impulse"] == "True"]
        ended = sum(_ended_at_goal(r, spec.cart_tolerance) for r in mine)
        strict = sum(truthy(r["held_from_first_entry"]) for r in mine)
        entry = {
            "cell": c,
            **jsonable(cell),
            "n": n,
            "successes": wins,
            "success_rate": wins / n if n else None,
            "ci95": [lo, hi],
            "held_from_first_entry": strict,
            "held_from_first_entry_ci95": list(wilson_interval(strict, n)),
            "ended_at_goal": ended,
            "ended_at_goal_ci95": list(wilson_interval(ended, n)),
            "steps_to_goal": _quantiles(steps),
            "control_effort": _quantiles(effort),
            "causes": {k: sum(r["cause"] == k for r in mine) for k in CAUSES},
            "nan_controls": sum(int(r["nan_controls"]) for r in mine),
            "max_abs_u": max((float(r["max_abs_u"]) for r in mine), default=0.0),
            "u_max": float(mine[0]["u_max"]) if mine else None,
        }
        for key in (
            "fallback_steps",
            "diverged_steps",
            "line_search_failed_steps",
            "backward_pass_failed_steps",
            "max_iterations_steps",
        ):
            entry[key] = sum(int(r[key]) for r in mine)
        if up:
            rec = sum(truthy(r["success"]) for r in up)
            entry["recovery"] = {
                "up_at_impulse": len(up),
                "recovered": rec,
                "rate": rec / len(up),
                "ci95": list(wilson_interval(rec, len(up))),
            }
        cells.append(entry)
    return {
        "episodes_per_cell": spec.episodes,
        "factors": jsonable(spec.factors),
        "cells": cells,
        "total_episodes": len(rows),
        "total_nan_controls": sum(e["nan_controls"] for e in cells),
    }


def _ended_at_goal(row: dict[str, str], cart_tolerance: float) -> bool:
    """Whether the row's final state is at the goal, the cart within ``cart_tolerance``."""
    error, cart = float(row["final_goal_error"]), float(row["final_cart_position"])
    return bool(at_goal(error, cart, cart_tolerance=cart_tolerance))


def _quantiles(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    q = np.percentile(values, [10, 50, 90])
    return {"p10": float(q[0]), "median": float(q[1]), "p90": float(q[2])}


def summary_markdown(summary: dict[str, Any]) -> str:
    """The summary as a Markdown table, one line per cell."""
    factors = list(summary["factors"])
    head = [*factors, "n", "success", "95% CI", "held from 1st entry", "steps to goal (median)"]
    head += ["failures by cause"]
    head += ["solver failures (LS/BP/diverged steps)", "NaN u", "max \\|u\\|"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in summary["cells"]:
        causes = ", ".join(f"{k} {v}" for k, v in e["causes"].items() if v and k != "success")
        steps = e["steps_to_goal"]
        rate = f"{e['successes']}/{e['n']} ({100 * e['success_rate']:.1f} %)"
        if "recovery" in e:
            r = e["recovery"]
            rate += f"; recovered {r['recovered']}/{r['up_at_impulse']} up at the impulse"
        cells = [str(e[f]) for f in factors]
        cells += [
            str(e["n"]),
            rate,
            f"{100 * e['ci95'][0]:.1f}-{100 * e['ci95'][1]:.1f} %",
            f"{e['held_from_first_entry']}/{e['n']}",
            "-" if steps is None else f"{steps['median']:g}",
            causes or "-",
            f"{e['line_search_failed_steps']}/{e['backward_pass_failed_steps']}"
            f"/{e['diverged_steps']}",
            str(e["nan_controls"]),
            f"{e['max_abs_u']:.2f} (limit {e['u_max']:g})",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
