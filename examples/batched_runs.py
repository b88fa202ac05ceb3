# %% [markdown]
# # Batched closed loops with `vmap`
#
# A closed loop (`swingup.sim.simulate`) is one `lax.scan`, so `jax.vmap` runs many of
# them as one compiled call: here iLQR from a grid of initial angles, and the same
# controller against plants whose rod masses are off by -30 % .. +30 % (the physical
# parameters are traced pytree leaves, so a mass sweep never recompiles).
# (Under `vmap` every lane waits for the slowest solver, so time single runs with
# `swingup run`, not these.)

# %%
import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app import build_controller, build_model, get_preset
from swingup.app.config import apply_overrides
from swingup.metrics import GOAL_THRESHOLD, goal_error
from swingup.sim import simulate
from swingup.systems import Discretization

QUICK = os.environ.get("SWINGUP_EXAMPLE_QUICK") == "1"
config = apply_overrides(get_preset("default"), {"controller": "ilqr"})
if QUICK:
    config = apply_overrides(config, {"horizon": 10, "steps": 10})
controller = build_controller(config)
model = build_model(config)
plant = Discretization(model, config.dt, "rk4", 10)
steps = config.steps

# %% [markdown]
# One batched function, mapped over pairs (initial state, rod-mass factor): the plant is
# built inside it, so `vmap` maps the plant's masses too, while the controller's model
# stays nominal.

# %%


def episode(x0, factor, key):
    heavier = dataclasses.replace(model, m1=model.m1 * factor, m2=model.m2 * factor)
    plant = Discretization(heavier, config.dt, "rk4", 10)
    return simulate(controller, plant, x0, steps, key)


batch = jax.jit(jax.vmap(episode))

# %% [markdown]
# First a grid of initial states with the nominal plant (both rods at the same angle
# from upright to hanging, the second rod 0.5 rad off), then hanging with rod masses
# off by -30 % .. +30 %.

# %%
angles = np.linspace(0.0, np.pi, 3 if QUICK else 7)
grid = [[0.0, 0.0, a, 0.0, a + da, 0.0] for a in angles for da in (-0.5, 0.5)]
factors = np.linspace(0.7, 1.3, 3 if QUICK else 7)
x0s = jnp.array(grid + [config.x0] * len(factors))
mass = jnp.concatenate([jnp.ones(len(grid)), jnp.asarray(factors)])
episodes = batch(x0s, mass, jax.random.split(jax.random.key(0), len(x0s)))
errors = np.asarray(goal_error(episodes.states))  # (B, N+1)
held = np.all(errors[:, -20:] < GOAL_THRESHOLD, axis=1)
print(f"{len(x0s)} episodes in one call, states {episodes.states.shape}")
for x0, ok in zip(grid, held, strict=False):
    print(f"start th1 = {x0[2]:.2f}, th2 = {x0[4]:.2f} rad: held at the end: {ok}")
for f, e in zip(factors, errors[len(grid) :, -1], strict=True):
    print(f"rod masses x {f:.1f}: final goal error {e:.3f}")
