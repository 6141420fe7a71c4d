"""Simulator helpers shared by the sim tests: driving a command sequence, following the centerline."""
from __future__ import annotations

import math

import numpy as np

from vpbo.control import Command
from vpbo.sim import CarState, Simulator, StepResult
from vpbo.track import Track
from vpbo.vehicle import VehicleParams

VP = VehicleParams()


PERIOD = 0.05


def drive(sim: Simulator, commands: list[tuple[float, float]], period: float = PERIOD
          ) -> tuple[list[CarState], StepResult | None]:
    """Step through ``commands``; returns the states and the event step, if any."""
    states = []
    for v, delta in commands:
        res = sim.step(Command(v, delta), period)
        states.append(res.state)
        if res.event is not None:
            return states, res
    return states, None


def follow_centerline(sim: Simulator, track: Track, speed: float, t_end: float
                      ) -> tuple[list[CarState], StepResult | None]:
    """Pure pursuit of the centerline, 1 m look-ahead from the rear axle."""
    vp = sim.vehicle
    states = []
    for _ in range(round(t_end / PERIOD)):
        st = sim.state
        s = sim.track_s
        assert s is not None
        gx, gy = (float(a) for a in track.centerline.position(s + 1.0))
        rx, ry = st.rear_axle_position(vp.l_r)
        alpha = math.atan2(gy - ry, gx - rx) - st.psi
        delta = math.atan2(2.0 * vp.wheelbase * math.sin(alpha), math.hypot(gx - rx, gy - ry))
        res = sim.step(Command(speed, delta), PERIOD)
        states.append(res.state)
        if res.event is not None:
            return states, res
    return states, None


def constant_steer_ramp(vp: VehicleParams, delta: float, v0: float, v1: float, rate: float
                         ) -> np.ndarray:
    """Constant steering, slowly rising speed; rows of (speed, yaw rate, a_y)."""
    sim = Simulator(vp)
    sim.reset(0.0, 0.0, 0.0, v0)
    drive(sim, [(v0, delta)] * 40)
    rows = []
    n = round((v1 - v0) / rate / PERIOD)
    for k in range(n):
        res = sim.step(Command(v0 + rate * PERIOD * k, delta), PERIOD)
        assert res.event is None, res.event
        st = res.state
        rows.append((st.speed, st.r, st.speed * st.r))
    return np.array(rows)
