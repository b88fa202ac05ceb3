"""Drawing and animation: the picture matches the model's kinematics, frames have the
promised shape, and animation files are written in the requested format."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure

from swingup.app.drawing import PendulumArtist, render_rgb, rod_points
from swingup.systems import CartDoublePendulum
from swingup.systems.acrobot import Acrobot
from swingup.systems.cart_pendulum import CartPendulum
from swingup.systems.pendulum import Pendulum

MODEL = CartDoublePendulum()
BLUE = np.array(to_rgb("tab:blue")) * 255  # rod 1
ORANGE = np.array(to_rgb("tab:orange")) * 255  # rod 2


def _mask(image: np.ndarray, color: np.ndarray) -> np.ndarray:
    return np.abs(image.astype(float) - color).sum(axis=-1) < 40


@pytest.mark.parametrize("x", [[0.3, -0.7, 0.4, 1.2, -2.0, 0.5], [-1.0, 2.0, 3.0, -0.4, 1.0, 3.0]])
def test_rod_points_give_the_models_energy(x):
    """Uniform rods whose ends are ``rod_points`` have the kinetic energy 1/2 qd^T D(q) qd
    and the potential f1 cos th1 + f2 cos th2 of the model: the drawing is the physics."""
    model = CartDoublePendulum(m0=1.5, m1=0.5, m2=0.75, L1=0.5, L2=0.75)
    x = np.asarray(x)
    v = np.zeros(6)
    v[[0, 2, 4]] = x[[1, 3, 5]]
    h = 1e-6
    points = rod_points(model, x)
    velocity = (rod_points(model, x + h * v) - rod_points(model, x - h * v)) / (2 * h)
    com, com_v = (points[:-1] + points[1:]) / 2, (velocity[:-1] + velocity[1:]) / 2
    masses, lengths, rates = np.array([0.5, 0.75]), np.array([0.5, 0.75]), x[[3, 5]]
    kinetic = 0.5 * 1.5 * x[1] ** 2 + np.sum(
        0.5 * masses * np.sum(com_v**2, axis=1) + 0.5 * masses * lengths**2 / 12 * rates**2
    )
    potential = np.sum(masses * model.g * com[:, 1])
    assert kinetic + potential == pytest.approx(float(model.energy(x)), rel=1e-6)


def test_render_rgb_shape_and_dtype():
    image = render_rgb(MODEL, np.zeros(6), size=(321, 203))
    assert image.shape == (203, 321, 3) and image.dtype == np.uint8
    assert image.flags["C_CONTIGUOUS"]


@pytest.mark.parametrize(("angle", "above"), [(0.0, True), (np.pi, False)])
def test_rods_are_drawn_where_the_state_puts_them(angle, above):
    """Upright rods are drawn above the track, hanging ones below; rod 2 beyond rod 1."""
    image = render_rgb(MODEL, np.array([0.0, 0.0, angle, 0.0, angle, 0.0]))
    rows1 = np.flatnonzero(_mask(image, BLUE).any(axis=1))
    rows2 = np.flatnonzero(_mask(image, ORANGE).any(axis=1))
    assert rows1.size > 20 and rows2.size > 20
    track_row = image.shape[0] // 2  # the view is centred on the track vertically
    if above:
        assert rows2.mean() < rows1.mean() < track_row
    else:
        assert rows2.mean() > rows1.mean() > track_row


def test_leaning_rod_and_force_arrow_sides():
    """th1 > 0 leans rod 1 towards +p (right); a positive force's arrow pushes from the left."""
    image = render_rgb(MODEL, np.array([0.0, 0.0, 0.6, 0.0, 0.6, 0.0]), u=20.0, t=0.5)
    columns = np.flatnonzero(_mask(image, ORANGE).any(axis=0))
    red = np.flatnonzero(_mask(image, np.array(to_rgb("tab:red")) * 255)[150:210].any(axis=0))
    centre = image.shape[1] / 2
    assert columns.mean() > centre + 20
    assert red.size and red.mean() < centre


def test_update_returns_the_changed_artists_and_scrolls_with_the_cart():
    fig = Figure()
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    artist = PendulumArtist(ax, MODEL)
    changed = artist.update(np.array([5.0, 0, 0.1, 0, 0.2, 0]), u=1.0, t=0.0)
    assert artist.rods[0] in changed and artist.arrow in changed
    lo, hi = ax.get_xlim()
    assert lo < 5.0 < hi  # the window followed the cart
    fixed = PendulumArtist(fig.add_subplot(), MODEL, track_limit=2.0)
    assert fixed.ax.get_xlim()[0] <= -2.0 and fixed.ax.get_xlim()[1] >= 2.0
    with pytest.raises(ValueError, match="track_limit"):
        PendulumArtist(fig.add_subplot(), MODEL, track_limit=-1.0)


def _swing(steps: int = 40):
    t = np.arange(steps + 1) * 0.05
    states = np.zeros((steps + 1, 6))
    states[:, 0] = 0.5 * np.sin(t)
    states[:, 2] = states[:, 4] = np.pi * (1 - t / t[-1])
    return states, 10.0 * np.cos(t[:-1])


def test_gif_plays_in_real_time_and_ends_on_the_last_state(tmp_path):
    from PIL import Image

    from swingup.app.animation import write_animation

    states, controls = _swing()
    path = write_animation(tmp_path / "a.gif", MODEL, states, controls, 0.05, size=(200, 150))
    with Image.open(path) as gif:
        assert gif.n_frames == 21 and gif.size == (200, 150)  # states 0, 2, ..., 40
        assert gif.info["duration"] == 100  # 2 steps of 50 ms per frame
        gif.seek(gif.n_frames - 1)
        assert gif.info["duration"] == 1000  # the final state held for a second
        last = np.asarray(gif.convert("RGB"))
    rows = np.flatnonzero(_mask(last, ORANGE).any(axis=1))
    assert rows.mean() < 75  # upright at the end: rod 2 above the track (centre row)


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # reading back spawns ffmpeg
def test_mp4_through_imageio_ffmpeg(tmp_path):
    import imageio_ffmpeg

    from swingup.app.animation import write_animation

    states, controls = _swing(20)
    path = write_animation(tmp_path / "a.mp4", MODEL, states, controls, 0.05)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert meta["size"] == (480, 368) and meta["fps"] == 20.0
    assert sum(1 for _ in reader) == 21 + 19  # every state, then the last held for 1 s
    assert [p.name for p in tmp_path.iterdir()] == ["a.mp4"]  # no temporary left behind


def test_unknown_animation_format_is_a_config_error(tmp_path):
    from swingup.app.animation import write_animation
    from swingup.errors import ConfigError

    states, controls = _swing(4)
    with pytest.raises(ConfigError, match=r"\.gif or \.mp4"):
        write_animation(tmp_path / "a.avi", MODEL, states, controls, 0.05)


@pytest.mark.parametrize(
    "system, links",
    [
        (CartPendulum(masses=(0.1, 0.1, 0.1), lengths=(0.4, 0.4, 0.4)), 3),
        (Acrobot(), 2),
        (Pendulum(), 1),
    ],
)
def test_every_system_is_drawn_as_its_chain_of_links(system, links):
    """A chain of ``links`` rods, upright above its base; a cart only under a cart system."""
    fig = Figure()
    FigureCanvasAgg(fig)
    artist = PendulumArtist(fig.add_subplot(), system)
    assert len(artist.rods) == links and artist.cart.get_visible() == (system.base == "cart")
    artist.update(np.zeros(system.state_dim), u=1.0, t=0.0)
    tip = np.asarray(artist.rods[-1].get_data())[:, 1]
    assert tip[1] == pytest.approx(
        sum(np.linalg.norm(np.diff(rod_points(system, np.zeros(system.state_dim)), axis=0), axis=1))
    )
    image = render_rgb(system, np.zeros(system.state_dim), u=0.5)
    rows = np.flatnonzero(_mask(image, BLUE).any(axis=1))
    assert rows.size > 20 and rows.mean() < image.shape[0] / 2  # rod 1 above the base


def test_the_acrobots_tip_is_where_its_relative_elbow_angle_puts_it():
    points = rod_points(Acrobot(), np.array([np.pi / 2, 0.0, -np.pi / 2, 0.0]))
    assert np.allclose(points, [[0, 0], [1, 0], [1, 1]], atol=1e-12)
