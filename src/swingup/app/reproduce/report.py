"""The Markdown of a reproduce folder: Table I, the convergence table and ``report.md``
(settings, tables, verdicts, where the setup differs from the paper, figures)."""

from __future__ import annotations

import math

import numpy as np

from swingup.app.config import Config
from swingup.app.reproduce.paper import LABELS

#: Timed and batched runs "agree" while their states differ by less than this.
AGREEMENT = 1e-6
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
