"""Controllers: ``init(x0, key) -> state``; ``step(x, state) -> (u, state, info)``."""

from swingup.control.mpc import (
    DDPController,
    MPPIController,
    Observed,
    PlanState,
    StepInfo,
    shift,
)

__all__ = ["DDPController", "MPPIController", "Observed", "PlanState", "StepInfo", "shift"]
