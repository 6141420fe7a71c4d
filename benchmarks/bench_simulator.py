"""Speed of the dynamic single-track simulator.

Prints JSON: simulated seconds per wall-clock second for a 20 s drive at the
default sub-step, (a) in an open area with a fixed speed/steering sequence
and (b) following the centerline of the built-in ``four_corners`` track
with track checks on. Only :meth:`Simulator.step` is timed; the best of
several repeats is reported, for the compiled RK4 sub-step
(:mod:`vpbo.sim.compiled`) and for the Python step, the repeats of the two
alternating, with whether both drove the same states to the last bit
(``same_states``) and the ratio of their best times.

Usage::

    python benchmarks/bench_simulator.py [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time

from vpbo.control import Command
from vpbo.sim import SimConfig, Simulator
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams

DRIVE_TIME = 20.0
CONTROL_PERIOD = 0.05


def open_area(vehicle: VehicleParams, compiled: bool) -> tuple[float, int, list[str]]:
    """Wall time [s] of a 20 s open-area drive, the number of steps and the final state's bits."""
    sim = Simulator(vehicle, None, SimConfig(), compiled=compiled)
    sim.reset(0.0, 0.0, 0.0, 0.0)
    n = round(DRIVE_TIME / CONTROL_PERIOD)
    wall = 0.0
    for k in range(n):
        t = k * CONTROL_PERIOD
        cmd = Command(v=min(1.0 + 0.5 * t, 7.0), delta=0.2 * math.sin(0.9 * t))
        start = time.perf_counter()
        res = sim.step(cmd, CONTROL_PERIOD)
        wall += time.perf_counter() - start
        if res.event is not None:
            raise RuntimeError(f"unexpected event in the open-area drive: {res.event}")
    return wall, n, [float(v).hex() for v in sim.state.as_array()]


def on_track(vehicle: VehicleParams, speed: float, compiled: bool) -> tuple[float, int, list[str]]:
    """Wall time [s] of a 20 s pure-pursuit drive on four_corners, steps and the final state's bits."""
    track = load_track("four_corners")
    sim = Simulator(vehicle, track, SimConfig(), compiled=compiled)
    sim.reset_on_track(0.0, 0.0, 0.0)
    line = track.centerline
    n = round(DRIVE_TIME / CONTROL_PERIOD)
    wall = 0.0
    for _ in range(n):
        st = sim.state
        s = sim.track_s or 0.0
        gx, gy = (float(a) for a in line.position(s + 1.0))
        rx, ry = st.rear_axle_position(vehicle.l_r)
        alpha = math.atan2(gy - ry, gx - rx) - st.psi
        dist = math.hypot(gx - rx, gy - ry)
        delta = math.atan2(2.0 * vehicle.wheelbase * math.sin(alpha), dist)
        start = time.perf_counter()
        res = sim.step(Command(speed, delta), CONTROL_PERIOD)
        wall += time.perf_counter() - start
        if res.event is not None:
            raise RuntimeError(f"unexpected event on four_corners: {res.event}")
    return wall, n, [float(v).hex() for v in sim.state.as_array()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    vehicle = VehicleParams.preset("f1tenth")
    sim = Simulator(vehicle)
    results: dict[str, object] = {
        "benchmark": "simulator",
        "python": platform.python_version(),
        "drive_time_s": DRIVE_TIME,
        "control_period_s": CONTROL_PERIOD,
        "substep_s": sim.substep,
        "target_realtime_factor": 200.0,
    }
    results["compiled_available"] = sim.compiled
    routes = (True, False) if sim.compiled else (False,)
    for name, run in (
        ("open_area", lambda c: open_area(vehicle, c)),
        ("four_corners_3mps", lambda c: on_track(vehicle, 3.0, c)),
    ):
        best = {c: math.inf for c in routes}
        final: dict[bool, list[str]] = {}
        steps = 0
        for k in range(args.repeats):
            for c in routes if k % 2 == 0 else routes[::-1]:
                wall, steps, final[c] = run(c)
                best[c] = min(best[c], wall)
        entry: dict[str, object] = {}
        for c in routes:
            entry["compiled" if c else "python"] = {
                "wall_s": best[c],
                "sim_s_per_wall_s": DRIVE_TIME / best[c],
                "us_per_control_step": 1e6 * best[c] / steps,
                "us_per_substep": 1e6 * best[c] / (steps * math.ceil(CONTROL_PERIOD / sim.substep)),
            }
        if len(routes) == 2:
            entry["python_over_compiled"] = best[False] / best[True]
            entry["same_states"] = final[True] == final[False]
        results[name] = entry
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
