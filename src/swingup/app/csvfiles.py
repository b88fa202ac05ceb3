"""CSV files of rows (dicts with the same keys): written atomically, read back as strings.

A file's header is the first row's keys in their order; lines end in ``\\n``.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable

from swingup.app.output import atomic_open


def write_csv(path: str | os.PathLike, rows: list[dict]) -> None:
    """Write ``rows`` to ``path`` atomically: a header line, then one line per row."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    with atomic_open(path, "w") as fh:
        fh.write(buf.getvalue())


def read_rows(paths: Iterable[str | os.PathLike]) -> list[dict[str, str]]:
    """The rows of the CSV files ``paths``, one after another, values as strings."""
    rows = []
    for path in paths:
        with open(path, newline="") as fh:
            rows.extend(csv.DictReader(fh))
    return rows
