"""The application on top of the library: configuration files and presets, building a
run from them, and the commands of the ``swingup`` program (one module each).

The application is a program, so it sets JAX up as swingup's solvers are tuned for
(``swingup.configure()``: float64, XLA:CPU options, synchronous dispatch) before anything
else of it is imported: the XLA options only take effect before JAX's backend starts.
"""

import swingup

swingup.configure()

from swingup.app.build import build_controller, build_model, build_plant, build_problem  # noqa: E402,I001
from swingup.app.presets import PRESETS, get_preset  # noqa: E402

__all__ = [
    "PRESETS",
    "build_controller",
    "build_model",
    "build_plant",
    "build_problem",
    "get_preset",
]
