"""The maneuver set that identifies a car from under a minute of driving, and a way to drive it.

:data:`MANEUVERS` lists the maneuvers in order; :func:`plan_commands` turns them into the
command sequence (time, speed, steering) a car or a simulator is fed open loop, and
:func:`drive_in_simulator` drives that sequence on vpbo's simulator in an open area and returns
the log a localization filter would record. ``vpbo identify --plan`` prints :func:`plan_text`.

What each maneuver determines:

* speed steps (small, then full acceleration and full braking on a straight): the speed servo's
  time constants, the drive limit and its fall with speed, the braking limit and the latency;
* steady circles at rising speed (constant steering, the speed stepping up to and beyond the
  grip limit): each axle's tyre curve up to its peak, and the peak grip ``mu d`` (the front axle
  of an understeering car passes its peak; the car then runs wide, slowly and safely);
* steering steps at speed, both ways: the steering servo's lag, dead time and rate limit and the
  yaw inertia, and the transient slip of the rear axle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vpbo.control import Command
from vpbo.ident.logs import DriveLog
from vpbo.sim.config import SimConfig
from vpbo.sim.simulator import Simulator
from vpbo.vehicle import VehicleParams

__all__ = ["MANEUVERS", "Maneuver", "drive_in_simulator", "plan_commands", "plan_text"]

CONTROL_PERIOD = 0.05
"""Period of the command sequence [s] (20 Hz, as vpbo's controllers)."""

OVERDRIVE = 1.4
"""How far beyond the car's grip the steering asks [-] (:func:`plan_commands`)."""


@dataclass(frozen=True)
class Maneuver:
    """One maneuver: piecewise-constant commands.

    Attributes
    ----------
    name
        What it is.
    steps
        ``(duration [s], speed [m/s] or "max", steering [rad] or a fraction of the limit as "0.5max")``.
    """

    name: str
    steps: tuple[tuple[float, float | str, float | str], ...]


MANEUVERS: tuple[Maneuver, ...] = (
    Maneuver("speed steps on a straight",
             ((0.5, 0.0, 0.0), (1.2, 1.5, 0.0), (0.8, 2.1, 0.0), (0.8, 2.7, 0.0), (0.8, 3.3, 0.0), (0.8, 2.7, 0.0),
              (0.8, 2.1, 0.0), (0.6, 3.0, 0.0))),
    Maneuver("full acceleration, then full braking, on a straight",
             ((2.5, "max", 0.0), (1.8, 0.0, 0.0), (0.7, 1.5, 0.0))),
    Maneuver("steady circles at rising speed, left",
             ((2.0, 2.0, "1max"), (1.6, 3.0, "1max"), (1.6, 3.8, "1max"), (1.6, 4.6, "1max"),
              (1.6, 5.4, "1max"), (1.6, 6.2, "1max"), (1.0, 3.0, "0.3max"))),
    Maneuver("steady circles at rising speed, right",
             ((1.5, 2.5, "-0.7max"), (1.6, 3.6, "-0.7max"), (1.6, 4.6, "-0.7max"), (1.6, 5.6, "-0.7max"),
              (1.2, 6.4, "-0.7max"))),
    Maneuver("steering steps at speed, both ways",
             ((1.0, 5.0, 0.0), (0.6, 5.0, "0.25max"), (0.6, 5.0, "-0.25max"), (0.6, 5.0, "0.35max"),
              (0.6, 5.0, "-0.35max"), (0.8, 5.0, 0.0), (0.5, 7.0, 0.0), (0.5, 7.0, "0.2max"),
              (0.5, 7.0, "-0.2max"), (0.6, 7.0, 0.0), (1.0, 3.0, 0.0), (0.6, 3.0, "0.7max"), (0.6, 3.0, "-0.7max"),
              (0.8, 3.0, "0.7max"), (1.0, 0.0, 0.0))),
)
"""The maneuver set, in driving order (about 41 s)."""


def _value(spec: float | str, limit: float) -> float:
    if isinstance(spec, str):
        text = spec.removesuffix("max")
        return (float(text) if text not in ("", "+") else 1.0) * limit
    return float(spec)


def _step(vehicle: VehicleParams, v: float | str, d: float | str, overdrive: float) -> tuple[float, float]:
    speed = vehicle.v_max if v == "max" else _value(v, vehicle.v_max)
    steer = _value(d, vehicle.steer_max)
    if speed > 0.0:
        cap = float(np.arctan(overdrive * vehicle.a_lat_max * vehicle.wheelbase / speed**2))
        steer = float(np.clip(steer, -cap, cap))
    return speed, steer


def plan_commands(vehicle: VehicleParams, maneuvers: tuple[Maneuver, ...] = MANEUVERS,
                  period: float = CONTROL_PERIOD, overdrive: float = OVERDRIVE) -> np.ndarray:
    """The command sequence of the maneuver set for a car.

    Parameters
    ----------
    vehicle
        The car as far as it is known: its top speed ``v_max`` is "max", ``steer_max`` the
        steering limit, and :attr:`~vpbo.vehicle.VehicleParams.a_lat_max` its grip.
    maneuvers
        The maneuvers.
    period
        Command period [s].
    overdrive
        No steering command asks for more than ``overdrive * a_lat_max`` of kinematic lateral
        acceleration ``v^2 tan(delta) / L`` at its speed [-]: enough to pass the grip limit of a
        car near the one given, without the steady circles at full lock and high speed that
        tyres which never saturate (the F1TENTH gym's) would drive at several g.

    Returns
    -------
    numpy.ndarray
        Shape (K, 3): time [s], commanded speed [m/s], commanded steering [rad], every ``period``.
    """
    rows = []
    t = 0.0
    for m in maneuvers:
        for duration, v, d in m.steps:
            n = round(duration / period)
            speed, steer = _step(vehicle, v, d, overdrive)
            for _ in range(n):
                rows.append((t, speed, steer))
                t += period
    return np.array(rows)


def plan_text(vehicle: VehicleParams) -> str:
    """The maneuver set as text, for ``vpbo identify --plan``."""
    lines = [f"Maneuver set for identification ({plan_commands(vehicle)[-1, 0] + CONTROL_PERIOD:.0f} s; "
             f"an open area of about 25 x 40 m; speeds for v_max {vehicle.v_max:g} m/s, "
             f"steering for steer_max {vehicle.steer_max:g} rad):"]
    for i, m in enumerate(MANEUVERS, start=1):
        lines.append(f"{i}. {m.name}:")
        for duration, v, d in m.steps:
            speed, steer = _step(vehicle, v, d, OVERDRIVE)
            text = f"{speed:g} m/s (full)" if v == "max" else f"{speed:g} m/s"
            lines.append(f"   {duration:4.1f} s  speed {text}, steering {steer:+.3f} rad")
    lines.append(f"(steering capped where v^2 tan(delta) / L would exceed {OVERDRIVE:g} x the car's grip "
                 f"{vehicle.a_lat_max:.2f} m/s^2)")
    lines.append("Record odometry (pose, speed) and the drive commands, then run vpbo identify LOG --out car.yaml.")
    return "\n".join(lines)


def drive_in_simulator(vehicle: VehicleParams, commands: np.ndarray, *, latency: float = 0.0,
                       log_period: float = 0.02, noise: tuple[float, float, float] = (0.02, 0.0175, 0.1),
                       seed: int = 0) -> DriveLog:
    """Drive a command sequence open loop on vpbo's simulator (no track) and log it.

    The simulator is stepped every 0.01 s (its sub-step, so that the latency acts exactly), each
    command from its time on.

    Parameters
    ----------
    vehicle
        The simulated car.
    commands
        Shape (K, 3): time [s], speed [m/s], steering [rad] (:func:`plan_commands`), increasing times from 0.
    latency
        The plant's command latency [s].
    log_period
        Measurement period [s], a multiple of 0.01 s.
    noise
        Standard deviations of the measurement noise on position [m], yaw [rad] and speed [m/s].
    seed
        Seed of the noise.

    Returns
    -------
    DriveLog
        The measured pose and forward speed every ``log_period`` (with noise) and the commands.
    """
    step = 0.01
    config = SimConfig(dt=step, latency=latency, spin_slip_angle=1.5, spin_yaw_factor=1e3, check_track=False)
    sim = Simulator(vehicle, None, config)
    every = max(1, round(log_period / step))
    end = float(commands[-1, 0]) + (float(commands[-1, 0] - commands[-2, 0]) if len(commands) > 1 else 0.05)
    n = round(end / step)
    rows = [sim.state.as_array()]
    times = [0.0]
    k = 0
    for i in range(n):
        while k + 1 < len(commands) and commands[k + 1, 0] <= i * step + 1e-9:
            k += 1
        st = sim.step(Command(v=float(commands[k, 1]), delta=float(commands[k, 2])), step).state
        if (i + 1) % every == 0:
            rows.append(st.as_array())
            times.append(st.t)
    s = np.array(rows)
    t = np.array(times)
    log = DriveLog("simulator", t, s[:, 0], s[:, 1], s[:, 2], s[:, 3], commands[:, 0].copy(),
                   commands[:, 1].copy(), commands[:, 2].copy())
    return log.with_noise(pos=noise[0], yaw=noise[1], speed=noise[2], seed=seed)
