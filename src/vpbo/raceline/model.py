"""Minimum-curvature reference line and its velocity profile (the RVP).

The reference line of VPMPCC is the minimum-curvature path of Heilmeier et
al. (2020): the closed path through the track that minimises the sum of
squared curvature, found as a sequence of bound-constrained quadratic
programs over the lateral offsets of the centerline. Its velocity profile,
the paper's reference velocity profile (RVP), is the fastest speed over arc
length that a point mass with the car's drive, brake and drag limits can
follow under a friction ellipse. Its lap time at full grip is the "vehicle
limits" row of the paper's Table II.

Main entry point: :func:`compute_raceline`, which returns a
:class:`Raceline`.

Notes
-----
**Minimum-curvature line.** Each quadratic program (QP) works on a
reference line sampled at ``n`` stations evenly spaced in its own arc
length (``h`` about 0.5 m): points ``r_j``, unit tangents ``t_j`` and left
normals ``n_j``. The candidate line is ``p_j = r_j + alpha_j n_j``, read as
a periodic cubic spline through the ``p_j``, so its second derivatives at
the stations are linear in the offsets, ``p'' = M p`` with ``M = 6 / h^2 *
T^-1 D`` (``T`` the periodic tridiagonal ``(1, 4, 1)``, ``D`` the periodic
second difference). As in Heilmeier et al. (2020), the curvature is
linearised with the first derivative held at the reference
line's unit tangent, ``kappa_j ~ t_j x (M p)_j``, which is affine in
``alpha``; the QP is::

    minimise   sum_j kappa_j(alpha)^2 + lam |alpha|^2
    subject to lb_j <= alpha_j <= ub_j

with ``lam`` a tiny regularisation (1e-6 of the curvature terms) that makes
the problem strictly convex on straights. The first QP is linearised
around the centerline; each further one (``iterations``, 3 by default)
around the previous solution, resampled at even arc length: Heilmeier's
iterative variant. The bounds always refer to the *original* centerline:
each station is projected onto it, ``(s_c, d_c)``, and ``lb_j =
-w_right(s_c) + c - d_c``, ``ub_j = w_left(s_c) - c - d_c`` with ``c =
vehicle_width / 2 + margin``. Moving along the station's normal shifts the
projected offset by ``alpha cos(dpsi)``, ``dpsi`` the angle between the two
normals, so these bounds are conservative. The QPs are dense and small
(about 130 unknowns on a 65 m track) and solved exactly by CasADi's DAQP
(dense active-set) interface.

The stations start 1 mm inside the bounds. The spline of the final
stations is then sampled twice per centerline node and projected onto the
centerline; where it overshoots a bound by more than 0.1 mm between
stations, the station bounds nearby are tightened by 1.5 times the
overshoot and the last QP is solved again (at most five times). The line
is therefore never clipped, which would leave kinks, and stays within the
bounds to 0.1 mm.

Holding the tangent fixed neglects that an offset also stretches or
shrinks the line: moving by ``alpha`` toward the centre of a corner of
curvature ``kappa`` really raises the curvature by about ``kappa^2 alpha``,
but the linearised curvature falls by that much. On the 1-5 m corner radii
of F1TENTH tracks this is not small; the result is a line that cuts
corners (shorter than the centerline, and faster) and has far less total
squared curvature than the centerline, though its peak curvature can
exceed the centerline's where a long constant-radius turn is cut (the
``oval``).

**Velocity profile.** See :func:`velocity_profile`.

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
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import circulant
from scipy.ndimage import maximum_filter1d

from vpbo.errors import ConfigError, TrackError
from vpbo.geometry import ClosedCurve
from vpbo.vehicle import VehicleParams

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from vpbo.track import Track

RacelineKind = Literal["mincurv", "centerline"]
"""Kinds of reference line: the minimum-curvature line or the centerline."""

CSV_HEADER = "# s;x;y;psi;kappa;vx;ax"
"""Header line of the F1TENTH raceline CSV written by :meth:`Raceline.to_csv`."""


_QP_SPACING = 0.5
"""Default station spacing of the minimum-curvature QPs [m]."""
_QP_REGULARIZATION = 1e-6
"""Default relative weight of the offset penalty in the minimum-curvature QPs [-]."""
_BOUND_BUFFER = 1e-3
"""Distance [m] by which the station bounds start inside the true bounds."""
_BOUND_TOL = 1e-4
"""Overshoot of a bound [m] by the interpolated line tolerated without re-solving."""
_BOUND_SHRINK = 1.5
"""Factor on the overshoot by which the station bounds are tightened [-]."""
_BOUND_REFINEMENTS = 5
"""Largest number of re-solves with tightened station bounds."""
_SEAM_TOL = 1e-9
"""Change of the seam speed [m/s] between laps below which a closed pass has converged."""
_SEAM_LAPS = 30
"""Largest number of laps of each pass of a closed velocity profile."""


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

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the line in the F1TENTH raceline CSV layout, atomically.

        The layout of ``vpbo raceline --csv``
        (:func:`vpbo.export.write_f1tenth_raceline`): the first line is
        ``# s;x;y;psi;kappa;vx;ax``, two more ``#`` lines describe the line
        and the units, and every following line holds one node, semicolon
        separated, in SI units (m, rad, 1/m, m/s, m/s^2). ``psi`` is the
        heading from the x axis, counter-clockwise (some F1TENTH tools
        measure it from the y axis instead: subtract pi/2 to convert).

        Parameters
        ----------
        path
            File to write; parent directories are created.
        """
        from vpbo.export import write_f1tenth_raceline

        write_f1tenth_raceline(self, path)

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
        from vpbo._format import fmt, html_table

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
        from vpbo._format import axes_for
        from vpbo.viz.track import plot_raceline, plot_speed_profile

        if kind == "map":
            return plot_raceline(self, track, axes_for(ax, (7.0, 5.6)))
        if kind == "speed":
            return plot_speed_profile(self, axes_for(ax, (7.0, 3.0)))
        raise ValueError(f"kind must be 'map' or 'speed', got {kind!r}")


# --------------------------------------------------------------------------
# minimum-curvature line


def _second_derivative_operator(n: int, h: float) -> np.ndarray:
    """Second derivative at the knots of a periodic cubic spline.

    Parameters
    ----------
    n
        Number of knots (the closing knot not repeated).
    h
        Knot spacing [m].

    Returns
    -------
    numpy.ndarray
        (n, n) circulant matrix mapping knot values to the spline's second
        derivatives at the knots, ``M = 6 / h^2 * T^-1 D`` with ``T`` the
        periodic tridiagonal ``(1, 4, 1)`` and ``D`` the periodic second
        difference ``(1, -2, 1)``.
    """
    stencil = np.zeros(n)
    stencil[[0, 1, -1]] = (-2.0, 1.0, 1.0)
    tri = np.zeros(n)
    tri[[0, 1, -1]] = (4.0, 1.0, 1.0)
    col = np.real(np.fft.ifft(np.fft.fft(stencil) / np.fft.fft(tri))) * (6.0 / h**2)
    return circulant(col)


def _box_qp_solver(n: int) -> ca.Function:
    """A dense QP solver ``min 0.5 x'Hx + g'x, lbx <= x <= ubx`` for ``n`` unknowns.

    Uses CasADi's DAQP interface (dense active set), or qpOASES where the
    CasADi build lacks DAQP.
    """
    plugin, opts = ("daqp", {}) if ca.has_conic("daqp") else ("qpoases", {"printLevel": "none"})
    return ca.conic(
        "mincurv_qp",
        plugin,
        {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity(0, n)},
        {**opts, "error_on_fail": False},
    )


@dataclass(frozen=True)
class _Corridor:
    """Lateral room of the line, relative to the original centerline."""

    track: Track
    clear: float
    extra: np.ndarray

    def bounds(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on offsets along the normals at ``points`` (n, 2) [m].

        Each point is projected onto the centerline, ``(s_c, d_c)``; the
        offset may move it to ``w_left(s_c) - clear - extra(s_c)`` on the
        left and ``-(w_right(s_c) - clear - extra(s_c))`` on the right.
        """
        center = self.track.centerline
        s_c, d_c = self.track.project(points)
        extra = center.interp(self.extra, s_c)
        ub = self.track.width_left(s_c) - self.clear - extra - d_c
        lb = -self.track.width_right(s_c) + self.clear + extra - d_c
        return np.minimum(lb, ub), ub


def _mincurv_step(ref: ClosedCurve, corridor: _Corridor, regularization: float) -> np.ndarray:
    """One minimum-curvature QP, linearised around the line ``ref``.

    Parameters
    ----------
    ref
        Current line; its nodes are the stations (even arc-length spacing).
    corridor
        Room on either side, relative to the original centerline.
    regularization
        Weight of ``|alpha|^2``, relative to the mean diagonal of the
        curvature Gram matrix [-].

    Returns
    -------
    numpy.ndarray
        (n, 2) new station points [m], ``ref.xy + alpha * normal``.
    """
    n = len(ref.s)
    d2 = _second_derivative_operator(n, ref.length / n)
    r = np.asarray(ref.xy)
    tan = ref.tangent(ref.s)
    nrm = ref.normal(ref.s)
    k_mat = tan[:, :1] * d2 * nrm[:, 1] - tan[:, 1:] * d2 * nrm[:, 0]
    k_0 = tan[:, 0] * (d2 @ r[:, 1]) - tan[:, 1] * (d2 @ r[:, 0])
    gram = k_mat.T @ k_mat
    lam = regularization * float(np.mean(np.diag(gram)))
    lb, ub = corridor.bounds(r)
    no_rows = ca.DM(0, 1)
    solver = _box_qp_solver(n)
    res = solver(
        h=ca.DM(gram + lam * np.eye(n)),
        g=ca.DM(k_mat.T @ k_0),
        lbx=ca.DM(lb),
        ubx=ca.DM(ub),
        lba=no_rows,
        uba=no_rows,
    )
    alpha = np.asarray(res["x"], dtype=float).reshape(-1)
    if not (solver.stats().get("success", False) and np.all(np.isfinite(alpha))):
        raise TrackError(
            f"track {corridor.track.name!r}: the minimum-curvature QP failed "
            f"({solver.stats().get('return_status', 'unknown status')})"
        )
    return r + np.clip(alpha, lb, ub)[:, None] * nrm


def _offsets_at_nodes(center: ClosedCurve, line: ClosedCurve) -> np.ndarray:
    """Signed distance of ``line`` from ``center`` at the centerline nodes.

    Parameters
    ----------
    center
        The centerline.
    line
        A closed line near it (within the track).

    Returns
    -------
    numpy.ndarray
        (M,) offsets [m] at ``center.s``, positive left: the line is sampled
        twice per centerline node, projected onto the centerline, and the
        offsets interpolated linearly in ``s``.
    """
    n_dense = 2 * len(center.s)
    s_line = np.arange(n_dense) * (line.length / n_dense)
    s_proj, d_proj = center.project(line.position(s_line))
    s_proj = np.mod(s_proj, center.length)
    order = np.argsort(s_proj)
    s_proj, d_proj = s_proj[order], d_proj[order]
    s_ext = np.concatenate([s_proj[-1:] - center.length, s_proj, s_proj[:1] + center.length])
    d_ext = np.concatenate([d_proj[-1:], d_proj, d_proj[:1]])
    return np.interp(center.s, s_ext, d_ext)


def min_curvature_offsets(
    track: Track,
    margin: float,
    iterations: int = 3,
    *,
    vehicle_width: float = VehicleParams().width,
    qp_spacing: float = _QP_SPACING,
    regularization: float = _QP_REGULARIZATION,
) -> np.ndarray:
    """Lateral offsets of the minimum-curvature line from the centerline.

    Parameters
    ----------
    track
        The track.
    margin
        Clearance kept between the car's side and each boundary [m], beyond
        half the car's width.
    iterations
        Number of quadratic programs: the first is linearised around the
        centerline (Heilmeier's single QP), each further one around the
        previous solution.
    vehicle_width
        Width of the car [m].
    qp_spacing
        Station spacing of the quadratic programs [m].
    regularization
        Weight of a small penalty on the offsets, relative to the curvature
        terms [-]; it makes each QP strictly convex.

    Returns
    -------
    numpy.ndarray
        (M,) offsets [m] along the left normals at the centerline nodes
        ``track.centerline.s``, positive left, within
        ``[-w_right + c, w_left - c]`` with ``c = vehicle_width / 2 + margin``
        (to 0.1 mm).

    Raises
    ------
    TrackError
        If the track is narrower than ``2 c`` somewhere, or a QP fails.
    ConfigError
        If an argument is out of range.

    Notes
    -----
    See the module notes for the formulation.
    """
    _, offsets = _min_curvature_line(
        track, margin, iterations, vehicle_width, qp_spacing, regularization
    )
    return offsets


def _min_curvature_line(
    track: Track,
    margin: float,
    iterations: int,
    vehicle_width: float,
    qp_spacing: float,
    regularization: float,
) -> tuple[ClosedCurve, np.ndarray]:
    """The minimum-curvature line and its offsets from the centerline.

    Parameters are those of :func:`min_curvature_offsets`.

    Returns
    -------
    line : ClosedCurve
        The line, one node per QP station.
    offsets : numpy.ndarray
        (M,) its offsets [m] at the centerline nodes.

    Notes
    -----
    Should the bounds still be overshot after the last re-solve, the
    offsets are clipped to the bounds and the line rebuilt from them.
    """
    if not (math.isfinite(margin) and margin >= 0.0):
        raise ConfigError(f"margin must be >= 0 and finite, got {margin}")
    if not (math.isfinite(vehicle_width) and vehicle_width >= 0.0):
        raise ConfigError(f"vehicle_width must be >= 0 and finite, got {vehicle_width}")
    if int(iterations) < 1:
        raise ConfigError(f"iterations must be at least 1, got {iterations}")
    if not (math.isfinite(qp_spacing) and qp_spacing > 0.0):
        raise ConfigError(f"qp_spacing must be positive, got {qp_spacing}")
    if not (math.isfinite(regularization) and regularization >= 0.0):
        raise ConfigError(f"regularization must be >= 0 and finite, got {regularization}")
    center = track.centerline
    clear = 0.5 * vehicle_width + margin
    lb_fine = -np.asarray(track.w_right, dtype=float) + clear
    ub_fine = np.asarray(track.w_left, dtype=float) - clear
    narrow = np.flatnonzero(lb_fine > ub_fine)
    if narrow.size:
        i = int(narrow[0])
        raise TrackError(
            f"track {track.name!r} is too narrow for the car at s = {center.s[i]:.2f} m: "
            f"width {track.w_left[i] + track.w_right[i]:.3f} m < {2.0 * clear:.3f} m "
            "(car width plus twice the margin)"
        )

    corridor = _Corridor(track, clear, np.full(len(center.s), _BOUND_BUFFER))
    ref = ClosedCurve.from_points(center.xy, spacing=qp_spacing)
    for _ in range(int(iterations) - 1):
        ref = ClosedCurve.from_points(_mincurv_step(ref, corridor, regularization), qp_spacing)
    window = 2 * int(math.ceil(qp_spacing * len(center.s) / center.length)) + 1
    for attempt in range(_BOUND_REFINEMENTS + 1):
        line = ClosedCurve.from_points(_mincurv_step(ref, corridor, regularization), None)
        offsets = _offsets_at_nodes(center, line)
        over = np.maximum(offsets - ub_fine, lb_fine - offsets)
        if float(np.max(over)) <= _BOUND_TOL:
            return line, offsets
        if attempt == _BOUND_REFINEMENTS:
            break
        spread = maximum_filter1d(np.maximum(over, 0.0), size=window, mode="wrap")
        corridor = _Corridor(track, clear, corridor.extra + _BOUND_SHRINK * spread)
    offsets = np.clip(offsets, lb_fine, ub_fine)
    line = ClosedCurve.from_points(center.to_cartesian(center.s, offsets), qp_spacing)
    return line, offsets


# --------------------------------------------------------------------------
# velocity profile


def _brake_node(w_next: float, u_cap: float, ds: float, b_t: float, k_abs: float, a_lat: float,
                c_drag: float) -> float:
    """Largest squared speed ``u <= u_cap`` from which braking reaches ``w_next``.

    Solves ``u = w_next + 2 ds B(u)`` with ``B(u) = b_t sqrt(1 - (u k /
    a_lat)^2) + c_drag u``, the deceleration available at squared speed
    ``u`` and curvature ``k``; the residual is concave in ``u``, so the
    feasible set is an interval starting at ``w_next``.
    """

    def resid(u: float) -> float:
        r = min(u * k_abs / a_lat, 1.0)
        return w_next + 2.0 * ds * (b_t * math.sqrt(1.0 - r * r) + c_drag * u) - u

    if resid(u_cap) >= 0.0:
        return u_cap
    lo, hi = w_next, u_cap
    f_lo, f_hi = resid(lo), resid(hi)
    side = 0
    for _ in range(60):
        u = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
        if not lo < u < hi:
            u = 0.5 * (lo + hi)
        f = resid(u)
        if f >= 0.0:
            lo, f_lo = u, f
            if side == 1:
                f_hi *= 0.5
            side = 1
        else:
            hi, f_hi = u, f
            if side == -1:
                f_lo *= 0.5
            side = -1
        if hi - lo <= 1e-12 * max(hi, 1.0):
            break
    return lo


def velocity_profile(
    s: ArrayLike,
    kappa: ArrayLike,
    vehicle: VehicleParams,
    *,
    friction_scale: float = 1.0,
    closed: bool = True,
    v_start: float | None = None,
    length: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Fastest speed profile along a path under a friction ellipse.

    Parameters
    ----------
    s
        (M,) strictly increasing arc length of the nodes [m].
    kappa
        (M,) signed curvature at the nodes [1/m].
    vehicle
        Vehicle parameters: ``mu``, ``drive_accel_limit(v)``,
        ``brake_max``, ``drag``, ``mass``, ``v_max``.
    friction_scale
        Fraction ``fs`` of ``mu * g`` used, in ``(0, 1]`` [-].
    closed
        ``True`` for a closed loop: node ``M - 1`` connects back to node 0
        and the profile is periodic. ``False`` for an open path.
    v_start
        Open paths only: the speed at node 0 [m/s], clipped to the
        cornering limit there; default 0 (a standing start). The end of an
        open path is free (no braking to a stop).
    length
        Closed paths only: the loop length [m]; the closing segment is
        ``length - (s[-1] - s[0])``. Default: the mean node spacing.

    Returns
    -------
    v : numpy.ndarray
        (M,) speed [m/s].
    ax : numpy.ndarray
        (M,) longitudinal acceleration [m/s^2] of the segment starting at
        each node, ``(v[i+1]^2 - v[i]^2) / (2 ds_i)``; for an open path the
        last node repeats the last segment's value.

    Raises
    ------
    ConfigError
        For inconsistent inputs.

    Notes
    -----
    With ``a_lat = fs * mu * g``, the lateral acceleration ``v^2 |kappa|``
    may not exceed ``a_lat``, which caps the speed at
    ``min(v_max, sqrt(a_lat / |kappa|))``. The longitudinal tyre force per
    unit mass ``a_t = ax + (drag / mass) v^2`` lies on a ggv ellipse whose
    longitudinal semi-axes are ``min(drive_accel_limit(v), a_lat)`` when
    driving and ``min(brake_max, a_lat)`` when braking, both scaled by
    ``sqrt(1 - (v^2 |kappa| / a_lat)^2)``; aerodynamic drag slows the car
    when driving and helps it brake. The tyre therefore never uses more
    than the friction circle of radius ``a_lat``, and the power train and
    brakes never more than their own limits.

    The profile is the pointwise minimum of a forward pass (accelerating
    as hard as allowed, ``v_{i+1}^2 = v_i^2 + 2 a(v_i, kappa_i) ds_i`` with
    the limit taken at the segment's start) and a backward pass (braking as
    hard as allowed, with the limit taken at the segment's start too, found
    by solving the implicit equation for ``v_i``). So every segment's
    constant acceleration lies within the ellipse at its start node. For a
    closed path each pass is repeated around the loop until the speed at
    the seam repeats (to 1e-9 m/s, at most 30 laps).
    """
    s_arr = np.asarray(s, dtype=float)
    k_arr = np.asarray(kappa, dtype=float)
    m = s_arr.shape[0] if s_arr.ndim == 1 else 0
    if s_arr.ndim != 1 or m < 2:
        raise ConfigError(f"s must have shape (M,) with M >= 2, got {s_arr.shape}")
    if k_arr.shape != s_arr.shape:
        raise ConfigError(f"kappa must have shape {s_arr.shape}, got {k_arr.shape}")
    if not (np.all(np.isfinite(s_arr)) and np.all(np.isfinite(k_arr))):
        raise ConfigError("s and kappa must be finite")
    ds = np.diff(s_arr)
    if np.any(ds <= 0.0):
        raise ConfigError("s must be strictly increasing")
    if not (math.isfinite(friction_scale) and 0.0 < friction_scale <= 1.0):
        raise ConfigError(f"friction_scale must be in (0, 1], got {friction_scale}")
    if closed:
        if v_start is not None:
            raise ConfigError("v_start applies to open paths only")
        span = float(s_arr[-1] - s_arr[0])
        ds_close = span / (m - 1) if length is None else float(length) - span
        if not (math.isfinite(ds_close) and ds_close > 0.0):
            raise ConfigError(f"length must exceed s[-1] - s[0] = {span} m, got {length}")
        ds = np.append(ds, ds_close)
    else:
        if length is not None:
            raise ConfigError("length applies to closed paths only")
        v0 = 0.0 if v_start is None else float(v_start)
        if not (math.isfinite(v0) and v0 >= 0.0):
            raise ConfigError(f"v_start must be >= 0 and finite, got {v_start}")

    a_lat = friction_scale * vehicle.a_lat_max
    c_drag = vehicle.drag / vehicle.mass
    b_t = min(vehicle.brake_max, a_lat)
    k_abs = np.abs(k_arr)
    with np.errstate(divide="ignore"):
        v_cap = np.minimum(vehicle.v_max, np.sqrt(a_lat / k_abs))
    u_cap = (v_cap**2).tolist()
    kl = k_abs.tolist()
    dsl = ds.tolist()
    n_seg = len(dsl)

    def forward_lap(u_first: float) -> list[float]:
        u = [0.0] * (n_seg + 1)
        u[0] = u_first
        for i in range(n_seg):
            ui = u[i]
            r = min(ui * kl[i] / a_lat, 1.0)
            drive = min(float(vehicle.drive_accel_limit(math.sqrt(ui))), a_lat)
            acc = drive * math.sqrt(1.0 - r * r) - c_drag * ui
            cap = u_cap[(i + 1) % m]
            u[i + 1] = min(cap, max(ui + 2.0 * dsl[i] * acc, 0.0))
        return u

    if closed:
        u0 = u_cap[0]
        for _ in range(_SEAM_LAPS):
            uf = forward_lap(u0)
            change = abs(math.sqrt(uf[-1]) - math.sqrt(u0))
            u0 = uf[-1]
            if change <= _SEAM_TOL:
                break
    else:
        uf = forward_lap(min(v0 * v0, u_cap[0]))

    def backward_lap(u_last: float) -> list[float]:
        u = uf[:m] + [u_last]
        for i in range(n_seg - 1, -1, -1):
            u[i] = _brake_node(u[i + 1], uf[i], dsl[i], b_t, kl[i], a_lat, c_drag) \
                if uf[i] > u[i + 1] else uf[i]
        return u

    if closed:
        u_end = uf[0]
        for _ in range(_SEAM_LAPS):
            ub = backward_lap(u_end)
            change = abs(math.sqrt(ub[0]) - math.sqrt(u_end))
            u_end = ub[0]
            if change <= _SEAM_TOL:
                break
    else:
        ub = backward_lap(uf[m - 1])[:m]

    u_arr = np.asarray(ub[:m])
    v = np.sqrt(np.maximum(u_arr, 0.0))
    if closed:
        u_next = np.append(u_arr[1:], u_arr[0])
        ax = (u_next - u_arr) / (2.0 * ds)
    else:
        seg = np.diff(u_arr) / (2.0 * ds)
        ax = np.append(seg, seg[-1])
    return v, ax


def _node_times(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Time at each node from node 0 [s], constant acceleration per segment."""
    ds = np.diff(s)
    avg = np.maximum(0.5 * (v[1:] + v[:-1]), 1e-12)
    return np.concatenate([[0.0], np.cumsum(ds / avg)])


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
        :func:`min_curvature_offsets`).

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
        raise ConfigError(f"unknown raceline kind {kind!r} (allowed: centerline, mincurv)")
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise ConfigError(f"spacing must be positive, got {spacing}")
    if not (math.isfinite(friction_scale) and 0.0 < friction_scale <= 1.0):
        raise ConfigError(f"friction_scale must be in (0, 1], got {friction_scale}")
    center = track.centerline
    if kind == "mincurv":
        line, _ = _min_curvature_line(
            track, margin, iterations, vehicle.width, _QP_SPACING, _QP_REGULARIZATION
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
        t=_node_times(s, v),
        d_left=track.width_left(s_c) - d_c,
        d_right=track.width_right(s_c) + d_c,
        kind=kind,
        friction_scale=float(friction_scale),
        track_name=str(track.name),
    )
