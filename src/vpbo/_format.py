"""Number formatting and the short HTML summaries of result objects.

The result objects (:class:`~vpbo.track.Track`, :class:`~vpbo.raceline.Raceline`,
:class:`~vpbo.race.RaceLog`, :class:`~vpbo.tuning.TuningResult`, ...) show a
one-line ``repr`` and, in Jupyter, a small HTML table built here. This is a
ground-floor module: text only, no matplotlib (the axes of the ``plot``
methods come from :func:`vpbo.viz.figure.axes_for`).
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from typing import Any

Row = tuple[Any, ...]
"""A ``(label, value)`` row of a summary table."""


def fmt(value: Any, digits: int = 3, unit: str = "") -> str:
    """Format a number for a summary.

    Parameters
    ----------
    value
        A number, ``None`` or anything else (shown with ``str``).
    digits
        Digits after the decimal point of a float.
    unit
        Unit appended after a space, e.g. ``"s"``.

    Returns
    -------
    str
        ``"-"`` for ``None`` and non-finite floats, integers as they are,
        floats with ``digits`` decimals (zero without a sign), followed by
        the unit.
    """
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        text = str(value)
    elif isinstance(value, float) or hasattr(value, "__float__"):
        v = float(value)
        if not math.isfinite(v):
            return "-"
        text = f"{v:.{digits}f}"
        if float(text) == 0.0:
            text = text.lstrip("-")
    else:
        return str(value)
    return f"{text} {unit}" if unit else text


def fmt_trimmed(value: float, digits: int = 6) -> str:
    """Format a number with at most ``digits`` decimals, trailing zeros dropped.

    Parameters
    ----------
    value
        A finite number.
    digits
        Most digits after the decimal point.

    Returns
    -------
    str
        ``f"{value:.{digits}f}"`` without trailing zeros, keeping one digit
        after the point (``1.5``, ``2.0``, ``-0.0``): the numbers of the
        track YAML files.
    """
    text = f"{value:.{digits}f}".rstrip("0")
    return text + "0" if text.endswith(".") else text


def html_table(title: str, rows: Sequence[Row], header: Sequence[str] | None = None) -> str:
    """A small HTML table with a bold caption.

    Parameters
    ----------
    title
        Caption above the table.
    rows
        Rows of cells; each cell is shown with ``str`` and escaped. Two-cell
        rows read as ``label | value``.
    header
        Column headings, or ``None`` for none.

    Returns
    -------
    str
        An HTML fragment.
    """
    parts = [f"<div><strong>{html.escape(title)}</strong>", "<table>"]
    if header:
        cells = "".join(f"<th style='text-align:left'>{html.escape(str(h))}</th>" for h in header)
        parts.append(f"<tr>{cells}</tr>")
    for row in rows:
        cells = "".join(f"<td style='text-align:left'>{html.escape(str(c))}</td>" for c in row)
        parts.append(f"<tr>{cells}</tr>")
    parts.append("</table></div>")
    return "".join(parts)
