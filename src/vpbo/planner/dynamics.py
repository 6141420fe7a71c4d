"""The dynamic single-track prediction model of the planner's ``dynamics`` addition, in CasADi.

The kinematic model of the paper's eq. (1) moves the rear axle along its heading
(rotated by a steady-state slip with the ``slip`` addition) and turns the car at
``v tan δ / L`` the moment δ is planned. At 10-14 m/s the car it plans for does
neither: its lateral velocity and yaw rate follow the steering with the tyres'
lag (about ``m v / (C_f + C_r)``, 0.14 s at 12.6 m/s on the default car) and the
steering follows its command with the servo's lag. This model predicts all of
it, the same equations as the simulator's plant (:mod:`vpbo.sim.dynamics`) in a
smooth form that a Gauss-Newton QP can linearise:

* states ``[p_x, p_y, φ, v_x, v_y, r, δ]``: rear-axle position [m], yaw [rad],
  body-frame velocity of the CG [m/s], yaw rate [rad/s], road-wheel angle [rad];
* inputs: the commanded speed [m/s] and steering angle [rad];
* steering servo ``δ' = R tanh((δ_c − δ) / (τ_s R))``, the first-order lag ``τ_s``
  under the rate limit ``R``;
* speed servo ``a = (v_c − v_x) / τ_v``, clipped to the brake and drive limits
  (the linear fall-off with speed, or the F1TENTH gym's ``a_max v_switch / v``);
* each axle's longitudinal force in proportion to its load, the load shifted by
  ``m a h_cg / L``, and its lateral force from its slip angle through the
  Pacejka curve inside the friction ellipse (or the gym's linear tyres, with the gym's body:
  the drive and brake along the velocity at the CG, no yaw moment from them);
* slip angles taken at a longitudinal speed of at least :data:`SLIP_SPEED_FLOOR`,
  which keeps the fourth-order Runge-Kutta step stable at the lowest speeds
  (standing starts) where the simulator blends into the kinematic model.

The vehicle enters as the runtime parameters :data:`DYNAMIC_PARAMS`, so one
compiled solver serves every car.
"""

from __future__ import annotations

import casadi as ca

from vpbo.planner.params import ParamTable
from vpbo.vehicle import G, VehicleParams

DYNAMIC_PARAMS: tuple[str, ...] = (
    "mass", "inertia_z", "l_f", "l_r", "h_cg", "mu_f", "mu_r",
    "b_f", "c_f", "e_f", "b_r", "c_r", "e_r", "linear", "cs_f", "cs_r",
    "tau_steer", "rate_steer", "tau_speed", "tau_brake", "accel_max", "accel_v0", "accel_switch",
    "brake_max", "drag",
)
"""The vehicle's numbers the model reads at run time: mass [kg], yaw inertia [kg m^2], CG to
front and rear axle [m], CG height [m], each axle's friction coefficient (μ times its grip
factor) [-], the Pacejka B, C, E of each axle, 1 for linear tyres (0: Pacejka), the linear
tyres' cornering coefficients μ C_S [1/rad], the steering lag [s] and rate limit [rad/s], the
speed servo's time constants when driving and braking [s], the drive limit at rest [m/s^2],
its fall-off speed [m/s] and the gym's switch speed [m/s] (0: linear fall-off), the brake
limit [m/s^2] and the drag coefficient over the mass [1/m]."""

DYNAMIC: ParamTable = ParamTable(DYNAMIC_PARAMS)
"""Positions of :data:`DYNAMIC_PARAMS` in the model's parameter vector ``d``."""

N_STATES: int = 7
"""States of the model, ``[p_x, p_y, φ, v_x, v_y, r, δ]``."""

SUBSTEPS: int = 2
"""Runge-Kutta sub-steps per prediction step (0.05 s at T_s = 0.1 s)."""

SLIP_SPEED_FLOOR: float = 4.0
"""Least longitudinal speed [m/s] in the slip angles: the fastest tyre mode then stays within
RK4's stability region at :data:`SUBSTEPS` sub-steps of 0.1 s for the shipped cars."""

MIN_STEER_LAG: float = 0.03
"""Least steering lag [s] of the model (a bang-bang servo has none; its rate limit remains)."""


def dynamic_params(vehicle: VehicleParams) -> tuple[float, ...]:
    """The values of :data:`DYNAMIC_PARAMS` for ``vehicle``."""
    d_f, d_r = vehicle.grip_factors
    values = {
        "mass": vehicle.mass, "inertia_z": vehicle.inertia_z, "l_f": vehicle.l_f, "l_r": vehicle.l_r,
        "h_cg": vehicle.h_cg, "mu_f": vehicle.mu * d_f, "mu_r": vehicle.mu * d_r,
        "b_f": vehicle.b_f, "c_f": vehicle.c_f, "e_f": vehicle.e_f,
        "b_r": vehicle.b_r, "c_r": vehicle.c_r, "e_r": vehicle.e_r,
        "linear": 1.0 if vehicle.linear_tyres else 0.0,
        "cs_f": vehicle.mu * vehicle.c_sf, "cs_r": vehicle.mu * vehicle.c_sr,
        "tau_steer": max(vehicle.steer_time_constant, MIN_STEER_LAG), "rate_steer": vehicle.steer_rate_max,
        "tau_speed": vehicle.speed_time_constant, "tau_brake": vehicle.brake_tau,
        "accel_max": vehicle.accel_max, "accel_v0": vehicle.accel_zero_speed,
        "accel_switch": vehicle.accel_switch_speed,
        "brake_max": vehicle.brake_max, "drag": vehicle.drag / vehicle.mass,
    }
    return tuple(float(v) for v in DYNAMIC.pack(values))


def _pacejka(z: ca.SX, c: ca.SX, e: ca.SX) -> ca.SX:
    return ca.sin(c * ca.atan(z - e * (z - ca.atan(z))))


def rhs(x: ca.SX, v_cmd: ca.SX, d_cmd: ca.SX, d: ca.SX) -> ca.SX:
    """Time derivative of the model's state ``x`` (7,) under the commands, vehicle ``d`` (25,)."""
    c = DYNAMIC.split(d)
    m, iz, lf, lr, h = c["mass"], c["inertia_z"], c["l_f"], c["l_r"], c["h_cg"]
    muf, mur, linear, csf, csr = c["mu_f"], c["mu_r"], c["linear"], c["cs_f"], c["cs_r"]
    bf, cf, ef, br, cr, er = c["b_f"], c["c_f"], c["e_f"], c["b_r"], c["c_r"], c["e_r"]
    tau_s, rate, tau_v, tau_b = c["tau_steer"], c["rate_steer"], c["tau_speed"], c["tau_brake"]
    a0, v0, vs, brake, kd = c["accel_max"], c["accel_v0"], c["accel_switch"], c["brake_max"], c["drag"]
    phi, vx, vy, r, delta = x[2], x[3], x[4], x[5], x[6]
    wb = lf + lr
    dd = rate * ca.tanh((d_cmd - delta) / (tau_s * rate))
    a = (v_cmd - vx) / ca.if_else(v_cmd >= vx, tau_v, tau_b)
    v_pos = ca.fmax(vx, 0.1)
    drive = ca.if_else(vs > 0.0, a0 * ca.fmin(1.0, vs / v_pos), a0 - a0 / v0 * vx)
    a = ca.fmax(ca.fmin(a, ca.fmax(ca.fmin(drive, a0), 0.0)), -brake)
    fzf0, fzr0 = m * G * lr / wb, m * G * lf / wb
    kf = ca.fmax(ca.fmin(a / (muf * G), 0.99), -0.99)
    kr = ca.fmax(ca.fmin(a / (mur * G), 0.99), -0.99)
    dz = h / wb * (kf * muf * fzf0 + kr * mur * fzr0)
    fzf = ca.fmax(fzf0 - dz, 0.0)
    fzr = ca.fmax(fzr0 + dz, 0.0)
    fxf, fxr = kf * muf * fzf, kr * mur * fzr
    vx_slip = ca.fmax(vx, SLIP_SPEED_FLOOR)
    alpha_f = delta - ca.atan2(vy + lf * r, vx_slip)
    alpha_r = -ca.atan2(vy - lr * r, vx_slip)
    fyf_p = muf * fzf * ca.sqrt(1.0 - kf * kf) * _pacejka(bf * alpha_f, cf, ef)
    fyr_p = mur * fzr * ca.sqrt(1.0 - kr * kr) * _pacejka(br * alpha_r, cr, er)
    fyf = linear * csf * fzf * alpha_f + (1.0 - linear) * fyf_p
    fyr = linear * csr * fzr * alpha_r + (1.0 - linear) * fyr_p
    cd, sd = ca.cos(delta), ca.sin(delta)
    ffx = fxf * cd - fyf * sd
    ffy = fxf * sd + fyf * cd
    # linear tyres: the gym's single-track model, the drive and brake m a along the velocity at the CG
    # (no yaw moment), the lateral forces across it
    beta = ca.atan2(vy, vx_slip)
    cb, sb = ca.cos(beta), ca.sin(beta)
    fx_body = (1.0 - linear) * (ffx + fxr) + linear * (m * a * cb - (fyf + fyr) * sb)
    fy_body = (1.0 - linear) * (ffy + fyr) + linear * (m * a * sb + (fyf + fyr) * cb)
    moment = (1.0 - linear) * (lf * ffy - lr * fyr) + linear * (lf * fyf - lr * fyr)
    vy_rear = vy - lr * r
    return ca.vertcat(
        vx * ca.cos(phi) - vy_rear * ca.sin(phi),
        vx * ca.sin(phi) + vy_rear * ca.cos(phi),
        r,
        fx_body / m - kd * vx * ca.fabs(vx) + vy * r,
        fy_body / m - vx * r,
        moment / iz,
        dd,
    )


def predictor() -> ca.Function:
    """``predict(x (7,), v_cmd, d_cmd, d (25,), t) -> x (7,)``: :func:`step` as a function, for
    predicting the measured state over the commands in flight (the dead time and latency)."""
    x = ca.SX.sym("x", N_STATES)
    v_cmd, d_cmd, t = ca.SX.sym("v_cmd"), ca.SX.sym("d_cmd"), ca.SX.sym("t")
    d = ca.SX.sym("d", len(DYNAMIC))
    return ca.Function("vpbo_predict", [x, v_cmd, d_cmd, d, t], [step(x, v_cmd, d_cmd, d, t)])


def step(x: ca.SX, v_cmd: ca.SX, d_cmd: ca.SX, d: ca.SX, t_s: ca.SX) -> ca.SX:
    """The state (7,) after ``t_s`` [s] of constant commands: :data:`SUBSTEPS` RK4 steps."""
    h = t_s / SUBSTEPS
    for _ in range(SUBSTEPS):
        k1 = rhs(x, v_cmd, d_cmd, d)
        k2 = rhs(x + 0.5 * h * k1, v_cmd, d_cmd, d)
        k3 = rhs(x + 0.5 * h * k2, v_cmd, d_cmd, d)
        k4 = rhs(x + h * k3, v_cmd, d_cmd, d)
        x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x
