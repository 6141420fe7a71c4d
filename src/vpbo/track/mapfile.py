"""Reading ROS ``map_server`` occupancy maps: the YAML description and its PGM or PNG image.

The YAML keys are those of ``map_server`` (ROS 1) and Nav2's map server::

    image: venue.pgm          # relative to the YAML file's folder
    resolution: 0.05          # m / pixel
    origin: [-12.3, -4.5, 0.0]  # pose of the lower-left pixel: x, y [m], yaw [rad]
    negate: 0                 # 1: white is occupied
    occupied_thresh: 0.65
    free_thresh: 0.196
    mode: trinary             # optional: trinary (default), scale or raw

A pixel's occupancy probability is ``p = (255 - v) / 255`` for gray value
``v`` (``v / 255`` with ``negate: 1``; a colour pixel's value is the mean of
its colour channels, as ``map_server`` takes it, and an alpha channel is
ignored); ``p > occupied_thresh`` is occupied,
``p < free_thresh`` free, anything between unknown. In ``raw`` mode the value
itself is the occupancy in percent (0-100, above 100 unknown). The origin's
yaw rotates the image about its lower-left corner (counter-clockwise).
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from vpbo._config import Range, check_value, read_yaml
from vpbo.errors import TrackError

__all__ = ["MAP_KEYS", "MapFile", "read_map"]

MAP_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")
"""The keys of a map YAML file; ``mode`` is optional."""

MAX_MAP_PIXELS = 100_000_000
"""Largest image read [pixels]."""


@dataclass(frozen=True, eq=False)
class MapFile:
    """An occupancy map, classified into free, occupied and unknown pixels.

    Attributes
    ----------
    free
        (H, W) bool, True for free pixels. Row 0 is the top of the image.
    occupied
        (H, W) bool, True for occupied pixels (neither: unknown).
    resolution
        Edge length of a pixel [m/pixel].
    origin
        ``(x, y, yaw)``: world position of the lower-left corner of the lower-left pixel [m] and the
        rotation of the image about it [rad].
    source
        The YAML file, for messages.
    """

    free: np.ndarray
    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    source: str = "<map>"

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` in pixels."""
        return (int(self.free.shape[0]), int(self.free.shape[1]))

    def pixel_to_world(self, rows: ArrayLike, cols: ArrayLike) -> np.ndarray:
        """World position of (fractional) pixel indices.

        Parameters
        ----------
        rows, cols
            Row (0 at the top) and column (0 at the left) indices, broadcastable to (...); integer
            indices are pixel centres.

        Returns
        -------
        numpy.ndarray
            (..., 2) positions [m].
        """
        r, c = np.broadcast_arrays(np.asarray(rows, dtype=float), np.asarray(cols, dtype=float))
        ox, oy, yaw = self.origin
        u = (c + 0.5) * self.resolution
        v = (self.shape[0] - r - 0.5) * self.resolution
        cy, sy = math.cos(yaw), math.sin(yaw)
        return np.stack([ox + cy * u - sy * v, oy + sy * u + cy * v], axis=-1)

    def world_to_pixel(self, points: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Fractional pixel indices of world positions (the inverse of :meth:`pixel_to_world`).

        Parameters
        ----------
        points
            (..., 2) positions [m].

        Returns
        -------
        rows, cols : numpy.ndarray
            (...) fractional row and column indices.
        """
        p = np.asarray(points, dtype=float)
        ox, oy, yaw = self.origin
        cy, sy = math.cos(yaw), math.sin(yaw)
        dx, dy = p[..., 0] - ox, p[..., 1] - oy
        u = cy * dx + sy * dy
        v = -sy * dx + cy * dy
        return self.shape[0] - v / self.resolution - 0.5, u / self.resolution - 0.5


def _number(data: dict[str, Any], key: str, where: str, rule: Range) -> float:
    check_value(data[key], rule, f"{where}: {key}", error=TrackError)
    return float(data[key])


def _image_values(path: Path, where: str) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            # PIL warns above its own pixel limit; ours (MAX_MAP_PIXELS) applies below.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as img:
                if img.width * img.height > MAX_MAP_PIXELS:
                    raise TrackError(f"{where}: image {path.name} has more than {MAX_MAP_PIXELS:,} pixels "
                                     f"({img.width} x {img.height})")
                if img.mode in ("I;16", "I;16B", "I;16L", "I"):
                    raise TrackError(f"{where}: image {path.name} is not 8-bit (mode {img.mode})")
                arr = np.asarray(img.convert("RGBA") if img.mode not in ("L", "P", "1") else img.convert("L"))
    except FileNotFoundError:
        raise TrackError(f"{where}: image file {path} not found") from None
    except Image.DecompressionBombError:
        raise TrackError(f"{where}: image {path.name} has more than {MAX_MAP_PIXELS:,} pixels "
                         "(its header says so; not read)") from None
    except (UnidentifiedImageError, OSError, ValueError, EOFError, SyntaxError) as exc:
        # PIL reports a truncated or malformed header as OSError, ValueError ("Reached EOF while
        # reading header"), EOFError or SyntaxError, depending on the format.
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise TrackError(f"{where}: cannot read image {path.name} ({detail})") from None
    if arr.ndim == 3:  # colour: the mean of the colour channels, as map_server does
        arr = arr[..., :3].astype(float).mean(axis=-1)
    return arr.astype(float)


def read_map(path: str | os.PathLike[str]) -> MapFile:
    """Read a ``map_server`` YAML file and its image (format in the module docstring).

    Parameters
    ----------
    path
        The YAML file.

    Returns
    -------
    MapFile

    Raises
    ------
    TrackError
        Unreadable or invalid YAML, an unknown or missing key, a value out of range, or an
        unreadable image; the message names the file.
    """
    p = Path(path)
    where = str(p)
    data = read_yaml(p, error=TrackError)
    if not isinstance(data, dict):
        raise TrackError(f"{where}: expected a map_server YAML mapping with keys {', '.join(MAP_KEYS[:-1])}")
    unknown = sorted(str(k) for k in data if k not in MAP_KEYS)
    if unknown:
        raise TrackError(f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(MAP_KEYS)})")
    missing = [k for k in ("image", "resolution", "origin") if k not in data]
    if missing:
        raise TrackError(f"{where}: missing required key {missing[0]!r}")
    data = {"negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary", **data}
    if not isinstance(data["image"], str) or not data["image"]:
        raise TrackError(f"{where}: image must be a file name, got {data['image']!r}")
    res = _number(data, "resolution", where, Range(0.0, closed="neither"))
    origin = data["origin"]
    if not (isinstance(origin, list) and len(origin) in (2, 3)
            and all(Range().holds(v) for v in origin)):
        raise TrackError(f"{where}: origin must be [x, y, yaw] (numbers), got {origin!r}")
    pose = (float(origin[0]), float(origin[1]), float(origin[2]) if len(origin) == 3 else 0.0)
    negate = data["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise TrackError(f"{where}: negate must be 0 or 1, got {negate!r}")
    occ_t = _number(data, "occupied_thresh", where, Range(0.0, 1.0))
    free_t = _number(data, "free_thresh", where, Range(0.0, 1.0))
    if not 0.0 <= free_t <= occ_t <= 1.0:
        raise TrackError(f"{where}: need 0 <= free_thresh <= occupied_thresh <= 1, got {free_t!r} and {occ_t!r}")
    mode = data["mode"]
    if mode not in ("trinary", "scale", "raw"):
        raise TrackError(f"{where}: mode must be trinary, scale or raw, got {mode!r}")
    values = _image_values(p.parent / data["image"], where)
    if mode == "raw":
        known = values <= 100
        occ_p = values / 100.0
        return MapFile(known & (occ_p < free_t), known & (occ_p > occ_t), res, pose, where)
    occ_p = values / 255.0 if negate else (255.0 - values) / 255.0
    return MapFile(occ_p < free_t, occ_p > occ_t, res, pose, where)
