"""MJCF models of swingup's systems, and the mapping between state conventions.

``chain_mjcf(system, timestep)`` writes the system's mechanism: for a cart system (``base
== "cart"``: ``CartDoublePendulum``, ``CartPendulum``) a cart of mass m0 on a slider
along x, for a pivot system (``Acrobot``, ``Pendubot``, ``Pendulum``) a fixed pivot; then
each of ``system.links()`` on a hinge at the end of the previous one, with its explicit
inertia (no geometry-derived inertia): mass m_i, centre of mass ``com`` along the link,
``inertia`` about it for the two axes across the link.  No contacts, armature or joint
limits; gravity g along -z; a motor with gear 1 and no control limit applies u to the
slider (newtons) or to the hinge ``system.actuated`` (newton metres).  Viscous joint
damping is optional (zero by default).

State conventions: MuJoCo's hinge angles are *relative* to the previous link; swingup's
cart systems and the pendulum measure absolute angles, the acrobot and the pendubot a
relative elbow angle (``relative_angles``).  Both measure from the upward vertical,
positive leaning towards +x (a rotation about +y).  For the cart double pendulum

    qpos = [p, th1, th2 - th1],        qvel = [p_dot, th1_dot, th2_dot - th1_dot],
    x    = [qpos0, qvel0, qpos1, qvel1, qpos1 + qpos2, qvel1 + qvel2].
"""

from __future__ import annotations

import math
import re
from importlib import resources

import numpy as np

from swingup.errors import ConfigError

#: Where Gymnasium ships its own double pendulum (inside the ``gymnasium`` wheel).
GYMNASIUM_XML = ("gymnasium", "envs/mujoco/assets/inverted_double_pendulum.xml")


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def chain_mjcf(system, timestep: float = 0.001, integrator: str = "RK4", damping=None) -> str:
    """MJCF text for ``system`` (module docstring); ``timestep`` in seconds.

    ``integrator`` is MuJoCo's name (``RK4``, ``Euler``: semi-implicit, ...); ``damping``
    the viscous damping of each joint from the base out (a cart's slider in N s/m, the
    hinges in N m s/rad on their relative rates, as ``swingup.plant.serial_chain_damping``
    puts it), zero by default.
    """
    if getattr(system, "gravity_typo", False):
        raise ConfigError(
            "the paper's printed gravity term is not a rigid-body model; MuJoCo can only "
            "simulate model.gravity_typo = false"
        )
    if not (math.isfinite(timestep) and timestep > 0):
        raise ConfigError(f"MuJoCo timestep must be a positive number of seconds, got {timestep}")
    links = system.links()
    cart = system.base == "cart"
    joints = len(links) + cart
    damping = [0.0] * joints if damping is None else [float(b) for b in damping]
    if len(damping) != joints:
        raise ConfigError(f"damping needs {joints} values (one per joint), got {len(damping)}")
    g = float(system.g)

    def link(i: int, inner: str) -> str:
        m, L, com, across = (float(v) for v in links[i])
        along = 1e-9 * across  # a thin link; MuJoCo wants every principal inertia > 0
        at = "" if i == 0 else f' pos="0 0 {float(links[i - 1].length)!r}"'
        pad = "  " * (i + 2 + cart)
        return f"""{pad}<body name="rod{i + 1}"{at}>
{pad}  <joint name="hinge{i + 1}" type="hinge" axis="0 1 0" damping="{damping[i + cart]!r}"/>
{pad}  <inertial pos="0 0 {com!r}" mass="{m!r}" diaginertia="{across!r} {across!r} {along!r}"/>
{pad}  <geom type="capsule" fromto="0 0 0 0 0 {L!r}" size="0.01"/>
{inner}{pad}</body>
"""

    chain = ""
    for i in reversed(range(len(links))):
        chain = link(i, chain)
    if cart:
        chain = f"""    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0" damping="{damping[0]!r}"/>
      <inertial pos="0 0 0" mass="{float(system.m0)!r}" diaginertia="1e-6 1e-6 1e-6"/>
      <geom type="box" size="0.1 0.05 0.03"/>
{chain}    </body>
"""
    motor = "slider" if cart else f"hinge{system.actuated + 1}"
    return f"""<mujoco model="swingup_{_snake(type(system).__name__)}">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{timestep!r}" integrator="{integrator}" gravity="0 0 {-g!r}">
    <flag contact="disable"/>
  </option>
  <default>
    <joint armature="0" frictionloss="0" limited="false"/>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
{chain}  </worldbody>
  <actuator>
    <motor name="{"force" if cart else "torque"}" joint="{motor}" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
"""


def gymnasium_mjcf() -> str:
    """The text of Gymnasium's ``inverted_double_pendulum.xml`` (needs ``gymnasium``)."""
    package, path = GYMNASIUM_XML
    try:
        return resources.files(package).joinpath(path).read_text()
    except ModuleNotFoundError:
        raise ConfigError(
            "the Gymnasium double pendulum ships with gymnasium; run `pip install 'swingup[gym]'`"
        ) from None


def _angles(system) -> slice:
    """Where the hinge angles sit among a system's positions (after a cart's slider)."""
    return slice(1 if system.base == "cart" else 0, None)


def to_mujoco(system, x) -> tuple[np.ndarray, np.ndarray]:
    """swingup state of ``system`` -> MuJoCo (qpos, qvel), the hinges relative."""
    x = np.asarray(x, dtype=float)
    q, v = x[list(system.position_indices)], x[list(system.velocity_indices)]
    if not getattr(system, "relative_angles", False):
        hinges = _angles(system)
        q[hinges], v[hinges] = _relative(q[hinges]), _relative(v[hinges])
    return q, v


def from_mujoco(system, qpos, qvel) -> np.ndarray:
    """MuJoCo (qpos, qvel) -> the swingup state of ``system``."""
    q, v = np.array(qpos, dtype=float), np.array(qvel, dtype=float)
    if not getattr(system, "relative_angles", False):
        hinges = _angles(system)
        q[hinges], v[hinges] = np.cumsum(q[hinges]), np.cumsum(v[hinges])
    x = np.empty(system.state_dim)
    x[list(system.position_indices)], x[list(system.velocity_indices)] = q, v
    return x


def _relative(absolute: np.ndarray) -> np.ndarray:
    """Each angle less the one before it (the first as it is)."""
    return np.concatenate([absolute[:1], np.diff(absolute)])
