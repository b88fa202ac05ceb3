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
"""

from __future__ import annotations

from collections.abc import Callable

from swingup.config import Config, CostConfig, DDPConfig, ModelConfig, MPPIConfig, PlantConfig
from swingup.errors import ConfigError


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

    - Plant: RK4 with 10 substeps (5 ms), an accurate stand-in for the continuous system;
      the controller's model stays one RK4 step of 50 ms (cheap, and accurate enough).
    - Horizon 40 steps (2 s): long enough to plan the swing and bring the cart back, which
      the paper's 0.5 s horizon cannot (its cart ends metres away).
    - Force limit 30 N: the swing-up needs ~20 N peaks when planned over 2 s; the limit keeps
      MPPI's samples and the plant realistic, and box-DDP respects it exactly.
    - Cost: the paper's weights plus smooth (1 - cos) angle features, which remove the kink
      of the wrapped-angle square at the hanging state, and a softer cart-velocity weight.
    - DDP/iLQR: warm start by shifting, from zero controls at step 0 (deterministic), 20
      iterations at most per step (warm steps need ~2-5).
    - MPPI: 256 samples, sigma = 8 N, time-correlated noise, nominal kept as a sample,
      temperature relative to the spread of the sample costs, 3 refinement iterations with
      shrinking sigma.
    """
    return Config(
        preset="default",
        horizon=40,
        u_max=30.0,
        steps=200,
        model=ModelConfig(integrator="rk4"),
        plant=PlantConfig(integrator="rk4", substeps=10),
        cost=CostConfig(
            Q=[50.0, 20.0, 200.0, 5.0, 200.0, 5.0],
            R=0.01,
            terminal_scale=10.0,
            angle_cos=[200.0, 200.0],
        ),
        ddp=DDPConfig(max_iterations=20, init_scale=0.0),
        mppi=MPPIConfig(
            samples=256,
            sigma=8.0,
            temperature=0.1,
            iterations=3,
            keep_nominal=True,
            relative_temperature=True,
            noise_smoothing=0.8,
            sigma_decay=0.5,
        ),
    )


PRESETS: dict[str, Callable[[], Config]] = {
    "default": default,
    "paper": paper,
    "bogdanov": bogdanov,
}


def get_preset(name: str) -> Config:
    """A fresh Config for preset ``name``."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]()
