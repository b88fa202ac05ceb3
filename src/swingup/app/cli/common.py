"""What every ``swingup`` command shares: the Typer ``app`` and its entry point, the
one-line error handling, the flags common to several commands, the compilation cache.

Every input error (``ConfigError``, or a usage error of the command line) prints one line
``error: ...`` on stderr and exits with code ``EXIT_USAGE`` (2); Ctrl-C prints one line and
exits with ``EXIT_INTERRUPTED`` (130), through ``os._exit`` when ``swingup`` is the console
entry point.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperCommand, TyperGroup

from swingup.app.cli.resolve import state_labels
from swingup.app.config import CONTROLLERS, DEFAULT_SYSTEM
from swingup.app.presets import PRESETS
from swingup.errors import ConfigError
from swingup.systems import SYSTEMS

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


def _no_bool_metavar(option: Any) -> Any:
    """``option`` (a flag) shown in the help without ``<bool>`` after it, which reads as if
    the flag took a value (Typer 0.2x prints every option's type)."""
    if option is not None:
        option.metavar = ""
    return option


class Command(TyperCommand):
    """A command whose ``--help`` is listed like the other flags (``flag``)."""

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


def flag(*names: str, **settings: Any) -> Any:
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
        flag("--version", callback=_version, is_eager=True, help="Print the version."),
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
def user_errors() -> Iterator[None]:
    """ConfigError -> one line + exit 2; Ctrl-C -> one line + exit 130."""
    try:
        yield
    except ConfigError as err:
        _fail(str(err))
    except KeyboardInterrupt:
        typer.echo("interrupted: no complete results were written", err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None


# --- options shared by several commands ----------------------------------------------------


PresetOpt = Annotated[
    str | None,
    typer.Option(
        "--preset",
        "-p",
        help=f"Base settings: {', '.join(PRESETS)} (see `swingup presets`).",
        show_default="default",
    ),
]
SystemOpt = Annotated[
    str | None,
    typer.Option(
        "--system",
        help=f"The system to control, with its preset: {', '.join(SYSTEMS)} "
        "(see `swingup systems`).",
        show_default=DEFAULT_SYSTEM,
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
        help=(
            f"Initial state (for the {DEFAULT_SYSTEM}: {state_labels(DEFAULT_SYSTEM)}; another "
            "system's own, see `swingup systems`); write negatives as --x0=-0.1,0,3.1,0,3.1,0."
        ),
        show_default="the system's hanging state",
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
PlantOpt = Annotated[
    str | None,
    typer.Option(
        "--plant",
        help="Who simulates the plant: swingup, mujoco or mujoco-gym (plant.engine).",
        show_default="swingup",
    ),
]


# --- compilation cache ---------------------------------------------------------------------


def enable_compilation_cache() -> None:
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
