"""The application on top of the library: configuration files and presets, building a
run from them, and the commands of the ``swingup`` program (one module each)."""

from swingup.app.build import build_controller, build_model, build_plant, build_problem
from swingup.app.presets import PRESETS, get_preset

__all__ = [
    "PRESETS",
    "build_controller",
    "build_model",
    "build_plant",
    "build_problem",
    "get_preset",
]
