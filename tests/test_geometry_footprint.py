"""The footprint's points and the contact test of two footprints, on rectangles worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpbo.geometry.footprint import footprint_corners, footprint_points, footprints_touch
from vpbo.track import load_track


def test_points_of_a_turned_rectangle() -> None:
    """A 2 x 1 rectangle at (1, 2) turned 90°: the front-left corner is at (1 - 0.5, 2 + 1)."""
    pts = footprint_points(1.0, 2.0, math.pi / 2, 2.0, 1.0)
    assert pts.shape == (8, 2)
    expected = [(0.5, 3.0), (1.5, 3.0), (0.5, 1.0), (1.5, 1.0), (1.0, 3.0), (1.0, 1.0), (0.5, 2.0), (1.5, 2.0)]
    np.testing.assert_allclose(pts, expected, atol=1e-12)


@pytest.mark.parametrize(("dx", "touch"), [(0.58, True), (0.58 + 1e-4, False), (0.4, True), (0.0, True),
                                           (-0.58, True), (-0.5801, False)])
def test_two_cars_in_line(dx: float, touch: bool) -> None:
    """Two 0.58 x 0.31 cars on one heading: they touch while their centres are at most 0.58 m apart."""
    a = footprint_corners(0.0, 0.0, 0.0, 0.58, 0.31)
    b = footprint_corners(dx, 0.0, 0.0, 0.58, 0.31)
    assert footprints_touch(a, b) is touch
    assert footprints_touch(b, a) is touch


@pytest.mark.parametrize(("dy", "touch"), [(0.31, True), (0.3101, False), (0.2, True)])
def test_two_cars_side_by_side(dy: float, touch: bool) -> None:
    """Side by side, turned 30° together: they touch while the centres are at most one width (0.31 m) apart
    along the common normal."""
    psi = math.radians(30.0)
    nx, ny = -math.sin(psi), math.cos(psi)
    a = footprint_corners(0.0, 0.0, psi, 0.58, 0.31)
    b = footprint_corners(dy * nx, dy * ny, psi, 0.58, 0.31)
    assert footprints_touch(a, b) is touch


D_TOUCH = (0.2 + 0.2 * math.sqrt(2.0)) / math.sqrt(2.0)
"""Centre offset (d, d) at which a 0.4 m square turned 45° touches the axis-aligned one with a corner-to-corner
diagonal approach: the diagonal axis separates them for d > (0.2 + 0.2 √2) / √2 = 0.3414 m."""


@pytest.mark.parametrize(("d", "touch"), [(0.4, False), (D_TOUCH + 1e-6, False), (D_TOUCH, True), (0.3, True)])
def test_turned_square_only_the_diagonal_axis_separates(d: float, touch: bool) -> None:
    """For 0.3414 < d < 0.4828 their bounding boxes overlap and only the turned square's axis separates them."""
    a = footprint_corners(0.0, 0.0, 0.0, 0.4, 0.4)
    b = footprint_corners(d, d, math.pi / 4, 0.4, 0.4)
    assert footprints_touch(a, b) is touch
    lo_b, hi_a = b[:, 0].min(), a[:, 0].max()
    if d < 0.2 + 0.2 * math.sqrt(2.0):
        assert lo_b < hi_a  # the bounding boxes overlap in x (and likewise in y)


def test_corner_on_an_edge() -> None:
    """A 0.5 m square turned 45° whose corner (0.25 √2 from its centre) rests on the other's front edge x = 0.25."""
    a = footprint_corners(0.0, 0.0, 0.0, 0.5, 0.3)
    reach = 0.25 * math.sqrt(2.0)
    assert footprints_touch(a, footprint_corners(0.25 + reach, 0.0, math.pi / 4, 0.5, 0.5))
    assert not footprints_touch(a, footprint_corners(0.25 + reach + 1e-6, 0.0, math.pi / 4, 0.5, 0.5))
    assert footprints_touch(a, footprint_corners(0.25 + reach - 0.01, 0.0, math.pi / 4, 0.5, 0.5))


@pytest.mark.parametrize(("width", "inside"), [(1.99, True), (2.01, False)])
def test_track_test_on_the_straight(width: float, inside: bool) -> None:
    """On the oval's first straight (2 m wide, along +x from the origin) a footprint centred on the centerline is
    inside while its edge midpoints are: width below 2 m."""
    track = load_track("oval")
    assert track.footprint_inside(3.0, 0.0, 0.0, 0.2, width) is inside
    pts = footprint_points(3.0, 0.0, 0.0, 0.2, width)
    np.testing.assert_allclose(pts[6:], [(3.0, width / 2), (3.0, -width / 2)], atol=1e-12)
