# %% [markdown]
# # Plan, then track
#
# 1. Plan one open-loop 4 s swing-up with `swingup.app.planning.plan` (the `bogdanov` preset:
#    the heavier pendulum, one RK4 step of 50 ms as the model).
# 2. Replay it on an accurate plant (RK4 with 20 substeps): open loop, the small model
#    error grows on the unstable pendulum and the swing-up misses.
# 3. Track it with the time-varying LQR of the plan, `u_k = u*_k - K_k (x_k - x*_k)`:
#    the plant follows the plan and ends upright.

# %%
import os

import jax
import jax.numpy as jnp
import numpy as np

from swingup.app import build_model, build_problem, get_preset
from swingup.app.config import apply_overrides
from swingup.app.planning import plan
from swingup.metrics import goal_error
from swingup.solvers import ddp
from swingup.solvers.lqr import lqr_gains
from swingup.systems import Discretization

QUICK = os.environ.get("SWINGUP_EXAMPLE_QUICK") == "1"
N = 80  # 4 s at dt = 0.05
config = apply_overrides(get_preset("bogdanov"), {"u_max": 100.0})
result = plan(
    config,
    horizon=N,
    guesses=("zeros",) if QUICK else ("zeros", "random"),
    max_iterations=30 if QUICK else 500,
)
print(
    f"plan: J = {result.cost:.1f} after {result.iterations} iLQR iterations ({result.status.name})"
)
print(f"planned final goal error {float(goal_error(result.states[-1])):.2e}")

# %% [markdown]
# Feedback gains: linearise the model along the plan, `dx_{k+1} = A_k dx_k + B_k du_k`
# (`swingup.solvers.ddp.linearize`, JAX Jacobians), and run the backward Riccati
# recursion of `swingup.solvers.lqr` with the cost's weights.  (Re-rolling the plan's
# controls from x0 is no substitute: over 4 s the unstable pendulum amplifies even
# round-off, which is exactly why the plan needs feedback.)

# %%
problem = build_problem(config, N)
xs, us = jnp.asarray(result.states), jnp.asarray(result.controls)
d = jax.jit(ddp.linearize)(problem, xs, us)  # one compiled call, not op by op
Q = jnp.diag(jnp.asarray(config.cost.Q))
R = jnp.eye(1) * config.cost.R
K, _ = lqr_gains(d.f_x, d.f_u, Q, R, config.cost.terminal_scale * Q, horizon=N)
xs, us, K = np.asarray(xs), np.asarray(us), np.asarray(K)

# %%
plant = Discretization(build_model(config), config.dt, "rk4", substeps=20)
step = jax.jit(plant.step)


def replay(feedback: bool) -> np.ndarray:
    x = np.asarray(config.x0, dtype=float)
    states = [x]
    for k in range(N):
        u = us[k] - (K[k] @ (x - xs[k]) if feedback else 0.0)
        x = np.asarray(step(jnp.asarray(x), jnp.clip(jnp.asarray(u), -100.0, 100.0)))
        states.append(x)
    return np.stack(states)


for name, feedback in (("open loop", False), ("TV-LQR tracking", True)):
    states = replay(feedback)
    deviation = np.max(np.abs(states - xs)[:, [2, 4]])
    print(
        f"{name:16}: final goal error {float(goal_error(states[-1])):.3f}, "
        f"largest angle deviation from the plan {deviation:.3f} rad"
    )
