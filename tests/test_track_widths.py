"""Widths against corners (vpbo.track.widths): a boundary that would fold over is clipped, in one warning;
from-map picks the track, not the free space outside its walls; the community's tracks (when present)."""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from helpers_maps import write_map
from vpbo import cli
from vpbo.errors import TrackError, TrackWarning
from vpbo.export import FREE, OCCUPIED
from vpbo.track import Straight, Track, Turn, centerline_from_segments, load_track
from vpbo.track.frommap import track_from_map
from vpbo.track.mapfile import read_map
from vpbo.track.widths import CORNER_FRACTION, clip_widths

RACETRACKS = os.environ.get("VPBO_RACETRACKS", "")
"""A checkout of f1tenth_racetracks (its 23 track folders); the tests that need it skip without it."""


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    cli._register()
    return CliRunner()


def _tight_corner() -> np.ndarray:
    # A CCW loop of four left turns, one of radius 0.9 m (the others 3 m), points every 0.1 m.
    q = math.pi / 2
    segs = [Straight(6.0), Turn(q, 0.9, 0.5), Straight(6.0), Turn(q, 3.0, 0.5), Straight(6.0), Turn(q, 3.0, 0.5),
            Straight(6.0), Turn(q, 3.0, 0.5)]
    return centerline_from_segments(segs, spacing=0.1, close_with=(0, 2))


def test_a_tight_corner_is_clipped_to_what_it_allows_in_one_warning() -> None:
    # 1.1 m to each side: the left (inside) boundary would fold over in the 0.9 m corner. There the left
    # width becomes 0.9 x the smallest radius of the fitted centerline (0.89 m, the spline's); the right
    # side and the rest of the left stay at 1.1 m.
    with pytest.warns(TrackWarning) as record:
        t = Track.from_arrays("corner", _tight_corner(), 1.1, 1.1)
    assert len(record) == 1
    msg = str(record[0].message)
    c = t.centerline
    s = np.linspace(0.0, c.length, 40 * len(c.s), endpoint=False)
    r_min = 1.0 / float(np.max(c.curvature(s)))
    assert r_min == pytest.approx(0.9, rel=0.02)
    assert float(t.w_left.min()) == pytest.approx(CORNER_FRACTION * r_min, rel=0.01)
    np.testing.assert_allclose(t.w_right, 1.1)
    cut = t.w_left < 1.1
    clipped_length = float(np.sum(cut)) * c.length / len(c.s)
    assert 1.0 < clipped_length < 0.5 * math.pi * 0.9 + 2 * 0.5  # within the corner and its ramps
    i = int(np.argmin(t.w_left))
    x, y = c.xy[i]
    assert "the left boundary would fold over in a corner" in msg
    assert f"at s = {c.s[i]:.2f} m ({x:.2f}, {y:.2f})" in msg
    assert f"width clipped from 1.100 m to {t.w_left[i]:.3f} m" in msg and "--smooth" in msg
    assert "\n" not in msg


def test_a_clipped_track_written_and_read_back_loads_without_a_new_clip(tmp_path: Path) -> None:
    with pytest.warns(TrackWarning):
        t = Track.from_arrays("corner", _tight_corner(), 1.1, 1.1)
    t.to_yaml(tmp_path / "corner.yaml")
    with warnings.catch_warnings():
        warnings.simplefilter("error", TrackWarning)
        back = load_track(tmp_path / "corner.yaml")
    np.testing.assert_allclose(back.w_left, t.w_left, atol=1e-5)  # the file holds 6 decimals


def test_a_track_that_fits_its_corners_is_left_as_it_is() -> None:
    ring = Track.from_arrays("ring", np.column_stack([5 * np.cos(np.arange(60) * 2 * np.pi / 60),
                                                      5 * np.sin(np.arange(60) * 2 * np.pi / 60)]), 4.8, 1.0)
    wl, wr, clip = clip_widths(ring.centerline, ring.w_left, ring.w_right)
    assert clip is None
    np.testing.assert_array_equal(wl, ring.w_left)
    np.testing.assert_array_equal(wr, ring.w_right)


def test_cli_loads_the_tight_corner_with_one_warning_line(runner: CliRunner, tmp_path: Path) -> None:
    path = tmp_path / "corner.csv"
    path.write_text("# x_m, y_m, w_tr_right_m, w_tr_left_m\n"
                    + "".join(f"{x:.6f}, {y:.6f}, 1.1, 1.1\n" for x, y in _tight_corner()), encoding="utf-8")
    res = runner.invoke(cli.cli, ["tracks", "info", str(path)])
    assert res.exit_code == 0, res.output
    warning = [ln for ln in res.output.splitlines() if "warning" in ln]
    assert len(warning) == 1 and "would fold over" in warning[0]


# ------------------------------------------------------------- from-map
def _walls_on_paper(folder: Path) -> Path:
    # A map drawn as walls on free paper (the f1tenth_racetracks maps): a ring track of radii 1.5 and
    # 2.5 m between two 10 cm walls, free space inside the inner wall and outside the outer wall up to
    # the image's border; the outside (about 45 m²) is larger than the track (12.6 m²).
    res = 0.05
    yy, xx = np.mgrid[0:200, 0:200]
    r = np.hypot(xx - 99.5, yy - 99.5) * res
    img = np.full((200, 200), FREE, dtype=np.uint8)
    img[((r > 1.4) & (r <= 1.5)) | ((r >= 2.5) & (r < 2.6))] = OCCUPIED
    return write_map(folder, "paper", img, res, (-5.0, -5.0, 0.0))


def test_from_map_picks_the_track_not_the_free_space_outside_its_walls(runner: CliRunner, tmp_path: Path) -> None:
    path = _walls_on_paper(tmp_path)
    found = track_from_map(read_map(path), name="paper")
    assert found.track.length == pytest.approx(2 * math.pi * 2.0, rel=0.01)
    np.testing.assert_allclose(np.linalg.norm(found.track.centerline.xy, axis=1), 2.0, atol=0.03)
    np.testing.assert_allclose(found.track.w_left + found.track.w_right, 1.0, atol=0.06)
    out = tmp_path / "paper.yaml"
    res = runner.invoke(cli.cli, ["tracks", "from-map", str(path), "--out", str(out), "--smooth", "0.02"])
    assert res.exit_code == 0, res.output
    smoothed = load_track(out)  # the smoothing spline pulls the 2 m circle in by at most its tolerance
    radius = np.linalg.norm(smoothed.centerline.xy, axis=1)
    assert 2.0 - 0.02 - 0.005 < float(np.mean(radius)) < 2.0 and float(np.ptp(radius)) < 0.01


# ------------------------------------------------- f1tenth_racetracks
def _community() -> list[Path]:
    if not RACETRACKS or not Path(RACETRACKS).is_dir():
        return []
    return sorted(p for p in Path(RACETRACKS).iterdir() if p.is_dir() and list(p.glob("*_centerline.csv")))


needs_racetracks = pytest.mark.skipif(not _community(), reason="VPBO_RACETRACKS (f1tenth_racetracks) not set")


@needs_racetracks
@pytest.mark.slow
def test_all_23_community_tracks_load_from_centerline_and_from_map() -> None:
    # Measured: all 23 from the CSV as they are (18 with a clip warning) and from their own maps without
    # --start; the map's track is the CSV's within 1.5 % in length.
    folders = _community()
    assert len(folders) == 23
    for folder in folders:
        csv = next(folder.glob("*_centerline.csv"))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TrackWarning)
            from_csv = load_track(csv)
            from_map = track_from_map(read_map(next(folder.glob("*_map.yaml"))), name="m").track
        assert from_map.length == pytest.approx(from_csv.length, rel=0.015), folder.name
        assert float(np.min(from_map.w_left + from_map.w_right)) > 1.0, folder.name


def test_a_width_larger_than_the_whole_layout_is_refused_not_clipped() -> None:
    # A circle of radius 5 m spans a bounding box of 10 m x 10 m (diagonal 14.14 m): a 100 m width on
    # its outside would enclose the layout; it is a wrong number, refused rather than clipped inside.
    a = np.linspace(0.0, 2 * math.pi, 200, endpoint=False)
    pts = np.column_stack([5.0 * np.cos(a), 5.0 * np.sin(a)])
    with pytest.raises(TrackError, match=r"right width 100\.000 m is larger than the whole layout \(14\.1\d\d m"):
        Track.from_arrays("circle", pts, 1.0, 100.0)
    t = Track.from_arrays("circle", pts, 1.0, 14.0)  # outside a convex loop, 14 m folds nowhere
    assert float(t.w_right.max()) == pytest.approx(14.0)
