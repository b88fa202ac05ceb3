"""Presets, and building runnable objects from a configuration."""

from swingup.experiments.build import build_controller, build_model, build_plant, build_problem
from swingup.experiments.presets import PRESETS, get_preset

__all__ = [
    "PRESETS",
    "build_controller",
    "build_model",
    "build_plant",
    "build_problem",
    "get_preset",
]
