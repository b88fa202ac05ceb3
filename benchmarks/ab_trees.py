"""A/B of the warm MPC step between two source trees, in interleaved worker processes.

This machine's speed swings by 2x within minutes, so two trees timed one after another
(or in alternating processes) differ by more than most changes.  Here each tree gets one
long-lived worker process; both are pinned to the same core, and the driver has them run
blocks of calls in turn (ABBA order), so a slow phase slows both alike.  The figure to
read is the median over rounds of the per-round ratio B / A.  Each worker runs a case's
closed loop (`simulate_timed`, 200 steps), then times its compiled step replaying
steps 100-199 of that loop (`--first 0`: steps 0-99, the swing-up).  A case is a
`swingup bench` case or PRESET/CONTROLLER.  Run the same tree on both sides first: the
ratio should be 1.00 (0.95-1.00 measured).  Pinned to one core, a change that
makes XLA's kernels smaller can look faster and be slower on both cores, where XLA:CPU
splits large kernels between them (storing the tangents in DDP's batched tensor
measured 0.75 pinned, 1.13 with ``--core ''``); check such a change unpinned too.

    git worktree add /tmp/base HEAD~1
    python benchmarks/ab_trees.py /tmp/base/src src --cases ddp-paper-H10,ilqr-H50
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np


def worker(core: str, first: int, cases: list[str]) -> None:
    """Pin to ``core`` (if given and the OS allows), build each case's compiled step, then
    answer stdin lines 'CASE N' with the mean microseconds per call of N calls of steps
    ``first`` to ``first + 99``.  A case is a bench case or PRESET/CONTROLLER."""
    if core and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {int(core)})
    import jax
    import jax.numpy as jnp

    import swingup

    try:
        from swingup.app import bench, build_controller, build_plant, get_preset
        from swingup.app.config import apply_overrides
    except ModuleNotFoundError:  # the single-package tree
        from swingup.config import apply_overrides
        from swingup.experiments import build_controller, build_plant, get_preset

        from swingup import bench

    try:
        from swingup.control.realtime import compile_step
    except ImportError:  # a tree whose realtime module has no compile_step
        from swingup.control.realtime import CompiledStep as compile_step
    from swingup.sim import simulate_timed

    src = os.environ["PYTHONPATH"]
    if not os.path.abspath(swingup.__file__).startswith(src + os.sep):
        sys.exit(f"worker imported swingup from {swingup.__file__}, not from {src}")

    def build(name: str):
        """(config, controller, plant) of a bench case or PRESET/CONTROLLER, 200 steps."""
        if name in bench.CASES:
            return bench.case_controller(name, 200)
        preset, slash, controller = name.partition("/")
        if not slash:
            sys.exit(f"unknown case {name!r}: a `swingup bench` case or PRESET/CONTROLLER")
        overrides = {"controller": controller, "steps": 200}
        config = apply_overrides(get_preset(preset), overrides)
        return config, build_controller(config), build_plant(config)

    steps = {}
    for name in cases:
        config, controller, plant = build(name)
        run = simulate_timed(controller, plant, jnp.asarray(config.x0), 200, jax.random.key(0))
        states = np.asarray(run.states)
        step = compile_step(controller, states[0], jax.random.key(0))
        for x in states[:first]:
            step(x)
        steps[name] = (step, states[first : first + 100].copy())
    print("ready", flush=True)
    for line in sys.stdin:
        name, calls = line.split()
        step, states = steps[name]
        t0 = time.perf_counter()
        for i in range(int(calls)):
            step(states[i % len(states)])
        print(1e6 * (time.perf_counter() - t0) / int(calls), flush=True)


def start(src: str, cases: list[str], core: str, first: int) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.path.abspath(src), SWINGUP_CACHE_DIR="")
    command = [sys.executable, __file__, "--worker", core, str(first), *cases]
    return subprocess.Popen(
        command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env
    )


def reply(workers: dict, label: str, line: str | None = None) -> str:
    """Send ``line`` (if any) to worker ``label`` and return its next answer; stop both
    workers and exit with a message if it has died."""
    process = workers[label]
    try:
        if line is not None:
            process.stdin.write(line + "\n")
            process.stdin.flush()
        answer = process.stdout.readline().strip()
    except BrokenPipeError:
        answer = ""
    if not answer:
        for other in workers.values():
            other.kill()
        sys.exit(f"worker {label} died (exit code {process.wait()}; its error is above)")
    return answer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("a", help="src folder of tree A (the baseline)")
    parser.add_argument("b", help="src folder of tree B")
    parser.add_argument(
        "--cases",
        default="ilqr-paper-H10,ddp-paper-H10",
        help="bench cases or PRESET/CONTROLLER (e.g. default/mppi)",
    )
    parser.add_argument("--first", type=int, default=100, help="first replayed step (0-100)")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--calls", type=int, default=500, help="calls per block")
    last_cpu = str((os.cpu_count() or 1) - 1)
    parser.add_argument("--core", default=last_cpu, help="CPU to pin both workers to ('' = none)")
    args = parser.parse_args()
    cases = args.cases.split(",")
    for src in (args.a, args.b):
        if not os.path.isfile(os.path.join(src, "swingup", "__init__.py")):
            sys.exit(f"{src} is not a src folder: it has no swingup/__init__.py")
    if not 0 <= args.first <= 100:
        sys.exit(f"--first must be within 0-100, got {args.first}")
    workers = {
        label: start(src, cases, args.core, args.first)
        for label, src in (("A", args.a), ("B", args.b))
    }
    for label in workers:
        if reply(workers, label) != "ready":
            sys.exit(f"worker {label} did not start")
    times = {(label, case): [] for label in workers for case in cases}
    for r in range(args.rounds):
        for case in cases:
            for label in ("A", "B") if r % 2 == 0 else ("B", "A"):
                times[label, case].append(float(reply(workers, label, f"{case} {args.calls}")))
    for case in cases:
        a, b = np.array(times["A", case]), np.array(times["B", case])
        ratio = b / a
        print(
            f"{case}: A {np.median(a):.1f} us, B {np.median(b):.1f} us per call; B / A "
            f"{np.median(ratio):.3f} (rounds p25 {np.percentile(ratio, 25):.3f}, "
            f"p75 {np.percentile(ratio, 75):.3f})"
        )
    for process in workers.values():
        process.stdin.close()
        process.wait()


if __name__ == "__main__":
    if sys.argv[1:2] == ["--worker"]:
        worker(sys.argv[2], int(sys.argv[3]), sys.argv[4:])
    else:
        main()
