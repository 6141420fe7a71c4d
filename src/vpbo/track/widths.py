"""A track's widths against its corners: clipping where a boundary would fold over, and the checks.

A boundary at distance ``w`` from the centerline on the inside of a corner of
radius ``R`` folds over (turns back on itself) when ``w >= R``: the offset
curve's radius ``R - w`` goes through zero. Real walls do not fold: on the
inside of a corner tighter than the track's half-width the wall forms an apex
nearer to the centerline than the width elsewhere. :func:`clip_widths` gives a
track the same shape: a width that would fold over becomes
:data:`CORNER_FRACTION` of what its corner allows, and the one
warning line of :func:`clip_message` says where and by how much.
:func:`check_boundaries` is the validation of a track's boundaries (no fold,
no self-intersection) that :class:`~vpbo.track.model.Track` runs on loading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vpbo.errors import TrackError
from vpbo.geometry.curve import ClosedCurve
from vpbo.geometry.polyline import first_self_intersection

__all__ = ["CORNER_FRACTION", "WidthClip", "check_boundaries", "check_width_scale", "clip_message", "clip_widths"]

CORNER_FRACTION = 0.9
"""A clipped width as a fraction of what its corner allows [-]: the clipped boundary keeps a tenth of
the corner's radius as its own radius at the apex."""

_DENSE = 4
"""Curvature samples per node interval [-] (the validation's grid)."""


@dataclass(frozen=True)
class WidthClip:
    """Where :func:`clip_widths` narrowed a track.

    Attributes
    ----------
    side
        ``"left"`` or ``"right"``: the side of the largest cut.
    s, x, y
        Arc length [m] and position [m] of the node with the largest cut.
    width, clipped
        Its width before and after [m].
    allowed
        What the corner allows there [m]: its radius, or half the distance across to another leg of
        the track.
    corners
        Number of separate stretches clipped, both sides [-].
    length
        Length of centerline along which a width was clipped [m].
    """

    side: str
    s: float
    x: float
    y: float
    width: float
    clipped: float
    allowed: float
    corners: int
    length: float


def _inside_radius(curve: ClosedCurve, sign: float) -> np.ndarray:
    """(M,) the smallest radius of the corners turning towards side ``sign`` over each node's two intervals
    [m] (``inf`` where the centerline turns the other way or runs straight)."""
    m = len(curve.s)
    n = _DENSE * m
    kappa = sign * curve.curvature(np.arange(n) * (curve.length / n))
    k = np.maximum(kappa, 0.0).reshape(m, _DENSE)
    per_interval = k.max(axis=1)  # interval i: nodes i .. i+1
    # node i touches intervals i-1 and i; the next node's first sample closes interval i
    nearest = np.maximum.reduce([per_interval, np.roll(per_interval, 1), np.roll(k[:, 0], -1)])
    with np.errstate(divide="ignore"):
        return np.where(nearest > 0, 1.0 / nearest, np.inf)


def _ball_radius(curve: ClosedCurve, w: np.ndarray, sign: float) -> np.ndarray:
    """(M,) for each node the radius of the largest disc touching the centerline there from side
    ``sign`` that holds no other node [m] (``inf`` past ``max(w)``): past it, the points along the
    node's normal are nearer to another part of the centerline than to the node.

    A node ``j`` at ``D = c_j - c_i`` is inside the disc of radius ``t`` centred at ``c_i + t n_i`` when
    ``|D|^2 < 2 t n_i.D``: the radius is ``min |D|^2 / (2 n_i.D)`` over the nodes with ``n_i.D > 0``. Its
    limit over neighbouring nodes is the corner radius; a node of another leg of a hairpin at distance
    ``D`` across gives ``D / 2``, where the walls of the two legs meet.
    """
    from scipy.spatial import cKDTree

    xy = np.asarray(curve.xy, dtype=float)
    n = sign * curve.normal(curve.s)
    reach = 2.0 * float(np.max(w))
    pairs = cKDTree(xy).query_pairs(reach, output_type="ndarray")
    radius = np.full(len(xy), np.inf)
    if len(pairs) == 0:
        return radius
    for a, b in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
        d = xy[b] - xy[a]
        nd = np.einsum("ij,ij->i", n[a], d)
        side = nd > 0
        r = np.einsum("ij,ij->i", d, d)[side] / (2.0 * nd[side])
        np.minimum.at(radius, a[side], r)
    return radius


def _folding_corners(w: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """(M,) bool: the runs of nodes (around the loop) with ``w >= CORNER_FRACTION * limit`` that hold a node
    with ``w >= limit``: a whole corner is clipped, so the clipped widths keep their margin when the
    track is fitted again (a file written from it loads without a new clip)."""
    from scipy import ndimage

    near = w >= CORNER_FRACTION * limit
    if np.all(near):
        return np.asarray(np.any(w >= limit) & near)
    shift = int(np.argmin(near))  # start the labelling at a node that is not near, so no run wraps
    runs, n = ndimage.label(np.roll(near, -shift))
    folds = np.unique(runs[np.roll(w >= limit, -shift)])
    return np.roll(np.isin(runs, folds[folds > 0]), shift)


def clip_widths(curve: ClosedCurve, w_left: np.ndarray, w_right: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, WidthClip | None]:
    """Widths at the nodes clipped where a boundary would fold over in a corner.

    A width that reaches the smallest corner radius on its side over the node's two intervals, or the
    radius of the largest disc that touches the centerline at the
    node from that side and holds no other part of it: beyond that the cross-section (the normal from
    the centerline to the boundary) would reach points nearer to another part of the track, in a
    corner tighter than the width (the disc's radius is then the corner's) or between the two legs of
    a hairpin closer than their widths (half the distance across). In each corner where a width reaches
    its limit, every width above :data:`CORNER_FRACTION` of the limit becomes that fraction of it; the
    other corners stay as they are.

    Parameters
    ----------
    curve
        The centerline.
    w_left, w_right
        (M,) widths at the nodes ``curve.s`` [m].

    Returns
    -------
    w_left, w_right : numpy.ndarray
        (M,) the widths, unchanged where no boundary folds over. A width linearly interpolated between
        clipped nodes stays below the radius at every point of the validation's grid.
    clip : WidthClip or None
        Where and by how much, ``None`` when nothing was clipped.
    """
    out = []
    cut_any = np.zeros(len(curve.s), dtype=bool)
    best: tuple[float, str, int, float, float, float] | None = None
    for side, w, sign in (("left", w_left, 1.0), ("right", w_right, -1.0)):
        radius = _inside_radius(curve, sign)
        limit = np.minimum(radius, _ball_radius(curve, w, sign))
        new = np.where(_folding_corners(w, limit), CORNER_FRACTION * limit, w)
        cut = new < w
        cut_any |= cut
        if np.any(cut):
            i = int(np.argmax(w - new))
            if best is None or w[i] - new[i] > best[0]:
                best = (float(w[i] - new[i]), side, i, float(w[i]), float(new[i]), float(limit[i]))
        out.append(new)
    if best is None:
        return np.asarray(w_left), np.asarray(w_right), None
    _, side, i, width, clipped, allowed = best
    corners = int(np.sum(cut_any & ~np.roll(cut_any, 1))) or 1
    x, y = (float(v) for v in np.asarray(curve.xy)[i])
    clip = WidthClip(side=side, s=float(curve.s[i]), x=x, y=y, width=width, clipped=clipped, allowed=allowed,
                     corners=corners, length=float(np.sum(cut_any)) * curve.length / len(curve.s))
    return out[0], out[1], clip


def clip_message(source: str, clip: WidthClip) -> str:
    """The one warning line of a clip: where, by how much, and how many corners."""
    more = "" if clip.corners == 1 else f" (and {clip.corners - 1} more corners, {clip.length:.1f} m in all)"
    return (f"{source}: the {clip.side} boundary would fold over in a corner at s = {clip.s:.2f} m "
            f"({clip.x:.2f}, {clip.y:.2f}): width clipped from {clip.width:.3f} m to {clip.clipped:.3f} m "
            f"(the corner allows {clip.allowed:.3f} m){more}; if the centerline points are "
            "noisy (surveyed or mapped), load it smoothed (--smooth 0.05)")


def check_width_scale(curve: ClosedCurve, w_left: np.ndarray, w_right: np.ndarray, source: str) -> None:
    """Refuse a width larger than the whole layout: a wrong file, not a tight corner to clip.

    A boundary farther from the centerline than the diagonal of the centerline's bounding box
    would enclose the whole layout on that side; clipping it in the corners (:func:`clip_widths`)
    would hide a wrong number (a width in centimetres, a swapped column).

    Parameters
    ----------
    curve
        The centerline.
    w_left, w_right
        (M,) widths at the nodes [m].
    source
        The track's source, for the message.

    Raises
    ------
    TrackError
        A width larger than the diagonal of the centerline's bounding box.
    """
    xy = np.asarray(curve.xy)
    extent = float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0))))
    for side, w in (("left", w_left), ("right", w_right)):
        widest = float(np.max(w))
        if widest > extent:
            raise TrackError(
                f"{source}: {side} width {widest:.3f} m is larger than the whole layout "
                f"({extent:.3f} m across): the boundary folds over; the widths are too large for the layout"
            )


def check_boundaries(curve: ClosedCurve, w_left: np.ndarray, w_right: np.ndarray, source: str) -> None:
    """Refuse a boundary that folds over in a corner or crosses itself.

    Parameters
    ----------
    curve
        The centerline.
    w_left, w_right
        (M,) widths at the nodes [m].
    source
        The track's source, for the message.

    Raises
    ------
    TrackError
        The width on the inside of a corner at least its radius, or a self-intersecting boundary.
    """
    n_dense = _DENSE * len(curve.s)
    s = np.arange(n_dense) * (curve.length / n_dense)
    kappa = curve.curvature(s)
    for side, w, sign in (("left", curve.interp(w_left, s), 1.0), ("right", curve.interp(w_right, s), -1.0)):
        fold = sign * kappa * w >= 1.0
        if np.any(fold):
            i = int(np.argmax(sign * kappa * w))
            raise TrackError(
                f"{source}: {side} boundary folds over in a corner at s = {s[i]:.2f} m: "
                f"width {w[i]:.3f} m >= corner radius {1.0 / abs(kappa[i]):.3f} m; if the centerline "
                "points are noisy (surveyed or mapped), load it smoothed: 'smooth: 0.05' in the track "
                "file or --smooth 0.05 (the RMS distance [m] the points may keep from the centerline)"
            )
    normal = curve.normal(curve.s)
    for side, b in (("left", curve.xy + w_left[:, None] * normal), ("right", curve.xy - w_right[:, None] * normal)):
        where = first_self_intersection(np.vstack([b, b[:1]]))
        if where is not None:
            raise TrackError(
                f"{source}: {side} boundary is self-intersecting near "
                f"({where[0]:.2f}, {where[1]:.2f}); the widths are too large for the layout"
            )
