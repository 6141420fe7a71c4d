"""Planner tick with opponents: the time-trial tick beside the tick with two opponents in range, same run.

On one track (default four_corners) this races the VPMPCC planner (its
shipped θ, RTI, compiled) alone for ``--laps`` laps, timing every call of
:meth:`~vpbo.planner.mpcc.MpccPlanner.step`, then races it behind two VTAPP
opponents at a speed scale (default 0.85, starting 1 s and 2.5 s ahead) with
tracker noise for as many laps of the leader, timing every call of
:meth:`~vpbo.planner.mpcc.MpccPlanner.step_with_opponents` and sorting the
ticks by how many opponents were within the planner's ``look_ahead``
(``with_0``, ``with_1``, ``with_2``). The first lap's first second is left
out of both (the cold start). ``ratio_two`` is the mean tick with two
opponents in range over the mean time-trial tick. ``interleaved`` replays the
observations of the race alone through two fresh planners, one tick each in
turn: one alone (``step``) and one with two cars placed on its reference line
3 m and 6 m ahead of the observed car at 0.85 of the profile speed
(``step_with_opponents``), so that both see the same machine load; its ratios
are of the medians and of the means. Prints one JSON object.

Usage: python benchmarks/bench_opponents.py [--track four_corners] [--laps 3] [--scale 0.85]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from vpbo.control import ControlOutput, Observation, TrackedCar
from vpbo.planner.mpcc import MpccPlanner
from vpbo.planner.theta import default_params
from vpbo.race import make_controller, make_setup, run_race
from vpbo.race.multi import MultiRaceConfig, RaceCar, StartSlot, run_multi_race
from vpbo.race.opponents import OpponentSpec, make_opponent
from vpbo.race.tracker import TrackerConfig
from vpbo.track import load_track

_WARM = 1.0
"""Leading time [s] of each race not timed (the cold start)."""


class _Timed:
    """The planner with every tick timed [s], by the number of opponents within its look-ahead."""

    def __init__(self, planner: MpccPlanner) -> None:
        self.planner = planner
        self.name = planner.name
        self.ticks: list[tuple[float, int]] = []

    def reset(self, obs: Observation) -> None:
        self.planner.reset(obs)

    def step(self, obs: Observation) -> ControlOutput:
        t0 = time.perf_counter()
        out = self.planner.step(obs)
        if obs.t >= _WARM:
            self.ticks.append((time.perf_counter() - t0, 0))
        return out

    def step_with_opponents(self, obs: Observation, opponents: tuple[TrackedCar, ...]) -> ControlOutput:
        t0 = time.perf_counter()
        out = self.planner.step_with_opponents(obs, opponents)
        if obs.t >= _WARM:
            reach = self.planner.opponents.settings.look_ahead + self.planner.spec.car.car_length
            near = sum(math.hypot(o.x - obs.x, o.y - obs.y) <= reach for o in opponents)
            self.ticks.append((time.perf_counter() - t0, near))
        return out


def _interleaved(setup, theta, log) -> dict[str, object]:  # noqa: ANN001
    """Tick times [ms] of a planner alone and of one with two cars ahead on the observations of ``log``, in turn."""
    ref = setup.reference
    curve = ref.curve
    alone, with_two = make_controller(setup, theta), make_controller(setup, theta)
    names = ("t", "x", "y", "psi", "vx", "vy", "yaw_rate", "delta")
    cols = [log.column(n) for n in names]
    obs0 = Observation(*(float(c[0]) for c in cols))
    alone.reset(obs0)
    with_two.reset(obs0)
    t_alone, t_two = [], []
    for i in range(len(cols[0])):
        obs = Observation(*(float(c[i]) for c in cols))
        s, _ = curve.project(np.array([obs.x, obs.y]))
        cars = []
        for j, ahead in enumerate((3.0, 6.0)):
            sj = float(s) + ahead
            x, y = (float(v) for v in curve.position(sj))
            cars.append(TrackedCar(car=j + 1, t=obs.t, x=x, y=y, psi=float(curve.heading(sj)),
                                   speed=0.85 * float(ref.speed(sj)), length=setup.spec.car.car_length,
                                   width=setup.spec.car.car_width))
        pair = ((alone.step, (obs,), t_alone), (with_two.step_with_opponents, (obs, tuple(cars)), t_two))
        for fn, fargs, store in (pair if i % 2 == 0 else pair[::-1]):
            t0 = time.perf_counter()
            fn(*fargs)
            if obs.t >= _WARM:
                store.append((time.perf_counter() - t0) * 1e3)
    a, b = np.array(t_alone), np.array(t_two)
    return {"alone_ms": _stats(a), "two_ms": _stats(b), "ratio_median": float(np.median(b) / np.median(a)),
            "ratio_mean": float(b.mean() / a.mean())}


def _stats(ms: np.ndarray) -> dict[str, float]:
    if ms.size == 0:
        return {"ticks": 0}
    return {"ticks": int(ms.size), "mean": float(ms.mean()), "p50": float(np.median(ms)),
            "p99": float(np.percentile(ms, 99))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--track", default="four_corners")
    ap.add_argument("--laps", type=int, default=3)
    ap.add_argument("--scale", type=float, default=0.85)
    args = ap.parse_args()
    track = load_track(args.track)
    setup = make_setup(track, "vpmpcc")
    theta = default_params("vpmpcc", args.track, setup.vehicle).theta
    planner = make_controller(setup, theta)
    assert isinstance(planner, MpccPlanner)
    timed = _Timed(planner)
    log = run_race(timed, setup.make_simulator(), track, setup.reference, setup.race_config(args.laps))
    alone = np.array([t for t, _ in timed.ticks]) * 1e3
    interleaved = _interleaved(setup, theta, log)
    timed.ticks = []
    cars = [RaceCar(name="ego", controller=timed, vehicle=setup.vehicle, reference=setup.reference)]
    for j, gap in enumerate((1.0, 2.5)):
        ctrl, ref = make_opponent(OpponentSpec.parse(f"vtapp:{args.scale}"), setup)
        cars.append(RaceCar(name=f"vtapp#{j + 1}", controller=ctrl, vehicle=setup.vehicle, reference=ref,
                            slot=StartSlot(gap, "s")))
    tracker = TrackerConfig(noise_pos=0.05, noise_yaw=0.02, noise_speed=0.1, seed=0)
    run_multi_race(cars, track, MultiRaceConfig(race=setup.race_config(args.laps), tracker=tracker))
    ticks = np.array(timed.ticks)
    by = {f"with_{k}": _stats(ticks[ticks[:, 1] == k, 0] * 1e3 if ticks.size else np.array([])) for k in range(3)}
    two = by["with_2"].get("mean")
    print(json.dumps({"benchmark": "opponents", "track": args.track, "N": theta.N_p, "scale": args.scale,
                      "alone_ms": _stats(alone), **by,
                      "ratio_two": float(two / alone.mean()) if two is not None else None,
                      "interleaved": interleaved}, indent=2))


if __name__ == "__main__":
    main()
