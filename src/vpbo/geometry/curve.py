"""Closed planar curves parameterised by arc length.

:class:`ClosedCurve` represents a closed loop (a track centerline, a raceline)
as a periodic cubic spline ``(x(s), y(s))`` in arc length ``s``. It offers
vectorised evaluation of position, unit tangent and left normal, heading and
signed curvature at any ``s`` (wrapped modulo the length), the Frenet
projection of points onto the curve (point -> ``(s, d)``) and its inverse.

Conventions: ``s`` in metres along the direction of travel, ``d`` in metres,
positive to the left of the direction of travel; curvature positive when the
curve turns left (counter-clockwise).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)


def _fit_periodic(param: np.ndarray, pts: np.ndarray, period: float) -> CubicSpline:
    """Periodic cubic spline through ``pts`` (K, 2) at parameters ``param`` (K,)."""
    p_ext = np.append(param, period)
    y_ext = np.vstack([pts, pts[:1]])
    return CubicSpline(p_ext, y_ext, bc_type="periodic", axis=0)


def _arc_table(
    spline: CubicSpline, knots: np.ndarray, n_sub: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative arc length of ``spline`` on a fine grid between ``knots``.

    Returns the grid of parameters (G+1,) and the arc length from ``knots[0]``
    to each grid point (G+1,), by 5-point Gauss-Legendre quadrature per cell.
    """
    sub = np.linspace(0.0, 1.0, n_sub + 1)[:-1]
    grid = (knots[:-1, None] + np.diff(knots)[:, None] * sub[None, :]).ravel()
    grid = np.append(grid, knots[-1])
    a, b = grid[:-1], grid[1:]
    half = 0.5 * (b - a)
    tq = 0.5 * (a + b) + half * _GL_X[:, None]
    speed = np.linalg.norm(spline(tq, 1), axis=-1)
    seg = half * np.sum(_GL_W[:, None] * speed, axis=0)
    return grid, np.concatenate([[0.0], np.cumsum(seg)])


def _invert_arc(
    spline: CubicSpline, grid: np.ndarray, cum: np.ndarray, targets: np.ndarray
) -> np.ndarray:
    """Parameters at which the arc length of ``spline`` equals ``targets``."""
    idx = np.clip(np.searchsorted(cum, targets, side="right") - 1, 0, len(grid) - 2)
    g0, g1 = grid[idx], grid[idx + 1]
    c0, c1 = cum[idx], cum[idx + 1]
    p = g0 + (targets - c0) / np.maximum(c1 - c0, 1e-300) * (g1 - g0)
    for _ in range(3):
        half = 0.5 * (p - g0)
        tq = 0.5 * (p + g0) + half * _GL_X[:, None]
        arc = c0 + half * np.sum(_GL_W[:, None] * np.linalg.norm(spline(tq, 1), axis=-1), axis=0)
        speed = np.linalg.norm(spline(p, 1), axis=-1)
        p = np.clip(p - (arc - targets) / np.maximum(speed, 1e-12), g0, g1)
    return cast("np.ndarray", p)


@dataclass(frozen=True, eq=False)
class ClosedCurve:
    """Closed planar curve as a periodic cubic spline in arc length.

    Attributes
    ----------
    s
        (M,) node arc lengths [m]; ``s[0] = 0``, evenly spaced by
        ``length / M``, the closing point is not repeated.
    xy
        (M, 2) node positions [m].
    length
        Total length of the closed curve [m].

    Notes
    -----
    Build one with :meth:`from_points`, which resamples arbitrary points of a
    loop to even arc-length spacing. Constructing directly from ``(s, xy,
    length)`` fits the periodic spline through the given nodes as they are.
    All query methods accept ``s`` of any shape and wrap it modulo ``length``.
    """

    s: np.ndarray
    xy: np.ndarray
    length: float
    _spline: Any = field(default=None, repr=False, compare=False)
    _tree: Any = field(default=None, repr=False, compare=False)
    _dense_s: Any = field(default=None, repr=False, compare=False)
    _coef: Any = field(default=None, repr=False, compare=False)
    _knots_list: Any = field(default=None, init=False, repr=False, compare=False)
    _coef_list: Any = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s = np.asarray(self.s, dtype=float)
        xy = np.asarray(self.xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2 or xy.shape[0] < 3:
            raise ValueError(f"xy must have shape (M, 2) with M >= 3, got {xy.shape}")
        if s.shape != (xy.shape[0],):
            raise ValueError(f"s must have shape ({xy.shape[0]},), got {s.shape}")
        length = float(self.length)
        if not (math.isfinite(length) and length > s[-1]):
            raise ValueError("length must be finite and larger than the last node s")
        s.flags.writeable = False
        xy.flags.writeable = False
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "length", length)
        if self._spline is None:
            object.__setattr__(self, "_spline", _fit_periodic(s, xy, length))
        object.__setattr__(
            self, "_coef", np.ascontiguousarray(np.transpose(self._spline.c, (1, 0, 2)))
        )
        object.__setattr__(self, "_knots_list", [float(k) for k in self._spline.x])
        object.__setattr__(self, "_coef_list", [tuple(float(v) for v in c.reshape(-1)) for c in self._coef])
        if self._tree is None:
            n_dense = max(4 * len(s), 64)
            dense_s = np.arange(n_dense) * (length / n_dense)
            object.__setattr__(self, "_dense_s", dense_s)
            object.__setattr__(self, "_tree", cKDTree(self._spline(dense_s)))

    # ------------------------------------------------------------------ build
    @classmethod
    def from_points(cls, xy: ArrayLike, spacing: float | None = 0.1) -> ClosedCurve:
        """Fit a closed curve through the points of a loop.

        Parameters
        ----------
        xy
            (K, 2) points of the closed loop [m], in the direction of travel.
            The last point may or may not repeat the first; consecutive
            duplicates are dropped.
        spacing
            Target node spacing [m]. The number of nodes is
            ``M = max(4, round(length / spacing))`` and the spacing actually
            used is ``length / M``. ``None`` keeps ``K`` nodes.

        Returns
        -------
        ClosedCurve
            Curve whose node ``s`` values are its true arc length: the
            chord-length parameterisation is replaced by the spline's arc
            length and the nodes re-placed three times.
        """
        pts = np.asarray(xy, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points must have shape (K, 2), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite")
        if spacing is not None and not (math.isfinite(spacing) and spacing > 0):
            raise ValueError(f"spacing must be positive, got {spacing}")
        chord = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
        scale = float(np.mean(chord)) if len(chord) else 0.0
        keep = chord > 1e-9 * max(scale, 1e-300)
        pts = pts[keep]
        if len(pts) < 3:
            raise ValueError("a closed curve needs at least 3 distinct points")
        chord = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)
        param = np.concatenate([[0.0], np.cumsum(chord[:-1])])
        period = float(np.sum(chord))
        spline = _fit_periodic(param, pts, period)
        m: int | None = None if spacing is not None else len(pts)
        length = period
        for _ in range(3):
            grid, cum = _arc_table(spline, np.append(param, period))
            length = float(cum[-1])
            if m is None:
                m = max(4, int(round(length / float(spacing))))  # type: ignore[arg-type]
            targets = np.arange(m) * (length / m)
            pts = spline(_invert_arc(spline, grid, cum, targets))
            param, period = targets, length
            spline = _fit_periodic(param, pts, period)
        return cls(s=param, xy=pts, length=length, _spline=spline)

    # ------------------------------------------------------------ evaluation
    def wrap(self, s: ArrayLike) -> np.ndarray:
        """Wrap arc length into ``[0, length)``.

        Parameters
        ----------
        s
            Arc length [m], any shape.

        Returns
        -------
        numpy.ndarray
            ``s mod length`` [m], same shape.
        """
        r = np.mod(np.asarray(s, dtype=float), self.length)
        return cast("np.ndarray", np.where(r >= self.length, r - self.length, r))

    def position(self, s: ArrayLike) -> np.ndarray:
        """Position at arc length ``s``.

        Parameters
        ----------
        s
            Arc length [m], shape (...).

        Returns
        -------
        numpy.ndarray
            (..., 2) position [m].
        """
        return cast("np.ndarray", self._spline(self.wrap(s)))

    def interp(self, values: ArrayLike, s: ArrayLike) -> np.ndarray:
        """Periodic piecewise-linear interpolation of node values.

        Parameters
        ----------
        values
            (M,) values at the nodes :attr:`s`.
        s
            Arc length [m], any shape; wrapped modulo the length.

        Returns
        -------
        numpy.ndarray
            Interpolated values, the shape of ``s``; between the last node
            and ``length`` towards the first node's value.
        """
        v = np.asarray(values, dtype=float)
        return cast("np.ndarray", np.interp(self.wrap(s), np.append(self.s, self.length), np.append(v, v[0])))

    def frame(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Position and unit tangent at ``s`` in one evaluation of the cubic pieces.

        The batched form of :meth:`position` and :meth:`tangent` for a control loop that needs
        both at many arc lengths at once; the polynomials are summed in the order the spline's
        own evaluation sums them, so the results are the same to the last bit.

        Parameters
        ----------
        s
            Arc length [m], shape (...).

        Returns
        -------
        position : numpy.ndarray
            (..., 2) position [m].
        tangent : numpy.ndarray
            (..., 2) unit vector in the direction of travel.
        """
        w = self.wrap(s)
        knots = self._spline.x
        idx = np.clip(np.searchsorted(knots, w, side="right") - 1, 0, len(knots) - 2)
        t = (w - knots[idx])[..., None]
        cc = self._coef[idx]
        c0, c1, c2, c3 = cc[..., 0, :], cc[..., 1, :], cc[..., 2, :], cc[..., 3, :]
        t2 = t * t
        pos = c3 + c2 * t + c1 * t2 + c0 * (t2 * t)
        d1 = c2 + c1 * t * 2.0 + c0 * t2 * 3.0
        return pos, d1 / np.linalg.norm(d1, axis=-1, keepdims=True)

    def _derivs(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        w = self.wrap(s)
        return self._spline(w, 1), self._spline(w, 2)

    def tangent(self, s: ArrayLike) -> np.ndarray:
        """Unit tangent (direction of travel) at ``s``.

        Parameters
        ----------
        s
            Arc length [m], shape (...).

        Returns
        -------
        numpy.ndarray
            (..., 2) unit vector.
        """
        d1 = self._spline(self.wrap(s), 1)
        return cast("np.ndarray", d1 / np.linalg.norm(d1, axis=-1, keepdims=True))

    def normal(self, s: ArrayLike) -> np.ndarray:
        """Unit normal to the left of the direction of travel at ``s``.

        Parameters
        ----------
        s
            Arc length [m], shape (...).

        Returns
        -------
        numpy.ndarray
            (..., 2) unit vector, the tangent rotated by +90 degrees.
        """
        t = self.tangent(s)
        return np.stack([-t[..., 1], t[..., 0]], axis=-1)

    def heading(self, s: ArrayLike) -> np.ndarray:
        """Heading of the tangent at ``s``.

        Parameters
        ----------
        s
            Arc length [m], shape (...).

        Returns
        -------
        numpy.ndarray
            (...) angle [rad] in ``(-pi, pi]``, measured from the x axis.
        """
        d1 = self._spline(self.wrap(s), 1)
        return cast("np.ndarray", np.arctan2(d1[..., 1], d1[..., 0]))

    def curvature(self, s: ArrayLike) -> np.ndarray:
        """Signed curvature at ``s``.

        Parameters
        ----------
        s
            Arc length [m], shape (...).

        Returns
        -------
        numpy.ndarray
            (...) curvature [1/m], positive when the curve turns left.
        """
        d1, d2 = self._derivs(s)
        cross = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
        return cast("np.ndarray", cross / np.linalg.norm(d1, axis=-1) ** 3)

    def to_cartesian(self, s: ArrayLike, d: ArrayLike) -> np.ndarray:
        """Frenet coordinates to Cartesian: ``position(s) + d * normal(s)``.

        Parameters
        ----------
        s
            Arc length [m], shape (...).
        d
            Signed lateral offset [m], positive left, broadcastable with ``s``.

        Returns
        -------
        numpy.ndarray
            (..., 2) position [m].
        """
        s_arr, d_arr = np.broadcast_arrays(np.asarray(s, dtype=float), np.asarray(d, dtype=float))
        return cast("np.ndarray", self.position(s_arr) + d_arr[..., None] * self.normal(s_arr))

    def unwrap(self, s_seq: ArrayLike) -> np.ndarray:
        """Turn a wrapped arc-length sequence into continuous progress.

        Parameters
        ----------
        s_seq
            (T,) arc lengths [m] in ``[0, length)``, sampled often enough
            that consecutive values differ by less than ``length / 2``.

        Returns
        -------
        numpy.ndarray
            (T,) progress [m]: starts at ``s_seq[0]``; every jump larger than
            ``length / 2`` is taken as a crossing of the start/finish line.
        """
        seq = np.asarray(s_seq, dtype=float)
        if seq.size == 0:
            return seq.copy()
        step = np.diff(seq)
        step = step - self.length * np.round(step / self.length)
        return np.concatenate([seq[:1], seq[0] + np.cumsum(step)])

    # ------------------------------------------------------------ projection
    def _eval(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, first and second derivative at ``s`` (...), each (..., 2)."""
        w = self.wrap(s)
        knots = self._spline.x
        idx = np.clip(np.searchsorted(knots, w, side="right") - 1, 0, len(knots) - 2)
        t = (w - knots[idx])[..., None]
        cc = self._coef[idx]
        c0, c1, c2, c3 = cc[..., 0, :], cc[..., 1, :], cc[..., 2, :], cc[..., 3, :]
        pos = ((c0 * t + c1) * t + c2) * t + c3
        d1 = (3.0 * c0 * t + 2.0 * c1) * t + c2
        d2 = 6.0 * c0 * t + 2.0 * c1
        return pos, d1, d2

    def _dist2(self, s: np.ndarray, p: np.ndarray) -> np.ndarray:
        diff = self._eval(s)[0] - p
        return cast("np.ndarray", np.einsum("...i,...i->...", diff, diff))

    def _refine(self, p: np.ndarray, cand: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Minimise the distance to ``p`` (N, 1, 2) within ``cand +- h`` (N, k).

        Safeguarded Newton iteration on ``(P(s) - p) . P'(s) = 0``: steps stay
        in the bracket, only steps that reduce the distance are taken, and a
        rejected step is halved next time; where the distance is locally
        concave the step goes downhill to the bracket edge.
        """
        lo, hi = cand - h, cand + h
        s = cand
        pos, d1, d2 = self._eval(s)
        diff = pos - p
        f = np.einsum("...i,...i->...", diff, diff)
        scale = np.ones_like(s)
        for _ in range(8):
            g = np.einsum("...i,...i->...", diff, d1)
            gp = np.einsum("...i,...i->...", d1, d1) + np.einsum("...i,...i->...", diff, d2)
            convex = gp > 1e-12
            step = np.where(convex, -g / np.where(convex, gp, 1.0), -np.sign(g) * 2.0 * h)
            s_new = np.clip(s + scale * step, lo, hi)
            s_prev = s
            pos_n, d1_n, d2_n = self._eval(s_new)
            diff_n = pos_n - p
            f_n = np.einsum("...i,...i->...", diff_n, diff_n)
            better = f_n < f
            s = np.where(better, s_new, s)
            f = np.where(better, f_n, f)
            keep = better[..., None]
            diff = np.where(keep, diff_n, diff)
            d1 = np.where(keep, d1_n, d1)
            d2 = np.where(keep, d2_n, d2)
            scale = np.where(better, 1.0, 0.5 * scale)
            if float(np.max(np.abs(s_new - s_prev))) < 1e-10:
                break
        return s, f

    def project(
        self,
        points: ArrayLike,
        s_hint: ArrayLike | None = None,
        window: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Frenet projection of points onto the curve.

        Parameters
        ----------
        points
            (..., 2) positions [m].
        s_hint
            Optional (...) arc lengths [m] near which to look; when given,
            only the part of the curve within ``s_hint +- window`` is
            searched, which is faster and follows the right branch where the
            curve passes close to itself.
        window
            Half width of the local search [m]; default 3 m (at most half
            the length).

        Returns
        -------
        s : numpy.ndarray
            (...) arc length of the nearest curve point [m], in ``[0, length)``.
        d : numpy.ndarray
            (...) signed distance [m], positive to the left of the curve.

        Notes
        -----
        Without a hint, the 16 nearest of ``4 M`` dense spline samples
        (KD-tree) are candidates; each is refined on the spline by
        safeguarded Newton steps within one sample spacing either side, and
        the candidate at the smallest true distance wins, which keeps the
        answer right at the start/finish seam and where two parts of the
        curve are close. With a hint, the window is sampled every
        ``2 length / (4 M)`` and the nearest sample is refined the same way.
        """
        pts = np.asarray(points, dtype=float)
        if pts.shape[-1:] != (2,):
            raise ValueError(f"points must have shape (..., 2), got {pts.shape}")
        shape = pts.shape[:-1]
        p = pts.reshape(-1, 2)
        n_dense = len(self._dense_s)
        h = self.length / n_dense
        if s_hint is None:
            k = min(16, n_dense)
            _, idx = self._tree.query(p, k=k)
            cand = self._dense_s[np.asarray(idx).reshape(len(p), k)]
        else:
            hint = np.broadcast_to(np.asarray(s_hint, dtype=float), shape).reshape(-1)
            w = 3.0 if window is None else float(window)
            w = min(max(w, h), 0.5 * self.length)
            n = int(math.ceil(w / h)) + 1
            offsets = np.linspace(-w, w, n)
            h = offsets[1] - offsets[0]
            grid = hint[:, None] + offsets[None, :]
            d2 = self._dist2(grid, p[:, None, :])
            j = np.argmin(d2, axis=1)
            cand = grid[np.arange(len(p)), j][:, None]
        s_c, f_c = self._refine(p[:, None, :], cand, h)
        best = np.argmin(f_c, axis=1)
        s = self.wrap(s_c[np.arange(len(p)), best])
        t = self.tangent(s)
        diff = p - self._spline(s)
        d = t[:, 0] * diff[:, 1] - t[:, 1] * diff[:, 0]
        return s.reshape(shape), d.reshape(shape)

    # ------------------------------------------------------ scalar projection
    def _eval_scalar(self, s: float) -> tuple[float, float, float, float, float, float]:
        """Position, first and second derivative at one arc length (plain floats)."""
        w = s % self.length
        knots = self._knots_list
        i = min(max(bisect.bisect_right(knots, w) - 1, 0), len(knots) - 2)
        t = w - knots[i]
        a0, b0, a1, b1, a2, b2, a3, b3 = self._coef_list[i]
        x = ((a0 * t + a1) * t + a2) * t + a3
        y = ((b0 * t + b1) * t + b2) * t + b3
        dx = (3.0 * a0 * t + 2.0 * a1) * t + a2
        dy = (3.0 * b0 * t + 2.0 * b1) * t + b2
        return x, y, dx, dy, 6.0 * a0 * t + 2.0 * a1, 6.0 * b0 * t + 2.0 * b1

    def locate(self, x: float, y: float, s_guess: float, window: float = 1.0) -> tuple[float, float]:
        """Frenet coordinates of one point near a known arc length.

        The fast path of :meth:`project` for one point whose foot point is
        known to lie within ``window`` of ``s_guess``, as in a control loop
        that tracks the car from one tick to the next: plain-float
        arithmetic on the spline's cubic pieces, no arrays.

        Parameters
        ----------
        x, y
            Position [m].
        s_guess
            Arc length near the answer [m]; it may be unwrapped (any lap).
        window
            Half width of the search around ``s_guess`` [m].

        Returns
        -------
        s : float
            Arc length of the nearest curve point within the window [m],
            *unwrapped*: on the same lap as ``s_guess`` (``s - s_guess`` lies
            in ``[-window, window]``); wrap it with :meth:`wrap`.
        d : float
            Signed lateral offset [m], positive to the left of the curve.

        Notes
        -----
        The window is sampled every ``min(0.25 m, window / 4)``; the nearest
        sample is refined by safeguarded Newton steps on
        ``(P(s) - p) . P'(s) = 0`` inside one sample spacing either side,
        which finds the nearest point whenever the curve's radius of
        curvature exceeds the sample spacing.
        """
        w = max(float(window), 1e-6)
        n = max(2, int(math.ceil(w / min(0.25, w / 4.0))))
        h = w / n
        s0 = float(s_guess)
        best_s, best_f = s0, math.inf
        # The samples: _eval_scalar's position, inlined (the same operations, so the same bits).
        length, knots, coefs = self.length, self._knots_list, self._coef_list
        last = len(knots) - 2
        right = bisect.bisect_right
        for k in range(-n, n + 1):
            sk = s0 + k * h
            u = sk % length
            i = right(knots, u) - 1
            i = 0 if i < 0 else (last if i > last else i)
            t = u - knots[i]
            a0, b0, a1, b1, a2, b2, a3, b3 = coefs[i]
            f = ((((a0 * t + a1) * t + a2) * t + a3) - x) ** 2 + ((((b0 * t + b1) * t + b2) * t + b3) - y) ** 2
            if f < best_f:
                best_s, best_f = sk, f
        return self._refine_foot(x, y, s0, w, h, best_s, best_f)

    def _refine_foot(self, x: float, y: float, s0: float, w: float, h: float, best_s: float,
                     best_f: float) -> tuple[float, float]:
        """:meth:`locate`'s safeguarded Newton steps from its nearest sample ``best_s`` [m] (squared distance
        ``best_f`` [m^2]), within one spacing ``h`` of it and the window ``s0 ± w`` [m]; returns ``(s, d)``."""
        ev = self._eval_scalar
        lo, hi = max(best_s - h, s0 - w), min(best_s + h, s0 + w)
        s, scale = best_s, 1.0
        px, py, dx, dy, ddx, ddy = ev(s)
        for _ in range(10):
            ex, ey = px - x, py - y
            g = ex * dx + ey * dy
            gp = dx * dx + dy * dy + ex * ddx + ey * ddy
            step = -g / gp if gp > 1e-12 else (lo - s if g > 0 else hi - s)
            s_new = min(max(s + scale * step, lo), hi)
            if abs(s_new - s) < 1e-10:
                break
            qx, qy, qdx, qdy, qddx, qddy = ev(s_new)
            f_new = (qx - x) ** 2 + (qy - y) ** 2
            if f_new < best_f:
                s, best_f, scale = s_new, f_new, 1.0
                px, py, dx, dy, ddx, ddy = qx, qy, qdx, qdy, qddx, qddy
            else:
                scale *= 0.5
        d = (dx * (y - py) - dy * (x - px)) / math.hypot(dx, dy)
        return s, d
