"""A car's rectangular footprint: its sample points and the contact test of two footprints.

The footprint is the rectangle of a car's length and width centred on its
centre of gravity and turned by its heading. :func:`footprint_points` gives
the four corners and the four edge midpoints, the points the track-limit
test (:meth:`vpbo.track.Track.footprint_inside`) checks against the
boundaries; :func:`footprints_touch` is the contact test of two cars, by the
separating-axis theorem on their corners.

Notes
-----
Two convex polygons are apart exactly when the projections of their
corners onto the normal of one of their edges do not overlap. For two
rectangles these normals are the two axes of each, four axes in all. The
rectangles are closed sets: footprints that only touch (a shared edge or
corner, projections that meet in a point) are in contact.
"""

from __future__ import annotations

import math

import numpy as np

_POINTS = (
    (1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0),
    (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0),
)
"""The sample points in units of the half length and half width: corners first, then edge midpoints."""


def footprint_points(x: float, y: float, psi: float, length: float, width: float) -> np.ndarray:
    """The corners and edge midpoints of a rectangular footprint.

    Parameters
    ----------
    x, y
        Centre of the rectangle [m].
    psi
        Heading of its long axis [rad].
    length, width
        Size of the rectangle [m].

    Returns
    -------
    numpy.ndarray
        Shape (8, 2) [m]: the four corners (front left, front right, rear
        left, rear right), then the midpoints of the front, rear, left and
        right edges.
    """
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl * a, hw * b] for a, b in _POINTS])
    c, sn = math.cos(psi), math.sin(psi)
    return np.column_stack(
        [x + c * local[:, 0] - sn * local[:, 1], y + sn * local[:, 0] + c * local[:, 1]]
    )


def footprint_corners(x: float, y: float, psi: float, length: float, width: float) -> np.ndarray:
    """The four corners of a rectangular footprint, shape (4, 2) [m] (see :func:`footprint_points`)."""
    return footprint_points(x, y, psi, length, width)[:4]


def footprints_touch(a: np.ndarray, b: np.ndarray, tolerance: float = 1e-9) -> bool:
    """Whether two rectangles, given by their corners, overlap or touch.

    Parameters
    ----------
    a, b
        Corners of each rectangle, shape (4, 2) [m], in the order of
        :func:`footprint_corners` (front left, front right, rear left, rear
        right).
    tolerance
        Gap [m] below which projections that do not quite meet still count
        as touching (rounding of the corners).

    Returns
    -------
    bool
        False when one of the four axes of the two rectangles separates
        their projections by more than ``tolerance``, else True.
    """
    for rect in (a, b):
        for edge in (rect[0] - rect[2], rect[0] - rect[1]):  # long axis, then short axis
            norm = math.hypot(float(edge[0]), float(edge[1]))
            if norm == 0.0:
                continue
            axis = edge / norm
            pa, pb = a @ axis, b @ axis
            if float(pa.min()) > float(pb.max()) + tolerance or float(pb.min()) > float(pa.max()) + tolerance:
                return False
    return True
