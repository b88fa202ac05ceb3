"""The pendubot: the acrobot's two links (``swingup.systems.acrobot``, its conventions and
equations) with the torque at the shoulder instead of the elbow.

State ``x = (th1, th1_dot, th2, th2_dot)`` (th1 from upright, th2 relative), input the
shoulder torque u [N m], goal ``x = 0``.  Defaults: the acrobot's (Gymnasium's Acrobot-v1
links: 1 kg, 1 m, centres of mass at 0.5 m, 1 kg m^2), so the two differ only in where
the motor sits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from swingup.pytree import checked_dataclass
from swingup.systems.acrobot import Acrobot


@checked_dataclass
@dataclass(frozen=True)
class Pendubot(Acrobot):
    """The acrobot's arm driven at the shoulder (joint 0)."""

    actuated: int = field(default=0, metadata=dict(static=True))
