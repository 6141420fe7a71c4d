"""F1TENTH CSVs (vpbo.export.f1tenth): raceline and centerline files, heading conventions, CLI."""


from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from helpers_export import read_raceline
from vpbo.cli import _register, cli
from vpbo.errors import ConfigError
from vpbo.export import (
    CENTERLINE_HEADER,
    RACELINE_COLUMNS,
    RACELINE_UNITS,
    ExportError,
    centerline_csv_text,
    centerline_path_beside,
    export_track,
    f1tenth_centerline_text,
    write_centerline_csv,
    write_f1tenth_centerline,
    write_f1tenth_csvs,
    write_f1tenth_raceline,
)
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


def _wrap(a: np.ndarray) -> np.ndarray:
    return math.pi - np.mod(math.pi - a, 2.0 * math.pi)


# ------------------------------------------------------------ raceline CSV
def test_raceline_csv_columns_and_profile(folder: Path, line: Raceline) -> None:
    path = folder / "four_corners_raceline.csv"
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[0] == RACELINE_COLUMNS == CSV_HEADER
    assert lines[2] == RACELINE_UNITS
    assert lines[1].startswith("# four_corners mincurv raceline") and "+x axis (east)" in lines[1]
    assert all(";" in row and not row.startswith("#") for row in lines[3:])
    data = read_raceline(path)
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
    e, n = read_raceline(east), read_raceline(north)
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


# --------------------------------------------------------------------- CLI
def _one_error_line(output: str) -> str:
    lines = output.strip().splitlines()
    assert len(lines) == 1, output
    assert lines[0].startswith("vpbo: error: ")
    return lines[0]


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
    data = read_raceline(csv)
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


def test_track_csv_is_the_name_then_the_centerline_csv(tmp_path: Path, track: Track) -> None:
    text = centerline_csv_text(track)
    assert text == f"# {track.name}\n" + f1tenth_centerline_text(track)
    write_centerline_csv(track, tmp_path / "t.csv")
    assert (tmp_path / "t.csv").read_text(encoding="utf-8") == text
