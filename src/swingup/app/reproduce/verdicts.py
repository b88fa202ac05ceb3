"""The paper's claims, each with a verdict computed from the raw arrays and the numbers
behind it.

A comparison "the first value is lower" over (first, second) pairs, one per initial
state, *holds* if it is lower in every untied pair, *does not hold* if in none, and
*depends* otherwise (``_compare``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from swingup.app.reproduce.paper import LABELS, PAPER_STATES, PAPER_STEPS, PAPER_TIMES
from swingup.app.reproduce.tables import run_metrics, table1
from swingup.status import Status

#: |final cart position| above this counts as "the cart did not return" [m].
CART_TOLERANCE = 0.05
#: Growth in the share of Gauss-Newton retries (longest vs shortest horizon) that counts
#: as "Q_uu is ill-conditioned more often at long horizons".
GN_SHARE_MARGIN = 0.1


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
