"""Residual cost terms: costs on any function of the state, composed with weights.

A term is a named residual ``r(x, u)`` (k,) (or ``r(x)``, a state-only term), a weight
``w`` (scalar or (k,)) and a norm rho applied entry by entry:

    c(x, u) = sum_i w_i rho(r_i(x, u)),
    rho(r) = r^2                                   (``"quadratic"``),
    rho(r) = 2 delta^2 (sqrt(1 + (r / delta)^2) - 1)   (``"pseudo_huber"``: r^2 for
             |r| << delta, 2 delta |r| for |r| >> delta, smooth everywhere).

Both norms have the same value, gradient and Hessian at r = 0, so the LQR at the target
does not depend on the choice.  A ``ResidualCost`` sums its terms: running cost
``stage(x, u) = sum_j c_j(x, u)`` over ``stage_terms``, terminal cost
``terminal(x) = sum_j c_j(x)`` over ``terminal_terms`` (state-only terms).  Its ``target``
x* and ``angle_indices`` are what ``swingup.costs.target_of`` / ``error_of``, the wrapping
costs (``EnergyShaped``, ``ValueTerminal``) and the LQR at the target
(``swingup.solvers.lqr_terminal``) read.  Weights (and ``delta``) are pytree leaves, so a
weight sweep never recompiles; names, residual functions and norms are static (numbers a
residual closes over are compile-time constants).

Ready-made residuals, for any system of ``swingup.systems`` (``points(x)`` the chain's
joints and tip, (k, 2) of (x, y); ``angle_indices``; ``task.goal`` the default x*):

- ``state_residual``:   e = x - x* (n,), angle entries wrapped to [-pi, pi);
- ``control_residual``: u (m,);
- ``tip_height_residual``: y_tip(x*) - y_tip(x) (1,), the tip's height below its height
  at the goal (upright: the top);
- ``link_cosine_residual``: (sin phi, cos phi - 1) / sqrt(2) (2,) with phi link j's angle
  from the upward vertical, (sin phi, cos phi) = (p_{j+1} - p_j) / |p_{j+1} - p_j| from
  consecutive ``points``: its square is ``1 - cos phi`` (zero upright, 2 hanging), and
  its Hessian at the top (phi^2 / 2) is not zero as that of ``(1 - cos phi)^2`` would be.
  For the acrobot, whose th2 is relative, link 1 gives phi = th1 + th2;
- ``wall_residual``:    max(0, |x_i - x*_i| - limit) (1,), zero inside the limit;
- ``energy_residual``:  E(x) - E(x*) (1,) with the system's ``energy``.

``TrackingCost``'s terms are special cases, with the quadratic norm: ``state`` is the
state residual with weight Q, ``control`` the control residual with weight R,
``angle_cos`` the link-cosine residual of a cart system's rod (its angles are absolute)
with the same weight, ``cart_wall`` the wall residual on x_0; its terminal cost is the
state residual (and the shaping terms) with the weights times ``terminal_scale``.
``EnergyShaped``'s term is the energy residual with weight ``weight``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from swingup.angles import state_error
from swingup.costs import check_nonnegative
from swingup.errors import ConfigError
from swingup.pytree import checked_dataclass, concrete

#: The norms a term may apply to its residual (module docstring).
NORMS = ("quadratic", "pseudo_huber")

_static = dict(static=True)


@checked_dataclass
@dataclass(frozen=True)
class ResidualTerm:
    """A named residual with a weight and a norm: ``residual(x)`` (state-only) or
    ``residual(x, u)`` (``uses_control``) returns () or (k,); ``weight`` scalar or (k,),
    ``delta`` (``"pseudo_huber"``'s scale) scalar or (k,), both >= 0 and > 0."""

    name: str = field(metadata=_static)
    residual: Callable = field(metadata=_static)
    weight: jax.Array | float = 1.0
    norm: str = field(default="quadratic", metadata=_static)
    delta: jax.Array | float = 1.0
    uses_control: bool = field(default=False, metadata=_static)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(
                f"a residual term's name must be a non-empty string, got {self.name!r}"
            )
        label = f"residual term {self.name!r}"
        if not callable(self.residual):
            raise ConfigError(
                f"{label}: residual must be a function r(x) (or r(x, u) with "
                f"uses_control=True), got {type(self.residual).__name__}"
            )
        if self.norm not in NORMS:
            raise ConfigError(f"{label}: unknown norm {self.norm!r}; choose one of {NORMS}")
        for name in ("weight", "delta"):
            if np.ndim(getattr(self, name)) > 1:
                raise ConfigError(
                    f"{label}: {name} must be a scalar or a vector (k,), got shape "
                    f"{np.shape(getattr(self, name))}"
                )
        check_nonnegative(label, weight=self.weight)
        delta = concrete(self.delta)
        if delta is not None and not np.all(np.isfinite(delta) & (delta > 0)):
            raise ConfigError(f"{label}: delta must be finite and > 0, got {delta.tolist()}")

    def evaluate(self, x: jax.Array, u: jax.Array | None = None) -> jax.Array:
        """The residual r, () or (k,), at ``x`` (n,) and ``u`` (m,)."""
        return self.residual(x, u) if self.uses_control else self.residual(x)

    def cost(self, x: jax.Array, u: jax.Array | None = None) -> jax.Array:
        """``sum_i w_i rho(r_i)`` (), the term's cost at ``x`` (n,) and ``u`` (m,)."""
        r = self.evaluate(x, u)
        if self.norm == "quadratic":
            rho = r**2
        else:
            delta = jnp.asarray(self.delta)
            rho = 2.0 * delta**2 * (jnp.sqrt(1.0 + (r / delta) ** 2) - 1.0)
        return jnp.sum(jnp.asarray(self.weight) * rho)

    def check_dimensions(self, n: int, m: int) -> None:
        """ConfigError unless the residual evaluates on a state (n,) and a control (m,) to
        () or (k,), and the weight and delta fit it (shapes only: ``jax.eval_shape``)."""
        label = f"residual term {self.name!r}"
        x, u = jax.ShapeDtypeStruct((n,), float), jax.ShapeDtypeStruct((m,), float)
        try:
            shape = jax.eval_shape(self.evaluate, x, u if self.uses_control else None).shape
        except Exception as error:  # the user's function: any failure is a wrong fit
            raise ConfigError(
                f"{label}: its residual fails on a state of {n} and a control of {m} entries: "
                f"{type(error).__name__}: {error}"
            ) from error
        if len(shape) > 1:
            raise ConfigError(f"{label}: its residual must return () or (k,), got {shape}")
        k = shape[0] if shape else 1
        for name in ("weight", "delta"):
            if np.shape(getattr(self, name)) not in ((), (k,)):
                raise ConfigError(
                    f"{label}: {name} must be a scalar or have shape ({k},) (one per residual "
                    f"entry), got {np.shape(getattr(self, name))}"
                )


@checked_dataclass
@dataclass(frozen=True)
class ResidualCost:
    """``stage(x, u)`` = the sum of ``stage_terms``' costs, ``terminal(x)`` = the sum of
    ``terminal_terms``' (state-only) costs; ``target`` (n,) the target x* (None: zero) and
    ``angle_indices`` its angle coordinates, for ``target_of`` / ``error_of`` and the LQR at
    the target (module docstring).  The residuals carry their own x* (the helpers'
    ``target``, default the system's goal): give the cost the same."""

    stage_terms: tuple[ResidualTerm, ...]
    terminal_terms: tuple[ResidualTerm, ...] = ()
    target: jax.Array | None = None
    angle_indices: tuple[int, ...] = field(default=(), metadata=_static)

    def __post_init__(self) -> None:
        for kind in ("stage_terms", "terminal_terms"):
            terms = getattr(self, kind)
            if isinstance(terms, ResidualTerm) or not isinstance(terms, Sequence):
                raise ConfigError(f"ResidualCost {kind} must be a list of ResidualTerm")
            terms = tuple(terms)
            for term in terms:
                if not isinstance(term, ResidualTerm):
                    raise ConfigError(
                        f"ResidualCost {kind} must be ResidualTerms, got {type(term).__name__}"
                    )
            names = [term.name for term in terms]
            repeated = sorted({name for name in names if names.count(name) > 1})
            if repeated:
                raise ConfigError(f"ResidualCost {kind} repeat the names {repeated}")
            object.__setattr__(self, kind, terms)
        for term in self.terminal_terms:
            if term.uses_control:
                raise ConfigError(
                    f"residual term {term.name!r} uses the control: a terminal term is r(x)"
                )
        object.__setattr__(self, "angle_indices", tuple(int(i) for i in self.angle_indices))

    @classmethod
    def for_system(cls, system, stage_terms, terminal_terms=(), target=None) -> ResidualCost:
        """The cost with ``system``'s goal (``task.goal``; ``target`` (n,) if given) and
        angle coordinates."""
        return cls(stage_terms, terminal_terms, _goal(system, target), tuple(system.angle_indices))

    def check_dimensions(self, n: int, m: int) -> None:
        """ConfigError unless the cost fits states of ``n`` and controls of ``m`` entries
        (``Problem`` calls it); each term checks its residual's and weight's shapes."""
        if not all(0 <= i < n for i in self.angle_indices):
            raise ConfigError(
                f"ResidualCost angle_indices {self.angle_indices} do not index a state of {n} "
                "entries"
            )
        if self.target is not None and np.shape(self.target) != (n,):
            raise ConfigError(
                f"ResidualCost target must have shape ({n},), got {np.shape(self.target)}"
            )
        for term in (*self.stage_terms, *self.terminal_terms):
            term.check_dimensions(n, m)

    def terms(self, x: jax.Array, u: jax.Array | None) -> dict[str, jax.Array]:
        """Each running term's cost by name; ``u=None``: each terminal term's."""
        terms = self.terminal_terms if u is None else self.stage_terms
        return {term.name: term.cost(x, u) for term in terms}

    def stage(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """Running cost l(x, u) ()."""
        return sum(self.terms(x, u).values(), jnp.zeros((), x.dtype))

    def terminal(self, x: jax.Array) -> jax.Array:
        """Terminal cost l_N(x) ()."""
        return sum(self.terms(x, None).values(), jnp.zeros((), x.dtype))


def _goal(system, target) -> jax.Array:
    """``target`` (n,), else the system's ``task.goal``, else zero, as a float array."""
    if target is not None:
        return jnp.asarray(target, dtype=float)
    task = getattr(system, "task", None)
    return jnp.asarray(task.goal if task is not None else np.zeros(system.state_dim), float)


def state_residual(system, weight=1.0, target=None, name: str = "state", **norm) -> ResidualTerm:
    """``x - x*`` (n,), ``system``'s angle entries wrapped; ``weight`` e.g. Q (n,).
    ``norm``: ``ResidualTerm``'s ``norm`` and ``delta``."""
    goal, angles = _goal(system, target), tuple(system.angle_indices)
    return ResidualTerm(name, lambda x: state_error(x, goal, angles), weight, **norm)


def control_residual(weight=1.0, name: str = "control", **norm) -> ResidualTerm:
    """``u`` (m,) (a scalar control as (1,)); ``weight`` e.g. R (m,)."""
    return ResidualTerm(name, lambda x, u: jnp.reshape(u, (-1,)), weight, uses_control=True, **norm)


def tip_height_residual(
    system, weight=1.0, target=None, name: str = "tip_height", **norm
) -> ResidualTerm:
    """``y_tip(x*) - y_tip(x)`` (1,): how far the chain's tip (``points(x)[-1]``) is below
    its height at the goal."""
    top = system.points(_goal(system, target))[-1, 1]
    return ResidualTerm(name, lambda x: top - system.points(x)[-1:, 1], weight, **norm)


def link_cosine_residual(
    system, link: int, weight=1.0, name: str | None = None, **norm
) -> ResidualTerm:
    """``(sin phi, cos phi - 1) / sqrt(2)`` (2,) with phi the angle of link ``link`` (0:
    the first, from ``points(x)[link]`` to ``points(x)[link + 1]``) from the upward
    vertical: its quadratic cost is ``weight (1 - cos phi)``."""
    count = system.points(_goal(system, None)).shape[0] - 1
    if not 0 <= link < count:
        raise ConfigError(f"link_cosine_residual link {link} is not one of the {count} links")

    def residual(x):
        points = system.points(x)
        dx, dy = points[link + 1] - points[link]
        length = jnp.sqrt(dx**2 + dy**2)
        return jnp.stack([dx / length, dy / length - 1.0]) / np.sqrt(2.0)

    return ResidualTerm(name or f"link{link}_cosine", residual, weight, **norm)


def wall_residual(
    system, index: int, limit, weight=1.0, target=None, name: str | None = None, **norm
) -> ResidualTerm:
    """``max(0, |x_i - x*_i| - limit)`` (1,) for ``i = index``: zero within ``limit`` of
    the goal, the overshoot beyond it."""
    if not 0 <= index < system.state_dim:
        raise ConfigError(
            f"wall_residual index {index} does not index a state of {system.state_dim} entries"
        )
    center = _goal(system, target)[index]
    return ResidualTerm(
        name or f"wall{index}",
        lambda x: jax.nn.relu(jnp.abs(x[index : index + 1] - center) - limit),
        weight,
        **norm,
    )


def energy_residual(system, weight=1.0, target=None, name: str = "energy", **norm) -> ResidualTerm:
    """``E(x) - E(x*)`` (1,) with ``system.energy``."""
    if not hasattr(system, "energy"):
        raise ConfigError("energy_residual needs a system with an energy(x) method")
    goal_energy = system.energy(_goal(system, target))
    return ResidualTerm(
        name, lambda x: jnp.reshape(system.energy(x) - goal_energy, (1,)), weight, **norm
    )
