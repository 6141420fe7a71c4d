"""The ``f1tenth_gym`` preset against the F1TENTH gym, open loop, over the speed range of the circuits.

Both plants start from the same rolling state (straight ahead at ``v0``, the
servos settled) and receive the same 1 s of commands at 20 Hz; the result is
the distance between the two cars' centres of gravity after 1 s (and the
largest over the second), and the yaw-rate difference. The manoeuvres, at
each start speed: a steady turn (``turn``), the same steering while braking
5 m/s (``brake_turn``), while accelerating 3 m/s (``accel_turn``), and a
1 Hz slalom (``slalom``); the steering asks for a lateral acceleration of
``LATERAL_SHARE mu g`` (kinematically), so every case stays on the tyres'
linear range as a race does.

    python -m vpbo.experiments.gym_match [--speeds 2,4,...] [--out gym_match.json]

prints the comparison as JSON (the gym must be installed: ``f1tenth_gym``
v1.0.0).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from vpbo.control import Command
from vpbo.integrations.f1tenth_gym import GYM_TIMESTEP, action_from_command, make_env
from vpbo.sim import SimConfig, Simulator
from vpbo.vehicle import G, VehicleParams

SPEEDS: tuple[float, ...] = (2.0, 4.0, 6.0, 8.0, 10.0, 11.0, 12.0, 13.0, 14.0, 15.0)
"""Start speeds [m/s]: the built-in tracks stay under about 11 m/s, the circuits reach 14-15."""

MANOEUVRES: tuple[str, ...] = ("turn", "brake_turn", "accel_turn", "slalom")
"""The command sequences, see the module docstring."""

LATERAL_SHARE = 0.6
"""Lateral acceleration the steering asks for, as a share of ``mu g`` [-]."""

TICK = 0.05
"""Command period [s] (20 Hz, as in a race)."""

HORIZON = 1.0
"""Length of each comparison [s]."""

TOLERANCE = 0.10
"""The target: position within this distance after 1 s [m]."""


@dataclass(frozen=True)
class MatchCase:
    """One manoeuvre from one speed in both plants.

    Attributes
    ----------
    manoeuvre, v0
        The manoeuvre and its start speed [m/s].
    error_end, error_max
        Distance between the two CGs after :data:`HORIZON` and the largest over it [m].
    yaw_rate_error
        Largest yaw-rate difference [rad/s].
    speed_end_gym, speed_end_vpbo
        Forward speed after :data:`HORIZON` [m/s].
    """

    manoeuvre: str
    v0: float
    error_end: float
    error_max: float
    yaw_rate_error: float
    speed_end_gym: float
    speed_end_vpbo: float


def commands(manoeuvre: str, v0: float, vehicle: VehicleParams) -> list[Command]:
    """The :data:`HORIZON` of commands at :data:`TICK` for ``manoeuvre`` from ``v0``."""
    steps = round(HORIZON / TICK)
    delta = min(vehicle.wheelbase * LATERAL_SHARE * vehicle.mu * G / (v0 * v0), 0.5 * vehicle.steer_max)
    out = []
    for k in range(steps):
        t = k * TICK
        if manoeuvre == "turn":
            out.append(Command(v0, delta))
        elif manoeuvre == "brake_turn":
            out.append(Command(max(v0 - 5.0, 1.0), delta))
        elif manoeuvre == "accel_turn":
            out.append(Command(v0 + 3.0, delta))
        elif manoeuvre == "slalom":
            out.append(Command(v0, delta * math.sin(2.0 * math.pi * t)))
        else:
            raise ValueError(f"unknown manoeuvre {manoeuvre!r}")
    return out


def _gym_rolling(env: Any, v0: float) -> None:
    """Put the gym's car at the origin heading +x at ``v0``, servos settled (its steering buffer full of 0)."""
    env.reset(options={"poses": np.array([[0.0, 0.0, 0.0]])})
    agent = env.unwrapped.sim.agents[0]
    agent.state = np.array([0.0, 0.0, 0.0, v0, 0.0, 0.0, 0.0])
    agent.steer_buffer = np.zeros(agent.steer_buffer_size)


COMPARE_CONFIG = SimConfig(spin_slip_angle=3.0, spin_yaw_factor=1e6)
"""vpbo's simulator as in a race, its spin detection off: a car that spins in both plants is compared
through the spin (the gym does not stop a spinning car)."""


def compare(env: Any, vehicle: VehicleParams, manoeuvre: str, v0: float,
            config: SimConfig = COMPARE_CONFIG) -> MatchCase:
    """Run ``manoeuvre`` from ``v0`` in the gym ``env`` and in vpbo's simulator with ``vehicle``."""
    sim = Simulator(vehicle, None, config)
    sim.reset(0.0, 0.0, 0.0, v=v0)
    _gym_rolling(env, v0)
    hold = round(TICK / GYM_TIMESTEP)
    errors, yaw_errors = [], []
    gym_v = v0
    for cmd in commands(manoeuvre, v0, vehicle):
        action = action_from_command(cmd)
        for _ in range(hold):
            obs, *_ = env.step(action)
        a = obs["agent_0"]
        st = sim.step(cmd, TICK).state
        errors.append(math.hypot(float(a["pose_x"]) - st.x, float(a["pose_y"]) - st.y))
        yaw_errors.append(abs(float(a["ang_vel_z"]) - st.r))
        gym_v = float(a["linear_vel_x"])
    return MatchCase(manoeuvre=manoeuvre, v0=v0, error_end=errors[-1], error_max=max(errors),
                     yaw_rate_error=max(yaw_errors), speed_end_gym=gym_v, speed_end_vpbo=sim.state.vx)


def run(vehicle: VehicleParams | None = None, speeds: Sequence[float] = SPEEDS,
        manoeuvres: Sequence[str] = MANOEUVRES) -> dict[str, Any]:
    """Every manoeuvre from every speed; the cases and a summary (worst error, cases within :data:`TOLERANCE`)."""
    car = VehicleParams.preset("f1tenth_gym") if vehicle is None else vehicle
    env = _blank_env(car)
    cases = [compare(env, car, m, float(v)) for v in speeds for m in manoeuvres]
    worst = max(cases, key=lambda c: c.error_end)
    return {
        "tolerance_m": TOLERANCE, "horizon_s": HORIZON,
        "within": sum(c.error_end <= TOLERANCE for c in cases), "cases": len(cases),
        "worst": {"manoeuvre": worst.manoeuvre, "v0": worst.v0, "error_end": worst.error_end},
        "results": [asdict(c) for c in cases],
    }


def _blank_env(vehicle: VehicleParams) -> Any:
    """A gym environment on an empty map (the gym's ``Track.from_refline``: a free map around a 60 m
    circle, no walls, so no lidar collisions)."""
    from f1tenth_gym.envs.track import Track as GymTrack

    th = np.linspace(0.0, 2.0 * np.pi, 200)[:-1]
    return make_env(GymTrack.from_refline(60.0 * np.cos(th), 60.0 * np.sin(th), np.ones_like(th)), vehicle)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: run the comparison, print (and with ``--out`` write) its JSON; exit status 0."""
    parser = argparse.ArgumentParser(description="The f1tenth_gym preset against the gym, open loop (JSON).")
    parser.add_argument("--speeds", default=",".join(f"{v:g}" for v in SPEEDS), help="start speeds [m/s]")
    parser.add_argument("--vehicle", default="f1tenth_gym", help="preset name or vehicle YAML")
    parser.add_argument("--out", default=None, help="also write the JSON to this file")
    args = parser.parse_args(argv)
    result = run(VehicleParams.load(args.vehicle), [float(v) for v in args.speeds.split(",")])
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
