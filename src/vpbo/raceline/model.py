"""The reference line of a track with its velocity profile.

Main entry point: :func:`compute_raceline`, which returns a
:class:`Raceline`: the minimum-curvature line of
:mod:`vpbo.raceline.mincurv` (or the centerline) with the velocity profile
of :mod:`vpbo.raceline.velocity`.

Notes
-----
**Distances to the boundaries.** ``Raceline.d_left`` / ``d_right`` are
found by projecting each raceline node onto the centerline, giving
``(s_c, d_c)``, and taking ``d_left = w_left(s_c) - d_c`` and ``d_right =
w_right(s_c) + d_c``. These are distances measured along the centerline
normal at ``s_c``, used as distances along the raceline's own normal; the
two normals differ by the small angle between the lines, so the error is a
factor ``1 / cos`` of that angle, second order for a smooth line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from vpbo._config import Range, check_value
from vpbo._format import fmt, html_table
from vpbo.errors import ConfigError, show
from vpbo.geometry.curve import ClosedCurve
from vpbo.raceline.mincurv import QP_REGULARIZATION, QP_SPACING, min_curvature_line
from vpbo.raceline.velocity import node_times, velocity_profile
from vpbo.vehicle import VehicleParams

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from vpbo.track.model import Track

RacelineKind = Literal["mincurv", "centerline"]
"""Kinds of reference line: the minimum-curvature line or the centerline."""

CSV_HEADER = "# s;x;y;psi;kappa;vx;ax"
"""Header line of the F1TENTH raceline CSV (:func:`vpbo.export.write_f1tenth_raceline`)."""


@dataclass(frozen=True, eq=False)
class Raceline:
    """A closed racing line with its velocity profile.

    All arrays have shape ``(M,)`` and hold values at the nodes of
    ``curve`` (even arc-length spacing, the closing node not repeated).

    Attributes
    ----------
    curve
        The line's geometry, a periodic cubic spline in arc length; node
        spacing about ``spacing`` of :func:`compute_raceline` (0.1 m).
    s
        Node arc length along the line [m], ``s[0] = 0``.
    x, y
        Node position [m].
    psi
        Heading of the line [rad] in ``(-pi, pi]``, from the x axis
        (counter-clockwise positive).
    kappa
        Signed curvature [1/m], positive turning left.
    v
        Speed of the velocity profile [m/s].
    ax
        Longitudinal acceleration of the profile [m/s^2]:
        ``(v[i+1]^2 - v[i]^2) / (2 (s[i+1] - s[i]))``, the constant
        acceleration over the segment that starts at node ``i`` (the last
        segment closes the loop).
    t
        Time at each node from ``s = 0`` [s], ``t[0] = 0``.
    d_left, d_right
        Distance from the line to the left / right track boundary along the
        line's left normal [m], positive when the line is inside (see the
        module notes for how they are measured).
    kind
        ``"mincurv"`` or ``"centerline"``.
    friction_scale
        Fraction of the tyres' ``mu * g`` the profile uses [-].
    track_name
        Name of the track the line belongs to.
    """

    curve: ClosedCurve
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    v: np.ndarray
    ax: np.ndarray
    t: np.ndarray
    d_left: np.ndarray
    d_right: np.ndarray
    kind: str
    friction_scale: float
    track_name: str

    def __post_init__(self) -> None:
        m = len(self.curve.s)
        for name in ("s", "x", "y", "psi", "kappa", "v", "ax", "t", "d_left", "d_right"):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != (m,):
                raise ValueError(f"Raceline.{name} must have shape ({m},), got {arr.shape}")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def length(self) -> float:
        """Length of the closed line [m]."""
        return float(self.curve.length)

    @property
    def lap_time(self) -> float:
        """Time to drive one lap at the profile speed [s]."""
        ds = self.length - float(self.s[-1])
        return float(self.t[-1]) + 2.0 * ds / max(float(self.v[-1] + self.v[0]), 1e-12)

    @property
    def mean_speed(self) -> float:
        """Lap-averaged speed, ``length / lap_time`` [m/s]."""
        return self.length / self.lap_time

    @property
    def max_speed(self) -> float:
        """Highest profile speed [m/s]."""
        return float(np.max(self.v))

    def speed(self, s: ArrayLike) -> np.ndarray:
        """Profile speed at arc lengths ``s``.

        Parameters
        ----------
        s
            Arc length along the line [m], any shape; wrapped modulo the
            length.

        Returns
        -------
        numpy.ndarray
            Speed [m/s], same shape as ``s``; periodic linear interpolation
            of the node speeds.
        """
        return self.curve.interp(self.v, s)

    def corridor(self, s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Distances to the left and right boundaries at arc lengths ``s``.

        Parameters
        ----------
        s
            Arc length along the line [m], any shape; wrapped modulo the
            length.

        Returns
        -------
        d_left, d_right : numpy.ndarray
            Distance to the left / right boundary [m], each the shape of
            ``s``; periodic linear interpolation of the node values.
        """
        return (
            self.curve.interp(self.d_left, s),
            self.curve.interp(self.d_right, s),
        )

    def summary(self) -> dict[str, Any]:
        """Headline numbers of the line.

        Returns
        -------
        dict
            ``length`` [m], ``lap_time`` [s], ``mean_speed`` and
            ``max_speed`` [m/s], ``friction_scale`` [-], ``kind``, and
            ``track``, the track name.
        """
        return {
            "track": self.track_name,
            "kind": self.kind,
            "length": self.length,
            "lap_time": self.lap_time,
            "mean_speed": self.mean_speed,
            "max_speed": self.max_speed,
            "friction_scale": float(self.friction_scale),
        }

    def __repr__(self) -> str:
        return (f"Raceline({self.kind} on {self.track_name!r}: {self.length:.2f} m, lap {self.lap_time:.3f} s, "
                f"mean {self.mean_speed:.2f} m/s, max {self.max_speed:.2f} m/s, "
                f"friction scale {self.friction_scale:g}, {len(self.s)} nodes)")

    def _repr_html_(self) -> str:
        rows = [("length", fmt(self.length, 2, "m")), ("lap time", fmt(self.lap_time, 3, "s")),
                ("mean speed", fmt(self.mean_speed, 2, "m/s")), ("max speed", fmt(self.max_speed, 2, "m/s")),
                ("min speed", fmt(float(np.min(self.v)), 2, "m/s")),
                ("friction scale", f"{self.friction_scale:g}"), ("nodes", len(self.s))]
        return html_table(f"Raceline: {self.kind} on {self.track_name}", rows)

    def plot(
        self, ax: Axes | None = None, *, kind: Literal["map", "speed"] = "map", track: Track | None = None,
    ) -> Axes:
        """Draw the line coloured by speed, or its velocity profile over arc length.

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.
        kind
            ``"map"``: the line in the plane coloured by the profile speed
            [m/s] (:func:`vpbo.viz.track.plot_raceline`); ``"speed"``: the
            profile, speed [m/s] over arc length [m]
            (:func:`vpbo.viz.track.plot_speed_profile`).
        track
            For ``kind="map"``, the track drawn underneath (boundaries,
            centerline); ``None`` draws the line alone.

        Returns
        -------
        matplotlib.axes.Axes
        """
        from vpbo.viz.track import plot_raceline, plot_speed_profile

        if kind == "map":
            return plot_raceline(self, track, ax, pyplot=True)
        if kind == "speed":
            return plot_speed_profile(self, ax, pyplot=True)
        raise ValueError(f"kind must be 'map' or 'speed', got {show(kind)}")


def compute_raceline(
    track: Track,
    vehicle: VehicleParams = VehicleParams(),  # noqa: B008
    *,
    kind: RacelineKind = "mincurv",
    friction_scale: float = 1.0,
    margin: float = 0.1,
    spacing: float = 0.1,
    iterations: int = 3,
) -> Raceline:
    """The reference line of a track and its velocity profile.

    Parameters
    ----------
    track
        The track.
    vehicle
        Vehicle parameters (width, friction, drive, brake, drag, top speed).
    kind
        ``"mincurv"`` for the minimum-curvature line (VPMPCC's reference),
        ``"centerline"`` for the centerline (MPCC's reference).
    friction_scale
        Fraction of ``mu * g`` the velocity profile uses, in ``(0, 1]``.
        Use 1.0 for the "vehicle limits" figures, about 0.85-0.9 for the RVP
        a planner follows.
    margin
        Clearance kept between the car's side and each boundary by the
        minimum-curvature line [m], beyond half the car's width.
    spacing
        Node spacing of the returned line [m].
    iterations
        Number of quadratic programs of the minimum-curvature line, each
        linearised around the previous solution (see
        :func:`vpbo.raceline.mincurv.min_curvature_offsets`).

    Returns
    -------
    Raceline
        The line, sampled every ``spacing`` metres, with its profile.

    Raises
    ------
    ConfigError
        For an unknown ``kind`` or an out-of-range setting.
    TrackError
        If the track is too narrow for the car and margin.
    """
    if kind not in ("mincurv", "centerline"):
        raise ConfigError(f"unknown raceline kind {show(kind)} (allowed: centerline, mincurv)")
    check_value(spacing, Range(0.0, closed="neither"), "spacing [m]")
    check_value(friction_scale, Range(0.0, 1.0, closed="right"), "friction_scale")
    center = track.centerline
    if kind == "mincurv":
        line, _ = min_curvature_line(
            track, margin, iterations, vehicle.width, QP_SPACING, QP_REGULARIZATION
        )
        n_dense = max(4 * len(line.s), int(math.ceil(line.length / spacing)))
        points = line.position(np.arange(n_dense) * (line.length / n_dense))
    else:
        points = np.asarray(center.xy)
    curve = ClosedCurve.from_points(points, spacing=spacing)
    s = np.asarray(curve.s)
    xy = np.asarray(curve.xy)
    kappa = curve.curvature(s)
    v, ax = velocity_profile(
        s, kappa, vehicle, friction_scale=friction_scale, closed=True, length=curve.length
    )
    s_c, d_c = track.project(xy)
    return Raceline(
        curve=curve,
        s=s,
        x=xy[:, 0],
        y=xy[:, 1],
        psi=curve.heading(s),
        kappa=kappa,
        v=v,
        ax=ax,
        t=node_times(s, v),
        d_left=track.width_left(s_c) - d_c,
        d_right=track.width_right(s_c) + d_c,
        kind=kind,
        friction_scale=float(friction_scale),
        track_name=str(track.name),
    )
