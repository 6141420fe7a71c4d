"""The minimum-curvature line of a track (Heilmeier et al., 2020).

The reference line of VPMPCC is the closed path through the track that
minimises the sum of squared curvature, found as a sequence of
bound-constrained quadratic programs over the lateral offsets of the
centerline: :func:`min_curvature_offsets`, and :func:`min_curvature_line`
for the line itself.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from scipy.linalg import circulant
from scipy.ndimage import maximum_filter1d

from vpbo._config import Integer, Range, check_value
from vpbo.errors import TrackError, show
from vpbo.geometry.curve import ClosedCurve
from vpbo.vehicle import VehicleParams

if TYPE_CHECKING:
    from vpbo.track.model import Track

QP_SPACING = 0.5
"""Default station spacing of the minimum-curvature QPs [m]."""
QP_REGULARIZATION = 1e-6
"""Default relative weight of the offset penalty in the minimum-curvature QPs [-]."""
_BOUND_BUFFER = 1e-3
"""Distance [m] by which the station bounds start inside the true bounds."""
_BOUND_TOL = 1e-4
"""Overshoot of a bound [m] by the interpolated line tolerated without re-solving."""
_BOUND_SHRINK = 1.5
"""Factor on the overshoot by which the station bounds are tightened [-]."""
_BOUND_REFINEMENTS = 5
"""Largest number of re-solves with tightened station bounds."""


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
    return np.asarray(circulant(col), dtype=float)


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
            f"track {show(corridor.track.name)}: the minimum-curvature QP failed "
            f"({solver.stats().get('return_status', 'unknown status')})"
        )
    return np.asarray(r + np.clip(alpha, lb, ub)[:, None] * nrm, dtype=float)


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
    return np.asarray(np.interp(center.s, s_ext, d_ext), dtype=float)


def min_curvature_offsets(
    track: Track,
    margin: float,
    iterations: int = 3,
    *,
    vehicle_width: float = VehicleParams().width,
    qp_spacing: float = QP_SPACING,
    regularization: float = QP_REGULARIZATION,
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
    _, offsets = min_curvature_line(
        track, margin, iterations, vehicle_width, qp_spacing, regularization
    )
    return offsets


def min_curvature_line(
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
    check_value(margin, Range(0.0), "margin [m]")
    check_value(vehicle_width, Range(0.0), "vehicle_width [m]")
    check_value(iterations, Integer(1), "iterations")
    check_value(qp_spacing, Range(0.0, closed="neither"), "qp_spacing [m]")
    check_value(regularization, Range(0.0), "regularization")
    center = track.centerline
    clear = 0.5 * vehicle_width + margin
    lb_fine = -np.asarray(track.w_right, dtype=float) + clear
    ub_fine = np.asarray(track.w_left, dtype=float) - clear
    narrow = np.flatnonzero(lb_fine > ub_fine)
    if narrow.size:
        i = int(narrow[0])
        raise TrackError(
            f"track {show(track.name)} is too narrow for the car at s = {center.s[i]:.2f} m: "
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
