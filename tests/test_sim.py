"""``simulate_many``: many closed loops in one compiled call, the same episodes as
``simulate`` one by one, whatever the batch size."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from swingup.app import build_controller, build_plant, get_preset
from swingup.app.config import apply_overrides
from swingup.sim import simulate, simulate_many


@pytest.mark.parametrize("batch_size", [1, 2])
def test_simulate_many_runs_the_same_episodes_as_simulate(batch_size):
    config = apply_overrides(get_preset("paper"), {"controller": "ilqr"})
    controller, plant = build_controller(config), build_plant(config)
    x0s = jnp.array([[0, 0, 0.3, 0, 0.3, 0], [0, 0, 1.0, 0, -0.5, 0], [0, 0, np.pi, 0, np.pi, 0]])
    keys = jax.random.split(jax.random.key(3), 3)
    many = jax.jit(simulate_many, static_argnums=(3, 5))(
        controller, plant, x0s, 8, keys, batch_size
    )
    assert many.states.shape == (3, 9, 6) and many.controls.shape == (3, 8, 1)
    one = jax.jit(simulate, static_argnums=3)
    for i in range(3):
        alone = one(controller, plant, x0s[i], 8, keys[i])
        np.testing.assert_allclose(many.states[i], alone.states, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(many.info.iterations[i], alone.info.iterations)
