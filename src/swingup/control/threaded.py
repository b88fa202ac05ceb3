"""MPPI's real-time step with its samples spread over host threads.

XLA:CPU runs a program's loops on one core: MPPI's rollouts, a loop over blocks of
samples around a loop over time, use one core however many the machine has (only the
draw of the noise, one flat loop, is split over the cores).  ``ThreadedMPPIStep`` runs
the B blocks of samples (``mppi_noise.block_shape``) as at most ``threads`` parts of
equal size, each drawn and rolled out by a call of one compiled program
(``mppi.sample_blocks`` of its block range) on its own host thread; JAX releases the
GIL while a program runs, so the parts run at once.  One more program weighs all parts
(``mppi.weigh``) and, after the last of ``iterations`` updates, ends the step as
``MPPIController.step`` does.  ``MPPIController.compile_step`` makes this step.

The numbers are those of the one-program step: the noise of each sample depends on the
key and its index only (``mppi_noise._counters``), each part's rollouts are the same
arithmetic, and the weights and the update are computed over all samples at once, in
the same order.  Where B is not a multiple of the part size, the last part draws fewer
than a part's blocks of padding (weight 0).  Closed loops of the `paper` and `default`
presets gave bit-identical controls (``tests/test_threaded.py`` checks one); with
K = 1024 they differ from the first step at rounding level (~1e-14 N), as do steps inside
the hand-over region (4e-12 N; XLA compiles that path into another program), and so may
the region test itself for a state on its boundary.  A closed loop can amplify such
differences (0.27 N after 100 steps in one check).  K = 4096,
H = 50, float32 on two cores: 0.65x the time of one thread, K = 1024 0.99x
(the development CPU).

A step costs ``iterations`` x (one call per part, at once, + one call), one call more with
a ``feedback`` (the region test, as the one-program step skips the sampling inside the
region), each call some 10-20 us of dispatch.  At K = 4096 (0.92 ms a step, profiled):
handing the part to the worker 0.017 ms, the two parts 0.75 ms at once (as long as one
alone), waiting for the worker's 0.05 ms more, the weighing and the end of the step
0.09 ms.  Worth it where the rollouts take a millisecond, not at K = 1024.
"""

from __future__ import annotations

import queue
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np

from swingup.control.realtime import (
    CompiledStep,
    Packing,
    cached,
    compiler_options,
    in_one_loop,
    program_key,
)
from swingup.solvers import mppi, mppi_noise, precision


class _Worker:
    """A daemon thread that runs the calls handed to it, one after another.  Handing a
    call over and back costs a queue operation each (``concurrent.futures``' executor
    took 28 us to submit a call here).  Calls are numbered, so that the result of a call
    whose caller gave up on it (an exception, Ctrl-C) is never taken for a later one's."""

    def __init__(self) -> None:
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        self._results: queue.SimpleQueue = queue.SimpleQueue()
        self._started = 0
        threading.Thread(target=self._serve, name="swingup-mppi", daemon=True).start()

    def _serve(self) -> None:
        while True:
            number, fn, args = self._calls.get()
            try:
                self._results.put((number, True, fn(*args)))
            except BaseException as error:  # handed to the caller by ``outcome``
                self._results.put((number, False, error))

    def start(self, fn, *args) -> None:
        self._started += 1
        self._calls.put((self._started, fn, args))

    def outcome(self) -> tuple[bool, object]:
        """(True, the last call's result) or (False, the exception it raised), waiting
        for it; the results of earlier calls still queued are dropped."""
        while True:
            number, ok, value = self._results.get()
            if number == self._started:
                return ok, value


_workers: list[_Worker] = []
#: One threaded step at a time uses the shared workers.
_lock = threading.Lock()


def workers(count: int) -> list[_Worker]:
    """``count`` worker threads, shared by the threaded steps of the process."""
    while len(_workers) < count:
        _workers.append(_Worker())
    return _workers[:count]


def parts_of(controller) -> tuple[int, int]:
    """(parts, blocks per part): the B blocks of samples of an ``MPPIController`` in at
    most ``threads`` parts of equal size, the last one padded."""
    blocks, _ = mppi_noise.block_shape(controller.settings)
    per = -(-blocks // min(controller.threads, blocks))
    return -(-blocks // per), per


class _Programs:
    """The compiled phases of a threaded MPPI step (``ThreadedMPPIStep``); each takes the
    step's carry vector (``realtime.Packing`` of (u, info, controller state)) as
    ``CompiledStep``'s program does, and those that end the step return the next one."""

    def __init__(self, controller, x0: jax.Array, state):
        t0 = time.perf_counter()
        problem, s, feedback = controller.problem, controller.settings, controller.feedback
        parts, per = parts_of(controller)
        u, _, info = jax.eval_shape(controller.step, x0, state)
        carry = Packing((u, info, state))
        self.carry, self.outputs = carry, (u, info)

        wf = precision.in_dtype(s.dtype, feedback)  # the feedback in work precision

        def work(x, state, us, i):
            """Problem, settings, state, plan and sigma of update ``i`` in work precision:
            update 0 starts from the step's plan as ``mppi.prepare`` cleans it, a later
            one from the plan ``us`` (float64) the update before returned, as it is."""
            wp, ws, wx, wus = mppi.in_work_precision(problem, s, x, us)
            wx, start, sigma = mppi.prepare(wp, wx, state.us.astype(wus.dtype), ws)
            return wp, ws, wx, jnp.where(i == 0, start, wus), sigma

        def part(x, vector, us, i, first):
            """Blocks ``first`` .. ``first + per - 1`` of update ``i``, rolled out."""
            state = carry.unpack(vector)[2]
            wp, ws, wx, wus, sigma = work(x, state, us, i)
            keys = jax.random.split(jax.random.split(state.key)[1], s.iterations)
            sigma_i = sigma * ws.sigma_decay**i
            return mppi.sample_blocks(wp, ws, wx, wus, keys[i], sigma_i, first, per, wf)

        def merge(x, vector, us, i, rolled):
            """The plan (float64) after update ``i`` from the parts ``rolled``."""
            wp, ws, _, wus, _ = work(x, carry.unpack(vector)[2], us, i)
            return mppi.combine(wp, ws, wus, rolled)[0].astype(jnp.float64)

        def end(x, state, wus, effective_samples, best, inside):
            """The next carry vector after the solve that ends with the plan ``wus`` (work
            precision), as ``MPPIController.step`` ends."""
            wp, _, wx, _ = mppi.in_work_precision(problem, s, x, state.us)
            res = mppi.finish(wp, wx, wus, effective_samples, best, inside, wf)
            key = jax.random.split(state.key)[0]
            u, new_state, info = controller.conclude(state, key, precision.in_float64(res))
            return carry.pack((u, info, new_state))

        def last(x, vector, us, i, rolled):
            """The last update, ``i``, and the end of the step."""
            state = carry.unpack(vector)[2]
            wp, ws, _, wus, _ = work(x, state, us, i)
            new_us, ess, best = mppi.combine(wp, ws, wus, rolled)
            return end(x, state, new_us, ess, best, jnp.asarray(False))

        def handed_over(x, vector):
            """The step where the feedback takes over: no sampling."""
            state = carry.unpack(vector)[2]
            nan = jnp.asarray(jnp.nan)
            return end(x, state, work(x, state, state.us, 0)[3], nan, nan, jnp.asarray(True))

        def in_region(x, vector):
            """Whether the feedback takes over at ``x``.  This program's rounding may
            differ from the one-program step's test: a state on the region's boundary
            could be handed over by one and not by the other."""
            wp, _, wx, _ = mppi.in_work_precision(problem, s, x, carry.unpack(vector)[2].us)
            return wf.takes_over(wp, wx)

        options = compiler_options(controller)

        def compiled(fn, *args, donate=()):
            jitted = jax.jit(in_one_loop(fn), compiler_options=options, donate_argnums=donate)
            return jitted.lower(*args).compile()

        vector = jax.ShapeDtypeStruct((carry.size,), jnp.float64)
        self.no_plan = np.zeros(state.us.shape)  # the plan argument of update 0: unused
        index, first = np.int32(0), np.uint32(0)
        self.part = compiled(part, x0, vector, self.no_plan, index, first)
        rolled = [jax.eval_shape(part, x0, vector, self.no_plan, index, first)] * parts
        self.last = compiled(last, x0, vector, self.no_plan, index, rolled, donate=1)
        self.merge, self.in_region, self.handed_over = None, None, None
        if s.iterations > 1:
            self.merge = compiled(merge, x0, vector, self.no_plan, index, rolled)
        if feedback is not None:
            self.in_region = compiled(in_region, x0, vector)
            self.handed_over = compiled(handed_over, x0, vector, donate=1)
        self.firsts = [np.uint32(p * per) for p in range(parts)]  # each part's first block
        self.iterations = s.iterations
        self.compile_time = time.perf_counter() - t0


class ThreadedMPPIStep(CompiledStep):
    """``MPPIController.step`` for a loop of calls ``u = step(x)``, its samples spread over
    ``controller.threads`` host threads; ``realtime.CompiledStep``'s interface (``info``,
    ``state``, ``compile_time``, ``from_cache``)."""

    def _compile(self, controller, x0: jax.Array, state):
        key = ("threaded", *program_key(controller, x0, state))
        return cached(key, lambda: _Programs(controller, x0, state))

    def _rollouts(self, x, vector, us, i: int) -> list:
        """The parts of update ``i``: the first on this thread, the others on workers."""
        p, index = self._program, np.int32(i)
        helpers = workers(len(p.firsts) - 1)
        for worker, first in zip(helpers, p.firsts[1:], strict=True):
            worker.start(p.part, x, vector, us, index, first)
        mine = p.part(x, vector, us, index, p.firsts[0])
        outcomes = [w.outcome() for w in helpers]  # a result left by a failed step is dropped
        for ok, value in outcomes:
            if not ok:
                raise value
        return [mine, *(value for _, value in outcomes)]

    def _advance(self, x, vector: jax.Array) -> jax.Array:
        # x stays a NumPy array: each call puts it into a buffer in 2-3 us, where
        # jnp.asarray took 49 us
        p = self._program
        with _lock:
            if p.in_region is not None and bool(p.in_region(x, vector)):
                return p.handed_over(x, vector)
            us = p.no_plan
            for i in range(p.iterations - 1):
                us = p.merge(x, vector, us, np.int32(i), self._rollouts(x, vector, us, i))
            i = p.iterations - 1
            return p.last(x, vector, us, np.int32(i), self._rollouts(x, vector, us, i))
