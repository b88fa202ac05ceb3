"""``swingup bench``: time the solvers and the compiled controller step
(``swingup.app.bench``) and print the result tables; ``--compare`` adds crocoddyl,
pytorch_mppi and the hand-written Numba loops, each as a ratio over interleaved rounds."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from swingup.app.cli.common import Command, app, flag, user_errors
from swingup.app.cli.console import print_table
from swingup.app.output import check_output_file, removed_if_failed
from swingup.errors import ConfigError


def _threads(row: dict) -> str:
    """swingup's MPPI time in a ``--compare`` row: one thread, and two where it ran."""
    one = f"{row['swingup_1_thread_warm_median_ms']:.3f} ms"
    if "swingup_2_threads_warm_median_ms" not in row:
        return one
    return f"1 thread {one}, 2 threads {row['swingup_2_threads_warm_median_ms']:.3f} ms"


def comparison_rows(compare: dict) -> tuple[list, list]:
    """The rows of ``swingup bench --compare``'s two tables (crocoddyl and the hand-written
    Numba iLQR; pytorch_mppi and the hand-written Numba MPPI): warm
    medians over the interleaved rounds and the ratios (median of the per-round ratios,
    their range); the rest is in ``--json``."""

    def ratio(row, key):
        lo, hi = row[f"{key}_range"]
        return f"{row[key]:.2f}x ({lo:.2f}-{hi:.2f})"

    croc = []
    for h, row in compare["crocoddyl"].items():
        ms = {k: row[k]["warm_median_ms"] for k in row if isinstance(row[k], dict)}
        croc.append(
            (
                h,
                f"swingup iLQR {ms['swingup_ilqr']:.3f} ms, DDP {ms['swingup_ddp']:.3f} ms; "
                f"crocoddyl FDDP {ms['crocoddyl_fddp']:.3f} ms, DDP {ms['crocoddyl_ddp']:.3f} ms;"
                f" crocoddyl / iLQR {ratio(row, 'ratio_crocoddyl_best_over_swingup_ilqr')}, "
                f"/ DDP {ratio(row, 'ratio_crocoddyl_best_over_swingup_ddp')}; "
                f"hand-written Numba iLQR {ms['handwritten_numba_ilqr']:.3f} ms, "
                f"/ swingup iLQR {ratio(row, 'ratio_handwritten_over_swingup_ilqr')}",
            )
        )
    torch = []
    for case, row in compare["pytorch_mppi"].items():
        nan = "" if row["pytorch_mppi_controls_finite"] else " (pytorch_mppi gave NaN controls)"
        torch.append(
            (
                case,
                f"swingup {_threads(row)}; pytorch_mppi 1 thread "
                f"{row['pytorch_mppi_1_thread_warm_median_ms']:.2f} ms, 2 threads "
                f"{row['pytorch_mppi_2_threads_warm_median_ms']:.2f} ms; "
                f"ratio {ratio(row, 'ratio_pytorch_mppi_over_swingup')}{nan}; hand-written "
                f"Numba MPPI (float64) {row['handwritten_numba_serial_warm_median_ms']:.2f} ms"
                f" serial, {row['handwritten_numba_parallel_warm_median_ms']:.2f} ms parallel,"
                f" ratio {ratio(row, 'ratio_handwritten_over_swingup')}",
            )
        )
    return croc, torch


def print_comparison(compare: dict) -> None:
    dyn = compare["dynamics_vs_pinocchio_aba"]
    typer.echo(
        f"accelerations vs pinocchio's ABA: max error {dyn['max_abs_error']:.1e} "
        f"(|a| up to {dyn['max_abs_acceleration']:.0f})"
    )
    croc, torch = comparison_rows(compare)
    print_table(
        "crocoddyl and a hand-written Numba iLQR, same problem and states "
        "(medians of interleaved rounds; ratio > 1: swingup faster)",
        croc,
    )
    print_table(
        "pytorch_mppi (float32) and a hand-written Numba MPPI, same states "
        "(medians of interleaved rounds)",
        torch,
    )


@app.command(cls=Command)
def bench(
    quick: Annotated[
        bool,
        flag("--quick", help="Fewer cases (H = 10 and MPPI K = 1024), fewer calls."),
    ] = False,
    steps: Annotated[
        int,
        typer.Option(
            "--steps",
            help="Control steps of each timed closed loop (the batched-throughput episodes "
            "keep theirs: 40 steps with --quick, else 100).",
        ),
    ] = 200,
    compare: Annotated[
        bool,
        flag("--compare", help="Also time crocoddyl and pytorch_mppi (pip install '.\\[bench]')."),
    ] = False,
    systems: Annotated[
        bool,
        flag(
            "--systems",
            help="Only the warm step of iLQR, DDP and MPPI at each other system's preset "
            "(cart-pole, cart triple pendulum, acrobot, pendubot, pendulum).",
        ),
    ] = False,
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Also write the figures to this JSON file.")
    ] = None,
) -> None:
    """Time the solvers and the compiled controller step (see swingup.app.bench)."""
    with user_errors():
        if steps < 2:
            raise ConfigError(f"--steps must be at least 2, got {steps}")
        if compare:
            import importlib.util

            missing = [
                name
                for name in ("crocoddyl", "pinocchio", "torch", "pytorch_mppi")
                if importlib.util.find_spec(name) is None
            ]
            if missing:
                raise ConfigError(
                    f"--compare needs {', '.join(missing)}: pip install 'swingup[bench]'"
                )
            from swingup.app.bench import comparison_harnesses

            comparison_harnesses()
        with removed_if_failed(*([] if json_out is None else [json_out.parent])):
            if json_out is not None:
                check_output_file(json_out, "--json file")
            from swingup.app.bench import run_bench

            report = run_bench(quick=quick, steps=steps, compare=compare, systems=systems)
        rows = []
        for name, r in report["results"].items():
            extra = (
                f"{r['sample_steps_per_s']:.3g} sample-steps/s"
                if "sample_steps_per_s" in r
                else f"{r['iterations_median']:g} it/step, {r['per_iteration_ms']:.3f} ms/it"
            )
            pieces = ", ".join(f"{k} {v:.3f}" for k, v in r["breakdown_ms"].items())
            warning = "" if r["closed_loop_finite"] else "; WARNING: non-finite plant states"
            rows.append(
                (
                    name,
                    f"{r['warm_median_ms']:.3f} ms (p10 {r['warm_p10_ms']:.3f}, p90 "
                    f"{r['warm_p90_ms']:.3f}); first {r['first_step_ms']:.1f} ms; "
                    f"compile {r['compile_s']:.1f} s; {extra}; pieces [ms]: {pieces}{warning}",
                )
            )
        print_table("warm MPC step, median over the episode", rows)
        if "batched" in report:
            batched = [
                (
                    name,
                    f"{b['episodes_per_s']:.1f} episodes/s under vmap, "
                    f"{b['sequential_episodes_per_s']:.1f} one after another "
                    f"({b['episodes']} x {b['steps']} steps)",
                )
                for name, b in report["batched"].items()
            ]
            print_table("closed-loop episodes, all in one compiled call", batched)
        if "compare" in report:
            print_comparison(report["compare"])
        if json_out is not None:
            json_out.write_text(json.dumps(report, indent=2))
            typer.echo(f"written: {json_out}")
