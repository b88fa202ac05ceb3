"""The ``swingup`` command line: closed-loop runs, open-loop plans and presets.

    swingup run                                   # default preset, DDP, from hanging
    swingup run --preset paper --controller mppi --steps 100
    swingup run --x0=-0.1,0,3.1,0,3.1,0 --set ddp.max_iterations=10 --out runs/try
    swingup plan --preset bogdanov --horizon 80
    swingup sweep -c ddp,mppi --episodes 200 --mismatch 0,0.2 --out runs/sweep   # resumable
    swingup presets                               # list; `swingup presets paper` prints one
    swingup show-config --preset paper --set horizon=20 --format json

A run's config is resolved in this order, later winning: preset < ``--config`` TOML file <
``--set KEY=VALUE`` < dedicated flags (``--controller``, ``--x0``, ...).  Every input error
prints one line ``error: ...`` on stderr and exits with code 2; Ctrl-C exits with 130.

Compiled solvers are cached on disk (JAX's persistent compilation cache) in
``$SWINGUP_CACHE_DIR`` (default ``~/.cache/swingup/jax``), which cuts the ~10 s start-up of
a repeated run to ~2 s; ``SWINGUP_CACHE_DIR=`` (empty) turns it off.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperCommand, TyperGroup

from swingup.app.config import CONTROLLERS, Config, apply_overrides, load_toml, parse_assignment
from swingup.app.config import validate as validate_config
from swingup.app.output import (
    check_output_file,
    default_dir,
    output_dir,
    prepare_output_dir,
    removed_if_failed,
)
from swingup.app.presets import PRESETS, get_preset
from swingup.errors import ConfigError

_CLI_ERRORS: list[type[BaseException]] = []
try:  # typer >= 0.2x vendors click; its exceptions derive from TyperException
    from typer.exceptions import TyperException

    _CLI_ERRORS.append(TyperException)
except ImportError:  # pragma: no cover
    pass
try:  # older typer on top of click
    from click.exceptions import ClickException

    _CLI_ERRORS.append(ClickException)
except ImportError:
    pass

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

PRESET_SUMMARIES = {
    "default": "our recommendation: 2 s horizon, 30 N limit, cos-angle cost, accurate plant",
    "paper": "the paper authors' pendulum and settings exactly (semi-implicit Euler, H = 10)",
    "bogdanov": "the heavier Bogdanov (2004) pendulum, RK4, otherwise as 'paper'",
    "gymnasium": "Gymnasium's MuJoCo double pendulum as the plant, our model identified to it",
}


def _no_bool_metavar(option: Any) -> Any:
    """``option`` (a flag) shown in the help without ``<bool>`` after it, which reads as if
    the flag took a value (Typer 0.2x prints every option's type)."""
    if option is not None:
        option.metavar = ""
    return option


class _Command(TyperCommand):
    """A command whose ``--help`` is listed like the other flags (``_flag``)."""

    def get_help_option(self, ctx):
        return _no_bool_metavar(super().get_help_option(ctx))


class _OneLineErrors(TyperGroup):
    """Report command-line usage errors as one ``error: ...`` line (exit 2), not a box."""

    def get_help_option(self, ctx):
        return _no_bool_metavar(super().get_help_option(ctx))

    def __call__(self, *args, **kwargs):
        """The console entry point (``swingup``; tests call ``main``).  After Ctrl-C the
        process ends at once, without the interpreter's and XLA's teardown: that teardown
        could crash (SIGSEGV, exit 139) when the interrupt had cut into a compile, as seen
        with Ctrl-C during a sweep's first chunk."""
        try:
            return self.main(*args, **kwargs)
        except SystemExit as done:
            if done.code == EXIT_INTERRUPTED:
                for stream in (sys.stdout, sys.stderr):
                    try:
                        stream.flush()
                    except (OSError, ValueError):  # closed, or a broken pipe
                        pass
                os._exit(EXIT_INTERRUPTED)
            raise

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            rv = super().main(
                args=args,
                prog_name=prog_name,
                complete_var=complete_var,
                standalone_mode=False,
                **extra,
            )
        except tuple(_CLI_ERRORS) as err:
            message = err.format_message()
            ctx = getattr(err, "ctx", None)
            if ctx is not None:
                message += f" (see '{ctx.command_path} --help')"
            typer.echo(f"error: {_one_line(message)}", err=True)
            code = getattr(err, "exit_code", EXIT_USAGE)
            if not standalone_mode:
                return code
            sys.exit(code)
        except (typer.Abort, EOFError):
            typer.echo("aborted", err=True)
            if not standalone_mode:
                return 1
            sys.exit(1)
        if standalone_mode:
            sys.exit(rv if isinstance(rv, int) else 0)
        return rv


app = typer.Typer(
    name="swingup",
    cls=_OneLineErrors,
    help="Swing up a double pendulum on a cart with DDP, iLQR or MPPI (JAX).",
    add_completion=False,
    rich_markup_mode="markdown",
    pretty_exceptions_show_locals=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _flag(*names: str, **settings: Any) -> Any:
    """``typer.Option`` for an on/off flag, listed without ``<bool>`` (``_no_bool_metavar``)."""
    return typer.Option(*names, metavar="", **settings)


def _version(value: bool) -> None:
    if value:
        from swingup import __version__

        typer.echo(f"swingup {__version__}")
        raise typer.Exit()


@app.callback(invoke_without_command=True)
def _main(
    ctx: typer.Context,
    version: Annotated[
        bool,
        _flag("--version", callback=_version, is_eager=True, help="Print the version."),
    ] = False,
) -> None:
    """Swing up a double pendulum on a cart with DDP, iLQR or MPPI (JAX)."""
    if ctx.invoked_subcommand is None:
        typer.echo(ctx.get_help())
        raise typer.Exit()


# --- errors --------------------------------------------------------------------------------


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def _fail(message: str) -> None:
    typer.echo(f"error: {_one_line(message)}", err=True)
    raise typer.Exit(EXIT_USAGE)


@contextmanager
def _user_errors() -> Iterator[None]:
    """ConfigError -> one line + exit 2; Ctrl-C -> one line + exit 130."""
    try:
        yield
    except ConfigError as err:
        _fail(str(err))
    except KeyboardInterrupt:
        typer.echo("interrupted: no complete results were written", err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None


# --- config resolution ---------------------------------------------------------------------


def parse_numbers(
    text: str, name: str, count: int, labels: str = "", allow_inf: bool = False
) -> list[float]:
    """``"a,b,c"`` -> floats, exactly ``count`` finite ones (``allow_inf``: or +inf), else
    ConfigError."""
    items = [s.strip() for s in text.split(",")]
    hint = f" ({labels})" if labels else ""
    try:
        values = [float(s) for s in items]
    except ValueError:
        raise ConfigError(
            f"{name} expects {count} comma-separated numbers{hint}, got {text!r}"
        ) from None
    if len(values) != count:
        raise ConfigError(
            f"{name} expects {count} comma-separated numbers{hint}, got {len(values)}: {text!r}"
        )
    if not all(math.isfinite(v) or (allow_inf and v == math.inf) for v in values):
        kind = "finite numbers or inf" if allow_inf else "finite numbers"
        raise ConfigError(f"{name} values must be {kind}, got {text!r}")
    return values


PRESET_IS_NOT_A_SETTING = (
    "preset names the base settings, it is not one of them: choose it with --preset NAME "
    "(or sweep over presets with one command per preset)"
)


def resolve_config(
    preset: str | None = None,
    config_file: Path | None = None,
    sets: list[str] | None = None,
    flags: dict[str, Any] | None = None,
    default_preset: str = "default",
) -> Config:
    """preset < TOML file < ``--set`` < dedicated flags; validated.

    The base preset is ``--preset``, else the TOML file's top-level ``preset = "NAME"``,
    else ``default_preset``.  A file that names another preset than ``--preset`` is an
    error: its values would silently replace the preset's under the preset's name.
    """
    data: dict[str, Any] = {}
    if config_file is not None:
        data = dict(load_toml(config_file))
    file_preset = data.pop("preset", None)
    if file_preset is not None and not isinstance(file_preset, str):
        raise ConfigError(f"config file {str(config_file)!r}: preset must be a string")
    if preset is not None and file_preset is not None and preset != file_preset:
        raise ConfigError(
            f"--preset {preset} conflicts with preset = {file_preset!r} in config file "
            f"{str(config_file)!r}: drop --preset, or change or remove the file's preset line"
        )
    try:
        config = get_preset(preset or file_preset or default_preset)
    except ConfigError as err:
        if preset is None and file_preset is not None:
            raise ConfigError(f"config file {str(config_file)!r}: {err}") from None
        raise
    if data:
        try:
            config = apply_overrides(config, data)
        except ConfigError as err:
            raise ConfigError(f"config file {str(config_file)!r}: {err}") from None
    if sets:
        assignments = dict(parse_assignment(s) for s in sets)
        if "preset" in assignments:
            raise ConfigError(PRESET_IS_NOT_A_SETTING)
        for key, value in assignments.items():
            config = apply_overrides(config, {key: value})
    overrides = {k: v for k, v in (flags or {}).items() if v is not None}
    if overrides:
        config = apply_overrides(config, overrides)
    return validate_config(config)


X0_LABELS = "p, p_dot, th1, th1_dot, th2, th2_dot in m, m/s, rad, rad/s"

PresetOpt = Annotated[
    str | None,
    typer.Option(
        "--preset",
        "-p",
        help=f"Base settings: {', '.join(PRESETS)} (see `swingup presets`).",
        show_default="default",
    ),
]
ControllerOpt = Annotated[
    str | None,
    typer.Option(
        "--controller", "-c", help=f"One of {', '.join(CONTROLLERS)}.", show_default="preset's"
    ),
]
X0Opt = Annotated[
    str | None,
    typer.Option(
        "--x0",
        help=f"Initial state {X0_LABELS}; write negatives as --x0=-0.1,0,3.1,0,3.1,0.",
        show_default="hanging 0,0,pi,0,pi,0",
    ),
]
StepsOpt = Annotated[int | None, typer.Option("--steps", "-n", help="Control steps to simulate.")]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="PRNG seed.")]
HorizonOpt = Annotated[int | None, typer.Option("--horizon", "-H", help="MPC horizon (steps).")]
UMaxOpt = Annotated[
    float | None, typer.Option("--u-max", help="Force limit |u| <= u_max, in newtons.")
]
ConfigOpt = Annotated[
    Path | None,
    typer.Option("--config", help="TOML config file (see `swingup presets NAME` for the layout)."),
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", "-s", help="Override one key, e.g. ddp.max_iterations=20 (repeatable)."),
]
OutOpt = Annotated[Path | None, typer.Option("--out", "-o", help="Output folder.")]


PlantOpt = Annotated[
    str | None,
    typer.Option(
        "--plant",
        help="Who simulates the plant: swingup, mujoco or mujoco-gym (plant.engine).",
        show_default="swingup",
    ),
]


def _x0(text: str | None) -> list[float] | None:
    return None if text is None else parse_numbers(text, "--x0", 6, X0_LABELS)


def _run_flags(controller, x0, steps, seed, horizon, u_max, plant) -> dict[str, Any]:
    """The config keys of `run`'s dedicated flags (None where a flag is not given)."""
    return {
        "controller": controller, "x0": _x0(x0), "steps": steps, "seed": seed,
        "horizon": horizon, "u_max": u_max, "plant.engine": plant,
    }  # fmt: skip


def _checked(config: Config, plant: bool = True) -> Config:
    """``config`` once its controller (and ``plant``: its plant) could be built, so the
    solvers' own checks ran, before any output is written."""
    from swingup.app.build import check

    return check(config, plant=plant)


def _enable_compilation_cache() -> None:
    """Point JAX's persistent compilation cache at $SWINGUP_CACHE_DIR (default
    ~/.cache/swingup/jax) unless it is set to empty or JAX already has a cache dir."""
    import jax

    if jax.config.jax_compilation_cache_dir:
        return
    path = os.environ.get("SWINGUP_CACHE_DIR")
    if path is None:
        root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
        path = str(Path(root) / "swingup" / "jax")
    if not path.strip():
        return
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", path)
        # also the small programs (initial plan, plant step): each costs a compile otherwise
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    except (OSError, ValueError):
        pass  # no cache: only slower


# --- output --------------------------------------------------------------------------------


def _stderr_console():
    from rich.console import Console

    return Console(stderr=True)


def _stdout_console():
    from rich.console import Console

    return Console()


@contextmanager
def _step_progress(total: int) -> Iterator[Callable[[int, int], None]]:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        SpinnerColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = _stderr_console()
    with Progress(
        SpinnerColumn(),
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
        disable=not console.is_terminal,
    ) as bar:
        task = bar.add_task("compiling the controller", total=total)

        def update(done: int, total: int, description: str = "simulating") -> None:
            bar.update(task, completed=done, total=total, description=description)

        yield update


@contextmanager
def _spinner(message: str) -> Iterator[None]:
    console = _stderr_console()
    if not console.is_terminal:
        yield
        return
    with console.status(message):
        yield


def _fmt(value: Any, spec: str = ".3g", unit: str = "", scale: float = 1.0) -> str:
    """``value * scale`` in format ``spec``; "-" if missing or not finite; a fixed-point
    spec falls back to 3 significant digits for |value| >= 1e6 (no 40-digit numbers)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    value = value * scale
    if spec.endswith("f") and abs(value) >= 1e6:
        spec = ".3g"
    return f"{value:{spec}}{unit}"


#: A cart position, velocity or angular rate beyond this (m, m/s, rad/s) means the closed
#: loop ran away.
RUNAWAY_STATE = 1e3


def summary_rows(metrics: dict[str, Any]) -> list[tuple[str, str]]:
    """(label, value) rows of the run summary table."""
    m = metrics
    dt = m.get("dt")
    reached = m.get("steps_to_goal")
    if reached is None:
        goal = "not reached"
    else:
        goal = f"{reached}" + (f" ({reached * dt:.2f} s)" if dt else "")
    return [
        ("steps to goal (error < 0.2)", goal),
        ("stayed at goal", "yes" if m.get("stayed_at_goal") else "no"),
        ("final goal error", _fmt(m.get("final_goal_error"), ".3g")),
        ("final cart position", _fmt(m.get("final_cart_position"), ".3f", " m")),
        ("max |u|", _fmt(m.get("max_abs_u"), ".1f", " N")),
        ("control effort (sum u^2 dt)", _fmt(m.get("control_effort"), ".1f", " N^2 s")),
        ("median solve time", _fmt(m.get("solve_time_median_s"), ".3f", " ms", 1e3)),
        ("first-5 mean solve time", _fmt(m.get("solve_time_first5_mean_s"), ".3f", " ms", 1e3)),
        ("compile time", _fmt(m.get("compile_time_s"), ".2f", " s")),
        ("median iterations", _fmt(m.get("iterations_median"), "g")),
        ("fallback steps", str(m.get("fallback_steps", "-"))),
    ]


def run_warnings(metrics: dict[str, Any]) -> list[str]:
    """What a run's summary must not let pass quietly: states that stopped being finite or
    ran away, and a controller that fell back on most steps."""
    warnings = []
    bad, steps = metrics.get("first_nonfinite_state_step"), metrics.get("steps") or 0
    largest = metrics.get("max_abs_position_or_rate")
    if bad is not None:
        warnings.append(
            f"WARNING: the state is not finite from step {bad} on: the closed loop diverged "
            "(check dt, the cost weights and the model)"
        )
    elif largest is not None and largest > RUNAWAY_STATE:
        warnings.append(
            f"WARNING: the cart's position or a velocity reached {largest:.3g} (m, m/s or "
            "rad/s): the closed loop ran away (check dt, the cost weights and the model)"
        )
    fallback = metrics.get("fallback_steps") or 0
    if steps and fallback > steps / 2:
        counts = ", ".join(f"{k} {v}" for k, v in (metrics.get("status_counts") or {}).items())
        warnings.append(
            f"WARNING: {fallback} of {steps} steps fell back to the previous plan ({counts})"
        )
    return warnings


def _print_table(title: str, rows: list[tuple[str, str]]) -> None:
    """Label and value columns; values right-aligned while they are short (figures),
    left-aligned when one is a sentence that will wrap."""
    from rich.table import Table
    from rich.text import Text

    table = Table(show_header=False)
    table.add_column(style="bold")
    table.add_column(justify="right" if all(len(v) <= 30 for _, v in rows) else "left")
    for label, value in rows:
        table.add_row(Text(label), Text(value))  # plain text: "[ms]" is not markup
    console = _stdout_console()
    console.print(title, markup=False, highlight=False)
    console.print(table)


def _threads(row: dict) -> str:
    """swingup's MPPI time in a ``--compare`` row: one thread, and two where it ran."""
    one = f"{row['swingup_1_thread_warm_median_ms']:.3f} ms"
    if "swingup_2_threads_warm_median_ms" not in row:
        return one
    return f"1 thread {one}, 2 threads {row['swingup_2_threads_warm_median_ms']:.3f} ms"


def _comparison_rows(compare: dict) -> tuple[list, list]:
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


def _print_comparison(compare: dict) -> None:
    dyn = compare["dynamics_vs_pinocchio_aba"]
    typer.echo(
        f"accelerations vs pinocchio's ABA: max error {dyn['max_abs_error']:.1e} "
        f"(|a| up to {dyn['max_abs_acceleration']:.0f})"
    )
    croc, torch = _comparison_rows(compare)
    _print_table(
        "crocoddyl and a hand-written Numba iLQR, same problem and states "
        "(medians of interleaved rounds; ratio > 1: swingup faster)",
        croc,
    )
    _print_table(
        "pytorch_mppi (float32) and a hand-written Numba MPPI, same states "
        "(medians of interleaved rounds)",
        torch,
    )


# --- commands ------------------------------------------------------------------------------


@app.command(cls=_Command)
def run(
    preset: PresetOpt = None,
    controller: ControllerOpt = None,
    x0: X0Opt = None,
    steps: StepsOpt = None,
    seed: SeedOpt = None,
    horizon: HorizonOpt = None,
    u_max: UMaxOpt = None,
    plant: PlantOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Output folder.", show_default="runs/PRESET-CONTROLLER-TIME"
        ),
    ] = None,
    animate: Annotated[
        Path | None,
        typer.Option("--animate", help="Also write an animation of the run: FILE.gif or FILE.mp4."),
    ] = None,
) -> None:
    """Simulate a closed-loop swing-up and save its results.

    Writes metrics.json, trajectory.npz, config.json and states.png into the output folder
    and prints a summary.  Config precedence: preset < --config < --set < flags.
    """
    with _user_errors():
        flags = _run_flags(controller, x0, steps, seed, horizon, u_max, plant)
        cfg = _checked(resolve_config(preset, config, set_, flags))
        default = default_dir(f"{cfg.preset}-{cfg.controller}")
        with removed_if_failed(*([] if animate is None else [animate.parent])):
            if animate is not None:
                from swingup.app.animation import check_animation_path

                check_output_file(check_animation_path(animate), "animation file")
            with output_dir(out, default) as out_dir:
                _enable_compilation_cache()
                from swingup.app.runner import run as run_config

                t0 = time.perf_counter()
                with _step_progress(cfg.steps) as progress:
                    result = run_config(cfg, progress)
                wall = time.perf_counter() - t0
                result.metrics["wall_time_s"] = wall
                result.save(out_dir)
            if animate is not None:
                _write_run_animation(animate, cfg, result)
        steps_text = f"{cfg.steps} step{'' if cfg.steps == 1 else 's'}"
        title = f"{cfg.preset} / {cfg.controller}: {steps_text} of {cfg.dt:g} s"
        _print_table(title, summary_rows(result.metrics) + [("wall time", f"{wall:.1f} s")])
        for warning in run_warnings(result.metrics):
            typer.echo(warning, err=True)
        typer.echo(f"results: {out_dir}")


def _write_run_animation(path: Path, cfg: Config, result) -> None:
    from swingup.app.animation import write_animation
    from swingup.app.build import build_model

    prepare_output_dir(path.parent if str(path.parent) else Path("."))
    tr = result.trajectory
    with _spinner(f"writing {path}"):
        write_animation(
            path, build_model(cfg), tr.states, tr.controls, cfg.dt,
            title=f"{cfg.preset} / {cfg.controller}",
        )  # fmt: skip
    typer.echo(f"animation: {path}")


def _int_list(text: str, name: str) -> tuple[int, ...]:
    """``"10,40"`` -> (10, 40); ``""`` -> ()."""
    if not text.strip():
        return ()
    try:
        return tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(
            f"{name} expects comma-separated integers, e.g. 10,40, got {text!r}"
        ) from None


@app.command(cls=_Command)
def reproduce(
    preset: Annotated[
        str | None,
        typer.Option("--preset", "-p", help=f"One of {', '.join(PRESETS)}.", show_default="paper"),
    ] = None,
    runs: Annotated[int, typer.Option("--runs", "-r", help="Runs per controller and start.")] = 10,
    steps: StepsOpt = None,
    typo: Annotated[
        bool, _flag("--typo", help="Use the paper's printed (wrong) gravity term.")
    ] = False,
    controllers: Annotated[
        str, typer.Option("--controllers", help="Comma-separated, from ddp,ilqr,mppi.")
    ] = "ddp,ilqr,mppi",
    batched: Annotated[
        bool,
        _flag(
            "--batched",
            help="Simulate all runs of a controller in one vmap-ed call (pays off on many "
            "cores or an accelerator; on a 2-core CPU the default, every run timed, is faster).",
        ),
    ] = False,
    timed_runs: Annotated[
        int | None,
        typer.Option("--timed-runs", help="With --batched: runs per start also timed."),
    ] = None,
    horizons: Annotated[
        str | None,
        typer.Option(
            "--horizons",
            help="Horizons of the DDP stability study ('' to skip).",
            show_default="10,40",
        ),
    ] = None,
    seed: SeedOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    animations: Annotated[
        bool, _flag("--animations/--no-animations", help="Write the GIFs.")
    ] = True,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", "-o", help="Output folder.", show_default="runs/reproduce-PRESET-TIME"
        ),
    ] = None,
) -> None:
    """Rerun the paper's section III: Table I, convergence, figures 2-5, GIFs, report.md.

    DDP, iLQR and MPPI from the three initial states of eq. (14), --runs seeds each.
    Writes raw.npz and config.json too; `swingup plot DIR` rebuilds the rest from them.
    """
    with _user_errors():
        flags = dict(seed=seed, steps=steps)
        if typo:
            flags["model.gravity_typo"] = True
        cfg = resolve_config(preset, config, set_, flags, default_preset="paper")
        names = tuple(c.strip() for c in controllers.split(",") if c.strip())
        study = None if horizons is None else _int_list(horizons, "--horizons")
        default = default_dir(f"reproduce-{cfg.preset}{'-typo' if typo else ''}")
        with output_dir(out, default) as out_dir:
            _enable_compilation_cache()
            from swingup.app import reproduce as rep

            t0 = time.perf_counter()
            with _step_progress(1) as progress:

                def report(text: str, done: int, total: int) -> None:
                    progress(done, total, text)

                raw = rep.reproduce(
                    cfg, runs=runs, timed_runs=timed_runs, controllers=names, batched=batched,
                    progress=report,
                    **({} if study is None else {"horizons": study}),
                )  # fmt: skip
                rep.save(out_dir, raw, cfg, animations=animations, progress=report)
            wall = time.perf_counter() - t0
        _print_reproduce_summary(out_dir, raw)
        typer.echo(f"wall time: {wall:.1f} s (experiment {float(raw['wall_time_s']):.1f} s)")
        typer.echo(f"report: {out_dir / 'report.md'}")


def _print_reproduce_summary(out_dir: Path, raw) -> None:
    from swingup.app import reproduce as rep

    rows = [(row["controller"], f"{1e3 * row['first5_mean_s']:.3g} ms / "
             f"{1e3 * row['all_mean_s']:.3g} ms (compile {row['compile_s']:.1f} s)")
            for row in rep.table1(raw)]  # fmt: skip
    _print_table("Table I: time per MPC step, first 5 / all steps", rows)
    claims = [(c["claim"], c["verdict"]) for c in rep.verdicts(raw)]
    _print_table("The paper's claims", claims)


@app.command(cls=_Command)
def plot(
    folder: Annotated[Path, typer.Argument(help="A folder written by `swingup reproduce`.")],
    animations: Annotated[
        bool, _flag("--animations/--no-animations", help="Write the GIFs.")
    ] = True,
) -> None:
    """Rebuild a reproduce folder's tables, figures, GIFs and report.md.

    From its raw.npz and config.json alone, without rerunning anything."""
    with _user_errors():
        from swingup.app import reproduce as rep

        raw, cfg = rep.load(folder)
        with _spinner("plotting"):
            rep.write_outputs(folder, raw, cfg, animations=animations)
        _print_reproduce_summary(folder, raw)
        typer.echo(f"report: {folder / 'report.md'}")


def _number_list(text: str | None, name: str, allow_inf: bool = False) -> list[float] | None:
    if text is None:
        return None
    return parse_numbers(text, name, len(text.split(",")), allow_inf=allow_inf)


def _dotted(tree: dict, key: str):
    """The value at dotted ``key`` of a nested dict, or None where there is none."""
    for part in key.split("."):
        if not isinstance(tree, dict) or part not in tree:
            return None
        tree = tree[part]
    return tree


@app.command(cls=_Command)
def sweep(
    preset: PresetOpt = None,
    controller: Annotated[
        str | None,
        typer.Option("--controller", "-c", help=f"Comma list of {', '.join(CONTROLLERS)}."),
    ] = None,
    episodes: Annotated[int, typer.Option("--episodes", "-e", help="Episodes per cell.")] = 100,
    steps: StepsOpt = None,
    seed: SeedOpt = None,
    mismatch: Annotated[
        str | None,
        typer.Option(
            "--mismatch", help="Comma list of delta: each plant mass/length x U(1-delta, 1+delta)."
        ),
    ] = None,
    noise: Annotated[
        str | None, typer.Option("--noise", help="Comma list of measurement noise sigma (SI).")
    ] = None,
    impulse: Annotated[
        str | None, typer.Option("--impulse", help="Comma list of cart impulses [N s].")
    ] = None,
    impulse_step: Annotated[
        int | None, typer.Option("--impulse-step", help="Control step of the impulse.")
    ] = None,
    u_max: Annotated[
        str | None,
        typer.Option("--u-max", help="Comma list of force limits [N] (controller and actuator)."),
    ] = None,
    force_noise: Annotated[
        str | None, typer.Option("--force-noise", help="Comma list of force noise sigma [N].")
    ] = None,
    vary: Annotated[
        list[str] | None,
        typer.Option(
            "--vary",
            help="Sweep any config key: KEY=V1,V2,... or, for a list-valued key, "
            "KEY='A1,A2;B1,B2' (repeatable).",
        ),
    ] = None,
    hold_steps: Annotated[
        int,
        typer.Option(
            "--hold-steps",
            help="Success: goal error < 0.2 held over at least the last this many steps.",
        ),
    ] = 40,
    chunk_size: Annotated[
        int, typer.Option("--chunk-size", help="Episodes per compiled chunk (bounds memory).")
    ] = 16,
    batch_size: Annotated[
        int,
        typer.Option(
            "--batch-size",
            help="Episodes of a chunk run side by side under vmap (1: one by one, best for "
            "DDP/iLQR, whose iteration loop would wait for the slowest episode).",
        ),
    ] = 1,
    workers: Annotated[
        int, typer.Option("--workers", "-j", help="Chunks run in this many processes.")
    ] = 1,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Output folder; an interrupted sweep resumes when rerun with the same one.",
            show_default="runs/sweep-PRESET-TIME",
        ),
    ] = None,
) -> None:
    """Run many closed-loop episodes over random initial states and a grid of factors.

    Writes episodes.csv (one row per episode), summary.json/summary.md (success rates with
    95 % intervals, failures by cause), success_vs_FACTOR.png and success_map.png.
    """
    with _user_errors():
        flags = dict(steps=steps, seed=seed)
        if impulse_step is not None:
            flags["plant.impulse_step"] = impulse_step
        cfg = resolve_config(preset, config, set_, flags)
        from swingup.app.sweep import SweepSpec, factor_values, run_sweep

        if workers < 1:
            raise ConfigError(f"--workers must be a positive integer, got {workers}")
        factors: dict[str, list] = {}
        if controller is not None:
            factors["controller"] = [c.strip() for c in controller.split(",")]
        numbers = {
            "mismatch": mismatch,
            "noise": noise,
            "impulse": impulse,
            "u_max": u_max,
            "force_noise": force_noise,
        }
        for name, text in numbers.items():
            values = _number_list(text, "--" + name.replace("_", "-"), name == "u_max")
            if values is not None:
                factors[name] = values
        base = cfg.to_dict()
        for item in vary or []:
            key, value = parse_assignment(item, "--vary")
            if key == "preset":
                raise ConfigError(PRESET_IS_NOT_A_SETTING)
            if key in numbers:  # a named factor, as its own flag would give it
                factors[key] = _number_list(value, f"--vary {key}", key == "u_max")
                continue
            list_valued = isinstance(_dotted(base, key), list)
            separator = ";" if list_valued or ";" in value else ","  # ';' between list values
            items = [v.strip() for v in value.split(separator) if v.strip()]
            factors[key] = factor_values(cfg, key, items)  # numbers for a numeric key
        spec = SweepSpec(
            base=base,
            factors=factors,
            episodes=episodes,
            seed=cfg.seed,
            chunk_size=chunk_size,
            batch_size=batch_size,
            hold_steps=hold_steps,
        )
        default = default_dir(f"sweep-{cfg.preset}")
        with output_dir(out, default) as out_dir:
            _enable_compilation_cache()
            done = [0, 0]

            def progress(d: int, t: int) -> None:
                done[:] = [d, t]
                update(d, t)

            try:
                with _step_progress(episodes) as update:
                    summary = run_sweep(spec, out_dir, workers=workers, progress=progress)
            except KeyboardInterrupt:
                typer.echo(
                    f"interrupted: {done[0]}/{done[1]} episodes kept in {out_dir}/chunks; "
                    "rerun the same command to resume (no summary was written)",
                    err=True,
                )
                raise typer.Exit(EXIT_INTERRUPTED) from None
        from swingup.app.sweep import summary_markdown

        typer.echo(summary_markdown(summary), nl=False)
        typer.echo(f"results: {out_dir}")


@app.command(cls=_Command)
def plan(
    preset: PresetOpt = None,
    x0: X0Opt = None,
    horizon: Annotated[
        int | None,
        typer.Option(
            "--horizon",
            "-H",
            help="Planning horizon N (steps); the MPC seed keeps the config's own horizon.",
            show_default="the config's horizon",
        ),
    ] = None,
    q: Annotated[
        str | None, typer.Option("--Q", help="State weights q1,...,q6 (diagonal of Q).")
    ] = None,
    r: Annotated[float | None, typer.Option("--R", help="Control weight R.")] = None,
    terminal_scale: Annotated[
        float | None, typer.Option("--terminal-scale", help="Terminal cost = scale * e^T Q e.")
    ] = None,
    u_max: UMaxOpt = None,
    guesses: Annotated[
        str,
        typer.Option("--guesses", help="Initial guesses to try: any of zeros,random,mpc."),
    ] = "zeros,random,mpc",
    polish: Annotated[
        bool, _flag("--polish/--no-polish", help="Refine the best plan with full DDP.")
    ] = False,
    max_iterations: Annotated[
        int, typer.Option("--max-iterations", help="iLQR iteration cap per guess.")
    ] = 500,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Output folder.", show_default="runs/plan-PRESET-TIME"),
    ] = None,
) -> None:
    """Optimise an open-loop swing-up plan (multi-start iLQR).

    Tries each initial guess, keeps the cheapest plan and writes plan.npz, plan.json,
    config.json and plan.png.  The cost is the config's: sum e'Qe + R u^2 over N steps plus
    terminal_scale * e'Qe at the end.
    """
    with _user_errors():
        q_values = None if q is None else parse_numbers(q, "--Q", 6)
        flags = {"cost.Q": q_values, "cost.R": r, "cost.terminal_scale": terminal_scale}
        flags.update(x0=_x0(x0), u_max=u_max)
        cfg = resolve_config(preset, config, set_, flags)
        from swingup.app.planning import GUESSES

        names = [g.strip() for g in guesses.split(",") if g.strip()]
        unknown = [g for g in names if g not in GUESSES]
        if unknown or not names:
            what = f"unknown initial guess {unknown[0]!r}" if unknown else "no initial guess"
            raise ConfigError(f"--guesses: {what}; choose from {','.join(GUESSES)}")
        if horizon is not None and horizon < 1:
            raise ConfigError(f"--horizon must be a positive integer, got {horizon}")
        if max_iterations < 1:
            raise ConfigError(f"--max-iterations must be a positive integer, got {max_iterations}")
        default = default_dir(f"plan-{cfg.preset}")
        with output_dir(out, default) as out_dir:
            _enable_compilation_cache()
            from swingup.app.planning import plan as plan_config
            from swingup.app.planning import save_plan

            t0 = time.perf_counter()
            with _spinner("planning (the first call compiles the solvers)"):
                result = plan_config(
                    cfg,
                    horizon=horizon,
                    guesses=names,
                    polish=polish,
                    max_iterations=max_iterations,
                )
            wall = time.perf_counter() - t0
            result.details["wall_time_s"] = wall
            save_plan(result, out_dir)
        rows = [
            (f"{name}{'  <- best' if name == result.initial_guess else ''}", f"{cost:.4f}")
            for name, cost in result.candidates.items()
        ]
        _print_table(f"iLQR cost from each initial guess, N = {result.horizon}:", rows)
        polished = ", polished with DDP" if result.polished else ""
        typer.echo(
            f"cost J = {result.cost:.4f} (initial guess: {result.initial_guess}{polished}; "
            f"{result.iterations} iterations; {result.status.name}; {wall:.1f} s)"
        )
        typer.echo(f"results: {out_dir}")


FormatOpt = Annotated[str, typer.Option("--format", "-f", help="toml or json.")]


def _dump(config: Config, fmt: str) -> str:
    if fmt == "json":
        return json.dumps(config.to_dict(), indent=2)
    if fmt == "toml":
        return config_to_toml(config)
    raise ConfigError(f"unknown format {fmt!r}; choose toml or json")


@app.command(cls=_Command)
def presets(
    name: Annotated[str | None, typer.Argument(help="Print this preset's full config.")] = None,
    fmt: FormatOpt = "toml",
) -> None:
    """List the presets, or print one as a config file to copy and edit."""
    with _user_errors():
        if name is None:
            width = max(map(len, PRESETS))
            for key, factory in PRESETS.items():
                doc = (factory.__doc__ or "").strip().splitlines()
                summary = PRESET_SUMMARIES.get(key) or (doc[0] if doc else "")
                typer.echo(f"{key:<{width}}  {summary}")
            return
        typer.echo(_dump(get_preset(name), fmt))


@app.command("show-config", cls=_Command)
def show_config(
    preset: PresetOpt = None,
    controller: ControllerOpt = None,
    x0: X0Opt = None,
    steps: StepsOpt = None,
    seed: SeedOpt = None,
    horizon: HorizonOpt = None,
    u_max: UMaxOpt = None,
    plant: PlantOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    fmt: FormatOpt = "toml",
) -> None:
    """Print the resolved and checked config (the options of `run`) as TOML or JSON."""
    with _user_errors():
        flags = _run_flags(controller, x0, steps, seed, horizon, u_max, plant)
        cfg = resolve_config(preset, config, set_, flags)
        # a MuJoCo plant needs its extra; what it is given is checked by validate
        typer.echo(_dump(_checked(cfg, plant=cfg.plant.engine == "swingup"), fmt))


# --- TOML output ---------------------------------------------------------------------------


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")  # pragma: no cover


def config_to_toml(config: Config) -> str:
    """The config as a TOML document that ``--config`` reads back to the same config."""
    data = dataclasses.asdict(config)
    lines = [
        f"# swingup config (preset {config.preset!r}); use it with: swingup run --config FILE",
    ]
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    for key, value in data.items():
        if key not in tables:
            lines.append(f"{key} = {_toml_value(value)}")
    for section, values in tables.items():
        lines.append("")
        lines.append(f"[{section}]")
        for key, value in values.items():
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


@app.command(cls=_Command)
def bench(
    quick: Annotated[
        bool,
        _flag("--quick", help="Fewer cases (H = 10 and MPPI K = 1024), fewer calls."),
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
        _flag("--compare", help="Also time crocoddyl and pytorch_mppi (pip install '.\\[bench]')."),
    ] = False,
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Also write the figures to this JSON file.")
    ] = None,
) -> None:
    """Time the solvers and the compiled controller step (see swingup.app.bench)."""
    with _user_errors():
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

            report = run_bench(quick=quick, steps=steps, compare=compare)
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
        _print_table("warm MPC step, median over the episode", rows)
        batched = [
            (
                name,
                f"{b['episodes_per_s']:.1f} episodes/s under vmap, "
                f"{b['sequential_episodes_per_s']:.1f} one after another "
                f"({b['episodes']} x {b['steps']} steps)",
            )
            for name, b in report["batched"].items()
        ]
        _print_table("closed-loop episodes, all in one compiled call", batched)
        if "compare" in report:
            _print_comparison(report["compare"])
        if json_out is not None:
            json_out.write_text(json.dumps(report, indent=2))
            typer.echo(f"written: {json_out}")
