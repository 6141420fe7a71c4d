"""The velocity profile of a path: the paper's reference velocity profile (RVP).

The fastest speed over arc length that a point mass with the car's drive,
brake and drag limits can follow under a friction ellipse
(:func:`velocity_profile`); its lap time at full grip is the "vehicle
limits" row of the paper's Table II.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from vpbo._config import Range, check_value
from vpbo.errors import ConfigError
from vpbo.vehicle import VehicleParams

_SEAM_TOL = 1e-9
"""Change of the seam speed [m/s] between laps below which a closed pass has converged."""
_SEAM_LAPS = 30
"""Largest number of laps of each pass of a closed velocity profile."""


def _brake_node(w_next: float, u_cap: float, ds: float, b_t: float | Callable[[float], float], k_abs: float,
                a_lat: float, c_drag: float) -> float:
    """Largest squared speed ``u <= u_cap`` from which braking reaches ``w_next``.

    Solves ``u = w_next + 2 ds B(u)`` with ``B(u) = b_t sqrt(1 - (u k /
    a_lat)^2) + c_drag u``, the deceleration available at squared speed
    ``u`` and curvature ``k``; the residual is concave in ``u``, so the
    feasible set is an interval starting at ``w_next``. ``b_t`` may be a
    function of ``u`` that does not grow with it (the residual then still
    falls with ``u``).
    """

    def resid(u: float) -> float:
        r = min(u * k_abs / a_lat, 1.0)
        b = b_t(u) if callable(b_t) else b_t
        return w_next + 2.0 * ds * (b * math.sqrt(1.0 - r * r) + c_drag * u) - u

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
    driving and ``min(brake_max, a_lat)`` when braking (``brake_max``
    lowered at speed to :meth:`~vpbo.vehicle.VehicleParams.brake_limit` for
    a car with ``stable_braking``), both scaled by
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
        if v_start is not None:
            check_value(v_start, Range(0.0), "v_start [m/s]")
        v0 = 0.0 if v_start is None else float(v_start)

    a_lat = friction_scale * vehicle.a_lat_max
    c_drag = vehicle.drag / vehicle.mass
    b_t: float | Callable[[float], float] = min(vehicle.brake_max, a_lat)
    if vehicle.stable_braking:
        def b_t(u: float) -> float:
            return min(vehicle.brake_limit(math.sqrt(max(u, 0.0))), a_lat)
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


def node_times(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Time at each node from node 0, constant acceleration per segment.

    Parameters
    ----------
    s
        (M,) strictly increasing arc length of the nodes [m].
    v
        (M,) speed at the nodes [m/s].

    Returns
    -------
    numpy.ndarray
        (M,) time [s], 0 at node 0.
    """
    ds = np.diff(s)
    avg = np.maximum(0.5 * (v[1:] + v[:-1]), 1e-12)
    return np.concatenate([[0.0], np.cumsum(ds / avg)])
