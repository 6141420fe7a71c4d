"""CSV tables of named numeric columns: the car's lap logs and drive logs.

One reader serves every log format whose rows are numbers under a header
line: it finds the named columns in any order among others, skips blank
lines, and refuses a missing column, a cell that is not a number, a
non-finite value or too few rows with one message that names the file
(and the line).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence

import numpy as np

from vpbo.errors import LogError

__all__ = ["read_number_table"]

_QUOTED = 80
"""Characters of an offending row quoted in a message."""


def read_number_table(
    text: str, where: str, columns: Sequence[str], *, min_rows: int = 2,
    rename: Callable[[str], str] | None = None,
) -> np.ndarray:
    """The named columns of a CSV text with a header line, as numbers.

    Parameters
    ----------
    text
        The file's text.
    where
        What the file is, for messages (for example ``"lap log laps.csv"``).
    columns
        The column names to read, in the order of the result's columns.
    min_rows
        Fewest data rows accepted.
    rename
        Maps a header name (stripped) to the name it stands for, for formats
        whose columns have other names (``None``: names as they are).

    Returns
    -------
    numpy.ndarray
        The values, shape (rows, len(columns)), every one finite.

    Raises
    ------
    LogError
        An empty text, a missing column, a cell that is not a number, a
        non-finite value, or fewer than ``min_rows`` rows.

    Examples
    --------
    >>> read_number_table("t,x,extra\\n0,1.5,a\\n0.1,2,b\\n", "log", ("t", "x")).tolist()
    [[0.0, 1.5], [0.1, 2.0]]
    """
    wanted = ", ".join(columns)
    reader = csv.reader(text.splitlines())
    header = next(reader, None)
    if header is None:
        raise LogError(f"{where}: empty file; expected a header line {','.join(columns)}")
    names = [rename(h.strip()) if rename else h.strip() for h in header]
    missing = [c for c in columns if c not in names]
    if missing:
        raise LogError(f"{where}: missing column {', '.join(missing)} (the header must name {wanted}; "
                       f"it names {', '.join(n for n in names if n) or 'nothing'})"[:600])
    index = [names.index(c) for c in columns]
    rows: list[list[float]] = []
    for lineno, row in enumerate(reader, start=2):
        if not row or not any(v.strip() for v in row):
            continue
        quoted = ",".join(row)[:_QUOTED]
        try:
            values = [float(row[i]) for i in index]
        except (IndexError, ValueError):
            raise LogError(f"{where}: line {lineno}: expected numbers in the columns {wanted}, "
                           f"got {quoted!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise LogError(f"{where}: line {lineno}: non-finite value in {quoted!r}")
        rows.append(values)
    if len(rows) < min_rows:
        raise LogError(f"{where}: too short: {len(rows)} rows, at least {min_rows} needed")
    return np.array(rows, dtype=float)
