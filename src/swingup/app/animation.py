"""Animations of a closed-loop run: GIF (Pillow) or MP4 (the ffmpeg of ``imageio-ffmpeg``).

    write_animation("swingup.gif", model, states, controls, dt=0.05)

Frames are drawn with ``swingup.app.drawing.PendulumArtist`` on one Agg figure (no pyplot)
and play in real time: every ``stride``-th state is a frame shown for ``stride * dt``
seconds, and the last one is held for a second.  GIFs default to every second state at
360 x 270 pixels and a 32-colour palette, which keeps a 10 s swing-up to a few hundred kB
(small enough for a README); MP4s default to every state at 480 x 368.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from swingup.app.drawing import PendulumArtist, reach
from swingup.app.output import atomic_open
from swingup.errors import ConfigError

FORMATS = (".gif", ".mp4")
#: A cart that stays within this distance of 0 [m] is shown on a fixed track; one that
#: goes farther gets a window that scrolls with it.
FIXED_TRACK_MAX = 2.5


def check_animation_path(path: str | os.PathLike) -> Path:
    """The path as a ``Path`` if its suffix is .gif or .mp4 (and MP4 support is installed)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ConfigError(f"animation file must end in .gif or .mp4, got {str(path)!r}")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ConfigError(
                "MP4 animations need the imageio-ffmpeg package: pip install imageio-ffmpeg"
            ) from None
    return path


def _track_limit(states: np.ndarray) -> float | None:
    reach = float(np.nanmax(np.abs(states[:, 0]))) if np.isfinite(states[:, 0]).any() else 0.0
    if reach > FIXED_TRACK_MAX:
        return None
    return max(0.5, float(np.ceil(reach / 0.25) * 0.25))


def frames(
    system,
    states: np.ndarray,
    controls: np.ndarray,
    dt: float,
    stride: int = 1,
    size: tuple[int, int] = (360, 270),
    title: str | None = None,
):
    """Yield RGB frames (H, W, 3) uint8 of states 0, stride, 2 stride, ... (and the last)."""
    states = np.asarray(states, dtype=float)
    controls = np.asarray(controls, dtype=float).reshape(len(states) - 1, -1)
    n = system.state_dim
    if states.ndim != 2 or states.shape[1] != n:
        raise ValueError(f"states must have shape (N+1, {n}), got {states.shape}")
    width, height = size
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.02, 0.18, 0.96, 0.72 if title else 0.8))
    if title:
        fig.suptitle(title, fontsize=9, y=0.98)
    # The largest force (at least 10 N) draws an arrow 0.8 times the chain long.
    peak = max(10.0, float(np.nanmax(np.abs(controls), initial=0.0)))
    scale = 0.8 * reach(system) / peak
    artist = PendulumArtist(ax, system, _track_limit(states), force_scale=scale)
    indices = list(range(0, len(states), stride))
    if indices[-1] != len(states) - 1:
        indices.append(len(states) - 1)
    for k in indices:
        u = controls[k] if k < len(controls) else None
        artist.update(states[k], u, k * dt)
        canvas.draw()
        yield np.array(canvas.buffer_rgba())[..., :3]


def write_animation(
    path: str | os.PathLike,
    system,
    states: np.ndarray,
    controls: np.ndarray,
    dt: float,
    stride: int | None = None,
    size: tuple[int, int] | None = None,
    title: str | None = None,
) -> Path:
    """Write a GIF or an MP4 (by the suffix of ``path``) of one run; return the path.

    ``states`` (N+1, n), ``controls`` (N,) or (N, 1), ``dt`` the control step [s].  The
    file appears complete or not at all (written to a temporary name, then renamed).
    """
    path = check_animation_path(path)
    mp4 = path.suffix.lower() == ".mp4"
    stride = stride or (1 if mp4 else 2)
    if size is None:
        size = (480, 368) if mp4 else (360, 270)
    images = frames(system, states, controls, dt, stride, size, title)
    frame_time = stride * dt
    hold = max(1, round(1.0 / frame_time))  # the final state, held for about a second
    if mp4:
        _write_mp4(path, images, size, 1.0 / frame_time, hold)
    else:
        _write_gif(path, images, frame_time, hold)
    return path


def _write_gif(path: Path, images, frame_time: float, hold: int) -> None:
    from PIL import Image

    pictures = [
        Image.fromarray(f).quantize(colors=32, method=Image.Quantize.MEDIANCUT) for f in images
    ]
    durations = [round(1000 * frame_time)] * len(pictures)
    durations[-1] *= hold
    with atomic_open(path, "wb") as fh:
        pictures[0].save(
            fh, format="GIF", save_all=True, append_images=pictures[1:], duration=durations,
            loop=0, optimize=True,
        )  # fmt: skip


def _write_mp4(path: Path, images, size: tuple[int, int], fps: float, hold: int) -> None:
    import imageio_ffmpeg

    # ffmpeg creates the file inside a fresh temporary folder (usual permissions); it is
    # renamed into place once complete.
    folder = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.stem}."))
    tmp = folder / path.name
    try:
        with warnings.catch_warnings():
            # JAX warns about any fork; subprocess execs ffmpeg at once, which is safe.
            warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
            _send_frames(imageio_ffmpeg, tmp, images, size, fps, hold)
        os.replace(tmp, path)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _send_frames(imageio_ffmpeg, tmp: Path, images, size, fps: float, hold: int) -> None:
    writer = imageio_ffmpeg.write_frames(
        str(tmp), size, fps=fps, codec="libx264", pix_fmt_out="yuv420p", macro_block_size=16
    )
    writer.send(None)  # start ffmpeg
    last = None
    for image in images:
        writer.send(np.ascontiguousarray(image))
        last = image
    for _ in range(hold - 1):
        writer.send(np.ascontiguousarray(last))
    writer.close()
