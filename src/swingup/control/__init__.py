"""Controllers: ``init(x0, key) -> state``; ``step(x, state) -> (u, state, info)``."""

from swingup.control.mpc import DDPController, MPPIController, PlanState, StepInfo, shift

__all__ = ["DDPController", "MPPIController", "PlanState", "StepInfo", "shift"]
