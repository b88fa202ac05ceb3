"""Many closed-loop episodes at once: ``swingup sweep``.

    spec = SweepSpec(base=config.to_dict(), factors={"mismatch": [0.0, 0.2]}, episodes=100)
    summary = run_sweep(spec, "runs/sweep", workers=2)   # resumable
    print(summary_markdown(summary))

A sweep is a grid of cells (the values of each swept factor) times ``episodes`` random
episodes per cell, with common random numbers across cells; its work is split into
chunks that run in any order, here or in worker processes, and an interrupted sweep
resumes.  Success of an episode is ``swingup.metrics.episode_outcome`` with the spec's
criteria: the goal error reached and held for at least the last ``hold_steps`` steps
(40 = 2 s at the presets' 50 ms), the final cart position within ``cart_tolerance``
(0.1 m), and with an impulse, up at the impulse step and recovered after it.

Modules: ``spec`` (the spec, cells, episode draws, checks, resume comparison), ``chunks``
(one chunk's episodes and rows, worker processes), ``summary`` (statistics per cell,
Markdown), ``figures`` (plots), ``folder`` (running a sweep into its folder).
"""

from swingup.app.sweep.folder import run_sweep
from swingup.app.sweep.spec import SweepSpec, factor_values
from swingup.app.sweep.summary import summary_markdown

__all__ = ["SweepSpec", "factor_values", "run_sweep", "summary_markdown"]
