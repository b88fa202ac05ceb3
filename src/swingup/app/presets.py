"""Named presets.

- ``paper``: the paper authors' pendulum and settings, kept exactly (PAPER.md): m0 = 1,
  m1 = m2 = 0.1 kg, L1 = L2 = 0.5 m; semi-implicit Euler at dt = 0.05 s for both the
  model and the plant; Q = diag(50, 200, 1000, 130, 1000, 130), R = 0.3, terminal scale
  10; horizon 10; DDP at most 50 iterations from a random initial control sequence
  (uniform in [-1, 1] N, the paper's Algorithm 1), warm-started by shifting afterwards;
  MPPI K = 100, sigma = 80 N, lambda = 0.1; no force limit.
- ``bogdanov``: the heavier parameter set of Bogdanov (2004), m0 = 1.5, m1 = 0.5,
  m2 = 0.75 kg, L1 = 0.5, L2 = 0.75 m, RK4 at dt = 0.05 s; otherwise as ``paper``.
- ``default``: our recommendation for the paper's pendulum, see ``default()``.
- ``gymnasium``: Gymnasium's MuJoCo ``inverted_double_pendulum.xml`` as the plant, our
  model identified to it, see ``gymnasium()``.
- one preset per other named system, by the system's name (``cart-pole``,
  ``cart-triple-pendulum``, ``acrobot``, ``pendubot``, ``pendulum``):
  ``swingup.app.system_presets``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from swingup.app.config import (
    DEFAULT_SYSTEM,
    Config,
    CostConfig,
    DDPConfig,
    ModelConfig,
    MPPIConfig,
    PlantConfig,
)
from swingup.app.system_presets import SYSTEM_PRESETS
from swingup.errors import ConfigError
from swingup.systems import named_system


def paper() -> Config:
    return Config(
        preset="paper",
        model=ModelConfig(integrator="semi_implicit_euler"),
        plant=PlantConfig(integrator="semi_implicit_euler"),
    )


def bogdanov() -> Config:
    return Config(
        preset="bogdanov",
        model=ModelConfig(m0=1.5, m1=0.5, m2=0.75, L1=0.5, L2=0.75, integrator="rk4"),
        plant=PlantConfig(integrator="rk4"),
    )


def default() -> Config:
    """Recommended settings for the paper's pendulum against an accurate plant.

    - Plant: RK4 with 10 substeps (5 ms), an accurate stand-in for the continuous system.
    - Model: RK4 with 2 substeps per 50 ms control step.  One RK4 step of 50 ms is fine
      near upright, but during a swing the rods can reach 30 rad/s, where a single step
      is no longer a usable model (omega dt ~ 1.5) and long rollouts blow up; two
      substeps cost 2x in derivatives and removed every such failure in our sweeps.
    - Horizon 40 steps (2 s): long enough to plan the swing and bring the cart back, which
      the paper's 0.5 s horizon cannot (its cart ends metres away).
    - Force limit 30 N: swing-ups planned over 2 s peak at the limit briefly; box-DDP
      respects it exactly and MPPI's samples are projected onto it.
    - Cost: angles through the smooth feature 2000 (1 - cos(th)) per rod (about
      1000 th^2 near the top, like the paper's weight, but without the kink of the
      wrapped square at the hanging state, which traps Newton methods), cart position 50,
      rates 20, R = 0.05, terminal scale 10.
    - DDP/iLQR: warm start by shifting the previous plan *and* its feedback gains (the
      first rollout follows u = u_prev + K (x - x_prev)), at most 20 iterations per step
      (a warm step needs 2-5), and a small random initial plan (uniform +-1 N) at step 0:
      exactly at the hanging equilibrium with zero controls the gradient vanishes by
      symmetry and the solver would never leave it.  Full DDP's tensor term is the
      batched F_zz: with RK4 x 2 the in-sweep Hessian makes the median step faster
      (1.4 against 2.2-2.3 ms) but compiles 2 s longer (6.0 against
      3.5-3.8 s), 2 ms is far inside the 50 ms control period, and the robustness
      sweeps were run with the batched tensor (``--set ddp.tensor=in_sweep`` for the
      faster step).
    - MPPI (what FINDINGS.md and our sweeps found to work): a 0.75 s horizon whose
      terminal cost is the Riccati value of the LQR at the top (a long sampled open-loop
      plan cannot even balance: the fast pole ~10 rad/s makes it too noisy); an energy
      shaping term 1000 (E - E*)^2 to guide the swing; 256 time-correlated samples
      (beta = 0.8), sigma = 8 N shrinking by half over 3 refinements, the nominal always a
      sample, temperature relative to the spread of sample costs; the LQR takes over
      inside its region and hands back to MPPI when the error grows.  The region is
      dx_r^T P dx_r < 500 with dx_r the error whose cart position and speed are clipped
      to 0.2 m and 0.3 m/s: the LQR tolerates large cart errors, but the quadratic level
      would otherwise keep it from taking over, and MPPI's short horizon brings a far cart
      back badly.  MPPI's own model takes one RK4 step per 50 ms (over 0.75 s that is
      accurate enough, and it halves the rollouts, which are all of MPPI's cost).
      Measured on the sweep's first 60 random starts: 59/60 successes against 55/60 with
      the earlier choice (value and LQR seeing the cart error clipped to 0.4 m, 2 substeps);
      benchmarks/ROBUSTNESS.md.
    """
    return Config(
        preset="default",
        horizon=40,
        u_max=30.0,
        steps=200,
        model=ModelConfig(integrator="rk4", substeps=2),
        plant=PlantConfig(integrator="rk4", substeps=10),
        cost=CostConfig(
            Q=[50.0, 20.0, 0.0, 20.0, 0.0, 20.0],
            R=0.05,
            terminal_scale=10.0,
            angle_cos=[2000.0, 2000.0],
        ),
        ddp=DDPConfig(max_iterations=20, init_scale=1.0, tensor="batched"),
        mppi=MPPIConfig(
            horizon=15,
            samples=256,
            iterations=3,
            sigma=8.0,
            sigma_decay=0.5,
            noise_smoothing=0.8,
            keep_nominal=True,
            relative_temperature=True,
            temperature=0.003,
            control_cost=0.0,
            cost_terminal_weight=0.0,
            value_weight=1.0,
            handover=True,
            handover_level=500.0,
            energy_weight=1000.0,
            region_limit=[0.2, 0.3, math.inf, math.inf, math.inf, math.inf],
            model_substeps=1,
        ),
    )


def _capsule_mass(radius: float, half_length: float, density: float = 1000.0) -> float:
    """Mass [kg] of a capsule geom, as MuJoCo computes it (cylinder + two hemispheres)."""
    return density * (math.pi * radius**2 * 2 * half_length + 4 / 3 * math.pi * radius**3)


def gymnasium() -> Config:
    """The ``default`` recipe against Gymnasium's ``inverted_double_pendulum.xml`` in MuJoCo
    (``plant.engine = "mujoco-gym"``, needs ``swingup[mujoco]`` and ``gymnasium``).

    The controller's model is identified from that file (``MuJoCoPlant.identified_system``):
    cart capsule r = 0.1, half-length 0.1 -> m0 = 10.47 kg; poles r = 0.045, half-length
    0.3 -> m1 = m2 = 4.20 kg; rods 0.6 m (hinge to hinge, centre of mass at 0.3 m); density
    1000.  Left unmodelled: joint damping 0.05, the capsules' inertia (23 % above m L^2/12)
    and the rail, a joint limit at +-1 m.  The actuator (gear 500, ctrl in [-1, 1]) gives
    |u| <= 500 N; a cart wall cost beyond 0.7 m keeps the cart off the rail's ends.  iLQR
    is the controller: from hanging it swings up by step 70 and holds, with the cart back
    near 0 (DDP holds too, from step 171, its cart 0.57 m out; MPPI with the
    ``default`` sampling, sized for a 1.2 kg pendulum, does not swing this 19 kg one up).
    """
    config = default()
    config.preset = "gymnasium"
    config.controller = "ilqr"
    config.u_max = 500.0
    pole = _capsule_mass(0.045, 0.3)
    config.model = ModelConfig(
        m0=_capsule_mass(0.1, 0.1), m1=pole, m2=pole, L1=0.6, L2=0.6, integrator="rk4", substeps=2
    )
    config.plant = PlantConfig(engine="mujoco-gym")
    config.cost.cart_wall = 1e5
    config.cost.cart_limit = 0.7
    return config


PRESETS: dict[str, Callable[[], Config]] = {
    "default": default,
    "paper": paper,
    "bogdanov": bogdanov,
    "gymnasium": gymnasium,
    **SYSTEM_PRESETS,
}


def get_preset(name: str) -> Config:
    """A fresh Config for preset ``name``."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]()


def system_preset(system: str) -> str:
    """The name of the named system's recommended preset (``default`` for the cart double
    pendulum, the system's own name for the others)."""
    named_system(system)  # an unknown name: the list of systems
    return "default" if system == DEFAULT_SYSTEM else system
