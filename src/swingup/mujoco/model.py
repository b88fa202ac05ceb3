"""MJCF models of the cart double pendulum, and the mapping between state conventions.

``cart_double_pendulum_mjcf(system, timestep)`` writes the same mechanism as
``swingup.systems.CartDoublePendulum``: a cart of mass m0 on a slider along x, rod 1 on a
hinge at the cart, rod 2 on a hinge at the tip of rod 1.  Each rod is a uniform rod of
mass m_i and length L_i, given by its explicit inertia (no geometry-derived inertia):
centre of mass at L_i / 2 along the rod, and m_i L_i^2 / 12 about the centre for the two
axes across the rod.  No contacts, armature or joint limits; gravity g along -z;
a motor with gear 1 and no control limit applies u newtons to the slider.  Viscous joint
damping is optional (zero by default).

State conventions: MuJoCo's second hinge angle is *relative* to rod 1, swingup's th2 is
absolute.  Both measure from the upward vertical, positive leaning towards +x (a rotation
about +y), so

    qpos = [p, th1, th2 - th1],        qvel = [p_dot, th1_dot, th2_dot - th1_dot],
    x    = [qpos0, qvel0, qpos1, qvel1, qpos1 + qpos2, qvel1 + qvel2].
"""

from __future__ import annotations

import math
from importlib import resources

import numpy as np

from swingup.errors import ConfigError

#: Where Gymnasium ships its own double pendulum (inside the ``gymnasium`` wheel).
GYMNASIUM_XML = ("gymnasium", "envs/mujoco/assets/inverted_double_pendulum.xml")


def cart_double_pendulum_mjcf(
    system, timestep: float = 0.001, integrator: str = "RK4", damping=(0.0, 0.0, 0.0)
) -> str:
    """MJCF text for ``system`` (a ``CartDoublePendulum``); ``timestep`` in seconds.

    ``integrator`` is MuJoCo's name (``RK4``, ``Euler``: semi-implicit, ...); ``damping``
    the viscous damping of slider (N s/m), hinge 1 and hinge 2 (N m s/rad, hinge 2 on the
    rate relative to rod 1), as in ``swingup.plant.serial_chain_damping``.
    """
    if getattr(system, "gravity_typo", False):
        raise ConfigError(
            "the paper's printed gravity term is not a rigid-body model; MuJoCo can only "
            "simulate model.gravity_typo = false"
        )
    if not (math.isfinite(timestep) and timestep > 0):
        raise ConfigError(f"MuJoCo timestep must be a positive number of seconds, got {timestep}")
    b0, b1, b2 = (float(b) for b in damping)
    m0, m1, m2, L1, L2, g = (
        float(getattr(system, name)) for name in ("m0", "m1", "m2", "L1", "L2", "g")
    )

    def rod(m: float, L: float) -> str:
        across = m * L**2 / 12.0
        along = 1e-9 * across  # a thin rod; MuJoCo wants every principal inertia > 0
        inertia = f"{across!r} {across!r} {along!r}"
        return f'<inertial pos="0 0 {L / 2!r}" mass="{m!r}" diaginertia="{inertia}"/>'

    return f"""<mujoco model="swingup_cart_double_pendulum">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{timestep!r}" integrator="{integrator}" gravity="0 0 {-g!r}">
    <flag contact="disable"/>
  </option>
  <default>
    <joint armature="0" frictionloss="0" limited="false"/>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0" damping="{b0!r}"/>
      <inertial pos="0 0 0" mass="{m0!r}" diaginertia="1e-6 1e-6 1e-6"/>
      <geom type="box" size="0.1 0.05 0.03"/>
      <body name="rod1">
        <joint name="hinge1" type="hinge" axis="0 1 0" damping="{b1!r}"/>
        {rod(m1, L1)}
        <geom type="capsule" fromto="0 0 0 0 0 {L1!r}" size="0.01"/>
        <body name="rod2" pos="0 0 {L1!r}">
          <joint name="hinge2" type="hinge" axis="0 1 0" damping="{b2!r}"/>
          {rod(m2, L2)}
          <geom type="capsule" fromto="0 0 0 0 0 {L2!r}" size="0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="force" joint="slider" gear="1" ctrllimited="false"/>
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


def to_mujoco(x) -> tuple[np.ndarray, np.ndarray]:
    """swingup state (6,) -> MuJoCo (qpos, qvel), each (3,), second hinge relative."""
    p, pd, th1, th1d, th2, th2d = np.asarray(x, dtype=float)
    return np.array([p, th1, th2 - th1]), np.array([pd, th1d, th2d - th1d])


def from_mujoco(qpos, qvel) -> np.ndarray:
    """MuJoCo (qpos, qvel) -> swingup state (6,) with absolute angles."""
    qpos, qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
    return np.array([qpos[0], qvel[0], qpos[1], qvel[1], qpos[1] + qpos[2], qvel[1] + qvel[2]])
