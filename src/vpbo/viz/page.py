"""The page of a report: :class:`Report`, its tables and its embedded figures.

:meth:`Report.html` renders one HTML document with the figures embedded as
base64 PNG, an inline style sheet and no script, so that the file opens
without network access, can be sent or archived, and shows the same
everywhere. The reports themselves are built by :mod:`vpbo.viz.report`
(races, and the choice by directory) and :mod:`vpbo.viz.report_tuning`.
"""

from __future__ import annotations

import base64
import html
import io
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vpbo._config import atomic_write_text
from vpbo._format import fmt_trimmed

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Report", "figure_html", "table_html"]

_STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto; max-width: 72em;
       color: #1d1d1f; padding: 0 1em; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.2em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 2em; }
p.key { font-size: 1.1em; background: #f2f5f9; padding: 0.6em 0.8em; border-radius: 4px; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #d0d0d0; padding: 0.25em 0.6em; text-align: left; }
th { background: #f2f2f2; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
img { max-width: 100%; height: auto; display: block; margin: 0.5em 0; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
.note { color: #555; font-size: 0.9em; }
.fail { color: #b00020; }
"""


def _cell(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return f"<td>{html.escape(str(value if value is not None else '-'))}</td>"
    if isinstance(value, int | float | np.integer | np.floating):
        text = fmt_trimmed(float(value), 4) if isinstance(value, float | np.floating) else str(value)
        return f"<td class='num'>{html.escape(text)}</td>"
    return f"<td>{html.escape(str(value))}</td>"


def table_html(header: Sequence[str] | None, rows: Sequence[Sequence[Any]]) -> str:
    """An HTML table; numbers right-aligned, every cell escaped.

    Parameters
    ----------
    header
        Column headings, or ``None``.
    rows
        Rows of cells (str, int, float with at most 4 decimals, bool, or ``None`` shown as ``-``).
    """
    parts = ["<table>"]
    if header:
        parts.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>")
    for row in rows:
        parts.append("<tr>" + "".join(_cell(c) for c in row) + "</tr>")
    parts.append("</table>")
    return "".join(parts)


def figure_html(fig: Figure, alt: str, dpi: int = 100) -> str:
    """The figure as an ``<img>`` with its PNG embedded in base64 (no external file)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    return f"<img alt='{html.escape(alt, quote=True)}' src='data:image/png;base64,{data}'>"


@dataclass(frozen=True)
class Report:
    """A report page.

    Attributes
    ----------
    title
        Page title and first heading.
    key
        The key figures, one line of plain text under the title (for a race
        the best lap time, for a tuning run the best J and lap time).
    sections
        ``(heading, HTML fragment)`` in page order.
    kind
        ``"race"`` or ``"tuning"``.
    """

    title: str
    key: str
    sections: tuple[tuple[str, str], ...]
    kind: str

    def html(self) -> str:
        """The whole page: one self-contained HTML document."""
        body = [f"<h1>{html.escape(self.title)}</h1>", f"<p class='key' id='key'>{html.escape(self.key)}</p>"]
        toc = "".join(f"<li><a href='#s{i}'>{html.escape(h)}</a></li>" for i, (h, _) in enumerate(self.sections))
        body.append(f"<ul>{toc}</ul>")
        for i, (heading, fragment) in enumerate(self.sections):
            body.append(f"<h2 id='s{i}'>{html.escape(heading)}</h2>\n{fragment}")
        return ("<!DOCTYPE html>\n<html lang='en'>\n<head>\n<meta charset='utf-8'>\n"
                f"<meta name='generator' content='vpbo report ({self.kind})'>\n"
                f"<title>{html.escape(self.title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
                + "\n".join(body) + "\n</body>\n</html>\n")

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`html` to ``path`` atomically; returns the path."""
        p = Path(path)
        atomic_write_text(p, self.html())
        return p
