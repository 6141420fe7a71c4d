"""New figures and axes for the plot functions, and saving figures to image files.

Every plot function of :mod:`vpbo.viz` draws onto the axes it is given or,
when ``ax`` is ``None``, onto new axes from :func:`axes_for`: by default a
standalone :class:`matplotlib.figure.Figure` with an Agg canvas, which
touches no pyplot state and needs no display; with ``pyplot=True`` (the
``plot`` methods of the result objects) a pyplot figure, shown inline in
Jupyter.
"""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vpbo._config import atomic_write
from vpbo.errors import ConfigError, show


def new_figure(figsize: tuple[float, float] = (7.0, 5.0)) -> Figure:
    """A standalone figure with constrained layout and an Agg canvas.

    Parameters
    ----------
    figsize
        Size [inch], ``(width, height)``.

    Returns
    -------
    matplotlib.figure.Figure
        Not registered with pyplot.
    """
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def axes_for(ax: Axes | None, figsize: tuple[float, float] = (6.4, 4.8), *, pyplot: bool = False) -> Axes:
    """The axes to draw onto.

    Parameters
    ----------
    ax
        Axes given by the caller, returned unchanged.
    figsize
        Size of a new figure [inch], ``(width, height)``.
    pyplot
        When ``ax`` is ``None``: ``True`` makes a new pyplot figure with one
        axes (shown inline in Jupyter), ``False`` a standalone one
        (:func:`new_figure`). Both use constrained layout.

    Returns
    -------
    matplotlib.axes.Axes
    """
    if ax is not None:
        return ax
    if pyplot:
        import matplotlib.pyplot as plt

        _, new = plt.subplots(figsize=figsize, layout="constrained")
        return new
    return new_figure(figsize).add_subplot()


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = 150) -> None:
    """Write ``fig`` to ``path`` atomically, in the format its suffix names.

    Parent directories are created; the file gets mode 0644.

    Raises
    ------
    ConfigError
        If the suffix names no image format matplotlib can write.
    """
    fmt = image_format(path)
    atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi), permissions=0o644, suffix=f".{fmt}")


def image_format(path: str | os.PathLike[str]) -> str:
    """The image format named by a file's suffix.

    Parameters
    ----------
    path
        Image file name.

    Returns
    -------
    str
        Format name for ``savefig`` (``"png"``, ``"pdf"``, ``"svg"``, ...).

    Raises
    ------
    ConfigError
        If the suffix names no format matplotlib can write.
    """
    p = Path(path)
    fmt = p.suffix.lstrip(".").lower()
    supported = FigureCanvasAgg(Figure()).get_supported_filetypes()
    if fmt not in supported:
        raise ConfigError(
            f"{p}: unknown image type {show(p.suffix)} (use one of "
            f"{', '.join('.' + k for k in sorted(supported))})"
        )
    return fmt
