"""Run configuration: plain dataclasses, loadable from TOML, overridable by dotted keys.

A ``Config`` is pure data (it holds no JAX objects); ``swingup.app.build`` turns it
into a model, a plant and a controller.  Every field can be set from a TOML file whose
tables mirror the sections (``[model]``, ``[plant]``, ``[cost]``, ``[ddp]``, ``[mppi]``)
or from the command line as ``--set section.key=value``.  Unknown keys are errors.

The library's settings classes are the schema (``swingup.app.schema``): ``[ddp]`` is
``DDPSettings`` (but ``second_order``, which the controller's name sets) and the DDP
controller's ``warm_start`` and ``init_scale``; ``[model]`` the system's parameters and
the discretisation's integrator and substeps (``swingup.app.model_tables``: one table per
named system); ``[cost]`` ``TrackingCost``'s weights.  A key's default and rule are its
field's.  Where the class declares no rule for a key, the table gives it here: the
cost's weights (``TrackingCost`` does not check them), the system's parameters,
integrator and substeps (the system's class and ``Discretization`` check them in
``__post_init__``, in words that name no config key); and the defaults the class lacks
(the cost's weights, their lengths).  ``[plant]``, ``[mppi]`` and the top-level keys are
the app's own tables.

The top-level ``system`` (a name of ``swingup.systems.SYSTEMS``, the cart double pendulum
by default) sizes the config: its per-state lists have one entry per state of that
system (``sizes``).  Setting ``system`` to another name starts from that system's blank
config (``blank_config``), so it comes first: a preset, or a ``Config.to_dict()``, sets
it before any other key.  ``validate`` applies every rule once, naming the config key,
then checks the sizes against the system, then the checks that relate keys of
different tables.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swingup.app.model_tables import model_table, scaled_names
from swingup.app.schema import (
    check,
    coerce,
    keys_of,
    non_negative,
    placed,
    positive,
    require,
    section,
    setting,
)
from swingup.app.schema import key as table_key
from swingup.control import DDPController, MPPIController
from swingup.costs import TrackingCost
from swingup.errors import ConfigError
from swingup.pytree import one_of, positive_int
from swingup.solvers.ddp import DDPSettings
from swingup.solvers.mppi import MPPISettings
from swingup.systems import SYSTEMS, named_system
from swingup.systems.integrators import INTEGRATORS

CONTROLLERS = ("ddp", "ilqr", "mppi")
PLANT_ENGINES = ("swingup", "mujoco", "mujoco-gym")
MPPI_DTYPES = ("float64", "float32")
DEFAULT_SYSTEM = "cart-double-pendulum"
HANGING = (0.0, 0.0, math.pi, 0.0, math.pi, 0.0)
INTEGRATOR = one_of(*INTEGRATORS)


def _positive(v: np.ndarray) -> np.ndarray:
    return np.isfinite(v) & (v > 0)


#: The cart double pendulum's ``[model]`` table (``model_table`` makes each system's).
ModelConfig = model_table(DEFAULT_SYSTEM)


def finite_numbers(value, name: str):
    """The rule: every entry of the list is finite."""
    if not np.all(np.isfinite(np.asarray(value, dtype=float))):
        raise ConfigError(f"{name} must be {len(value)} finite numbers, got {value}")
    return value


@section(
    keys_of(
        TrackingCost,
        exclude=("angle_indices",),  # the system's (the cart double pendulum's default)
        defaults={
            "Q": [50.0, 200.0, 1000.0, 130.0, 1000.0, 130.0],
            "R": 0.3,
            "target": [0.0] * 6,
            "angle_cos": [0.0, 0.0],
        },
        rules={
            **dict.fromkeys(("Q", "R", "terminal_scale", "angle_cos", "cart_wall"), non_negative),
            "target": finite_numbers,
            "cart_limit": require(_positive, "must be a positive number of m"),
        },
    )
)
class CostConfig:
    """Tracking cost weights (see ``swingup.costs``)."""


@section(
    placed(
        keys_of(DDPSettings, exclude=("second_order",)),  # the controller's name sets it
        keys_of(DDPController, only=("warm_start", "init_scale")),  # checked when built
        before="tensor",
    ),
    validated_by=(DDPSettings,),
)
class DDPConfig:
    """DDP / iLQR solver and warm-start settings (see ``swingup.solvers.ddp``,
    ``swingup.control.DDPController``)."""


@dataclass
class PlantConfig:
    """The simulated plant (``swingup.plant``): the model's physical parameters scaled by
    ``scale`` (one factor per mass and length of ``[model]``, ``scaled_names``: m0, m1,
    m2, L1, L2 for the cart double pendulum), its own integrator and substeps, viscous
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

    engine: str = setting("swingup", one_of(*PLANT_ENGINES))
    integrator: str = setting("rk4", INTEGRATOR)
    substeps: int = setting(1, positive_int)
    scale: list[float] = setting([1.0] * 5)
    friction_cart: float = setting(0.0, non_negative)
    friction_joints: list[float] = setting([0.0, 0.0], non_negative)
    measurement_noise: list[float] = setting([0.0] * 6, non_negative)
    force_noise: float = setting(0.0, non_negative)
    impulse: float = setting(0.0, require(np.isfinite, "must be a finite number of N s"))
    impulse_step: int = setting(0, require(lambda v: v >= 0, "must be >= 0"))
    impulse_period: int = setting(0, require(lambda v: v >= 0, "must be >= 0"))
    u_max: float = setting(math.inf, require(lambda v: v > 0, "must be positive (inf: no limit)"))


#: [mppi] keys that build MPPI's recipe around the algorithm (``swingup.app.build``): its
#: horizon and model, the LQR terminal value and hand-over, and the energy shaping
_MPPI_HORIZON = [
    table_key("horizon", 0, require(lambda v: v >= 0, "must be >= 0 (0: the shared horizon)"))
]
_MPPI_RECIPE = [
    table_key("cost_terminal_weight", 1.0),
    table_key("value_weight", 0.0),
    table_key("handover", False),
    table_key("handover_level", 0.0),
    table_key("energy_weight", 0.0),
    table_key("lqr_Q", [0.0] * 6),
    table_key("lqr_R", 0.0),
    table_key("error_limit", [math.inf] * 6),
    table_key("region_limit", [math.inf] * 6),
    table_key("model_substeps", 0),
]


@section(
    placed(
        placed(
            placed(
                keys_of(
                    MPPISettings,
                    rules={
                        **dict.fromkeys(("sigma", "temperature"), positive),
                        **dict.fromkeys(("samples", "iterations"), positive_int),
                        "rollout_chunk": require(
                            lambda v: v >= 0,
                            "must be 0 (chosen for the backend) or a positive integer",
                        ),
                        "dtype": one_of(*MPPI_DTYPES),
                        "noise_smoothing": require(
                            lambda v: (0 <= v) & (v < 1), "must be in [0, 1)"
                        ),
                    },
                ),
                _MPPI_HORIZON,
                before="control_cost",
            ),
            _MPPI_RECIPE,
            before="rollout_chunk",
        ),
        keys_of(MPPIController, only=("threads",), rules={"threads": positive_int}),
        before="dtype",
    ),
    validated_by=(MPPISettings,),
)
class MPPIConfig:
    """MPPI's settings: the algorithm's (``MPPISettings``, see ``swingup.solvers.mppi``),
    ``threads`` (``MPPIController``), and the recipe the build puts around them;
    ``horizon`` 0 = shared.

    ``control_cost`` scales the information-theoretic control term (1 = the paper's form).
    ``value_weight`` > 0 adds the Riccati value ``dx^T P dx`` of the LQR at the target to
    the terminal cost (``cost_terminal_weight`` scales the cost's own terminal term;
    ``swingup.costs.ValueTerminal``); ``handover`` lets that LQR (``u = clip(-K dx)``) act
    wherever ``dx^T P dx < handover_level``, at the current state and inside the sampled
    rollouts (``swingup.control.handover.LQRHandover``).  The LQR is computed from the
    model's linearisation and the cost's Hessian at the target, unless ``lqr_Q`` (all
    zero: from the cost) or ``lqr_R`` (0: from the cost) replace them.  Value and LQR see
    the error to the target clipped to ``+-error_limit`` (inf: none); the region test alone
    clips it to ``+-region_limit`` (inf: none), for directions in which the LQR tolerates
    large errors (a displaced or moving cart).  ``energy_weight`` > 0 adds
    ``energy_weight * (E(x) - E(x*))^2`` to MPPI's running cost
    (``swingup.costs.EnergyShaped``).  ``model_substeps`` > 0 gives MPPI's internal model
    its own number of integrator substeps (0 = the model's).  ``threads`` > 1 rolls the
    blocks of samples out on that many host threads in the real-time step
    (``swingup.control.threaded``; the same controls up to rounding, faster only where the
    rollouts take ~1 ms, e.g. K = 4096 at H = 50).  It needs more than one block (K >
    ``rollout_chunk``, 256 on a CPU; else one thread runs), and the scanned loops
    (``simulate``, ``swingup sweep``) stay one program.  ``dtype`` "float32" samples, rolls
    out and weighs in single precision (faster; the plan and the state stay float64).
    """


def _seed_rule(value, name: str):
    if not -(2**63) <= value < 2**63:
        raise ConfigError(f"{name} must fit in 64 bits (|seed| < 2**63), got {value}")
    return value


def _standard_deviations(value, name: str):
    """The rule: finite numbers >= 0."""
    v = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(v) & (v >= 0)):
        raise ConfigError(f"{name} needs {len(value)} finite numbers >= 0, got {value}")
    return value


@dataclass
class Config:
    """Everything a closed-loop run needs."""

    preset: str = "custom"
    #: the system (``swingup.systems.SYSTEMS``); it comes with the preset (``--system``)
    system: str = setting(DEFAULT_SYSTEM, one_of(*SYSTEMS))
    controller: str = setting("ddp", one_of(*CONTROLLERS))
    dt: float = setting(0.05, positive)
    horizon: int = setting(10, positive_int)
    u_max: float = setting(math.inf, require(lambda v: v > 0, "must be positive"))
    steps: int = setting(200, positive_int)
    seed: int = setting(0, _seed_rule)
    x0: list[float] = setting(list(HANGING), finite_numbers)
    #: state estimate the controller acts on: x_hat = x_pred + observer_gain (y - x_pred)
    #: with x_pred the model's prediction (``swingup.control.Observed``); 1 = raw measurement
    observer_gain: float = setting(1.0, require(lambda v: (0 < v) & (v <= 1), "must be in (0, 1]"))
    #: an extended Kalman filter instead (``swingup.control.KalmanObserved``) when
    #: ``observer_noise`` (the sensor's noise std per state) is > 0: it trusts the model as
    #: much as ``observer_process_noise`` (std of the model's error per step) allows
    observer_noise: list[float] = setting([0.0] * 6, _standard_deviations)
    observer_process_noise: list[float] = setting([1e-3] * 6, _standard_deviations)
    #: model parameters the Kalman filter also estimates, comma-separated names of numbers
    #: of ``[model]`` (m0, m1, m2, L1, L2, g for the cart double pendulum; e.g. "m0,L1"),
    #: as log-scale factors with prior std ``observer_parameter_prior``; the controller
    #: then plans with the estimated model
    observer_parameters: str = setting("")
    observer_parameter_prior: float = setting(
        0.2, require(_positive, "must be a positive finite number")
    )
    model: ModelConfig = field(default_factory=ModelConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    cost: CostConfig = field(default_factory=CostConfig)
    ddp: DDPConfig = field(default_factory=DDPConfig)
    mppi: MPPIConfig = field(default_factory=MPPIConfig)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (inf written as the string "inf")."""
        return jsonable(dataclasses.asdict(self))


def blank_config(system: str, preset: str = "custom") -> Config:
    """A Config for the named ``system`` with every sized list sized for it: zeros (the
    cart double pendulum's defaults for it), ``x0`` its task's hanging state."""
    if system == DEFAULT_SYSTEM:
        return Config(preset=preset)
    model = named_system(system).make()
    n, angles = model.state_dim, len(model.angle_indices)
    table = model_table(system)()
    return Config(
        preset=preset,
        system=system,
        x0=list(model.task.hanging),
        observer_noise=[0.0] * n,
        observer_process_noise=[1e-3] * n,
        model=table,
        cost=CostConfig(Q=[0.0] * n, target=[0.0] * n, angle_cos=[0.0] * angles),
        plant=PlantConfig(
            scale=[1.0] * len(scaled_names(table)),
            friction_joints=[0.0] * len(model.links()),
            measurement_noise=[0.0] * n,
        ),
        mppi=MPPIConfig(lqr_Q=[0.0] * n, error_limit=[math.inf] * n, region_limit=[math.inf] * n),
    )


def sizes(config: Config) -> dict[str, int]:
    """How many numbers each sized list of ``config`` holds for its system."""
    model = named_system(config.system).make()
    n = model.state_dim
    per_state = ("x0", "observer_noise", "observer_process_noise", "cost.Q", "cost.target")
    per_state += ("plant.measurement_noise", "mppi.lqr_Q", "mppi.error_limit")
    per_state += ("mppi.region_limit",)
    return {
        **dict.fromkeys(per_state, n),
        "cost.angle_cos": len(model.angle_indices),
        "plant.scale": len(scaled_names(config.model)),
        "plant.friction_joints": len(model.links()),
    }


def _check_sizes(config: Config) -> None:
    if not isinstance(config.model, model_table(config.system)):
        raise ConfigError(f"[model] is not the {config.system}'s table")
    for key, size in sizes(config).items():
        value = config
        for part in key.split("."):
            value = getattr(value, part)
        if len(value) != size:
            raise ConfigError(
                f"{key} needs {size} numbers for the {config.system}, got {len(value)}"
            )
    names = scaled_names(config.model)
    for name, factor in zip(names, config.plant.scale, strict=True):
        if not (math.isfinite(factor) and factor > 0):
            raise ConfigError(
                f"plant.scale needs {len(names)} positive factors ({', '.join(names)}); "
                f"{name} is {factor}"
            )
    estimable = [
        f.name for f in dataclasses.fields(config.model)
        if isinstance(getattr(config.model, f.name), float)
    ]  # fmt: skip
    unknown = [n for n in estimated_parameters(config) if n not in estimable]
    if unknown:
        raise ConfigError(
            f"cannot estimate {unknown}; observer_parameters are from {', '.join(estimable)}"
        )


def jsonable(value):
    """``value`` with every infinite float written as "inf" or "-inf" (which ``schema.coerce``
    reads back), so that JSON keeps an unbounded limit."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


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
        if section == "system" and not rest:
            system = one_of(*SYSTEMS)(value, "system")
            if system != current:  # another system: its sizes and its [model] table
                config = blank_config(system, config.preset)
            continue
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
            setattr(config, section, coerce(path, current, value))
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
    """``config`` if every key satisfies its rule (``swingup.app.schema.check``) and the
    keys of different tables agree; else a ConfigError naming the bad one."""
    check(config)
    _check_sizes(config)
    noise = config.observer_noise
    if any(v > 0 for v in noise):
        if not all(v > 0 for v in noise):
            raise ConfigError("observer_noise must be > 0 for every state (or all 0: no filter)")
        if config.observer_gain != 1.0:
            raise ConfigError("choose one observer: observer_gain < 1 or observer_noise > 0")
    elif config.observer_parameters:
        raise ConfigError("observer_parameters needs the Kalman filter: set observer_noise > 0")
    if config.plant.impulse != 0 and config.plant.impulse_step >= config.steps:
        raise ConfigError(
            f"plant.impulse_step ({config.plant.impulse_step}) must be below steps "
            f"({config.steps}): the impulse would never be applied"
        )
    return config


def estimated_parameters(config: Config) -> tuple[str, ...]:
    """The names in ``observer_parameters`` ("m0,L1" -> ("m0", "L1"))."""
    return _names(config.observer_parameters)


def _names(text: str) -> tuple[str, ...]:
    return tuple(n.strip() for n in text.split(",") if n.strip())
