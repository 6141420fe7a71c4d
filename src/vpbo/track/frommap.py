"""A track from an occupancy map: the closed centerline of the free space and its widths.

:func:`track_from_map` turns a :class:`~vpbo.track.mapfile.MapFile` (a SLAM
map of the venue, or a map written by ``vpbo tracks export``) into a
:class:`~vpbo.track.model.Track`:

1. **Free space.** Free pixels; unknown pixels count as not free. Islands of
   non-free pixels smaller than ``hole_area`` inside the free space (speckle,
   cones, chair legs, thin obstacles) become free. A morphological opening
   with a disc of radius ``open_radius`` removes free speckle in walls and
   cuts passages narrower than twice that radius (a gap in a wall that lets
   the free space leak out). The track is the connected free region of the
   opened free space that holds ``start`` (default: of the largest regions, the
   largest that surrounds one island and does not reach the image's border: not
   the free space outside the walls of a map drawn on free paper), given back
   the free pixels within ``open_radius`` of it that the opening took (the
   opening would widen every speckle dent in a wall to the disc's size), with
   its small islands filled again.
2. **The loop.** The region's complement falls into the *outside* (the part
   reaching the image border) and *islands*. A track surrounds exactly one
   island (the infield): none is an error (no closed loop: an open corridor
   or a blob), more than one too (several loops, e.g. a figure 8 or a split
   track; a figure 8 cannot be a track anyway, its centerline crosses itself).
3. **Centerline.** The distance transforms to the outside, ``d_out``, and to
   the island, ``d_in`` (:func:`scipy.ndimage.distance_transform_edt`); the
   centerline is the zero line of ``d_out - d_in``, the points equidistant from
   both boundaries, traced with sub-pixel accuracy by marching squares
   (``contourpy``, matplotlib's contouring), its longest closed line. It is
   resampled every 2 pixels and smoothed: wiggles shorter than
   :data:`SMOOTH_WAVELENGTH` (or 30 pixels) are damped, the bends of a track
   are kept (a 1.3 m radius loses 1.5 mm;
   :func:`~vpbo.geometry.smoothing.smooth_loop_wavelength`), oriented (``direction``,
   counter-clockwise by default) and started at the point nearest ``start``.
4. **Widths.** ``d_in`` and ``d_out`` at the centerline nodes, their running
   median over :data:`WIDTH_WINDOW` along the loop, less half a pixel (a
   distance transform measures to the centre of the first non-free pixel,
   the boundary lies on its edge): the infield side is the left for a
   counter-clockwise track.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
from scipy import ndimage

from vpbo._config import Range, check_value
from vpbo.errors import TrackError
from vpbo.geometry.smoothing import smooth_loop_wavelength
from vpbo.track.mapfile import MapFile
from vpbo.track.model import Track

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["MapTrack", "track_from_map"]

HOLE_AREA = 0.25
"""Default largest island of non-free pixels inside the free space that is taken as noise [m²]."""

OPEN_RADIUS = 0.1
"""Default radius of the opening of the free space [m]."""

WIDTH_WINDOW = 0.3
"""Length of the running median of the widths along the centerline [m]: a dent in a wall shorter
than half of it (a speckle pixel on the wall) does not narrow the track."""

CANDIDATES = 5
"""How many of the largest free regions are looked at for the track when no start is given [-]."""

SMOOTH_WAVELENGTH = 1.5
"""Cut-off wavelength of the centerline's smoothing [m] (at least 30 pixels)."""


@dataclass(frozen=True, eq=False)
class MapTrack:
    """A track found in an occupancy map, with what it was found in.

    Attributes
    ----------
    track
        The track.
    map
        The map.
    free
        (H, W) bool, the cleaned free region the track was found in.
    """

    track: Track
    map: MapFile
    free: np.ndarray

    def plot(self, ax: Axes | None = None) -> Axes:
        """Draw the map, the cleaned free region and the track's centerline and boundaries.

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.

        Returns
        -------
        matplotlib.axes.Axes
        """
        from vpbo.viz.track import plot_map_track

        return plot_map_track(self, ax)


def _disc(radius_px: float) -> np.ndarray:
    r = int(math.floor(radius_px))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return cast("np.ndarray", x * x + y * y <= radius_px * radius_px + 1e-9)


def _fill_small_islands(free: np.ndarray, max_pixels: float) -> np.ndarray:
    """``free`` with the non-free components not touching the border and smaller than ``max_pixels`` set free."""
    labels, n = ndimage.label(~free)
    if n == 0:
        return free
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    small = sizes <= max_pixels
    small[0] = False
    small[border] = False
    return cast("np.ndarray", free | small[labels])


def _parse_direction(direction: str) -> float:
    if direction not in ("ccw", "cw"):
        raise TrackError(f"direction must be 'ccw' or 'cw', got {direction!r}")
    return 1.0 if direction == "ccw" else -1.0


def _closed_lines(field: np.ndarray) -> list[np.ndarray]:
    import contourpy

    gen = contourpy.contour_generator(z=field, line_type=contourpy.LineType.Separate)
    lines = cast("list[np.ndarray]", gen.lines(0.0))  # LineType.Separate: one (k, 2) array per line
    return [ln for ln in lines if len(ln) > 8 and np.allclose(ln[0], ln[-1])]


def _islands(region: np.ndarray) -> tuple[np.ndarray, int, list[int]]:
    """The labelled complement of ``region``, its label count, and the labels not touching the border."""
    rest, n_rest = ndimage.label(~region)
    border = set(np.unique(np.concatenate([rest[0], rest[-1], rest[:, 0], rest[:, -1]])).tolist()) - {0}
    return rest, n_rest, [k for k in range(1, n_rest + 1) if k not in border]


def _track_label(labels: np.ndarray, n: int, max_hole: float) -> int:
    """The free region that holds the track: of the :data:`CANDIDATES` largest, the largest that
    surrounds exactly one island and stays off the image's border, else the largest that surrounds
    one island, else the largest (islands of up to ``max_hole`` pixels are noise).

    A map drawn as walls on free paper (the ``f1tenth_racetracks`` maps) has three free regions: the
    outside, larger than the track, which reaches the border, the track between the walls, and the
    infield, which surrounds nothing.
    """
    sizes = np.bincount(labels.ravel(), minlength=n + 1)[1:]
    order = [int(k) + 1 for k in np.argsort(-sizes, kind="stable")[:CANDIDATES]]
    inner = np.zeros(labels.shape, dtype=bool)
    inner[2:-2, 2:-2] = True  # off the padding ring and the image's own border pixels
    loops = []
    for label in order:
        region = labels == label
        if len(_islands(_fill_small_islands(region, max_hole))[2]) == 1:
            if not np.any(region & ~inner):
                return label
            loops.append(label)
    return loops[0] if loops else order[0]


def track_from_map(
    grid: MapFile,
    *,
    name: str = "map",
    start: Sequence[float] | None = None,
    direction: str = "ccw",
    spacing: float = 0.1,
    hole_area: float = HOLE_AREA,
    open_radius: float = OPEN_RADIUS,
    smooth: float | None = None,
) -> MapTrack:
    """Find the track in an occupancy map (the steps in the module docstring).

    Parameters
    ----------
    grid
        The map.
    name
        Name of the track.
    start
        ``(x, y)`` [m]: the free region that holds this point is the track, and the centerline
        starts at its point nearest to it. Default: the free region that surrounds one
        infield and stays off the image's border (:func:`_track_label`), started nearest to
        the world origin (where SLAM usually starts mapping).
    direction
        ``"ccw"`` (counter-clockwise, the infield on the left) or ``"cw"``.
    spacing
        Node spacing of the track's centerline [m].
    hole_area
        Largest island of non-free pixels inside the free space removed as noise [m²], >= 0.
    open_radius
        Radius of the opening of the free space [m], >= 0 (0: none).
    smooth
        Also fit the centerline with this smoothing tolerance [m] (``smooth`` of
        :meth:`Track.from_arrays`), after the smoothing of step 3; ``None``: that smoothing alone.

    Returns
    -------
    MapTrack

    Raises
    ------
    TrackError
        No free space, a start outside the free space, no closed loop or several loops, or a
        track that fails validation (see :meth:`Track.from_arrays`).
    """
    sign = _parse_direction(direction)
    res = grid.resolution
    where = grid.source
    check_value(hole_area, Range(0.0), f"{where}: hole_area [m^2]", error=TrackError)
    check_value(open_radius, Range(0.0), f"{where}: open_radius [m]", error=TrackError)
    # 1. free space, padded by a non-free ring so that the image border is outside
    free = np.pad(grid.free, 1, constant_values=False)
    max_hole = hole_area / res**2
    free = _fill_small_islands(free, max_hole)
    cleaned = free
    disc = _disc(open_radius / res) if open_radius > 0 and open_radius / res >= 0.5 else None
    if disc is not None:
        cleaned = ndimage.binary_opening(free, structure=disc)
    labels, n = ndimage.label(cleaned)
    if n == 0:
        raise TrackError(f"{where}: the map has no free space (check negate and the thresholds)")
    if start is not None:
        r, c = grid.world_to_pixel(np.asarray(start, dtype=float))
        ri, ci = int(round(float(r))) + 1, int(round(float(c))) + 1
        inside = 0 <= ri < labels.shape[0] and 0 <= ci < labels.shape[1]
        label = int(labels[ri, ci]) if inside else 0
        if label == 0:
            raise TrackError(f"{where}: the start ({start[0]:g}, {start[1]:g}) is not in the free space of the map")
    else:
        label = _track_label(labels, n, max_hole)
    region = labels == label
    if disc is not None:  # give back what the opening took from the region's own edges (not what it cut off)
        grown, _ = ndimage.label(ndimage.binary_dilation(region, structure=disc) & free)
        keep = np.unique(grown[region])
        region = np.isin(grown, keep[keep > 0])
    region = _fill_small_islands(region, max_hole)
    # 2. outside and islands
    rest, n_rest, islands = _islands(region)
    border = set(range(1, n_rest + 1)) - set(islands)
    area = float(region.sum()) * res**2
    if not islands:
        raise TrackError(f"{where}: no closed loop in the free space ({area:.1f} m² of free space surrounds no "
                         "infield: an open corridor or an open area); close the walls in the map")
    if len(islands) > 1:
        sizes = ", ".join(f"{float(np.sum(rest == k)) * res**2:.2f}" for k in islands[:5])
        raise TrackError(f"{where}: several loops: the free space surrounds {len(islands)} separate islands "
                         f"({sizes} m²); a track is one loop around one infield (a figure 8 is not supported), "
                         f"edit the map, or count larger islands as noise (--hole-area, now {hole_area:g} m²)")
    outside = np.isin(rest, sorted(border))
    infield = rest == islands[0]
    d_out = ndimage.distance_transform_edt(~outside) * res
    d_in = ndimage.distance_transform_edt(~infield) * res
    # 3. centerline: the zero line of d_out - d_in, longest closed line, in world coordinates
    lines = _closed_lines(d_out - d_in)
    if not lines:
        raise TrackError(f"{where}: no closed centerline found between the walls")
    line = max(lines, key=lambda ln: float(np.sum(np.linalg.norm(np.diff(ln, axis=0), axis=1))))[:-1]
    cols, rows = line[:, 0] - 1.0, line[:, 1] - 1.0
    xy = grid.pixel_to_world(rows, cols)
    seg = np.linalg.norm(np.diff(np.vstack([xy, xy[:1]]), axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    step = 2.0 * res
    m = max(8, int(round(s[-1] / step)))
    t = np.arange(m) * (s[-1] / m)
    xy = np.column_stack([np.interp(t, s, np.append(xy[:, 0], xy[0, 0])),
                          np.interp(t, s, np.append(xy[:, 1], xy[0, 1]))])
    xy = smooth_loop_wavelength(xy, max(SMOOTH_WAVELENGTH, 30.0 * res)).xy
    x, y = xy[:, 0], xy[:, 1]
    if sign * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) < 0:
        xy = xy[::-1]
    anchor = np.zeros(2) if start is None else np.asarray(start, dtype=float)
    xy = np.roll(xy, -int(np.argmin(np.linalg.norm(xy - anchor, axis=1))), axis=0)
    # 4. widths at the points, then the track (its nodes resampled at `spacing`)
    r_px, c_px = grid.world_to_pixel(xy)
    coords = np.vstack([r_px + 1.0, c_px + 1.0])
    window = 2 * int(round(0.5 * WIDTH_WINDOW / step)) + 1
    w_in = ndimage.median_filter(ndimage.map_coordinates(d_in, coords, order=1), window, mode="wrap") - 0.5 * res
    w_out = ndimage.median_filter(ndimage.map_coordinates(d_out, coords, order=1), window, mode="wrap") - 0.5 * res
    w_left, w_right = (w_in, w_out) if sign > 0 else (w_out, w_in)
    if np.any(np.minimum(w_left, w_right) <= 0):
        raise TrackError(f"{where}: the track is narrower than a pixel somewhere; check the map's walls")
    track = Track.from_arrays(name, xy, w_left, w_right, spacing=spacing, source=where,
                              description=f"from the occupancy map {where}", smooth=smooth)
    return MapTrack(track, grid, region[1:-1, 1:-1])
