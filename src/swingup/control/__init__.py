"""Controllers: ``init(x0, key) -> state``; ``step(x, state) -> (u, state, info)``."""

from swingup.control.estimation import KalmanObserved, Observed
from swingup.control.handover import LQRHandover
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
    "LQRHandover",
    "MPPIController",
    "Observed",
    "PlanState",
    "StepInfo",
    "shift",
]
