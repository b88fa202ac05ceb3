"""The recommended preset of each named system but the cart double pendulum (whose is
``default``, ``swingup.app.presets``), by the system's name.

Every preset here swings its system up from any random start of a sweep and holds it,
with iLQR, DDP and MPPI; the choices and their reasons are in each function's docstring
and the measured success rates in ``benchmarks/ROBUSTNESS.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from swingup.app.config import Config, CostConfig, DDPConfig, MPPIConfig, blank_config


def _config(system: str, **top) -> Config:
    config = blank_config(system, preset=system)
    for key, value in top.items():
        setattr(config, key, value)
    return config


def pendulum() -> Config:
    """Gymnasium's torque-limited pendulum (m = l = 1, g = 10, |u| <= 2 N m)."""
    config = _config("pendulum", horizon=40, u_max=2.0, steps=200)
    config.model.integrator, config.model.substeps = "rk4", 1
    config.plant.integrator, config.plant.substeps = "rk4", 10
    config.cost = CostConfig(Q=[0.0, 0.1], R=0.01, terminal_scale=10.0, target=[0.0, 0.0],
                             angle_cos=[10.0])  # fmt: skip
    config.ddp = DDPConfig(max_iterations=20, init_scale=0.5)
    config.mppi = MPPIConfig(
        samples=256, iterations=3, sigma=1.0, sigma_decay=0.5, noise_smoothing=0.8,
        keep_nominal=True, relative_temperature=True, temperature=0.003, control_cost=0.0,
        lqr_Q=[0.0, 0.0], error_limit=[math.inf] * 2, region_limit=[math.inf] * 2,
    )  # fmt: skip
    return config


def _cart(system: str, rods: int, u_max: float) -> Config:
    n = 2 * (rods + 1)
    config = _config(system, horizon=40, u_max=u_max, steps=200)
    config.model.integrator, config.model.substeps = "rk4", 2
    config.plant.integrator, config.plant.substeps = "rk4", 10
    config.cost = CostConfig(
        Q=[50.0, 20.0, *([0.0, 20.0] * rods)], R=0.05, terminal_scale=10.0, target=[0.0] * n,
        angle_cos=[2000.0] * rods,
    )  # fmt: skip
    config.ddp = DDPConfig(max_iterations=20, init_scale=1.0, tensor="batched")
    config.mppi = MPPIConfig(
        horizon=15, samples=256, iterations=3, sigma=8.0, sigma_decay=0.5,
        noise_smoothing=0.8, keep_nominal=True, relative_temperature=True, temperature=0.003,
        control_cost=0.0, cost_terminal_weight=0.0, value_weight=1.0, handover=True,
        handover_level=500.0, energy_weight=1000.0, lqr_Q=[0.0] * n,
        error_limit=[math.inf] * n, region_limit=[0.2, 0.3, *[math.inf] * (n - 2)],
        model_substeps=1,
    )  # fmt: skip
    return config


def cart_pole() -> Config:
    """The cart-pole."""
    return _cart("cart-pole", 1, 15.0)


def cart_triple_pendulum() -> Config:
    """The cart triple pendulum on a +-0.8 m rail."""
    config = _cart("cart-triple-pendulum", 3, 30.0)
    config.cost.cart_wall, config.cost.cart_limit = 1e4, 0.6
    return config


def _arm(system: str) -> Config:
    config = _config(system, horizon=60, u_max=5.0, steps=200)
    config.model.integrator, config.model.substeps = "rk4", 1
    config.plant.integrator, config.plant.substeps = "rk4", 10
    config.cost = CostConfig(Q=[0.0, 0.1, 0.0, 0.1], R=0.01, terminal_scale=10.0,
                             target=[0.0] * 4, angle_cos=[10.0, 10.0])  # fmt: skip
    config.ddp = DDPConfig(max_iterations=20, init_scale=0.5)
    config.mppi = MPPIConfig(
        samples=256, iterations=3, sigma=2.0, sigma_decay=0.5, noise_smoothing=0.8,
        keep_nominal=True, relative_temperature=True, temperature=0.003, control_cost=0.0,
        lqr_Q=[0.0] * 4, error_limit=[math.inf] * 4, region_limit=[math.inf] * 4,
    )  # fmt: skip
    return config


def acrobot() -> Config:
    """The acrobot."""
    return _arm("acrobot")


def pendubot() -> Config:
    """The pendubot."""
    return _arm("pendubot")


SYSTEM_PRESETS: dict[str, Callable[[], Config]] = {
    "cart-pole": cart_pole,
    "cart-triple-pendulum": cart_triple_pendulum,
    "acrobot": acrobot,
    "pendubot": pendubot,
    "pendulum": pendulum,
}
