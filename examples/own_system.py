import jax.numpy as jnp

import swingup

swingup.configure()  # float64, which the solvers need, and swingup's XLA options


def pendulum(x, u):  # Gymnasium's Pendulum: theta from upright, |torque| <= 2 N m
    return jnp.array([x[1], 15.0 * jnp.sin(x[0]) + 3.0 * u[0]])


def cost(x, u):
    return 10 * (1 - jnp.cos(x[0])) + 0.1 * x[1] ** 2 + 0.01 * u[0] ** 2


system = swingup.System(pendulum, state_dim=2, control_dim=1, angle_indices=(0,))
model = swingup.Discretization(system, dt=0.05)
controller = swingup.DDPController(swingup.Problem(model, cost, horizon=60, u_max=2.0))
run = swingup.simulate(controller, model, jnp.array([jnp.pi, 0.0]), steps=200)
print(f"cos(theta) at the end: {jnp.cos(run.states[-1, 0]):.4f}")  # 1: upright
sweep = swingup.evaluate(controller, model, system.task, episodes=10)  # random starts
print(f"held upright from {sweep.summary['successes']} of 10 random starts")
