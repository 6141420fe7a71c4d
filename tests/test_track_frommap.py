"""Tracks from occupancy maps (vpbo.track.mapfile, vpbo.track.frommap, `vpbo tracks from-map`):
round trips through `vpbo tracks export`, SLAM-like degraded maps, and the errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from helpers_maps import UNKNOWN, compare, degraded_map, write_map
from vpbo import cli
from vpbo.errors import TrackError
from vpbo.export import FREE, OCCUPIED
from vpbo.raceline import compute_raceline
from vpbo.track import builtin_track_names, load_track
from vpbo.track.frommap import track_from_map
from vpbo.track.mapfile import read_map
from vpbo.vehicle import VehicleParams

YAWS = {"four_corners": 0.3, "oval": 0.5, "technical": 0.7}


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    cli._register()
    return CliRunner()


@pytest.fixture(scope="module")
def limits() -> dict[str, float]:
    vehicle = VehicleParams()
    return {name: compute_raceline(load_track(name), vehicle).lap_time for name in builtin_track_names()}


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# ---------------------------------------------------------------- round trips
@pytest.mark.parametrize("name", builtin_track_names())
def test_export_then_from_map_round_trip(name: str, runner: CliRunner, limits, tmp_path: Path) -> None:
    # Measured at 5 cm/pixel: Hausdorff 0.9-2.4 cm, widths within 2.6 cm, limit lap +0.15 to +0.32 %.
    res = runner.invoke(cli.cli, ["tracks", "export", name, str(tmp_path / "map")])
    assert res.exit_code == 0, res.output
    out = tmp_path / f"{name}.yaml"
    res = runner.invoke(cli.cli, ["tracks", "from-map", str(tmp_path / "map" / f"{name}_map.yaml"), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert f"-> {out}" in res.output
    found, original = load_track(out), load_track(name)
    assert found.name == name
    distance, width = compare(original, found)
    assert distance < 0.05 and width < 0.05
    lap = compute_raceline(found, VehicleParams()).lap_time
    assert lap == pytest.approx(limits[name], rel=0.01)
    assert np.linalg.norm(found.centerline.xy[0]) < 0.1  # started nearest the world origin, the original start


@pytest.mark.parametrize("name", builtin_track_names())
def test_degraded_slam_map_round_trip(name: str, runner: CliRunner, limits, tmp_path: Path) -> None:
    # Speckle, 10 cm wall gaps, unknown cells outside the walls and in the infield, a rotated origin (seeded).
    # Measured: Hausdorff 1.5-2.4 cm, widths within 4.9-6.3 cm, limit lap +0.31 to +0.40 %.
    original = load_track(name)
    path = degraded_map(original, tmp_path, YAWS[name], seed=0)
    img = np.asarray(Image.open(tmp_path / f"{name}_map.png"))
    assert np.mean(img == UNKNOWN) > 0.5
    out = tmp_path / "found.csv"
    res = runner.invoke(cli.cli, ["tracks", "from-map", str(path), "--out", str(out), "--plot",
                                  str(tmp_path / "found.png")])
    assert res.exit_code == 0, res.output
    found = load_track(out)
    distance, width = compare(original, found)
    assert distance < 0.10 and width < 0.10
    assert compute_raceline(found, VehicleParams()).lap_time == pytest.approx(limits[name], rel=0.01)
    assert (tmp_path / "found.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_origin_yaw_negate_and_direction(tmp_path: Path) -> None:
    oval = load_track("oval")
    deg = read_map(degraded_map(oval, tmp_path, 0.5, seed=1))
    # the pixel -> world map honours the yaw: the inverse maps back
    r, c = deg.world_to_pixel(np.array([[1.0, 2.0], [-3.0, 4.5]]))
    np.testing.assert_allclose(deg.pixel_to_world(r, c), [[1.0, 2.0], [-3.0, 4.5]], atol=1e-12)
    ccw = track_from_map(deg, name="oval").track
    cw = track_from_map(deg, name="oval", direction="cw", start=(10.0, 0.0)).track
    assert np.linalg.norm(cw.centerline.xy[0] - [10.0, 0.0]) < 0.1
    x, y = cw.centerline.xy.T
    assert np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0  # clockwise
    assert np.mean(cw.w_right) == pytest.approx(np.mean(ccw.w_left), abs=0.01)  # the infield is on the right
    # negate: 1 with the image inverted reads the same map
    img = 255 - np.asarray(Image.open(tmp_path / "oval_map.png"))
    neg = read_map(write_map(tmp_path, "neg", img, deg.resolution, deg.origin, negate=1))
    np.testing.assert_array_equal(neg.free, deg.free)
    np.testing.assert_array_equal(neg.occupied, deg.occupied)


# --------------------------------------------------------------------- errors
def _box_map(folder: Path, islands: list[tuple[int, int, int, int]], name: str = "box") -> Path:
    img = np.full((120, 200), OCCUPIED, dtype=np.uint8)
    img[10:110, 10:190] = FREE
    for r0, r1, c0, c1 in islands:
        img[r0:r1, c0:c1] = OCCUPIED
    return write_map(folder, name, img, 0.05, (0.0, 0.0, 0.0))


@pytest.mark.parametrize("islands, phrase", [
    ([], "no closed loop"),
    ([(40, 80, 40, 90), (40, 80, 110, 160)], "several loops: the free space surrounds 2 separate islands"),
])
def test_no_loop_or_several_loops(runner: CliRunner, tmp_path: Path, islands, phrase: str) -> None:
    path = _box_map(tmp_path, islands)
    before = _files(tmp_path)
    res = runner.invoke(cli.cli, ["tracks", "from-map", str(path), "--out", str(tmp_path / "t.yaml"),
                                  "--plot", str(tmp_path / "t.png")])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("vpbo: error:") and phrase in lines[0]
    assert _files(tmp_path) == before  # nothing written


def test_a_larger_obstacle_is_noise_with_a_larger_hole_area(runner: CliRunner, tmp_path: Path) -> None:
    # Two infields of 2.5 x 2 m and 0.5 x 0.5 m (0.25 m² + a pixel row): several loops, unless --hole-area 0.3.
    path = _box_map(tmp_path, [(40, 80, 40, 90), (40, 51, 120, 130)])
    out = tmp_path / "t.yaml"
    res = runner.invoke(cli.cli, ["tracks", "from-map", str(path), "--out", str(out)])
    assert "several loops" in _one_line(res) and "--hole-area" in _one_line(res)
    res = runner.invoke(cli.cli, ["tracks", "from-map", str(path), "--out", str(out), "--hole-area", "0.3"])
    assert res.exit_code == 0, res.output  # one loop now; a rectangle's corners are too sharp for its widths:
    assert res.output.count("would fold over") == 1  # clipped, with one warning line


def _one_line(res) -> str:
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1, res.output
    return lines[0]


def test_one_island_is_a_loop_and_small_obstacles_are_noise(tmp_path: Path) -> None:
    # A ring of radii 1 and 2.4 m (centerline radius 1.7 m, 0.7 m each side) with a 15 x 15 cm box on it.
    yy, xx = np.mgrid[0:120, 0:120]
    r = np.hypot(xx - 59.5, yy - 59.5) * 0.05
    img = np.where((r > 1.0) & (r < 2.4), FREE, OCCUPIED).astype(np.uint8)
    img[14:17, 58:61] = OCCUPIED  # the box, 2.17-2.27 m from the centre
    img[100, 40] = UNKNOWN  # and one unknown cell
    found = track_from_map(read_map(write_map(tmp_path, "ring", img, 0.05, (-3.0, -3.0, 0.0))), name="ring")
    assert found.track.length == pytest.approx(2 * np.pi * 1.7, rel=0.01)
    assert found.free[15, 59] and found.free[100, 40]  # the box and the unknown cell became free space
    np.testing.assert_allclose(found.track.w_left, 0.7, atol=0.05)
    np.testing.assert_allclose(found.track.w_right, 0.7, atol=0.05)
    radius = np.linalg.norm(found.track.centerline.xy, axis=1)
    np.testing.assert_allclose(radius, 1.7, atol=0.03)


@pytest.mark.parametrize("text, phrase", [
    ("image: m.png\nresolution: 0.05\n", "missing required key 'origin'"),
    ("image: m.png\nresolution: 0.05\norigin: [0, 0, 0]\ncolour: red\n", "unknown key 'colour'"),
    ("image: m.png\nresolution: -1\norigin: [0, 0, 0]\n", "resolution: must be a number > 0, got -1"),
    ("image: m.png\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 2\n", "negate must be 0 or 1"),
    ("image: nothere.png\nresolution: 0.05\norigin: [0, 0, 0]\n", "not found"),
    ("image: m.png\nresolution: 0.05\norigin: [0, 0, 0]\nfree_thresh: 0.9\n", "free_thresh <= occupied_thresh"),
])
def test_bad_map_yaml(runner: CliRunner, tmp_path: Path, text: str, phrase: str) -> None:
    Image.fromarray(np.full((10, 10), FREE, dtype=np.uint8)).save(tmp_path / "m.png")
    (tmp_path / "m.yaml").write_text(text, encoding="utf-8")
    res = runner.invoke(cli.cli, ["tracks", "from-map", str(tmp_path / "m.yaml"), "--out", str(tmp_path / "t.yaml")])
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and phrase in lines[0]
    assert not (tmp_path / "t.yaml").exists()


def test_start_outside_the_free_space(tmp_path: Path) -> None:
    path = _box_map(tmp_path, [(40, 80, 60, 140)])
    with pytest.raises(TrackError, match=r"start \(100, 100\) is not in the free space"):
        track_from_map(read_map(path), start=(100.0, 100.0))


def test_pgm_and_colour_images_read_as_the_png(tmp_path: Path) -> None:
    # slam_toolbox / map_saver write PGM; a colour image is read as the mean of its channels.
    deg = read_map(degraded_map(load_track("oval"), tmp_path, 0.5, seed=2))
    gray = np.asarray(Image.open(tmp_path / "oval_map.png"))
    Image.fromarray(gray).save(tmp_path / "oval.pgm")
    rgb = np.stack([gray, gray, gray], axis=-1)
    Image.fromarray(rgb).save(tmp_path / "oval_rgb.png")
    text = (tmp_path / "oval_map.yaml").read_text(encoding="utf-8")
    for image in ("oval.pgm", "oval_rgb.png"):
        (tmp_path / "other.yaml").write_text(text.replace("oval_map.png", image), encoding="utf-8")
        other = read_map(tmp_path / "other.yaml")
        np.testing.assert_array_equal(other.free, deg.free)
        np.testing.assert_array_equal(other.occupied, deg.occupied)
