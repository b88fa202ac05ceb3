"""The ``swingup`` command line: closed-loop runs, open-loop plans, sweeps and presets.

    swingup run                                   # default preset, DDP, from hanging
    swingup run --preset paper --controller mppi --steps 100
    swingup run --x0=-0.1,0,3.1,0,3.1,0 --set ddp.max_iterations=10 --out runs/try
    swingup plan --preset bogdanov --horizon 80
    swingup sweep -c ddp,mppi --episodes 200 --mismatch 0,0.2 --out runs/sweep   # resumable
    swingup presets                               # list; `swingup presets paper` prints one
    swingup systems                               # list; `swingup run --system acrobot` runs one
    swingup show-config --preset paper --set horizon=20 --format json

A run's config is resolved in this order, later winning: preset < ``--config`` TOML file <
``--set KEY=VALUE`` < dedicated flags (``--controller``, ``--x0``, ...).  Every input error
prints one line ``error: ...`` on stderr and exits with code 2; Ctrl-C exits with 130.

Compiled solvers are cached on disk (JAX's persistent compilation cache) in
``$SWINGUP_CACHE_DIR`` (default ``~/.cache/swingup/jax``), which cuts the ~10 s start-up of
a repeated run to ~2 s; ``SWINGUP_CACHE_DIR=`` (empty) turns it off.

One module per command (``run``, ``plan``, ``sweep``, ``reproduce`` with ``plot``,
``presets`` with ``show-config``, ``systems``, ``bench``); ``common`` holds the Typer
``app`` they register on and what they share, ``resolve`` the config resolution,
``console`` the progress bars and tables.  They are imported here in the order
``swingup --help`` lists the commands.
"""

from swingup.app.cli import run, reproduce, sweep, plan, presets, systems, bench  # noqa: F401, I001
from swingup.app.cli.common import app

__all__ = ["app"]
