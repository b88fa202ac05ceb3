"""What the paper reports for its section III experiment (Liu & Zhang): the initial
states of eq. (14), Table I's compute times and the steps to the goal of its text, and the
controllers' names in tables and figures."""

from __future__ import annotations

import math

import numpy as np

#: The initial states of paper eq. (14): (name, both rod angles in degrees).
PAPER_STATES = (("upper_right", 45.0), ("horizontal", 90.0), ("downward", 180.0))
LABELS = {"ddp": "DDP", "ilqr": "iLQR", "mppi": "MPPI"}
#: Table I of the paper [s per MPC step]: (mean over the first 5 steps, mean over all).
#: The authors' "DDP" code ran iLQR, so their DDP row is the reference for both.
PAPER_TIMES = {"ddp": (7.5, 0.58), "ilqr": (7.5, 0.58), "mppi": (0.8, 0.8)}
#: Mean steps to goal error < 0.2 reported in the paper's text.
PAPER_STEPS = {"ddp": 24.2, "ilqr": 24.2, "mppi": 40.3}


def paper_states() -> np.ndarray:
    """The three initial states of eq. (14), (3, 6)."""
    return np.array(
        [[0.0, 0.0, math.radians(a), 0.0, math.radians(a), 0.0] for _, a in PAPER_STATES]
    )
