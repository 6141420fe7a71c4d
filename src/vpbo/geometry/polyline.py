"""Closed polylines: the self-intersection test of track outlines."""

from __future__ import annotations

from typing import cast

import numpy as np
from scipy.spatial import cKDTree


def first_self_intersection(poly: np.ndarray) -> np.ndarray | None:
    """First crossing between non-adjacent edges of a closed polyline.

    Parameters
    ----------
    poly
        (N+1, 2) vertices with ``poly[-1] == poly[0]``.

    Returns
    -------
    numpy.ndarray or None
        (2,) a point near the crossing [m], or None when the polygon is simple.

    Notes
    -----
    Two edges can only cross when their midpoints are within the longest edge
    length of each other, so a KD-tree over edge midpoints yields the
    candidate pairs; those are tested exactly, all at once.
    """
    a, b = poly[:-1], poly[1:]
    n = len(a)
    if n < 4:
        return None
    seg_len = np.linalg.norm(b - a, axis=1)
    mid = 0.5 * (a + b)
    pairs = cKDTree(mid).query_pairs(float(seg_len.max()) * (1.0 + 1e-9), output_type="ndarray")
    if len(pairs) == 0:
        return None
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.abs(i - j)
    ok = (gap > 1) & (gap < n - 1)
    i, j = i[ok], j[ok]
    if len(i) == 0:
        return None
    tol = 1e-9 * max(1.0, float(np.abs(poly).max()))

    def side(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        pq = q - p
        pr = r - p
        out: np.ndarray = (pq[:, 0] * pr[:, 1] - pq[:, 1] * pr[:, 0]) / np.maximum(
            np.linalg.norm(pq, axis=1), 1e-300
        )
        return out

    o1, o2 = side(a[i], b[i], a[j]), side(a[i], b[i], b[j])
    o3, o4 = side(a[j], b[j], a[i]), side(a[j], b[j], b[i])
    proper = (((o1 > tol) & (o2 < -tol)) | ((o1 < -tol) & (o2 > tol))) & (
        ((o3 > tol) & (o4 < -tol)) | ((o3 < -tol) & (o4 > tol))
    )

    def on_segment(o: np.ndarray, p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        pq = q - p
        t = np.einsum("ij,ij->i", r - p, pq) / np.maximum(np.einsum("ij,ij->i", pq, pq), 1e-300)
        return cast("np.ndarray", (np.abs(o) <= tol) & (t >= -1e-9) & (t <= 1.0 + 1e-9))

    touch = (
        on_segment(o1, a[i], b[i], a[j])
        | on_segment(o2, a[i], b[i], b[j])
        | on_segment(o3, a[j], b[j], a[i])
        | on_segment(o4, a[j], b[j], b[i])
    )
    cross = proper | touch
    if not np.any(cross):
        return None
    k = int(np.argmax(cross))
    return cast("np.ndarray", 0.5 * (mid[i[k]] + mid[j[k]]))
