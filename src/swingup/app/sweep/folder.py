"""Run or resume a sweep in its folder.

Files: ``spec.json`` (the ``SweepSpec``), ``chunks/*.csv`` (one per chunk, written as each
finishes), then ``episodes.csv`` (one row per episode), ``summary.md``, the plots and
``summary.json`` -- last, so that its presence marks a complete sweep.  A sweep that is
interrupted resumes by skipping the chunks whose file exists; a folder that holds another
sweep is refused.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from swingup.app.csvfiles import read_rows, write_csv
from swingup.app.output import atomic_open, prepare_output_dir, write_json
from swingup.app.sweep.chunks import ChunkTask, map_chunks, plan_chunks
from swingup.app.sweep.figures import plot_success_map, plot_success_vs_factors
from swingup.app.sweep.spec import SweepSpec, check_no_repeats, check_spec, without_speed_settings
from swingup.app.sweep.summary import summarize, summary_markdown
from swingup.errors import ConfigError

SUMMARY_FILE = "summary.json"


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run (or resume) the sweep into ``out``; return the summary.

    ``progress(done, total)`` counts episodes (finished chunks found on disk count as done).
    """
    check_spec(spec)
    out = prepare_output_dir(out)
    spec_path = out / "spec.json"
    if spec_path.exists():
        old = json.loads(spec_path.read_text())
        if without_speed_settings(old) != without_speed_settings(spec.to_dict()):
            raise ConfigError(
                f"{str(out)!r} holds a different sweep (spec.json differs); "
                "use a new --out folder to start another sweep"
            )
    else:
        check_no_repeats(spec)
        write_json(spec_path, spec.to_dict())
    (out / "chunks").mkdir(exist_ok=True)
    tasks = plan_chunks(spec, out)
    total = sum(t.stop - t.start for t in tasks)
    pending = [t for t in tasks if not Path(t.path).exists()]
    done = total - sum(t.stop - t.start for t in pending)
    if progress is not None:
        progress(done, total)
    for finished in map_chunks(pending, workers):
        done += finished.stop - finished.start
        if progress is not None:
            progress(done, total)
    return merge(spec, out, tasks)


def merge(spec: SweepSpec, out: Path, tasks: list[ChunkTask]) -> dict[str, Any]:
    """Concatenate the chunk files into ``episodes.csv``; write summary and plots."""
    rows = read_rows(t.path for t in tasks)
    write_csv(out / "episodes.csv", rows)
    summary = summarize(spec, rows)
    with atomic_open(out / "summary.md", "w") as fh:
        fh.write(summary_markdown(summary))
    plot_success_vs_factors(summary, out)
    plot_success_map(spec, rows, out)
    write_json(out / SUMMARY_FILE, summary)
    return summary
