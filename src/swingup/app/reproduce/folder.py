"""A reproduce folder: ``raw.npz`` and ``config.json`` written (``save``) and read back
(``load``), and everything derived from them (``write_outputs``): tables as Markdown and
CSV, the paper's figures 2-5, animations and ``report.md``.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from swingup.app.build import build_model
from swingup.app.config import Config, apply_overrides
from swingup.app.csvfiles import write_csv
from swingup.app.output import atomic_open, prepare_output_dir, write_figure, write_json, write_npz
from swingup.app.reproduce.paper import LABELS, PAPER_STATES
from swingup.app.reproduce.report import convergence_markdown, report_markdown, table1_markdown
from swingup.app.reproduce.runs import Progress
from swingup.app.reproduce.tables import convergence, run_metrics, table1
from swingup.app.reproduce.verdicts import verdicts
from swingup.errors import ConfigError

RAW_FILE = "raw.npz"
#: Arrays every reproduce folder's ``RAW_FILE`` holds (``run_batch``, ``run_timed``).
#: What ``write_outputs`` reads from raw.npz (``timed_states`` only with ``batched``).
RAW_REQUIRED = (
    "controllers", "states", "controls", "dt", "threshold", "seeds", "horizons",
    "timed_solve_time", "timed_compile_time", "timed_iterations", "simulation_time",
    "wall_time_s", "horizon_status", "horizon_cost", "horizon_newton_share", "horizon_mu_max",
)  # fmt: skip
FIGURES = {
    "upper_right": "fig4_upper_right.png",
    "horizontal": "fig3_horizontal.png",
    "downward": "fig2_downward.png",
}


def _write_text(path: Path, text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)


def load(out_dir: str | Path) -> tuple[dict[str, np.ndarray], Config]:
    """The raw arrays and the resolved config of a reproduce folder."""
    out = Path(out_dir)
    try:
        try:
            with np.load(out / RAW_FILE) as data:
                raw = {k: data[k] for k in data.files}
        except (ValueError, EOFError, zipfile.BadZipFile):  # NumPy's text suggests pickles
            raise ConfigError(
                f"{RAW_FILE} in {str(out)!r} is not a NumPy .npz archive (damaged?): rerun "
                "`swingup reproduce --out DIR`"
            ) from None
        missing = [k for k in RAW_REQUIRED if k not in raw]
        if missing:
            raise ConfigError(
                f"{RAW_FILE} in {str(out)!r} lacks {', '.join(missing)} (damaged, or from "
                "another version): rerun `swingup reproduce --out DIR`"
            )
        config = apply_overrides(Config(), json.loads((out / "config.json").read_text()))
    except FileNotFoundError as err:
        raise ConfigError(
            f"{str(out)!r} is not a reproduce folder: {Path(err.filename).name} is missing "
            "(create one with `swingup reproduce --out DIR`)"
        ) from None
    except (OSError, ValueError, KeyError) as err:
        raise ConfigError(f"cannot read the reproduce folder {str(out)!r}: {err}") from None
    return raw, config


def save(out_dir: str | Path, raw: Mapping[str, np.ndarray], config: Config, **kwargs) -> Path:
    """Write ``raw.npz`` and ``config.json``, then everything derived (``write_outputs``)."""
    out = prepare_output_dir(out_dir)
    config = apply_overrides(config, {"steps": int(raw["controls"].shape[3])})
    write_npz(out / RAW_FILE, dict(raw))
    write_json(out / "config.json", config.to_dict())
    return write_outputs(out, raw, config, **kwargs)


def representative_run(steps: np.ndarray, final_error: np.ndarray) -> int:
    """Index of the median run: ranked by steps to goal (never = last), then final error."""
    order = np.lexsort((final_error, np.where(np.isnan(steps), np.inf, steps)))
    return int(order[(len(order) - 1) // 2])


def write_outputs(
    out_dir: str | Path,
    raw: Mapping[str, np.ndarray],
    config: Config,
    animations: bool = True,
    progress: Progress | None = None,
) -> Path:
    """Tables, figures, animations and report.md from the raw arrays (no simulation)."""
    from swingup.app import plots
    from swingup.app.animation import write_animation

    out = Path(out_dir)
    m = run_metrics(raw)
    t1, conv, claims = table1(raw), convergence(raw, m), verdicts(raw, m)
    _write_text(out / "table1.md", table1_markdown(t1) + "\n")
    write_csv(out / "table1.csv", t1)
    _write_text(out / "convergence.md", convergence_markdown(conv) + "\n")
    write_csv(out / "convergence.csv", conv)

    names = [str(n) for n in raw["controllers"]]
    shown = [n for n in ("ddp", "mppi") if n in names] or names[:1]
    dt = float(raw["dt"])
    reps = {
        n: [
            representative_run(m["steps"][names.index(n), s], m["final_error"][names.index(n), s])
            for s in range(len(PAPER_STATES))
        ]
        for n in names
    }

    def runs_from(s: int) -> dict:
        """Per shown controller: states, controls and representative run from start s."""
        return {
            LABELS[n]: (
                raw["states"][names.index(n), s],
                raw["controls"][names.index(n), s],
                reps[n][s],
            )
            for n in shown
        }

    figures = []
    for s, (state, angle) in enumerate(PAPER_STATES):
        if progress is not None:
            progress(f"figure from {angle:g} deg", s, 4)
        runs = runs_from(s)
        fig = plots.plot_comparison(
            runs,
            dt,
            float(raw["threshold"]),
            title=f"{config.preset} preset from θ1 = θ2 = {angle:g}°: "
            + " vs ".join(runs)
            + f" ({raw['states'].shape[2]} runs each)",
        )
        write_figure(out / FIGURES[state], fig)
        figures.append((f"from {angle:g}°", FIGURES[state]))
    down = len(PAPER_STATES) - 1
    title = f"{config.preset} preset, phase portraits from hanging"
    fig = plots.plot_phase(runs_from(down), title=title)
    write_figure(out / "fig5_phase.png", fig)
    figures.append(("phase portraits from hanging", "fig5_phase.png"))

    gifs = []
    if animations:
        system = build_model(config)
        for n in shown:
            if progress is not None:
                progress(f"animating {LABELS[n]}", 3, 4)
            c, r = names.index(n), reps[n][down]
            path = out / f"swingup_{n}.gif"
            write_animation(
                path,
                system,
                raw["states"][c, down, r],
                raw["controls"][c, down, r],
                dt,
                title=f"{LABELS[n]}, {config.preset} preset, seed {int(raw['seeds'][r])}",
            )
            gifs.append((LABELS[n], path.name))
    _write_text(out / "report.md", report_markdown(raw, config, t1, conv, claims, figures, gifs))
    return out
