"""The JAX settings swingup is made for, set by one explicit call: ``swingup.configure()``.

``import swingup`` changes nothing in JAX.  Its solvers compute in float64 and need
``jax_enable_x64``; constructing a ``Problem`` without it raises a ConfigError that says
so (float32 would give other numbers, silently).  MPPI's ``dtype="float32"`` is the one
single-precision path, and it keeps the plan and the state in float64.

``configure()`` turns float64 on and, when it comes before JAX has started its CPU
backend, sets the XLA:CPU options of ``swingup.xla_flags`` (small loops as single
kernels, 512-bit vectors, no YNNPACK reductions) and synchronous CPU dispatch.  Those
change the speed of the compiled programs, not what they compute (beyond rounding); a
call after the backend started warns that they could not take effect.  The ``swingup``
command line (``swingup.app``) calls it first thing.  ``SWINGUP_XLA_DEFAULTS=0`` keeps
XLA and dispatch as JAX has them; an option the user set in ``XLA_FLAGS`` is never
overridden.
"""

from __future__ import annotations

import os
import warnings

import jax
import jax.numpy as jnp
from jax._src import xla_bridge

from swingup import xla_flags
from swingup.errors import ConfigError


def configure() -> None:
    """Enable float64 and, before JAX's CPU backend starts, swingup's XLA options and
    synchronous dispatch (module docstring).  Call it once, before any JAX computation::

        import swingup
        swingup.configure()
    """
    started = xla_bridge.backends_are_initialized()
    if not started:
        xla_flags.apply()
        xla_flags.apply_jax_config()
    elif xla_flags.enabled() and not _applied():
        warnings.warn(
            "swingup.configure() was called after JAX started its CPU backend: its XLA "
            "options (speed, not results) cannot take effect any more; call it before any "
            "JAX computation, or set SWINGUP_XLA_DEFAULTS=0 to silence this",
            stacklevel=2,
        )
    jax.config.update("jax_enable_x64", True)


def _applied() -> bool:
    """Whether this process's XLA_FLAGS already hold swingup's options."""
    return xla_flags.OPTION in os.environ.get("XLA_FLAGS", "")


def x64_enabled() -> bool:
    """Whether JAX computes in float64 here (``jax_enable_x64``, including a
    ``jax.enable_x64`` context)."""
    return jnp.dtype(jax.dtypes.canonicalize_dtype(jnp.float64)) == jnp.float64


def require_x64(who: str) -> None:
    """A ConfigError naming ``who`` unless float64 is on."""
    if not x64_enabled():
        raise ConfigError(
            f"{who} computes in float64, but jax_enable_x64 is off: call swingup.configure() "
            "(or jax.config.update('jax_enable_x64', True)) before building it"
        )
