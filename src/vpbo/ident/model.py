"""The model that is fitted: vpbo's plant, its parameter vector, and open-loop segment predictions.

The right-hand side is the simulator's own (:func:`vpbo.sim.dynamics.build_rhs`), integrated by
the same fourth-order Runge-Kutta step; the latency and the steering dead time shift the logged
command signal in time, as the simulator's command queues do. Each sub-step applies the mean of
the delayed (zero-order-hold) command over that sub-step, which makes a prediction continuous in
both delays, so that finite-difference Jacobians see them.

A parameter is named by the vehicle field it sets (:data:`PARAMS`), with three exceptions:
``mu_d_f``, ``mu_d_r`` (the Magic-Formula peak ``mu d`` of an axle: only the product is
determined), ``mu_c_sf``, ``mu_c_sr`` (the product ``mu c_s`` of linear tyres) and ``latency``
(the plant's command latency, :attr:`vpbo.sim.SimConfig.latency`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vpbo.errors import ConfigError
from vpbo.sim.config import SimConfig
from vpbo.sim.dynamics import build_rhs, stable_substep
from vpbo.vehicle import VehicleParams

__all__ = ["PARAMS", "Param", "CommandSignal", "Car", "simulate_segments"]


@dataclass(frozen=True)
class Param:
    """One identifiable parameter.

    Attributes
    ----------
    name
        Its name (a vehicle field, ``mu_d_*``, ``mu_c_s*`` or ``latency``).
    label
        What it is, for tables.
    unit
        Its unit.
    lower, upper
        Bounds of the fit.
    """

    name: str
    label: str
    unit: str
    lower: float
    upper: float


PARAMS: dict[str, Param] = {p.name: p for p in (
    Param("mu_d_f", "front peak grip mu d_f", "-", 0.1, 3.0),
    Param("b_f", "front stiffness factor B", "1/rad", 0.5, 40.0),
    Param("c_f", "front shape factor C", "-", 1.0, 2.5),
    Param("e_f", "front curvature factor E", "-", -3.0, 1.0),
    Param("mu_d_r", "rear peak grip mu d_r", "-", 0.1, 3.0),
    Param("b_r", "rear stiffness factor B", "1/rad", 0.5, 40.0),
    Param("c_r", "rear shape factor C", "-", 1.0, 2.5),
    Param("e_r", "rear curvature factor E", "-", -3.0, 1.0),
    Param("mu_c_sf", "front linear stiffness mu C_Sf", "1/rad", 0.2, 40.0),
    Param("mu_c_sr", "rear linear stiffness mu C_Sr", "1/rad", 0.2, 40.0),
    Param("l_f", "CG to front axle (wheelbase fixed)", "m", 0.02, 1.0),
    Param("inertia_z", "yaw inertia", "kg m^2", 1e-3, 2.0),
    Param("steer_time_constant", "steering servo lag", "s", 0.0, 0.6),
    Param("steer_rate_max", "steering rate limit", "rad/s", 0.3, 30.0),
    Param("steer_delay", "steering dead time (beyond the latency)", "s", 0.0, 0.3),
    Param("latency", "command latency", "s", 0.0, 0.3),
    Param("speed_time_constant", "speed servo time constant", "s", 0.01, 2.0),
    Param("brake_time_constant", "speed servo time constant braking", "s", 0.01, 2.0),
    Param("accel_max", "drive acceleration limit at rest", "m/s^2", 0.5, 30.0),
    Param("accel_zero_speed", "speed where the drive limit reaches 0", "m/s", 2.0, 100.0),
    Param("accel_switch_speed", "speed above which the drive limit falls as 1/v", "m/s", 0.5, 50.0),
    Param("brake_max", "braking limit", "m/s^2", 0.5, 30.0),
    Param("drag", "aerodynamic drag", "kg/m", 0.0, 1.0),
)}
"""Every parameter :func:`vpbo.ident.fit.identify` can fit, by name."""


@dataclass(frozen=True)
class Car:
    """A car as the fit sees it: vehicle parameters and the plant's latency.

    Attributes
    ----------
    vehicle
        Vehicle parameters; the steering servo is always ``"lag"`` (a zero lag is a pure rate
        limit, which is the gym's ``"bang_bang"`` servo without its dither).
    latency
        Command latency [s].
    """

    vehicle: VehicleParams
    latency: float = 0.0

    @classmethod
    def from_base(cls, base: VehicleParams, latency: float = 0.0, tyres: str | None = None) -> Car:
        """The starting car of a fit: ``base`` with a lag servo, and ``tyres`` (``"pacejka"``/``"linear"``) if given.

        A ``brake_time_constant`` of 0 stays 0 (the braking servo is the speed servo) unless it is fitted.
        Linear tyres fitted from a Magic-Formula base start from its slope at zero slip, ``c_s = B C d``.
        """
        vehicle = replace(base, steer_servo="lag")
        if tyres is not None and tyres != vehicle.tyre_model:
            if tyres == "linear":
                # The base's Magic-Formula slope at zero slip, per unit load: B C d (mu stays apart).
                vehicle = replace(vehicle, tyre_model="linear", c_sf=vehicle.b_f * vehicle.c_f * vehicle.d_f,
                                  c_sr=vehicle.b_r * vehicle.c_r * vehicle.d_r)
            else:
                vehicle = replace(vehicle, tyre_model=tyres)  # type: ignore[arg-type]
        return cls(vehicle, float(latency))

    def value(self, name: str) -> float:
        """The current value of parameter ``name``."""
        v = self.vehicle
        if name == "latency":
            return self.latency
        if name == "mu_d_f":
            return v.mu * v.d_f
        if name == "mu_d_r":
            return v.mu * v.d_r
        if name == "mu_c_sf":
            return v.mu * v.c_sf
        if name == "mu_c_sr":
            return v.mu * v.c_sr
        if name == "brake_time_constant":
            return v.brake_tau  # 0 in a vehicle file: the same as the speed servo's
        if name not in PARAMS:
            raise ConfigError(f"unknown identification parameter {name!r}")
        return float(getattr(v, name))

    def with_values(self, names: tuple[str, ...], values: np.ndarray) -> Car:
        """A copy with the parameters ``names`` set to ``values`` (shape (len(names),))."""
        v = self.vehicle
        updates: dict[str, float] = {}
        latency = self.latency
        for name, value in zip(names, np.asarray(values, dtype=float).tolist(), strict=True):
            if name == "latency":
                latency = value
            elif name == "mu_d_f":
                updates["d_f"] = value / v.mu
            elif name == "mu_d_r":
                updates["d_r"] = value / v.mu
            elif name == "mu_c_sf":
                updates["c_sf"] = value / v.mu
            elif name == "mu_c_sr":
                updates["c_sr"] = value / v.mu
            elif name == "l_f":
                updates["l_f"] = value
                updates["l_r"] = v.wheelbase - value
            else:
                updates[name] = value
        return Car(replace(v, **updates), latency)  # type: ignore[arg-type]

    def normalized(self) -> VehicleParams:
        """The vehicle with ``mu`` the larger axle grip and ``d_f``, ``d_r`` at most 1 (the same car)."""
        v = self.vehicle
        if v.linear_tyres:
            return v
        mu = max(v.mu * v.d_f, v.mu * v.d_r)
        return replace(v, mu=mu, d_f=v.mu * v.d_f / mu, d_r=v.mu * v.d_r / mu)


class CommandSignal:
    """The logged commands as a signal that can be delayed and averaged over sub-steps.

    Parameters
    ----------
    t
        Command times [s], shape (M,), increasing; each command holds until the next (and the
        first one before it).
    v, delta
        Commanded speed [m/s] and steering [rad], shape (M,), already clipped to the car's ranges.
    """

    def __init__(self, t: np.ndarray, v: np.ndarray, delta: np.ndarray) -> None:
        t = np.asarray(t, dtype=float)
        ext = 1e4
        knots = np.concatenate([[t[0] - ext], t, [t[-1] + ext]])
        self._knots = knots
        self._cum = []
        for values in (np.asarray(v, dtype=float), np.asarray(delta, dtype=float)):
            held = np.concatenate([[values[0]], values])  # value on each interval between knots
            self._cum.append(np.concatenate([[0.0], np.cumsum(held * np.diff(knots))]))

    def mean(self, start: np.ndarray, h: float, delay: float, channel: int) -> np.ndarray:
        """Mean of the command ``channel`` (0 speed, 1 steering) over ``[s - delay, s + h - delay]``.

        One value for each ``s`` of ``start`` [s], shape (S,); the result has shape (S,).
        """
        a = np.asarray(start, dtype=float) - delay
        cum = self._cum[channel]
        out: np.ndarray = (np.interp(a + h, self._knots, cum) - np.interp(a, self._knots, cum)) / h
        return out


def substep_for(car: Car, dt: float, config: SimConfig = SimConfig()) -> int:  # noqa: B008
    """Sub-steps per grid step ``dt`` [s]: as many as the simulator's step rule needs (at most 0.01 s, RK4-stable)."""
    h = min(config.dt, stable_substep(car.vehicle, config))
    return max(1, math.ceil(dt / h - 1e-9))


def simulate_segments(car: Car, commands: CommandSignal, t0: np.ndarray, x0: np.ndarray, steps: int,
                      dt: float, substeps: int, config: SimConfig = SimConfig()) -> np.ndarray:  # noqa: B008
    """Open-loop predictions of several segments from their initial states.

    Parameters
    ----------
    car
        The car.
    commands
        The logged commands.
    t0
        Start time of each segment [s], shape (S,).
    x0
        Initial state ``[x, y, psi, vx, vy, r, delta]`` of each segment, shape (S, 7).
    steps
        Grid steps per segment [-].
    dt
        Grid step [s].
    substeps
        RK4 sub-steps per grid step [-] (:func:`substep_for`).
    config
        The simulator's settings (blend speeds, load transfer).

    Returns
    -------
    numpy.ndarray
        States at the grid points, shape (S, steps + 1, 7); a segment whose state blows up
        keeps its last finite state, held.
    """
    vp = car.vehicle
    rhs = build_rhs(vp, config.load_transfer, config.blend_speed_low, config.blend_speed_high, dt / substeps)
    h = dt / substeps
    hh, h6 = 0.5 * h, h / 6.0
    n = steps * substeps
    t0 = np.asarray(t0, dtype=float)
    starts = t0[:, None] + h * np.arange(n)[None, :]
    v_cmd = commands.mean(starts.ravel(), h, car.latency, 0).reshape(starts.shape)
    d_cmd = commands.mean(starts.ravel(), h, car.latency + vp.steer_delay, 1).reshape(starts.shape)
    out = np.empty((t0.size, steps + 1, 7))
    steer_max = vp.steer_max
    lim = 1e3
    for s in range(t0.size):
        x, y, psi, vx, vy, r, d = (float(a) for a in x0[s])
        row = out[s]
        row[0] = (x, y, psi, vx, vy, r, d)
        vcs, dcs = v_cmd[s].tolist(), d_cmd[s].tolist()
        ok = True
        for i in range(n):
            if ok:
                vc, dc = vcs[i], dcs[i]
                a1, b1, c1, d1, e1, f1, g1 = rhs(psi, vx, vy, r, d, vc, dc)
                a2, b2, c2, d2, e2, f2, g2 = rhs(psi + hh * c1, vx + hh * d1, vy + hh * e1, r + hh * f1,
                                                 d + hh * g1, vc, dc)
                a3, b3, c3, d3, e3, f3, g3 = rhs(psi + hh * c2, vx + hh * d2, vy + hh * e2, r + hh * f2,
                                                 d + hh * g2, vc, dc)
                a4, b4, c4, d4, e4, f4, g4 = rhs(psi + h * c3, vx + h * d3, vy + h * e3, r + h * f3,
                                                 d + h * g3, vc, dc)
                nvx = vx + h6 * (d1 + 2.0 * (d2 + d3) + d4)
                nvy = vy + h6 * (e1 + 2.0 * (e2 + e3) + e4)
                nr = r + h6 * (f1 + 2.0 * (f2 + f3) + f4)
                if -lim < nvx < lim and -lim < nvy < lim and -lim < nr < lim:  # false for NaN as well
                    x += h6 * (a1 + 2.0 * (a2 + a3) + a4)
                    y += h6 * (b1 + 2.0 * (b2 + b3) + b4)
                    psi += h6 * (c1 + 2.0 * (c2 + c3) + c4)
                    vx, vy, r = nvx, nvy, nr
                    d += h6 * (g1 + 2.0 * (g2 + g3) + g4)
                    d = steer_max if d > steer_max else (-steer_max if d < -steer_max else d)
                else:
                    ok = False
            if (i + 1) % substeps == 0:
                row[(i + 1) // substeps] = (x, y, psi, vx, vy, r, d)
    return out


def slip_angles(car: Car, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Front and rear slip angles [rad] of states ``[..., 7]`` (as the plant computes them)."""
    vp = car.vehicle
    vx = np.maximum(states[..., 3], 1e-3)
    vy, r, d = states[..., 4], states[..., 5], states[..., 6]
    return d - np.arctan2(vy + vp.l_f * r, vx), -np.arctan2(vy - vp.l_r * r, vx)


def lateral_force(car: Car, alpha: np.ndarray, axle: int) -> np.ndarray:
    """Lateral force per static axle load, ``F_y / F_z`` [-], at slip angles ``alpha`` [rad] without drive force."""
    vp = car.vehicle
    a = np.asarray(alpha, dtype=float)
    if vp.linear_tyres:
        out: np.ndarray = vp.mu * (vp.c_sf if axle == 0 else vp.c_sr) * a
        return out
    b, c, e, d = ((vp.b_f, vp.c_f, vp.e_f, vp.d_f) if axle == 0 else (vp.b_r, vp.c_r, vp.e_r, vp.d_r))
    z = b * a
    curve: np.ndarray = vp.mu * d * np.sin(c * np.arctan(z - e * (z - np.arctan(z))))
    return curve
