"""Drawing a system's chain of links: one frame on a matplotlib Axes, or as an RGB array.

The geometry is the system's own: ``system.points(x)`` gives the chain's points from its
base (the pivot on the cart, or the fixed pivot) to the tip, in metres, with the angles of
the model's kinematics (for the cart double pendulum, joint = (p + L1 sin th1,
L1 cos th1) and tip = joint + (L2 sin th2, L2 cos th2)); ``system.base`` says whether the
chain rides on a cart (drawn, with the force as an arrow) or hangs from a fixed pivot (the
torque written beside it).

    fig = Figure(); FigureCanvasAgg(fig); ax = fig.add_subplot()
    artist = PendulumArtist(ax, CartDoublePendulum())
    artist.update(x, u=3.0, t=0.25)          # returns the changed artists (for blitting)
    frame = render_rgb(CartDoublePendulum(), x)   # (360, 480, 3) uint8

Everything works on the Agg canvas; nothing uses pyplot's global state.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, Rectangle

_ROD_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")
_CART_COLOR = "0.35"
_FORCE_COLOR = "tab:red"
#: Default arrow length: this force [N] draws an arrow as long as 0.6 times the chain.
_REFERENCE_FORCE = 30.0


def rod_points(system, x) -> np.ndarray:
    """The chain's points for a state ``x`` (``system.points``): array (links + 1, 2) of
    (x, y) [m], from the base to the tip."""
    x = np.asarray(x, dtype=float)
    if x.shape != (system.state_dim,):
        raise ValueError(f"state must have shape ({system.state_dim},), got {x.shape}")
    return np.asarray(system.points(x), dtype=float)


def reach(system) -> float:
    """The chain's length [m]: base to tip with every link straight."""
    points = rod_points(system, np.zeros(system.state_dim))
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def _force_value(u) -> float:
    if u is None:
        return 0.0
    value = np.asarray(u, dtype=float).reshape(-1)
    return float(value[0]) if value.size else 0.0


class PendulumArtist:
    """Draws the chain of links, its cart (a system whose ``base`` is ``"cart"``), an
    optional time stamp and the input: a cart's force as an arrow, a pivot's torque as
    text.

    - ``track_limit`` [m] (carts): the view spans the track ``[-track_limit,
      track_limit]`` (end stops drawn) plus the chain.  With ``None`` the view is a
      fixed-width window that scrolls with the cart (ground ticks every 0.5 m show the
      motion); ``update`` then also changes the axes limits, so redraw the whole figure
      instead of blitting.  A fixed pivot's view is fixed around it.
    - ``force_scale`` [m/N]: arrow length per newton; by default 30 N draws an arrow
      0.6 times the chain's length long.
    """

    def __init__(
        self,
        ax: Axes,
        system,
        track_limit: float | None = None,
        force_scale: float | None = None,
    ):
        if track_limit is not None and not (np.isfinite(track_limit) and track_limit > 0):
            raise ValueError(f"track_limit must be a positive number of metres, got {track_limit}")
        if force_scale is not None and not (np.isfinite(force_scale) and force_scale > 0):
            raise ValueError(f"force_scale must be a positive number (m/N), got {force_scale}")
        self.ax = ax
        self.system = system
        self.on_cart = getattr(system, "base", "cart") == "cart"
        self.track_limit = track_limit if self.on_cart else None
        self.reach = reach(system)
        self.force_scale = force_scale or 0.6 * self.reach / _REFERENCE_FORCE
        self.cart_size = (0.3 * self.reach, 0.15 * self.reach)
        self.half_width = 1.6 * self.reach  # of the scrolling window

        ax.set_yticks([])
        for side in ("left", "right", "top"):
            ax.spines[side].set_visible(False)
        if self.on_cart:
            self._draw_track(ax)
        else:
            ax.set_xticks([])
            ax.spines["bottom"].set_visible(False)
            ax.plot([0.0], [0.0], "s", color=_CART_COLOR, ms=9, zorder=3)
            self._set_view(0.0, 1.15 * self.reach)

        w, h = self.cart_size
        self.cart = Rectangle((-w / 2, -h / 2), w, h, fc=_CART_COLOR, ec="black", zorder=3)
        self.cart.set_visible(self.on_cart)
        ax.add_patch(self.cart)
        links = len(rod_points(system, np.zeros(system.state_dim))) - 1
        style = dict(lw=5, solid_capstyle="round", zorder=4)
        colors = [_ROD_COLORS[i % len(_ROD_COLORS)] for i in range(links)]
        self.rods = [ax.plot([], [], "-", color=c, **style)[0] for c in colors]
        (self.joints,) = ax.plot([], [], "o", color="black", ms=5, zorder=5)
        self.arrow = FancyArrowPatch(
            (0.0, 0.0),
            (0.0, 0.0),
            arrowstyle="-|>",
            mutation_scale=15,
            lw=2.5,
            color=_FORCE_COLOR,
            zorder=6,
        )
        ax.add_patch(self.arrow)
        corner = dict(transform=ax.transAxes, va="top", fontsize=10, family="monospace")
        self.force_text = ax.text(0.98, 0.97, "", ha="right", color=_FORCE_COLOR, **corner)
        self.time_text = ax.text(0.02, 0.97, "", ha="left", **corner)

    def _draw_track(self, ax: Axes) -> None:
        ax.set_xlabel("cart position [m]")
        track_limit, reach_ = self.track_limit, self.reach
        if track_limit is None:
            marks = np.arange(-100.0, 100.25, 0.5)
            ax.plot(marks, np.zeros_like(marks), "|", color="0.6", ms=8, zorder=0)
            ax.axhline(0.0, color="0.6", lw=1.0, zorder=0)
            self._set_view(0.0, self.half_width)
        else:
            ax.plot([-track_limit, track_limit], [0.0, 0.0], color="0.6", lw=1.0, zorder=0)
            for side in (-1.0, 1.0):
                stop = side * (track_limit + 0.5 * self.cart_size[0])
                ax.plot([stop, stop], [-0.1 * reach_, 0.1 * reach_], color="0.3", lw=3, zorder=0)
            self._set_view(0.0, track_limit + reach_)

    def update(self, x, u=None, t=None) -> list:
        """Move the drawing to state ``x`` (the system's state), input ``u`` (a cart's
        force [N] or a pivot's torque [N m], scalar or (1,)) and time ``t`` [s].
        Returns the artists that changed (for ``FuncAnimation(blit=True)``)."""
        points = rod_points(self.system, x)
        p = points[0, 0]
        w, h = self.cart_size
        self.cart.set_xy((p - w / 2, -h / 2))
        for rod, start, end in zip(self.rods, points[:-1], points[1:], strict=True):
            rod.set_data([start[0], end[0]], [start[1], end[1]])
        self.joints.set_data(points[:, 0], points[:, 1])

        force = _force_value(u)
        visible = self.on_cart and u is not None and np.isfinite(force) and force != 0.0
        self.arrow.set_visible(visible)
        self.force_text.set_visible(u is not None and np.isfinite(force))
        if visible:
            # Start at the cart's edge on the side the force points away from: it pushes.
            start = p - np.sign(force) * w / 2
            self.arrow.set_positions((start - force * self.force_scale, 0.0), (start, 0.0))
        unit = "N" if self.on_cart else "N m"
        self.force_text.set_text(f"u = {force:+.1f} {unit}" if u is not None else "")

        self.time_text.set_text(f"t = {float(t):5.2f} s" if t is not None else "")
        changed = [self.cart, *self.rods, self.joints, self.arrow, self.force_text]
        changed.append(self.time_text)
        if (
            self.on_cart
            and self.track_limit is None
            and abs(p - np.mean(self.ax.get_xlim())) > 0.3 * self.half_width
        ):
            self._set_view(p, self.half_width)
        return changed

    def _set_view(self, center: float, half_x: float) -> None:
        """Limits spanning at least ``center +- half_x`` and +-1.15 times the chain
        vertically, widened in one direction so that a metre is as long across as it is up."""
        fig_w, fig_h = self.ax.figure.get_size_inches()
        box = self.ax.get_position()
        box_aspect = (box.height * fig_h) / (box.width * fig_w)  # height / width
        half_y = 1.15 * self.reach
        half_x, half_y = max(half_x, half_y / box_aspect), max(half_y, half_x * box_aspect)
        self.ax.set_xlim(center - half_x, center + half_x)
        self.ax.set_ylim(-half_y, half_y)


def render_rgb(system, x, u=None, t=None, size=(480, 360), track_limit=None) -> np.ndarray:
    """One frame as an RGB image: array (H, W, 3) uint8 for ``size = (W, H)`` pixels."""
    width, height = (int(v) for v in size)
    if width < 16 or height < 16:
        raise ValueError(f"size must be at least (16, 16) pixels, got {size}")
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.12, 0.96, 0.86))
    PendulumArtist(ax, system, track_limit=track_limit).update(x, u, t)
    canvas.draw()
    return np.array(canvas.buffer_rgba())[..., :3].copy()
