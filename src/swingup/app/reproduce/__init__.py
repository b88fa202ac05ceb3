"""``swingup reproduce``: the paper's section III rerun, table for table and figure for figure.

    from swingup.app import get_preset
    from swingup.app.reproduce import reproduce, save

    raw = reproduce(get_preset("paper"), runs=10)     # dict of numpy arrays
    save("runs/reproduce", raw, get_preset("paper"))  # raw.npz, config.json, tables, figures

The experiment (paper section III): DDP (full second order), iLQR (what the authors' code
ran) and MPPI, from the three initial states of eq. (14) -- both rods at 45, 90 and 180
degrees -- ``runs`` runs each, run r with the PRNG key ``jax.random.key(seed + r)``
(MPPI's noise; DDP's random initial control sequence, the paper's Algorithm 1).  So run r
from a state is exactly ``swingup run --preset P --controller C --x0 ... --seed <seed + r>``
(P the reproduced preset, ``paper`` by default).

- Runs: by default every run goes through ``sim.simulate_timed`` (one compiled controller
  step called from Python, each call timed after ``block_until_ready``, compile time kept
  apart), so trajectories and timings come from the same runs and each controller is
  compiled once.  With ``batched=True`` all runs of a controller are one compiled call,
  ``vmap`` of ``sim.simulate`` over runs and initial states, and only the first
  ``timed_runs`` runs of each state are repeated through the timed path (the report says
  how far they agree).  Under ``vmap`` a solver's while-loop runs until its slowest lane
  stops and the batched program is a second compilation, so on a 2-core CPU batching was
  the slower choice (measured on the shared machine, whole command: paper preset 170 s
  batched vs 137 s timed; default preset 9 min 42 s vs 4 min 31 s, of which DDP 223 s
  batched vs 116 s timed); it pays where many cores or an accelerator run the lanes in
  parallel.
- Horizon study (the paper's claim that long horizons make DDP's backward pass
  ill-conditioned): one open-loop full-DDP solve from hanging per run and horizon in
  ``horizons``, from the random initial controls of Algorithm 1.

Everything written (``tables``, ``verdicts``, the figures) is a function of the raw arrays
that ``save`` stores in ``raw.npz`` and of ``config.json``, so ``swingup plot DIR``
rebuilds all of it without rerunning (``write_outputs``).

Modules: ``paper`` (what the paper reports), ``runs`` (the runs into raw arrays),
``tables`` (per-run metrics, Table I, convergence), ``verdicts`` (the paper's claims),
``report`` (Markdown), ``folder`` (raw.npz and config.json, everything derived).
"""

from swingup.app.reproduce.folder import load, save, write_outputs
from swingup.app.reproduce.paper import paper_states
from swingup.app.reproduce.runs import reproduce
from swingup.app.reproduce.tables import convergence, run_metrics, table1
from swingup.app.reproduce.verdicts import verdicts

__all__ = [
    "convergence",
    "load",
    "paper_states",
    "reproduce",
    "run_metrics",
    "save",
    "table1",
    "verdicts",
    "write_outputs",
]
