"""Shared fixtures: float64 JAX on the CPU, the two parameter sets and the paper's cost.

``swingup.configure()`` enables ``jax_enable_x64`` and the XLA options, as the command line
does; every test runs in float64.
"""

from __future__ import annotations

import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import settings

import swingup

swingup.configure()

from swingup import CartDoublePendulum  # noqa: E402
from swingup.control.mpc import StepInfo  # noqa: E402
from swingup.status import Status  # noqa: E402

assert jax.config.jax_enable_x64, "swingup.configure() must enable float64"

settings.register_profile("swingup", deadline=None, max_examples=100, derandomize=True)
settings.load_profile("swingup")

#: Workers for ``pytest -n auto`` (pytest-xdist): one per core this process may use, at
#: most this many.  Each worker is a JAX process that compiles and keeps its own programs
#: (up to 2.4 GB resident seen); the suite is bound by XLA's compiles, which mostly run on
#: one core.  ``PYTEST_XDIST_AUTO_NUM_WORKERS`` still overrides it.
MAX_TEST_WORKERS = 4


@pytest.hookimpl(optionalhook=True)  # plain pytest, without xdist, has no such hook
def pytest_xdist_auto_num_workers(config) -> int | None:
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None  # xdist's own rule reads it
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(MAX_TEST_WORKERS, cores or 1))


#: The authors' parameters (PAPER.md) are the class defaults.
DEFAULT_PARAMS = dict(m0=1.0, m1=0.1, m2=0.1, L1=0.5, L2=0.5, g=9.81)
#: The heavier set attributed to Bogdanov (2004).
HEAVY_PARAMS = dict(m0=1.5, m1=0.5, m2=0.75, L1=0.5, L2=0.75, g=9.81)
#: Running-cost weights of the authors' code: Q = diag(50, 200, 1000, 130, 1000, 130), R = 0.3.
PAPER_Q = (50.0, 200.0, 1000.0, 130.0, 1000.0, 130.0)
PAPER_R = 0.3
HANGING = (0.0, 0.0, np.pi, 0.0, np.pi, 0.0)


@pytest.fixture(scope="session")
def default_model() -> CartDoublePendulum:
    return CartDoublePendulum()


@pytest.fixture(scope="session")
def heavy_model() -> CartDoublePendulum:
    return CartDoublePendulum(**HEAVY_PARAMS)


@pytest.fixture(scope="session", params=["default", "heavy"])
def model(request) -> CartDoublePendulum:
    """Both parameter sets, for tests that must hold for each."""
    return CartDoublePendulum(**(DEFAULT_PARAMS if request.param == "default" else HEAVY_PARAMS))


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh, seeded generator per test (tests do not depend on their order)."""
    return np.random.default_rng(20240601)


@pytest.fixture(scope="session")
def x_hanging() -> jax.Array:
    return jnp.array(HANGING)


def random_states(rng: np.random.Generator, count: int) -> np.ndarray:
    """States spread over the whole circle for the angles and moderate rates and forces."""
    x = np.empty((count, 6))
    x[:, 0] = rng.uniform(-2.0, 2.0, count)
    x[:, 1] = rng.uniform(-3.0, 3.0, count)
    x[:, 2] = rng.uniform(-np.pi, np.pi, count)
    x[:, 3] = rng.uniform(-8.0, 8.0, count)
    x[:, 4] = rng.uniform(-np.pi, np.pi, count)
    x[:, 5] = rng.uniform(-8.0, 8.0, count)
    return x


def converged_info() -> StepInfo:
    """The step info of a toy controller that solves nothing."""
    return StepInfo(jnp.nan, jnp.asarray(0), jnp.asarray(Status.CONVERGED), False, jnp.nan)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Recorder:
    """A controller that applies a constant force and returns what it saw as its state."""

    force: float = 0.0

    def init(self, x0, key):
        return jnp.zeros_like(x0)

    def step(self, x, state):
        return jnp.full((1,), self.force), x, converged_info()


def assert_markdown_tables_are_rectangular(text: str) -> None:
    """Every row of every Markdown table in ``text`` has as many cells as its header
    (an unescaped ``|`` inside a cell, as in ``|u|``, splits the row)."""
    import re

    width = None
    for line in text.splitlines():
        if not line.startswith("|"):
            width = None
            continue
        cells = len(re.split(r"(?<!\\)\|", line.strip())) - 2
        if width is None:
            width = cells
        assert cells == width, f"{cells} cells, header has {width}: {line}"
