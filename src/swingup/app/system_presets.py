"""The recommended preset of each named system but the cart double pendulum (whose is
``default``, ``swingup.app.presets``), by the system's name.

Every preset here swings its system up from random starts and holds it with iLQR, DDP and
MPPI, but the cart triple pendulum's MPPI (which does not); the choices and their reasons
are in each function's docstring, the measured success rates in
``benchmarks/ROBUSTNESS.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from swingup.app.config import (
    Config,
    CostConfig,
    DDPConfig,
    MPPIConfig,
    apply_overrides,
    blank_config,
)


def _config(system: str, **top) -> Config:
    config = blank_config(system, preset=system)
    for key, value in top.items():
        setattr(config, key, value)
    return config


def _mppi(n: int, **settings) -> MPPIConfig:
    """The MPPI block every preset here shares (the ``default`` preset's recipe: nominal
    kept, temperature relative to the spread of sample costs, time-correlated noise whose
    sigma halves over the iterations, no information-theoretic control term, the LQR at
    the top as terminal value and hand-over, one RK4 step per control step), with the
    system's own ``settings``; per-state lists sized for ``n`` states."""
    recipe = dict(
        sigma_decay=0.5, noise_smoothing=0.8, keep_nominal=True, relative_temperature=True,
        temperature=0.003, control_cost=0.0, cost_terminal_weight=0.0, value_weight=1.0,
        handover=True, model_substeps=1, lqr_Q=[0.0] * n, error_limit=[math.inf] * n,
        region_limit=[math.inf] * n,
    )  # fmt: skip
    return MPPIConfig(**{**recipe, **settings})


def pendulum() -> Config:
    """Gymnasium's torque-limited pendulum (m = l = 1, g = 10), |u| <= 2 N m: the motor
    cannot lift the rod straight up, the swing-up takes 2-3 pumping swings.

    - Torque limit: Gymnasium's 2 N m (1 N m still swings up 96 % of random starts with
      iLQR, 100 % with MPPI; 0.5 N m does not).
    - Horizon 20 steps (1 s): the plan need not see the whole swing-up, only far enough
      that the terminal (1 - cos) cost rewards pumping; 10 steps stalled 3 of 50 starts
      pumping at the bottom, 15 and more none.  One RK4 step per 50 ms is accurate enough
      (the rate stays below ~8 rad/s).
    - Cost: 10 (1 - cos th) (smooth, no kink at the bottom, as ``default``'s), 0.1 th_dot^2,
      R = 0.01, terminal x10; DDP/iLQR at most 20 iterations from a small random plan
      (+-0.5 N m: at the hanging equilibrium with zero torque the gradient vanishes).
    - MPPI: 0.5 s horizon, 32 samples, one iteration, sigma 1 N m: the energy term
      10 (E - E*)^2 does the pumping, the LQR value and its hand-over below V = 50 the
      catch and the hold (64 samples, 2 iterations or a 0.75 s horizon did as well).
    """
    config = _config("pendulum", horizon=20, u_max=2.0, steps=200)
    config.model.integrator, config.model.substeps = "rk4", 1
    config.plant.integrator, config.plant.substeps = "rk4", 10
    config.cost = CostConfig(Q=[0.0, 0.1], R=0.01, terminal_scale=10.0, target=[0.0, 0.0],
                             angle_cos=[10.0])  # fmt: skip
    config.ddp = DDPConfig(max_iterations=20, init_scale=0.5)
    config.mppi = _mppi(
        2, horizon=10, samples=32, iterations=1, sigma=1.0, handover_level=50.0,
        energy_weight=10.0,
    )  # fmt: skip
    return config


def acrobot() -> Config:
    """The acrobot with Gymnasium's Acrobot-v1 links (1 kg, 1 m, inertia 1 kg m^2), the
    motor at the elbow, |u| <= 8 N m.

    - Torque limit 8 N m: holding link 2 horizontal takes m2 g lc2 = 4.9 N m, and 8 N m is
      a small geared servo's (Gymnasium's discrete +-1 N m needs minutes of pumping).  At
      6 N m every random start of the tuning seed still swung up; at 5 N m 94 % did.
    - Horizon 40 steps (2 s), model RK4 x 2 (the links reach fast rates in a swing).
    - Cost: 20 (1 - cos) on th1 and on the relative th2 (both links straight up), 0.1 on
      the rates, R = 0.01, and a terminal scale of 200, not 10: with 10 iLQR settled in
      a slow pumping local minimum near hanging in 4 of 20 starts (its energy deficit
      stayed ~33 J for 10 s); x50 left 1 of 20, x200 none.
    - MPPI: a 1.5 s horizon (30 steps), not 0.75 s: with 0.75 s 13 of 50 starts settled
      in a static bent posture held by the elbow torque, which the LQR region never
      reaches; 128 samples, 3 iterations, sigma 2 N m, energy shaping 10, LQR hand-over
      below V = 50 (at 500 the saturated LQR took over where it could not catch: 8/30).
    """
    config = _config("acrobot", horizon=40, u_max=8.0, steps=200)
    config.model.integrator, config.model.substeps = "rk4", 2
    config.plant.integrator, config.plant.substeps = "rk4", 10
    config.cost = CostConfig(Q=[0.0, 0.1, 0.0, 0.1], R=0.01, terminal_scale=200.0,
                             target=[0.0] * 4, angle_cos=[20.0, 20.0])  # fmt: skip
    config.ddp = DDPConfig(max_iterations=20, init_scale=0.5)
    config.mppi = _mppi(
        4, horizon=30, samples=128, iterations=3, sigma=2.0, handover_level=50.0,
        energy_weight=10.0,
    )  # fmt: skip
    return config


def pendubot() -> Config:
    """The acrobot's links with the motor at the shoulder, |u| <= 10 N m: ``acrobot``'s
    settings but for the limit, the model and MPPI's sampling.

    - Torque limit 10 N m: the shoulder motor carries both links (holding the stretched
      arm horizontal takes 19.6 N m); at 8 N m 47 of 50 tuning starts swung up.
    - Model RK4 x 4: with x 2 the arm reached the top too fast in one tuning start,
      saturated and fell.
    - Episodes of 15 s (300 steps): the shoulder pumps the arm up more slowly and less
      regularly than the elbow does; with 10 s 6 % of random starts were still swinging
      when the last 2 s began (not held), with 15 s 2 of 200 tuning starts (iLQR).
    - MPPI: sigma 3 N m, 256 samples and energy shaping 1 (with the acrobot's 10 it
      matched the energy in the wrong configuration: link 2 hanging, or spinning over the
      top of an upright link 1).
    """
    settings = {k: v for k, v in acrobot().to_dict().items() if k not in ("preset", "system")}
    config = apply_overrides(blank_config("pendubot", preset="pendubot"), settings)
    config.u_max, config.steps = 10.0, 300
    config.model.substeps = 4
    config.mppi.sigma, config.mppi.samples, config.mppi.energy_weight = 3.0, 256, 1.0
    return config


def cart_pole() -> Config:
    """The cart-pole (Gymnasium CartPole's 1 kg cart and 0.1 kg, 1 m pole), |u| <= 10 N.

    - Force limit 10 N: a belt drive's for a 1.1 kg cart, with a wide margin (iLQR and DDP
      still swing up 96 % of random starts at 2 N, MPPI at 4 N).
    - Horizon 30 steps (1.5 s) with one RK4 step per 50 ms: the 1 m pole is slow.
    - Cost: ``default``'s, scaled to one rod: 200 (1 - cos th), cart 10, rates 1,
      R = 0.05, terminal x10; DDP/iLQR at most 20 iterations from a random +-1 N plan.
    - MPPI: ``default``'s recipe (0.75 s horizon, 256 samples, 3 iterations, LQR value and
      hand-over below 500 with the cart error clipped to 0.2 m and 0.3 m/s), sigma 4 N and
      energy shaping 100 for the lighter pole.
    These were the first settings tried and they lost no tuning start (200 of 200 on the
    second seed for each controller), so no element was ablated.
    """
    config = _config("cart-pole", horizon=30, u_max=10.0, steps=200)
    config.model.integrator, config.model.substeps = "rk4", 1
    config.plant.integrator, config.plant.substeps = "rk4", 10
    config.cost = CostConfig(Q=[10.0, 1.0, 0.0, 1.0], R=0.05, terminal_scale=10.0,
                             target=[0.0] * 4, angle_cos=[200.0])  # fmt: skip
    config.ddp = DDPConfig(max_iterations=20, init_scale=1.0)
    config.mppi = _mppi(
        4, horizon=15, samples=256, iterations=3, sigma=4.0, handover_level=500.0,
        energy_weight=100.0, region_limit=[0.2, 0.3, math.inf, math.inf],
    )  # fmt: skip
    return config


def cart_triple_pendulum() -> Config:
    """The cart triple pendulum (1 kg cart, three 0.1 kg, 0.5 m rods) on a +-0.8 m rail,
    |u| <= 20 N.

    - Model RK4 x 4 per 50 ms: the model's accuracy decides success (tuning seed: 1
      substep 3/8, 2 substeps 44/50, 3 50/50; the 9 failures of 200 second-seed starts
      at 3 substeps all succeed at 4), as the outer rod reaches fast rates in a swing.
    - Episodes of 15 s (300 steps): swing-ups reach the top as late as step 164.
    - Rail: a cart wall 1e5 max(0, |p| - 0.5)^2; the plan leans on the wall while pumping
      and the cart still reaches ~0.73 m, so the wall starts well inside the 0.8 m rail
      (at 0.6 m the cart reached 0.78 m).
    - Force limit 20 N, the top of a lab belt drive's range; 15 N also swung up every
      tuning start, 10 N 45 of 50.
    - Cost, horizon (2 s) and DDP: ``default``'s, with a third rod.
    - MPPI: ``default``'s recipe does not swing three rods up (0 of 8 tuning starts, and 0
      of 8 with 1024 samples over 1 s, sigma 10 N, energy shaping 300): the energy term
      does not single out the upright motion of three rods and a short sampled plan does
      not find it.  The block is kept so that ``-c mppi`` runs; iLQR and DDP are the
      controllers for this system.
    """
    config = _config("cart-triple-pendulum", horizon=40, u_max=20.0, steps=300)
    config.model.integrator, config.model.substeps = "rk4", 4
    config.plant.integrator, config.plant.substeps = "rk4", 10
    config.cost = CostConfig(
        Q=[50.0, 20.0, *([0.0, 20.0] * 3)], R=0.05, terminal_scale=10.0, target=[0.0] * 8,
        angle_cos=[2000.0] * 3, cart_wall=1e5, cart_limit=0.5,
    )  # fmt: skip
    config.ddp = DDPConfig(max_iterations=20, init_scale=1.0, tensor="batched")
    config.mppi = _mppi(
        8, horizon=15, samples=256, iterations=3, sigma=8.0, handover_level=500.0,
        energy_weight=1000.0, region_limit=[0.2, 0.3, *[math.inf] * 6],
    )  # fmt: skip
    return config


SYSTEM_PRESETS: dict[str, Callable[[], Config]] = {
    "cart-pole": cart_pole,
    "cart-triple-pendulum": cart_triple_pendulum,
    "acrobot": acrobot,
    "pendubot": pendubot,
    "pendulum": pendulum,
}
