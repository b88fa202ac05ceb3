"""XLA:CPU options for swingup's programs: small loops compiled as single kernels, wide
vectors, no YNNPACK reductions, and synchronous dispatch.

swingup's solvers are loops of tiny operations: a warm iLQR iteration at H = 10 is about
340 XLA:CPU kernels (profiled with ``jax.profiler``).  XLA's CPU runtime launches each kernel on
its own, except inside a *small* while loop, which it compiles into one function
(``SmallWhileLoopHoistingPass``: loops whose bytes accessed are below
``xla_cpu_small_while_loop_byte_threshold``, 1024 by default, a size no DDP loop fits).
``apply()`` raises that threshold through ``XLA_FLAGS`` (``--xla_backend_extra_options``),
so the DDP sweeps, line searches and rollouts run as single kernels.  It also asks
LLVM for 512-bit vectors (``--xla_cpu_prefer_vector_width=512``; XLA's default is 256):
on a CPU with AVX-512 the batched model step of MPPI then takes 16 float32 samples per
instruction (MPPI K = 100 float32 0.046 -> 0.039 ms, K = 4096 3.9 -> 3.6 ms per step on
the development CPU); elsewhere LLVM keeps the widest legal width.
And it keeps reductions out of YNNPACK (``--xla_cpu_experimental_ynn_fusion_type=
-LIBRARY_FUSION_TYPE_REDUCE``): XLA:CPU hands batched reductions (a ``vmap``-ed MPPI's
minimum and sums over the samples, sums in a ``vmap``-ed iLQR's backward pass) to
YNNPACK as library calls, and a loop with a library call is no longer one kernel: each
of its operations is launched on its own through the thread pool.  Episodes batched
under ``vmap`` ran 2-3x faster without them (64 episodes of 100 steps, the trees before
and after in alternating processes: MPPI K = 100 float32 167-202 -> 547-558 episodes/s,
iLQR 64-69 -> 148-155).  The option is experimental
XLA; XLA aborts the process on an unknown flag, and ``tests/test_xla_flags.py`` (a
subprocess that compiles with these flags) is what would catch a jaxlib without it.

``apply_jax_config()`` turns JAX's asynchronous CPU dispatch off
(``jax_cpu_enable_async_dispatch``): a call then runs on the calling thread instead of
being handed to a worker that ``block_until_ready`` waits for.  Each hand-off costs tens
of microseconds of thread wake-up, more than a warm MPC solve (``swingup.control.realtime``);
a controller needs its result before it can act, so there is nothing to overlap.

They only take effect before JAX starts its CPU backend (``swingup.configure()`` sets them
when it comes first; a program that has already computed with JAX keeps its settings).  An
option the user set is never overridden, and ``SWINGUP_XLA_DEFAULTS=0`` turns all off.
"""

from __future__ import annotations

import os

OPTION = "xla_cpu_small_while_loop_byte_threshold"
EXTRA_OPTIONS = "--xla_backend_extra_options="
#: Bytes (2 MiB): measured best of 1 KiB..1 GiB on the default and paper presets.
SMALL_LOOP_BYTES = 1 << 21
VECTOR_WIDTH = "xla_cpu_prefer_vector_width"
YNN_FUSIONS = "xla_cpu_experimental_ynn_fusion_type"


def with_small_loop_threshold(flags: str, threshold: int = SMALL_LOOP_BYTES) -> str:
    """``flags`` (an ``XLA_FLAGS`` string) with the small-loop threshold added to its
    backend extra options, or unchanged if it already names the option."""
    if OPTION in flags:
        return flags
    tokens = flags.split()
    setting = f"{OPTION}={threshold}"
    for i, token in enumerate(tokens):
        if token.startswith(EXTRA_OPTIONS):
            rest = token[len(EXTRA_OPTIONS) :]
            tokens[i] = EXTRA_OPTIONS + (f"{rest},{setting}" if rest else setting)
            return " ".join(tokens)
    return " ".join([*tokens, EXTRA_OPTIONS + setting])


def _unless_named(flags: str, name: str, value: str) -> str:
    """``flags`` with ``--name=value`` appended, unless ``flags`` already names ``name``."""
    if name in flags:
        return flags
    return " ".join([*flags.split(), f"--{name}={value}"])


def with_vector_width(flags: str, bits: int = 512) -> str:
    """``flags`` with ``--xla_cpu_prefer_vector_width=bits`` added, unless it names one."""
    return _unless_named(flags, VECTOR_WIDTH, str(bits))


def without_ynn_reductions(flags: str) -> str:
    """``flags`` with YNNPACK's reduction fusions removed from XLA:CPU's default list, unless
    ``flags`` chooses the YNNPACK fusions itself."""
    return _unless_named(flags, YNN_FUSIONS, "-LIBRARY_FUSION_TYPE_REDUCE")


def enabled() -> bool:
    """Whether swingup's XLA defaults apply (``SWINGUP_XLA_DEFAULTS`` is not ``0``)."""
    return os.environ.get("SWINGUP_XLA_DEFAULTS", "1") != "0"


def apply() -> None:
    """Set ``XLA_FLAGS`` for this process (see the module docstring)."""
    if enabled():
        flags = with_small_loop_threshold(os.environ.get("XLA_FLAGS", ""))
        os.environ["XLA_FLAGS"] = without_ynn_reductions(with_vector_width(flags))


def apply_jax_config() -> None:
    """Synchronous CPU dispatch, unless JAX's backends are already running."""
    import jax
    from jax._src import xla_bridge

    if enabled() and not xla_bridge.backends_are_initialized():
        jax.config.update("jax_cpu_enable_async_dispatch", False)
