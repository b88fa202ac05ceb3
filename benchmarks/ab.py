"""A/B timing of two source trees of swingup on the same machine, interleaved.

    python benchmarks/ab.py OLD_SRC NEW_SRC [--rounds 3]

e.g. ``git archive <commit> src | tar -x -C /tmp/old`` then
``python benchmarks/ab.py /tmp/old/src src``.  Each round starts one fresh process per
tree (PYTHONPATH first), which times, at the ``paper`` preset (H = 10) from a fixed warm
plan: an iLQR and a DDP solve of exactly 3 iterations, and one MPPI solve (K = 100); the
medians of the rounds and the ratios old / new are printed.  Interleaving makes the
ratios meaningful on a busy machine, where absolute times are not.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

PROBE = r"""
import json, time, jax, jax.numpy as jnp, numpy as np
import swingup
from swingup.config import apply_overrides
from swingup.experiments import build_controller, build_problem, get_preset
from swingup.solvers import ddp, mppi

def median_ms(fn, *args, calls=300):
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))

problem = build_problem(get_preset("paper"))
x0 = jnp.array([0.0, 0.0, 0.3, 0.0, 0.3, 0.0])
us = 0.5 * jnp.ones((10, 1))
out = {}
for name, second in (("ilqr_3it_ms", False), ("ddp_3it_ms", True)):
    s = ddp.DDPSettings(3, second, tolerance=0.0)
    out[name] = median_ms(jax.jit(lambda p, x, u: ddp.solve(p, x, u, s).cost), problem, x0, us)
c = build_controller(apply_overrides(get_preset("paper"), {"controller": "mppi"}))
f = jax.jit(lambda p, k: mppi.solve(p, x0, us, k, c.settings).cost)
out["mppi_K100_ms"] = median_ms(f, c.problem, jax.random.key(0))
print(json.dumps(out))
"""


def probe(src: str) -> dict:
    env = {**os.environ, "PYTHONPATH": os.path.abspath(src)}
    run = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, check=True, capture_output=True, text=True
    )
    return json.loads(run.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description="A/B timing of two swingup source trees")
    parser.add_argument("old")
    parser.add_argument("new")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    rounds = {"old": [], "new": []}
    for _ in range(args.rounds):
        rounds["old"].append(probe(args.old))
        rounds["new"].append(probe(args.new))
    med = {
        side: {k: sorted(r[k] for r in runs)[len(runs) // 2] for k in runs[0]}
        for side, runs in rounds.items()
    }
    med["old_over_new"] = {k: med["old"][k] / med["new"][k] for k in med["old"]}
    med["loadavg_1min"] = os.getloadavg()[0]
    print(json.dumps(med, indent=2))


if __name__ == "__main__":
    main()
