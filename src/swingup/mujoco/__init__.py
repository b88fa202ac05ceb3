"""MuJoCo as the closed-loop plant (optional extra ``swingup[mujoco]``).

    from swingup.mujoco import MuJoCoPlant
    plant = MuJoCoPlant.from_system(CartDoublePendulum(), dt=0.05, substeps=10)
    x_next = plant.step(x, u)

``swingup run --plant mujoco`` (or ``plant.engine = "mujoco"``) runs the closed loop
against it; ``--plant mujoco-gym`` against Gymnasium's own ``inverted_double_pendulum.xml``.
"""

from swingup.mujoco.model import (
    chain_mjcf,
    from_mujoco,
    gymnasium_mjcf,
    to_mujoco,
)
from swingup.mujoco.plant import MuJoCoPlant, mujoco_dynamics

__all__ = [
    "MuJoCoPlant",
    "chain_mjcf",
    "from_mujoco",
    "gymnasium_mjcf",
    "mujoco_dynamics",
    "to_mujoco",
]
