"""A sweep's figures: success rate against each numeric factor, and the map of successes
over the initial rod angles."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from swingup.app.build import build_model
from swingup.app.config import Config, apply_overrides
from swingup.app.output import write_figure
from swingup.app.sweep.spec import SweepSpec
from swingup.app.sweep.summary import truthy


def plot_success_vs_factors(summary: dict[str, Any], out: Path) -> list[Path]:
    """``success_vs_<factor>.png`` for each numeric factor with several values: success
    rate (Wilson 95 % bars) against the factor, one line per value of the other factors."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    factors = summary["factors"]
    for name, values in factors.items():
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        if len(values) < 2 or not numeric or not all(math.isfinite(v) for v in values):
            continue  # no axis for names, lists or an unbounded limit
        others = [f for f in factors if f != name]
        groups: dict[tuple, list[dict]] = {}
        for e in summary["cells"]:
            groups.setdefault(tuple(str(e[f]) for f in others), []).append(e)  # lists too
        fig, ax = plt.subplots(figsize=(6, 4))
        for label, entries in groups.items():
            entries = sorted(entries, key=lambda e: e[name])
            x = [e[name] for e in entries]
            y = np.array([e["success_rate"] for e in entries])
            lo = y - np.array([e["ci95"][0] for e in entries])
            hi = np.array([e["ci95"][1] for e in entries]) - y
            text = ", ".join(f"{f}={v}" for f, v in zip(others, label, strict=True)) or None
            ax.errorbar(
                x, 100 * y, yerr=100 * np.stack([lo, hi]), marker="o", capsize=3, label=text
            )
        ax.set_xlabel(name)
        ax.set_ylabel("success [%] (95 % Wilson interval)")
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
        if len(groups) > 1:
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / f"success_vs_{name}.png"
        write_figure(path, fig)
        plt.close(fig)
        paths.append(path)
    return paths


def plot_success_map(spec: SweepSpec, rows: list[dict[str, str]], out: Path) -> Path:
    """``success_map.png``: each episode's initial first two angles (th1, th2; the angle and
    its rate for a system with one angle), green = success, red = failure; one panel per
    cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model = build_model(apply_overrides(Config(), spec.base))
    angles = list(model.angle_indices)
    axes_of = angles[:2] if len(angles) > 1 else [angles[0], model.task.rate_indices[0]]
    (x_name, y_name) = (model.state_names[i] for i in axes_of)
    (x_unit, y_unit) = (model.state_units[i] for i in axes_of)
    limits = [np.pi if i in angles else spec.rate_range for i in axes_of]
    cells = spec.cells()
    cols = min(3, len(cells))
    rws = math.ceil(len(cells) / cols)
    fig, axes = plt.subplots(rws, cols, figsize=(4 * cols, 3.8 * rws), squeeze=False)
    for ax in axes.flat[len(cells) :]:
        ax.set_visible(False)
    for c, (cell, ax) in enumerate(zip(cells, axes.flat, strict=False)):
        mine = [r for r in rows if int(r["cell"]) == c]
        first = np.array([float(r[f"x0_{x_name}"]) for r in mine])
        second = np.array([float(r[f"x0_{y_name}"]) for r in mine])
        ok = np.array([truthy(r["success"]) for r in mine], dtype=bool)
        ax.scatter(first[ok], second[ok], s=10, c="tab:green", label="success")
        ax.scatter(first[~ok], second[~ok], s=30, c="tab:red", marker="x", label="failure")
        ax.set_xlim(-limits[0], limits[0])
        ax.set_ylim(-limits[1], limits[1])
        ax.set_xlabel(f"initial {x_name} [{x_unit}]")
        ax.set_ylabel(f"initial {y_name} [{y_unit}]")
        title = ", ".join(f"{k}={v}" for k, v in cell.items()) or "all episodes"
        ax.set_title(f"{title}: {int(ok.sum())}/{ok.size}", fontsize=8)
    axes.flat[0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    path = out / "success_map.png"
    write_figure(path, fig)
    plt.close(fig)
    return path
