"""Track (vpbo.track.model): widths, track-limit tests, built-in track designs, geometry validation."""


from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from helpers_track import circle_points, load_error, yaml_track
from vpbo.errors import TrackError, TrackWarning
from vpbo.track import Straight, Track, Turn, centerline_from_segments, load_track
from vpbo.track.widths import check_boundaries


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


def test_bad_too_few_points(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "few.yaml", [[0, 0], [5, 0], [0, 5], [0, 0]])
    load_error(p, "at least 4 distinct points")


def test_bad_width_not_positive(tmp_path: Path) -> None:
    p = yaml_track(tmp_path / "zero.yaml", circle_points(5, 16), wr=0)
    load_error(p, "width_right must be in (0, 1e+07] m, got 0.0 at point 0")
    q = tmp_path / "neg.csv"
    q.write_text("".join(f"{x},{y},1.0,-0.5\n" for x, y in circle_points(5, 16)))
    load_error(q, "width_left must be in (0, 1e+07] m, got -0.5 at point 0")


def test_bad_self_intersecting_centerline(tmp_path: Path) -> None:
    th = np.linspace(0.0, 2.0 * math.pi, 101, endpoint=False) + 0.01
    eight = np.column_stack([10.0 * np.sin(th), 5.0 * np.sin(2.0 * th)])
    p = yaml_track(tmp_path / "eight.yaml", eight, wl=0.5, wr=0.5)
    load_error(p, "centerline is self-intersecting")


def test_legs_closer_than_their_widths_meet_in_the_middle(tmp_path: Path) -> None:
    # A dog-bone: two loops joined by a waist whose straights are 1.0 m apart, so with 0.9 m to the left
    # of each they would overlap; no corner is too tight. The walls meet between them: each left width
    # becomes 0.9 x half the distance across, 0.45 m (a boundary that crossed itself is refused, below).
    a = math.radians(60.0)
    segs = [Straight(4.0), Turn(-a, 2.0, 0.0), Turn(math.pi + 2 * a, 3.0, 0.0), Turn(-a, 2.0, 0.0)]
    pts = centerline_from_segments(segs * 2, spacing=0.5)
    p = yaml_track(tmp_path / "dogbone.yaml", pts, wl=0.9, wr=0.9)
    with pytest.warns(TrackWarning, match="left boundary would fold over") as record:
        t = load_track(p)
    assert len(record) == 1
    x, y = t.centerline.xy.T
    waist = (x > 0.5) & (x < 3.5) & (np.abs(y - 0.5) < 0.6)  # the straights along y = 0 and y = 1
    np.testing.assert_allclose(t.w_left[waist], 0.45, atol=0.01)
    np.testing.assert_allclose(t.w_right, 0.9)
    with pytest.raises(TrackError, match="left boundary is self-intersecting"):
        check_boundaries(t.centerline, np.full(len(t.w_left), 0.9), t.w_right, "dogbone")


def test_a_boundary_that_folds_over_is_clipped_or_refused(tmp_path: Path) -> None:
    # CCW circle of radius 2 m: the left side is inside; 2.2 m does not fit: clipped to 0.9 x 2 m.
    p = yaml_track(tmp_path / "fold.yaml", circle_points(2.0, 40), wl=2.2, wr=0.5)
    with pytest.warns(TrackWarning, match=r"width clipped from 2\.200 m to 1\.79"):
        t = load_track(p)
    np.testing.assert_allclose(t.w_left, 1.8, atol=0.01)
    with pytest.raises(TrackError, match=r"left boundary folds over .* width 2\.200 m >= corner radius 1\.99"):
        check_boundaries(t.centerline, np.full(len(t.w_left), 2.2), t.w_right, "fold")
