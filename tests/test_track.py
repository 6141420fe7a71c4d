"""Track: loading, validation, widths, track-limit tests, built-in tracks, CLI."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vpbo.cli import _register, cli
from vpbo.errors import TrackError
from vpbo.track import Straight, Track, Turn, builtin_track_names, centerline_from_segments, load_track


def circle_points(radius: float, n: int) -> np.ndarray:
    th = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack([radius * np.cos(th), radius * np.sin(th)])


def yaml_track(
    path: Path,
    pts: np.ndarray | list,
    extra: str = "",
    wl: object = 1.0,
    wr: object = 1.0,
    name: str = "t",
) -> Path:
    lines = [f"name: {name}", f"width_left: {wl}", f"width_right: {wr}", "centerline:"]
    lines += [f"  - [{float(x)!r}, {float(y)!r}]" for x, y in np.asarray(pts, dtype=float)]
    path.write_text("\n".join(lines) + "\n" + extra, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def ring() -> Track:
    # CCW circle of radius 5 m, 1 m to each side.
    return Track.from_arrays("ring", circle_points(5.0, 120), 1.0, 1.0)


# ------------------------------------------------------------------ basics
def test_ring_widths_boundaries(ring: Track) -> None:
    assert ring.length == pytest.approx(2 * math.pi * 5.0, rel=1e-4)
    left, right = ring.boundaries()
    np.testing.assert_allclose(np.linalg.norm(left, axis=1), 4.0, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(right, axis=1), 6.0, atol=1e-4)
    assert ring.width_left(np.zeros((2, 3))).shape == (2, 3)
    np.testing.assert_allclose(ring.width_right([-1.0, 100.0]), 1.0)


def test_is_inside_and_margin(ring: Track) -> None:
    pts = np.array([[5.0, 0.0], [4.05, 0.0], [3.95, 0.0], [5.95, 0.0], [6.05, 0.0]])
    np.testing.assert_array_equal(ring.is_inside(pts), [True, True, False, True, False])
    np.testing.assert_array_equal(
        ring.is_inside(pts, margin=0.1), [True, False, False, False, False]
    )
    hint = np.zeros(len(pts))
    np.testing.assert_array_equal(ring.is_inside(pts, s_hint=hint), ring.is_inside(pts))


def test_footprint_inside(ring: Track) -> None:
    # At (5, 0) the track heads +y; a 0.58 x 0.31 m car.
    assert ring.footprint_inside(5.0, 0.0, math.pi / 2, 0.58, 0.31)
    assert ring.footprint_inside(5.0, 0.0, math.pi / 2, 0.58, 0.31, s_hint=0.0)
    # Body edge at 5.8 + 0.155 = 5.955 < 6: inside; at 5.9 + 0.155 > 6: outside.
    assert ring.footprint_inside(5.8, 0.0, math.pi / 2, 0.58, 0.31)
    assert not ring.footprint_inside(5.9, 0.0, math.pi / 2, 0.58, 0.31)
    assert not ring.footprint_inside(7.0, 0.0, math.pi / 2, 0.58, 0.31, s_hint=0.0)
    # Across the track the 0.58 m length no longer fits from 5.75 (edge 6.04).
    assert not ring.footprint_inside(5.75, 0.0, 0.0, 0.58, 0.31)


def test_per_point_widths_interpolate(tmp_path: Path) -> None:
    pts = circle_points(5.0, 8)
    wl = [0.5, 1.0, 0.5, 1.0, 0.5, 1.0, 0.5, 1.0]
    t = Track.from_yaml(
        yaml_track(tmp_path / "w.yaml", pts, wl=wl, wr=0.7, extra="spacing: 0.05\n")
    )
    s_pts, _ = t.project(pts)
    # Widths live at the 0.05 m nodes: at most half a node of slope 0.5 m / 3.9 m away.
    np.testing.assert_allclose(t.width_left(s_pts), wl, atol=0.5 / 3.9 * 0.025 + 1e-6)
    # Halfway between points 0 and 1 (in arc length): the mean.
    assert float(t.width_left(0.5 * (s_pts[0] + s_pts[1]))) == pytest.approx(0.75, abs=1e-3)
    np.testing.assert_allclose(t.w_right, 0.7)


def test_yaml_and_csv_round_trip(tmp_path: Path) -> None:
    t = load_track("four_corners")
    t.to_yaml(tmp_path / "a.yaml")
    t.to_csv(tmp_path / "a.csv")
    for loaded in (Track.from_file(tmp_path / "a.yaml"), load_track(tmp_path / "a.csv")):
        assert len(loaded.centerline.s) == len(t.centerline.s)
        assert loaded.length == pytest.approx(t.length, abs=1e-5)
        np.testing.assert_allclose(loaded.centerline.xy, t.centerline.xy, atol=1e-5)
        np.testing.assert_allclose(loaded.w_left, t.w_left, atol=1e-6)
    assert Track.from_yaml(tmp_path / "a.yaml").name == "four_corners"


def test_csv_header_comments_whitespace(tmp_path: Path) -> None:
    pts = circle_points(5.0, 24)
    lines = ["# a comment", "x_m, y_m, w_tr_right_m, w_tr_left_m", ""]
    lines += [f" {x:.6f} , {y:.6f},0.8 , 1.2  # point" for x, y in pts]
    (tmp_path / "c.csv").write_text("\n".join(lines) + "\n")
    t = Track.from_csv(tmp_path / "c.csv")
    assert t.name == "c"
    np.testing.assert_allclose(t.w_right, 0.8)
    np.testing.assert_allclose(t.w_left, 1.2)


def test_load_track_by_name_and_path(tmp_path: Path) -> None:
    assert load_track("oval").source == "builtin:oval"
    p = yaml_track(tmp_path / "x.yaml", circle_points(5.0, 16))
    assert load_track(str(p)).source == str(p)
    with pytest.raises(TrackError, match="four_corners, oval, technical"):
        load_track("no_such_track")


# --------------------------------------------------------------- built-ins
def _peaks(track: Track, threshold: float) -> list[tuple[float, float]]:
    """(peak |curvature|, heading change) of each region where |kappa| > threshold."""
    c = track.centerline
    n = 8000
    s = np.arange(n) * (c.length / n)
    k = c.curvature(s)
    above = np.abs(k) > threshold
    assert not above.all()
    start = int(np.argmin(above))
    k, above = np.roll(k, -start), np.roll(above, -start)
    edges = np.flatnonzero(np.diff(above.astype(int)))
    regions = []
    for a, b in zip(edges[::2] + 1, edges[1::2] + 1, strict=True):
        regions.append((float(np.max(np.abs(k[a:b]))), float(np.sum(k[a:b]) * c.length / n)))
    return regions


def test_builtin_names() -> None:
    assert builtin_track_names() == ["four_corners", "oval", "technical"]


def test_four_corners_design() -> None:
    t = load_track("four_corners")
    assert 60.0 <= t.length <= 70.0
    total = t.w_left + t.w_right
    assert 1.5 <= total.min() and total.max() <= 2.5
    peaks = _peaks(t, 1.0 / 3.0)
    assert len(peaks) == 4
    radii = [1.0 / p for p, _ in peaks]
    assert all(1.1 <= r <= 2.5 for r in radii)
    assert max(abs(turn) for _, turn in peaks) > math.radians(120)  # the hairpin
    # Straights: |kappa| < 0.01 over at least 8 m three times, the longest >= 12 m.
    c = t.centerline
    s = np.arange(len(c.s)) * (c.length / len(c.s))
    flat = np.abs(c.curvature(s)) < 0.01
    start = int(np.argmin(flat))
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], np.roll(flat, -start), [0]]))))[::2]
    runs = runs * c.length / len(c.s)
    assert np.sum(runs >= 8.0) >= 3 and runs.max() >= 12.0
    assert np.all(t.w_left * np.maximum(c.curvature(c.s), 0) < 1.0)


def test_oval_design() -> None:
    t = load_track("oval")
    assert 40.0 <= t.length <= 60.0
    np.testing.assert_allclose(t.w_left + t.w_right, 2.0)
    peaks = _peaks(t, 0.02)
    assert len(peaks) == 2
    for peak, turn in peaks:
        assert turn == pytest.approx(math.pi, abs=0.05)
        assert 4.0 <= 1.0 / peak <= 5.0


def test_technical_design() -> None:
    t = load_track("technical")
    assert 70.0 <= t.length <= 100.0
    total = t.w_left + t.w_right
    assert 1.6 <= total.min() and total.max() <= 2.0
    peaks = _peaks(t, 0.1)
    turns = [turn for _, turn in peaks]
    assert any(abs(turn) >= math.radians(175) and 1.0 / p < 2.0 for p, turn in peaks)  # hairpin
    # Chicane: a right turn immediately followed by a left turn of the same size.
    assert any(
        a < -0.5 and b > 0.5 and abs(a + b) < 0.05
        for a, b in zip(turns[:-1], turns[1:], strict=True)
    )


# ---------------------------------------------------------- bad input files
def _raises(path: Path, phrase: str) -> str:
    with pytest.raises(TrackError) as info:
        load_track(path)
    msg = str(info.value)
    assert path.name in msg
    assert phrase in msg
    return msg


def test_bad_missing_file(tmp_path: Path) -> None:
    with pytest.raises(TrackError, match="missing.yaml"):
        Track.from_yaml(tmp_path / "missing.yaml")
    with pytest.raises(TrackError, match="no such track file"):
        load_track(tmp_path / "missing.yaml")


def test_bad_unreadable_bytes(tmp_path: Path) -> None:
    p = tmp_path / "bytes.yaml"
    p.write_bytes(b"name: \xff\xfe\x00bad\n")
    _raises(p, "cannot read")
    q = tmp_path / "bytes.csv"
    q.write_bytes(b"\xff\xfe1,2,3,4\n")
    _raises(q, "cannot read")


def test_bad_yaml_syntax(tmp_path: Path) -> None:
    p = tmp_path / "syntax.yaml"
    p.write_text("name: [unclosed\ncenterline: 3\n")
    _raises(p, "not valid YAML")


def test_bad_not_a_mapping(tmp_path: Path) -> None:
    p = tmp_path / "list.yaml"
    p.write_text("- 1\n- 2\n")
    _raises(p, "expected a mapping")


def test_bad_unknown_key(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "unknown.yaml", circle_points(5, 16), extra="widht: 3\n")
    _raises(p, "unknown key 'widht'")


def test_bad_missing_field(tmp_path: Path) -> None:
    p = tmp_path / "nowidth.yaml"
    p.write_text("name: x\nwidth_left: 1\ncenterline: [[0, 0], [1, 0], [1, 1], [0, 1]]\n")
    _raises(p, "missing required field 'width_right'")


def test_bad_too_few_points(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "few.yaml", [[0, 0], [5, 0], [0, 5], [0, 0]])
    _raises(p, "at least 4 distinct points")


def test_bad_point_shape(tmp_path: Path) -> None:
    p = tmp_path / "shape.yaml"
    p.write_text("width_left: 1\nwidth_right: 1\ncenterline: [[0, 0], [5, 0, 1], [5, 5], [0, 5]]\n")
    _raises(p, "point 1 must be [x, y]")


def test_bad_non_finite(tmp_path: Path) -> None:
    pts = circle_points(5, 16).tolist()
    p = yaml_track(tmp_path / "nan.yaml", pts)
    text = p.read_text().replace(repr(float(pts[3][0])), ".nan", 1)
    p.write_text(text)
    _raises(p, "non-finite")
    q = yaml_track(tmp_path / "infw.yaml", pts, wl=".inf")
    _raises(q, "non-finite")


def test_bad_width_not_positive(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "zero.yaml", circle_points(5, 16), wr=0)
    _raises(p, "width_right must be > 0")
    q = tmp_path / "neg.csv"
    q.write_text("".join(f"{x},{y},1.0,-0.5\n" for x, y in circle_points(5, 16)))
    _raises(q, "width_left must be > 0")


def test_bad_width_list_length(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "wlen.yaml", circle_points(5, 16), wl=[1.0] * 15)
    _raises(p, "width_left has 15 values but the centerline has 16 points")


def test_bad_open_centerline(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "open.yaml", circle_points(5, 16), extra="closed: false\n")
    _raises(p, "open centerline")


def test_bad_self_intersecting_centerline(tmp_path: Path) -> None:
    th = np.linspace(0.0, 2.0 * math.pi, 101, endpoint=False) + 0.01
    eight = np.column_stack([10.0 * np.sin(th), 5.0 * np.sin(2.0 * th)])
    p = yaml_track(tmp_path / "eight.yaml", eight, wl=0.5, wr=0.5)
    _raises(p, "centerline is self-intersecting")


def test_bad_self_intersecting_boundary(tmp_path: Path) -> None:
    # A dog-bone: two loops joined by a waist whose straights are 1.0 m apart,
    # so with 0.9 m to the left of each they overlap; no corner is too tight.
    a = math.radians(60.0)
    segs = [Straight(4.0), Turn(-a, 2.0, 0.0), Turn(math.pi + 2 * a, 3.0, 0.0), Turn(-a, 2.0, 0.0)]
    pts = centerline_from_segments(segs * 2, spacing=0.5)
    p = yaml_track(tmp_path / "dogbone.yaml", pts, wl=0.9, wr=0.9)
    _raises(p, "left boundary is self-intersecting")


def test_bad_boundary_folds_over(tmp_path: Path) -> None:
    # CCW circle of radius 2 m: the left side is inside; 2.2 m does not fit.
    p = yaml_track(tmp_path / "fold.yaml", circle_points(2.0, 40), wl=2.2, wr=0.5)
    msg = _raises(p, "left boundary folds over")
    assert "width 2.200 m >= corner radius 1.99" in msg


def test_bad_csv_columns(tmp_path: Path) -> None:
    p = tmp_path / "cols.csv"
    p.write_text("x,y,w_right,w_left\n0,0,1,1\n1,0,1\n")
    _raises(p, "line 3: expected 4 comma-separated values")


def test_bad_suffix(tmp_path: Path) -> None:
    p = tmp_path / "track.txt"
    p.write_text("0,0,1,1\n")
    _raises(p, "unknown track file type")


def test_cli_bad_track_one_line_exit_2(tmp_path: Path) -> None:
    _register()
    p = yaml_track(tmp_path / "cli_bad.yaml", circle_points(5, 16), extra="bogus: 1\n")
    result = CliRunner().invoke(cli, ["tracks", "info", str(p)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert (
        lines[0].startswith("vpbo: error: ") and "cli_bad.yaml" in lines[0] and "bogus" in lines[0]
    )


def test_cli_lists_builtins() -> None:
    _register()
    for args in (["tracks"], ["tracks", "list"]):
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 0, result.output
        for name in ("four_corners", "oval", "technical"):
            assert name in result.stdout
        assert f"{load_track('four_corners').length:.2f}" in result.stdout
