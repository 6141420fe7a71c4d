"""Figures of tracks and racelines.

Every function draws onto a matplotlib ``Axes`` it is given, or onto a new
one from :func:`vpbo.viz.figure.axes_for` when ``ax`` is ``None``, and
returns the ``Axes``. New figures are standalone (object-oriented API, Agg
canvas), so nothing here touches pyplot's global state or needs a display,
unless ``pyplot=True`` asks for a pyplot figure (the ``plot`` methods of
:class:`~vpbo.track.Track` and :class:`~vpbo.raceline.Raceline`).
``save_figure`` and ``image_format`` are re-exported from
:mod:`vpbo.viz.figure` for older callers.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection

from vpbo.viz.figure import axes_for, image_format, new_figure, save_figure

if TYPE_CHECKING:
    from vpbo.raceline import Raceline
    from vpbo.track import Track
    from vpbo.track.frommap import MapTrack

__all__ = [
    'image_format', 'plot_map_track', 'plot_raceline', 'plot_speed_profile', 'plot_track', 'save_figure',
    'save_raceline_figure',
]


def _closed(xy: np.ndarray) -> np.ndarray:
    return np.vstack([xy, xy[:1]])


def plot_track(track: Track, ax: Axes | None = None, centerline: bool = True, *, pyplot: bool = False) -> Axes:
    """Draw the track: both boundaries, the centerline and the direction of travel.

    Parameters
    ----------
    track
        The track.
    ax
        Axes to draw onto; a new figure is made when ``None``.
    centerline
        Also draw the centerline (dashed) and an arrow from the start
        (``s = 0``) in the direction of travel.
    pyplot
        Make a new figure with pyplot rather than a standalone one.

    Returns
    -------
    matplotlib.axes.Axes
        The axes, with equal aspect, metres on both axes and the track name
        and length as title.
    """
    ax = axes_for(ax, (7.0, 5.6), pyplot=pyplot)
    left, right = track.boundaries()
    for boundary in (left, right):
        b = _closed(boundary)
        ax.plot(b[:, 0], b[:, 1], color="black", linewidth=1.0)
    if centerline:
        curve = track.centerline
        c = _closed(np.asarray(curve.xy))
        ax.plot(c[:, 0], c[:, 1], color="0.55", linewidth=0.8, linestyle="--", label="centerline")
        p0 = curve.position(0.0)
        p1 = curve.position(min(1.5, 0.1 * track.length))
        ax.annotate("", xy=(float(p1[0]), float(p1[1])), xytext=(float(p0[0]), float(p0[1])),
                    arrowprops={"arrowstyle": "-|>", "color": "0.35", "linewidth": 1.2})
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{track.name}: {track.length:.2f} m")
    return ax


def plot_map_track(found: MapTrack, ax: Axes | None = None, *, pyplot: bool = False) -> Axes:
    """Draw a track found in an occupancy map over the map.

    Parameters
    ----------
    found
        The track, its map and the cleaned free region (:func:`vpbo.track.frommap.track_from_map`).
    ax
        Axes to draw onto; a new figure is made when ``None``.
    pyplot
        Make a new figure with pyplot rather than a standalone one.

    Returns
    -------
    matplotlib.axes.Axes
        World coordinates [m]: the map in gray (occupied black, unknown mid gray, free white), the
        free region the track was found in tinted, the track's boundaries and centerline on top.
    """
    from matplotlib.transforms import Affine2D

    ax = axes_for(ax, (7.0, 5.6), pyplot=pyplot)
    grid = found.map
    h, w = grid.shape
    shade = np.where(grid.free, 1.0, np.where(grid.occupied, 0.0, 0.6))
    rgb = np.repeat(shade[..., None], 3, axis=2)
    rgb[found.free] = (0.85, 0.93, 1.0)
    ox, oy, yaw = grid.origin
    image = ax.imshow(rgb, extent=(0.0, w * grid.resolution, 0.0, h * grid.resolution), origin="upper",
                      interpolation="nearest", zorder=0)
    image.set_transform(Affine2D().rotate(yaw).translate(ox, oy) + ax.transData)
    corners = grid.pixel_to_world(np.array([-0.5, -0.5, h - 0.5, h - 0.5]), np.array([-0.5, w - 0.5, -0.5, w - 0.5]))
    ax.update_datalim(corners)
    plot_track(found.track, ax)
    ax.autoscale_view()
    ax.set_title(f"{found.track.name} from {os.path.basename(grid.source)}: {found.track.length:.2f} m")
    return ax


def plot_raceline(
    raceline: Raceline, track: Track | None = None, ax: Axes | None = None, *, pyplot: bool = False
) -> Axes:
    """Draw the reference line coloured by its speed, on its track.

    Parameters
    ----------
    raceline
        The line and its velocity profile.
    track
        The track it belongs to: its boundaries and centerline are drawn
        (see :func:`plot_track`); ``None`` draws the line alone.
    ax
        Axes to draw onto; a new figure is made when ``None``.
    pyplot
        Make a new figure with pyplot rather than a standalone one.

    Returns
    -------
    matplotlib.axes.Axes
        The axes, with equal aspect, metres on both axes and a colourbar of
        the speed [m/s].
    """
    ax = axes_for(ax, (7.0, 5.6), pyplot=pyplot)
    if track is not None:
        plot_track(track, ax)
    pts = _closed(np.column_stack([raceline.x, raceline.y]))
    segments = np.stack([pts[:-1], pts[1:]], axis=1)
    speed = 0.5 * (raceline.v + np.roll(raceline.v, -1))
    lines = LineCollection(list(segments), cmap="viridis", linewidths=2.2)
    lines.set_array(speed)
    ax.add_collection(lines)
    ax.plot(raceline.x[:1], raceline.y[:1], marker="o", color="crimson", linestyle="none",
            label="start")
    ax.figure.colorbar(lines, ax=ax, label="speed [m/s]", shrink=0.85)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"{raceline.track_name}: {raceline.kind} line, {raceline.length:.2f} m, "
        f"lap {raceline.lap_time:.2f} s"
    )
    ax.legend(loc="best", fontsize="small")
    return ax


def plot_speed_profile(raceline: Raceline, ax: Axes | None = None, *, pyplot: bool = False) -> Axes:
    """Draw the velocity profile over arc length.

    Parameters
    ----------
    raceline
        The line and its velocity profile.
    ax
        Axes to draw onto; a new figure is made when ``None``.
    pyplot
        Make a new figure with pyplot rather than a standalone one.

    Returns
    -------
    matplotlib.axes.Axes
        The axes: speed [m/s] over arc length [m], with the mean speed.
    """
    ax = axes_for(ax, (7.0, 3.0), pyplot=pyplot)
    s = np.append(raceline.s, raceline.length)
    v = np.append(raceline.v, raceline.v[0])
    ax.plot(s, v, color="tab:blue", linewidth=1.4, label="speed")
    ax.axhline(raceline.mean_speed, color="tab:orange", linewidth=1.0, linestyle="--",
               label=f"mean {raceline.mean_speed:.2f} m/s")
    ax.set_xlim(0.0, raceline.length)
    ax.set_ylim(0.0, 1.05 * raceline.max_speed)
    ax.set_xlabel("s [m]")
    ax.set_ylabel("v [m/s]")
    ax.set_title(f"velocity profile (friction scale {raceline.friction_scale:g})")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize="small")
    return ax


def save_raceline_figure(
    raceline: Raceline, track: Track, path: str | os.PathLike[str], dpi: int = 150
) -> None:
    """Write the two-panel raceline figure (track map, velocity profile).

    Parameters
    ----------
    raceline
        The line and its velocity profile.
    track
        The track it belongs to.
    path
        Image file; its suffix picks the format (``.png``, ``.pdf``,
        ``.svg``, ...). Written atomically; parent directories are created.
    dpi
        Resolution of raster formats [dots per inch].

    Raises
    ------
    ConfigError
        If the suffix names no image format matplotlib can write.
    """
    fig = new_figure((7.5, 9.0))
    ax_map, ax_speed = fig.subplots(2, 1, height_ratios=[2.6, 1.0])
    plot_raceline(raceline, track, ax_map)
    plot_speed_profile(raceline, ax_speed)
    save_figure(fig, path, dpi)
