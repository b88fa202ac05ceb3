"""Gymnasium environments (optional extra ``swingup[gym]``).

Importing this package registers one id per named system (``ENV_IDS``: id -> system
name), each a ``SwingUpEnv`` of that system:

    import gymnasium as gym
    import swingup.app.envs  # noqa: F401  (registers the ids)
    env = gym.make("swingup/CartDoublePendulum-v0", render_mode="rgb_array")

(or ``gym.make("swingup.app.envs:swingup/Pendulum-v0")``, which imports it for you).
Keyword arguments of ``make`` go to ``SwingUpEnv``; ``ENV_ID`` is the cart double
pendulum's id.
"""

try:
    import gymnasium
except ModuleNotFoundError:
    raise ImportError(
        "swingup.app.envs needs gymnasium; run `pip install 'swingup[gym]'`"
    ) from None

from swingup.app.envs.policy import ControllerPolicy
from swingup.app.envs.swingup_env import SwingUpEnv

#: The registered ids and the system (``swingup.systems.SYSTEMS``) each one simulates.
ENV_IDS = {
    "swingup/CartPole-v0": "cart-pole",
    "swingup/CartDoublePendulum-v0": "cart-double-pendulum",
    "swingup/CartTriplePendulum-v0": "cart-triple-pendulum",
    "swingup/Acrobot-v0": "acrobot",
    "swingup/Pendubot-v0": "pendubot",
    "swingup/Pendulum-v0": "pendulum",
}
ENV_ID = "swingup/CartDoublePendulum-v0"

for _id, _system in ENV_IDS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(
            _id, entry_point=SwingUpEnv, kwargs={"system": _system}, disable_env_checker=False
        )

__all__ = ["ENV_ID", "ENV_IDS", "ControllerPolicy", "SwingUpEnv"]
