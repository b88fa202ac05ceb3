# %% [markdown]
# # DDP, iLQR and MPPI on the same swing-up
#
# The three controllers of the `default` preset from the same hanging start: when each
# reaches the goal (the paper's goal error below 0.2), whether it holds it, the effort
# and the compute per MPC step, and the goal error against time in one figure.

# %%
import os

import matplotlib.pyplot as plt

from swingup.app import get_preset
from swingup.app.config import apply_overrides
from swingup.app.runner import run

QUICK = os.environ.get("SWINGUP_EXAMPLE_QUICK") == "1"
overrides = {"steps": 10, "horizon": 10, "mppi.samples": 32} if QUICK else {}

results = {}
for controller in ("ddp", "ilqr", "mppi"):
    config = apply_overrides(get_preset("default"), {"controller": controller, **overrides})
    results[controller] = run(config)

print(f"{'':6} {'goal at':>8} {'held':>5} {'effort N^2 s':>13} {'max|u| N':>9} {'ms/step':>8}")
for name, r in results.items():
    m = r.metrics
    print(
        f"{name:6} {m['steps_to_goal']!s:>8} {m['stayed_at_goal']!s:>5} "
        f"{m['control_effort']:13.1f} {m['max_abs_u']:9.1f} {1e3 * m['solve_time_median_s']:8.2f}"
    )

# %%
fig, (ax_error, ax_force) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
for name, r in results.items():
    tr = r.trajectory
    ax_error.plot(tr.t, r.goal_error, label=name)
    ax_force.step(tr.t[:-1], tr.controls[:, 0], where="post", label=name)
ax_error.axhline(0.2, color="0.5", ls="--", lw=1)
ax_error.set(ylabel="goal error", yscale="log")
ax_force.set(xlabel="t [s]", ylabel="u [N]")
ax_error.legend()
fig.savefig("ddp_vs_mppi.png", dpi=100)
