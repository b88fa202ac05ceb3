"""``swingup.xla_flags``: the small-loop threshold, the vector width and the YNNPACK setting
reach XLA and respect the user's flags; CPU dispatch is synchronous unless turned off."""

from __future__ import annotations

import subprocess
import sys

import pytest

from swingup.xla_flags import (
    OPTION,
    with_small_loop_threshold,
    with_vector_width,
    without_ynn_reductions,
)


@pytest.mark.parametrize(
    "flags, expected",
    [
        ("", f"--xla_backend_extra_options={OPTION}=7"),
        ("--xla_dump_to=/tmp/d", f"--xla_dump_to=/tmp/d --xla_backend_extra_options={OPTION}=7"),
        (
            "--xla_backend_extra_options=xla_cpu_disable_loop_unrolling",
            f"--xla_backend_extra_options=xla_cpu_disable_loop_unrolling,{OPTION}=7",
        ),
        (f"--xla_backend_extra_options={OPTION}=5", f"--xla_backend_extra_options={OPTION}=5"),
    ],
)
def test_threshold_is_added_once_and_never_overrides_the_user(flags, expected):
    assert with_small_loop_threshold(flags, 7) == expected


@pytest.mark.parametrize(
    "flags, expected",
    [
        ("", "--xla_cpu_prefer_vector_width=512"),
        ("--xla_dump_to=/tmp/d", "--xla_dump_to=/tmp/d --xla_cpu_prefer_vector_width=512"),
        ("--xla_cpu_prefer_vector_width=128", "--xla_cpu_prefer_vector_width=128"),
    ],
)
def test_vector_width_is_added_once_and_never_overrides_the_user(flags, expected):
    assert with_vector_width(flags) == expected


_NO_YNN_REDUCE = "--xla_cpu_experimental_ynn_fusion_type=-LIBRARY_FUSION_TYPE_REDUCE"


@pytest.mark.parametrize(
    "flags, expected",
    [
        ("", _NO_YNN_REDUCE),
        ("--xla_dump_to=/tmp/d", f"--xla_dump_to=/tmp/d {_NO_YNN_REDUCE}"),
        (
            "--xla_cpu_experimental_ynn_fusion_type=LIBRARY_FUSION_TYPE_DOT",
            "--xla_cpu_experimental_ynn_fusion_type=LIBRARY_FUSION_TYPE_DOT",
        ),
    ],
)
def test_ynn_reductions_are_removed_once_and_never_override_the_user(flags, expected):
    assert without_ynn_reductions(flags) == expected


# A loop over a batch of 64 x 100 numbers with a reduction in its body, as in an MPPI step
# under `vmap`: 51.2 kB of float64, so one kernel only with swingup's threshold, and only if the
# reduction is not handed to YNNPACK (a library call), which XLA:CPU does by default.
_PROBE = """
import jax, jax.numpy as jnp
import swingup
swingup.configure()
body = lambda i, x: jnp.sin(x) * 1.01 - 1e-3 * jnp.min(x, axis=1, keepdims=True)
loop = jax.jit(lambda x: jax.lax.fori_loop(0, 9, body, x))
text = loop.lower(jnp.ones((64, 100))).compile().as_text()
from jax._src import xla_bridge
print(xla_bridge._CPU_ENABLE_ASYNC_DISPATCH.value, "xla_cpu_small_call" in text)
"""


@pytest.mark.parametrize(
    "defaults, asynchronous, hoisted", [("1", "False", "True"), ("0", "True", "False")]
)
def test_dispatch_is_synchronous_and_a_batched_loop_one_kernel_unless_turned_off(
    defaults, asynchronous, hoisted
):
    env = {"SWINGUP_XLA_DEFAULTS": defaults, "JAX_PLATFORMS": "cpu", "PATH": ""}
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-2:] == [asynchronous, hoisted]
