"""Why a solve or a control step ended the way it did (shared by every solver)."""

from enum import IntEnum


class Status(IntEnum):
    """Solver outcome; stored as an int32 inside compiled code."""

    RUNNING = 0
    CONVERGED = 1
    MAX_ITERATIONS = 2
    LINE_SEARCH_FAILED = 3
    BACKWARD_PASS_FAILED = 4
    DIVERGED = 5

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    Status.RUNNING: "still running",
    Status.CONVERGED: "converged: cost change below tolerance",
    Status.MAX_ITERATIONS: "stopped at the iteration cap; raise max_iterations for a finer optimum",
    Status.LINE_SEARCH_FAILED: "line search found no decrease even at the largest regularisation",
    Status.BACKWARD_PASS_FAILED: (
        "Q_uu stayed indefinite or not finite up to mu_max: check that R > 0 and that the "
        "model's and the cost's derivatives are finite along the plan (no norm or sqrt at 0)"
    ),
    Status.DIVERGED: "the rollout is not finite (NaN/inf state or controls); last good plan kept",
}
