"""Occupancy maps of tracks for ROS ``map_server`` and the F1TENTH Gym / simulator.

An 8-bit grayscale PNG (free 254, occupied 0) and its YAML description
(:class:`OccupancyMap`, built by :func:`occupancy_grid`).
"""

from __future__ import annotations

import io
import json
import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike

from vpbo._config import Range, check_value
from vpbo.errors import ConfigError, show

if TYPE_CHECKING:
    from vpbo.track.model import Track

FREE = 254
"""Gray value of a free pixel [-]."""

OCCUPIED = 0
"""Gray value of an occupied pixel [-]."""

OCCUPIED_THRESH = 0.65
"""``map_server`` occupancy probability above which a pixel is occupied [-]."""

FREE_THRESH = 0.196
"""``map_server`` occupancy probability below which a pixel is free [-]."""

MAX_PIXELS = 25_000_000
"""Largest number of pixels of an occupancy map [-]."""

_PLAIN_YAML = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A ROS ``map_server`` occupancy image of a track.

    Attributes
    ----------
    image
        (H, W) uint8 gray values, :data:`FREE` (254) on the track and
        :data:`OCCUPIED` (0) elsewhere. Row 0 is the top of the map (largest
        y), column 0 the left (smallest x), as ``map_server`` reads images.
    resolution
        Edge length of a pixel [m/pixel].
    origin
        ``(x, y, yaw)`` of the map in the world [m, m, rad]: ``(x, y)`` is
        the lower-left corner of the lower-left pixel; ``yaw`` is 0.

    Notes
    -----
    Pixel ``(row, col)`` covers ``x in [ox + col r, ox + (col + 1) r)`` and
    ``y in [oy + (H - 1 - row) r, oy + (H - row) r)``, with ``r`` the
    resolution; its centre is at ``ox + (col + 0.5) r``,
    ``oy + (H - row - 0.5) r``.
    """

    image: np.ndarray
    resolution: float
    origin: tuple[float, float, float]

    def __post_init__(self) -> None:
        img = np.array(self.image, dtype=np.uint8)
        if img.ndim != 2 or img.size == 0:
            raise ValueError(f"image must have shape (H, W) with H, W >= 1, got {img.shape}")
        img.flags.writeable = False
        object.__setattr__(self, "image", img)
        object.__setattr__(self, "resolution", _check_positive(self.resolution, "resolution", "m/pixel"))
        origin = tuple(float(v) for v in self.origin)
        if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
            raise ValueError(f"origin must be three finite numbers (x, y, yaw), got {self.origin}")
        object.__setattr__(self, "origin", origin)

    @property
    def height(self) -> int:
        """Number of pixel rows H [-]."""
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        """Number of pixel columns W [-]."""
        return int(self.image.shape[1])

    @property
    def free(self) -> np.ndarray:
        """(H, W) bool, True where the pixel is free (on the track)."""
        return cast("np.ndarray", self.image == FREE)

    def pixel_to_world(self, rows: ArrayLike, cols: ArrayLike) -> np.ndarray:
        """World position of pixel centres.

        Parameters
        ----------
        rows, cols
            Pixel row (0 at the top) and column (0 at the left), broadcastable
            to a common shape (...); need not lie inside the image.

        Returns
        -------
        numpy.ndarray
            (..., 2) centre positions ``(x, y)`` [m].
        """
        r, c = np.broadcast_arrays(np.asarray(rows, dtype=float), np.asarray(cols, dtype=float))
        ox, oy, _ = self.origin
        x = ox + (c + 0.5) * self.resolution
        y = oy + (self.height - r - 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def world_to_pixel(self, points: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Pixel that contains each world position.

        Parameters
        ----------
        points
            (..., 2) positions ``(x, y)`` [m].

        Returns
        -------
        rows, cols : numpy.ndarray
            (...) int row (0 at the top) and column (0 at the left); may lie
            outside the image, see :meth:`contains`.
        """
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (2,):
            raise ValueError(f"points must have shape (..., 2), got {p.shape}")
        ox, oy, _ = self.origin
        cols = np.floor((p[..., 0] - ox) / self.resolution).astype(int)
        rows = self.height - 1 - np.floor((p[..., 1] - oy) / self.resolution).astype(int)
        return rows, cols

    def contains(self, rows: ArrayLike, cols: ArrayLike) -> np.ndarray:
        """Whether pixel indices lie inside the image.

        Parameters
        ----------
        rows, cols
            Integer pixel indices, broadcastable to a common shape (...).

        Returns
        -------
        numpy.ndarray
            (...) bool.
        """
        r, c = np.broadcast_arrays(np.asarray(rows), np.asarray(cols))
        return (r >= 0) & (r < self.height) & (c >= 0) & (c < self.width)

    def is_free(self, points: ArrayLike) -> np.ndarray:
        """Whether world positions fall on free pixels.

        Parameters
        ----------
        points
            (..., 2) positions ``(x, y)`` [m].

        Returns
        -------
        numpy.ndarray
            (...) bool; False outside the image.
        """
        rows, cols = self.world_to_pixel(points)
        inside = self.contains(rows, cols)
        out = np.zeros(rows.shape, dtype=bool)
        out[inside] = self.image[rows[inside], cols[inside]] == FREE
        return out

    def png_bytes(self) -> bytes:
        """The image encoded as an 8-bit grayscale PNG.

        Returns
        -------
        bytes
            PNG file contents, H rows of W pixels, mode ``L``.
        """
        from PIL import Image

        buf = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(self.image)).save(buf, format="PNG")
        return buf.getvalue()

    def yaml_text(self, image: str, mode: bool = True) -> str:
        """The ``map_server`` YAML description of the map.

        Parameters
        ----------
        image
            Image file name as written in the YAML, relative to the YAML
            file's folder.
        mode
            Write ``mode: trinary``; the F1TENTH gym rejects the key
            (its ``TrackSpec`` has no such field), so its maps go without.

        Returns
        -------
        str
            YAML with ``image``, ``mode`` (trinary, unless ``mode`` is false), ``resolution`` [m/pixel],
            ``origin`` [m, m, rad], ``negate`` (0), ``occupied_thresh`` and
            ``free_thresh``.
        """
        name = image if _PLAIN_YAML.fullmatch(image) else json.dumps(image)
        ox, oy, yaw = self.origin
        lines = [
            f"image: {name}",
            *(["mode: trinary"] if mode else []),
            f"resolution: {self.resolution!r}",
            f"origin: [{ox!r}, {oy!r}, {yaw!r}]",
            "negate: 0",
            f"occupied_thresh: {OCCUPIED_THRESH!r}",
            f"free_thresh: {FREE_THRESH!r}",
        ]
        return "\n".join(lines) + "\n"


def _check_positive(value: float, what: str, unit: str, allow_zero: bool = False) -> float:
    check_value(value, Range(0.0, closed="both" if allow_zero else "neither"), f"{what} [{unit}]")
    return float(value)


def _boundary_polygons(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Left and right boundary, (n, 2) each [m], four points per centerline node."""
    c = track.centerline
    n = 4 * len(c.s)
    s = np.arange(n) * (c.length / n)
    return c.to_cartesian(s, track.width_left(s)), c.to_cartesian(s, -track.width_right(s))


def occupancy_grid(track: Track, resolution: float = 0.05, margin: float = 1.0) -> OccupancyMap:
    """Rasterise a track into an occupancy map.

    Parameters
    ----------
    track
        The track.
    resolution
        Pixel edge length [m/pixel], > 0.
    margin
        Occupied border [m], >= 0, between the bounding box of the track
        boundaries and the edge of the image.

    Returns
    -------
    OccupancyMap
        A pixel is free when its centre lies in the corridor between the
        left and the right boundary, occupied otherwise. The origin is
        snapped to a multiple of the resolution, so that pixel edges fall on
        multiples of it.

    Raises
    ------
    ConfigError
        For a resolution or margin that is not a positive (non-negative)
        finite number, or a map of more than :data:`MAX_PIXELS` pixels.

    Notes
    -----
    The boundaries are the closed polygons through
    ``position(s) +- w(s) normal(s)`` at four points per centerline node.
    Each pixel row is filled by the even-odd rule over the edges of both
    polygons: a pixel centre is free when a ray from it to the left crosses
    an odd number of edges, which for two nested loops is the corridor
    between them. Each edge counts for the rows whose centre height lies in
    ``[min(y_a, y_b), max(y_a, y_b))``, so a vertex is counted once where the
    boundary passes through a row and never at a horizontal tangent.
    """
    res = _check_positive(resolution, "resolution", "m/pixel")
    pad = _check_positive(margin, "margin", "m", allow_zero=True)
    left, right = _boundary_polygons(track)
    pts = np.vstack([left, right])
    lo = pts.min(axis=0) - pad
    hi = pts.max(axis=0) + pad
    ox = round(math.floor(lo[0] / res) * res, 9)
    oy = round(math.floor(lo[1] / res) * res, 9)
    width = max(1, int(math.ceil((hi[0] - ox) / res)))
    height = max(1, int(math.ceil((hi[1] - oy) / res)))
    if width * height > MAX_PIXELS:
        raise ConfigError(
            f"resolution {show(res)} m/pixel gives a {width} x {height} pixel map "
            f"(more than {MAX_PIXELS:,} pixels); use a coarser resolution"
        )

    a = np.vstack([left, right])
    b = np.vstack([np.roll(left, -1, axis=0), np.roll(right, -1, axis=0)])
    y_lo = np.minimum(a[:, 1], b[:, 1])
    y_hi = np.maximum(a[:, 1], b[:, 1])
    k_start = np.clip(np.ceil((y_lo - oy) / res - 0.5), 0, height).astype(np.int64)
    k_end = np.clip(np.ceil((y_hi - oy) / res - 0.5), 0, height).astype(np.int64)
    count = np.maximum(k_end - k_start, 0)
    edge = np.repeat(np.arange(len(a)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    k = k_start[edge] + (np.arange(len(edge)) - first)
    y = oy + (k + 0.5) * res
    ax, ay, bx, by = a[edge, 0], a[edge, 1], b[edge, 0], b[edge, 1]
    x_cross = ax + (y - ay) * (bx - ax) / (by - ay)
    col = np.clip(np.floor((x_cross - ox) / res - 0.5).astype(np.int64) + 1, 0, width)
    toggles = np.zeros((height, width + 1), dtype=np.uint8)
    np.add.at(toggles, (k, col), 1)
    inside = (np.cumsum(toggles, axis=1, dtype=np.uint8)[:, :width] & 1).astype(bool)
    image = np.where(inside[::-1], FREE, OCCUPIED).astype(np.uint8)
    return OccupancyMap(image=image, resolution=res, origin=(ox, oy, 0.0))
