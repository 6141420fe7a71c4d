"""Figures and HTML tables of the domain objects; the domain never imports this package.

Modules: :mod:`vpbo.viz.figure` (new axes, saving), :mod:`vpbo.viz.track`
(tracks and racelines), :mod:`vpbo.viz.race` (closed-loop runs) and
:mod:`vpbo.viz.tuning` (tuning runs).
"""

from vpbo.viz.figure import axes_for, image_format, new_figure, save_figure

__all__ = [
    'axes_for', 'image_format', 'new_figure', 'save_figure',
]
