"""Dynamic single-track simulator: the high-fidelity plant.

The car is a rigid single-track ("bicycle") body with Pacejka Magic-Formula
lateral tyre forces, a speed servo with speed-dependent drive limit, a
steering servo with lag and rate limit, command latency and measurement
noise. It is driven by chassis commands (:class:`vpbo.control.Command`)
and integrated by fixed-step fourth-order Runge-Kutta on plain Python
floats, fast enough for hundreds of closed-loop laps in a tuning run.

Model
-----
State ``[x, y, psi, vx, vy, r, delta]``: CG position in the track frame [m],
yaw [rad] (continuous, not wrapped), body-frame longitudinal and lateral
velocity [m/s], yaw rate [rad/s] and the actual steering angle [rad].

* Steering servo: ``delta_dot = clip((delta_cmd - delta) / T_s, +-rate_max)``
  with ``delta_cmd`` clipped to ``+-steer_max``; a time constant shorter than
  the sub-step acts as one sub-step.
* Speed servo: the requested acceleration is
  ``a = clip((v_cmd - vx) / T_v, -brake_max, drive_accel_limit(vx))`` with
  ``v_cmd`` clipped to ``[0, v_max]`` (the car does not reverse). The tyres
  deliver ``m a`` split between the axles in proportion to their normal load
  (all-wheel drive and braking, as on the four-wheel-drive F1TENTH chassis
  that brakes through its motor), so both axles use the same share
  ``k = a / (mu d g)`` of their grip; ``|k|`` is capped at 1 (wheel spin or
  lock). The car's longitudinal grip is then ``mu g`` in both directions,
  the same g-g circle the reference-line velocity profile assumes.
  Aerodynamic drag ``drag * vx |vx|`` acts on the body.
* Normal loads: the static split, shifted by
  ``m a_x h_cg / L`` to the rear under the delivered acceleration ``a_x``
  when ``load_transfer`` is on.
* Lateral forces: ``F_y = mu d F_z sqrt(1 - k^2) sin(C atan(B a - E (B a -
  atan(B a))))`` per axle with slip angles ``a_f = delta - atan2(vy + l_f r,
  vx)`` and ``a_r = -atan2(vy - l_r r, vx)``. The factor ``sqrt(1 - k^2)``
  keeps every axle inside its friction ellipse,
  ``sqrt(F_x^2 + F_y^2) <= mu d F_z``.
* Body: ``m (vx' - vy r) = F_xr + F_xf cos(delta) - F_yf sin(delta) - drag
  vx |vx|``, ``m (vy' + vx r) = F_yr + F_xf sin(delta) + F_yf cos(delta)``,
  ``I_z r' = l_f (F_yf cos(delta) + F_xf sin(delta)) - l_r F_yr``, the front
  forces acting in the steered wheel's frame.
* Low speed: below ``blend_speed_high`` the derivatives of ``vx, vy, r``
  blend (smoothstep in the speed) into those of the kinematic bicycle model,
  which is used alone below ``blend_speed_low``. The kinematic part keeps
  ``vy = vx l_r tan(delta) / L`` and ``r = vx tan(delta) / L``, relaxing any
  deviation with a 0.05 s time constant, so standing starts are well
  defined and no slip angle is evaluated near zero speed.

Events end a step early: the footprint leaving the track (checked at least
every ``track_check_distance`` of travel and at the end of every step), a
spin (body slip or yaw rate beyond what the path allows) and non-finite
states.

Model mismatch for robustness studies scales the friction, the mass (the
motor and brake forces and the speed servo's force gain stay those of the
nominal car), the yaw inertia, and the tyre stiffness factors ``B``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from vpbo._config import from_mapping
from vpbo.control import Command, Observation
from vpbo.errors import ConfigError
from vpbo.vehicle import G, VehicleParams

if TYPE_CHECKING:
    from vpbo.track import Track

STATE_NAMES: tuple[str, ...] = ("x", "y", "psi", "vx", "vy", "r", "delta")
"""Names of the entries of the state vector, in order."""

EventKind = Literal["off_track", "spin", "non_finite"]

_KINEMATIC_RELAX = 0.05
"""Time constant [s] pulling vy and r to the kinematic values at low speed."""

_RK4_STABLE = 2.5
"""Largest ``h * lambda`` allowed for the fastest linear tyre mode (RK4's
stability limit on the negative real axis is about 2.785)."""

_Deriv = tuple[float, float, float, float, float, float, float]
_Rhs = Callable[[float, float, float, float, float, float, float], _Deriv]


@dataclass(frozen=True)
class SimConfig:
    """Settings of the simulator.

    Attributes
    ----------
    dt
        Largest Runge-Kutta sub-step [s]. A step of duration ``T`` is split
        into ``ceil(T / dt)`` equal sub-steps. When the tyre dynamics of the
        (scaled) vehicle are too stiff for ``dt`` the simulator uses a
        smaller sub-step (see :attr:`Simulator.substep`).
    latency
        Delay between a command and its effect [s]. Commands wait in a
        queue and take effect at the first sub-step boundary at or after
        their time of issue plus ``latency``.
    mu_scale, mass_scale, inertia_scale, stiffness_scale
        Model-mismatch factors [-] on the friction coefficient, the mass,
        the yaw inertia and the tyre stiffness factors ``b_f``, ``b_r``.
    noise_pos, noise_yaw, noise_speed
        Standard deviations of Gaussian measurement noise in
        :meth:`Simulator.observe` on ``x, y`` [m], ``psi`` [rad] and
        ``vx, vy`` [m/s].
    seed
        Seed of the measurement noise; the generator restarts at every reset.
    load_transfer
        Shift normal load between the axles under longitudinal acceleration.
    spin_slip_angle
        A spin is reported when the body slip ``|atan2(vy, vx)|`` exceeds
        this [rad] ...
    spin_min_speed
        ... at a speed above this [m/s] (both spin tests).
    spin_yaw_factor
        A spin is also reported when ``|r|`` exceeds this factor [-] times
        the largest yaw rate the path allows, ``min(v tan(steer_max) / L,
        a_lat_max / v)``.
    check_track
        Report the footprint leaving the track (needs a track).
    track_check_distance
        Largest distance travelled between two track checks [m]; the track
        is also checked at the end of every step.
    blend_speed_low, blend_speed_high
        Speeds [m/s] between which the model blends from kinematic to
        dynamic.
    """

    dt: float = 0.01
    latency: float = 0.0
    mu_scale: float = 1.0
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    stiffness_scale: float = 1.0
    noise_pos: float = 0.0
    noise_yaw: float = 0.0
    noise_speed: float = 0.0
    seed: int = 0
    load_transfer: bool = True
    spin_slip_angle: float = 0.6
    spin_min_speed: float = 1.0
    spin_yaw_factor: float = 3.0
    check_track: bool = True
    track_check_distance: float = 0.25
    blend_speed_low: float = 0.3
    blend_speed_high: float = 0.8

    def __post_init__(self) -> None:
        positive = (
            "dt", "mu_scale", "mass_scale", "inertia_scale", "stiffness_scale",
            "spin_slip_angle", "spin_yaw_factor", "track_check_distance",
            "blend_speed_high",
        )
        nonnegative = ("latency", "noise_pos", "noise_yaw", "noise_speed", "spin_min_speed",
                       "blend_speed_low")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("seed",):
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ConfigError(f"simulator setting seed: expected an integer, got {value!r}")
                continue
            if f.name in ("load_transfer", "check_track"):
                if not isinstance(value, bool):
                    raise ConfigError(
                        f"simulator setting {f.name}: expected true or false, got {value!r}"
                    )
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"simulator setting {f.name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise ConfigError(f"simulator setting {f.name}: must be finite, got {value}")
            if f.name in positive and value <= 0.0:
                raise ConfigError(f"simulator setting {f.name}: must be positive, got {value}")
            if f.name in nonnegative and value < 0.0:
                raise ConfigError(f"simulator setting {f.name}: must be >= 0, got {value}")
        if self.blend_speed_high <= self.blend_speed_low:
            raise ConfigError(
                "simulator settings blend_speed_low/blend_speed_high: need low < high, got "
                f"{self.blend_speed_low} and {self.blend_speed_high}"
            )

    @classmethod
    def from_mapping(cls, data: Any, source: str = "simulator") -> SimConfig:
        """Settings from a mapping of overrides on the defaults.

        Raises
        ------
        ConfigError
            For unknown keys, wrong types or invalid values, naming
            ``source`` and the key.
        """
        try:
            return from_mapping(cls, data, source)
        except ConfigError as exc:
            text = str(exc)
            if text.startswith(f"{source}:"):
                raise
            raise ConfigError(f"{source}: {text.removeprefix('simulator setting ')}") from None


@dataclass(frozen=True)
class CarState:
    """State of the simulated car at one instant.

    Attributes
    ----------
    t
        Time since the last reset [s].
    x, y
        Position of the centre of gravity [m].
    psi
        Yaw angle [rad], continuous (not wrapped to a 2 pi interval).
    vx, vy
        Body-frame longitudinal and lateral velocity of the CG [m/s].
    r
        Yaw rate [rad/s].
    delta
        Actual steering angle [rad].
    """

    t: float
    x: float
    y: float
    psi: float
    vx: float
    vy: float
    r: float
    delta: float

    @property
    def speed(self) -> float:
        """Speed of the CG, ``hypot(vx, vy)`` [m/s]."""
        return math.hypot(self.vx, self.vy)

    @property
    def slip_angle(self) -> float:
        """Body slip angle ``atan2(vy, vx)`` [rad]; 0 at standstill."""
        return math.atan2(self.vy, self.vx)

    def rear_axle_position(self, l_r: float) -> tuple[float, float]:
        """Position of the rear-axle centre [m], ``l_r`` [m] behind the CG."""
        return self.x - l_r * math.cos(self.psi), self.y - l_r * math.sin(self.psi)

    def as_array(self) -> np.ndarray:
        """The state vector ``[x, y, psi, vx, vy, r, delta]``, shape (7,)."""
        return np.array([self.x, self.y, self.psi, self.vx, self.vy, self.r, self.delta])

    @classmethod
    def from_array(cls, t: float, state: np.ndarray) -> CarState:
        """Build from time [s] and a state vector of shape (7,)."""
        v = np.asarray(state, dtype=float).reshape(-1)
        if v.shape != (7,):
            raise ConfigError(f"state vector must have 7 entries, got {v.size}")
        return cls(float(t), *(float(a) for a in v))


@dataclass(frozen=True)
class SimEvent:
    """Something that ends a run.

    Attributes
    ----------
    t
        Time of detection [s].
    kind
        ``"off_track"``, ``"spin"`` or ``"non_finite"``.
    message
        Human-readable reason with the relevant numbers.
    """

    t: float
    kind: EventKind
    message: str


@dataclass(frozen=True)
class StepResult:
    """Outcome of :meth:`Simulator.step`.

    Attributes
    ----------
    state
        State at the end of the step, or at the event.
    event
        The first event detected in the step, else ``None``.
    """

    state: CarState
    event: SimEvent | None = None


def scaled_vehicle(vehicle: VehicleParams, config: SimConfig) -> VehicleParams:
    """The vehicle the plant simulates, after the model-mismatch factors.

    ``mu`` is scaled by ``mu_scale``, ``mass`` by ``mass_scale``,
    ``inertia_z`` by ``inertia_scale`` and ``b_f``, ``b_r`` by
    ``stiffness_scale``. A heavier car keeps the nominal motor, brake and
    speed-servo forces: ``accel_max`` and ``brake_max`` are divided and
    ``speed_time_constant`` multiplied by ``mass_scale``.
    """
    ms = config.mass_scale
    return replace(
        vehicle,
        mu=vehicle.mu * config.mu_scale,
        mass=vehicle.mass * ms,
        inertia_z=vehicle.inertia_z * config.inertia_scale,
        b_f=vehicle.b_f * config.stiffness_scale,
        b_r=vehicle.b_r * config.stiffness_scale,
        accel_max=vehicle.accel_max / ms,
        brake_max=vehicle.brake_max / ms,
        speed_time_constant=vehicle.speed_time_constant * ms,
    )


def _build_rhs(
    vp: VehicleParams,
    load_transfer: bool,
    blend_low: float,
    blend_high: float,
    steer_lag_floor: float,
) -> _Rhs:
    """Right-hand side ``f(psi, vx, vy, r, delta, v_cmd, delta_cmd)`` on floats.

    ``v_cmd`` and ``delta_cmd`` must already be clipped to the actuator
    ranges. Returns the derivatives of ``(x, y, psi, vx, vy, r, delta)``.
    """
    sin, cos, tan, sqrt = math.sin, math.cos, math.tan, math.sqrt
    atan, atan2 = math.atan, math.atan2
    m = vp.mass
    inv_m = 1.0 / m
    inv_iz = 1.0 / vp.inertia_z
    lf, lr = vp.l_f, vp.l_r
    wb = lf + lr
    inv_wb = 1.0 / wb
    lr_wb = lr / wb
    fzf0 = m * G * lr / wb
    fzr0 = m * G * lf / wb
    lt = m * vp.h_cg / wb if load_transfer else 0.0
    muf = vp.mu * vp.d_f
    mur = vp.mu * vp.d_r
    inv_gf = 1.0 / (muf * G)
    inv_gr = 1.0 / (mur * G)
    bf, cf, ef = vp.b_f, vp.c_f, vp.e_f
    br, cr, er = vp.b_r, vp.c_r, vp.e_r
    tau_s = max(vp.steer_time_constant, steer_lag_floor)
    inv_tau_s = 1.0 / tau_s if tau_s > 0.0 else 1e12
    rate = vp.steer_rate_max
    inv_tau_v = 1.0 / vp.speed_time_constant
    a0 = vp.accel_max
    a0_v0 = vp.accel_max / vp.accel_zero_speed
    brake = vp.brake_max
    kd = vp.drag * inv_m
    lo2, hi2 = blend_low * blend_low, blend_high * blend_high
    inv_band = 1.0 / (blend_high - blend_low)
    inv_relax = 1.0 / _KINEMATIC_RELAX

    def rhs(
        psi: float, vx: float, vy: float, r: float, delta: float, vc: float, dc: float
    ) -> _Deriv:
        dd = (dc - delta) * inv_tau_s
        if dd > rate:
            dd = rate
        elif dd < -rate:
            dd = -rate
        a = (vc - vx) * inv_tau_v
        lim = a0 - a0_v0 * vx
        if lim > a0:
            lim = a0
        elif lim < 0.0:
            lim = 0.0
        if a > lim:
            a = lim
        elif a < -brake:
            a = -brake
        kf = a * inv_gf
        if kf > 1.0:
            kf = 1.0
        elif kf < -1.0:
            kf = -1.0
        kr = a * inv_gr
        if kr > 1.0:
            kr = 1.0
        elif kr < -1.0:
            kr = -1.0
        dz = lt * (kf * muf * fzf0 + kr * mur * fzr0) * inv_m
        fzf = fzf0 - dz
        fzr = fzr0 + dz
        if fzf < 0.0:
            fzf = 0.0
        if fzr < 0.0:
            fzr = 0.0
        fxf = kf * muf * fzf
        fxr = kr * mur * fzr
        drag = kd * vx * abs(vx)
        c = cos(psi)
        s = sin(psi)
        xd = vx * c - vy * s
        yd = vx * s + vy * c
        sp2 = vx * vx + vy * vy
        if sp2 >= hi2:
            w = 1.0
        elif sp2 <= lo2:
            w = 0.0
        else:
            u = (sqrt(sp2) - blend_low) * inv_band
            w = u * u * (3.0 - 2.0 * u)
        if w != 0.0:
            z = bf * (delta - atan2(vy + lf * r, vx))
            fyf = muf * fzf * sqrt(1.0 - kf * kf) * sin(cf * atan(z - ef * (z - atan(z))))
            z = -br * atan2(vy - lr * r, vx)
            fyr = mur * fzr * sqrt(1.0 - kr * kr) * sin(cr * atan(z - er * (z - atan(z))))
            cd = cos(delta)
            sd = sin(delta)
            ffx = fxf * cd - fyf * sd
            ffy = fxf * sd + fyf * cd
            vxd = (ffx + fxr) * inv_m - drag + vy * r
            vyd = (ffy + fyr) * inv_m - vx * r
            rd = (lf * ffy - lr * fyr) * inv_iz
            if w == 1.0:
                return xd, yd, r, vxd, vyd, rd, dd
        td = tan(delta)
        vxk = (fxf + fxr) * inv_m - drag
        q = (vxk * td + vx * dd * (1.0 + td * td)) * inv_wb
        vyk = lr * q + (lr_wb * td * vx - vy) * inv_relax
        rk = q + (inv_wb * td * vx - r) * inv_relax
        if w == 0.0:
            return xd, yd, r, vxk, vyk, rk, dd
        wk = 1.0 - w
        return xd, yd, r, w * vxd + wk * vxk, w * vyd + wk * vyk, w * rd + wk * rk, dd

    return rhs


def _stable_substep(vp: VehicleParams, config: SimConfig) -> float:
    """Largest RK4 sub-step [s] stable for the linear lateral tyre dynamics.

    The lateral/yaw modes of the linear single-track model decay at rates
    ``lambda_i / v`` with ``lambda_i`` the eigenvalues of
    ``diag(1/m, 1/I_z) S``, ``S = [[C_f + C_r, l_f C_f - l_r C_r],
    [l_f C_f - l_r C_r, l_f^2 C_f + l_r^2 C_r]]``, for the axle cornering
    stiffnesses under every longitudinal acceleration the servo can ask for
    (load transfer and friction-ellipse derating included). Blended with the
    kinematic relaxation by ``w(v)``, they are fastest between the blend
    speeds.
    """
    wb = vp.wheelbase
    fzf0, fzr0 = vp.axle_loads()
    muf, mur = vp.mu * vp.d_f, vp.mu * vp.d_r
    lt = vp.mass * vp.h_cg / wb if config.load_transfer else 0.0
    lam = 0.0
    for a in np.linspace(-vp.brake_max, vp.accel_max, 161):
        kf = min(max(a / (muf * G), -1.0), 1.0)
        kr = min(max(a / (mur * G), -1.0), 1.0)
        dz = lt * (kf * muf * fzf0 + kr * mur * fzr0) / vp.mass
        c_f = vp.b_f * vp.c_f * muf * max(fzf0 - dz, 0.0) * math.sqrt(1.0 - kf * kf)
        c_r = vp.b_r * vp.c_r * mur * max(fzr0 + dz, 0.0) * math.sqrt(1.0 - kr * kr)
        off = vp.l_f * c_f - vp.l_r * c_r
        mat = np.array(
            [
                [(c_f + c_r) / vp.mass, off / vp.mass],
                [off / vp.inertia_z, (vp.l_f**2 * c_f + vp.l_r**2 * c_r) / vp.inertia_z],
            ]
        )
        lam = max(lam, float(np.max(np.abs(np.linalg.eigvals(mat)))))
    v = np.linspace(config.blend_speed_low, config.blend_speed_high, 201)
    u = (v - config.blend_speed_low) / (config.blend_speed_high - config.blend_speed_low)
    w = u * u * (3.0 - 2.0 * u)
    fastest = float(np.max(w * lam / v + (1.0 - w) / _KINEMATIC_RELAX))
    return _RK4_STABLE / fastest


def _clip_command(vp: VehicleParams, v: float, delta: float) -> tuple[float, float]:
    vc = min(max(v, 0.0), vp.v_max)
    dc = min(max(delta, -vp.steer_max), vp.steer_max)
    return vc, dc


def dynamic_rhs(
    state: np.ndarray,
    command: np.ndarray,
    vehicle: VehicleParams,
    *,
    load_transfer: bool = True,
    blend_speeds: tuple[float, float] = (0.3, 0.8),
    steer_lag_floor: float = 0.0,
) -> np.ndarray:
    """NumPy evaluation of the plant's state derivative.

    Parameters
    ----------
    state
        States ``[x, y, psi, vx, vy, r, delta]``, shape ``(..., 7)``.
    command
        Commands ``[v_cmd, delta_cmd]`` [m/s, rad], shape ``(..., 2)``,
        broadcast against ``state``; clipped to ``[0, v_max]`` and
        ``+-steer_max`` like the simulator does.
    vehicle
        Parameters of the simulated car (after any mismatch scaling).
    load_transfer
        Include the longitudinal load transfer.
    blend_speeds
        Speeds [m/s] between which the kinematic and dynamic models blend.
    steer_lag_floor
        Lower bound on the steering time constant [s] (the simulator uses
        its sub-step); with a zero time constant the servo is a pure rate
        limit.

    Returns
    -------
    numpy.ndarray
        State derivatives, shape ``(..., 7)``.
    """
    x = np.asarray(state, dtype=float)
    u = np.asarray(command, dtype=float)
    if x.shape[-1:] != (7,) or u.shape[-1:] != (2,):
        raise ConfigError(
            f"state must have shape (..., 7) and command (..., 2), got {x.shape} and {u.shape}"
        )
    shape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    xs = np.broadcast_to(x, (*shape, 7)).reshape(-1, 7)
    us = np.broadcast_to(u, (*shape, 2)).reshape(-1, 2)
    lo, hi = float(blend_speeds[0]), float(blend_speeds[1])
    if not (0.0 <= lo < hi):
        raise ConfigError(f"blend_speeds must satisfy 0 <= low < high, got {blend_speeds}")
    rhs = _build_rhs(vehicle, load_transfer, lo, hi, steer_lag_floor)
    out = np.empty_like(xs)
    for i, (row, cmd) in enumerate(zip(xs.tolist(), us.tolist(), strict=True)):
        vc, dc = _clip_command(vehicle, cmd[0], cmd[1])
        out[i] = rhs(row[2], row[3], row[4], row[5], row[6], vc, dc)
    return out.reshape(*shape, 7)


class _TrackIndex:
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
        return d + ext <= self.wl_min[i] and d - ext >= -self.wr_min[i]


class Simulator:
    """The dynamic single-track plant, stepped one control period at a time.

    Parameters
    ----------
    vehicle
        Nominal vehicle parameters (what the controller believes).
    track
        Track for the off-track test and :meth:`reset_on_track`; ``None``
        simulates an open area.
    config
        Simulator settings, including the model-mismatch factors.

    Notes
    -----
    A fresh simulator stands still at the start of the track (``s = 0``,
    on the centerline) or at the origin heading along +x without a track.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        track: Track | None = None,
        config: SimConfig = SimConfig(),  # noqa: B008
    ) -> None:
        if not isinstance(vehicle, VehicleParams):
            raise ConfigError(f"vehicle must be VehicleParams, got {type(vehicle).__name__}")
        if not isinstance(config, SimConfig):
            raise ConfigError(f"config must be SimConfig, got {type(config).__name__}")
        self._vehicle = vehicle
        self._track = track
        self._config = config
        self._eff = scaled_vehicle(vehicle, config)
        self._substep = min(config.dt, _stable_substep(self._eff, config))
        rhs = _build_rhs(
            self._eff, config.load_transfer, config.blend_speed_low, config.blend_speed_high,
            config.dt,
        )
        self._rhs = rhs
        self._queue: deque[tuple[float, float, float]] = deque()
        self._active = (0.0, 0.0)
        self._rng = np.random.default_rng(config.seed)
        self._t = 0.0
        self._x = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._s_hint: float | None = None
        self._seg = 0
        self._index = (
            _TrackIndex(track, self._eff.length, self._eff.width) if track is not None else None
        )
        self._travel = 0.0
        ev = self._eff
        self._tan_steer_l = math.tan(ev.steer_max) / ev.wheelbase
        self._a_lat = ev.a_lat_max
        if track is not None:
            self.reset_on_track()
        else:
            self.reset(0.0, 0.0, 0.0)

    # ------------------------------------------------------------ properties
    @property
    def state(self) -> CarState:
        """The current state."""
        return CarState(self._t, *self._x)

    @property
    def vehicle(self) -> VehicleParams:
        """The nominal vehicle parameters."""
        return self._vehicle

    @property
    def effective_vehicle(self) -> VehicleParams:
        """The simulated vehicle after the model-mismatch factors (see
        :func:`scaled_vehicle`)."""
        return self._eff

    @property
    def track(self) -> Track | None:
        """The track, or ``None``."""
        return self._track

    @property
    def config(self) -> SimConfig:
        """The simulator settings."""
        return self._config

    @property
    def substep(self) -> float:
        """Largest sub-step actually used [s]: ``config.dt`` unless the tyre
        dynamics need a smaller one for RK4 stability."""
        return self._substep

    @property
    def track_s(self) -> float | None:
        """Arc length of the CG's projection at the last track check [m], in
        ``[0, track.length)``; ``None`` without a track."""
        return self._s_hint

    # ------------------------------------------------------------ resets
    def reset(self, x: float, y: float, psi: float, v: float = 0.0) -> CarState:
        """Place the car and clear the actuators, the command queue and time.

        Parameters
        ----------
        x, y
            CG position [m].
        psi
            Yaw [rad].
        v
            Initial forward speed [m/s], ``>= 0``; the speed servo holds it
            until the first command takes effect.

        Returns
        -------
        CarState
            The new state, at ``t = 0``.
        """
        vals = [float(x), float(y), float(psi), float(v)]
        if not all(math.isfinite(a) for a in vals):
            raise ConfigError(f"reset pose must be finite, got x={x}, y={y}, psi={psi}, v={v}")
        if vals[3] < 0.0:
            raise ConfigError(f"reset speed must be >= 0, got {v}")
        self._x = (vals[0], vals[1], vals[2], vals[3], 0.0, 0.0, 0.0)
        self._t = 0.0
        self._queue.clear()
        self._active = _clip_command(self._eff, vals[3], 0.0)
        self._rng = np.random.default_rng(self._config.seed)
        self._travel = 0.0
        self._s_hint = None
        if self._track is not None and self._index is not None:
            s, _ = self._track.project(np.array([vals[0], vals[1]]))
            self._s_hint = float(s)
            self._seg = self._index.index_of(self._s_hint)
        return self.state

    def reset_on_track(self, s: float = 0.0, d: float = 0.0, v: float = 0.0) -> CarState:
        """Place the car on the track, heading along the centerline tangent.

        Parameters
        ----------
        s
            Arc length along the centerline [m] (wrapped).
        d
            Lateral offset of the CG, positive to the left [m].
        v
            Initial forward speed [m/s].
        """
        if self._track is None:
            raise ConfigError("reset_on_track needs a simulator with a track")
        if not (math.isfinite(s) and math.isfinite(d)):
            raise ConfigError(f"reset position must be finite, got s={s}, d={d}")
        c = self._track.centerline
        p = np.asarray(c.position(s), dtype=float).reshape(2)
        n = np.asarray(c.normal(s), dtype=float).reshape(2)
        psi = float(np.asarray(c.heading(s)).reshape(()))
        return self.reset(float(p[0] + d * n[0]), float(p[1] + d * n[1]), psi, v)

    # ------------------------------------------------------------ stepping
    def step(self, command: Command, duration: float) -> StepResult:
        """Integrate for ``duration`` seconds holding ``command``.

        Parameters
        ----------
        command
            Commanded speed [m/s] (clipped to ``[0, v_max]``) and steering
            angle [rad] (clipped to ``+-steer_max``), issued now and applied
            after the configured latency.
        duration
            Length of the step [s], split into ``ceil(duration / substep)``
            equal RK4 sub-steps.

        Returns
        -------
        StepResult
            The state at the end of the step, or at the first event (the
            integration stops there).

        Raises
        ------
        ConfigError
            For a non-finite command or a non-positive duration.
        """
        v_raw, d_raw = float(command.v), float(command.delta)
        if not (math.isfinite(v_raw) and math.isfinite(d_raw)):
            raise ConfigError(f"command must be finite, got v={command.v}, delta={command.delta}")
        duration = float(duration)
        if not (math.isfinite(duration) and duration > 0.0):
            raise ConfigError(f"step duration must be positive and finite, got {duration}")
        cfg = self._config
        n = max(1, math.ceil(duration / self._substep - 1e-9))
        h = duration / n
        hh = 0.5 * h
        h6 = h / 6.0
        t0 = self._t
        queue = self._queue
        cmd = _clip_command(self._eff, v_raw, d_raw)
        if cfg.latency > 0.0:
            queue.append((t0 + cfg.latency, cmd[0], cmd[1]))
        else:
            queue.clear()
            self._active = cmd
        vc, dc = self._active
        rhs = self._rhs
        isfinite = math.isfinite
        steer_max = self._eff.steer_max
        spin_check = cfg.spin_min_speed * cfg.spin_min_speed
        check_track = cfg.check_track and self._track is not None
        check_dist = cfg.track_check_distance
        eps = 1e-3 * h
        x, y, psi, vx, vy, r, d = self._x
        travel = self._travel
        for i in range(n):
            t = t0 + i * h
            while queue and queue[0][0] <= t + eps:
                _, vc, dc = queue.popleft()
            a1, b1, c1, d1, e1, f1, g1 = rhs(psi, vx, vy, r, d, vc, dc)
            a2, b2, c2, d2, e2, f2, g2 = rhs(
                psi + hh * c1, vx + hh * d1, vy + hh * e1, r + hh * f1, d + hh * g1, vc, dc
            )
            a3, b3, c3, d3, e3, f3, g3 = rhs(
                psi + hh * c2, vx + hh * d2, vy + hh * e2, r + hh * f2, d + hh * g2, vc, dc
            )
            a4, b4, c4, d4, e4, f4, g4 = rhs(
                psi + h * c3, vx + h * d3, vy + h * e3, r + h * f3, d + h * g3, vc, dc
            )
            nx = x + h6 * (a1 + 2.0 * (a2 + a3) + a4)
            ny = y + h6 * (b1 + 2.0 * (b2 + b3) + b4)
            npsi = psi + h6 * (c1 + 2.0 * (c2 + c3) + c4)
            nvx = vx + h6 * (d1 + 2.0 * (d2 + d3) + d4)
            nvy = vy + h6 * (e1 + 2.0 * (e2 + e3) + e4)
            nr = r + h6 * (f1 + 2.0 * (f2 + f3) + f4)
            nd = d + h6 * (g1 + 2.0 * (g2 + g3) + g4)
            t_end = t0 + (i + 1) * h if i < n - 1 else t0 + duration
            if not (
                isfinite(nx) and isfinite(ny) and isfinite(npsi) and isfinite(nvx)
                and isfinite(nvy) and isfinite(nr) and isfinite(nd)
            ):
                self._store(t, (x, y, psi, vx, vy, r, d), vc, dc, travel)
                new = (nx, ny, npsi, nvx, nvy, nr, nd)
                bad = [nm for nm, val in zip(STATE_NAMES, new, strict=True) if not isfinite(val)]
                ev = SimEvent(t_end, "non_finite", f"state became non-finite ({', '.join(bad)}) "
                              f"at t={t_end:.3f} s; the state reported is the last finite one")
                return StepResult(self.state, ev)
            if nd > steer_max:
                nd = steer_max
            elif nd < -steer_max:
                nd = -steer_max
            x, y, psi, vx, vy, r, d = nx, ny, npsi, nvx, nvy, nr, nd
            sp2 = vx * vx + vy * vy
            if sp2 > spin_check:
                msg = self._spin_reason(vx, vy, r, math.sqrt(sp2))
                if msg is not None:
                    self._store(t_end, (x, y, psi, vx, vy, r, d), vc, dc, 0.0)
                    return StepResult(self.state, SimEvent(t_end, "spin", msg))
            if check_track:
                travel += math.sqrt(sp2) * h
                if travel >= check_dist or i == n - 1:
                    travel = 0.0
                    msg = self._off_track_reason(x, y, psi)
                    if msg is not None:
                        self._store(t_end, (x, y, psi, vx, vy, r, d), vc, dc, 0.0)
                        return StepResult(
                            self.state, SimEvent(t_end, "off_track", f"{msg} at t={t_end:.3f} s")
                        )
        self._store(t0 + duration, (x, y, psi, vx, vy, r, d), vc, dc, travel)
        return StepResult(self.state, None)

    def _store(
        self, t: float, x: tuple[float, ...], vc: float, dc: float, travel: float
    ) -> None:
        self._t = t
        self._x = x  # type: ignore[assignment]
        self._active = (vc, dc)
        self._travel = travel

    def _spin_reason(self, vx: float, vy: float, r: float, speed: float) -> str | None:
        cfg = self._config
        slip = math.atan2(vy, vx)
        if abs(slip) > cfg.spin_slip_angle:
            return (
                f"spin: body slip {slip:+.2f} rad exceeds {cfg.spin_slip_angle:.2f} rad "
                f"at {speed:.2f} m/s"
            )
        r_path = min(speed * self._tan_steer_l, self._a_lat / speed)
        if abs(r) > cfg.spin_yaw_factor * r_path:
            return (
                f"spin: yaw rate {r:+.2f} rad/s exceeds {cfg.spin_yaw_factor:g} x the "
                f"{r_path:.2f} rad/s the path allows at {speed:.2f} m/s"
            )
        return None

    def _off_track_reason(self, x: float, y: float, psi: float) -> str | None:
        track, index = self._track, self._index
        assert track is not None and index is not None
        seg, s, d = index.locate(x, y, self._seg)
        self._seg = seg
        self._s_hint = s
        if index.surely_inside(seg, d, psi):
            return None
        vp = self._eff
        if track.footprint_inside(x, y, psi, vp.length, vp.width, s_hint=s):
            return None
        return f"off track: footprint left the track at s={s:.2f} m (CG offset d={d:+.2f} m)"

    # ------------------------------------------------------------ sensing
    def observe(self) -> Observation:
        """What the controller measures now.

        Returns
        -------
        Observation
            The current state, with seeded Gaussian noise on ``x, y, psi,
            vx, vy`` when the config asks for it.
        """
        t, (x, y, psi, vx, vy, r, d) = self._t, self._x
        cfg = self._config
        if cfg.noise_pos > 0.0 or cfg.noise_yaw > 0.0 or cfg.noise_speed > 0.0:
            z = self._rng.standard_normal(5)
            x += cfg.noise_pos * float(z[0])
            y += cfg.noise_pos * float(z[1])
            psi += cfg.noise_yaw * float(z[2])
            vx += cfg.noise_speed * float(z[3])
            vy += cfg.noise_speed * float(z[4])
        return Observation(t=t, x=x, y=y, psi=psi, vx=vx, vy=vy, yaw_rate=r, delta=d)
