"""F1TENTH export: occupancy map, raceline and centerline CSVs, ``vpbo tracks export``."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from PIL import Image

from vpbo.cli import _register, cli
from vpbo.errors import ConfigError, VpboError
from vpbo.export import (
    CENTERLINE_HEADER,
    FREE,
    OCCUPIED,
    RACELINE_COLUMNS,
    RACELINE_UNITS,
    ExportError,
    OccupancyMap,
    centerline_path_beside,
    check_output_directory,
    export_track,
    occupancy_grid,
    write_f1tenth_centerline,
    write_f1tenth_csvs,
    write_f1tenth_raceline,
)
from vpbo.export import f1tenth as export_mod
from vpbo.raceline import CSV_HEADER, Raceline, compute_raceline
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


def _read_map(folder: Path, name: str = "four_corners") -> tuple[np.ndarray, dict]:
    meta = yaml.safe_load((folder / f"{name}_map.yaml").read_text(encoding="utf-8"))
    with Image.open(folder / meta["image"]) as im:
        assert im.mode == "L"
        img = np.asarray(im).copy()
    return img, meta


def _world_to_pixel(meta: dict, height: int, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """map_server convention: origin is the lower-left corner of the lower-left pixel, row 0 on top."""
    res = meta["resolution"]
    ox, oy = meta["origin"][:2]
    col = np.floor((xy[..., 0] - ox) / res).astype(int)
    row = height - 1 - np.floor((xy[..., 1] - oy) / res).astype(int)
    return row, col


def _read_raceline(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=";", skiprows=3)


def _wrap(a: np.ndarray) -> np.ndarray:
    return math.pi - np.mod(math.pi - a, 2.0 * math.pi)


# ------------------------------------------------------------ folder layout
def test_export_writes_the_f1tenth_folder(folder: Path) -> None:
    assert sorted(p.name for p in folder.iterdir()) == [
        "four_corners_centerline.csv",
        "four_corners_map.png",
        "four_corners_map.yaml",
        "four_corners_raceline.csv",
    ]
    assert (folder / "four_corners_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    mode = (folder / "four_corners_map.png").stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask


def test_map_yaml_has_the_map_server_keys(folder: Path) -> None:
    img, meta = _read_map(folder)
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
    img, meta = _read_map(folder)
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
        row, col = _world_to_pixel(meta, img.shape[0], c.to_cartesian(s, d))
        assert np.all((row >= 0) & (row < img.shape[0]) & (col >= 0) & (col < img.shape[1]))
        np.testing.assert_array_equal(img[row, col], expected)
    # The margin leaves an occupied frame around the track.
    assert np.all(img[[0, -1], :] == OCCUPIED) and np.all(img[:, [0, -1]] == OCCUPIED)


def test_pixel_world_mapping_is_consistent(folder: Path, track: Track) -> None:
    img, meta = _read_map(folder)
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
    r2, c2 = _world_to_pixel(meta, height, xy)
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


# ------------------------------------------------------------ raceline CSV
def test_raceline_csv_columns_and_profile(folder: Path, line: Raceline) -> None:
    path = folder / "four_corners_raceline.csv"
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[0] == RACELINE_COLUMNS == CSV_HEADER
    assert lines[2] == RACELINE_UNITS
    assert lines[1].startswith("# four_corners mincurv raceline") and "+x axis (east)" in lines[1]
    assert all(";" in row and not row.startswith("#") for row in lines[3:])
    data = _read_raceline(path)
    np.testing.assert_array_equal(data, np.loadtxt(path, delimiter=";", comments="#"))
    assert data.shape == (len(line.s), 7)
    s, x, y, psi, kappa, vx, ax = data.T
    assert s[0] == 0.0 and np.all(np.diff(s) > 0.0)
    closing = s[-1] + math.hypot(x[0] - x[-1], y[0] - y[-1])
    assert closing == pytest.approx(line.length, rel=1e-4)
    # Heading from central differences of the positions (wrapping round the seam).
    dx = np.roll(x, -1) - np.roll(x, 1)
    dy = np.roll(y, -1) - np.roll(y, 1)
    assert np.max(np.abs(_wrap(psi - np.arctan2(dy, dx)))) < 5e-3
    assert np.all((psi > -math.pi) & (psi <= math.pi))
    # Curvature = d psi / ds.
    ds = np.diff(np.append(s, line.length))
    dpsi = _wrap(np.roll(psi, -1) - psi) / ds
    np.testing.assert_allclose(0.5 * (kappa + np.roll(kappa, -1)), dpsi, atol=2e-2)
    np.testing.assert_allclose(vx, line.v, atol=1e-7)
    np.testing.assert_allclose(kappa, line.kappa, atol=1e-7)
    # ax = vx dvx/ds, constant over each segment, the last closing the loop.
    np.testing.assert_allclose(ax, (np.roll(vx, -1) ** 2 - vx**2) / (2.0 * ds), rtol=1e-5, atol=1e-5)


def test_raceline_csv_north_convention(tmp_path: Path, line: Raceline) -> None:
    east = write_f1tenth_raceline(line, tmp_path / "east.csv")
    north = write_f1tenth_raceline(line, tmp_path / "north.csv", psi_zero="north")
    assert "+y axis (north)" in north.read_text(encoding="utf-8").splitlines()[1]
    e, n = _read_raceline(east), _read_raceline(north)
    np.testing.assert_array_equal(np.delete(e, 3, axis=1), np.delete(n, 3, axis=1))
    np.testing.assert_allclose(_wrap(n[:, 3] - (e[:, 3] - math.pi / 2)), 0.0, atol=1e-6)
    assert np.all((n[:, 3] > -math.pi) & (n[:, 3] <= math.pi))
    with pytest.raises(ConfigError):
        write_f1tenth_raceline(line, tmp_path / "bad.csv", psi_zero="south")  # type: ignore[arg-type]
    assert not (tmp_path / "bad.csv").exists()


# ----------------------------------------------------------- centerline CSV
def test_centerline_csv_round_trips_through_load_track(folder: Path, track: Track) -> None:
    path = folder / "four_corners_centerline.csv"
    text = path.read_text(encoding="utf-8")
    assert text.splitlines()[0] == CENTERLINE_HEADER
    data = np.loadtxt(path, delimiter=",", comments="#")
    assert data.shape == (len(track.centerline.s), 4)
    np.testing.assert_allclose(data[:, :2], track.centerline.xy, atol=1e-7)
    np.testing.assert_allclose(data[:, 2], track.w_right, atol=1e-7)
    np.testing.assert_allclose(data[:, 3], track.w_left, atol=1e-7)
    loaded = load_track(path)
    assert loaded.length == pytest.approx(track.length, rel=1e-5)
    _, d = track.project(loaded.centerline.xy)
    assert np.max(np.abs(d)) < 1e-4
    np.testing.assert_allclose(loaded.w_left, track.width_left(0.0), atol=1e-6)
    np.testing.assert_allclose(loaded.w_right, track.width_right(0.0), atol=1e-6)


def test_centerline_csv_keeps_per_point_widths(tmp_path: Path) -> None:
    th = np.linspace(0.0, 2.0 * math.pi, 60, endpoint=False)
    xy = 5.0 * np.column_stack([np.cos(th), np.sin(th)])
    track = Track.from_arrays("ring", xy, 1.0 + 0.3 * np.sin(th), 0.8 + 0.2 * np.cos(th))
    path = write_f1tenth_centerline(track, tmp_path / "ring.csv")
    loaded = load_track(path)
    s, _ = track.project(loaded.centerline.xy)
    np.testing.assert_allclose(loaded.w_left, track.width_left(s), atol=2e-3)
    np.testing.assert_allclose(loaded.w_right, track.width_right(s), atol=2e-3)


def test_centerline_path_beside() -> None:
    assert centerline_path_beside("maps/Spa_raceline.csv") == Path("maps/Spa_centerline.csv")
    assert centerline_path_beside("line.csv") == Path("line_centerline.csv")
    assert centerline_path_beside("a/b.txt") == Path("a/b_centerline.txt")


def test_write_csv_pair(tmp_path: Path, track: Track, line: Raceline) -> None:
    r, c = write_f1tenth_csvs(track, line, tmp_path / "new" / "x_raceline.csv")
    assert (r, c) == (tmp_path / "new" / "x_raceline.csv", tmp_path / "new" / "x_centerline.csv")
    assert r.read_text(encoding="utf-8").startswith(CSV_HEADER + "\n")
    assert c.read_text(encoding="utf-8").startswith(CENTERLINE_HEADER + "\n")
    with pytest.raises(ExportError, match="different files"):
        write_f1tenth_csvs(track, line, tmp_path / "same.csv", tmp_path / "same.csv")
    assert not (tmp_path / "same.csv").exists()


# ------------------------------------------------------------------ errors
def test_export_errors_write_nothing(tmp_path: Path, track: Track, line: Raceline) -> None:
    a_file = tmp_path / "file"
    a_file.write_text("keep", encoding="utf-8")
    for target, match in ((a_file, "not a directory"), (a_file / "sub", "not a directory")):
        with pytest.raises(ExportError, match=match):
            export_track(track, line, target)
        with pytest.raises(ExportError):
            check_output_directory(target)
    assert a_file.read_text(encoding="utf-8") == "keep"
    # A destination file that is a directory: nothing else is written.
    out = tmp_path / "out"
    (out / "four_corners_map.png").mkdir(parents=True)
    with pytest.raises(ExportError, match="is a directory"):
        export_track(track, line, out)
    assert [p.name for p in out.iterdir()] == ["four_corners_map.png"]
    with pytest.raises(ConfigError):
        export_track(track, line, tmp_path / "bad", resolution=-1.0)
    assert not (tmp_path / "bad").exists()
    odd = Track.from_arrays("a/b", track.centerline.xy, track.w_left, track.w_right)
    with pytest.raises(ExportError, match="file name"):
        export_track(odd, line, tmp_path / "odd")
    assert not (tmp_path / "odd").exists()
    assert issubclass(ExportError, VpboError)


def test_failed_write_leaves_no_files(
    tmp_path: Path, track: Track, line: Raceline, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"n": 0}
    real_fsync = os.fsync

    def flaky_fsync(fd: int) -> None:
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(28, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(export_mod.os, "fsync", flaky_fsync)
    with pytest.raises(ExportError, match="No space left"):
        export_track(track, line, tmp_path / "deep" / "out", resolution=0.2)
    assert calls["n"] == 3
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------- CLI
def _one_error_line(output: str) -> str:
    lines = output.strip().splitlines()
    assert len(lines) == 1, output
    assert lines[0].startswith("vpbo: error: ")
    return lines[0]


def test_cli_tracks_export(tmp_path: Path) -> None:
    _register()
    out = tmp_path / "Four"
    result = CliRunner().invoke(
        cli, ["tracks", "export", "four_corners", str(out), "--resolution", "0.2", "--margin", "0.5"]
    )
    assert result.exit_code == 0, result.output
    assert "0.2 m/pixel" in result.output
    img, meta = _read_map(out)
    assert meta["resolution"] == 0.2
    track = load_track("four_corners")
    row, col = _world_to_pixel(meta, img.shape[0], np.asarray(track.centerline.xy))
    assert np.all(img[row, col] == FREE)
    assert _read_raceline(out / "four_corners_raceline.csv").shape[1] == 7
    assert load_track(out / "four_corners_centerline.csv").length == pytest.approx(track.length, rel=1e-5)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["no_such_track"], "no such track"),
        (["four_corners", "--resolution", "0"], "resolution"),
        (["four_corners", "--resolution", "-0.1"], "resolution"),
        (["four_corners", "--resolution", "nan"], "resolution"),
        (["four_corners", "--resolution", "1e-6"], "coarser resolution"),
        (["four_corners", "--margin", "-1"], "margin"),
    ],
)
def test_cli_tracks_export_errors(tmp_path: Path, args: list[str], message: str) -> None:
    _register()
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["tracks", "export", args[0], str(out), *args[1:]])
    assert result.exit_code == 2
    assert message in _one_error_line(result.output)
    assert not out.exists()


def test_cli_tracks_export_into_a_file(tmp_path: Path) -> None:
    _register()
    a_file = tmp_path / "map"
    a_file.write_text("keep", encoding="utf-8")
    result = CliRunner().invoke(cli, ["tracks", "export", "four_corners", str(a_file)])
    assert result.exit_code == 2
    assert "not a directory" in _one_error_line(result.output)
    assert a_file.read_text(encoding="utf-8") == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map"]


def test_cli_raceline_csv_writes_the_centerline_beside(tmp_path: Path) -> None:
    _register()
    csv = tmp_path / "out" / "fc_raceline.csv"
    result = CliRunner().invoke(cli, ["raceline", "four_corners", "--csv", str(csv), "--psi", "north"])
    assert result.exit_code == 0, result.output
    center = tmp_path / "out" / "fc_centerline.csv"
    assert str(center) in result.output
    text = csv.read_text(encoding="utf-8")
    assert text.startswith(CSV_HEADER + "\n") and "(north)" in text.splitlines()[1]
    line = compute_raceline(load_track("four_corners"))
    data = _read_raceline(csv)
    np.testing.assert_allclose(data[:, 5], line.v, atol=1e-7)
    np.testing.assert_allclose(_wrap(data[:, 3] - line.psi + math.pi / 2), 0.0, atol=1e-6)
    assert center.read_text(encoding="utf-8").startswith(CENTERLINE_HEADER + "\n")


def test_cli_raceline_csv_error_is_one_line(tmp_path: Path) -> None:
    _register()
    a_file = tmp_path / "file"
    a_file.write_text("keep", encoding="utf-8")
    result = CliRunner().invoke(cli, ["raceline", "four_corners", "--csv", str(a_file / "x.csv")])
    assert result.exit_code == 2
    assert "not a directory" in _one_error_line(result.output)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
