"""Differential dynamic programming (DDP) and iLQR, with box control limits.

Notation (paper section II.C): nominal trajectory ``xs`` (H+1, n), ``us`` (H, m); local
expansion of the action-value function around knot k, with z = (x, u) and V' the value at
k+1 (paper eq. 10):

    Q_x  = l_x  + F_x^T V'_x                 Q_u  = l_u  + F_u^T V'_x
    Q_xx = l_xx + F_x^T V'_xx F_x + V'_x . F_xx
    Q_uu = l_uu + F_u^T V'_xx F_u + V'_x . F_uu
    Q_ux = l_ux + F_u^T V'_xx F_x + V'_x . F_ux

The tensor terms ``V'_x . F_zz`` make this full second-order DDP; ``second_order=False``
drops them (Gauss-Newton, i.e. iLQR, what the paper authors' code ran).  Two ways to get
them (``DDPSettings.tensor``):

- ``"in_sweep"`` (default): at each knot, inside the sequential sweep, the Hessian of the
  scalar z -> V'_x . F(z) by forward-over-reverse autodiff: n+m tangents of
  (F(z), F_z^T V'_x), one reverse pass.  The tangents of F(z) are the columns of F_z, so
  the same pass gives the knot's Jacobians and the sweep needs no separate ones.  With
  the solve compiled as one kernel this is the cheaper one (DDP `paper` warm step 0.22 ->
  0.09 ms, H = 50 0.72 -> 0.23 ms; the shared pass another ~10 % at H = 10).
- ``"batched"``: the whole tensor F_zz (H, n, n+m, n+m) for all knots at once by
  forward-over-forward autodiff outside the sweep (the (n+m)(n+m+1)/2 pairs of
  directions, through the substeps by the chain rule: ``swingup.solvers.derivatives``),
  contracted with V'_x inside it.  More arithmetic, but a smaller program: for an
  expensive model it compiles much faster (the `default` preset's RK4 with 2 substeps:
  7.6 s against 16 s, for 3.0 against 1.5 ms per step; with RK4 differentiated through
  its stage loop, 3.5-3.8 s against 6.0 s for 2.2-2.3 against 1.4 ms).

Regularisation (paper eq. 12; schedule of Tassa, Erez & Todorov 2012): mu1 is added to
V'_xx inside Q_uu and Q_ux, mu2 to Q_uu.  Both grow by the factor Delta when Q_uu is not
positive definite or the line search fails, and shrink after an accepted step.

Gains (paper eq. 9) with limits |u| <= u_max (Tassa, Mansard & Todorov 2014):
``k = argmin_{lo <= k <= hi} 1/2 k^T Q_uu k + Q_u^T k`` by projected Newton, with
lo = -u_max - u, hi = u_max - u; ``K = -Q_uu,ff^-1 Q_ux,f`` on the free inputs and zero
on the clamped ones.  Value update (paper eq. 13):

    V_x  = Q_x  + K^T Q_uu k + K^T Q_u + Q_ux^T k
    V_xx = Q_xx + K^T Q_uu K + K^T Q_ux + Q_ux^T K

Forward pass: u = clip(u_bar + alpha k + K (x - x_bar)); alpha backtracks by
``line_search_factor`` until the actual decrease is at least ``accept_ratio`` times the
expected one, dV(alpha) = alpha sum k^T Q_u + alpha^2/2 sum k^T Q_uu k.

Everything runs inside one ``lax.while_loop`` (iterations) with ``lax.scan`` over the
horizon, so a solve is a single compiled call; the result has a fixed shape.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from swingup.errors import ConfigError
from swingup.problem import Problem
from swingup.pytree import check_fields, checked_dataclass, concrete, one_of, positive_int
from swingup.solvers.box_qp import box_qp
from swingup.solvers.derivatives import step_derivatives
from swingup.solvers.small_linalg import mm
from swingup.solvers.small_linalg import solve as small_solve
from swingup.status import Status
from swingup.systems.storing import batched_derivatives

TENSOR_METHODS = ("in_sweep", "batched")

#: XLA passes a compiled DDP/iLQR MPC step is built without (``swingup.control.realtime``).
#: ``reshape-mover`` sinks reshapes past elementwise operations, one operation per round
#: of XLA's simplification pipeline.  Full DDP's in-sweep Hessian's tangents are full of
#: them (each ``x[i]`` of a batch of tangents is a slice and a reshape), so the pipeline
#: ran to its 25-round cap and 11 more rounds after scatter expansion: 0.8 of the 1.1 s of
#: HLO passes of DDP `paper`'s step, for a step no faster.  For iLQR (the same controller
#: class) it made no measurable difference either way.
XLA_DISABLED_PASSES = ("reshape-mover",)

#: Backward passes an iteration tries at most.  Validated settings reach mu_max long
#: before (the default schedule in 10 raises); the cap keeps traced settings, which are
#: not checked, from looping for ever.
MAX_BACKWARD_TRIES = 100


@checked_dataclass
@dataclass(frozen=True)
class DDPSettings:
    """Solver settings; the static ones (shapes, flags) are marked, the rest are data.

    A count or a name declares its rule on its field (``metadata=dict(check=...)``,
    ``swingup.pytree.check_fields``); the data fields' ranges and ``mu_min < mu_max`` are
    checked below, on concrete values only.  The fields, in this order, are also the
    ``[ddp]`` table of ``swingup.app``'s config (all but ``second_order``, which the
    controller's name sets), with these rules and defaults.
    """

    max_iterations: int = field(default=50, metadata=dict(static=True, check=positive_int))
    second_order: bool = field(default=True, metadata=dict(static=True))
    tolerance: float = 1e-6
    line_search_factor: float = 0.5
    line_search_steps: int = field(default=10, metadata=dict(static=True, check=positive_int))
    accept_ratio: float = 1e-4
    mu_min: float = 1e-6
    mu_max: float = 1e10
    mu_factor: float = 2.0
    tensor: str = field(
        default="in_sweep", metadata=dict(static=True, check=one_of(*TENSOR_METHODS))
    )

    def __post_init__(self) -> None:
        check_fields(self, "DDP")
        rules = {
            "tolerance": (lambda v: v >= 0, ">= 0"),
            "line_search_factor": (lambda v: (0 < v) & (v < 1), "in (0, 1)"),
            "accept_ratio": (lambda v: v >= 0, ">= 0"),
            "mu_min": (lambda v: v > 0, "> 0"),
            "mu_max": (lambda v: v > 0, "> 0"),
            "mu_factor": (lambda v: v > 1, "> 1 (the regularisation must grow)"),
        }
        for name, (ok, rule) in rules.items():
            value = concrete(getattr(self, name))
            if value is not None and not np.all(np.isfinite(value) & ok(value)):
                raise ConfigError(f"DDP {name} must be finite and {rule}, got {value.tolist()}")
        low, high = concrete(self.mu_min), concrete(self.mu_max)
        if low is not None and high is not None and not np.all(low < high):
            raise ConfigError(f"DDP mu_min ({low.tolist()}) must be below mu_max ({high.tolist()})")


class Regularization(NamedTuple):
    """mu1 (on V_xx), mu2 (on Q_uu) and the schedule's running factor Delta."""

    mu1: jax.Array
    mu2: jax.Array
    delta: jax.Array

    @staticmethod
    def init(mu1: float = 0.0, mu2: float = 0.0) -> Regularization:
        return Regularization(jnp.asarray(mu1, float), jnp.asarray(mu2, float), jnp.asarray(1.0))

    def increase(self, s: DDPSettings) -> Regularization:
        delta = jnp.maximum(s.mu_factor, self.delta * s.mu_factor)
        return Regularization(
            jnp.maximum(s.mu_min, self.mu1 * delta), jnp.maximum(s.mu_min, self.mu2 * delta), delta
        )

    def decrease(self, s: DDPSettings) -> Regularization:
        delta = jnp.minimum(1.0 / s.mu_factor, self.delta / s.mu_factor)

        def shrink(mu):
            return jnp.where(mu * delta > s.mu_min, mu * delta, 0.0)

        return Regularization(shrink(self.mu1), shrink(self.mu2), delta)

    def exhausted(self, s: DDPSettings) -> jax.Array:
        return jnp.maximum(self.mu1, self.mu2) > s.mu_max


class History(NamedTuple):
    """Per-iteration log, shape (max_iterations,) each; NaN where no iteration ran."""

    cost: jax.Array
    step_size: jax.Array
    mu1: jax.Array
    mu2: jax.Array
    expected_decrease: jax.Array
    actual_decrease: jax.Array
    newton: jax.Array  # 1 where the pass used the exact second-order terms, 0 if Gauss-Newton

    @staticmethod
    def empty(n: int) -> History:
        return History(*(jnp.full(n, jnp.nan) for _ in History._fields))


class Solution(NamedTuple):
    """Fixed-shape result of a DDP/iLQR solve."""

    xs: jax.Array  # (H+1, n) states of the returned plan
    us: jax.Array  # (H, m) controls of the returned plan
    k: jax.Array  # (H, m) feedforward terms of the last backward pass
    K: jax.Array  # (H, m, n) feedback gains: u = us + K (x - xs)
    cost: jax.Array  # () cost of the returned plan
    iterations: jax.Array  # () iterations run
    status: jax.Array  # () a Status value
    regularization: Regularization  # at the end: warm-starts the next MPC solve
    history: History


class _Derivatives(NamedTuple):
    f_x: jax.Array | None  # (H, n, n); None: computed in the sweep ("in_sweep" DDP)
    f_u: jax.Array | None  # (H, n, m)
    l_x: jax.Array  # (H, n)
    l_u: jax.Array  # (H, m)
    l_xx: jax.Array  # (H, n, n)
    l_uu: jax.Array  # (H, m, m)
    l_ux: jax.Array  # (H, m, n)
    lN_x: jax.Array  # (n,)
    lN_xx: jax.Array  # (n, n)
    f_zz: jax.Array | None  # (H, n, n+m, n+m) second derivatives of F ("batched" DDP only)


def _split(z: jax.Array, n: int) -> tuple[jax.Array, jax.Array]:
    return z[:n], z[n:]


def linearize(
    problem: Problem, xs: jax.Array, us: jax.Array, tensor: bool = False, jacobians: bool = True
) -> _Derivatives:
    """Second-order expansions of the cost along (xs, us) and derivatives of F (first
    order if ``jacobians``, the tensor F_zz if ``tensor``), all knots at once (``vmap``).
    With ``tensor`` the Jacobians come from F_zz's pass (``step_derivatives``)."""
    n = problem.state_dim

    def step_z(z):
        return problem.dynamics.step(*_split(z, n))

    def stage_z(z):
        return problem.cost.stage(*_split(z, n))

    zs = jnp.concatenate([xs[:-1], us], axis=1)
    if tensor:
        f_z, f_zz = step_derivatives(problem.dynamics, xs[:-1], us)
        f_z = f_z if jacobians else None
    else:
        with batched_derivatives():  # the model's shared terms stored (systems.storing)
            f_zz, f_z = None, jax.vmap(jax.jacfwd(step_z))(zs) if jacobians else None
    l_z = jax.vmap(jax.grad(stage_z))(zs)
    l_zz = jax.vmap(jax.hessian(stage_z))(zs)
    return _Derivatives(
        f_x=None if f_z is None else f_z[:, :, :n],
        f_u=None if f_z is None else f_z[:, :, n:],
        l_x=l_z[:, :n],
        l_u=l_z[:, n:],
        l_xx=l_zz[:, :n, :n],
        l_uu=l_zz[:, n:, n:],
        l_ux=l_zz[:, n:, :n],
        lN_x=jax.grad(problem.cost.terminal)(xs[-1]),
        lN_xx=jax.hessian(problem.cost.terminal)(xs[-1]),
        f_zz=f_zz,
    )


def linearize_for(
    problem: Problem, xs: jax.Array, us: jax.Array, settings: DDPSettings
) -> _Derivatives:
    """``linearize`` as ``solve`` needs it under ``settings``: with F_zz for ``"batched"``
    full DDP, without Jacobians for ``"in_sweep"`` full DDP (its sweep makes them)."""
    second = settings.second_order
    return linearize(
        problem,
        xs,
        us,
        second and settings.tensor == "batched",
        not (second and settings.tensor == "in_sweep"),
    )


class _Backward(NamedTuple):
    k: jax.Array
    K: jax.Array
    dV1: jax.Array  # sum k^T Q_u
    dV2: jax.Array  # sum 1/2 k^T Q_uu k
    ok: jax.Array  # Q_uu positive definite at every knot, all finite


def backward_pass(
    problem: Problem,
    xs: jax.Array,
    us: jax.Array,
    d: _Derivatives,
    reg: Regularization,
    second_order: bool,
    tensor_weight: jax.Array | float = 1.0,
) -> _Backward:
    """Riccati-like sweep from k = H-1 down to 0 (paper eqs. 9, 10, 12, 13).

    ``second_order`` (static) includes the tensor terms, scaled by ``tensor_weight``
    (traced: 1 for full DDP, 0 for a Gauss-Newton pass without recompiling); from
    ``d.f_zz`` when it was computed, else as the Hessian of z -> V'_x . F(z) at the knot,
    which also gives the knot's Jacobians when ``d`` has none.
    """
    n, m = problem.state_dim, problem.control_dim
    eye_m = jnp.eye(m)
    in_sweep = d.f_x is None or (second_order and d.f_zz is None)

    def value_and_gradient(z, V_x):
        f, pullback = jax.vjp(lambda z: problem.dynamics.step(*_split(z, n)), z)
        return f, pullback(V_x)[0]

    def knot(carry, inputs):
        V_x, V_xx, dV1, dV2, ok = carry
        x, u, f_x, f_u, l_x, l_u, l_xx, l_uu, l_ux, f_zz = inputs
        if in_sweep:  # columns of F_z and of the Hessian of V'_x . F: one pass
            f_z, T = jax.jacfwd(value_and_gradient)(jnp.concatenate([x, u]), V_x)
            if f_x is None:
                f_x, f_u = f_z[:, :n], f_z[:, n:]
        Vxx_fx, Vxx_fu = mm(V_xx, f_x), mm(V_xx, f_u)
        Q_x = l_x + mm(V_x, f_x)
        Q_u = l_u + mm(V_x, f_u)
        Q_xx = l_xx + mm(f_x.T, Vxx_fx)
        Q_uu = l_uu + mm(f_u.T, Vxx_fu)
        Q_ux = l_ux + mm(f_u.T, Vxx_fx)
        Q_uu_reg = Q_uu + reg.mu1 * mm(f_u.T, f_u) + reg.mu2 * eye_m
        Q_ux_reg = Q_ux + reg.mu1 * mm(f_u.T, f_x)
        if second_order:
            if not in_sweep:
                T = jnp.sum(V_x[:, None, None] * f_zz, axis=0)  # fused, no dot
            T = tensor_weight * T
            Q_xx = Q_xx + T[:n, :n]
            Q_uu = Q_uu + T[n:, n:]
            Q_ux = Q_ux + T[n:, :n]
            Q_uu_reg = Q_uu_reg + T[n:, n:]
            Q_ux_reg = Q_ux_reg + T[n:, :n]
        Q_uu_reg = 0.5 * (Q_uu_reg + Q_uu_reg.T)
        k, free, pd = box_qp(Q_uu_reg, Q_u, -problem.bound - u, problem.bound - u)
        H_free = jnp.where(free[:, None] & free[None, :], Q_uu_reg, eye_m)
        K = -small_solve(H_free, jnp.where(free[:, None], Q_ux_reg, 0.0))
        Quu_K, Quu_k = mm(Q_uu, K), mm(Q_uu, k)
        V_x = Q_x + mm(K.T, Quu_k) + mm(K.T, Q_u) + mm(Q_ux.T, k)
        V_xx = Q_xx + mm(K.T, Quu_K) + mm(K.T, Q_ux) + mm(Q_ux.T, K)
        V_xx = 0.5 * (V_xx + V_xx.T)
        finite = jnp.all(jnp.isfinite(V_xx)) & jnp.all(jnp.isfinite(k)) & jnp.all(jnp.isfinite(K))
        carry = (V_x, V_xx, dV1 + mm(k, Q_u), dV2 + 0.5 * mm(k, Quu_k), ok & pd & finite)
        return carry, (k, K)

    init = (d.lN_x, d.lN_xx, jnp.zeros(()), jnp.zeros(()), jnp.array(True))
    f_zz = d.f_zz if second_order and d.f_zz is not None else jnp.zeros((problem.horizon, 0))
    inputs = (xs[:-1], us, d.f_x, d.f_u, d.l_x, d.l_u, d.l_xx, d.l_uu, d.l_ux, f_zz)
    (_, _, dV1, dV2, ok), (k, K) = jax.lax.scan(knot, init, inputs, reverse=True)
    return _Backward(k, K, dV1, dV2, ok)


def forward_pass(problem: Problem, x0, xs, us, k, K, alpha, feedback=True):
    """Closed-loop rollout u = clip(u_bar + alpha k + K (x - x_bar)); returns (xs, us, J).
    With ``feedback`` False (traced or not) the feedback term is dropped, not multiplied
    by zero: the open-loop replay u = clip(u_bar + alpha k) never reads x_bar, which may
    hold NaN."""

    def step(x, inputs):
        x_bar, u_bar, k_t, K_t = inputs
        correction = mm(K_t, x - x_bar)
        if feedback is not True:  # a traced switch (the warm start's two trips)
            correction = jnp.where(feedback, correction, 0.0)
        u = problem.clip(u_bar + alpha * k_t + correction)
        return problem.dynamics.step(x, u), (x, u)

    x_last, (xs_new, us_new) = jax.lax.scan(step, x0, (xs[:-1], us, k, K))
    xs_new = jnp.concatenate([xs_new, x_last[None]])
    return xs_new, us_new, problem.total_cost(xs_new, us_new)


class _Loop(NamedTuple):
    xs: jax.Array
    us: jax.Array
    k: jax.Array
    K: jax.Array
    cost: jax.Array
    reg: Regularization
    iteration: jax.Array
    status: jax.Array
    history: History


def solve(
    problem: Problem,
    x0: jax.Array,
    us_init: jax.Array,
    settings: DDPSettings = DDPSettings(),
    regularization: Regularization | None = None,
    xs_init: jax.Array | None = None,
    K_init: jax.Array | None = None,
) -> Solution:
    """Run DDP (``settings.second_order``) or iLQR from the initial guess ``us_init`` (H, m).

    With ``xs_init`` (H+1, n) and ``K_init`` (H, m, n) -- a previous solution, shifted --
    the first rollout also tries the feedback policy u = us_init + K_init (x - xs_init) and
    starts from whichever of the two rollouts is finite and cheaper.  On an unstable
    system the feedback rollout keeps a warm start finite where an open-loop replay of the
    old controls over a long horizon diverges.

    Jit-compatible and ``vmap``-able; ``regularization`` carries mu1/mu2 between MPC
    solves (default: start at zero).
    """
    s = settings
    H, n, m = problem.horizon, problem.state_dim, problem.control_dim
    reg0 = Regularization.init() if regularization is None else regularization
    x0, us_init = problem.checked_plan(x0, us_init, "DDP", "us_init")
    for name, value, shape in (("xs_init", xs_init, (H + 1, n)), ("K_init", K_init, (H, m, n))):
        if value is not None and jnp.shape(value) != shape:
            raise ConfigError(f"DDP {name} must have shape {shape}, got {jnp.shape(value)}")
    us0 = problem.clip(us_init)
    if xs_init is None:
        xs0 = problem.rollout(x0, us0)
        cost0 = problem.total_cost(xs0, us0)
    else:
        # The open-loop replay (trip 0, no feedback: u = us0 exactly) and the feedback
        # rollout (trip 1) as one loop, so that the program has one copy of the rollout.
        K0 = jnp.zeros((H, m, n)) if K_init is None else K_init
        no_k = jnp.zeros((H, m))

        def candidate(i, best):
            rollout = forward_pass(problem, x0, xs_init, us0, no_k, K0, 0.0, feedback=i == 1)
            cost = rollout[2]
            use = (i == 0) | (jnp.isfinite(cost) & ~(cost > best[2]))  # NaN-safe: prefer feedback
            return jax.tree.map(lambda a, b: jnp.where(use, a, b), rollout, best)

        start = (jnp.zeros((H + 1, n)), us0, jnp.zeros(()))
        xs0, us0, cost0 = jax.lax.fori_loop(0, 2, candidate, start)
    finite0 = jnp.isfinite(cost0)
    alphas = s.line_search_factor ** jnp.arange(s.line_search_steps)

    def iterate(c: _Loop) -> _Loop:
        d = linearize_for(problem, c.xs, c.us, s)

        # Backward pass, raising the regularisation until Q_uu is positive definite.  In
        # full DDP a failed pass is first retried at the same mu without the tensor terms
        # (a Gauss-Newton step): far from a minimum the exact Hessian is indefinite, and
        # raising mu instead would stall every later step too.
        def bp_cond(carry):
            reg, bp, tries, _ = carry
            retry = ~bp.ok & ~reg.exhausted(s) & (tries < MAX_BACKWARD_TRIES)
            return (tries == 0) | retry

        def bp_body(carry):
            reg, _, tries, weight = carry
            newton_failed = s.second_order & (tries == 1) & (weight == 1.0)
            weight = jnp.where(tries > 0, 0.0, 1.0)
            raise_mu = (tries > 0) & ~newton_failed
            reg = jax.tree.map(lambda a, b: jnp.where(raise_mu, a, b), reg.increase(s), reg)
            bp = backward_pass(problem, c.xs, c.us, d, reg, s.second_order, weight)
            return reg, bp, tries + 1, weight

        not_yet = _Backward(c.k, c.K, jnp.zeros(()), jnp.zeros(()), jnp.array(False))
        init_bp = (c.reg, not_yet, jnp.array(0), jnp.array(1.0))
        reg, bp, _, newton = jax.lax.while_loop(bp_cond, bp_body, init_bp)

        # Already optimal when the model predicts no meaningful decrease: stop here rather
        # than reject rounding-size steps until mu blows up.
        scale = s.tolerance * jnp.maximum(1.0, jnp.abs(c.cost))
        at_optimum = bp.ok & (-(bp.dV1 + bp.dV2) <= scale)

        # Forward pass with backtracking on alpha.
        def ls_cond(carry):
            i, accepted, *_ = carry
            return (i < s.line_search_steps) & ~accepted & bp.ok & ~at_optimum

        def ls_body(carry):
            i, _, _, _, _, _ = carry
            alpha = alphas[i]
            xs_new, us_new, cost_new = forward_pass(problem, x0, c.xs, c.us, bp.k, bp.K, alpha)
            expected = -(alpha * bp.dV1 + alpha**2 * bp.dV2)
            actual = c.cost - cost_new
            ratio_ok = jnp.where(expected > 0, actual >= s.accept_ratio * expected, actual > 0)
            accepted = jnp.isfinite(cost_new) & ratio_ok
            return i + 1, accepted, alpha, xs_new, us_new, (cost_new, expected)

        no_try = (jnp.array(0), jnp.array(False), jnp.nan, c.xs, c.us, (c.cost, jnp.nan))
        _, accepted, alpha, xs_new, us_new, (cost_new, expected) = jax.lax.while_loop(
            ls_cond, ls_body, no_try
        )
        accepted = accepted & bp.ok
        improvement = c.cost - cost_new
        converged = at_optimum | (accepted & (improvement <= scale))
        new_reg = jax.tree.map(
            lambda a, b: jnp.where(accepted | at_optimum, a, b), reg.decrease(s), reg.increase(s)
        )
        failed = ~accepted & ~at_optimum & new_reg.exhausted(s)
        status = jnp.select(
            [converged, failed & ~bp.ok, failed, c.iteration + 1 >= s.max_iterations],
            [
                Status.CONVERGED,
                Status.BACKWARD_PASS_FAILED,
                Status.LINE_SEARCH_FAILED,
                Status.MAX_ITERATIONS,
            ],
            Status.RUNNING,
        )
        i = c.iteration
        h = c.history
        history = History(
            cost=h.cost.at[i].set(jnp.where(accepted, cost_new, c.cost)),
            step_size=h.step_size.at[i].set(jnp.where(accepted, alpha, 0.0)),
            mu1=h.mu1.at[i].set(reg.mu1),
            mu2=h.mu2.at[i].set(reg.mu2),
            expected_decrease=h.expected_decrease.at[i].set(expected),
            actual_decrease=h.actual_decrease.at[i].set(jnp.where(accepted, improvement, 0.0)),
            newton=h.newton.at[i].set(newton if s.second_order else 0.0),
        )
        keep = lambda new, old: jnp.where(accepted, new, old)  # noqa: E731
        return _Loop(
            xs=keep(xs_new, c.xs),
            us=keep(us_new, c.us),
            k=jnp.where(bp.ok, bp.k, c.k),
            K=jnp.where(bp.ok, bp.K, c.K),
            cost=keep(cost_new, c.cost),
            reg=new_reg,
            iteration=i + 1,
            status=status.astype(jnp.int32),
            history=history,
        )

    init = _Loop(
        xs=xs0,
        us=us0,
        k=jnp.zeros((H, m)),
        K=jnp.zeros((H, m, n)),
        cost=cost0,
        reg=reg0,
        iteration=jnp.array(0),
        status=jnp.where(finite0, Status.RUNNING, Status.DIVERGED).astype(jnp.int32),
        history=History.empty(s.max_iterations),
    )
    out = jax.lax.while_loop(lambda c: c.status == Status.RUNNING, iterate, init)
    return Solution(
        xs=out.xs,
        us=out.us,
        k=out.k,
        K=out.K,
        cost=out.cost,
        iterations=out.iteration,
        status=out.status,
        regularization=out.reg,
        history=out.history,
    )
