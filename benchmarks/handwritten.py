"""The hand-written compiled loop: swingup's iLQR written out in scalar Numba loops, on the
problem of the crocoddyl comparison (``benchmarks.compare.shared_problem``), as the
baseline of what this CPU does with the same algorithm and no framework (``swingup bench
--compare``; Numba comes with ``pip install '.[bench]'``).

Everything is specialised by hand to that problem: the cart and two rods with semi-
implicit Euler, one input, no force limit, and the cost ``l = x^T P x + R u^2``,
``l_N = s x^T P x`` with ``P = T^T diag(w) T`` (``T`` maps the state to the pinocchio
coordinates).  The Jacobians are analytic.  With ``q = (p, th1, th2)`` and the
accelerations ``a = D^-1 r`` of the model (``CartDoublePendulum.ode``), for each variable
``v`` of the state or the input

    da/dv = D^-1 (dr/dv - (dD/dv) a),

where only th1 and th2 enter D (through c1, c2, c12) and r also depends on the rates and
the force.  Semi-implicit Euler ``q_dot+ = q_dot + dt a``, ``q+ = q + dt q_dot+`` then
gives the rows of ``F_x`` and ``F_u``.  ``tests/test_bench_handwritten.py`` checks them
against JAX's ``jacfwd`` of the model's step.

The solver is the algorithm of ``swingup.solvers.ddp.solve`` with ``second_order=False``
and the default ``DDPSettings`` (iLQR: the regularisation schedule, the feedback warm
start, the backtracking line search and the stopping rule), inside the same MPC step as
``DDPController`` (the plan shifted between steps, the regularisation carried).  Solving
from the same states with the same initial plan, it returns swingup's controls to
rounding level.  Its Python wrapper reuses preallocated arrays, so a warm step is one
call into compiled code.

``mppi_step`` is swingup's MPPI at the ``paper`` settings (``mppi.update``, one
iteration, no force limit) on pytorch_mppi's problem (the paper's tracking cost with
wrapped angles, ``sum_i Q_i e_i^2 + R u^2``, terminal ``s sum_i Q_i e_i^2``), in float64:
the samples rolled out one after another, each drawing its noise from Numba's
``np.random``; ``mppi_step_parallel`` spreads the samples over Numba's threads.  Given
the same noise it makes swingup's update.
"""

from __future__ import annotations

import functools
import time
from types import SimpleNamespace

import numpy as np

from benchmarks.problems import (
    MPPI_SIGMA,
    MPPI_TEMPERATURE,
    PAPER_Q,
    PAPER_R,
    TERMINAL_SCALE,
    X0,
    dt_for,
    relative_weights,
    shared_problem,
)
from swingup.solvers.ddp import DDPSettings
from swingup.systems import CartDoublePendulum
from swingup.systems.cart_double_pendulum import solve_sym3 as model_solve_sym3

_S = DDPSettings(second_order=False)
#: iLQR settings of the loop, as scalars: the defaults of ``DDPSettings``.
MAX_ITERATIONS, LINE_SEARCH_STEPS = _S.max_iterations, _S.line_search_steps
TOLERANCE, LS_FACTOR, ACCEPT_RATIO = _S.tolerance, _S.line_search_factor, _S.accept_ratio
MU_MIN, MU_MAX, MU_FACTOR = _S.mu_min, _S.mu_max, _S.mu_factor


def state_weight_matrix() -> np.ndarray:
    """``P = T^T diag(w) T`` (6, 6): ``x^T P x`` is the shared problem's state cost."""
    T = np.zeros((6, 6))
    # z = (p, th1, th2 - th1, p_dot, th1_dot, th2_dot - th1_dot)
    T[0, 0] = T[1, 2] = T[2, 4] = T[3, 1] = T[4, 3] = T[5, 5] = 1.0
    T[2, 2] = T[5, 3] = -1.0
    return T.T @ np.diag(relative_weights()) @ T


def _kernels():
    """Compile-on-first-call Numba kernels (imported lazily: Numba is in the bench extra)."""
    import numba

    njit = numba.njit(cache=False, fastmath=False, error_model="numpy")
    solve_sym3 = njit(model_solve_sym3)  # the model's own cofactor solve, compiled by Numba

    @njit
    def accelerations(x, f, c, jac):
        """a = (p_dd, th1_dd, th2_dd) of state ``x`` under force ``f``; with ``jac`` (3, 7)
        given a nonzero size, also da/d(x, u) into it.  ``c`` = d1..d6, f1, f2."""
        d1, d2, d3, d4, d5, d6, f1, f2 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
        s1, c1, s2, c2 = np.sin(x[2]), np.cos(x[2]), np.sin(x[4]), np.cos(x[4])
        s12, c12 = s1 * c2 - c1 * s2, c1 * c2 + s1 * s2
        w1, w2 = x[3] * x[3], x[5] * x[5]
        r0 = f + d2 * s1 * w1 + d3 * s2 * w2
        r1 = f1 * s1 - d5 * s12 * w2
        r2 = f2 * s2 + d5 * s12 * w1
        b, e, g = d2 * c1, d3 * c2, d5 * c12  # D = [[d1, b, e], [b, d4, g], [e, g, d6]]
        a0, a1, a2 = solve_sym3(d1, b, e, d4, g, d6, r0, r1, r2)
        if jac.size:
            # (variable index, dr0, dr1, dr2, db, de, dg): th1, th1_dot, th2, th2_dot, u
            rows = (
                (2, d2 * c1 * w1, f1 * c1 - d5 * c12 * w2, d5 * c12 * w1, -d2 * s1, 0.0, -d5 * s12),
                (3, 2 * d2 * s1 * x[3], 0.0, 2 * d5 * s12 * x[3], 0.0, 0.0, 0.0),
                (4, d3 * c2 * w2, d5 * c12 * w2, f2 * c2 - d5 * c12 * w1, 0.0, -d3 * s2, d5 * s12),
                (5, 2 * d3 * s2 * x[5], -2 * d5 * s12 * x[5], 0.0, 0.0, 0.0, 0.0),
                (6, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            )
            jac[:] = 0.0
            for j, dr0, dr1, dr2, db, de, dg in rows:
                y0 = dr0 - (db * a1 + de * a2)
                y1 = dr1 - (db * a0 + dg * a2)
                y2 = dr2 - (de * a0 + dg * a1)
                jac[0, j], jac[1, j], jac[2, j] = solve_sym3(d1, b, e, d4, g, d6, y0, y1, y2)
        return a0, a1, a2

    @njit
    def step(x, f, c, dt, out, jac, fx, fu):
        """Semi-implicit Euler of ``dt`` into ``out``; with ``jac`` sized (3, 7), also
        F_x (6, 6) into ``fx`` and F_u (6,) into ``fu``."""
        a = accelerations(x, f, c, jac)
        for i in range(3):
            q, v = 2 * i, 2 * i + 1
            out[v] = x[v] + dt * a[i]
            out[q] = x[q] + dt * out[v]
        if jac.size:
            for i in range(3):
                q, v = 2 * i, 2 * i + 1
                for j in range(6):
                    fx[v, j] = dt * jac[i, j] + (1.0 if j == v else 0.0)
                    fx[q, j] = (1.0 if j == q else 0.0) + dt * fx[v, j]
                fu[v] = dt * jac[i, 6]
                fu[q] = dt * fu[v]

    @njit
    def quad(P, x):
        total = 0.0
        for i in range(6):
            for j in range(6):
                total += x[i] * P[i, j] * x[j]
        return total

    @njit
    def forward(x0, xs, us, k, K, alpha, feedback, c, dt, P, R, s, xs_new, us_new, jac0, fx0, fu0):
        """Rollout of u = u_bar + alpha k + K (x - x_bar) (without ``feedback``: of u_bar,
        the old states unread, as ``problem.rollout``) into xs_new, us_new; its cost
        (``jac0``, ``fx0``, ``fu0``: step's Jacobian outputs, ``jac0`` empty: none)."""
        H = us.shape[0]
        xs_new[0, :] = x0
        cost = 0.0
        for t in range(H):
            u = us[t] + alpha * k[t]
            for j in range(6 if feedback else 0):
                u += K[t, j] * (xs_new[t, j] - xs[t, j])
            us_new[t] = u
            cost += quad(P, xs_new[t]) + R * u * u
            step(xs_new[t], u, c, dt, xs_new[t + 1], jac0, fx0, fu0)
        return cost + s * quad(P, xs_new[H])

    @njit
    def backward(xs, us, FX, FU, P, R, s, mu1, mu2, k, K, scratch):
        """The iLQR sweep (``ddp.backward_pass`` for one input, Gauss-Newton) in scalar
        loops: gains into k, K; returns (dV1, dV2, ok)."""
        Vx, Qx, Qux, Qux_reg, Vxx_fu, Vxx, Vxx_fx, Qxx = scratch
        H = us.shape[0]
        for i in range(6):
            Vx[i] = 0.0
            for j in range(6):
                Vx[i] += 2.0 * s * P[i, j] * xs[H, j]
                Vxx[i, j] = 2.0 * s * P[i, j]
        dV1 = dV2 = 0.0
        for t in range(H - 1, -1, -1):
            fx, fu, x = FX[t], FU[t], xs[t]
            Qu = 2.0 * R * us[t]
            Quu = 2.0 * R
            fu_fu = 0.0
            for i in range(6):
                Qu += fu[i] * Vx[i]
                fu_fu += fu[i] * fu[i]
                Vxx_fu[i] = 0.0
                for j in range(6):
                    Vxx_fu[i] += Vxx[i, j] * fu[j]
                    acc = 0.0
                    for m in range(6):
                        acc += Vxx[i, m] * fx[m, j]
                    Vxx_fx[i, j] = acc
            for i in range(6):
                Quu += fu[i] * Vxx_fu[i]
            for j in range(6):
                qx, qux, fu_fx = 0.0, 0.0, 0.0
                for i in range(6):
                    qx += 2.0 * P[j, i] * x[i] + fx[i, j] * Vx[i]
                    qux += fu[i] * Vxx_fx[i, j]
                    fu_fx += fu[i] * fx[i, j]
                Qx[j], Qux[j], Qux_reg[j] = qx, qux, qux + mu1 * fu_fx
                for i in range(6):
                    acc = 2.0 * P[i, j]
                    for m in range(6):
                        acc += fx[m, i] * Vxx_fx[m, j]
                    Qxx[i, j] = acc
            Quu_reg = Quu + mu1 * fu_fu + mu2
            if not Quu_reg > 0.0:
                return dV1, dV2, False
            kt = -Qu / Quu_reg
            finite = np.isfinite(kt)
            for i in range(6):
                K[t, i] = -Qux_reg[i] / Quu_reg
                Vx[i] = Qx[i] + K[t, i] * (Quu * kt) + K[t, i] * Qu + Qux[i] * kt
            for i in range(6):
                for j in range(i + 1):
                    v = (Qxx[i, j] + Qxx[j, i]) * 0.5 + Quu * K[t, i] * K[t, j]
                    v += K[t, i] * Qux[j] + Qux[i] * K[t, j]
                    Vxx[i, j] = Vxx[j, i] = v
                    finite = finite and np.isfinite(v) and np.isfinite(K[t, i])
            if not finite:
                return dV1, dV2, False
            k[t] = kt
            dV1 += kt * Qu
            dV2 += 0.5 * kt * Quu * kt
        return dV1, dV2, True

    @njit
    def increase(mu1, mu2, delta):
        delta = max(MU_FACTOR, delta * MU_FACTOR)
        return max(MU_MIN, mu1 * delta), max(MU_MIN, mu2 * delta), delta

    @njit
    def decrease(mu1, mu2, delta):
        delta = min(1.0 / MU_FACTOR, delta / MU_FACTOR)
        mu1 = mu1 * delta if mu1 * delta > MU_MIN else 0.0
        mu2 = mu2 * delta if mu2 * delta > MU_MIN else 0.0
        return mu1, mu2, delta

    @njit
    def mpc_step(x0, plan_us, plan_xs, plan_K, reg, c, dt, P, R, s, work):
        """One MPC step (``DDPController.step`` with ``ddp.solve``): solve from ``x0``
        warm-started by the plan, then shift the plan in place.  ``reg`` = (mu1, mu2,
        delta) in/out.  Returns (u, cost, iterations)."""
        xs_a, xs_b, us_a, us_b, k, K, kb, Kb, FX, FU, jac, scratch, no_jac = work
        H = plan_us.shape[0]
        # warm start: the open-loop replay of the plan or its feedback policy, the cheaper
        kb[:] = 0.0
        args = (c, dt, P, R, s)
        cost = forward(x0, plan_xs, plan_us, kb, plan_K, 0.0, False, *args, xs_a, us_a, *no_jac)
        cost_cl = forward(x0, plan_xs, plan_us, kb, plan_K, 0.0, True, *args, xs_b, us_b, *no_jac)
        if np.isfinite(cost_cl) and not cost_cl > cost:
            xs_a[:, :], us_a[:] = xs_b, us_b
            cost = cost_cl
        mu1, mu2, delta = reg[0], reg[1], reg[2]
        k[:] = 0.0
        K[:, :] = 0.0
        iterations = 0
        running = np.isfinite(cost)
        while running:
            for t in range(H):
                step(xs_a[t], us_a[t], c, dt, xs_b[t + 1], jac, FX[t], FU[t])
            tries = 0
            ok = False
            dV1 = dV2 = 0.0
            while tries == 0 or (not ok and not max(mu1, mu2) > MU_MAX):
                if tries > 0:
                    mu1, mu2, delta = increase(mu1, mu2, delta)
                dV1, dV2, ok = backward(xs_a, us_a, FX, FU, P, R, s, mu1, mu2, kb, Kb, scratch)
                tries += 1
            if ok:
                k[:], K[:, :] = kb, Kb
            scale = TOLERANCE * max(1.0, abs(cost))
            at_optimum = ok and -(dV1 + dV2) <= scale
            accepted = False
            new_cost = cost
            if ok and not at_optimum:
                alpha = 1.0
                for _ in range(LINE_SEARCH_STEPS):
                    new_cost = forward(
                        x0, xs_a, us_a, k, K, alpha, True, *args, xs_b, us_b, *no_jac
                    )
                    expected = -(alpha * dV1 + alpha * alpha * dV2)
                    actual = cost - new_cost
                    ratio_ok = actual >= ACCEPT_RATIO * expected if expected > 0 else actual > 0
                    if np.isfinite(new_cost) and ratio_ok:
                        accepted = True
                        break
                    alpha *= LS_FACTOR
            improvement = cost - new_cost
            converged = at_optimum or (accepted and improvement <= scale)
            if accepted or at_optimum:
                mu1, mu2, delta = decrease(mu1, mu2, delta)
            else:
                mu1, mu2, delta = increase(mu1, mu2, delta)
            failed = not accepted and not at_optimum and max(mu1, mu2) > MU_MAX
            if accepted:
                xs_a[:, :], us_a[:] = xs_b, us_b
                cost = new_cost
            iterations += 1
            running = not (converged or failed or iterations >= MAX_ITERATIONS)
        u = us_a[0]
        # the shifted plan (``mpc.shift``) and the regularisation for the next step
        plan_us[: H - 1], plan_us[H - 1] = us_a[1:], us_a[H - 1]
        plan_xs[:H], plan_xs[H] = xs_a[1:], xs_a[H]
        plan_K[: H - 1], plan_K[H - 1] = K[1:], K[H - 1]
        reg[0], reg[1], reg[2] = mu1, mu2, delta
        return u, cost, iterations

    @njit
    def wrapped_state_cost(x, Q):
        """sum_i Q_i e_i^2 with the angle errors wrapped (``costs.wrap_angle``)."""
        total = 0.0
        for i in range(6):
            e = x[i]
            if i == 2 or i == 4:
                e = e - 2.0 * np.pi * np.floor((e + np.pi) / (2.0 * np.pi))
                e = e - 2.0 * np.pi if e >= np.pi else e
                e = e + 2.0 * np.pi if e < -np.pi else e
            total += Q[i] * e * e
        return total

    def mppi_step(x0, us, eps, costs, states, draw, c, dt, Q, R, s, lam, sigma):
        """One MPC step of MPPI at the ``paper`` settings (``mppi.update`` with one
        iteration, no force limit; then the MPC shift): the K rollouts, one sample after
        another, each drawing its noise (``draw``; else ``eps`` (K, H) is given), the
        weights, the update of ``us`` (H,) in place; returns the first control and leaves
        ``us`` shifted for the next step.  ``costs`` (K,) and ``states`` (K, 2, 6) are
        scratch.  Left out against swingup's step: the rollout of the updated plan for its
        cost (one rollout in K + 1) and the fallback to the previous plan when that cost
        is not finite; an update that is not finite keeps the plan, as in ``mppi.solve``."""
        K, H = eps.shape
        no_jacobian, fx, fu = np.empty((0, 0)), np.empty((0, 0)), np.empty(0)
        for k in numba.prange(K):
            x, x_next = states[k, 0], states[k, 1]
            x[:] = x0
            total = control = 0.0
            for t in range(H):
                if draw:
                    eps[k, t] = sigma * np.random.standard_normal()
                v = us[t] + eps[k, t]
                total += wrapped_state_cost(x, Q) + R * v * v
                control += us[t] * eps[k, t]
                step(x, v, c, dt, x_next, no_jacobian, fx, fu)
                x, x_next = x_next, x
            total += s * wrapped_state_cost(x, Q)
            costs[k] = total + lam * control / (sigma * sigma) if np.isfinite(total) else np.inf
        best = np.inf
        for k in range(K):
            best = min(best, costs[k])
        if np.isfinite(best):  # else no finite sample: keep the plan
            norm = 0.0
            for k in range(K):  # the weights, in place of the costs
                costs[k] = np.exp(-(costs[k] - best) / lam) if np.isfinite(costs[k]) else 0.0
                norm += costs[k]
            new = us.copy()
            for k in range(K):
                if costs[k] > 0.0:
                    for t in range(H):
                        new[t] += costs[k] / norm * eps[k, t]
            if np.all(np.isfinite(new)):
                us[:] = new
        u = us[0]
        us[: H - 1] = us[1:].copy()  # ``mpc.shift``
        return u

    return SimpleNamespace(
        step=step,
        mpc_step=mpc_step,
        mppi_step=njit(mppi_step),
        mppi_step_parallel=numba.njit(parallel=True, error_model="numpy")(mppi_step),
    )


@functools.cache
def kernels() -> SimpleNamespace:
    """The Numba kernels (``step``, ``mpc_step``, ``mppi_step`` and its ``prange``
    version ``mppi_step_parallel``), built once per process, compiled on first call."""
    return _kernels()


def model_coefficients() -> np.ndarray:
    """d1..d6, f1, f2 of the default model (``CartDoublePendulum``), the kernels' ``c``."""
    return np.array([float(v) for v in CartDoublePendulum().coefficients()])


class HandwrittenILQR:
    """The Numba iLQR in MPC on ``shared_problem(horizon)``: ``u, cost, iterations =
    loop(x)``, one call per step, from the initial plan ``us0`` (H,), ``xs0`` (H+1, 6)
    (e.g. swingup's, ``swingup_initial_plan``).  No fallback for a non-finite solve: it
    is timed on states where swingup's loop stays finite."""

    def __init__(self, horizon: int, us0: np.ndarray, xs0: np.ndarray):
        H = horizon
        self._mpc_step = kernels().mpc_step
        c = model_coefficients()
        self._problem = (c, dt_for(H), state_weight_matrix(), PAPER_R, TERMINAL_SCALE)
        self.us = np.array(us0, dtype=float).reshape(H)
        self.xs = np.array(xs0, dtype=float).reshape(H + 1, 6)
        self.K = np.zeros((H, 6))
        self.reg = np.array([0.0, 0.0, 1.0])  # mu1, mu2, delta (``Regularization.init``)
        z = np.zeros
        plans = (z((H + 1, 6)), z((H + 1, 6)), z(H), z(H))  # xs_a, xs_b, us_a, us_b
        gains = (z(H), z((H, 6)), z(H), z((H, 6)))  # k, K and the backward pass's
        derivatives = (z((H, 6, 6)), z((H, 6)), z((3, 7)))  # F_x, F_u, da/d(x, u)
        scratch = (z(6), z(6), z(6), z(6), z(6), z((6, 6)), z((6, 6)), z((6, 6)))
        no_jacobian = (z((0, 0)), z((6, 6)), z(6))  # step's outputs when none is wanted
        self._work = (*plans, *gains, *derivatives, scratch, no_jacobian)

    def __call__(self, x: np.ndarray) -> tuple[float, float, int]:
        return self._mpc_step(x, self.us, self.xs, self.K, self.reg, *self._problem, self._work)


def swingup_initial_plan(horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """The controls (H,) and states (H+1, 6) of the initial plan of swingup's iLQR on
    ``shared_problem(horizon)`` from ``X0`` with key 0 (``DDPController.init``, as in
    ``bench_compare.replay``)."""
    import jax
    import jax.numpy as jnp

    from swingup.control import DDPController

    state = DDPController(shared_problem(horizon)).init(jnp.asarray(X0), jax.random.key(0))
    return np.asarray(state.us)[:, 0], np.asarray(state.xs)


def handwritten_mpc(states: np.ndarray, horizon: int, us0: np.ndarray, xs0: np.ndarray) -> dict:
    """The Numba iLQR solving from each of ``states`` (N, 6) in turn (swingup's closed-loop
    states), from the initial plan ``us0``, ``xs0``: per-solve times (the first, cold
    solve included, as for the other tools), iterations, costs, controls; ``compile_s``
    is the first call of a throw-away loop (Numba's compile and one solve)."""
    t0 = time.perf_counter()
    warm_up = HandwrittenILQR(horizon, us0, xs0)
    warm_up(np.asarray(states[0], dtype=float))
    compile_s = time.perf_counter() - t0
    loop = HandwrittenILQR(horizon, us0, xs0)
    times, controls, costs, iterations = [], [], [], []
    for x in np.asarray(states, dtype=float):
        t0 = time.perf_counter()
        u, cost, it = loop(x)
        times.append(time.perf_counter() - t0)
        controls.append(u)
        costs.append(cost)
        iterations.append(it)
    return {
        "times": np.array(times),
        "controls": np.array(controls)[:, None],
        "cost": np.array(costs),
        "iterations": np.array(iterations),
        "compile_s": compile_s,
    }


def handwritten_mppi_mpc(
    samples: int, horizon: int, states: np.ndarray, parallel: bool = False
) -> dict:
    """The Numba MPPI (``mppi_step``; with ``parallel`` the samples spread over Numba's
    threads) solving from each of ``states`` in turn, its plan shifted between the calls,
    on the paper's MPPI problem at ``dt_for(horizon)`` (pytorch_mppi's): per-solve times,
    controls, whether all were finite, the compile time and the thread count."""
    import numba

    k = kernels()
    step = k.mppi_step_parallel if parallel else k.mppi_step
    problem = (model_coefficients(), dt_for(horizon), np.array(PAPER_Q), PAPER_R, TERMINAL_SCALE)
    settings = (MPPI_TEMPERATURE, MPPI_SIGMA)
    eps, costs = np.zeros((samples, horizon)), np.zeros(samples)
    scratch = np.zeros((samples, 2, 6))  # each sample's state and next state
    t0 = time.perf_counter()
    step(
        np.asarray(states[0], float),
        np.zeros(horizon),
        eps,
        costs,
        scratch,
        True,
        *problem,
        *settings,
    )
    compile_s = time.perf_counter() - t0
    us = np.zeros(horizon)
    times, controls = [], []
    for x in np.asarray(states, dtype=float):
        t0 = time.perf_counter()
        controls.append(step(x, us, eps, costs, scratch, True, *problem, *settings))
        times.append(time.perf_counter() - t0)
    return {
        "times": np.array(times),
        "controls": np.array(controls),
        "finite": bool(np.isfinite(controls).all()),
        "compile_s": compile_s,
        "threads": numba.get_num_threads() if parallel else 1,
    }
