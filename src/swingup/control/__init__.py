"""Controllers: ``init(x0, key) -> state``; ``step(x, state) -> (u, state, info)``."""

from swingup.control.estimation import KalmanObserved, Observed
from swingup.control.mpc import (
    DDPController,
    MPPIController,
    PlanState,
    StepInfo,
    shift,
)

__all__ = [
    "DDPController",
    "KalmanObserved",
    "MPPIController",
    "Observed",
    "PlanState",
    "StepInfo",
    "shift",
]
