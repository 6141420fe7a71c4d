"""Periodic smoothing splines through noisy loop points, and the bowing test of interpolating splines.

Surveyed or mapped centerlines come as points with noise of a few
centimetres. A spline *through* such points turns that noise into curvature
spikes that the real track does not have (a boundary then seems to fold over
in a corner). :func:`smooth_loop` fits a periodic cubic smoothing spline
instead, which stays within a stated tolerance of the points:

the discrete periodic cubic smoothing spline (a penalty on the second
derivative of the loop, traded against the distance of the points from it),
as smooth as it can be while the root-mean-square distance of the points from
the smoothed loop is at most ``tol``. One smoothing weight holds for the
whole loop, so no stretch can follow the noise to meet the tolerance.

:func:`spline_bowing` finds where an interpolating spline departs from the
straight line between two sparse points: a long gap between points that are
otherwise denser (the straight of a hand-made track given by its two ends),
which the spline bends to carry the curvature of the corners on either side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike
from scipy import sparse
from scipy.sparse.linalg import splu
from scipy.spatial import cKDTree

from vpbo._config import Range, check_value
from vpbo.geometry.curve import ClosedCurve

__all__ = ["BOW_TOLERANCE", "Bowing", "SmoothFit", "smooth_loop", "smooth_loop_wavelength", "spline_bowing"]

BOW_TOLERANCE = 0.05
"""Largest distance [m] an interpolating spline may depart from the straight line between two sparse points
before :func:`spline_bowing` reports it."""

_SPARSE_RATIO = 2.0
"""A gap between points is sparse when it is at least this many times longer than both neighbouring gaps [-]."""

_POSITIVE = Range(0.0, closed="neither")


@dataclass(frozen=True)
class SmoothFit:
    """A periodic smoothing spline through the points of a loop.

    Attributes
    ----------
    xy
        (K, 2) smoothed points of the loop [m], one per input point.
    tolerance
        The root-mean-square distance asked for [m].
    rms
        Root-mean-square distance of the input points from the polygon through ``xy`` [m],
        <= ``tolerance``.
    max_distance
        Largest distance of an input point from that polygon [m].
    """

    xy: np.ndarray
    tolerance: float
    rms: float
    max_distance: float


def _second_difference(h: np.ndarray) -> sparse.csr_matrix:
    """(K, K) periodic second divided differences of values at points with gaps ``h`` (K,) [m]:
    row i approximates the second derivative at point i from points i-1, i, i+1 [1/m^2]."""
    k = len(h)
    h_prev, h_next = np.roll(h, 1), h
    rows = np.repeat(np.arange(k), 3)
    cols = np.column_stack([(np.arange(k) - 1) % k, np.arange(k), (np.arange(k) + 1) % k]).ravel()
    scale = 2.0 / (h_prev + h_next)
    vals = np.column_stack([scale / h_prev, -scale * (1.0 / h_prev + 1.0 / h_next), scale / h_next]).ravel()
    return sparse.csr_matrix((vals, (rows, cols)), shape=(k, k))


def _distances(pts: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance [m] of each point from the closed polygon through ``c``, over the two edges at its node."""
    out = np.full(len(pts), np.inf)
    for a, b in ((np.roll(c, 1, axis=0), c), (c, np.roll(c, -1, axis=0))):
        d = b - a
        t = np.clip(np.sum((pts - a) * d, axis=1) / np.maximum(np.sum(d * d, axis=1), 1e-300), 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(a + t[:, None] * d - pts, axis=1))
    return out


def _check_points(xy: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 4:
        raise ValueError(f"need (K, 2) points with K >= 4, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite")
    h = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
    if np.any(h <= 0):
        raise ValueError("consecutive points must differ")
    return pts, h


def _penalty(h: np.ndarray) -> sparse.csc_matrix:
    d2 = _second_difference(h)
    weight = sparse.diags(0.5 * (h + np.roll(h, 1)))
    return (d2.T @ weight @ d2).tocsc()


def smooth_loop_wavelength(xy: ArrayLike, wavelength: float) -> SmoothFit:
    """Smooth the points of a closed loop with a fixed cut-off wavelength.

    Parameters
    ----------
    xy
        (K, 2) points of the loop [m] in order, evenly spaced, K >= 4.
    wavelength
        Wavelength [m], > 0, along the loop at which a wiggle keeps half its amplitude; a wiggle of
        half that wavelength keeps 1/17 of it, one of twice that wavelength 94 %.

    Returns
    -------
    SmoothFit
        With ``tolerance`` the RMS distance reached.

    Notes
    -----
    The smoother of :func:`smooth_loop` with the weight ``lam = (wavelength / 2 pi)^4 / h``,
    ``h`` the mean spacing: for evenly spaced points it passes a wiggle of angular
    wavenumber ``w`` [1/m] with the factor ``1 / (1 + lam h w^4)``. A circle of radius R
    shrinks by about ``lam h / R^3`` (0.3 mm for R = 1.3 m at a 1 m wavelength).
    """
    pts, h = _check_points(xy)
    check_value(wavelength, _POSITIVE, "wavelength [m]", error=ValueError)
    lam = (wavelength / (2.0 * math.pi)) ** 4 / float(np.mean(h))
    c = splu(sparse.identity(len(pts), format="csc") + lam * _penalty(h)).solve(pts)
    dist = _distances(pts, c)
    rms = float(np.sqrt(np.mean(dist**2)))
    return SmoothFit(c, rms, rms, float(dist.max()))


def smooth_loop(xy: ArrayLike, tolerance: float) -> SmoothFit:
    """Smooth the points of a closed loop, keeping them within ``tolerance`` (RMS) of the result.

    Parameters
    ----------
    xy
        (K, 2) points of the loop [m] in order, K >= 4, the last not repeating the first.
    tolerance
        Root-mean-square distance [m], > 0, the points may keep from the smoothed loop.

    Returns
    -------
    SmoothFit
        The K smoothed points and the distances of the input points from the loop through them.

    Raises
    ------
    ValueError
        Fewer than 4 points, non-finite points, or a tolerance that is not positive.

    Notes
    -----
    The smoothed points ``c`` minimise ``sum_i |p_i - c_i|^2 + lam sum_i w_i |c''_i|^2``
    on the closed loop, with ``c''`` the second divided difference over the
    chord lengths ``h`` of the input and ``w_i`` the length each point
    stands for (the discrete periodic cubic smoothing spline). ``lam`` [m^3]
    is the largest for which the RMS distance of the input points from the
    polygon through ``c`` is at most ``tolerance`` (bisection in ``log lam``,
    60 steps); the curve fitted through ``c`` is then an interpolating spline.
    """
    check_value(tolerance, _POSITIVE, "tolerance [m]", error=ValueError)
    tol = float(tolerance)
    pts, h = _check_points(xy)
    penalty = _penalty(h)
    eye = sparse.identity(len(pts), format="csc")

    def solve(log_lam: float) -> tuple[np.ndarray, float]:
        c = splu(eye + math.exp(log_lam) * penalty).solve(pts)
        return c, float(np.sqrt(np.mean(_distances(pts, c) ** 2)))

    scale = float(np.mean(h))
    lo, hi = math.log(1e-9 * scale**3), math.log(1e9 * scale**3)
    best, best_rms = pts.copy(), 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        c, rms = solve(mid)
        if rms <= tol:
            best, best_rms, lo = c, rms, mid
        else:
            hi = mid
    return SmoothFit(best, tol, best_rms, float(_distances(pts, best).max()))


@dataclass(frozen=True)
class Bowing:
    """Where an interpolating spline departs most from the straight line between two sparse points.

    Attributes
    ----------
    index
        The gap runs from input point ``index`` to ``index + 1`` (modulo K) [-].
    deviation
        Largest distance of the spline from that straight line [m].
    where
        (2,) point of the spline farthest from it [m].
    """

    index: int
    deviation: float
    where: np.ndarray


def spline_bowing(
    points: ArrayLike, spline_xy: ArrayLike, tolerance: float = BOW_TOLERANCE
) -> Bowing | None:
    """The worst bow of a curve through the points of a loop over a sparse gap, if beyond ``tolerance``.

    Parameters
    ----------
    points
        (K, 2) input points of the loop [m], in order, the last not repeating the first.
    spline_xy
        (M, 2) dense samples of the curve fitted to them [m], M much larger than K.
    tolerance
        Distance [m] the curve may depart from the straight line over a sparse gap.

    Returns
    -------
    Bowing or None
        ``None`` when no gap is sparse (at least :data:`_SPARSE_RATIO` times longer than both
        neighbouring gaps and than the median gap) or when the curve stays within ``tolerance``
        of every sparse gap's line.
    """
    pts = np.asarray(points, dtype=float)
    curve = np.asarray(spline_xy, dtype=float)
    k = len(pts)
    if k < 4:
        return None
    nxt = np.roll(pts, -1, axis=0)
    gap = np.linalg.norm(nxt - pts, axis=1)
    sparse = ((gap >= _SPARSE_RATIO * np.roll(gap, 1)) & (gap >= _SPARSE_RATIO * np.roll(gap, -1))
              & (gap >= _SPARSE_RATIO * float(np.median(gap))))
    if not np.any(sparse):
        return None
    _, near = cKDTree(curve).query(pts)
    worst: Bowing | None = None
    m = len(curve)
    for i in np.flatnonzero(sparse):
        a, b = int(near[i]), int(near[(i + 1) % k])
        span = (b - a) % m
        if span == 0:
            continue
        seg = curve[(a + np.arange(span + 1)) % m]
        d = nxt[i] - pts[i]
        length = float(np.hypot(*d))
        if length == 0.0:
            continue
        off = np.abs((seg[:, 0] - pts[i, 0]) * d[1] - (seg[:, 1] - pts[i, 1]) * d[0]) / length
        j = int(np.argmax(off))
        if off[j] > tolerance and (worst is None or off[j] > worst.deviation):
            worst = Bowing(int(i), float(off[j]), seg[j].copy())
    return worst


def input_arc_lengths(curve: ClosedCurve, pts: np.ndarray) -> np.ndarray:
    """Arc lengths (K,) [m] of the input points ``pts`` (K, 2) on the curve fitted to them, increasing
    from 0 (the chord-length guess when the projection does not keep their order)."""
    chord = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
    guess = np.concatenate([[0.0], np.cumsum(chord[:-1])]) * (curve.length / np.sum(chord))
    s, _ = curve.project(pts, s_hint=guess, window=max(1.0, 2.0 * float(chord.max())))
    s = guess + ((s - guess + 0.5 * curve.length) % curve.length - 0.5 * curve.length)
    s[0] = 0.0
    if np.all(np.diff(s) > 0) and s[-1] < curve.length:
        return cast("np.ndarray", s)
    return cast("np.ndarray", guess)
