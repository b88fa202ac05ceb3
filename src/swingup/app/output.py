"""Result folders and the files in them: created up front, written atomically, removed again
when a command fails before writing anything into them.

    with output_dir(out, default_dir("plan")) as folder:  # out, else a new runs/plan-TIME
        write_json(folder / "plan.json", summary)          # plan.json, or nothing at all

Every file is written to a temporary name ``.NAME.<random>.part`` in its folder, flushed to
disk and then renamed over ``NAME`` (``os.replace``, atomic on one file system), so an
interrupted write never leaves a truncated file under a final name.  A folder is checked
(created, and writable by a probe file) before a long computation, not after it.  An
``OSError`` in that check, or in a body run under ``writing``, becomes a ``ConfigError``
naming the folder, which the command line prints in one line.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from swingup.errors import ConfigError

#: Where a command puts its results when ``--out`` is not given.
RUNS_DIR = Path("runs")


# --- folders -------------------------------------------------------------------------------


def prepare_output_dir(out_dir: str | os.PathLike, what: str = "output directory") -> Path:
    """Create ``out_dir`` (and parents) and check that it is writable; ``what`` names it
    in the error."""
    out = Path(out_dir)
    try:
        blocking = next((p for p in (out, *out.parents) if p.exists() and not p.is_dir()), None)
        if blocking is not None:
            raise ConfigError(f"cannot use {what} {str(out)!r}: {str(blocking)!r} is not a folder")
        out.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-", delete=True)
        probe.close()
    except OSError as err:
        raise ConfigError(f"cannot write to {what} {str(out)!r}: {err.strerror or err}") from None
    return out


def check_output_file(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a ``Path`` once its folder exists and is writable (``prepare_output_dir``)
    and it is not itself a folder: checked before a long run, not after it."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{what} {str(path)!r} is a directory: give a file name")
    prepare_output_dir(path.parent, f"the {what}'s folder")
    return path


def default_dir(name: str) -> Path:
    """``runs/NAME-YYYYmmdd-HHMMSS``: a command's result folder when ``--out`` is not given."""
    return RUNS_DIR / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"


def fresh_dir(base: Path) -> Path:
    """``base``, else the first of ``base-2``, ``base-3``, ... that does not exist yet."""
    path, i = base, 1
    while path.exists():
        i += 1
        path = base.with_name(f"{base.name}-{i}")
    return path


def _missing_folders(*paths: Path) -> list[Path]:
    """The folders among ``paths`` and their parents that do not exist yet, deepest first
    (one that cannot be looked at counts as existing)."""
    missing = []
    for path in paths:
        for folder in (path, *path.parents):
            try:
                if folder.exists():
                    break
            except OSError:
                break
            missing.append(folder)
    return sorted(dict.fromkeys(missing), key=lambda f: len(f.parts), reverse=True)


@contextmanager
def removed_if_failed(*paths: Path) -> Iterator[None]:
    """If the body fails or is interrupted, remove the folders it created among ``paths``
    and their parents, where they are still empty."""
    missing = _missing_folders(*paths)
    try:
        yield
    except BaseException:
        for folder in missing:
            try:
                folder.rmdir()  # only succeeds if empty
            except OSError:
                pass
        raise


@contextmanager
def output_dir(out: Path | None, default: Path) -> Iterator[Path]:
    """Create the output folder (``out``, else ``fresh_dir(default)``) up front (fail fast)
    and yield it; if the body fails or is interrupted, remove the folders created here (it
    and its new parents) while empty."""
    path = out if out is not None else fresh_dir(default)
    with removed_if_failed(path):
        yield prepare_output_dir(path)


@contextmanager
def writing(out: Path) -> Iterator[None]:
    """An ``OSError`` in the body (disk full, folder removed) -> ``ConfigError`` naming
    the output folder ``out``."""
    try:
        yield
    except OSError as err:
        raise ConfigError(
            f"cannot write to output directory {str(out)!r}: {err.strerror or err}"
        ) from None


# --- atomic files --------------------------------------------------------------------------


@contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success rename it to ``path``.

    On any exception (KeyboardInterrupt included) the temporary file is removed and
    ``path`` is left as it was.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the usual permissions
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_json(path: str | os.PathLike, data: Any) -> None:
    """Strict JSON (non-finite floats become null), atomically."""
    text = json.dumps(_strict_json(data), indent=2, allow_nan=False) + "\n"
    with atomic_open(path, "w") as fh:
        fh.write(text)


def write_npz(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> None:
    """``arrays`` as an uncompressed ``.npz`` archive, atomically."""
    with atomic_open(path, "wb") as fh:
        np.savez(fh, **arrays)


def write_figure(path: str | os.PathLike, fig) -> None:
    """The matplotlib figure ``fig`` in the format of ``path``'s suffix (PNG without one),
    atomically."""
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format=Path(path).suffix.lstrip(".") or "png")


def _strict_json(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict_json(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
