"""Short text and HTML summaries of result objects, and the axes of their ``plot`` methods.

The result objects (:class:`~vpbo.track.Track`, :class:`~vpbo.raceline.Raceline`,
:class:`~vpbo.race.RaceLog`, :class:`~vpbo.tuning.TuningResult`, ...) show a
one-line ``repr`` and, in Jupyter, a small HTML table built here. Their
``plot`` methods draw with the functions of :mod:`vpbo.viz.track`,
:mod:`vpbo.viz.race` and :mod:`vpbo.viz.tuning` onto the axes returned
by :func:`axes_for`.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.axes import Axes

Row = tuple[str, Any]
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


def axes_for(ax: Axes | None, figsize: tuple[float, float] = (6.4, 4.8)) -> Axes:
    """The axes to draw onto.

    Parameters
    ----------
    ax
        Axes given by the caller, returned unchanged; when ``None``, a new
        pyplot figure with one axes is made (shown inline in Jupyter).
    figsize
        Size of a new figure [inch], ``(width, height)``.

    Returns
    -------
    matplotlib.axes.Axes
    """
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, new = plt.subplots(figsize=figsize, layout="constrained")
    return new
