"""A controller's step compiled for a real-time loop: ``u = step(x)``, one call per tick.

At the ``paper`` settings the arithmetic of a warm iLQR step is 20-40 us on this CPU, but
a plain ``jax.jit`` call of ``controller.step`` took 0.27-0.44 ms (profiled with
``jax.profiler``).  The rest went to three per-call costs:

1. Thread hand-offs.  With asynchronous dispatch the call returns at once, a worker
   thread runs the program, and ``block_until_ready`` sleeps on a futex until it is
   done.  XLA:CPU's thunk executor also runs any program of more than 8 kernels
   concurrently on its thread pool.  Each hand-off costs 20-60 us of wake-up latency,
   more than the solve itself.
2. Buffers: about a microsecond for every array passed in or returned.
3. Parameter arithmetic that XLA hoists out of the solver loops (loop-invariant code
   motion) and then runs as dozens of separate kernels.

``CompiledStep`` removes all three and keeps the controller generic (any ``init``/
``step`` pytree, a user's ``jax.numpy`` system included):

- the whole step runs inside one ``while_loop`` that executes once.  Its trip count is
  hidden behind an optimisation barrier so XLA cannot inline it; the small-loop setting
  (``swingup.xla_flags``) then compiles it as a single kernel (if its bytes fit; else it
  still runs, only slower), and loop-invariant code motion is off for this program so
  nothing is hoisted back out.  The executor sees at most a couple of kernels and runs
  them in order on the calling thread;
- dispatch is synchronous (``swingup.configure()`` turns JAX's asynchronous CPU dispatch off);
- the controller is closed over, so its parameters are compile-time constants (XLA
  folds them: DDP's warm step 0.155 -> 0.11 ms against passing them in), and what the
  step carries from one call to the next -- last control, step info, controller state
  -- travels as one float64 vector, donated and updated in place, the program's only
  output; the host copies its head (control and info) out of a zero-copy view (a second
  output for the head cost ~2 us more per call).  Compiled steps are kept by the
  controller's layout *and* values, so another episode of the same controller (another
  seed, another start) reuses its program without compiling again (``MAX_CACHED``
  programs are kept);
- ``controller.step`` is traced once, and XLA skips the passes the controller names in
  ``xla_disabled_passes`` (``compiler_options``).

Packing to float64 is exact for float32/float64 leaves, booleans, 8-32-bit integers and
PRNG keys (carried as their raw ``uint32`` data); 64-bit integers must stay below 2**53
(step counters do).
"""

from __future__ import annotations

import os
import re
import time
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.extend
import jax.numpy as jnp
import numpy as np

from swingup.errors import ConfigError

#: XLA passes no compiled step runs: keep loop-invariant work inside the single kernel.
ALWAYS_DISABLED_PASSES = ("while-loop-invariant-code-motion",)


def compiler_options(controller) -> dict:
    """XLA options of ``controller``'s compiled step: ``ALWAYS_DISABLED_PASSES``, the passes the
    controller's class names in ``xla_disabled_passes`` (if any; measured per solver:
    DDP/iLQR skip one that only slows their compile, MPPI needs it) and those the user
    disabled in ``XLA_FLAGS`` (which this option would otherwise override)."""
    user = re.findall(r"--xla_disable_hlo_passes=(\S+)", os.environ.get("XLA_FLAGS", ""))
    named = getattr(controller, "xla_disabled_passes", ())
    passes = (*ALWAYS_DISABLED_PASSES, *((named,) if isinstance(named, str) else named))
    passes += tuple(p for flag in user for p in flag.split(",") if p and p not in passes)
    return {"xla_disable_hlo_passes": ",".join(passes)}


def _is_key(leaf) -> bool:
    return jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key)


#: Leaves that are data: what ``Packing`` carries and ``jax.jit`` takes as arguments.
ARRAY_LIKE = (jax.Array, np.ndarray, np.generic, float, int, bool)


def check_data(tree: Any) -> None:
    """ConfigError unless every leaf of ``tree`` is an array or a number (or the shape of
    one): an opaque object (a system written as a plain class) cannot be compiled in."""
    described = (*ARRAY_LIKE, jax.ShapeDtypeStruct)  # shapes of a traced step's outputs
    opaque = [type(a).__name__ for a in jax.tree.leaves(tree) if not isinstance(a, described)]
    if opaque:
        raise ConfigError(
            f"a compiled step needs a pytree of arrays, but {opaque[0]} is a leaf: register "
            "the class as a pytree (e.g. jax.tree_util.register_dataclass) so that its "
            "parameters are arrays"
        )


class Packing:
    """A pytree of arrays <-> one float64 vector, for a fixed structure (``example``)."""

    def __init__(self, example: Any):
        leaves, self.treedef = jax.tree.flatten(example)
        check_data(leaves)
        leaves = [a if hasattr(a, "dtype") else np.asarray(a) for a in leaves]
        self.key_impls = [jax.random.key_impl(a) if _is_key(a) else None for a in leaves]
        raw = [jax.random.key_data(a) if _is_key(a) else a for a in leaves]
        for a in raw:
            dtype = np.dtype(a.dtype)
            exact = dtype.kind == "b" or (dtype.kind in "iuf" and dtype.itemsize <= 8)
            if not exact:
                raise ConfigError(f"cannot carry a {dtype} array in a compiled step")
        self.shapes = [tuple(np.shape(a)) for a in raw]
        self.dtypes = [np.dtype(a.dtype) for a in raw]
        self.offsets = np.cumsum([0] + [int(np.prod(s, dtype=int)) for s in self.shapes])
        self.size = int(self.offsets[-1])
        self._key = (self.treedef, tuple(self.shapes), tuple(self.dtypes), tuple(self.key_impls))

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other) -> bool:
        return isinstance(other, Packing) and self._key == other._key

    def _raw_leaves(self, tree: Any) -> list:
        pairs = zip(self.treedef.flatten_up_to(tree), self.key_impls, strict=True)
        return [jax.random.key_data(a) if impl else a for a, impl in pairs]

    def pack(self, tree: Any) -> jax.Array:
        """``tree`` as one float64 vector, traceable."""
        raw = self._raw_leaves(tree)
        return jnp.concatenate([jnp.ravel(a).astype(jnp.float64) for a in raw] + [jnp.zeros(0)])

    def pack_host(self, tree: Any) -> np.ndarray:
        """``pack`` on the host, without JAX dispatch (for a concrete ``tree``)."""
        raw = self._raw_leaves(tree)
        return np.concatenate([np.ravel(np.asarray(a, dtype=np.float64)) for a in raw] + [[]])

    def _pieces(self, vector):
        o = self.offsets
        return [
            vector[o[i] : o[i + 1]].reshape(shape).astype(dtype)
            for i, (shape, dtype) in enumerate(zip(self.shapes, self.dtypes, strict=True))
        ]

    def unpack(self, vector: jax.Array) -> Any:
        """The pytree back, traceable (PRNG keys re-wrapped)."""
        pieces = self._pieces(vector)
        leaves = [
            jax.random.wrap_key_data(a, impl=impl) if impl else a
            for a, impl in zip(pieces, self.key_impls, strict=True)
        ]
        return self.treedef.unflatten(leaves)

    def unpack_host(self, vector: np.ndarray) -> Any:
        """The pytree back as NumPy arrays (PRNG keys as their raw data)."""
        return self.treedef.unflatten(self._pieces(np.asarray(vector)))


def run_once(fn, *args):
    """``fn(*args)``, whose result has the structure of ``args[-1]``, inside a while loop
    that runs exactly once, which XLA cannot prove: small enough, it becomes a single
    kernel (see the module docstring).  ``args[-1]`` is the loop's carry."""
    start = jax.lax.optimization_barrier(jnp.array(0, dtype=jnp.int32))

    def body(carry):
        return (carry[0] + 1, *carry[1:-1], fn(*carry[1:]))

    return jax.lax.while_loop(lambda c: c[0] < 1, body, (start, *args))[-1]


def in_one_loop(fn):
    """``fn`` evaluated by ``run_once``, its carry zeros of the result's structure: a
    program small enough becomes a single kernel instead of one kernel per operation."""

    def wrapped(*args):
        zeros = jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), jax.eval_shape(fn, *args))
        return run_once(lambda *a: fn(*a[:-1]), *args, zeros)

    return wrapped


#: Compiled steps kept (least recently used dropped first).
MAX_CACHED = 16
_programs: OrderedDict = OrderedDict()


class _Program(NamedTuple):
    """A controller's compiled ``(x, carry) -> new carry`` and what it needs."""

    executable: Any
    carry: Packing  # (u, info, controller state) <-> the carry vector
    outputs: Any  # ShapeDtypeStructs of (u, info): the head of the carry
    compile_time: float  # seconds: tracing, lowering and XLA compilation


def program_key(controller, x0, state) -> tuple:
    """What a compiled step depends on: the controller's layout *and* values, the layout
    of its state and the state's shape."""
    layout = Packing(controller)
    return (layout, Packing(state), x0.shape, x0.dtype, layout.pack_host(controller).tobytes())


def cached(key: tuple, build: Callable[[], Any]) -> tuple[Any, bool]:
    """(``build()``, False) the first time for ``key``, then (the same value, True); the
    least recently used of more than ``MAX_CACHED`` values is dropped."""
    if key in _programs:
        _programs.move_to_end(key)
        return _programs[key], True
    _programs[key] = build()
    while len(_programs) > MAX_CACHED:
        _programs.popitem(last=False)
    return _programs[key], False


def _program(controller, x0, state) -> tuple[_Program, bool]:
    """(``controller``'s compiled step, whether it came from the cache) (``cached`` by
    ``program_key``).

    ``controller.step`` is traced once: its jaxpr gives the shapes of (u, info), which
    fix the carry's layout, and the compiled program evaluates that same jaxpr (the
    `default` preset's DDP step takes 1.6-2 s to trace)."""

    def build() -> _Program:
        t0 = time.perf_counter()
        # traced on plain (not weakly typed) arrays, as the carry will unpack them
        abstract = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype), (x0, state))
        traced, (u, new_state, info) = jax.make_jaxpr(controller.step, return_shape=True)(*abstract)
        out_tree = jax.tree.structure((u, new_state, info))
        step_of = jax.extend.core.jaxpr_as_fun(traced)
        carry = Packing((u, info, state))

        def step(x, vector):
            def once(x, vector):
                _, _, s = carry.unpack(vector)
                leaves = step_of(*jax.tree.leaves((x, s)))
                control, s, step_info = jax.tree.unflatten(out_tree, leaves)
                return carry.pack((control, step_info, s))

            return run_once(once, x, vector)

        jitted = jax.jit(step, donate_argnums=1, compiler_options=compiler_options(controller))
        vector = jax.ShapeDtypeStruct((carry.size,), jnp.float64)
        executable = jitted.lower(abstract[0], vector).compile()
        return _Program(executable, carry, (u, info), time.perf_counter() - t0)

    return cached(program_key(controller, x0, state), build)


@jax.jit
def _init(controller, x0, key):
    """``controller.init(x0, key)``, compiled."""
    return controller.init(x0, key)


def _checked_state(x, dim: int, name: str = "state"):
    """``x`` as a float64 array of shape (``dim``,) (a float64 JAX array as it is), or a
    ``ConfigError`` that names ``name``."""
    if not (isinstance(x, jax.Array) and x.dtype == jnp.float64):
        x = np.asarray(x, dtype=float)
    if x.shape != (dim,):
        raise ConfigError(f"{name} must have shape ({dim},), got {x.shape}")
    return x


def compile_step(controller: Any, x0: jax.Array, key: jax.Array):
    """``controller``'s step for a real-time loop: the one the controller supplies (its
    ``compile_step(x0, key)``, e.g. MPPI's samples on several threads), else a
    ``CompiledStep``."""
    own = getattr(controller, "compile_step", None)
    return CompiledStep(controller, x0, key) if own is None else own(x0, key)


class CompiledStep:
    """``controller.step`` compiled once for a loop of calls ``u = step(x)``.

    ``step.info`` is the last call's ``StepInfo`` (NumPy scalars), ``step.state`` the
    controller's state, ``step.compile_time`` the seconds that tracing, lowering and
    compiling the program took (``step.from_cache``: it was compiled earlier in this
    process, for the same controller, and reused now).  Each call returns the control as
    a NumPy array of shape (m,).
    """

    def __init__(self, controller: Any, x0: jax.Array, key: jax.Array):
        x0 = jnp.asarray(x0, dtype=float)
        problem = getattr(controller, "problem", None)
        self.state_dim = x0.shape[0] if problem is None else problem.state_dim
        x0 = _checked_state(x0, self.state_dim, "x0")
        check_data(controller)
        state = _init(controller, x0, key)
        program, self.from_cache = self._compile(controller, x0, state)
        self._program, self._carry = program, program.carry
        self.compile_time = program.compile_time
        zeros = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), program.outputs)
        self._host = Packing(zeros)
        self._vector = jnp.asarray(self._carry.pack_host((*zeros, state)))
        self._last = np.zeros(self._host.size)
        u_leaves = jax.tree.leaves(zeros[0])
        self._u = u_leaves[0] if len(u_leaves) == 1 else None  # the usual (m,) array

    def _compile(self, controller: Any, x0: jax.Array, state: Any) -> tuple[Any, bool]:
        """(the program, whether it came from the cache): what ``_advance`` runs, with
        ``carry``, ``outputs`` and ``compile_time`` as in ``_Program``."""
        return _program(controller, x0, state)

    def _advance(self, x, vector: jax.Array) -> jax.Array:
        """The carry vector after the step from ``x`` (``vector`` donated)."""
        return self._program.executable(x, vector)

    def __call__(self, x) -> np.ndarray:
        self._vector = self._advance(_checked_state(x, self.state_dim), self._vector)
        # the head, copied out of a view that is gone before the next call donates it
        self._last = np.asarray(self._vector)[: self._host.size].copy()
        if self._u is not None:  # one array, packed first: slice it (no unflatten)
            return self._last[: self._u.size].reshape(self._u.shape).astype(self._u.dtype)
        return self._host.unpack_host(self._last)[0]

    @property
    def info(self) -> Any:
        return self._host.unpack_host(self._last)[1]

    @property
    def state(self) -> Any:
        return self._carry.unpack(self._vector)[2]
