"""Systems (continuous ``ode(x, u)``) and the integrators that discretise them."""

from swingup.systems.cart_double_pendulum import CartDoublePendulum
from swingup.systems.integrators import INTEGRATORS, Discretization, euler, rk4, semi_implicit_euler

__all__ = [
    "INTEGRATORS",
    "CartDoublePendulum",
    "Discretization",
    "euler",
    "rk4",
    "semi_implicit_euler",
]
