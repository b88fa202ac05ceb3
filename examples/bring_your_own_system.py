# %% [markdown]
# # Bring your own system: a cart-pole in ten lines of `jax.numpy`
#
# Any pytree with `ode(x, u)`, `state_dim` and `control_dim` works with swingup's
# integrators, problems, solvers and controllers.  JAX differentiates it to get every
# derivative DDP needs (first and second order), so there is no derivative to write.
#
# Here: a cart (mass `mc`) with one uniform pole (mass `mp`, length `l`, angle `th` from
# upright), state `x = [p, p_dot, th, th_dot]`.  From the Lagrangian,
#
#     (mc + mp) p_dd + (mp l / 2) cos th th_dd - (mp l / 2) sin th th_d^2 = u
#     (mp l / 2) cos th p_dd + (mp l^2 / 3) th_dd - (mp g l / 2) sin th = 0

# %%
import os
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

import swingup
from swingup.control import DDPController, LQRHandover, MPPIController
from swingup.costs import TrackingCost, ValueTerminal
from swingup.metrics import steps_to_goal
from swingup.problem import Problem
from swingup.sim import simulate
from swingup.solvers.ddp import DDPSettings
from swingup.solvers.lqr_terminal import lqr_at_target
from swingup.solvers.mppi import MPPISettings
from swingup.systems import Discretization

swingup.configure()  # float64 (the solvers need it) and swingup's XLA options
QUICK = os.environ.get("SWINGUP_EXAMPLE_QUICK") == "1"


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CartPole:
    mc: float = 1.0
    mp: float = 0.2
    l: float = 0.6
    g: float = 9.81
    state_dim = 4
    control_dim = 1

    def ode(self, x, u):
        a, b = self.mp * self.l / 2, self.mp * self.l**2 / 3
        D = jnp.array([[self.mc + self.mp, a * jnp.cos(x[2])], [a * jnp.cos(x[2]), b]])
        rhs = jnp.array([u[0] + a * jnp.sin(x[2]) * x[3] ** 2, a * self.g * jnp.sin(x[2])])
        p_dd, th_dd = jnp.linalg.solve(D, rhs)
        return jnp.array([x[1], p_dd, x[3], th_dd])


# %% [markdown]
# A problem is dynamics + cost + horizon + force limit.  The cost tracks upright with the
# smooth angle feature `w (1 - cos th)` (`angle_indices=(2,)` marks `th` as an angle).

# %%
model = Discretization(CartPole(), dt=0.05, integrator="rk4", substeps=2)
plant = Discretization(CartPole(), dt=0.05, integrator="rk4", substeps=10)
cost = TrackingCost(
    Q=jnp.array([10.0, 1.0, 0.0, 1.0]), R=0.01, angle_cos=jnp.array([100.0]), angle_indices=(2,)
)
horizon, steps = (10, 10) if QUICK else (30, 100)
problem = Problem(model, cost, horizon=horizon, u_max=20.0)
hanging = jnp.array([0.0, 0.0, jnp.pi, 0.0])

# %% [markdown]
# The same two controllers as for the double pendulum, the closed loop as one compiled
# `lax.scan`.  MPPI follows the `default` preset's recipe: a short horizon (0.75 s) whose
# terminal cost is the value `dx^T P dx` of the LQR at upright (computed from the model's
# linearisation and the cost's Hessian, again by JAX), and that LQR taking over near the
# top (`dx^T P dx < 200`, a feedback inside MPPI's solve).  Without them MPPI swings the
# pole up but does not hold it.

# %%
lqr = lqr_at_target(Problem(model, cost, horizon=15, u_max=20.0))
mppi_settings = MPPISettings(
    samples=32 if QUICK else 256,
    iterations=2,
    sigma=10.0,
    temperature=1.0,
    keep_nominal=True,
    noise_smoothing=0.5,
)
mppi_problem = Problem(model, ValueTerminal(cost, lqr.P, terminal_weight=0.0), 15, u_max=20.0)
handover = LQRHandover(lqr.K, lqr.P, level=200.0)
controllers = {
    "ddp": DDPController(problem, DDPSettings(max_iterations=20)),
    "mppi": MPPIController(mppi_problem, mppi_settings, feedback=handover),
}
for name, controller in controllers.items():
    run = jax.jit(lambda x0, key, c=controller: simulate(c, plant, x0, steps, key))
    episode = run(hanging, jax.random.key(0))
    angle_error = np.abs(np.angle(np.exp(1j * np.asarray(episode.states[:, 2]))))
    reached = steps_to_goal(angle_error, threshold=0.1)
    held = reached is not None and bool(np.all(angle_error[reached:] < 0.1))
    print(
        f"{name}: pole within 0.1 rad of upright from step {reached} (held: {held}); "
        f"final p = {float(episode.states[-1, 0]):+.3f} m, "
        f"max |u| = {float(jnp.max(jnp.abs(episode.controls))):.1f} N"
    )
