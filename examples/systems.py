# %% [markdown]
# # Every system, swung up by its own preset
#
# One closed-loop iLQR run of each named system (`swingup systems`) with its recommended
# preset, from hanging: the state figure and an animation of each.  This is
# `swingup run --system NAME -c ilqr --animate NAME.gif` for every NAME.
# `SWINGUP_EXAMPLE_QUICK=1` shrinks each run to a few steps (what the test suite does).

# %%
import os

from swingup.app import build_model, get_preset
from swingup.app.animation import write_animation
from swingup.app.config import apply_overrides
from swingup.app.presets import system_preset
from swingup.app.runner import run
from swingup.systems import SYSTEMS

QUICK = os.environ.get("SWINGUP_EXAMPLE_QUICK") == "1"

results = {}
for name in SYSTEMS:
    config = get_preset(system_preset(name))
    config = apply_overrides(config, {"controller": "ilqr", **({"steps": 8} if QUICK else {})})
    results[name] = result = run(config)
    m = result.metrics
    print(f"{name:21s} goal at step {m['steps_to_goal']}, held: {m['stayed_at_goal']}")
    result.plot().savefig(f"{name}_states.png")
    tr = result.trajectory
    write_animation(f"{name}.gif", build_model(config), tr.states, tr.controls, config.dt)
