"""IPOPT (via CasADi) reference solution of the open-loop trajectory optimisation problem.

This module is an *independent* formulation of the problem that swingup's own planners
solve, for tests and benchmarks to compare against.  It imports nothing from swingup: the
cart double pendulum (PAPER.md eq. 2, with the correct gravity term
``f1 = (m1/2 + m2) L1 g``), the RK4 step and the cost are written out again here.

Problem
-------
State ``x = [p, p_dot, th1, th1_dot, th2, th2_dot]`` (absolute angles from upright),
input ``u`` (cart force, one per step), discrete dynamics one classical RK4 step of ``dt``
with ``u`` held constant::

    minimise   sum_{k<N} e_k^T Q e_k + R u_k^2  +  terminal_scale * e_N^T Q e_N
    s.t.       x_{k+1} = RK4(f, x_k, u_k, dt),   x_0 given,   |u_k| <= u_max (optional),

with ``e = x - target`` and the angle entries of ``e`` wrapped to ``[-pi, pi)``.  In the
NLP the wrapped error is written ``atan2(sin d, cos d)``, which equals the wrap everywhere
except exactly at ``±pi`` (where it gives ``+pi`` instead of ``-pi``; the squared error is
the same).

The NLP uses *multiple shooting*: all ``x_k`` and ``u_k`` are decision variables and the
dynamics are equality constraints.  The cost reported as ``cost`` is re-evaluated by
rolling the returned controls out from ``x0`` through RK4 in numpy (single shooting), so
it is directly comparable with a shooting solver; ``cost_multiple_shooting`` is the
objective evaluated on IPOPT's own states.  Because a balancing plan is unstable open
loop, the returned controls are IPOPT's corrected by TVLQR feedback during that roll-out
(round-off sized corrections, see :func:`ipopt_plan`); compare costs, not trajectories
re-rolled through another RK4 implementation.

CasADi is an optional (test) dependency; it is imported inside the functions.

Example
-------
>>> from benchmarks.ipopt_reference import BOGDANOV, best_ipopt_plan
>>> import numpy as np
>>> x0 = np.array([0.0, 0.0, np.pi, 0.0, np.pi, 0.0])
>>> best = best_ipopt_plan(x0, 80, **BOGDANOV)  # doctest: +SKIP
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

__all__ = [
    "BOGDANOV",
    "best_ipopt_plan",
    "ipopt_plan",
    "interpolated_states",
    "mpc_seed",
    "ode",
    "rk4_step",
    "rollout",
    "trajectory_cost",
]

STATE_DIM = 6
ANGLE_INDICES = (2, 4)

#: The ``bogdanov`` preset problem (parameters, step, cost weights) as keyword arguments.
BOGDANOV: dict[str, Any] = dict(
    m0=1.5,
    m1=0.5,
    m2=0.75,
    L1=0.5,
    L2=0.75,
    g=9.81,
    dt=0.05,
    Q=(50.0, 200.0, 1000.0, 130.0, 1000.0, 130.0),
    R=0.3,
    terminal_scale=10.0,
)

_CASADI_MISSING = "pip install 'swingup[test]' for casadi"


def _import_casadi():
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(_CASADI_MISSING) from exc
    return casadi


# ---------------------------------------------------------------------------------------
# Model, written once for numpy floats and CasADi symbols alike
# ---------------------------------------------------------------------------------------
def _ode_terms(x, u, params, sin, cos):
    """x_dot as a list of 6 expressions; ``params`` = (m0, m1, m2, L1, L2, g).

    D q_dd = u H - C q_d - G is solved with the closed-form inverse of the symmetric 3x3
    mass matrix (adjugate / determinant), so the same code serves numpy and CasADi.
    """
    m0, m1, m2, L1, L2, g = params
    d1 = m0 + m1 + m2
    d2 = (m1 / 2 + m2) * L1
    d3 = m2 * L2 / 2
    d4 = (m1 / 3 + m2) * L1**2
    d5 = m2 * L1 * L2 / 2
    d6 = m2 * L2**2 / 3
    f1 = (m1 / 2 + m2) * L1 * g
    f2 = m2 * L2 * g / 2

    th1, th1_d, th2, th2_d = x[2], x[3], x[4], x[5]
    s1, c1, s2, c2 = sin(th1), cos(th1), sin(th2), cos(th2)
    s12, c12 = sin(th1 - th2), cos(th1 - th2)

    # D = [[a, b, c], [b, d, e], [c, e, f]]
    a, b, c = d1, d2 * c1, d3 * c2
    d, e, f = d4, d5 * c12, d6
    # rhs = H u - C q_d - G
    r0 = u + d2 * s1 * th1_d**2 + d3 * s2 * th2_d**2
    r1 = -d5 * s12 * th2_d**2 + f1 * s1
    r2 = d5 * s12 * th1_d**2 + f2 * s2
    # adjugate of the symmetric matrix
    A00 = d * f - e * e
    A01 = c * e - b * f
    A02 = b * e - c * d
    A11 = a * f - c * c
    A12 = b * c - a * e
    A22 = a * d - b * b
    det = a * A00 + b * A01 + c * A02
    p_dd = (A00 * r0 + A01 * r1 + A02 * r2) / det
    th1_dd = (A01 * r0 + A11 * r1 + A12 * r2) / det
    th2_dd = (A02 * r0 + A12 * r1 + A22 * r2) / det
    return [x[1], p_dd, th1_d, th1_dd, th2_d, th2_dd]


def ode(x, u, *, m0, m1, m2, L1, L2, g) -> np.ndarray:
    """Continuous dynamics x_dot = f(x, u) in numpy; ``x`` (6,), ``u`` scalar or (1,)."""
    x = np.asarray(x, dtype=float)
    u = float(np.reshape(u, -1)[0])
    return np.array(_ode_terms(x, u, (m0, m1, m2, L1, L2, g), np.sin, np.cos))


def _rk4(f, x, u, dt):
    k1 = f(x, u)
    k2 = f(x + (dt / 2) * k1, u)
    k3 = f(x + (dt / 2) * k2, u)
    k4 = f(x + dt * k3, u)
    return x + (dt / 6) * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_step(x, u, *, m0, m1, m2, L1, L2, g, dt) -> np.ndarray:
    """One classical RK4 step of ``dt`` with ``u`` held constant (numpy)."""
    params = dict(m0=m0, m1=m1, m2=m2, L1=L1, L2=L2, g=g)
    return _rk4(lambda z, v: ode(z, v, **params), np.asarray(x, dtype=float), u, dt)


def rollout(x0, us, *, m0, m1, m2, L1, L2, g, dt) -> np.ndarray:
    """States (N+1, 6) from ``x0`` under controls ``us`` (N,) or (N, 1) (single shooting)."""
    us = np.reshape(np.asarray(us, dtype=float), (-1,))
    xs = np.empty((us.size + 1, STATE_DIM))
    xs[0] = np.asarray(x0, dtype=float)
    for k, u in enumerate(us):
        xs[k + 1] = rk4_step(xs[k], u, m0=m0, m1=m1, m2=m2, L1=L1, L2=L2, g=g, dt=dt)
    return xs


def _q_matrix(Q) -> np.ndarray:
    Q = np.asarray(Q, dtype=float)
    if Q.ndim == 1:
        Q = np.diag(Q)
    if Q.shape != (STATE_DIM, STATE_DIM):
        raise ValueError(f"Q must be (6,) or (6, 6), got shape {Q.shape}")
    return Q


def _wrap(d):
    """Wrap to [-pi, pi)."""
    return (np.asarray(d) + np.pi) % (2 * np.pi) - np.pi


def trajectory_cost(xs, us, *, Q, R, terminal_scale, target=None) -> float:
    """J of ``xs`` (N+1, 6) and ``us`` (N,) / (N, 1) with exactly wrapped angle errors."""
    xs = np.asarray(xs, dtype=float)
    us = np.reshape(np.asarray(us, dtype=float), (-1,))
    Q = _q_matrix(Q)
    target = np.zeros(STATE_DIM) if target is None else np.asarray(target, dtype=float)
    e = xs - target
    e[:, ANGLE_INDICES] = _wrap(e[:, ANGLE_INDICES])
    quad = np.einsum("ki,ij,kj->k", e, Q, e)
    return float(quad[:-1].sum() + float(R) * np.sum(us**2) + float(terminal_scale) * quad[-1])


# ---------------------------------------------------------------------------------------
# The multiple-shooting NLP
# ---------------------------------------------------------------------------------------
# Parameter vector of the NLP: physics (6), dt, Q (36, row-major), R, terminal_scale,
# target (6); x0 enters through the bounds of x_0.  Everything numeric is a parameter or
# a bound, so one built solver serves every call with the same horizon and options.
_N_PARAMS = 6 + 1 + 36 + 1 + 1 + 6
_SOLVER_CACHE: dict[tuple, Any] = {}


def _build_solver(horizon: int, max_iter: int, print_level: int, options: tuple):
    ca = _import_casadi()
    N = horizon
    n = STATE_DIM

    # one RK4 step and one stage cost as CasADi functions, mapped over the horizon
    xs_ = ca.SX.sym("x", n)
    us_ = ca.SX.sym("u")
    phys = ca.SX.sym("phys", 6)
    dt = ca.SX.sym("dt")

    def f(z, v):
        return ca.vertcat(*_ode_terms(z, v, [phys[i] for i in range(6)], ca.sin, ca.cos))

    step = ca.Function("rk4", [xs_, us_, phys, dt], [_rk4(f, xs_, us_, dt)])

    Qs = ca.SX.sym("Q", n, n)
    tgt = ca.SX.sym("target", n)
    err = xs_ - tgt
    err = ca.vertcat(
        *[
            ca.atan2(ca.sin(err[i]), ca.cos(err[i])) if i in ANGLE_INDICES else err[i]
            for i in range(n)
        ]
    )
    quad = ca.Function("quad", [xs_, Qs, tgt], [ca.mtimes([err.T, Qs, err])])

    X = ca.SX.sym("X", n, N + 1)
    U = ca.SX.sym("U", 1, N)
    P = ca.SX.sym("P", _N_PARAMS)
    phys_p = P[0:6]
    dt_p = P[6]
    Q_p = ca.reshape(P[7:43], n, n).T
    R_p = P[43]
    ts_p = P[44]
    tgt_p = P[45:51]

    X_next = step.map(N)(X[:, :N], U, phys_p, dt_p)
    stage = quad.map(N)(X[:, :N], Q_p, tgt_p)
    J = ca.sum2(stage) + R_p * ca.sumsqr(U) + ts_p * quad(X[:, N], Q_p, tgt_p)
    g = ca.vec(X[:, 1:] - X_next)  # x_0 is fixed by its bounds

    # variables interleaved in time: [x_0, u_0, x_1, u_1, ..., x_N] (banded KKT system)
    w = ca.vertcat(*[ca.vertcat(X[:, k], U[:, k]) for k in range(N)], X[:, N])
    nlp = {"x": w, "f": J, "g": g, "p": P}
    opts = {
        "expand": True,
        "print_time": False,
        "ipopt.print_level": print_level,
        "ipopt.max_iter": max_iter,
        "ipopt.tol": 1e-10,
        "ipopt.constr_viol_tol": 1e-12,
        "ipopt.acceptable_tol": 1e-8,
        "ipopt.acceptable_constr_viol_tol": 1e-10,
        "ipopt.sb": "yes",
    }
    opts.update({f"ipopt.{k}": v for k, v in options})
    return ca.nlpsol("swingup_ms", "ipopt", nlp, opts)


def _linearisation():
    """CasADi function (x, u, phys, dt) -> (A, B) of the RK4 step, built once."""
    if "linearisation" not in _SOLVER_CACHE:
        ca = _import_casadi()
        x = ca.SX.sym("x", STATE_DIM)
        u = ca.SX.sym("u")
        phys = ca.SX.sym("phys", 6)
        dt = ca.SX.sym("dt")

        def f(z, v):
            return ca.vertcat(*_ode_terms(z, v, [phys[i] for i in range(6)], ca.sin, ca.cos))

        x_next = _rk4(f, x, u, dt)
        _SOLVER_CACHE["linearisation"] = ca.Function(
            "rk4_jac", [x, u, phys, dt], [ca.jacobian(x_next, x), ca.jacobian(x_next, u)]
        )
    return _SOLVER_CACHE["linearisation"]


def _stabilised_rollout(x0, xs_ref, us_ref, *, Q, R, terminal_scale, u_max, phys, dt):
    """Re-roll a multiple-shooting solution through the numpy RK4 with TVLQR feedback.

    An open-loop plan that holds the pendulum upright cannot be reproduced by a plain
    roll-out: the upright pole (~10 1/s) amplifies the ~1e-15 round-off defects of the NLP
    solution by ~e^(10 t), i.e. to O(1) after ~3 s.  As in a DDP forward pass, the controls
    are therefore corrected by ``K_k (x_k - xs_ref_k)`` (time-varying LQR gains of the
    linearised RK4 step along the reference) while rolling out.  The returned controls are
    a genuine open-loop sequence: ``rollout(x0, us)`` reproduces the returned states
    bit for bit, and they stay within round-off of the reference.
    """
    N = us_ref.shape[0]
    jac = _linearisation()
    p = [phys[k] for k in ("m0", "m1", "m2", "L1", "L2", "g")]
    P = terminal_scale * Q
    gains = np.zeros((N, STATE_DIM))
    for k in range(N - 1, -1, -1):
        A, B = (np.asarray(m) for m in jac(xs_ref[k], us_ref[k], p, dt))
        BtP = B.T @ P
        K = -np.linalg.solve(R + BtP @ B, BtP @ A)
        gains[k] = K[0]
        Acl = A + B @ K
        P = Q + A.T @ P @ Acl
        P = 0.5 * (P + P.T)
    xs = np.empty_like(xs_ref)
    us = np.empty(N)
    xs[0] = x0
    for k in range(N):
        u = us_ref[k] + gains[k] @ (xs[k] - xs_ref[k])
        if u_max is not None:
            u = min(max(u, -u_max), u_max)
        us[k] = u
        xs[k + 1] = rk4_step(xs[k], u, **phys, dt=dt)
    return xs, us


def _get_solver(horizon: int, max_iter: int, print_level: int, options: dict | None):
    key = (horizon, max_iter, print_level, tuple(sorted((options or {}).items())))
    if key not in _SOLVER_CACHE:
        _SOLVER_CACHE[key] = _build_solver(horizon, max_iter, print_level, key[3])
    return _SOLVER_CACHE[key]


def _pack(xs: np.ndarray, us: np.ndarray) -> np.ndarray:
    N = us.shape[0]
    w = np.concatenate([np.concatenate([xs[:N], us[:, None]], axis=1).reshape(-1), xs[N]])
    return w


def _unpack(w: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    w = np.asarray(w, dtype=float).reshape(-1)
    body = w[: N * (STATE_DIM + 1)].reshape(N, STATE_DIM + 1)
    xs = np.concatenate([body[:, :STATE_DIM], w[None, N * (STATE_DIM + 1) :]], axis=0)
    return xs, body[:, STATE_DIM]


def ipopt_plan(
    x0,
    horizon: int,
    *,
    m0: float,
    m1: float,
    m2: float,
    L1: float,
    L2: float,
    g: float,
    dt: float,
    Q,
    R: float,
    terminal_scale: float,
    target=None,
    u_max: float | None = None,
    us_init=None,
    xs_init=None,
    max_iter: int = 3000,
    print_level: int = 0,
    ipopt_options: dict | None = None,
) -> dict[str, Any]:
    """Solve the open-loop problem once with IPOPT (multiple shooting) from one guess.

    ``us_init`` (N,) or (N, 1) defaults to zeros; ``xs_init`` (N+1, 6) defaults to the
    roll-out of ``us_init`` from ``x0``.  ``u_max`` (scalar) adds ``|u_k| <= u_max``.

    Returns a dict with
      ``cost``: J of ``rollout(x0, controls)`` (single shooting, numpy RK4) -- the number
      to compare with a shooting solver;
      ``states`` (N+1, 6), ``controls`` (N, 1): an open-loop pair with
      ``rollout(x0, controls) == states`` exactly (see below);
      ``cost_multiple_shooting``: J on IPOPT's own states and controls,
      ``states_multiple_shooting`` (N+1, 6), ``controls_multiple_shooting`` (N, 1): IPOPT's
      solution as is;
      ``cost_plain_rollout``: J of the plain roll-out of IPOPT's controls;
      ``max_deviation``: max |states - states_multiple_shooting|;
      ``success`` (IPOPT converged), ``status`` (IPOPT's return status),
      ``iterations``, ``solve_time`` (s, excluding the one-off solver construction).

    Why two sets of states: a plan that balances the pendulum for a few seconds is
    unstable open loop, so rolling IPOPT's controls out again amplifies its round-off
    dynamics defects (~1e-15) by ~e^(10 t) -- to O(1) after ~3 s (``cost_plain_rollout``
    is then meaningless).  The returned ``controls`` are IPOPT's corrected by TVLQR
    feedback during the roll-out (as a DDP forward pass does); they stay within round-off
    of IPOPT's (``max_deviation``) and their roll-out *is* ``states``.  Rolling them out
    through a different implementation of RK4 (other operation order) diverges in the
    same way, so compare costs, not re-rolled trajectories, over long horizons.
    """
    N = int(horizon)
    if N < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    phys = dict(m0=m0, m1=m1, m2=m2, L1=L1, L2=L2, g=g)
    x0 = np.asarray(x0, dtype=float).reshape(STATE_DIM)
    Qm = _q_matrix(Q)
    tgt = np.zeros(STATE_DIM) if target is None else np.asarray(target, float).reshape(-1)

    if us_init is None:
        us0 = np.zeros(N)
    else:
        us0 = np.reshape(np.asarray(us_init, dtype=float), (-1,))
        if us0.size != N:
            raise ValueError(f"us_init must have {N} entries, got {us0.size}")
    if xs_init is None:
        with np.errstate(all="ignore"):
            xs0 = rollout(x0, us0, **phys, dt=dt)
    else:
        xs0 = np.array(xs_init, dtype=float)
        if xs0.shape != (N + 1, STATE_DIM):
            raise ValueError(f"xs_init must have shape {(N + 1, STATE_DIM)}, got {xs0.shape}")
    if u_max is not None:
        us0 = np.clip(us0, -u_max, u_max)
    if not np.all(np.isfinite(xs0)):
        xs0 = np.nan_to_num(xs0, nan=0.0, posinf=1e3, neginf=-1e3)

    solver = _get_solver(N, max_iter, print_level, ipopt_options)
    p = np.concatenate([[m0, m1, m2, L1, L2, g, dt], Qm.reshape(-1), [R, terminal_scale], tgt])
    inf = np.inf if u_max is None else float(u_max)
    x_lo = np.full((N + 1, STATE_DIM), -np.inf)
    x_hi = np.full((N + 1, STATE_DIM), np.inf)
    x_lo[0] = x_hi[0] = xs0[0] = x0
    lbx = _pack(x_lo, np.full(N, -inf))
    ubx = _pack(x_hi, np.full(N, inf))
    n_g = STATE_DIM * N

    t0 = time.perf_counter()
    sol = solver(x0=_pack(xs0, us0), p=p, lbx=lbx, ubx=ubx, lbg=np.zeros(n_g), ubg=np.zeros(n_g))
    solve_time = time.perf_counter() - t0
    stats = solver.stats()

    xs_ms, us_ms = _unpack(np.asarray(sol["x"]), N)
    cost_kw = dict(Q=Qm, R=R, terminal_scale=terminal_scale, target=tgt)
    cost_ms = trajectory_cost(xs_ms, us_ms, **cost_kw)
    with np.errstate(all="ignore"):
        raw = rollout(x0, us_ms, **phys, dt=dt)
        cost_raw = trajectory_cost(raw, us_ms, **cost_kw)
    xs, us = raw, us_ms  # fall-back when IPOPT returned non-finite values
    with np.errstate(all="ignore"):
        if np.all(np.isfinite(xs_ms)) and np.all(np.isfinite(us_ms)):
            try:
                xs, us = _stabilised_rollout(
                    x0,
                    xs_ms,
                    us_ms,
                    Q=Qm,
                    R=float(R),
                    terminal_scale=float(terminal_scale),
                    u_max=u_max,
                    phys=phys,
                    dt=dt,
                )
            except np.linalg.LinAlgError:
                pass
        cost_ss = trajectory_cost(rollout(x0, us, **phys, dt=dt), us, **cost_kw)
    return dict(
        cost=cost_ss if np.isfinite(cost_ss) else float("inf"),
        cost_multiple_shooting=cost_ms,
        cost_plain_rollout=cost_raw if np.isfinite(cost_raw) else float("inf"),
        states=xs,
        controls=us[:, None],
        states_multiple_shooting=xs_ms,
        controls_multiple_shooting=us_ms[:, None],
        max_deviation=float(np.max(np.abs(xs - xs_ms))),
        success=bool(stats["success"]),
        status=str(stats["return_status"]),
        iterations=int(stats["iter_count"]),
        solve_time=solve_time,
    )


# ---------------------------------------------------------------------------------------
# Initial guesses
# ---------------------------------------------------------------------------------------
_PHYSICS = ("m0", "m1", "m2", "L1", "L2", "g", "dt")


def mpc_seed(x0, horizon: int, *, mpc_horizon: int = 30, **problem) -> np.ndarray:
    """Controls (N,) of a closed-loop receding-horizon (MPC) run, as an initial guess.

    At every step the same problem with horizon ``mpc_horizon`` is solved by IPOPT,
    warm-started from the previous plan shifted by one step, and its first control is
    applied to the RK4 model.  ``problem`` holds the keyword arguments of
    :func:`ipopt_plan` (physics, ``dt``, ``Q``, ``R``, ``terminal_scale``, ``target``,
    ``u_max``).  On the ``bogdanov`` swing-up a horizon of 30 steps (1.5 s) swings up and
    balances; 10-20 steps do not find the best optimum when used as a seed.
    """
    problem = {k: v for k, v in problem.items() if k not in ("max_iter", "print_level")}
    phys = {k: problem[k] for k in _PHYSICS}
    x = np.asarray(x0, dtype=float).reshape(STATE_DIM)
    us_plan = np.zeros(mpc_horizon)
    applied = np.zeros(int(horizon))
    for k in range(int(horizon)):
        res = ipopt_plan(x, mpc_horizon, us_init=us_plan, max_iter=500, **problem)
        u_plan = res["controls_multiple_shooting"][:, 0]
        applied[k] = u_plan[0]
        x = rk4_step(x, applied[k], **phys)
        us_plan = np.concatenate([u_plan[1:], u_plan[-1:]])
    return applied


def interpolated_states(x0, horizon: int, *, target=None, ramp_steps: int | None = None):
    """State guess (N+1, 6): cart position and angles move linearly from ``x0`` to
    ``target`` over ``ramp_steps`` (default: the horizon) and then stay there; rates 0."""
    x0 = np.asarray(x0, dtype=float).reshape(STATE_DIM)
    target = np.zeros(STATE_DIM) if target is None else np.asarray(target, dtype=float)
    ramp = horizon if ramp_steps is None else ramp_steps
    s = np.clip(np.arange(horizon + 1) / max(ramp, 1), 0.0, 1.0)
    xs = np.zeros((horizon + 1, STATE_DIM))
    xs[0] = x0
    for i in (0, *ANGLE_INDICES):
        xs[:, i] = x0[i] + s * (target[i] - x0[i])
    return xs


def best_ipopt_plan(
    x0,
    horizon: int,
    *,
    us_init=None,
    xs_init=None,
    n_random: int = 3,
    random_scale: float = 10.0,
    use_interpolated_seed: bool = True,
    use_homotopy_seed: bool = True,
    use_mpc_seed: bool = True,
    mpc_horizon: int = 30,
    verbose: bool = False,
    **problem,
) -> dict[str, Any]:
    """Run :func:`ipopt_plan` from several initial guesses and return the cheapest result.

    ``problem`` holds the remaining keyword arguments of :func:`ipopt_plan` (physics,
    ``dt``, ``Q``, ``R``, ``terminal_scale``, ``target``, ``u_max``, ``max_iter``,
    ``print_level``).  Guesses, in order:

    ``zeros``         zero controls (the hanging state is a stationary point);
    ``random<s>``     uniform controls in ``±random_scale``, ``np.random.default_rng(s)``
                      for ``s < n_random``;
    ``interpolated``  :func:`interpolated_states` (angles linear from x0 to the target
                      over the horizon), zero controls;
    ``homotopy``      solve with ``10 R`` from zero controls, then with ``R`` from there;
    ``mpc``           the closed-loop controls of :func:`mpc_seed` (``mpc_horizon``);
    ``given``         ``us_init`` / ``xs_init`` when given.

    The result is that of the run with the lowest single-shooting ``cost`` among the
    runs IPOPT reports as converged (among all runs if none converged; the first of
    those equal to 1e-9 relative), with two extra
    entries: ``seed`` (the winning guess's name) and ``runs``, a list of dicts
    ``(seed, cost, cost_multiple_shooting, success, iterations, solve_time)`` for every
    guess (``solve_time`` includes the seed's own preparation, e.g. the MPC run).
    """
    N = int(horizon)
    x0 = np.asarray(x0, dtype=float).reshape(STATE_DIM)
    runs: list[dict] = []
    results: list[dict] = []

    def run(name, prep_time=0.0, **init):
        t0 = time.perf_counter()
        res = ipopt_plan(x0, N, **init, **problem)
        res = dict(res, seed=name, solve_time=time.perf_counter() - t0 + prep_time)
        results.append(res)
        keys = ("seed", "cost", "cost_multiple_shooting", "success", "iterations", "solve_time")
        runs.append({k: res[k] for k in keys})
        if verbose:
            print(
                f"{name:>12}: cost {res['cost']:.8g}  success {res['success']}  "
                f"iterations {res['iterations']}  {res['solve_time']:.2f} s",
                flush=True,
            )
        return res

    run("zeros")
    for seed in range(n_random):
        rng = np.random.default_rng(seed)
        run(f"random{seed}", us_init=rng.uniform(-random_scale, random_scale, N))
    if use_interpolated_seed:
        run("interpolated", xs_init=interpolated_states(x0, N, target=problem.get("target")))
    if use_homotopy_seed:
        t0 = time.perf_counter()
        heavy = ipopt_plan(x0, N, **dict(problem, R=10.0 * float(problem["R"])))
        prep = time.perf_counter() - t0
        run("homotopy", prep, us_init=heavy["controls"], xs_init=heavy["states"])
    if use_mpc_seed:
        t0 = time.perf_counter()
        us_mpc = mpc_seed(x0, N, mpc_horizon=mpc_horizon, **problem)
        run("mpc", time.perf_counter() - t0, us_init=us_mpc)
    if us_init is not None or xs_init is not None:
        run("given", us_init=us_init, xs_init=xs_init)

    pool = [r for r in results if r["success"]] or results
    lowest = min(r["cost"] for r in pool)
    # ties (the same optimum from several guesses, equal to round-off) go to the first
    best = next(r for r in pool if r["cost"] <= lowest + 1e-9 * abs(lowest))
    best["runs"] = runs
    return best
