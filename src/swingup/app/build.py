"""Turn a ``Config`` into JAX objects: model, plant, problem and controller."""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from swingup.app.config import DEFAULT_SYSTEM, Config, estimated_parameters, validate
from swingup.app.model_tables import build_system, scaled_values
from swingup.app.schema import values_for
from swingup.control import DDPController, KalmanObserved, LQRHandover, MPPIController, Observed
from swingup.costs import EnergyShaped, TrackingCost, ValueTerminal, check_nonnegative
from swingup.errors import ConfigError
from swingup.plant import Friction, Plant, serial_chain_damping
from swingup.problem import Problem
from swingup.solvers.ddp import DDPSettings
from swingup.solvers.lqr_terminal import configured_lqr
from swingup.solvers.mppi import MPPISettings
from swingup.systems import Discretization


def build_model(config: Config):
    """The controller's model: the config's system with the ``[model]`` parameters."""
    return build_system(config.model, config.system)


def build_plant(config: Config) -> Plant:
    """The simulated plant (``swingup.plant.Plant``): the model's parameters scaled by
    ``plant.scale``, friction if any, the plant's own integrator and substeps (or MuJoCo's,
    ``plant.engine``), and its noise, disturbances and actuator limit."""
    p = config.plant
    model = build_model(config)
    system = dataclasses.replace(model, **scaled_values(config.model, config.system, p.scale))
    if p.engine != "swingup":
        from swingup.mujoco import mujoco_dynamics

        if p.engine == "mujoco-gym" and config.system != DEFAULT_SYSTEM:
            raise ConfigError(
                f"plant.engine = 'mujoco-gym' is Gymnasium's cart double pendulum file, not "
                f"the {config.system}: use plant.engine = 'mujoco' (an MJCF of the model)"
            )

        dynamics = mujoco_dynamics(p, system, config.dt)
    else:
        if p.friction_cart > 0 or any(b > 0 for b in p.friction_joints):
            if system.base != "cart":
                raise ConfigError(
                    f"plant friction is modelled for a cart's chain of rods, not the "
                    f"{config.system}: set plant.friction_cart and plant.friction_joints to 0"
                )
            system = Friction(system, serial_chain_damping(p.friction_cart, p.friction_joints))
        dynamics = Discretization(system, config.dt, **values_for(p, Discretization))
    disturbances = values_for(p, Plant)  # u_max, the noise, the impulse
    noise = jnp.asarray(p.measurement_noise, dtype=float)
    return Plant(dynamics, **{**disturbances, "measurement_noise": noise})


def build_cost(config: Config) -> TrackingCost:
    """The config's tracking cost.  All-zero ``angle_cos`` weights (the ``paper`` and
    ``bogdanov`` presets) build no angle feature at all (``angle_cos=None``): its cosines
    would still be computed, two per sample and step in MPPI's rollouts (K = 4096,
    H = 50: 1.7 -> 1.5 ms).  A sweep over these weights that
    includes zero therefore compiles that cell's program apart."""
    weights = values_for(config.cost, TrackingCost)
    weights = {k: jnp.asarray(v) if isinstance(v, list) else v for k, v in weights.items()}
    if not any(w != 0 for w in config.cost.angle_cos):
        weights["angle_cos"] = None
    model = build_model(config)
    if config.cost.cart_wall > 0 and model.base != "cart":
        raise ConfigError(f"cost.cart_wall needs a cart; the {config.system} has none: set it to 0")
    return TrackingCost(**weights, angle_indices=tuple(model.angle_indices))


def build_problem(config: Config, horizon: int | None = None) -> Problem:
    discretization = values_for(config.model, Discretization)
    dynamics = Discretization(build_model(config), config.dt, **discretization)
    return Problem(dynamics, build_cost(config), horizon or config.horizon, config.u_max)


def ddp_settings(config: Config, second_order: bool) -> DDPSettings:
    """``[ddp]``'s solver settings; ``second_order`` for DDP, not for iLQR."""
    return DDPSettings(**values_for(config.ddp, DDPSettings), second_order=second_order)


def build_controller(config: Config) -> DDPController | MPPIController:
    """DDP (second order), iLQR (Gauss-Newton) or MPPI inside receding-horizon MPC."""
    validate(config)
    if config.controller == "mppi":
        return _observed(config, _mppi_controller(config))
    settings = ddp_settings(config, second_order=config.controller == "ddp")
    warm = values_for(config.ddp, DDPController)  # init_scale, warm_start
    return _observed(config, DDPController(build_problem(config), settings, **warm))


def _mppi_controller(config: Config) -> MPPIController:
    """MPPI with the config's recipe around it: its own horizon and model substeps, the
    LQR at the target as terminal value (``ValueTerminal``) and hand-over
    (``LQRHandover``), and the energy shaping (``EnergyShaped``)."""
    s = config.mppi
    problem = build_problem(config, s.horizon or None)
    if s.model_substeps < 0:
        raise ConfigError(f"mppi.model_substeps must be >= 0, got {s.model_substeps}")
    if s.model_substeps:
        dynamics = dataclasses.replace(problem.dynamics, substeps=s.model_substeps)
        problem = dataclasses.replace(problem, dynamics=dynamics)
    for name in ("error_limit", "region_limit"):
        limit = getattr(s, name)
        if len(limit) != problem.state_dim or not all(v > 0 for v in limit):
            raise ConfigError(f"mppi.{name} needs {problem.state_dim} positive numbers")
    if s.energy_weight > 0.0 and not hasattr(getattr(problem.dynamics, "system", None), "energy"):
        raise ConfigError("mppi.energy_weight needs a model with an energy(x) method")
    settings = MPPISettings(**values_for(s, MPPISettings))
    check_nonnegative(
        "MPPI",
        cost_terminal_weight=s.cost_terminal_weight,
        value_weight=s.value_weight,
        handover_level=s.handover_level,
        energy_weight=s.energy_weight,
    )
    gain = value_matrix = error_limit = region_limit = None
    if s.handover or s.value_weight > 0.0:
        lqr = configured_lqr(problem, s.lqr_Q, s.lqr_R)
        gain, value_matrix = lqr.K, lqr.P
        if not all(math.isinf(v) for v in s.error_limit):
            error_limit = jnp.asarray(s.error_limit, dtype=float)
        if not all(math.isinf(v) for v in s.region_limit):
            region_limit = jnp.asarray(s.region_limit, dtype=float)
    cost, feedback = problem.cost, None
    if value_matrix is not None or s.cost_terminal_weight != 1.0:
        cost = ValueTerminal(
            cost, value_matrix, s.value_weight, s.cost_terminal_weight, error_limit
        )
    if s.energy_weight > 0.0:
        cost = EnergyShaped(cost, problem.dynamics.system, s.energy_weight)
    if s.handover:
        feedback = LQRHandover(gain, value_matrix, s.handover_level, error_limit, region_limit)
    if s.threads > 1 and _has_observer(config):
        raise ConfigError(
            "mppi.threads > 1 runs only without a state observer (observer_noise 0 and "
            "observer_gain 1): the observed controller's step is one program"
        )
    problem = dataclasses.replace(problem, cost=cost)
    return MPPIController(problem, settings, feedback=feedback, **values_for(s, MPPIController))


def check(config: Config, plant: bool = True) -> Config:
    """``config`` if a run can be built from it: ``validate``, then the controller (and
    with ``plant`` the plant) built once, so that the checks of the classes a table
    alone does not make run too (``DDPController``'s ``init_scale`` and ``warm_start``,
    which need a problem; ``MPPISettings``; ``Plant``).  Raises ConfigError naming the
    bad setting."""
    build_controller(config)
    if plant:
        build_plant(config)
    return config


def _has_observer(config: Config) -> bool:
    """Whether the controller sees the plant through a state observer (``_observed``)."""
    return any(v > 0 for v in config.observer_noise) or config.observer_gain != 1.0


def _observed(config: Config, controller):
    """The controller behind the state observer: an extended Kalman filter when
    ``observer_noise`` > 0, a fixed-gain one when ``observer_gain`` < 1, else none."""
    if not _has_observer(config):
        return controller
    if any(v > 0 for v in config.observer_noise):
        noise = jnp.asarray(config.observer_noise, dtype=float)
        process = jnp.asarray(config.observer_process_noise, dtype=float)
        return KalmanObserved(
            controller,
            noise,
            process,
            parameters=estimated_parameters(config),
            parameter_prior=config.observer_parameter_prior,
        )
    return Observed(controller, config.observer_gain)
