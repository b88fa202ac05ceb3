"""``swingup.xla_flags``: the small-loop threshold reaches XLA and respects the user's flags;
CPU dispatch is synchronous unless turned off."""

from __future__ import annotations

import subprocess
import sys

import pytest

from swingup.xla_flags import OPTION, with_small_loop_threshold, with_vector_width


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


_PROBE = """
import jax, jax.numpy as jnp
import swingup
body = lambda i, x: jnp.sin(x) * 1.01
text = jax.jit(lambda x: jax.lax.fori_loop(0, 9, body, x)).lower(jnp.ones(512)).compile().as_text()
from jax._src import xla_bridge
print(xla_bridge._CPU_ENABLE_ASYNC_DISPATCH.value, "xla_cpu_small_call" in text)
"""


@pytest.mark.parametrize(
    "defaults, asynchronous, hoisted", [("1", "False", "True"), ("0", "True", "False")]
)
def test_dispatch_is_synchronous_and_a_4_kiB_loop_one_kernel_unless_turned_off(
    defaults, asynchronous, hoisted
):
    env = {"SWINGUP_XLA_DEFAULTS": defaults, "JAX_PLATFORMS": "cpu", "PATH": ""}
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-2:] == [asynchronous, hoisted]
