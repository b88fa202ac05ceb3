"""Gymnasium environments (optional extra ``swingup[gym]``).

Importing this package registers ``swingup/CartDoublePendulum-v0``:

    import gymnasium as gym
    import swingup.app.envs  # noqa: F401  (registers the id)
    env = gym.make("swingup/CartDoublePendulum-v0", render_mode="rgb_array")

(or ``gym.make("swingup.app.envs:swingup/CartDoublePendulum-v0")``, which imports it for you).
Keyword arguments of ``make`` go to ``CartDoublePendulumEnv``.
"""

try:
    import gymnasium
except ModuleNotFoundError:
    raise ImportError(
        "swingup.app.envs needs gymnasium; run `pip install 'swingup[gym]'`"
    ) from None

from swingup.app.envs.cart_double_pendulum import CartDoublePendulumEnv
from swingup.app.envs.policy import ControllerPolicy

ENV_ID = "swingup/CartDoublePendulum-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(ENV_ID, entry_point=CartDoublePendulumEnv, disable_env_checker=False)

__all__ = ["ENV_ID", "CartDoublePendulumEnv", "ControllerPolicy"]
