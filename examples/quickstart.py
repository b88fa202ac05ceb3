# %% [markdown]
# # Quickstart: swing up the cart double pendulum
#
# One closed-loop run of the `default` preset (DDP inside receding-horizon MPC, 2 s
# horizon, |u| <= 30 N, RK4 plant with 10 substeps) from hanging, then the state plot,
# a GIF and the run as a pandas table.  This is `swingup run --out DIR` from Python.
#
# Run it as a script (`python examples/quickstart.py`) or cell by cell (`# %%`) in an
# editor that understands percent-format notebooks.  `SWINGUP_EXAMPLE_QUICK=1` shrinks it
# to a few steps (what the test suite does).

# %%
import os

from swingup.app import build_model, get_preset
from swingup.app.config import apply_overrides
from swingup.app.runner import run

QUICK = os.environ.get("SWINGUP_EXAMPLE_QUICK") == "1"

config = get_preset("default")  # swingup presets default  -> the same as TOML
if QUICK:
    config = apply_overrides(config, {"steps": 15, "horizon": 10})
result = run(config)
m = result.metrics
print(f"goal reached at step {m['steps_to_goal']}, held: {m['stayed_at_goal']}")
print(f"final cart position {m['final_cart_position']:+.3f} m, max |u| {m['max_abs_u']:.1f} N")
print(f"median solve time {1e3 * m['solve_time_median_s']:.1f} ms per MPC step")

# %% [markdown]
# The six states, the force and the paper's goal error against time:

# %%
fig = result.plot()
fig.savefig("quickstart_states.png", dpi=100)

# %% [markdown]
# An animation (GIF through Pillow; `.mp4` works too with `imageio-ffmpeg`):

# %%
from swingup.app.animation import write_animation  # noqa: E402

trajectory = result.trajectory
write_animation(
    "quickstart.gif", build_model(config), trajectory.states, trajectory.controls, config.dt
)

# %% [markdown]
# Everything as a table, one row per time step (needs pandas), and the files that
# `swingup run --out` writes:

# %%
frame = result.to_pandas()
print(frame[["t", "p", "th1", "th2", "u", "goal_error"]].tail())
result.save("quickstart_run")  # trajectory.npz, config.json, states.png, metrics.json
