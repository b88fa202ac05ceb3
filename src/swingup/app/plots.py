"""Figures of trajectories: the six states, the force and the paper's goal error versus time.

Everything here builds ``matplotlib.figure.Figure`` objects directly (Agg canvas), so
nothing touches pyplot's global state: figures are not registered with a GUI, never shown
and are freed when the last reference goes.  Save one with ``fig.savefig(path)``.

    fig = plot_states(t, states, controls, goal_error)   # t (N+1,), states (N+1, 6),
    fig.savefig("states.png")                            # controls (N, 1) or (N,)
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, MultipleLocator, NullFormatter

from swingup.metrics import GOAL_THRESHOLD, ran_away
from swingup.systems.cart_double_pendulum import CartDoublePendulum

_AXIS_LABELS = (
    "cart position $p$",
    "cart velocity $\\dot p$",
    "rod 1 angle $\\theta_1$",
    "rod 1 rate $\\dot\\theta_1$",
    "rod 2 angle $\\theta_2$",
    "rod 2 rate $\\dot\\theta_2$",
)
#: (label, unit, is an angle) of each state, in the order of ``CartDoublePendulum.state_names``
#: (paper eq. 1): the system's units, angles and their rates in degrees.
STATE_LABELS = tuple(
    (label, unit.replace("rad", "deg"), unit.startswith("rad"))
    for label, unit in zip(_AXIS_LABELS, CartDoublePendulum.state_units, strict=True)
)
#: Indices of the rod angles in the state.
ANGLES = CartDoublePendulum.angle_indices

_STATE_COLOR = "tab:blue"
_CONTROL_COLOR = "tab:orange"
_ERROR_COLOR = "tab:green"
_THRESHOLD_COLOR = "tab:red"


def new_figure(figsize: tuple[float, float] = (10.0, 8.0), dpi: int = 120) -> Figure:
    """A Figure on an Agg canvas with constrained layout, outside pyplot."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_states(
    t: np.ndarray,
    states: np.ndarray,
    controls: np.ndarray,
    goal_error: np.ndarray | None = None,
    title: str = "Cart double pendulum",
    threshold: float = GOAL_THRESHOLD,
    u_max: float | None = None,
) -> Figure:
    """The six states, the control force and the goal error versus time.

    Shapes: ``t`` (N+1,) seconds; ``states`` (N+1, 6) in the order of paper eq. (1),
    angles in radians (plotted in degrees, dashed lines at upright = multiples of 360);
    ``controls`` (N,) or (N, 1) in newtons (a zero-order hold; the force limit ``u_max``
    dotted when finite); ``goal_error`` (N+1,) (computed from ``states`` with the paper's
    definition when omitted), on a log scale with the ``threshold`` dashed.
    """
    t = np.asarray(t, dtype=float)
    states = np.asarray(states, dtype=float)
    controls = np.asarray(controls, dtype=float).reshape(len(t) - 1, -1)
    if states.shape != (len(t), 6):
        raise ValueError(f"states must have shape ({len(t)}, 6), got {states.shape}")
    if goal_error is None:
        from swingup.metrics import goal_error as _goal_error

        goal_error = np.asarray(_goal_error(states))
    goal_error = np.asarray(goal_error, dtype=float)

    fig = new_figure()
    axes = fig.subplots(4, 2, sharex=True)
    for i, (label, unit, angle) in enumerate(STATE_LABELS):
        ax = axes.flat[i]
        values = np.degrees(states[:, i]) if angle else states[:, i]
        ax.plot(t, values, color=_STATE_COLOR, lw=1.5)
        ax.set_ylabel(f"{label} [{unit}]")
        uprights = [0.0]
        if angle and i in ANGLES and np.isfinite(values).any():
            # Upright is every multiple of 360 deg: mark those the trajectory spans.
            lo, hi = np.nanmin(values), np.nanmax(values)
            if hi - lo <= 8 * 360:  # the multiples of 360 within 90 deg of the curve
                k = np.arange(np.ceil((lo - 90.0) / 360.0), np.floor((hi + 90.0) / 360.0) + 1)
                uprights = 360.0 * k
            if hi - lo <= 720:
                ax.yaxis.set_major_locator(MultipleLocator(90))
        for level in uprights:
            ax.axhline(level, color="0.5", lw=0.8, ls="--", zorder=0)

    ax_u = axes.flat[6]
    if controls.size:
        edges = t if len(t) == len(controls) + 1 else np.arange(len(controls) + 1)
        for j in range(controls.shape[1]):
            ax_u.stairs(controls[:, j], edges, color=_CONTROL_COLOR, lw=1.5, baseline=None)
    ax_u.axhline(0.0, color="0.5", lw=0.8, ls="--", zorder=0)
    if u_max is not None and np.isfinite(u_max):
        for level in (-u_max, u_max):
            ax_u.axhline(level, color=_THRESHOLD_COLOR, lw=0.8, ls=":", zorder=0)
    ax_u.set_ylabel("force $u$ [N]")

    ax_e = axes.flat[7]
    positive = np.where(goal_error > 0, goal_error, np.nan)
    ax_e.plot(t, positive, color=_ERROR_COLOR, lw=1.5, label="goal error")
    ax_e.axhline(threshold, color=_THRESHOLD_COLOR, lw=1.0, ls="--", label=f"goal ({threshold})")
    if np.isfinite(positive).any():
        ax_e.set_yscale("log")
    ax_e.set_ylabel("goal error [-]")
    ax_e.legend(loc="upper right", fontsize="small", frameon=False)

    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(t[0], t[-1] if len(t) > 1 else t[0] + 1.0)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


#: Upright levels (multiples of 360 deg) drawn at most; a wider angle axis gets none.
MAX_UPRIGHT_LINES = 40

#: Colours of the controllers in the comparison figures.
CONTROLLER_COLORS = {"DDP": "tab:blue", "iLQR": "tab:green", "MPPI": "tab:orange"}


def _band(ax, x, values, color, label, bold, steps=False):
    """Runs (R, K) as a shaded min-max band and the run ``bold`` as a thick line (a
    zero-order hold with ``steps``)."""
    with np.errstate(all="ignore"):
        lo, hi = np.nanmin(values, axis=0), np.nanmax(values, axis=0)
    if steps:  # repeat the last value so the final hold interval is drawn
        x, lo, hi = np.append(x, x[-1] + 1), np.append(lo, lo[-1]), np.append(hi, hi[-1])
        values = np.concatenate([values, values[:, -1:]], axis=1)
    where = "post" if steps else None
    ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0, step=where)
    ax.plot(
        x,
        values[bold],
        color=color,
        lw=2.0,
        label=label,
        drawstyle="steps-post" if steps else "default",
    )


def finite_runs(runs: dict[str, tuple[np.ndarray, np.ndarray, int]]):
    """``runs`` without the runs whose states or controls are not finite (a closed loop
    that ran away to inf/NaN would stretch every axis to ~1e300), the bold index remapped;
    and a note naming what was left out ("" when nothing).  A controller whose runs all
    ran away is dropped; one whose bold run ran away gets its first finite run as the bold
    one, and the note says so."""
    kept, notes = {}, []
    for label, (states, controls, bold) in runs.items():
        states, controls = np.asarray(states), np.asarray(controls)
        ok = ~ran_away(states, controls)
        if ok.all():
            kept[label] = (states, controls, bold)
            continue
        note = f"{label}: {int((~ok).sum())} of {len(ok)} runs ran away (not finite), not drawn"
        if ok.any():
            index = np.flatnonzero(ok)
            if not ok[bold]:
                note += f", bold: run {index[0]} instead of the median run {bold}"
            kept[label] = (
                states[ok],
                controls[ok],
                int(np.searchsorted(index, bold)) if ok[bold] else 0,
            )
        notes.append(note)
    return kept, "; ".join(notes)


def _nothing_to_draw(left_out: str, title: str) -> Figure:
    """The figure when every run of every controller ran away: only the note."""
    fig = new_figure((8.0, 2.0))
    fig.suptitle(f"{title}\n{left_out}")
    return fig


def plot_comparison(
    runs: dict[str, tuple[np.ndarray, np.ndarray, int]],
    dt: float,
    threshold: float = GOAL_THRESHOLD,
    title: str = "",
) -> Figure:
    """Paper figures 2-4: the six states, the force and the goal error against the step.

    ``runs`` maps a controller label to ``(states (R, N+1, 6), controls (R, N, 1), median
    run index)``; each controller is drawn as its median run (bold) over the min-max band of
    all R runs.  Angles in degrees (upright at multiples of 360, dashed), goal error on a
    log scale with ``threshold`` dashed red.  Runs that ran away to non-finite states are
    left out and named in the title (``finite_runs``).
    """
    from swingup.metrics import goal_error

    runs, left_out = finite_runs(runs)
    if not runs:
        return _nothing_to_draw(left_out, title)
    fig = new_figure((11.0, 9.0))
    axes = fig.subplots(4, 2, sharex=True)
    for label, (states, controls, bold) in runs.items():
        color = CONTROLLER_COLORS.get(label, "tab:purple")
        errors = np.asarray(goal_error(states))
        states = whole_turns_to_final(states)
        steps = np.arange(states.shape[1])
        for i, (_, _, angle) in enumerate(STATE_LABELS):
            values = np.degrees(states[..., i]) if angle else states[..., i]
            _band(axes.flat[i], steps, values, color, label, bold)
        u = controls[..., 0]
        _band(axes.flat[6], steps[:-1], u, color, label, bold, steps=True)
        _band(axes.flat[7], steps, np.where(errors > 0, errors, np.nan), color, label, bold)
    for i, (label, unit, _) in enumerate(STATE_LABELS):
        ax = axes.flat[i]
        ax.set_ylabel(f"{label} [{unit}]")
        if i in ANGLES:
            lo, hi = ax.get_ylim()
            levels = 360.0 * np.arange(np.ceil(lo / 360.0), np.floor(hi / 360.0) + 1)
            for level in levels if len(levels) <= MAX_UPRIGHT_LINES else ():
                ax.axhline(level, color="0.5", lw=0.8, ls="--", zorder=0)
            if hi - lo <= 1080:
                ax.yaxis.set_major_locator(MultipleLocator(90 if hi - lo <= 540 else 180))
        else:
            ax.axhline(0.0, color="0.5", lw=0.8, ls="--", zorder=0)
    axes.flat[6].set_ylabel("force $u$ [N]")
    axes.flat[6].axhline(0.0, color="0.5", lw=0.8, ls="--", zorder=0)
    ax_e = axes.flat[7]
    ax_e.set_yscale("log")
    ax_e.yaxis.set_minor_formatter(NullFormatter())
    ax_e.axhline(threshold, color=_THRESHOLD_COLOR, lw=1.2, ls="--", label=f"goal ({threshold:g})")
    ax_e.set_ylabel("goal error [-]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, max(1, len(steps) - 1))
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in axes[-1]:
        ax.set_xlabel(f"MPC step (dt = {dt:g} s)")
    handles, labels = ax_e.get_legend_handles_labels()
    handles.append(_band_patch())
    labels.append("shaded: range of all runs")
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), frameon=False)
    fig.suptitle(
        title + "\nbold: median run (by steps to goal); dashed grey: upright (angles) or zero"
        "\nangles shifted by whole turns so that each run ends within ±180°"
        + (f"\n{left_out}" if left_out else ""),
        fontsize="medium",
    )
    return fig


def _band_patch():
    from matplotlib.patches import Patch

    return Patch(color="0.5", alpha=0.3, lw=0)


def whole_turns_to_final(states: np.ndarray) -> np.ndarray:
    """``states`` (..., N+1, 6) with each run's angles shifted by whole turns (2 pi) so that
    its final angles lie in [-pi, pi): every run that ends upright ends at 0, and the
    curves stay continuous (no wrapping jumps)."""
    states = np.array(states, dtype=float)
    for i in ANGLES:
        final = states[..., -1:, i]
        turns = np.where(np.isfinite(final), np.round(final / (2 * np.pi)), 0.0)
        states[..., i] -= 2 * np.pi * turns
    return states


def plot_phase(runs: dict[str, tuple[np.ndarray, np.ndarray, int]], title: str = "") -> Figure:
    """Paper figure 5: phase portraits, one row per controller: angle vs rate of each rod
    and cart position vs velocity.  ``runs`` as for ``plot_comparison``; every run thin,
    the median run bold, its start (circle) and every run's end (square) marked, the goal
    (star) at the origin.  Angles are shifted by whole turns as in ``whole_turns_to_final``;
    runs that ran away to non-finite states are left out (``finite_runs``)."""
    from matplotlib.lines import Line2D

    runs, left_out = finite_runs(runs)
    if not runs:
        return _nothing_to_draw(left_out, title)
    title = f"{title}\n{left_out}" if left_out else title

    fig = new_figure((13.0, 3.6 * len(runs) + 0.8))
    axes = np.atleast_2d(fig.subplots(len(runs), 3))
    pairs = ((2, 3, "rod 1: $\\theta_1$ [deg]", "$\\dot\\theta_1$ [deg/s]", True),
             (4, 5, "rod 2: $\\theta_2$ [deg]", "$\\dot\\theta_2$ [deg/s]", True),
             (0, 1, "cart: $p$ [m]", "$\\dot p$ [m/s]", False))  # fmt: skip
    for row, (label, (states, _, bold)) in zip(axes, runs.items(), strict=True):
        color = CONTROLLER_COLORS.get(label, "tab:purple")
        states = whole_turns_to_final(states)
        for ax, (i, j, xlabel, ylabel, angle) in zip(row, pairs, strict=True):
            scale = np.degrees(1.0) if angle else 1.0
            x, y = states[..., i] * scale, states[..., j] * scale
            for r in range(len(states)):
                ax.plot(x[r], y[r], color=color, lw=0.6, alpha=0.35)
            ax.plot(x[bold], y[bold], color=color, lw=2.0)
            ax.plot(x[:, -1], y[:, -1], "s", color=color, ms=5, mec="black", mew=0.5)
            ax.plot(x[bold, 0], y[bold, 0], "o", color=color, ms=7, mec="black")
            ax.plot([0.0], [0.0], "*", color="tab:red", ms=13, mec="black", zorder=5)
            ax.axhline(0.0, color="0.5", lw=0.8, ls="--", zorder=0)
            ax.set_xlabel(xlabel)
            ax.set_ylabel(f"{label}: {ylabel}")
            ax.grid(True, alpha=0.3)
    handles = [Line2D([], [], color="0.3", lw=2.0), Line2D([], [], color="0.3", lw=0.6),
               Line2D([], [], ls="", marker="o", color="0.5", mec="black"),
               Line2D([], [], ls="", marker="s", color="0.5", mec="black"),
               Line2D([], [], ls="", marker="*", color="tab:red", mec="black", ms=12)]  # fmt: skip
    labels = ["median run", "other runs", "start", "end of each run", "goal (upright, cart at 0)"]
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), frameon=False)
    fig.suptitle(title + "\nangles shifted by whole turns so that each run ends within ±180°")
    return fig
