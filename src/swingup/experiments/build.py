"""Turn a ``Config`` into JAX objects: model, plant, problem and controller."""

from __future__ import annotations

import jax.numpy as jnp

from swingup.config import Config, validate
from swingup.control import DDPController, MPPIController
from swingup.costs import TrackingCost
from swingup.problem import Problem
from swingup.solvers.ddp import DDPSettings
from swingup.solvers.mppi import MPPISettings
from swingup.systems import CartDoublePendulum, Discretization


def build_model(config: Config) -> CartDoublePendulum:
    m = config.model
    return CartDoublePendulum(
        m0=m.m0, m1=m.m1, m2=m.m2, L1=m.L1, L2=m.L2, g=m.g, gravity_typo=m.gravity_typo
    )


def build_plant(config: Config) -> Discretization:
    """The simulated plant: the model's parameters, the plant's own integrator."""
    p = config.plant
    return Discretization(build_model(config), config.dt, p.integrator, p.substeps)


def build_cost(config: Config) -> TrackingCost:
    c = config.cost
    return TrackingCost(
        Q=jnp.asarray(c.Q),
        R=c.R,
        terminal_scale=c.terminal_scale,
        target=jnp.asarray(c.target),
        angle_cos=jnp.asarray(c.angle_cos),
        cart_wall=c.cart_wall,
        cart_limit=c.cart_limit,
    )


def build_problem(config: Config, horizon: int | None = None) -> Problem:
    m = config.model
    dynamics = Discretization(build_model(config), config.dt, m.integrator, m.substeps)
    return Problem(dynamics, build_cost(config), horizon or config.horizon, config.u_max)


def ddp_settings(config: Config, second_order: bool) -> DDPSettings:
    d = config.ddp
    return DDPSettings(
        max_iterations=d.max_iterations,
        second_order=second_order,
        line_search_steps=d.line_search_steps,
        tolerance=d.tolerance,
        line_search_factor=d.line_search_factor,
        accept_ratio=d.accept_ratio,
        mu_min=d.mu_min,
        mu_max=d.mu_max,
        mu_factor=d.mu_factor,
    )


def build_controller(config: Config) -> DDPController | MPPIController:
    """DDP (second order), iLQR (Gauss-Newton) or MPPI inside receding-horizon MPC."""
    validate(config)
    if config.controller == "mppi":
        s = config.mppi
        settings = MPPISettings(
            samples=s.samples,
            iterations=s.iterations,
            keep_nominal=s.keep_nominal,
            relative_temperature=s.relative_temperature,
            sigma=s.sigma,
            temperature=s.temperature,
            noise_smoothing=s.noise_smoothing,
            sigma_decay=s.sigma_decay,
        )
        return MPPIController(build_problem(config, s.horizon or None), settings)
    settings = ddp_settings(config, second_order=config.controller == "ddp")
    return DDPController(
        build_problem(config), settings, config.ddp.init_scale, config.ddp.warm_start
    )
