"""Occupancy maps (vpbo.export.rosmap): the map_server PNG and YAML, pixels and world coordinates."""


from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from helpers_export import read_map, world_to_pixel
from vpbo.errors import ConfigError
from vpbo.export import (
    FREE,
    OCCUPIED,
    OccupancyMap,
    export_track,
    occupancy_grid,
)
from vpbo.raceline import Raceline, compute_raceline
from vpbo.track import Track, load_track

RES = 0.05


@pytest.fixture(scope="module")
def track() -> Track:
    return load_track("four_corners")


@pytest.fixture(scope="module")
def line(track: Track) -> Raceline:
    return compute_raceline(track)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory, track: Track, line: Raceline) -> Path:
    out = tmp_path_factory.mktemp("export") / "maps" / "four_corners"
    export_track(track, line, out, resolution=RES, margin=1.0)
    return out


def test_map_yaml_has_the_map_server_keys(folder: Path) -> None:
    img, meta = read_map(folder)
    assert meta == {
        "image": "four_corners_map.png",
        "mode": "trinary",
        "resolution": RES,
        "origin": meta["origin"],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    assert len(meta["origin"]) == 3 and meta["origin"][2] == 0.0
    assert img.dtype == np.uint8 and img.ndim == 2
    assert set(np.unique(img)) == {OCCUPIED, FREE}


# -------------------------------------------------------------- occupancy
def test_centerline_is_free_and_beyond_the_boundaries_is_occupied(folder: Path, track: Track) -> None:
    img, meta = read_map(folder)
    c = track.centerline
    s = np.arange(8 * len(c.s)) * (c.length / (8 * len(c.s)))
    wl, wr = track.width_left(s), track.width_right(s)
    cases = [
        (np.zeros_like(s), FREE),
        (wl - 3 * RES, FREE),
        (-(wr - 3 * RES), FREE),
        (wl + 3 * RES, OCCUPIED),
        (-(wr + 3 * RES), OCCUPIED),
    ]
    for d, expected in cases:
        row, col = world_to_pixel(meta, img.shape[0], c.to_cartesian(s, d))
        assert np.all((row >= 0) & (row < img.shape[0]) & (col >= 0) & (col < img.shape[1]))
        np.testing.assert_array_equal(img[row, col], expected)
    # The margin leaves an occupied frame around the track.
    assert np.all(img[[0, -1], :] == OCCUPIED) and np.all(img[:, [0, -1]] == OCCUPIED)


def test_pixel_world_mapping_is_consistent(folder: Path, track: Track) -> None:
    img, meta = read_map(folder)
    height, width = img.shape
    res = meta["resolution"]
    ox, oy = meta["origin"][:2]
    # Every pixel centre agrees with the track's own inside test, except
    # within one pixel of a boundary.
    rows, cols = np.mgrid[0:height:3, 0:width:3]
    xy = np.stack([ox + (cols + 0.5) * res, oy + (height - rows - 0.5) * res], axis=-1)
    inside = track.is_inside(xy)
    s, d = track.project(xy)
    near = np.minimum(np.abs(d - track.width_left(s)), np.abs(d + track.width_right(s))) < res
    free = img[rows, cols] == FREE
    assert np.all((free == inside) | near)
    assert np.count_nonzero(free) > 1000
    # Pixel centres map back to their own pixel.
    r2, c2 = world_to_pixel(meta, height, xy)
    np.testing.assert_array_equal(r2, rows)
    np.testing.assert_array_equal(c2, cols)
    # The image covers the boundaries plus the 1 m margin.
    left, right = track.boundaries()
    pts = np.vstack([left, right])
    assert ox <= pts[:, 0].min() - 1.0 and oy <= pts[:, 1].min() - 1.0
    assert ox + width * res >= pts[:, 0].max() + 1.0
    assert oy + height * res >= pts[:, 1].max() + 1.0
    assert ox > pts[:, 0].min() - 1.0 - res and oy > pts[:, 1].min() - 1.0 - res


def test_occupancy_map_methods(track: Track) -> None:
    grid = occupancy_grid(track, resolution=0.2, margin=0.5)
    assert isinstance(grid, OccupancyMap)
    assert grid.image.shape == (grid.height, grid.width)
    rows, cols = np.mgrid[0 : grid.height, 0 : grid.width]
    centres = grid.pixel_to_world(rows, cols)
    assert centres.shape == (grid.height, grid.width, 2)
    r2, c2 = grid.world_to_pixel(centres)
    np.testing.assert_array_equal(r2, rows)
    np.testing.assert_array_equal(c2, cols)
    np.testing.assert_array_equal(grid.is_free(centres), grid.free)
    far = np.array([[grid.origin[0] - 5.0, 0.0], [0.0, grid.origin[1] + 1e4]])
    assert not np.any(grid.is_free(far))
    assert not np.any(grid.contains(*grid.world_to_pixel(far)))
    assert grid.is_free(track.centerline.xy).all()
    with pytest.raises(ValueError):
        grid.image[0, 0] = FREE
    ox, oy, _ = grid.origin
    assert ox / 0.2 == pytest.approx(round(ox / 0.2)) and oy / 0.2 == pytest.approx(round(oy / 0.2))


@pytest.mark.parametrize(
    ("resolution", "margin"),
    [(0.0, 1.0), (-0.05, 1.0), (math.nan, 1.0), (math.inf, 1.0), (True, 1.0), ("0.1", 1.0),
     (0.05, -1.0), (0.05, math.nan), (1e-5, 1.0)],
)
def test_occupancy_grid_rejects_bad_settings(track: Track, resolution: object, margin: float) -> None:
    with pytest.raises(ConfigError):
        occupancy_grid(track, resolution, margin)  # type: ignore[arg-type]
