"""Regenerate the documentation's figures from the current code: ``python docs/make_figures.py``.

Each figure is the output of a ``swingup`` command with small settings, run in a
temporary folder and copied into ``docs/figures/``:

- ``run_default_ddp.png`` and ``run_default_ddp.gif``: ``swingup run`` (the ``default``
  preset, DDP, from hanging, 200 steps) and its animation;
- ``reproduce_fig2_downward.png`` and ``reproduce_fig5_phase.png``: ``swingup reproduce``
  (the ``paper`` preset, 3 runs per controller and start, no horizon study);
- ``reproduce_default_fig2_downward.png``: the same with ``--preset default``;
- ``sweep_success_vs_u_max.png`` and ``sweep_success_map.png``: ``swingup sweep`` of iLQR
  over three force limits, 12 episodes each.

It takes a few minutes on a 2-core CPU.  The compilation cache is left as the command
line sets it.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

FIGURES = Path(__file__).resolve().parent / "figures"

#: (command arguments, {file the command writes: name under docs/figures/}); a file is
#: relative to the command's ``--out`` folder, and ``{out}`` stands for that folder
JOBS = [
    (
        ["run", "--preset", "default", "--controller", "ddp", "--animate", "{out}.gif"],
        {"states.png": "run_default_ddp.png", "{out}.gif": "run_default_ddp.gif"},
    ),
    (
        ["reproduce", "--runs", "3", "--horizons", "", "--no-animations"],
        {
            "fig2_downward.png": "reproduce_fig2_downward.png",
            "fig5_phase.png": "reproduce_fig5_phase.png",
        },
    ),
    (
        ["reproduce", "--preset", "default", "--runs", "1", "--horizons", "", "--no-animations"],
        {"fig2_downward.png": "reproduce_default_fig2_downward.png"},
    ),
    (
        ["sweep", "-c", "ilqr", "--u-max", "30,10,5", "--episodes", "12", "--chunk-size", "12"],
        {
            "success_vs_u_max.png": "sweep_success_vs_u_max.png",
            "success_map.png": "sweep_success_map.png",
        },
    ),
]


def swingup(args: list[str], out: Path) -> None:
    """Run ``swingup ARGS --out OUT`` with this interpreter, failing loudly."""
    args = [a.replace("{out}", str(out)) for a in args]
    command = [sys.executable, "-m", "swingup", *args, "--out", str(out)]
    print("$ swingup", " ".join(args), flush=True)
    subprocess.run(command, check=True)


def main() -> None:
    FIGURES.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for i, (args, files) in enumerate(JOBS):
            out = Path(tmp) / f"job{i}"
            swingup(args, out)
            for source, name in files.items():
                shutil.copyfile(out / source.replace("{out}", str(out)), FIGURES / name)
                size = (FIGURES / name).stat().st_size
                print(f"  docs/figures/{name}: {size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
