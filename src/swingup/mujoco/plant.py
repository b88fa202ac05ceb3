"""A MuJoCo plant: ``step(x, u) -> x_next`` in swingup's state convention.

``MuJoCoPlant`` holds a compiled ``MjModel`` of a system's chain and its one actuator.
``step`` sets ``qpos, qvel`` from the swingup state (hinges relative, see
``swingup.mujoco.model``), sets ``ctrl = u / gear`` (MuJoCo clamps it
to a limited actuator's ``ctrlrange``), calls ``mj_step`` ``substeps`` times and converts
back.  MuJoCo is not JAX: ``step`` runs on the host through ``jax.pure_callback``, so the
plant drops into ``swingup.sim.simulate_timed`` (and even ``simulate``) unchanged, one
call at a time.  The plant is a static pytree (no leaves), so passing it to a jitted
function is allowed and never retraces for the same plant.

Two plants:

- ``MuJoCoPlant.from_system(system, dt, substeps)``: swingup's own mechanism, generated
  from any of its systems with ``links()`` (``chain_mjcf``).  With MuJoCo's RK4 at
  ``dt / substeps`` it integrates the same equations as ``Discretization(system, dt,
  "rk4", substeps)``.
- ``MuJoCoPlant.gymnasium(dt)``: Gymnasium's ``inverted_double_pendulum.xml`` as shipped
  (capsule rods, heavy cart, joint damping 0.05, rail limited to +-1 m, actuator gear 500
  with ctrl in [-1, 1], i.e. at most 500 N).  ``identified_system()`` maps it onto a
  ``CartDoublePendulum`` (masses from the compiled model, rod lengths from the geometry,
  g from the options) for a controller's internal model; damping, capsule inertia and
  the rail limit stay unmodelled.
"""

from __future__ import annotations

import math

import jax
import numpy as np

from swingup.errors import ConfigError
from swingup.mujoco.model import chain_mjcf, from_mujoco, gymnasium_mjcf, to_mujoco
from swingup.systems import CartDoublePendulum

#: swingup's integrator names -> MuJoCo's (MuJoCo's "Euler" is semi-implicit).
MUJOCO_INTEGRATORS = {"rk4": "RK4", "semi_implicit_euler": "Euler"}


def _mujoco():
    try:
        import mujoco
    except ModuleNotFoundError:
        raise ConfigError(
            "the MuJoCo plant needs mujoco; run `pip install 'swingup[mujoco]'`"
        ) from None
    return mujoco


class MuJoCoPlant:
    """Closed-loop plant backed by MuJoCo's integrator; ``dt`` seconds per ``step``, in the
    state convention of ``system`` (default: the cart double pendulum's)."""

    control_dim = 1

    def __init__(self, xml: str, dt: float, name: str = "mujoco", system=None):
        mujoco = _mujoco()
        self._mujoco = mujoco
        self.xml = xml
        self.name = name
        self.system = CartDoublePendulum() if system is None else system
        self.state_dim = self.system.state_dim
        self.model = mujoco.MjModel.from_xml_string(xml)
        joints = len(self.system.position_indices)
        if self.model.nq != joints or self.model.nv != joints or self.model.nu != 1:
            raise ConfigError(
                f"a {type(self.system).__name__} needs {joints} joints and 1 actuator; this "
                f"model has nq={self.model.nq}, nv={self.model.nv}, nu={self.model.nu}"
            )
        timestep = float(self.model.opt.timestep)
        substeps = round(dt / timestep)
        if not (math.isfinite(dt) and dt > 0) or abs(substeps * timestep - dt) > 1e-9 * dt:
            raise ConfigError(
                f"dt = {dt} s must be a whole multiple of the model's timestep {timestep} s"
            )
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.gear = float(self.model.actuator_gear[0, 0])
        limited = bool(self.model.actuator_ctrllimited[0])
        low, high = self.model.actuator_ctrlrange[0] if limited else (-math.inf, math.inf)
        #: the force range the plant can apply, in newtons
        self.force_range = (low * self.gear, high * self.gear)
        self.data = mujoco.MjData(self.model)

    @classmethod
    def from_system(
        cls,
        system,
        dt: float = 0.05,
        substeps: int = 10,
        integrator: str = "rk4",
        damping=None,
    ) -> MuJoCoPlant:
        """``system``'s mechanism with MuJoCo's ``integrator`` (``rk4`` or
        ``semi_implicit_euler``, MuJoCo's "Euler") at ``dt / substeps``; ``damping`` for
        each joint as in ``chain_mjcf`` (default none)."""
        if not isinstance(substeps, int) or substeps < 1:
            raise ConfigError(f"substeps must be a positive integer, got {substeps!r}")
        if integrator not in MUJOCO_INTEGRATORS:
            raise ConfigError(
                f"MuJoCo has no {integrator!r} integrator; use plant.integrator = "
                f"{' or '.join(repr(k) for k in MUJOCO_INTEGRATORS)}"
            )
        xml = chain_mjcf(system, dt / substeps, MUJOCO_INTEGRATORS[integrator], damping)
        return cls(xml, dt, name="mujoco", system=system)

    @classmethod
    def gymnasium(cls, dt: float = 0.05) -> MuJoCoPlant:
        """Gymnasium's ``inverted_double_pendulum.xml`` (its own RK4 at 0.01 s)."""
        return cls(gymnasium_mjcf(), dt, name="mujoco-gym")

    def identified_system(self):
        """A ``CartDoublePendulum`` with this model's masses, rod lengths and gravity.

        Rod i's length is the distance from its hinge to the next hinge (rod 1) or to
        twice its centre of mass (rod 2, whose far end has no joint).
        """
        mass = self.model.body_mass
        body_of = {self.model.jnt_bodyid[j]: j for j in range(self.model.njnt)}
        cart, rod1, rod2 = (int(b) for b in sorted(body_of))
        L1 = float(np.linalg.norm(self.model.body_pos[rod2]))
        L2 = 2.0 * float(np.linalg.norm(self.model.body_ipos[rod2]))
        return CartDoublePendulum(
            m0=float(mass[cart]),
            m1=float(mass[rod1]),
            m2=float(mass[rod2]),
            L1=L1,
            L2=L2,
            g=float(-self.model.opt.gravity[2]),
        )

    def step_numpy(self, x, u) -> np.ndarray:
        """One control interval on the host: ``x`` (n,), ``u`` (1,) -> (n,)."""
        data = self.data
        data.qpos[:], data.qvel[:] = to_mujoco(self.system, x)
        data.ctrl[0] = float(np.reshape(u, -1)[0]) / self.gear
        for _ in range(self.substeps):
            self._mujoco.mj_step(self.model, data)
        return from_mujoco(self.system, data.qpos, data.qvel)

    def step(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """``step_numpy`` as a JAX host callback (usable under ``jit``; sequential)."""
        x = jax.numpy.asarray(x, dtype=float)
        out = jax.ShapeDtypeStruct(x.shape, x.dtype)
        return jax.pure_callback(
            lambda x, u: self.step_numpy(x, u).astype(x.dtype),
            out,
            x,
            jax.numpy.asarray(u, dtype=float),
            vmap_method="sequential",
        )

    def __repr__(self) -> str:
        return f"MuJoCoPlant({self.name!r}, dt={self.dt}, substeps={self.substeps})"


jax.tree_util.register_static(MuJoCoPlant)


def mujoco_dynamics(plant_config, system, dt: float) -> MuJoCoPlant:
    """The MuJoCo plant that ``plant_config.engine`` names (``build_plant``'s hook)."""
    p = plant_config
    if p.engine == "mujoco-gym":
        changed = [
            name
            for name, value, default in (
                ("scale", p.scale, [1.0] * 5),
                ("friction_cart", [p.friction_cart], [0.0]),
                ("friction_joints", p.friction_joints, [0.0, 0.0]),
            )
            if list(value) != default
        ]
        if changed:
            raise ConfigError(
                f"plant.{changed[0]} does not apply to plant.engine = 'mujoco-gym' (its file "
                "sets masses and damping); use plant.engine = 'mujoco' instead"
            )
        return MuJoCoPlant.gymnasium(dt)
    damping = (p.friction_cart, *p.friction_joints) if system.base == "cart" else p.friction_joints
    return MuJoCoPlant.from_system(system, dt, p.substeps, p.integrator, tuple(damping))
