"""Run configuration: plain dataclasses, loadable from TOML, overridable by dotted keys.

A ``Config`` is pure data (it holds no JAX objects); ``swingup.app.build`` turns it
into a model, a plant and a controller.  Every field can be set from a TOML file whose
tables mirror the sections (``[model]``, ``[plant]``, ``[cost]``, ``[ddp]``, ``[mppi]``)
or from the command line as ``--set section.key=value``.  Unknown keys are errors.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swingup.errors import ConfigError

CONTROLLERS = ("ddp", "ilqr", "mppi")
INTEGRATOR_NAMES = ("euler", "semi_implicit_euler", "rk4")
PLANT_ENGINES = ("swingup", "mujoco", "mujoco-gym")
MPPI_DTYPES = ("float64", "float32")
HANGING = (0.0, 0.0, math.pi, 0.0, math.pi, 0.0)
ESTIMABLE_PARAMETERS = ("m0", "m1", "m2", "L1", "L2", "g")


@dataclass
class ModelConfig:
    """The controller's internal model: physical parameters and discretisation."""

    m0: float = 1.0
    m1: float = 0.1
    m2: float = 0.1
    L1: float = 0.5
    L2: float = 0.5
    g: float = 9.81
    gravity_typo: bool = False
    integrator: str = "rk4"
    substeps: int = 1


@dataclass
class PlantConfig:
    """The simulated plant (``swingup.plant``): the model's physical parameters scaled by
    ``scale`` (factors for m0, m1, m2, L1, L2), its own integrator and substeps, viscous
    friction (cart N s/m; joints N m s/rad on the relative rates), measurement noise
    (per-state standard deviation in m, m/s, rad, rad/s), white force noise (N), an
    impulse (N s) on the cart at control step ``impulse_step`` (repeated every
    ``impulse_period`` steps if > 0) and an actuator limit ``u_max`` (N, inf: none).

    ``engine`` picks who integrates it: ``"swingup"`` (our JAX integrators), ``"mujoco"``
    (MuJoCo on an MJCF generated from the scaled parameters; ``rk4`` or
    ``semi_implicit_euler`` at dt / substeps, friction as joint damping) or
    ``"mujoco-gym"`` (Gymnasium's ``inverted_double_pendulum.xml`` as shipped: its own
    masses, damping, rail and 0.01 s RK4; scale, friction, integrator and substeps do not
    apply).  The MuJoCo engines need ``swingup[mujoco]``."""

    engine: str = "swingup"
    integrator: str = "rk4"
    substeps: int = 1
    scale: list[float] = field(default_factory=lambda: [1.0] * 5)
    friction_cart: float = 0.0
    friction_joints: list[float] = field(default_factory=lambda: [0.0, 0.0])
    measurement_noise: list[float] = field(default_factory=lambda: [0.0] * 6)
    force_noise: float = 0.0
    impulse: float = 0.0
    impulse_step: int = 0
    impulse_period: int = 0
    u_max: float = math.inf


@dataclass
class CostConfig:
    """Tracking cost weights (see ``swingup.costs``)."""

    Q: list[float] = field(default_factory=lambda: [50.0, 200.0, 1000.0, 130.0, 1000.0, 130.0])
    R: float = 0.3
    terminal_scale: float = 10.0
    target: list[float] = field(default_factory=lambda: [0.0] * 6)
    angle_cos: list[float] = field(default_factory=lambda: [0.0, 0.0])
    cart_wall: float = 0.0
    cart_limit: float = 1.0


@dataclass
class DDPConfig:
    """DDP / iLQR solver and warm-start settings (see ``swingup.solvers.ddp``)."""

    max_iterations: int = 50
    tolerance: float = 1e-6
    line_search_factor: float = 0.5
    line_search_steps: int = 10
    accept_ratio: float = 1e-4
    mu_min: float = 1e-6
    mu_max: float = 1e10
    mu_factor: float = 2.0
    warm_start: str = "shift"
    init_scale: float = 1.0
    tensor: str = "in_sweep"  # full DDP's V_x . F_zz: "in_sweep" or "batched" (see ddp.py)


@dataclass
class MPPIConfig:
    """MPPI sampling settings (see ``swingup.solvers.mppi``); ``horizon`` 0 = shared.

    ``control_cost`` scales the information-theoretic control term (1 = the paper's form).
    ``value_weight`` > 0 adds the Riccati value ``dx^T P dx`` of the LQR at the target to
    the terminal cost (``cost_terminal_weight`` scales the cost's own terminal term);
    ``handover`` lets that LQR (``u = clip(-K dx)``) act wherever ``dx^T P dx <
    handover_level``, at the current state and inside the sampled rollouts.  The LQR is
    computed from the model's linearisation and the cost's Hessian at the target, unless
    ``lqr_Q`` (all zero: from the cost) or ``lqr_R`` (0: from the cost) replace them.
    Value and LQR see the error to the target clipped to ``+-error_limit`` (inf: none);
    the region test alone clips it to ``+-region_limit`` (inf: none), for directions in
    which the LQR tolerates large errors (a displaced or moving cart).
    ``energy_weight`` > 0 adds ``energy_weight * (E(x) - E(x*))^2`` to MPPI's running cost.
    ``model_substeps`` > 0 gives MPPI's internal model its own number of integrator
    substeps (0 = the model's).  ``threads`` > 1 rolls the blocks of samples out on that
    many host threads in the real-time step (``swingup.control.threaded``; the same
    controls up to rounding, faster only where the rollouts take ~1 ms, e.g. K = 4096 at
    H = 50).  It needs more than one block (K > ``rollout_chunk``, 256 on a CPU; else one
    thread runs), and the scanned loops (``simulate``, ``swingup sweep``) stay one program.
    ``dtype`` "float32" samples, rolls out and weighs in single precision (faster; the
    plan and the state stay float64).
    """

    samples: int = 100
    sigma: float = 80.0
    temperature: float = 0.1
    iterations: int = 1
    keep_nominal: bool = False
    relative_temperature: bool = False
    noise_smoothing: float = 0.0
    sigma_decay: float = 1.0
    horizon: int = 0
    control_cost: float = 1.0
    cost_terminal_weight: float = 1.0
    value_weight: float = 0.0
    handover: bool = False
    handover_level: float = 0.0
    energy_weight: float = 0.0
    lqr_Q: list[float] = field(default_factory=lambda: [0.0] * 6)
    lqr_R: float = 0.0
    error_limit: list[float] = field(default_factory=lambda: [math.inf] * 6)
    region_limit: list[float] = field(default_factory=lambda: [math.inf] * 6)
    model_substeps: int = 0
    rollout_chunk: int = 0  # samples per block, 0: 256 on a CPU, all on a GPU (speed only)
    threads: int = 1  # host threads for the blocks in the real-time step (speed only)
    dtype: str = "float64"  # of the samples and rollouts: "float64" or "float32"


@dataclass
class Config:
    """Everything a closed-loop run needs."""

    preset: str = "custom"
    controller: str = "ddp"
    dt: float = 0.05
    horizon: int = 10
    u_max: float = math.inf
    steps: int = 200
    seed: int = 0
    x0: list[float] = field(default_factory=lambda: list(HANGING))
    #: state estimate the controller acts on: x_hat = x_pred + observer_gain (y - x_pred)
    #: with x_pred the model's prediction (``swingup.control.Observed``); 1 = raw measurement
    observer_gain: float = 1.0
    #: an extended Kalman filter instead (``swingup.control.KalmanObserved``) when
    #: ``observer_noise`` (the sensor's noise std per state) is > 0: it trusts the model as
    #: much as ``observer_process_noise`` (std of the model's error per step) allows
    observer_noise: list[float] = field(default_factory=lambda: [0.0] * 6)
    observer_process_noise: list[float] = field(default_factory=lambda: [1e-3] * 6)
    #: model parameters the Kalman filter also estimates, comma-separated names from m0,
    #: m1, m2, L1, L2, g (e.g. "m0,L1"), as log-scale factors with prior std
    #: ``observer_parameter_prior``; the controller then plans with the estimated model
    observer_parameters: str = ""
    observer_parameter_prior: float = 0.2
    model: ModelConfig = field(default_factory=ModelConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    cost: CostConfig = field(default_factory=CostConfig)
    ddp: DDPConfig = field(default_factory=DDPConfig)
    mppi: MPPIConfig = field(default_factory=MPPIConfig)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (inf written as the string "inf")."""
        return jsonable(dataclasses.asdict(self))


def jsonable(value):
    """``value`` with every infinite float written as "inf" or "-inf" (which ``_coerce``
    reads back), so that JSON keeps an unbounded limit."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


def _coerce(name: str, current: Any, value: Any) -> Any:
    """Convert ``value`` (from TOML, JSON or a CLI string) to the type of ``current``."""
    try:
        if isinstance(value, bool) and not isinstance(current, bool):
            raise ValueError  # TOML's true is not the number 1
        if isinstance(current, bool):
            if isinstance(value, str):
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                return value.lower() in ("true", "1")
            if isinstance(value, bool | np.bool_) or (
                isinstance(value, int | np.integer) and value in (0, 1)
            ):
                return bool(value)
            raise ValueError  # 5 is not a bool
        if isinstance(current, int):
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if isinstance(current, float):
            return float(value)
        if isinstance(current, list):
            items = value.split(",") if isinstance(value, str) else list(value)
            if any(isinstance(v, bool) for v in items):
                raise ValueError
            items = [float(v) for v in items]
            if len(items) != len(current):
                raise ConfigError(
                    f"{name} needs {len(current)} comma-separated numbers, got {len(items)}"
                )
            return items
        if isinstance(current, str):
            if isinstance(value, list) and all(isinstance(v, str) for v in value):
                return ",".join(value)  # a TOML list of names, e.g. observer_parameters
            return str(value)
    except ConfigError:
        raise
    except (TypeError, ValueError):
        kind = {"bool": "a bool", "int": "an integer", "float": "a number", "str": "a string"}
        kind = kind.get(type(current).__name__, "a list of numbers")
        raise ConfigError(f"{name} must be {kind}, got {value!r}") from None
    raise ConfigError(f"{name} cannot be set")  # pragma: no cover - sections handled above


def apply_overrides(config: Config, overrides: dict[str, Any], prefix: str = "") -> Config:
    """Return a copy of ``config`` with dotted-key or nested-dict ``overrides`` applied."""
    config = dataclasses.replace(config)
    for key, value in overrides.items():
        section, _, rest = key.partition(".")
        path = prefix + section
        names = {f.name for f in dataclasses.fields(config)}
        if section not in names:
            raise ConfigError(
                f"unknown config key {path!r}; valid keys: {', '.join(sorted(names))}"
            )
        current = getattr(config, section)
        if dataclasses.is_dataclass(current):
            sub = {rest: value} if rest else value
            if not isinstance(sub, dict):
                raise ConfigError(
                    f"{path} is a section; set one of its keys, e.g. {path}.KEY=VALUE"
                )
            setattr(config, section, apply_overrides(current, sub, prefix=path + "."))
        elif rest:
            raise ConfigError(f"unknown config key {path + '.' + rest!r}: {path} has no sub-keys")
        else:
            setattr(config, section, _coerce(path, current, value))
    return config


def parse_assignment(text: str, option: str = "--set") -> tuple[str, str]:
    """Split a ``key=value`` command-line assignment (an error names ``option``)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise ConfigError(f"{option} expects KEY=VALUE (e.g. ddp.max_iterations=20), got {text!r}")
    return key.strip(), value.strip()


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML config file into a nested dict, with a clear error if unreadable."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
        # utf-8-sig: a byte-order mark (Windows editors write one) is not TOML's business
        return tomllib.loads(raw.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise ConfigError(
            f"config file {str(path)!r} is not UTF-8 text; save it as UTF-8 (PowerShell's "
            "`>` writes UTF-16: use `swingup presets NAME | Out-File -Encoding utf8 FILE`)"
        ) from None
    except FileNotFoundError:
        raise ConfigError(f"config file {str(path)!r} does not exist") from None
    except OSError as err:
        raise ConfigError(f"cannot read config file {str(path)!r}: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config file {str(path)!r} is not valid TOML: {err}") from None


def validate(config: Config) -> Config:
    """Check the values a run depends on; raise ConfigError naming the bad one."""
    if config.controller not in CONTROLLERS:
        raise ConfigError(
            f"unknown controller {config.controller!r}; choose one of {', '.join(CONTROLLERS)}"
        )
    positive = {
        "dt": config.dt,
        "u_max": config.u_max,
        "mppi.sigma": config.mppi.sigma,
        "mppi.temperature": config.mppi.temperature,
    }
    for name in ("m0", "m1", "m2", "L1", "L2", "g"):
        positive[f"model.{name}"] = getattr(config.model, name)
    for name, value in positive.items():
        if math.isnan(value) or value <= 0:
            raise ConfigError(f"{name} must be positive, got {value}")
        if math.isinf(value) and name != "u_max":  # u_max = inf means no limit
            raise ConfigError(f"{name} must be a finite number, got {value}")
    counts = {
        "horizon": config.horizon,
        "steps": config.steps,
        "mppi.samples": config.mppi.samples,
        "mppi.iterations": config.mppi.iterations,
        "model.substeps": config.model.substeps,
        "plant.substeps": config.plant.substeps,
        "ddp.line_search_steps": config.ddp.line_search_steps,
        "ddp.max_iterations": config.ddp.max_iterations,
        "mppi.threads": config.mppi.threads,
    }
    for name, value in counts.items():
        if value < 1:
            raise ConfigError(f"{name} must be a positive integer, got {value}")
    if config.mppi.rollout_chunk < 0:
        raise ConfigError(
            "mppi.rollout_chunk must be 0 (chosen for the backend) or a positive integer, "
            f"got {config.mppi.rollout_chunk}"
        )
    _validate_cost(config.cost)
    for name in ("model.integrator", "plant.integrator"):
        section, key = name.split(".")
        value = getattr(getattr(config, section), key)
        if value not in INTEGRATOR_NAMES:
            raise ConfigError(
                f"unknown {name} {value!r}; choose one of {', '.join(INTEGRATOR_NAMES)}"
            )
    if config.mppi.horizon < 0:
        raise ConfigError(
            f"mppi.horizon must be >= 0 (0: the shared horizon), got {config.mppi.horizon}"
        )
    if not -(2**63) <= config.seed < 2**63:
        raise ConfigError(f"seed must fit in 64 bits (|seed| < 2**63), got {config.seed}")
    if config.mppi.dtype not in MPPI_DTYPES:
        raise ConfigError(f"mppi.dtype must be 'float64' or 'float32', got {config.mppi.dtype!r}")
    if config.ddp.tensor not in ("in_sweep", "batched"):
        raise ConfigError(f"ddp.tensor must be 'in_sweep' or 'batched', got {config.ddp.tensor!r}")
    if config.ddp.warm_start not in ("shift", "random"):
        raise ConfigError(
            f"ddp.warm_start must be 'shift' or 'random', got {config.ddp.warm_start!r}"
        )
    if any(not math.isfinite(v) for v in config.x0):
        raise ConfigError(f"x0 must be 6 finite numbers, got {config.x0}")
    if not 0.0 <= config.mppi.noise_smoothing < 1.0:
        raise ConfigError("mppi.noise_smoothing must be in [0, 1)")
    if not 0.0 < config.observer_gain <= 1.0:
        raise ConfigError(f"observer_gain must be in (0, 1], got {config.observer_gain}")
    _validate_kalman(config)
    _validate_plant(config.plant)
    if config.plant.impulse != 0 and config.plant.impulse_step >= config.steps:
        raise ConfigError(
            f"plant.impulse_step ({config.plant.impulse_step}) must be below steps "
            f"({config.steps}): the impulse would never be applied"
        )
    if config.plant.engine not in PLANT_ENGINES:
        engines = ", ".join(PLANT_ENGINES)
        raise ConfigError(f"unknown plant.engine {config.plant.engine!r}; choose one of {engines}")
    return config


def estimated_parameters(config: Config) -> tuple[str, ...]:
    """The names in ``observer_parameters`` ("m0,L1" -> ("m0", "L1"))."""
    return tuple(n.strip() for n in config.observer_parameters.split(",") if n.strip())


def _validate_kalman(config: Config) -> None:
    noise, process = config.observer_noise, config.observer_process_noise
    for name, values in (("observer_noise", noise), ("observer_process_noise", process)):
        if len(values) != 6 or not all(math.isfinite(v) and v >= 0 for v in values):
            raise ConfigError(f"{name} needs 6 finite numbers >= 0, got {values}")
    if any(v > 0 for v in noise):
        if not all(v > 0 for v in noise):
            raise ConfigError("observer_noise must be > 0 for every state (or all 0: no filter)")
        if config.observer_gain != 1.0:
            raise ConfigError("choose one observer: observer_gain < 1 or observer_noise > 0")
    unknown = [n for n in estimated_parameters(config) if n not in ESTIMABLE_PARAMETERS]
    if unknown:
        choices = ", ".join(ESTIMABLE_PARAMETERS)
        raise ConfigError(f"cannot estimate {unknown}; observer_parameters are from {choices}")
    if config.observer_parameters and not any(v > 0 for v in noise):
        raise ConfigError("observer_parameters needs the Kalman filter: set observer_noise > 0")
    if not (math.isfinite(config.observer_parameter_prior) and config.observer_parameter_prior > 0):
        raise ConfigError("observer_parameter_prior must be a positive finite number")


def _validate_cost(c: CostConfig) -> None:
    non_negative = {
        "cost.Q": c.Q,
        "cost.R": [c.R],
        "cost.terminal_scale": [c.terminal_scale],
        "cost.angle_cos": c.angle_cos,
        "cost.cart_wall": [c.cart_wall],
    }
    for name, values in non_negative.items():
        if not all(math.isfinite(v) and v >= 0 for v in values):
            got = values if len(values) > 1 else values[0]
            raise ConfigError(f"{name} must be finite and >= 0, got {got}")
    if not all(math.isfinite(v) for v in c.target):
        raise ConfigError(f"cost.target must be 6 finite numbers, got {c.target}")
    if not (math.isfinite(c.cart_limit) and c.cart_limit > 0):
        raise ConfigError(f"cost.cart_limit must be a positive number of m, got {c.cart_limit}")


def _validate_plant(p: PlantConfig) -> None:
    for name, value in zip(("m0", "m1", "m2", "L1", "L2"), p.scale, strict=True):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(
                f"plant.scale needs 5 positive factors (m0, m1, m2, L1, L2); {name} is {value}"
            )
    non_negative = {
        "plant.friction_cart": [p.friction_cart],
        "plant.friction_joints": p.friction_joints,
        "plant.measurement_noise": p.measurement_noise,
        "plant.force_noise": [p.force_noise],
    }
    for name, values in non_negative.items():
        if not all(math.isfinite(v) and v >= 0 for v in values):
            raise ConfigError(f"{name} must be finite and >= 0, got {values}")
    if not math.isfinite(p.impulse):
        raise ConfigError(f"plant.impulse must be a finite number of N s, got {p.impulse}")
    if p.impulse_step < 0 or p.impulse_period < 0:
        raise ConfigError("plant.impulse_step and plant.impulse_period must be >= 0")
    if math.isnan(p.u_max) or p.u_max <= 0:
        raise ConfigError(f"plant.u_max must be positive (inf: no limit), got {p.u_max}")
