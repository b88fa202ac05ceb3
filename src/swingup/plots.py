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
from matplotlib.ticker import MultipleLocator

from swingup.metrics import GOAL_THRESHOLD

#: (label, unit, is an angle) of each state, in the order of paper eq. (1).
STATE_LABELS = (
    ("cart position $p$", "m", False),
    ("cart velocity $\\dot p$", "m/s", False),
    ("rod 1 angle $\\theta_1$", "deg", True),
    ("rod 1 rate $\\dot\\theta_1$", "deg/s", True),
    ("rod 2 angle $\\theta_2$", "deg", True),
    ("rod 2 rate $\\dot\\theta_2$", "deg/s", True),
)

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
        if angle and i in (2, 4) and np.isfinite(values).any():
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
