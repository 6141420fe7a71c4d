"""A fast local nearest-point index of a track's centerline, for the simulator's track test."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from vpbo.track.model import Track


class TrackIndex:
    """Dense polyline of a track's centerline for a cheap local track test.

    :meth:`surely_inside` answers True only when a conservative bound proves
    the footprint inside; every other case goes to the track's exact
    :meth:`~vpbo.track.Track.footprint_inside`. The bound treats the
    footprint in the tangent frame at the CG's projection and allows for the
    centerline's curvature (``R^2 / 2 * kappa / (1 - kappa w)`` with ``R``
    the footprint's half diagonal, ``kappa`` and ``w`` the largest curvature
    and width within the reach ``4 R + 0.2`` m), for width changes within
    that reach and for the polyline's chords. Where ``kappa w`` is so large
    that the footprint's projection could leave the reach, ``R / (1 -
    kappa w) > 4 R + 0.2``, there is no shortcut.

    Parameters
    ----------
    track
        The track.
    length, width
        Size of the car's rectangular footprint [m].
    spacing
        Largest node spacing of the polyline [m].
    """

    def __init__(self, track: Track, length: float, width: float, spacing: float = 0.05) -> None:
        c = track.centerline
        n = max(16, math.ceil(track.length / spacing))
        ds = track.length / n
        s = np.arange(n) * ds
        xy = np.asarray(c.position(s), dtype=float)
        seg = np.roll(xy, -1, axis=0) - xy
        seg_len = np.linalg.norm(seg, axis=1)
        tan = seg / seg_len[:, None]
        kappa = np.abs(np.asarray(c.curvature(s), dtype=float))
        wl = np.asarray(track.width_left(s), dtype=float)
        wr = np.asarray(track.width_right(s), dtype=float)
        self.half_l = 0.5 * length
        self.half_w = 0.5 * width
        radius = math.hypot(self.half_l, self.half_w)
        reach_m = 4.0 * radius + 0.2
        reach = math.ceil(reach_m / ds) + 1
        kw_max = 1.0 - radius / reach_m
        wl_min, wr_min, w_max, k_max = wl.copy(), wr.copy(), np.maximum(wl, wr), kappa.copy()
        for j in range(1, reach + 1):
            for shift in (j, -j):
                wl_min = np.minimum(wl_min, np.roll(wl, shift))
                wr_min = np.minimum(wr_min, np.roll(wr, shift))
                w_max = np.maximum(w_max, np.roll(np.maximum(wl, wr), shift))
                k_max = np.maximum(k_max, np.roll(kappa, shift))
        kw = k_max * w_max
        chord = k_max * ds * ds / 8.0 + 0.005
        with np.errstate(divide="ignore"):
            allow = np.where(kw < kw_max, 0.5 * radius**2 * k_max / (1.0 - kw) + chord, np.inf)
        self.n = n
        self.ds = ds
        self.s = s.tolist()
        self.x = xy[:, 0].tolist()
        self.y = xy[:, 1].tolist()
        self.tx = tan[:, 0].tolist()
        self.ty = tan[:, 1].tolist()
        self.seg_len = seg_len.tolist()
        self.wl_min = (wl_min - allow).tolist()
        self.wr_min = (wr_min - allow).tolist()

    def index_of(self, s: float) -> int:
        """Index of the polyline segment holding arc length ``s`` [m]."""
        return int(s // self.ds) % self.n

    def locate(self, x: float, y: float, i: int) -> tuple[int, float, float]:
        """Walk from segment ``i`` to the segment nearest ``(x, y)``.

        Returns the segment index, the arc length [m] and the signed lateral
        offset [m] (positive to the left).
        """
        n = self.n
        px, py, tx, ty, sl = self.x, self.y, self.tx, self.ty, self.seg_len
        direction = 0
        for _ in range(n):
            dx = x - px[i]
            dy = y - py[i]
            t = dx * tx[i] + dy * ty[i]
            if t < 0.0 and direction <= 0:
                i = (i - 1) % n
                direction = -1
            elif t > sl[i] and direction >= 0:
                i = (i + 1) % n
                direction = 1
            else:
                break
        dx = x - px[i]
        dy = y - py[i]
        t = min(max(dx * tx[i] + dy * ty[i], 0.0), sl[i])
        d = tx[i] * dy - ty[i] * dx
        s = self.s[i] + t
        if s >= self.n * self.ds:
            s -= self.n * self.ds
        return i, s, d

    def surely_inside(self, i: int, d: float, psi: float) -> bool:
        """Whether the footprint at offset ``d`` [m], yaw ``psi`` [rad] near
        segment ``i`` is certainly inside the track."""
        c = math.cos(psi)
        sn = math.sin(psi)
        tx, ty = self.tx[i], self.ty[i]
        ext = self.half_l * abs(tx * sn - ty * c) + self.half_w * abs(tx * c + ty * sn)
        return bool(d + ext <= self.wl_min[i] and d - ext >= -self.wr_min[i])
