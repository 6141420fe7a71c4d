"""Occupancy maps for the from-map tests: a track rasterised in a rotated frame and degraded like a SLAM map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image
from scipy import ndimage
from scipy.spatial import cKDTree

from vpbo.export import FREE, OCCUPIED, occupancy_grid
from vpbo.track import Track

UNKNOWN = 205
"""Gray value of an unknown cell in slam_toolbox / map_saver images."""


def write_map(folder: Path, name: str, image: np.ndarray, resolution: float, origin: tuple[float, float, float],
              negate: int = 0) -> Path:
    """Write ``<name>_map.png`` and ``<name>_map.yaml``; the YAML's path."""
    Image.fromarray(image.astype(np.uint8)).save(folder / f"{name}_map.png")
    x, y, yaw = (float(v) for v in origin)
    path = folder / f"{name}_map.yaml"
    path.write_text(f"image: {name}_map.png\nmode: trinary\nresolution: {resolution!r}\n"
                    f"origin: [{x!r}, {y!r}, {yaw!r}]\nnegate: {negate}\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.196\n", encoding="utf-8")
    return path


def degraded_map(track: Track, folder: Path, yaw: float, seed: int, resolution: float = 0.05) -> Path:
    """A SLAM-like map of ``track``, seeded.

    The track rasterised in a frame rotated by ``yaw`` (the map's origin carries the rotation back);
    walls 15 cm thick, unknown cells beyond them (outside and in the infield); twelve 10 cm gaps
    through the walls (free cells); 1 % of the free cells occupied and 1 % of the others free (speckle).
    """
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    rotated = Track.from_arrays(track.name, track.centerline.xy @ rot, track.w_left, track.w_right,
                                spacing=track.length / len(track.centerline.s))
    grid = occupancy_grid(rotated, resolution, 1.0)
    free = grid.image == FREE
    rng = np.random.default_rng(seed)
    dist = ndimage.distance_transform_edt(~free) * resolution
    wall = ~free & (dist <= 0.15)
    img = np.full(free.shape, UNKNOWN, dtype=np.uint8)
    img[free] = FREE
    img[wall] = OCCUPIED
    gy, gx = np.gradient(dist)
    rows, cols = np.nonzero(wall & (dist <= 1.01 * resolution))
    yy, xx = np.mgrid[0:free.shape[0], 0:free.shape[1]]
    for k in rng.choice(len(rows), 12, replace=False):
        r0, c0 = rows[k], cols[k]
        n = np.array([gy[r0, c0], gx[r0, c0]])
        n /= np.linalg.norm(n) + 1e-12
        box = (np.abs(yy - r0) <= 6) & (np.abs(xx - c0) <= 6) & wall
        across = np.abs((yy - r0) * -n[1] + (xx - c0) * n[0]) * resolution
        img[box & (across <= 0.05)] = FREE
    u = rng.random(free.shape)
    img[free & (u < 0.01)] = OCCUPIED
    img[~free & (u > 0.99)] = FREE
    ox, oy, _ = grid.origin
    x0, y0 = (float(v) for v in rot @ np.array([ox, oy]))
    return write_map(folder, track.name, img, resolution, (x0, y0, yaw))


def hausdorff(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance of two (N, 2) point sets [m]."""
    return float(max(cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max()))


def compare(original: Track, found: Track) -> tuple[float, float]:
    """Hausdorff distance of the centerlines (4000 points each) and the largest width difference [m]."""
    a = original.centerline.position(np.linspace(0.0, original.length, 4000, endpoint=False))
    b = found.centerline.position(np.linspace(0.0, found.length, 4000, endpoint=False))
    s, _ = original.project(found.centerline.xy)
    dw = max(np.abs(found.w_left - original.width_left(s)).max(), np.abs(found.w_right - original.width_right(s)).max())
    return hausdorff(a, b), float(dw)
