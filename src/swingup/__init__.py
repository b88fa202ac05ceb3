"""swingup: trajectory optimisation and MPC for underactuated robots, in JAX."""

from swingup import xla_flags

xla_flags.apply()  # before JAX starts its backend

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
xla_flags.apply_jax_config()

from swingup.errors import ConfigError  # noqa: E402
from swingup.systems import CartDoublePendulum, Discretization  # noqa: E402

__all__ = ["CartDoublePendulum", "ConfigError", "Discretization"]
__version__ = "0.1.0"
