"""Figures of trajectories of any system: its states, its control and the goal error versus
time, comparisons of controllers and phase portraits.

Everything here builds ``matplotlib.figure.Figure`` objects directly (Agg canvas), so
nothing touches pyplot's global state: figures are not registered with a GUI, never shown
and are freed when the last reference goes.  Save one with ``fig.savefig(path)``.

    fig = plot_states(t, states, controls, goal_error)   # t (N+1,), states (N+1, n),
    fig.savefig("states.png")                            # controls (N, 1) or (N,)

Every figure takes ``system=`` (default: the paper's cart double pendulum) and reads from
it what it has: ``state_dim`` (n), ``state_names``, ``state_units``, ``angle_indices``,
``base`` and ``task``.  The states are drawn two per row, in their order (a coordinate and
its rate side by side), above a last row with the control and the goal error.  Labels come
from the state names (``"p"``: cart position p, ``"th2_dot"``: rod 2 rate theta_2 dot, any
other name as it is, ``x_i`` without names); angles and their rates (unit ``rad``,
``rad/s``) are drawn in degrees, upright at the multiples of 360; the control is a force
in N on a cart (``base == "cart"``) and a torque in N m on a fixed pivot (``"pivot"``).  The
goal error is ``task.goal_error`` of ``task=`` or of ``system.task``; a system without a
task needs one of the two, or the goal errors themselves.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, MultipleLocator, NullFormatter

from swingup.metrics import ran_away
from swingup.systems.cart_double_pendulum import CartDoublePendulum
from swingup.task import GOAL_THRESHOLD

_STATE_COLOR = "tab:blue"
_CONTROL_COLOR = "tab:orange"
_ERROR_COLOR = "tab:green"
_THRESHOLD_COLOR = "tab:red"

#: Symbols of the state names ``symbol[i][_dot]`` known by name: (body, quantity of the
#: coordinate, quantity of its rate, LaTeX symbol); ``{i}`` is the body's number.
_NAMED_SYMBOLS = {
    "p": ("cart", "position", "velocity", "p"),
    "th": ("rod{i}", "angle", "rate", "\\theta"),
    "theta": ("rod{i}", "angle", "rate", "\\theta"),
}
_NAME = re.compile(r"^(?P<symbol>[A-Za-z]+?)(?P<index>\d*)(?P<dot>_dot)?$")


class StateAxis(NamedTuple):
    """How one state is drawn: ``subject`` ("rod 1", "" when unknown), ``quantity``
    ("angle"), ``symbol`` (LaTeX, or the state's name), ``unit`` ("" when unknown; deg for
    rad), ``degrees`` (drawn in degrees) and ``angle`` (an angle coordinate: upright at the
    multiples of 360 deg, whole turns shifted in ``whole_turns_to_final``)."""

    subject: str
    quantity: str
    symbol: str
    unit: str
    degrees: bool
    angle: bool

    @property
    def label(self) -> str:
        """The axis label, e.g. "rod 1 angle $\\theta_1$ [deg]"."""
        text = " ".join(part for part in (self.subject, self.quantity, self.symbol) if part)
        return f"{text} [{self.unit}]" if self.unit else text


def _system(system):
    """``system``, or the cart double pendulum when None."""
    return CartDoublePendulum() if system is None else system


def _describe(name: str) -> tuple[str, str, str]:
    """(subject, quantity, symbol) of a state named ``name`` (``_NAMED_SYMBOLS``), e.g.
    ("rod 2", "rate", "$\\dot\\theta_2$") for "th2_dot", or ("", "", name) for a name of
    another form."""
    match = _NAME.match(name)
    if match is None or match["symbol"] not in _NAMED_SYMBOLS:
        return "", "", name
    subject, position, rate, symbol = _NAMED_SYMBOLS[match["symbol"]]
    index = match["index"]
    subject = subject.format(i=f" {index}" if index else "")
    symbol = f"{symbol}_{index}" if index else symbol
    if not match["dot"]:
        return subject, position, f"${symbol}$"
    return subject, rate, f"$\\dot{symbol}$" if symbol[0] == "\\" else f"$\\dot {symbol}$"


def state_axes(system=None) -> tuple[StateAxis, ...]:
    """How each of the ``state_dim`` states of ``system`` (None: the cart double pendulum)
    is drawn (module docstring): labels from ``state_names`` ("$x_i$" without), units from
    ``state_units`` (rad as deg), angles from ``angle_indices``."""
    system = _system(system)
    n = system.state_dim
    names = getattr(system, "state_names", None) or [f"$x_{{{i}}}$" for i in range(n)]
    units = getattr(system, "state_units", None) or [""] * n
    angles = _angles(system)
    axes = []
    for i, (name, unit) in enumerate(zip(names, units, strict=True)):
        if i in angles and not unit:
            unit = "rad"
        degrees = unit.startswith("rad")
        axes.append(StateAxis(*_describe(name), unit.replace("rad", "deg"), degrees, i in angles))
    return tuple(axes)


def control_label(system=None) -> str:
    """The control's axis label: a force in N on a cart, a torque in N m on a pivot."""
    base = getattr(_system(system), "base", None)
    return {"cart": "force $u$ [N]", "pivot": "torque $u$ [N m]"}.get(base, "$u$")


def _angles(system) -> tuple[int, ...]:
    return tuple(getattr(system, "angle_indices", ()))


def _task(system, task):
    """``task``, else the system's (None when it has none)."""
    return task if task is not None else getattr(system, "task", None)


def _goal_errors(states: np.ndarray, system, task) -> np.ndarray:
    """Goal errors (...) of ``states`` (..., n) by ``task`` or ``system.task``."""
    task = _task(system, task)
    if task is None:
        raise ValueError(
            f"{type(system).__name__} has no task: pass task= (a swingup.task.Task) or the "
            "goal errors to plot"
        )
    return np.asarray(task.goal_error(states))


def _threshold(threshold: float | None, system, task) -> float:
    """``threshold``, else the task's, else the paper's (``GOAL_THRESHOLD``)."""
    if threshold is not None:
        return threshold
    task = _task(system, task)
    return GOAL_THRESHOLD if task is None else task.threshold


def _title(system) -> str:
    """The system's class name in words: CartDoublePendulum -> "Cart double pendulum"."""
    first, *rest = re.split(r"(?<=[a-z])(?=[A-Z])", type(system).__name__.lstrip("_"))
    return " ".join([first, *(word.lower() for word in rest)])


def _grid(fig: Figure, n: int):
    """Panels for ``n`` states, two per row, above a row with the control and the goal
    error (sharing the x axis): the state axes (n,), the control's, the goal error's and
    every panel in drawing order."""
    rows = math.ceil(n / 2) + 1
    axes = fig.subplots(rows, 2, sharex=True)
    for ax in axes.flat[n:-2]:  # the empty slot of an odd n
        fig.delaxes(ax)
    panels = [*axes.flat[:n], *axes[-1]]
    return panels[:n], axes[-1, 0], axes[-1, 1], panels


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
    title: str | None = None,
    threshold: float | None = None,
    u_max: float | None = None,
    *,
    system=None,
    task=None,
) -> Figure:
    """The n states of ``system`` (None: the cart double pendulum), its control and the goal
    error versus time.

    Shapes: ``t`` (N+1,) seconds; ``states`` (N+1, n) in the system's order, angles in
    radians (plotted in degrees, dashed lines at upright = multiples of 360); ``controls``
    (N,) or (N, m) (a zero-order hold; the limit ``u_max`` dotted when finite);
    ``goal_error`` (N+1,) (``task.goal_error(states)`` of ``task`` or ``system.task`` when
    omitted), on a log scale with the ``threshold`` (default: the task's) dashed.  The
    title defaults to the system's class name in words.
    """
    system = _system(system)
    t = np.asarray(t, dtype=float)
    states = np.asarray(states, dtype=float)
    controls = np.asarray(controls, dtype=float).reshape(len(t) - 1, -1)
    n = system.state_dim
    if states.shape != (len(t), n):
        raise ValueError(f"states must have shape ({len(t)}, {n}), got {states.shape}")
    if goal_error is None:
        goal_error = _goal_errors(states, system, task)
    goal_error = np.asarray(goal_error, dtype=float)
    threshold = _threshold(threshold, system, task)

    fig = new_figure((10.0, 2.0 * (math.ceil(n / 2) + 1)))
    state_panels, ax_u, ax_e, panels = _grid(fig, n)
    for i, (ax, axis) in enumerate(zip(state_panels, state_axes(system), strict=True)):
        values = np.degrees(states[:, i]) if axis.degrees else states[:, i]
        ax.plot(t, values, color=_STATE_COLOR, lw=1.5)
        ax.set_ylabel(axis.label)
        uprights = [0.0]
        if axis.angle and np.isfinite(values).any():
            # Upright is every multiple of 360 deg: mark those the trajectory spans.
            lo, hi = np.nanmin(values), np.nanmax(values)
            if hi - lo <= 8 * 360:  # the multiples of 360 within 90 deg of the curve
                k = np.arange(np.ceil((lo - 90.0) / 360.0), np.floor((hi + 90.0) / 360.0) + 1)
                uprights = 360.0 * k
            if hi - lo <= 720:
                ax.yaxis.set_major_locator(MultipleLocator(90))
        for level in uprights:
            ax.axhline(level, color="0.5", lw=0.8, ls="--", zorder=0)

    if controls.size:
        edges = t if len(t) == len(controls) + 1 else np.arange(len(controls) + 1)
        for j in range(controls.shape[1]):
            ax_u.stairs(controls[:, j], edges, color=_CONTROL_COLOR, lw=1.5, baseline=None)
    ax_u.axhline(0.0, color="0.5", lw=0.8, ls="--", zorder=0)
    if u_max is not None and np.isfinite(u_max):
        for level in (-u_max, u_max):
            ax_u.axhline(level, color=_THRESHOLD_COLOR, lw=0.8, ls=":", zorder=0)
    ax_u.set_ylabel(control_label(system))

    positive = np.where(goal_error > 0, goal_error, np.nan)
    ax_e.plot(t, positive, color=_ERROR_COLOR, lw=1.5, label="goal error")
    ax_e.axhline(threshold, color=_THRESHOLD_COLOR, lw=1.0, ls="--", label=f"goal ({threshold})")
    if np.isfinite(positive).any():
        ax_e.set_yscale("log")
    ax_e.set_ylabel("goal error [-]")
    ax_e.legend(loc="upper right", fontsize="small", frameon=False)

    for ax in panels:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(t[0], t[-1] if len(t) > 1 else t[0] + 1.0)
    for ax in (ax_u, ax_e):
        ax.set_xlabel("time [s]")
    fig.suptitle(_title(system) if title is None else title)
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
    threshold: float | None = None,
    title: str = "",
    *,
    system=None,
    task=None,
) -> Figure:
    """Paper figures 2-4: the n states of ``system`` (None: the cart double pendulum), the
    control and the goal error against the step.

    ``runs`` maps a controller label to ``(states (R, N+1, n), controls (R, N, m), median
    run index)``; each controller is drawn as its median run (bold) over the min-max band of
    all R runs (of the first control).  Angles in degrees (upright at multiples of 360,
    dashed), goal error (by ``task`` or ``system.task``) on a log scale with ``threshold``
    (default: the task's) dashed red.  Runs that ran away to non-finite states are left out
    and named in the title (``finite_runs``).
    """
    system = _system(system)
    runs, left_out = finite_runs(runs)
    if not runs:
        return _nothing_to_draw(left_out, title)
    threshold = _threshold(threshold, system, task)
    n = system.state_dim
    axes = state_axes(system)
    fig = new_figure((11.0, 1.0 + 2.0 * (math.ceil(n / 2) + 1)))
    state_panels, ax_u, ax_e, panels = _grid(fig, n)
    for label, (states, controls, bold) in runs.items():
        color = CONTROLLER_COLORS.get(label, "tab:purple")
        errors = _goal_errors(states, system, task)
        states = whole_turns_to_final(states, system=system)
        steps = np.arange(states.shape[1])
        for i, (ax, axis) in enumerate(zip(state_panels, axes, strict=True)):
            values = np.degrees(states[..., i]) if axis.degrees else states[..., i]
            _band(ax, steps, values, color, label, bold)
        u = controls[..., 0]
        _band(ax_u, steps[:-1], u, color, label, bold, steps=True)
        _band(ax_e, steps, np.where(errors > 0, errors, np.nan), color, label, bold)
    for ax, axis in zip(state_panels, axes, strict=True):
        ax.set_ylabel(axis.label)
        if axis.angle:
            lo, hi = ax.get_ylim()
            levels = 360.0 * np.arange(np.ceil(lo / 360.0), np.floor(hi / 360.0) + 1)
            for level in levels if len(levels) <= MAX_UPRIGHT_LINES else ():
                ax.axhline(level, color="0.5", lw=0.8, ls="--", zorder=0)
            if hi - lo <= 1080:
                ax.yaxis.set_major_locator(MultipleLocator(90 if hi - lo <= 540 else 180))
        else:
            ax.axhline(0.0, color="0.5", lw=0.8, ls="--", zorder=0)
    ax_u.set_ylabel(control_label(system))
    ax_u.axhline(0.0, color="0.5", lw=0.8, ls="--", zorder=0)
    ax_e.set_yscale("log")
    ax_e.yaxis.set_minor_formatter(NullFormatter())
    ax_e.axhline(threshold, color=_THRESHOLD_COLOR, lw=1.2, ls="--", label=f"goal ({threshold:g})")
    ax_e.set_ylabel("goal error [-]")
    for ax in panels:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, max(1, len(steps) - 1))
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in (ax_u, ax_e):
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


def whole_turns_to_final(states: np.ndarray, *, system=None) -> np.ndarray:
    """``states`` (..., N+1, n) with each run's angles (``system.angle_indices``; None: the
    cart double pendulum's) shifted by whole turns (2 pi) so that its final angles lie in
    [-pi, pi): every run that ends upright ends at 0, and the curves stay continuous (no
    wrapping jumps)."""
    states = np.array(states, dtype=float)
    for i in _angles(_system(system)):
        final = states[..., -1:, i]
        turns = np.where(np.isfinite(final), np.round(final / (2 * np.pi)), 0.0)
        states[..., i] -= 2 * np.pi * turns
    return states


def phase_pairs(system=None) -> tuple[tuple[int, int], ...]:
    """The (coordinate, rate) state indices of the phase portraits of ``system`` (None: the
    cart double pendulum): each angle with the state after it, then the other states two by
    two in their order (the last of an odd number with the state before it)."""
    system = _system(system)
    n, angles = system.state_dim, _angles(system)
    pairs = [(i, i + 1) for i in angles if i + 1 < n and i + 1 not in angles]
    rest = [i for i in range(n) if not any(i in pair for pair in pairs)]
    pairs += [(rest[k], rest[k + 1]) for k in range(0, len(rest) - 1, 2)]
    if len(rest) % 2:
        last = rest[-1]
        pairs.append((max(last - 1, 0), last))
    return tuple(pairs)


def plot_phase(
    runs: dict[str, tuple[np.ndarray, np.ndarray, int]], title: str = "", *, system=None
) -> Figure:
    """Paper figure 5: phase portraits, one row per controller, one panel per pair of
    ``phase_pairs(system)`` (None: the cart double pendulum): angle vs rate of each rod,
    then cart position vs velocity.  ``runs`` as for ``plot_comparison``; every run thin,
    the median run bold, its start (circle) and every run's end (square) marked, the goal
    (star: ``system.task.goal``, else the origin).  Angles are shifted by whole turns as in
    ``whole_turns_to_final``; runs that ran away to non-finite states are left out
    (``finite_runs``)."""
    from matplotlib.lines import Line2D

    system = _system(system)
    runs, left_out = finite_runs(runs)
    if not runs:
        return _nothing_to_draw(left_out, title)
    title = f"{title}\n{left_out}" if left_out else title
    task = _task(system, None)
    goal = np.zeros(system.state_dim) if task is None else np.asarray(task.goal, dtype=float)
    axes = state_axes(system)
    pairs = phase_pairs(system)

    fig = new_figure((max(13.0, 13.0 * len(pairs) / 3), 3.6 * len(runs) + 0.8))
    grid = np.atleast_2d(fig.subplots(len(runs), len(pairs)))
    for row, (label, (states, _, bold)) in zip(grid, runs.items(), strict=True):
        color = CONTROLLER_COLORS.get(label, "tab:purple")
        states = whole_turns_to_final(states, system=system)
        for ax, (i, j) in zip(row, pairs, strict=True):
            sx, sy = (np.degrees(1.0) if axes[k].degrees else 1.0 for k in (i, j))
            x, y = states[..., i] * sx, states[..., j] * sy
            for r in range(len(states)):
                ax.plot(x[r], y[r], color=color, lw=0.6, alpha=0.35)
            ax.plot(x[bold], y[bold], color=color, lw=2.0)
            ax.plot(x[:, -1], y[:, -1], "s", color=color, ms=5, mec="black", mew=0.5)
            ax.plot(x[bold, 0], y[bold, 0], "o", color=color, ms=7, mec="black")
            gx, gy = goal[i] * sx, goal[j] * sy
            ax.plot([gx], [gy], "*", color="tab:red", ms=13, mec="black", zorder=5)
            ax.axhline(0.0, color="0.5", lw=0.8, ls="--", zorder=0)
            ax.set_xlabel(_phase_label(axes[i], subject=True))
            ax.set_ylabel(f"{label}: {_phase_label(axes[j], subject=False)}")
            ax.grid(True, alpha=0.3)
    handles = [Line2D([], [], color="0.3", lw=2.0), Line2D([], [], color="0.3", lw=0.6),
               Line2D([], [], ls="", marker="o", color="0.5", mec="black"),
               Line2D([], [], ls="", marker="s", color="0.5", mec="black"),
               Line2D([], [], ls="", marker="*", color="tab:red", mec="black", ms=12)]  # fmt: skip
    base = getattr(system, "base", None)
    goal_label = {"cart": "goal (upright, cart at 0)", "pivot": "goal (upright)"}.get(base, "goal")
    labels = ["median run", "other runs", "start", "end of each run", goal_label]
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), frameon=False)
    fig.suptitle(title + "\nangles shifted by whole turns so that each run ends within ±180°")
    return fig


def _phase_label(axis: StateAxis, subject: bool) -> str:
    """A phase portrait's axis label: "rod 1: $\\theta_1$ [deg]" (with its ``subject``) or
    "$\\dot\\theta_1$ [deg/s]"."""
    text = f"{axis.subject}: {axis.symbol}" if subject and axis.subject else axis.symbol
    return f"{text} [{axis.unit}]" if axis.unit else text
