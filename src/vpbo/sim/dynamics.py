"""Plant dynamics of the simulator: tyres, servos, the right-hand side and its RK4 step size.

The car is a rigid single-track ("bicycle") body, driven by chassis
commands (:class:`vpbo.control.Command`); :mod:`vpbo.sim.simulator`
integrates :func:`build_rhs` by fixed-step fourth-order Runge-Kutta on
plain Python floats, with a sub-step no larger than :func:`stable_substep`.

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
  ``sqrt(F_x^2 + F_y^2) <= mu d F_z``. With ``tyre_model = "linear"`` the
  body follows the F1TENTH gym's single-track model (CommonRoad's, in the
  speed ``V`` and the slip angle ``beta`` of the CG): ``V' = a`` (the drive
  and brake act along the velocity at the CG and exert no yaw moment),
  ``F_yf = mu c_sf F_zf (delta - beta - l_f r / V)``, ``F_yr = mu c_sr F_zr
  (l_r r / V - beta)`` (unsaturated, small-angle slips),
  ``beta' = (F_yf + F_yr) / (m V) - r``, ``I_z r' = l_f F_yf - l_r F_yr``,
  with the loads shifted as in the gym (``F_zf = m (g l_r - a h) / L``);
  the speed servo and the drive limit act on ``V``. Under braking harder
  than about 1.6 m/s^2 this car oversteers (its rear keeps 55 % of its load
  at ``-a_max``): above its critical speed it spins, in the gym as here.
* Drive limit: :meth:`~vpbo.vehicle.VehicleParams.drive_accel_limit`
  (linear fall-off, or the gym's ``a_max v_switch / v``); the speed servo
  brakes with ``brake_time_constant`` when it is set.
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

Model mismatch for robustness studies scales the friction, the mass (the
motor and brake forces and the speed servo's force gain stay those of the
nominal car), the yaw inertia, and the tyre stiffness factors ``B``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from vpbo.errors import ConfigError
from vpbo.sim.config import SimConfig
from vpbo.vehicle import G, VehicleParams

KINEMATIC_RELAX = 0.05
"""Time constant [s] pulling vy and r to the kinematic values at low speed."""

RK4_STABLE = 2.5
"""Largest ``h * lambda`` allowed for the fastest linear tyre mode (RK4's
stability limit on the negative real axis is about 2.785)."""

Deriv = tuple[float, float, float, float, float, float, float]
"""Derivatives of ``(x, y, psi, vx, vy, r, delta)``."""

Rhs = Callable[[float, float, float, float, float, float, float], Deriv]
"""A right-hand side ``f(psi, vx, vy, r, delta, v_cmd, delta_cmd)`` of :func:`build_rhs`."""


def scaled_vehicle(vehicle: VehicleParams, config: SimConfig) -> VehicleParams:
    """The vehicle the plant simulates, after the model-mismatch factors.

    ``mu`` is scaled by ``mu_scale``, ``mass`` by ``mass_scale``,
    ``inertia_z`` by ``inertia_scale`` and ``b_f``, ``b_r`` (``c_sf``,
    ``c_sr`` of linear tyres) by ``stiffness_scale``. A heavier car keeps the nominal motor, brake and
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
        c_sf=vehicle.c_sf * config.stiffness_scale,
        c_sr=vehicle.c_sr * config.stiffness_scale,
        accel_max=vehicle.accel_max / ms,
        brake_max=vehicle.brake_max / ms,
        speed_time_constant=vehicle.speed_time_constant * ms,
        brake_time_constant=vehicle.brake_time_constant * ms,
    )


def rhs_constants(
    vp: VehicleParams,
    load_transfer: bool,
    blend_low: float,
    blend_high: float,
    steer_lag_floor: float,
) -> dict[str, float]:
    """The numbers :func:`build_rhs`'s right-hand side is made of, by name.

    The derived constants (inverse mass, static axle loads, grip shares, servo gains, blend
    bounds, ...) are computed here once, so that the compiled step
    (:mod:`vpbo.sim.compiled`) multiplies by the very same floats. ``linear`` is 1.0 for the
    linear tyres and ``switch`` 1.0 for the gym's drive limit ``a_max v_switch / v``.
    """
    m = vp.mass
    inv_m = 1.0 / m
    lf, lr = vp.l_f, vp.l_r
    wb = lf + lr
    d_f, d_r = vp.grip_factors
    muf = vp.mu * d_f
    mur = vp.mu * d_r
    tau_s = max(vp.steer_time_constant, steer_lag_floor)
    v_switch = vp.accel_switch_speed
    return {
        "inv_m": inv_m,
        "inv_iz": 1.0 / vp.inertia_z,
        "lf": lf,
        "lr": lr,
        "inv_wb": 1.0 / wb,
        "lr_wb": lr / wb,
        "fzf0": m * G * lr / wb,
        "fzr0": m * G * lf / wb,
        "lt": m * vp.h_cg / wb if load_transfer else 0.0,
        "muf": muf,
        "mur": mur,
        "linear": 1.0 if vp.linear_tyres else 0.0,
        "csf": vp.mu * vp.c_sf,
        "csr": vp.mu * vp.c_sr,
        "inv_gf": 1.0 / (muf * G),
        "inv_gr": 1.0 / (mur * G),
        "bf": vp.b_f, "cf": vp.c_f, "ef": vp.e_f,
        "br": vp.b_r, "cr": vp.c_r, "er": vp.e_r,
        "inv_tau_s": 1.0 / tau_s if tau_s > 0.0 else 1e12,
        "rate": vp.steer_rate_max,
        "inv_tau_v": 1.0 / vp.speed_time_constant,
        "inv_tau_b": 1.0 / vp.brake_tau,
        "a0": vp.accel_max,
        "a0_v0": vp.accel_max / vp.accel_zero_speed,
        "switch": 1.0 if v_switch > 0.0 else 0.0,
        "v_switch": v_switch,
        "a0_vs": vp.accel_max * v_switch,
        "brake": vp.brake_max,
        "kd": vp.drag * inv_m,
        "blend_low": blend_low,
        "lo2": blend_low * blend_low,
        "hi2": blend_high * blend_high,
        "inv_band": 1.0 / (blend_high - blend_low),
        "inv_relax": 1.0 / KINEMATIC_RELAX,
    }


def build_rhs(
    vp: VehicleParams,
    load_transfer: bool,
    blend_low: float,
    blend_high: float,
    steer_lag_floor: float,
) -> Rhs:
    """Right-hand side ``f(psi, vx, vy, r, delta, v_cmd, delta_cmd)`` on floats.

    ``v_cmd`` and ``delta_cmd`` must already be clipped to the actuator
    ranges. Returns the derivatives of ``(x, y, psi, vx, vy, r, delta)``.
    """
    sin, cos, tan, sqrt = math.sin, math.cos, math.tan, math.sqrt
    atan, atan2 = math.atan, math.atan2
    k = rhs_constants(vp, load_transfer, blend_low, blend_high, steer_lag_floor)
    inv_m, inv_iz, lf, lr = k["inv_m"], k["inv_iz"], k["lf"], k["lr"]
    inv_wb, lr_wb, fzf0, fzr0, lt = k["inv_wb"], k["lr_wb"], k["fzf0"], k["fzr0"], k["lt"]
    muf, mur, linear, csf, csr = k["muf"], k["mur"], vp.linear_tyres, k["csf"], k["csr"]
    inv_gf, inv_gr = k["inv_gf"], k["inv_gr"]
    bf, cf, ef, br, cr, er = k["bf"], k["cf"], k["ef"], k["br"], k["cr"], k["er"]
    inv_tau_s, rate, inv_tau_v, inv_tau_b = k["inv_tau_s"], k["rate"], k["inv_tau_v"], k["inv_tau_b"]
    a0, a0_v0, v_switch, a0_vs, brake, kd = k["a0"], k["a0_v0"], k["v_switch"], k["a0_vs"], k["brake"], k["kd"]
    lo2, hi2, inv_band, inv_relax = k["lo2"], k["hi2"], k["inv_band"], k["inv_relax"]

    def rhs(
        psi: float, vx: float, vy: float, r: float, delta: float, vc: float, dc: float
    ) -> Deriv:
        dd = (dc - delta) * inv_tau_s
        if dd > rate:
            dd = rate
        elif dd < -rate:
            dd = -rate
        v_now = sqrt(vx * vx + vy * vy) if linear else vx  # the gym's servo and limit act on the speed V
        a = (vc - v_now) * (inv_tau_v if vc >= v_now else inv_tau_b)
        if v_switch > 0.0:
            lim = a0_vs / v_now if v_now > v_switch else a0
        else:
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
        if w != 0.0 and linear:
            # The gym's single-track model (CommonRoad's, in V and beta): the drive and brake act along
            # the velocity at the CG, the linear tyre forces with small-angle slips; no yaw moment from
            # the longitudinal force.
            sp = sqrt(sp2)
            beta = atan2(vy, vx)
            fyf = csf * fzf * (delta - beta - lf * r / sp)
            fyr = csr * fzr * (lr * r / sp - beta)
            spd = a - kd * sp2
            betad = (fyf + fyr) * inv_m / sp - r
            vxd = spd * cos(beta) - vy * betad
            vyd = spd * sin(beta) + vx * betad
            rd = (lf * fyf - lr * fyr) * inv_iz
            if w == 1.0:
                return xd, yd, r, vxd, vyd, rd, dd
        elif w != 0.0:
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


def stable_substep(vp: VehicleParams, config: SimConfig) -> float:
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
    d_f, d_r = vp.grip_factors
    muf, mur = vp.mu * d_f, vp.mu * d_r
    lt = vp.mass * vp.h_cg / wb if config.load_transfer else 0.0
    lam = 0.0
    for a in np.linspace(-vp.brake_max, vp.accel_max, 161):
        kf = min(max(a / (muf * G), -1.0), 1.0)
        kr = min(max(a / (mur * G), -1.0), 1.0)
        dz = lt * (kf * muf * fzf0 + kr * mur * fzr0) / vp.mass
        if vp.linear_tyres:
            c_f = vp.mu * vp.c_sf * max(fzf0 - dz, 0.0)
            c_r = vp.mu * vp.c_sr * max(fzr0 + dz, 0.0)
        else:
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
    fastest = float(np.max(w * lam / v + (1.0 - w) / KINEMATIC_RELAX))
    return RK4_STABLE / fastest


def clip_command(vp: VehicleParams, v: float, delta: float) -> tuple[float, float]:
    """A command clipped to the actuator ranges.

    Parameters
    ----------
    vp
        Vehicle parameters (``v_max``, ``steer_max``).
    v, delta
        Commanded speed [m/s] and steering angle [rad].

    Returns
    -------
    v, delta : float
        Speed in ``[0, v_max]`` [m/s] and steering angle in
        ``[-steer_max, steer_max]`` [rad].
    """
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
    rhs = build_rhs(vehicle, load_transfer, lo, hi, steer_lag_floor)
    out = np.empty_like(xs)
    for i, (row, cmd) in enumerate(zip(xs.tolist(), us.tolist(), strict=True)):
        vc, dc = clip_command(vehicle, cmd[0], cmd[1])
        out[i] = rhs(row[2], row[3], row[4], row[5], row[6], vc, dc)
    return out.reshape(*shape, 7)
