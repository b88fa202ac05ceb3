"""swingup: trajectory optimisation and MPC for underactuated robots, in JAX.

``import swingup`` changes nothing in JAX; ``swingup.configure()`` turns on float64 (which
the solvers need) and the XLA:CPU options they are tuned for (``swingup.runtime``).

The data path, one way: a system (``ode``) is discretised (``Discretization``) and given a
cost (``TrackingCost``, a ``ResidualCost`` of weighted residuals, or any ``l(x, u)``) as a
``Problem``; a solver (``ddp``, ``mppi``) optimises it inside a receding-horizon controller
(``DDPController``, ``MPPIController``, wrapped by an observer); ``simulate`` closes the
loop on a ``Plant``; ``episode_metrics`` scores the result.
"""

from swingup.control import DDPController, KalmanObserved, MPPIController, Observed
from swingup.control.realtime import compile_step
from swingup.costs import TrackingCost
from swingup.errors import ConfigError
from swingup.evaluation import evaluate
from swingup.functions import Cost, Dynamics, System
from swingup.metrics import episode_metrics, goal_error
from swingup.plant import Plant
from swingup.problem import Problem
from swingup.residuals import (
    ResidualCost,
    ResidualTerm,
    control_residual,
    energy_residual,
    link_cosine_residual,
    state_residual,
    tip_height_residual,
    wall_residual,
)
from swingup.runtime import configure
from swingup.sim import simulate, simulate_many, simulate_timed
from swingup.solvers import ddp, mppi
from swingup.solvers.ddp import DDPSettings
from swingup.solvers.mppi import MPPISettings
from swingup.status import Status
from swingup.systems import (
    SYSTEMS,
    Acrobot,
    CartDoublePendulum,
    CartPendulum,
    Discretization,
    Pendubot,
    Pendulum,
)
from swingup.task import Task

__all__ = [
    "SYSTEMS",
    "Acrobot",
    "CartDoublePendulum",
    "CartPendulum",
    "ConfigError",
    "Cost",
    "DDPController",
    "DDPSettings",
    "Discretization",
    "Dynamics",
    "KalmanObserved",
    "MPPIController",
    "MPPISettings",
    "Observed",
    "Pendubot",
    "Pendulum",
    "Plant",
    "Problem",
    "ResidualCost",
    "ResidualTerm",
    "Status",
    "System",
    "Task",
    "TrackingCost",
    "compile_step",
    "configure",
    "control_residual",
    "ddp",
    "energy_residual",
    "episode_metrics",
    "evaluate",
    "goal_error",
    "link_cosine_residual",
    "mppi",
    "simulate",
    "simulate_many",
    "simulate_timed",
    "state_residual",
    "tip_height_residual",
    "wall_residual",
]
__version__ = "0.1.0"
