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
**Minimum-curvature line.** The centerline is sampled at ``M_c`` evenly
spaced stations (``qp_spacing``, 0.5 m by default). The candidate path is
``p_j = r_j + alpha_j n_j`` (``r_j`` centerline point, ``n_j`` its left
normal) and is read as a periodic cubic spline through the ``p_j`` with the
centerline arc length as parameter, so that its first and second
derivatives at the stations are linear in ``alpha`` (``p' = D1 p``,
``p'' = D2 p``). The curvature ``kappa_j = (x'_j y''_j - y'_j x''_j) /
|p'_j|^3`` is linearised around the current offsets ``alpha_k`` and the
quadratic program::

    minimise   sum_j (kappa_j(alpha_k) + J_j (alpha - alpha_k))^2
                   + lam * |alpha - alpha_k|^2
    subject to -w_right_j + c <= alpha_j <= w_left_j - c,
               c = vehicle_width / 2 + margin

is solved ``iterations`` times, each time re-linearised around the new
line. The first solve, linearised around the centerline, is Heilmeier's
original problem (there ``|p'| = 1`` and only ``p''`` depends on
``alpha``); later solves use the full Jacobian of the curvature. Because
the unknowns stay the offsets along the *original* centerline normals, the
bounds of every solve are the track's, exactly. ``lam`` is a small
Levenberg damping (relative to the curvature Jacobian) that keeps the
problem strictly convex on straights, where the curvature does not depend
on a uniform shift. Each problem is a bounded linear least-squares problem,
solved exactly with :func:`scipy.optimize.lsq_linear` (bounded-variable
least squares).

The offsets are then interpolated by a periodic cubic spline to the
centerline's own nodes, clipped to the bounds there (the spline may
overshoot a bound between stations by a few millimetres), and the line
through the displaced nodes is resampled at even arc-length ``spacing``.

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
from scipy.interpolate import CubicSpline
from scipy.linalg import circulant

from .config import atomic_write_text
from .errors import ConfigError, TrackError
from .geometry import ClosedCurve
from .vehicle import VehicleParams

if TYPE_CHECKING:
    from .track import Track

RacelineKind = Literal["mincurv", "centerline"]
"""Kinds of reference line: the minimum-curvature line or the centerline."""

CSV_HEADER = "# s;x;y;psi;kappa;vx;ax"
"""Header line of the F1TENTH raceline CSV written by :meth:`Raceline.to_csv`."""


_BOUND_TOL = 1e-3
"""Overshoot of a boundary [m] by the interpolated line tolerated before re-solving."""
_BOUND_SHRINK = 1.5
"""Factor on the overshoot by which the station bounds are tightened [-]."""
_BOUND_REFINEMENTS = 3
"""Largest number of re-solves with tightened station bounds."""


def _periodic_interp(s_nodes: np.ndarray, values: np.ndarray, length: float, s: ArrayLike) -> np.ndarray:
    """Periodic piecewise-linear interpolation of node values at any ``s``."""
    q = np.mod(np.asarray(s, dtype=float), length)
    return np.interp(q, np.append(s_nodes, length), np.append(values, values[0]))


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
        return _periodic_interp(self.s, self.v, self.length, s)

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
            _periodic_interp(self.s, self.d_left, self.length, s),
            _periodic_interp(self.s, self.d_right, self.length, s),
        )

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the line in the F1TENTH raceline CSV layout, atomically.

        The first line is ``# s;x;y;psi;kappa;vx;ax``; every following line
        holds one node, semicolon separated, in SI units (m, rad, 1/m, m/s,
        m/s^2). ``psi`` is the heading from the x axis, counter-clockwise
        (some F1TENTH tools measure it from the y axis instead: subtract
        pi/2 to convert).

        Parameters
        ----------
        path
            File to write; parent directories are created.
        """
        cols = np.column_stack([self.s, self.x, self.y, self.psi, self.kappa, self.v, self.ax])
        lines = [CSV_HEADER]
        lines.extend(";".join(f"{value:.6f}" for value in row) for row in cols)
        atomic_write_text(path, "\n".join(lines) + "\n")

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


# --------------------------------------------------------------------------
# minimum-curvature line


def _spline_operators(n: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Derivative operators of a periodic cubic spline at its knots.

    Parameters
    ----------
    n
        Number of knots (the closing knot not repeated).
    h
        Knot spacing [m].

    Returns
    -------
    d1, d2 : numpy.ndarray
        (n, n) matrices mapping knot values to the spline's first and
        second derivatives at the knots.
    """
    stencil = np.zeros(n)
    stencil[[0, 1, -1]] = (-2.0, 1.0, 1.0)
    tri = np.zeros(n)
    tri[[0, 1, -1]] = (4.0, 1.0, 1.0)
    col = np.real(np.fft.ifft(np.fft.fft(stencil) / np.fft.fft(tri))) * (6.0 / h**2)
    d2 = circulant(col)
    d1 = (np.roll(d2, -1, axis=0) * (-h / 6.0)) - (h / 3.0) * d2
    d1[np.arange(n), np.arange(n)] -= 1.0 / h
    d1[np.arange(n), (np.arange(n) + 1) % n] += 1.0 / h
    return d1, d2


def _curvature_and_jacobian(
    ref: np.ndarray, nrm: np.ndarray, alpha: np.ndarray, d1: np.ndarray, d2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Curvature of the displaced path at the stations and its Jacobian.

    Parameters
    ----------
    ref, nrm
        (n, 2) station points [m] and unit left normals.
    alpha
        (n,) lateral offsets [m].
    d1, d2
        (n, n) spline derivative operators (:func:`_spline_operators`).

    Returns
    -------
    kappa : numpy.ndarray
        (n,) curvature [1/m].
    jac : numpy.ndarray
        (n, n) derivative of ``kappa`` with respect to ``alpha`` [1/m^2].
    """
    pts = ref + alpha[:, None] * nrm
    xp, yp = d1 @ pts[:, 0], d1 @ pts[:, 1]
    xpp, ypp = d2 @ pts[:, 0], d2 @ pts[:, 1]
    d1x, d1y = d1 * nrm[:, 0], d1 * nrm[:, 1]
    d2x, d2y = d2 * nrm[:, 0], d2 * nrm[:, 1]
    num = xp * ypp - yp * xpp
    q = xp**2 + yp**2
    dnum = ypp[:, None] * d1x + xp[:, None] * d2y - xpp[:, None] * d1y - yp[:, None] * d2x
    dq = 2.0 * (xp[:, None] * d1x + yp[:, None] * d1y)
    kappa = num / q**1.5
    jac = dnum / q[:, None] ** 1.5 - (1.5 * num / q**2.5)[:, None] * dq
    return kappa, jac


def min_curvature_offsets(
    track: Track,
    margin: float,
    iterations: int = 30,
    *,
    vehicle_width: float = VehicleParams().width,
    qp_spacing: float = 0.5,
    damping: float = 1e-4,
    tol: float = 1e-4,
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
        Largest number of quadratic programs solved per pass (1 =
        Heilmeier's single linearisation around the centerline); each
        further one is re-linearised around the previous solution.
    vehicle_width
        Width of the car [m].
    qp_spacing
        Target station spacing of the quadratic programs [m].
    damping
        Levenberg damping of each step, relative to the mean diagonal of
        the Gauss-Newton matrix [-].
    tol
        The iterations of a pass stop once a step lowers the sum of squared
        curvature by less than this fraction [-].

    Returns
    -------
    numpy.ndarray
        (M,) offsets [m] along the left normals at the centerline nodes
        ``track.centerline.s``, positive left, within
        ``[-w_right + c, w_left - c]`` with ``c = vehicle_width / 2 + margin``.

    Raises
    ------
    TrackError
        If the track is narrower than ``2 c`` somewhere.
    ConfigError
        If an argument is out of range.

    Notes
    -----
    See the module notes for the formulation.
    """
    if not (math.isfinite(margin) and margin >= 0.0):
        raise ConfigError(f"margin must be >= 0 and finite, got {margin}")
    if not (math.isfinite(vehicle_width) and vehicle_width >= 0.0):
        raise ConfigError(f"vehicle_width must be >= 0 and finite, got {vehicle_width}")
    if int(iterations) < 1:
        raise ConfigError(f"iterations must be at least 1, got {iterations}")
    if not (math.isfinite(qp_spacing) and qp_spacing > 0.0):
        raise ConfigError(f"qp_spacing must be positive, got {qp_spacing}")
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

    n = max(8, int(round(center.length / qp_spacing)))
    h = center.length / n
    s_st = np.arange(n) * h
    ref = center.position(s_st)
    nrm = center.normal(s_st)
    ub = np.asarray(track.width_left(s_st), dtype=float) - clear
    lb = np.minimum(-np.asarray(track.width_right(s_st), dtype=float) + clear, ub)
    d1, d2 = _spline_operators(n, h)
    solver = _box_qp_solver(n)
    alpha = _gauss_newton_offsets(
        solver, ref, nrm, np.zeros(n), lb, ub, d1, d2, int(iterations), damping, tol
    )
    offsets = _offsets_at_nodes(center, ref, nrm, alpha, h)
    for _ in range(_BOUND_REFINEMENTS):
        over_left = offsets - ub_fine
        over_right = lb_fine - offsets
        if max(float(np.max(over_left)), float(np.max(over_right))) <= _BOUND_TOL:
            break
        cell = np.floor(np.asarray(center.s) / h).astype(int) % n
        for over, sign in ((over_left, -1.0), (over_right, 1.0)):
            shrink = np.zeros(n)
            hit = over > 0.0
            np.maximum.at(shrink, cell[hit], over[hit])
            np.maximum.at(shrink, (cell[hit] + 1) % n, over[hit])
            if sign < 0.0:
                ub = ub - _BOUND_SHRINK * shrink
            else:
                lb = lb + _BOUND_SHRINK * shrink
        lb = np.minimum(lb, ub)
        alpha = _gauss_newton_offsets(
            solver, ref, nrm, alpha, lb, ub, d1, d2, int(iterations), damping, tol
        )
        offsets = _offsets_at_nodes(center, ref, nrm, alpha, h)
    return np.clip(offsets, lb_fine, ub_fine)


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


def _gauss_newton_offsets(
    solver: ca.Function,
    ref: np.ndarray,
    nrm: np.ndarray,
    alpha0: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    d1: np.ndarray,
    d2: np.ndarray,
    iterations: int,
    damping: float,
    tol: float,
) -> np.ndarray:
    """Bounded Levenberg-Marquardt iterations on the station curvature.

    Parameters
    ----------
    solver
        QP solver from :func:`_box_qp_solver`.
    ref, nrm
        (n, 2) station points [m] and unit left normals.
    alpha0
        (n,) starting offsets [m], clipped into the bounds.
    lb, ub
        (n,) bounds on the offsets [m].
    d1, d2
        (n, n) spline derivative operators.
    iterations
        Number of quadratic programs solved.
    damping
        Initial relative Levenberg damping [-].
    tol
        Stop once an accepted step lowers the cost by less than this
        fraction [-].

    Returns
    -------
    numpy.ndarray
        (n,) offsets [m]; a step is kept only when it lowers the sum of
        squared curvature, otherwise the damping grows tenfold.
    """
    n = len(alpha0)
    eye = np.eye(n)
    alpha = np.clip(alpha0, lb, ub)
    kappa, jac = _curvature_and_jacobian(ref, nrm, alpha, d1, d2)
    cost = float(kappa @ kappa)
    lam_rel = damping
    no_rows = ca.DM(0, 1)
    for _ in range(iterations):
        gram = jac.T @ jac
        lam = lam_rel * float(np.mean(np.diag(gram)))
        res = solver(
            h=ca.DM(gram + lam * eye),
            g=ca.DM(jac.T @ kappa - gram @ alpha - lam * alpha),
            lbx=ca.DM(lb),
            ubx=ca.DM(ub),
            lba=no_rows,
            uba=no_rows,
        )
        step = np.asarray(res["x"], dtype=float).reshape(-1)
        if not (solver.stats().get("success", False) and np.all(np.isfinite(step))):
            lam_rel *= 10.0
            continue
        trial = np.clip(step, lb, ub)
        k_trial, j_trial = _curvature_and_jacobian(ref, nrm, trial, d1, d2)
        c_trial = float(k_trial @ k_trial)
        if c_trial <= cost:
            gain = cost - c_trial
            alpha, kappa, jac, cost = trial, k_trial, j_trial, c_trial
            lam_rel = max(damping, lam_rel / 10.0)
            if gain <= tol * cost:
                break
        else:
            lam_rel *= 10.0
            if lam_rel > 1e8:
                break
    return alpha


def _offsets_at_nodes(
    center: ClosedCurve, ref: np.ndarray, nrm: np.ndarray, alpha: np.ndarray, h: float
) -> np.ndarray:
    """Offsets from the centerline, at its nodes, of the spline through the stations.

    Parameters
    ----------
    center
        The centerline.
    ref, nrm
        (n, 2) station points [m] and unit left normals, stations every
        ``h`` metres from ``s = 0``.
    alpha
        (n,) station offsets [m].
    h
        Station spacing [m].

    Returns
    -------
    numpy.ndarray
        (M,) signed distance [m] of the line from the centerline at
        ``center.s``: the line is sampled twice per node, projected onto
        the centerline and interpolated linearly.
    """
    n = len(alpha)
    pts = ref + alpha[:, None] * nrm
    line = CubicSpline(
        np.arange(n + 1) * h, np.vstack([pts, pts[:1]]), bc_type="periodic", axis=0
    )
    n_dense = 2 * len(center.s)
    s_dense = np.arange(n_dense) * (center.length / n_dense)
    s_proj, d_proj = center.project(line(s_dense), s_hint=s_dense, window=max(4.0 * h, 1.0))
    s_proj = np.mod(s_proj, center.length)
    order = np.argsort(s_proj)
    s_proj, d_proj = s_proj[order], d_proj[order]
    s_ext = np.concatenate([s_proj[-1:] - center.length, s_proj, s_proj[:1] + center.length])
    d_ext = np.concatenate([d_proj[-1:], d_proj, d_proj[:1]])
    return np.interp(center.s, s_ext, d_ext)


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
        for _ in range(30):
            uf = forward_lap(u0)
            change = abs(math.sqrt(uf[-1]) - math.sqrt(u0))
            u0 = uf[-1]
            if change <= 1e-9:
                break
        uf = forward_lap(u0)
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
        for _ in range(30):
            ub = backward_lap(u_end)
            change = abs(math.sqrt(ub[0]) - math.sqrt(u_end))
            u_end = ub[0]
            if change <= 1e-9:
                break
        ub = backward_lap(u_end)
        ub[-1] = ub[0]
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
    kind: str = "mincurv",
    friction_scale: float = 1.0,
    margin: float = 0.1,
    spacing: float = 0.1,
    iterations: int = 30,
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
        Largest number of re-linearised quadratic programs of the
        minimum-curvature line (see :func:`min_curvature_offsets`).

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
        alpha = min_curvature_offsets(
            track, margin, iterations, vehicle_width=vehicle.width
        )
        points = center.to_cartesian(center.s, alpha)
    else:
        points = center.xy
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
